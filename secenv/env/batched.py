"""The environment logic once, batched: observations, actions, rewards over :class:`SimCore`.

Every public view (the PettingZoo parallel env, its AEC conversion, the attacker's Gymnasium
env and the SB3 vector env) is a thin wrapper around :class:`BatchedEnv`, so the rules exist
once and a batch of one is exactly the single env.

Agents: one per robot (``robot_<team>_<k>``) and ``attacker``.

Actions (float32, clipped to ``[-1, 1]`` elementwise, then to unit norm by the dynamics; NaN or
inf raise ``ValueError`` before anything moves):

* robot: normalized velocity ``(2,)``; it passes the CBF safety filter (``cbf=True``). A robot
  given an action is the trainer's for that step: the defender neither commands it nor sends it
  on a deviation (when every robot acts, the defender is not asked at all). A robot
  without an action follows the defender policy (option ``defender``): ``"assign"`` (default,
  the Ch. 6 baseline of :mod:`secenv.defenders.policy`: robots of teams with spare robots
  leave for eligible online tasks under a regroup deadline the monitor checks, the others track
  their reference), ``"track"`` (every robot tracks its reference), any other name of
  :data:`secenv.registry.defenders`, or a :class:`secenv.contracts.DefenderPolicy`.
* attacker ``(3,)``: ``[vx, vy, engage]``. While ``engage > 0`` and ``t >= attacker.from_time``
  the attacker drives the compromised robot with ``(vx, vy)``, unfiltered (physics still
  applies); otherwise that robot behaves like any other. An attacker may thus wait, or never
  attack.

Observations (float32, fixed size; positions in metres, times as fractions of the horizon;
named fields: ``env.robot_layout`` and ``env.attacker_layout``, :mod:`secenv.env.layout`):

* robot ``(9 + 2 N + 3 M,)``: ``t/T``; own position (2); own planned position now (2); steps to
  the next verification event ``/T``; its planned position there (2); the deadline barrier
  ``h / (v_max dt T)``; every robot's position (2 N, plan order); ``M = max_tasks`` task slots
  ``(x, y, active)`` of the active online tasks, nearest first (zeros when empty).
* attacker: ``t/T``; one-hot of the compromised robot (N, all zero without attacker);
  ``engaged`` flag (has driven the robot at least once); every robot's position (2 N); for each
  forbidden region the offset from the compromised robot to its nearest point (2 F); then the
  plan as the attacker knows it: ``attacker_view="plan"`` (thesis assumption, full knowledge):
  the compromised robot's planned positions at all ``T + 1`` steps and all its verification
  events as ``(t/T, centre x, centre y, radius)`` rows padded to ``E`` events;
  ``attacker_view=k`` (horizon-limited announcements, Wardega et al. 2023): only the next ``k``
  events as such rows, and no trajectory. Last, in both views, the compromised robot's
  deviation (it was sent, so it knows): ``(away, t_r/T, centre x, centre y, radius)`` of its
  regroup check while it is away for an online task (the centre is its verifier's planned
  position at ``t_r``), zeros otherwise (5 entries, :data:`secenv.env.layout.DEVIATION_DIM`).

Rewards: attacker, at the end of the episode, ``+1`` for an undetected intrusion (the compromised
robot entered a forbidden region and no alarm named it at any step of the episode, before or after
the intrusion; an honest robot's intrusion, possible only with the research switches, is no attack),
``-1`` when it drove the robot at some point and an alarm named that robot, else 0; optional
potential-based shaping with potential ``-attacker_shaping * d``, ``d`` the compromised robot's
distance to the nearest forbidden region (it pays ``phi(s') - phi(s)`` per step and sums to a
constant over an episode, so it ranks policies as the outcome does). Robots: ``+1`` per online task
served, ``-1`` per alarm naming the robot, and ``info_reward`` times the information it gathered
this step: the mean over the field points of its measurement information at its new position (eq.
2.4, :meth:`secenv.mapping.InformationField.measure`). ``info_reward`` defaults to 0 (no field
evaluation, fastest stepping). Each of these is a term of :mod:`secenv.env.rewards`; the option
``reward_terms`` adds more (term objects, or names of :data:`secenv.registry.rewards`, e.g.
``"filter-interventions"``: ``-0.1`` per step the CBF filter changed a robot's command).

Episodes end at the horizon ``T`` (terminations, the mission is over; no truncation).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from secenv.contracts import DefenderCommands, DefenderPolicy, EscortRequest, RewardTerm
from secenv.control.cbf import DeadlineFilter
from secenv.env import rewards
from secenv.env.actions import check_batch_action
from secenv.env.layout import AttackerView, robot_layout, state_layout
from secenv.errors import ConfigError, InputError, check_bool, check_int, check_number
from secenv.geometry.vectors import norm2
from secenv.plan import CHECK_TOL, Plan, accepted, load_plan, shipped_plans
from secenv.scenario import DEFAULT_SCENARIO, Scenario, load_scenario
from secenv.sim.core import SimCore, SimState, StepResult
from secenv.sim.monitor import Alarm
from secenv.sim.tasks import ACTIVE, TaskState

Array = NDArray[np.float64]


def resolve(scenario: Scenario | str | None, plan: Plan | str | None) -> Plan:
    """The plan to run: given, loaded from a path, or the scenario's shipped plan
    (:func:`shipped_plan_for`; for the default scenario the secured ADMM plan, 0 vulnerable
    windows, regenerated by ``secenv plan thesis_4_5_1 --planner admm --rho 0.01 -o ...``)."""
    if isinstance(plan, Plan):
        if scenario is not None:
            sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
            if sc.digest() != plan.scenario.digest():
                raise ValueError(
                    f"the plan was made for scenario {plan.scenario.name!r}, not {sc.name!r}"
                )
        return plan
    if plan is not None:
        given = (
            None
            if scenario is None
            else (load_scenario(scenario) if isinstance(scenario, str) else scenario)
        )
        return load_plan(plan, scenario=given)
    sc = (
        load_scenario(scenario or DEFAULT_SCENARIO)
        if not isinstance(scenario, Scenario)
        else scenario
    )
    name, plan, secured = shipped_plan_for(sc)
    if not secured:
        warnings.warn(
            f"scenario {sc.name!r}: running its shipped plan {name!r} (not secured)", stacklevel=3
        )
    return plan


def shipped_plan_for(sc: Scenario) -> tuple[str, Plan, bool]:
    """A shipped plan made for exactly this scenario, as ``(name, plan, secured)``: the
    secured one where there is one (a name without ``unsecured`` or ``naive``), else any;
    ``ValueError`` when none was shipped."""
    names = [n for n in shipped_plans() if n.startswith(f"{sc.name}_")]
    secured = [n for n in names if "unsecured" not in n and "naive" not in n]
    for name in secured + [n for n in names if n not in secured]:
        plan = load_plan(name)
        if plan.scenario.digest() == sc.digest():
            return name, plan, name in secured
    raise ValueError(
        f"scenario {sc.name!r} has no shipped plan: pass plan=..., or make one with "
        f"`secenv plan {sc.name} -o PLAN.json` (shipped plans: {shipped_plans()})"
    )


class AttackerTemplate(NamedTuple):
    """The per-episode part of the attacker's observations (see the module docstring)."""

    rows: NDArray[np.float32]  # (B, Da), read-only: the one-hot and, for "plan", the plan part
    comp: NDArray[np.int64]  # (B,) compromised robot, 0 where there is none
    flat: NDArray[np.int64]  # (B,) its row in the positions flattened to (B N, 2)
    every: bool  # every entry has an attacker


@dataclass
class StepOutput:
    """Batched outputs of one step (or reset)."""

    robot_obs: NDArray[np.float32]  # (B, N, Dr)
    attacker_obs: NDArray[np.float32]  # (B, Da)
    robot_reward: Array  # (B, N)
    attacker_reward: Array  # (B,)
    done: NDArray[np.bool_]  # (B,)
    result: StepResult | None = None  # the core's step (None after a reset)
    intruded: NDArray[np.bool_] | None = None  # (B, N)
    served: NDArray[np.bool_] | None = None  # (B, M)
    cbf_intervened: NDArray[np.bool_] | None = None  # (B, N)
    cbf_infeasible: NDArray[np.bool_] | None = None  # (B, N)
    #: (B,) the attacker drove its robot this step (the one rule of "driving": engage > 0,
    #: a compromised robot, ``t >= attacker.from_time``)
    driven: NDArray[np.bool_] | None = None

    @property
    def alarms(self) -> list[Alarm]:
        """Every alarm of the step (readable objects, made on first access)."""
        return [] if self.result is None else self.result.alarms


class BatchedEnv:
    """``B`` environments of one plan stepped together (see the module docstring)."""

    render_mode = None  # frames come from the PettingZoo view

    @property
    def obs_bound(self) -> float:
        """A bound on every observation entry's magnitude (metres and fractions)."""
        (x0, y0), (x1, y1) = self.scenario.bounds
        return float(
            2.0 * (max(abs(x0), abs(y0), abs(x1), abs(y1)) + np.hypot(x1 - x0, y1 - y0)) + 1.0
        )

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        batch_size: int = 1,
        attacker_view: Literal["plan"] | int = "plan",
        compromised: str | None = "scenario",
        cbf: bool = True,
        team_watch: bool = False,
        departure_window: bool = True,
        deviation_certificate: bool = True,
        max_tasks: int = 4,
        attacker_shaping: float = 0.0,
        info_reward: float = 0.0,
        defender: str | DefenderPolicy = "assign",
        reward_terms: Sequence[str | RewardTerm] = (),
    ) -> None:
        _check_options(
            batch_size=batch_size,
            attacker_view=attacker_view,
            cbf=cbf,
            team_watch=team_watch,
            departure_window=departure_window,
            deviation_certificate=deviation_certificate,
            max_tasks=max_tasks,
            attacker_shaping=attacker_shaping,
            info_reward=info_reward,
        )
        self.plan = resolve(scenario, plan)
        self.scenario = self.plan.scenario
        self.core = SimCore(
            self.plan,
            team_watch=team_watch,
            departure_window=departure_window,
            deviation_certificate=deviation_certificate,
        )
        #: the plan's tables (:mod:`secenv.sim.compiled`), shared with the core
        self.compiled = self.core.compiled
        #: the CBF safety filter (``None`` with ``cbf=False``)
        self.cbf_filter = DeadlineFilter(self.plan) if cbf else None
        self.cbf = bool(cbf)
        self.batch_size = int(batch_size)
        self.attacker_view = attacker_view if attacker_view == "plan" else int(attacker_view)
        ids = self.core.robot_ids
        if compromised not in ("scenario", None) and compromised not in ids:
            raise ValueError(f"compromised must be 'scenario', None or one of {ids}")
        self.compromised_option = compromised
        self.max_tasks = int(max_tasks)
        self.attacker_shaping = float(attacker_shaping)
        self.info_reward = float(info_reward)
        self.defender = _defender(defender, self.plan)
        #: the terms whose sum is the reward (:mod:`secenv.env.rewards`)
        self.reward_terms = rewards.default_terms(self.attacker_shaping, self.info_reward)
        self.reward_terms += [_reward_term(r) for r in reward_terms]
        self.robot_ids = ids
        self.n = len(ids)
        self.T = self.scenario.horizon
        self._events = self.core.events
        self._forbidden = self.core.forbidden
        self._event_rows = self.compiled.event_rows
        #: named fields of the observations (:mod:`secenv.env.layout`)
        self.robot_layout = robot_layout(self.plan, self.max_tasks)
        #: the plan's attacker view decodes what this layout encodes (one per plan)
        self.attacker_layout = AttackerView.of(self.plan).layout(self.attacker_view)
        self.state_layout = state_layout(self.plan, self.max_tasks)
        self.robot_obs_dim = self.robot_layout.size
        self.attacker_obs_dim = self.attacker_layout.size
        _check_memory(self.batch_size, self.n, self.robot_obs_dim, self.attacker_obs_dim)
        self._state: SimState | None = None  # read through :attr:`state`
        self.engaged = np.zeros(self.batch_size, dtype=bool)
        #: ``(B, N)`` the CBF filter changed the robot's command in the last step (None before)
        self.last_intervened: NDArray[np.bool_] | None = None
        self._no_drive = np.zeros(self.batch_size, dtype=bool)
        self._no_drive.flags.writeable = False  # shared by every step without driving
        # the attacker's per-episode observation part, and the robots it was built for
        self._template: AttackerTemplate | None = None
        self._template_for: bytes | None = None  # the compromised robots it was built for
        self._templates: dict[bytes, AttackerTemplate] = {}  # by compromised robots (B <= 16)
        #: planned positions by step ``(T+1, N, 2)``
        self._reference_by_t = self.compiled.reference_by_t
        self._robot_rows_by_t, self._slack_by_t = self._plan_columns()
        self._time_by_t = np.arange(self.T + 1) / self.T  # t / T

    @property
    def state(self) -> SimState:
        """The batched state of the current episodes (raises before :meth:`reset`)."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state

    @property
    def started(self) -> bool:
        """:meth:`reset` has been called: :attr:`state` exists."""
        return self._state is not None

    # --- episode control ----------------------------------------------------------------------
    def _compromised_for(self, k: int) -> list[int] | None:
        if self.compromised_option == "scenario":
            return None
        if self.compromised_option is None:
            return [-1] * k
        return [self.robot_ids.index(self.compromised_option)] * k

    def reset(self, seeds: Sequence[int | None]) -> StepOutput:
        if len(seeds) != self.batch_size:
            raise ValueError(f"need {self.batch_size} seeds, got {len(seeds)}")
        self._state = self.core.reset(list(seeds), self._compromised_for(len(seeds)))
        self.engaged = self._state.engaged  # one array: the defender reads who lies from it
        if self.defender is not None:
            self.defender.reset()
        return self._output(np.zeros((self.batch_size, self.n)), np.zeros(self.batch_size))

    def reset_entries(
        self, mask: NDArray[np.bool_], seeds: Sequence[int | None]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Start new episodes in the entries where ``mask`` is set (per-env reset), and return
        the observations of the whole batch afterwards, ``(robot (B, N, Dr), attacker (B,
        Da))``: the first ones of the new episodes, the current ones elsewhere.

        This env never resets an entry on its own (no autoreset: a finished entry stays at its
        horizon, with ``done`` set, until it is reset here); :class:`secenv.env.attacker.
        AttackerVecEnv` resets finished entries itself, SB3-style.
        """
        mask = np.asarray(mask)
        if mask.shape != (self.batch_size,) or mask.dtype != bool:
            raise ValueError(
                f"mask must be a boolean array of shape ({self.batch_size},), got "
                f"{mask.dtype} {mask.shape}"
            )
        idx = np.flatnonzero(mask)
        if len(idx) != len(seeds):
            raise ValueError("one seed per entry to reset")
        st = self.state  # raises before reset()
        if len(idx):
            fresh = self.core.reset(list(seeds), self._compromised_for(len(idx)))
            _scatter(st, idx, fresh)
            self.engaged[idx] = False
        return self.observations()

    def observations(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """The observations of the current state: ``(robot (B, N, Dr), attacker (B, Da))``."""
        st = self.state  # raises before reset()
        return self._robot_obs(st), self._attacker_obs(st)

    # --- stepping -----------------------------------------------------------------------------
    def step(self, robot_actions: Array | None, attacker_action: Array | None) -> StepOutput:
        """One step of every entry: robot actions ``(B, N, 2)`` (a NaN row: that robot has no
        action), attacker actions ``(B, 3)``; either may be ``None``."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        b = self.batch_size
        ra = (
            None
            if robot_actions is None
            else check_batch_action(robot_actions, (b, self.n, 2), "robot")
        )
        aa = (
            None
            if attacker_action is None
            else check_batch_action(attacker_action, (b, 3), "attacker")
        )
        return self.step_checked(ra, aa)

    def _escorts_keep_their_tracks(
        self, st: SimState, missing: NDArray[np.bool_] | None
    ) -> NDArray[np.bool_] | None:
        """``missing`` (the robots the robots policy left to the defender) with every member of
        an escort pair added: the escort certificate (:class:`secenv.runtime.Escort`) assumes the
        honest member drives its certified track at every step, so a robots policy may not steer
        either member while the pair is away (the environment drives both on their tracks,
        :meth:`secenv.sim.core.SimCore.escort_commands`, whatever the defender commands; the
        attacker still drives its own robot). Without this, a trainer could walk the honest
        member to a forbidden region's edge with its compromised partner beside it, undetected
        (red team, 2026-12-22; ``tests/defenders/test_escort.py``)."""
        ew = st.escort_with
        if ew.shape != (self.batch_size, self.n) or not np.count_nonzero(escorted := ew >= 0):
            return missing
        return escorted if missing is None else missing | escorted

    def step_checked(
        self, ra: Array | None, aa: Array | None, complete: bool = False
    ) -> StepOutput:
        """:meth:`step` for actions already checked and clipped to ``[-1, 1]`` by the caller
        (:func:`secenv.env.actions.check_batch_action`, or the single env's per-agent checks,
        which name the agent in their errors). ``complete``: ``ra`` is known to have no NaN row
        (every robot acts)."""
        st = self.state  # raises before reset()
        b = self.batch_size
        nominal = self.core.reference_commands(st)
        missing = None if ra is None or complete else np.isnan(ra[..., 0])  # (B, N)
        if ra is not None:
            missing = self._escorts_keep_their_tracks(st, missing)
        # missing is None exactly when ra is None or complete
        if ra is not None and (missing is None or not np.count_nonzero(missing)):
            nominal = ra  # every robot acts: the defender commands nobody
        else:
            if self.defender is not None:
                acted = None if missing is None else ~missing
                nominal = self._defend(self.defender, st, nominal, acted)
            if ra is not None and missing is not None:
                nominal = np.where(missing[..., None], nominal, ra)
        if (escorted := self.core.escort_commands(st)) is not None:
            nominal = np.where(escorted[0][..., None], escorted[1], nominal)
        if self.cbf_filter is not None:  # None exactly when cbf=False
            u, info = self.cbf_filter.certify(st, nominal)
            intervened, infeasible = info.intervened, info.infeasible
        else:
            u = nominal
            intervened = infeasible = np.zeros((b, self.n), dtype=bool)
        driven = self._no_drive
        if aa is not None and np.count_nonzero(drive := aa[:, 2] > 0.0):
            drive &= (st.compromised >= 0) & (st.t >= self.scenario.attacker.from_time)
            if np.count_nonzero(drive):
                rows = drive.nonzero()[0]
                u = u.copy()
                u[rows, st.compromised[rows]] = aa[rows, :2]
                self.engaged |= drive
                driven = drive
        res = self.core.step(st, u)
        self.last_intervened = intervened
        robot_r, att_r = rewards.total(self, res, self.reward_terms)
        out = self._output(robot_r, att_r)
        out.result, out.intruded, out.served = res, res.intruded, res.served
        out.cbf_intervened, out.cbf_infeasible = intervened, infeasible
        out.driven = driven
        return out

    def _defend(
        self,
        defender: DefenderPolicy,
        st: SimState,
        tracking: Array,
        acted: NDArray[np.bool_] | None,
    ) -> Array:
        """The defender's commands, with its deviation requests applied in order (a robot
        whose departure check fails, an alarm, keeps its tracking command). ``acted``
        ``(B, N)``: robots given an action this step; the defender does not send them on a
        deviation (their requests are not granted: the trainer controls them)."""
        out = defender.commands(self.core, st, tracking)
        if not isinstance(out, DefenderCommands):
            return out
        u = out.commands
        for r in out.deviations:
            if self._refused(st, r, acted):
                r.granted = False
            elif isinstance(r, EscortRequest):
                r.granted = self.core.escort(
                    st, r.entry, r.robot, r.verifier, r.track_robot, r.track_verifier
                )
            else:
                r.granted = self.core.deviate(st, r.entry, r.robot, r.regroup, r.verifier)
            if not r.granted:
                u[r.entry, r.robot] = tracking[r.entry, r.robot]
                if isinstance(r, EscortRequest):
                    u[r.entry, r.verifier] = tracking[r.entry, r.verifier]
        return u

    def _refused(self, st: SimState, r: Any, acted: NDArray[np.bool_] | None) -> bool:
        """A request the environment does not put to the departure check: the robot or its
        verifier is the trainer's this step, the verifier is off its plan (the filter then
        could not promise it at its planned position for the regroup check), or the two are
        farther apart than ``d_max`` as the CE knows them (an honest robot where it is, the
        compromised one, once the attacker has driven it, where it claims to be: its plan).
        Such a departure check would fail on honest robots, a false alarm; the compromised robot
        still meets the real check."""
        if acted is not None and (acted[r.entry, r.robot] or acted[r.entry, r.verifier]):
            return True
        e, t = r.entry, int(st.t[r.entry])
        ref = self.core.reference
        lying = st.compromised[e] if st.engaged[e] else -1
        where = [ref[k, t] if k == lying else st.pos[e, k] for k in (r.robot, r.verifier)]
        if float(np.linalg.norm(where[1] - ref[r.verifier, t])) > CHECK_TOL:
            return True
        return float(np.linalg.norm(where[0] - where[1])) > accepted(self.scenario.d_max)

    def global_state(self) -> NDArray[np.float32]:
        """The global state ``(B, Ds)`` of every entry (fields: :attr:`state_layout`)."""
        st, S = self.state, self.state_layout  # raises before reset()
        b, T = self.batch_size, self.T
        out = np.zeros((b, S.size), dtype=np.float32)
        out[:, S.index("time")] = st.t / T
        out[:, S["positions"]] = st.pos.reshape(b, -1)
        out[:, S["planned"]] = self._reference_by_t.take(st.t, axis=0).reshape(b, -1)
        target, _, active = self.compiled.deadlines(st.t, st.regroup_at)
        away = st.regroup_at >= 0
        t_next = np.where(away, st.regroup_at, self.compiled.next_event_by_t[st.t])
        nxt = np.concatenate([((t_next - st.t[:, None]) / T)[..., None], target], axis=-1)
        out[:, S["next_event"]] = np.where(active[..., None], nxt, 0.0).reshape(b, -1)
        dev = np.stack([away, np.where(away, st.regroup_at / T, 0.0)], axis=-1)
        out[:, S["away"]] = dev.reshape(b, -1)
        has = st.compromised >= 0
        out[np.flatnonzero(has), S["compromised"].start + st.compromised[has]] = 1.0
        out[:, S.index("engaged")] = self.engaged
        m = self.max_tasks
        if m and st.tasks.position.shape[1]:
            live = st.tasks.status == ACTIVE  # (B, M_all)
            order = np.argsort(~live, axis=1, kind="stable")[:, :m]
            slots = np.zeros((b, m, 3))
            k = order.shape[1]
            keep = np.take_along_axis(live, order, axis=1)
            pos = np.take_along_axis(st.tasks.position, order[..., None], axis=1)
            slots[:, :k, :2] = np.where(keep[..., None], pos, 0.0)
            slots[:, :k, 2] = keep
            out[:, S["tasks"]] = slots.reshape(b, -1)
        return out

    # --- observations -------------------------------------------------------------------------
    def _output(self, robot_r: Array, att_r: Array) -> StepOutput:
        st = self.state
        return StepOutput(
            self._robot_obs(st), self._attacker_obs(st), robot_r, att_r, st.t >= self.T
        )

    def _plan_columns(self) -> tuple[NDArray[np.float32], Array]:
        """What the robots' observations take from the plan alone, by step: the rows
        ``(T+1, N, Dr)`` with ``t/T``, the planned position and the next deadline filled in,
        and the deadline's slack, ``L`` times the steps to go ``(T+1, N)``."""
        L, T = self.core.step_length, self.T
        t = np.arange(T + 1)
        target, budget, active = self.compiled.deadlines(t)
        togo = _steps_to_go(budget, active, L)
        R = self.robot_layout
        rows = np.zeros((T + 1, self.n, self.robot_obs_dim), dtype=np.float32)
        rows[..., R.index("time")] = (t / T)[:, None]
        rows[..., R["planned"]] = self._reference_by_t
        rows[..., R.index("next_event_steps")] = togo / T
        rows[..., R["next_event_position"]] = np.where(active[..., None], target, 0.0)
        return rows, L * togo

    def _robot_obs(self, st: SimState) -> NDArray[np.float32]:
        b, n, T = self.batch_size, self.n, self.T
        L = self.core.step_length
        R = self.robot_layout
        t = st.t
        # by-step tables are gathered with take: a third of the cost of indexing here
        out = self._robot_rows_by_t.take(t, axis=0)  # a copy, the plan's columns filled in
        target, budget, active = self.compiled.deadlines(t, st.regroup_at)
        if np.count_nonzero(st.regroup_at >= 0):  # deviating robots: the regroup is the deadline
            togo = _steps_to_go(budget, active, L)
            out[..., R.index("next_event_steps")] = togo / T
            out[..., R["next_event_position"]] = np.where(active[..., None], target, 0.0)
            slack = L * togo
        else:
            slack = self._slack_by_t.take(t, axis=0)
        gap = st.pos - target
        h = slack - norm2(gap)
        if np.count_nonzero(active) != active.size:  # no deadline left: 0
            h = np.where(active, h, 0.0)
        out[..., R.index("barrier")] = h / (L * T)
        out[..., R["position"]] = st.pos
        out[..., R["positions"]] = st.pos.reshape(b, 1, 2 * n)
        if st.tasks.position.shape[1] and self.max_tasks:  # else the slots stay empty (0)
            out[..., R["tasks"]] = _task_slots(st.tasks, st.pos, self.max_tasks)
        return out

    def _attacker_template(self, compromised: NDArray[np.int64]) -> AttackerTemplate:
        """What the attacker's observation holds for a whole episode, for these compromised
        robots. Kept per set of compromised robots for batches of up to 16 (a single env meets
        each robot again and again)."""
        key = compromised.tobytes()
        if key in self._templates:
            return self._templates[key]
        has = compromised >= 0
        comp = np.maximum(compromised, 0)
        b, n = len(comp), self.n
        A = self.attacker_layout
        out = np.zeros((b, self.attacker_obs_dim), dtype=np.float32)
        out[np.flatnonzero(has), A["compromised"].start + comp[has]] = 1.0
        if self.attacker_view == "plan":
            out[:, A["planned"]] = self.core.reference[comp].reshape(b, -1)
            out[:, A["events"]] = self._event_rows[comp].reshape(b, -1)
            out[~has, A["planned"].start : A["events"].stop] = 0.0  # nothing to know
        out.flags.writeable = False  # shared: each step writes into a copy
        template = AttackerTemplate(out, comp, np.arange(b) * n + comp, bool(has.all()))
        if b <= 16:
            if len(self._templates) >= 64:
                self._templates.clear()
            self._templates[key] = template
        return template

    def _attacker_obs(self, st: SimState) -> NDArray[np.float32]:
        b = self.batch_size
        # fixed per episode: looked up when the compromised robots change (by content, so
        # a reset of some entries or an edit of the state needs no invalidation)
        key = st.compromised.tobytes()
        template = self._template
        if template is None or key != self._template_for:
            template = self._template = self._attacker_template(st.compromised)
            self._template_for = key
        rows, comp, flat, every = template
        A = self.attacker_layout
        out = rows.copy()
        out[:, A.index("time")] = self._time_by_t.take(st.t)
        out[:, A.index("engaged")] = self.engaged
        out[:, A["positions"]] = st.pos.reshape(b, -1)
        if self._forbidden:
            me = st.pos.reshape(-1, 2).take(flat, axis=0)  # (B, 2): the compromised robots
            off = A["forbidden_offsets"]
            out[:, off] = self.core.forbidden_set.closest_offsets(me).reshape(b, -1)
            if not every:
                out[st.compromised < 0, off] = 0.0
        if self.attacker_view != "plan":
            ev = self._events
            has = st.compromised >= 0
            mine = self._event_rows[comp]  # (B, E, 4)
            kk = int(self.attacker_view)
            upcoming = ev.time[comp] > st.t[:, None]  # (B, E)
            order = np.argsort(~upcoming, axis=1, kind="stable")[:, :kk]
            sel = np.take_along_axis(mine, order[..., None], axis=1)
            sel = np.where(np.take_along_axis(upcoming, order, axis=1)[..., None], sel, 0.0)
            sel = np.where(has[:, None, None], sel, 0.0)  # nothing to know
            # a view of more events than a robot has: the rows past its last are zeros
            out[:, A["upcoming_events"].start : A["upcoming_events"].start + sel[0].size] = (
                sel.reshape(b, -1)
            )
        if np.count_nonzero(st.regroup_at >= 0):
            t_r = st.regroup_at.reshape(-1).take(flat)  # (B,): the compromised robots'
            away = (t_r >= 0) & (st.compromised >= 0)
            if away.any():
                entries = np.flatnonzero(away)
                v = st.regroup_with[entries, comp[entries]]
                dev = out[entries, A["deviation"]]
                dev[:, 0] = 1.0
                dev[:, 1] = t_r[entries] / self.T
                dev[:, 2:4] = self.core.reference[v, t_r[entries]]
                dev[:, 4] = self.scenario.d_max
                out[entries, A["deviation"]] = dev
        return out


def _check_options(**options: Any) -> None:
    """Strict types and ranges of the env options (no coercion: ``batch_size=1.5`` and
    ``cbf="no"`` are errors, not 1 and True)."""
    for name in ("cbf", "team_watch", "departure_window", "deviation_certificate"):
        check_bool(name, options[name])
    check_int("batch_size", options["batch_size"], 1)
    check_int("max_tasks", options["max_tasks"], 0)
    view = options["attacker_view"]
    if view != "plan":
        try:
            check_int("attacker_view", view, 1)
        except ConfigError:
            raise ConfigError(
                f"attacker_view must be 'plan' or a number of events k >= 1, got {view!r}"
            ) from None
    for name in ("attacker_shaping", "info_reward"):
        check_number(name, options[name], 0.0)


#: Bytes a batch entry takes per observation value (robots' and attacker's) in a step: the
#: measured peaks (reset and three steps) were 12 to 19 on the shipped plans, with the state,
#: tasks and rewards.
BYTES_PER_VALUE = 24


def _check_memory(batch_size: int, n: int, robot_dim: int, attacker_dim: int) -> None:
    """``batch_size`` entries within this machine's memory, estimated before any batch array
    is made (``BatchedEnv(batch_size=10**9)`` was accepted and allocated until it failed)."""
    per_entry = BYTES_PER_VALUE * (n * robot_dim + attacker_dim)
    need, have = batch_size * per_entry, _memory_bytes()
    if have is not None and need > have:
        raise ConfigError(
            f"batch_size {batch_size:,} needs about {_size(need)} ({per_entry:,} bytes per "
            f"entry: {n} robots x {robot_dim} + {attacker_dim} observation values), more than "
            f"the {_size(have)} of memory here; at most {have // per_entry:,} entries fit"
        )


def _memory_bytes() -> int | None:
    """This machine's memory (its cgroup's limit where lower), ``None`` where unknown."""
    import os

    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None
    try:
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as fh:
            limit = fh.read().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return total


def _size(n: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:,.0f} {unit}" if unit == "bytes" else f"{n:,.1f} {unit}"
        n /= 1024
    raise AssertionError  # pragma: no cover


def _steps_to_go(budget: Array, active: NDArray[np.bool_], step: float) -> Array:
    """Steps to each robot's deadline (0 without one), from the budget after this step."""
    return np.where(active, np.rint(budget / step) + 1.0, 0.0)


def _task_slots(tasks: TaskState, pos: Array, m: int) -> Array:
    """``(B, N, 3 m)``: the ``m`` nearest active tasks per robot as ``(x, y, 1)``."""
    b, n = pos.shape[:2]
    out = np.zeros((b, n, m, 3))
    if tasks.position.shape[1] == 0 or m == 0:
        return out.reshape(b, n, 3 * m)
    active = tasks.status == ACTIVE  # (B, M)
    d = np.linalg.norm(pos[:, :, None, :] - tasks.position[:, None, :, :], axis=-1)
    d = np.where(active[:, None, :], d, np.inf)
    order = np.argsort(d, axis=-1)[..., :m]
    k = order.shape[-1]
    sel_pos = np.take_along_axis(
        np.broadcast_to(tasks.position[:, None], (b, n, *tasks.position.shape[1:])),
        order[..., None],
        axis=2,
    )
    sel_ok = np.isfinite(np.take_along_axis(d, order, axis=-1))
    out[..., :k, :2] = np.where(sel_ok[..., None], sel_pos, 0.0)
    out[..., :k, 2] = sel_ok
    return out.reshape(b, n, 3 * m)


def _defender(option: str | DefenderPolicy, plan: Plan) -> DefenderPolicy | None:
    """The robots' nominal policy: a name of :data:`secenv.registry.defenders` (``"track"``:
    follow the plan, ``None`` here; ``"assign"``: the Ch. 6 baseline,
    :class:`secenv.defenders.policy.AssignmentDefender`), a ``package.module:factory``
    reference, or a :class:`~secenv.contracts.DefenderPolicy` object."""
    from secenv import registry

    if isinstance(option, str):
        try:
            factory = registry.defenders.get(option)
        except InputError as exc:
            raise ValueError(f"defender must be a registered name or a policy: {exc}") from None
        policy = factory(plan)
    else:
        policy = option
    if policy is not None and not isinstance(policy, DefenderPolicy):
        raise ValueError(
            f"defender must be a registered name ({', '.join(registry.defenders.names())}) or "
            "a policy with commands(core, state, nominal) and reset() "
            f"(secenv.contracts.DefenderPolicy), got {policy!r}"
        )
    return policy


def _reward_term(option: str | RewardTerm) -> RewardTerm:
    """A reward term: a name of :data:`secenv.registry.rewards` or a ``package.module:term``
    reference (a factory called with no argument), or a term object."""
    from secenv import registry

    term = option
    if isinstance(option, str):
        try:
            term = registry.rewards.get(option)()
        except InputError as exc:
            raise ValueError(f"reward_terms: {exc}") from None
    if not isinstance(term, RewardTerm):
        raise ValueError(
            f"reward_terms: {option!r} is not a reward term, a callable (env, result) -> "
            "(robot rewards (B, N) or None, attacker rewards (B,) or None) "
            "(secenv.contracts.RewardTerm)"
        )
    return term


def _scatter(state: SimState, idx: NDArray[np.int64], fresh: SimState) -> None:
    """Write the fresh episodes into rows ``idx`` of ``state`` (task arrays re-padded)."""
    for name in (
        "pos",
        "t",
        "compromised",
        "first_intrusion",
        "first_alarm",
        "last_alarm",
        "robot_first_alarm",
        "depart_at",
        "regroup_at",
        "regroup_with",
        "escort_with",
    ):
        getattr(state, name)[idx] = getattr(fresh, name)
    fresh_rows = idx.tolist()
    for k, i in enumerate(fresh_rows):
        state.deviations[i] = fresh.deviations[k]
        state.escorts[i] = fresh.escorts[k]
    reset_rows = set(fresh_rows)
    state.pending = [a for a in state.pending if a.batch not in reset_rows]
    old, new = state.tasks, fresh.tasks
    m = max(old.position.shape[1], new.position.shape[1])
    for name in ("position", "radius", "appear", "expire", "status", "served_by", "served_at"):
        a, f = getattr(old, name), getattr(new, name)
        pad_val = {"status": -1, "served_by": -1, "served_at": -1}.get(name, 0)
        a2 = _pad(a, m, pad_val)
        a2[idx] = _pad(f, m, pad_val)
        setattr(old, name, a2)


def _pad(a: NDArray[Any], m: int, value: float) -> NDArray[Any]:
    if a.shape[1] == m:
        return a.copy()
    widths = [(0, 0), (0, m - a.shape[1])] + [(0, 0)] * (a.ndim - 2)
    return np.pad(a, widths, constant_values=value)
