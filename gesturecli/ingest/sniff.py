"""What each format's files look like: the built-in readers' sniffers (:mod:`.registry`'s ``sniff``).

Recognising a file takes its path or its first bytes (:class:`~.registry.Probe`) and nothing of its
reader, so that :func:`~.registry.detect` imports only the module of the reader it picks: an MT
Manager export is recognised without importing the bag, MVNX, BVH, DOT, Motive and APDM readers.
Standard library only.
"""

from __future__ import annotations

from pathlib import Path


def is_rosbag(path: Path) -> bool:
    """Whether a path is a ROS 1 bag file or a ROS 2 bag (folder with metadata.yaml, .db3, .mcap)."""
    if path.is_dir():
        return (path / "metadata.yaml").exists()
    if path.suffix in (".db3", ".mcap"):
        return True
    try:
        with open(path, "rb") as fh:
            return fh.read(13) == b"#ROSBAG V2.0\n"
    except OSError:
        return False


def looks_like_mvnx(head: bytes) -> bool:
    """Whether the first bytes of a file look like an MVNX document."""
    return b"<mvnx" in head[:4096]


def looks_like_bvh(head: bytes) -> bool:
    """Whether a file starts with ``HIERARCHY``."""
    return head.lstrip().upper().startswith(b"HIERARCHY")


def looks_like_xsensdot(head: str) -> bool:
    """Whether a file's first bytes are an Xsens DOT export."""
    first = head.lstrip("\ufeff").split("\n", 1)[0]
    return ("DeviceTag:" in first or first.strip().lower() == "sep=,") and (
        "SampleTimeFine" in head or "PacketCounter" in head)


def looks_like_motive(head: str) -> bool:
    """Whether a file's first bytes are a Motive CSV export (``Format Version,...``)."""
    return head.lstrip("\ufeff").startswith("Format Version,")


def looks_like_apdm(head: str) -> bool:
    """Whether a file starts with APDM's ``Format=N`` row."""
    return head.lstrip("\ufeff").startswith("Format=")


def looks_like_mtmanager(head: str) -> bool:
    """Whether the first lines of a text file look like an MT Manager export."""
    lines = [ln for ln in head.splitlines() if ln.strip()]
    if not lines:
        return False
    if lines[0].startswith("//"):
        return True
    header = next((ln for ln in lines if not ln.startswith("//")), "")
    return "PacketCounter" in header or "Quat_q0" in header or "Mat[1][1]" in header
