"""Faults of the second round (issue 35): inputs that are not regular files, reads bounded
whatever a file's size claims, atomic figures and checkpoints, OS errors (no space, name too
long, permission, I/O) as one-line input errors, and numeric edges as input errors naming the
field. Each case: the documented exit code, one message line, no traceback, previous outputs
intact and readable, nothing left behind."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from baselines.attackers.ppo import TrainingConfig
from secenv.cli import main
from secenv.errors import InputError
from secenv.plan import load_plan
from secenv.scenario import load_scenario, read_input
from tests.conftest import ROOT

PLANS = ROOT / "configs" / "plans"
UNSECURED = PLANS / "thesis_4_5_1_admm_unsecured.json"
SCENARIO = ROOT / "configs" / "scenarios" / "thesis_4_5_1.yaml"

LOADERS = {"plan": load_plan, "scenario": load_scenario, "config": TrainingConfig.load}


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _one_line_error(err: str, *needles: str) -> None:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], err


def _bounded(fn, timeout: float = 10.0) -> tuple[int, str, float]:
    """``fn()`` in a forked child with 1 GiB more address space than it starts with and a
    deadline, so a regression (reading /dev/zero to the end, blocking on a FIFO) fails the
    test instead of filling the machine or hanging it. Returns the child's exit code (``fn``'s
    return value; 2 for an InputError, 4 for any other exception, -9 when it ran past the
    deadline), its stderr and the seconds it took."""
    import resource
    import traceback

    r, w = os.pipe()
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # the child
        code = 4
        try:
            os.dup2(w, 2)
            sys.stderr = os.fdopen(2, "w", buffering=1)
            pages = int(Path("/proc/self/statm").read_text().split()[0])
            vm = pages * os.sysconf("SC_PAGE_SIZE") + 2**30
            resource.setrlimit(resource.RLIMIT_AS, (vm, vm))
            try:
                code = int(fn())
            except InputError as exc:
                print(f"error: {exc}", file=sys.stderr)
                code = 2
            except BaseException:  # reported to the parent as exit 4
                traceback.print_exc()
                code = 4
            sys.stderr.flush()
        finally:
            os._exit(code)
    os.close(w)
    os.set_blocking(r, False)
    chunks: list[bytes] = []
    code = None
    while code is None:
        try:
            chunks.append(os.read(r, 65536))
        except BlockingIOError:
            pass
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
        elif time.perf_counter() - t0 > timeout:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            code = -9
        else:
            time.sleep(0.01)
    elapsed = time.perf_counter() - t0
    os.set_blocking(r, True)
    while chunk := os.read(r, 65536):
        chunks.append(chunk)
    os.close(r)
    return code, b"".join(chunks).decode(errors="replace"), elapsed


# --- 1. inputs that are not regular files; bounded reads -------------------------------------
def _special(kind: str, tmp: Path) -> Path:
    """A file of ``kind`` (a FIFO with no writer, a listening socket, a device, a folder)."""
    if kind == "fifo":
        p = tmp / "pipe.json"
        os.mkfifo(p)
        return p
    if kind == "socket":
        p = tmp / "s.json"
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(p))
        return p
    if kind == "folder":
        p = tmp / "d.json"
        p.mkdir()
        return p
    return Path({"zero": "/dev/zero", "null": "/dev/null", "urandom": "/dev/urandom"}[kind])


SPECIAL = [
    ("zero", "a character device"),
    ("urandom", "a character device"),
    ("null", "a character device"),
    ("fifo", "a FIFO"),
    ("socket", "a socket"),
    ("folder", "a folder"),
]


@pytest.mark.parametrize("loader", sorted(LOADERS))
@pytest.mark.parametrize(("kind", "what"), SPECIAL, ids=[k for k, _ in SPECIAL])
def test_special_files_are_refused_at_once(tmp_path, loader, kind, what):
    path = _special(kind, tmp_path)
    if not path.exists():
        pytest.skip(f"{path} does not exist on this system")

    def load() -> int:
        LOADERS[loader](path)
        return 0

    code, err, elapsed = _bounded(load)
    assert code == 2 and elapsed < 1.0, (code, elapsed, err)
    _one_line_error(err, str(path), what, "not a regular file")


@pytest.mark.parametrize("kind", ["zero", "fifo", "socket"])
@pytest.mark.parametrize("command", ["audit", "plan", "show", "train"])
def test_special_files_on_the_command_line_exit_2_at_once(tmp_path, kind, command):
    path = _special(kind, tmp_path)
    argv = {
        "audit": ["audit", str(path)],
        "plan": ["plan", str(path), "--max-iter", "1", "-o", str(tmp_path / "o.json")],
        "show": ["show", str(path), "-o", str(tmp_path / "o.png")],
        "train": ["train", "--config", str(path), "--out", str(tmp_path / "run")],
    }[command]
    before = _files(tmp_path)
    code, err, elapsed = _bounded(lambda: main(argv))
    assert code == 2 and elapsed < 1.0, (code, elapsed, err)
    _one_line_error(err, str(path))
    assert _files(tmp_path) == before


def test_audit_dev_zero_exits_2_within_a_second_as_a_process():
    """The issue's case: it used to read /dev/zero to the end (6.6 GB in 6 s) and ignore
    SIGTERM. Bounded memory, so a regression fails instead of filling the machine."""
    code = (
        "import resource, sys, time; "
        "resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30)); "
        "from secenv.cli import main; t = time.perf_counter(); c = main(['audit', '/dev/zero']); "
        "print(time.perf_counter() - t); sys.exit(c)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert r.returncode == 2, r.stderr
    assert float(r.stdout) < 1.0  # the command itself, imports aside
    _one_line_error(r.stderr, "/dev/zero")


def test_reads_stop_at_the_limit_whatever_the_size_says(monkeypatch):
    """A regular file whose size says 0 (``/proc``) is read for the limit plus one byte at
    most, then refused: the size check alone would have let it through."""
    proc = Path("/proc/self/maps")
    if not proc.is_file() or proc.stat().st_size != 0:
        pytest.skip("no /proc file with a size of 0 here")
    import secenv.scenario as sc

    monkeypatch.setattr(sc, "MAX_INPUT_BYTES", 100)
    read = []
    real = os.read

    def counting(fd: int, n: int) -> bytes:
        data = real(fd, n)
        read.append(len(data))
        return data

    monkeypatch.setattr(os, "read", counting)
    with pytest.raises(InputError, match="larger than the 0 MiB limit"):
        read_input(proc, InputError, "plan file")
    assert 0 < sum(read) <= 101


def test_a_regular_file_under_the_limit_still_reads_whole(tmp_path, monkeypatch):
    import secenv.scenario as sc

    monkeypatch.setattr(sc, "MAX_INPUT_BYTES", 3 * 2**20)
    p = tmp_path / "big.yaml"
    text = "a: 1\n" + "#" * (2**21 + 12345) + "\n"  # more than one read() chunk
    p.write_text(text)
    assert read_input(p, InputError) == text
    p.write_text(text + "#" * 2**20)  # 3 MiB + a bit: one byte too many is refused
    with pytest.raises(InputError, match="larger than the 3 MiB limit"):
        read_input(p, InputError)


@pytest.mark.parametrize("loader", sorted(LOADERS))
def test_a_name_too_long_to_look_up_is_an_input_error(tmp_path, loader):
    with pytest.raises(InputError, match=r"File name too long|no .*named"):
        LOADERS[loader](tmp_path / ("a" * 300 + ".yaml"))
