"""Exact projection onto an intersection of disks and half-planes in the plane, batched.

``min |u - u0|^2  s.t.  |u - c_i| <= r_i,  a_j . u <= b_j`` is a convex QP in two variables.
Its solution is ``u0`` itself, or the projection of ``u0`` onto a single constraint, or a point
where two constraint boundaries meet (at most two constraints are active at a vertex in 2-D).
:func:`project` tries these candidates in that order, each stage only on the rows the previous
ones left open, keeps the feasible ones and returns the closest: a closed-form active-set solve
with no iterations.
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


def _feasible(c: Array, centres: Array, radii: Array, a: Array, b: Array) -> NDArray[np.bool_]:
    """Which candidates ``(R, C, 2)`` satisfy every constraint (within :data:`FEAS_TOL`)."""
    ok = np.all(np.isfinite(c), axis=-1)
    rel = c[:, :, None, :] - centres[:, None, :, :]
    ok &= np.all(
        np.einsum("rcdk,rcdk->rcd", rel, rel) <= (radii[:, None, :] + FEAS_TOL) ** 2, axis=-1
    )
    if a.shape[1]:
        ok &= np.all(np.einsum("rck,rjk->rcj", c, a) <= b[:, None, :] + FEAS_TOL, axis=-1)
    return ok


def _closest(c: Array, ok: NDArray[np.bool_], u0: Array) -> tuple[Array, NDArray[np.bool_]]:
    """The feasible candidate nearest ``u0`` per row, and whether there was one."""
    cost = np.where(ok, np.sum((c - u0[:, None, :]) ** 2, axis=-1), np.inf)
    best = np.argmin(cost, axis=-1)
    return c[np.arange(len(c)), best], np.isfinite(cost[np.arange(len(c)), best])


def project(
    u0: Array, centres: Array, radii: Array, a: Array, b: Array
) -> tuple[Array, NDArray[np.bool_]]:
    """Closest point to ``u0`` in ``{|u - centres_i| <= radii_i} n {a_j . u <= b_j}``.

    Shapes: ``u0 (..., 2)``, ``centres (..., D, 2)``, ``radii (..., D)``, ``a (..., K, 2)``
    with unit rows, ``b (..., K)``. Returns ``(u, feasible)``; where the set is empty ``u`` is
    ``u0`` and ``feasible`` is False (callers must handle it; it is never silently used).

    Candidates are tried in stages, each only for the rows the previous left open: ``u0``; the
    projections onto single constraints (one that is feasible for all the others is the
    optimum, the full set lying inside that constraint's set); the pairwise boundary points.
    """
    lead = u0.shape[:-1]
    D, K = centres.shape[-2], a.shape[-2]
    n = int(np.prod(lead))
    u0 = u0.reshape(n, 2)
    centres, radii = centres.reshape(n, D, 2), radii.reshape(n, D)
    a, b = a.reshape(n, K, 2), b.reshape(n, K)
    u, done = u0.copy(), _feasible(u0[:, None, :], centres, radii, a, b)[:, 0]
    open_ = np.flatnonzero(~done)
    if open_.size:  # single active constraint
        x, c, r, aa, bb = u0[open_], centres[open_], radii[open_], a[open_], b[open_]
        rel = x[:, None, :] - c
        dist = np.linalg.norm(rel, axis=-1, keepdims=True)
        # the projection onto a constraint u0 already satisfies is u0 itself, known infeasible
        unit = np.where(dist > 0, rel / np.where(dist > 0, dist, 1.0), [1.0, 0.0])
        cands = [np.where(dist > r[..., None], c + r[..., None] * unit, np.nan)]
        if K:
            viol = np.einsum("rjk,rk->rj", aa, x) - bb
            cands.append(
                np.where(viol[..., None] > 0, x[:, None, :] - viol[..., None] * aa, np.nan)
            )
        cand = np.concatenate(cands, axis=1)
        got, ok = _closest(cand, _feasible(cand, c, r, aa, bb), x)
        u[open_[ok]] = got[ok]
        done[open_[ok]] = True
        open_ = open_[~ok]
    if open_.size:  # two active constraints: a vertex of the feasible set
        x, c, r, aa, bb = u0[open_], centres[open_], radii[open_], a[open_], b[open_]
        cands = []
        for i in range(D):
            for j in range(i + 1, D):
                cands.append(_disk_disk(c[:, i], r[:, i], c[:, j], r[:, j]))
            for k in range(K):
                cands.append(_disk_line(c[:, i], r[:, i], aa[:, k], bb[:, k]))
        for k in range(K):
            for m in range(k + 1, K):
                cands.append(_line_line(aa[:, k], bb[:, k], aa[:, m], bb[:, m])[:, None, :])
        if cands:
            cand = np.concatenate(cands, axis=1)
            got, ok = _closest(cand, _feasible(cand, c, r, aa, bb), x)
            u[open_[ok]] = got[ok]
            done[open_[ok]] = True
    return u.reshape((*lead, 2)), done.reshape(lead)
