"""The attacker's views: a single-agent Gymnasium env and an SB3 ``VecEnv`` over the batch.

Robots follow their plan (reference tracking through the CBF filter) under the built-in
defender, or a robots policy given as ``robots=`` (for instance learned robots, to train an
attacker against them): robot observations ``(B, N, Dr)`` to actions ``(B, N, 2)``, a NaN row
leaving that robot to the defender (:class:`secenv.contracts.RobotsPolicy`); the CBF filter and
the checks are the same either way. The learner is the attacker, with the observation, action
``[vx, vy, engage]`` and reward of :mod:`secenv.env.batched`. Episodes always have a
compromised robot: drawn per episode from the scenario's attacker settings
(``compromised="scenario"``, default) or fixed by name.

:class:`AttackerVecEnv` steps ``num_envs`` episodes in one :class:`BatchedEnv` (no subprocesses,
no SuperSuit) and resets finished entries on its own, SB3-style: the returned observation of a
finished entry is the first of its next episode and ``infos[i]["terminal_observation"]`` holds
the last one. The info of a finished episode also holds its outcome
(:meth:`secenv.sim.core.SimCore.outcome`): ``undetected_intrusion``, ``detected`` (the attacker
drove its robot and an alarm named it) and ``attempted`` (it drove its robot at least once).

Both take ``observation="relative"`` (with ``attacker_view=k`` and ``regions=R``): the
fixed-size relative view of :mod:`secenv.env.relative` instead of the env's attacker
observation, the same shape on every plan (what :class:`secenv.env.family.AttackerFamilyVecEnv`
trains on, so a policy trained on a family runs here on any one plan of it).

Both take ``attacker_action="strike"``: a one-entry action, the decision when to strike (the
env then drives the robot at the nearest forbidden point until it enters, and hands it back),
instead of ``[vx, vy, engage]``, and ``strike_components=("lean", "return")``: one more entry
each, a lean to the edge of the next check's disk before the strike and a return to the next
check after it (:mod:`secenv.env.strike`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv

from secenv.contracts import RobotsPolicy, as_robots_policy
from secenv.env.actions import check_batch_action
from secenv.env.batched import BatchedEnv, StepOutput
from secenv.env.layout import ObservationLayout
from secenv.env.relative import DEFAULT_REGIONS, RELATIVE_BOUND, RelativeView, check_view
from secenv.env.strike import (
    StrikeAction,
    attacker_action_option,
    strike_components_option,
    strike_start_option,
)
from secenv.errors import ConfigError
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.sim.seeding import check_seed


def outcome_info(outcome: Any, i: int) -> dict[str, bool]:
    """The episode-end info of entry ``i``: the core's outcome rule
    (:meth:`~secenv.sim.core.SimCore.outcome`), the same keys in every attacker env."""
    return {
        "undetected_intrusion": bool(outcome.undetected[i]),
        "detected": bool(outcome.detected[i]),
        "attempted": bool(outcome.attempted[i]),
    }


def _spaces(
    env: BatchedEnv, relative: RelativeView | None = None, action_dim: int = 3
) -> tuple[spaces.Box, spaces.Box]:
    act = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)
    if relative is not None:
        bound = RELATIVE_BOUND
        return spaces.Box(-bound, bound, (relative.layout.size,), np.float32), act
    obs = spaces.Box(-env.obs_bound, env.obs_bound, (env.attacker_obs_dim,), np.float32)
    return obs, act


def observation_option(options: dict[str, Any]) -> tuple[str, int]:
    """Take ``observation`` (``"env"``, default: the env's attacker observation, or
    ``"relative"``) and ``regions`` out of ``options``; ``regions`` only with
    ``"relative"``."""
    kind = options.pop("observation", "env")
    if kind not in ("env", "relative"):
        raise ValueError(f"observation must be 'env' or 'relative', got {kind!r}")
    if "regions" in options and kind != "relative":
        raise ValueError("regions: the number of regions of observation='relative' only")
    return kind, options.pop("regions", DEFAULT_REGIONS)


def _relative(env: BatchedEnv, kind: str, regions: int) -> RelativeView | None:
    if kind != "relative":
        return None
    return RelativeView(env.plan, env.attacker_view, regions)


def _check_attacker(**options: Any) -> None:
    if options.get("compromised", "scenario") is None:
        raise ValueError("the attacker views need a compromised robot")
    if "batch_size" in options:
        raise ValueError(
            "batch_size: AttackerEnv runs one episode; AttackerVecEnv(num_envs, ...) steps "
            "num_envs episodes at once (secenv.env.BatchedEnv(..., batch_size=B) for the core)"
        )


def _robot_actions(
    env: BatchedEnv, robots: RobotsPolicy | None, obs: NDArray[np.float32] | None
) -> Any:
    """The robots policy's actions on ``obs``, checked (``None``: the defender drives)."""
    if obs is None:
        raise RuntimeError("call reset() before step()")
    if robots is None:
        return None
    return check_batch_action(robots(obs), (env.batch_size, env.n, 2), "robot")


class AttackerEnv(gym.Env):
    """Single-agent Gymnasium env of the attacker (see the module docstring).

    ``render_mode="rgb_array"``: :meth:`render` returns the frame ``(H, W, 3)`` (``uint8``) of
    the current state, drawn as the PettingZoo env draws it (regions, planned trajectories,
    robots, current windows, alarms), so ``gymnasium.wrappers.RecordVideo`` records episodes.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012 - gymnasium's

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        robots: RobotsPolicy | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        _check_attacker(**options)
        kind, regions = observation_option(options)
        action_kind = attacker_action_option(options)
        strike_start = strike_start_option(options, action_kind)
        components = strike_components_option(options, action_kind)
        always = strike_components_option(options, action_kind, "strike_always")
        if kind == "relative":  # checked before the env is built
            check_view(options.get("attacker_view", "plan"), regions)
        self.render_mode = render_mode
        self._env = BatchedEnv(scenario, plan, batch_size=1, **options)
        self.robots = as_robots_policy(robots, self._env.plan)
        #: the relative view (``observation="relative"``), else ``None``
        self.relative = _relative(self._env, kind, regions)
        #: the strike (``attacker_action="strike"``), else ``None``
        if strike_start == "one_decision":
            raise ConfigError("strike_start='one_decision': an option of AttackerVecEnv only")
        self.strike = (
            StrikeAction(self._env, strike_start, components, always)
            if action_kind == "strike"
            else None
        )
        dim = 3 if self.strike is None else self.strike.dim
        self.observation_space, self.action_space = _spaces(self._env, self.relative, dim)
        self._robot_obs: NDArray[np.float32] | None = None
        self._last: StepOutput | None = None
        self._renderer: Any = None

    @property
    def plan(self) -> Plan:
        """The plan this env runs."""
        return self._env.plan

    @property
    def attacker_layout(self) -> ObservationLayout:
        """The observation's named fields (:mod:`secenv.env.layout`; with
        ``observation="relative"``, :func:`secenv.env.relative.relative_layout`)."""
        if self.relative is not None:
            return self.relative.layout
        return self._env.attacker_layout

    def _obs(self, raw: NDArray[np.float32]) -> NDArray[np.float32]:
        return raw if self.relative is None else self.relative(raw)

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[NDArray[np.float32], dict]:
        seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        out = self._env.reset([seed])
        if self.strike is not None:
            self.strike.reset(seeds=[seed])
        self._robot_obs = out.robot_obs
        self._last = out
        obs = self._obs(out.attacker_obs)[0]
        return obs, {"compromised": int(self._env.state.compromised[0])}

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict]:
        if self.strike is not None:
            if self._robot_obs is None:
                raise RuntimeError("call reset() before step()")
            a = np.asarray(action, dtype=np.float64).reshape(1, self.strike.dim)
            a = self.strike(check_batch_action(a, (1, self.strike.dim), "attacker"))
        else:
            a = np.asarray(action, dtype=np.float64).reshape(1, 3)
        out = self._env.step(_robot_actions(self._env, self.robots, self._robot_obs), a)
        self._robot_obs = out.robot_obs
        self._last = out
        intruded = out.intruded is not None and bool(out.intruded[0].any())  # set by a step
        info = {"alarms": len(out.alarms), "intruded": intruded}
        if out.done[0]:
            info.update(outcome_info(self._env.core.outcome(self._env.state), 0))
        obs = self._obs(out.attacker_obs)[0]
        return (obs, float(out.attacker_reward[0]), bool(out.done[0]), False, info)

    # gymnasium types Env.render with a TypeVar (RenderFrame) of no class parameter, which no
    # concrete frame type matches
    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The current frame (``render_mode="rgb_array"``), or ``None`` without a render
        mode."""
        if self.render_mode is None:
            return None
        if self._last is None:
            raise RuntimeError("call reset() before render()")
        from secenv.viz.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self._env)
        return self._renderer.draw(self._last)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # figures do not pickle; the copy draws anew
        return state


class InProcessVecEnv(VecEnv):
    """What SB3's ``VecEnv`` asks of an env whose episodes all run in this process, over one
    object: attributes and methods are those of :meth:`_target` (the same for every index),
    nothing is wrapped, nothing to close."""

    def _target(self) -> Any:
        return self

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self._target(), attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self._target(), attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
    ) -> list[Any]:
        method = getattr(self._target(), method_name)
        return [method(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


class AttackerVecEnv(InProcessVecEnv):
    """SB3 vector env of ``num_envs`` attacker episodes over one batched core."""

    def __init__(
        self,
        num_envs: int,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        seed: int = 0,
        robots: RobotsPolicy | None = None,
        **options: Any,
    ) -> None:
        _check_attacker(**options)
        kind, regions = observation_option(options)
        action_kind = attacker_action_option(options)
        strike_start = strike_start_option(options, action_kind)
        components = strike_components_option(options, action_kind)
        always = strike_components_option(options, action_kind, "strike_always")
        if kind == "relative":  # checked before the env is built
            check_view(options.get("attacker_view", "plan"), regions)
        self._env = BatchedEnv(scenario, plan, batch_size=num_envs, **options)
        self.robots = as_robots_policy(robots, self._env.plan)
        self._robot_obs: NDArray[np.float32] | None = None
        #: the relative view (``observation="relative"``), else ``None``
        self.relative = _relative(self._env, kind, regions)
        #: the strike (``attacker_action="strike"``), else ``None``
        self.strike = (
            StrikeAction(self._env, strike_start, components, always)
            if action_kind == "strike"
            else None
        )
        self._action_dim = 3 if self.strike is None else self.strike.dim
        #: each step one decision of every episode (``strike_start="one_decision"``)
        self.one_decision = self.strike is not None and strike_start == "one_decision"
        self._raw_actions: NDArray[np.float64] | None = None
        obs, act = _spaces(self._env, self.relative, self._action_dim)
        super().__init__(num_envs, obs, act)
        self._seed_seq = np.random.SeedSequence(check_seed(seed))
        self._actions: NDArray[np.float64] | None = None
        self._episode_return = np.zeros(num_envs)
        self._episode_len = np.zeros(num_envs, dtype=np.int64)

    def _next_seeds(self, k: int) -> list[int]:
        return [int(s.generate_state(1)[0]) for s in self._seed_seq.spawn(k)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seed_seq = np.random.SeedSequence(check_seed(seed))
        return [seed] * self.num_envs

    def reset(self) -> NDArray[np.float32]:
        seeds = self._next_seeds(self.num_envs)
        out = self._env.reset(seeds)
        if self.strike is not None:
            self.strike.reset(seeds=seeds)
        self._robot_obs = out.robot_obs
        self._episode_return[:] = 0
        self._episode_len[:] = 0
        if self.one_decision:
            return self._obs(self._run_until_decision(out))
        return self._obs(out.attacker_obs)

    def _run_until_decision(self, out: StepOutput) -> NDArray[np.float32]:
        """``strike_start="one_decision"``: the honest plans of the round's episodes run to
        its one decision step; the attacker's observation there."""
        assert self.strike is not None
        at = int(self.strike.earliest[0])
        honest = -np.ones((self.num_envs, self.strike.dim))
        while int(self._env.state.t[0]) < at:
            ra = _robot_actions(self._env, self.robots, self._robot_obs)
            out = self._env.step_checked(ra, self.strike(honest))
            self._robot_obs = out.robot_obs
            self._episode_return += out.attacker_reward
        return out.attacker_obs

    def _decide(
        self, actions: NDArray[np.float64]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        """One round of ``strike_start="one_decision"``: the decision, the rest of the
        episodes, their outcomes, and the next round's observations."""
        assert self.strike is not None
        cmd = self.strike(actions)
        ret = np.zeros(self.num_envs)
        while True:
            ra = _robot_actions(self._env, self.robots, self._robot_obs)
            out = self._env.step_checked(ra, cmd)
            self._robot_obs = out.robot_obs
            ret += out.attacker_reward
            if out.done.all():
                break
            cmd = self.strike(-np.ones((self.num_envs, self.strike.dim)))  # read while it waits
        final = self._obs(out.attacker_obs)
        outcome = self._env.core.outcome(self._env.state)
        ret += self._episode_return
        infos = [
            {
                "terminal_observation": final[i].copy(),
                **outcome_info(outcome, i),
                "episode": {"r": float(ret[i]), "l": 1},
            }
            for i in range(self.num_envs)
        ]
        obs = self.reset()
        return obs, ret.astype(np.float32), np.ones(self.num_envs, dtype=bool), infos

    def _obs(self, raw: NDArray[np.float32]) -> NDArray[np.float32]:
        return raw.copy() if self.relative is None else self.relative(raw)

    @property
    def attacker_layout(self) -> ObservationLayout:
        """The observation's named fields (the relative view's with
        ``observation="relative"``); ``get_attr("attacker_layout")`` gives it too."""
        if self.relative is not None:
            return self.relative.layout
        return self._env.attacker_layout

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "attacker_layout":  # this view's, not the core's
            return [self.attacker_layout] * len(self._indices(indices))
        return super().get_attr(attr_name, indices)

    def step_async(self, actions: NDArray[Any]) -> None:
        a = check_batch_action(actions, (self.num_envs, self._action_dim), "attacker")
        if self.one_decision:
            self._raw_actions = a
            return
        self._actions = a if self.strike is None else self.strike(a)

    def step_wait(
        self,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        if self.one_decision:
            if self._raw_actions is None:
                raise RuntimeError("step_async() first")
            a, self._raw_actions = self._raw_actions, None
            return self._decide(a)
        if self._actions is None:
            raise RuntimeError("step_async() first")
        ra = _robot_actions(self._env, self.robots, self._robot_obs)
        out = self._env.step_checked(ra, self._actions)  # checked and clipped by step_async
        self._actions = None
        self._robot_obs = out.robot_obs
        obs = self._obs(out.attacker_obs)
        rew = out.attacker_reward.astype(np.float32)
        dones = out.done.copy()
        self._episode_return += rew
        self._episode_len += 1
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if dones.any():
            outcome = self._env.core.outcome(self._env.state)
            idx = np.flatnonzero(dones)
            for i in idx:
                infos[i] = {
                    "terminal_observation": obs[i].copy(),
                    **outcome_info(outcome, int(i)),
                    "episode": {
                        "r": float(self._episode_return[i]),
                        "l": int(self._episode_len[i]),
                    },
                }
            seeds = self._next_seeds(len(idx))
            robot_fresh, fresh = self._env.reset_entries(dones, seeds)
            if self.strike is not None:
                self.strike.reset(dones, seeds)
            obs[idx] = self._obs(fresh[idx])
            self._robot_obs = robot_fresh
            self._episode_return[idx] = 0
            self._episode_len[idx] = 0
        return obs, rew, dones, infos

    def _target(self) -> Any:
        return self._env
