"""Faults of the second round (issue 35) that need processes: one writer per run folder
(``secenv train`` and ``secenv evaluate --out``: a lock file naming its owner, a second run
refused, a killed owner's lock taken over) and SIGTERM ending every long command within a
second. Each case: the documented exit code, one message line, no traceback, previous
outputs intact, nothing left behind."""

from __future__ import annotations

import json
import os
import selectors
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from secenv.cli import main
from secenv.outputs import LOCK_NAME, FolderInUse, run_folder
from tests.conftest import ROOT
from tests.test_faults_os import UNSECURED, _files, _one_line_error

#: a CLI run whose ``MODULE:ATTR`` (argv[1]) prints "working" and waits for a line on stdin
#: before it goes on: a run caught in the middle of its work, as long as a test needs
BLOCKED = """
import importlib, sys
mod, attr = sys.argv[1].rsplit(":", 1)
m = importlib.import_module(mod)
real = getattr(m, attr)
def blocked(*a, **k):
    print("working", flush=True)
    sys.stdin.readline()
    return real(*a, **k)
setattr(m, attr, blocked)
from secenv.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _wait_for_line(proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """The first line ``proc`` prints on stdout (it has started its work)."""
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    if not sel.select(timeout):
        proc.kill()
        pytest.fail(f"no output in {timeout} s")
    line = proc.stdout.readline()
    if not line:
        proc.wait()
        pytest.fail(f"ended with {proc.returncode} before its work: {proc.stderr.read()}")
    return line


def _blocked(where: str, argv: list[str]) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", BLOCKED, where, *argv],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    assert _wait_for_line(proc) == "working\n"
    return proc


def _tiny_config(folder: Path) -> Path:
    """A training config that runs in a second (64 steps, no validation)."""
    config = folder / "tiny.yaml"
    config.write_text(
        f"plan: {UNSECURED}\ntimesteps: 64\nn_envs: 2\nn_steps: 16\nbatch_size: 32\n"
        "n_epochs: 1\ncheckpoint_every: 32\nvalidation_episodes: 0\ncheck_filter: false\n"
    )
    return config


def _evaluate(out: Path) -> list[str]:
    return [
        "evaluate",
        str(UNSECURED),
        "--attackers",
        "honest",
        "--episodes",
        "2",
        "--backend",
        "serial",
        "--no-examples",
        "--out",
        str(out),
    ]


def _train(out: Path, config: Path) -> list[str]:
    return ["train", "--config", str(config), "--out", str(out)]


#: where each command is caught in its work, holding its folder
WHERE = {"evaluate": "secenv.cli.evaluate:run_matrix", "train": "baselines.attackers.ppo:new_model"}
#: what a run has written when it is caught there
STARTED = {"evaluate": set(), "train": {"run.json"}}
#: what a finished run leaves in its folder
DONE = {
    "evaluate": {"matrix.md", "matrix.csv", "matrix.png"},
    "train": {"run.json", "model.json", "model.zip", "checkpoints"},
}


def _top(out: Path) -> set[str]:
    """The names in ``out`` (tensorboard's ``tb`` aside, there when it is installed)."""
    return {p.name for p in out.iterdir()} - {"tb"}


def _argv(command: str, out: Path, tmp: Path) -> list[str]:
    return _evaluate(out) if command == "evaluate" else _train(out, _tiny_config(tmp))


# --- 1. one writer per run folder -------------------------------------------------------------
@pytest.mark.parametrize("command", ["evaluate", "train"])
def test_a_second_run_into_a_folder_in_use_exits_2_naming_the_owner(tmp_path, capsys, command):
    """Two real processes: the first caught in its work, the second refused at once (it used
    to run too, and the folder held one run's model and the other's run.json)."""
    out = tmp_path / "run"
    argv = _argv(command, out, tmp_path)
    first = _blocked(WHERE[command], argv)
    try:
        owner = json.loads((out / LOCK_NAME).read_text())  # the lock names the owner
        assert owner["pid"] == first.pid and owner["host"] == os.uname().nodename
        assert _files(out) == {LOCK_NAME, *STARTED[command]}
        before = {f: (out / f).read_bytes() for f in STARTED[command]}
        t0 = time.perf_counter()
        code = main(argv)
        assert time.perf_counter() - t0 < 2.0  # refused before any work
        err = capsys.readouterr().err
        assert code == 2, err
        _one_line_error(err, f"{out} is in use by another run", f"pid {first.pid}")
        assert _files(out) == {LOCK_NAME, *STARTED[command]}  # the second run wrote nothing
        assert {f: (out / f).read_bytes() for f in STARTED[command]} == before
    finally:
        first.communicate("\n", timeout=120)  # let the first go on
    assert first.returncode == 0, first.stderr
    assert _top(out) == DONE[command], "the first run's outputs, whole, and no lock left"
    if command == "train":  # one run's files: model.json and run.json of the same config
        run = json.loads((out / "run.json").read_text())
        assert json.loads((out / "model.json").read_text())["config"] == run["config"]


def test_the_lock_of_a_killed_run_is_taken_over_with_a_note(tmp_path, capsys):
    """``kill -9`` runs no cleanup: the lock file stays, naming a process that is gone. The
    system released its lock, so the next run takes it over, saying whose it was."""
    out = tmp_path / "run"
    first = _blocked(WHERE["evaluate"], _evaluate(out))
    first.kill()
    first.communicate()
    assert _files(out) == {LOCK_NAME}  # left behind, naming the killed process
    assert main(_evaluate(out)) == 0
    err = capsys.readouterr().err
    assert f"note: {out}: took over the lock left by pid {first.pid}" in err, err
    assert "no longer running" in err and "Traceback" not in err
    assert _files(out) == DONE["evaluate"]


def test_a_stale_lock_file_of_a_dead_pid_is_taken_over_by_train(tmp_path, capsys):
    dead = subprocess.Popen(["true"])
    dead.wait()
    out = tmp_path / "run"
    out.mkdir()
    owner = {"pid": dead.pid, "host": os.uname().nodename, "command": "secenv train"}
    (out / LOCK_NAME).write_text(json.dumps(owner) + "\n")
    assert main(_train(out, _tiny_config(tmp_path))) == 0
    err = capsys.readouterr().err
    assert f"took over the lock left by pid {dead.pid} on {os.uname().nodename} (secenv " in err
    assert _top(out) == DONE["train"]


@pytest.mark.parametrize(
    ("raised", "code"),
    [(KeyboardInterrupt(), 130), (ValueError("a policy broke"), 2), (MemoryError(), 4)],
    ids=["ctrl-c", "error", "bug"],
)
def test_the_lock_is_released_and_the_folder_removed_on_any_end(
    tmp_path, capsys, monkeypatch, raised, code
):
    import secenv.cli.evaluate as cli_evaluate

    out = tmp_path / "a" / "ev"
    seen = []

    def failing(*args, **kwargs):
        seen.append(json.loads((out / LOCK_NAME).read_text())["pid"])
        raise raised

    monkeypatch.setattr(cli_evaluate, "run_matrix", failing)
    assert main(_evaluate(out)) == code
    assert seen == [os.getpid()]  # held while the work ran
    assert "Traceback" not in capsys.readouterr().err or code == 4
    assert list(tmp_path.iterdir()) == [], "no lock, no folder made for the run"
    out.mkdir(parents=True)
    (out / "old.md").write_text("a previous report")
    assert main(_evaluate(out)) == code
    assert _files(out) == {"old.md"}  # a folder that was there stays, with its files


def test_a_folder_held_by_another_thread_is_refused_and_the_same_thread_may_reenter(tmp_path):
    out = tmp_path / "run"
    held, release, errors = threading.Event(), threading.Event(), []

    def holder() -> None:
        with run_folder(out):
            with run_folder(out):  # the CLI's train around the library's: held once
                held.set()
                release.wait(30)
            assert (out / LOCK_NAME).exists()  # still held by the outer block

    t = threading.Thread(target=holder)
    t.start()
    try:
        assert held.wait(30)
        with pytest.raises(FolderInUse, match="in use by another run of this process"):
            with run_folder(out):
                errors.append("entered")
    finally:
        release.set()
        t.join(30)
    assert errors == [] and list(tmp_path.iterdir()) == []  # released, folder removed
    with run_folder(out):  # free again
        assert _files(out) == {LOCK_NAME}


def test_without_file_locks_the_pid_in_the_lock_file_decides(tmp_path, monkeypatch, capsys):
    """A file system with no record locks (some network file systems: ENOLCK): a live
    process named in the lock holds the folder, a dead one's lock is taken over."""
    import errno
    import fcntl

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "lockf", no_locks)
    out = tmp_path / "run"
    out.mkdir()
    alive = subprocess.Popen(["sleep", "30"])
    try:
        owner = {"pid": alive.pid, "host": os.uname().nodename}
        (out / LOCK_NAME).write_text(json.dumps(owner))
        with pytest.raises(FolderInUse, match=f"pid {alive.pid} on .*no file locks here"):
            with run_folder(out):
                pass
        assert (out / LOCK_NAME).read_text() == json.dumps(owner)  # not ours to remove
    finally:
        alive.kill()
        alive.wait()
    with run_folder(out):  # the owner is gone now
        assert json.loads((out / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert f"took over the lock left by pid {alive.pid}" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def test_an_unreadable_lock_file_held_by_a_live_process_still_refuses(tmp_path):
    """A lock whose owner has not written its line yet (or a file of garbage) held by a
    live process: refused, saying the pid is unknown."""
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT); "
            "fcntl.lockf(fd, fcntl.LOCK_EX); print('held', flush=True); sys.stdin.readline()",
            str(out / LOCK_NAME),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert _wait_for_line(holder) == "held\n"
        with pytest.raises(FolderInUse, match="pid unknown"):
            with run_folder(out):
                pass
    finally:
        holder.communicate("\n", timeout=30)


# --- 2. SIGTERM ends every long command within a second -----------------------------------------
#: ``secenv ARGS`` as the program itself (argv[2:]), with ``MODULE:ATTR`` (argv[1], or "-")
#: made a slow step: it says "working" on stderr and does its real work 1,000 times over
SLOW = """
import importlib, sys
if sys.argv[1] != "-":
    mod, attr = sys.argv[1].rsplit(":", 1)
    m = importlib.import_module(mod)
    real = getattr(m, attr)
    def slow(*a, **k):
        print("working", file=sys.stderr, flush=True)
        for _ in range(1000):
            out = real(*a, **k)
        return out
    setattr(m, attr, slow)
from secenv.cli import main
sys.argv[1:] = sys.argv[2:]
sys.exit(main())
"""

#: the time from SIGTERM to the end of the process (0.1 to 0.5 s here; evaluate with
#: worker processes used to run every chunk to the end first, minutes, and train took 1.2
#: to 4.4 s to tear torch down after its cleanup)
WITHIN = 1.0
#: the same while a pool starts its worker processes (the interrupt waits for them: 0.6 to
#: 0.7 s here; one of them was left half started, with a traceback)
WITHIN_STARTING = 2.0


class _Run:
    """A command run as the program, its stderr collected as it comes (progress bars)."""

    def __init__(self, argv: list[str], cwd: Path, slow: str = "-") -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", SLOW, slow, *argv],
            cwd=cwd,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.chunks: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        while chunk := self.proc.stderr.read(1):
            self.chunks.append(chunk)

    def err(self) -> str:
        return "".join(self.chunks)

    def terminate_when(self, ready, then: float = 0.0, timeout: float = 120.0) -> float:
        """SIGTERM once ``ready(stderr)`` holds (it is at work, past its imports) and
        ``then`` seconds more; the seconds until it ended."""
        t0 = time.monotonic()
        while not ready(self.err()):
            if self.proc.poll() is not None:
                pytest.fail(f"ended before SIGTERM with {self.proc.returncode}: {self.err()}")
            if time.monotonic() - t0 > timeout:
                self.proc.kill()
                pytest.fail(f"never got to work: {self.err()}")
            time.sleep(0.02)
        time.sleep(then)
        sent = time.monotonic()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        took = time.monotonic() - sent
        self.reader.join(timeout=10)
        return took


def _bar(err: str) -> bool:
    return "it/s" in err or "s/it" in err or "step/s" in err


def _sigterm_cases(tmp: Path) -> dict[str, tuple[list[str], Any, float, str]]:
    """id -> (argv, ready, seconds more, slow step). ``demo`` is caught as its pool starts
    its worker processes, ``evaluate-workers`` once they run."""
    config = tmp / "long.yaml"
    config.write_text(_tiny_config(tmp).read_text().replace("timesteps: 64", "timesteps: 10000000"))
    evaluate = ["evaluate", str(UNSECURED), "--attackers", "oracle", "--episodes", "100000"]
    return {
        "plan": (
            ["plan", "thesis_4_5_1", "--max-iter", "400", "-o", str(tmp / "out" / "p.json")],
            _bar,
            0.0,
            "-",
        ),
        "evaluate": (
            [*evaluate, "--backend", "serial", "--out", str(tmp / "out")],
            lambda err: "evaluate (" in err,
            0.3,
            "-",
        ),
        "evaluate-workers": (
            [*evaluate, "--workers", "2", "--out", str(tmp / "out")],
            lambda err: "evaluate (" in err,
            1.0,  # the pool has started its workers, each on a chunk of 50,000 episodes
            "-",
        ),
        "train": (["train", "--config", str(config), "--out", str(tmp / "out")], _bar, 0.3, "-"),
        "audit": (
            ["audit", str(UNSECURED), "--json", str(tmp / "out" / "r.json")],
            lambda err: "working" in err,
            0.3,
            "secenv.security:audit",
        ),
        "demo": (
            ["demo", "--out", str(tmp / "out"), "--episodes", "100000", "--ppo-steps", "0"],
            lambda err: "evaluate (" in err,
            0.3,
            "-",
        ),
    }


def _processes_in(folder: Path) -> list[str]:
    """Command lines of running processes that name ``folder`` (a pool's worker processes
    carry their parent's working folder in theirs)."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if str(folder) in cmd:
            found.append(f"{proc.name}: {cmd[:120]}")
    return found


@pytest.mark.parametrize("case", ["plan", "evaluate", "evaluate-workers", "train", "audit", "demo"])
def test_sigterm_ends_each_long_command_within_a_second(tmp_path, case):
    """The documented exit code of an interrupt (130, docs/cli.md), one line, no
    traceback, the previous outputs intact, no temporary file, lock or worker left."""
    argv, ready, then, slow = _sigterm_cases(tmp_path)[case]
    out = tmp_path / "out"
    out.mkdir()
    previous = {"p.json": '{"previous": true}', "matrix.csv": "previous\n", "r.json": "{}"}
    for name, text in previous.items():
        (out / name).write_text(text)
    run = _Run(argv, tmp_path, slow)
    took = run.terminate_when(ready, then)
    err = run.err()
    assert run.proc.returncode == 130, (run.proc.returncode, err)
    assert took < (WITHIN_STARTING if case == "demo" else WITHIN), f"{took:.2f} s after SIGTERM"
    assert "interrupted: outputs written before are intact" in err and "Traceback" not in err
    for name, text in previous.items():
        assert (out / name).read_text() == text
    left = [p for p in _files(out) if p.endswith(".tmp") or p == LOCK_NAME or "failed" in p]
    assert left == [], left
    deadline = time.monotonic() + 2.0
    while _processes_in(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _processes_in(tmp_path) == []  # no worker computing on
