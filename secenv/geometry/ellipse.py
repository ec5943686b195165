"""Reachability regions of a window (Sec. 4.4.1) and their exact minimum distance to polygons.

Two objects live here:

* :class:`WindowEllipse`, the thesis's reachability ellipse (Definition 3): points ``p`` with
  ``|x1 - p| + |p - x2| <= 2a``, ``a = v_max (t2 - t1) / 2``, foci at the planned positions.
* The *slack-enlarged* reachable set of a window whose two verification events only check the
  robot to within a disk ``D_i = B(c_i, r_i)`` (a co-observer sees it within ``d_max``). A robot
  that is anywhere in ``D_1`` at ``t1`` and anywhere in ``D_2`` at ``t2`` can visit exactly the
  points ``p`` with ``g(p) = dist(p, D_1) + dist(p, D_2) <= v_max (t2 - t1)``
  (:func:`disk_distance_sum`). Equivalently it is the ellipse with foci ``c_1, c_2`` and
  semi-major axis ``a + (r_1 + r_2) / 2`` clipped by the disks ``B(c_1, 2a + r_1)`` and
  ``B(c_2, 2a + r_2)``; with ``r_1 = r_2 = 0`` it is the thesis ellipse again.

``g`` is convex, so its minimum over a convex polygon is found exactly
(:func:`min_disk_distance_sum`): either the polygon contains a point of the unconstrained
minimizer set, or the minimum lies on an edge, where ``g`` is a one-dimensional convex function
minimized by bisection on its derivative to machine precision. All of it is vectorized over a
batch of windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.geometry.polygon import contains

Array = NDArray[np.float64]

_BISECTION_STEPS = 64


def disk_distance_sum(
    points: ArrayLike, c1: ArrayLike, r1: ArrayLike, c2: ArrayLike, r2: ArrayLike
) -> Array:
    """``dist(p, B(c1, r1)) + dist(p, B(c2, r2))``, broadcast over leading axes."""
    p = np.asarray(points, dtype=np.float64)
    d1 = np.maximum(np.linalg.norm(p - np.asarray(c1, dtype=np.float64), axis=-1) - r1, 0.0)
    d2 = np.maximum(np.linalg.norm(p - np.asarray(c2, dtype=np.float64), axis=-1) - r2, 0.0)
    return d1 + d2


def ellipse_contains(
    x1: ArrayLike,
    x2: ArrayLike,
    budget: ArrayLike,
    points: ArrayLike,
) -> NDArray[np.bool_]:
    """Whether ``|x1 - p| + |p - x2| <= budget`` (the closed thesis ellipse, ``budget = 2a``)."""
    return disk_distance_sum(points, x1, 0.0, x2, 0.0) <= np.asarray(budget)


def _minimizer_point(c1: Array, r1: Array, c2: Array, r2: Array) -> Array:
    """A point where ``g`` attains its global minimum ``max(0, |c1 - c2| - r1 - r2)``.

    The minimizer set is the lens ``D1 n D2`` when the disks overlap, else the gap segment
    between them on the line of centres; both are connected, which is what makes the
    edge-plus-one-point test in :func:`min_disk_distance_sum` exact.
    """
    delta = c2 - c1
    d = np.linalg.norm(delta, axis=-1)
    safe = np.where(d > 0, d, 1.0)
    u = delta / safe[..., None]
    overlap = d <= r1 + r2
    # middle of [max(d - r2, -r1), min(r1, d + r2)]: on the line of centres, inside both disks
    s_overlap = 0.5 * (np.maximum(d - r2, -r1) + np.minimum(r1, d + r2))
    s_gap = 0.5 * (r1 + d - r2)  # middle of the gap [r1, d - r2]
    s = np.where(overlap, s_overlap, s_gap)
    return np.where((d > 0)[..., None], c1 + s[..., None] * u, c1)


def min_disk_distance_sum(
    vertices: ArrayLike, c1: ArrayLike, r1: ArrayLike, c2: ArrayLike, r2: ArrayLike
) -> tuple[Array, Array]:
    """Exact ``min_{p in P} dist(p, B(c1, r1)) + dist(p, B(c2, r2))`` over a convex polygon.

    Vectorized over a batch of windows (``c1, c2`` shaped ``(N, 2)``, radii ``(N,)`` or
    scalars). With zero radii it is ``min_{p in P} |c1 - p| + |p - c2|``. Returns the values
    ``(N,)`` and a minimizer ``(N, 2)``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    c1 = np.atleast_2d(np.asarray(c1, dtype=np.float64))
    c2 = np.atleast_2d(np.asarray(c2, dtype=np.float64))
    n = max(len(c1), len(c2))
    c1 = np.broadcast_to(c1, (n, 2))
    c2 = np.broadcast_to(c2, (n, 2))
    r1 = np.broadcast_to(np.asarray(r1, dtype=np.float64), (n,))
    r2 = np.broadcast_to(np.asarray(r2, dtype=np.float64), (n,))

    # 1) one point of the global minimizer set, if the polygon holds it
    m = _minimizer_point(c1, r1, c2, r2)
    m_inside = contains(v, m)

    # 2) exact minimum on every edge: phi(s) = g(a + s e) is convex on [0, 1]
    a = v[None, :, :]
    e = (np.roll(v, -1, axis=0) - v)[None, :, :]
    C1, C2 = c1[:, None, :], c2[:, None, :]
    R1, R2 = r1[:, None], r2[:, None]

    def slope(s: Array) -> Array:
        p = a + s[..., None] * e
        out = np.zeros_like(s)
        for c, r in ((C1, R1), (C2, R2)):
            rel = p - c
            dist = np.linalg.norm(rel, axis=-1)
            active = dist > r
            with np.errstate(invalid="ignore", divide="ignore"):
                term = np.sum(rel * e, axis=-1) / dist
            out = out + np.where(active & (dist > 0), term, 0.0)
        return out

    lo = np.zeros((n, len(v)))
    hi = np.ones((n, len(v)))
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        up = slope(mid) > 0
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    cand_s = np.stack([lo, np.zeros_like(lo), np.ones_like(lo)], axis=-1)  # (n, m, 3)
    cand_p = a[..., None, :] + cand_s[..., None] * e[..., None, :]
    cand_g = disk_distance_sum(
        cand_p, c1[:, None, None, :], r1[:, None, None], c2[:, None, None, :], r2[:, None, None]
    )
    flat_g = cand_g.reshape(n, -1)
    idx = np.argmin(flat_g, axis=1)
    best_g = flat_g[np.arange(n), idx]
    best_p = cand_p.reshape(n, -1, 2)[np.arange(n), idx]

    g_m = disk_distance_sum(m, c1, r1, c2, r2)
    use_m = m_inside & (g_m <= best_g)
    return np.where(use_m, g_m, best_g), np.where(use_m[:, None], m, best_p)


def reach_boundary(
    c1: ArrayLike, r1: float, c2: ArrayLike, r2: float, budget: float, n: int = 128
) -> Array | None:
    """Boundary of ``{p : g(p) <= budget}`` as an ``(n, 2)`` closed polyline (``None`` if empty).

    The set is convex, hence star-shaped around its minimizer; each ray is bisected.
    """
    c1 = np.asarray(c1, dtype=np.float64)
    c2 = np.asarray(c2, dtype=np.float64)
    m = _minimizer_point(c1[None], np.array([r1]), c2[None], np.array([r2]))[0]
    if disk_distance_sum(m, c1, r1, c2, r2) > budget:
        return None
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    lo = np.zeros(n)
    hi = np.full(n, budget + r1 + r2 + np.linalg.norm(c2 - c1) + 1.0)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        ok = disk_distance_sum(m + mid[:, None] * dirs, c1, r1, c2, r2) <= budget
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return m + lo[:, None] * dirs


@dataclass(frozen=True)
class WindowEllipse:
    """The thesis's reachability ellipse of a window (Definition 3).

    ``x1, x2`` are the foci (planned positions at ``t1, t2``) and ``budget = v_max (t2 - t1)``
    is the longest path the robot can drive in the window (``= 2a``).
    """

    x1: Array
    x2: Array
    budget: float

    @property
    def center(self) -> Array:
        return 0.5 * (np.asarray(self.x1) + np.asarray(self.x2))

    @property
    def a(self) -> float:
        """Semi-major axis ``v_max (t2 - t1) / 2``."""
        return 0.5 * self.budget

    @property
    def c(self) -> float:
        """Half the focal distance."""
        return 0.5 * float(np.linalg.norm(np.asarray(self.x2) - np.asarray(self.x1)))

    @property
    def feasible(self) -> bool:
        """False when ``a < c``: the robot cannot even drive from ``x1`` to ``x2`` in time."""
        return self.a >= self.c

    @property
    def b(self) -> float:
        """Semi-minor axis ``sqrt(a^2 - c^2)``; raises for an infeasible window."""
        if not self.feasible:
            raise ValueError(
                f"infeasible window: semi-major axis {self.a:.6g} is smaller than the focal "
                f"half-distance {self.c:.6g}"
            )
        return float(np.sqrt(max(self.a**2 - self.c**2, 0.0)))

    @property
    def angle(self) -> float:
        """Direction of the focal axis (0 for equal foci: the ellipse is then a circle)."""
        d = np.asarray(self.x2) - np.asarray(self.x1)
        return float(np.arctan2(d[1], d[0])) if np.any(d != 0) else 0.0

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        return ellipse_contains(self.x1, self.x2, self.budget, points)

    def boundary(self, n: int = 128) -> Array:
        """``(n, 2)`` points on the ellipse (degenerates to the focal segment when ``b = 0``)."""
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        ca, sa = np.cos(self.angle), np.sin(self.angle)
        local = np.stack([self.a * np.cos(t), self.b * np.sin(t)], axis=1)
        return self.center + local @ np.array([[ca, sa], [-sa, ca]])
