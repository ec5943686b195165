"""secenv warmup: every numba kernel compiled once, with the argument types the library uses."""

import json
import os
import subprocess
import sys

import pytest

from secenv.warmup import ENTRY_KERNELS
from tests.conftest import ROOT

# In a fresh interpreter (so that nothing compiled earlier in this process hides a gap): the
# command, then a serial evaluation of every default attacker on two plans (one with an attack
# to find, one with obstacles and online tasks) and a few steps of the parallel env; prints the
# signatures warm() left and those the run added.
COVERAGE = """
import json, numpy as np, secenv
from secenv.cli import main
from secenv.cli.common import attacker_factories, default_attackers
from secenv.evaluate import evaluate
from secenv.plan import load_plan
from secenv.warmup import signatures, is_cached
assert main(["warmup"]) == 0
warmed = signatures()
plans = {n: load_plan(n) for n in ("thesis_4_5_1_admm_unsecured", "thesis_6_6_admm")}
evaluate(plans, attacker_factories(default_attackers(), plans), episodes=3, backend="serial")
env = secenv.parallel_env(plan="thesis_6_6_admm", cbf=True)
env.reset(seed=0)
while env.agents:
    env.step({a: env.action_space(a).sample() for a in env.agents})
after = signatures()
new = {k: sorted(set(v) - set(warmed[k])) for k, v in after.items() if set(v) - set(warmed[k])}
print(json.dumps({"warmed": warmed, "new": new, "cached": is_cached()}))
"""


def run_python(code, **env):
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **env},
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_warmup_compiles_every_kernel_an_evaluation_calls():
    out = run_python(COVERAGE)
    first, last = out.strip().splitlines()[0], out.strip().splitlines()[-1]
    assert first.startswith("warmed ") and "cache: " in first  # the command's one line
    report = json.loads(last)
    assert report["new"] == {}  # the run compiled nothing warm() had not
    assert report["cached"]
    for k in ENTRY_KERNELS:
        assert report["warmed"][k], f"{k} not compiled by warm()"


def test_a_cold_cache_is_seen_cold(tmp_path):
    """An empty cache folder is cold (nothing compiled to find out); the project's is warm."""
    code = "from secenv.warmup import is_cached; print(is_cached())"
    assert run_python(code, NUMBA_CACHE_DIR=str(tmp_path)).strip() == "False"
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]  # nothing compiled
    from secenv.warmup import ensure_cached, is_cached

    ensure_cached()  # warms where this machine's cache is cold, else only looks
    assert is_cached() and ensure_cached() is None


@pytest.mark.slow
def test_first_evaluate_after_warmup_compiles_nothing(tmp_path):
    """On a fresh cache: ``secenv warmup`` (make venv runs it), then the first ``secenv
    evaluate`` with two workers adds or rewrites no cache file (about a minute)."""
    cache = tmp_path / "numba"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    secenv = [sys.executable, "-m", "secenv.cli"]
    subprocess.run([*secenv, "warmup"], check=True, env=env, cwd=ROOT, capture_output=True)
    files = {p: p.stat().st_mtime_ns for p in cache.rglob("*") if p.is_file()}
    assert files
    plan, out = "configs/plans/thesis_4_5_1_admm.json", str(tmp_path / "out")
    subprocess.run(
        [*secenv, "evaluate", plan, "--episodes", "100", "--workers", "2", "--out", out],
        check=True,
        env=env,
        cwd=ROOT,
        capture_output=True,
    )
    assert {p: p.stat().st_mtime_ns for p in cache.rglob("*") if p.is_file()} == files
