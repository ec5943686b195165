"""The error classes that mean "bad input", and the command line's exit codes.

Every error secenv raises for a bad file, field, option or output path derives from
:class:`InputError`, so callers (and the CLI) can tell a user's mistake from a bug.
"""

from __future__ import annotations

#: Exit codes of the ``secenv`` command line (README "Command line").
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


class ConfigError(InputError):
    """A bad training configuration or option value."""
