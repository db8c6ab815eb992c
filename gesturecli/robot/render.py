"""Headless rendering of gestures on the robot: camera, frames, GIF / MP4 / PNG, the render pipeline.

Frames are drawn by PyBullet's CPU TinyRenderer (``DIRECT`` client, no display, works on CI).
PyBullet draws only the robot(s); the floor (a checkerboard fading into a neutral background)
is ray-cast once per animation in numpy with the same camera and the robot pixels are laid
over it using PyBullet's segmentation mask. A floor drawn by PyBullet as geometry would cost
more than the robot itself in every frame (see ``make bench``). Labels, the time and a thin
timeline along the bottom edge are drawn with Pillow.

Output by the path: ``*.gif`` (Pillow), ``*.mp4`` (imageio with imageio-ffmpeg, the ``video``
extra) or a folder of ``frame_00000.png``... files. All are written atomically.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import os
import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesturecli.defaults import ProgressCallback
from gesturecli.errors import DataError, OutputError, SettingError

#: Background above the floor and the floor's two tile colours (RGB 0-255).
BACKGROUND = np.array([222, 226, 232], dtype=float)
FLOOR_TILES = (np.array([196, 192, 184], dtype=float), np.array([178, 174, 166], dtype=float))
TILE = 0.1  # m, floor checkerboard tile
TEXT_COLOUR = (40, 44, 52)
TIMELINE_COLOUR = (56, 92, 158)
#: Light for TinyRenderer's shading: direction towards the light (front, left, above).
LIGHT = dict(lightDirection=[1.0, 0.6, 1.6], lightAmbientCoeff=0.62, lightDiffuseCoeff=0.45,
             lightSpecularCoeff=0.05)

OUTPUT_KINDS = ("gif", "mp4", "png")
#: Angles beyond a joint limit by less than this (rad, 0.5 deg) are clamped but not reported.
CLAMP_REPORT_TOLERANCE = math.radians(0.5)

# ----------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class CameraSpec:
    """Camera options; ``None`` means automatic from the robot's size.

    Attributes
    ----------
    yaw : float
        Degrees around the vertical axis from the robot's front (0: facing the robot; +90: on the
        robot's left).
    pitch : float
        Degrees of elevation (0: horizontal; + looks down from above). Must be in (-90, 90).
    distance : float, optional
        Metres from the camera to its target.
    height : float, optional
        Height (m) of the point looked at, above the floor.
    fov : float
        Vertical field of view, degrees.
    """

    yaw: float = 0.0
    pitch: float = 12.0
    distance: float | None = None
    height: float | None = None
    fov: float = 45.0


@dataclass(frozen=True)
class View:
    """A pinhole camera looking from ``eye`` at ``target`` with z up, for an image of width x height."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov: float
    width: int
    height: int
    near: float = 0.02
    far: float = 20.0

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors (forward, right, up) of the camera in world coordinates."""
        forward = np.subtract(self.target, self.eye)
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right = right / np.linalg.norm(right)
        return forward, right, np.cross(right, forward)

    def matrices(self, pb) -> tuple[list, list]:
        """PyBullet view and projection matrices of this camera."""
        view = pb.computeViewMatrix(list(self.eye), list(self.target), [0.0, 0.0, 1.0])
        proj = pb.computeProjectionMatrixFOV(self.fov, self.width / self.height, self.near, self.far)
        return view, proj

    def rays(self) -> np.ndarray:
        """Unit ray directions through every pixel centre, shape (height, width, 3)."""
        forward, right, up = self.basis()
        half_h = math.tan(math.radians(self.fov) / 2)
        half_w = half_h * self.width / self.height
        u = ((np.arange(self.width) + 0.5) / self.width * 2 - 1) * half_w
        v = (1 - (np.arange(self.height) + 0.5) / self.height * 2) * half_h
        d = forward + u[None, :, None] * right + v[:, None, None] * up
        return d / np.linalg.norm(d, axis=2, keepdims=True)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (column, row; may fall outside the image) of world points.

        Returns
        -------
        pixels : ndarray, shape (N, 2)
        in_front : ndarray of bool, shape (N,)
        """
        forward, right, up = self.basis()
        rel = np.atleast_2d(points) - np.asarray(self.eye)
        depth = rel @ forward
        safe = np.where(depth > 1e-9, depth, np.nan)
        half_h = math.tan(math.radians(self.fov) / 2)
        half_w = half_h * self.width / self.height
        x = (rel @ right) / safe / half_w
        y = (rel @ up) / safe / half_h
        pixels = np.stack([(x + 1) / 2 * self.width, (1 - y) / 2 * self.height], axis=1)
        return pixels, depth > 1e-9


def place_camera(spec: CameraSpec, width: int, height: int, robot_height: float,
                 half_span: float = 0.0) -> View:
    """The camera for a scene of robots ``robot_height`` tall standing over ``|y| <= half_span``.

    By default it looks from the front, slightly from above, at 0.6 x the robot's height, from
    far enough that the whole robot with raised arms (about 1.4 x its height tall and 1.4 x
    wide) fits in the frame.
    """
    _check_camera(spec)
    h = float(robot_height)
    target = (0.0, 0.0, 0.6 * h if spec.height is None else float(spec.height))
    half_v = math.tan(math.radians(spec.fov) / 2)
    half_u = half_v * width / height
    distance = spec.distance
    if distance is None:
        distance = max(0.8 * h / half_v, (half_span + 0.7 * h) / half_u)
    yaw, pitch = math.radians(spec.yaw), math.radians(drawn_pitch(spec.pitch))
    eye = np.asarray(target) + distance * np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    return View(tuple(float(v) for v in eye), target, float(spec.fov), int(width), int(height))


def frame_box(spec: CameraSpec, width: int, height: int, lo, hi) -> View:
    """The camera for a robot of any shape: the box ``lo``..``hi`` (m) whole in the frame.

    Used for robots other than the shipped humanoid, with the box their links sweep over the
    motion: the camera looks at the box's centre (or at ``spec.height``) from the direction of
    ``spec.yaw``/``spec.pitch``, at the least distance that puts the box's eight corners inside
    the image, plus a 10% margin. A corner ``r`` from the target (camera direction ``d``, image
    axes ``u``, ``v``) is inside when ``|r.u| <= (distance - r.d) tan(half width angle)`` and the
    same for ``v``, so that distance is a maximum over the corners in closed form.
    """
    _check_camera(spec)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    centre = (lo + hi) / 2
    if spec.height is not None:
        centre[2] = float(spec.height)
    yaw, pitch = math.radians(spec.yaw), math.radians(drawn_pitch(spec.pitch))
    direction = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    distance = spec.distance
    if distance is None:
        _, right, up = View(tuple(centre + direction), tuple(centre), spec.fov, width, height).basis()
        tan_v = math.tan(math.radians(spec.fov) / 2)
        tan_u = tan_v * width / height
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])]) - centre
        need = corners @ direction + np.maximum(np.abs(corners @ right) / tan_u,
                                                np.abs(corners @ up) / tan_v)
        distance = max(1.1 * float(need.max()), 0.1)
    eye = centre + distance * direction
    return View(tuple(float(v) for v in eye), tuple(float(v) for v in centre), float(spec.fov),
                int(width), int(height), far=max(20.0, 4 * distance))


#: The steepest pitch drawn, degrees: at +-90 the camera's up direction (z) is its view direction.
MAX_DRAWN_PITCH = 89.9


def drawn_pitch(pitch: float) -> float:
    """The camera pitch drawn for ``--camera-pitch`` (degrees): itself, +-90 (straight down or up)
    drawn at +-:data:`MAX_DRAWN_PITCH` so that the image keeps an up direction."""
    return max(-MAX_DRAWN_PITCH, min(MAX_DRAWN_PITCH, pitch))


def _check_camera(spec: CameraSpec) -> None:
    if not -90.0 <= spec.pitch <= 90.0:
        raise SettingError("camera_pitch", spec.pitch, "must be between -90 and 90 degrees")
    if not 1.0 <= spec.fov <= 170.0:
        raise DataError(f"camera field of view must be between 1 and 170 degrees, got {spec.fov}")
    if spec.distance is not None and spec.distance <= 0:
        raise SettingError("camera_distance", spec.distance, "must be positive")


def backdrop(view: View, radius: float) -> np.ndarray:
    """The floor and background as the camera sees them without any robot.

    A checkerboard floor (tiles of :data:`TILE` m) on the plane z = 0 that fades into the
    background between ``radius`` and ``2 * radius`` from the origin; the background above the
    horizon is a flat neutral grey. Seen from below the floor (eye under z = 0) there is none.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
    """
    d = view.rays()
    eye = np.asarray(view.eye)
    img = np.broadcast_to(BACKGROUND, d.shape[:2] + (3,)).copy()
    if eye[2] > 0:
        hits = d[..., 2] < -1e-9
        s = np.where(hits, -eye[2] / np.where(hits, d[..., 2], -1.0), 0.0)  # ray length to z = 0
        x = eye[0] + s * d[..., 0]
        y = eye[1] + s * d[..., 1]
        parity = (np.floor(x / TILE) + np.floor(y / TILE)) % 2
        r = np.hypot(x, y)
        tile = np.where(parity[..., None] == 0, FLOOR_TILES[0], FLOOR_TILES[1])
        fade = np.clip((r - radius) / radius, 0.0, 1.0)
        fade = np.where(hits, fade, 1.0)[..., None]
        img = (1 - fade) * tile + fade * BACKGROUND
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- frames


class FrameRenderer:
    """Draws the current postures of a :class:`~gesturecli.robot.simulation.Simulation`.

    Parameters
    ----------
    sim : Simulation
    view : View
    floor_radius : float
        Where the floor starts fading (m from the origin).
    """

    def __init__(self, sim, view: View, floor_radius: float) -> None:
        self.sim = sim
        self.view = view
        self.view_matrix, self.projection = view.matrices(sim._pb)
        self.background = backdrop(view, floor_radius)

    def draw(self) -> np.ndarray:
        """One frame, shape (height, width, 3), uint8."""
        pb = self.sim._pb
        w, h = self.view.width, self.view.height
        _, _, rgba, _, seg = pb.getCameraImage(
            w, h, self.view_matrix, self.projection, renderer=pb.ER_TINY_RENDERER, shadow=0,
            physicsClientId=self.sim.client, **LIGHT)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        robot = np.asarray(seg).reshape(h, w) >= 0
        return np.where(robot[:, :, None], rgb, self.background)


@functools.lru_cache(maxsize=8)
def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1 has only the bitmap font
        return ImageFont.load_default()


@dataclass(frozen=True)
class Caption:
    """Text drawn centred on a pixel position (e.g. above a robot)."""

    text: str
    x: float
    y: float


def decorate(frame: np.ndarray, phase: float, corner: str, captions: Iterable[Caption] = ()):
    """Add the corner text, centred captions and the timeline (a bar along the bottom, ``phase`` long).

    Returns
    -------
    PIL.Image.Image
        RGB.
    """
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    w, h = img.size
    draw = ImageDraw.Draw(img)
    font = _font(max(8, h // 20))
    margin = max(2, h // 60)
    if corner:
        draw.text((margin + 1, margin), corner, fill=TEXT_COLOUR, font=font)
    for cap in captions:
        draw.text((cap.x, cap.y), cap.text, fill=TEXT_COLOUR, font=font, anchor="ms")
    bar = max(2, h // 80)
    draw.rectangle((0, h - bar, round(phase * (w - 1)), h - 1), fill=TIMELINE_COLOUR)
    return img


# ----------------------------------------------------------------------------- writers


def output_kind(path: str | Path) -> str:
    """``"gif"``, ``"mp4"`` or ``"png"`` (a folder of frames) from an output path.

    A path ending with a separator, an existing folder or a name without a suffix is a folder.

    Raises
    ------
    OutputError
        For another suffix.
    """
    text = str(path)
    p = Path(path)
    if text.endswith(("/", os.sep)) or p.is_dir() or not p.suffix:
        return "png"
    suffix = p.suffix.lower()
    if suffix == ".gif":
        return "gif"
    if suffix == ".mp4":
        return "mp4"
    raise OutputError(f"cannot write {p}: use a .gif or .mp4 file, or a folder (for PNG frames)")


def video_writer_available() -> bool:
    """Whether MP4 can be written (imageio and imageio-ffmpeg importable)."""
    return all(importlib.util.find_spec(m) is not None for m in ("imageio", "imageio_ffmpeg"))


_FRAME_NAME = re.compile(r"^frame_\d{5}\.png$")


def _is_frame(entry: os.DirEntry) -> bool:
    """An entry this module writes in a folder of frames: a regular ``frame_NNNNN.png`` file."""
    return bool(_FRAME_NAME.match(entry.name)) and entry.is_file(follow_symlinks=False)


def check_output(path: str | Path, inputs: Sequence[str | Path] = ()) -> str:
    """Refuse early an output that cannot be written; returns its kind (see :func:`output_kind`).

    A folder of frames may exist only if it holds nothing but frames this module wrote.
    """
    from gesturecli.fileio import check_output as check_path
    from gesturecli.fileio import folder_is_ours

    kind = output_kind(path)
    p = Path(path)
    check_path(p, inputs, folder=kind == "png")
    if kind == "mp4" and not video_writer_available():
        raise OutputError(
            f"cannot write {p}: MP4 needs imageio and imageio-ffmpeg (pip install 'gesturecli[video]'); "
            "or write a .gif or a folder of PNG frames"
        )
    if kind == "png" and p.is_dir():
        stranger = folder_is_ours(p, _is_frame)
        if stranger is not None:
            raise OutputError(
                f"cannot write frames into {p}: it holds other files ({stranger}, ...); "
                "give a new or empty folder"
            )
    return kind


def write_animation(frames: Iterable, path: str | Path, fps: float) -> int:
    """Write frames (PIL images or uint8 arrays) as GIF, MP4 or PNG files, atomically.

    A GIF stores ``1000 / fps`` ms per frame in units of 10 ms; identical consecutive frames
    are merged by Pillow into one longer frame (the timeline bar keeps frames distinct). An
    MP4 is H.264 (yuv420p; an odd width or height gets one repeated pixel row or column). PNG
    frames go to a temporary folder renamed into place (an existing folder of earlier frames
    is replaced).

    Returns
    -------
    int
        Number of frames written.
    """
    from gesturecli.fileio import atomic_path

    kind = check_output(path)
    p = Path(path)
    if kind == "png":
        return _write_png_folder(frames, p)
    if kind == "gif":
        from PIL import Image

        if fps > 50:
            warnings.warn(f"GIF frames last at least 20 ms in most viewers: {fps:g} fps will play slower; "
                          "use --fps 50 or less, or MP4", stacklevel=2)
        images = [f if isinstance(f, Image.Image) else Image.fromarray(f) for f in frames]
        if not images:
            raise DataError("no frame to write")
        with atomic_path(p) as tmp:
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=1000.0 / fps, loop=0, disposal=1)
        return len(images)
    import imageio.v2 as imageio

    n = 0
    with atomic_path(p) as tmp:
        named = tmp.with_name(tmp.name + ".mp4")  # ffmpeg picks the container by the suffix
        try:
            writer = imageio.get_writer(str(named), format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                        pixelformat="yuv420p", macro_block_size=1,
                                        ffmpeg_log_level="error")
            try:
                for f in frames:
                    a = np.asarray(f)  # yuv420p needs even sizes: repeat the last row/column
                    writer.append_data(np.pad(a, ((0, a.shape[0] % 2), (0, a.shape[1] % 2), (0, 0)), mode="edge"))
                    n += 1
            finally:
                writer.close()
            os.replace(named, tmp)
        finally:
            named.unlink(missing_ok=True)
    return n


def _write_png_folder(frames: Iterable, p: Path) -> int:
    from PIL import Image

    from gesturecli.fileio import atomic_folder

    n = 0
    with atomic_folder(p, owned=_is_frame) as tmp:
        for n, f in enumerate(frames, start=1):
            img = f if isinstance(f, Image.Image) else Image.fromarray(f)
            img.save(tmp / f"frame_{n - 1:05d}.png", format="PNG")
        os.chmod(tmp, 0o777 & ~_umask())
    return n


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ----------------------------------------------------------------------------- the pipeline


@dataclass(frozen=True)
class RenderRequest:
    """Everything ``gesturecli render`` needs (see ``docs/cli.md``).

    ``n_frames`` overrides the frame count (default: real time at ``fps``); ``beside`` is a
    demonstration shown on a second robot; ``steps`` is the reproduction's length when the
    input is a model; ``urdf``/``joint_map`` select another robot; ``ready`` (a
    :class:`gesturecli.robot.ready.ReadyOptions`) reproduces a model as ``reproduce --start ...``
    does; ``up`` is the robot's base axis pointing up (``--up``: PyBullet's humanoid is y up).
    """

    input: Path
    output: Path
    width: int = 320
    height: int = 240
    fps: float = 25.0
    n_frames: int | None = None
    camera: CameraSpec = field(default_factory=CameraSpec)
    beside: Path | None = None
    hand_paths: bool = False
    urdf: Path | None = None
    joint_map: Path | None = None
    steps: int | None = None
    ready: object | None = None
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class PlayedMotion:
    """A motion as the robot plays it: label, clamping report, joints ignored or zero-filled."""

    label: str
    source: str
    clamped: tuple
    ignored: tuple[str, ...]
    filled: tuple[str, ...]
    undriven: tuple[str, ...]


@dataclass(frozen=True)
class RenderResult:
    """What was written and what the robot could not follow."""

    output: Path
    kind: str
    n_frames: int
    duration: float
    fps: float
    motions: tuple[PlayedMotion, ...]
    hand_path_files: tuple[Path, ...]
    seconds: float


def hand_path_files(output: str | Path) -> tuple[Path, Path]:
    """CSV and PNG paths of the hand paths that go with an animation output."""
    p = Path(str(output).rstrip("/" + os.sep))
    stem = p.name[: -len(p.suffix)] if p.suffix else p.name
    return p.with_name(stem + "-hand-paths.csv"), p.with_name(stem + "-hand-paths.png")


def _prepare(motion, phases, robot_joints, limits, joint_map):
    """Sample a motion at phases, map it onto the robot and clamp it: (angles, report parts)."""
    from gesturecli.robot.motion import sample
    from gesturecli.robot.simulation import clamp_to_limits
    from gesturecli.robot.urdf import map_angles

    time, angles = sample(motion, phases)
    mapped = map_angles(motion.joint_names, angles, robot_joints, joint_map)
    clamped, report = clamp_to_limits(mapped.angles, robot_joints, limits, CLAMP_REPORT_TOLERANCE)
    undriven = tuple(n for n in robot_joints if n not in mapped.driven)
    return time, clamped, (report, mapped.ignored, mapped.filled, undriven)


def check_on_robot(motion, urdf: Path | None = None, joint_map: Path | None = None) -> PlayedMotion:
    """What a robot would make of a motion at its own samples: the joint-limit report, without PyBullet.

    The motion is mapped onto the robot's joints (joint map) and compared with the URDF's
    limits, as :func:`render_gesture` does before playing it; the motion itself is not changed.

    Parameters
    ----------
    motion : Motion
    urdf : Path, optional
        A URDF file or a robot of PyBullet's data package; default the shipped humanoid.
    joint_map : Path, optional
        Joint-map TOML file.

    Returns
    -------
    PlayedMotion
        Its ``clamped`` lists the joints beyond their limits.
    """
    from gesturecli.robot.urdf import read_joint_map, read_urdf, urdf_file

    jmap = read_joint_map(joint_map) if joint_map is not None else None
    with urdf_file(urdf) as urdf_path:
        desc = read_urdf(urdf_path)
    phases = (motion.time - motion.time[0]) / motion.duration
    _, _, parts = _prepare(motion, phases, desc.joint_names, desc.limits(), jmap)
    return PlayedMotion(motion.label, motion.source, *parts)


def render_gesture(req: RenderRequest, progress: ProgressCallback | None = None) -> RenderResult:
    """Play a model, trajectory or demonstration on the robot and write the animation.

    Steps: read the input (a model is reproduced by GMR first), sample it at the frame phases,
    map its joints onto the robot (joint map), clamp them to the URDF's limits, set each
    frame's posture in a PyBullet ``DIRECT`` world, draw it (:class:`FrameRenderer`) and write
    the frames (:func:`write_animation`). With ``beside``, the demonstration plays on a second
    robot to the left of the image, aligned by phase. With ``hand_paths``, the hands' positions
    by forward kinematics at the input's own samples go to a CSV and a 3-D plot.

    Parameters
    ----------
    req : RenderRequest
    progress : callable, optional
        Called as ``progress(done, total, what)`` after each frame.

    Raises
    ------
    InputError, DataError, OutputError
    """
    import time as _time

    from gesturecli.robot.motion import frame_phases, load_motion
    from gesturecli.robot.simulation import Simulation
    from gesturecli.robot.urdf import read_joint_map, read_urdf, urdf_file

    started = _time.perf_counter()
    if req.width < 16 or req.height < 16 or req.width > 4096 or req.height > 4096:
        raise SettingError("size", f"{req.width}x{req.height}", "must be between 16x16 and 4096x4096")
    kind = check_output(req.output)
    main = load_motion(req.input, steps=req.steps, ready=req.ready)
    demo = load_motion(req.beside) if req.beside is not None else None
    joint_map = read_joint_map(req.joint_map) if req.joint_map is not None else None
    phases = frame_phases(main.duration, req.fps, req.n_frames)
    motions = [demo, main] if demo is not None else [main]
    main_label = "reproduction" if main.kind != "demonstration" else main.label
    labels = ["demonstration", main_label] if demo is not None else [main_label]
    with urdf_file(req.urdf) as urdf_path:
        desc = read_urdf(urdf_path)
        limits = desc.limits()
        with Simulation(urdf_path, up=req.up) as probe:
            robot_joints = tuple(n for n in desc.joint_names if n in probe.joint_index)
            prepared = [_prepare(m, phases, robot_joints, limits, joint_map) for m in motions]
            lo, hi = probe.bounds()
            if req.urdf is not None:  # any robot: the box its links sweep over the motion
                lo, hi = _swept_box(probe, [a for _, a, _ in prepared], robot_joints, lo, hi)
        half_span, bases = _robot_bases(req, lo, hi, beside=demo is not None)
        with Simulation(urdf_path, bases, up=req.up) as sim:
            hand_files: tuple[Path, ...] = ()
            paths = None
            if req.hand_paths:
                paths = _hand_paths(sim, main, motions, labels, robot_joints, limits, joint_map)
            view, floor, caption_z = _camera(req, lo, hi, half_span, beside=demo is not None)
            renderer = FrameRenderer(sim, view, floor_radius=floor)
            pixels, _ = view.project(np.array([[b[0], b[1], caption_z] for b in bases]))
            captions = ([Caption(lab, float(px), float(py)) for lab, (px, py) in zip(labels, pixels)]
                        if demo is not None else [])
            frames = _frames(sim, renderer, prepared, robot_joints, phases, main.label, captions, progress)
            written = write_animation(frames, req.output, req.fps)
            if paths is not None:
                hand_files = _write_hand_paths(paths, req.output, main.label)
    played = tuple(
        PlayedMotion(lab, m.source, *parts)
        for lab, m, (_, _, parts) in zip(labels, motions, prepared)
    )
    return RenderResult(Path(req.output), kind, written, main.duration, req.fps, played, hand_files,
                        _time.perf_counter() - started)


def _robot_bases(req: RenderRequest, lo: np.ndarray, hi: np.ndarray, beside: bool) -> tuple[float, list]:
    """Half the distance between the two robots (0 for one) and each robot's base position.

    ``lo``, ``hi`` (shape (3,)) bound the robot; with ``beside`` the demonstration's robot
    stands at -y and the main one at +y.
    """
    height = float(hi[2])
    if req.urdf is None:
        half_span = 0.75 * height if beside else 0.0
    else:
        half_span = 0.6 * float(max(hi[0] - lo[0], hi[1] - lo[1])) if beside else 0.0
    bases = [(0.0, -half_span, 0.0), (0.0, half_span, 0.0)] if beside else [(0.0, 0.0, 0.0)]
    return half_span, bases


def _camera(req: RenderRequest, lo: np.ndarray, hi: np.ndarray, half_span: float, beside: bool):
    """The camera view, the floor's radius and the captions' height for robots bounded by ``lo``, ``hi``.

    The shipped humanoid has a fixed framing (:func:`place_camera`); any other robot is framed
    on the box its links sweep (:func:`frame_box`), with room above it for the captions.
    """
    height = float(hi[2])
    caption_z = 1.2 * height
    if req.urdf is None:
        view = place_camera(req.camera, req.width, req.height, height, half_span)
        floor = 1.6 * height + half_span
    else:
        span = np.array([0.0, half_span, 0.0])
        room = np.array([0.0, 0.0, 0.18 * float(hi[2] - lo[2]) if beside else 0.0])
        caption_z = float(hi[2] + 0.7 * room[2])  # captions in the room left above the box
        view = frame_box(req.camera, req.width, req.height, lo - span, hi + span + room)
        floor = 1.2 * float(np.max(np.abs(np.concatenate([lo[:2], hi[:2]])))) + half_span
    return view, max(floor, 0.3), caption_z


def _frames(sim, renderer, prepared, robot_joints, phases, label, captions, progress) -> Iterator:
    """The decorated frames: each robot set to its posture at each frame phase, then drawn."""
    times = prepared[-1][0]
    n = len(phases)
    for k in range(n):
        for robot, (_, angles, _) in enumerate(prepared):
            sim.set_posture(angles[k], robot_joints, robot)
        yield decorate(renderer.draw(), float(phases[k]), f"{label}   t = {times[k]:.2f} s", captions)
        if progress is not None:
            progress(k + 1, n, f"frame {k + 1}/{n}")


def _write_hand_paths(paths, output: str | Path, label: str) -> tuple[Path, Path]:
    """The hand paths' CSV and 3-D plot beside ``output``; returns their paths."""
    from gesturecli.robot import hand_paths as hp

    csv_path, png_path = hand_path_files(output)
    hp.write_hand_paths_csv(paths, csv_path)
    hp.plot_hand_paths(paths, png_path, title=f"{label}: hand paths")
    return csv_path, png_path


def _swept_box(sim, angle_sets, robot_joints, lo, hi, n_samples: int = 24):
    """Union of the robot's bounds ``lo``..``hi`` and its bounds at up to ``n_samples`` postures of each motion."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    for angles in angle_sets:
        for k in np.unique(np.linspace(0, angles.shape[0] - 1, n_samples).round().astype(int)):
            sim.set_posture(angles[k], robot_joints)
            a, b = sim.bounds()
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    sim.set_posture(np.zeros(len(robot_joints)), robot_joints)
    return lo, hi


def _hand_paths(sim, main, motions, labels, robot_joints, limits, joint_map):
    """Hand positions along each motion at the main motion's own sample phases (robot 0's frame)."""
    from gesturecli.robot import hand_paths as hp
    from gesturecli.robot.urdf import DEFAULT_HAND_LINKS

    links = list(DEFAULT_HAND_LINKS) if joint_map is None else [joint_map.left_hand, joint_map.right_hand]
    phases = (main.time - main.time[0]) / main.duration
    body_links = [n for n in hp.BODY_LINKS if n in sim.link_index]
    out = []
    for robot, (motion, label) in enumerate(zip(motions, labels)):
        time, angles, _ = _prepare(motion, phases, robot_joints, limits, joint_map)
        pos = sim.forward_kinematics(angles, links, robot_joints, robot)
        sim.set_posture(np.zeros(len(robot_joints)), robot_joints, robot)
        body = sim.link_positions(body_links, robot) if body_links else np.zeros((0, 3))
        out.append(hp.HandPaths(label, time, pos[:, 0], pos[:, 1], dict(zip(body_links, body))))
    return out
