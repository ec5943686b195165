"""Sub-team flow planner (Ch. 5): checkpoints, RRT*, graph, plans that audit clean and run clean."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker
from baselines.planners.flow import (
    CheckpointError,
    FlowSettings,
    RRTSettings,
    build_graph,
    place_checkpoints,
    plan_flow,
    rrt_star,
    solve_ip,
    solve_mcf,
)
from baselines.planners.flow.checkpoints import check_disks
from baselines.planners.flow.graph import drive, drive_steps
from baselines.planners.flow.rrt import Blockers
from secenv.evaluate import evaluate_cell
from secenv.geometry.polygon import ConvexPolygon
from secenv.plan import Flow, FlowLeg, Plan, load_plan
from secenv.scenario import Scenario
from secenv.security import audit
from tests.strategies import dense_polygon_samples

FAST_RRT = RRTSettings(iterations=150)


def _rect(name: str, box: list[float]) -> dict:
    x0, x1, y0, y1 = box
    return {"name": name, "vertices": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def lanes_scenario(
    xs: list[float],
    box: list[float],
    horizon: int = 40,
    d_max: float = 0.25,
    obstacle: list[float] | None = None,
):
    """Teams on vertical lanes at ``xs`` (y 0.5 -> 9.5), one forbidden box ``[x0, x1, y0, y1]``
    and optionally one obstacle box."""
    sc = Scenario.from_dict(
        {
            "name": "lanes",
            "bounds": [[0, 0], [10, 10]],
            "horizon": horizon,
            "v_max": 0.5,
            "d_max": d_max,
            "forbidden": [_rect("F", box)],
            "obstacles": [_rect("O", obstacle)] if obstacle else [],
            "teams": [{"start": [x, 0.5], "goal": [x, 9.5]} for x in xs],
        }
    )
    s = np.linspace(0, 1, horizon + 1)[:, None]
    traj = np.stack([np.array([x, 0.5]) + s * np.array([0.0, 9.0]) for x in xs])
    return Plan.from_simple(sc, traj, coobservations=[]).validate()


@pytest.fixture(scope="module")
def lanes():
    return lanes_scenario([2.0, 4.5, 7.0], [5.1, 6.4, 3.0, 6.0])


@pytest.fixture(scope="module")
def lanes_build(lanes):
    return build_graph(lanes, FAST_RRT)


@pytest.fixture(scope="module")
def lanes_flow(lanes, lanes_build):
    return plan_flow(lanes, FlowSettings(rrt=FAST_RRT), build=lanes_build)


# --- checkpoints ------------------------------------------------------------------------------
def _sampled_window_safe(plan: Plan, team: int, t1: int, t2: int) -> bool:
    """Dense-sampling reference: no sampled point of F is reachable within the window."""
    sc = plan.scenario
    traj = plan.trajectories[team - 1]
    (c1,), (r1,) = check_disks(sc, team, traj, t1)
    (c2,), (r2,) = check_disks(sc, team, traj, t2)
    budget = sc.step_length * (t2 - t1)
    for poly in sc.forbidden_polygons():
        p = dense_polygon_samples(poly.vertices, 60)
        g = np.maximum(np.linalg.norm(p - c1, axis=1) - r1, 0) + np.maximum(
            np.linalg.norm(p - c2, axis=1) - r2, 0
        )
        if g.min() <= budget:
            return False
    return True


@settings(max_examples=15, deadline=None)
@given(st.floats(0.62, 1.5), st.floats(0.62, 1.5), st.floats(0.5, 4.0), st.integers(20, 60))
def test_checkpoint_windows_are_safe_by_dense_sampling(left, right, height, horizon):
    x = 5.0
    plan = lanes_scenario(
        [x - 0.5 - left, x + 0.5 + right], [x - 0.5, x + 0.5, 3, 3 + height], horizon
    )
    for team in (1, 2):
        cps = place_checkpoints(plan.scenario, team, plan.trajectories[team - 1])
        assert cps[0] == 0 and cps[-1] == horizon and np.all(np.diff(cps) > 0)
        for t1, t2 in itertools.pairwise(cps):
            assert _sampled_window_safe(plan, team, int(t1), int(t2)), (team, t1, t2)


def test_checkpoints_are_denser_near_a_region(lanes):
    sc = lanes.scenario
    near = place_checkpoints(sc, 2, lanes.trajectories[1])  # 0.6 m from the box
    far = place_checkpoints(sc, 1, lanes.trajectories[0])  # 3.1 m from the box
    assert 2 < len(far) < len(near)
    # the forward search is maximal: one step more from the first interior checkpoint is unsafe
    assert not _sampled_window_safe(lanes, 2, 0, int(near[1]) + 1)


def test_a_trajectory_grazing_a_region_cannot_be_secured():
    plan = lanes_scenario([4.4, 8.0], [4.7, 6.0, 3.0, 6.0])  # 0.3 m < d_max + v_max dt / 2
    with pytest.raises(CheckpointError, match="too close"):
        place_checkpoints(plan.scenario, 1, plan.trajectories[0])


# --- RRT* -------------------------------------------------------------------------------------
def _visibility_shortest(start, goal, polys: list[ConvexPolygon], blk: Blockers) -> float:
    """Shortest path among convex polygons (visibility graph + Dijkstra), a reference for RRT*.

    Corners are pushed out by 1e-6 so paths may pass them (RRT* counts touching as a hit).
    """
    pts = [np.asarray(start, float), np.asarray(goal, float)]
    for poly in polys:
        c = poly.centroid
        pts += [v + 1e-6 * (v - c) / np.linalg.norm(v - c) for v in poly.vertices]
    pts = np.array(pts)
    n = len(pts)
    i, j = np.triu_indices(n, 1)
    ok = blk.free(pts[i], pts[j])
    adj: dict[int, list[tuple[int, float]]] = {k: [] for k in range(n)}
    for a, b in zip(i[ok], j[ok], strict=True):
        d = float(np.linalg.norm(pts[a] - pts[b]))
        adj[int(a)].append((int(b), d))
        adj[int(b)].append((int(a), d))
    dist = {0: 0.0}
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == 1:
            return d
        if d > dist.get(u, math.inf):
            continue
        for v, w in adj[u]:
            if d + w < dist.get(v, math.inf):
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return math.inf


def test_rrt_star_paths_are_free_and_near_the_visibility_graph_optimum():
    polys = [
        ConvexPolygon.from_vertices("a", [[3, 1], [5, 1], [5, 7], [3, 7]]),
        ConvexPolygon.from_vertices("b", [[6, 4], [8, 4], [8, 9.5], [6, 9.5]]),
    ]
    bounds = [[0, 0], [10, 10]]
    blk = Blockers(polys, bounds)
    goals = np.array([[9.0, 8.0], [9.0, 2.0], [4.0, 8.5], [1.0, 1.0]])
    tree = rrt_star([1.0, 5.0], goals, polys, bounds, RRTSettings(iterations=1500, seed=3))
    for g, goal in enumerate(goals):
        path = tree.path(g)
        assert np.allclose(path[0], [1, 5]) and np.allclose(path[-1], goal)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        assert math.isclose(length, tree.goal_cost[g], rel_tol=1e-9)
        # dense sampling of every segment: no sample inside a polygon
        s = np.linspace(0, 1, 200)[:, None]
        for a, b in itertools.pairwise(path):
            pts = a + s * (b - a)
            assert not any(poly.contains(pts).any() for poly in polys)
        exact = _visibility_shortest([1.0, 5.0], goal, polys, blk)
        assert exact - 1e-6 <= length <= 1.08 * exact, (g, length, exact)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1, 11), min_size=4, max_size=4))
def test_blockers_agree_with_per_polygon_segment_test(xy):
    polys = [
        ConvexPolygon.from_vertices("a", [[3, 1], [5, 1], [5, 7], [3, 7]]),
        ConvexPolygon.from_vertices("t", [[6, 2], [9, 3], [7, 6]]),
    ]
    blk = Blockers(polys, [[0, 0], [10, 10]])
    a, b = np.array(xy[:2]), np.array(xy[2:])
    hit = any(p.segment_hits(a[None], b[None])[0][0] for p in polys)
    inside = bool(np.all((a >= 0) & (a <= 10) & (b >= 0) & (b <= 10)))
    assert blk.free(a, b)[0] == (inside and not hit)


def test_drive_keeps_the_speed_limit_and_the_corners():
    path = np.array([[0.0, 0.0], [1.2, 0.0], [1.2, 0.7]])
    steps = drive_steps(path, 0.5)
    assert steps == 3 + 2
    pos = drive(path, steps + 3, 0.5)
    assert pos.shape == (steps + 4, 2)
    assert np.all(np.linalg.norm(np.diff(pos, axis=0), axis=1) <= 0.5 + 1e-12)
    assert any(np.allclose(p, [1.2, 0.0]) for p in pos)  # the corner itself is a step's end
    assert np.allclose(pos[-4:], path[-1])
    with pytest.raises(ValueError, match="needs 5 steps"):
        drive(path, 4, 0.5)


# --- graph ------------------------------------------------------------------------------------
def test_cross_edges_are_driveable_in_time_and_their_windows_safe(lanes, lanes_build):
    build = lanes_build
    g = build.graph
    sc = lanes.scenario
    assert build.stats["cross_edges"] > 0
    blocking = sc.obstacle_polygons() + sc.forbidden_polygons()
    for (u, v), tr in build.transits.items():
        assert g.team[u] != g.team[v] and g.time[u] < g.time[v]
        assert g.checkpoint[u] or g.checkpoint[v]  # one end is a checkpoint (Sec. 5.4.2)
        assert np.allclose(tr.path[0], build.positions[u])
        assert np.allclose(tr.path[-1], build.positions[v])
        assert tr.steps <= g.time[v] - g.time[u]
        pos = drive(tr.path, int(g.time[v] - g.time[u]), sc.step_length)
        for poly in blocking:
            assert not poly.segment_hits(pos[:-1], pos[1:])[0].any()
    # in-trajectory edges join consecutive vertices of one sub-team
    same = g.edges[g.team[g.edges[:, 0]] == g.team[g.edges[:, 1]]]
    for p in (1, 2, 3):
        mine = np.sort(g.time[g.team == p])
        got = sorted((int(g.time[a]), int(g.time[b])) for a, b in same if g.team[a] == p)
        assert got == list(itertools.pairwise(mine.tolist()))


# --- plans ------------------------------------------------------------------------------------
def test_flow_plan_audits_clean_and_meets_at_every_vertex(lanes, lanes_flow):
    plan = lanes_flow
    assert audit(lanes).vulnerable  # the input is attackable
    rep = audit(plan)
    assert rep.secure and not rep.vulnerable
    m = plan.metadata
    assert m["planner"] == "flow" and m["flows"] == len(plan.flows) >= 1
    assert len(plan.robots) == 3 + len(plan.flows)
    assert plan.scenario.robot_ids() == plan.robot_ids
    for f in plan.flows:
        r = plan.robot(f.robot)
        coobs = [e for e in r.events if e.kind == "coobs"]
        assert coobs and all(e.verifier.endswith("_1") for e in coobs)
        for e in coobs:  # both robots verify each other
            ref = plan.robot(e.verifier)
            assert any(x.t == e.t and x.kind == "coobs" for x in ref.events)
    # every checkpoint of every reference robot is a co-observation
    for p, cps in m["checkpoints"].items():
        times = {e.t for e in plan.robot(f"robot_{p}_1").events}
        assert set(cps) <= times


def test_flow_plan_round_trips_and_both_solvers_agree(lanes_build, lanes_flow, tmp_path):
    path = lanes_flow.save(tmp_path / "flow.json")
    back = load_plan(path)
    assert back.digest() == lanes_flow.digest()
    assert [f.legs for f in back.flows] == [f.legs for f in lanes_flow.flows]
    K = lanes_flow.metadata["K"]
    ip, mcf = solve_ip(lanes_build.graph, K), solve_mcf(lanes_build.graph, K)
    assert math.isclose(ip.objective, mcf.objective, rel_tol=1e-9)
    assert math.isclose(mcf.objective, lanes_flow.metadata["objective"], rel_tol=1e-9)


def test_flow_plan_runs_in_the_env_without_alarms_or_undetected_intrusions(lanes, lanes_flow):
    for name, policy in [
        ("honest", HonestAttacker(lanes_flow)),
        ("oracle", OracleAttacker(lanes_flow)),
        ("bold", BoldAttacker(lanes_flow)),
    ]:
        cell = evaluate_cell(lanes_flow, "flow", name, policy, episodes=100)
        assert cell.undetected == 0.0 and cell.false_alarm == 0.0, name
        if name == "honest":
            assert cell.detected == 0.0
    # the same attacker finds the unsecured input's vulnerable windows
    cell = evaluate_cell(lanes, "input", "oracle", OracleAttacker(lanes), episodes=100)
    assert cell.undetected > 0.5


@settings(
    max_examples=4,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    st.integers(2, 3),
    st.floats(0.0, 1.0),
    st.floats(1.0, 5.0),
    st.integers(25, 50),
    st.integers(0, 2**16),
)
def test_flow_plans_on_random_lanes_audit_clean(n, shift, height, horizon, seed):
    xs = [1.5 + 3.0 * k + 0.3 * shift for k in range(n)]
    gap = xs[0] + 0.65, xs[1] - 0.65  # the box sits between the first two lanes
    wall = [xs[-2] + 0.3, xs[-1] - 0.3, 7.2, 8.8]  # an obstacle between the last two: detours
    plan = lanes_scenario(xs, [gap[0], gap[1], 2.0, 2.0 + height], horizon, obstacle=wall)
    out = plan_flow(plan, FlowSettings(rrt=RRTSettings(iterations=60, seed=seed)))
    rep = audit(out)
    assert rep.secure and not rep.vulnerable
    assert not out.check()


def test_plan_rejects_a_flow_that_leaves_its_leg(lanes_flow):
    f = next(f for f in lanes_flow.flows if len(f.legs) > 1)
    first, *rest = f.legs
    late = FlowLeg(first.team, first.t_from, first.t_to + 1)  # the transit has begun by then
    bad = Plan(
        lanes_flow.scenario,
        lanes_flow.trajectories,
        lanes_flow.robots,
        (Flow(f.robot, (late, *rest)),),
    )
    assert any("leaves team" in e for e in bad.check())
    other = 1 if first.team != 1 else 2
    wrong = Plan(
        lanes_flow.scenario,
        lanes_flow.trajectories,
        lanes_flow.robots,
        (Flow(f.robot, (FlowLeg(other, 0, 0), *rest)),),
    )
    assert any("first leg" in e for e in wrong.check())
