"""Several convex polygons queried at once: one padded half-space and edge table for hot paths.

The per-polygon functions of :mod:`secenv.geometry.polygon` cost a dozen numpy calls each; the
simulator asks the same question of every obstacle and every forbidden region at every step.
:class:`PolygonSet` stacks the polygons' half-spaces and edges into flat tables of ``P m`` rows
(polygons with fewer than ``m`` edges repeat their last one, which changes no answer), so a
query over all ``P`` polygons costs the same numpy calls as one.

Layout: the ``*_xy`` kernels take coordinates as separate ``(R,)`` arrays and return
``(P, R)`` arrays, the small axes (polygons, edges) leading. numpy reduces over a leading axis
an order of magnitude faster than over a short trailing one (``max`` over the 4 edges of
3,072 points: 7 us against 140 us here), and the simulator's batches are long. The
``(..., 2)`` methods wrap them for everyone else. Queries of at most :data:`SCALAR_POINTS`
points (a single env's robots) run point by point in plain Python instead (the functions at
the end), where numpy's per-call overhead would be most of the cost. Results equal the
per-polygon functions either way (tested).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.geometry.polygon import ConvexPolygon

Array = NDArray[np.float64]
Point = tuple[float, float]
Edges = list[tuple[float, float, float, float, float, float, float, float]]


#: Queries with at most this many points run point by point in plain Python (the functions
#: at the end of this module): for the few robots of a single env, numpy's per-call overhead
#: is most of the cost.
SCALAR_POINTS = 8


def _xy(points: ArrayLike) -> tuple[Array, Array, tuple[int, ...]]:
    p = np.asarray(points, dtype=np.float64)
    return p[..., 0].reshape(-1), p[..., 1].reshape(-1), p.shape[:-1]


class PolygonSet:
    """``P`` convex polygons with stacked tables (see the module docstring)."""

    def __init__(self, polygons: Sequence[ConvexPolygon]) -> None:
        self.polygons = tuple(polygons)
        self.size = len(self.polygons)
        m = max((len(p.vertices) for p in self.polygons), default=1)
        self.width = m

        def padded(rows: Array) -> Array:
            return np.concatenate([rows, np.repeat(rows[-1:], m - len(rows), axis=0)])

        if self.polygons:
            normals = np.concatenate([padded(p.normals) for p in self.polygons])
            offsets = np.concatenate([padded(p.offsets[:, None])[:, 0] for p in self.polygons])
            starts = np.concatenate([padded(p.vertices) for p in self.polygons])
            edges = np.concatenate([padded(p.edges) for p in self.polygons])
        else:
            normals, offsets = np.zeros((0, 2)), np.zeros(0)
            starts, edges = np.zeros((0, 2)), np.zeros((0, 2))
        # columns (P m, 1), ready to broadcast against (R,) coordinates
        self.nx, self.ny = normals[:, :1].copy(), normals[:, 1:].copy()
        self.offsets = offsets[:, None]
        self.sx, self.sy = starts[:, :1].copy(), starts[:, 1:].copy()
        self.ex, self.ey = edges[:, :1].copy(), edges[:, 1:].copy()
        self.edge_sq = self.ex * self.ex + self.ey * self.ey

    def __len__(self) -> int:
        return self.size

    @cached_property
    def edge_tuples(self) -> list[Edges]:
        """Per polygon, its edges as float tuples ``(nx, ny, offset, sx, sy, ex, ey, |e|^2)``
        (no padding): the tables for code that works point by point in plain Python."""
        out = []
        for k, p in enumerate(self.polygons):
            rows = range(k * self.width, k * self.width + len(p.vertices))
            cols = (
                self.nx,
                self.ny,
                self.offsets,
                self.sx,
                self.sy,
                self.ex,
                self.ey,
                self.edge_sq,
            )
            out.append([tuple(float(c[i, 0]) for c in cols) for i in rows])
        return out

    # --- kernels: (R,) coordinates in, (P, R) out ----------------------------------------
    def violations_xy(self, x: Array, y: Array) -> Array:
        """``(P, m, R)``: every half-space's violation ``a . p - b``."""
        v = self.nx * x + self.ny * y - self.offsets
        return v.reshape(self.size, self.width, len(x))

    def depth_xy(self, x: Array, y: Array) -> Array:
        """``(P, R)``: the largest half-space violation; ``<= 0`` inside, else a lower bound
        of the distance to the polygon."""
        return self.violations_xy(x, y).max(axis=1)

    def segment_hits_xy(
        self, x0: Array, y0: Array, x1: Array, y1: Array, tol: float = 0.0
    ) -> tuple[NDArray[np.bool_], Array]:
        """Liang-Barsky against every polygon: ``(hit, s_in)``, each ``(P, R)``; ``s_in`` is
        the fraction of the segment travelled at first contact (``nan`` without a hit)."""
        shape = (self.size, self.width, len(x0))
        num = self.offsets + tol - (self.nx * x0 + self.ny * y0)
        den = self.nx * (x1 - x0) + self.ny * (y1 - y0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = num / den
        s_lo = np.where(den < 0, ratio, 0.0).reshape(shape).max(axis=1)
        s_hi = np.where(den > 0, ratio, 1.0).reshape(shape).min(axis=1)
        np.maximum(s_lo, 0.0, out=s_lo)
        np.minimum(s_hi, 1.0, out=s_hi)
        parallel_out = ((den == 0) & (num < 0)).reshape(shape).any(axis=1)
        hit = (s_lo <= s_hi) & ~parallel_out
        return hit, np.where(hit, s_lo, np.nan)

    def reach_hits_xy(
        self, x0: Array, y0: Array, x1: Array, y1: Array, reach: float
    ) -> tuple[NDArray[np.bool_], Array]:
        """:meth:`segment_hits_xy` for segments no longer than ``reach``: only the starts
        within ``reach`` of some polygon (by :meth:`depth_xy`) are clipped; the rest miss."""
        n = len(x0)
        if n <= SCALAR_POINTS:
            return self._reach_hits_few(x0, y0, x1, y1, reach)
        rows = np.flatnonzero(np.any(self.depth_xy(x0, y0) <= reach, axis=0))
        if rows.size == n:
            return self.segment_hits_xy(x0, y0, x1, y1)
        hit = np.zeros((self.size, n), dtype=bool)
        s_in = np.full((self.size, n), np.nan)
        if 0 < rows.size <= SCALAR_POINTS:  # few starts near a polygon: point by point
            few = self._reach_hits_few(x0[rows], y0[rows], x1[rows], y1[rows], reach)
            hit[:, rows], s_in[:, rows] = few
        elif rows.size:
            hit[:, rows], s_in[:, rows] = self.segment_hits_xy(
                x0[rows], y0[rows], x1[rows], y1[rows]
            )
        return hit, s_in

    def _reach_hits_few(
        self, x0: Array, y0: Array, x1: Array, y1: Array, reach: float
    ) -> tuple[NDArray[np.bool_], Array]:
        """:meth:`reach_hits_xy` point by point."""
        s_in = np.full((self.size, len(x0)), np.nan)
        segs = list(zip(x0.tolist(), y0.tolist(), x1.tolist(), y1.tolist(), strict=True))
        for k, e in enumerate(self.edge_tuples):
            for i, (a, b, c, d) in enumerate(segs):
                if within(e, a, b, reach):
                    s = entry(e, a, b, c, d)
                    if s is not None:
                        s_in[k, i] = s
        return ~np.isnan(s_in), s_in

    def first_contact(self, start: Array, end: Array, reach: float) -> Array:
        """``(...)``: for segments ``start -> end`` (``(..., 2)``, none longer than ``reach``),
        the fraction travelled at the first contact with any polygon; ``inf`` when clear.

        One query serves both the dynamics (where an obstacle stops a step) and intrusion
        detection (whether a step meets a forbidden region: the result is finite).
        """
        lead = start.shape[:-1]
        if not self.size:
            return np.full(lead, np.inf)
        if start.size <= 2 * SCALAR_POINTS:
            polys = self.edge_tuples
            pairs = zip(start.reshape(-1, 2).tolist(), end.reshape(-1, 2).tolist(), strict=True)
            firsts = [first_entry(polys, x0, y0, x1, y1, reach) for (x0, y0), (x1, y1) in pairs]
            return np.array(firsts, dtype=np.float64).reshape(lead)
        x0, y0 = start[..., 0].reshape(-1), start[..., 1].reshape(-1)
        x1, y1 = end[..., 0].reshape(-1), end[..., 1].reshape(-1)
        hit, s_in = self.reach_hits_xy(x0, y0, x1, y1, reach)
        return np.where(hit, s_in, np.inf).min(axis=0).reshape(lead)

    def edge_points_xy(self, x: Array, y: Array) -> tuple[Array, Array, Array]:
        """Closest point of every edge to every point: ``(qx, qy, squared distance)``, each
        ``(P, m, R)``."""
        s = ((x - self.sx) * self.ex + (y - self.sy) * self.ey) / self.edge_sq
        np.clip(s, 0.0, 1.0, out=s)
        qx, qy = self.sx + s * self.ex, self.sy + s * self.ey
        gx, gy = x - qx, y - qy
        shape = (self.size, self.width, len(x))
        return qx.reshape(shape), qy.reshape(shape), (gx * gx + gy * gy).reshape(shape)

    def closest_xy(self, x: Array, y: Array) -> tuple[Array, Array]:
        """``(P, R)`` coordinates of the closest point of each closed polygon (the point
        itself when inside)."""
        if len(x) <= SCALAR_POINTS:
            pts = [
                [closest(e, px, py) for px, py in zip(x.tolist(), y.tolist(), strict=True)]
                for e in self.edge_tuples
            ]
            q = np.array(pts, dtype=np.float64).reshape(self.size, len(x), 2)
            return q[..., 0], q[..., 1]
        qx, qy, d2 = self.edge_points_xy(x, y)
        bx, by = first_min(d2, qx, qy)[1:]
        inside = self.depth_xy(x, y) <= 0.0
        return np.where(inside, x, bx), np.where(inside, y, by)

    # --- (..., 2) views --------------------------------------------------------------------
    def depth(self, points: ArrayLike) -> Array:
        """``(..., P)``: :meth:`depth_xy` for points ``(..., 2)``."""
        x, y, lead = _xy(points)
        return self.depth_xy(x, y).T.reshape(*lead, self.size)

    def segment_hits(
        self, start: ArrayLike, end: ArrayLike, tol: float = 0.0
    ) -> tuple[NDArray[np.bool_], Array]:
        """``(hit, s_in)``, each ``(..., P)``, as :func:`secenv.geometry.polygon.segment_hits`
        for every polygon."""
        x0, y0, lead = _xy(start)
        x1, y1, _ = _xy(np.broadcast_to(end, np.shape(start)))
        hit, s_in = self.segment_hits_xy(x0, y0, x1, y1, tol)
        return hit.T.reshape(*lead, self.size), s_in.T.reshape(*lead, self.size)

    def closest_points(self, points: ArrayLike) -> Array:
        """``(..., P, 2)``: the closest point of each closed polygon (the point if inside)."""
        x, y, lead = _xy(points)
        qx, qy = self.closest_xy(x, y)
        return np.stack([qx.T, qy.T], axis=-1).reshape(*lead, self.size, 2)

    def closest_offsets(self, points: ArrayLike) -> Array:
        """``(..., P, 2)``: from each point to the closest point of each closed polygon (0
        inside)."""
        p = np.asarray(points, dtype=np.float64)
        if p.size > 2 * SCALAR_POINTS or not self.size:
            return self.closest_points(p) - p[..., None, :]
        flat = []
        for px, py in p.reshape(-1, 2).tolist():
            for e in self.edge_tuples:
                qx, qy = closest(e, px, py)
                flat += (qx - px, qy - py)
        return np.array(flat, dtype=np.float64).reshape(*p.shape[:-1], self.size, 2)

    def distances(self, points: ArrayLike) -> Array:
        """``(..., P)``: distance to each closed polygon (0 inside)."""
        x, y, lead = _xy(points)
        qx, qy = self.closest_xy(x, y)
        return np.sqrt((qx - x) ** 2 + (qy - y) ** 2).T.reshape(*lead, self.size)


def first_min(key: Array, *values: Array) -> tuple[Array, ...]:
    """Along axis 1 of ``(P, m, R)`` arrays: the smallest ``key`` and the ``values`` at it
    (the first on ties), each ``(P, R)``. A loop over the few ``m`` keeps the reduction on
    leading-axis slices, far faster than ``argmin`` over a short axis."""
    best = key[:, 0]
    picked = [v[:, 0] for v in values]
    for k in range(1, key.shape[1]):
        better = key[:, k] < best
        best = np.where(better, key[:, k], best)
        picked = [np.where(better, v[:, k], p) for v, p in zip(values, picked, strict=True)]
    return (best, *picked)


# --- point by point, in plain Python floats -------------------------------------------
def within(edges: Edges, x: float, y: float, reach: float) -> bool:
    """Is the point's largest half-space violation (its depth, :meth:`PolygonSet.depth_xy`) at
    most ``reach``? Stops at the first half-space farther away."""
    for nx, ny, off, _, _, _, _, _ in edges:
        if nx * x + ny * y - off > reach:
            return False
    return True


def entry(edges: Edges, x0: float, y0: float, x1: float, y1: float) -> float | None:
    """Liang-Barsky for one segment: the fraction travelled at first contact, ``None`` if the
    segment misses the closed polygon."""
    s_lo, s_hi = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for nx, ny, off, _, _, _, _, _ in edges:
        num = off - (nx * x0 + ny * y0)
        den = nx * dx + ny * dy
        if den < 0:
            if num / den > s_lo:
                s_lo = num / den
        elif den > 0:
            if num / den < s_hi:
                s_hi = num / den
        elif num < 0:
            return None
    return s_lo if s_lo <= s_hi else None


def first_entry(
    polygons: list[Edges], x0: float, y0: float, x1: float, y1: float, reach: float
) -> float:
    """The smallest :func:`entry` over the polygons the start is :func:`within` ``reach`` of
    (the segment is no longer than that); ``inf`` when the segment meets none."""
    best = math.inf
    for edges in polygons:
        if within(edges, x0, y0, reach):
            s = entry(edges, x0, y0, x1, y1)
            if s is not None and s < best:
                best = s
    return best


def hits(edges: Edges, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Does the segment meet the closed polygon?"""
    return entry(edges, x0, y0, x1, y1) is not None


def closest(edges: Edges, x: float, y: float) -> Point:
    """The closest point of the closed polygon (the point itself when inside)."""
    inside = True
    best, bx, by = math.inf, x, y
    for nx, ny, off, sx, sy, ex, ey, esq in edges:
        if nx * x + ny * y - off > 0.0:
            inside = False
        s = ((x - sx) * ex + (y - sy) * ey) / esq
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        qx, qy = sx + s * ex, sy + s * ey
        d2 = (x - qx) * (x - qx) + (y - qy) * (y - qy)
        if d2 < best:
            best, bx, by = d2, qx, qy
    return (x, y) if inside else (bx, by)
