"""Several convex polygons queried at once, through one compiled kernel per question.

The simulator asks the same question of every obstacle and every forbidden region at every
step, for the three robots of a single env or the 3,072 of a batch. :class:`PolygonSet`
stacks the polygons' edges and half-spaces into one ``(P, m, 8)`` table and answers each
question with one numba kernel (:mod:`secenv.geometry.kernels`) that serves every batch size.
Queries take points ``(..., 2)`` and return ``(..., P)`` results. Answers equal the
per-polygon functions of :mod:`secenv.geometry.polygon` (tested, with vectorized
numpy kernels as a second reference in ``tests/reference/``).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.geometry.polygon import ConvexPolygon

Array = NDArray[np.float64]


@functools.cache
def kernels() -> ModuleType:
    """The compiled kernels, imported on first use (numba is a heavy import)."""
    from secenv.geometry import kernels as k

    return k


def _points(points: ArrayLike) -> tuple[Array, tuple[int, ...]]:
    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1:] != (2,):
        raise ValueError(f"points must have shape (..., 2), got {p.shape}")
    return p.reshape(-1, 2), p.shape[:-1]


class PolygonSet:
    """``P`` convex polygons with one stacked edge table (see the module docstring)."""

    def __init__(self, polygons: Sequence[ConvexPolygon]) -> None:
        self.polygons = tuple(polygons)
        self.size = len(self.polygons)
        m = max((len(p.vertices) for p in self.polygons), default=1)
        #: ``(P, m, 8)``: per polygon, rows ``(nx, ny, offset, sx, sy, ex, ey, |e|^2)``
        self.edges = np.zeros((self.size, m, 8))
        #: ``(P,)``: edges of each polygon (rows past it are padding)
        self.counts = np.array([len(p.vertices) for p in self.polygons], dtype=np.int64)
        for k, p in enumerate(self.polygons):
            e = p.edges
            rows = np.column_stack([p.normals, p.offsets, p.vertices, e, np.sum(e * e, axis=1)])
            self.edges[k, : len(rows)] = rows
        self.edges.flags.writeable = False
        self.counts.flags.writeable = False

    def __len__(self) -> int:
        return self.size

    def depth(self, points: ArrayLike) -> Array:
        """``(..., P)``: each point's largest half-space violation per polygon: ``<= 0``
        inside, else a lower bound of the distance to it."""
        p, lead = _points(points)
        return kernels().depth_all(self.edges, self.counts, p).reshape(*lead, self.size)

    def segment_hits(
        self, start: ArrayLike, end: ArrayLike, tol: float = 0.0
    ) -> tuple[NDArray[np.bool_], Array]:
        """``(hit, s_in)``, each ``(..., P)``, as :func:`secenv.geometry.polygon.segment_hits`
        for every polygon: whether each segment meets the polygon and the fraction travelled
        at first contact (``nan`` without a hit)."""
        p0, lead = _points(start)
        p1, _ = _points(np.broadcast_to(end, np.shape(start)))
        s_in = kernels().entries_all(self.edges, self.counts, p0, p1, float(tol))
        s_in = s_in.reshape(*lead, self.size)
        return ~np.isnan(s_in), s_in

    def first_contact(self, start: ArrayLike, end: ArrayLike, reach: float) -> Array:
        """``(...)``: for segments ``start -> end`` (none longer than ``reach``), the fraction
        travelled at the first contact with any polygon; ``inf`` when clear.

        One query serves both the dynamics (where an obstacle stops a step) and intrusion
        detection (whether a step meets a forbidden region: the result is finite).
        """
        p0, lead = _points(start)
        p1, _ = _points(end)
        if len(p1) != len(p0):
            raise ValueError(f"start and end differ in shape: {np.shape(start)}, {np.shape(end)}")
        return kernels().first_contact(self.edges, self.counts, p0, p1, float(reach)).reshape(lead)

    def closest_points(self, points: ArrayLike) -> Array:
        """``(..., P, 2)``: the closest point of each closed polygon (the point if inside)."""
        p, lead = _points(points)
        return kernels().closest_all(self.edges, self.counts, p).reshape(*lead, self.size, 2)

    def closest_offsets(self, points: ArrayLike) -> Array:
        """``(..., P, 2)``: from each point to the closest point of each closed polygon (0
        inside)."""
        p = np.asarray(points, dtype=np.float64)
        return self.closest_points(p) - p[..., None, :]

    def distances(self, points: ArrayLike) -> Array:
        """``(..., P)``: distance to each closed polygon (0 inside)."""
        off = self.closest_offsets(points)
        return np.sqrt(off[..., 0] ** 2 + off[..., 1] ** 2)
