"""Cold start: the first ``secenv evaluate`` on a fresh numba cache against a warm one, in one run.

Each case gets an empty ``NUMBA_CACHE_DIR`` (what a fresh install has) and times ``secenv
evaluate configs/plans/thesis_4_5_1_admm.json --episodes 200`` twice (first run, second run):
without a warm-up, and after ``secenv warmup`` (what ``make venv`` runs; timed too). Each
time is the wall clock and the CPU time (user + sys) of the whole process tree, pool workers
and the forkserver included (this process is their subreaper, so it reaps them and the kernel
adds their CPU time to its children's): on a machine other jobs load, the CPU time moves
much less than the wall clock. ``--before DIR`` adds the same cases for another source tree
first (an unpacked older commit: ``git archive COMMIT | tar -x -C DIR``), run from ``DIR``
with ``PYTHONPATH=DIR``, so that the code before a change and after it are timed in the same
run on the same machine; ``--warm-only`` runs only the cases after ``secenv warmup``;
``--repeat N`` runs the cases N times, interleaved, for the spread. ``--compare-workers``
instead times this tree's evaluation on one warmed cache with ``--workers`` set to every CPU
and to 1 (this process), with and without the example figures (``--no-examples``).

    .venv/bin/python benchmarks/cold_start.py [--before DIR] [--episodes 200] [--warm-only]
    .venv/bin/python benchmarks/cold_start.py --compare-workers [--episodes 1000] [--repeat 2]

``--phases``: where a warm run's time goes, in a fresh process on a warmed cache, by what
``secenv evaluate`` does in turn (in one process, as it now runs a matrix this small): wall
clock and CPU time of each step.

    .venv/bin/python benchmarks/cold_start.py --phases [--episodes 200]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLAN = "configs/plans/thesis_4_5_1_admm.json"
PR_SET_CHILD_SUBREAPER = 36


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _reap_orphans(limit_s: float = 10.0) -> None:
    """Wait for the descendants left behind (the forkserver ends once its parent has gone)."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            time.sleep(0.05)


def timed(argv: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """Wall clock and CPU seconds (user + sys, the whole process tree) of one command."""
    cpu, start = _children_cpu(), time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    took = time.perf_counter() - start
    _reap_orphans()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return took, _children_cpu() - cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=None, help="an older source tree to time")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--warm-only", action="store_true", help="only the cases after warm-up")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--compare-workers", action="store_true", help="a pool against none")
    ap.add_argument("--phases", action="store_true", help="a warm run, step by step")
    ap.add_argument("--phases-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.phases_child:
        return phases(args.episodes)
    if sys.platform == "linux":  # orphaned descendants come to this process: their CPU counts
        ctypes.CDLL(None).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    secenv = [sys.executable, "-m", "secenv.cli"]
    print(
        f"load {' '.join(f'{x:.2f}' for x in os.getloadavg())}, {os.cpu_count()} cores; {PLAN}, "
        f"{args.episodes} episodes; each time: wall clock / CPU (user + sys, process tree)"
    )
    if args.compare_workers:
        return compare_workers(secenv, args.episodes, args.repeat)
    if args.phases:
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": tmp}
            timed([*secenv, "warmup"], ROOT, env)
            child = [sys.executable, __file__, "--phases-child", "--episodes", str(args.episodes)]
            return subprocess.run(child, cwd=ROOT, env=env).returncode
    trees = [("before", args.before.resolve())] if args.before is not None else []
    trees.append(("after" if args.before is not None else "this tree", ROOT))
    warmups = [True] if args.warm_only else [False, True]
    with tempfile.TemporaryDirectory() as tmp:

        def case(name: str, tree: Path, warmup: bool) -> None:
            env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp)}
            if tree != ROOT:
                env["PYTHONPATH"] = str(tree)
            parts = []
            if warmup:
                wall, cpu = timed([*secenv, "warmup"], tree, env)
                parts.append(f"secenv warmup {wall:.1f} / {cpu:.1f} s")
            for run in ("first run", "second run"):
                out = tempfile.mkdtemp(dir=tmp)
                cmd = [*secenv, "evaluate", PLAN, "--episodes", str(args.episodes), "--out", out]
                wall, cpu = timed(cmd, tree, env)
                parts.append(f"{run} {wall:.1f} / {cpu:.1f} s")
            label = f"{name}, {'secenv warmup' if warmup else 'fresh cache, no warm-up'}"
            print(f"{label:<36} {' | '.join(parts)}  (load {os.getloadavg()[0]:.2f})", flush=True)

        for _ in range(args.repeat):
            for warmup in warmups:
                for name, tree in trees:
                    case(name, tree, warmup)
    return 0


def phases(episodes: int) -> int:
    """The steps of a warm ``secenv evaluate PLAN --episodes N`` in this process, each timed."""
    last = [time.perf_counter(), time.process_time()]

    def mark(name: str) -> None:
        wall, cpu = time.perf_counter(), time.process_time()
        print(f"{name:<40} {wall - last[0]:5.2f} / {cpu - last[1]:5.2f} s", flush=True)
        last[:] = [wall, cpu]

    import secenv.cli  # noqa: F401

    mark("import secenv.cli")
    from secenv.cli.common import attacker_factories, default_attackers
    from secenv.plan import load_plan

    plan = load_plan(PLAN)
    factories = attacker_factories(default_attackers(), {"p": plan})
    mark("plan and attackers")
    import scipy.stats  # noqa: F401

    mark("import scipy.stats (Wilson intervals)")
    from secenv.evaluate import evaluate

    evaluate({"p": plan}, {"honest": factories["honest"]}, 1, backend="serial")
    mark("secenv.evaluate, the kernels, numba cache")
    cells = evaluate({"p": plan}, factories, episodes, backend="serial")
    mark(f"{len(cells)} cells x {episodes} episodes")
    from secenv.security import audit
    from secenv.viz.episodes import bar_chart, example_figures
    from secenv.viz.viewer import write_viewer

    report = audit(plan)
    mark("the audit (for the figures)")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for c in cells:
            assert c.example is not None
            example_figures(c.example, out / "a.png", out / "a.gif", c.attacker, report)
            mark(f"still + GIF, {c.attacker}")  # the first: with matplotlib's import
            write_viewer(c.example, out / "a.html", c.attacker)
            mark(f"viewer, {c.attacker}")
        bar_chart(cells, out / "m.png")
        mark("bar chart")
    return 0


def compare_workers(secenv: list[str], episodes: int, repeat: int) -> int:
    """``--workers`` every CPU against 1, with and without the examples, on one warm cache."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp)}
        timed([*secenv, "warmup"], ROOT, env)
        for _ in range(repeat):
            for examples in ("--examples", "--no-examples"):
                for workers in (os.cpu_count() or 1, 1):
                    out = tempfile.mkdtemp(dir=tmp)
                    cmd = [*secenv, "evaluate", PLAN, "--episodes", str(episodes), examples]
                    wall, cpu = timed([*cmd, "--workers", str(workers), "--out", out], ROOT, env)
                    print(
                        f"--workers {workers} {examples:<14} {wall:.1f} / {cpu:.1f} s  "
                        f"(load {os.getloadavg()[0]:.2f})",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
