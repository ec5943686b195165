"""Security checkpoints on a reference trajectory (thesis Sec. 5.4.1).

A *checkpoint* is a step at which a sub-team's reference robot must be co-observed. Between two
consecutive checkpoints the reachability region must stay clear of every forbidden region, with
the attacker's slack from the sensing radius (:mod:`secenv.security`): the window from
``(q1, t1)`` to ``(q2, t2)`` is safe when

    min_{p in F} dist(p, B(q1, r1)) + dist(p, B(q2, r2)) - v_max dt (t2 - t1) > margin

for every forbidden polygon ``F``. The disks are the checks' (:func:`check_disks`): the exact start
at ``t = 0``, the goal base's disk at ``t = T``, ``B(q(t), d_max)`` in between (a co-observer
riding the trajectory accepts the robot within ``d_max``).

Safety is monotone along one trajectory: a sub-window of a safe window is safe (from any point of
an inner disk the robot can shadow the trajectory to the outer disk in time), so the heuristic of
Sec. 5.4.1 can search for the *first* unsafe end instead of testing every candidate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.errors import SolverError
from secenv.scenario import Scenario
from secenv.security import region_margins

#: Default safety margin (metres of path) a window must keep; absorbs solver round-off.
MARGIN = 1e-3


class CheckpointError(SolverError, ValueError):
    """No checkpoint spacing can secure a trajectory (it passes too close to a region)."""


def check_disks(
    scenario: Scenario, team: int, trajectory: NDArray[np.float64], t: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Verification disks ``(centres (n, 2), radii (n,))`` of checks at steps ``t`` on a team's
    trajectory: the exact start at ``t = 0``, the goal base's disk at ``t = T``, and a
    co-observation (``d_max`` around the planned point) in between.
    """
    t = np.atleast_1d(np.asarray(t, dtype=np.int64))
    spec = scenario.teams[team - 1]
    c = np.array(trajectory[t], dtype=np.float64)
    r = np.full(t.shape, scenario.d_max, dtype=np.float64)
    c[t == 0] = spec.start
    r[t == 0] = 0.0
    c[t == scenario.horizon] = spec.goal
    r[t == scenario.horizon] = scenario.goal_radius
    return c, r


def window_margin(
    scenario: Scenario,
    c1: ArrayLike,
    r1: ArrayLike,
    c2: ArrayLike,
    r2: ArrayLike,
    steps: ArrayLike,
) -> NDArray[np.float64]:
    """Stage-1 margin (metres of path) of windows between disks ``B(c1, r1)`` and ``B(c2, r2)``
    ``steps`` apart, against every forbidden region; ``+inf`` without regions. Vectorized.
    """
    c1 = np.atleast_2d(np.asarray(c1, dtype=np.float64))
    c2 = np.atleast_2d(np.asarray(c2, dtype=np.float64))
    r1, r2, steps = (np.atleast_1d(np.asarray(x, dtype=np.float64)) for x in (r1, r2, steps))
    n = max(len(c1), len(c2), len(r1), len(r2), len(steps))
    m, _, _ = region_margins(
        scenario.forbidden_polygons(),
        np.broadcast_to(c1, (n, 2)),
        np.broadcast_to(r1, (n,)),
        np.broadcast_to(c2, (n, 2)),
        np.broadcast_to(r2, (n,)),
        scenario.step_length * np.broadcast_to(steps, (n,)),
    )
    return m


def _trajectory_margin(
    scenario: Scenario, team: int, traj: NDArray[np.float64], t1: ArrayLike, t2: ArrayLike
) -> NDArray[np.float64]:
    t1, t2 = np.broadcast_arrays(np.atleast_1d(t1), np.atleast_1d(t2))
    c1, r1 = check_disks(scenario, team, traj, t1)
    c2, r2 = check_disks(scenario, team, traj, t2)
    return window_margin(scenario, c1, r1, c2, r2, t2 - t1)


def _first_unsafe_end(
    scenario: Scenario, team: int, traj: NDArray[np.float64], t0: int, hi: int, margin: float
) -> int:
    """Largest ``t1`` in ``(t0, hi]`` with every window ``(t0, t)``, ``t <= t1``, safe."""
    ts = np.arange(t0 + 1, hi + 1)
    ok = _trajectory_margin(scenario, team, traj, t0, ts) > margin
    bad = np.flatnonzero(~ok)
    return int(ts[-1] if bad.size == 0 else ts[bad[0]] - 1)


def _last_unsafe_start(
    scenario: Scenario, team: int, traj: NDArray[np.float64], lo: int, t2: int, margin: float
) -> int:
    """Smallest ``t3`` in ``[lo, t2)`` with every window ``(t, t2)``, ``t >= t3``, safe."""
    ts = np.arange(t2 - 1, lo - 1, -1)
    ok = _trajectory_margin(scenario, team, traj, ts, t2) > margin
    bad = np.flatnonzero(~ok)
    return int(ts[-1] if bad.size == 0 else ts[bad[0]] + 1)


def place_checkpoints(
    scenario: Scenario, team: int, trajectory: ArrayLike, margin: float = MARGIN
) -> NDArray[np.int64]:
    """Checkpoint steps of one reference trajectory (Sec. 5.4.1), sorted, start and end included.

    Forward from ``t0`` the latest ``t1`` whose window from ``t0`` is safe, backward from ``t2``
    the earliest ``t3`` whose window to ``t2`` is safe; then ``t0 = t1``, ``t2 = t3`` and again,
    until the window ``(t0, t2)`` is safe itself. One change from the thesis: when the two
    searches meet or cross (``t3 <= t1``), only ``t1`` is added, since ``(t1, t2)`` lies inside
    the safe ``(t3, t2)``; the thesis adds both, which costs a checkpoint and changes no
    window's safety.

    Raises :class:`CheckpointError` when even one step from some waypoint is unsafe (the
    trajectory passes within ``d_max + v_max dt`` of a region): no checkpoints can fix that.
    """
    traj = np.asarray(trajectory, dtype=np.float64)
    T = scenario.horizon
    if traj.shape != (T + 1, 2):
        raise ValueError(f"trajectory must have shape {(T + 1, 2)}, got {traj.shape}")
    lo_steps = _trajectory_margin(scenario, team, traj, np.arange(T), np.arange(1, T + 1))
    bad = np.flatnonzero(lo_steps <= margin)
    if bad.size:
        t = int(bad[0])
        raise CheckpointError(
            f"the window of the single step {t}->{t + 1} already reaches a forbidden region "
            f"(margin {lo_steps[t]:.3g} m): the trajectory runs too close to it to be secured "
            "by checkpoints"
        )
    front, back = [0], [T]
    t0, t2 = 0, T
    while t0 < t2 and _trajectory_margin(scenario, team, traj, t0, t2)[0] <= margin:
        t1 = _first_unsafe_end(scenario, team, traj, t0, t2, margin)
        t3 = _last_unsafe_start(scenario, team, traj, t0, t2, margin)
        if t3 <= t1:
            front.append(t1)
            break
        front.append(t1)
        back.append(t3)
        t0, t2 = t1, t3
    return np.array(sorted(set(front + back)), dtype=np.int64)
