"""The settings of :func:`~.pipeline.ingest` (:class:`IngestOptions`, validated once), what it returns
(:class:`IngestResult`) and the constants of the ingest steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gesturecli.defaults import ProgressCallback, check_setting
from gesturecli.demonstration import Demonstration
from gesturecli.errors import SettingError
from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest import registry
from gesturecli.ingest.skeleton import parse_heading

DEFAULT_CALIBRATION_FRAMES = 10
#: ``--calibration`` keywords: ``auto`` is ``file`` for MVNX and ``first-frames`` otherwise.
CALIBRATION_MODES = ("auto", "file", "first-frames", "tpose", "npose")
#: ``--clock`` choices for bags.
CLOCKS = ("auto", "header", "record")
#: The range of each numeric ingest setting, inclusive (docs/cli.md#limits), checked by
#: :class:`IngestOptions` (:func:`gesturecli.defaults.check_setting`).
INGEST_LIMITS: dict[str, tuple[float, float]] = {
    "steps": (0, 1_000_000),
    "calibration_frames": (0, 1_000_000),
    "max_gap": (0.0, 86_400.0),
    "rate": (0.01, 1e6),
    "jobs": (1, 1_024),
    "start": (-1e7, 1e7),
    "end": (-1e7, 1e7),
}
#: A clock giving more samples per second than this is not plausible for a recording (Hz).
MAX_PLAUSIBLE_RATE = 5000.0
#: Rotation (rad) below which an orientation stream counts as constant (0.01 deg).
CONSTANT_SPREAD = float(np.deg2rad(0.01))
#: Shortest span (s) over which a constant orientation is refused (a fused sensor always drifts).
CONSTANT_SPAN = 1.0
#: Relative difference between a file's stated rate and its timestamps' rate that is warned about.
RATE_TOLERANCE = 0.02
#: Rotation (rad) within the calibration frames above which they are not a still pose.
CALIBRATION_SPREAD = float(np.deg2rad(5.0))

Progress = ProgressCallback  # progress(done, total, what): gesturecli.defaults
#: How a BVH file's neutral pose is found (its hierarchy's rest pose, arms and legs turned to hang):
#: a pose of the file's own frame, whichever way the person faced.
REST_CALIBRATION = "rest pose, arms lowered (BVH hierarchy)"


@dataclass
class IngestOptions:
    """Settings of :func:`ingest` (the ``gesturecli ingest`` options).

    Attributes
    ----------
    skeleton : str or Path or Skeleton or None
        Shipped name, TOML path or loaded skeleton (default ``"default"``).
    fmt : str
        ``"auto"`` (detect each input's format) or a reader's name in :mod:`.registry`.
    gesture : str
    modality : str or None
        ``"sensors"``, ``"kinesthetic"`` or ``"other"``; default inferred.
    steps : int
        Resample to this many points; 0 keeps the aligned native rate.
    calibration : list of Path or None
        Recording(s) of the neutral pose; default the first frames.
    calibration_mode : str
        One of :data:`CALIBRATION_MODES` (without a calibration recording).
    calibration_frames : int or None
        Leading frames of the neutral pose (default
        :data:`DEFAULT_CALIBRATION_FRAMES`; giving it selects ``first-frames``
        for MVNX too); 0 means no re-zeroing (the sensors' own frames, as
        ``calibration_mode="file"``).
    heading : str or HeadingRule or None
        ``auto``, ``hinge``, ``world`` or ``<segment>:<axis>``, parsed once into a
        :class:`~.skeleton.HeadingRule`; default the skeleton's rule.
    clock : str
        Bags: ``auto`` (header stamps, the record time where they are zero),
        ``header`` or ``record``; see :data:`CLOCKS`.
    allow_constant : bool
        Accept orientation streams that never change.
    trim_still : bool
    still_threshold : float
        Radians, see :func:`~.joint_angles.still_bounds`.
    max_gap : float
        Seconds, longest gap bridged.
    rate : float or None
        MT Manager update rate when the files do not say (Hz); for bags, the
        messages are taken as evenly spaced at this rate (their stamps ignored).
    mapping : dict of str to str
        Extra stream -> segment entries (``--map``), before the skeleton's.
    progress : callable or None
        ``progress(done, total, what)`` for long inputs.
    capacity : int or None
        Most samples kept per stream (bag Imu and JointState topics, MT
        Manager, MVNX, orientation CSV and APDM files, decimated while read)
        when ``steps`` > 0 (:class:`~.streams.DecimatingAccumulator`); default
        :func:`stream_capacity`. Ignored with ``steps=0``: the native-rate
        output is as long as the recording, and so is its memory.
    rename : JointRename or None
        ``--rename`` / ``--joint-map`` renaming of logged joints
        (:func:`~.jointnames.joint_rename`).
    topics : list of str or None
        Bag topics to read (``--topic``); default every topic of a readable type.
    sensor_map : str or Path or None
        ``--sensor-map``: OpenSense XML or TOML ``[sensors]`` file
        (:mod:`.opensense`), entries put before the skeleton's ``[sensors]``.
    jobs : int
        Input files read at once, each in its own process (``--jobs``;
        :func:`read_inputs`); 1 reads them one after the other.
    start, end : float or None
        ``--start``, ``--end``: the span kept, in seconds from the recording's start (negative:
        from its end), cut before ``trim_still`` and the resampling
        (:func:`gesturecli.demonstration.span_frames`); None: the recording's start, its end.
    robot : str or Path or None
        ``--robot``: the URDF whose joint angles the segments are retargeted to
        (:mod:`gesturecli.retarget`); default the shipped HOAP-3-like robot.

    Raises
    ------
    SettingError
        When a setting is out of its range (:data:`INGEST_LIMITS`) or not one of its choices,
        checked once, here.
    InputError
        When ``heading`` is not a heading rule.
    """

    skeleton: object = None
    fmt: str = "auto"
    gesture: str = ""
    modality: str | None = None
    steps: int = 100
    calibration: list | None = None
    calibration_mode: str = "auto"
    calibration_frames: int | None = None
    heading: str | None = None
    clock: str = "auto"
    allow_constant: bool = False
    trim_still: bool = False
    still_threshold: float = kin.STILL_THRESHOLD
    max_gap: float = kin.DEFAULT_MAX_GAP
    rate: float | None = None
    mapping: dict = field(default_factory=dict)
    progress: Progress | None = None
    capacity: int | None = None
    rename: object = None
    topics: list | None = None
    sensor_map: object = None
    jobs: int = 1
    robot: object = None
    start: float | None = None
    end: float | None = None

    def __post_init__(self) -> None:
        for name, (lo, hi) in INGEST_LIMITS.items():
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_setting(name, value, (lo, hi)))
        if self.steps == 1:
            raise SettingError("steps", 1, "must be 0 (keep the native rate) or at least 2")
        if self.start is not None and self.end is not None and (self.start < 0) == (self.end < 0) \
                and self.end <= self.start:
            raise SettingError("end", f"{self.end:g}", f"the span ends before it starts (--start {self.start:g})")
        formats = ("auto", *registry.names())
        for name, choices in (("fmt", formats), ("clock", CLOCKS), ("calibration_mode", CALIBRATION_MODES)):
            if getattr(self, name) not in choices:
                raise SettingError(name, getattr(self, name), f"must be one of {', '.join(choices)}")
        if isinstance(self.heading, str):
            object.__setattr__(self, "heading", parse_heading(self.heading))


@dataclass(frozen=True)
class IngestResult:
    """The demonstration and what happened on the way (for the CLI's summary)."""

    demonstration: Demonstration
    reader: str
    n_inputs: int
    native_rate: float
    native_samples: int
    gaps: list
    gimbal_frames: dict
    calibration: str
    trimmed: tuple[int, int] | None
    heading: str = ""
    retarget: str = ""


def stream_capacity(steps: int) -> int | None:
    """Samples kept per bag Imu stream for an output of ``steps`` points (None: all, ``steps=0``).

    ``max(20000, 100 * steps)``: 20000 samples of a 100 Hz stream are 200 s
    kept whole; an hour is kept at 2.8 Hz or more (C/2 samples), far finer than 100 points.
    """
    return max(20000, 100 * steps) if steps > 0 else None
