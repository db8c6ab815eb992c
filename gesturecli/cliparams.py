"""Command-line values converted without pydantic, so that a short command starts fast.

typer 0.2x converts every option value through a pydantic ``TypeAdapter``; importing pydantic
and building the adapters costs about as much as importing numpy, paid by every command before
it starts. The command line's options are all plain (``str``, ``int``, ``float``, ``bool``,
``Path``, an ``Enum`` of choices, or a list of those), so :func:`install` gives each such
parameter a converter of its own, written to accept and refuse exactly what typer's does with the
same messages (``tests/test_cli_core.py`` compares the two). Parameters of any other type, and
typer versions without that conversion layer (before 0.2x, click converts), are left as they are.
"""

from __future__ import annotations

import re
from enum import Enum
from pathlib import Path
from typing import Any, get_args, get_origin

#: Integers as pydantic's lax mode reads them: ASCII digits, ``_`` between digits, ``.0`` allowed.
_INT = re.compile(r"[+-]?[0-9]+(?:_[0-9]+)*(?:\.0+)?")
#: Numbers Python's ``float`` reads; only ASCII (``float`` also reads other scripts' digits).
_ASCII = re.compile(r"[\x20-\x7e]*")
INT_MESSAGE = "Input should be a valid integer, unable to parse string as an integer"
FLOAT_MESSAGE = "Input should be a valid number, unable to parse string as a number"
BOOL_MESSAGE = "Input should be a valid boolean, unable to interpret input"
_TRUE = ("1", "on", "t", "true", "y", "yes")
_FALSE = ("", "0", "off", "f", "false", "n", "no")


def parse_int(value: Any) -> int:
    """An integer option value; ValueError with typer's message if it is not one."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    text = str(value).strip()
    if not _INT.fullmatch(text):
        raise ValueError(INT_MESSAGE)
    return int(text.split(".")[0])


def parse_float(value: Any) -> float:
    """A number option value; ValueError with typer's message if it is not one."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    text = str(value).strip()
    try:
        if not _ASCII.fullmatch(text):
            raise ValueError(text)
        return float(text)
    except ValueError:
        raise ValueError(FLOAT_MESSAGE) from None


def parse_bool(value: Any) -> bool:
    """A boolean option value (true/false, yes/no, on/off, 1/0, t/f, y/n); ValueError if not one."""
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    raise ValueError(BOOL_MESSAGE)


_PARSERS = {int: parse_int, float: parse_float, bool: parse_bool}


def _leaf(annotation: Any):
    """The converter of one value of ``annotation`` (a function of value, param, ctx), or None."""
    from typer._param_types import coerce_cli_choice, coerce_cli_path

    if annotation in _PARSERS:
        parse = _PARSERS[annotation]
        return lambda value, _param, _ctx: parse(value)
    if annotation is str:
        return lambda value, _param, _ctx: value if isinstance(value, str) else str(value)
    if annotation is Path:
        return lambda value, param, ctx: coerce_cli_path(
            value if isinstance(value, Path) else Path(value), param.type_descriptor.parameter_info,
            path_type=Path, param=param, ctx=ctx)
    if isinstance(annotation, type) and issubclass(annotation, Enum):
        def choice(value, param, ctx):
            try:
                return coerce_cli_choice(value, choices=list(annotation), ctx=ctx,
                                         case_sensitive=param.type_descriptor.parameter_info.case_sensitive)
            except ValueError as exc:
                raise ValueError(f"Value error, {exc}") from None
        return choice
    return None


def _converter(descriptor) -> Any:
    """A typer ``RuntimeParam`` converting values of ``descriptor``'s annotation, or None."""
    from typer._click.exceptions import BadParameter
    from typer._coercion import RuntimeParam

    annotation, info = descriptor.annotation, descriptor.parameter_info
    if (info.parser is not None or getattr(info, "click_type", None) is not None or descriptor.is_file
            or getattr(info, "min", None) is not None or getattr(info, "max", None) is not None):
        return None
    many = get_origin(annotation) is list
    leaf = _leaf(get_args(annotation)[0] if many else annotation)
    if leaf is None:
        return None

    class _Plain(RuntimeParam):
        def _coerce_value(self, value, param, ctx):
            try:
                if many:
                    return [leaf(v, param, ctx) for v in (value if isinstance(value, (list, tuple)) else [value])]
                return leaf(value, param, ctx)
            except ValueError as exc:
                raise BadParameter(str(exc), ctx=ctx, param=param) from None

    return _Plain(parameter_info=info, annotation=annotation)


def install_all(command, help_names: list[str]) -> None:
    """:func:`install` on every parameter of a click command and its subcommands, help options included."""
    from typer._click import Context

    for sub in getattr(command, "commands", {}).values():
        install_all(sub, help_names)
    help_option = command.get_help_option(Context(command, help_option_names=help_names))
    for param in [*command.params, *([help_option] if help_option is not None else [])]:
        install(param)


def install(param) -> None:
    """Give a typer parameter (a click parameter) the pydantic-free converter, where one applies."""
    if getattr(param, "_runtime_param", "absent") is not None or not hasattr(param, "type_descriptor"):
        return  # an older typer (click converts), or a converter already chosen
    try:
        converter = _converter(param.type_descriptor)
    except ImportError:  # pragma: no cover - a typer whose private layout differs: keep its own
        return
    if converter is not None:
        param._runtime_param = converter
