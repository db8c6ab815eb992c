"""The command line's runtime: builds the command tree (only the command being run is imported and
built, :class:`~gesturecli.cli.common.LazyGroup`), runs the command in one output transaction,
and maps what happens to the documented exit codes (docs/cli.md#exit-codes).

It owns the process plumbing: standard output that fails cleanly, Ctrl-C, warnings on one line,
numpy's BLAS on one thread; :func:`main` restores all of it when it returns.
"""

from __future__ import annotations

import errno
import io
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Optional

import typer

from gesturecli.cli.common import app, one_line
from gesturecli.cli.limits import bound_own_options, option_of
from gesturecli.errors import (
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OUTPUT,
    EXIT_TERMINATED,
    GestureError,
    OutputError,
    Terminated,
)


def _show_warning(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
    sys.stderr.write(f"warning: {one_line(message)}\n")


def _command():
    """The click command tree of :data:`app`: the root group, whose commands are imported, built
    and bounded when looked up (:class:`~gesturecli.cli.common.LazyGroup`), its own options bounded.

    Built from a copy of :data:`app` without its commands, which the group builds as they are
    looked up: typer would build every command of the modules imported so far (every one in a
    program that runs :func:`main` again).
    """
    import copy

    root = copy.copy(app)
    root.registered_commands, root.registered_groups = [], []
    cmd = typer.main.get_command(root)
    bound_own_options(cmd, "")
    return cmd


class _PipeClosed(Exception):
    """The reader of standard output went away (``| head -1``): ``main`` ends quietly.

    Not an :class:`OSError`, so that click does not turn it into its own exit code 1.
    """


class _Stdout:
    """Standard output that turns a failed write (closed, disk full) into an :class:`OutputError`.

    A closed pipe becomes :class:`_PipeClosed`, which ``main`` ends quietly.
    """

    def __init__(self, stream) -> None:
        self._stream = stream

    def _fail(self, exc: Optional[OSError]):
        why = "it is closed" if exc is None else (exc.strerror or str(exc))
        return OutputError(f"cannot write to standard output: {why}")

    def write(self, text: str) -> int:
        if self._stream is None:
            raise self._fail(None)
        try:
            raw = getattr(self._stream, "buffer", None)
            if not isinstance(raw, io.RawIOBase):
                return self._stream.write(text)
            return self._write_raw(raw, text)
        except BrokenPipeError:
            raise _PipeClosed() from None
        except (OSError, ValueError) as exc:
            raise self._fail(exc if isinstance(exc, OSError) else None) from exc

    def _write_raw(self, raw: io.RawIOBase, text: str) -> int:
        """Write all of ``text`` to an unbuffered binary layer (``python -u``, ``PYTHONUNBUFFERED``).

        There the text layer writes once and ignores a short count: a reader that goes away
        mid-write (``| head -1``), or a signal, would lose the rest silently and the command would
        say it wrote it. Writing until every byte is taken raises on the closed pipe instead.
        """
        self._stream.flush()
        view = memoryview(text.encode(self._stream.encoding or "utf-8", self._stream.errors or "strict"))
        while view:
            n = raw.write(view)
            if n is None:  # a non-blocking descriptor that is full: wait until it takes more
                import select

                select.select([], [raw.fileno()], [])
                continue
            view = view[n:]
        return len(text)

    def flush(self) -> None:
        if self._stream is None:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            raise _PipeClosed() from None
        except (OSError, ValueError) as exc:
            raise self._fail(exc if isinstance(exc, OSError) else None) from exc

    def isatty(self) -> bool:
        return self._stream is not None and self._stream.isatty()

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError(9, "standard output is closed")
        return self._stream.fileno()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _quiet_stdout() -> None:
    """Point file descriptor 1 at /dev/null so the interpreter's last flush cannot fail again."""
    import contextlib

    with contextlib.suppress(OSError, ValueError):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, 1)
        os.close(fd)


class _Failed(Exception):
    """A command returned a non-zero exit code: its outputs are not committed."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


_LOST_INTERRUPTS: list = []


def _unraisable(args) -> None:
    """A Ctrl-C that landed where Python cannot raise it (a finaliser): remember it, print nothing."""
    if isinstance(args.exc_value, KeyboardInterrupt):
        _LOST_INTERRUPTS.append(args.exc_value)
        return
    sys.__unraisablehook__(args)


def _show_click_error(exc) -> None:
    """A usage error of the option parser as one ``error:`` line, with where to find help."""
    ctx = getattr(exc, "ctx", None)
    hint = f" (see '{ctx.command_path} -h')" if ctx is not None else ""
    message = one_line(" ".join(exc.format_message().split()))
    sys.stderr.write(f"error: {message}{hint}\n")


def _catch_interrupts() -> None:
    """Ctrl-C raises KeyboardInterrupt as usual, SIGTERM raises :class:`Terminated` (a
    KeyboardInterrupt), and each is remembered even if a library swallows it.

    A signal whose handler is not Python's default (ignored in a background job, or handled by
    whoever embeds us) is left alone.
    """
    import signal

    def on_interrupt(signum, frame):  # noqa: ARG001
        exc = Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
        _LOST_INTERRUPTS.append(exc)
        raise exc

    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, on_interrupt)
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, on_interrupt)


_PATH_OPTIONS = ("-o", "--output", "--plot", "--save-models", "--beside", "--urdf", "--joint-map",
                 "--calibration")


def _refuse_empty_paths(args: list[str]) -> None:
    """Refuse ``-o ''`` (click would read an empty path as the current folder)."""
    from gesturecli.errors import UsageError

    for prev, arg in zip(["", *args], args):
        name, eq, value = arg.partition("=")
        if (arg == "" and prev in _PATH_OPTIONS) or (eq and name in _PATH_OPTIONS and value == ""):
            raise UsageError(f"{prev if arg == '' else name} needs a file name, got ''")


_NUMPY_WARNINGS = r"(invalid value|divide by zero|overflow|underflow) encountered"


#: The environment variables OpenBLAS reads its number of threads from, in its order.
_BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def _one_blas_thread() -> bool:
    """Run numpy's BLAS (OpenBLAS) on one thread, unless the user chose a number of threads.

    gesturecli's matrices are small (D + 1 <= 11 rows): OpenBLAS's thread pool costs more than it
    gives, at start-up (about 50 ms to start the pool when numpy is imported) and in every product
    (its threads spin between calls), and ``--jobs`` already runs one process per core. Results
    are the same either way. Only possible before numpy is imported; the worker processes inherit it.

    Returns
    -------
    bool
        Whether it set ``OPENBLAS_NUM_THREADS`` (:func:`main` removes it again when it returns).
    """
    if "numpy" not in sys.modules and not any(v in os.environ for v in _BLAS_THREAD_VARIABLES):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        return True
    return False


def main(argv: list[str] | None = None) -> None:
    """Run the command line; exit with the documented code.

    Every command runs in one :func:`gesturecli.fileio.transaction`: its outputs appear together
    at its end, and none when it fails or is interrupted. numpy's BLAS runs on one thread
    (:func:`_one_blas_thread`). Called as a library, ``main`` leaves the process as it found it
    when it returns or raises :class:`SystemExit`: the SIGINT and SIGTERM handlers, ``warnings.showwarning``
    and the warning filters, ``sys.unraisablehook``, ``sys.stdout`` and the environment
    (``OPENBLAS_NUM_THREADS``) are restored.
    """
    import signal
    import threading

    set_blas = _one_blas_thread()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    unraisablehook = sys.unraisablehook
    _LOST_INTERRUPTS.clear()
    try:
        with warnings.catch_warnings():  # restores showwarning and the filters
            try:
                _main(argv)
            except KeyboardInterrupt as exc:  # before the command's own handling was in place, or after it
                sys.exit(_interrupted(exc))
    finally:
        sys.unraisablehook = unraisablehook
        if threading.current_thread() is threading.main_thread():
            for sig, handler in handlers.items():
                if handler is not None and signal.getsignal(sig) is not handler:
                    signal.signal(sig, handler)
        if set_blas:
            os.environ.pop("OPENBLAS_NUM_THREADS", None)


def _main(argv: list[str] | None) -> None:
    """Run the command in a transaction, with gesturecli's warnings, interrupts and standard output."""
    warnings.showwarning = _show_warning
    sys.unraisablehook = _unraisable
    _catch_interrupts()
    # numpy's floating-point warnings say nothing a user can act on: the values they flag are
    # checked where they matter (finite data, models checked on read) and refused with a reason.
    warnings.filterwarnings("ignore", message=_NUMPY_WARNINGS, category=RuntimeWarning)
    debug = bool(os.environ.get("GESTURECLI_DEBUG"))
    original_stdout = sys.stdout
    sys.stdout = _Stdout(sys.stdout)  # type: ignore[assignment]
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        code = _run(args)
    except (Exception, KeyboardInterrupt) as exc:
        code = _failure_code(exc, debug, args)
    if isinstance(sys.stdout, _Stdout):
        sys.stdout = original_stdout
    sys.exit(code)


def _run(args: list[str]) -> int:
    """The command's exit code; its outputs are committed only when it succeeds."""
    from gesturecli import fileio

    _refuse_empty_paths(args)
    with fileio.transaction():
        rv = _command()(args=args, prog_name="gesturecli", standalone_mode=False)
        code = rv if isinstance(rv, int) else 0
        if _LOST_INTERRUPTS:
            raise KeyboardInterrupt
        if code != 0:  # typer returns Ctrl-C as 130: no output is committed
            raise _Failed(code)
    sys.stdout.flush()
    return code


def _interrupted(exc: BaseException | None = None) -> int:
    """Say that the command was stopped (Ctrl-C, or SIGTERM: :class:`Terminated`); its exit code."""
    if isinstance(exc, Terminated) or any(isinstance(e, Terminated) for e in _LOST_INTERRUPTS):
        sys.stderr.write("terminated: no output was written\n")
        return EXIT_TERMINATED
    sys.stderr.write("interrupted: no output was written\n")
    return EXIT_INTERRUPTED


def _failure_code(exc: BaseException, debug: bool, args: Sequence[str] = ()) -> int:
    """Say in one line why the command failed (re-raise with ``debug`` for a traceback); its exit code.

    ``args`` are the command line's arguments: an operating system error about one of the paths
    they give is the user's (:func:`_path_error_code`), not an internal error.
    """
    from typer import Abort, Exit

    ClickException = _click_exception()

    if isinstance(exc, _Failed):
        return _interrupted() if exc.code == EXIT_INTERRUPTED else exc.code
    if isinstance(exc, Exit):
        return exc.exit_code
    if isinstance(exc, ClickException):
        if type(exc).__name__ == "NoArgsIsHelpError":  # no arguments: the help, on stdout as with --help
            sys.stdout.write(exc.ctx.get_help() + "\n")
        else:
            _show_click_error(exc)
        return exc.exit_code
    if isinstance(exc, GestureError):
        return _gesture_error_code(exc, debug)
    if isinstance(exc, (KeyboardInterrupt, Abort)):
        return _interrupted(exc)
    if isinstance(exc, (BrokenPipeError, _PipeClosed)):
        _quiet_stdout()
        return 0
    if isinstance(exc, MemoryError):
        sys.stderr.write("error: out of memory\n")
        return EXIT_INTERNAL
    if _LOST_INTERRUPTS:  # Ctrl-C turned into another exception by a library (matplotlib does)
        return _interrupted()
    if debug:
        raise exc
    if isinstance(exc, OSError) and (code := _path_error_code(exc, args)) is not None:
        return code
    sys.stderr.write(
        f"internal error: {type(exc).__name__}: {one_line(exc)} "
        "(a bug in gesturecli; rerun with GESTURECLI_DEBUG=1 for the traceback and report it)\n"
    )
    return EXIT_INTERNAL


#: Options whose value is a path the command writes (a file or a folder).
_OUTPUT_OPTIONS = ("-o", "--output", "--plot", "--save-models")
#: Errors of the operating system that say what is wrong with a path, not with gesturecli.
_PATH_ERRNOS = frozenset({errno.ENAMETOOLONG, errno.ELOOP, errno.ENOENT, errno.ENOTDIR, errno.EISDIR,
                          errno.EACCES, errno.EPERM})


def _path_error_code(exc: OSError, args: Sequence[str]) -> Optional[int]:
    """``error: cannot read|write PATH: reason`` for an OS error about a path of ``args``; its code.

    Whichever library met it (``pathlib.Path.is_dir`` raises on a name longer than the
    filesystem's 255 bytes), an error about a path the user gave is theirs: exit 7 when the path
    is (inside) the value of an output option, else 3. None for an error about any other file.
    """
    if exc.errno not in _PATH_ERRNOS or exc.filename is None:
        return None
    name = os.path.normpath(os.fsdecode(exc.filename))

    def names(given: str) -> bool:
        given = os.path.normpath(given) if given else ""
        return bool(given) and (name == given or name.startswith(given.rstrip(os.sep) + os.sep))

    outputs = [value for option, value in zip(["", *args], args) if option in _OUTPUT_OPTIONS]
    outputs += [value for option, eq, value in (a.partition("=") for a in args) if eq and option in _OUTPUT_OPTIONS]
    if any(names(o) for o in outputs):
        code, verb = EXIT_OUTPUT, "write"
    elif any(names(a.partition("=")[2] if a.startswith("--") else a) for a in args):
        code, verb = EXIT_INPUT, "read"
    else:
        return None
    sys.stderr.write(f"error: cannot {verb} {one_line(name)}: {exc.strerror or exc}\n")
    return code


def _click_exception() -> type:
    """The base class of the option parser's errors: ``typer.TyperException``, from which the
    click that typer (0.27.2 to 0.28, pyproject.toml) carries inside derives its errors."""
    return typer.TyperException


def _gesture_error_code(exc: GestureError, debug: bool) -> int:
    """An error the user can cause: ``error: ...`` and its documented exit code."""
    if _LOST_INTERRUPTS:  # Ctrl-C turned into an error by a reader that catches everything
        code = _interrupted()
    elif debug:
        raise exc
    else:
        from gesturecli.errors import ParameterError  # SettingError is one

        said = f"{option_of(exc.parameter)} {exc.detail}" if isinstance(exc, ParameterError) else exc
        sys.stderr.write(f"error: {one_line(said)}\n")
        code = exc.exit_code
    if isinstance(exc, OutputError) and "standard output" in str(exc):
        _quiet_stdout()
    return code
