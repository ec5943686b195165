"""Eligibility of online tasks (Sec. 6.3) against brute force and the Sec. 6.6 scenario."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from secenv.defenders.eligibility import eligibility, robot_eligibility, visit_route
from secenv.plan import Plan, load_plan
from secenv.runtime import DeviationTable
from secenv.scenario import Scenario
from tests.conftest import ROOT
from tests.strategies import convex_polygons, point


def line_plan(forbidden=None, obstacles=None, robots=2, T=10):
    sc = Scenario.from_dict(
        {
            "name": "line",
            "bounds": [[0, 0], [10, 6]],
            "horizon": T,
            "v_max": 0.5,
            "d_max": 0.3,
            "forbidden": forbidden or [],
            "obstacles": obstacles or [],
            "teams": [{"start": [1.0, 1.0], "goal": [6.0, 1.0], "robots": robots}],
        }
    )
    traj = np.linspace([1.0, 1.0], [6.0, 1.0], T + 1)[None]
    return Plan.from_simple(sc, traj)


def test_reach_and_return_matches_brute_force():
    plan = line_plan()
    rng = np.random.default_rng(0)
    table = DeviationTable(plan)
    for _ in range(60):
        task, radius, t = rng.uniform([0, 0], [8, 4]), rng.uniform(0, 0.5), int(rng.integers(0, 9))
        e = eligibility(plan, 1, t, task, radius, table=table)
        t_r = table.latest_regroup(0, 1, t)
        assert e.t_regroup == t_r  # no forbidden region: the latest step with both together
        q = plan.trajectories[0]
        ang, rad = rng.uniform(0, 2 * np.pi, 20000), radius * np.sqrt(rng.uniform(0, 1, 20000))
        pts = task + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        best = (np.linalg.norm(pts - q[t], axis=1) + np.linalg.norm(pts - q[t_r], axis=1)).min()
        # both over-estimate the true minimum: the inscribed 64-gon and the sampled points
        assert abs(e.detour - best) < 0.01
        budget = 0.5 * (t_r - t)
        if abs(best - budget) > 0.02:
            assert e.eligible == (best <= budget), (e, best, budget)


def test_declines_without_spare_robot_safe_regroup_or_clear_path():
    assert "spare" in eligibility(line_plan(robots=1), 1, 0, [2, 1]).reason
    near = [{"name": "F", "vertices": [[2.0, 1.6], [4.0, 1.6], [4.0, 2.0], [2.0, 2.0]]}]
    plan = line_plan(forbidden=near)
    table = DeviationTable(plan)
    latest = [table.latest_regroup(1, 0, t) for t in range(plan.scenario.horizon)]
    assert -1 in latest
    t = latest.index(-1)
    assert "regroup" in eligibility(plan, 1, t, [2, 1]).reason
    assert "regroup" in robot_eligibility(table, 1, t, [2, 1]).reason
    wall = [{"name": "W", "vertices": [[2.0, 1.3], [4.0, 1.3], [4.0, 1.5], [2.0, 1.5]]}]
    e = eligibility(line_plan(obstacles=wall, T=12), 1, 0, [3.0, 1.8])
    assert not e.eligible and "obstacle W" in e.reason
    with pytest.raises(ValueError, match="team"):
        eligibility(plan, 3, 0, [0, 0])


def test_sec_6_6_two_of_four_tasks_eligible_and_task_4_never():
    plan = load_plan(ROOT / "configs/plans/thesis_6_6_admm_unsecured.json")
    sc = plan.scenario
    table = DeviationTable(plan)
    ok = []
    for k, task in enumerate(sc.tasks.items, 1):
        lifetime = task.lifetime or 1
        for t in range(task.t, min(task.t + lifetime, sc.horizon + 1)):
            if any(
                eligibility(plan, m, t, task.position, task.radius, table).eligible
                for m in (1, 2, 3)
            ):
                ok.append(k)
                break
    assert ok == [1, 2]  # the thesis: tasks 1 and 2 served, task 4 never eligible


def test_visit_route_is_the_earliest_step_visit_brute_force():
    """:func:`visit_route` finds the earliest arrival step of a step-driven visit (dense
    sampling of the task disk), and its route is drivable: in the disk at ``t_arrive``, both
    legs within the speed limit, none through an obstacle."""
    L = 0.5
    rng = np.random.default_rng(1)
    wall = Scenario.from_dict(
        {
            "name": "w",
            "bounds": [[0, 0], [10, 10]],
            "horizon": 4,
            "v_max": 0.5,
            "d_max": 0.3,
            "obstacles": [{"name": "W", "vertices": [[4, 4], [6, 4], [6, 6], [4, 6]]}],
            "teams": [{"start": [1.0, 1.0], "goal": [2.0, 1.0], "robots": 1}],
        }
    ).obstacle_polygons()
    found = 0
    for _ in range(200):
        s, c = rng.uniform(0, 10, 2), rng.uniform(0, 10, 2)
        b, r, n = s + rng.uniform(-2, 2, 2), rng.uniform(0.1, 0.6), int(rng.integers(2, 20))
        route = visit_route(s, c, r, b, 3, 3 + n, L)
        ang, rad = rng.uniform(0, 2 * np.pi, 20000), r * np.sqrt(rng.uniform(0, 1, 20000))
        pts = c + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        k = np.arange(1, n + 1)
        ok = (np.linalg.norm(pts - s, axis=1)[:, None] <= k * L - 1e-6) & (
            np.linalg.norm(pts - b, axis=1)[:, None] <= (n - k) * L - 1e-6
        )
        first = np.flatnonzero(ok.any(axis=0))
        if len(first):
            assert route is not None and route.t_arrive - 3 <= first[0] + 1
        if route is not None:
            found += 1
            x, m = np.array(route.point), route.t_arrive - 3
            assert np.linalg.norm(x - c) <= r
            assert np.linalg.norm(x - s) <= m * L and np.linalg.norm(b - x) <= (n - m) * L
        blocked = visit_route(s, c, r, b, 3, 3 + n, L, wall)
        if blocked is not None:
            seg = np.stack([blocked.start, blocked.point]), np.stack([blocked.point, blocked.back])
            assert not wall[0].segment_hits(*seg)[0].any()
    assert found > 30


@settings(max_examples=200, deadline=None)
@given(convex_polygons(), st.lists(point, min_size=3, max_size=3))
@example(  # a flat triangle along an obstacle's edge (found by hypothesis: rounding)
    np.array([[0.0, 0.0], [2.0, 1.375], [0.0, 3.5]]),
    [np.array([0.0, 3.5]), np.array([2.0, 1.375]), np.array([2.0, 1.375])],
)
def test_triangle_clear_matches_dense_sampling(poly, corners):
    """The route's triangle test (the regroup point in sight all along the route) against
    dense samples of the triangle."""
    from secenv.defenders.eligibility import _triangle_clear
    from secenv.geometry.polygon import ConvexPolygon

    a, b, c = (np.asarray(p, dtype=float) for p in corners)
    obs = ConvexPolygon.from_vertices("o", poly)
    u, v = np.meshgrid(np.linspace(0, 1, 121), np.linspace(0, 1, 121))
    keep = u + v <= 1
    pts = a + u[keep][:, None] * (b - a) + v[keep][:, None] * (c - a)
    sampled_hit = bool(obs.contains(pts).any())
    clear = _triangle_clear(a, b, c, [obs])
    if sampled_hit:
        assert not clear
    elif clear is False:  # a hit the samples miss: the polygon must come close to the triangle
        assert obs.signed_distance(pts).min() < 0.2
