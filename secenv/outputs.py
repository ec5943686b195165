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
import errno
import json
import math
import os
import tempfile
import threading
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
        fh: IO[Any] = os.fdopen(fd, "w", encoding="utf-8") if mode == "w" else os.fdopen(fd, "wb")
        with fh:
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


#: The lock file of a run folder (:func:`run_folder`): its owner's pid, host, command and
#: start time, one JSON line.
LOCK_NAME = ".secenv.lock"


class FolderInUse(OutputError):
    """An output folder another run is writing (:func:`run_folder`): exit 2, naming the
    folder and the other run's pid and host."""


#: The run folders this process holds: real path -> [owning thread, depth].
_HELD: dict[str, list[int]] = {}
_HELD_GUARD = threading.Lock()

#: errnos of a file system that has no POSIX record locks (some network file systems)
_NO_LOCKS = frozenset(
    getattr(errno, n) for n in ("ENOLCK", "EOPNOTSUPP", "ENOTSUP", "EINVAL") if hasattr(errno, n)
)


def _owner(fd: int) -> dict[str, Any] | None:
    """The owner a lock file names (its JSON line), ``None`` when empty or not ours."""
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("pid"), int):
        return None
    return data


def _describe(owner: dict[str, Any] | None) -> str:
    if owner is None:
        return "pid unknown (an empty or unreadable lock file)"
    extra = ", ".join(
        str(owner[k])[:80] for k in ("command", "started") if isinstance(owner.get(k), str)
    )
    return f"pid {owner['pid']} on {str(owner.get('host', '?'))[:64]}" + (
        f" ({extra})" if extra else ""
    )


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (``EPERM``: it does, another user's)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # pragma: no cover - a pid out of range
        return False
    return True


def _command_line() -> str:
    import sys

    words = [Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python", *sys.argv[1:]]
    line = " ".join(words)
    return line if len(line) <= 100 else line[:97] + "..."


@contextlib.contextmanager
def run_folder(path: str | Path, what: str = "output folder") -> Iterator[Path]:
    """Hold ``path`` as a run folder with one writer at a time (``secenv train`` and
    ``secenv evaluate --out``): made when missing, with a lock file :data:`LOCK_NAME` in it
    naming this process (pid, host, command, start) while the block runs.

    The lock is a POSIX record lock on that file (``fcntl.lockf``): atomic, not inherited by
    worker processes, and released by the system when its owner dies, even by ``kill -9``.
    The file is removed when the block ends (normally, on an error, on Ctrl-C or SIGTERM),
    with the folders made for it when still empty. A second run into a held folder is
    refused with :class:`FolderInUse` (exit 2) naming the folder and the owner's pid and
    host. A lock file nobody holds (its owner was killed) is taken over, with a note on
    stderr naming the old owner. Where the file system has no record locks, the pid in the
    file decides: a live process of this host, or any process of another host, holds it.

    Re-entered by the same thread (the CLI's ``train`` around the library's), it is held
    once; another thread of this process is refused like another process."""
    import socket
    import time

    folder = Path(path)
    lock = folder / LOCK_NAME
    me = threading.get_ident()
    created: list[Path] = []  # folders made for this run, deepest first
    try:
        a = folder
        while not a.exists() and a.parent != a:
            created.append(a)
            a = a.parent
        folder.mkdir(parents=True, exist_ok=True)
        key = os.path.realpath(folder)
    except OSError as exc:
        _remove_empty(created)
        raise WriteError(f"cannot write {os_error_message(exc, lock)}", exc, lock) from exc
    with _HELD_GUARD:
        held = _HELD.get(key)
        if held is not None and held[0] == me:
            held[1] += 1
    if held is not None and held[0] != me:
        raise FolderInUse(
            f"{what} {folder} is in use by another run of this process (thread {held[0]}): "
            "give another folder"
        )
    if held is not None:  # re-entered by this thread: held once, by the outer block
        try:
            yield folder
        finally:
            with _HELD_GUARD:
                held[1] -= 1
        return
    fd: int | None = None
    try:
        try:
            fd = _take(lock, folder, what)
            with _HELD_GUARD:
                _HELD[key] = [me, 1]
            mine = {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "command": _command_line(),
                "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            }
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(mine) + "\n").encode(), 0)
            os.fsync(fd)
        except OSError as exc:
            if isinstance(exc, OutputError):
                raise
            raise WriteError(f"cannot write {os_error_message(exc, lock)}", exc, lock) from exc
        yield folder
    finally:
        if fd is not None:
            with contextlib.suppress(OSError):
                if os.path.samestat(os.fstat(fd), os.stat(lock)):
                    os.unlink(lock)  # still ours (not removed by hand and taken by another)
            os.close(fd)  # releases the record lock
            with _HELD_GUARD:
                _HELD.pop(key, None)
        _remove_empty(created)


def _remove_empty(folders: list[Path]) -> None:
    """Remove ``folders`` (deepest first) while they are empty."""
    for d in folders:
        try:
            d.rmdir()
        except OSError:  # not empty (the run wrote there), or not ours to remove
            break


def _take(lock: Path, folder: Path, what: str) -> int:
    """Open and lock ``lock``, returning its descriptor; :class:`FolderInUse` when another
    process holds it. A lock file removed and made again between our open and our lock
    (its owner ending) is opened again."""
    import fcntl
    import sys
    import time

    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        fd = os.open(lock, flags, 0o644)
        try:
            try:
                fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                locked = True
            except OSError as exc:
                if exc.errno in (errno.EACCES, errno.EAGAIN):
                    locked = False
                elif exc.errno in _NO_LOCKS:
                    locked = None
                else:
                    raise
            if locked is False:
                owner = _owner(fd)
                deadline = time.monotonic() + 0.5
                while owner is None and time.monotonic() < deadline:
                    time.sleep(0.01)  # its owner has locked it and is writing its line
                    owner = _owner(fd)
                raise FolderInUse(
                    f"{what} {folder} is in use by another run: {_describe(owner)}; wait for "
                    f"it to end or give another folder"
                )
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(lock))
            except FileNotFoundError:
                same = False
            if not same:  # its owner removed it as we opened it: try the new one
                os.close(fd)
                continue
            owner = _owner(fd)
            if locked is None and owner is not None and owner["pid"] != os.getpid():
                import socket

                if owner.get("host") != socket.gethostname() or _alive(owner["pid"]):
                    raise FolderInUse(
                        f"{what} {folder} is in use by another run: {_describe(owner)} (no "
                        f"file locks here: remove {lock} if that run is over)"
                    )
            if owner is not None:
                print(
                    f"note: {folder}: took over the lock left by {_describe(owner)}, which is "
                    "no longer running",
                    file=sys.stderr,
                )
            return fd
        except BaseException:
            os.close(fd)
            raise
    raise FolderInUse(f"{what} {folder}: its lock file {lock} keeps changing")  # pragma: no cover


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
