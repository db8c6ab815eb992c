"""Hand paths in Cartesian space (paper Fig. 7): CSV and a 3-D matplotlib plot.

The positions come from the robot's forward kinematics
(:meth:`gesturecli.robot.simulation.Simulation.forward_kinematics`); this module only writes
them. Coordinates are metres in the robot's base frame: origin on the floor between the feet,
x forward, y to the robot's left, z up.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesturecli.errors import DataError

#: Links of the shipped model drawn as a stick figure (zero posture) for reference in the plot.
BODY_LINKS = ("l_shoulder", "r_shoulder", "torso", "pelvis", "head")
_BODY_SEGMENTS = (("l_shoulder", "r_shoulder"), ("torso", "pelvis"), ("torso", "head"))
LEFT_COLOUR = "#d6453a"  # the shipped robot's left hand is red, the right hand blue
RIGHT_COLOUR = "#2a73d1"


@dataclass(frozen=True)
class HandPaths:
    """Both hands' positions along one motion.

    Attributes
    ----------
    label : str
        ``"reproduction"``, ``"demonstration"`` or a file name.
    time : ndarray, shape (T,)
        Seconds from the motion's start.
    left, right : ndarray, shape (T, 3)
        Metres, robot base frame.
    body : dict
        Link name -> position (3,) at the zero posture, for the reference stick figure.
    """

    label: str
    time: np.ndarray
    left: np.ndarray
    right: np.ndarray
    body: dict = field(default_factory=dict)


def write_hand_paths_csv(paths: list[HandPaths], path: str | Path) -> None:
    """Write hand paths as CSV, atomically.

    Columns: ``time`` (s) of the last (main) motion, ``l_hand_x, l_hand_y, l_hand_z, r_hand_x,
    r_hand_y, r_hand_z`` (m) of the main motion, then the same six columns prefixed with the
    label of each other motion (``demonstration_l_hand_x``...), sampled at the same phases.

    Raises
    ------
    DataError
        If the motions do not have the same number of samples.
    """
    from gesturecli.storage import atomic_path

    if not paths:
        raise DataError("no hand path to write")
    main = paths[-1]
    if any(p.left.shape[0] != main.time.shape[0] for p in paths):
        raise DataError("hand paths of different lengths cannot share a CSV")
    axes = ("x", "y", "z")
    header = ["time"]
    columns = [main.time]
    for k, hp in enumerate([main, *paths[:-1]]):
        prefix = "" if k == 0 else f"{hp.label}_"
        for hand, pos in (("l_hand", hp.left), ("r_hand", hp.right)):
            for a, col in zip(axes, pos.T):
                header.append(f"{prefix}{hand}_{a}")
                columns.append(col)
    data = np.column_stack(columns)
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write("# hand positions by forward kinematics, metres, robot base frame "
                     "(x forward, y left, z up, origin on the floor)\n")
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(header)
            for row in data:
                writer.writerow([f"{row[0]:.6f}", *(f"{v:.6f}" for v in row[1:])])


def plot_hand_paths(paths: list[HandPaths], path: str | Path, title: str = "") -> None:
    """Plot both hands' paths in 3-D like the paper's Fig. 7 (matplotlib, Agg), atomically.

    The main (last) motion is drawn solid, others dashed; a dot marks each path's start. A grey
    stick figure of the robot at its zero posture (shoulders, torso, head) gives the scale.
    The image format follows the suffix (``.png``, ``.pdf``, ``.svg``).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from gesturecli.storage import atomic_path

    fig = Figure(figsize=(5.2, 5.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    points = []
    for k, hp in enumerate(reversed(paths)):
        style = "-" if k == 0 else "--"
        alpha = 1.0 if k == 0 else 0.55
        for name, pos, colour in (("left", hp.left, LEFT_COLOUR), ("right", hp.right, RIGHT_COLOUR)):
            ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], style, color=colour, alpha=alpha, lw=1.6,
                    label=f"{name} hand ({hp.label})")
            ax.scatter(*pos[0], color=colour, alpha=alpha, s=14)
            points.append(pos)
        for a, b in _BODY_SEGMENTS:
            if k == 0 and a in hp.body and b in hp.body:
                seg = np.array([hp.body[a], hp.body[b]])
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="0.6", lw=3)
                points.append(seg)
    allp = np.concatenate(points)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = (lo + hi) / 2
    half = 0.55 * max(float(np.max(hi - lo)), 0.1)  # one scale on the three axes, as in space
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=50)
    ax.set_xlabel("x forward (m)", fontsize=8)
    ax.set_ylabel("y left (m)", fontsize=8)
    ax.set_zlabel("z up (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.86)
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0.93), ncol=2,
               fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=9)
    suffix = Path(path).suffix.lower().lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=suffix)
