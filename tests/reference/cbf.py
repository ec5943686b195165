"""Test references of the CBF filter: the former vectorized numpy filter, its numpy 2-D QP,
and the same QP through cvxpy; the rejoin-the-plan filter's stages through cvxpy
(:func:`rejoin_cvxpy`).

The library's filter is one compiled loop (:mod:`secenv.control.kernels`). Before it the
library held this vectorized numpy version (fast for long batches) and a plain-Python twin
(fast for a few robots); the numpy version stays here, its maths unchanged, as an independent
implementation to test the compiled one against, and :func:`certify_cvxpy` solves the same QP
with a general solver.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from secenv.control.cbf import GAMMA_OBSTACLE, CBFInfo
from secenv.control.kernels import FEAS_TOL
from secenv.geometry.polygon import ConvexPolygon
from tests.reference.polygon_set import NumpyPolygonSet, first_min

Array = NDArray[np.float64]


# --- the 2-D QP, vectorized over columns ---------------------------------------------------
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


# --- the filter ----------------------------------------------------------------------------
#: ``a . u <= b`` row that no command with ``|u| <= 1`` can violate (an obstacle out of reach).
_FREE_ROW = (np.array([1.0, 0.0]), 10.0)


def _segment_gap_xy(
    obs: NumpyPolygonSet, x0: Array, y0: Array, x1: Array, y1: Array
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Closest pair ``(q on the segment, p on the polygon)`` as ``(qx, qy, px, py)``, each
    ``(P, R)``, for segments missing the polygons: an end point against the polygon, or a
    polygon vertex against the segment (the first of these on ties). Also returns the
    polygons' closest points to the start, which the caller needs too."""
    dx, dy = x1 - x0, y1 - y0
    dd = np.maximum(dx * dx + dy * dy, 1e-300)
    s = np.clip(((obs.sx - x0) * dx + (obs.sy - y0) * dy) / dd, 0.0, 1.0)  # (P m, R)
    qx, qy = x0 + s * dx, y0 + s * dy
    g2 = (qx - obs.sx) ** 2 + (qy - obs.sy) ** 2
    shape = (len(obs), obs.width, len(x0))
    vx, vy = np.broadcast_to(obs.sx, qx.shape), np.broadcast_to(obs.sy, qx.shape)
    dv, qvx, qvy, vx, vy = first_min(
        g2.reshape(shape),
        qx.reshape(shape),
        qy.reshape(shape),
        vx.reshape(shape),
        vy.reshape(shape),
    )
    c0x, c0y = obs.closest_xy(x0, y0)
    c1x, c1y = obs.closest_xy(x1, y1)
    d0 = (x0 - c0x) ** 2 + (y0 - c0y) ** 2
    d1 = (x1 - c1x) ** 2 + (y1 - c1y) ** 2
    start = d0 <= np.minimum(d1, dv)
    end = ~start & (d1 <= dv)
    qx = np.where(start, x0, np.where(end, x1, qvx))
    qy = np.where(start, y0, np.where(end, y1, qvy))
    px = np.where(start, c0x, np.where(end, c1x, vx))
    py = np.where(start, c0y, np.where(end, c1y, vy))
    return qx, qy, px, py, c0x, c0y


def _obstacle_lines_xy(
    obs: NumpyPolygonSet,
    x: Array,
    y: Array,
    ux: Array,
    uy: Array,
    step: float,
    gamma: float,
    near: NDArray[np.bool_] | None = None,
) -> tuple[Array, Array, Array]:
    """(O) as lines ``ax ux + ay uy <= b``, each ``(K, R)`` (see :func:`_obstacle_planes`);
    ``near`` ``(K, R)``: the obstacles that get a line (default: those within a step)."""
    viol = obs.violations_xy(x, y)  # (K, m, R)
    # the largest half-space violation is a lower bound of the distance
    if near is None:
        near = viol.max(axis=1) <= step + 1e-9
    x1, y1 = x + step * ux, y + step * uy
    hit, _ = obs.segment_hits_xy(x, y, x1, y1)
    qx, qy, pgx, pgy, pnx, pny = _segment_gap_xy(obs, x, y, x1, y1)
    px, py = np.where(hit, pnx, pgx), np.where(hit, pny, pgy)
    rx, ry = np.where(hit, x - pnx, qx - pgx), np.where(hit, y - pny, qy - pgy)
    gap = np.sqrt(rx * rx + ry * ry)
    touching = np.argmax(viol, axis=1)  # (K, R): the edge whose line the robot is on
    k = np.arange(len(obs))[:, None] * obs.width + touching
    apart = gap > 1e-12
    safe = np.where(apart, gap, 1.0)
    nx = np.where(apart, rx / safe, obs.nx[k, 0])
    ny = np.where(apart, ry / safe, obs.ny[k, 0])
    now = nx * (x - px) + ny * (y - py)  # robot's distance to the line
    rhs = (1.0 - gamma) * now
    rhs = np.where(hit, rhs, np.minimum(rhs, nx * (x1 - px) + ny * (y1 - py)))
    free_a, free_b = _FREE_ROW
    return (
        np.where(near, -nx, free_a[0]),
        np.where(near, -ny, free_a[1]),
        np.where(near, (now - rhs) / step, free_b),
    )


def _obstacle_planes(
    pos: Array,
    u_ref: Array,
    obstacles: Sequence[ConvexPolygon] | NumpyPolygonSet,
    step: float,
    gamma: float,
) -> tuple[Array, Array]:
    """(O) as rows ``a . u <= b`` of shape ``(R, K, 2)`` and ``(R, K)`` for ``R`` robots.

    The half-plane is the obstacle's supporting line that separates it from the segment of the
    reference command ``u_ref`` when that segment is clear (so ``u_ref`` itself is admissible),
    otherwise the supporting line at the obstacle point nearest the robot. Either way every
    admissible next position, and the segment to it, lies strictly outside the obstacle.
    Robots farther than one step from an obstacle get a row that never binds.
    """
    obs = obstacles if isinstance(obstacles, NumpyPolygonSet) else NumpyPolygonSet(obstacles)
    ax, ay, b = _obstacle_lines_xy(obs, pos[:, 0], pos[:, 1], u_ref[:, 0], u_ref[:, 1], step, gamma)
    return np.stack([ax.T, ay.T], axis=-1), b.T


def certify_numpy(
    pos: Array,
    u_nominal: Array,
    target: Array,
    budget: Array,
    active: NDArray[np.bool_],
    step: float,
    obstacles: Sequence[ConvexPolygon] | NumpyPolygonSet,
    gamma_obstacle: float = GAMMA_OBSTACLE,
) -> tuple[Array, CBFInfo]:
    """Filter commands ``(..., 2)`` for positions ``pos``.

    ``target``/``budget``/``active``: the deadline point ``x_ref(t_m)``, the distance allowed
    after this step ``L (t_m - t - 1)`` and whether the robot has a deadline at all.

    Robots more than one step from every obstacle are solved as the intersection of two disks
    in closed form (:func:`project_lens`); the others build the (O) lines and go through the
    general QP (:func:`project_xy`).
    """
    lead = pos.shape[:-1]
    pos, target = pos.reshape(-1, 2), target.reshape(-1, 2)
    budget, active = np.asarray(budget).reshape(-1), np.asarray(active).reshape(-1)
    u_nominal = np.asarray(u_nominal, dtype=np.float64).reshape(-1, 2)
    obs = obstacles if isinstance(obstacles, NumpyPolygonSet) else NumpyPolygonSet(obstacles)
    x, y = pos[:, 0], pos[:, 1]
    ux, uy = u_nominal[:, 0], u_nominal[:, 1]
    scale = 1.0 / np.maximum(np.sqrt(ux * ux + uy * uy), 1.0)
    ux, uy = ux * scale, uy * scale
    # (D) in u-space: |u - want| <= budget / step; inactive robots get a redundant disk
    wx, wy = (target[:, 0] - x) / step, (target[:, 1] - y) / step
    cx, cy = np.where(active, wx, 0.0), np.where(active, wy, 0.0)
    radius = np.where(active, np.maximum(budget, 0.0) / step, 2.0)
    u, ok = project_lens(np.stack([ux, uy], axis=-1), np.stack([cx, cy], axis=-1), radius)
    stage = np.zeros(len(ux), dtype=np.int8)
    near = np.zeros(len(ux), dtype=bool)
    if len(obs):
        near = np.any(obs.depth_xy(x, y) <= step + 1e-9, axis=0)
        rows = np.flatnonzero(near)
        if rows.size:
            nx_, ny_, ok[rows], stage[rows] = _certify_near_obstacles(
                obs,
                x[rows],
                y[rows],
                ux[rows],
                uy[rows],
                u[rows, 0],
                u[rows, 1],
                ok[rows],
                wx[rows],
                wy[rows],
                cx[rows],
                cy[rows],
                radius[rows],
                step,
                gamma_obstacle,
            )
            u[rows, 0], u[rows, 1] = nx_, ny_
    far_bad = np.flatnonzero(~ok & ~near)
    if far_bad.size:  # fallback: as close to the deadline target as the speed limit allows
        fx, fy = wx[far_bad], wy[far_bad]
        s = 1.0 / np.maximum(np.sqrt(fx * fx + fy * fy), 1.0)
        u[far_bad, 0], u[far_bad, 1] = fx * s, fy * s
        stage[far_bad] = 2
    gx, gy = x - target[:, 0], y - target[:, 1]
    h = np.where(active, budget + step - np.sqrt(gx * gx + gy * gy), np.inf)
    dx, dy = u[:, 0] - ux, u[:, 1] - uy
    intervened = dx * dx + dy * dy > 1e-18
    info = CBFInfo(
        h=h.reshape(lead),
        intervened=intervened.reshape(lead),
        infeasible=~ok.reshape(lead),
        stage=stage.reshape(lead),
    )
    return u.reshape((*lead, 2)), info


def _certify_near_obstacles(
    obs: NumpyPolygonSet,
    x: Array,
    y: Array,
    ux: Array,
    uy: Array,
    lens_x: Array,
    lens_y: Array,
    lens_ok: NDArray[np.bool_],
    wx: Array,
    wy: Array,
    cx: Array,
    cy: Array,
    radius: Array,
    step: float,
    gamma: float,
) -> tuple[Array, Array, NDArray[np.bool_], NDArray[np.int8]]:
    """The filter for robots within a step of an obstacle: (O) lines and the general QP.

    ``lens_*``: the solution without (O). Where it satisfies (O) it is optimal (the optimum of
    a relaxation that is feasible); where the lens is empty so is every stage with (D).
    Stage 0: lines around the nominal step; stage 1 (if that leaves no command): lines around
    the direct drive to the deadline target; stage 2: the fallback without (D).
    """
    disk_x = np.stack([np.zeros_like(cx), cx])  # unit disk and (D)
    disk_y = np.stack([np.zeros_like(cy), cy])
    disk_r = np.stack([np.ones_like(radius), radius])
    ax, ay, b = _obstacle_lines_xy(obs, x, y, ux, uy, step, gamma)
    u_x, u_y, ok = lens_x.copy(), lens_y.copy(), lens_ok.copy()
    fits = np.all(ax * lens_x + ay * lens_y <= b + FEAS_TOL, axis=0)
    todo = np.flatnonzero(lens_ok & ~fits)
    if todo.size:
        t = todo
        u_x[t], u_y[t], ok[t] = project_xy(
            ux[t], uy[t], disk_x[:, t], disk_y[:, t], disk_r[:, t], ax[:, t], ay[:, t], b[:, t]
        )
    stage = np.zeros(len(ux), dtype=np.int8)
    bad = np.flatnonzero(~ok)
    if bad.size:  # lines that admit driving straight at the deadline target instead
        fx, fy = wx[bad], wy[bad]
        s = 1.0 / np.maximum(np.sqrt(fx * fx + fy * fy), 1.0)
        ax2, ay2, b2 = _obstacle_lines_xy(obs, x[bad], y[bad], fx * s, fy * s, step, gamma)
        dx, dy, dr = disk_x[:, bad], disk_y[:, bad], disk_r[:, bad]
        x2, y2 = u_x[bad], u_y[bad]
        ok2 = np.zeros(len(bad), dtype=bool)
        retry = np.flatnonzero(lens_ok[bad])
        if retry.size:
            r = retry
            x2[r], y2[r], ok2[r] = project_xy(
                ux[bad[r]], uy[bad[r]], dx[:, r], dy[:, r], dr[:, r], ax2[:, r], ay2[:, r], b2[:, r]
            )
        worse = np.flatnonzero(~ok2)
        if worse.size:  # fallback: as close to the deadline target as speed and (O) allow
            w = worse
            x2[w], y2[w], _ = project_xy(
                fx[w], fy[w], dx[:1, w], dy[:1, w], dr[:1, w], ax2[:, w], ay2[:, w], b2[:, w]
            )
        u_x[bad], u_y[bad] = x2, y2
        stage[bad] = np.where(ok2, 1, 2)
        ok[bad] = ok2
    return u_x, u_y, ok, stage


def certify_cvxpy(
    pos: Array,
    u_nominal: Array,
    target: Array,
    budget: float,
    active: bool,
    step: float,
    obstacles: list[ConvexPolygon],
    gamma_obstacle: float = GAMMA_OBSTACLE,
    stage: int = 0,
) -> Array | None:
    """The same QP for one robot through cvxpy (test reference); ``None`` if infeasible.

    ``stage`` picks the (O) lines as :func:`certify_commands` does: 0 around the nominal step,
    1 around the direct drive to the deadline target.
    """
    import cvxpy as cp

    u0 = u_nominal / max(float(np.linalg.norm(u_nominal)), 1.0)
    want = (target - pos) / step
    u_ref = u0 if stage == 0 else want / max(float(np.linalg.norm(want)), 1.0)
    u = cp.Variable(2)
    cons = [cp.norm(u) <= 1]
    if active:
        cons.append(cp.norm(pos + step * u - target) <= max(budget, 0.0))
    a, b = _obstacle_planes(pos[None], u_ref[None], obstacles, step, gamma_obstacle)
    if a.shape[1]:
        cons.append(a[0] @ u <= b[0])
    prob = cp.Problem(cp.Minimize(cp.norm(u - u0)), cons)  # same minimizer, better conditioned
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    ok = u.value is not None and prob.status in ("optimal", "optimal_inaccurate")
    return u.value if ok else None


def _walls(bounds: Array | None, pos: Array, step: float) -> tuple[Array, Array]:
    """The workspace walls within a step as rows ``a . u <= b``."""
    a, b = [], []
    if bounds is not None:
        for d in range(2):
            e = np.eye(2)[d]
            if bounds[1, d] - pos[d] <= step:
                a.append(e)
                b.append((bounds[1, d] - pos[d]) / step)
            if pos[d] - bounds[0, d] <= step:
                a.append(-e)
                b.append((pos[d] - bounds[0, d]) / step)
    return np.reshape(a, (-1, 2)), np.array(b)


def _sight(obstacles: list[ConvexPolygon], p: Array, q: Array) -> bool:
    return not any(o.segment_hits(p[None], q[None])[0][0] for o in obstacles)


def _qp_cvxpy(u0: Array, centre: Array, radius: float, a: Array, b: Array) -> Array | None:
    import cvxpy as cp

    u = cp.Variable(2)
    cons = [cp.norm(u) <= 1, cp.norm(u - centre) <= radius]
    if len(a):
        cons.append(a @ u <= b)
    prob = cp.Problem(cp.Minimize(cp.norm(u - u0)), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    ok = u.value is not None and prob.status in ("optimal", "optimal_inaccurate")
    return np.asarray(u.value) if ok else None


def rejoin_cvxpy(
    pos: Array,
    u_nominal: Array,
    t: int,
    chain: Array,
    obstacles: list[ConvexPolygon],
    step: float,
    bounds: Array | None = None,
    gamma: float = GAMMA_OBSTACLE,
) -> dict:
    """The rejoin-the-plan filter (:mod:`secenv.control.cbf`) for one robot whose deadline is
    the chain's last point (every anchor valid), written directly: the anchor choice with numpy
    segment tests, and the stage 0 and stage 1 QPs through cvxpy, each with its constraints
    ``(centre, radius, a, b)`` in ``u``. Returns the anchor ``s``, the stage, the command, and
    both QPs' constraints and solutions (``None`` where not reached or infeasible)."""
    tm = len(chain) - 1
    u0 = u_nominal / max(float(np.linalg.norm(u_nominal)), 1.0)
    s_star = -1
    if step * (tm - t) - np.linalg.norm(pos - chain[tm]) >= -1e-9 and _sight(
        obstacles, pos, chain[tm]
    ):
        s_star = tm
    else:
        best = -np.inf
        for s in range(tm - 1, t, -1):
            sl = step * (s - t) - np.linalg.norm(pos - chain[s])
            if sl >= -1e-9 and sl > best and _sight(obstacles, pos, chain[s]):
                best, s_star = sl, s
    out: dict = {"anchor": s_star, "stage": 2, "u": None, "qp0": None, "qp1": None}
    if s_star < 0:
        return out
    a_star = chain[s_star]
    centre, radius = (a_star - pos) / step, float(max(s_star - t - 1, 0))
    obs = NumpyPolygonSet(obstacles)
    wa, wb = _walls(bounds, pos, step)
    a0, b0 = _obstacle_planes(pos[None], u0[None], obs, step, gamma)
    a0, b0 = np.concatenate([a0[0], wa]), np.concatenate([b0[0], wb])
    u = _qp_cvxpy(u0, centre, radius, a0, b0)
    out["qp0"] = (centre, radius, a0, b0, u)
    if u is not None and _sight(obstacles, pos + step * u, a_star):
        out["stage"], out["u"] = 0, u
        return out
    lo, hi = np.minimum(pos, a_star) - step, np.maximum(pos, a_star) + step
    near = np.array(
        [
            [np.all(o.vertices.max(axis=0) >= lo) and np.all(o.vertices.min(axis=0) <= hi)]
            for o in obstacles
        ]
    )  # (K, 1): obstacles whose box meets the segment's box grown by a step
    ax, ay, b1 = _obstacle_lines_xy(
        obs, pos[:1], pos[1:], centre[:1], centre[1:], step, gamma, near=near
    )
    a1 = np.concatenate([np.stack([ax[:, 0], ay[:, 0]], axis=-1), wa])
    b1 = np.concatenate([b1[:, 0], wb])
    u = _qp_cvxpy(u0, centre, radius, a1, b1)
    out["qp1"] = (centre, radius, a1, b1, u)
    out["stage"], out["u"] = 1, u
    return out
