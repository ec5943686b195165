"""Ellipse constraint maps (Sec. 4.4): Jacobians vs central differences, projections vs sampling."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from secenv.geometry.ellipse import ellipse_contains
from secenv.geometry.polygon import segment_hits
from secenv.geometry.projection import (
    line_ellipse,
    point_ellipse,
    polygon_ellipse,
    segment_ellipse,
)


def _fd(fun, f1, f2, h=1e-6, one_sided=0):
    """Central differences (or forward/backward ones, ``one_sided = +1/-1``) in the foci."""
    theta = np.concatenate([f1, f2])
    cols = []
    for k in range(4):
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h if one_sided >= 0 else 0.0
        tm[k] -= h if one_sided <= 0 else 0.0
        step = h if one_sided else 2 * h
        cols.append((fun(tp[:2], tp[2:]) - fun(tm[:2], tm[2:])) / step)
    return np.stack(cols, axis=-1)


def _check_jacobian(fun_dj, f1, f2, tol=1e-5, skip_kinks=False):
    _, jac = fun_dj(f1, f2)
    num = _fd(lambda a, b: fun_dj(a, b)[0], f1, f2)
    scale = max(1.0, np.abs(num).max())
    if skip_kinks:  # at a branch switch the one-sided differences disagree
        fwd = _fd(lambda a, b: fun_dj(a, b)[0], f1, f2, h=1e-6, one_sided=1)
        bwd = _fd(lambda a, b: fun_dj(a, b)[0], f1, f2, h=1e-6, one_sided=-1)
        if np.abs(fwd - bwd).max() > 1e-3 * scale:
            return
    assert np.abs(jac - num).max() / scale < tol, (jac, num)


def _ellipse_boundary(f1, f2, a, n=200_000):
    o = 0.5 * (f1 + f2)
    c = 0.5 * np.linalg.norm(f2 - f1)
    b = np.sqrt(a * a - c * c)
    ang = np.arctan2(*(f2 - f1)[::-1]) if c > 0 else 0.0
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    return pts @ rot.T + o


def _one(mapfun, *fixed, a):
    """``(f1, f2) -> (D, J)`` of one constraint map for a single ellipse."""

    def fun(f1, f2):
        d, jac = mapfun(*fixed, f1[None], f2[None], a)
        return d[0], jac[0]

    return fun


def _cross(u, v):
    return u[0] * v[1] - u[1] * v[0]


coords = st.floats(-3, 3, allow_nan=False)
points = st.tuples(coords, coords).map(np.array)


@settings(max_examples=80, deadline=None)
@given(points, points, st.floats(1.05, 3.0), points)
@example(  # a point 2.1e-4 inside the boundary: the sampled reference errs by 3.7e-5 there
    np.array((0.0, 0.9375)), np.array((-2.40625, -0.1875)), 1.9609375, np.array((-1.0, -1.890625))
)
def test_point_projection_is_nearest_boundary_point_and_jacobian_matches(f1, f2, k, p):
    c = 0.5 * np.linalg.norm(f2 - f1)
    a = max(k * c, 0.3)
    d, _ = point_ellipse(p[None], f1[None], f2[None], a)
    inside = ellipse_contains(f1, f2, 2 * a, p[None])[0]
    if not inside:
        assert np.all(d == 0)
        return
    q = p + d[0]
    bd = _ellipse_boundary(f1, f2, a, 50_000)
    dist = np.linalg.norm(bd - p, axis=1).min()
    # no boundary sample is nearer than ours; the nearest sample lies at most half a spacing h
    # along the boundary from the true nearest point, so it errs by at most
    # sqrt(d^2 + (h/2)^2) - d (large relative to d when p is within a spacing of the boundary;
    # hypothesis found d = 2.1e-4, h = 6e-4, error 3.7e-5)
    h = np.linalg.norm(np.diff(bd, axis=0), axis=1).max()
    dn = np.linalg.norm(d[0])
    assert -1e-9 <= dist - dn <= np.sqrt(dn**2 + (h / 2) ** 2) - dn + 1e-7
    assert abs(np.linalg.norm(q - f1) + np.linalg.norm(q - f2) - 2 * a) < 1e-9  # on the boundary
    margin = min(np.linalg.norm(d[0]), a - np.linalg.norm(p - 0.5 * (f1 + f2)))
    if margin > 1e-3 and abs(_cross(f2 - f1, p - f1)) > 1e-3 * max(1, 2 * c):
        _check_jacobian(_one(point_ellipse, p[None], a=a), f1, f2)


@pytest.mark.parametrize("eps", [1e-2, 1e-3])
def test_point_projection_near_degenerate_cases(eps):
    """Near the major axis (off-axis branch of Eberly) and near equal foci."""
    a = 2.0
    cases = [
        (np.array([-1.0, 0.0]), np.array([1.0, 0.0]), np.array([0.2, eps])),  # near axis, centre
        (np.array([-1.0, 0.0]), np.array([1.0, 0.0]), np.array([1.4, eps])),  # near axis, end
        (np.array([0.0, 0.0]), np.array([eps, 0.0]), np.array([0.5, 0.7])),  # near circle
    ]
    for f1, f2, p in cases:
        d, _ = point_ellipse(p[None], f1[None], f2[None], a)
        bd = _ellipse_boundary(f1, f2, a, 400_000)
        assert -1e-9 <= np.linalg.norm(bd - p, axis=1).min() - np.linalg.norm(d[0]) < 1e-6
        _check_jacobian(_one(point_ellipse, p[None], a=a), f1, f2, tol=1e-5)


def test_equal_foci_give_the_circle_projection():
    f = np.array([[1.0, 1.0]])
    d, _ = point_ellipse([[1.3, 1.4]], f, f, 1.0)
    np.testing.assert_allclose(np.linalg.norm(np.array([[0.3, 0.4]]) + d), 1.0, atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(points, points, st.floats(1.05, 3.0), st.floats(0, 2 * np.pi), st.floats(-3, 3))
def test_line_map_zero_iff_line_misses_and_jacobian_matches(f1, f2, k, ang, off):
    c = 0.5 * np.linalg.norm(f2 - f1)
    a = max(k * c, 0.3)
    n = np.array([np.cos(ang), np.sin(ang)])
    d, _ = line_ellipse(n[None], off, f1[None], f2[None], a)
    bd = _ellipse_boundary(f1, f2, a, 20_000)
    side = bd @ n - off
    meets = side.min() < 0 < side.max()
    if abs(side.min()) > 1e-3 and abs(side.max()) > 1e-3:
        assert meets == bool(np.any(d != 0))
    if meets and min(-side.min(), side.max()) > 1e-9:  # not tangent: D moves the tangent
        # interpolation point to the tangent point on its side
        o = 0.5 * (f1 + f2)
        assert np.linalg.norm(d) > 0 or abs(n @ o - off) < 1e-9
    centre_side = n @ (0.5 * (f1 + f2)) - off  # D switches tangent point where this is 0
    if min(abs(side.min()), abs(side.max()), abs(centre_side)) > 1e-3:
        _check_jacobian(_one(line_ellipse, n[None], off, a=a), f1, f2)


@settings(max_examples=80, deadline=None)
@given(points, points, st.floats(1.05, 3.0), points, points)
def test_segment_map_zero_iff_segment_misses(f1, f2, k, s1, s2):
    c = 0.5 * np.linalg.norm(f2 - f1)
    a = max(k * c, 0.3)
    if np.linalg.norm(s2 - s1) < 1e-3:
        return
    d, _ = segment_ellipse(s1[None], s2[None], f1[None], f2[None], a)
    lam = np.linspace(0, 1, 4001)[:, None]
    pts = s1 + lam * (s2 - s1)
    sums = np.linalg.norm(pts - f1, axis=1) + np.linalg.norm(pts - f2, axis=1)
    if abs(sums.min() - 2 * a) < 1e-3:
        return  # tangent within sampling resolution
    assert bool(np.any(d != 0)) == bool(sums.min() < 2 * a)


@settings(max_examples=100, deadline=None)
@given(points, points, st.floats(1.05, 3.0), st.floats(-2, 2), st.floats(-2, 2))
def test_polygon_map_zero_iff_disjoint_and_jacobian_matches(f1, f2, k, cx, cy):
    c = 0.5 * np.linalg.norm(f2 - f1)
    a = max(k * c, 0.3)
    sq = np.array([[0, 0], [1, 0], [1, 0.6], [0, 0.6]]) + np.array([cx, cy])
    d, _ = polygon_ellipse(sq, f1[None], f2[None], a)
    g = np.linspace(0, 1, 150)
    grid = np.stack(np.meshgrid(g, g * 0.6), -1).reshape(-1, 2) + np.array([cx, cy])
    sums = np.linalg.norm(grid - f1, axis=1) + np.linalg.norm(grid - f2, axis=1)
    if abs(sums.min() - 2 * a) < 1e-2:
        return
    assert bool(np.any(d != 0)) == bool(sums.min() < 2 * a)
    fun = _one(polygon_ellipse, sq, a=a)
    if c > 1e-4:  # the difference step must be small against the focal distance
        _check_jacobian(fun, f1, f2, tol=1e-5, skip_kinks=True)


def test_ellipse_polygon_batch_rows_are_independent():
    f1 = np.array([[0.0, 0.0], [5.0, 5.0]])
    f2 = np.array([[2.0, 0.0], [6.0, 5.0]])
    sq = np.array([[0.5, 0.2], [1.5, 0.2], [1.5, 1.0], [0.5, 1.0]])
    d, _ = polygon_ellipse(sq, f1, f2, np.array([1.5, 1.0]))
    assert np.any(d[0] != 0) and np.all(d[1] == 0)
    assert not segment_hits(sq, f1[1], f2[1])[0]


def test_polygon_jacobian_on_a_generic_overlap():
    """Fixed generic case (an edge crossing, a vertex inside): no kink skipping."""
    f1, f2 = np.array([0.0, 0.0]), np.array([2.0, 0.3])
    sq = np.array([[0.6, 0.5], [1.6, 0.5], [1.6, 1.4], [0.6, 1.4]])
    d, _ = polygon_ellipse(sq, f1[None], f2[None], 1.5)
    assert np.count_nonzero(np.linalg.norm(d[0, :-1].reshape(-1, 2), axis=1)) >= 2
    fun = _one(polygon_ellipse, sq, a=1.5)
    _check_jacobian(fun, f1, f2, tol=1e-5)
