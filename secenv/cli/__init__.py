"""``secenv`` command line: one module per command, each a :class:`secenv.contracts.Command`.

The library's commands are ``show``, ``audit``, ``plan``, ``evaluate``, ``record``,
``scenarios``, ``list`` and ``warmup``; installed packages add theirs through
:data:`secenv.registry.commands` (this project's ``baselines`` adds ``train`` and ``demo``).
Planners, attackers and defenders come from :mod:`secenv.registry`, so the command line names
none of them.
"""

from __future__ import annotations

import argparse
import errno
import sys
from collections.abc import Sequence

from secenv import registry
from secenv.cli import audit, evaluate, listing, plan, record, scenarios, show, warmup
from secenv.cli.common import load_any, plan_names
from secenv.errors import (
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_SOLVER,
    InputError,
    SolverError,
)

__all__ = ["build_parser", "load_any", "main", "plan_names"]

#: the library's own commands, in the order ``secenv --help`` lists them
BUILTIN = {
    "show": show.COMMAND,
    "audit": audit.COMMAND,
    "plan": plan.COMMAND,
    "scenarios": scenarios.COMMAND,
    "evaluate": evaluate.COMMAND,
    "record": record.COMMAND,
    "list": listing.COMMAND,
    "warmup": warmup.COMMAND,
}

EPILOG = (
    "exit status (every command): 0 ok; 1 not secure (audit: a vulnerable window or an "
    "uncertified deviation); 2 bad input or options (one line naming the file and field; "
    "output paths are checked before any work); 3 a solver did not converge or is infeasible "
    "(with the cause); 4 internal error (a traceback: please report it); 130 interrupted "
    "(Ctrl-C or SIGTERM; outputs written before stay intact)"
)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="secenv",
        description="Multi-robot security against plan-deviation attacks: scenarios, plans, "
        "the security audit, planners, evaluation and training (secenv list: what is "
        "registered)",
        epilog=EPILOG,
    )
    sub = ap.add_subparsers(dest="command", required=True)
    contributed = {}
    for n in registry.commands.names():
        try:
            contributed[n] = registry.commands.get(n)
        except InputError as exc:  # a broken plugin must not break the other commands
            print(f"secenv: command {n!r} is not available: {exc}", file=sys.stderr)
    for name, cmd in {**BUILTIN, **contributed}.items():
        p = sub.add_parser(name, help=cmd.help, epilog=getattr(cmd, "epilog", None))
        cmd.add_arguments(p)
        p.set_defaults(func=cmd.run)
    return ap


#: OS errors that come from the machine or the paths given, not from a bug: no space (or
#: quota, or a file too large), a bad or too long name, no permission or a read-only file
#: system, an I/O error, too many open files. The command line reports them as bad input
#: (exit 2), in one line naming the path and the cause.
ENVIRONMENT_ERRNOS = frozenset(
    getattr(errno, name)
    for name in (
        "ENOSPC",
        "EDQUOT",
        "EFBIG",
        "ENAMETOOLONG",
        "ENOENT",
        "ENOTDIR",
        "EISDIR",
        "ELOOP",
        "EEXIST",
        "ENOTEMPTY",
        "EACCES",
        "EPERM",
        "EROFS",
        "ETXTBSY",
        "EIO",
        "ENXIO",
        "ENODEV",
        "ESTALE",
        "EMFILE",
        "ENFILE",
        "EBUSY",
    )
    if hasattr(errno, name)
)


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM as Ctrl-C: ``finally`` blocks run, atomic writes remove their temporary file."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; the exit code follows :mod:`secenv.errors` (``docs/cli.md``).

    ``argv`` ``None``: the program itself (the ``secenv`` script, ``python -m secenv.cli``),
    with the arguments of ``sys.argv``. Interrupted there (Ctrl-C, SIGTERM), the process ends
    as soon as the command's cleanup has run (:func:`_exit_now`): tearing the interpreter
    down after torch took seconds more."""
    program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)  # bad options: argparse exits with 2
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    args.argv = argv  # kept in what a command writes (a plan's metadata["command"])
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted: outputs written before are intact", file=sys.stderr)
        if program:
            _exit_now(EXIT_INTERRUPTED)
        return EXIT_INTERRUPTED
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SolverError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except BrokenPipeError:  # the reader left (``secenv list | head``): no traceback
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (no flush error)
        return 0
    except OSError as exc:
        if exc.errno not in ENVIRONMENT_ERRNOS:  # an OS error of another kind: a bug
            return _internal(exc)
        from secenv.outputs import os_error_message

        print(f"error: {os_error_message(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:
        return _internal(exc)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _exit_now(code: int) -> None:
    """End the process with ``code`` now: the ``atexit`` handlers run (multiprocessing's
    among them) and the standard streams are flushed, the module teardown is skipped."""
    import atexit
    import os

    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # a closed pipe: nothing more to say
                pass
        os._exit(code)


def _internal(exc: BaseException) -> int:
    """A bug: its traceback and a request to report it (exit 4)."""
    import traceback

    traceback.print_exception(exc)
    print(
        "secenv: internal error (exit 4). Please report it with the command line and the "
        "traceback above.",
        file=sys.stderr,
    )
    return EXIT_INTERNAL
