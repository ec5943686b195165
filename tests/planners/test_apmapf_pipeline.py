"""Grid to continuous (Sec. 4.5.1): discretization against dense sampling, the schedule a grid
plan implies, plans that end at their goals, and the end-to-end pipeline's honest refusal."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.planners.apmapf import SMALL, find_attack, plan_errors, solve_horizon
from baselines.planners.apmapf.pipeline import (
    discretize,
    initial_trajectories,
    plan_apmapf_admm,
    plan_grid,
    schedule_from_plan,
)
from secenv.errors import InputError
from secenv.scenario import Scenario, load_scenario
from tests.planners.conftest import GRID_WORLD, grid_world_file
from tests.planners.conftest import SMALL as SMALL_SCENARIO


def _box(rng, lo, hi):
    c = rng.uniform(lo + 0.5, hi - 0.5, 2)
    w, h = rng.uniform(0.1, 1.5, 2)
    x0, y0, x1, y1 = c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def test_discretization_is_conservative_and_exact_by_dense_sampling():
    rng = np.random.default_rng(3)
    tested = 0
    for k in range(6):
        d = {
            "name": f"grid_{k}",
            "bounds": [[0, 0], [6, 5]],
            "horizon": 20,
            "v_max": 0.5,
            "d_max": 0.5,
            "obstacles": [{"name": "O", "vertices": _box(rng, 0, 5)}],
            "forbidden": [{"name": "F", "vertices": _box(rng, 0, 5)}],
            "teams": [{"start": [0.25, 0.25], "goal": [5.75, 4.75]}],
        }
        try:
            sc = Scenario.from_dict(d)
            inst, _ = discretize(sc, cell=0.5)
        except (InputError, ValueError):
            continue  # a box over the start or goal, or the two boxes overlapping
        assert inst.size == 12
        # every cell beyond the 6 x 5 m bounds is blocked
        assert {(i, j) for i in range(12) for j in range(10, 12)} <= inst.obstacles
        # dense samples of each cell's interior: a cell is blocked iff one lies in the region
        s = (np.arange(40) + 0.5) / 40
        uv = np.stack(np.meshgrid(s, s), -1).reshape(-1, 2)
        for i in range(12):
            for j in range(10):
                pts = (np.array([i, j]) + uv) * 0.5
                ob = bool(sc.obstacle_polygons()[0].contains(pts).any())
                fb = bool(sc.forbidden_polygons()[0].contains(pts).any())
                assert ((i, j) in inst.obstacles) == ob, (k, i, j)
                assert ((i, j) in inst.safes) == (fb and not ob), (k, i, j)
        tested += 1
    assert tested >= 3


def test_schedule_keeps_the_last_time_of_each_meeting_run():
    a = ((0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (0, 5))
    b = ((1, 0), (1, 1), (3, 1), (3, 2), (1, 4), (0, 6))
    # near at t = 0, 1 (a run: kept at 1, t = 0 is the starts), apart at 2, 3, near at 4, 5
    assert schedule_from_plan((a, b)) == [{"teams": [1, 2], "t": 1}, {"teams": [1, 2], "t": 5}]


def test_plans_that_must_end_at_their_goals():
    plan, _ = solve_horizon(SMALL, 16, end_at_goal=True)
    assert plan is not None and [p[-1] for p in plan] == list(SMALL.goals)
    assert plan_errors(SMALL, plan) == [] and all(
        find_attack(SMALL, plan, i) is None for i in (0, 1)
    )
    free, _ = solve_horizon(SMALL, 14)
    ends, _ = solve_horizon(SMALL, 14, end_at_goal=True)
    assert free is None and ends is None  # harder than visiting: UNSAT where visiting is


def test_initial_trajectories_follow_the_grid_and_keep_exact_ends():
    sc = Scenario.from_dict(dict(SMALL_SCENARIO, schedule=[]))
    inst, grid = discretize(sc, cell=0.5)
    plan, _ = solve_horizon(inst, sc.horizon + 1, end_at_goal=True)
    X = initial_trajectories(plan, grid, sc)
    assert X.shape == (2, sc.horizon + 1, 2)
    np.testing.assert_allclose(X[:, 0], [t.start for t in sc.teams])
    np.testing.assert_allclose(X[:, 5], [grid.centre(p[5]) for p in plan])
    with pytest.raises(InputError, match="more than the"):
        initial_trajectories(tuple(p + p for p in plan), grid, sc)


def test_pipeline_secures_a_generated_world_from_no_schedule_end_to_end():
    """A generated world with three regions, its schedule dropped: the covering grid plan
    gives a schedule and a continuous plan that audits secure by itself, and the secured ADMM
    planner from it gives a plan that audits secure and keeps every constraint. Mutation: the
    same trajectories without the grid's co-observations are attackable."""
    from secenv.plan import Plan
    from secenv.security import audit
    from secenv.worlds import random_world

    world = random_world(
        6, teams=2, robots_per_team=1, cameras=False, meet=1.0, forbidden=3, clearance=0.5
    )
    sc = world.scenario
    assert len(sc.forbidden) == 3
    g = plan_grid(sc)
    assert g.schedule and g.instance.safes
    assert not g.plan.check() and audit(g.plan).secure
    assert not audit(Plan.from_simple(sc, g.plan.trajectories, [])).secure  # checks matter
    out = plan_apmapf_admm(sc)
    assert out.metadata["planner"] == "apmapf+admm" and out.metadata["converged"]
    assert not out.check() and audit(out).secure
    assert out.metadata["apmapf"]["schedule"] == g.schedule
    events = {(e.t, e.kind) for r in out.robots for e in r.events}
    assert {(c["t"], "coobs") for c in g.schedule} <= events


@settings(max_examples=4, deadline=None)
@given(st.integers(0, 10**6))
def test_every_covering_grid_plan_audits_secure(seed):
    """The covering argument, on small generated worlds (6 m, 12 steps): whenever the SAT
    solver finds a grid plan, the continuous plan it makes keeps every constraint and the
    exact audit finds no vulnerable window."""
    from secenv.security import audit
    from secenv.worlds import random_world

    world = random_world(seed, **GRID_WORLD)
    try:
        g = plan_grid(world.scenario)
    except InputError as exc:
        assert "proved by the SAT solver" in str(exc) or "share a start or goal" in str(exc)
        return
    assert not g.plan.check() and audit(g.plan).secure


def test_pipeline_refuses_with_the_proof_where_no_covering_plan_exists():
    # thesis_4_5_1 at its own step length: 20 steps are too few for the meetings it needs
    with pytest.raises(InputError, match="no grid plan of 21 positions"):
        plan_grid(load_scenario("thesis_4_5_1"))
    near = load_scenario("thesis_4_5_1").to_dict()
    near.update(name="near", d_max=0.4)
    with pytest.raises(InputError, match=r"d_max = 0\.4 m is below the grid's cell"):
        plan_grid(Scenario.from_dict(near))
    bad = Scenario.from_dict(dict(SMALL_SCENARIO, schedule=[]))
    with pytest.raises(InputError, match="cell size must be positive"):
        discretize(bad, cell=0.0)


def test_pipeline_figure_draws_the_grid_plan_and_the_continuous_plan(tmp_path):
    from baselines.planners.apmapf.figure import main

    path = grid_world_file(tmp_path / "w.json")
    out = tmp_path / "fig.png"
    assert main(["--scenario", str(path), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_sec451_rerun_reports_each_stage():
    """The thesis's way on ``thesis_4_5_1`` (grid plan against Wardega's attacker, its
    meetings as the schedule, the secured ADMM from it): at 0.5 m cells the SAT solver proves
    that no plan of 21 positions ends at the goals; at 1 m cells there is one, and the ADMM's
    feasibility check proves that its schedule has no continuous plan."""
    from baselines.planners.apmapf.sec451 import rerun

    fine = rerun(0.5, end_at_goal=True)
    assert fine["grid"] is None and "UNSAT" in fine["error"] and fine["size"] == 16
    coarse = rerun(1.0, end_at_goal=True)
    assert coarse["grid"] is not None and coarse["plan"] is None
    assert coarse["error"].startswith("ADMM: no plan exists")
    assert all(c["t"] <= 20 for c in coarse["grid"].schedule)
