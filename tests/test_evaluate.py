import math
import sys

import numpy as np
import pytest
from PIL import Image
from scipy.stats import binomtest

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker, RandomAttacker
from secenv.errors import InputError
from secenv.evaluate import evaluate, evaluate_cell, wilson, write_report
from secenv.plan import load_plan
from secenv.viz.viewer import read_viewer
from tests.attackers.test_policies import episodes as run_episodes
from tests.conftest import ROOT

PLANS = ROOT / "configs" / "plans"
SECURED = load_plan(PLANS / "thesis_4_5_1_admm.json")
UNSECURED = load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json")


def same_metrics(a, b):
    """Cells with identical metrics (NaN equal to NaN), examples from the same episode."""
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_equal(x.metrics(), y.metrics())
        assert x.example.seed == y.example.seed
        np.testing.assert_array_equal(x.example.positions, y.example.positions)


def wilson_by_hand(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval as secenv wrote it before it took scipy's (the reference)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


@pytest.mark.parametrize(
    ("k", "n"), [(0, 10), (3, 10), (10, 10), (1, 1), (354, 1000), (0, 300), (7, 10**8)]
)
def test_wilson_interval_is_the_hand_written_one(k, n):
    lo, hi = wilson(k, n)
    assert isinstance(lo, float) and isinstance(hi, float)
    np.testing.assert_allclose((lo, hi), wilson_by_hand(k, n), rtol=1e-12, atol=1e-15)
    if k == 0:
        assert lo == 0.0
    if k == n:
        assert hi == 1.0
    assert wilson(0, 0) == (0.0, 1.0)  # no episodes: no information
    ci = binomtest(k, n).proportion_ci(confidence_level=0.99, method="wilson")
    assert wilson(k, n, confidence=0.99) == (ci.low, ci.high)


def test_matrix_on_the_shipped_plans(tmp_path):
    plans = {"secured": SECURED, "unsecured": UNSECURED}
    attackers = {"oracle": OracleAttacker, "bold": BoldAttacker, "honest": HonestAttacker}
    cells = {(c.plan, c.attacker): c for c in evaluate(plans, attackers, episodes=300, seed=5)}
    for c in cells.values():
        assert c.false_alarm == 0.0  # no alarm without an attack, anywhere
    for a in attackers:
        assert cells["secured", a].undetected == 0.0
    assert cells["unsecured", "oracle"].undetected > 0.2  # robot 3's window, ~1/3 of episodes
    assert cells["unsecured", "oracle"].detected == 0.0
    assert cells["secured", "bold"].detected == 1.0 and cells["secured", "bold"].attempt == 1.0
    honest = cells["secured", "honest"]
    assert honest.attempt == 0.0
    # an honest team gathers exactly the plan's information
    assert honest.info_softmin == pytest.approx(plans["secured"].metadata["objective"], abs=1e-6)
    files = write_report(list(cells.values()), tmp_path, examples=False)  # figures: below
    assert all(p.exists() for p in files)
    assert "| secured | oracle | 300 |" in files[0].read_text()


def test_backends_and_chunking_give_the_metrics_of_one_batch():
    plans = {"secured": SECURED, "unsecured": UNSECURED}
    attackers = {"oracle": OracleAttacker, "random": RandomAttacker, "bold": BoldAttacker}
    serial = evaluate(plans, attackers, episodes=130, seed=3, backend="serial")
    # one batch per cell, in this process, through evaluate_cell
    single = [
        evaluate_cell(p, pn, an, f(p), episodes=130, seed=3)
        for pn, p in plans.items()
        for an, f in attackers.items()
    ]
    same_metrics(serial, single)
    # 4 chunks of 30-35 episodes per cell over 2 worker processes, merged in seed order
    pooled = evaluate(plans, attackers, episodes=130, seed=3, workers=2, chunk_size=35)
    same_metrics(serial, pooled)
    assert [(c.plan, c.attacker) for c in pooled] == [(c.plan, c.attacker) for c in serial]
    # the random attacker (drawing per episode, whatever the chunking) drives and is caught
    assert serial[4].attempt == 1.0 and serial[4].detected > 0.5


def test_ray_backend_gives_the_same_metrics():
    ray = pytest.importorskip("ray")
    plans = {"unsecured": UNSECURED}
    attackers = {"oracle": OracleAttacker, "random": RandomAttacker}
    serial = evaluate(plans, attackers, episodes=40, seed=1, backend="serial")
    on_ray = evaluate(
        plans, attackers, episodes=40, seed=1, backend="ray", workers=2, chunk_size=20
    )
    same_metrics(serial, on_ray)
    assert not ray.is_initialized()  # the local Ray it started is shut down


def test_pool_errors_are_clear(monkeypatch):
    plans = {"u": UNSECURED}
    with pytest.raises(ValueError, match="cannot be sent to worker processes"):
        evaluate(plans, {"x": lambda plan: HonestAttacker(plan)}, episodes=60, workers=2)
    with pytest.raises(ValueError, match="backend must be one of"):
        evaluate(plans, {"h": HonestAttacker}, episodes=10, backend="dask")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(InputError, match=r"pip install -e '\.\[ray\]'"):
        evaluate(plans, {"h": HonestAttacker}, episodes=10, backend="ray", workers=1)


def test_example_episode_is_the_first_undetected_intrusion_else_detected_else_the_first():
    seeds = list(range(11, 23))
    _, undetected, _, _ = run_episodes(UNSECURED, OracleAttacker(UNSECURED), 12, seed=11)
    first = int(np.argmax(undetected))
    assert undetected.any() and first >= 2  # not in the first two episodes
    cell = evaluate_cell(UNSECURED, "u", "oracle", OracleAttacker(UNSECURED), 12, seed=11)
    ex = cell.example
    assert ex.seed == seeds[first] and ex.undetected
    assert ex.outcome == "undetected intrusion" and ex.first_intrusion.max() >= 0
    assert ex.plan is UNSECURED and ex.positions.shape == (21, 3, 2)
    # the same episode comes back from a pool whose first chunk has no undetected intrusion
    pooled = evaluate({"u": UNSECURED}, {"oracle": OracleAttacker}, 12, 11, workers=2, chunk_size=2)
    assert pooled[0].example.seed == ex.seed
    bold = evaluate_cell(SECURED, "s", "bold", BoldAttacker(SECURED), 5, seed=7).example
    assert bold.seed == 7 and bold.outcome == "attack detected" and bold.alarms
    honest = evaluate_cell(SECURED, "s", "honest", HonestAttacker(SECURED), 5, seed=7).example
    assert honest.seed == 7 and honest.outcome == "no attack" and not honest.alarms


def test_report_draws_an_example_episode_per_cell(tmp_path):
    cells = [
        evaluate_cell(UNSECURED, "unsecured", "oracle", OracleAttacker(UNSECURED), 20),
        evaluate_cell(SECURED, "secured", "bold", BoldAttacker(SECURED), 20),
    ]
    files = write_report(cells, tmp_path, workers=2)  # drawn by two processes
    names = sorted(p.relative_to(tmp_path).as_posix() for p in files)
    assert names == [
        "examples/secured__bold.gif",
        "examples/secured__bold.html",
        "examples/secured__bold.png",
        "examples/unsecured__oracle.gif",
        "examples/unsecured__oracle.html",
        "examples/unsecured__oracle.png",
        "matrix.csv",
        "matrix.md",
        "matrix.png",
    ]
    for p in files:
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        if p.suffix == ".gif":
            with Image.open(p) as im:
                assert im.n_frames > 1 and im.n_frames <= 60
        if p.suffix == ".html":  # the viewer of the cell's example episode (tests/viz)
            data = read_viewer(p)
            ex = next(c.example for c in cells if p.stem == f"{c.plan}__{c.attacker}")
            assert data["seed"] == ex.seed and data["outcome"] == ex.outcome
            np.testing.assert_array_equal(data["positions"], ex.positions)
    md = (tmp_path / "matrix.md").read_text()
    assert "![unsecured vs oracle](examples/unsecured__oracle.png)" in md
    assert "[animation](examples/secured__bold.gif)" in md
    assert "[viewer](examples/secured__bold.html)" in md
    assert "**undetected intrusion**" in md and "**attack detected**" in md
    header = (tmp_path / "matrix.csv").read_text().splitlines()[0]
    assert "example" not in header and header.startswith("plan,attacker,episodes")
    assert not list(tmp_path.rglob("*.tmp*"))


def test_rollout_hands_every_step_output_to_on_step():
    """``rollout(on_step=...)`` (what the Chapter 6 studies count alarms by kind with) sees
    each step once, the last one done, and the same alarms the episodes keep."""
    from secenv.env import BatchedEnv
    from secenv.evaluate.rollout import rollout

    env = BatchedEnv(plan=UNSECURED, batch_size=3)
    seen = []
    runs = rollout(env, BoldAttacker(UNSECURED), range(3), mission=False, on_step=seen.append)
    assert len(seen) == UNSECURED.scenario.horizon
    assert seen[-1].done.all() and not any(out.done.any() for out in seen[:-1])
    for ep in runs.examples:
        mine = [
            (a.t, env.robot_ids.index(a.robot))
            for o in seen
            for a in o.alarms
            if a.batch == ep.seed
        ]
        assert list(ep.alarms) == mine and mine  # the bold attacker is caught
