"""Benchmark suites: strict suite files, worlds made once and read back from the cache, pooled
metrics equal to the per-world counts, and ``secenv evaluate --suite`` end to end."""

import pytest

from secenv import worlds
from secenv.cli import main
from secenv.errors import InputError
from secenv.evaluate.metrics import pooled, wilson
from secenv.suites import load_suite, suite_names, suite_plans, world_key

TINY = """description: two secured and one vulnerable generated worlds
worlds:
  - {generator: random_world, seeds: [3, 5]}
  - {generator: vulnerable_world, seeds: [0, 1]}
"""
PAIR = """description: one secured and one vulnerable generated world
worlds:
  - {generator: random_world, seeds: [3, 4]}
  - {generator: vulnerable_world, seeds: [0, 1]}
"""


def test_shipped_suites_load():
    assert {"small-50", "mixed-40", "admm-20", "flow-20", "grid-10"} <= set(suite_names())
    assert len(load_suite("grid-10")) == 10
    assert load_suite("flow-20").parts[0].source == "plan"
    assert len(load_suite("small-50")) == 50 and len(load_suite("mixed-40")) == 40


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("worlds: []", "non-empty list 'worlds'"),
        ("worlds: [{generator: nope, seeds: [0, 2]}]", "generator must be one of"),
        ("worlds: [{generator: random_world, seeds: [3, 1]}]", "seeds must be"),
        ("worlds: [{generator: random_world, seeds: [0, 2], extra: 1}]", "keys are"),
        ("worlds: [{generator: random_world, seeds: [0, 2]}]\nname: x", "unknown keys"),
        ("worlds: [{generator: random_world, seeds: [0, 2], planner: nope}]", "planner must"),
        ("worlds: [{generator: random_world, seeds: [0, 2], planner_options: {a: 1}}]", "with a"),
        ("worlds: [{generator: random_world, seeds: [0, 2], source: plan}]", "source must"),
        ("worlds: [{generator: random_world, seeds: [0, 2], planner: flow, source: x}]", "source"),
    ],
)
def test_bad_suite_files_name_the_field(tmp_path, text, match):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        load_suite(p)
    with pytest.raises(InputError, match="no suite file or shipped suite named 'nope'"):
        load_suite("nope")


def test_worlds_are_made_once_and_read_back(tmp_path, monkeypatch):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY)
    suite = load_suite(p)
    made = suite_plans(suite, tmp_path / "cache")
    assert list(made) == ["random_world/3", "random_world/4", "vulnerable_world/0"]
    assert len(list((tmp_path / "cache").glob("*.json"))) == 3

    def refuse(*args, **kwargs):
        raise AssertionError("the cache was not used")

    monkeypatch.setattr(worlds, "random_world", refuse)
    monkeypatch.setattr(worlds, "vulnerable_world", refuse)
    again = suite_plans(suite, tmp_path / "cache")
    assert {k: v.digest() for k, v in again.items()} == {k: v.digest() for k, v in made.items()}


def test_evaluate_a_suite_pools_the_worlds(tmp_path, capsys):
    p = tmp_path / "pair.yaml"
    p.write_text(PAIR)
    out = tmp_path / "out"
    args = ["evaluate", "--suite", str(p), "--episodes", "20", "--backend", "serial"]
    assert main([*args, "--out", str(out), "--cache", str(tmp_path / "cache")]) == 0
    text = (out / "aggregate.md").read_text()
    assert "pair (2 worlds)" in text and "| oracle | 40 |" in text
    assert not (out / "examples").exists() or not any((out / "examples").iterdir())
    assert main(["evaluate", "thesis_4_5_1_admm", "--suite", str(p), "--out", str(out)]) == 2
    assert "not both" in capsys.readouterr().err


def test_pooled_rates_are_the_pooled_counts():
    from baselines.attackers.policies import OracleAttacker
    from secenv.evaluate import evaluate_cell

    plans = [worlds.random_world(3), worlds.vulnerable_world(0)]
    cells = [
        evaluate_cell(p, f"w{k}", "oracle", OracleAttacker(p), 50) for k, p in enumerate(plans)
    ]
    (agg,) = pooled(cells, "both")
    k = sum(round(c.undetected * c.episodes) for c in cells)
    assert agg.episodes == 100 and agg.undetected == k / 100
    assert agg.undetected_ci == wilson(k, 100)
    assert cells[0].undetected == 0 and cells[1].undetected > 0  # secured, then vulnerable


PLANNED = """description: a generated world replanned by the secured ADMM planner
worlds:
  - {generator: random_world, seeds: [0, 1], options: {teams: 3, robots_per_team: 1,
     clearance: 0.35}, planner: admm, planner_options: {max_iter: 300}}
"""


def test_a_suite_replans_its_worlds_with_a_planner_once(tmp_path, monkeypatch):
    from secenv import registry
    from secenv.security import audit

    p = tmp_path / "planned.yaml"
    p.write_text(PLANNED)
    suite = load_suite(p)
    ((name, plan),) = suite_plans(suite, tmp_path / "cache").items()
    assert name == "random_world/0/clearance=0.35,robots_per_team=1,teams=3/admm"
    world = worlds.random_world(0, teams=3, robots_per_team=1, clearance=0.35)
    assert plan.metadata["planner"] == "admm" and plan.scenario == world.scenario
    assert plan.metadata["generator"]["seed"] == 0 and audit(plan).secure
    assert plan.trajectories.shape == world.trajectories.shape
    assert not (plan.trajectories == world.trajectories).all()  # planned, not the witness

    def refuse(*args, **kwargs):
        raise AssertionError("the cache was not used")

    monkeypatch.setattr(registry.planners, "get", refuse)
    again = suite_plans(suite, tmp_path / "cache")
    assert again[name].digest() == plan.digest()


def test_a_suite_secures_its_vulnerable_worlds_with_the_flow_planner(tmp_path):
    """``source: plan``: the flow planner starts from the generator's (vulnerable) plan, adds
    cross-trajectory robots, and the result audits secure; the cache key tells it apart."""
    from secenv.security import audit

    p = tmp_path / "flow.yaml"
    p.write_text(
        "worlds:\n  - {generator: vulnerable_world, seeds: [2, 3], options: {securable: true},"
        " planner: flow, source: plan}\n"
    )
    ((name, plan),) = suite_plans(load_suite(p), tmp_path / "cache").items()
    assert name == "vulnerable_world/2/securable=True/flow(plan)"
    world = worlds.vulnerable_world(2, securable=True)
    assert not audit(world).secure and audit(plan).secure
    assert plan.metadata["planner"] == "flow"
    assert plan.metadata["generator"]["function"] == "secenv.worlds.vulnerable_world"
    assert world_key("vulnerable_world", 2, {}, "flow", {}, "plan") != world_key(
        "vulnerable_world", 2, {}, "flow", {}
    )


def test_a_suite_plans_its_worlds_on_the_grid(tmp_path):
    """``planner: apmapf``: the grid plan alone runs in the env like any plan, one cell per
    step, with its meetings as the schedule (not the generator's); it audits secure and the
    oracle finds no undetected intrusion."""
    import numpy as np

    from secenv import registry
    from secenv.evaluate.rollout import run_batch
    from secenv.security import audit

    p = tmp_path / "grid.yaml"
    knobs = (
        "{teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}"
    )
    part = f"{{generator: random_world, seeds: [6, 7], planner: apmapf, options: {knobs}}}"
    p.write_text(f"worlds:\n  - {part}\n")
    ((name, plan),) = suite_plans(load_suite(p), tmp_path / "cache").items()
    assert name.endswith("/apmapf") and plan.metadata["planner"] == "apmapf"
    world = worlds.random_world(
        6, teams=2, robots_per_team=1, meet=1.0, forbidden=4, clearance=0.5, cameras=False
    )
    assert plan.scenario.forbidden and audit(plan).secure
    cell = plan.scenario.step_length
    steps = np.linalg.norm(np.diff(plan.trajectories, axis=-2), axis=-1)
    assert steps.max() <= cell + 1e-9  # at most one cell per step
    meetings = {(tuple(m["teams"]), m["t"]) for m in plan.metadata["apmapf"]["schedule"]}
    assert meetings and meetings != {(tuple(c.teams), c.t) for c in world.scenario.schedule}
    oracle = registry.attackers.get("oracle")(plan)
    runs = run_batch(plan, oracle, list(range(40)))
    assert not runs.undetected.any()


def test_the_grid_planner_refuses_cameras():
    from secenv import registry
    from secenv.errors import InputError

    world = worlds.random_world(6, teams=2, robots_per_team=1, meet=1.0, forbidden=4)
    assert world.scenario.cameras
    with pytest.raises(InputError, match="the grid plan does not model cameras"):
        registry.planners.get("apmapf").plan(world.scenario)
