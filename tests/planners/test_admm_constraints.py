"""ADMM constraint maps: D and Jacobians vs central differences; projections vs cvxpy/sampling."""

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.planners.admm.constraints import (
    Bounds,
    CoObservation,
    Focus,
    Reachability,
    RegionAvoidance,
    Velocity,
    WaypointWindow,
)
from baselines.planners.admm.planner import build_constraints, reachability_windows
from secenv.geometry.polygon import ConvexPolygon
from secenv.scenario import load_scenario

T, P = 6, 2
SQUARE = ConvexPolygon.from_vertices("sq", [[1.0, 1.0], [2.0, 1.0], [2.0, 1.8], [1.0, 1.8]])


def _jacobian_error(con, X, h=1e-6):
    lin = con.evaluate(X)
    dense = lin.dense(X.size)
    num = np.zeros_like(dense)
    flat = X.ravel()
    for k in range(X.size):
        xp, xm = flat.copy(), flat.copy()
        xp[k] += h
        xm[k] -= h
        vp = con.evaluate(xp.reshape(X.shape)).value.ravel()
        vm = con.evaluate(xm.reshape(X.shape)).value.ravel()
        num[:, k] = (vp - vm) / (2 * h)
    # vjp agrees with the dense Jacobian
    w = np.random.default_rng(0).normal(size=lin.value.shape)
    np.testing.assert_allclose(lin.vjp(w, X.size), dense.T @ w.ravel(), atol=1e-12)
    return np.abs(dense - num).max() / max(1.0, np.abs(num).max())


def _constraints():
    windows = [
        (Focus(team=0, t=1), Focus(team=1, t=4), 1.6),
        (Focus(point=(0.5, 0.5)), Focus(team=0, t=3), 1.8),
        (Focus(team=1, t=2), Focus(point=(2.5, 2.5)), 1.7),
    ]
    return [
        Velocity(P, T, 0.5),
        CoObservation(T, [(0, 1, 2), (1, 0, 5)], 0.4),
        RegionAvoidance(SQUARE, T, P, range(1, T), 0.1),
        WaypointWindow(T, [(0, (1.5, 1.5), 1, 4, 0.2), (1, (0.0, 2.0), 3, 3, 0.3)]),
        Reachability(SQUARE, T, windows),
    ]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 4))
def test_jacobians_match_central_differences(seed, which):
    con = _constraints()[which]
    X = np.random.default_rng(seed).uniform(0.0, 3.0, (P, T + 1, 2))
    # skip kinks: a branch switch inside the stencil (one-sided differences disagree)
    err = _jacobian_error(con, X)
    if err > 1e-5:
        e1 = _jacobian_error(con, X, h=1e-7)
        assert e1 < 1e-5 or abs(e1 - err) > 1e-3, f"{con.kind}: {err}"


def test_reachability_jacobian_near_degenerate_windows():
    """Foci nearly equal (a circle) and nearly as far apart as the budget allows."""
    for x0, y, gap in ((1.2, 0.4, 1e-3), (-0.1, 1.33, 2 * 1.6 - 1e-3)):
        X = np.zeros((P, T + 1, 2))
        X[0, 1] = [x0, y]
        X[1, 4] = [x0 + gap, y]
        con = Reachability(SQUARE, T, [(Focus(team=0, t=1), Focus(team=1, t=4), 1.6)])
        assert np.any(con.evaluate(X).value != 0)
        assert _jacobian_error(con, X) < 1e-5


def _ball_cvxpy(v, r):
    x = cp.Variable(2)
    cp.Problem(cp.Minimize(cp.sum_squares(x - v)), [cp.norm(x) <= r]).solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10
    )
    return x.value


@settings(max_examples=30, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.1, 2))
def test_ball_projections_match_cvxpy(x, y, r):
    v = np.array([[x, y]])
    for con in (Velocity(1, 1, r), CoObservation(1, [(0, 0, 0)], r)):
        np.testing.assert_allclose(con.project(v)[0], _ball_cvxpy(v[0], r), atol=1e-5)


def test_scalar_projections_are_nearest_feasible_points():
    wp = WaypointWindow(T, [(0, (0.0, 0.0), 0, 2, 0.5), (0, (0.0, 0.0), 0, 2, 0.5)])
    np.testing.assert_array_equal(wp.project(np.array([[0.7], [0.2]])), [[0.5], [0.2]])
    b = Bounds(3, 4, range(1, 3), [0.01, 0.01], [7.99, 7.99])
    v = np.array([[-1.0, 4.0], [9.0, 9.0], [3.0, 3.0]])
    # nearest point of a box = clip; compare with dense sampling of the box
    g = np.linspace(0.01, 7.99, 799)
    box = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    for row, proj in zip(v, b.project(v), strict=True):
        best = box[np.argmin(np.linalg.norm(box - row, axis=1))]
        np.testing.assert_allclose(proj, best, atol=1e-2)
    for con in (RegionAvoidance(SQUARE, T, P, range(1, T), 0.1), Reachability(SQUARE, T, [])):
        assert np.all(con.project(np.ones((3, 2))) == 0)


def test_region_map_is_zero_exactly_outside_the_enlarged_region():
    con = RegionAvoidance(SQUARE, 2, 1, range(1, 2), 0.1)
    for q, inside in (((1.5, 1.4), True), ((0.95, 1.4), True), ((0.85, 1.4), False)):
        X = np.zeros((1, 3, 2))
        X[0, 1] = q
        assert (con.evaluate(X).value[0, 0] < 0) == inside


def test_reachability_windows_use_the_audit_slack():
    sc = load_scenario("thesis_4_5_1")
    items = [{"teams": c.teams, "t": c.t} for c in sc.schedule]
    w = reachability_windows(sc, items, margin=0.0)
    # team 1: start (r=0) -> coobs t=8 with team 2 (r=d_max): 2a = 0.5*8 + d_max
    f1, f2, a = w[0]
    assert f1.team == -1 and f2.team == 1 and f2.t == 8
    assert a == pytest.approx(0.5 * (0.5 * 8 + sc.d_max))
    kinds = {c.kind for c in build_constraints(sc, items, secured=True)}
    assert kinds == {"velocity", "bounds", "region", "waypoint", "coobservation", "reachability"}
    assert "reachability" not in {c.kind for c in build_constraints(sc, items, secured=False)}


def test_region_map_moves_a_crossing_run_and_linked_meetings_to_one_side():
    """One half-plane per run of inside waypoints; co-observing runs share it."""
    rect = ConvexPolygon.from_vertices("r", [[2.0, 3.0], [4.0, 3.0], [4.0, 4.0], [2.0, 4.0]])
    X = np.zeros((2, 8, 2))
    X[0, :, 0] = np.linspace(0.5, 5.5, 8)  # team 0 crosses the region horizontally
    X[0, :, 1] = 3.45
    X[1] = X[0] + [0.0, 0.1]
    X[1, :, 0] = X[0, ::-1, 0]  # team 1 crosses the other way
    inner = range(1, 7)
    alone = RegionAvoidance(rect, 7, 2, inner, 0.0).evaluate(X)
    inside = alone.value[:, 0] < 0
    n0 = alone.jac[:6, 0][inside[:6]]
    assert len(n0) >= 2 and np.allclose(n0, n0[0])  # team 0's run leaves on one side
    n1 = alone.jac[6:, 0][inside[6:]]
    assert not np.allclose(n0[0], n1[0])  # the two teams choose different sides (down / up)
    t_meet = int(np.flatnonzero(inside[:6])[0]) + 1
    linked = RegionAvoidance(rect, 7, 2, inner, 0.0, links=[(0, 1, t_meet)]).evaluate(X)
    normals = linked.jac[:, 0][linked.value[:, 0] < 0]
    assert np.allclose(normals, normals[0])  # merged: both teams leave on the same side


def _dense_region_avoidance(con: RegionAvoidance, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The region term as first written: every waypoint against every half-plane (the
    reference for the bounding-box prefilter of :meth:`RegionAvoidance.evaluate`)."""
    q = X[con._pt]
    dist = q @ con.polygon.normals.T - con.polygon.offsets - con.margin
    inside = dist.max(axis=1) < 0
    ins = inside.reshape(con._shape)
    starts = ins & ~np.pad(ins, ((0, 0), (1, 0)))[:, :-1]
    run = (np.cumsum(starts.ravel()) - 1) * inside
    n_runs = int(starts.sum())
    if con._links:
        run = con._merge(run, inside, n_runs)
    total = np.zeros((max(n_runs, 1), dist.shape[1]))
    np.add.at(total, run[inside], dist[inside])
    k = np.where(inside, np.argmax(total, axis=1)[np.maximum(run, 0)], 0)
    val = np.where(inside, dist[np.arange(len(q)), k], 0.0)[:, None]
    jac = np.where(inside[:, None], con.polygon.normals[k], 0.0)[:, None, :]
    return val, jac


@settings(max_examples=60, deadline=None)
@given(
    st.integers(3, 40),
    st.floats(0.05, 1.0),
    st.floats(-0.3, 1.0),
    st.integers(0, 2**32 - 1),
)
def test_region_term_with_its_box_prefilter_equals_the_dense_one(sides, squash, margin, seed):
    """Sharp, flat and many-sided polygons with inward and outward margins: the prefiltered
    term (only waypoints in the box of the enlarged region are tested) is the dense one."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False) + rng.uniform(0, 1)
    poly = ConvexPolygon.from_vertices("p", np.c_[np.cos(ang), squash * np.sin(ang)])
    T, P = 12, 2
    X = rng.uniform(-2.5, 2.5, (P, T + 1, 2))
    X[:, 3:9] *= 0.4  # runs of waypoints inside
    con = RegionAvoidance(poly, T, P, range(1, T), margin, links=[(0, 1, 5)])
    lin = con.evaluate(X)
    val, jac = _dense_region_avoidance(con, X)
    np.testing.assert_array_equal(lin.value != 0, val != 0)  # the same inside waypoints
    np.testing.assert_allclose(lin.value, val, rtol=0, atol=1e-12)  # a row subset's BLAS sums
    np.testing.assert_allclose(lin.jac, jac, rtol=0, atol=1e-12)
