"""Exact projection onto an intersection of disks and half-planes in the plane, batched.

``min |u - u0|^2  s.t.  |u - c_i| <= r_i,  a_j . u <= b_j`` is a convex QP in two variables.
Its solution is ``u0`` itself, or the projection of ``u0`` onto a single constraint, or a point
where two constraint boundaries meet (at most two constraints are active at a vertex in 2-D).
:func:`project` enumerates exactly these candidates for every problem of a batch at once, keeps
the feasible ones and returns the closest: a closed-form active-set solve with no iterations.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Feasibility slack of a candidate (in the units of ``u``).
FEAS_TOL = 1e-9


def _disk_disk(c1: Array, r1: Array, c2: Array, r2: Array) -> Array:
    """The two intersection points of two circles, ``(..., 2, 2)`` (``nan`` when none)."""
    d_vec = c2 - c1
    d = np.linalg.norm(d_vec, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (r1**2 - r2**2 + d**2) / (2 * d)
        h = np.sqrt(np.maximum(r1**2 - a**2, 0.0))  # tangent circles: one point
        e = d_vec / d[..., None]
    mid = c1 + a[..., None] * e
    perp = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    return np.stack([mid + h[..., None] * perp, mid - h[..., None] * perp], axis=-2)


def _disk_line(c: Array, r: Array, a: Array, b: Array) -> Array:
    """Intersections of a circle with the line ``a . u = b`` (``a`` unit), ``(..., 2, 2)``."""
    foot = c + (b - np.sum(a * c, axis=-1))[..., None] * a
    off = np.linalg.norm(foot - c, axis=-1)
    with np.errstate(invalid="ignore"):
        h = np.sqrt(np.maximum(r**2 - off**2, 0.0))
    along = np.stack([-a[..., 1], a[..., 0]], axis=-1)
    return np.stack([foot + h[..., None] * along, foot - h[..., None] * along], axis=-2)


def _line_line(a1: Array, b1: Array, a2: Array, b2: Array) -> Array:
    """Intersection of two lines, ``(..., 2)`` (``nan`` when parallel)."""
    det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (b1 * a2[..., 1] - b2 * a1[..., 1]) / det
        y = (a1[..., 0] * b2 - a2[..., 0] * b1) / det
    return np.stack([x, y], axis=-1)


def project(
    u0: Array, centres: Array, radii: Array, a: Array, b: Array
) -> tuple[Array, NDArray[np.bool_]]:
    """Closest point to ``u0`` in ``{|u - centres_i| <= radii_i} n {a_j . u <= b_j}``.

    Shapes: ``u0 (..., 2)``, ``centres (..., D, 2)``, ``radii (..., D)``, ``a (..., K, 2)``
    with unit rows, ``b (..., K)``. Returns ``(u, feasible)``; where the set is empty ``u`` is
    ``u0`` and ``feasible`` is False (callers must handle it; it is never silently used).
    """
    D, K = centres.shape[-2], a.shape[-2]
    cands = [u0[..., None, :]]
    rel = u0[..., None, :] - centres
    dist = np.linalg.norm(rel, axis=-1, keepdims=True)
    safe = np.where(dist > 0, dist, 1.0)
    cands.append(centres + radii[..., None] * np.where(dist > 0, rel / safe, [1.0, 0.0]))
    if K:
        viol = np.sum(a * u0[..., None, :], axis=-1) - b
        cands.append(u0[..., None, :] - viol[..., None] * a)
    for i in range(D):
        for j in range(i + 1, D):
            cands.append(
                _disk_disk(centres[..., i, :], radii[..., i], centres[..., j, :], radii[..., j])
            )
        for k in range(K):
            cands.append(_disk_line(centres[..., i, :], radii[..., i], a[..., k, :], b[..., k]))
    for k in range(K):
        for m in range(k + 1, K):
            cands.append(_line_line(a[..., k, :], b[..., k], a[..., m, :], b[..., m])[..., None, :])
    c = np.concatenate(cands, axis=-2)  # (..., C, 2)
    ok = np.all(np.isfinite(c), axis=-1)
    rel_c = c[..., :, None, :] - centres[..., None, :, :]
    in_disks = np.einsum("...k,...k->...", rel_c, rel_c) <= (radii[..., None, :] + FEAS_TOL) ** 2

    ok &= np.all(in_disks, axis=-1)
    if K:
        in_planes = np.einsum("...ck,...jk->...cj", c, a) <= b[..., None, :] + FEAS_TOL
        ok &= np.all(in_planes, axis=-1)
    cost = np.where(ok, np.sum((c - u0[..., None, :]) ** 2, axis=-1), np.inf)
    best = np.argmin(cost, axis=-1)
    u = np.take_along_axis(c, best[..., None, None], axis=-2)[..., 0, :]
    feasible = np.isfinite(np.take_along_axis(cost, best[..., None], axis=-1)[..., 0])
    return np.where(feasible[..., None], u, u0), feasible
