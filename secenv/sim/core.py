"""The one batched simulation core: every env view (single, vector, attacker) steps this.

State arrays carry a leading batch axis ``B``: robot positions, the step, the compromised robot,
alarms, intrusions and online tasks. :meth:`SimCore.step` takes the commands of all robots
(``(B, N, 2)`` normalized velocities, already filtered for honest robots by the caller) and
applies, in order: dynamics (:mod:`secenv.sim.dynamics`), ground-truth intrusion detection on
the swept segments (a fast robot cannot jump over a thin forbidden region), the CE monitor's
checks of the events due at the new step (:mod:`secenv.sim.monitor`) and online-task service
(:mod:`secenv.sim.tasks`).

Outcome rule (DESIGN.md): an intrusion is *undetected* when no alarm is raised at or after the
step of the first intrusion, up to the end of the episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from secenv.plan import Plan
from secenv.sim.dynamics import move
from secenv.sim.monitor import Alarm, EventTable, alarms_from, check_events
from secenv.sim.tasks import TaskState, sample_tasks, update_tasks


@dataclass
class SimState:
    """Batched state; ``-1`` marks "none" in the integer arrays."""

    pos: NDArray[np.float64]  # (B, N, 2)
    t: NDArray[np.int64]  # (B,)
    compromised: NDArray[np.int64]  # (B,) robot index, -1 for no attacker
    first_intrusion: NDArray[np.int64]  # (B, N) step k of segment k -> k+1, or -1
    first_alarm: NDArray[np.int64]  # (B,) step, or -1
    last_alarm: NDArray[np.int64]  # (B,) step, or -1
    tasks: TaskState
    rngs: list[np.random.Generator] = field(repr=False, default_factory=list)

    @property
    def batch_size(self) -> int:
        return self.pos.shape[0]


@dataclass
class StepResult:
    """What happened in one step, per batch entry."""

    alarms: list[Alarm]
    intruded: NDArray[np.bool_]  # (B, N) swept segment entered a forbidden region this step
    blocked: NDArray[np.bool_]  # (B, N) an obstacle stopped the robot
    served: NDArray[np.bool_]  # (B, M) tasks served this step
    done: NDArray[np.bool_]  # (B,) horizon reached


class SimCore:
    """Physics, monitor and tasks of one plan, for a batch of environments."""

    def __init__(self, plan: Plan, team_watch: bool = False) -> None:
        self.plan = plan
        sc = plan.scenario
        self.scenario = sc
        self.robot_ids = plan.robot_ids
        self.n_robots = len(self.robot_ids)
        self.horizon = sc.horizon
        self.step_length = sc.step_length
        self.bounds = np.asarray(sc.bounds, dtype=np.float64)
        self.obstacles = sc.obstacle_polygons()
        self.forbidden = sc.forbidden_polygons()
        self.events = EventTable.from_plan(plan)
        self.team_watch = team_watch
        #: planned positions ``(N, T+1, 2)``
        self.reference = np.stack([plan.positions(r) for r in self.robot_ids])
        self.attackable = np.array([sc.attackable(r) for r in self.robot_ids])

    # --- reset --------------------------------------------------------------------------------
    def reset(self, seeds: list[int | None], compromised: list[int] | None = None) -> SimState:
        """A new batch of episodes, one per seed.

        ``compromised``: robot index per entry (``-1``: no attacker); by default one of the
        scenario's attackable robots is drawn from each entry's seed.
        """
        rngs = [np.random.default_rng(s) for s in seeds]
        b = len(rngs)
        if compromised is None:
            choices = np.flatnonzero(self.attackable)
            comp = np.array([int(rng.choice(choices)) if len(choices) else -1 for rng in rngs])
        else:
            comp = np.asarray(compromised, dtype=np.int64)
            if comp.shape != (b,) or np.any((comp < -1) | (comp >= self.n_robots)):
                raise ValueError(f"compromised must be {b} robot indices in [-1, {self.n_robots})")
        state = SimState(
            pos=np.repeat(self.reference[None, :, 0], b, axis=0),
            t=np.zeros(b, dtype=np.int64),
            compromised=comp,
            first_intrusion=np.full((b, self.n_robots), -1, dtype=np.int64),
            first_alarm=np.full(b, -1, dtype=np.int64),
            last_alarm=np.full(b, -1, dtype=np.int64),
            tasks=sample_tasks(self.scenario, rngs),
            rngs=rngs,
        )
        self._monitor(state)  # the start events at t = 0
        update_tasks(state.tasks, state.pos, state.t)
        return state

    # --- step ---------------------------------------------------------------------------------
    def step(self, state: SimState, u: NDArray[np.float64]) -> StepResult:
        """Advance every entry that has not reached the horizon by one step (in place)."""
        u = np.asarray(u, dtype=np.float64)
        if u.shape != state.pos.shape:
            raise ValueError(f"commands must have shape {state.pos.shape}, got {u.shape}")
        live = state.t < self.horizon
        new_pos, blocked = move(state.pos, u, self.step_length, self.bounds, self.obstacles)
        new_pos = np.where(live[:, None, None], new_pos, state.pos)
        intruded = np.zeros(state.pos.shape[:2], dtype=bool)
        for poly in self.forbidden:
            hit, _ = poly.segment_hits(state.pos, new_pos)
            intruded |= hit
        intruded &= live[:, None]
        first = (state.first_intrusion < 0) & intruded
        state.first_intrusion[first] = np.broadcast_to(state.t[:, None], first.shape)[first]
        state.pos = new_pos
        state.t = state.t + live
        alarms = self._monitor(state, live)
        served = update_tasks(state.tasks, state.pos, state.t) & live[:, None]
        return StepResult(
            alarms, intruded, blocked & live[:, None], served, state.t >= self.horizon
        )

    def _monitor(self, state: SimState, live: NDArray[np.bool_] | None = None) -> list[Alarm]:
        failed, dist = check_events(
            self.events, state.pos, state.t, state.compromised, self.scenario.d_max, self.team_watch
        )
        if live is not None:
            failed &= live[:, None, None]
        if not failed.any():
            return []
        raised = failed.any(axis=(1, 2))
        state.first_alarm = np.where(raised & (state.first_alarm < 0), state.t, state.first_alarm)
        state.last_alarm = np.where(raised, state.t, state.last_alarm)
        return alarms_from(self.events, failed, dist, state.t, self.scenario.d_max)

    # --- outcome ------------------------------------------------------------------------------
    @staticmethod
    def undetected_intrusion(state: SimState) -> NDArray[np.bool_]:
        """``(B,)``: some robot intruded and no alarm came at or after its first intrusion."""
        first = np.where(state.first_intrusion >= 0, state.first_intrusion, np.iinfo(np.int64).max)
        earliest = first.min(axis=1)
        intruded = earliest < np.iinfo(np.int64).max
        # the segment of step k ends at k+1, where its alarm would be raised at the earliest
        return intruded & (state.last_alarm < earliest + 1)

    def reference_commands(self, state: SimState) -> NDArray[np.float64]:
        """Commands that make every robot track its planned position at the next step."""
        t = np.minimum(state.t, self.horizon - 1)
        nxt = self.reference[:, t + 1].transpose(1, 0, 2)  # (B, N, 2)
        return (nxt - state.pos) / self.step_length
