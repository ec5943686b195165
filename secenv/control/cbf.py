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
(:mod:`secenv.control.qp2d`), robot by robot in one compiled loop for every batch size
(:mod:`secenv.control.kernels`). Infeasible (an obstacle
stands between the robot and a deadline it can no longer meet around it): the documented
fallback drops (D) and drives as close to the deadline target as the speed limit and (O) allow;
``info.infeasible`` flags it. The output is never NaN and never the raw nominal command when a
barrier binds. The test references, in ``tests/reference/cbf.py``, are the former vectorized
numpy filter and the same QP through cvxpy.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.polygon import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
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


@functools.cache
def _kernel() -> Callable[..., tuple]:
    """The compiled filter, imported on first use (numba is a heavy import)."""
    from secenv.control.kernels import certify

    return certify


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
    intersection of two disks in closed form; only the others build the (O) lines and go
    through the general QP (:func:`secenv.control.qp2d.project`). One compiled loop does
    every robot (:func:`secenv.control.kernels.certify`), whatever the batch size.
    """
    pos = np.asarray(pos, dtype=np.float64)
    lead = pos.shape[:-1]
    obs = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    u, infeasible, stage, intervened, h = _kernel()(
        pos.reshape(-1, 2),
        np.asarray(u_nominal, dtype=np.float64).reshape(-1, 2),
        np.asarray(target, dtype=np.float64).reshape(-1, 2),
        np.asarray(budget, dtype=np.float64).reshape(-1),
        np.asarray(active, dtype=np.bool_).reshape(-1),
        float(step),
        obs.edges,
        obs.counts,
        float(gamma_obstacle),
    )
    info = CBFInfo(
        h=h.reshape(lead),
        intervened=intervened.reshape(lead),
        infeasible=infeasible.reshape(lead),
        stage=stage.reshape(lead),
    )
    return u.reshape((*lead, 2)), info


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
