"""The ``sample-data`` command: synthetic demonstrations of the shipped gestures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from gesturecli.cli.common import app, check_output, note, summary

# ----------------------------------------------------------------------------- sample-data


@app.command(
    "sample-data",
    short_help=summary("sample-data"),
    epilog=(
        "Examples: gesturecli sample-data sample_data --seed 0\n\n"
        "gesturecli sample-data /tmp/two --gestures cancel-score,time-in\n\n"
        "gesturecli sample-data out/heldback --held-back\n\n"
        "gesturecli sample-data /tmp/styles --styles\n\n"
        "Gestures, formats and the simulation: docs/sample-data.md."
    ),
)
def sample_data_command(
    out_dir: Annotated[Path, typer.Argument(metavar="OUT_DIR", help="Folder to write (created if missing).")],
    seed: Annotated[int, typer.Option(help="Seed of every random draw; the same seed writes the same bytes.")] = 0,
    gestures: Annotated[Optional[str], typer.Option(
        help="Comma-separated gesture names or IDs (default: all ten).")] = None,
    held_back: Annotated[bool, typer.Option(
        "--held-back", help="Write the held-back demonstration of each gesture (slot 7) instead of the "
        "six training ones.")] = False,
    styles: Annotated[bool, typer.Option(
        "--styles", help="Each demonstration in a style of its own: tempo 0.6x-1.6x, amplitude "
        "0.7x-1.3x, pauses, larger posture offsets (docs/sample-data.md#styles).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")] = False,
) -> None:
    """Simulate ten basketball officials' signals, recorded by motion sensors and kinesthetically."""
    from gesturecli.sampledata.generate import generate

    check_output(out_dir, folder=True)
    wanted = [g.strip() for g in gestures.split(",") if g.strip()] if gestures else None
    _check_gesture_names(wanted or [])
    from gesturecli import display

    with display.progress(quiet) as bar:
        entries = generate(out_dir, seed=seed, gestures=wanted, held_back=held_back, progress=bar.report,
                           styles=styles)
    n_gestures = len({e["gesture"] for e in entries})
    note(f"wrote {len(entries)} demonstrations of {n_gestures} gesture(s) to {out_dir} "
          f"(seed {seed}); see {out_dir / 'README.md'}", quiet)


def _check_gesture_names(names: list[str]) -> None:
    """Refuse a ``sample-data --gestures`` value that names no gesture (usage, exit 2)."""
    from gesturecli.errors import DataError, UsageError
    from gesturecli.sampledata.gestures import get_gesture

    for name in names:
        try:
            get_gesture(name)
        except DataError as exc:
            raise UsageError(f"--gestures: {exc}") from None


