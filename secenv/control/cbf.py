"""CBF safety filter (Sec. 6.5): deadline and obstacle barriers, written for the discrete step.

Deadline barrier (eq. 6.23, in metres): ``h = v_max dt (t_m - t) - |x - x_ref(t_m)|``, where
``t_m`` is the robot's next verification event and ``x_ref(t_m)`` its planned position there
(the thesis's choice of ``d_C``: meeting the own planned position meets the event whatever the
other, honest, robot does). ``h >= 0`` means the deadline can still be met. The continuous-time
condition ``h' + gamma(h) >= 0`` does not carry over to a step of finite length; we impose its
discrete form with ``gamma = 1`` on the next position,

    |x + L u - x_ref(t_m)| <= L (t_m - t - 1),   L = v_max dt,                       (D)

which is exactly "the deadline can still be met after this step". If ``h >= 0`` now, driving
straight at the target satisfies (D), so (D) is always feasible and, by induction, a robot that
starts able to meet its deadline meets it under any nominal command (in free space). At the
event the radius is 0: the robot is exactly on its plan, which makes the next deadline feasible
too (the plan respects the speed limit).

Obstacle barrier, per convex obstacle: a supporting line of the obstacle through its point
``p`` with unit normal ``n`` pointing away from it, and

    n . (x + L u - p) >= min((1 - gamma_o) n . (x - p), n . (x + L u_nom - p))        (O)

The line separates the obstacle from the nominal step's segment when that segment is clear (so
a clear nominal command passes untouched), else it is the one at the obstacle point nearest
``x`` and the gap may shrink by the fraction ``gamma_o`` per step. Either way the next position
and the whole segment to it stay strictly outside the obstacle. When these lines and (D) leave
no command, the lines are rebuilt around the straight drive to the deadline target, which
satisfies (D) whenever the deadline can still be met and that drive is clear.

The filter solves ``min |u - u_nom|^2`` subject to ``|u| <= 1``, (D) and (O) in closed form
(:mod:`secenv.control.qp2d`), vectorized over robots and batch entries; batches of a few robots
(a single env) go through the same formulas in plain Python (:mod:`secenv.control.scalar`),
where numpy's per-call overhead would dominate. Infeasible (an obstacle
stands between the robot and a deadline it can no longer meet around it): the documented
fallback drops (D) and drives as close to the deadline target as the speed limit and (O) allow;
``info.infeasible`` flags it. The output is never NaN and never the raw nominal command when a
barrier binds. :func:`certify_cvxpy` is the same QP through cvxpy, kept as the test reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from secenv.control.qp2d import FEAS_TOL, project_lens, project_xy
from secenv.control.scalar import FREE_LINE, SCALAR_ROWS, certify_rows
from secenv.geometry.polygon import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet, first_min
from secenv.plan import Plan
from secenv.sim.compiled import compile_plan
from secenv.sim.core import SimState

Array = NDArray[np.float64]

#: Default obstacle decay rate ``gamma_o`` in (O): the gap to an obstacle shrinks by at most
#: this fraction per step.
GAMMA_OBSTACLE = 0.5


@dataclass
class CBFInfo:
    """Per robot: barrier value before the step (m), whether the filter changed the command,
    and whether the fallback was used."""

    h: Array
    intervened: NDArray[np.bool_]
    infeasible: NDArray[np.bool_]
    #: 0: (O) lines around the nominal step, 1: around the direct drive, 2: fallback
    stage: NDArray[np.int8]


#: ``a . u <= b`` row that no command with ``|u| <= 1`` can violate (an obstacle out of reach).
_FREE_ROW = (np.array(FREE_LINE[:2]), FREE_LINE[2])


def _segment_gap_xy(
    obs: PolygonSet, x0: Array, y0: Array, x1: Array, y1: Array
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
    obs: PolygonSet, x: Array, y: Array, ux: Array, uy: Array, step: float, gamma: float
) -> tuple[Array, Array, Array]:
    """(O) as lines ``ax ux + ay uy <= b``, each ``(K, R)`` (see :func:`_obstacle_planes`)."""
    viol = obs.violations_xy(x, y)  # (K, m, R)
    # the largest half-space violation is a lower bound of the distance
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
    obstacles: Sequence[ConvexPolygon] | PolygonSet,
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
    obs = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    ax, ay, b = _obstacle_lines_xy(obs, pos[:, 0], pos[:, 1], u_ref[:, 0], u_ref[:, 1], step, gamma)
    return np.stack([ax.T, ay.T], axis=-1), b.T


def certify_commands(
    pos: Array,
    u_nominal: Array,
    target: Array,
    budget: Array,
    active: NDArray[np.bool_],
    step: float,
    obstacles: Sequence[ConvexPolygon] | PolygonSet,
    gamma_obstacle: float = GAMMA_OBSTACLE,
) -> tuple[Array, CBFInfo]:
    """Filter commands ``(..., 2)`` for positions ``pos``.

    ``target``/``budget``/``active``: the deadline point ``x_ref(t_m)``, the distance allowed
    after this step ``L (t_m - t - 1)`` and whether the robot has a deadline at all.

    Robots more than one step from every obstacle (the common case) are solved as the
    intersection of two disks in closed form (:func:`~secenv.control.qp2d.project_lens`); only
    the others build the (O) lines and go through the general QP (:func:`project_xy`), robot by
    robot in plain Python when they are at most :data:`SCALAR_ROWS` (so are whole batches that
    small).
    """
    lead = pos.shape[:-1]
    pos, target = pos.reshape(-1, 2), target.reshape(-1, 2)
    budget, active = np.asarray(budget).reshape(-1), np.asarray(active).reshape(-1)
    u_nominal = np.asarray(u_nominal, dtype=np.float64).reshape(-1, 2)
    obs = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    if len(pos) <= SCALAR_ROWS:  # a few robots: plain floats beat numpy's call overhead
        return _certify_few(pos, u_nominal, target, budget, active, step, obs, gamma_obstacle, lead)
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
        if 0 < rows.size <= SCALAR_ROWS:  # few robots near an obstacle: robot by robot
            few, few_info = _certify_few(
                pos[rows],
                u_nominal[rows],
                target[rows],
                budget[rows],
                active[rows],
                step,
                obs,
                gamma_obstacle,
                (rows.size,),
            )
            u[rows], ok[rows], stage[rows] = few, ~few_info.infeasible, few_info.stage
        elif rows.size:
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


def _certify_few(
    pos: Array,
    u_nominal: Array,
    target: Array,
    budget: Array,
    active: NDArray[np.bool_],
    step: float,
    obs: PolygonSet,
    gamma: float,
    lead: tuple[int, ...],
) -> tuple[Array, CBFInfo]:
    """:func:`certify_commands` through :mod:`secenv.control.scalar`, robot by robot."""
    rows = list(
        zip(
            *pos.T.tolist(),
            *u_nominal.T.tolist(),
            *target.T.tolist(),
            budget.tolist(),
            active.tolist(),
            strict=True,
        )
    )
    # columns: u_x, u_y, infeasible, stage, intervened, h
    done = np.array(certify_rows(rows, step, obs.edge_tuples, gamma), dtype=np.float64)
    _, _, infeasible, stage, intervened, h = done.T.reshape(6, *lead)
    info = CBFInfo(
        h=h,
        intervened=intervened.astype(bool),
        infeasible=infeasible.astype(bool),
        stage=stage.astype(np.int8),
    )
    return done[:, :2].reshape((*lead, 2)), info


def _certify_near_obstacles(
    obs: PolygonSet,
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


class DeadlineFilter:
    """The filter bound to a plan: each robot's next deadline comes from its event chain
    (the compiled plan's deadline tables, :mod:`secenv.sim.compiled`)."""

    def __init__(self, plan: Plan, gamma_obstacle: float = GAMMA_OBSTACLE) -> None:
        self.compiled = c = compile_plan(plan)
        self.step = c.step_length
        self.obstacle_set = c.obstacle_set
        self.gamma_obstacle = gamma_obstacle

    def deadlines(
        self, t: NDArray[np.int64], regroup_at: NDArray[np.int64] | None = None
    ) -> tuple[Array, Array, NDArray[np.bool_]]:
        """:meth:`secenv.sim.compiled.CompiledPlan.deadlines`."""
        return self.compiled.deadlines(t, regroup_at)

    def certify(self, state: SimState, u_nominal: Array) -> tuple[Array, CBFInfo]:
        """Filtered commands ``(B, N, 2)`` for a simulator state (positions and steps)."""
        target, budget, active = self.deadlines(state.t, state.regroup_at)
        return certify_commands(
            state.pos,
            u_nominal,
            target,
            budget,
            active,
            self.step,
            self.obstacle_set,
            self.gamma_obstacle,
        )
