"""Several convex polygons queried at once: one padded half-space and edge table for hot paths.

The per-polygon functions of :mod:`secenv.geometry.polygon` cost a dozen numpy calls each; the
simulator asks the same question of every obstacle and every forbidden region at every step.
:class:`PolygonSet` stacks the polygons' half-spaces and edges into flat ``(P m)`` tables
(polygons with fewer than ``m`` edges repeat their last one, which changes no answer), so a
query over all ``P`` polygons costs the same numpy calls as one. Results equal the
per-polygon functions (tested) and carry a trailing polygon axis ``P``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.geometry.polygon import ConvexPolygon

Array = NDArray[np.float64]


class PolygonSet:
    """``P`` convex polygons with stacked tables; queries broadcast over leading axes."""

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
        self.normals_t = np.ascontiguousarray(normals.T)  # (2, P m)
        self.offsets = offsets  # (P m,)
        self.starts = starts  # (P m, 2) edge start vertices
        self.edges = edges  # (P m, 2)
        self.edge_sq = np.sum(edges * edges, axis=-1)  # (P m,)

    def __len__(self) -> int:
        return self.size

    def _per_polygon(self, flat: Array) -> Array:
        """``(..., P m) -> (..., P, m)``."""
        return flat.reshape(*flat.shape[:-1], self.size, self.width)

    def depth(self, points: ArrayLike) -> Array:
        """``(..., P)``: the largest half-space violation; ``<= 0`` inside, else a lower bound
        of the distance to the polygon."""
        p = np.asarray(points, dtype=np.float64)
        if not self.size:
            return np.zeros((*p.shape[:-1], 0))
        return self._per_polygon(p @ self.normals_t - self.offsets).max(axis=-1)

    def segment_hits(
        self, start: ArrayLike, end: ArrayLike, tol: float = 0.0
    ) -> tuple[NDArray[np.bool_], Array]:
        """Liang-Barsky against every polygon: ``(hit, s_in)``, each ``(..., P)``, as
        :func:`secenv.geometry.polygon.segment_hits` (``s_in`` is ``nan`` without a hit)."""
        p0 = np.asarray(start, dtype=np.float64)
        d = np.asarray(end, dtype=np.float64) - p0
        if not self.size:
            return np.zeros((*p0.shape[:-1], 0), dtype=bool), np.zeros((*p0.shape[:-1], 0))
        num = self.offsets + tol - p0 @ self.normals_t
        den = d @ self.normals_t
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = num / den
        s_lo = self._per_polygon(np.where(den < 0, ratio, 0.0)).max(axis=-1)
        s_hi = self._per_polygon(np.where(den > 0, ratio, 1.0)).min(axis=-1)
        np.maximum(s_lo, 0.0, out=s_lo)
        np.minimum(s_hi, 1.0, out=s_hi)
        parallel_out = self._per_polygon((den == 0) & (num < 0)).any(axis=-1)
        hit = (s_lo <= s_hi) & ~parallel_out
        return hit, np.where(hit, s_lo, np.nan)

    def closest_points(self, points: ArrayLike) -> Array:
        """``(..., P, 2)``: the closest point of each closed polygon (the point if inside)."""
        p = np.asarray(points, dtype=np.float64)
        if not self.size:
            return np.zeros((*p.shape[:-1], 0, 2))
        rel = p[..., None, :] - self.starts  # (..., P m, 2)
        s = np.clip(np.sum(rel * self.edges, axis=-1) / self.edge_sq, 0.0, 1.0)
        q = self.starts + s[..., None] * self.edges
        gap = p[..., None, :] - q
        d2 = self._per_polygon(np.sum(gap * gap, axis=-1))  # (..., P, m)
        q = q.reshape(*q.shape[:-2], self.size, self.width, 2)
        best = np.take_along_axis(q, np.argmin(d2, axis=-1)[..., None, None], axis=-2)[..., 0, :]
        inside = (self.depth(p) <= 0.0)[..., None]
        return np.where(inside, p[..., None, :], best)

    def distances(self, points: ArrayLike) -> Array:
        """``(..., P)``: distance to each closed polygon (0 inside)."""
        p = np.asarray(points, dtype=np.float64)
        gap = p[..., None, :] - self.closest_points(p)
        return np.sqrt(np.sum(gap * gap, axis=-1))
