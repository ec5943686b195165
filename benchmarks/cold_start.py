"""Cold start: the first ``secenv evaluate`` on a fresh numba cache against a warm one, in one run.

Each case gets an empty ``NUMBA_CACHE_DIR`` (what a fresh install has) and times, wall clock,
``secenv evaluate configs/plans/thesis_4_5_1_admm.json --episodes 200`` twice (first run,
second run): without a warm-up, and after ``secenv warmup`` (what ``make venv`` runs; timed
too). ``--before DIR`` adds the same two runs of another source tree first (an unpacked older
commit: ``git archive COMMIT | tar -x -C DIR``), run from ``DIR`` with ``PYTHONPATH=DIR``, so
that the code before a change and after it are timed in the same run on the same machine.

    .venv/bin/python benchmarks/cold_start.py [--before DIR] [--episodes 200]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLAN = "configs/plans/thesis_4_5_1_admm.json"


def timed(argv: list[str], cwd: Path, env: dict[str, str]) -> float:
    start = time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    took = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return took


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=None, help="an older source tree to time")
    ap.add_argument("--episodes", type=int, default=200)
    args = ap.parse_args(argv)
    secenv = [sys.executable, "-m", "secenv.cli"]
    load = os.getloadavg()[0]
    print(f"load {load:.2f}, {os.cpu_count()} cores; {PLAN}, {args.episodes} episodes")
    with tempfile.TemporaryDirectory() as tmp:

        def case(name: str, tree: Path, warmup: bool) -> None:
            env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp)}
            if tree != ROOT:
                env["PYTHONPATH"] = str(tree)
            parts = []
            if warmup:
                parts.append(f"secenv warmup {timed([*secenv, 'warmup'], tree, env):.1f} s")
            for run in ("first run", "second run"):
                out = tempfile.mkdtemp(dir=tmp)
                cmd = [*secenv, "evaluate", PLAN, "--episodes", str(args.episodes), "--out", out]
                parts.append(f"{run} {timed(cmd, tree, env):.1f} s")
            print(f"{name:<28} {' | '.join(parts)}", flush=True)

        if args.before is not None:
            case("before (--before tree)", args.before.resolve(), warmup=False)
        case("fresh cache, no warm-up", ROOT, warmup=False)
        case("fresh cache, secenv warmup", ROOT, warmup=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
