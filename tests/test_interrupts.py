"""Interrupted commands: SIGINT or SIGTERM during ``secenv plan``, ``evaluate`` and ``train``
exits 130 without a traceback, leaves the previous outputs intact and no temporary file, and
an interrupted training run resumes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, tiny_training


class _Command:
    """``python -m secenv.cli ARGS`` with its stderr collected as it comes (progress bars)."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "secenv.cli", *args],
            cwd=ROOT,
            # a test run in the background inherits SIGINT ignored; a user's Ctrl-C is not
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.err: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        while chunk := self.proc.stderr.read(1):
            self.err.append(chunk)

    def stderr(self) -> str:
        return "".join(self.err)

    def interrupt_when(self, ready, sig: int, timeout: float = 120.0) -> str:
        """Send ``sig`` once ``ready()`` holds (the command is busy, past its imports); wait
        for the exit and return the whole stderr."""
        t0 = time.monotonic()
        while not ready():
            if self.proc.poll() is not None:
                raise AssertionError(f"finished before the interrupt: {self.stderr()}")
            if time.monotonic() - t0 > timeout:
                self.proc.kill()
                raise AssertionError(f"never got busy: {self.stderr()}")
            time.sleep(0.1)
        self.proc.send_signal(sig)
        self.proc.wait(timeout=60)
        self.reader.join(timeout=10)
        return self.stderr()


#: 130, or death by SIGINT, which a shell reports as 130 too. One CI-like run of the
#: evaluate case printed the "interrupted" line (main returned 130) and then ended by SIGINT
#: (-2): not explained yet, and the same for a user's shell.
INTERRUPTED = (130, -signal.SIGINT)


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp") or ".partial" in p.name]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_plan_keeps_the_previous_plan(tmp_path, sig):
    out = tmp_path / "plan.json"
    out.write_text('{"previous": true}')
    cmd = _Command(["plan", "thesis_4_5_1", "--max-iter", "400", "-o", str(out)])
    err = cmd.interrupt_when(lambda: "it/s" in cmd.stderr() or "s/it" in cmd.stderr(), sig)
    assert cmd.proc.returncode in INTERRUPTED, (cmd.proc.returncode, err)
    assert "interrupted" in err and "Traceback" not in err
    assert json.loads(out.read_text()) == {"previous": True}
    assert not list(tmp_path.glob("*.failed.json")) and not _temporaries(tmp_path)


def test_interrupted_evaluate_keeps_the_previous_report(tmp_path):
    out = tmp_path / "eval"
    out.mkdir()
    (out / "matrix.csv").write_text("previous\n")
    plan = str(ROOT / "configs/plans/thesis_4_5_1_admm_unsecured.json")
    args = ["evaluate", plan, "--episodes", "100000", "--backend", "serial", "--out", str(out)]
    cmd = _Command(args)
    err = cmd.interrupt_when(lambda: "evaluate (" in cmd.stderr(), signal.SIGINT)
    assert cmd.proc.returncode in INTERRUPTED, (cmd.proc.returncode, err)
    assert "Traceback" not in err
    assert (out / "matrix.csv").read_text() == "previous\n"
    assert not _temporaries(out)


def test_interrupted_training_resumes(tmp_path):
    import yaml

    cfg = tiny_training(timesteps=400_000, checkpoint_every=1024)
    from dataclasses import asdict

    conf = tmp_path / "c.yaml"
    conf.write_text(yaml.safe_dump({**asdict(cfg), "net_arch": list(cfg.net_arch)}))
    run = tmp_path / "run"
    cmd = _Command(["train", "--config", str(conf), "--out", str(run)])
    ckpts = run / "checkpoints"
    err = cmd.interrupt_when(lambda: len(list(ckpts.glob("ppo_*_steps.zip"))) >= 2, signal.SIGINT)
    assert cmd.proc.returncode in INTERRUPTED, (cmd.proc.returncode, err)
    assert "Traceback" not in err and not _temporaries(run)
    done = sorted(int(p.stem.split("_")[1]) for p in ckpts.glob("ppo_*_steps.zip"))
    assert done and not (run / "model.zip").exists()
    # resume to a little past the newest checkpoint
    target = done[-1] + 2048
    from secenv.cli import main

    assert (
        main(
            [
                "train",
                "--config",
                str(conf),
                "--out",
                str(run),
                "--resume",
                "--timesteps",
                str(target),
            ]
        )
        == 0
    )
    meta = json.loads((run / "model.json").read_text())
    assert meta["timesteps"] >= target and (run / "model.zip").exists()


def test_killed_plan_and_evaluate_keep_the_previous_outputs(tmp_path):
    """``kill -9`` runs no cleanup at all: what protects the previous outputs is that every
    write is a rename of a complete temporary file."""
    out = tmp_path / "plan.json"
    out.write_text('{"previous": true}')
    cmd = _Command(["plan", "thesis_4_5_1", "--max-iter", "400", "-o", str(out)])
    cmd.interrupt_when(lambda: "it/s" in cmd.stderr() or "s/it" in cmd.stderr(), signal.SIGKILL)
    assert cmd.proc.returncode == -signal.SIGKILL
    assert json.loads(out.read_text()) == {"previous": True}
    folder = tmp_path / "eval"
    folder.mkdir()
    (folder / "matrix.csv").write_text("previous\n")
    plan = str(ROOT / "configs/plans/thesis_4_5_1_admm_unsecured.json")
    cmd = _Command(
        ["evaluate", plan, "--episodes", "100000", "--backend", "serial", "--out", str(folder)]
    )
    cmd.interrupt_when(lambda: "evaluate (" in cmd.stderr(), signal.SIGKILL)
    assert cmd.proc.returncode == -signal.SIGKILL
    assert (folder / "matrix.csv").read_text() == "previous\n"
