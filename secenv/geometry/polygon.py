"""Convex polygons as half-space intersections, vectorized over batches of query points.

A polygon is a ``(m, 2)`` array of vertices in counter-clockwise order (see
:func:`check_convex_polygon`, which validates and normalizes), or a :class:`ConvexPolygon`,
which caches its edges and half-spaces for hot paths. Query arrays have shape ``(..., 2)``;
results broadcast over the leading axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Relative tolerance used to call a cross product zero when validating polygons.
_DEGENERATE_TOL = 1e-12
#: Largest vertex coordinate accepted: squared edge lengths and cross products of edges stay
#: finite in float64 (at 1e300 they overflowed).
MAX_COORDINATE = 1e100


def check_convex_polygon(vertices: ArrayLike) -> Array:
    """Validate a convex polygon and return its vertices counter-clockwise.

    Raises ``ValueError`` (with a message saying what is wrong) when the vertices are not a
    finite ``(m, 2)`` array with ``m >= 3`` and coordinates at most :data:`MAX_COORDINATE`,
    when two consecutive vertices coincide, when three consecutive vertices are collinear,
    when the polygon is not convex or is self-intersecting (winds more than once), or when its
    area is zero.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"polygon vertices must have shape (m, 2), got {v.shape}")
    if v.shape[0] < 3:
        raise ValueError(f"polygon needs at least 3 vertices, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ValueError("polygon vertices must be finite")
    if np.abs(v).max() > MAX_COORDINATE:  # edge products would overflow float64
        raise ValueError(
            f"polygon vertex coordinates must be at most {MAX_COORDINATE:g} in magnitude, got "
            f"{np.abs(v).max():.3g}"
        )
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300)
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(edges, axis=1)
    if np.any(lengths <= _DEGENERATE_TOL * scale):
        i = int(np.argmin(lengths))
        raise ValueError(f"polygon has repeated consecutive vertices (vertex {i} and {i + 1})")
    nxt = np.roll(edges, -1, axis=0)
    cross = edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]
    if np.any(np.abs(cross) <= _DEGENERATE_TOL * scale**2):
        i = (int(np.argmin(np.abs(cross))) + 1) % len(v)
        raise ValueError(f"polygon is degenerate: vertex {i} is collinear with its neighbours")
    if not (np.all(cross > 0) or np.all(cross < 0)):
        raise ValueError("polygon is not convex (its edges turn both left and right)")
    # Total turning of a simple convex polygon is exactly 2*pi; a star polygon winds more.
    turning = np.arctan2(cross, np.sum(edges * nxt, axis=1))
    if abs(abs(turning.sum()) - 2 * np.pi) > 1e-6:
        raise ValueError("polygon is self-intersecting (it winds around more than once)")
    return v if cross[0] > 0 else v[::-1].copy()


def halfspaces(vertices: ArrayLike) -> tuple[Array, Array]:
    """Half-space form ``A x <= b`` of a CCW convex polygon; rows of ``A``: outward unit normals."""
    v = np.asarray(vertices, dtype=np.float64)
    e = np.roll(v, -1, axis=0) - v
    normals = np.stack([e[:, 1], -e[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, np.einsum("ij,ij->i", normals, v)


def _parts(poly: Any) -> tuple[Array, Array, Array, Array]:
    """``(vertices, edges, normals, offsets)``, cached for a :class:`ConvexPolygon`."""
    if isinstance(poly, ConvexPolygon):
        return poly.vertices, poly.edges, poly.normals, poly.offsets
    v = np.asarray(poly, dtype=np.float64)
    a, b = halfspaces(v)
    return v, np.roll(v, -1, axis=0) - v, a, b


def contains(
    vertices: ConvexPolygon | ArrayLike, points: ArrayLike, tol: float = 0.0
) -> NDArray[np.bool_]:
    """Whether each point lies in the closed polygon (enlarged by ``tol`` metres)."""
    _, _, a, b = _parts(vertices)
    p = np.asarray(points, dtype=np.float64)
    return np.all(p @ a.T <= b + tol, axis=-1)


def _edge_offsets(v0: Array, e: Array, points: Array) -> tuple[Array, Array, Array]:
    """From each edge's closest point to each point: ``(dx, dy, s)``, each ``(..., m)``, with
    ``s`` in ``[0, 1]`` the closest point's place along the edge. Coordinates apart rather than
    ``(..., m, 2)`` stacks and ``np.linalg.norm``: about 2x faster (many-vertex polygons)."""
    rx = points[..., None, 0] - v0[:, 0]
    ry = points[..., None, 1] - v0[:, 1]
    s = np.clip((rx * e[:, 0] + ry * e[:, 1]) / (e[:, 0] ** 2 + e[:, 1] ** 2), 0.0, 1.0)
    return rx - s * e[:, 0], ry - s * e[:, 1], s


def closest_point(vertices: ConvexPolygon | ArrayLike, points: ArrayLike) -> Array:
    """Closest point of the closed polygon to each query point (the point itself if inside)."""
    v, e, a, b = _parts(vertices)
    p = np.asarray(points, dtype=np.float64)
    dx, dy, s = _edge_offsets(v, e, p)
    k = np.argmin(dx * dx + dy * dy, axis=-1)[..., None]
    best = v[k[..., 0]] + np.take_along_axis(s, k, axis=-1) * e[k[..., 0]]
    inside = np.all(p @ a.T <= b, axis=-1)
    return np.where(inside[..., None], p, best)


def depth(vertices: ConvexPolygon | ArrayLike, points: ArrayLike) -> Array:
    """How deep each point lies inside the closed polygon (its distance to the boundary),
    0 outside: ``max(0, -max_k(a_k . p - b_k))``, exact for a convex polygon and one matrix
    product (what a penetration check needs, without :func:`signed_distance`'s edges)."""
    v, _, a, b = _parts(vertices)
    p = np.asarray(points, dtype=np.float64)
    out = np.zeros(p.shape[:-1])
    near = np.all((p >= v.min(axis=0)) & (p <= v.max(axis=0)), axis=-1)  # the bounding box
    if near.any():  # only points in the box can be inside: many-vertex polygons stay cheap
        out[near] = np.maximum(0.0, -np.max(p[near] @ a.T - b, axis=-1))
    return out


def signed_distance(vertices: ConvexPolygon | ArrayLike, points: ArrayLike) -> Array:
    """Signed distance to the polygon boundary: positive outside, negative inside."""
    v, e, a, b = _parts(vertices)
    p = np.asarray(points, dtype=np.float64)
    inside_depth = np.max(p @ a.T - b, axis=-1)  # exact inside a convex polygon
    dx, dy, _ = _edge_offsets(v, e, p)
    outside = np.sqrt(np.min(dx * dx + dy * dy, axis=-1))
    return np.where(inside_depth <= 0.0, inside_depth, outside)


def segment_hits(
    vertices: ConvexPolygon | ArrayLike, start: ArrayLike, end: ArrayLike, tol: float = 0.0
) -> tuple[NDArray[np.bool_], Array]:
    """Whether each segment ``[start, end]`` meets the closed polygon (swept-motion test).

    Liang-Barsky clipping against every half-space. Returns ``(hit, s_in)`` where ``s_in`` in
    ``[0, 1]`` is the fraction of the segment travelled at first contact (``nan`` when no hit),
    so a fast robot cannot jump over a thin region between two steps.
    """
    _, _, a, b = _parts(vertices)
    p0 = np.asarray(start, dtype=np.float64)
    d = np.asarray(end, dtype=np.float64) - p0
    num = b + tol - p0 @ a.T  # a.(p0 + s d) <= b  <=>  s (a.d) <= num
    den = d @ a.T
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = num / den
    entering = den < 0
    leaving = den > 0
    parallel_out = (den == 0) & (num < 0)
    s_lo = np.max(np.where(entering, ratio, 0.0), axis=-1, initial=0.0)
    s_hi = np.min(np.where(leaving, ratio, 1.0), axis=-1, initial=1.0)
    hit = (s_lo <= s_hi) & ~np.any(parallel_out, axis=-1)
    return hit, np.where(hit, s_lo, np.nan)


@dataclass(frozen=True)
class ConvexPolygon:
    """A named convex polygon with cached half-spaces (vertices CCW, validated)."""

    name: str
    vertices: Array
    edges: Array = field(init=False, repr=False, compare=False)
    normals: Array = field(init=False, repr=False, compare=False)
    offsets: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        a, b = halfspaces(v)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "edges", np.roll(v, -1, axis=0) - v)
        object.__setattr__(self, "normals", a)
        object.__setattr__(self, "offsets", b)

    @classmethod
    def from_vertices(cls, name: str, vertices: ArrayLike) -> ConvexPolygon:
        return cls(name, check_convex_polygon(vertices))

    @property
    def centroid(self) -> Array:
        return self.vertices.mean(axis=0)

    def contains(self, points: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        return contains(self, points, tol)

    def signed_distance(self, points: ArrayLike) -> Array:
        return signed_distance(self, points)

    def depth(self, points: ArrayLike) -> Array:
        return depth(self, points)

    def closest_point(self, points: ArrayLike) -> Array:
        return closest_point(self, points)

    def segment_hits(
        self, start: ArrayLike, end: ArrayLike, tol: float = 0.0
    ) -> tuple[NDArray[np.bool_], Array]:
        return segment_hits(self, start, end, tol)
