"""Hypothesis strategies shared by the tests."""

from __future__ import annotations

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from secenv.geometry import check_convex_polygon

coord = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord).map(lambda t: np.array(t, dtype=np.float64))


@st.composite
def convex_polygons(draw: st.DrawFn, n_min: int = 3, n_max: int = 8) -> np.ndarray:
    """CCW convex polygons: hull of random points, rejecting slivers."""
    n = draw(st.integers(n_min, n_max))
    pts = np.array(draw(st.lists(st.tuples(coord, coord), min_size=n, max_size=n)))
    assume(np.ptp(pts, axis=0).min() > 0.3)
    try:
        hull = ConvexHull(pts)
    except Exception:
        assume(False)
    assume(hull.volume > 0.2)
    try:
        return check_convex_polygon(pts[hull.vertices])
    except ValueError:
        assume(False)
    raise AssertionError("unreachable")


def dense_polygon_samples(vertices: np.ndarray, n: int = 120) -> np.ndarray:
    """Points on the boundary and a grid inside a convex polygon (a sampling reference)."""
    from secenv.geometry import contains

    v = vertices
    e = np.roll(v, -1, axis=0) - v
    s = np.linspace(0, 1, n, endpoint=False)
    boundary = (v[:, None, :] + s[None, :, None] * e[:, None, :]).reshape(-1, 2)
    lo, hi = v.min(axis=0), v.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    return np.concatenate([boundary, grid[contains(v, grid)]])
