"""``sensor_msgs/JointState`` messages decoded in bulk, against a template message of their connection.

A JointState message is a header (stamp, ``frame_id``), the joint names and
three float64 sequences (position, velocity, effort). A robot's driver
publishes the same names in every message, so the messages of a connection
usually differ from its first one only in the stamp (and the ROS 1 ``seq``)
and the float values: :func:`joint_state_layout` finds where those are in
the first message, and :func:`decode_joint_states` reads a batch of messages
that have the same bytes everywhere else with a few numpy operations.

* ROS 1: ``seq sec nsec`` (uint32), ``frame_id`` (uint32 length, bytes), the
  names (uint32 count, each a uint32 length and bytes), then each float64
  sequence as a uint32 count and the values, little-endian, unaligned.
* ROS 2 CDR: a 4-byte encapsulation header (``00 01``: little-endian CDR),
  ``sec`` (int32), ``nanosec`` (uint32), then the same fields, each uint32
  aligned on 4 bytes and the values of a non-empty float64 sequence on 8,
  from the end of the encapsulation header; strings count their NUL.

The reader (:mod:`.rosbag`) checks the layout against ``rosbags``'
deserialisation of that first message, and deserialises with ``rosbags``
every message that does not match it (other names, sizes or layouts).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from gesturecli.ingest.imuraw import gather, read_u32


@dataclass(frozen=True)
class JointLayout:
    """Where the varying fields of a connection's JointState messages are.

    Attributes
    ----------
    template : ndarray of uint8, shape (size,)
        The serialised bytes of the connection's first message.
    fixed : ndarray of bool, shape (size,)
        Bytes every message of this layout has as the template (all but the
        stamp, the ROS 1 ``seq`` and the float64 values).
    stamp_at : int
        Offset of ``sec`` (``nanosec`` follows it).
    signed_sec : bool
        ``sec`` is an int32 (ROS 2), not a uint32 (ROS 1).
    position_at : int
        Offset of the first position value.
    names : int
        Number of joint names.
    positions : int
        Number of position values.
    """

    template: np.ndarray
    fixed: np.ndarray
    stamp_at: int
    signed_sec: bool
    position_at: int
    names: int
    positions: int

    @property
    def size(self) -> int:
        """Bytes of a message of this layout."""
        return int(self.template.shape[0])


def joint_state_layout(raw: bytes, ros2: bool) -> JointLayout | None:
    """The layout of one serialised JointState message (module docstring), or None.

    None when the bytes do not parse as a JointState message of that
    serialisation ending exactly at their end (big-endian CDR, extra fields,
    a cut message).
    """
    if ros2 and (len(raw) < 16 or raw[0] != 0 or raw[1] != 1):
        return None
    base = 4 if ros2 else 0

    def align(pos: int, n: int) -> int:
        return base + (pos - base + n - 1) // n * n if ros2 else pos

    try:
        pos = 16 + struct.unpack_from("<I", raw, 12)[0]  # after frame_id
        pos = align(pos, 4)
        names = struct.unpack_from("<I", raw, pos)[0]
        pos += 4
        if names > len(raw):
            return None
        for _ in range(names):
            pos = align(pos, 4)
            pos += 4 + struct.unpack_from("<I", raw, pos)[0]
        varying = [(4, 12)] if ros2 else [(0, 12)]  # stamp; ROS 1: seq too
        values = []
        for _ in range(3):  # position, velocity, effort
            pos = align(pos, 4)
            n = struct.unpack_from("<I", raw, pos)[0]
            pos += 4
            if n:
                pos = align(pos, 8)
            values.append((pos, n))
            varying.append((pos, pos + 8 * n))
            pos += 8 * n
    except struct.error:
        return None
    if pos != len(raw):
        return None
    fixed = np.ones(len(raw), dtype=bool)
    for a, b in varying:
        fixed[a:b] = False
    return JointLayout(template=np.frombuffer(raw, dtype=np.uint8), fixed=fixed, stamp_at=4, signed_sec=ros2,
                       position_at=values[0][0], names=names, positions=values[0][1])


def decode_joint_states(buf: np.ndarray, start: np.ndarray, size: np.ndarray,
                        layout: JointLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode the messages of a batch that have ``layout``.

    Parameters
    ----------
    buf, start, size : ndarray
        The batch's bytes and each message's place, as for :func:`.imuraw.decode_imu`.
    layout : JointLayout

    Returns
    -------
    ok : ndarray of bool, shape (m,)
        The message has the template's size and fixed bytes.
    header_ns : ndarray of int64, shape (m,)
        ``header.stamp`` in ns (0 where not ``ok``).
    position : ndarray, shape (m, layout.positions)
        The positions (0 where not ``ok``).
    """
    start, size = np.asarray(start, dtype=np.int64), np.asarray(size, dtype=np.int64)
    m = start.shape[0]
    ok = size == layout.size
    idx = np.flatnonzero(ok)
    rows = gather(buf, start[idx], layout.size)
    ok[idx] = np.all(rows[:, layout.fixed] == layout.template[layout.fixed], axis=1)
    good = ok[idx]
    rows = rows[good]
    idx = idx[good]
    at = start[idx] + layout.stamp_at
    header_ns = np.zeros(m, dtype=np.int64)
    header_ns[idx] = read_u32(buf, at, signed=layout.signed_sec) * 1_000_000_000 + read_u32(buf, at + 4)
    position = np.zeros((m, layout.positions))
    p = layout.position_at
    position[idx] = np.ascontiguousarray(rows[:, p:p + 8 * layout.positions]).view("<f8")
    return ok, header_ns, position
