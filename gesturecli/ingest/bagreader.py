"""One ROS bag opened with ``rosbags``' readers, each distinct message definition parsed once.

rosbags' ``AnyReader`` parses the message definition of every connection of a bag (its PEG
parser, about 0.7 ms for ``sensor_msgs/Imu`` with its nested types); a bag of eight Imu topics
carries the same definition eight times, and parsing it was half of opening the bag. ``OneBag``
does what ``AnyReader([path]).open()`` does for one bag, with rosbags' public readers
(``rosbags.rosbag1.Reader``, ``rosbags.rosbag2.Reader``) and type system: the same typestore
(every connection's types registered in connection order, the last definition of a type
winning), the same digest checks, the same errors (:class:`BagError`, with rosbags' messages),
and the same message order (``AnyReader.messages``: each owner's messages merged by time);
only a definition seen before on the same bag is not parsed again.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from contextlib import suppress
from heapq import merge
from itertools import groupby
from pathlib import Path


class BagError(Exception):
    """A bag rosbags cannot open: no type definitions, a hash mismatch, a reader's error."""


def _definition_types(connection) -> dict:
    """The types of one connection's message definition (``.msg`` or IDL text), as ``AnyReader`` reads them."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    msgdef = connection.msgdef
    if msgdef.format == MessageDefinitionFormat.MSG:
        return get_types_from_msg(msgdef.data, connection.msgtype)
    types: dict = {}
    sep = "=" * 80 + "\n"
    if msgdef.data.startswith(f"{sep}IDL: "):
        for part in msgdef.data.split(sep)[1:]:
            header, idl = part.split("\n", 1)
            if not header.startswith("IDL: "):
                raise BagError(f"{connection.topic}: an IDL definition without its 'IDL: ' line")
            types.update(get_types_from_idl(idl))
    else:
        types.update(get_types_from_idl(msgdef.data))
    return types


def bag_typestore(connections: list, is2: bool):
    """The typestore of a bag's connections: their definitions registered, their digests checked.

    Parameters
    ----------
    connections : list of rosbags ``Connection``
    is2 : bool
        ROS 2 (digests are RIHS01 hashes) or ROS 1 (MD5 sums of the definitions).

    Returns
    -------
    rosbags.typesys.store.Typestore

    Raises
    ------
    BagError
        No connection carries a definition, or a type's digest differs from its definition's.
    """
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_typestore

    types: dict = {}
    digests: dict[str, str] = {}
    parsed: dict[tuple, dict] = {}  # (format, text, type) -> its types: each text parsed once
    defined = [c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE]
    if connections and not defined:
        raise BagError("Bag contains no type definitions. "
                       "Instantiate AnyReader with a default_typestore argument.")
    for connection in defined:
        key = (connection.msgdef.format, connection.msgdef.data, connection.msgtype)
        if key not in parsed:
            parsed[key] = _definition_types(connection)
        types.update(parsed[key])
        if connection.digest:
            digests[connection.msgtype] = connection.digest
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    for msgtype, digest in digests.items():
        have = store.hash_rihs01(msgtype) if is2 else store.generate_msgdef(msgtype)[1]
        if have != digest:
            raise BagError(f"Message type {msgtype!r} hash mismatch {have} != {digest}")
    return store


class OneBag:
    """A ROS 1 bag file or a ROS 2 bag folder, open: its connections, messages and deserialiser.

    The part of ``AnyReader``'s interface ingest and ``inspect`` use: ``connections``, ``is2``,
    ``start_time``, ``duration``, ``messages``, ``deserialize``, ``close``.

    Parameters
    ----------
    path : Path
        A ``.bag`` file (ROS 1), else a ROS 2 bag.

    Raises
    ------
    BagError, or rosbags' own errors
        A bag rosbags cannot open (the caller words them: :func:`.rosbag.open_bag`).
    """

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag1 import Reader as Reader1
        from rosbags.rosbag2 import Reader as Reader2

        self.is2 = path.suffix != ".bag"
        self.reader = Reader2(path) if self.is2 else Reader1(path)
        self.reader.open()
        try:
            self.connections = list(self.reader.connections)
            self.typestore = bag_typestore(self.connections, self.is2)
        except BaseException:
            with suppress(Exception):
                self.reader.close()
            raise

    @property
    def start_time(self) -> int:
        """Time (ns) of the bag's earliest message."""
        return self.reader.start_time

    @property
    def duration(self) -> int:
        """Nanoseconds from the earliest message to the end of the latest."""
        return self.reader.end_time - self.reader.start_time

    def messages(self, connections: Collection = ()) -> Iterator[tuple]:
        """``(connection, record time in ns, raw bytes)`` of ``connections`` (default all), by time.

        As ``AnyReader.messages``: the messages of each connection's owner (a ROS 2 bag's
        storage files are read by its directory reader), merged by record time.
        """
        if connections:
            generators = [owner.messages(connections=list(conns)) for owner, conns
                          in groupby(sorted(connections, key=lambda c: id(c.owner)), key=lambda c: c.owner)]
        else:
            generators = [self.reader.messages()]
        yield from merge(*generators, key=lambda m: m[1])

    def deserialize(self, raw: bytes, msgtype: str):
        """A message of type ``msgtype`` from its raw bytes (CDR for ROS 2, ROS 1 serialisation)."""
        from rosbags.serde import SerdeError

        try:
            if self.is2:
                return self.typestore.deserialize_cdr(raw, msgtype)
            return self.typestore.deserialize_ros1(raw, msgtype)
        except SerdeError as exc:
            raise BagError(*exc.args) from None

    def close(self) -> None:
        """Close the bag's files."""
        self.reader.close()
