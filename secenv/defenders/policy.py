"""The defenders' baseline policy: serve online tasks without giving up security (Ch. 6).

Every step, for every batch entry and every team with more than one robot:

1. robots already away (deviating) drive the route their eligibility proved
   (:func:`~secenv.defenders.eligibility.visit_route`): from where they left straight to a
   point of the task disk at constant speed, there at a step (the task is served then),
   straight back to their own planned position at the regroup step, there at that step; every
   point of it lies in the reachable region of the certified departure -> regroup window, so
   the route needs no filter (the CBF filter of the environment keeps the regroup deadline
   whatever the command: (D) with the regroup as ``t_m``,
   :class:`secenv.control.cbf.DeadlineFilter`); after the regroup they track the reference;
2. the active online tasks nobody serves yet are tested for eligibility robot by robot (Sec.
   6.3, :func:`~secenv.defenders.eligibility.robot_eligibility`: a certified deviation
   exists for leaving now, on the robot's own route and realized chain, with a team-mate it is
   planned to be with, and the task can be reached and left in time);
3. if some are eligible, the team's robots still on their routes assign the trajectory task
   ``P`` and those tasks by the distributed ADMM of Sec. 6.4 (:func:`assign`, agents linked in a
   complete graph: a sub-team travels together);
4. a robot given an online task requests a deviation (departure now, the earliest certified
   regroup step from which its visit of the task is drivable, checked by a team-mate that
   stays, the holder of ``P`` first; :class:`~secenv.contracts.DeviationRequest`). The
   environment certifies it again and runs the departure check; the monitor then enforces
   the regroup like any other check, so an attacker posing as a task-serving robot is caught
   like any other.

Robots that cannot leave for any open task (no certified deviation, a team-mate's regroup to
check, or co-observations of the plan still to make: the designated co-observers keep ``P``, as
in the thesis) get negative online-task weights like a shadow agent's (Sec. 6.4.3), so the
assignment gives them ``P`` whenever it can; if it still gives one an online task, that task
waits for the next step.

This is (6.24) with the rounded assignment: ``alpha_i`` is one-hot, so (6.24a) is the assigned
task's cost (track the reference, or go to the task) and (6.24b) its deadline barrier.

Service confirmation (``confirm=True``, the default; an availability defence, not a security
one). A robot sent to a task is due in its disk at the route's arrival step ``t_a``. The task
itself confirms service (it is served when a robot is within its radius at a step: the task
state, which no robot controls). At ``t_a`` the defender reads it: a task still active then was
not served by the robot it was given to, so the task is offered again at once (to the robots
still on their routes, by the same eligibility and assignment), and the robot is *suspect*: no
task is given to it again in the episode. Nothing else changes: its deviation stays certified
and its regroup check runs as before, so a robot that took a task and did not serve it (the
``no-serve`` attacker of :mod:`baselines.attackers`) loses the mission one task's delay, not
every later task of the robot. No alarm is raised for it: an honest robot whose commands the
CBF filter changed can reach the disk after ``t_a``, and an alarm would then be a false one.
An honest robot driving its route without the filter is always in the disk at ``t_a``, so the
defence costs honest service nothing there. ``confirm=False`` (defender
``"assign-unconfirmed"``) is the Ch. 6 behaviour: a task given to a robot is never offered
again while that robot is away.

Regroup step (``earliest=True``, the default). The thesis regroups at the latest certified
step (``earliest=False``, defender ``"assign-latest"``; ``"assign-unconfirmed"`` is that and no
confirmation): the robot then stays away, unable to serve or to verify, long after its visit.
Regrouping as soon as the visit allows is as secure (the same certificate, on a shorter window)
and frees the robot: on ``thesis_6_6_admm`` the robot sent at t = 4 is back at t = 9, not 20, so
when the ``no-serve`` attacker refuses that task a team-mate takes it and two robots are free
again for the tasks of t = 15 (service under ``no-serve`` 100% of honest against 86.5%;
``benchmarks/availability.py``, ``docs/results/guarantees.md``).

Escort pairs (``escort=True``, defender ``"assign-escort"``): in a team of two, with both robots
on their routes and planned together now, the team sends **both** to the open task nearest to
them, at the earliest regroup step from which the pair can visit it (:func:`~secenv.defenders.
eligibility.pair_visit`: one point of the task disk, both there at one step), each the other's
verifier at every step (:class:`secenv.runtime.Escort`, certified by
:func:`secenv.runtime.escort_problems`; the environment applies it with
:meth:`secenv.sim.core.SimCore.escort`). The task is served unless both lie, and there is one
attacker: a robot that takes the task and does not serve it cannot deny it, and one that leaves
its partner is named by the partner's next check. Where no escort is certified the single-robot
assignment runs as without the option.

Backup robot (``backup=True``, defender ``"assign-backup"``): every task sent to a robot also
gets a second spare robot that stays on its route now and verifies nobody, where one is
eligible; the task is served unless both lie, and there is one attacker. Measured
(``benchmarks/availability.py``, ``docs/results/guarantees.md``) it costs honest service
(``thesis_6_6_admm``: 2.00 tasks per episode against 3.00) more than it saves, so it is not the
default.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from secenv.contracts import DefenderCommands, DeviationRequest, EscortRequest
from secenv.defenders.assignment import assign, square_problem
from secenv.defenders.eligibility import (
    Eligibility,
    Route,
    pair_visit,
    robot_eligibility,
    route_track,
    visit_route,
)
from secenv.plan import Plan
from secenv.runtime import Deviation, DeviationTable, escort_owes, escort_problems
from secenv.sim.core import SimCore, SimState
from secenv.sim.tasks import TaskState

Array = NDArray[np.float64]


@dataclass
class Decision:
    """One assignment made by the policy (kept for reports and figures)."""

    entry: int
    t: int
    team: int
    robot: str
    task: int  # task index in the entry's task arrays
    regroup: int
    verifier: str
    iterations: int
    request: DeviationRequest
    #: the route the robot drives (departure, the task disk at ``route.t_arrive``, back)
    route: Route | None = None

    @property
    def granted(self) -> bool:
        """The environment granted the deviation (its departure check passed)."""
        return bool(self.request.granted)


@dataclass
class AssignmentDefender:
    """Sec. 6.2-6.5 defender for a plan; call :meth:`commands` once per step."""

    plan: Plan
    rho: float = 1.0
    inner: int = 5
    #: confirm service at the task and offer an unserved task again (module docstring)
    confirm: bool = True
    #: send a second spare robot to each task where one is free (module docstring)
    backup: bool = False
    #: regroup at the earliest certified step the visit allows, not the latest (module docstring)
    earliest: bool = True
    #: a team of two sends both robots to a task as an escort pair (module docstring)
    escort: bool = False
    #: the assignments requested since the last :meth:`reset` (the newest 100,000)
    requested: deque[Decision] = field(default_factory=lambda: deque(maxlen=100_000))

    def __post_init__(self) -> None:
        sc = self.plan.scenario
        self.teams = [p for p, t in enumerate(sc.teams, 1) if t.robots >= 2]
        ids = self.plan.robot_ids
        self.members = {
            p: np.array([i for i, r in enumerate(self.plan.robots) if r.team == p])
            for p in self.teams
        }
        self.ids = ids
        #: (entry, robot) -> task index being served
        self.serving: dict[tuple[int, int], int] = {}
        #: (entry, robot) -> the route it drives while away
        self.routes: dict[tuple[int, int], Route] = {}
        #: (entry, robot) of trips whose task was not served at the arrival step (offered again)
        self.released: set[tuple[int, int]] = set()
        #: (entry, robot) -> step it became suspect (took a task, did not serve it)
        self.suspect: dict[tuple[int, int], int] = {}
        self._obstacles = self.plan.scenario.obstacle_polygons()

    @property
    def decisions(self) -> list[Decision]:
        """The assignments the environment granted (departure check passed), oldest first."""
        return [d for d in self.requested if d.request.granted]

    def commands(self, core: SimCore, state: SimState, nominal: Array) -> DefenderCommands:
        """Commands ``(B, N, 2)`` (``nominal``: tracking) and the step's deviation requests."""
        requests: list[DeviationRequest] = []
        if not self.teams:
            return DefenderCommands(nominal, requests)
        u = nominal.copy()
        tasks = state.tasks
        L = core.step_length
        for key in [k for k in self.serving if state.regroup_at[k] < 0]:
            del self.serving[key]  # back on the plan (or a fresh episode in that entry)
            self.routes.pop(key, None)
            self.released.discard(key)
        for key in [k for k, t0 in self.suspect.items() if state.t[k[0]] < t0]:
            del self.suspect[key]  # a fresh episode in that entry
        for (b, i), m in self.serving.items():
            route = self.routes.get((b, i))
            t = int(state.t[b])
            if route is not None:  # drive the certified route
                u[b, i] = route.command(t, state.pos[b, i], L)
                if (
                    self.confirm
                    and t >= route.t_arrive
                    and tasks.status[b, m] == 1
                    and (b, i) not in self.released
                ):
                    self.released.add((b, i))  # not served when due: offer it again
                    self.suspect.setdefault((b, i), t)
        active = tasks.status == 1
        if not active.any():
            return DefenderCommands(u, requests)
        taken = {(k[0], m) for k, m in self.serving.items() if k not in self.released}
        for b in np.flatnonzero(active.any(axis=1)).tolist():
            t = int(state.t[b])
            if t >= core.horizon:
                continue
            for p in self.teams:
                self._team_step(core, state, int(b), t, p, taken, u, requests)
        return DefenderCommands(u, requests)

    def _team_step(
        self,
        core: SimCore,
        state: SimState,
        b: int,
        t: int,
        p: int,
        taken: set[tuple[int, int]],
        u: Array,
        requests: list[DeviationRequest],
    ) -> None:
        tasks = state.tasks
        table = core.deviation_table
        mem = self.members[p]
        free = mem[state.regroup_at[b, mem] < 0]  # on their routes now
        if len(free) < 2:
            return
        if (
            self.escort
            and len(mem) == 2
            and self._escort_step(core, state, b, t, p, taken, u, requests)
        ):
            return
        _, checking = core.busy(state, b)
        rules = core.compiled.deviation
        history = {
            int(i): [d for d in state.deviations[b] if d.robot == self.ids[int(i)]] for i in free
        }
        candidates = [
            int(m) for m in np.flatnonzero(tasks.status[b] == 1) if (b, int(m)) not in taken
        ]
        may_leave: dict[int, set[int]] = {}  # robot -> tasks it could leave for now
        for i in free.tolist():
            if checking[i] or not rules.owes_nothing(i, t, core.horizon + 1):
                continue  # checks a team-mate's regroup, or makes the plan's co-observations
            if (b, i) in self.suspect:
                continue  # took a task and did not serve it
            mates = [int(v) for v in free if v != i]
            may_leave[i] = {
                m
                for m in candidates
                if _eligibility(table, tasks, b, m, i, t, mates, history, self.earliest).eligible
            }
        open_ = sorted(set().union(*may_leave.values())) if may_leave else []
        if not open_:
            return
        q = self.plan.trajectories[p - 1]
        prob = square_problem(
            state.pos[b, free],
            q[min(t + 1, core.horizon)],
            tasks.position[b, open_],
            np.ones((len(free), len(free)), dtype=bool),
        )
        stay = np.array([not may_leave.get(int(i)) for i in free])
        if stay.all():
            return
        W = prob.W.copy()
        rows = np.flatnonzero(np.isin(prob.owner, np.flatnonzero(stay)))
        cols = np.arange(1, 1 + len(open_))
        W[np.ix_(rows, cols)] = -np.abs(W[np.ix_(rows, cols)])
        prob = replace(prob, W=W)
        res = assign(prob, rho=self.rho, inner=self.inner)
        task_of = res.task_of[: len(free)]
        leaving = [
            (k, open_[int(j) - 1])
            for k, j in enumerate(task_of)
            if 1 <= j <= len(open_) and open_[int(j) - 1] in may_leave.get(int(free[k]), ())
        ]
        going = {k for k, _ in leaving}
        holder = [int(free[k]) for k, j in enumerate(task_of) if j == 0 and k not in going]
        staying = holder + [int(free[k]) for k in range(len(free)) if k not in going]
        staying = list(dict.fromkeys(staying))  # holder of P first, no repeats
        sent: list[tuple[int, int, int]] = []  # (robot, task, verifier) requested this step
        for k, m in leaving:
            i = int(free[k])
            if self._send(
                core, state, b, t, p, i, m, staying, history, res.iterations, sent, u, requests
            ):
                taken.add((b, m))
        if not self.backup:
            return
        # a second robot for each task sent now, from the spare robots that stay and verify no
        # deviation: the task is served unless both lie (a backup shares nothing with the first)
        for _, m, _ in list(sent):
            busy = {r for r, _, _ in sent} | {v for _, _, v in sent} | set(staying[:1])
            for j in staying:
                if j in busy or m not in may_leave.get(j, ()):
                    continue
                if self._send(
                    core, state, b, t, p, j, m, staying, history, res.iterations, sent, u, requests
                ):
                    break

    def _escort_step(
        self,
        core: SimCore,
        state: SimState,
        b: int,
        t: int,
        p: int,
        taken: set[tuple[int, int]],
        u: Array,
        requests: list[DeviationRequest],
    ) -> bool:
        """Send the two robots of team ``p`` (both on their routes) to an open task as an escort
        pair (:meth:`secenv.sim.core.SimCore.escort`): the task nearest to the pair that has a
        certified escort, at the earliest regroup step from which the pair can visit it.
        ``False`` when none has one (the single-robot assignment then runs)."""
        tasks, table = state.tasks, core.deviation_table
        rules = core.compiled.deviation
        ra, rb = (int(x) for x in self.members[p])
        if not (rules.together[ra, rb, t] and t < core.horizon):
            return False
        ids = self.ids
        history = [d for d in state.deviations[b] if d.robot in (ids[ra], ids[rb])]
        comp = int(state.compromised[b]) if state.engaged[b] else -1
        here = np.stack([core.reference[r, t] if r == comp else state.pos[b, r] for r in (ra, rb)])
        if float(np.linalg.norm(here[0] - here[1])) > core.scenario.d_max:
            return False
        mid = here.mean(axis=0)
        open_ = [int(m) for m in np.flatnonzero(tasks.status[b] == 1) if (b, int(m)) not in taken]
        open_.sort(key=lambda m: float(np.linalg.norm(tasks.position[b, m] - mid)))
        L = core.step_length
        steps = np.arange(core.horizon + 1)
        backs = core.reference[[ra, rb]]  # (2, T+1, 2)
        for m in open_:
            expire = int(tasks.expire[b, m])
            c, rad = tasks.position[b, m], float(tasks.radius[b, m])
            reach = np.linalg.norm(here - c, axis=1) - rad  # (2,)
            if np.any(reach > L * (expire - t)):
                continue  # one of the two cannot be in the disk before it expires
            # a lower bound of each visit's length, as _visit_may_fit: only these get the test
            bound = np.maximum(
                np.linalg.norm(backs - here[:, None], axis=-1),
                np.linalg.norm(here - c, axis=1)[:, None]
                + np.linalg.norm(backs - c, axis=-1)
                - 2.0 * max(rad, 0.0),
            ).max(axis=0)
            fits = (bound <= L * (steps - t)) & (steps > t)
            for t_r in np.flatnonzero(fits).tolist():
                if escort_owes(rules, ra, rb, t, t_r) or escort_owes(rules, rb, ra, t, t_r):
                    break  # owed to a third robot: every later regroup owes it too
                if not rules.together[ra, rb, t_r]:
                    continue
                routes = pair_visit(
                    here,
                    tasks.position[b, m],
                    float(tasks.radius[b, m]),
                    core.reference[[ra, rb], t_r],
                    t,
                    t_r,
                    L,
                    self._obstacles,
                    core.bounds,
                    expire,
                )
                if routes is None:
                    continue
                tracks = [route_track(r) for r in routes]
                if escort_problems(table, ra, rb, t, t_r, tracks[0], tracks[1], history):
                    continue
                req = EscortRequest(b, ra, t_r, rb, track_robot=tracks[0], track_verifier=tracks[1])
                requests.append(req)
                for r, route in zip((ra, rb), routes, strict=True):
                    self.serving[(b, r)] = m
                    self.routes[(b, r)] = route
                    self.released.discard((b, r))
                    u[b, r] = route.command(t, state.pos[b, r], L)
                taken.add((b, m))
                self.requested.append(
                    Decision(b, t, p, ids[ra], m, t_r, ids[rb], 0, req, routes[0])
                )
                return True
        return False

    def _send(
        self,
        core: SimCore,
        state: SimState,
        b: int,
        t: int,
        p: int,
        i: int,
        m: int,
        staying: list[int],
        history: dict[int, list],
        iterations: int,
        sent: list[tuple[int, int, int]],
        u: Array,
        requests: list[DeviationRequest],
    ) -> bool:
        """Request robot ``i``'s deviation for task ``m`` (verified by a robot that stays and
        is not away or sent now); ``False`` when it is not eligible or not reachable."""
        tasks, table = state.tasks, core.deviation_table
        away = {r for r, _, _ in sent}
        verifiers = [v for v in staying if v != i and v not in away]
        e = _eligibility(table, tasks, b, m, i, t, verifiers, history, self.earliest)
        if not e.eligible or e.verifier is None:  # an eligible decision names its verifier
            return False  # no team-mate that stays can check it: the task waits
        # the route from where the robot reports it is (an honest robot: where it is, its
        # planned position unless a filter moved it; the compromised robot, once the attacker
        # has driven it, lies and reports its plan), back to its own planned position at the
        # regroup
        lying = state.compromised[b] == i and state.engaged[b]
        here = core.reference[i, t] if lying else state.pos[b, i]
        route = visit_route(
            here,
            tasks.position[b, m],
            float(tasks.radius[b, m]),
            core.reference[i, e.t_regroup],
            t,
            e.t_regroup,
            core.step_length,
            self._obstacles,
            core.bounds,
            int(tasks.expire[b, m]),
        )
        if route is None:
            return False  # not reachable from where it actually is: the task waits
        v = self.ids.index(e.verifier)
        request = DeviationRequest(b, i, e.t_regroup, v)
        requests.append(request)
        sent.append((i, m, v))
        # the task is this robot's unless its departure check fails (an alarm); then the
        # environment keeps it on its route and the task is open again next step
        self.serving[(b, i)] = m
        self.routes[(b, i)] = route
        self.released.discard((b, i))
        u[b, i] = route.command(t, state.pos[b, i], core.step_length)
        self.requested.append(
            Decision(b, t, p, self.ids[i], m, e.t_regroup, e.verifier, iterations, request, route)
        )
        return True

    def reset(self) -> None:
        """Forget the tasks being served and the decision log (a new batch of episodes)."""
        self.serving.clear()
        self.routes.clear()
        self.released.clear()
        self.suspect.clear()
        self.requested.clear()


def _eligibility(
    table: DeviationTable,
    tasks: TaskState,
    b: int,
    m: int,
    i: int,
    t: int,
    verifiers: list[int],
    history: dict[int, list[Deviation]],
    earliest: bool = False,
) -> Eligibility:
    """:func:`robot_eligibility` of robot ``i`` for task ``m`` of batch entry ``b``."""
    return robot_eligibility(
        table,
        i,
        t,
        tasks.position[b, m],
        float(tasks.radius[b, m]),
        verifiers,
        history[i],
        int(tasks.expire[b, m]),
        earliest,
    )
