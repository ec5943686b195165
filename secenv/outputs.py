"""Output files: paths checked before any work starts, and standard JSON.

A command that computes for minutes must not fail at its last line because ``-o`` names a
folder, or a parent that is a file, or a read-only folder. The CLI checks every output path
with :func:`check_file` or :func:`check_dir` first, so bad paths are input errors (exit 2)
and cost nothing. Every file the tools write goes through one atomic writer,
:func:`atomic_open` (text: :func:`atomic_write_text`; figures: :func:`save_figure`): a
temporary file with a unique name in the target's folder, fsynced and renamed over the
target, removed on any failure or interrupt, so the previous file survives a full disk or
a kill, and two writers of one file never share a temporary. An OS error while writing (no
space, name too long, permission, I/O) is an :class:`OutputError` naming the file and the
cause.

JSON written by secenv is standard JSON (RFC 8259): no ``Infinity`` or ``NaN`` tokens, which
strict parsers reject. :func:`dumps` writes a non-finite float as ``null``; the documents that
can hold one (an audit's margins of windows no region constrains) say so where they are
described.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterable, Iterator
from glob import escape as glob_escape
from pathlib import Path
from typing import IO, Any

import numpy as np

from secenv.errors import InputError

#: Image formats ``secenv show -o`` can write (matplotlib's savefig).
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
#: Plan files (``Plan.save`` writes JSON whatever the suffix; YAML plans are read-only input).
PLAN_SUFFIXES = (".json",)


class OutputError(InputError):
    """An output path that cannot be written (an input error: the CLI exits with 2)."""


class WriteError(OutputError, OSError):
    """A write that failed for a cause of the machine (no space, name too long, permission,
    I/O): an :class:`OutputError` for the CLI (exit 2, one line naming the file and the
    cause) that is still an ``OSError`` for callers that catch those; ``errno``,
    ``strerror`` and ``filename`` are the cause's, ``filename`` the file meant."""

    def __init__(self, message: str, cause: OSError, path: str | Path) -> None:
        super().__init__(message)
        self.errno, self.strerror, self.filename = cause.errno, cause.strerror, str(path)

    def __str__(self) -> str:  # the message, not OSError's "[Errno N] ...: 'file'"
        return str(self.args[0])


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
    case-insensitive), and a parent that exists or can be created, writable. Returns it.
    An OS error on the way (a name too long, an I/O error) is an :class:`OutputError`."""
    try:
        return _check_file(Path(path), str(path), suffixes, what)
    except OSError as exc:
        raise OutputError(f"{what} {os_error_message(exc, path)}") from None


def _check_file(p: Path, given: str, suffixes: Iterable[str] | None, what: str) -> Path:
    if given == "" or p.name == "":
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
    try:
        if p.exists() and not p.is_dir():
            raise OutputError(f"{what} {p} is a file: give a folder")
        _writable_ancestor(p, p, what)
    except OSError as exc:
        raise OutputError(f"{what} {os_error_message(exc, path)}") from None
    return p


def os_error_message(exc: OSError, path: str | Path | None = None) -> str:
    """One line for an OS error: the file (``path``, else the error's own) and the cause."""
    name = path if path is not None else exc.filename
    cause = exc.strerror or str(exc) or type(exc).__name__
    if name is None:
        return cause
    other = f" -> {exc.filename2}" if getattr(exc, "filename2", None) else ""
    return f"{name}{other}: {cause}"


def _umask() -> int:
    """The process's umask, read without changing it where the system tells it (Linux:
    ``/proc/self/status``); elsewhere set and restored, which another thread creating a file
    in between would see."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Seconds after which a temporary file of an atomic write is taken for the leftover of a
#: killed process (``kill -9`` runs no cleanup) and removed by the next write of that file.
STALE_TEMPORARY_S = 3600.0


def _sweep_stale(path: Path) -> None:
    """Remove ``.NAME.*.tmp`` leftovers of earlier writes of ``path`` older than
    :data:`STALE_TEMPORARY_S` (a live writer's temporary file is seconds old)."""
    import time

    now = time.time()
    # mkstemp's names: 8 random characters (a file ``run`` must not sweep ``run.json``'s)
    for old in path.parent.glob(f".{glob_escape(path.name)}.{'?' * 8}.tmp"):
        try:
            if now - old.stat().st_mtime > STALE_TEMPORARY_S:
                old.unlink()
        except OSError:  # gone already, or not ours to remove
            pass


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "wb") -> Iterator[IO[Any]]:
    """A file object to write ``path`` through: a temporary ``.NAME.XXXXXXXX.tmp`` in the
    same folder (unique per writer), fsynced and renamed over ``path`` when the block ends.

    On any failure or interrupt inside the block (or while writing it out) the temporary
    file is removed, and so are the folders made for ``path`` (when still empty): ``path``
    and its folder are left as they were. A symlink is followed (its target is
    replaced, the link stays); an existing file keeps its permission bits. ``mode``: ``"wb"``
    or ``"w"`` (text, UTF-8). An OS error (no space, name too long, permission, I/O) is
    raised as :class:`WriteError` naming ``path`` and the cause."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    tmp: str | None = None
    created: list[Path] = []  # folders made for this file, deepest first
    done = False
    try:
        if path.is_symlink():
            path = path.resolve()
        folder = path.parent
        while not folder.exists() and folder.parent != folder:
            created.append(folder)
            folder = folder.parent
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            perm = path.stat().st_mode & 0o7777
        except FileNotFoundError:
            perm = 0o666 & ~_umask()  # mkstemp makes 0600; give the usual file mode
        _sweep_stale(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            os.fchmod(fd, perm)
        except BaseException:
            os.close(fd)
            raise
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        done = True
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError as exc:
        if isinstance(exc, WriteError):  # from a nested atomic write: named already
            raise
        if done:  # written and renamed; only the folder's fsync failed
            what = f"cannot sync {os_error_message(exc, path.parent)}"
        else:
            what = f"cannot write {os_error_message(exc, path)}"
        raise WriteError(what, exc, path) from exc
    finally:
        if not done:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            for d in created:  # nothing left behind: the folders this write made, if empty
                try:
                    d.rmdir()
                except OSError:  # not empty (another writer's), or not ours to remove
                    break


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_open`."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """``fig.savefig`` through :func:`atomic_open`, in the format of ``path``'s suffix: a
    full disk or an interrupt leaves the previous figure whole. Returns ``path``."""
    path = Path(path)
    fmt = kwargs.pop("format", None) or path.suffix.lstrip(".").lower() or None
    with atomic_open(path) as fh:
        fig.savefig(fh, format=fmt, **kwargs)
    return path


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
