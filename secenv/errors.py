"""The error classes that mean "bad input", and the command line's exit codes.

Every error secenv raises for a bad file, field, option or output path derives from
:class:`InputError`, so callers (and the CLI) can tell a user's mistake from a bug.
"""

from __future__ import annotations

import math

#: Exit codes of the ``secenv`` command line (``docs/cli.md``, "Exit status").
EXIT_OK = 0
#: the answer is "not secure" (audit) or a deviation is not certified
EXIT_NOT_SECURE = 1
#: bad input or bad options: one line naming the file and field, no traceback
EXIT_INPUT = 2
#: a solver did not converge or the problem is infeasible, with the cause
EXIT_SOLVER = 3
#: an internal error (a bug): a traceback and a request to report it
EXIT_INTERNAL = 4
#: interrupted (Ctrl-C, SIGINT or SIGTERM): outputs written before stay intact
EXIT_INTERRUPTED = 130


class InputError(ValueError):
    """A bad input: a file, a field, an option or an output path (CLI exit code 2)."""


class InfeasibleProblem(InputError):
    """A problem *proved* to have no solution before any solving (CLI exit 2), e.g. a
    schedule no secure plan can meet; ``reasons`` lists the proofs. ``secenv plan`` with no
    ``--planner`` goes on to its next stage after one (a bad option or file stops it)."""

    def __init__(self, message: str, reasons: list[str] | None = None) -> None:
        super().__init__(message)
        self.reasons = list(reasons or [])


class ConfigError(InputError):
    """A bad training configuration or option value."""


class SolverError(RuntimeError):
    """A solver found no answer: no convergence, a time budget spent, infeasible (CLI exit 3).

    ``partial``: what is worth keeping of the failed run (the last iterate, a log), as a
    JSON-ready dict; ``secenv plan`` writes it to ``OUTPUT.failed.json``.
    """

    def __init__(self, message: str, partial: dict | None = None) -> None:
        super().__init__(message)
        self.partial = partial


def check_bool(name: str, value: object) -> None:
    """A flag: ``True`` or ``False`` only (``"no"`` is not false)."""
    import numpy as np

    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"{name} must be True or False, got {value!r}")


def check_int(name: str, value: object, low: int, high: int | None = None) -> None:
    """An integer ``>= low`` (and ``<= high`` when given): ``1.5``, ``"2"`` and ``True`` are
    refused, not coerced. A huge value is shown by its number of digits, not in full."""
    import numpy as np

    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, (int, np.integer))
        or value < low
        or (high is not None and value > high)
    ):
        rng = f">= {low}" + ("" if high is None else f" and <= {high}")
        raise ConfigError(f"{name} must be an integer {rng}, got {short_repr(value)}")


def short_repr(value: object) -> str:
    """``repr(value)``, or for an integer of more than 30 digits its sign and length."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else "more than 4000"
        return f"{'-' if value < 0 else ''}an integer of {digits} digits"
    return repr(value)


def check_number(
    name: str, value: object, low: float, high: float = math.inf, open_low: bool = False
) -> None:
    """A finite real number in ``[low, high]`` (``(low, high]`` with ``open_low``)."""
    import numpy as np

    ok = (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, (bool, np.bool_))
        and math.isfinite(value)
        and low <= value <= high
        and not (open_low and value == low)
    )
    if not ok:
        rng = f"{'>' if open_low else '>='} {low}" + (
            f" and <= {high}" if math.isfinite(high) else ""
        )
        raise ConfigError(f"{name} must be a finite number {rng}, got {value!r}")
