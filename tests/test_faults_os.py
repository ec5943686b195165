"""Faults of the second round (issue 35): inputs that are not regular files, reads bounded
whatever a file's size claims, atomic figures and checkpoints, OS errors (no space, name too
long, permission, I/O) as one-line input errors, and numeric edges as input errors naming the
field. Each case: the documented exit code, one message line, no traceback, previous outputs
intact and readable, nothing left behind."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baselines.attackers.ppo import TrainingConfig
from secenv.cli import main
from secenv.errors import InputError
from secenv.inputs import read_input
from secenv.plan import load_plan
from secenv.scenario import load_scenario
from tests.conftest import ROOT, raise_in_a_command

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
    # refused before any read: well under the 5 s here (a command's first imports, matplotlib
    # for show, fall in it on a loaded machine); a regression reads or blocks without end
    assert code == 2 and elapsed < 5.0, (code, elapsed, err)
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
    import secenv.inputs as sc

    monkeypatch.setattr(sc, "MAX_INPUT_BYTES", 100)
    read = []
    real = os.read

    def counting(fd: int, n: int) -> bytes:
        data = real(fd, n)
        read.append(len(data))
        return data

    monkeypatch.setattr(os, "read", counting)
    with pytest.raises(InputError, match="larger than the limit of 100 bytes"):
        read_input(proc, InputError, "plan file")
    assert 0 < sum(read) <= 101


def test_a_regular_file_under_the_limit_still_reads_whole(tmp_path, monkeypatch):
    import secenv.inputs as sc

    monkeypatch.setattr(sc, "MAX_INPUT_BYTES", 3 * 2**20)
    p = tmp_path / "big.yaml"
    text = "a: 1\n" + "#" * (2**21 + 12345) + "\n"  # more than one read() chunk
    p.write_text(text)
    assert read_input(p, InputError) == text
    p.write_text(text + "#" * 2**20)  # 3 MiB + a bit: one byte too many is refused
    with pytest.raises(InputError, match=r"larger than the limit of 3,145,728 bytes \(3 MiB\)"):
        read_input(p, InputError)


@pytest.mark.parametrize("loader", sorted(LOADERS))
def test_a_name_too_long_to_look_up_is_an_input_error(tmp_path, loader):
    with pytest.raises(InputError, match=r"File name too long|no .*named"):
        LOADERS[loader](tmp_path / ("a" * 300 + ".yaml"))


# --- 2. one atomic writer: unique temporaries, cut at any byte, nothing left ---------------
PREVIOUS = b"the previous file, intact\n"


@pytest.fixture(scope="module")
def writers():
    """Each writer of the tools, as ``(target names, fn(folder))``: plans, text, figures
    (``secenv show``, the matrix chart, an example still and GIF) and PPO models."""
    from baselines.attackers import OracleAttacker
    from baselines.attackers.ppo import _atomic_save, new_model
    from secenv.env.attacker import AttackerVecEnv
    from secenv.evaluate import evaluate_cell
    from secenv.outputs import atomic_write_text
    from secenv.viz.episodes import bar_chart, example_figures
    from secenv.viz.plotting import figure
    from secenv.viz.viewer import write_viewer

    plan = load_plan(UNSECURED)
    cell = evaluate_cell(plan, "u", "oracle", OracleAttacker(plan), 3)
    model = new_model(AttackerVecEnv(2), TrainingConfig(n_envs=2, n_steps=8, batch_size=16))
    robots = _mappo_robots(plan)
    return {
        "plan": (["p.json"], lambda d: plan.save(d / "p.json")),
        "text": (["t.md"], lambda d: atomic_write_text(d / "t.md", "row\n" * 20000)),
        "show": (["f.png"], lambda d: figure(plan, d / "f.png")),
        "show-svg": (["f.svg"], lambda d: figure(plan, d / "f.svg")),
        "matrix": (["matrix.png"], lambda d: bar_chart([cell], d / "matrix.png")),
        "example": (
            ["e.png", "e.gif"],
            lambda d: example_figures(cell.example, d / "e.png", d / "e.gif", "t", max_frames=5),
        ),
        "viewer": (["e.html"], lambda d: write_viewer(cell.example, d / "e.html")),
        "model": (["model.zip"], lambda d: _atomic_save(model, d / "model.zip")),
        # MAPPO robots: their weights (torch.save wrote them in place) and their .json
        "mappo": (["m.pt", "m.json"], lambda d: robots.save(d / "m.pt")),
    }


WRITERS = ["plan", "text", "show", "show-svg", "matrix", "example", "viewer", "model", "mappo"]


def _mappo_robots(plan):
    """Untrained MAPPO robots for ``plan`` (their weights are what is written)."""
    from baselines.defenders.mappo import MappoConfig, MappoRobots, _modules
    from secenv.env.batched import BatchedEnv

    cfg = MappoConfig()
    env = BatchedEnv(plan=plan, batch_size=1, **cfg.env_options)
    actor, _ = _modules(env.n, env.robot_obs_dim, cfg)
    return MappoRobots(actor, plan.digest(), cfg, "m", (env.n, env.robot_obs_dim))


def _write_cut_at(fn, folder: Path, cut: int) -> tuple[int, str, float]:
    """``fn(folder)`` in a child whose writes stop at byte ``cut`` of any file (EFBIG, as a
    disk that fills there)."""
    import resource
    import signal

    def child() -> int:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (cut, resource.RLIM_INFINITY))
        fn(folder)
        return 0

    return _bounded(child, timeout=60)


def _check_cut(writers, name: str, folder: Path, cut: int) -> int:
    targets, fn = writers[name]
    folder.mkdir(parents=True, exist_ok=True)
    for t in targets:
        (folder / t).write_bytes(PREVIOUS)
    code, err, _ = _write_cut_at(fn, folder, cut)
    assert sorted(p.name for p in folder.iterdir()) == sorted(targets), "no leftovers"
    if code == 0:  # the whole output fitted below the cut: all new, all readable
        for t in targets:
            assert (folder / t).stat().st_size <= max(cut, len(PREVIOUS))
            _readable(folder / t)
    else:
        assert code == 2, err
        _one_line_error(err, "cannot write", "File too large")
        failed = next(t for t in targets if str(folder / t) in err)
        assert (folder / failed).read_bytes() == PREVIOUS  # the previous file survives
        for t in targets[: targets.index(failed)]:  # written before the failing one: whole
            _readable(folder / t)
    return code


def _readable(path: Path) -> None:
    if path.suffix in (".png", ".gif"):
        from PIL import Image

        with Image.open(path) as im:
            im.load()
    elif path.name == "m.json":  # the MAPPO robots' metadata
        assert "plan_digest" in json.loads(path.read_text())
    elif path.suffix == ".json":
        load_plan(path)
    elif path.suffix == ".pt":
        import torch

        torch.load(path, weights_only=True)
    elif path.suffix == ".zip":
        from stable_baselines3 import PPO

        PPO.load(path, device="cpu")
    elif path.suffix == ".svg":
        assert path.read_text().rstrip().endswith("</svg>")
    elif path.suffix == ".html":
        assert path.read_text().rstrip().endswith("</html>")
    else:
        assert path.read_text().endswith("row\n")


@pytest.mark.parametrize("name", WRITERS)
def test_each_writer_cut_short_keeps_the_previous_file(tmp_path, writers, name):
    assert _check_cut(writers, name, tmp_path / "a", 100) == 2
    assert _check_cut(writers, name, tmp_path / "b", 2**30) == 0


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(name=st.sampled_from(WRITERS), cut=st.integers(0, 400_000))
def test_a_disk_full_at_any_byte_of_any_writer_keeps_the_previous_file(
    tmp_path, writers, name, cut
):
    with tempfile.TemporaryDirectory(dir=tmp_path) as d:
        _check_cut(writers, name, Path(d), cut)


def test_no_writer_of_the_tools_bypasses_the_atomic_writer():
    """Every figure goes through :func:`save_figure` (``savefig`` into an atomic file) and
    every ``torch.save`` into an :func:`atomic_open` file or into memory (``io.BytesIO``,
    then written atomically): the baselines' figures (defender, flow and APMAPF experiments,
    the generalist's learning curve) and MAPPO's weights were written in place."""
    import ast

    offenders = []
    for f in sorted([*(ROOT / "secenv").rglob("*.py"), *(ROOT / "baselines").rglob("*.py")]):
        if f == ROOT / "secenv" / "outputs.py":  # the atomic writer itself
            continue
        tree = ast.parse(f.read_text())
        atomic = set()  # the nodes inside ``with atomic_open(...)`` blocks
        for node in ast.walk(tree):
            if isinstance(node, ast.With) and any(
                isinstance(item.context_expr, ast.Call)
                and ast.unparse(item.context_expr.func).endswith("atomic_open")
                for item in node.items
            ):
                atomic.update(id(n) for n in ast.walk(node))
        memory = {  # names bound to an in-memory file
            t.id
            for node in ast.walk(tree)
            if isinstance(node, ast.Assign) and ast.unparse(node.value).endswith("BytesIO()")
            for t in node.targets
            if isinstance(t, ast.Name)
        }
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            call = ast.unparse(node.func)
            target = node.args[1] if len(node.args) > 1 else None
            if call == "torch.save" and isinstance(target, ast.Name) and target.id in memory:
                continue
            if (call.endswith(".savefig") or call == "torch.save") and id(node) not in atomic:
                offenders.append(f"{f.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)[:70]}")
    assert offenders == []


def test_writers_of_one_file_never_share_a_temporary(tmp_path):
    from secenv.outputs import atomic_open

    target = tmp_path / "model.zip"
    with atomic_open(target) as a, atomic_open(target) as b:
        assert a.name != b.name  # file descriptors of two distinct temporaries
        names = sorted(p.name for p in tmp_path.iterdir())
        assert len(names) == 2 and all(n.startswith(".model.zip.") for n in names)
        a.write(b"first")
        b.write(b"second")
    assert target.read_bytes() == b"first"  # the last to finish (a, the outer) wins, whole
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]


def test_a_failed_write_removes_the_folders_it_made(tmp_path):
    from secenv.outputs import OutputError, atomic_open

    with pytest.raises(OutputError, match=r"deep/er/f\.png: No space left on device"):
        with atomic_open(tmp_path / "deep" / "er" / "f.png") as fh:
            fh.write(b"half")
            raise OSError(28, "No space left on device")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "deep").mkdir()
    (tmp_path / "deep" / "other").write_text("another writer's")
    with pytest.raises(KeyboardInterrupt):
        with atomic_open(tmp_path / "deep" / "er" / "f.png"):
            raise KeyboardInterrupt
    assert _files(tmp_path) == {"deep", "deep/other"}  # a folder that was there stays


# --- 3. OS errors as one-line input errors ---------------------------------------------------
def _fill(folder: Path) -> None:
    """Fill the file system of ``folder`` to the last byte."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        for size in (2**20, 65536, 4096, 512, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                pass
    finally:
        os.close(fd)
    with pytest.raises(OSError, match="No space"):
        (folder / "probe").write_bytes(b"x")
    (folder / "probe").unlink()


@pytest.fixture
def full_disk(tmp_path):
    """A 4 MiB tmpfs (mounted as root; skipped where that is not permitted)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def _tiny_png(path: Path) -> None:
    from PIL import Image

    Image.new("RGB", (4, 4), "white").save(path)


FULL = [  # (id, argv builder (disk -> argv), previous file or None, the file it names)
    ("audit-json", lambda d: ["audit", str(UNSECURED), "--json", str(d / "r.json")], "r.json"),
    ("show", lambda d: ["show", "thesis_4_5_1", "-o", str(d / "f.png")], "f.png"),
    ("show-plan", lambda d: ["show", str(UNSECURED), "-o", str(d / "f.png")], "f.png"),
    (
        "evaluate",
        lambda d: [
            "evaluate",
            str(UNSECURED),
            "--attackers",
            "honest",
            "--episodes",
            "2",
            "--out",
            str(d / "ev"),
            "--backend",
            "serial",
        ],
        None,
    ),
    (
        "train",
        lambda d: ["train", "--out", str(d / "run"), "--timesteps", "64"],
        None,
    ),
]


@pytest.mark.parametrize("case", FULL, ids=[c[0] for c in FULL])
def test_a_full_disk_is_exit_2_naming_the_file_and_the_old_file_survives(full_disk, case):
    _, argv, previous = case
    if previous == "f.png":
        _tiny_png(full_disk / previous)
    elif previous is not None:
        (full_disk / previous).write_text('{"old": 1}')
    before = (full_disk / previous).read_bytes() if previous else None
    _fill(full_disk)
    listing = _files(full_disk)
    code, err, _ = _bounded(lambda: main(argv(full_disk)), timeout=120)
    assert code == 2, err
    lines = [x for x in err.splitlines() if x.strip() and not x.startswith(("\r", "evaluate"))]
    assert len(lines) == 1 and lines[0].startswith("error: cannot write "), err
    assert "No space left on device" in lines[0] and str(full_disk) in lines[0], err
    assert "Traceback" not in err
    assert _files(full_disk) == listing  # nothing new: no empty folder, no temporary
    if previous:
        assert (full_disk / previous).read_bytes() == before
        _readable(full_disk / previous) if previous.endswith(".png") else None


def test_plan_save_on_a_full_disk_keeps_the_previous_plan(full_disk):
    from secenv.outputs import OutputError

    target = full_disk / "p.json"
    target.write_text(UNSECURED.read_text())
    _fill(full_disk)
    with pytest.raises(OutputError, match=r"cannot write .*p\.json: No space left on device"):
        load_plan(PLANS / "thesis_4_5_1_admm.json").save(target)
    load_plan(target)
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler", "p.json"]


LONG = "n" * 300


def _long_cases(tmp: Path) -> list[tuple[str, list[str]]]:
    return [
        ("audit-input", ["audit", str(tmp / f"{LONG}.json")]),
        ("audit-json", ["audit", str(UNSECURED), "--json", str(tmp / f"{LONG}.json")]),
        ("plan-o", ["plan", "thesis_4_5_1", "--max-iter", "1", "-o", str(tmp / f"{LONG}.json")]),
        ("plan-o-folder", ["plan", "thesis_4_5_1", "-o", str(tmp / LONG / "p.json")]),
        ("show-o", ["show", "thesis_4_5_1", "-o", str(tmp / f"{LONG}.png")]),
        ("show-input", ["show", str(tmp / f"{LONG}.yaml"), "-o", str(tmp / "f.png")]),
        (
            "evaluate-out",
            ["evaluate", str(UNSECURED), "--attackers", "honest", "--out", str(tmp / LONG)],
        ),
        ("train-out", ["train", "--out", str(tmp / LONG)]),
        ("train-config", ["train", "--config", str(tmp / f"{LONG}.yaml")]),
    ]


@pytest.mark.parametrize("case", [c[0] for c in _long_cases(Path("/"))])
def test_a_name_too_long_is_exit_2_in_one_line(tmp_path, capsys, case):
    argv = dict(_long_cases(tmp_path))[case]
    t0 = time.perf_counter()
    code = main(argv)
    assert time.perf_counter() - t0 < 5.0, "refused before the work"
    err = capsys.readouterr().err
    assert code == 2, err
    _one_line_error(err)
    assert "File name too long" in err or "no training config" in err, err
    assert LONG in err  # the name is in the message
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("errno_", "cause"), [(13, "Permission denied"), (5, "Input/output error"), (28, "No space")]
)
def test_os_errors_while_writing_are_exit_2_naming_the_file(
    tmp_path, capsys, monkeypatch, errno_, cause
):
    out = tmp_path / "r.json"
    out.write_text("previous")
    real = os.fsync

    def failing(fd: int) -> None:
        real(fd)
        raise OSError(errno_, os.strerror(errno_))

    monkeypatch.setattr(os, "fsync", failing)
    code = main(["audit", str(UNSECURED), "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    _one_line_error(err, f"cannot write {out}", cause)
    assert out.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_os_errors_of_the_machine_are_exit_2_and_others_stay_bugs(monkeypatch, capsys):
    raise_in_a_command(monkeypatch, OSError(28, "No space left on device", "/data/out.json"))
    assert main(["scenarios"]) == 2
    err = capsys.readouterr().err
    _one_line_error(err, "/data/out.json: No space left on device")
    raise_in_a_command(monkeypatch, OSError(9, "Bad file descriptor"))  # ours: a bug
    assert main(["scenarios"]) == 4
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err


def test_a_solver_failure_stays_exit_3_when_its_last_iterate_cannot_be_kept(
    tmp_path, capsys, monkeypatch
):
    import secenv.cli.plan as cli_plan
    from secenv.outputs import OutputError

    def no_space(path, text):
        raise OutputError(f"cannot write {path}: No space left on device")

    monkeypatch.setattr(cli_plan, "atomic_write_text", no_space)
    out = tmp_path / "p.json"
    code = main(["plan", "thesis_4_5_1", "--planner", "admm", "--max-iter", "1", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "no convergence" in err and "the last iterate was not kept: cannot write" in err
    assert list(tmp_path.iterdir()) == []


# --- 4. numeric edges: input errors naming the field, before any work ----------------------
def _scenario(old: str, new: str) -> str:
    text = SCENARIO.read_text()
    assert old in text, old
    return text.replace(old, new, 1)


BIG = "9" * 5000
ZONE1 = "[[3.0, 3.0], [5.0, 3.0], [5.0, 4.5], [3.0, 4.5]]"
NUMERIC_SCENARIOS = [  # (id, scenario text, the field named)
    ("vertex-1e300", _scenario("[5.0, 3.0], [5.0, 4.5]", "[1e300, 3.0], [5.0, 4.5]"), "obstacles"),
    (
        "obstacle-1e300",
        _scenario(ZONE1, "[[-1e300, -1e300], [1e300, -1e300], [1e300, 1e300], [-1e300, 1e300]]"),
        "obstacles[0].vertices",
    ),
    ("bounds-1e300", _scenario("[8.0, 8.0]]", "[1e300, 1e300]]"), "bounds"),
    ("start-1e300", _scenario("start: [1.5, 0.5]", "start: [1e300, 0.5]"), "teams[0].start"),
    ("sigma_c-1e-300", _scenario("sigma_c: 1.0", "sigma_c: 1e-300"), "field.sigma_c"),
    ("sigma_c-1e300", _scenario("sigma_c: 1.0", "sigma_c: 1e300"), "field.sigma_c"),
    ("dt-1e-300", _scenario("dt: 1.0", "dt: 1e-300"), "dt"),
    ("d_max-1e300", _scenario("d_max: 0.5", "d_max: 1e300"), "d_max"),
    ("camera-range-1e300", _scenario("range: 0.5", "range: 1e300"), "cameras[0].range"),
    ("v_max-1e300", _scenario("v_max: 0.5", "v_max: 1e300"), "v_max"),
    ("horizon-5000-digits", _scenario("horizon: 20", f"horizon: {BIG}"), "line 16"),
    ("range-5000-digits", _scenario("range: 0.5", f"range: {BIG}.5"), "line 34"),
    # YAML integers may hold underscores: 1_1_..._1 is an integer of 5,000 digits there
    (
        "horizon-5000-digits-underscores",
        _scenario("horizon: 20", f"horizon: {'_'.join(BIG)}"),
        "line 16",
    ),
]


@pytest.mark.parametrize(
    ("text", "field"), [c[1:] for c in NUMERIC_SCENARIOS], ids=[c[0] for c in NUMERIC_SCENARIOS]
)
@pytest.mark.parametrize("command", ["plan", "show"])
def test_numeric_edges_of_a_scenario_are_input_errors_naming_the_field(
    tmp_path, text, field, command
):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    out = tmp_path / ("o.json" if command == "plan" else "o.png")
    argv = [command, str(path), "-o", str(out)] + (["--max-iter", "1"] if command == "plan" else [])
    before = _files(tmp_path)

    def run() -> int:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy's overflow warnings were a symptom
            return main(argv)

    code, err, _ = _bounded(run, timeout=30)  # a regression may compute for hours
    assert code == 2, err
    assert err.startswith("error: ") and "Traceback" not in err, err
    assert field in err and str(path) in err, err
    assert max(len(x) for x in err.splitlines()) < 300, "no 300-digit numbers in the message"
    assert _files(tmp_path) == before


def test_polygons_with_huge_coordinates_are_refused_by_the_geometry_itself():
    from secenv.geometry.polygon import check_convex_polygon

    with pytest.raises(ValueError, match="at most 1e\\+100 in magnitude, got 1e\\+300"):
        check_convex_polygon([[0.0, 0.0], [1e300, 0.0], [0.0, 1e300]])
    assert check_convex_polygon([[0.0, 0.0], [1e50, 0.0], [0.0, 1e50]]).shape == (3, 2)


def test_an_integer_of_5000_digits_in_a_plan_is_an_input_error(tmp_path, capsys):
    text = UNSECURED.read_text()
    assert '"t": 8' in text
    path = tmp_path / "p.json"
    path.write_text(text.replace('"t": 8', f'"t": {BIG}', 1))
    t0 = time.perf_counter()
    assert main(["audit", str(path)]) == 2
    assert time.perf_counter() - t0 < 1.0
    _one_line_error(capsys.readouterr().err, str(path), "5,000 digits", "line ")
    with pytest.raises(InputError, match="more than the limit of 4,300"):
        load_plan(path)


DEFAULT_CONFIG = ROOT / "configs" / "training" / "default.yaml"


@pytest.mark.parametrize(
    ("seed", "message"),
    [
        (BIG, "5,000 digits"),
        (str(2**32), "seed must be an integer >= 0 and <= 4294967295, got 4294967296"),
        (str(2**64), "seed must be an integer >= 0 and <= 4294967295"),
        (str(10**400), "got an integer of 401 digits"),
    ],
    ids=["5000-digits", "2**32", "2**64", "10**400"],
)
def test_a_training_seed_out_of_range_is_refused_before_anything_is_written(
    tmp_path, capsys, seed, message
):
    config = tmp_path / "c.yaml"
    text = DEFAULT_CONFIG.read_text()
    assert "seed: 0" in text
    config.write_text(text.replace("seed: 0", f"seed: {seed}", 1))
    code = main(["train", "--config", str(config), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2, err
    _one_line_error(err, str(config), message)
    assert not (tmp_path / "run").exists()  # no run.json, no folder
    with pytest.raises(InputError, match="seed"):
        TrainingConfig(seed=2**32)
    assert TrainingConfig(seed=2**32 - 1).seed == 2**32 - 1


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--episodes", str(10**20)], "--episodes must be at most 100,000,000 per cell"),
        (["--episodes", str(10**10)], "--episodes must be at most 100,000,000 per cell"),
        (["--episodes", str(10**400)], "got an integer of 401 digits"),
        (["--episodes", "1e20"], "invalid int value"),
        (["--episodes", "5", "--seed", str(2**63 - 2)], "--seed + --episodes - 1 must be"),
    ],
    ids=["1e20", "1e10", "10**400", "float-1e20", "seed-past-2**63"],
)
def test_evaluate_budgets_are_checked_before_any_work(tmp_path, extra, message):
    out = tmp_path / "ev"
    argv = ["evaluate", str(UNSECURED), "--attackers", "honest", "--out", str(out), *extra]
    argv += ["--backend", "serial"]

    def run() -> int:
        try:
            return main(argv)
        except SystemExit as exc:  # argparse's own refusal (not an integer)
            return int(exc.code)

    code, err, elapsed = _bounded(run, timeout=30)
    assert code == 2 and elapsed < 2.0, (code, elapsed, err)
    assert message in err and "Traceback" not in err, err
    assert not out.exists()


def test_the_library_checks_budgets_too():
    from baselines.attackers import HonestAttacker
    from secenv.evaluate import evaluate, evaluate_cell

    plan = load_plan(UNSECURED)
    for kwargs, match in (
        ({"episodes": 10**20}, "episodes must be an integer >= 1 and <= 100000000"),
        ({"episodes": 2.5}, "episodes must be an integer"),
        ({"episodes": 5, "seed": 2**63 - 2}, "seed \\+ episodes - 1 must be at most"),
    ):
        with pytest.raises(InputError, match=match):
            evaluate({"u": plan}, {"h": HonestAttacker}, backend="serial", **kwargs)
        with pytest.raises(InputError, match=match):
            evaluate_cell(plan, "u", "h", HonestAttacker(plan), **kwargs)


def test_large_cells_run_in_chunks_of_bounded_memory_with_the_same_metrics(monkeypatch):
    """A cell larger than one batch may hold runs in chunks (serial, pools, evaluate_cell),
    with the metrics and example of one batch."""
    import dataclasses

    import numpy as np

    import secenv.evaluate.backends as backends
    from baselines.attackers import OracleAttacker

    plan = load_plan(UNSECURED)
    whole = backends.evaluate({"u": plan}, {"o": OracleAttacker}, 10, 3, backend="serial")
    one = backends.evaluate_cell(plan, "u", "o", OracleAttacker(plan), 10, 3)
    sizes: list[int] = []
    real = backends.run_batch

    def spy(plan, policy, seeds, defender="assign"):
        sizes.append(len(seeds))
        return real(plan, policy, seeds, defender)

    monkeypatch.setattr(backends, "run_batch", spy)
    per_episode = 64 * (plan.scenario.horizon + 1) * 3
    monkeypatch.setattr(backends, "BATCH_BYTES", 3 * per_episode)  # 3 episodes a batch
    assert backends.max_batch(plan) == 3
    chunked = backends.evaluate({"u": plan}, {"o": OracleAttacker}, 10, 3, backend="serial")
    assert sizes and max(sizes) <= 3 and sum(sizes) == 2 * 10  # the cell and the honest run
    sizes.clear()
    cell = backends.evaluate_cell(plan, "u", "o", OracleAttacker(plan), 10, 3)
    assert sizes == [3, 3, 3, 1]

    def metrics(c):
        d = dataclasses.asdict(c)
        d.pop("example")
        return d

    np.testing.assert_equal(metrics(chunked[0]), metrics(whole[0]))
    np.testing.assert_equal(metrics(cell), metrics(one))
    assert chunked[0].example.seed == whole[0].example.seed == cell.example.seed


# --- 5. bounded parse work: values, list lengths and vertices limited before the work ----
def _big_yaml(shape: str, path: Path) -> Path:
    """A YAML file of ``shape`` near the size limit: the issue's 9.7 MB list (it took 31.7 s
    to parse before its size was refused; 154 s and 2 GB here), scripted tasks (267 s,
    1.6 GB) and a 16 MiB flow list of 8 million integers."""
    text = SCENARIO.read_text()
    if shape == "list-9.7MB":
        text += "\nextra: [" + "[1.0, 2.0], " * 808_000 + "]\n"
    elif shape == "tasks-9.7MB":
        text += (
            "\ntasks:\n  kind: scripted\n  items:\n"
            + "    - {t: 1, position: [1.0, 1.0]}\n" * 280_000
        )
    else:
        n = (16 * 2**20 - 64) // 2
        text = "a: [" + "1," * n + "1]\n"
    path.write_text(text)
    assert 9.5e6 < path.stat().st_size <= 16 * 2**20
    return path


@pytest.mark.parametrize("shape", ["list-9.7MB", "tasks-9.7MB", "ints-16MiB"])
def test_a_yaml_near_the_size_limit_is_refused_in_seconds(tmp_path, shape):
    path = _big_yaml(shape, tmp_path / "s.yaml")
    code, err, elapsed = _bounded(lambda: main(["audit", str(path)]), timeout=20)
    # about 1 s here (the values are counted as they are parsed, with libyaml; the size
    # checks on the text take a tenth of a second)
    assert code == 2 and elapsed < 6.0, (code, elapsed, err)
    _one_line_error(err, str(path), "more than 100,000 values", "the limit of a YAML file")


def test_yaml_values_are_counted_as_they_are_parsed(tmp_path, monkeypatch):
    """Exactly the limit is accepted, one more is refused, before anything is constructed;
    an alias is not parsed again (its expansion is bounded apart, MAX_INPUT_NODES)."""
    import secenv.inputs as sc

    monkeypatch.setattr(sc, "MAX_YAML_NODES", 9)
    path = tmp_path / "c.yaml"
    path.write_text("a: [1, 2, 3]\nb: &x {c: 4}\n")  # root, a, list, 1, 2, 3, b, map, c, 4
    with pytest.raises(InputError, match=r"more than 9 values \(in the list or mapping of line 2"):
        sc.load_yaml(path)
    monkeypatch.setattr(sc, "MAX_YAML_NODES", 10)
    assert sc.load_yaml(path) == {"a": [1, 2, 3], "b": {"c": 4}}
    path.write_text("a: [1, 2, 3]\nb: &x {c: 4}\nd: *x\n")  # and d: 11
    with pytest.raises(InputError, match="more than 10 values"):
        sc.load_yaml(path)
    monkeypatch.setattr(sc, "MAX_YAML_NODES", 11)
    assert sc.load_yaml(path)["d"] == {"c": 4}
    constructed = []
    monkeypatch.setattr(sc._StrictLoader, "construct_document", lambda *a: constructed.append(a))
    monkeypatch.setattr(sc, "MAX_YAML_NODES", 10)
    with pytest.raises(InputError, match="more than 10 values"):
        sc.load_yaml(path)
    assert constructed == []  # refused while it was parsed


def test_block_nesting_is_refused_as_it_is_parsed(tmp_path):
    """``- - - ... 1`` nests a list per two characters, which no bracket count sees."""
    path = tmp_path / "c.yaml"
    path.write_text("- " * 100_000 + "1\n")
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="nested deeper than 64 levels"):
        load_scenario(path)
    assert time.perf_counter() - t0 < 1.0


def _scenario_dict() -> dict:
    import yaml

    return yaml.safe_load(SCENARIO.read_text())


def _square(x: float, y: float, name: str) -> dict:
    return {"name": name, "vertices": [[x, y], [x + 0.1, y], [x + 0.1, y + 0.1], [x, y + 0.1]]}


def _gon(n: int) -> list[list[float]]:
    import math

    return [
        [4 + math.cos(2 * math.pi * k / n), 3.7 + 0.7 * math.sin(2 * math.pi * k / n)]
        for k in range(n)
    ]


SIZE_EDITS = [  # (id, edit of the scenario mapping, message)
    (
        "polygon-5000-vertices",  # the case: it planned past 120 s at --max-iter 20
        lambda d: d["obstacles"][0].update(vertices=_gon(5000)),
        "obstacles[0].vertices: 5,000 vertices, more than the limit 1,000",
    ),
    (
        "vertices-in-all",
        lambda d: d.update(
            forbidden=[{"name": f"f{i}", "vertices": _gon(1000)} for i in range(11)]
        ),
        "obstacles and forbidden: 11,004 vertices in all, more than the limit 10,000",
    ),
    (
        "regions",
        lambda d: d.update(forbidden=[_square(0.1, 0.1, f"f{i}") for i in range(1000)]),
        "obstacles and forbidden: 1,001 regions, more than the limit 1,000",
    ),
    (
        "teams",
        lambda d: d.update(teams=d["teams"] * 334),
        "teams: 1,002 teams, more than the limit 1,000",
    ),
    (
        "schedule-1M",
        lambda d: d.update(schedule=d["schedule"] * 333_334),
        "schedule: 1,000,002 items, more than the limit 10,000",
    ),
    (
        "waypoints",
        lambda d: d.update(waypoints=[{"team": 1, "position": [1, 1], "window": [0, 5]}] * 10_001),
        "waypoints: 10,001 items",
    ),
    (
        "camera-times-1M",
        lambda d: d["cameras"][0].update(times=[8] * 1_000_000),
        "cameras: 1,000,000 times in all, more than the limit 10,000",
    ),
    (
        "tasks",
        lambda d: d.update(
            tasks={"kind": "scripted", "items": [{"t": 1, "position": [1, 1]}] * 10_001}
        ),
        "tasks.items: 10,001 items",
    ),
    (
        "attacker-robots",
        lambda d: d["attacker"].update(robots=["robot_1_1"] * 1001),
        "attacker.robots: 1,001 robots, more than the limit 1,000",
    ),
    (
        "name-1MB",
        lambda d: d["forbidden"][0].update(name="z" * 10**6),
        "forbidden.0.name: String should have at most 200 characters",
    ),
]


@pytest.mark.parametrize(
    ("edit", "message"), [c[1:] for c in SIZE_EDITS], ids=[c[0] for c in SIZE_EDITS]
)
def test_scenario_lists_are_bounded_before_their_items_are_checked(edit, message):
    from secenv.scenario import Scenario

    data = _scenario_dict()
    edit(data)

    def load() -> int:
        Scenario.from_dict(data, "s.yaml")
        return 0

    code, err, elapsed = _bounded(load, timeout=30)
    assert code == 2 and elapsed < 1.0, (code, elapsed, err)
    assert message.replace("forbidden.0", "forbidden[0]") in err, err
    assert max(len(x) for x in err.splitlines()) < 300  # not the million names or items


def test_a_5000_gon_obstacle_is_refused_by_plan_at_once(tmp_path):
    path = tmp_path / "s.yaml"
    text = SCENARIO.read_text().replace(ZONE1, str(_gon(5000)), 1)
    path.write_text(text)
    out = tmp_path / "p.json"
    code, err, elapsed = _bounded(
        lambda: main(["plan", str(path), "--max-iter", "20", "-o", str(out)])
    )
    assert code == 2 and elapsed < 5.0, (code, elapsed, err)
    assert err.startswith("error: ") and "Traceback" not in err
    assert "obstacles[0].vertices: 5,000 vertices, more than the limit 1,000" in err
    assert not out.exists()


def _plan_dict() -> dict:
    data = json.loads(UNSECURED.read_text())
    data.pop("digest", None)
    return data


def _events(data: dict, n: int) -> None:
    r = data["robots"][0]
    coobs = next(e for e in r["events"] if e["kind"] == "coobs")
    r["events"] = [r["events"][0], *[coobs] * n, r["events"][-1]]


PLAN_SIZE_EDITS = [  # (id, edit of the plan mapping, message)
    (
        "robots-40000",  # ran past 120 s
        lambda d: d.update(robots=d["robots"] * 13_334),
        "robots: 40,002 entries, more than the limit 1,000",
    ),
    (
        "events-300000",  # 440,000 took 27 s to load, and were accepted
        lambda d: _events(d, 300_000),
        "events in all, more than the limit 100,000",
    ),
    (
        "flows-400000",  # 46 s
        lambda d: d.update(flows=[{"robot": "robot_1_1", "legs": [[1, 0, 20]]}] * 400_000),
        "flows: 400,000 entries, more than the limit 1,000",
    ),
    (
        "legs",
        lambda d: d.update(flows=[{"robot": "robot_1_1", "legs": [[1, 0, 20]] * 10_001}]),
        "flows: 10,001 legs in all, more than the limit 10,000",
    ),
    (
        "regroup-280000",  # 15 s, and a message of 280,000 lines
        lambda d: d.update(regroup={str(k): [0] * 21 for k in range(280_000)}),
        "regroup: 280,000 entries, more than the limit 1,000",
    ),
    (
        "trajectories",
        lambda d: d.update(trajectories=d["trajectories"] * 334),
        "trajectories: 1,002 entries, more than the limit 1,000",
    ),
]


@pytest.mark.parametrize(
    ("edit", "message"), [c[1:] for c in PLAN_SIZE_EDITS], ids=[c[0] for c in PLAN_SIZE_EDITS]
)
def test_plan_lists_are_bounded_before_their_entries_are_read(tmp_path, edit, message):
    data = _plan_dict()
    edit(data)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data, separators=(",", ":")))
    assert path.stat().st_size < 16 * 2**20
    code, err, elapsed = _bounded(lambda: main(["audit", str(path)]), timeout=30)
    # about 1 to 2 s here: the JSON parse of 16 MiB with its checks of keys and numbers
    assert code == 2 and elapsed < 6.0, (code, elapsed, err)
    _one_line_error(err, str(path), message)


def test_a_plan_at_the_size_limits_is_checked_in_seconds():
    """1,000 robots with 100 events each (the limits): every event's verifier and disk were
    found by a scan of all robots and a list, O(events x robots): 7.4 s for the check
    (24 s of 33 s to load its file), 1.1 s now."""
    import numpy as np

    from secenv.plan import Plan
    from secenv.scenario import Scenario

    T = 99
    sc = Scenario.from_dict(
        {
            "name": "limits",
            "bounds": [[-1, 0], [11, 10]],
            "horizon": T,
            "v_max": 1.0,
            "d_max": 2.0,
            "teams": [{"start": [p, 0.5], "goal": [p, 9.5], "robots": 100} for p in range(10)],
            "schedule": [
                {"teams": [a, a + 1], "t": t} for t in range(1, T) for a in (1, 3, 5, 7, 9)
            ],
        }
    )
    line = np.linspace(0.5, 9.5, T + 1)
    plan = Plan.from_simple(sc, [np.stack([np.full(T + 1, p), line], 1) for p in range(10)])
    assert sum(len(r.events) for r in plan.robots) == 100_000
    t0 = time.perf_counter()
    assert plan.check() == []
    assert time.perf_counter() - t0 < 4.0


def test_robot_lookups_follow_the_robots_of_the_plan():
    import dataclasses

    plan = load_plan(UNSECURED)
    first = plan.robots[0]
    assert plan.robot(first.id) is first
    other = dataclasses.replace(first, team=2)
    plan.robots = (other, first, *plan.robots[1:])  # replaced: looked up again; first wins
    assert plan.robot(first.id) is other
    with pytest.raises(KeyError, match="no robot 'nobody'"):
        plan.robot("nobody")
    with pytest.raises(KeyError, match="no robot"):
        plan.robot(["not", "hashable"])  # type: ignore[arg-type]


@pytest.mark.parametrize("digits", [4300, 4301])
def test_the_digit_limit_is_exact_with_the_fast_check(tmp_path, digits):
    path = tmp_path / "c.yaml"
    path.write_text("a: 1\nb: " + "_".join("9" * digits) + "\n")
    if digits <= 4300:
        with pytest.raises(InputError, match="unknown training settings"):  # read, then refused
            TrainingConfig.load(path)
    else:
        with pytest.raises(InputError, match="line 2: a number of 4,301 digits"):
            TrainingConfig.load(path)


# --- 6. env budgets against memory; seeds in our words ----------------------------------------
def test_a_batch_larger_than_memory_is_refused_before_it_is_allocated():
    """``BatchedEnv(batch_size=10**9)`` was accepted, then allocated until memory ran out
    (here: a MemoryError under the child's 1 GiB allowance, exit 4)."""
    from secenv.env.attacker import AttackerVecEnv
    from secenv.env.batched import BatchedEnv

    plan = load_plan(UNSECURED)
    for make in (
        lambda: BatchedEnv(plan=plan, batch_size=10**9),
        lambda: AttackerVecEnv(10**9, plan=plan),
    ):

        def build(make=make) -> int:
            make()
            return 0

        code, err, elapsed = _bounded(build)
        assert code == 2 and elapsed < 2.0, (code, elapsed, err)
        _one_line_error(err, "batch_size 1,000,000,000 needs about 3.6 TiB", "bytes per entry")
        assert "at most" in err and "entries fit" in err


def test_the_batch_estimate_is_checked_against_the_memory_there_is(monkeypatch):
    import secenv.env.batched as batched

    plan = load_plan(UNSECURED)
    per_entry = batched.BYTES_PER_VALUE * (3 * 27 + 82)
    monkeypatch.setattr(batched, "_memory_bytes", lambda: 50 * per_entry)
    assert batched.BatchedEnv(plan=plan, batch_size=50).batch_size == 50
    with pytest.raises(InputError, match=r"batch_size 51 needs .*; at most 50 entries fit"):
        batched.BatchedEnv(plan=plan, batch_size=51)
    monkeypatch.setattr(batched, "_memory_bytes", lambda: None)  # unknown: not checked
    assert batched.BatchedEnv(plan=plan, batch_size=51).batch_size == 51


def _seeded(entry: str):
    """A function seed -> None that seeds an env through ``entry``."""
    import secenv
    from secenv.env.attacker import AttackerEnv, AttackerVecEnv

    plan = load_plan(UNSECURED)
    if entry == "pettingzoo-reset":
        env = secenv.parallel_env(plan=plan)
        return lambda s: env.reset(seed=s)
    if entry == "gymnasium-reset":
        single = AttackerEnv(plan=plan)
        return lambda s: single.reset(seed=s)
    if entry == "vecenv-seed":
        vec = AttackerVecEnv(2, plan=plan)
        return lambda s: vec.seed(s)
    if entry == "vecenv-init":
        return lambda s: AttackerVecEnv(2, plan=plan, seed=s)
    from secenv.env.batched import BatchedEnv

    batch = BatchedEnv(plan=plan, batch_size=1)
    return lambda s: batch.reset([s])


SEED_ENTRIES = [
    "pettingzoo-reset",
    "gymnasium-reset",
    "vecenv-seed",
    "vecenv-init",
    "batched-reset",
]


@pytest.mark.parametrize("entry", SEED_ENTRIES)
def test_bad_seeds_are_refused_in_our_words(entry):
    """-1 and 3.5 ended in numpy's "expected non-negative integer" and "SeedSequence expects
    int or sequence of ints for entropy"."""
    seed = _seeded(entry)
    for bad, shown in ((-1, "-1"), (3.5, "3.5"), (True, "True"), ("7", "'7'")):
        with pytest.raises(
            InputError,
            match=r"seeds? must be (None or an integer >= 0|non-negative integers or None)",
        ) as err:
            seed(bad)
        assert str(err.value).endswith(f"got {shown}")
    seed(0)
    seed(2**70)  # numpy's seeds are integers of any size
