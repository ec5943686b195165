import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import cdist

from secenv.geometry import contains, halfspaces, segment_hits
from secenv.plan import Plan, RobotPlan, VerificationEvent, accepted, load_plan
from secenv.scenario import Scenario
from secenv.security import audit, regroup_table, window_margins
from tests.conftest import ROOT, STRIP, strip_plan
from tests.strategies import convex_polygons, dense_polygon_samples, point

NAIVE = ROOT / "configs" / "plans" / "thesis_4_5_1_naive.yaml"


def window_plan(poly, c1, r1, c2, r2, steps, v_max=0.5, from_time=0):
    """A plan whose robot_1_1 window #1 has disks B(c1, r1) (a camera) and B(c2, r2) (robot_2_1).

    Robot 1 starts at c1 early enough to reach any point of the camera disk, and its goal is c2
    checked within r2, so the window is not constrained by its neighbours: the exact chain
    answer equals the single-window answer. Raises ValueError when c1 or c2 lies in F.
    """
    lead = int(np.ceil(r1 / v_max)) + 1
    t1, t2 = lead, lead + steps
    T = t2 + 1
    sc = Scenario.from_dict(
        {
            "name": "window",
            "bounds": [[-20, -20], [20, 20]],
            "horizon": T,
            "v_max": v_max,
            "d_max": float(r2),
            "forbidden": [{"name": "F", "vertices": np.asarray(poly).tolist()}],
            "teams": [
                {"start": np.asarray(c1).tolist(), "goal": np.asarray(c2).tolist()},
                {"start": [19.0, -19.0], "goal": [19.0, 19.0]},
            ],
            "cameras": [
                {
                    "name": "cam",
                    "position": np.asarray(c1).tolist(),
                    "range": float(r1),
                    "times": [t1],
                    "teams": [1],
                }
            ],
            "attacker": {"robots": ["robot_1_1"], "from_time": from_time},
        }
    )
    traj = np.zeros((2, T + 1, 2))
    traj[0, : t1 + 1] = c1
    traj[0, t1:] = np.linspace(c1, c2, T + 1 - t1)
    traj[1, t2] = c2
    events = (
        VerificationEvent(0, "start"),
        VerificationEvent(t1, "camera", "cam"),
        VerificationEvent(t2, "coobs", "robot_2_1"),
        VerificationEvent(T, "goal"),
    )
    robots = (
        RobotPlan("robot_1_1", 1, events),
        RobotPlan("robot_2_1", 2, (VerificationEvent(0, "start"), VerificationEvent(T, "goal"))),
    )
    return Plan(sc, traj, robots)


def brute_force_min(poly, c1, r1, c2, r2, n=60):
    """min over sampled p in F, d1 in D1, d2 in D2 of |d1 - p| + |p - d2| (no closed forms)."""
    p = dense_polygon_samples(poly, n=n)
    rho, ang = np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 2 * np.pi, 96, endpoint=False))
    unit = np.stack([np.sqrt(rho) * np.cos(ang), np.sqrt(rho) * np.sin(ang)], -1).reshape(-1, 2)
    d1 = c1 + r1 * unit
    d2 = c2 + r2 * unit
    to1 = cdist(p, d1).min(axis=1)
    to2 = cdist(p, d2).min(axis=1)
    return float(np.min(to1 + to2))


def check_attack(plan, w, poly, step):
    """An attack is a speed-feasible route that passes every later check and enters F."""
    a = w.attack
    # realized (per-step) routes are tightened by 1e-6 m; marginal ones are solver-accurate
    tol = 1e-9 if a.realizable else 1e-6
    assert a.times[0] <= w.t1 and a.times[-1] == plan.scenario.horizon
    assert np.all(np.diff(a.times) >= 0)
    seg = np.linalg.norm(np.diff(a.points, axis=0), axis=1)
    assert np.all(seg <= step * np.diff(a.times) + tol)  # speed-feasible
    assert np.linalg.norm(a.position(w.t1) - w.centre1) <= w.radius1 + tol
    assert np.linalg.norm(a.position(w.t2) - w.centre2) <= w.radius2 + tol
    for e in plan.robot(w.robot).events:  # every check after the compromise is passed
        if e.t >= a.times[0]:
            c, r = plan.disk(w.robot, e)
            assert np.linalg.norm(a.position(e.t) - c) <= r + tol, e
    assert contains(poly, a.target, tol=tol)  # touches the forbidden region
    assert np.allclose(a.position(a.intrusion_time), a.target)
    assert w.t1 <= a.intrusion_time <= w.t2
    if a.realizable:  # a per-step path whose swept segment enters F
        ts, ps = a.steps()
        assert np.all(np.diff(ts) == 1)
        assert np.all(np.linalg.norm(np.diff(ps, axis=0), axis=1) <= step + 1e-9)
        k = int(np.floor(a.intrusion_time)) - ts[0]
        k = min(k, len(ps) - 2)
        hit, _ = segment_hits(poly, ps[k], ps[k + 1])
        assert hit


def test_audit_agrees_with_brute_force_on_random_windows():
    rng = np.random.default_rng(12345)
    counts = {"vulnerable": 0, "safe": 0, "close": 0}
    for _ in range(150):
        centre = rng.uniform(-3, 3, 2)
        k = rng.integers(3, 7)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(0.3, 1.5)
        poly = centre + rad * np.stack([np.cos(ang), np.sin(ang)], 1)
        try:
            plan = window_plan(
                poly,
                rng.uniform(-5, 5, 2),
                rng.uniform(0.05, 1.5),
                rng.uniform(-5, 5, 2),
                rng.uniform(0.05, 1.5),
                int(rng.integers(1, 25)),
            )
        except ValueError:  # degenerate random polygon
            continue
        w = audit(plan).windows[1]
        assert w.attackable
        bf = brute_force_min(
            np.asarray(plan.scenario.forbidden[0].vertices),
            w.centre1,
            w.radius1,
            w.centre2,
            w.radius2,
        )
        # the exact minimum is never above what samples reach, and samples come close to it
        assert w.margin + w.budget <= bf + 1e-9
        assert bf <= w.margin + w.budget + 0.08
        if abs(w.margin) < 0.08:
            counts["close"] += 1
            continue
        assert w.vulnerable == (bf <= w.budget)
        counts["vulnerable" if w.vulnerable else "safe"] += 1
        assert w.chain_margin is None or w.chain_margin == pytest.approx(w.margin, abs=1e-6)
        if w.vulnerable:
            check_attack(plan, w, np.asarray(plan.scenario.forbidden[0].vertices), 0.5)
    assert counts["vulnerable"] > 20 and counts["safe"] > 20, counts


@settings(max_examples=40, deadline=None)
@given(
    convex_polygons(), point, st.floats(0.05, 1.5), point, st.floats(0.05, 1.5), st.integers(1, 20)
)
def test_attack_paths_are_valid(poly, c1, r1, c2, r2, steps):
    try:
        plan = window_plan(poly, c1, r1, c2, r2, steps)
    except ValueError:  # c1 or c2 inside F: not a valid scenario
        return
    rep = audit(plan)
    w = rep.windows[1]
    vertices = np.asarray(plan.scenario.forbidden[0].vertices)
    if w.vulnerable:
        check_attack(plan, w, vertices, 0.5)
    # margin is the exact distance-sum minimum (cvxpy as an independent solver), for the disks
    # the monitor accepts
    a, b = halfspaces(vertices)
    p = cp.Variable(2)
    obj = cp.pos(cp.norm(p - c1) - accepted(r1)) + cp.pos(cp.norm(p - c2) - accepted(r2))
    cp.Problem(cp.Minimize(obj), [a @ p <= b]).solve(solver=cp.CLARABEL)
    assert w.margin == pytest.approx(obj.value - w.budget, abs=1e-6)


def test_sensing_slack_matters():
    """A window the thesis ellipse calls safe, attackable through the d_max slack."""
    square = np.array([[2.0, 1.2], [3.0, 1.2], [3.0, 2.2], [2.0, 2.2]])
    plan = window_plan(
        square, np.array([0.0, 0.9]), 1.0, np.array([4.0, 0.9]), 1.0, steps=8, v_max=0.55
    )
    t1 = plan.robot("robot_1_1").events[1].t
    plan.trajectories[0, t1] = [0.0, 0.0]  # planned positions inside the disks
    plan.trajectories[0, t1 + 8] = [4.0, 0.0]
    w = audit(plan).windows[1]
    assert w.budget == pytest.approx(4.4)
    assert w.thesis_margin == pytest.approx(2 * np.hypot(2.0, 1.2) - 4.4)  # > 0: "safe"
    assert w.thesis_margin > 0 and w.margin < 0 and w.vulnerable
    assert brute_force_min(square, w.centre1, 1.0, w.centre2, 1.0) <= w.budget
    check_attack(plan, w, square, 0.55)


def test_compromise_time_inside_a_window():
    square = np.array([[2.0, 1.2], [3.0, 1.2], [3.0, 2.2], [2.0, 2.2]])
    plan = window_plan(
        square,
        np.array([0.0, 0.9]),
        1.0,
        np.array([4.0, 0.9]),
        1.0,
        steps=8,
        v_max=0.55,
        from_time=5,
    )
    w = audit(plan).windows[1]
    # honest until t=5: the window starts at the exact planned position then
    assert w.t1 == 5 and w.radius1 == 0.0
    assert np.allclose(w.centre1, plan.positions("robot_1_1")[5])
    assert w.first.t == 3 and w.budget == pytest.approx(0.55 * (11 - 5))
    windows = audit(plan).windows
    assert not windows[0].attackable and not windows[0].vulnerable  # ends before the compromise
    assert windows[2].attackable and windows[2].t1 == windows[2].first.t


def test_zero_radius_margins_are_the_thesis_ellipse():
    square = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    plan = window_plan(square, np.zeros(2), 0.5, np.array([3.0, 0.0]), 0.5, steps=4)
    m, which, target = window_margins(
        plan,
        np.array([[0.0, 0.0]]),
        np.array([0.0]),
        np.array([[3.0, 0.0]]),
        np.array([0.0]),
        np.array([3.0]),
    )
    # reflection argument: the best point is the middle of the bottom edge
    assert m[0] == pytest.approx(2 * np.hypot(1.5, 1.0) - 3.0)
    assert which[0] == 0 and np.allclose(target[0], [1.5, 1.0])


def test_shipped_example_plan_is_vulnerable_and_windows_are_complete():
    plan = load_plan(NAIVE)
    rep = audit(plan)
    assert not rep.secure
    n_windows = sum(len(r.events) - 1 for r in plan.robots)
    assert len(rep.windows) == n_windows
    assert {(w.robot, w.first.t, w.second.t) for w in rep.vulnerable} >= {("robot_3_1", 8, 18)}
    for w in rep.vulnerable:
        poly = next(p for p in plan.scenario.forbidden_polygons() if p.name == w.region)
        check_attack(plan, w, poly.vertices, plan.scenario.step_length)
    assert "NOT SECURE" in rep.table()
    assert rep.to_dict()["secure"] is False


def cvx_margin(poly, c1, r1, c2, r2, budget):
    a, b = halfspaces(poly)
    p = cp.Variable(2)
    obj = cp.pos(cp.norm(p - c1) - r1) + cp.pos(cp.norm(p - c2) - r2)
    cp.Problem(cp.Minimize(obj), [a @ p <= b]).solve(solver=cp.CLARABEL)
    return obj.value - budget


def test_regroup_table_against_definition():
    plan = load_plan(NAIVE)
    sc = plan.scenario
    table = regroup_table(plan, 1)
    assert table.shape == (sc.horizon + 1,)
    q = plan.trajectories[0]
    polys = [p.vertices for p in sc.forbidden_polygons()]
    ref = plan.robot("robot_1_1")
    step = sc.step_length

    def safe(c1, r1, c2, r2, budget):
        return all(cvx_margin(p, c1, r1, c2, r2, budget) > 1e-7 for p in polys)

    for td in (0, 10, 14, 15, 16, 19):
        expected = -1
        for tr in range(sc.horizon, td, -1):
            if not safe(q[td], sc.d_max, q[tr], sc.d_max, step * (tr - td)):
                continue
            nxt = next((e for e in ref.events if e.t > tr), None)
            if nxt is not None:
                c2, r2 = plan.disk(ref.id, nxt)
                if not safe(q[tr], sc.d_max, c2, r2, step * (nxt.t - tr)):
                    continue
            expected = tr
            break
        assert table[td] == expected, td
    assert table[sc.horizon] == -1
    assert (table >= 0).any() and (table == -1).any()
    with pytest.raises(ValueError, match="team 7 does not exist"):
        regroup_table(plan, 7)


def test_chain_is_tighter_than_the_single_window():
    """The attacker cannot be anywhere in D1: it had to get there from the start in time."""
    square = np.array([[2.8, 0.9], [3.2, 0.9], [3.2, 1.3], [2.8, 1.3]])
    sc = Scenario.from_dict(
        {
            "name": "lens",
            "bounds": [[-5, -5], [5, 5]],
            "horizon": 8,
            "v_max": 0.5,
            "d_max": 1.0,
            "forbidden": [{"name": "F", "vertices": square.tolist()}],
            "teams": [
                {"start": [0.0, 0.0], "goal": [2.0, 0.0]},
                {"start": [2.0, -2.0], "goal": [2.0, 0.0]},
            ],
            "security": {"goal_radius": 4.0},
        }
    )
    traj = np.zeros((2, 9, 2))
    traj[0, :5] = np.linspace([0.0, 0.0], [2.0, 0.0], 5)  # full speed: no slack before t=4
    traj[0, 4:] = [2.0, 0.0]
    traj[1, :5] = np.linspace([2.0, -2.0], [2.0, 0.0], 5)
    traj[1, 4:] = [2.0, 0.0]
    ev = (
        VerificationEvent(0, "start"),
        VerificationEvent(4, "coobs", "robot_2_1"),
        VerificationEvent(6, "coobs", "robot_2_1"),
        VerificationEvent(8, "goal"),
    )
    plan = Plan(
        sc, traj, (RobotPlan("robot_1_1", 1, ev), RobotPlan("robot_2_1", 2, (ev[0], ev[3])))
    )
    assert plan.check() == []
    w = audit(plan).windows[1]  # t=4 -> t=6, budget 1 m
    assert w.margin < 0  # the single-window test cannot prove it safe...
    assert w.chain_margin > 0 and w.status == "safe"  # ...the chain can
    # brute force: points of D1 reachable from the start in 4 steps, then through F into D2
    rng = np.random.default_rng(0)
    y1 = np.array([2.0, 0.0]) + np.sqrt(rng.uniform(0, 1, 20000))[:, None] * np.stack(
        [np.cos(a := rng.uniform(0, 2 * np.pi, 20000)), np.sin(a)], 1
    )
    y1 = y1[np.linalg.norm(y1, axis=1) <= 2.0]
    f = dense_polygon_samples(square, n=40)
    best = cdist(f, y1).min(axis=1) + np.maximum(np.linalg.norm(f - [2.0, 0.0], axis=1) - 1, 0)
    assert best.min() > w.budget
    assert best.min() - w.budget == pytest.approx(w.chain_margin, abs=0.02)


def test_intrusion_between_two_steps_is_found():
    """A thin region crossed in one long step: no position is ever inside it, the segment is."""
    plan = strip_plan(0.05)
    rep = audit(plan)
    w = rep.windows[0]
    assert w.status == "vulnerable" and w.attack.realizable
    assert 0.0 < w.attack.intrusion_time < 1.0
    check_attack(plan, w, STRIP, 1.0)
    assert rep.plan_intrusions  # the nominal plan itself crosses the strip
