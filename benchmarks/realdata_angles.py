"""Joint angles on the shared real recordings: the figures and numbers of docs/ingest.md.

Not a timing benchmark: it measures what ingest gives on other people's recordings
(``../shared/realdata``, see its README) and draws the curves of "Checking your angles":

* the real thigh/shank pair (MT Manager, 100 Hz): the knee's three angles for each heading
  method (``world``, ``hinge``) and with the functional knee axis; flexion range (5th to 95th
  percentile), cross-talk (95th percentile of |x| and |z|, and their median over the 5 % most
  flexed frames);
* the MVNX v4 file: gesturecli's joint rotations against MVN's own ``<jointAngle>`` (largest
  difference per joint, degrees), and the elbows' flexion by gesturecli and by MVN;
* facing invariance: the largest angle change when every sensor of the real pair is turned about
  the vertical.

Usage: ``python benchmarks/realdata_angles.py [--figures docs/figures]`` (prints a Markdown
report; writes knee-heading.png and elbow-mvn.png when --figures is given).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

REAL = ROOT.parent / "shared" / "realdata"
LEG = [REAL / "xsens-mtmanager" / f for f in ("MT_012005D6_031-000_00B421AF.txt",
                                             "MT_012005D6_031-000_00B4227B.txt")]
LEG_MAP = {"00B421AF": "shank", "00B4227B": "thigh"}


def _quiet_ingest(*args, **kw):
    from gesturecli.ingest.pipeline import ingest

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ingest(*args, **kw)


def knee_methods():
    """The knee's angles per heading method: {label: (time, flexion, x, z, heading text)}."""
    from gesturecli.ingest.skeleton import load_skeleton

    leg = load_skeleton("leg")
    func = replace(leg, joints=tuple(replace(j, functional=True) if j.name == "knee" else j
                                     for j in leg.joints))
    out = {}
    for label, skel, heading in (("world", leg, "world"), ("hinge (default)", leg, "auto"),
                                 ("hinge + functional axis", func, "auto")):
        res = _quiet_ingest(LEG, skeleton=skel, mapping=LEG_MAP, steps=0, heading=heading)
        demo = res.demonstration
        col = {n: i for i, n in enumerate(demo.joint_names)}
        a = np.degrees(demo.angles)
        out[label] = (demo.time, a[:, col["knee_flexion"]], a[:, col["knee_x"]], a[:, col["knee_z"]],
                      res.heading)
    return out


def knee_table(methods) -> str:
    rows = ["| heading | knee flexion, 5th-95th percentile (deg) | range | abs x, 95th pct | abs z, 95th pct "
            "| x, z at the 5 % most flexed frames | heading found |", "|---|---|---|---|---|---|---|"]
    for label, (_, f, x, z, heading) in methods.items():
        lo, hi = np.percentile(f, [5, 95])
        top = f >= np.percentile(f, 95) if hi > abs(lo) else f <= np.percentile(f, 5)
        rows.append(f"| {label} | {lo:.1f} to {hi:.1f} | {hi - lo:.1f} | {np.percentile(np.abs(x), 95):.1f} "
                    f"| {np.percentile(np.abs(z), 95):.1f} | {np.median(x[top]):.1f}, {np.median(z[top]):.1f} "
                    f"| {heading} |")
    return "\n".join(rows)


def facing_invariance(turns=(0.7, -2.4, 3.0)) -> float:
    """Largest change (deg) of any angle of the real pair when every sensor turns about the vertical."""
    import ingest_helpers as H

    from gesturecli.ingest import xsens

    streams = [xsens.read_mtmanager(p) for p in LEG]
    t = streams[0].time
    sensors = {LEG_MAP[s.name]: Rotation.from_quat(s.quat) for s in streams}
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        ref = _quiet_ingest([H.write_orientation_csv(Path(tmp) / "a.csv", t, sensors)], skeleton="leg",
                            steps=0).demonstration.angles
        for psi in turns:
            q = Rotation.from_euler("z", psi)
            turned = {k: q * r for k, r in sensors.items()}
            path = H.write_orientation_csv(Path(tmp) / "b.csv", t, turned)
            got = _quiet_ingest([path], skeleton="leg", steps=0).demonstration.angles
            worst = max(worst, float(np.max(np.abs(np.degrees(got - ref)))))
    return worst


def mvn_agreement() -> dict:
    """Largest difference (deg) per MVN joint between gesturecli's rotation and MVN's jointAngle."""
    import test_ingest_mvn as M

    path = REAL / "mvnx" / "test_mocap.mvnx"
    joints, angles, xzy, poses = M._mvn(path)
    labels = [j[0] for j in joints]
    used = [j for j in joints if j[0] in M.TRUNK_AND_LEGS + M.ARMS]
    ours = M._gesturecli_rotations(path, used)
    out = {}
    for lab, parent, child in used:
        k = labels.index(lab)
        if lab in M.ARMS:
            c = {s: poses["tpose"][s].inv() * poses["tpose-isb"][s] for s in (parent, child)}
            rel = c[parent].inv() * ours[lab] * c[child]
            side = "right" if "Right" in lab else "left"
        else:
            rel, side = ours[lab], "trunk"
        out[lab] = float(np.max(M._error_deg(rel, M._mvn_rotation(angles[:, k], side))))
    return out


def elbows():
    """Elbow flexion over time: gesturecli (mvn skeleton, file frames) and MVN's jointAngleXZY."""
    import test_ingest_mvn as M

    path = REAL / "mvnx" / "test_mocap.mvnx"
    joints, _, angles, _ = M._mvn(path)
    labels = [j[0] for j in joints]
    demo = _quiet_ingest([path], skeleton="mvn", steps=0).demonstration
    col = {n: i for i, n in enumerate(demo.joint_names)}
    return demo.time, {side: (np.degrees(demo.angles[:, col[f"{side[0]}_elbow_flexion"]]),
                              angles[:, labels.index(f"j{side.capitalize()}Elbow"), 2])
                       for side in ("left", "right")}


def figures(folder: Path, methods) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(methods), 1, figsize=(8, 7), sharex=True)
    for ax, (label, (t, f, x, z, _)) in zip(axes, methods.items()):
        ax.plot(t, f, label="flexion (y)")
        ax.plot(t, x, label="x (ab/adduction)")
        ax.plot(t, z, label="z (rotation)")
        ax.set_title(f"knee, heading {label}", fontsize=9)
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3, loc="upper left")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(folder / "knee-heading.png", dpi=90)
    plt.close(fig)
    t, sides = elbows()
    fig, ax = plt.subplots(figsize=(8, 3))
    for side, (ours, mvn) in sides.items():
        ax.plot(t, ours, label=f"{side} elbow, gesturecli (file frames)")
        ax.plot(t, mvn, "--", label=f"{side} elbow, MVN jointAngleXZY flexion")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("deg")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(folder / "elbow-mvn.png", dpi=90)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, help="folder to write the PNG figures to")
    args = parser.parse_args()
    if not REAL.is_dir():
        sys.exit(f"no real-data folder at {REAL}")
    methods = knee_methods()
    print("## Knee of the real thigh/shank pair\n")
    print(knee_table(methods))
    print(f"\nfacing invariance (3 turns of every sensor about the vertical): largest angle change "
          f"{facing_invariance():.2g} deg\n")
    print("## MVN agreement (largest difference over the 112 normal frames, deg)\n")
    for lab, err in mvn_agreement().items():
        print(f"- {lab}: {err:.4f}")
    _, sides = elbows()
    for side, (ours, mvn) in sides.items():
        print(f"\n{side} elbow flexion, gesturecli (mvn skeleton, file frames) - MVN jointAngleXZY flexion: "
              f"mean {np.mean(ours - mvn):+.1f} deg, largest {np.max(np.abs(ours - mvn)):.1f} deg; "
              f"gesturecli {ours.min():.1f} to {ours.max():.1f} deg")
    if args.figures:
        args.figures.mkdir(parents=True, exist_ok=True)
        figures(args.figures, methods)
        print(f"\nfigures written to {args.figures}")


if __name__ == "__main__":
    main()
