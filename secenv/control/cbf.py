"""CBF safety filter (Sec. 6.5): deadline and obstacle barriers, written for the discrete step.

**What is guaranteed.** In any world of convex polygonal obstacles, a robot of a plan whose
planned segments are obstacle-free and within the speed limit, starting on its plan, meets every
verification event on its own planned position and never touches an obstacle, whatever the
nominal commands (:class:`DeadlineFilter`, barrier ``"rejoin"``, the default). The proof is the
induction below; ``tests/control/test_rejoin.py`` checks it on generated obstacle layouts and
``benchmarks/any_policy.py`` on every shipped plan and on generated worlds, with arbitrary
robots policies. A plan segment that meets an obstacle (none of the shipped plans has one) only
removes the anchors before it (``CompiledPlan.last_blocked``).

**Deadline barrier: rejoin the plan.** Let ``t_m`` be the robot's next verification event (the
regroup of a deviation), ``L = v_max dt`` and the *anchors* its planned positions ``a_s =
x_ref(s)``, ``s`` in ``(t, t_m]``. Anchor ``s`` is *valid* when the planned segments ``s -> s+1
... t_m-1 -> t_m`` are obstacle-free (following the plan from ``a_s`` then meets ``t_m``). The
robot can meet its deadline from

    W_t = { x : some valid anchor s has seg(x, a_s) obstacle-free and |x - a_s| <= L (s - t) }.

If ``x`` is in ``W_t`` through ``s``, the full straight step toward ``a_s`` lands in
``W_{t+1}`` (the same anchor, or ``a_{t+1}`` itself when ``s = t+1``, in ``W_{t+1}`` through
``t+2`` because the planned segment is clear; at ``t_m`` the robot is on its planned position,
in the next deadline's ``W`` the same way). So "able now => able after this step" holds exactly,
with straight steps, around any convex obstacles; robots start on the plan, in ``W_0``. (The
geodesic distance around the obstacles would not do: a straight step along a path that bends at
an obstacle corner cuts through the corner.) In free space ``W_t`` is the old Euclidean barrier
``|x - x_ref(t_m)| <= L (t_m - t)``.

The filter, robot by robot, picks the anchor ``a*``: ``x_ref(t_m)`` when it is in sight
(``seg(x, x_ref(t_m))`` clear) and within ``L (t_m - t)`` (the common case, identical to the
Euclidean filter in free space), else the valid anchor in sight of largest slack
``L (s - t) - |x - a_s|``. Then it solves ``min |u - u_nom|^2``, ``|u| <= 1``, the disk

    |x + L u - a*| <= L (s* - t - 1)                                                    (D)

and the lines below, in closed form (:func:`secenv.control.kernels.project`):

* **stage 0**: (D) and the obstacle lines (O) of every obstacle within a step (and the
  workspace walls within a step); the result ``x'`` is accepted only if ``seg(x', a*)`` is
  obstacle-free (one segment test, bounding boxes first). Far from every obstacle and wall this
  is the closed-form two-disk lens (:func:`secenv.control.kernels.lens`);
* **stage 1** (when stage 0 is not accepted): (D) and, for each obstacle within a step of
  ``[x, a*]``, the (O) line built around the segment ``[x, a*]`` instead of the nominal step: it
  separates the obstacle from the whole segment (they are convex and disjoint) and still lets
  the gap shrink by at most ``gamma_o`` per step. Their polytope ``P`` (with the walls) is convex
  and holds ``x`` and ``a*``; for any ``x'`` in ``P`` the triangle ``(x, x', a*)`` lies in ``P``,
  so ``seg(x, x')`` and ``seg(x', a*)`` are clear and ``x'`` is in ``W_{t+1}``. The straight step
  toward ``a*`` is feasible, so stage 1 always has a command (when the closed form misses it by
  rounding, that straight step is the command);
* **stage 2**, the documented fallback, only when ``x`` is not in ``W_t`` (a robot that started
  unable to meet its deadline, or put there by something else, e.g. the attacker's own drive or a
  deviation certified in free space that an obstacle blocks): it drops (D) and drives as close
  to ``x_ref(t_m)`` as the speed limit, (O) and the walls allow; ``info.infeasible`` flags it.

Obstacle barrier (O), per convex obstacle: a supporting line of the obstacle through its point
``p`` with unit normal ``n`` pointing away from it, and

    n . (x + L u - p) >= min((1 - gamma_o) n . (x - p), n . (x + L v - p))

with ``v`` the nominal command in stage 0 (``a* - x`` over ``L`` in stage 1). The line
separates the obstacle from the segment ``x -> x + L v`` when that is clear (so a clear nominal
command passes untouched), else it is the one at the obstacle point nearest ``x``, and the gap
may shrink by the fraction ``gamma_o`` per step. Either way the next position and the whole step
stay strictly outside the obstacle.

**The Euclidean barrier** (:func:`certify_commands`, and ``DeadlineFilter(barrier=
"euclidean")``, a research switch that restores the filter as it was): (D) as the disk around a
given target ``x_ref(t_m)`` of radius ``L (t_m - t - 1)``, with (O) around the nominal step, then
around the direct drive, then the fallback. It proves the deadline only in free space: with an
obstacle between the robot and its target, arbitrary commands push it to states where (D) and
(O) are infeasible and the fallback misses the check. It stays the filter for a given target
disk (the attackers' chain and check filters).

Both filters are one compiled loop for every batch size (:mod:`secenv.control.kernels`). The
output is never NaN and never the raw nominal command when a barrier binds. The test references
are in ``tests/reference/cbf.py``: a vectorized numpy filter (Euclidean) and the same
QPs, stage by stage, through cvxpy.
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
    """The Euclidean filter (module docstring): commands ``(..., 2)`` for positions ``pos``.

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


@functools.cache
def _plan_kernel() -> tuple[Callable[..., tuple], Callable[..., Array]]:
    from secenv.control.kernels import boxes_of, certify_plan

    return certify_plan, boxes_of


def certify_rejoin(
    pos: Array,
    u_nominal: Array,
    t: NDArray[np.int64],
    regroup_at: NDArray[np.int64] | None,
    next_event: NDArray[np.int64],
    reference: Array,
    last_blocked: NDArray[np.int64],
    step: float,
    obstacles: Sequence[ConvexPolygon] | PolygonSet,
    bounds: Array | None = None,
    gamma_obstacle: float = GAMMA_OBSTACLE,
) -> tuple[Array, CBFInfo]:
    """The rejoin-the-plan filter (module docstring) for ``B x N`` robots.

    ``pos``, ``u_nominal`` ``(B, N, 2)``; ``t`` ``(B,)``; ``regroup_at`` ``(B, N)`` (``>= 0``:
    that step is the robot's deadline; ``None``: nobody deviates); ``next_event`` ``(T+1, N)``
    each robot's first event after each step (-1: none); ``reference`` ``(N, T+1, 2)`` the
    planned positions; ``last_blocked`` ``(N, T+1)`` (:attr:`CompiledPlan.last_blocked`);
    ``bounds`` ``(2, 2)`` the workspace (``None``: unbounded).
    """
    kernel, boxes_of = _plan_kernel()
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    obs = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    boxes = boxes_of(obs.edges, obs.counts)
    return _run_plan_kernel(
        kernel,
        pos,
        u_nominal,
        t,
        regroup_at,
        next_event,
        reference,
        last_blocked,
        step,
        obs,
        boxes,
        bounds,
        gamma_obstacle,
    )


def _run_plan_kernel(
    kernel,
    pos,
    u_nominal,
    t,
    regroup_at,
    next_event,
    reference,
    last_blocked,
    step,
    obs,
    boxes,
    bounds,
    gamma,
) -> tuple[Array, CBFInfo]:
    b, n = pos.shape[:2]
    if regroup_at is None:
        regroup_at = np.full((b, n), -1, dtype=np.int64)
    u, infeasible, stage, intervened, h = kernel(
        pos,
        np.ascontiguousarray(u_nominal, dtype=np.float64),
        np.ascontiguousarray(t, dtype=np.int64),
        np.ascontiguousarray(regroup_at, dtype=np.int64),
        next_event,
        reference,
        last_blocked,
        float(step),
        obs.edges,
        obs.counts,
        boxes,
        _UNBOUNDED if bounds is None else np.asarray(bounds, dtype=np.float64),
        float(gamma),
    )
    return u, CBFInfo(h=h, intervened=intervened, infeasible=infeasible, stage=stage)


_UNBOUNDED = np.array([[-np.inf, -np.inf], [np.inf, np.inf]])
#: the deadline barriers of :class:`DeadlineFilter` (module docstring)
BARRIERS = ("rejoin", "euclidean")


class DeadlineFilter:
    """The filter bound to a plan: each robot's next deadline comes from its event chain
    (the compiled plan's tables, :mod:`secenv.sim.compiled`), its anchors from its planned
    positions. ``barrier``: ``"rejoin"`` (default, sound around obstacles) or ``"euclidean"``
    (the straight-line barrier, sound in free space only: a research switch)."""

    def __init__(
        self, plan: Plan, gamma_obstacle: float = GAMMA_OBSTACLE, barrier: str = "rejoin"
    ) -> None:
        if barrier not in BARRIERS:
            raise ValueError(f"barrier must be one of {BARRIERS}, got {barrier!r}")
        self.compiled = c = compile_plan(plan)
        self.step = c.step_length
        self.obstacle_set = c.obstacle_set
        self.gamma_obstacle = gamma_obstacle
        self.barrier = barrier
        self._kernel, boxes_of = _plan_kernel()
        self._boxes = boxes_of(c.obstacle_set.edges, c.obstacle_set.counts)
        self._reference = np.ascontiguousarray(c.reference)
        self._next_event = np.ascontiguousarray(c.next_event_by_t)

    def deadlines(
        self, t: NDArray[np.int64], regroup_at: NDArray[np.int64] | None = None
    ) -> tuple[Array, Array, NDArray[np.bool_]]:
        """:meth:`secenv.sim.compiled.CompiledPlan.deadlines`."""
        return self.compiled.deadlines(t, regroup_at)

    def own_deadlines(self, state: SimState) -> NDArray[np.int64]:
        """``(B, N)``: the deadline step that replaces a robot's next planned event, -1 for
        none. A robot away on a deviation: its regroup. Its verifier: the regroup too, when
        it comes before the verifier's own next event (the regroup check needs both robots
        at their planned positions then; the environment grants a deviation only with its
        verifier on its plan, so the verifier starts in ``W_t`` for that deadline)."""
        away = state.regroup_at >= 0
        if not np.count_nonzero(away):
            return state.regroup_at
        out = state.regroup_at.copy()
        for b, i in zip(*np.nonzero(away), strict=True):
            v, t_r = int(state.regroup_with[b, i]), int(state.regroup_at[b, i])
            own = int(self._next_event[state.t[b], v])
            if out[b, v] >= 0:
                out[b, v] = min(int(out[b, v]), t_r)
            elif own < 0 or t_r < own:
                out[b, v] = t_r
        return out

    def certify(self, state: SimState, u_nominal: Array) -> tuple[Array, CBFInfo]:
        """Filtered commands ``(B, N, 2)`` for a simulator state (positions and steps)."""
        if self.barrier == "rejoin":
            c = self.compiled
            return _run_plan_kernel(
                self._kernel,
                np.ascontiguousarray(state.pos, dtype=np.float64),
                u_nominal,
                state.t,
                self.own_deadlines(state),
                self._next_event,
                self._reference,
                c.last_blocked,
                self.step,
                self.obstacle_set,
                self._boxes,
                c.bounds,
                self.gamma_obstacle,
            )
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
