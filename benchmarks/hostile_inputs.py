"""Hostile inputs and faults (issue 35): each case of the issue, before and after, in one run.

Every case runs as its own process (``python -m secenv.cli ...``, or ``python -c`` for the API
cases) against HEAD and, with ``--before DIR``, against an older source tree with ``PYTHONPATH``
set to it: an unpacked commit, ``git archive 881b4c1 | tar -x -C DIR``, the tree before the
first change for issue 35 and before issue 34's CLI path check (which already refused devices on
the command line). A watchdog kills a case past its time limit or past 2 GiB of resident memory
(the "before" of ``audit /dev/zero`` grew to 6.6 GB in 6 s). The table gives, per case and tree:
the exit code (``killed``: by the watchdog; two codes for two processes), the wall time (from the
signal, for the SIGTERM cases), the peak resident memory, the lines on stderr, whether a
traceback was printed, what was left behind or damaged, and the error line (cut to 90
characters; for a traceback, the exception's line).

The full-disk cases mount a 4 MiB tmpfs (root only; ``skipped`` elsewhere) and fill it to the
last byte after writing the previous output, so "kept" means the previous file is
byte-identical afterwards. The API cases raise (exit 1 with a traceback) in both trees: what
changed there is the exception and its message.

    .venv/bin/python benchmarks/hostile_inputs.py [--before DIR] [--only ID ...]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the repository root: tests/
from tests.test_faults_os import _fill as fill  # noqa: E402

RSS_LIMIT = 2 * 2**30
LONG = "n" * 300


@dataclass
class Case:
    """One hostile input: ``argv(tree, tmp)`` gives the process's arguments after the
    interpreter (``-m secenv.cli ...`` or ``-c CODE``); ``setup(tree, tmp)`` writes its files;
    ``after(tmp)`` says what was left behind or damaged ("" when nothing)."""

    id: str
    what: str
    argv: Callable[[Path, Path], list[str]]
    setup: Callable[[Path, Path], None] = lambda tree, tmp: None
    after: Callable[[Path], str] = lambda tmp: ""
    timeout: float = 30.0
    disk: bool = False  # needs the small tmpfs at tmp / "disk"
    sigterm_at: float | None = None  # send SIGTERM this many seconds after the start
    #: a second process started at the same time (two writers of one run folder)
    twin: Callable[[Path, Path], list[str]] | None = None


def cli(*args: str) -> list[str]:
    return ["-m", "secenv.cli", *args]


def plan_file(tree: Path, name: str = "thesis_4_5_1_admm_unsecured.json") -> Path:
    return tree / "configs" / "plans" / name


def scenario_file(tree: Path) -> Path:
    return tree / "configs" / "scenarios" / "thesis_4_5_1.yaml"


def edited_scenario(old: str, new: str, name: str = "s.yaml") -> Callable[[Path, Path], None]:
    def setup(tree: Path, tmp: Path) -> None:
        text = scenario_file(tree).read_text()
        assert old in text, old
        (tmp / name).write_text(text.replace(old, new, 1))

    return setup


def many_vertices(n: int) -> Callable[[Path, Path], None]:
    import math

    pts = [
        [
            round(4.0 + 0.6 * math.cos(2 * math.pi * k / n), 9),
            round(6.0 + 0.6 * math.sin(2 * math.pi * k / n), 9),
        ]
        for k in range(n)
    ]
    return edited_scenario(
        "obstacles:\n", f"obstacles:\n  - {{name: ngon, vertices: {json.dumps(pts)}}}\n"
    )


def huge_yaml(tree: Path, tmp: Path) -> None:
    """A 9.7 MB scenario (under the 16 MiB input limit): a co-observation list of 400,000."""
    text = scenario_file(tree).read_text()
    items = "".join("  - {teams: [1, 2], t: 8}\n" for _ in range(400_000))
    (tmp / "s.yaml").write_text(text.replace("schedule:\n", "schedule:\n" + items, 1))


def digits_plan(tree: Path, tmp: Path) -> None:
    data = json.loads(plan_file(tree).read_text())
    (tmp / "p.json").write_text(
        json.dumps(data).replace('"horizon": 20', '"horizon": 2' + "0" * 5000, 1)
    )


def digits_config(tree: Path, tmp: Path) -> None:
    text = (tree / "configs" / "training" / "default.yaml").read_text()
    (tmp / "c.yaml").write_text(re.sub(r"^seed: 0", "seed: 1" + "0" * 5000, text, flags=re.M))


def seed_config(tree: Path, tmp: Path) -> None:
    text = (tree / "configs" / "training" / "default.yaml").read_text()
    text = re.sub(r"^seed: 0", "seed: 4294967296", text, flags=re.M)
    (tmp / "c.yaml").write_text(re.sub(r"^timesteps: \d+", "timesteps: 64", text, flags=re.M))


def two_seeds(tree: Path, tmp: Path) -> None:
    text = (tree / "configs" / "training" / "default.yaml").read_text()
    text = re.sub(r"^timesteps: \d+", "timesteps: 4096", text, flags=re.M)
    for seed in (1, 2):
        (tmp / f"c{seed}.yaml").write_text(re.sub(r"^seed: 0", f"seed: {seed}", text, flags=re.M))


def fifo(tree: Path, tmp: Path) -> None:
    os.mkfifo(tmp / "f.json")


def leftovers(folder: str) -> Callable[[Path], str]:
    def after(tmp: Path) -> str:
        p = tmp / folder
        if not p.exists():
            return ""
        names = sorted(str(q.relative_to(tmp)) for q in p.rglob("*"))
        return "left " + (", ".join(names) if names else f"an empty {folder}/")

    return after


def api(code: str) -> Callable[[Path, Path], list[str]]:
    return lambda tree, tmp: ["-c", code]


# ---- full disk: write the previous output, fill the disk, run the command, compare ----


def tiny_png(path: Path) -> None:
    from PIL import Image

    Image.new("RGB", (4, 4), "white").save(path)


def full_disk_setup(previous: str | None) -> Callable[[Path, Path], None]:
    def setup(tree: Path, tmp: Path) -> None:
        d = tmp / "disk"
        if previous and previous.endswith(".png"):
            tiny_png(d / previous)
        elif previous:
            (d / previous).write_text(plan_file(tree).read_text())
        if previous:
            (tmp / "previous").write_bytes((d / previous).read_bytes())
        fill(d)  # the fault tests' filler: to the last byte, checked

    return setup


def full_disk_after(previous: str | None) -> Callable[[Path], str]:
    def after(tmp: Path) -> str:
        d = tmp / "disk"
        new = sorted(p.name for p in d.iterdir() if p.name not in ("filler", previous))
        notes = []
        if previous:
            same = (d / previous).read_bytes() == (tmp / "previous").read_bytes()
            notes.append("previous kept" if same else "PREVIOUS DAMAGED")
        if new:
            notes.append("left " + ", ".join(new))
        return "; ".join(notes)

    return after


def cases() -> list[Case]:
    evaluate = ["--attackers", "honest", "--episodes", "2", "--backend", "serial"]
    out = [
        Case("audit-dev-zero", "secenv audit /dev/zero", lambda t, d: cli("audit", "/dev/zero")),
        Case(
            "plan-dev-zero",
            "secenv plan /dev/zero -o x.json",
            lambda t, d: cli("plan", "/dev/zero", "-o", str(d / "x.json")),
        ),
        Case(
            "audit-fifo",
            "secenv audit FIFO (no writer)",
            lambda t, d: cli("audit", str(d / "f.json")),
            setup=fifo,
            timeout=15,
        ),
        Case(
            "sigterm-dev-zero",
            "SIGTERM 2 s into audit /dev/zero",
            lambda t, d: cli("audit", "/dev/zero"),
            sigterm_at=2.0,
            timeout=8,
        ),
        Case(
            "sigterm-evaluate",
            "SIGTERM 8 s into evaluate --workers 2",
            lambda t, d: cli(
                "evaluate",
                str(plan_file(t)),
                "--episodes",
                "5000",
                "--workers",
                "2",
                "--out",
                str(d / "ev"),
            ),
            sigterm_at=8.0,
            timeout=25,
        ),
        Case(
            "long-input",
            "audit of a 300-character name",
            lambda t, d: cli("audit", str(d / f"{LONG}.json")),
        ),
        Case(
            "long-plan-o",
            "plan -o a 300-character name",
            lambda t, d: cli(
                "plan", str(scenario_file(t)), "--max-iter", "1", "-o", str(d / f"{LONG}.json")
            ),
            timeout=60,
        ),
        Case(
            "long-show-o",
            "show -o a 300-character name",
            lambda t, d: cli("show", str(scenario_file(t)), "-o", str(d / f"{LONG}.png")),
        ),
        Case(
            "coord-1e300",
            "polygon coordinate 1e300 (show)",
            lambda t, d: cli("show", str(d / "s.yaml"), "-o", str(d / "f.png")),
            setup=edited_scenario("[3.0, 3.0], [5.0, 3.0]", "[1e300, 3.0], [5.0, 3.0]"),
        ),
        Case(
            "coord-1e300-plan",
            "polygon coordinate 1e300 (plan)",
            lambda t, d: cli("plan", str(d / "s.yaml"), "--max-iter", "5", "-o", str(d / "p.json")),
            setup=edited_scenario("[3.0, 3.0], [5.0, 3.0]", "[1e300, 3.0], [5.0, 3.0]"),
            timeout=60,
        ),
        Case(
            "sigma-c-1e-300",
            "field sigma_c 1e-300 (plan)",
            lambda t, d: cli("plan", str(d / "s.yaml"), "--max-iter", "5", "-o", str(d / "p.json")),
            setup=edited_scenario("sigma_c: 1.0", "sigma_c: 1e-300"),
            timeout=60,
        ),
        Case(
            "dmax-1e300",
            "d_max 1e300 (plan)",
            lambda t, d: cli("plan", str(d / "s.yaml"), "-o", str(d / "p.json")),
            setup=edited_scenario("d_max: 0.5", "d_max: 1e300"),
            timeout=120,
        ),
        Case(
            "camera-range-1e300",
            "a camera range of 1e300 (plan)",
            lambda t, d: cli("plan", str(d / "s.yaml"), "-o", str(d / "p.json")),
            setup=edited_scenario("range: 0.5", "range: 1e300"),
            timeout=120,
        ),
        Case(
            "vmax-1e300",
            "v_max with 300 digits (show)",
            lambda t, d: cli("show", str(d / "s.yaml"), "-o", str(d / "f.png")),
            setup=edited_scenario("v_max: 0.5", "v_max: 1" + "0" * 300 + ".0"),
        ),
        Case(
            "digits-plan",
            "a 5,001-digit integer in a plan JSON (audit)",
            lambda t, d: cli("audit", str(d / "p.json")),
            setup=digits_plan,
        ),
        Case(
            "digits-scenario",
            "a 5,001-digit integer in a scenario (show)",
            lambda t, d: cli("show", str(d / "s.yaml"), "-o", str(d / "f.png")),
            setup=edited_scenario("horizon: 20", "horizon: 2" + "0" * 5000),
        ),
        Case(
            "digits-config",
            "a 5,001-digit seed in a training config",
            lambda t, d: cli("train", "--config", str(d / "c.yaml"), "--out", str(d / "run")),
            setup=digits_config,
            after=leftovers("run"),
        ),
        Case(
            "seed-2**32",
            "training seed 2**32",
            lambda t, d: cli("train", "--config", str(d / "c.yaml"), "--out", str(d / "run")),
            setup=seed_config,
            after=leftovers("run"),
            timeout=60,
        ),
        Case(
            "two-trains",
            "two train runs (seeds 1, 2) into one --out",
            lambda t, d: cli("train", "--config", str(d / "c1.yaml"), "--out", str(d / "run")),
            twin=lambda t, d: cli("train", "--config", str(d / "c2.yaml"), "--out", str(d / "run")),
            setup=two_seeds,
            timeout=240,
        ),
        Case(
            "episodes-1e20",
            "evaluate --episodes 10**20",
            lambda t, d: cli(
                "evaluate", str(plan_file(t)), "--episodes", "1" + "0" * 20, "--out", str(d / "ev")
            ),
            after=leftovers("ev"),
        ),
        Case(
            "episodes-1e10",
            "evaluate --episodes 10**10 --backend serial",
            lambda t, d: cli(
                "evaluate",
                str(plan_file(t)),
                "--attackers",
                "honest",
                "--episodes",
                "10000000000",
                "--backend",
                "serial",
                "--out",
                str(d / "ev"),
            ),
            after=leftovers("ev"),
        ),
        Case(
            "ngon-5000",
            "a 5,000-vertex obstacle (plan --max-iter 20)",
            lambda t, d: cli(
                "plan",
                str(d / "s.yaml"),
                "--planner",
                "admm-unsecured",
                "--max-iter",
                "20",
                "-o",
                str(d / "p.json"),
            ),
            setup=many_vertices(5000),
            timeout=60,
        ),
        Case(
            "yaml-9.7MB",
            "a 9.7 MB scenario (show)",
            lambda t, d: cli("show", str(d / "s.yaml"), "-o", str(d / "f.png")),
            setup=huge_yaml,
            timeout=60,
        ),
        Case(
            "batch-1e9",
            "BatchedEnv(batch_size=10**9)",
            api(
                "from secenv.env import BatchedEnv\nBatchedEnv(batch_size=10**9)\nprint('accepted')"
            ),
        ),
        Case(
            "make-batch-size",
            "secenv.make(id, batch_size=4)",
            api("import secenv\nsecenv.make(secenv.env_ids()[0], batch_size=4)\nprint('accepted')"),
        ),
        Case(
            "reset-seed--1",
            "parallel_env().reset(seed=-1)",
            api("import secenv\nsecenv.parallel_env().reset(seed=-1)\nprint('accepted')"),
        ),
        Case(
            "reset-seed-3.5",
            "parallel_env().reset(seed=3.5)",
            api("import secenv\nsecenv.parallel_env().reset(seed=3.5)\nprint('accepted')"),
        ),
    ]
    full = [
        (
            "full-show",
            "show -o over a figure, full disk",
            lambda t, d: ["show", str(scenario_file(t)), "-o", str(d / "disk" / "f.png")],
            "f.png",
        ),
        (
            "full-plan-o",
            "plan -o over a plan, full disk",
            lambda t, d: [
                "plan",
                str(scenario_file(t)),
                "--planner",
                "admm-unsecured",  # converges (about 17 s of CPU), so the write is reached
                "-o",
                str(d / "disk" / "p.json"),
            ],
            "p.json",
        ),
        (
            "full-audit-json",
            "audit --json over a report, full disk",
            lambda t, d: ["audit", str(plan_file(t)), "--json", str(d / "disk" / "p.json")],
            "p.json",
        ),
        (
            "full-evaluate",
            "evaluate --out, full disk",
            lambda t, d: [
                "evaluate",
                str(plan_file(t)),
                *evaluate,
                "--out",
                str(d / "disk" / "ev"),
            ],
            None,
        ),
        (
            "full-train",
            "train --out, full disk",
            lambda t, d: ["train", "--out", str(d / "disk" / "run"), "--timesteps", "64"],
            None,
        ),
    ]
    for cid, what, argv, previous in full:
        out.append(
            Case(
                cid,
                what,
                lambda t, d, argv=argv: cli(*argv(t, d)),
                setup=full_disk_setup(previous),
                after=full_disk_after(previous),
                disk=True,
                timeout=240,
            )
        )
    return out


@dataclass
class Result:
    code: str
    wall: float
    rss_mb: float
    lines: int
    traceback: bool
    first: str
    after: str


def rss(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def mount_disk(path: Path) -> bool:
    path.mkdir()
    if os.geteuid() != 0:
        return False
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(path)], capture_output=True
    )
    return r.returncode == 0


def run_case(case: Case, tree: Path) -> Result:
    tmp = Path(tempfile.mkdtemp(prefix=f"hostile-{case.id}-"))
    mounted = False
    try:
        if case.disk:
            mounted = mount_disk(tmp / "disk")
            if not mounted:
                return Result("skipped", 0, 0, 0, False, "needs root to mount a tmpfs", "")
        case.setup(tree, tmp)
        env = {
            **os.environ,
            "PYTHONPATH": str(tree),
            "OMP_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
        }
        env.pop("VIRTUAL_ENV", None)
        err_path = tmp / "stderr.txt"
        with open(err_path, "w") as err, open(os.devnull, "w") as null:
            t0 = time.perf_counter()
            procs = [
                subprocess.Popen(
                    [sys.executable, *argv(tree, tmp)],
                    cwd=tmp,
                    env=env,
                    stdout=null,
                    stderr=err,
                    start_new_session=True,
                )
                for argv in ([case.argv] + ([case.twin] if case.twin else []))
            ]
            peak, killed, termed, t0_term = 0, False, False, 0.0
            while any(p.poll() is None for p in procs):
                now = time.perf_counter() - t0
                peak = max(peak, max(rss(p.pid) for p in procs))
                if case.sigterm_at is not None and not termed and now >= case.sigterm_at:
                    for p in procs:
                        p.send_signal(signal.SIGTERM)
                    termed, t0_term = True, time.perf_counter()
                if now > case.timeout or peak > RSS_LIMIT:
                    for p in procs:
                        if p.poll() is None:
                            os.killpg(p.pid, signal.SIGKILL)
                            p.wait()
                    killed = True
                    break
                time.sleep(0.05)
            wall = time.perf_counter() - (t0_term if termed else t0)
        text = err_path.read_text(errors="replace").replace(f"{tmp}/", "./")
        # a progress bar rewrites its line with \r: keep what each line ended as
        lines = [x.rsplit("\r", 1)[-1] for x in text.split("\n")]
        lines = [x for x in lines if x.strip()]
        if "Traceback" in text:  # the exception's own line: the last one not indented
            first = next((x for x in reversed(lines) if not x.startswith(" ")), "")
        else:
            first = next((x for x in lines if "error" in x.lower()), lines[-1] if lines else "")
        code = "killed" if killed else "/".join(str(p.returncode) for p in procs)
        if killed and peak > RSS_LIMIT:
            code = "killed (memory)"
        left = case.after(tmp)
        if case.sigterm_at is not None:  # the wall time is from the signal to the end
            left = "; ".join(x for x in (left, "" if termed else "ended before the signal") if x)
        return Result(code, wall, peak / 2**20, len(lines), "Traceback" in text, first[:90], left)
    finally:
        if mounted:
            subprocess.run(["umount", str(tmp / "disk")], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=None, help="an older source tree")
    ap.add_argument("--only", nargs="*", default=None, help="case ids to run")
    args = ap.parse_args(argv)
    trees = [("after", ROOT)] + ([("before", args.before.resolve())] if args.before else [])
    if args.before and not (args.before / "secenv" / "cli" / "__main__.py").is_file():
        raise SystemExit(f"--before {args.before}: not a secenv source tree")
    todo = [c for c in cases() if args.only is None or c.id in args.only]
    print(f"python {sys.version.split()[0]}, load {os.getloadavg()[0]:.1f}")
    print(
        "| case | tree | exit | wall s | peak MB | stderr lines | traceback | left / kept "
        "| first error line |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for case in todo:
        for label, tree in reversed(trees):  # before first, then after
            r = run_case(case, tree)
            first = r.first.replace("|", "/")
            print(
                f"| {case.id} ({case.what}) | {label} | {r.code} | {r.wall:.1f} | {r.rss_mb:.0f} | "
                f"{r.lines} | {'yes' if r.traceback else 'no'} | {r.after or '-'} | {first} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
