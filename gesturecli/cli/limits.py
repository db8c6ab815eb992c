"""The bounds of the numeric options (docs/cli.md#limits) and the option each setting comes from.
"""

from __future__ import annotations

#: Bounds of numeric options, by option name, then (command, name): what each command can do.
#: Documented in docs/cli.md#limits; a value outside is a usage error (exit 2). Every float
#: option must also be finite.
#: The bounds of the numeric options that no settings object checks (the options of ``fit`` and
#: ``evaluate protocol`` that :class:`~gesturecli.defaults.FitSettings` and
#: ``evaluate.ProtocolSettings`` hold are checked there, :data:`_SETTINGS_OPTIONS`).
_LIMITS: dict = {
    "seed": (0, 2**64 - 1),
    "samples": (1, 1_000),
    "alpha": (1e-9, 1.0),
    "fps": (0.01, 1_000.0),
    "frames": (1, 100_000),
    "fig3_dim": (1, 1_000),
    "camera_pitch": (-90.0, 90.0),
    "camera_yaw": (-360.0, 360.0),
    "camera_distance": (1e-3, 1e3),
    "camera_height": (-1e3, 1e3),
    "rest_speed": (0.0, 1e6),
    "rest_time": (0.0, 3600.0),
    "min_duration": (0.0, 86_400.0),
    ("render", "steps"): (2, 100_000),
    ("reproduce", "steps"): (2, 100_000),
    ("reproduce", "duration"): (1e-3, 86_400.0),
    ("reproduce", "speed"): (1e-3, 1e3),
    ("reproduce", "rejoin"): (1e-6, 86_400.0),
    ("render", "duration"): (1e-3, 86_400.0),
    ("render", "speed"): (1e-3, 1e3),
    ("render", "rejoin"): (1e-6, 86_400.0),
}


#: The options of each command that its settings object validates (``bounded`` leaves them be).
_SETTINGS_OPTIONS: dict[str, frozenset] = {
    "fit": frozenset({"steps", "variance", "latent_dims", "kmax", "seed", "reg_covar", "tol", "max_iter",
                      "reg_fraction", "n_init"}),
    "protocol": frozenset({"steps", "variance", "latent_dims", "kmax", "seed", "reg_covar", "tol",
                           "reg_fraction", "n_init", "samples"}),
    "ingest": frozenset({"steps", "calibration_frames", "max_gap", "rate", "jobs", "start", "end"}),
}

#: The command line's option of each setting whose name is not the option's
#: (:class:`~gesturecli.errors.ParameterError` and ``SettingError`` name parameters; the others are
#: ``--`` + the name).
_OPTION_OF_SETTING = {"n_latent": "--latent-dims", "n_components": "--components", "n_samples": "--samples",
                      "fmt": "--format", "calibration_mode": "--calibration",
                      "gestures": "--gesture"}  # protocol_inputs.protocol_groups (its ``gesture`` is --gesture too)


def option_of(setting: str) -> str:
    """The command-line option a setting comes from: ``n_latent`` -> ``--latent-dims``."""
    return _OPTION_OF_SETTING.get(setting, "--" + setting.replace("_", "-"))


def _limits_for(command: str, name: str):
    return _LIMITS.get((command, name), _LIMITS.get(name))


def bounded(command: str, param) -> None:
    """Make ``param`` (a click parameter) refuse non-finite floats and values outside :data:`_LIMITS`."""
    import math

    from gesturecli.errors import UsageError

    if (param.name or "") in _SETTINGS_OPTIONS.get(command, ()):
        return
    limits = _limits_for(command, param.name or "")
    previous = param.callback

    def check(ctx, par, value):
        values = value if isinstance(value, (list, tuple)) else [value]
        opt = max(getattr(par, "opts", None) or [par.name or "?"], key=len)
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise UsageError(f"{opt} {v}: must be a finite number")
            if limits is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
                lo, hi = limits
                if not lo <= v <= hi:
                    raise UsageError(f"{opt} {v}: must be between {lo:g} and {hi:g}" if isinstance(lo, float)
                                     else f"{opt} {v}: must be between {lo} and {hi}")
        return previous(ctx, par, value) if previous is not None else value

    param.callback = check


def bound_options(command, name: str) -> None:
    """Bound the numeric options (:func:`bounded`) of ``command``, the click command ``name`` of
    ``gesturecli``, and of its own commands (a group's: ``evaluate protocol`` is ``protocol``)."""
    for sub_name, sub in getattr(command, "commands", {}).items():
        bound_options(sub, sub_name)
    bound_own_options(command, name)


def bound_own_options(command, name: str) -> None:
    """Bound the numeric options of ``command`` itself, not of its commands (eager ones, such as
    ``--version`` and ``--help``, are left as they are)."""
    for param in getattr(command, "params", []):
        if not getattr(param, "is_eager", False):
            bounded(name, param)
