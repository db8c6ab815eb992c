"""ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3 or mcap folders) through ``rosbags``, no ROS needed.

Three kinds of message are read:

* ``sensor_msgs/Imu``: one orientation stream per topic (or per
  ``header.frame_id`` when one topic carries several sensors), orientation
  ``x y z w``. A stream whose quaternions are all zero, or whose
  ``orientation_covariance[0]`` is -1 (the ROS convention for "no
  orientation estimate"), is flagged ``info["no_orientation"]`` and never
  turned into angles; single messages with that flag become gaps.
* ``sensor_msgs/JointState``: one joint stream per joint name (positions); a
  name on several topics is refused unless ``topics`` picks one;
* poses (``geometry_msgs`` PoseStamped, Pose, TransformStamped,
  QuaternionStamped, ``tf2_msgs/TFMessage``): orientation streams like Imu
  ones (:mod:`.poses`).

Connections of other types, including types outside the standard set, are
never deserialised (and need no registration).

Time is ``header.stamp`` when the publisher filled it, else the time the
message was recorded (``clock="auto"``); ``clock="header"`` or ``"record"``
takes one of them for every message, and ``rate`` ignores both (the
messages of each stream evenly spaced at that rate). Messages are read one at a time and only a few
numbers per message are kept in flat arrays (no Python object per
message), so memory is a few tens of bytes per message; with ``capacity``
each Imu stream is a bounded
:class:`~gesturecli.ingest.streams.DecimatingAccumulator` instead, whose
memory does not grow with the recording. ``sensor_msgs/Imu``
messages are read and decoded in batches (:mod:`.imuraw`: the fixed layout with
numpy, checked against ``rosbags``' deserialiser on each connection's first
message, ``rosbags`` for any other layout), and so are ``sensor_msgs/JointState``
messages (:mod:`.jointraw`: the layout of a connection's first message, checked
against ``rosbags``); other types go through ``rosbags``.
"""

from __future__ import annotations

import struct
from array import array
from pathlib import Path

import numpy as np

from gesturecli.defaults import ProgressCallback
from gesturecli.errors import DataError, InputError
from gesturecli.ingest.poses import POSE_TYPES, read_pose_streams, streams_per_topic
from gesturecli.ingest.streams import DecimatingAccumulator, JointStream, OrientationStream

IMU_TYPE = "sensor_msgs/msg/Imu"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
_PROGRESS_EVERY = 20000
#: Most JointState layouts (:mod:`.jointraw`) learnt per connection; other messages go through rosbags.
_JOINT_LAYOUTS = 4
#: Imu messages read and decoded at a time when the streams are spilled (``--steps 0``; else
#: :data:`.imuraw.BATCH`). A batch's rows are small Python objects (a tuple, two ints and the
#: message's bytes, about 500 bytes a message) in the interpreter's 1 MiB arenas, which it keeps
#: once a longer-lived object sits in them: 4000 messages left 4 MiB of arenas beside the 7.8 MiB
#: output of the 600 s benchmark bag (docs/ingest.md, Memory), 1000 leave about 1; the decoding
#: time is the same within the run-to-run noise.
SPILLED_BATCH = 1000

Progress = ProgressCallback  # progress(done, total, what): gesturecli.defaults


def open_bag(path: Path):
    """A ROS 1 bag file or ROS 2 bag folder opened with rosbags' readers (the caller closes it).

    :class:`~.bagreader.OneBag`: what rosbags' ``AnyReader`` gives, each distinct message
    definition parsed once.

    Raises
    ------
    InputError
        A missing path, a folder without ``metadata.yaml``, or a bag rosbags cannot open.
    """
    from gesturecli.ingest.bagreader import OneBag

    if not path.exists():
        raise InputError(f"bag {path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise InputError(f"{path} is a folder without metadata.yaml: not a ROS 2 bag")
    try:
        reader = OneBag(path)
    except Exception as exc:  # rosbags raises its own errors, OSError, KeyError, ...
        raise InputError(f"{path} is not a readable ROS bag: {why_failed(exc)}") from exc
    return reader


def why_failed(exc: Exception) -> str:
    """An exception of a bag's reader in a few words for an error message: its first line, 200 characters."""
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:200]


def _decode_slow(reader, raw: bytes, msgtype: str) -> tuple[int, int, bytes, tuple]:
    msg = reader.deserialize(raw, msgtype)
    o = msg.orientation
    return (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec),
            msg.header.frame_id.encode(), (o.x, o.y, o.z, o.w, float(msg.orientation_covariance[0])))


class _ImuAccumulator:
    """One (topic, frame_id) stream: flat arrays, or a bounded accumulator.

    Flat arrays keep 8 bytes of time and 32 of quaternion per message (with ``spill``, the
    times and the quaternions go to temporary files once they pass :data:`~.spill.SPILL_BYTES`, or
    from the first when ``expected``, the topic's message count, says they will:
    :class:`~.spill.Spilling`); with ``capacity`` a :class:`DecimatingAccumulator` of that many
    rows is used. ``oriented``: some message has a quaternion neither all zero nor NaN.
    """

    __slots__ = ("ns", "quat", "flagged", "zero_stamps", "count", "bounded", "oriented")

    def __init__(self, capacity: int | None = None, spill: bool = False, expected: int | None = None) -> None:
        from gesturecli.ingest.spill import Spilling

        spilled = spill and not capacity  # bounded: no file
        self.ns = Spilling(1, expected, np.int64, row_bytes=32, spill=spilled)  # with the quaternions
        self.quat = Spilling(4, expected, spill=spilled)
        self.flagged = 0
        self.zero_stamps = 0
        self.count = 0
        self.oriented = False
        self.bounded = DecimatingAccumulator(capacity) if capacity else None

    def extend(self, stamps: np.ndarray, quat: np.ndarray) -> None:
        """Append messages' times (ns), shape (k,), and quaternions, shape (k, 4)."""
        if self.bounded is not None:
            self.bounded.extend(stamps, quat)
            return
        self.ns.extend(stamps)
        self.quat.extend(quat)
        self.oriented = self.oriented or not np.all(np.all(quat == 0.0, axis=1) | np.isnan(quat[:, 0]))

    def arrays(self, start_ns: int, clocks: list) -> tuple[np.ndarray, np.ndarray]:
        """(time s since ``start_ns``, shape (n,); quaternions, shape (n, 4)) of the flat arrays.

        In memory: views of their buffers (the time written over its nanoseconds:
        :func:`_seconds`). Spilled: the quaternions' map, and the time in memory, made from
        the nanoseconds' file (its pages let go of as read), or the time of an earlier stream of the
        bag stamped the same (``clocks``, pairs of nanoseconds and seconds: :func:`_spilled_seconds`).
        """
        ns = self.ns.array().reshape(-1)
        if ns.flags.writeable:  # in memory (not spilled, or below the threshold)
            return _seconds(ns, start_ns, ns.view(np.float64)), self.quat.array()
        return _spilled_seconds(ns, start_ns, clocks), self.quat.array()


def read_imu_streams(path: str | Path, *, topics: list[str] | None = None,
                     progress: Progress | None = None,
                     capacity: int | None = None) -> list[OrientationStream]:
    """Read the ``sensor_msgs/Imu`` topics of a bag into orientation streams.

    Parameters
    ----------
    path : str or Path
        ROS 1 ``.bag`` file, ROS 2 bag folder, or a ROS 2 ``.db3``/``.mcap`` file.
    topics : list of str, optional
        Only these topics (default: every Imu topic).
    progress : callable, optional
        ``progress(done, total, what)`` called every few thousand messages.
    capacity : int, optional
        Keep at most about this many samples per stream
        (:class:`~.streams.DecimatingAccumulator`, ``info["native"]`` then
        holds the native step and gaps); default every message.

    Returns
    -------
    list of OrientationStream
        Named by topic (``topic:frame_id`` when a topic has several
        frame_ids), ``aliases`` the frame_id, samples numbered by message,
        time in seconds since the bag's start. ``info`` says the time source
        and ``no_orientation`` for streams that carry none.

    Raises
    ------
    InputError
        Not a bag, unreadable or truncated (naming the message), a requested
        topic that is missing, or no Imu topic at all.
    """
    return read_bag(path, kind="imu", topics=topics, progress=progress, capacity=capacity)


def read_joint_states(path: str | Path, *, topics: list[str] | None = None,
                      progress: Progress | None = None) -> list[JointStream]:
    """Read the ``sensor_msgs/JointState`` topics of a bag into one stream per joint name.

    Parameters
    ----------
    path : str or Path
    topics : list of str, optional
        Only these topics (default every JointState topic).
    progress : callable, optional

    Returns
    -------
    list of JointStream
        Named by joint name, time in seconds since the bag's start, ``place``
        the message number.

    Raises
    ------
    InputError
        Not a bag, unreadable, no JointState topic, or a message whose
        names and positions differ in number.
    """
    return read_bag(path, kind="joints", topics=topics, progress=progress)


def read_bag(path: str | Path, *, kind: str | None = None, topics: list[str] | None = None,
             progress: Progress | None = None, capacity: int | None = None,
             clock: str = "auto", rate: float | None = None, spill: bool = False) -> list:
    """Read a bag's Imu or JointState topics, opening it once.

    Parameters
    ----------
    path : str or Path
    kind : {"imu", "joints", None}
        ``"imu"``: orientation streams (Imu and pose topics); None: those if
        the bag has Imu topics, else JointState topics if any, else poses.
    topics : list of str, optional
        Only these topics (any readable type; missing ones are an error).
    progress : callable, optional
    capacity : int, optional
        Bounded streams (Imu and JointState topics), see :func:`read_imu_streams`.
    clock : {"auto", "header", "record"}
        ``header.stamp`` (``auto``: the record time where the stamp is zero) or the record time.
    rate : float, optional
        Messages per second: each stream's messages are evenly spaced at this
        rate from the bag's start, their stamps ignored.
    spill : bool
        Imu streams read whole keep their quaternions in a temporary file once they pass
        :data:`~.spill.SPILL_BYTES`, as they are decoded (:class:`~.spill.Spilling`; ingest's
        ``--steps 0``): the same bits, read-only.

    Returns
    -------
    list of OrientationStream or list of JointStream
    """
    path = Path(path)
    reader = open_bag(path)
    try:
        selected = list(reader.connections)
        if topics is not None:
            missing = sorted(set(topics) - {c.topic for c in selected})
            if missing:
                raise InputError(f"{path}: no topic {', '.join(missing)}; it has {_describe(reader)}")
            selected = [c for c in selected if c.topic in topics]
            unreadable = sorted({f"{c.topic} ({c.msgtype})" for c in selected
                                 if c.msgtype not in (IMU_TYPE, JOINT_STATE_TYPE, *POSE_TYPES)})
            if unreadable:
                raise InputError(f"{path}: --topic {', '.join(unreadable)}: not a type ingest reads "
                                 "(sensor_msgs/Imu, sensor_msgs/JointState, geometry_msgs poses, tf2_msgs/TFMessage, "
                                 "nav_msgs/Odometry)")
        types = {c.msgtype for c in selected}
        if kind is None:
            kind = "joints" if IMU_TYPE not in types and JOINT_STATE_TYPE in types else "imu"
        if kind == "imu":
            conns = [c for c in selected if c.msgtype == IMU_TYPE]
            pose_conns = [c for c in selected if c.msgtype in POSE_TYPES]
            what = "sensor_msgs/Imu topic nor pose"
        else:
            conns, pose_conns = [c for c in selected if c.msgtype == JOINT_STATE_TYPE], []
            what = "sensor_msgs/JointState"
        if topics is not None and kind == "joints" and len(conns) < len(selected):
            raise InputError(f"{path}: --topic mixes JointState and orientation topics; ingest them separately")
        if not conns and not pose_conns:
            raise InputError(f"{path}: no {what} topic; it has {_describe(reader)}")
        done = [0]
        try:
            stamp = Stamper(clock, rate, int(reader.start_time))
            if kind == "imu":
                streams = _read_imu(reader, path, conns, progress, done, capacity, stamp, spill) if conns else []
                if pose_conns:
                    streams += read_pose_streams(reader, path, pose_conns, progress, done, stamp)
                return streams
            return _read_joints(reader, path, conns, progress, done, stamp, capacity)
        except (InputError, DataError):
            raise
        except (ValueError, struct.error) as exc:
            raise InputError(f"{path}: cannot decode message {done[0] + 1} ({why_failed(exc)})") from exc
        except Exception as exc:  # truncated or corrupt chunk inside rosbags
            raise InputError(f"{path}: read error after {done[0]} messages ({why_failed(exc)}); "
                             "the bag is truncated or corrupt") from exc
    finally:
        reader.close()


class Stamper:
    """The time (ns) of a message from its header stamp, its record time or its number."""

    def __init__(self, clock: str = "auto", rate: float | None = None, start_ns: int = 0) -> None:
        if clock not in ("auto", "header", "record"):
            raise InputError(f"--clock must be auto, header or record, got {clock!r}")
        if rate is not None and not (np.isfinite(rate) and rate > 0):
            raise InputError(f"--rate must be a positive number of messages per second, got {rate}")
        self.clock, self.rate, self.start_ns = clock, rate, start_ns

    def many(self, header_ns: np.ndarray, rec_ns: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`__call__` of consecutive messages ``first``, ``first + 1``, ... of a stream.

        Parameters
        ----------
        header_ns, rec_ns : ndarray of int64, shape (k,)
        first : int

        Returns
        -------
        stamps : ndarray of int64, shape (k,)
        zero : ndarray of bool, shape (k,)
        """
        k = header_ns.shape[0]
        if self.rate is not None:
            count = np.arange(first, first + k, dtype=np.float64)
            return self.start_ns + np.rint(count * 1e9 / self.rate).astype(np.int64), np.zeros(k, dtype=bool)
        if self.clock == "record":
            return rec_ns.copy(), np.zeros(k, dtype=bool)
        zero = (header_ns == 0) if self.clock == "auto" else np.zeros(k, dtype=bool)
        return np.where(zero, rec_ns, header_ns), zero

    def __call__(self, header_ns: int, rec_ns: int, count: int) -> tuple[int, bool]:
        """(time in ns, whether the record time stood in for a zero header stamp)."""
        if self.rate is not None:
            return self.start_ns + int(round(count * 1e9 / self.rate)), False
        if self.clock == "record":
            return rec_ns, False
        if header_ns == 0 and self.clock == "auto":
            return rec_ns, True
        return header_ns, False

    def source(self, zero_stamps: int, n: int) -> str:
        """What the stream's time is, for ``info["time_source"]``."""
        if self.rate is not None:
            return f"message number at {self.rate:g} Hz (--rate)"
        if self.clock == "record":
            return "bag record time (--clock record)"
        if zero_stamps == n and n:
            return "bag record time (header.stamp is zero)"
        if zero_stamps:
            return f"header.stamp (record time for {zero_stamps} message(s) without one)"
        return "header.stamp"


def _read_imu(reader, path: Path, conns, progress, done: list,
              capacity: int | None = None, stamper: Stamper | None = None,
              spill: bool = False) -> list[OrientationStream]:
    from gesturecli.ingest.imuraw import raw_batches

    total = sum(c.msgcount for c in conns)
    start_ns = int(reader.start_time)
    stamper = stamper or Stamper(start_ns=start_ns)
    fast: dict[int, bool] = {}
    frames: dict[bytes, int] = {}
    streams: dict[tuple[str, bytes], _ImuAccumulator] = {}
    first: dict[tuple[str, bytes], int] = {}  # record time of each stream's first message
    topics = sorted({c.topic for c in conns})
    counts = {t: sum(c.msgcount for c in conns if c.topic == t) for t in topics}  # the index's, a hint
    topic_of = np.asarray([topics.index(c.topic) for c in conns], dtype=np.int64)
    for batch in raw_batches(reader, conns, **({"batch": SPILLED_BATCH} if spill and not capacity else {})):
        header_ns, frame, values = _decode_batch(reader, batch, conns, fast, frames, done)
        names = list(frames)
        for rows in _groups(topic_of[batch.conn], frame):
            key = (conns[int(batch.conn[rows[0]])].topic, names[int(frame[rows[0]])])
            acc = streams.get(key)
            if acc is None:
                acc = streams[key] = _ImuAccumulator(capacity, spill, counts[key[0]])
                first[key] = int(batch.rec_ns[rows[0]])
            _add_messages(acc, stamper, header_ns[rows], batch.rec_ns[rows], values[rows])
        done[0] += len(batch)
        if progress is not None and done[0] % _PROGRESS_EVERY == 0:
            progress(done[0], total, "")
    if progress is not None:
        progress(done[0], total, "")
    per_topic = streams_per_topic(streams)
    order = sorted(streams, key=first.__getitem__)  # as the bag's messages come, whatever the batches
    clocks: list = []  # the spilled streams' (nanoseconds, seconds): one time array per clock
    return [_imu_stream(path, topic, frame, streams[(topic, frame)], start_ns, per_topic[topic] > 1, stamper,
                        clocks) for topic, frame in order]


def _groups(major: np.ndarray, minor: np.ndarray) -> list[np.ndarray]:
    """Row indices of each distinct (major, minor) pair, rows in order, pairs by first row."""
    if not major.size:
        return []
    key = major * (int(minor.max()) + 1) + minor
    order = np.argsort(key, kind="stable")
    cuts = np.flatnonzero(np.diff(key[order])) + 1
    groups = np.split(order, cuts)
    groups.sort(key=lambda rows: int(rows[0]))
    return groups


def _add_messages(acc: _ImuAccumulator, stamper: Stamper, header_ns: np.ndarray, rec_ns: np.ndarray,
                  values: np.ndarray) -> None:
    """Append decoded messages (header stamps, record times (ns), shape (k,); values, shape (k, 5)).

    A message whose ``orientation_covariance[0]`` is -1 has no orientation estimate: NaN.
    """
    stamps, zero = stamper.many(header_ns, rec_ns, acc.count)
    acc.count += stamps.shape[0]
    acc.zero_stamps += int(np.count_nonzero(zero))  # publisher left header.stamp empty: record time
    flagged = values[:, 4] == -1.0
    quat = values[:, :4].copy()
    quat[flagged] = np.nan
    acc.flagged += int(np.count_nonzero(flagged))
    acc.extend(stamps, quat)


def _decode_batch(reader, batch, conns, fast: dict, frames: dict, done: list):
    """(header stamps (ns), frame codes in ``frames``, values (m, 5)) of a batch of Imu messages.

    The vectorised decoder (:func:`.imuraw.decode_imu`) is used for a
    connection when it agrees exactly with ``rosbags``' deserialiser on the
    connection's first message (``fast`` remembers the verdict); other
    connections, and messages outside the fixed layout, are deserialised by
    ``rosbags``.
    """
    from gesturecli.ingest.imuraw import decode_imu

    block = decode_imu(batch.buf, batch.start, batch.size, bool(reader.is2))
    codes = np.asarray([frames.setdefault(f, len(frames)) for f in block.frames] or [0], dtype=np.int64)
    frame, header_ns, values = codes[block.frame], block.header_ns, block.values
    use = np.zeros(len(batch), dtype=bool)
    for k in np.unique(batch.conn).tolist():
        mine = batch.conn == k
        if k not in fast:
            fast[k] = _agrees(reader, batch, block, int(np.argmax(mine)), conns[k].msgtype)
        use |= mine & fast[k]
    for i in np.flatnonzero(~(use & block.ok)).tolist():
        msgtype = conns[int(batch.conn[i])].msgtype
        try:
            sec, nsec, fid, vals = _decode_slow(reader, batch.message(i), msgtype)
        except Exception as exc:
            done[0] += i
            raise ValueError(f"{batch.size[i]} bytes that {msgtype} does not deserialise ({why_failed(exc)})") from exc
        header_ns[i], frame[i], values[i] = sec * 1_000_000_000 + nsec, frames.setdefault(fid, len(frames)), vals
    return header_ns, frame, values


def _agrees(reader, batch, block, i: int, msgtype: str) -> bool:
    """Whether the vectorised decode of message ``i`` equals ``rosbags``' deserialisation."""
    try:
        sec, nsec, fid, vals = _decode_slow(reader, batch.message(i), msgtype)
    except Exception as exc:
        raise InputError(f"cannot deserialise {msgtype}: {why_failed(exc)}") from exc
    return bool(block.ok[i]) and (int(block.header_ns[i]) == sec * 1_000_000_000 + nsec
                                  and block.frames[int(block.frame[i])] == fid
                                  and tuple(block.values[i].tolist()) == vals)


def _imu_stream(path: Path, topic: str, frame: bytes, acc: _ImuAccumulator, start_ns: int,
                split: bool, stamper: Stamper, clocks: list) -> OrientationStream:
    frame_id = frame.decode("utf-8", errors="replace")
    place = native = None
    if acc.bounded is not None:
        n = len(acc.bounded)
        time, quat, place, native = acc.bounded.arrays(start_ns)
    else:
        n = len(acc.ns)
        time, quat = acc.arrays(start_ns, clocks)
    if acc.bounded is None:  # counted as read: the quaternions (maybe in a file) are not read again
        no_orientation = acc.flagged == n or not acc.oriented
    elif native is None:
        zero = np.all(quat == 0.0, axis=1)
        no_orientation = bool(acc.flagged == n or np.all(zero | np.isnan(quat[:, 0])))
    else:  # decimated: only valid samples were kept, and they were counted
        no_orientation = acc.flagged == n or native.samples == 0
    source = stamper.source(acc.zero_stamps, n)
    name = f"{topic}:{frame_id}" if split else topic
    info = {"reader": "rosbag", "time_source": source, "topic": topic, "frame_id": frame_id,
            "no_orientation": no_orientation}
    if native is not None:
        info["native"] = native
    if no_orientation:
        info["no_orientation_reason"] = ("orientation_covariance[0] = -1" if acc.flagged == n
                                         else "all-zero quaternions")
    return OrientationStream(name=name, time=time, quat=quat, source=str(path),
                             place=place, place_label=f"message of {name}",
                             aliases=(frame_id,) if frame_id else (), info=info, time_origin_ns=start_ns)


def _read_joints(reader, path: Path, conns, progress, done: list,
                 stamper: Stamper | None = None, capacity: int | None = None) -> list[JointStream]:
    """One joint stream per (topic, joint name), messages read and decoded in batches (:mod:`.jointraw`).

    With ``capacity`` each joint's samples are bounded while read (:class:`_JointBucket`).
    """
    from gesturecli.ingest.imuraw import raw_batches

    total = sum(c.msgcount for c in conns)
    start_ns = int(reader.start_time)
    stamper = stamper or Stamper(start_ns=start_ns)
    acc: dict[tuple[str, str], _JointBucket] = {}
    layouts: dict[int, list] = {}
    for batch in raw_batches(reader, conns):
        pieces = _joint_pieces(reader, path, batch, conns, layouts, done)
        for key in sorted({k for k, *_ in pieces} - set(acc), key=lambda k: min(p[1] for p in pieces if p[0] == k)):
            acc[key] = _JointBucket(capacity)
        by_key: dict[tuple[str, str], list] = {}
        for key, _, rows, header_ns, values in pieces:
            by_key.setdefault(key, []).append((rows, header_ns, values))
        for key, parts in by_key.items():
            rows, header_ns, values = (np.concatenate(x) for x in zip(*parts))
            order = np.argsort(rows, kind="stable")  # message order; a name twice in one message stays in turn
            bucket = acc[key]
            ns, zero = stamper.many(header_ns[order], batch.rec_ns[rows[order]], bucket.count)
            bucket.zeros += int(np.count_nonzero(zero))
            bucket.extend(ns.astype(np.int64), values[order], done[0] + 1 + rows[order])
        done[0] += len(batch)
        if progress is not None and done[0] % _PROGRESS_EVERY == 0:
            progress(done[0], total, "")
    if progress is not None:
        progress(done[0], total, "")
    _check_joint_topics(path, acc)
    streams = []
    for (topic, name), bucket in acc.items():
        time, position, place, native = bucket.arrays(start_ns)
        info = {"reader": "rosbag", "time_source": stamper.source(bucket.zeros, bucket.count)}
        if native is not None:
            info["native"] = native
        streams.append(JointStream(name=name, time=time, position=position, source=str(path), place=place,
                                   place_label=f"JointState message ({topic})", time_origin_ns=start_ns,
                                   info=info))
    return streams


class _JointBucket:
    """One joint's samples as read: times (ns), positions, message numbers.

    Kept in ``array`` buffers whose views are the stream's arrays; with
    ``capacity`` they are handed a block at a time to a
    :class:`DecimatingAccumulator`: the position rides in its extra column
    beside the quaternion ``(0, 0, 0, 1)``, NaN where the position is not
    finite (an invalid sample, dropped and counted).
    """

    #: Samples held before they go to the accumulator.
    BLOCK = 4096

    def __init__(self, capacity: int | None) -> None:
        self.ns, self.pos, self.idx = array("q"), array("d"), array("q")
        self.count = self.zeros = 0
        self.bounded = DecimatingAccumulator(capacity, extra=1) if capacity else None

    def extend(self, ns: np.ndarray, values: np.ndarray, places: np.ndarray) -> None:
        """Append samples, shape (m,) each: times (ns), positions, message numbers."""
        self.ns.frombytes(np.ascontiguousarray(ns, dtype=np.int64).tobytes())
        self.pos.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
        self.idx.frombytes(np.ascontiguousarray(places, dtype=np.int64).tobytes())
        self.count += int(np.shape(ns)[0])
        if self.bounded is not None and len(self.ns) >= self.BLOCK:
            self._push()

    def _push(self) -> None:
        if len(self.ns):
            pos = np.frombuffer(self.pos, dtype=np.float64)
            quat = np.zeros((pos.shape[0], 5))
            quat[:, 0] = np.where(np.isfinite(pos), 0.0, np.nan)
            quat[:, 3], quat[:, 4] = 1.0, pos
            self.bounded.extend(np.frombuffer(self.ns, dtype=np.int64), quat,
                                np.frombuffer(self.idx, dtype=np.int64))
            self.ns, self.pos, self.idx = array("q"), array("d"), array("q")

    def arrays(self, start_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, object]:
        """(time s since ``start_ns``, positions, message numbers, NativeRate or None)."""
        if self.bounded is None:
            return (_seconds_in_place(self.ns, start_ns), np.frombuffer(self.pos, dtype=np.float64),
                    np.frombuffer(self.idx, dtype=np.int64), None)
        self._push()
        acc = self.bounded
        if acc.native is None:  # it fitted: every sample, as read
            n = acc.n
            return (acc.ns[:n] - start_ns) / 1e9, acc.quat[:n, 4].copy(), acc.place[:n].copy(), None
        time, quat, place, native = acc.arrays(start_ns)
        return time, quat[:, 4].copy(), place, native


def _seconds_in_place(ns: array, origin_ns: int) -> np.ndarray:
    """``(ns - origin_ns) / 1e9`` of an ``array("q")`` of times, written over its own buffer.

    The arrays returned by the JointState reader are views of its ``array``
    buffers (no copies), so memory is the output's.
    """
    t = np.frombuffer(ns, dtype=np.int64)
    return _seconds(t, origin_ns, t.view(np.float64))


def _seconds(t: np.ndarray, origin_ns: int, out: np.ndarray, block: int = 65536) -> np.ndarray:
    """``out[:] = (t - origin_ns) / 1e9``, times in nanoseconds (int64, shape (n,)) to seconds,
    ``block`` at a time (``out`` may be ``t``'s own buffer); the pages of a spilled ``t`` are let
    go of as they are read (:func:`~.spill.release`)."""
    from gesturecli.ingest.spill import release

    for a in range(0, t.shape[0], block):
        part = t[a:a + block] - origin_ns
        out[a:a + block] = part / 1e9
        release(t, a + block)
    return out


def _spilled_seconds(ns: np.ndarray, origin_ns: int, clocks: list) -> np.ndarray:
    """The time (s since ``origin_ns``, shape (n,)) of a bag stream whose nanoseconds were spilled.

    The seconds of an earlier stream of ``clocks`` (pairs of nanoseconds and seconds, appended to)
    when its nanoseconds are the same, the same array (a bag's sensors stamped alike: ingest shares
    such clocks anyway, :class:`~.spill.Settle`, and none is made twice); else a new array, the
    file's pages let go of as read (:func:`_seconds`), so memory holds 8 bytes a message per clock.
    """
    from gesturecli.ingest.spill import release

    for other, seconds in clocks:
        same = other.shape == ns.shape and np.array_equal(other, ns)
        release(other)
        release(ns)
        if same:
            return seconds
    seconds = _seconds(ns, origin_ns, np.empty(ns.shape[0]))
    clocks.append((ns, seconds))
    return seconds


def _joint_pieces(reader, path: Path, batch, conns, layouts: dict, done: list) -> list[tuple]:
    """The samples of a batch of JointState messages, as pieces ``(key, first, rows, header_ns, values)``.

    ``key`` is (topic, joint name); ``rows`` the messages of the batch (in
    order) giving that joint ``values`` at ``header_ns``; ``first`` orders the
    keys as the messages name them. Connections whose first message has a
    layout :func:`.jointraw.joint_state_layout` reads exactly as ``rosbags``
    does (``layouts`` remembers it) are decoded with numpy; other messages by
    ``rosbags``, checked one by one. A connection may have up to :data:`_JOINT_LAYOUTS` layouts, each
    learnt from the first message that has none of the others.
    """
    from gesturecli.ingest.jointraw import decode_joint_states

    pieces, slow = [], np.ones(len(batch), dtype=bool)
    for k in np.unique(batch.conn).tolist():
        left, known = np.flatnonzero(batch.conn == k), layouts.setdefault(k, [])
        tried = 0
        while left.size:
            for layout, names in known[tried:]:
                ok, header_ns, position = decode_joint_states(batch.buf, batch.start[left], batch.size[left], layout)
                rows = left[ok]
                pieces.extend(((conns[k].topic, name), (int(rows[0]), j), rows, header_ns[ok], position[ok, j])
                              for j, name in enumerate(names) if rows.size)
                slow[rows], left = False, left[~ok]
            tried = len(known)
            if not left.size or len(known) >= _JOINT_LAYOUTS:
                break
            found = _joint_layout(reader, batch.message(int(left[0])), conns[k].msgtype)
            if found is None:
                break
            known.append(found)
    for i in np.flatnonzero(slow).tolist():
        conn = conns[int(batch.conn[i])]
        try:
            msg = reader.deserialize(batch.message(i), conn.msgtype)
        except Exception as exc:
            done[0] += i
            raise ValueError(f"{batch.size[i]} bytes that {conn.msgtype} does not deserialise "
                             f"({why_failed(exc)})") from exc
        names, pos = [str(n) for n in msg.name], np.asarray(msg.position, dtype=float)
        if len(names) != pos.size:
            raise InputError(f"{path}: JointState message {done[0] + i + 1} on {conn.topic} has "
                             f"{len(names)} names but {pos.size} positions")
        header_ns = np.array([int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)])
        pieces.extend(((conn.topic, name), (i, j), np.array([i]), header_ns, pos[j:j + 1])
                      for j, name in enumerate(names))
    return pieces


def _joint_layout(reader, raw: bytes, msgtype: str) -> tuple | None:
    """(layout, joint names) of a connection from its first message, when the numpy decode of it
    (:mod:`.jointraw`) equals ``rosbags``' deserialisation; else None (``rosbags`` decodes them all)."""
    from gesturecli.ingest.jointraw import decode_joint_states, joint_state_layout

    layout = joint_state_layout(raw, bool(reader.is2))
    try:
        msg = reader.deserialize(raw, msgtype)
    except Exception:  # noqa: BLE001 - the slow path reports it with the message's number
        return None
    if layout is None or layout.names != layout.positions:
        return None
    buf = np.frombuffer(raw, dtype=np.uint8)
    ok, header_ns, position = decode_joint_states(buf, np.array([0]), np.array([len(raw)]), layout)
    names = [str(n) for n in msg.name]
    same = (bool(ok[0]) and len(names) == layout.names
            and int(header_ns[0]) == int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            and position[0].tobytes() == np.asarray(msg.position, dtype=np.float64).tobytes())
    return (layout, names) if same else None


def _check_joint_topics(path: Path, acc: dict) -> None:
    """Refuse joint names published on several JointState topics (which one is the robot's?)."""
    topics: dict[str, list[str]] = {}
    for topic, name in acc:
        topics.setdefault(name, []).append(topic)
    shared = {n: t for n, t in topics.items() if len(t) > 1}
    if shared:
        names = sorted(shared)
        counts = {}
        for (topic, name), bucket in acc.items():
            if name in shared:
                counts[topic] = max(counts.get(topic, 0), bucket.count)
        listing = ", ".join(f"{t} ({n} messages)" for t, n in counts.items())
        raise InputError(f"{path}: joint(s) {', '.join(names[:6])} are on several JointState topics: "
                         f"{listing}; choose one with --topic")


def _describe(reader) -> str:
    items = [f"{c.topic} ({c.msgtype})" for c in reader.connections]
    if not items:
        return "no topics"
    return ", ".join(items[:6]) + (f" and {len(items) - 6} more" if len(items) > 6 else "")
