"""Exact projection onto an intersection of disks and half-planes in the plane, batched.

``min |u - u0|^2  s.t.  |u - c_i| <= r_i,  a_j . u <= b_j`` is a convex QP in two variables.
Its solution is ``u0`` itself, or the projection of ``u0`` onto a single constraint, or a point
where two constraint boundaries meet (at most two constraints are active at a vertex in 2-D).
:func:`project` builds every such candidate at once, keeps the feasible ones and returns the
closest (the projection onto a convex set is unique, so the closest feasible candidate is it):
a closed-form active-set solve with no iterations and a fixed, small number of numpy calls,
which is what matters for the few robots of a single env. :func:`project_lens` is the common
two-disk case in even fewer calls.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Feasibility slack of a candidate (in the units of ``u``).
FEAS_TOL = 1e-9


def _circle_pairs(cx: Array, cy: Array, r: Array, i: Array, j: Array) -> tuple[Array, Array]:
    """Intersection points of circles ``i`` and ``j`` (rows of ``(D, n)`` arrays):
    ``(2 P, n)`` coordinates, ``nan`` where the circles do not meet."""
    x1, y1, r1 = cx[i], cy[i], r[i]
    dx, dy = cx[j] - x1, cy[j] - y1
    d = np.sqrt(dx * dx + dy * dy)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (r1 * r1 - r[j] ** 2 + d * d) / (2 * d)
        h2 = r1 * r1 - a * a
        h = np.sqrt(np.where(h2 >= -FEAS_TOL, np.maximum(h2, 0.0), np.nan))  # tangent: one
        ex, ey = dx / d, dy / d
    mx, my = x1 + a * ex, y1 + a * ey
    return np.concatenate([mx - h * ey, mx + h * ey]), np.concatenate([my + h * ex, my - h * ex])


def _circle_lines(
    cx: Array, cy: Array, r: Array, ax: Array, ay: Array, b: Array
) -> tuple[Array, Array]:
    """Intersections of every circle ``(D, n)`` with every line ``a . u = b`` ``(K, n)``
    (``a`` unit): ``(2 D K, n)`` coordinates, ``nan`` where they do not meet."""
    cx, cy, r = cx[:, None], cy[:, None], r[:, None]
    off = b - (ax * cx + ay * cy)  # (D, K, n): signed distance of the line from the centre
    fx, fy = cx + off * ax, cy + off * ay
    h2 = r * r - off * off
    with np.errstate(invalid="ignore"):
        h = np.sqrt(np.where(h2 >= -FEAS_TOL, np.maximum(h2, 0.0), np.nan))
    n = fx.shape[-1]
    xs = np.concatenate([(fx - h * ay).reshape(-1, n), (fx + h * ay).reshape(-1, n)])
    ys = np.concatenate([(fy + h * ax).reshape(-1, n), (fy - h * ax).reshape(-1, n)])
    return xs, ys


def _line_pairs(ax: Array, ay: Array, b: Array, i: Array, j: Array) -> tuple[Array, Array]:
    """Intersections of lines ``i`` and ``j`` (rows of ``(K, n)`` arrays): ``(P, n)``,
    ``nan`` when parallel."""
    det = ax[i] * ay[j] - ay[i] * ax[j]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (b[i] * ay[j] - b[j] * ay[i]) / det
        y = (ax[i] * b[j] - ax[j] * b[i]) / det
    return x, y


def project_xy(
    ux: Array, uy: Array, cx: Array, cy: Array, r: Array, ax: Array, ay: Array, b: Array
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """:func:`project` on coordinates, small axes leading: ``u0`` as ``(n,)`` arrays, disks
    ``(D, n)``, lines ``(K, n)``. Returns ``(x, y, feasible)``, each ``(n,)``."""
    D, K, n = len(cx), len(ax), len(ux)
    xs, ys = [ux[None]], [uy[None]]
    if D:  # projections onto the disks
        rx, ry = ux - cx, uy - cy
        d = np.sqrt(rx * rx + ry * ry)
        s = r / np.where(d > 0, d, 1.0)
        xs.append(np.where(d > 0, cx + s * rx, cx + r))
        ys.append(np.where(d > 0, cy + s * ry, cy))
    if K:  # projections onto the lines
        viol = np.maximum(ax * ux + ay * uy - b, 0.0)
        xs.append(ux - viol * ax)
        ys.append(uy - viol * ay)
    if D > 1:
        i, j = np.triu_indices(D, 1)
        x, y = _circle_pairs(cx, cy, r, i, j)
        xs.append(x)
        ys.append(y)
    if D and K:
        x, y = _circle_lines(cx, cy, r, ax, ay, b)
        xs.append(x)
        ys.append(y)
    if K > 1:
        i, j = np.triu_indices(K, 1)
        x, y = _line_pairs(ax, ay, b, i, j)
        xs.append(x)
        ys.append(y)
    X, Y = np.concatenate(xs), np.concatenate(ys)  # (C, n) candidates
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(X) & np.isfinite(Y)
        if D:
            gx, gy = X - cx[:, None], Y - cy[:, None]  # (D, C, n)
            ok &= np.all(gx * gx + gy * gy <= ((r + FEAS_TOL) ** 2)[:, None], axis=0)
        if K:
            lhs = X * ax[:, None] + Y * ay[:, None]  # (K, C, n)
            ok &= np.all(lhs <= (b + FEAS_TOL)[:, None], axis=0)
    cost = np.where(ok, (X - ux) ** 2 + (Y - uy) ** 2, np.inf)
    best = np.argmin(cost, axis=0)
    cols = np.arange(n)
    found = ok[best, cols]
    return np.where(found, X[best, cols], ux), np.where(found, Y[best, cols], uy), found


def project_lens(u0: Array, centre: Array, radius: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Closest point to ``u0`` in the unit disk intersected with ``|u - centre| <= radius``.

    The filter's common case (no obstacle within reach), in closed form for rows ``(R, 2)``
    whose ``u0`` already lies in the unit disk: ``u0`` if it is in the second disk; else its
    projection onto the second disk if that lies in the unit disk; else, both constraints being
    active, the nearer of the two circles' intersection points (the lens corners). Empty lens:
    ``(u0, False)``. Same answers as :func:`project` with those two disks (tested).
    """
    ux, uy = u0[:, 0], u0[:, 1]
    cx, cy = centre[:, 0], centre[:, 1]
    rx, ry = ux - cx, uy - cy
    d = np.sqrt(rx * rx + ry * ry)
    inside = d <= radius + FEAS_TOL
    scale = radius / np.where(d > 0, d, 1.0)
    px, py = cx + scale * rx, cy + scale * ry
    proj_ok = ~inside & (px * px + py * py <= (1.0 + FEAS_TOL) ** 2)
    # corners: the points at distance 1 from 0 and ``radius`` from ``centre``
    dc = np.sqrt(cx * cx + cy * cy)
    safe = np.where(dc > 0, dc, 1.0)
    along = (1.0 - radius * radius + dc * dc) / (2.0 * safe)
    half = np.sqrt(np.maximum(1.0 - along * along, 0.0))
    ex, ey = cx / safe, cy / safe
    mx, my = along * ex, along * ey
    # the corner on u0's side of the centre line is the nearer one
    side = np.where((ux - mx) * -ey + (uy - my) * ex >= 0, half, -half)
    vx, vy = mx - side * ey, my + side * ex
    meets = (dc > 0) & (dc <= 1.0 + radius + FEAS_TOL)
    corner = ~inside & ~proj_ok & meets
    x = np.where(inside, ux, np.where(proj_ok, px, np.where(corner, vx, ux)))
    y = np.where(inside, uy, np.where(proj_ok, py, np.where(corner, vy, uy)))
    return np.stack([x, y], axis=-1), inside | proj_ok | corner


def project(
    u0: Array, centres: Array, radii: Array, a: Array, b: Array
) -> tuple[Array, NDArray[np.bool_]]:
    """Closest point to ``u0`` in ``{|u - centres_i| <= radii_i} n {a_j . u <= b_j}``.

    Shapes: ``u0 (..., 2)``, ``centres (..., D, 2)``, ``radii (..., D)``, ``a (..., K, 2)``
    with unit rows, ``b (..., K)``. Returns ``(u, feasible)``; where the set is empty ``u`` is
    ``u0`` and ``feasible`` is False (callers must handle it; it is never silently used).

    Candidates: ``u0``; its projections onto each constraint; the pairwise boundary points
    (circle-circle, circle-line, line-line). The closest one that satisfies every constraint
    (within :data:`FEAS_TOL`) is the answer (:func:`project_xy` does the work).
    """
    lead = u0.shape[:-1]
    D, K = centres.shape[-2], a.shape[-2]
    n = int(np.prod(lead))
    u0 = u0.reshape(n, 2)
    centres, a = centres.reshape(n, D, 2), a.reshape(n, K, 2)
    x, y, found = project_xy(
        u0[:, 0],
        u0[:, 1],
        centres[..., 0].T,
        centres[..., 1].T,
        radii.reshape(n, D).T,
        a[..., 0].T,
        a[..., 1].T,
        b.reshape(n, K).T,
    )
    return np.stack([x, y], axis=-1).reshape((*lead, 2)), found.reshape(lead)
