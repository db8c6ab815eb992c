"""``sensor_msgs/Imu`` messages decoded in bulk: raw bytes in batches, the fixed layout read with numpy.

An Imu message is a header (stamp, ``frame_id`` string) followed by 37
float64 (orientation x y z w, its covariance, angular velocity and linear
acceleration with theirs). Only the string makes the layout vary, so a
batch of messages is decoded with a handful of numpy operations: the
string lengths, then the fixed block viewed as float64.

* ROS 1: ``seq sec nsec`` (uint32), ``frame_id`` (uint32 length, bytes),
  then the 37 float64, little-endian, unaligned.
* ROS 2 CDR: a 4-byte encapsulation header (``00 01``: little-endian CDR),
  ``sec`` (int32), ``nanosec`` (uint32), ``frame_id`` (uint32 length
  counting its NUL, bytes), then the float64 aligned on 8 bytes from the
  end of the encapsulation header.

Messages of any other size or encapsulation (big-endian CDR, extra
fields) are flagged not ``ok``: the reader hands them to ``rosbags``'
deserialiser, which also checks the first message of each connection
(:mod:`.rosbag`).

The raw bytes come from ``rosbags``' open readers: its ROS 1 reader's index
and chunks (each chunk read and decompressed once, records located with
numpy), one ``SELECT timestamp, data`` per topic on its ROS 2 sqlite3
storages, or its raw message iteration without deserialising (mcap,
per-message compression).
Batches of :data:`BATCH` messages keep memory flat in the bag's length.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from itertools import chain

import numpy as np

#: Bytes of an Imu message after its header (4 + 9 + 3 + 9 + 3 + 9 float64).
IMU_TAIL = 8 * 37
#: Messages per batch (a divisor of the readers' progress step, 20000).
BATCH = 4000
#: ROS 1 record op of message data.
_MSGDATA = 2


@dataclass(frozen=True)
class RawBatch:
    """Consecutive raw messages of a bag, in ``rosbags``' order.

    Attributes
    ----------
    conn : ndarray of int, shape (m,)
        Index of each message's connection in the list given to :func:`raw_batches`.
    rec_ns : ndarray of int64, shape (m,)
        Record time (ns).
    buf : ndarray of uint8, shape (nbytes,)
        Bytes holding the messages.
    start, size : ndarray of int64, shape (m,)
        Where each message's serialised bytes are in ``buf``.
    """

    conn: np.ndarray
    rec_ns: np.ndarray
    buf: np.ndarray
    start: np.ndarray
    size: np.ndarray

    def __len__(self) -> int:
        return int(self.conn.shape[0])

    def message(self, i: int) -> bytes:
        """The serialised bytes of message ``i``."""
        a = int(self.start[i])
        return self.buf[a:a + int(self.size[i])].tobytes()


@dataclass(frozen=True)
class ImuBlock:
    """Decoded fields of a batch of Imu messages.

    Attributes
    ----------
    ok : ndarray of bool, shape (m,)
        The message has the fixed layout (the other fields are 0 where not).
    header_ns : ndarray of int64, shape (m,)
        ``header.stamp`` in ns.
    frame : ndarray of int, shape (m,)
        Index of the message's ``frame_id`` in :attr:`frames`.
    frames : list of bytes
        The distinct ``frame_id`` values (ROS 2: without the NUL).
    values : ndarray, shape (m, 5)
        Orientation ``x y z w`` and ``orientation_covariance[0]``.
    """

    ok: np.ndarray
    header_ns: np.ndarray
    frame: np.ndarray
    frames: list
    values: np.ndarray


def gather(buf: np.ndarray, at: np.ndarray, width: int) -> np.ndarray:
    """Bytes ``buf[at[i]:at[i] + width]`` of every ``i``; shape (len(at), width), uint8.

    Rows of a sliding-window view of ``buf`` (one copy of ``width`` bytes a row); an offset
    past the end raises IndexError.
    """
    at = np.asarray(at, dtype=np.int64)
    if at.size and 0 < width <= buf.shape[0] and int(at.min()) >= 0:
        return np.lib.stride_tricks.sliding_window_view(buf, width)[at]
    return buf[at[:, None] + np.arange(width)]


def read_u32(buf: np.ndarray, at: np.ndarray, signed: bool = False) -> np.ndarray:
    """Little-endian 32-bit integers at byte offsets ``at``; shape (len(at),), int64."""
    return gather(buf, at, 4).view("<i4" if signed else "<u4")[:, 0].astype(np.int64)


def decode_imu(buf: np.ndarray, start: np.ndarray, size: np.ndarray, ros2: bool) -> ImuBlock:
    """Decode Imu messages of the fixed layout (module docstring) from their bytes.

    Parameters
    ----------
    buf : ndarray of uint8, shape (nbytes,)
    start, size : ndarray of int, shape (m,)
        Each message's place in ``buf``.
    ros2 : bool
        CDR (ROS 2) rather than ROS 1 serialisation.

    Returns
    -------
    ImuBlock
    """
    start, size = np.asarray(start, dtype=np.int64), np.asarray(size, dtype=np.int64)
    m = start.shape[0]
    ok = size >= 16 + IMU_TAIL
    idx = np.flatnonzero(ok)
    head = np.ascontiguousarray(gather(buf, start[idx], 16))  # encapsulation or seq, sec, nsec, length
    words = head[:, 4:].copy().view("<u4").astype(np.int64)
    n = np.zeros(m, dtype=np.int64)
    n[idx] = words[:, 2]
    tail_at = 4 + ((12 + n + 7) & ~7) if ros2 else 16 + n
    good = tail_at[idx] + IMU_TAIL == size[idx]
    if ros2:  # little-endian plain CDR
        good &= (head[:, 0] == 0) & (head[:, 1] == 1)
    ok[idx] = good
    sec = head[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64) if ros2 else words[:, 0]
    header_ns = np.zeros(m, dtype=np.int64)
    header_ns[idx] = sec * 1_000_000_000 + words[:, 1]
    header_ns[~ok] = 0
    values = np.zeros((m, 5))
    idx = np.flatnonzero(ok)
    values[idx] = gather(buf, start[idx] + tail_at[idx], 40).view("<f8")
    frame, frames = _frame_ids(buf, start, n, ok, ros2)
    return ImuBlock(ok=ok, header_ns=header_ns, frame=frame, frames=frames, values=values)


def _frame_ids(buf: np.ndarray, start: np.ndarray, n: np.ndarray, ok: np.ndarray,
               ros2: bool) -> tuple[np.ndarray, list]:
    """Each message's ``frame_id`` as an index into the list of distinct ones."""
    frame = np.zeros(start.shape[0], dtype=np.int64)
    frames: list[bytes] = []
    codes: dict[bytes, int] = {}
    for length in np.unique(n[ok]).tolist():
        idx = np.flatnonzero(ok & (n == length))
        if length == 0:
            values, inverse = [b""], np.zeros(idx.size, dtype=np.int64)
        else:
            raw = np.ascontiguousarray(gather(buf, start[idx] + 16, length))
            if np.array_equal(raw, np.broadcast_to(raw[0], raw.shape)):  # one frame_id (a topic's usual case)
                values, inverse = [raw[0].tobytes()], np.zeros(idx.size, dtype=np.int64)
            else:
                uniq, inverse = np.unique(raw.view(f"V{length}")[:, 0], return_inverse=True)
                values = [u.tobytes() for u in uniq]
        local = []
        for v in values:
            v = v.rstrip(b"\x00") if ros2 else v
            local.append(codes.setdefault(v, len(codes)))
            if local[-1] == len(frames):
                frames.append(v)
        frame[idx] = np.asarray(local, dtype=np.int64)[inverse.ravel()]
    return frame, frames


# ----------------------------------------------------------------------------- raw bytes


def raw_batches(reader, conns: list, batch: int = BATCH) -> Iterator[RawBatch]:
    """The raw messages of ``conns`` in the order ``reader.messages(connections=conns)`` gives them.

    Parameters
    ----------
    reader : gesturecli.ingest.bagreader.OneBag
        Open reader of one bag.
    conns : list of rosbags connections
    batch : int
        Messages per batch.

    Yields
    ------
    RawBatch
    """
    owners = {id(c.owner) for c in conns}
    bag = conns[0].owner if conns else None
    if len(owners) == 1 and _is_ros1_reader(bag):
        yield from _ros1_batches(bag, conns, batch)
        return
    storages = _sqlite_storages(bag) if len(owners) == 1 else None
    if storages is not None:
        yield from _sqlite_batches(storages, conns, batch)
        return
    index = {id(c): k for k, c in enumerate(conns)}
    ids: list[int] = []
    recs: list[int] = []
    raws: list[bytes] = []
    for conn, rec_ns, raw in reader.messages(connections=conns):
        ids.append(index[id(conn)])
        recs.append(rec_ns)
        raws.append(raw)
        if len(raws) == batch:
            yield _pack(ids, recs, raws)
            ids, recs, raws = [], [], []
    if raws:
        yield _pack(ids, recs, raws)


def _pack(ids: list, recs: list, raws: list) -> RawBatch:
    size = np.fromiter(map(len, raws), dtype=np.int64, count=len(raws))
    start = np.zeros_like(size)
    np.cumsum(size[:-1], out=start[1:])
    return RawBatch(conn=np.asarray(ids, dtype=np.int64), rec_ns=np.asarray(recs, dtype=np.int64),
                    buf=np.frombuffer(b"".join(raws), dtype=np.uint8), start=start, size=size)


def _sqlite_storages(owner) -> list | None:
    """The sqlite3 storages of a ROS 2 bag read by ``rosbags`` (None: other storage or compressed messages)."""
    from rosbags.rosbag2.reader import DirectoryReader
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    if isinstance(owner, Sqlite3Reader):
        storages = [owner]
    elif isinstance(owner, DirectoryReader) and owner.metadata.compression_mode != "message":
        storages = list(owner.storages)
    else:
        return None
    ok = all(isinstance(st, Sqlite3Reader) and st.dbconn is not None for st in storages)
    return storages if ok else None


def _storage_ids(storage, conn) -> list[int]:
    """Topic ids in one sqlite3 storage of a connection, matched as ``rosbags`` matches them."""
    if conn.owner is storage:
        return [conn.id]
    return [x.id for x in storage.connections
            if x.topic == conn.topic and x.msgtype == conn.msgtype and x.ext == conn.ext
            and (not x.digest or not conn.digest or x.digest == conn.digest)]


def _sqlite_batches(storages: list, conns: list, batch: int) -> Iterator[RawBatch]:
    """Batches from one ``SELECT topic_id, timestamp, data`` per storage file (sqlite3 ROS 2 bags).

    Storage files are read one after the other, messages in ``timestamp``
    order, as ``rosbags`` reads them (without its per-message generators).
    """
    from itertools import islice

    for storage in storages:
        which = {i: k for k, conn in enumerate(conns) for i in _storage_ids(storage, conn)}
        if not which:
            continue
        rows = storage.dbconn.execute(
            f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({','.join('?' * len(which))}) "
            "ORDER BY timestamp", list(which))
        while part := list(islice(rows, batch)):
            ids, recs, raws = zip(*part)
            yield _pack([which[i] for i in ids], recs, raws)


def _is_ros1_reader(bag) -> bool:
    from rosbags.rosbag1 import Reader

    return isinstance(bag, Reader) and bag.bio is not None


def _ros1_batches(bag, conns: list, batch: int) -> Iterator[RawBatch]:
    """Batches read from a ``rosbags`` ROS 1 reader's index and chunks.

    The order is that of ``Reader.messages``: the connections' sorted index
    entries ``(time, chunk, offset)`` merged. Each batch reads and
    decompresses the chunks it touches once.
    """
    counts = [len(bag.indexes[c.id]) for c in conns]
    ends = np.cumsum([0, *counts])
    entries = np.empty((int(ends[-1]), 3), dtype=np.int64)  # 24 bytes a message, filled in place
    for k, c in enumerate(conns):
        entries[ends[k]:ends[k + 1]] = np.fromiter(chain.from_iterable(bag.indexes[c.id]), dtype=np.int64,
                                                   count=3 * counts[k]).reshape(-1, 3)
    which = np.repeat(np.arange(len(conns), dtype=np.int32), counts)
    order = np.lexsort((entries[:, 2], entries[:, 1], entries[:, 0]))
    ids = np.asarray([c.id for c in conns], dtype=np.int64)
    cache: dict[int, bytes] = {}
    for a in range(0, order.size, batch):
        sel = order[a:a + batch]
        time, chunk_pos, offset = entries[sel, 0], entries[sel, 1], entries[sel, 2]
        buf, base = _chunks_bytes(bag, chunk_pos, cache)
        start, size = _ros1_records(buf, base + offset, ids[which[sel]], time)
        yield RawBatch(conn=which[sel], rec_ns=time, buf=buf, start=start, size=size)


def _chunks_bytes(bag, chunk_pos: np.ndarray, cache: dict) -> tuple[np.ndarray, np.ndarray]:
    """The decompressed chunks at ``chunk_pos`` one after the other, and each entry's chunk start.

    ``cache`` holds the previous batch's chunks (a chunk often spans two
    batches) and is replaced by this batch's.
    """
    uniq, inverse = np.unique(chunk_pos, return_inverse=True)
    datas, bases, total = [], [], 0
    kept = {}
    for pos in uniq.tolist():
        data = cache.get(pos)
        if data is None:
            chunk = bag.chunks[pos]
            bag.bio.seek(chunk.datapos)
            raw = bag.bio.read(chunk.datasize)
            if len(raw) != chunk.datasize:
                raise ValueError(f"chunk at byte {pos} is cut short")
            data = chunk.decompressor(raw)
        kept[pos] = data
        datas.append(data)
        bases.append(total)
        total += len(data)
    cache.clear()
    cache.update(kept)
    buf = np.frombuffer(b"".join(datas), dtype=np.uint8)
    return buf, np.asarray(bases, dtype=np.int64)[inverse.ravel()]


def _ros1_records(buf: np.ndarray, at: np.ndarray, conn_ids: np.ndarray,
                  time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the message data of the records at ``at`` are in ``buf``: (start, size).

    Records whose header is the common ``op conn time`` layout are checked
    with numpy (op is message data, conn and time as in the index); any
    other record is read as ``rosbags`` does (connection records skipped).
    """
    start = np.zeros(at.shape[0], dtype=np.int64)
    size = np.zeros(at.shape[0], dtype=np.int64)
    if not at.size:
        return start, size
    if int(at.max()) + 4 > buf.size:
        raise ValueError("index entry past the end of its chunk")
    hlen = read_u32(buf, at)
    fast = np.zeros(at.shape[0], dtype=bool)
    for length in np.unique(hlen).tolist():
        idx = np.flatnonzero(hlen == length)
        layout = _header_layout(buf, int(at[idx[0]]) + 4, length)
        if layout is not None and int(at[idx].max()) + 8 + length <= buf.size:
            fast[idx] = _check_headers(buf, at[idx] + 4, length, layout, conn_ids[idx], time[idx])
    idx = np.flatnonzero(fast)
    data_at = at[idx] + 8 + hlen[idx]
    start[idx], size[idx] = data_at, read_u32(buf, data_at - 4)
    for i in np.flatnonzero(~fast).tolist():
        start[i], size[i] = _record_slow(buf, int(at[i]), int(conn_ids[i]), int(time[i]))
    if np.any(start + size > buf.size):
        raise ValueError("message data past the end of its chunk")
    return start, size


def _header_layout(buf: np.ndarray, at: int, length: int) -> dict | None:
    """Field name -> (value offset, value length) of the record header at ``at``, or None."""
    fields, pos, end = {}, at, at + length
    if end > buf.size:
        return None
    while pos + 4 <= end:
        flen = int(np.frombuffer(buf[pos:pos + 4].tobytes(), "<u4")[0])
        body = buf[pos + 4:pos + 4 + flen].tobytes()
        name, eq, _ = body.partition(b"=")
        if not eq or pos + 4 + flen > end:
            return None
        fields[name] = (pos + 4 + len(name) + 1 - at, flen - len(name) - 1)
        pos += 4 + flen
    wanted = {b"op": 1, b"conn": 4, b"time": 8}
    if pos != end or set(fields) != set(wanted) or any(fields[k][1] != v for k, v in wanted.items()):
        return None
    fields[b"mask"] = buf[at:end].copy()
    return fields


def _check_headers(buf, at, length, layout, conn_ids, time) -> np.ndarray:
    """Whether each header at ``at`` has ``layout``'s field names and sizes, op 2, its conn and time."""
    rows = gather(buf, at, length)
    structure = np.ones(length, dtype=bool)
    for key in (b"op", b"conn", b"time"):
        off, n = layout[key]
        structure[off:off + n] = False
    good = np.all(rows[:, structure] == layout[b"mask"][structure], axis=1)
    op, conn, stamp = layout[b"op"][0], layout[b"conn"][0], layout[b"time"][0]
    good &= rows[:, op] == _MSGDATA
    good &= np.ascontiguousarray(rows[:, conn:conn + 4]).view("<u4")[:, 0] == conn_ids
    sec_nsec = np.ascontiguousarray(rows[:, stamp:stamp + 8]).view("<u4").astype(np.int64)
    return good & (sec_nsec[:, 0] * 1_000_000_000 + sec_nsec[:, 1] == time)


def _record_slow(buf: np.ndarray, at: int, conn_id: int, time: int) -> tuple[int, int]:
    """(start, size) of the message data of the record at ``at``, read as ``rosbags`` does."""
    from io import BytesIO

    from rosbags.rosbag1.reader import Header, ReaderError, RecordType, read_uint32

    chunk = BytesIO(buf.data)
    chunk.seek(at)
    while True:
        header = Header.read(chunk)
        op = header.get_uint8("op")
        if op != RecordType.CONNECTION:
            break
        chunk.seek(read_uint32(chunk), 1)
    if op != RecordType.MSGDATA:
        raise ReaderError("Expected to find message data.")
    if header.get_uint32("conn") != conn_id or header.get_time("time") != time:
        raise ReaderError("message record does not match the bag's index")
    size = read_uint32(chunk)
    return chunk.tell(), size
