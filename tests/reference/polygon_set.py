"""The vectorized numpy polygon-set kernels: the test reference of the compiled kernels.

These were the library's hot path (``secenv.geometry.polygon_set``) before the numba
kernels (:mod:`secenv.geometry.kernels`) replaced them; they stay here, unchanged in their
maths, so that the compiled kernels are tested against an independent implementation. The
``*_xy`` functions take coordinates as ``(R,)`` arrays and return ``(P, R)`` arrays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.polygon import ConvexPolygon

Array = NDArray[np.float64]


class NumpyPolygonSet:
    """``P`` convex polygons with stacked half-space and edge tables (padded to ``m`` rows)."""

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
        qx, qy, d2 = self.edge_points_xy(x, y)
        bx, by = first_min(d2, qx, qy)[1:]
        inside = self.depth_xy(x, y) <= 0.0
        return np.where(inside, x, bx), np.where(inside, y, by)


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
