import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.geometry import (
    WindowEllipse,
    contains,
    disk_distance_sum,
    ellipse_contains,
    halfspaces,
    min_disk_distance_sum,
    reach_boundary,
)
from tests.strategies import convex_polygons, dense_polygon_samples, point

radius = st.floats(0.0, 2.0, allow_nan=False)


def cvxpy_min(poly, c1, r1, c2, r2):
    """The same convex program through cvxpy (an independent solver)."""
    a, b = halfspaces(poly)
    p = cp.Variable(2)
    obj = cp.pos(cp.norm(p - c1) - r1) + cp.pos(cp.norm(p - c2) - r2)
    prob = cp.Problem(cp.Minimize(obj), [a @ p <= b])
    prob.solve(solver=cp.CLARABEL)
    return prob.value


@settings(max_examples=60, deadline=None)
@given(convex_polygons(), point, radius, point, radius)
def test_min_over_polygon_matches_dense_samples_and_cvxpy(poly, c1, r1, c2, r2):
    val, arg = min_disk_distance_sum(poly, c1[None], r1, c2[None], r2)
    val, arg = float(val[0]), arg[0]
    # the minimizer is feasible and attains the value
    assert contains(poly, arg, tol=1e-9)
    assert disk_distance_sum(arg, c1, r1, c2, r2) == pytest.approx(val, abs=1e-12)
    # no sample does better; samples come within their resolution
    samples = dense_polygon_samples(poly, n=150)
    sampled = disk_distance_sum(samples, c1, r1, c2, r2).min()
    assert val <= sampled + 1e-9
    spacing = 2 * np.ptp(poly, axis=0).max() / 150
    assert sampled <= val + 2 * spacing
    assert val == pytest.approx(cvxpy_min(poly, c1, r1, c2, r2), abs=1e-6)


def test_min_sum_of_distances_zero_radii_is_fermat_on_polygon():
    # |x1 - p| + |p - x2| over a square the segment x1-x2 crosses: the focal distance
    sq = np.array([[1.0, -1.0], [2.0, -1.0], [2.0, 1.0], [1.0, 1.0]])
    val, arg = min_disk_distance_sum(sq, np.array([[0.0, 0.0]]), 0.0, np.array([[3.0, 0.0]]), 0.0)
    assert val[0] == pytest.approx(3.0)
    # a square away from the segment: the reflection trick gives the answer in closed form
    sq2 = sq + np.array([0.0, 3.0])  # bottom edge y = 2, x in [1, 2]
    val, arg = min_disk_distance_sum(sq2, np.array([[0.0, 0.0]]), 0.0, np.array([[3.0, 0.0]]), 0.0)
    assert val[0] == pytest.approx(2 * np.hypot(1.5, 2.0))
    assert arg[0] == pytest.approx([1.5, 2.0])


def test_batch_matches_one_by_one():
    rng = np.random.default_rng(1)
    poly = np.array([[0.0, 0.0], [2.0, 0.0], [2.5, 1.5], [0.5, 2.0]])
    c1, c2 = rng.uniform(-3, 5, (50, 2)), rng.uniform(-3, 5, (50, 2))
    r1, r2 = rng.uniform(0, 1, 50), rng.uniform(0, 1, 50)
    val, _ = min_disk_distance_sum(poly, c1, r1, c2, r2)
    one = [min_disk_distance_sum(poly, c1[i], r1[i], c2[i], r2[i])[0][0] for i in range(50)]
    assert np.allclose(val, one)


@settings(max_examples=60, deadline=None)
@given(point, radius, point, radius, st.floats(0.0, 8.0), st.lists(point, min_size=1, max_size=30))
def test_enlarged_reach_set_is_clipped_ellipse(c1, r1, c2, r2, budget, pts):
    """{g <= s} = ellipse(foci c1, c2, 2a' = s + r1 + r2) n B(c1, s + r1) n B(c2, s + r2)."""
    pts = np.array(pts)
    g = disk_distance_sum(pts, c1, r1, c2, r2)
    closed_form = (
        ellipse_contains(c1, c2, budget + r1 + r2, pts)
        & (np.linalg.norm(pts - c1, axis=1) <= budget + r1)
        & (np.linalg.norm(pts - c2, axis=1) <= budget + r2)
    )
    clear = np.abs(g - budget) > 1e-9
    assert np.array_equal((g <= budget)[clear], closed_form[clear])


def test_reach_boundary_lies_on_the_level_set():
    ring = reach_boundary(np.array([0.0, 0.0]), 0.5, np.array([2.0, 1.0]), 0.3, 4.0, n=64)
    g = disk_distance_sum(ring, np.array([0.0, 0.0]), 0.5, np.array([2.0, 1.0]), 0.3)
    assert np.allclose(g, 4.0, atol=1e-9)
    assert reach_boundary(np.array([0.0, 0.0]), 0.0, np.array([5.0, 0.0]), 0.0, 4.0) is None


def test_window_ellipse_geometry_and_degenerate_cases():
    e = WindowEllipse(np.array([0.0, 0.0]), np.array([4.0, 0.0]), budget=5.0)
    assert (e.a, e.c, e.b) == pytest.approx((2.5, 2.0, 1.5))
    ring = e.boundary(64)
    assert np.allclose(
        np.linalg.norm(ring - e.x1, axis=1) + np.linalg.norm(ring - e.x2, axis=1), 5.0
    )
    assert e.contains(np.array([[2.0, 1.49], [2.0, 1.51]])).tolist() == [True, False]
    # equal foci: a circle of radius a, any orientation
    circle = WindowEllipse(np.array([1.0, 1.0]), np.array([1.0, 1.0]), budget=2.0)
    assert circle.b == pytest.approx(circle.a) and circle.angle == 0.0
    assert np.allclose(np.linalg.norm(circle.boundary(16) - 1.0, axis=1), 1.0)
    # a smaller than the focal half-distance: the window is infeasible
    bad = WindowEllipse(np.array([0.0, 0.0]), np.array([4.0, 0.0]), budget=3.0)
    assert not bad.feasible
    with pytest.raises(ValueError, match="infeasible window"):
        _ = bad.b
    # a = c exactly: the ellipse degenerates to the focal segment
    flat = WindowEllipse(np.array([0.0, 0.0]), np.array([4.0, 0.0]), budget=4.0)
    assert flat.feasible and flat.b == 0.0
