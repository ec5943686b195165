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
(:mod:`secenv.control.qp2d`), vectorized over robots and batch entries. Infeasible (an obstacle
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

from secenv.control.qp2d import project, project_lens
from secenv.geometry.polygon import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
from secenv.plan import Plan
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
_FREE_ROW = (np.array([1.0, 0.0]), 10.0)


def _segment_polygon_gap(start: Array, end: Array, obstacles: PolygonSet) -> tuple[Array, Array]:
    """Closest pair ``(q on the segment, p on the polygon)``, each ``(R, P, 2)``, for segments
    ``(R, 2)`` missing the polygons: an end point against the polygon, or a polygon vertex
    against the segment."""
    d = end - start
    dd = np.maximum(np.sum(d * d, axis=-1), 1e-300)[:, None]
    verts = obstacles.starts  # (P m, 2): every vertex starts an edge
    s = np.clip(np.sum((verts - start[:, None]) * d[:, None], axis=-1) / dd, 0.0, 1.0)
    q_vert = start[:, None] + s[..., None] * d[:, None]  # (R, P m, 2)
    g = q_vert - verts
    shape = (len(start), len(obstacles), obstacles.width)
    k = np.argmin(np.sum(g * g, axis=-1).reshape(shape), axis=-1)[..., None, None]
    q_vert = np.take_along_axis(q_vert.reshape(*shape, 2), k, axis=-2)[..., 0, :]
    v = np.take_along_axis(verts.reshape(1, *shape[1:], 2), k, axis=-2)[..., 0, :]
    q = np.stack(
        [np.broadcast_to(start[:, None], v.shape), np.broadcast_to(end[:, None], v.shape), q_vert],
        -2,
    )
    p = np.stack([obstacles.closest_points(start), obstacles.closest_points(end), v], -2)
    g = q - p
    best = np.argmin(np.sum(g * g, axis=-1), axis=-1)[..., None, None]  # first on ties
    return np.take_along_axis(q, best, axis=-2)[..., 0, :], np.take_along_axis(p, best, axis=-2)[
        ..., 0, :
    ]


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
    Robots farther than one step from an obstacle get a row that never binds. All obstacles
    are handled at once through their :class:`PolygonSet` tables.
    """
    obs = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    r, k = len(pos), len(obs)
    if not k:
        return np.zeros((r, 0, 2)), np.zeros((r, 0))
    shape = (r, k, obs.width)
    violation = (pos @ obs.normals_t - obs.offsets).reshape(shape)
    # the largest half-space violation is a lower bound of the distance
    near = violation.max(axis=-1) <= step + 1e-9  # (R, K)
    end = pos + step * u_ref
    hit, _ = obs.segment_hits(pos, end)
    q, p_gap = _segment_polygon_gap(pos, end, obs)
    x = pos[:, None]
    p_near = obs.closest_points(pos)
    hit2 = hit[..., None]
    p = np.where(hit2, p_near, p_gap)
    rel = np.where(hit2, x - p_near, q - p_gap)
    gap = np.sqrt(np.sum(rel * rel, axis=-1))
    normals = obs.normals_t.T.reshape(1, k, obs.width, 2)
    touching = np.argmax(violation, axis=-1)[..., None, None]
    edge = np.take_along_axis(normals, touching, axis=-2)[..., 0, :]  # (R, K, 2)
    n = np.where((gap > 1e-12)[..., None], rel / np.maximum(gap, 1e-300)[..., None], edge)
    now = np.sum(n * (x - p), axis=-1)  # robot's distance to the line
    rhs = (1.0 - gamma) * now
    rhs = np.where(hit, rhs, np.minimum(rhs, np.sum(n * (end[:, None] - p), axis=-1)))
    a = np.where(near[..., None], -n, _FREE_ROW[0])
    b = np.where(near, (now - rhs) / step, _FREE_ROW[1])
    return a, b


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
    the others build the (O) lines and go through the general :func:`project`.
    """
    lead = pos.shape[:-1]
    pos, target = pos.reshape(-1, 2), target.reshape(-1, 2)
    budget, active = np.reshape(budget, -1), np.reshape(active, -1)
    u_nominal = np.reshape(u_nominal, (-1, 2))
    norm = np.sqrt(np.sum(u_nominal * u_nominal, axis=-1))
    u0 = u_nominal / np.maximum(norm, 1.0)[:, None]
    want = (target - pos) / step
    # (D) in u-space: |u - want| <= budget / step; inactive robots get a redundant disk
    d_centre = np.where(active[:, None], want, 0.0)
    d_radius = np.where(active, np.maximum(budget, 0.0) / step, 2.0)
    u, ok = project_lens(u0, d_centre, d_radius)
    stage = np.zeros(len(u0), dtype=np.int8)
    obstacle_set = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    near = np.zeros(len(u0), dtype=bool)
    if len(obstacle_set):
        # the largest half-space violation is a lower bound of the distance
        near = np.any(obstacle_set.depth(pos) <= step + 1e-9, axis=-1)
        rows = np.flatnonzero(near)
        if rows.size:
            u[rows], ok[rows], stage[rows] = _certify_near_obstacles(
                pos[rows],
                u0[rows],
                want[rows],
                d_centre[rows],
                d_radius[rows],
                step,
                obstacle_set,
                gamma_obstacle,
            )
    far_bad = np.flatnonzero(~ok & ~near)
    if far_bad.size:  # fallback: as close to the deadline target as the speed limit allows
        w = want[far_bad]
        u[far_bad] = w / np.maximum(np.sqrt(np.sum(w * w, axis=-1)), 1.0)[:, None]
        stage[far_bad] = 2
    gap = pos - target
    h = np.where(active, budget + step - np.sqrt(np.sum(gap * gap, axis=-1)), np.inf)
    change = u - u0
    intervened = np.sum(change * change, axis=-1) > 1e-18
    info = CBFInfo(
        h=h.reshape(lead),
        intervened=intervened.reshape(lead),
        infeasible=~ok.reshape(lead),
        stage=stage.reshape(lead),
    )
    return u.reshape((*lead, 2)), info


def _certify_near_obstacles(
    pos: Array,
    u0: Array,
    want: Array,
    d_centre: Array,
    d_radius: Array,
    step: float,
    obstacles: PolygonSet,
    gamma_obstacle: float,
) -> tuple[Array, NDArray[np.bool_], NDArray[np.int8]]:
    """The filter for robots within a step of an obstacle: (O) lines and the general QP.

    Stage 0: lines around the nominal step; stage 1 (if that leaves no command): lines around
    the direct drive to the deadline target; stage 2: the fallback without (D).
    """
    centres = np.stack([np.zeros_like(u0), d_centre], axis=-2)
    radii = np.stack([np.ones(len(u0)), d_radius], axis=-1)
    a, b = _obstacle_planes(pos, u0, obstacles, step, gamma_obstacle)
    u, ok = project(u0, centres, radii, a, b)  # rows already satisfied return at once
    stage = np.zeros(len(u0), dtype=np.int8)
    bad = np.flatnonzero(~ok)
    if bad.size:  # lines that admit driving straight at the deadline target instead
        w = want[bad]
        u_direct = w / np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1.0)
        a2, b2 = _obstacle_planes(pos[bad], u_direct, obstacles, step, gamma_obstacle)
        u2, ok2 = project(u0[bad], centres[bad], radii[bad], a2, b2)
        u[bad] = u2
        worse = np.flatnonzero(~ok2)
        if worse.size:  # fallback: as close to the deadline target as speed and (O) allow
            rows = bad[worse]
            u[rows], _ = project(w[worse], centres[rows, :1], radii[rows, :1], a2[worse], b2[worse])
        stage[bad] = np.where(ok2, 1, 2)
        ok[bad] = ok2
    return u, ok, stage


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
    """The filter bound to a plan: each robot's next deadline comes from its event chain."""

    def __init__(self, plan: Plan, gamma_obstacle: float = GAMMA_OBSTACLE) -> None:
        sc = plan.scenario
        self.step = sc.step_length
        self.obstacles = sc.obstacle_polygons()
        self.obstacle_set = PolygonSet(self.obstacles)
        self.gamma_obstacle = gamma_obstacle
        self.reference = np.stack([plan.positions(r) for r in plan.robot_ids])  # (N, T+1, 2)
        T = sc.horizon
        nxt = np.full((len(plan.robots), T + 1), -1, dtype=np.int64)
        for i, r in enumerate(plan.robots):
            times = sorted({e.t for e in r.events})
            for t in range(T + 1):
                later = [tm for tm in times if tm > t]
                nxt[i, t] = later[0] if later else -1
        #: ``next_event[i, t]``: robot i's first event after step t (-1: none)
        self.next_event = nxt

    def deadlines(
        self, t: NDArray[np.int64], regroup_at: NDArray[np.int64] | None = None
    ) -> tuple[Array, Array, NDArray[np.bool_]]:
        """Targets ``(B, N, 2)``, budgets after the step ``(B, N)`` and activity ``(B, N)``.

        ``regroup_at`` ``(B, N)``: a robot deviating for an online task (``>= 0``) has its
        regroup as the deadline instead of its next planned event (Sec. 6.5: the online task's
        deadline is the regroup on the reference).
        """
        tm = self.next_event[:, t].T  # (B, N)
        if regroup_at is not None:
            tm = np.where(regroup_at >= 0, regroup_at, tm)
        active = tm >= 0
        idx = np.where(active, tm, 0)
        n = np.arange(self.reference.shape[0])[None, :]
        target = self.reference[n, idx]
        budget = self.step * (tm - t[:, None] - 1)
        return target, budget, active

    def certify(self, state: SimState, u_nominal: Array) -> tuple[Array, CBFInfo]:
        """Filtered commands ``(B, N, 2)`` for a simulator state (positions and steps)."""
        target, budget, active = self.deadlines(state.t, state.regroup_at)
        return certify_commands(
            state.pos,
            np.asarray(u_nominal, dtype=np.float64),
            target,
            budget,
            active,
            self.step,
            self.obstacle_set,
            self.gamma_obstacle,
        )
