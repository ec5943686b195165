"""PettingZoo parallel environment: a batch-of-one view of :class:`BatchedEnv`.

``secenv.parallel_env(scenario=..., plan=..., render_mode=..., max_cycles=..., **options)``; with
no arguments it runs the default scenario with its shipped plan. ``max_cycles=K`` truncates an
episode after ``K`` steps (``truncations`` true; the mission ends at the horizon with
``terminations`` otherwise). ``state()`` is the global state (``state_space``;
:func:`secenv.env.layout.state_layout`). Agents, actions, observations and rewards are
documented in :mod:`secenv.env.batched`.

Infos (``infos=`` option). ``"numeric"`` (default): fixed keys, the same at reset and at every
step, every value an ``int`` or a ``bool``, so tensor libraries (TorchRL, BenchMARL) take them
as they come. A robot: ``t``, ``alarms`` (failed checks naming it this step), ``intruded``,
``tasks_served`` (this step), ``cbf_intervened`` (the CBF filter changed its command),
``cbf_infeasible`` (it had to fall back), ``driven`` (the attacker drove this robot this step,
so the robot's own action was not applied). The attacker: ``t``, ``alarms`` (all this step),
``compromised`` (the robot's index in ``possible_agents``, -1 for none), ``intrusions`` (robots
that entered a forbidden region this step), ``engaged``. ``"readable"``: the same keys with
lists instead of counts (each alarm a dict: robot, event, kind, verifier, distance, allowed;
the tasks served by index; the intruding robots by name) and the compromised robot by name.
Either way, :meth:`SecEnvParallel.alarms` gives this step's alarms in readable form and
:meth:`SecEnvParallel.compromised_robot` the robot's name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from secenv.env.actions import check_agent_action
from secenv.env.batched import BatchedEnv, StepOutput
from secenv.env.layout import ObservationLayout
from secenv.errors import check_int
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.sim.seeding import check_seed

if TYPE_CHECKING:
    from secenv.env.homogeneous import HomogeneousParallel

ATTACKER = "attacker"
#: the ``infos=`` options (see the module docstring)
INFO_MODES = ("numeric", "readable")


class SecEnvParallel(ParallelEnv):
    """Robots and an attacker acting simultaneously on one plan."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "secenv_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        infos: str = "numeric",
        **options: Any,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if infos not in INFO_MODES:
            raise ValueError(f"infos must be one of {INFO_MODES}, got {infos!r}")
        #: the info format (see the module docstring)
        self.infos = infos
        if max_cycles is not None:
            check_int("max_cycles", max_cycles, 1)
        if "batch_size" in options:
            raise ValueError(
                "batch_size: a PettingZoo env runs one episode; for B episodes at once: "
                "secenv.env.BatchedEnv(plan=PLAN, batch_size=B) (the plan of an id: "
                "secenv.make(ID).plan), secenv.env.torchrl.SecEnvTorch(plan=PLAN, batch_size=B), "
                "or secenv.env.attacker.AttackerVecEnv(B, plan=PLAN) for the attacker"
            )
        self.render_mode = render_mode
        #: truncate episodes after this many steps (``None``: they end at the horizon only)
        self.max_cycles = max_cycles
        self._cycles = 0
        self._env = BatchedEnv(scenario, plan, batch_size=1, **options)
        self.possible_agents = [*self._env.robot_ids, ATTACKER]
        self._agent_set = frozenset(self.possible_agents)
        self._action_sizes = [2] * len(self._env.robot_ids) + [3]
        self.agents: list[str] = []
        bound = self._env.obs_bound
        r_box = spaces.Box(-bound, bound, (self._env.robot_obs_dim,), np.float32)
        a_box = spaces.Box(-bound, bound, (self._env.attacker_obs_dim,), np.float32)
        self.observation_spaces = {a: r_box for a in self._env.robot_ids} | {ATTACKER: a_box}
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, (2,), np.float32) for a in self._env.robot_ids
        }
        self.action_spaces[ATTACKER] = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.state_space = spaces.Box(-bound, bound, (self._env.state_layout.size,), np.float32)
        self._renderer: Any = None
        self._last: StepOutput | None = None
        self._seeds: np.random.Generator | None = None  # set by a seeded reset

    # PettingZoo API ---------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def plan(self) -> Plan:
        return self._env.plan

    @property
    def attacker_layout(self) -> ObservationLayout:
        """The attacker observation's named fields (:mod:`secenv.env.layout`)."""
        return self._env.attacker_layout

    @property
    def robot_layout(self) -> ObservationLayout:
        """A robot observation's named fields (:mod:`secenv.env.layout`)."""
        return self._env.robot_layout

    @property
    def state_layout(self) -> ObservationLayout:
        """The global state's named fields (:func:`secenv.env.layout.state_layout`)."""
        return self._env.state_layout

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict]]:
        """A new episode. ``seed``: its seed; ``None`` continues the sequence of the last
        seeded reset (Gymnasium's convention: seed once, every later episode follows from it),
        or draws fresh entropy when the env was never seeded."""
        if seed is not None:
            self._seeds = np.random.default_rng(check_seed(seed))
        elif self._seeds is not None:
            seed = int(self._seeds.integers(2**32))
        else:
            # a fresh SeedSequence's entropy is an int (the Sequence case is a given one)
            seed = cast(int, np.random.SeedSequence().entropy) % (2**32)
        #: the seed of the current episode
        self.episode_seed = seed
        out = self._env.reset([seed])
        self.agents = list(self.possible_agents)
        self._cycles = 0
        self._last = out
        infos = self._infos(out)
        if self.render_mode == "human":
            self.render()
        return self._obs(out), infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        if not self._agent_set.issuperset(actions):
            unknown = set(actions) - self._agent_set
            raise ValueError(f"unknown agents in actions: {sorted(unknown)}")
        out = self._env.step_checked(*self._actions(actions))  # checked here, naming the agent
        self._last = out
        obs = self._obs(out)
        rewards = dict(zip(self._env.robot_ids, out.robot_reward[0].tolist(), strict=True))
        rewards[ATTACKER] = float(out.attacker_reward[0])
        done = bool(out.done[0])
        self._cycles += 1
        cut = not done and self.max_cycles is not None and self._cycles >= self.max_cycles
        terminations = dict.fromkeys(self.agents, done)
        truncations = dict.fromkeys(self.agents, cut)
        infos = self._infos(out)
        if done or cut:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> NDArray[np.float32]:
        """The global state for a centralized critic (fields, documented one by one:
        ``env.state_layout``, :func:`secenv.env.layout.state_layout`; zeros before reset)."""
        if not self._env.started:
            return np.zeros(self._env.state_layout.size, dtype=np.float32)
        return self._env.global_state()[0]

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            return None
        from secenv.viz.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self._env, human=self.render_mode == "human")
        frame = self._renderer.draw(self._last)
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # figures do not pickle; the copy draws anew
        return state

    # helpers ----------------------------------------------------------------------------------
    def _actions(
        self, actions: dict[str, Any]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, bool]:
        """Robot actions ``(1, N, 2)`` (NaN rows for robots without one: they follow the
        defender policy) and the attacker's ``(1, 3)`` or ``None``, checked and clipped to
        ``[-1, 1]``, and whether every robot has an action."""
        ids = self._env.robot_ids
        att = actions.get(ATTACKER)
        try:  # the common case, every agent acting: one conversion, one check
            parts = [actions[rid] for rid in ids]
            if att is not None:
                parts.append(att)
            flat = np.concatenate(parts, dtype=np.float64)
            if (  # 2 numbers per robot (3 for the attacker), all finite
                flat.ndim == 1
                and list(map(len, parts)) == self._action_sizes[: len(parts)]
                and np.count_nonzero(np.isfinite(flat)) == flat.size
            ):
                flat = np.minimum(np.maximum(flat, -1.0), 1.0)
                k = 2 * len(ids)
                return flat[:k].reshape(1, -1, 2), None if att is None else flat[None, k:], True
        except (KeyError, TypeError, ValueError):
            pass
        ra = np.full((1, len(ids), 2), np.nan)
        for i, rid in enumerate(ids):
            if rid in actions and actions[rid] is not None:
                ra[0, i] = check_agent_action(actions[rid], rid, 2)
        aa = (
            None
            if att is None
            else np.minimum(np.maximum(check_agent_action(att, ATTACKER, 3), -1.0), 1.0)
        )
        return np.minimum(np.maximum(ra, -1.0), 1.0), None if aa is None else aa[None], False

    def _compromised_id(self) -> str | None:
        c = int(self._env.state.compromised[0])
        return None if c < 0 else self._env.robot_ids[c]

    def _obs(self, out: StepOutput) -> dict[str, NDArray[np.float32]]:
        obs = {rid: out.robot_obs[0, i] for i, rid in enumerate(self._env.robot_ids)}
        obs[ATTACKER] = out.attacker_obs[0]
        return obs

    def alarms(self) -> list[dict[str, Any]]:
        """This step's alarms, readable: robot, event (its index in the robot's chain, -1 for
        the team check), kind, verifier, distance and the distance allowed."""
        out = self._last
        if out is None or out.result is None:
            return []
        return [
            {
                "robot": a.robot,
                "event": a.event,
                "kind": a.kind,
                "verifier": a.verifier,
                "distance": a.distance,
                "allowed": a.allowed,
            }
            for a in out.alarms
        ]

    def compromised_robot(self) -> str | None:
        """The name of the robot the attacker holds this episode (``None``: no attacker)."""
        return self._compromised_id()

    def _infos(self, out: StepOutput) -> dict[str, dict]:
        """The infos of a step or a reset (see the module docstring)."""
        t = int(self._env.state.t[0])
        ids = self._env.robot_ids
        n = len(ids)
        res = out.result  # None after a reset; a step sets it with the per-step arrays below
        alarms = (
            self.alarms() if res is not None and (len(res.failures) or res.regroup_alarms) else []
        )
        served = out.served[0] if out.served is not None else None
        served_by: list[list[int]] = [[] for _ in ids]
        if served is not None and np.count_nonzero(served):
            by = self._env.state.tasks.served_by[0]
            for m in served.nonzero()[0].tolist():
                served_by[int(by[m])].append(m)
        none = [False] * n
        intruded = out.intruded[0].tolist() if out.intruded is not None else none
        intervened = out.cbf_intervened[0].tolist() if out.cbf_intervened is not None else none
        infeasible = out.cbf_infeasible[0].tolist() if out.cbf_infeasible is not None else none
        mine = [[a for a in alarms if a["robot"] == rid] for rid in ids] if alarms else [[]] * n
        intrusions = [ids[i] for i, hit in enumerate(intruded) if hit]
        comp = int(self._env.state.compromised[0])
        driven = out.driven is not None and bool(out.driven[0])  # it drove its robot this step
        readable = self.infos == "readable"

        def count(x: list) -> list | int:
            return x if readable else len(x)

        infos: dict[str, dict] = {
            rid: {
                "t": t,
                "alarms": count(mine[i]),
                "intruded": bool(intruded[i]),
                "tasks_served": count(served_by[i]),
                "cbf_intervened": bool(intervened[i]),
                "cbf_infeasible": bool(infeasible[i]),
                "driven": bool(driven and i == comp),
            }
            for i, rid in enumerate(ids)
        }
        infos[ATTACKER] = {
            "t": t,
            "alarms": count(alarms),
            "compromised": self._compromised_id() if readable else comp,
            "intrusions": count(intrusions),
            "engaged": bool(self._env.engaged[0]),
        }
        return infos


def parallel_env(
    scenario: Scenario | str | None = None,
    plan: Plan | str | None = None,
    *,
    homogeneous: bool = False,
    **options: Any,
) -> SecEnvParallel | HomogeneousParallel:
    """The PettingZoo parallel env (see :mod:`secenv.env.batched` for the options);
    ``homogeneous=True``: one observation and one action space for every agent, padded
    (:mod:`secenv.env.homogeneous`)."""
    from secenv.env.homogeneous import padded_if

    return padded_if(homogeneous, SecEnvParallel(scenario, plan, **options))


def env(
    scenario: Scenario | str | None = None,
    plan: Plan | str | None = None,
    *,
    homogeneous: bool = False,
    **options: Any,
) -> Any:
    """The AEC version, through PettingZoo's ``parallel_to_aec`` conversion, with each action
    checked at its agent's own turn (the conversion buffers actions, so the parallel env
    would see a bad one only at the last agent's turn); ``homogeneous`` as in
    :func:`parallel_env`."""
    from pettingzoo.utils.conversions import parallel_to_aec
    from pettingzoo.utils.wrappers import BaseWrapper

    class CheckedAEC(BaseWrapper):
        def step(self, action: Any) -> None:
            agent = self.agent_selection
            dead = self.terminations.get(agent) or self.truncations.get(agent)
            if action is not None and not dead:
                check_agent_action(action, agent, self.action_space(agent).shape[0])
            super().step(action)

    par = parallel_env(scenario, plan, homogeneous=homogeneous, **options)
    return CheckedAEC(parallel_to_aec(par))
