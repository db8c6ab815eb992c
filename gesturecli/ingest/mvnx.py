"""Xsens MVN ``.mvnx`` files (XML, versions 3 and 4): segment orientations per frame.

The file lists the segments (``<segment label="T8" id="5">``) and then the
frames; each frame of type ``normal`` has an ``<orientation>`` element with
4 numbers per segment, scalar first (w x y z), segment to global, and a
``time`` attribute in milliseconds. Calibration frames (``npose``,
``tpose``, ``identity``, ...) are not part of the recording; their segment
orientations are kept in each stream's ``info["poses"]`` (for
``--calibration tpose``/``npose``). MVN's segment orientations are already
calibrated (segment frames, not sensor frames), so the default calibration
of an MVNX file is the file's own frames. The file is parsed incrementally
(``xml.etree.ElementTree.iterparse``) and each frame is dropped once read,
so memory holds only the selected segments' numbers.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gesturecli.errors import InputError
from gesturecli.fileio import check_input
from gesturecli.ingest.streams import GrowingArray, OrientationStream

SUPPORTED_VERSIONS = ("3", "4")


def looks_like_mvnx(head: bytes) -> bool:
    """Whether the first bytes of a file look like an MVNX document."""
    return b"<mvnx" in head[:4096]


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def read_mvnx(path: str | Path, *, select: Callable[[str], bool] | None = None) -> list[OrientationStream]:
    """Read the segment orientations of the ``normal`` frames of an MVNX file.

    Parameters
    ----------
    path : str or Path
    select : callable, optional
        ``select(label) -> bool`` chooses the segments kept (default all).

    Returns
    -------
    list of OrientationStream
        One per selected segment, named by its label, time in seconds from
        the frames' ``time`` attribute, ``place`` the frame index; ``info``
        has the MVNX version, frame rate and the number of skipped frames.

    Raises
    ------
    InputError
        Not MVNX, an unsupported version, an XML error (truncated or corrupt
        file; naming the line and column), a frame with the wrong number of
        orientation values, or no ``normal`` frame.
    """
    import xml.etree.ElementTree as ET

    path = Path(path)
    check_input(path, what="")
    labels: list[str] = []
    keep_idx: np.ndarray | None = None
    version = ""
    frame_rate = float("nan")
    skipped: dict[str, int] = {}
    poses: dict[str, np.ndarray] = {}
    times = GrowingArray(1)
    frames_idx = GrowingArray(1, dtype=np.int64)
    quats: GrowingArray | None = None
    parents: list = []
    in_segments = False
    n_frames = 0
    try:
        for event, elem in ET.iterparse(str(path), events=("start", "end")):
            tag = _local(elem.tag)
            if event == "start":
                parents.append(elem)
                if tag == "mvnx" and len(parents) == 1:
                    version = elem.get("version", "")
                elif len(parents) == 1:
                    raise InputError(f"{path} is XML but not MVNX (root element <{tag}>)")
                elif tag == "subject":
                    try:
                        frame_rate = float(elem.get("frameRate", "nan"))
                    except ValueError:
                        frame_rate = float("nan")
                elif tag == "segments" and not labels:
                    in_segments = True
                elif tag == "segment" and in_segments:
                    labels.append(elem.get("label", f"segment{len(labels) + 1}"))
                continue
            parents.pop()
            if tag == "segments":
                in_segments = False
            elif tag == "frame":
                kind = elem.get("type", "normal")
                if kind != "normal":
                    skipped[kind] = skipped.get(kind, 0) + 1
                    pose = _pose(elem, len(labels))
                    if pose is not None:
                        poses.setdefault(kind, pose)
                else:
                    if keep_idx is None:
                        keep_idx = _selection(labels, select, path)
                        quats = GrowingArray(4 * len(keep_idx))
                    _read_frame(elem, labels, keep_idx, quats, times, frames_idx, n_frames, path)
                    n_frames += 1
                if parents:
                    parents[-1].remove(elem)  # drop the frame once read: memory stays flat
                elem.clear()
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise InputError(f"{path}, line {line}, column {col}: XML error ({_reason(exc)}); "
                         "the file is truncated or corrupt") from None
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not version and not labels:
        raise InputError(f"{path} is not an MVNX file (no <mvnx> element)")
    if version not in SUPPORTED_VERSIONS:
        warnings.warn(f"{path}: MVNX version {version or '?'}, read as version 4 "
                      f"(supported: {', '.join(SUPPORTED_VERSIONS)})", stacklevel=2)
    if n_frames == 0 or quats is None:
        other = f" (only {', '.join(f'{v} {k}' for k, v in skipped.items())} frames)" if skipped else ""
        raise InputError(f"{path}: no 'normal' frame with segment orientations{other}")
    q = quats.array().reshape(n_frames, len(keep_idx), 4)
    t = times.array()[:, 0]
    place = frames_idx.array()[:, 0]
    time_source = "time attribute (ms)"
    if np.isfinite(frame_rate) and frame_rate > 0 and np.all(np.diff(place) > 0):
        t = place / frame_rate  # the ms attribute is rounded to whole milliseconds
        time_source = f"frame index at {frame_rate:g} Hz"
    info = {"reader": "mvnx", "mvnx_version": version, "frame_rate_hz": frame_rate,
            "frames": n_frames, "time_source": time_source,
            "skipped_frames": ",".join(f"{k}:{v}" for k, v in skipped.items())}
    return [
        OrientationStream(name=labels[i], time=t, quat=q[:, k][:, [1, 2, 3, 0]], source=str(path),
                          place=place, place_label="frame",
                          info={**info, "poses": {kind: v[i][[1, 2, 3, 0]] for kind, v in poses.items()}})
        for k, i in enumerate(keep_idx)
    ]


def _pose(elem, n_segments: int) -> np.ndarray | None:
    """The (n_segments, 4) w x y z orientations of a calibration frame, or None if unreadable."""
    orient = next((c for c in elem if _local(c.tag) == "orientation"), None)
    try:
        values = np.array((orient.text or "").split(), dtype=float) if orient is not None else np.empty(0)
    except ValueError:
        return None
    if n_segments == 0 or values.size != 4 * n_segments or not np.all(np.isfinite(values)):
        return None
    return values.reshape(n_segments, 4)


def segment_labels(path: str | Path) -> list[str]:
    """The segment labels declared by an MVNX file (reads only up to the segment list)."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    check_input(path, what="")
    labels: list[str] = []
    try:
        for event, elem in ET.iterparse(str(path), events=("start", "end")):
            tag = _local(elem.tag)
            if event == "start" and tag == "segment":
                labels.append(elem.get("label", f"segment{len(labels) + 1}"))
            elif event == "end" and tag == "segments":
                break
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise InputError(f"{path}, line {line}, column {col}: XML error ({_reason(exc)})") from None
    return labels


def _reason(exc) -> str:
    return str(exc).split(":")[0]


def _selection(labels: list[str], select, path: Path) -> np.ndarray:
    if not labels:
        raise InputError(f"{path}: frames come before any <segments> list")
    idx = [i for i, lab in enumerate(labels) if select is None or select(lab)]
    if not idx:
        raise InputError(f"{path}: none of its segments ({', '.join(labels)}) is used")
    return np.asarray(idx, dtype=int)


def _read_frame(elem, labels, keep_idx, quats, times, frames_idx, n, path) -> None:
    index = elem.get("index", str(n))
    orient = next((c for c in elem if _local(c.tag) == "orientation"), None)
    if orient is None or not (orient.text or "").strip():
        raise InputError(f"{path}: frame {index} has no <orientation>")
    try:
        values = np.array(orient.text.split(), dtype=float)
    except ValueError:
        raise InputError(f"{path}: frame {index}: <orientation> holds text that is not numbers") from None
    if values.size != 4 * len(labels):
        raise InputError(f"{path}: frame {index}: {values.size} orientation values for "
                         f"{len(labels)} segments (expected {4 * len(labels)})")
    values = values.reshape(len(labels), 4)[keep_idx].ravel()
    time = elem.get("time")
    try:
        t = float(time) / 1000.0 if time is not None else float(elem.get("ms")) / 1000.0
    except (TypeError, ValueError):
        raise InputError(f"{path}: frame {index} has no valid time attribute") from None
    quats.append(values)
    times.append([t])
    try:
        frames_idx.append([int(index)])
    except ValueError:
        frames_idx.append([n])
