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
from gesturecli.ingest.streams import OrientationStream

SUPPORTED_VERSIONS = ("3", "4")
#: MVN's limb segments, each with the segment at its far end (a segment's origin is its proximal joint).
LIMB_ENDS = {f"{side}{a}": f"{side}{b}" for side in ("Left", "Right")
             for a, b in (("UpperArm", "ForeArm"), ("ForeArm", "Hand"), ("UpperLeg", "LowerLeg"), ("LowerLeg", "Foot"))}


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def read_mvnx(path: str | Path, *, select: Callable[[str], bool] | None = None,
              capacity: int | None = None) -> list[OrientationStream]:
    """Read the segment orientations of the ``normal`` frames of an MVNX file.

    Frames are stored a block at a time as they are parsed; with ``capacity``
    each segment's stream is decimated while read, as
    :func:`~.decimation.bound_stream` decimates it read whole.

    Parameters
    ----------
    path : str or Path
    select : callable, optional
        ``select(label) -> bool`` chooses the segments kept (default all).
    capacity : int, optional
        Frames kept per segment (bounded decimation, ``--steps`` > 0); default all.

    Returns
    -------
    list of OrientationStream
        One per selected segment, named by its label, time in seconds from
        the frame index over the frame rate (the frames' ``time`` attribute
        when there is no rate or the indices do not increase), ``place`` the
        frame index; ``info`` has the MVNX version, frame rate and the number
        of skipped frames, and ``native`` when decimated.

    Raises
    ------
    InputError
        Not MVNX, an unsupported version, an XML error (truncated or corrupt
        file; naming the line and column), a frame with the wrong number of
        orientation values, or no ``normal`` frame.
    """
    from gesturecli.ingest.decimation import read_streamed

    path = Path(path)
    check_input(path, what="")
    if capacity is None:
        return _parse(_MvnxState(path, select))
    return read_streamed(lambda: _parse(_MvnxState(path, select, capacity)),
                         lambda: _parse(_MvnxState(path, select)))


def _parse(state: _MvnxState) -> list[OrientationStream]:
    """Feed the ``iterparse`` events of the file to ``state``; its streams."""
    import xml.etree.ElementTree as ET

    path = state.path
    try:
        for event, elem in ET.iterparse(str(path), events=("start", "end")):
            if event == "start":
                state.start(elem)
            else:
                state.end(elem)
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise InputError(f"{path}, line {line}, column {col}: XML error ({_reason(exc)}); "
                         "the file is truncated or corrupt") from exc
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc
    return state.streams()


class _MvnxState:
    """What :func:`read_mvnx` has read so far; fed the ``iterparse`` events.

    Without ``capacity`` the frames' ``time`` attributes are kept and the
    clock chosen once every frame is read; with it the streams are decimated
    while read, on the frame-index clock when the file has a frame rate
    (frame indices that do not increase raise :class:`~.decimation.WholeRead`).
    """

    #: Frames parsed before they are stored as one block.
    BLOCK = 1024

    def __init__(self, path: Path, select: Callable[[str], bool] | None, capacity: int | None = None) -> None:
        self.path, self.select, self.capacity = path, select, capacity
        self.labels: list[str] = []
        self.keep_idx: np.ndarray | None = None
        self.version = ""
        self.frame_rate = float("nan")
        self.skipped: dict[str, int] = {}
        self.poses: dict[str, np.ndarray] = {}
        self.sinks = None  # StreamSinks, once the first normal frame is read
        self._block: list[tuple[np.ndarray, float, int]] = []
        self._last_index: int | None = None
        self.parents: list = []
        self.in_segments = False
        self.n_frames = 0
        self.bones: dict[str, np.ndarray] = {}

    def start(self, elem) -> None:
        """An opening tag: the root's version, the frame rate, the segment labels."""
        tag = _local(elem.tag)
        self.parents.append(elem)
        if tag == "mvnx" and len(self.parents) == 1:
            self.version = elem.get("version", "")
        elif len(self.parents) == 1:
            raise InputError(f"{self.path} is XML but not MVNX (root element <{tag}>)")
        elif tag == "subject":
            try:
                self.frame_rate = float(elem.get("frameRate", "nan"))
            except ValueError:
                self.frame_rate = float("nan")
        elif tag == "segments" and not self.labels:
            self.in_segments = True
        elif tag == "segment" and self.in_segments:
            self.labels.append(elem.get("label", f"segment{len(self.labels) + 1}"))

    def end(self, elem) -> None:
        """A closing tag: a frame is read (calibration frames kept aside), then dropped."""
        tag = _local(elem.tag)
        self.parents.pop()
        if tag == "segments":
            self.in_segments = False
        elif tag == "frame":
            kind = elem.get("type", "normal")
            if kind != "normal":
                self.skipped[kind] = self.skipped.get(kind, 0) + 1
                pose = _pose(elem, len(self.labels))
                if pose is not None:
                    self.poses.setdefault(kind, pose)
            else:
                if self.keep_idx is None:
                    self._first_frame()
                    self.bones = limb_bones(elem, self.labels)
                self._block.append(_read_frame(elem, self.labels, self.keep_idx, self.n_frames, self.path))
                self.n_frames += 1
                if len(self._block) >= self.BLOCK:
                    self._flush()
            if self.parents:
                self.parents[-1].remove(elem)  # drop the frame once read: memory stays flat
            elem.clear()

    def _first_frame(self) -> None:
        from gesturecli.ingest.decimation import StreamSinks

        self.keep_idx = _selection(self.labels, self.select, self.path)
        self.index_clock = self.capacity is not None and self._has_rate()
        self.sinks = StreamSinks(len(self.keep_idx), self.capacity)

    def _has_rate(self) -> bool:
        return bool(np.isfinite(self.frame_rate) and self.frame_rate > 0)

    def _flush(self) -> None:
        """Store the frames parsed: quaternions ``x y z w`` of each segment, times, frame indices."""
        from gesturecli.ingest.decimation import WholeRead

        if not self._block:
            return
        values = np.stack([b[0] for b in self._block]).reshape(len(self._block), -1, 4)
        place = np.array([b[2] for b in self._block], dtype=np.int64)
        time = np.array([b[1] for b in self._block])
        self._block = []
        if self.index_clock:
            steps = np.diff(place, prepend=place[0] - 1 if self._last_index is None else self._last_index)
            if np.any(steps <= 0):
                raise WholeRead
            self._last_index, time = int(place[-1]), place / self.frame_rate
        self.sinks.extend(time, [values[:, k][:, [1, 2, 3, 0]] for k in range(values.shape[1])], place)

    def streams(self) -> list[OrientationStream]:
        """One stream per selected segment, after the file-level checks."""
        path, skipped = self.path, self.skipped
        if not self.version and not self.labels:
            raise InputError(f"{path} is not an MVNX file (no <mvnx> element)")
        if self.version not in SUPPORTED_VERSIONS:
            warnings.warn(f"{path}: MVNX version {self.version or '?'}, read as version 4 "
                          f"(supported: {', '.join(SUPPORTED_VERSIONS)})", stacklevel=3)
        if self.n_frames == 0 or self.sinks is None:
            other = f" (only {', '.join(f'{v} {k}' for k, v in skipped.items())} frames)" if skipped else ""
            raise InputError(f"{path}: no 'normal' frame with segment orientations{other}")
        self._flush()
        results = self.sinks.results()
        time_source = "time attribute (ms)"
        index_clock = self.index_clock
        if not index_clock and self.capacity is None and self._has_rate():
            index_clock = bool(np.all(np.diff(results[0][2]) > 0))
            if index_clock:  # the ms attribute is rounded to whole milliseconds
                t = results[0][2] / self.frame_rate
                results = [(t, q, place, native) for _, q, place, native in results]
        if index_clock:
            time_source = f"frame index at {self.frame_rate:g} Hz"
        info = {"reader": "mvnx", "mvnx_version": self.version, "frame_rate_hz": self.frame_rate,
                "frames": self.n_frames, "time_source": time_source,
                "skipped_frames": ",".join(f"{k}:{v}" for k, v in skipped.items())}
        return [
            OrientationStream(name=self.labels[i], time=t, quat=q, source=str(path), place=place, place_label="frame",
                              info={**info, "poses": {kind: v[i][[1, 2, 3, 0]] for kind, v in self.poses.items()},
                                    **({"bone": self.bones[self.labels[i]]} if self.labels[i] in self.bones else {}),
                                    **({"native": native} if native is not None else {})})
            for (k, i), (t, q, place, native) in zip(enumerate(self.keep_idx), results)
        ]


def limb_bones(elem, labels: list[str]) -> dict[str, np.ndarray]:
    """Each limb segment's bone in its own segment frame, in one ``<frame>`` element.

    The bone of a segment of :data:`LIMB_ENDS` goes from its origin to the origin of the
    segment at its far end (``<position>``), expressed in the segment's frame
    (``<orientation>``): ``b = R^T (p_end - p) / |p_end - p|``. It says how the file's segment
    frames are aligned (MVNX version 4: the upper arm's bone along its y axis, the T-pose
    alignment; version 3: along -z, arms hanging).

    Parameters
    ----------
    elem : Element
        A ``<frame>``.
    labels : list of str, length S
        The file's segment labels.

    Returns
    -------
    dict of str to ndarray, shape (3,)
        Segment label -> unit vector; empty when the frame has no readable positions.
    """
    from scipy.spatial.transform import Rotation

    found = {_local(c.tag): c.text or "" for c in elem}
    try:
        pos = np.array(found.get("position", "").split(), dtype=float)
        quat = np.array(found.get("orientation", "").split(), dtype=float)
    except ValueError:
        return {}
    n = len(labels)
    if pos.size != 3 * n or quat.size != 4 * n or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        return {}
    pos, quat = pos.reshape(n, 3), quat.reshape(n, 4)
    k = {label: i for i, label in enumerate(labels)}
    out = {}
    for seg, end in LIMB_ENDS.items():
        if seg in k and end in k and np.linalg.norm(quat[k[seg]]) > 0:
            v = pos[k[end]] - pos[k[seg]]
            if np.linalg.norm(v) > 0:
                out[seg] = Rotation.from_quat(quat[k[seg]][[1, 2, 3, 0]]).inv().apply(v / np.linalg.norm(v))
    return out


def shipped_skeleton(path: str | Path) -> str | None:
    """The shipped skeleton whose arm frames are the file's: ``default``, ``mvn`` or None.

    Read up to the first ``normal`` frame: when both upper arms' bones (:func:`limb_bones`)
    lie along their segment's -z axis (:func:`arms_hang`: MVN 4.x, MVNX version 3) the file's
    frames are the default skeleton's; otherwise (MVN's T-pose alignment, version 4) the ``mvn``
    skeleton, which turns the arm frames to hang. None when the first frame gives no upper arm's
    bone (no or zero segment positions): the default skeleton is then used.
    """
    import xml.etree.ElementTree as ET

    path = Path(path)
    labels: list[str] = []
    bones: dict[str, np.ndarray] = {}
    listing = True
    try:
        for event, elem in ET.iterparse(str(path), events=("start", "end")):
            tag = _local(elem.tag)
            if event == "start" and tag == "segment" and listing:
                labels.append(elem.get("label", f"segment{len(labels) + 1}"))
            elif event == "end" and tag == "segments":
                listing = False
            elif event == "end" and tag == "frame" and elem.get("type", "normal") == "normal":
                bones = limb_bones(elem, labels)
                break
    except (ET.ParseError, OSError):
        return None  # the reader says what is wrong with the file
    if not all(f"{side}UpperArm" in bones for side in ("Left", "Right")):
        return None  # no segment positions to tell: the default skeleton, which knows MVN's labels
    return "default" if arms_hang(bones) else "mvn"


def arms_hang(bones: dict) -> bool:
    """Whether both upper arms' bones (:func:`limb_bones`, by MVN label) lie within 45 degrees of
    their segment's -z axis: the segment frames of MVN 4.x (MVNX version 3), ISB's anatomical
    frames, whose zero is the anatomical position (arms hanging, palms forward)."""
    arms = [bones.get(f"{side}UpperArm") for side in ("Left", "Right")]
    return all(b is not None and b[2] < -np.cos(np.radians(45.0)) for b in arms)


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
        raise InputError(f"{path}, line {line}, column {col}: XML error ({_reason(exc)})") from exc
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


def _read_frame(elem, labels, keep_idx, n, path) -> tuple[np.ndarray, float, int]:
    """One normal frame: the kept segments' ``w x y z`` values, its time (s), its index."""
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
    try:
        return values, t, int(index)
    except ValueError:
        return values, t, n


def segment_poses(path: str | Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Every segment's origin and orientation in the ``normal`` frames of an MVNX file.

    A segment's origin is its proximal joint (MVN's segment positions); the
    retargeting check (:mod:`gesturecli.retarget.check`) measures the person's
    limbs from them.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    labels : list of str, length S
    position : ndarray, shape (T, S, 3)
        Metres, MVN's global frame (z up).
    orientation : ndarray, shape (T, S, 4)
        Segment to global, scalar last (``x y z w``, scipy's order).

    Raises
    ------
    InputError
        An XML error, a frame without ``<position>`` or with the wrong number of
        values, or no normal frame.
    """
    import xml.etree.ElementTree as ET

    path = Path(path)
    labels = segment_labels(path)
    positions, orientations = [], []
    try:
        for _, elem in ET.iterparse(str(path), events=("end",)):
            if _local(elem.tag) != "frame" or elem.get("type", "normal") != "normal":
                continue
            index = elem.get("index", str(len(positions)))
            found = {_local(c.tag): c.text or "" for c in elem}
            for tag, width, out in (("position", 3, positions), ("orientation", 4, orientations)):
                try:
                    values = np.array(found.get(tag, "").split(), dtype=float)
                except ValueError:
                    raise InputError(f"{path}: frame {index}: <{tag}> holds text that is not numbers") from None
                if values.size != width * len(labels):
                    raise InputError(f"{path}: frame {index}: {values.size} {tag} values for "
                                     f"{len(labels)} segments (expected {width * len(labels)})")
                out.append(values.reshape(len(labels), width))
            elem.clear()
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise InputError(f"{path}, line {line}, column {col}: XML error ({_reason(exc)})") from None
    if not positions:
        raise InputError(f"{path}: no 'normal' frame with segment positions")
    return labels, np.stack(positions), np.stack(orientations)[..., [1, 2, 3, 0]]
