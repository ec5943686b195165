"""PolygonSet (compiled kernels) answers exactly what the per-polygon functions answer, for every
polygon at once, and what the former vectorized numpy kernels (``tests/reference``) answer."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.geometry import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
from tests.reference.polygon_set import NumpyPolygonSet


def _random_polygon(rng: np.random.Generator, name: str) -> ConvexPolygon:
    """A random convex polygon: points on a circle at sorted angles (3 to 7 vertices)."""
    k = int(rng.integers(3, 8))
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    while np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.2:
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    centre, radius = rng.uniform(-3, 3, 2), rng.uniform(0.3, 2.0)
    return ConvexPolygon.from_vertices(name, centre + radius * np.c_[np.cos(ang), np.sin(ang)])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(7, 3), (2, 2), (1,)]))
def test_polygon_set_equals_per_polygon_queries(seed: int, lead: tuple[int, ...]) -> None:
    """21 points, 4 and 1: one kernel serves every size."""
    rng = np.random.default_rng(seed)
    polys = [_random_polygon(rng, f"p{i}") for i in range(int(rng.integers(1, 4)))]
    ps = PolygonSet(polys)
    start = rng.uniform(-5, 5, (*lead, 2))
    end = start + rng.uniform(-2, 2, (*lead, 2))
    end.reshape(-1, 2)[0] = start.reshape(-1, 2)[0]  # a zero-length segment
    hit, s_in = ps.segment_hits(start, end)
    closest = ps.closest_points(start)
    dist = ps.distances(start)
    depth = ps.depth(start)
    assert hit.shape == s_in.shape == dist.shape == depth.shape == (*lead, len(polys))
    for k, p in enumerate(polys):
        h, s = p.segment_hits(start, end)
        np.testing.assert_array_equal(hit[..., k], h)
        np.testing.assert_allclose(s_in[..., k], s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(closest[..., k, :], p.closest_point(start), atol=1e-12)
        np.testing.assert_allclose(
            dist[..., k], np.maximum(p.signed_distance(start), 0.0), atol=1e-12
        )
        assert np.all(depth[..., k] <= np.maximum(p.signed_distance(start), 0.0) + 1e-12)
        np.testing.assert_array_equal(depth[..., k] <= 0, p.contains(start))


def test_polygon_set_dense_sampling_of_segments() -> None:
    """Independent reference: a segment hits a polygon iff some of 2,001 points on it is inside."""
    rng = np.random.default_rng(3)
    polys = [_random_polygon(rng, "a"), _random_polygon(rng, "b")]
    ps = PolygonSet(polys)
    start = rng.uniform(-5, 5, (300, 2))
    end = start + rng.uniform(-3, 3, (300, 2))
    hit, s_in = ps.segment_hits(start, end)
    s = np.linspace(0, 1, 2001)
    pts = start[:, None] + s[None, :, None] * (end - start)[:, None]  # (300, 2001, 2)
    for k, p in enumerate(polys):
        inside = p.contains(pts, tol=1e-9)
        sampled = inside.any(axis=1)
        assert np.all(sampled <= hit[:, k])  # every sampled hit is found
        first = np.where(sampled, s[np.argmax(inside, axis=1)], np.nan)
        close = sampled & hit[:, k]
        assert np.all(np.abs(first[close] - s_in[close, k]) <= 1e-3 + 1e-9)


def test_empty_polygon_set() -> None:
    ps = PolygonSet([])
    hit, s_in = ps.segment_hits(np.zeros((4, 2)), np.ones((4, 2)))
    assert hit.shape == s_in.shape == (4, 0)
    assert ps.closest_points(np.zeros((4, 2))).shape == (4, 0, 2)
    assert ps.distances(np.zeros((4, 2))).shape == ps.depth(np.zeros((4, 2))).shape == (4, 0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_compiled_kernels_equal_the_numpy_reference(seed: int) -> None:
    """Against the former vectorized kernels: segment hits (full clipping) and first contact
    (which skips polygons farther than the reach: that broad phase changes no answer), closest
    points and depth, for 200 points and for 3."""
    rng = np.random.default_rng(seed)
    polys = [_random_polygon(rng, f"p{i}") for i in range(int(rng.integers(1, 4)))]
    ps, ref = PolygonSet(polys), NumpyPolygonSet(polys)
    x0, y0 = rng.uniform(-6, 6, (2, 200))
    ang, length = rng.uniform(0, 2 * np.pi, 200), rng.uniform(0, 0.8, 200)
    x1, y1 = x0 + length * np.cos(ang), y0 + length * np.sin(ang)
    ref_hit, ref_s = ref.segment_hits_xy(x0, y0, x1, y1)
    ref_cx, ref_cy = ref.closest_xy(x0, y0)
    for rows in (slice(None), slice(7, 10)):
        start, end = np.c_[x0[rows], y0[rows]], np.c_[x1[rows], y1[rows]]
        hit, s_in = ps.segment_hits(start, end)
        np.testing.assert_array_equal(hit, ref_hit[:, rows].T)
        np.testing.assert_allclose(s_in, ref_s[:, rows].T, rtol=0, atol=1e-15)
        first = np.where(ref_hit[:, rows], ref_s[:, rows], np.inf).min(axis=0)
        np.testing.assert_allclose(ps.first_contact(start, end, 0.8), first, rtol=0, atol=1e-15)
        q = ps.closest_points(start)
        np.testing.assert_allclose(q[..., 0], ref_cx[:, rows].T, rtol=0, atol=1e-15)
        np.testing.assert_allclose(q[..., 1], ref_cy[:, rows].T, rtol=0, atol=1e-15)
        np.testing.assert_allclose(
            ps.depth(start), ref.depth_xy(x0[rows], y0[rows]).T, rtol=0, atol=1e-15
        )


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(40,), (3,), (2, 2)]))
def test_first_contact_and_offsets(seed: int, lead: tuple[int, ...]) -> None:
    """``first_contact`` is the smallest entry fraction over the polygons (inf when clear) and
    ``closest_offsets`` the offset to each closest point, at several batch shapes."""
    rng = np.random.default_rng(seed)
    ps = PolygonSet([_random_polygon(rng, f"p{i}") for i in range(int(rng.integers(1, 4)))])
    start = rng.uniform(-5, 5, (*lead, 2))
    ang, length = rng.uniform(0, 2 * np.pi, lead), rng.uniform(0, 0.8, lead)
    end = start + length[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    hit, s_in = ps.segment_hits(start, end)
    expect = np.where(hit, s_in, np.inf).min(axis=-1)
    np.testing.assert_allclose(ps.first_contact(start, end, 0.8), expect, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        ps.closest_offsets(start), ps.closest_points(start) - start[..., None, :], atol=1e-15
    )
    empty = PolygonSet([])
    assert np.all(np.isinf(empty.first_contact(start, end, 0.8)))
    assert empty.closest_offsets(start).shape == (*lead, 0, 2)
