import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from secenv.control import DeadlineFilter, certify_commands, project
from secenv.geometry import ConvexPolygon
from secenv.plan import load_plan
from secenv.sim import SimCore, move
from tests.conftest import ROOT
from tests.reference.cbf import _obstacle_planes, certify_cvxpy
from tests.reference.cbf import project as project_numpy
from tests.strategies import convex_polygons

NAIVE = ROOT / "configs" / "plans" / "thesis_4_5_1_naive.yaml"
BOUNDS = np.array([[-50.0, -50.0], [50.0, 50.0]])
TIGHT = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}  # reference accuracy


def test_closed_form_projection_matches_cvxpy():
    rng = np.random.default_rng(0)
    feasible = 0
    for _ in range(300):
        d, k = 2, int(rng.integers(0, 4))
        u0 = rng.normal(size=2) * 1.5
        centres = rng.normal(size=(d, 2))
        radii = rng.uniform(0.2, 2.0, d)
        a = rng.normal(size=(k, 2))
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b = rng.normal(size=k)
        u, ok = project(u0, centres, radii, a, b)
        ref, ref_ok = project_numpy(u0, centres, radii, a, b)  # the former numpy kernel agrees
        assert ref_ok == ok and (not ok or np.allclose(ref, u, atol=1e-12))
        x = cp.Variable(2)
        cons = [cp.norm(x - centres[i]) <= radii[i] for i in range(d)]
        if k:
            cons.append(a @ x <= b)
        prob = cp.Problem(cp.Minimize(cp.norm(x - u0)), cons)  # better conditioned than squares
        prob.solve(solver=cp.CLARABEL, **TIGHT)
        ref_ok = prob.status in ("optimal", "optimal_inaccurate")
        if ref_ok and ok:
            assert np.allclose(u, x.value, atol=1e-6)
            feasible += 1
        else:
            assert ref_ok == ok, f"feasibility disagrees: ours {ok}, cvxpy {prob.status}"
    assert feasible > 100


def test_batched_projection_is_elementwise():
    rng = np.random.default_rng(1)
    u0 = rng.normal(size=(4, 5, 2))
    centres = rng.normal(size=(4, 5, 2, 2))
    radii = rng.uniform(0.5, 2.0, (4, 5, 2))
    a = np.tile(np.array([[1.0, 0.0]]), (4, 5, 1, 1))
    b = rng.normal(size=(4, 5, 1))
    u, ok = project(u0, centres, radii, a, b)
    for i in range(4):
        for j in range(5):
            u1, ok1 = project(u0[i, j], centres[i, j], radii[i, j], a[i, j], b[i, j])
            assert ok1 == ok[i, j] and np.allclose(u1, u[i, j])


def polish(start, u0, pos, target, budget, step, obstacles, stage):
    """Refine a reference solution of the filter's QP with SLSQP (same constraints)."""
    want = (target - pos) / step
    u_ref = u0 if stage == 0 else want / max(1.0, np.linalg.norm(want))
    a, b = _obstacle_planes(pos[None], u_ref[None], obstacles, step, 0.5)
    cons = [
        {"type": "ineq", "fun": lambda v: 1.0 - v @ v},
        {"type": "ineq", "fun": lambda v: budget**2 - np.sum((pos + step * v - target) ** 2)},
        {"type": "ineq", "fun": lambda v: b[0] - a[0] @ v},
    ]
    res = minimize(
        lambda v: np.sum((v - u0) ** 2),
        start,
        jac=lambda v: 2 * (v - u0),
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-16, "maxiter": 200},
    )
    return res.x


def test_filter_matches_cvxpy_reference_on_random_instances():
    """The filter against cvxpy, one robot at a time and all 200 instances as one batch (one
    kernel serves both; they must agree)."""
    rng = np.random.default_rng(2)
    wall = ConvexPolygon.from_vertices("w", [[1.0, -1.0], [1.5, -1.0], [1.5, 1.0], [1.0, 1.0]])
    step, compared = 0.5, 0
    cases = []
    for _ in range(200):
        pos = rng.uniform(-2, 0.9, 2)
        steps_left = int(rng.integers(1, 10))
        ang = rng.uniform(0, 2 * np.pi)  # a deadline that can (mostly) still be met
        target = pos + rng.uniform(0, 1.1 * step * steps_left) * np.array(
            [np.cos(ang), np.sin(ang)]
        )
        cases.append((pos, target, step * (steps_left - 1), rng.uniform(-1.5, 1.5, 2)))
    pos_all, target_all, budget_all, u_all = (np.array(c) for c in zip(*cases, strict=True))
    u_batch, info_batch = certify_commands(
        pos_all, u_all, target_all, budget_all, np.ones(len(cases), bool), step, [wall]
    )
    for i, (pos, target, budget, u_nom) in enumerate(cases):
        u, info = certify_commands(
            pos[None], u_nom[None], target[None], np.array([budget]), np.array([True]), step, [wall]
        )
        assert info.stage[0] == info_batch.stage[i]
        assert np.allclose(u[0], u_batch[i], atol=1e-9)
        if info.stage[0] == 2:
            continue
        ref = certify_cvxpy(
            pos, u_nom, target, budget, True, step, [wall], stage=int(info.stage[0])
        )
        assert ref is not None
        # cvxpy's answer is feasible only to ~1e-8, which on a curved boundary can move the point
        # by ~1e-5 along it: polish it with SLSQP on the same QP, then compare to 1e-6
        u0 = u_nom / max(1.0, np.linalg.norm(u_nom))
        polished = polish(ref, u0, pos, target, budget, step, [wall], int(info.stage[0]))
        assert np.allclose(u[0], polished, atol=1e-6)
        assert np.linalg.norm(u[0] - u0) == pytest.approx(np.linalg.norm(ref - u0), abs=1e-6)
        assert np.linalg.norm(u[0]) <= 1 + 1e-9
        assert np.linalg.norm(pos + step * u[0] - target) <= budget + 1e-9
        compared += 1
    assert compared > 150


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 15))
def test_free_space_deadline_is_always_met(seed, horizon):
    """From any state that can meet its deadline, any nominal commands meet it."""
    rng = np.random.default_rng(seed)
    step = 0.5
    target = rng.uniform(-3, 3, (6, 2))
    # start anywhere the deadline is still reachable: |x - target| <= L * horizon
    direction = rng.normal(size=(6, 2))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    pos = target + direction * rng.uniform(0, step * horizon, (6, 1))
    for t in range(horizon):
        u_nom = rng.uniform(-3, 3, (6, 2))
        budget = np.full(6, step * (horizon - t - 1))
        u, info = certify_commands(pos, u_nom, target, budget, np.ones(6, bool), step, [])
        assert np.all(np.isfinite(u)) and not info.infeasible.any()
        assert np.all(np.linalg.norm(u, axis=1) <= 1 + 1e-9)
        assert np.all(info.h >= -1e-9)
        pos, _ = move(pos, u, step, BOUNDS, [])
    assert np.all(np.linalg.norm(pos - target, axis=1) <= 1e-8)


@settings(max_examples=60, deadline=None)
@given(convex_polygons(), st.integers(0, 2**31))
def test_filtered_robots_never_enter_obstacles(poly, seed):
    rng = np.random.default_rng(seed)
    obs = ConvexPolygon("o", poly)
    step, horizon = 0.7, 12
    pos = rng.uniform(-7, 7, (8, 2))
    pos = pos[obs.signed_distance(pos) > 1e-3]
    if not len(pos):
        return
    target = rng.uniform(-7, 7, (len(pos), 2))
    target = np.where(obs.contains(target, tol=0.1)[:, None], pos, target)
    fallback = np.zeros(len(pos), bool)
    for t in range(horizon):
        budget = np.full(len(pos), step * (horizon - t - 1))
        active = np.linalg.norm(pos - target, axis=1) <= step * (horizon - t)
        u, info = certify_commands(
            pos, rng.uniform(-2, 2, pos.shape), target, budget, active, step, [obs]
        )
        fallback |= info.infeasible
        new, blocked = move(pos, u, step, BOUNDS, [])
        hit, _ = obs.segment_hits(pos, new)
        assert not hit.any() and not blocked.any()
        pos = new
    # whoever could meet its deadline and never needed the fallback met it
    met = np.linalg.norm(pos - target, axis=1) <= 1e-8
    started_ok = active  # active at the last step implies it was active all along
    assert np.all(met | fallback | ~started_ok)


def test_reference_tracking_passes_untouched_and_random_commands_raise_no_alarm():
    plan = load_plan(NAIVE)
    core, filt = SimCore(plan), DeadlineFilter(plan)
    state = core.reset([0], compromised=[-1])
    while state.t[0] < core.horizon:
        u, info = filt.certify(state, core.reference_commands(state))
        assert not info.intervened.any()
        core.step(state, u)
    rng = np.random.default_rng(0)
    for seed in range(10):
        state = core.reset([seed], compromised=[-1])
        while state.t[0] < core.horizon:
            u, info = filt.certify(state, rng.uniform(-1, 1, state.pos.shape))
            res = core.step(state, u)
            assert res.alarms == [] and not res.blocked.any()


def test_deadline_tables_equal_the_event_chains():
    """The by-step deadline tables against each robot's events read directly, with and without
    deviations (a deviating robot's regroup is its deadline)."""
    plan = load_plan(ROOT / "configs" / "plans" / "thesis_6_6_admm_unsecured.json")
    f = DeadlineFilter(plan)
    T, n, L = plan.scenario.horizon, len(plan.robots), plan.scenario.step_length
    rng = np.random.default_rng(0)
    t = np.arange(T + 1)
    regroup = np.where(rng.random((T + 1, n)) < 0.3, rng.integers(0, T + 1, (T + 1, n)), -1)
    for away in (None, regroup):
        target, budget, active = f.deadlines(t, away)
        for k in range(T + 1):
            for i, r in enumerate(plan.robots):
                later = [e.t for e in r.events if e.t > k]
                tm = min(later) if later else -1
                if away is not None and away[k, i] >= 0:
                    tm = int(away[k, i])
                assert active[k, i] == (tm >= 0)
                if tm >= 0:
                    assert budget[k, i] == L * (tm - k - 1)
                    np.testing.assert_array_equal(target[k, i], plan.positions(r.id)[tm])
