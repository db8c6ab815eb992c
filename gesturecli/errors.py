"""Exceptions with the exit codes the command line returns.

Every error a user can cause is a :class:`GestureError` subclass carrying an
``exit_code``; the CLI prints ``error: <message>`` on one line and exits with
that code. The table is documented in ``docs/cli.md``.

======  ============================  ==============================================
code    exception                     meaning
======  ============================  ==============================================
0       -                             success
1       (unexpected)                  internal error, a bug: please report it
2       :class:`UsageError`           bad command-line usage (unknown option, an
                                      invalid or out-of-range value, an output that
                                      is one of the inputs); :class:`SettingError`,
                                      a setting refused by its settings object
3       :class:`InputError`           an input file is missing, unreadable or of
                                      the wrong format or version
4       :class:`DataError`            the data cannot be used: NaN/Inf, joints that
                                      do not match, too few points for the model
5       :class:`NumericalError`       the numerical method failed (singular
                                      covariance, EM diverged)
6       :class:`NotRecognisedError`   the demonstration is not recognised by any
                                      model (``classify``) or by the model to
                                      update (``update`` without ``--force``)
7       :class:`OutputError`          an output file cannot be written
130     -                             interrupted (Ctrl-C); outputs left untouched
143     :class:`Terminated`           stopped by SIGTERM (``kill``, a batch queue's
                                      time limit); outputs left untouched
======  ============================  ==============================================
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INPUT = 3
EXIT_DATA = 4
EXIT_NUMERICAL = 5
EXIT_NOT_RECOGNISED = 6
EXIT_OUTPUT = 7
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143  # 128 + SIGTERM, as a shell reports a process SIGTERM ended


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill PID``, ``timeout``, a batch queue ending a job): the command stops as on Ctrl-C.

    A :class:`KeyboardInterrupt`, so that everything that stops cleanly on Ctrl-C (the output
    transaction, the worker pool) does so on SIGTERM too; the exit code is :data:`EXIT_TERMINATED`.
    """


class GestureError(Exception):
    """Base class of the errors a user can cause; ``exit_code`` is the CLI's."""

    exit_code = EXIT_INTERNAL


class UsageError(GestureError):
    """Bad command-line usage: an invalid or out-of-range option value, an output that is an input."""

    exit_code = EXIT_USAGE


class ParameterError(UsageError):
    """A parameter's value refused, named as the library names it (``gestures``, ``shard``).

    The command line says which of its options the ``parameter`` is (``gestures`` is
    ``--gesture``): it prints the option, then ``detail``.

    Parameters
    ----------
    parameter : str
        The library's name of the parameter.
    detail : str
        What is wrong, following the parameter's name: ``"'wave' is given twice; ..."``.
    """

    def __init__(self, parameter: str, detail: str) -> None:
        super().__init__(f"{parameter} {detail}")
        self.parameter = parameter
        self.detail = detail


class SettingError(ParameterError):
    """A setting out of its range or of the wrong kind, named as the library names it.

    Raised by the settings objects (``FitSettings``, ``ProtocolSettings``, ``IngestOptions``),
    which validate their values once; the command line says which of its options the
    ``parameter`` is (``n_latent`` is ``--latent-dims``).

    Parameters
    ----------
    parameter : str
        The setting's name (a field of the settings object).
    value : object
        The value refused.
    reason : str
        What the value must be, for example ``"must be between 1 and 100"``.
    """

    def __init__(self, parameter: str, value: object, reason: str) -> None:
        super().__init__(parameter, f"{value}: {reason}")
        self.value = value
        self.reason = reason


class InputError(GestureError):
    """An input file is missing, unreadable, of the wrong format or version."""

    exit_code = EXIT_INPUT


class DataError(GestureError):
    """Data that cannot be used as given (NaN, mismatched joints, too few points)."""

    exit_code = EXIT_DATA


class NumericalError(GestureError):
    """A numerical method failed; the message says what to change."""

    exit_code = EXIT_NUMERICAL


class NotRecognisedError(GestureError):
    """A demonstration is not recognised by the model(s) it was tested against."""

    exit_code = EXIT_NOT_RECOGNISED


class OutputError(GestureError):
    """An output file cannot be written (missing folder, permissions, ...)."""

    exit_code = EXIT_OUTPUT
