"""The ADMM planner's default strategy (continuation) and the solver's two safeguards: the
penalty only grows after ``settle_after``, and the best feasible iterate is what an unconverged
solve returns."""

import numpy as np
import pytest

from baselines.planners.admm import ADMMError, ADMMSettings, Margins, plan_admm
from baselines.planners.admm.check import violations
from baselines.planners.admm.constraints import Velocity
from baselines.planners.admm.planner import STAGES, build_constraints
from baselines.planners.admm.solver import family_violations, solve
from secenv.errors import InputError
from secenv.scenario import Scenario
from secenv.security import audit
from secenv.worlds import random_world
from tests.planners.conftest import SMALL


def _teams(world):
    sc = world.scenario
    ids = [next(r.id for r in world.robots if r.team == p + 1) for p in range(len(sc.teams))]
    return np.stack([world.positions(i) for i in ids])


def test_staged_plan_records_its_stages_and_meets_every_constraint(small_plans):
    sc, unsecured, plan = small_plans
    m = plan.metadata
    assert m["strategy"] == "continuation" and m["fallback"] is False
    assert [s["stage"] for s in m["stages"]] == [name for name, _ in STAGES]
    assert m["stages"][0]["families"] == ["bounds", "velocity"]
    assert "reachability" in m["stages"][2]["families"]
    assert [s["stage"] for s in unsecured.metadata["stages"]] == ["velocity", "constraints"]
    # the log runs through the stages in order; its iterations are the stages' sum
    log = np.array(m["log"])
    stage = log[:, m["log_columns"].index("stage")]
    assert np.all(np.diff(stage) >= 0) and set(stage) == {1.0, 2.0, 3.0}
    assert m["iterations"] == len(log) == sum(s["iterations"] for s in m["stages"])
    assert max(violations(sc, plan.trajectories, secured=True).values()) <= 1e-6
    assert audit(plan).secure


def test_stages_that_add_nothing_are_skipped_and_a_given_init_skips_what_it_meets(small_plans):
    free = Scenario.from_dict(dict(SMALL, forbidden=[], schedule=[]))
    plan = plan_admm(free, secured=True)  # velocity only: one stage
    assert [s["stage"] for s in plan.metadata["stages"]] == ["velocity"]
    single = plan_admm(free, secured=True, strategy="single")
    assert [s["stage"] for s in single.metadata["stages"]] == ["single"]
    # from a plan meeting velocity and constraints, only reachability is left to do
    sc, unsecured, _ = small_plans
    secured = plan_admm(sc, init=unsecured, secured=True)
    assert [s["stage"] for s in secured.metadata["stages"]] == ["reachability"]
    assert audit(secured).secure
    with pytest.raises(InputError, match="strategy must be one of"):
        plan_admm(sc, strategy="greedy")


def test_unconverged_solve_returns_the_best_feasible_iterate_not_the_last():
    # a velocity problem whose "feasibility test" passes at iterations 2 and 3 only: the
    # solver never converges, and the iterate it returns is the better of those two
    X0 = np.zeros((1, 6, 2))
    X0[0, :, 0] = np.linspace(0, 2.5, 6)
    free = np.zeros_like(X0, dtype=bool)
    free[0, 1:5] = True
    target = np.array([1.0, 1.0])

    def objective(X):  # pull every free point to `target` (maximize -|X - target|^2)
        d = X - target
        return -float(np.sum(d[free.any(-1)] ** 2)), -2 * d * free

    calls = {"n": 0}
    seen: dict[int, float] = {}

    def feasible(X):
        calls["n"] += 1
        return calls["n"] in (2, 3)

    def progress(entry):
        seen[int(entry["iter"])] = entry["objective"]

    cons = [Velocity(1, 5, 0.5)]
    settings = ADMMSettings(max_iter=6, tol_primal=-1.0)
    res = solve(objective, cons, X0, free, feasible, settings, progress)
    best = max((2, 3), key=seen.__getitem__)
    assert res.stop == "max_iter" and not res.converged and res.iterations == 6
    assert res.kept == best and res.objective == pytest.approx(seen[best])
    # nothing feasible at all: an error carrying the last iterate
    with pytest.raises(ADMMError, match="no convergence in 6 iterations") as info:
        solve(objective, cons, X0, free, lambda X: False, settings)
    assert info.value.result is not None and info.value.result.iterations == 6


def test_penalty_only_grows_after_settle_after():
    sc = Scenario.from_dict(SMALL)
    plan = plan_admm(sc, secured=False, strategy="single", settings=ADMMSettings(settle_after=5))
    m = plan.metadata
    log = np.array(m["log"])
    rho = log[:, m["log_columns"].index("rho")]
    # rho of iteration k is the penalty it ran with; changes made at k >= 5 show from k + 1 on
    assert np.all(np.diff(rho[5:]) >= 0) and rho[-1] > rho[5]
    free = plan_admm(sc, secured=False, strategy="single", settings=ADMMSettings(settle_after=None))
    rho_free = np.array(free.metadata["log"])[:, m["log_columns"].index("rho")]
    assert np.any(np.diff(rho_free) < 0)  # without the rule the adaptive penalty also falls


def test_generated_world_with_a_witness_plans_secured_from_defaults():
    world = random_world(6, teams=3, robots_per_team=1, clearance=0.35)
    sc = world.scenario
    items = [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
    # the generator's trajectories meet the planner's own (margined) problem: a plan exists
    fam = family_violations(build_constraints(sc, items, True, Margins()), _teams(world))
    assert max(fam.values()) <= 0.0 and sc.forbidden
    plan = plan_admm(sc, secured=True)
    assert max(violations(sc, plan.trajectories, items, secured=True).values()) <= 1e-6
    assert audit(plan).secure and plan.metadata["strategy"] == "continuation"


def test_clearance_keeps_regions_off_the_witness_and_zero_keeps_the_default_family():
    for seed in range(4):
        world = random_world(seed, teams=2, robots_per_team=1, clearance=0.4)
        X = _teams(world).reshape(-1, 2)
        for poly in world.scenario.forbidden_polygons() + world.scenario.obstacle_polygons():
            side = X @ poly.normals.T - poly.offsets
            assert side.max(axis=1).min() >= 0.4 - 1e-9
    # the default family is the one of before the clearance knob (digests of that code's
    # worlds, 0c18787): the security tests' generated worlds stay what they were
    before = {0: "2d59cef93a61db23", 4: "6e27fbbf783903ca", 7: "2bbaf00da209795c"}
    assert {s: random_world(s).digest()[:16] for s in before} == before
    with pytest.raises(ValueError, match="clearance must be metres"):
        random_world(0, clearance=-1.0)
