"""Saved protocol results: read back from their JSON data, merged across runs, grouped by gesture.

Runs on some gestures each (shards, ``evaluate merge``) are merged into one
:class:`~gesturecli.evaluate_protocol.ProtocolSummary` only when their
settings agree. Re-exported by :mod:`gesturecli.evaluate`. Pure computation,
no file I/O (the JSON is read by :mod:`gesturecli.storage`, written by :mod:`gesturecli.display`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gesturecli.defaults import LEGACY_ALIGNMENT
from gesturecli.demonstration import Demonstration
from gesturecli.errors import DataError, InputError, SettingError
from gesturecli.evaluate_protocol import (
    FirstModelChoice,
    ProtocolResult,
    ProtocolSettings,
    ProtocolSummary,
    parse_methods,
)

# ----------------------------------------------------------------------------- saved results


def _settings_from_dict(data: dict) -> ProtocolSettings:
    """ProtocolSettings from :meth:`ProtocolSettings.to_dict`'s output; DataError on other keys."""
    expected = set(ProtocolSettings.__dataclass_fields__)
    if isinstance(data, dict):  # results written before issue 26: a plain PCA, no time alignment
        data = {"alignment": LEGACY_ALIGNMENT, "residual": False, **data}
    if not isinstance(data, dict) or set(data) != expected:
        got = set(data) if isinstance(data, dict) else set()
        raise DataError(f"settings: expected the keys {', '.join(sorted(expected))}"
                        + (f"; missing {', '.join(sorted(expected - got))}" if expected - got else "")
                        + (f"; unknown {', '.join(sorted(got - expected))}" if got - expected else ""))
    return ProtocolSettings(**data)


def result_from_dict(data: dict, methods: tuple[str, ...], settings: ProtocolSettings) -> ProtocolResult:
    """A gesture's result from :meth:`ProtocolResult.to_dict`'s output (without models or datapoints).

    Raises
    ------
    KeyError, TypeError, ValueError
        When ``data`` is not such an output.
    """
    return ProtocolResult(
        gesture=str(data["gesture"]),
        sources=tuple(str(x) for x in data["demonstrations"]),
        methods=methods,
        settings=settings,
        choice=FirstModelChoice(int(data["latent_dims"]), float(data["retained_variance"]),
                                int(data["n_components"])),
        models={},
        data=(),
        nll={m: np.asarray(data["nll"][m], dtype=float).reshape(len(data["demonstrations"]), -1)
             for m in methods},
        recognised={m: tuple(None if v is None else bool(v) for v in data["recognised"][m])
                    for m in methods},
        seconds={m: np.asarray(data["seconds"][m], dtype=float) for m in methods},
        filled_joints=tuple(tuple(str(j) for j in f) for f in data["filled_joints"]),
    )


def summary_from_dict(data: dict) -> ProtocolSummary:
    """A summary from :meth:`ProtocolSummary.to_dict`'s output (the ``--format json`` results).

    The models and datapoints are not in it: the tables, the JSON and the
    figures over gestures (Fig. 4, 5) can be made again, not Fig. 3 or 6.

    Raises
    ------
    DataError
        When ``data`` is not such an output (the message says what is wrong).
    """
    try:
        methods = parse_methods(list(data["methods"]))
        settings = _settings_from_dict(data["settings"])
        results = {g: result_from_dict(r, methods, settings) for g, r in data["gestures"].items()}
    except DataError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, SettingError) as exc:
        raise DataError(f"not the JSON results of 'evaluate protocol' ({type(exc).__name__}: {exc})") from exc
    if not results:
        raise DataError("the results hold no gesture")
    return ProtocolSummary(results=results, methods=methods, settings=settings)


def summary_from_results(label: str, data: dict) -> ProtocolSummary:
    """:func:`summary_from_dict` of results read from ``label`` (a file,
    ``storage.read_protocol_results``): what is wrong with them is an
    :class:`InputError` naming it."""
    try:
        return summary_from_dict(data)
    except DataError as exc:
        raise InputError(f"{label}: {exc}") from exc


def _setting_differences(a: ProtocolSettings, b: ProtocolSettings) -> str:
    """``name a vs b`` for each setting that differs."""
    da, db = a.to_dict(), b.to_dict()
    return ", ".join(f"{k} {da[k]!r} vs {db[k]!r}" for k in da if da[k] != db[k])


def merge_summaries(parts: Sequence[tuple[str, ProtocolSummary]]) -> ProtocolSummary:
    """One summary of the gestures of several protocol runs, in the order given.

    Equal to the summary of one run over all those gestures (timings apart:
    each run measured its own).

    Parameters
    ----------
    parts : sequence of (label, ProtocolSummary)
        The label (a file name) names a part in error messages.

    Raises
    ------
    DataError
        When the runs differ in settings, methods or number of
        demonstrations, or a gesture is in two of them.
    """
    if not parts:
        raise DataError("no results given")
    first_label, first = parts[0]
    results: dict[str, ProtocolResult] = {}
    where: dict[str, str] = {}
    for label, part in parts:
        if part.settings != first.settings:
            raise DataError(f"{label} was run with other settings than {first_label}: "
                            f"{_setting_differences(part.settings, first.settings)}")
        if part.methods != first.methods:
            raise DataError(f"{label} compares the methods {', '.join(part.methods)}, {first_label} "
                            f"{', '.join(first.methods)}; run every gesture with the same --methods")
        if part.n_demonstrations != first.n_demonstrations:
            raise DataError(f"{label} has {part.n_demonstrations} demonstrations per gesture, "
                            f"{first_label} {first.n_demonstrations}; the averages over gestures need "
                            "the same number for each")
        for g, r in part.results.items():
            if g in results:
                raise DataError(f"gesture {g!r} is in {where[g]} and in {label}; give each gesture once")
            results[g], where[g] = r, label
    return ProtocolSummary(results=results, methods=first.methods, settings=first.settings)


def group_by_gesture(
    items: Sequence[tuple[str, Demonstration]], default: str = "unnamed"
) -> dict[str, list[tuple[str, Demonstration]]]:
    """Group (label, demonstration) pairs by the demonstrations' gesture label.

    Groups come in order of first appearance and keep the given order within;
    a demonstration without a label goes to ``default``.
    """
    out: dict[str, list[tuple[str, Demonstration]]] = {}
    for label, demo in items:
        out.setdefault(demo.gesture or default, []).append((label, demo))
    return out
