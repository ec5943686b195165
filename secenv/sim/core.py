"""The one batched simulation core: every env view (single, vector, attacker) steps this.

State arrays carry a leading batch axis ``B``: robot positions, the step, the compromised robot,
alarms, intrusions and online tasks. :meth:`SimCore.step` takes the commands of all robots
(``(B, N, 2)`` normalized velocities, already filtered for honest robots by the caller) and
applies, in order: dynamics (:mod:`secenv.sim.dynamics`), ground-truth intrusion detection on
the swept segments (a fast robot cannot jump over a thin forbidden region), the CE monitor's
checks of the events due at the new step (:mod:`secenv.sim.monitor`) and online-task service
(:mod:`secenv.sim.tasks`).

Outcome rule (DESIGN.md): an intrusion of the compromised robot is *undetected* when no alarm
names that robot at any step of the episode: an alarm before the intrusion detects the attack as
surely as one after it (:meth:`SimCore.outcome`, the one definition every metric, reward and
report reads).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from secenv.plan import Plan, accepted
from secenv.runtime import Deviation, DeviationTable, Escort, escort_problems
from secenv.scenario import PoissonTasks
from secenv.sim.compiled import compile_plan
from secenv.sim.dynamics import move
from secenv.sim.monitor import Alarm, Failures, check_events
from secenv.sim.seeding import normalize_seeds, seed_uniform
from secenv.sim.tasks import TaskState, sample_tasks, update_tasks

#: How far (m) an escort track's first position may lie from its robot's known position (the
#: certificate's disks are centred on the tracks; a defender passes the position itself).
START_TOL = 1e-9


@dataclass
class SimState:
    """Batched state; ``-1`` marks "none" in the integer arrays."""

    pos: NDArray[np.float64]  # (B, N, 2)
    t: NDArray[np.int64]  # (B,)
    compromised: NDArray[np.int64]  # (B,) robot index, -1 for no attacker
    #: (B,) the attacker has driven its robot: from then on it reports its plan, not where it
    #: is (set by the environment; before that the robot is honest and reports the truth)
    engaged: NDArray[np.bool_]
    first_intrusion: NDArray[np.int64]  # (B, N) step k of segment k -> k+1, or -1
    first_alarm: NDArray[np.int64]  # (B,) step of the first alarm on any robot, or -1
    last_alarm: NDArray[np.int64]  # (B,) step, or -1
    #: step of the first alarm naming each robot, or -1 (who was caught, and when)
    robot_first_alarm: NDArray[np.int64]  # (B, N)
    tasks: TaskState
    #: deviations for online tasks (Sec. 6.3): departure step, regroup step and the team-mate
    #: who checks the regroup, per robot; -1 when the robot is on its plan
    depart_at: NDArray[np.int64]  # (B, N)
    regroup_at: NDArray[np.int64]  # (B, N)
    regroup_with: NDArray[np.int64]  # (B, N)
    #: the partner of a robot away on an escort pair (:meth:`SimCore.escort`), else -1: the
    #: two check each other at every step of the excursion
    escort_with: NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    #: per entry, every deviation granted in the episode (the realized chains' changes)
    deviations: list[list[Deviation]] = field(default_factory=list)
    #: per entry, the escort pairs granted in the episode, with their certified tracks (the
    #: environment drives the members on them: :meth:`SimCore.escort_commands`)
    escorts: list[list[Escort]] = field(default_factory=list)
    #: failed departure checks of this step, reported with the step's alarms
    pending: list[Alarm] = field(default_factory=list)

    @property
    def batch_size(self) -> int:
        return self.pos.shape[0]


class Outcome(NamedTuple):
    """An episode's attack outcome so far, per batch entry ``(B,)`` (:meth:`SimCore.outcome`).

    ``intruded``: the compromised robot entered a forbidden region; ``alarmed``: an alarm named
    the compromised robot; ``undetected``: intruded and never alarmed (the attacker's success);
    ``detected_before``: intruded, and first alarmed at or before the step its intruding
    segment began; ``detected_after``: intruded and first alarmed later (at the step the
    segment ended, or after); ``first_alarm``: the step of the first alarm on the compromised
    robot (-1: none); ``first_intrusion``: the step ``k`` of its first intruding segment
    ``k -> k+1`` (-1: none); ``attempted``: the attacker drove its robot (``engaged``);
    ``detected``: it did, and an alarm named the robot (an alarm on a robot the attacker never
    drove is a false alarm, not a detection); ``false_alarm``: an alarm named a robot the
    attacker did not drive (an honest one, or the compromised one while the attacker never
    drove it: with a secured plan and certified changes, never).

    ``detected_before`` and ``detected_after`` split the detected episodes that intruded (a
    detection needs an attempt: an intrusion alarmed while the attacker never drove its robot
    is neither, it is a false alarm on a planning failure).
    """

    intruded: NDArray[np.bool_]
    alarmed: NDArray[np.bool_]
    undetected: NDArray[np.bool_]
    detected_before: NDArray[np.bool_]
    detected_after: NDArray[np.bool_]
    first_alarm: NDArray[np.int64]
    first_intrusion: NDArray[np.int64]
    attempted: NDArray[np.bool_]
    detected: NDArray[np.bool_]
    false_alarm: NDArray[np.bool_]


@dataclass
class StepResult:
    """What happened in one step, per batch entry."""

    failures: Failures  # failed planned checks (and team checks), as arrays
    regroup_alarms: list[Alarm]  # failed departure and regroup checks of deviations (Sec. 6.3)
    intruded: NDArray[np.bool_]  # (B, N) swept segment entered a forbidden region this step
    blocked: NDArray[np.bool_]  # (B, N) an obstacle stopped the robot
    served: NDArray[np.bool_]  # (B, M) tasks served this step
    done: NDArray[np.bool_]  # (B,) horizon reached

    @cached_property
    def alarms(self) -> list[Alarm]:
        """Every alarm of the step, readable (made on first access)."""
        return self.failures.alarms() + self.regroup_alarms

    def alarm_counts(self, n_robots: int) -> NDArray[np.float64]:
        """``(B, N)``: how many alarms name each robot."""
        counts = np.zeros((len(self.done), n_robots))
        np.add.at(counts, (self.failures.batch, self.failures.robot), 1.0)
        for a in self.regroup_alarms:
            counts[a.batch, self.failures.table.robots.index(a.robot)] += 1.0
        return counts


class SimCore:
    """Physics, monitor and tasks of one plan, for a batch of environments."""

    def __init__(
        self,
        plan: Plan,
        team_watch: bool = False,
        departure_window: bool = True,
        deviation_certificate: bool = True,
    ) -> None:
        self.plan = plan
        #: research switches of :class:`~secenv.runtime.DeviationTable` (window (a) tested;
        #: any window tested)
        self.departure_window = departure_window
        self.deviation_certificate = deviation_certificate
        sc = plan.scenario
        self.scenario = sc
        #: the plan's tables, shared by every env of the plan (:mod:`secenv.sim.compiled`)
        self.compiled = c = compile_plan(plan)
        self.robot_ids = list(c.robot_ids)
        self.n_robots = c.n_robots
        self.horizon = c.horizon
        self.step_length = c.step_length
        self.bounds = c.bounds
        self.obstacles = list(c.obstacles)
        self.forbidden = list(c.forbidden)
        self.obstacle_set = c.obstacle_set
        self.forbidden_set = c.forbidden_set
        self.events = c.events
        self.team_watch = team_watch
        #: planned positions ``(N, T+1, 2)``
        self.reference = c.reference
        self.attackable = c.attackable
        #: one episode's tasks when they are not random (the same in every episode)
        self._tasks = None if isinstance(sc.tasks, PoissonTasks) else sample_tasks(sc, [0])
        self.team = c.team

    @cached_property
    def deviation_table(self) -> DeviationTable:
        """The certifier of deviations for this plan (:mod:`secenv.runtime`), built on first
        use."""
        return DeviationTable(
            self.plan, self.departure_window, self.deviation_certificate, self.compiled.deviation
        )

    @property
    def verifies(self) -> NDArray[np.bool_]:
        """``verifies[i, t]``: robot i checks another robot's planned event at step t
        (:attr:`secenv.runtime.DeviationRules.owes` of the compiled plan)."""
        return self.compiled.deviation.owes

    # --- reset --------------------------------------------------------------------------------
    def reset(self, seeds: list[int | None], compromised: list[int] | None = None) -> SimState:
        """A new batch of episodes, one per seed.

        ``compromised``: robot index per entry (``-1``: no attacker); by default one of the
        scenario's attackable robots is drawn from each entry's seed
        (:func:`secenv.sim.seeding.seed_uniform`). ``None`` seeds draw fresh entropy.
        """
        known = normalize_seeds(seeds)  # None -> fresh entropy
        b = len(known)
        if compromised is None:
            choices = np.flatnonzero(self.attackable)
            if len(choices):
                pick = (seed_uniform(known, 0) * len(choices)).astype(np.int64)
                comp = choices[np.minimum(pick, len(choices) - 1)]
            else:
                comp = np.full(b, -1, dtype=np.int64)
        else:
            comp = np.asarray(compromised, dtype=np.int64)
            if comp.shape != (b,) or np.any((comp < -1) | (comp >= self.n_robots)):
                raise ValueError(f"compromised must be {b} robot indices in [-1, {self.n_robots})")
        # the per-robot and per-entry "none" arrays, each block allocated at once
        first_intrusion, depart_at, regroup_at, regroup_with, robot_first_alarm, escort_with = (
            np.full((6, b, self.n_robots), -1, dtype=np.int64)
        )
        first_alarm, last_alarm = np.full((2, b), -1, dtype=np.int64)
        state = SimState(
            pos=self.reference[None, :, 0].repeat(b, axis=0),
            t=np.zeros(b, dtype=np.int64),
            compromised=comp,
            engaged=np.zeros(b, dtype=bool),
            first_intrusion=first_intrusion,
            first_alarm=first_alarm,
            last_alarm=last_alarm,
            robot_first_alarm=robot_first_alarm,
            tasks=sample_tasks(self.scenario, known)
            if self._tasks is None
            else self._tasks.repeat(b),
            depart_at=depart_at,
            regroup_at=regroup_at,
            regroup_with=regroup_with,
            escort_with=escort_with,
            deviations=[[] for _ in range(b)],
            escorts=[[] for _ in range(b)],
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
        new_pos, blocked = move(state.pos, u, self.step_length, self.bounds, self.obstacle_set)
        all_live = np.count_nonzero(live) == len(live)
        if not all_live:
            new_pos = np.where(live[:, None, None], new_pos, state.pos)
            blocked = blocked & live[:, None]
        # a step is at most L long; a finite first contact is an intrusion
        contact = self.forbidden_set.first_contact(
            state.pos, new_pos, self.step_length * (1 + 1e-9)
        )
        intruded = contact <= 1.0  # (B, N)
        if not all_live:
            intruded &= live[:, None]
        if np.count_nonzero(intruded):
            first = (state.first_intrusion < 0) & intruded
            state.first_intrusion[first] = np.broadcast_to(state.t[:, None], first.shape)[first]
        state.pos = new_pos
        state.t = state.t + live
        failures, regroup_alarms = self._monitor(state, None if all_live else live)
        served = update_tasks(state.tasks, state.pos, state.t)
        if not all_live:
            served &= live[:, None]
        return StepResult(
            failures, regroup_alarms, intruded, blocked, served, state.t >= self.horizon
        )

    # --- deviations for online tasks ----------------------------------------------------------
    def deviate(self, state: SimState, entry: int, robot: int, regroup: int, verifier: int) -> bool:
        """Let ``robot`` of batch entry ``entry`` leave its route now until step ``regroup``,
        checked out and back by its team-mate ``verifier`` (Sec. 6.3; the security model is
        :mod:`secenv.runtime`).

        The core applies only certified deviations: it raises ``ValueError`` for a request that
        breaks the monitor's rules (a verifier from another team, or deviating itself; a robot
        already away, or that checks a team-mate's regroup, or owes a check to another robot
        before it is back) or that :class:`~secenv.runtime.DeviationTable` cannot certify on
        the robot's realized chain. A certified request is then checked like any verification
        event: the **departure check** (the robot within ``d_max`` of its verifier now). If it
        fails, the verifier raises a ``departure`` alarm (unless the verifier is the
        compromised robot, which lies) and the robot stays on its plan; the method returns
        ``False``. Otherwise the robot's events strictly between now and ``regroup`` are
        suspended, the monitor checks it back at ``regroup`` (a ``regroup`` alarm otherwise),
        and the method returns ``True``.
        """
        t = int(state.t[entry])
        ids = self.robot_ids
        problems = self.deviation_problems(state, entry, robot, regroup, verifier)
        if problems:
            raise ValueError(problems[0])
        table = self.deviation_table
        history = [d for d in state.deviations[entry] if d.robot == ids[robot]]
        if not table.certified(robot, verifier, t, regroup, history):
            raise ValueError(
                f"deviation of {ids[robot]} from step {t} to {regroup} (verifier "
                f"{ids[verifier]}) is not certified: the two are not planned together at both "
                "steps, or a window of its realized chain could reach a forbidden region "
                "(secenv.runtime.certify shows which)"
            )
        gap = float(np.linalg.norm(state.pos[entry, robot] - state.pos[entry, verifier]))
        if gap > accepted(self.scenario.d_max):
            if verifier != state.compromised[entry]:  # a compromised verifier lies
                d_max = self.scenario.d_max
                state.pending.append(
                    Alarm(entry, t, ids[robot], -1, "departure", ids[verifier], gap, d_max)
                )
                if state.first_alarm[entry] < 0:
                    state.first_alarm[entry] = t
                if state.robot_first_alarm[entry, robot] < 0:
                    state.robot_first_alarm[entry, robot] = t
                state.last_alarm[entry] = max(int(state.last_alarm[entry]), t)
            return False
        state.depart_at[entry, robot] = t
        state.regroup_at[entry, robot] = regroup
        state.regroup_with[entry, robot] = verifier
        state.deviations[entry].append(Deviation(ids[robot], t, regroup, ids[verifier]))
        return True

    def escort(
        self, state: SimState, entry: int, a: int, b: int, track_a: NDArray, track_b: NDArray
    ) -> bool:
        """Let team-mates ``a`` and ``b`` of batch entry ``entry`` leave their routes together
        now, on the tracks ``track_a`` and ``track_b`` (positions at the steps ``now..regroup``),
        each checking the other at the departure, at every step of the excursion and at the
        regroup (an *escort pair*, :class:`secenv.runtime.Escort`). ``ValueError`` for a
        request the episode's rules refuse (either robot away or checking an away team-mate's
        regroup, or a track that does not start where its robot is as the CE knows it: an
        honest robot where it is, the compromised one, once the attacker has driven it, where
        it claims to be, its plan) or :func:`secenv.runtime.escort_problems` cannot certify.
        The departure check runs as in :meth:`deviate`: apart by more than ``d_max``, each
        honest one raises a ``departure`` alarm on the other and both stay on their plans
        (``False``). Granted, the pair is kept with its tracks in ``state.escorts``: the
        certificate holds for the honest member on its track, so the environment drives both
        members on theirs (:meth:`escort_commands`), whatever a defender or a robots policy
        commands."""
        t = int(state.t[entry])
        ids = self.robot_ids
        regroup = t + len(track_a) - 1
        away, checking = self.busy(state, entry)
        if away[a] or away[b] or checking[a] or checking[b]:
            raise ValueError(f"{ids[a]} and {ids[b]} must both be on their routes to escort")
        lying = int(state.compromised[entry]) if state.engaged[entry] else -1
        for r, tr in ((a, track_a), (b, track_b)):
            known = self.reference[r, t] if r == lying else state.pos[entry, r]
            start = np.asarray(tr, dtype=np.float64)[:1]
            if start.shape != (1, 2) or float(np.linalg.norm(start[0] - known)) > START_TOL:
                raise ValueError(
                    f"the track of {ids[r]} must start at {ids[r]}'s position at t={t}"
                )
        history = [d for d in state.deviations[entry] if d.robot in (ids[a], ids[b])]
        problems = escort_problems(
            self.deviation_table, a, b, t, regroup, track_a, track_b, history
        )
        if problems:
            raise ValueError(f"escort of {ids[a]} and {ids[b]} is not certified: {problems[0]}")
        gap = float(np.linalg.norm(state.pos[entry, a] - state.pos[entry, b]))
        if gap > accepted(self.scenario.d_max):
            for r, v in ((a, b), (b, a)):
                if v == state.compromised[entry]:
                    continue  # a compromised verifier lies
                state.pending.append(
                    Alarm(entry, t, ids[r], -1, "departure", ids[v], gap, self.scenario.d_max)
                )
                if state.first_alarm[entry] < 0:
                    state.first_alarm[entry] = t
                if state.robot_first_alarm[entry, r] < 0:
                    state.robot_first_alarm[entry, r] = t
                state.last_alarm[entry] = max(int(state.last_alarm[entry]), t)
            return False
        for r, v in ((a, b), (b, a)):
            state.depart_at[entry, r] = t
            state.regroup_at[entry, r] = regroup
            state.regroup_with[entry, r] = v
            state.escort_with[entry, r] = v
        e = Escort(
            ids[a],
            ids[b],
            t,
            regroup,
            np.array(track_a, dtype=np.float64),
            np.array(track_b, dtype=np.float64),
        )
        state.deviations[entry].extend(e.deviations())
        state.escorts[entry].append(e)
        return True

    def escort_commands(
        self, state: SimState
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]] | None:
        """``(members, u)``: the robots away on an escort pair now whose pair is kept in
        ``state.escorts`` ``(B, N)`` and, for them, the commands ``(B, N, 2)`` that put each on
        its certified track at the next step (the tracks of :meth:`escort`; zero elsewhere).
        ``None`` when no pair is away."""
        ew = state.escort_with
        if ew.shape != state.pos.shape[:2] or not np.count_nonzero(away := ew >= 0):
            return None
        members = np.zeros_like(away)
        u = np.zeros(state.pos.shape)
        index = {r: k for k, r in enumerate(self.robot_ids)}
        for bi in np.flatnonzero(away.any(axis=1)):
            t = int(state.t[bi])
            for e in state.escorts[bi] if bi < len(state.escorts) else ():
                if not e.depart <= t < e.regroup:
                    continue
                for rid, track in ((e.a, e.track_a), (e.b, e.track_b)):
                    r = index[rid]
                    if away[bi, r]:
                        members[bi, r] = True
                        u[bi, r] = (track[t - e.depart + 1] - state.pos[bi, r]) / self.step_length
        return members, u

    def busy(self, state: SimState, entry: int) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """``(away, checking)`` ``(N,)`` in batch entry ``entry``: the robots deviating now, and
        those that check the regroup of a robot that is away. Neither may leave; a robot away
        may not verify a deviation (:meth:`deviation_problems`)."""
        away = state.regroup_at[entry] >= 0
        checking = np.zeros(self.n_robots, dtype=bool)
        checking[state.regroup_with[entry][away]] = True
        return away, checking

    def deviation_problems(
        self, state: SimState, entry: int, robot: int, regroup: int, verifier: int
    ) -> list[str]:
        """Why ``robot`` of batch entry ``entry`` may not leave now until ``regroup``, checked by
        ``verifier``, whatever the geometry (empty: admissible): the episode's rules (it is on
        its route, checks no away team-mate's regroup, and its verifier is not away;
        :meth:`busy`), then the plan's (:meth:`secenv.runtime.DeviationRules.problems`)."""
        ids = self.robot_ids
        away, checking = self.busy(state, entry)
        out = []
        if away[robot]:
            out.append(f"{ids[robot]} is already deviating")
        if 0 <= verifier < self.n_robots and away[verifier]:
            out.append(f"verifier {ids[verifier]} is itself deviating")
        if checking[robot]:
            out.append(f"{ids[robot]} checks the regroup of a team-mate that is away")
        t = int(state.t[entry])
        return out + self.compiled.deviation.problems(robot, verifier, t, regroup)

    def _monitor(
        self, state: SimState, live: NDArray[np.bool_] | None = None
    ) -> tuple[Failures, list[Alarm]]:
        """Check the events due now (``live``: only these entries moved); record alarms."""
        away = state.regroup_at >= 0  # (B, N)
        any_away = bool(np.count_nonzero(away))
        fails = check_events(
            self.events,
            state.pos,
            state.t,
            state.compromised,
            self.scenario.d_max,
            self.team_watch,
            away if any_away else None,
        )
        regroup_alarms: list[Alarm] = []
        departures, state.pending = state.pending, []  # raised (and recorded) at their step
        if any_away:
            if len(fails):  # a deviating robot's own checks wait for its regroup
                b, r, e = fails.batch, fails.robot, fails.event
                times = self.events.time[r, np.maximum(e, 0)]
                window = (times > state.depart_at[b, r]) & (times < state.regroup_at[b, r])
                fails = fails.select(~(away[b, r] & (e >= 0) & window))
            regroup_alarms += self._escort_checks(state, away, live)
            due = away & (state.regroup_at == state.t[:, None])
            if live is not None:
                due &= live[:, None]
            for bi, ri in zip(*np.nonzero(due), strict=True):
                vi = int(state.regroup_with[bi, ri])
                gap = float(np.linalg.norm(state.pos[bi, ri] - state.pos[bi, vi]))
                honest_verifier = vi != state.compromised[bi]
                if honest_verifier and gap > accepted(self.scenario.d_max):
                    regroup_alarms.append(
                        Alarm(
                            int(bi),
                            int(state.t[bi]),
                            self.robot_ids[ri],
                            -1,
                            "regroup",
                            self.robot_ids[vi],
                            gap,
                            self.scenario.d_max,
                        )
                    )
                state.depart_at[bi, ri] = state.regroup_at[bi, ri] = -1
                state.regroup_with[bi, ri] = -1
                if state.escort_with.shape == away.shape:
                    state.escort_with[bi, ri] = -1
        if live is not None and len(fails):
            fails = fails.select(live[fails.batch])
        if not len(fails) and not regroup_alarms:
            return fails, departures
        raised = np.zeros(state.batch_size, dtype=bool)
        named = np.zeros(state.robot_first_alarm.shape, dtype=bool)
        raised[fails.batch] = True
        named[fails.batch, fails.robot] = True
        for a in regroup_alarms:
            raised[a.batch] = True
            named[a.batch, self.robot_ids.index(a.robot)] = True
        state.robot_first_alarm = np.where(
            named & (state.robot_first_alarm < 0), state.t[:, None], state.robot_first_alarm
        )
        state.first_alarm = np.where(raised & (state.first_alarm < 0), state.t, state.first_alarm)
        state.last_alarm = np.where(raised, state.t, state.last_alarm)
        return fails, departures + regroup_alarms

    def _escort_checks(
        self, state: SimState, away: NDArray[np.bool_], live: NDArray[np.bool_] | None
    ) -> list[Alarm]:
        """The per-step checks of escort pairs (:meth:`escort`): at every step strictly between
        the departure and the regroup, each robot of a pair within ``d_max`` of the other, as
        its partner reports (a compromised partner lies: it never reports a failure)."""
        ew = state.escort_with
        if ew.shape != away.shape:
            return []
        due = away & (ew >= 0) & (state.regroup_at > state.t[:, None])
        due &= state.depart_at < state.t[:, None]
        if live is not None:
            due &= live[:, None]
        out: list[Alarm] = []
        for bi, ri in zip(*np.nonzero(due), strict=True):
            vi = int(ew[bi, ri])
            if vi == state.compromised[bi]:
                continue
            gap = float(np.linalg.norm(state.pos[bi, ri] - state.pos[bi, vi]))
            if gap > accepted(self.scenario.d_max):
                out.append(
                    Alarm(
                        int(bi),
                        int(state.t[bi]),
                        self.robot_ids[ri],
                        -1,
                        "escort",
                        self.robot_ids[vi],
                        gap,
                        self.scenario.d_max,
                    )
                )
        return out

    # --- outcome ------------------------------------------------------------------------------
    @staticmethod
    def outcome(state: SimState, engaged: NDArray[np.bool_] | None = None) -> Outcome:
        """The attack outcome of every entry so far (:class:`Outcome`): the one definition of
        "undetected" and "detected" (DESIGN.md, "Undetected intrusion"). ``engaged``: whether
        the attacker drove its robot, per entry (default: ``state.engaged``, which the env
        sets)."""
        attempted = state.engaged if engaged is None else np.asarray(engaged, dtype=bool)
        b = np.arange(len(state.t))
        has = state.compromised >= 0
        comp = np.maximum(state.compromised, 0)
        first = np.where(has, state.first_intrusion[b, comp], -1)
        alarm = np.where(has, state.robot_first_alarm[b, comp], -1)
        intruded = first >= 0
        alarmed = alarm >= 0
        detected = attempted & alarmed
        # the segment of step k ends at k+1: an alarm at k or earlier came before it began
        before = detected & intruded & (alarm <= first)
        return Outcome(
            intruded=intruded,
            alarmed=alarmed,
            undetected=intruded & ~alarmed,
            detected_before=before,
            detected_after=detected & intruded & ~before,
            first_alarm=alarm,
            first_intrusion=first,
            attempted=attempted,
            detected=detected,
            false_alarm=SimCore.honest_alarm(state) | (~attempted & alarmed),
        )

    @classmethod
    def undetected_intrusion(cls, state: SimState) -> NDArray[np.bool_]:
        """``(B,)``: the compromised robot intruded and no alarm named it at any step of the
        episode (the attacker's success; :meth:`outcome`). An honest robot's intrusion is no
        attack; see :meth:`honest_intrusion`."""
        return cls.outcome(state).undetected

    @classmethod
    def detected(
        cls, state: SimState, engaged: NDArray[np.bool_] | None = None
    ) -> NDArray[np.bool_]:
        """``(B,)``: the attacker drove its robot (``engaged``, default ``state.engaged``) and an
        alarm named that robot (:meth:`outcome`)."""
        return cls.outcome(state, engaged).detected

    @staticmethod
    def honest_alarm(state: SimState) -> NDArray[np.bool_]:
        """``(B,)``: an alarm named a robot other than the compromised one (a false alarm:
        with a secured plan and certified changes, never)."""
        return np.any(_honest(state) & (state.robot_first_alarm >= 0), axis=1)

    @staticmethod
    def honest_intrusion(state: SimState) -> NDArray[np.bool_]:
        """``(B,)``: a robot other than the compromised one entered a forbidden region (a
        planning or run-time failure: with a secured plan and certified deviations, never)."""
        return np.any(_honest(state) & (state.first_intrusion >= 0), axis=1)

    def reference_commands(self, state: SimState) -> NDArray[np.float64]:
        """Commands that make every robot track its planned position at the next step."""
        nxt = self.compiled.reference_next.take(state.t, axis=0)  # (B, N, 2)
        return (nxt - state.pos) / self.step_length


def _honest(state: SimState) -> NDArray[np.bool_]:
    """``(B, N)``: the robots the attacker does not own."""
    honest = np.ones(state.first_intrusion.shape, dtype=bool)
    rows = np.flatnonzero(state.compromised >= 0)
    honest[rows, state.compromised[rows]] = False
    return honest
