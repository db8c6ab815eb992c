"""The whole paper experiment end to end on the committed sample data.

Ten gestures, six demonstrations each (three motion-sensor recordings, three kinesthetic ones, in
their real formats), ingested by the real readers, then the evaluation protocol with the three
methods (batch, direct, generative). Compared in the same run with the protocol restricted to
batch training, the obvious alternative that keeps every demonstration.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_data"


def _inputs(folder: Path) -> list[tuple[list[Path], dict]]:
    """The six recordings of a gesture folder and their ingest options, as in mk/demo.mk."""
    sensors = {"trim_still": True, "calibration_frames": 40, "heading": "world"}
    xsens = dict(sensors, skeleton=SAMPLE / "xsens-sensors.toml")
    return [
        ([folder / "1-imu"], sensors),
        ([folder / "2-xsens"], xsens),
        ([folder / "3-imu.bag"], sensors),
        ([folder / "4-joints.bag"], {"trim_still": True}),
        ([folder / "5-joints"], {"trim_still": True}),
        ([folder / "6-joints.bag"], {"trim_still": True}),
    ]


def run(quick: bool = False) -> list[dict]:
    from gesturecli.evaluate import ProtocolSettings, run_protocols
    from gesturecli.ingest.pipeline import ingest

    folders = sorted(p for p in SAMPLE.glob("[0-9][0-9]-*") if p.is_dir())
    if quick:
        folders = folders[:3]
    if not folders:
        return []
    t0 = time.perf_counter()
    groups = {}
    n_files = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for folder in folders:
            demos = []
            for paths, opts in _inputs(folder):
                demos.append(ingest(paths, gesture=folder.name, **opts).demonstration)
                n_files += 1
            groups[folder.name] = demos
        t_ingest = time.perf_counter() - t0
        settings = ProtocolSettings(seed=1)
        t1 = time.perf_counter()
        run_protocols(groups, ("batch", "direct", "generative"), settings)
        t_all = time.perf_counter() - t1
        t2 = time.perf_counter()
        run_protocols(groups, ("batch",), settings)
        t_batch = time.perf_counter() - t2
    n = len(folders)
    return [
        {"benchmark": f"paper experiment: ingest {n_files} recordings + protocol, {n} gestures x 6 demos, "
                      "3 methods", "ours": t_ingest + t_all,
         "alternative": "ingest + protocol with batch training only", "theirs": t_ingest + t_batch, "unit": "s",
         "note": f"ingest {t_ingest:.1f} s; protocol 3 methods {t_all:.1f} s vs batch only {t_batch:.1f} s"},
    ]
