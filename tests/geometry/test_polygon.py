import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from secenv.geometry import (
    check_convex_polygon,
    closest_point,
    contains,
    depth,
    halfspaces,
    segment_hits,
    signed_distance,
)
from tests.strategies import convex_polygons, dense_polygon_samples, point

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        ([[0, 0], [1, 0]], "at least 3"),
        ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "not convex"),
        ([[0, 0], [1, 0], [2, 0], [1, 1]], "collinear"),
        ([[0, 0], [1, 0], [1, 0], [1, 1]], "repeated"),
        ([[0, 0], [1, 1], [2, 2]], "collinear"),
        ([[0, 0], [1, np.nan], [1, 1]], "finite"),
        # pentagram: every turn is a left turn, but it winds twice
        (
            [[np.cos(a), np.sin(a)] for a in np.pi / 2 + np.arange(5) * 4 * np.pi / 5],
            "self-intersecting",
        ),
    ],
)
def test_bad_polygons_are_rejected(vertices, message):
    with pytest.raises(ValueError, match=message):
        check_convex_polygon(vertices)


def test_orientation_is_normalized_to_ccw():
    cw = SQUARE[::-1]
    out = check_convex_polygon(cw)
    x, y = out[:, 0], out[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    a, b = halfspaces(out)
    assert np.allclose(np.linalg.norm(a, axis=1), 1)
    assert np.all(a @ np.array([0.5, 0.5]) < b)  # the centre is strictly inside


@settings(max_examples=60, deadline=None)
@given(convex_polygons(), st.lists(point, min_size=1, max_size=40))
def test_containment_agrees_with_matplotlib_path(poly, pts):
    pts = np.array(pts)
    ours = contains(poly, pts)
    # an independent point-in-polygon reference, away from the boundary where rounding decides
    ref = MplPath(poly).contains_points(pts)
    far = np.abs(signed_distance(poly, pts)) > 1e-9
    assert np.array_equal(ours[far], ref[far])


@settings(max_examples=60, deadline=None)
@given(convex_polygons(), point)
def test_closest_point_beats_dense_samples(poly, p):
    q = closest_point(poly, p)
    assert contains(poly, q, tol=1e-9)
    samples = dense_polygon_samples(poly, n=200)
    best = np.min(np.linalg.norm(samples - p, axis=1))
    assert np.linalg.norm(q - p) <= best + 1e-9
    # and the signed distance agrees with it, sign included
    sd = signed_distance(poly, p)
    if contains(poly, p):
        assert sd <= 0
        # depth: distance to the boundary samples
        boundary = dense_polygon_samples(poly, n=400)[: 400 * len(poly)]
        assert -sd <= np.min(np.linalg.norm(boundary - p, axis=1)) + 1e-9
    else:
        assert sd == pytest.approx(np.linalg.norm(q - p), abs=1e-12)
    assert depth(poly, p) == pytest.approx(max(0.0, -sd), abs=1e-12)  # one matrix product


@settings(max_examples=80, deadline=None)
@given(convex_polygons(), point, point)
def test_segment_hits_agrees_with_dense_sampling(poly, a, b):
    hit, s_in = segment_hits(poly, a, b)
    s = np.linspace(0.0, 1.0, 4001)
    pts = a + s[:, None] * (b - a)
    # samples clearly inside (touching exactly at one point is decided by rounding either way)
    inside = signed_distance(poly, pts) < -1e-9
    if inside.any():
        assert hit
        assert s_in <= s[np.argmax(inside)] + 1e-9  # first contact is no later than sampled
    if hit:
        # the reported first contact point is in the polygon, and samples come near it
        assert contains(poly, a + s_in * (b - a), tol=1e-9)
        assert np.min(signed_distance(poly, pts)) <= np.linalg.norm(b - a) / 4000 + 1e-9
    else:
        assert np.isnan(s_in)


def test_thin_region_cannot_be_jumped_over():
    wall = np.array([[1.0, -1.0], [1.01, -1.0], [1.01, 1.0], [1.0, 1.0]])
    hit, s_in = segment_hits(wall, np.array([0.0, 0.0]), np.array([2.0, 0.0]))
    assert hit and s_in == pytest.approx(0.5)
    assert not contains(wall, np.array([[0.0, 0.0], [2.0, 0.0]])).any()


def test_batched_shapes():
    pts = np.random.default_rng(0).uniform(-1, 2, size=(3, 5, 2))
    assert contains(SQUARE, pts).shape == (3, 5)
    assert signed_distance(SQUARE, pts).shape == (3, 5)
    assert closest_point(SQUARE, pts).shape == (3, 5, 2)
    assert depth(SQUARE, pts).shape == (3, 5)
    assert closest_point(SQUARE, pts[0, 0]).shape == (2,)
    hit, s = segment_hits(SQUARE, pts, pts[::-1])
    assert hit.shape == s.shape == (3, 5)
