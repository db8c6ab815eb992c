"""One ROS bag opened with ``rosbags``' readers; the typestore of each distinct set of definitions made once a process.

rosbags' ``AnyReader`` parses the message definition of every connection of a bag (its PEG
parser, about 0.7 ms for ``sensor_msgs/Imu`` with its nested types), and each bag's fresh
typestore generates and compiles its deserialisers again (a few ms for Imu). ``OneBag`` does what
``AnyReader([path]).open()`` does for one bag, with rosbags' public readers
(``rosbags.rosbag1.Reader``, ``rosbags.rosbag2.Reader``) and type system: the same typestore
(every connection's types registered in connection order, the last definition of a type
winning), the same digest checks, the same errors (:class:`BagError`, with rosbags' messages),
and the same message order (``AnyReader.messages``: each owner's messages merged by time). But
a definition repeated on a bag's topics is parsed once, and the typestore is kept
(:func:`registered_typestore`, a bounded cache) for the next bag with the same definitions.

Who gains: a process that opens many bags with the same definitions makes their typestore
once: ``gesturecli ingest`` of several bags (one demonstration), ``gesturecli inspect`` of several
bags or a folder of them, the Python API (:func:`gesturecli.ingest.pipeline.ingest` in a loop),
and pool workers that each ingest many recordings (benchmarks/bench_experiment.py's). One
``gesturecli ingest`` of one bag per process (mk/demo.mk) gains only the parse of a definition
repeated on the bag's topics. ``classify --batch`` and ``spot --batch`` read ``.h5``
demonstrations, not bags: nothing.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from contextlib import suppress
from functools import lru_cache
from heapq import merge
from itertools import groupby
from pathlib import Path


class BagError(Exception):
    """A bag rosbags cannot open: no type definitions, a hash mismatch, a reader's error."""


#: How many typestores one process keeps (:func:`registered_typestore`), the least recently used
#: dropped: one with the deserialisers generated for ``sensor_msgs/Imu`` or ``JointState`` keeps
#: 110 to 170 kB (tracemalloc, the sample bags), so at most about 5 MB; the sample data's 50 bags
#: carry 4 distinct sets of definitions.
TYPESTORES = 32


def _definition_types(fmt, text: str, msgtype: str) -> dict:
    """The types of one connection's message definition (``.msg`` or IDL text), as ``AnyReader`` reads them."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if fmt == MessageDefinitionFormat.MSG:
        return get_types_from_msg(text, msgtype)
    types: dict = {}
    sep = "=" * 80 + "\n"
    if text.startswith(f"{sep}IDL: "):
        for part in text.split(sep)[1:]:
            header, idl = part.split("\n", 1)
            if not header.startswith("IDL: "):
                raise BagError(f"the IDL definition of {msgtype} has a part without its 'IDL: ' line")
            types.update(get_types_from_idl(idl))
    else:
        types.update(get_types_from_idl(text))
    return types


@lru_cache(maxsize=TYPESTORES)
def registered_typestore(definitions: tuple[tuple, ...]):
    """The typestore of a bag's message definitions, made once per process for each distinct set.

    What ``AnyReader._open`` registers: every definition's types, in connection order, the last
    definition of a type winning; each distinct definition parsed once. Cached (least recently
    used, :data:`TYPESTORES`), keyed on all that determines the typestore: every defined
    connection's ``(format, text, msgtype)`` in connection order, so a later bag with the same
    definitions reuses the typestore and its generated deserialisers (neither the parse nor the
    code generation is repeated), and a definition that differs in one character gets its own.
    ROS 1 or 2 is not in the key: ``AnyReader`` makes the same typestore of the same definitions
    for both (the version changes only how digests are computed), and the digests are checked for
    every bag, cached typestore or not (:func:`bag_typestore`).

    Sharing is safe because in rosbags (0.11, ``typesys/store.py``, ``serde/``) only
    ``Typestore.register`` changes a typestore's ``types`` and ``fielddefs``, and it is called
    once, here; ``deserialize_cdr``, ``deserialize_ros1`` and the generated code read the typestore
    through ``get_msgdef`` (which fills its own ``cache`` of generated code, an equal entry
    whichever thread fills it) and ``max_sequence_length``. A caller must not register types into
    a typestore it gets from here (nothing in gesturecli does).

    Parameters
    ----------
    definitions : tuple of (MessageDefinitionFormat, str, str)
        Each connection's definition format, text and message type, in connection order; only
        connections with a definition.

    Returns
    -------
    rosbags.typesys.store.Typestore
    """
    from rosbags.typesys import Stores, get_typestore

    types: dict = {}
    parsed: dict[tuple, dict] = {}  # a bag's topics share their definition: each text parsed once
    for definition in definitions:
        if definition not in parsed:
            parsed[definition] = _definition_types(*definition)
        types.update(parsed[definition])
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


def bag_typestore(connections: list, is2: bool):
    """The typestore of a bag's connections (:func:`registered_typestore`), their digests checked.

    The digests are checked on every call, whether the typestore was made or reused (about 40 us
    for ``sensor_msgs/Imu``).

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

    defined = [c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE]
    if connections and not defined:
        raise BagError("Bag contains no type definitions: none of its topics carries the message "
                       "definition its messages are decoded with")
    store = registered_typestore(tuple((c.msgdef.format, c.msgdef.data, c.msgtype) for c in defined))
    digests = {c.msgtype: c.digest for c in defined if c.digest}  # the last connection's, as AnyReader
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
