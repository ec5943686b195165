"""Output files: paths checked before any work starts, and standard JSON.

A command that computes for minutes must not fail at its last line because ``-o`` names a
folder, or a parent that is a file, or a read-only folder. The CLI checks every output path
with :func:`check_file` or :func:`check_dir` first, so bad paths are input errors (exit 2)
and cost nothing. Writes themselves go through :func:`secenv.plan.atomic_write_text`.

JSON written by secenv is standard JSON (RFC 8259): no ``Infinity`` or ``NaN`` tokens, which
strict parsers reject. :func:`dumps` writes a non-finite float as ``null``; the documents that
can hold one (an audit's margins of windows no region constrains) say so where they are
described.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from secenv.errors import InputError

#: Image formats ``secenv show -o`` can write (matplotlib's savefig).
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
#: Plan files (``Plan.save`` writes JSON whatever the suffix; YAML plans are read-only input).
PLAN_SUFFIXES = (".json",)


class OutputError(InputError):
    """An output path that cannot be written (an input error: the CLI exits with 2)."""


def _writable_ancestor(folder: Path, target: Path, what: str) -> None:
    """The nearest existing ancestor of ``folder`` must be a folder we may write in."""
    a = folder
    while not a.exists():
        if a.parent == a:  # pragma: no cover - the root always exists
            break
        a = a.parent
    if not a.is_dir():
        raise OutputError(f"{what} {target}: cannot create it, {a} is a file")
    if not os.access(a, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {target}: no permission to write in {a}")


def check_file(
    path: str | Path, suffixes: Iterable[str] | None = None, what: str = "output file"
) -> Path:
    """``path`` as an output file: not a folder, a known suffix (when ``suffixes`` is given,
    case-insensitive), and a parent that exists or can be created, writable. Returns it."""
    p = Path(path)
    if str(path) == "" or p.name == "":
        raise OutputError(f"{what}: empty path")
    if p.is_dir():
        raise OutputError(f"{what} {p} is a folder: give a file name")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise OutputError(
                f"{what} {p}: unknown extension {p.suffix or '(none)'!r}; use one of "
                f"{', '.join(allowed)}"
            )
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"{what} {p}: no permission to overwrite it")
    _writable_ancestor(p.parent, p, what)
    return p


def check_dir(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as an output folder: a folder or nothing yet, inside a writable folder."""
    p = Path(path)
    if str(path) == "":
        raise OutputError(f"{what}: empty path")
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {p} is a file: give a folder")
    _writable_ancestor(p, p, what)
    return p


def json_safe(obj: Any) -> Any:
    """A copy of ``obj`` that standard JSON can hold: non-finite floats become ``None``,
    numpy scalars and arrays plain Python, tuples lists."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`json_safe` ``(obj)``, refusing any NaN or inf left."""
    return json.dumps(json_safe(obj), allow_nan=False, **kwargs)
