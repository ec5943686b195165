"""The co-observation test of the ADMM planner's pre-check (windows whose two ends are free).

It must refuse only what no plan can meet: checked against an independent dense sampling of
the positions it keeps (exact detours over the polygon, no cells), against plans the audit
calls secure (a moved shed, the shipped secured plans, generated secure worlds) and against the
attacker settings that make windows unattackable. The yard of issue 33 is refused in well
under a second."""

import time

import numpy as np
import pytest

from baselines.planners.admm import InfeasibleError, plan_admm
from baselines.planners.admm import feasibility as F
from baselines.planners.admm.planner import reachability_events
from secenv.geometry.ellipse import min_disk_distance_sum
from secenv.plan import Plan, load_plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit
from tests.conftest import ROOT

YARD = ROOT / "examples" / "yard.yaml"
ONE = [{"teams": [1, 2], "t": 8}]


def yard(**changes):
    return Scenario.from_dict(dict(load_scenario(YARD).to_dict(), **changes))


def test_the_yard_is_refused_in_well_under_a_second_with_the_reason():
    sc = load_scenario(YARD)
    assert F.infeasibilities(sc, secured=False) == []  # the teams can meet: only security fails
    start = time.perf_counter()
    reasons = F.infeasibilities(sc)
    took = time.perf_counter() - start
    assert took < 2.0, took  # about 0.2 s
    (reason,) = reasons
    assert reason.startswith("co-observation 0 (teams 1 and 2 at t = 8) cannot be secured")
    assert "team 1 (start@0 -> coobs@8 -> goal@16) in [0.50, 1.8" in reason
    assert "within d_max = 1 m of the other" in reason and "no place is left for team" in reason
    assert "--planner flow" in reason and "`secenv plan SCENARIO` with no --planner" in reason
    # the one-end check alone finds nothing here: the coupled test is what proves it
    assert F._necessarily_attackable(sc, ONE, reachability_events) == []
    start = time.perf_counter()
    with pytest.raises(InfeasibleError) as info:
        plan_admm(sc)
    assert time.perf_counter() - start < 3.0 and info.value.result is None
    r = F.coupled_window_bounds(sc, ONE, 0)
    assert r["proved"] and r["empty"] in (1, 2)


def _own_cells(sc, team, t=8):
    """A team's cells by its own windows alone, split as the test splits them."""
    side = F._side(sc, ONE, team, t, reachability_events)
    cells = F._prune(sc, side, F._cells_of(sc, side), None)
    for _ in range(F._SPLITS):
        cells = F._prune(sc, side, cells.split(), None)
    return side, cells


@pytest.mark.parametrize(("shed_x", "x_max"), [(4.0, 3.0), (2.5, 10.0)])
def test_kept_cells_cover_every_position_a_dense_exact_check_calls_safe(shed_x, x_max):
    """Independent reference: 3,000 random positions at t = 8 (the yard: in the band x <= 3 m
    where its few safe places are), each tested exactly (the detour's minimum over the shed
    polygon at the position itself, the goal check's disk, the reach from the start and to the
    goal check); every one found safe lies in a kept cell."""
    shed = [[shed_x, 3.0], [shed_x + 2, 3.0], [shed_x + 2, 5.0], [shed_x, 5.0]]
    sc = yard(forbidden=[{"name": "shed", "vertices": shed}])
    poly = sc.forbidden_polygons()[0]
    rng = np.random.default_rng(0)
    x = rng.uniform(sc.bounds[0], [x_max, sc.bounds[1][1]], size=(3_000, 2))
    for team in (1, 2):
        tm = sc.teams[team - 1]
        _, cells = _own_cells(sc, team)
        first, _ = min_disk_distance_sum(poly.vertices, tm.start, 0.0, x, 0.0)
        second, _ = min_disk_distance_sum(poly.vertices, x, 0.0, tm.goal, sc.goal_radius)
        reach = (np.linalg.norm(x - tm.start, axis=1) <= 8.0) & (
            np.linalg.norm(x - tm.goal, axis=1) <= 8.0 + sc.goal_radius
        )
        safe = reach & (first > 8.0) & (second > 8.0) & (poly.signed_distance(x) >= 0)
        assert 10 < safe.sum() < len(x)  # the test has both kinds of points
        inside = (np.abs(x[safe][:, None, :] - cells.centre[None]) <= cells.half + 1e-9).all(2)
        assert inside.any(axis=1).all(), x[safe][~inside.any(axis=1)][:3]
        area = len(cells.centre) * 4 * np.prod(cells.half)
        assert area < 0.9 * np.prod(np.subtract(sc.bounds[1], sc.bounds[0]))  # cells were cut


def _stay_left_plan(sc):
    """Two teams that stay near the left wall and meet at t = 8 (straight legs)."""
    X = np.zeros((2, 17, 2))
    for p, (s, m, g) in enumerate(
        [((0.5, 0.5), (1.0, 1.2), (1.5, 0.5)), ((0.5, 2.5), (1.0, 1.8), (1.5, 2.5))]
    ):
        X[p, :9] = np.linspace(s, m, 9)
        X[p, 8:] = np.linspace(m, g, 9)
    return Plan.from_simple(sc, X, ONE).validate()


def test_a_world_with_a_secure_plan_is_not_refused_though_the_check_cuts_its_sets():
    teams = [
        {"start": [0.5, 0.5], "goal": [1.5, 0.5], "robots": 1},
        {"start": [0.5, 2.5], "goal": [1.5, 2.5], "robots": 1},
    ]
    shed = [[6.5, 0.0], [7.5, 0.0], [7.5, 2.0], [6.5, 2.0]]
    sc = yard(teams=teams, forbidden=[{"name": "shed", "vertices": shed}])
    assert audit(_stay_left_plan(sc)).secure  # the witness: a plan exists
    side = F._side(sc, ONE, 1, 8, reachability_events)
    first = F._cells_of(sc, side)
    kept = F._prune(sc, side, first, None)
    assert len(kept.centre) < 0.6 * len(first.centre)  # the windows do cut the set
    assert not F.coupled_window_bounds(sc, ONE, 0)["proved"]
    assert F.infeasibilities(sc) == []


def test_shipped_secured_plans_and_generated_secure_worlds_are_not_refused():
    from secenv.worlds import random_world

    for name in ("thesis_4_5_1_admm", "thesis_6_6_admm"):
        plan = load_plan(name)
        assert audit(plan).secure
        schedule = plan.metadata.get("schedule")
        items = schedule or [{"teams": list(c.teams), "t": c.t} for c in plan.scenario.schedule]
        assert F._coupled_windows(plan.scenario, items, reachability_events) == [], name
    # the generated worlds of seeds 0-15 with a co-observation schedule (their generator's plan
    # is a witness); seeds 0-39: none refused (about 2 s of checks, 50 s of generation)
    for seed in (5, 6, 8, 14, 15):
        plan = random_world(seed)
        sc = plan.scenario
        items = [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
        assert items and audit(plan).secure, seed
        assert F._coupled_windows(sc, items, reachability_events) == [], seed


def test_windows_no_attacker_may_use_are_not_counted():
    # no robot of the yard may be compromised: nothing to prove
    assert F.coupled_window_bounds(yard(attacker={"robots": []}), ONE, 0)["proved"] is False
    # compromised from t = 9 on: the window to t = 8 ends before, the one after starts before
    # (the attacker is not on it at its start: left out, conservatively)
    late = yard(attacker={"robots": None, "from_time": 9})
    assert F._side(late, ONE, 1, 8, reachability_events).windows == []
    assert F.coupled_window_bounds(late, ONE, 0)["proved"] is False


def test_a_co_observation_at_the_first_or_last_step_has_one_window_per_team():
    for t in (0, 1, 15, 16):
        items = [{"teams": [1, 2], "t": t}]
        sc = yard(schedule=items)
        side = F._side(sc, items, 1, t, reachability_events)
        assert len(side.windows) == (1 if t in (0, 16) else 2) and side.free == (t not in (0, 16))
        F.coupled_window_bounds(sc, items, 0)  # runs; the one-end checks answer for these


@pytest.mark.slow
def test_no_sampled_plan_of_the_yard_audits_secure():
    """A falsification attempt (slow: the audit's chain test on each of about 14 plans, 8 s):
    plans through the places each robot's own windows allow, the two within d_max at t = 8,
    straight legs at most v_max, ending in the goal check's disk; the audit finds each
    attackable, as the proof says it must."""
    sc = load_scenario(YARD)
    own = F.coupled_window_bounds(sc, ONE, 0)["own"]
    rng = np.random.default_rng(1)

    def legs(s, m, g):
        s, m, g = (np.asarray(v, dtype=float) for v in (s, m, g))
        d = np.linalg.norm(g - m)
        g = g if d <= 8 else m + (g - m) * (8 / d)
        return np.concatenate([np.linspace(s, m, 9), np.linspace(m, g, 9)[1:]])

    tried = 0
    a, b = own[1].centre, own[2].centre
    for _ in range(40):
        xa = a[rng.integers(len(a))]
        near = b[np.linalg.norm(b - xa, axis=1) <= 1.0]
        if not len(near):
            continue
        xb = near[rng.integers(len(near))]
        X = np.stack(
            [
                legs(sc.teams[0].start, xa, sc.teams[0].goal),
                legs(sc.teams[1].start, xb, sc.teams[1].goal),
            ]
        )
        plan = Plan.from_simple(sc, X, ONE)
        if plan.check():  # e.g. the goal check's disk out of reach by straight legs
            continue
        tried += 1
        assert not audit(plan).secure
    assert tried >= 5
