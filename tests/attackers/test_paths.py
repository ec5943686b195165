"""Visibility-graph shortest paths against known answers and a dense grid Dijkstra."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import ConvexHull

from baselines.attackers.paths import VisibilityGraph, inflate_polygon
from secenv.geometry.polygon import ConvexPolygon, check_convex_polygon

SQUARE = ConvexPolygon("o", np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))


def grid_shortest(obstacles, lo, hi, h, start, goal):
    """Length of the shortest 16-connected grid path (spacing ``h``) that touches no obstacle.

    Any such path is feasible, so it bounds the true shortest path from above; its directions
    are within 13.3 degrees of any direction, so it is at most 2.7% (+ O(h)) longer.
    """
    xs = np.arange(lo, hi + h / 2, h)
    n = len(xs)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    rows, cols, w = [], [], []
    for di, dj in [(1, 0), (0, 1), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]:
        i0, i1 = max(0, -di), n - max(0, di)
        j0, j1 = max(0, -dj), n - max(0, dj)
        a = idx[i0:i1, j0:j1].ravel()
        b = idx[i0 + di : i1 + di, j0 + dj : j1 + dj].ravel()
        ok = np.ones(len(a), dtype=bool)
        for o in obstacles:
            ok &= ~o.segment_hits(pts[a], pts[b])[0]
        rows += [a[ok]]
        cols += [b[ok]]
        w += [np.full(ok.sum(), h * np.hypot(di, dj))]
    g = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), (n * n,) * 2)
    s = int(np.argmin(np.linalg.norm(pts - start, axis=1)))
    t = int(np.argmin(np.linalg.norm(pts - goal, axis=1)))
    assert np.allclose(pts[s], start) and np.allclose(pts[t], goal)
    return float(dijkstra(g.tocsr(), directed=False, indices=s)[t])


def test_inflated_polygon_keeps_its_margin_from_the_original():
    rng = np.random.default_rng(0)
    for _ in range(20):
        poly = ConvexPolygon("p", check_convex_polygon(_random_convex(rng, rng.uniform(-2, 2, 2))))
        big = ConvexPolygon("q", inflate_polygon(poly.vertices, 0.1))
        # every edge of the inflated polygon lies exactly 0.1 m outside the original's
        edge_dist = big.offsets - np.max(poly.vertices @ big.normals.T, axis=0)
        np.testing.assert_allclose(edge_dist, 0.1, atol=1e-12)
        np.testing.assert_allclose(big.normals, poly.normals, atol=1e-12)
        # hence every point outside it is at least 0.1 m from the original (dense sample)
        ang = np.linspace(0, 2 * np.pi, 400, endpoint=False)
        ring = big.closest_point(5 * np.stack([np.cos(ang), np.sin(ang)], 1) + big.vertices[0])
        assert np.all(poly.signed_distance(ring) >= 0.1 - 1e-9)


def test_shortest_path_around_a_square_has_the_known_length():
    for d in (1e-3, 0.05):
        g = VisibilityGraph([SQUARE], inflate=d)
        length, path = g.shortest_path([-3.0, 0.0], [3.0, 0.0])
        # around two corners of the square grown by d: 2 sqrt((2 - d)^2 + (1 + d)^2) + 2 + 2d
        assert length == pytest.approx(2 * np.hypot(2 - d, 1 + d) + 2 + 2 * d, abs=1e-12)
        assert length > 2 * np.sqrt(5) + 2  # longer than around the real corners
        assert np.allclose(path[0], [-3, 0]) and np.allclose(path[-1], [3, 0])
        assert g.clear(path[:-1], path[1:], tol=0.9 * d).all()
    g = VisibilityGraph([SQUARE])
    assert g.shortest_path([-3.0, 0.0], [0.0, 2.0])[0] == pytest.approx(np.hypot(3, 2))
    assert g.shortest_path([-3.0, 0.0], [0.0, 0.0]) == (np.inf, None)  # inside the obstacle
    # an end point within the inflation still connects (tested against the real outline)
    length, _ = g.shortest_path([-3.0, 0.0], [-1.0005, 0.0])
    assert length == pytest.approx(1.9995)


def test_walls_that_close_the_workspace_leave_no_path():
    wall = ConvexPolygon("w", np.array([[-0.1, -5.0], [0.1, -5.0], [0.1, 5.0], [-0.1, 5.0]]))
    g = VisibilityGraph([wall], bounds=[[-5, -5], [5, 5]])
    assert g.nodes.shape == (0, 2)  # its corners lie out of bounds
    assert g.shortest_path([-2.0, 0.0], [2.0, 0.0]) == (np.inf, None)
    assert np.isfinite(VisibilityGraph([wall]).shortest_path([-2.0, 0.0], [2.0, 0.0])[0])


def _random_convex(rng, centre):
    """A random convex polygon (hull of 7 points) of radius at most 1 around ``centre``."""
    ang = rng.uniform(0, 2 * np.pi, 7)
    pts = rng.uniform(0.3, 1.0, (7, 1)) * np.stack([np.cos(ang), np.sin(ang)], 1)
    return centre + pts[ConvexHull(pts).vertices]


def test_shortest_paths_match_a_dense_grid_dijkstra():
    rng = np.random.default_rng(4)
    h, checked = 0.05, 0
    while checked < 4:
        obstacles = []
        for k in range(3):
            v = _random_convex(rng, rng.uniform(-1.8, 1.8, 2))
            obstacles.append(ConvexPolygon(f"o{k}", check_convex_polygon(v)))
        start, goal = np.array([-3.0, rng.uniform(-2, 2)]), np.array([3.0, rng.uniform(-2, 2)])
        start, goal = np.round(start / h) * h, np.round(goal / h) * h
        g = VisibilityGraph(obstacles, bounds=[[-4, -4], [4, 4]], inflate=1e-4)
        length, path = g.shortest_path(start, goal)
        grid = grid_shortest(obstacles, -4.0, 4.0, h, start, goal)
        assert np.isfinite(length) and np.isfinite(grid)
        assert g.clear(path[:-1], path[1:], tol=0.0).all()
        assert length == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        # a grid path is feasible: the optimum (around obstacles grown by 1e-4) is not longer
        assert length <= grid + 1e-3
        assert grid <= 1.028 * length + 2 * h
        checked += int(length > np.linalg.norm(goal - start) + 0.05)  # a real detour


def test_per_step_positions_follow_the_path_within_the_speed_limit():
    g = VisibilityGraph([SQUARE], inflate=0.05)
    _, path = g.shortest_path([-3.0, 0.0], [3.0, 0.0])
    steps = g.per_step(path, 0.5)
    moves = np.linalg.norm(np.diff(steps, axis=0), axis=1)
    assert np.all(moves <= 0.5 + 1e-12) and g.clear(steps[:-1], steps[1:], tol=0.0).all()
    assert np.allclose(steps[0], path[0]) and np.allclose(steps[-1], path[-1])
    # cutting the corners where that is clear, the steps are as few as the path length needs
    assert len(steps) - 1 <= np.ceil(np.linalg.norm(np.diff(path, axis=0), axis=1).sum() / 0.5)
    line = g.per_step(np.array([[-3.0, -2.0], [3.0, -2.0]]), 0.5)
    assert len(line) == 13 and np.allclose(np.diff(line, axis=0), [0.5, 0.0])
    # a tight corner cannot be cut: a step stops (within a few mm) at each corner
    tight = VisibilityGraph([SQUARE], inflate=1e-3)
    _, path = tight.shortest_path([-3.0, 0.0], [3.0, 0.0])
    steps = tight.per_step(path, 0.5)
    assert tight.clear(steps[:-1], steps[1:], tol=0.0).all()
    for corner in path[1:-1]:
        assert np.min(np.linalg.norm(steps - corner, axis=1)) < 5e-3
