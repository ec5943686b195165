"""The attacker's SB3 vector env over a family of plans: a plan drawn per episode.

A policy trained on one plan can memorize it; one trained on a family, with the plan drawn per
episode, must read the plan from what its view shows (issue 31 item 4). The env runs
``num_envs = slots * per_slot`` episodes: ``slots`` batched cores
(:class:`~secenv.env.BatchedEnv`) of ``per_slot`` episodes each. A slot's episodes start
together and end together (at its plan's horizon; horizons differ between plans, so slots end
at different steps), and the slot then draws its next plan, uniformly from ``plans``, with
replacement (two slots may run the same plan: each takes its own core of it). Observations are
the relative view (:mod:`secenv.env.relative`), the same shape on every plan; actions,
rewards and outcomes are the attacker's of :class:`~secenv.env.attacker.AttackerVecEnv`, and
so is the autoreset, SB3-style.

Reproducible from ``seed``: slot ``s`` draws from its own stream (child ``s`` of
``numpy.random.SeedSequence(seed)``), per slot-episode the plan's index and then ``per_slot``
episode seeds, so the plans and episodes a slot runs do not depend on the others, nor on the
actions. An episode with plan ``p`` and seed ``e`` is the episode
``AttackerEnv(plan=plans[p], observation="relative", ...).reset(seed=e)`` steps through with
the same actions. The info of a finished episode holds ``plan`` (its index in ``plans``) and
``episode_seed`` besides the outcome; :attr:`AttackerFamilyVecEnv.plan_index` says which plan
each entry runs now.

Each plan is compiled once (:func:`secenv.sim.compiled.compile_plan` caches by content) and
its cores are kept for reuse (at most ``slots`` per plan, built on first draw).

Throughput: a step costs about what a single-plan env of ``per_slot`` episodes costs, once per
slot. One slot (``per_slot`` defaults to ``num_envs``) steps as fast as the single-plan env of
the same batch; more slots run more plans side by side at the cost of smaller batches
(``benchmarks/family_env.py``). Over a PPO rollout a slot runs many plans either way (one per
horizon, some 20 steps on the generated families).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from secenv.env.actions import check_batch_action
from secenv.env.attacker import (
    InProcessVecEnv,
    _check_attacker,
    observation_option,
    outcome_info,
)
from secenv.env.batched import BatchedEnv
from secenv.env.layout import ObservationLayout
from secenv.env.relative import RELATIVE_BOUND, RelativeView, check_view, relative_layout
from secenv.env.strike import StrikeAction, attacker_action_option, strike_start_option
from secenv.errors import ConfigError, check_int
from secenv.plan import Plan
from secenv.sim.seeding import check_seed

#: one slot's core: the batched env, the plan's relative view, the strike (or None)
_Core = tuple[BatchedEnv, RelativeView, StrikeAction | None]


class AttackerFamilyVecEnv(InProcessVecEnv):
    """SB3 vector env of attacker episodes over ``plans``, a plan drawn per slot-episode
    (module docstring). ``attacker_view=k`` and ``regions`` shape the relative view;
    ``attacker_action="strike"`` (and ``strike_start``) gives the one-entry strike action of
    :mod:`secenv.env.strike`, one per core; the other options are
    :class:`~secenv.env.BatchedEnv`'s (``compromised``, ``defender``, ``attacker_shaping``,
    ...), the same for every plan."""

    def __init__(
        self,
        plans: Sequence[Plan],
        num_envs: int = 64,
        per_slot: int | None = None,
        seed: int = 0,
        attacker_view: int = 1,
        **options: Any,
    ) -> None:
        plans = list(plans)
        if not plans or not all(isinstance(p, Plan) for p in plans):
            raise ConfigError("plans must be a non-empty sequence of Plan objects")
        check_int("num_envs", num_envs, 1)
        per_slot = num_envs if per_slot is None else per_slot
        check_int("per_slot", per_slot, 1)
        if num_envs % per_slot:
            raise ConfigError(
                f"num_envs ({num_envs}) must be a multiple of per_slot ({per_slot}): "
                "slots of per_slot episodes"
            )
        _check_attacker(**options)
        options = dict(options)
        self.action_kind = attacker_action_option(options)
        self.strike_start = strike_start_option(options, self.action_kind)
        if "robots" in options:
            raise ConfigError("robots: the family env runs the defender (robot counts differ)")
        options = {"observation": "relative", **options}
        kind, regions = observation_option(options)
        if kind != "relative":
            raise ConfigError("the family env's observation is the relative view only")
        self.k, self.regions = check_view(attacker_view, regions)
        self.plans = plans
        self.options = {**options, "attacker_view": self.k}
        self.per_slot, self.slots = int(per_slot), int(num_envs) // int(per_slot)
        #: the observation's named fields (the same for every plan)
        self.attacker_layout: ObservationLayout = relative_layout(self.k, self.regions)
        obs_space = spaces.Box(
            -RELATIVE_BOUND, RELATIVE_BOUND, (self.attacker_layout.size,), np.float32
        )
        self.render_mode = None
        self._dim = 1 if self.action_kind == "strike" else 3
        act_space = spaces.Box(-1.0, 1.0, (self._dim,), np.float32)
        super().__init__(int(num_envs), obs_space, act_space)
        self._idle: dict[int, list[_Core]] = {}
        self._views: dict[int, RelativeView] = {}
        self._slot_env: list[_Core | None] = [None] * self.slots
        #: ``(num_envs,)`` the index in :attr:`plans` of the plan each entry runs (-1 before
        #: :meth:`reset`)
        self.plan_index = np.full(self.num_envs, -1, dtype=np.int64)
        #: ``(num_envs,)`` the seed of each entry's current episode
        self.episode_seed = np.zeros(self.num_envs, dtype=np.int64)
        self._actions: NDArray[np.float64] | None = None
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, dtype=np.int64)
        self.seed(seed)

    # --- plans and seeds ----------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Restart every slot's stream from ``seed`` (from the next draw: call :meth:`reset`)."""
        self._seed = check_seed(seed)
        children = np.random.SeedSequence(self._seed).spawn(self.slots)
        self._rngs = [np.random.default_rng(c) for c in children]
        return [seed] * self.num_envs

    def _draw(self, s: int) -> tuple[int, list[int]]:
        """Slot ``s``'s next plan index and its ``per_slot`` episode seeds."""
        rng = self._rngs[s]
        p = int(rng.integers(len(self.plans)))
        return p, [int(e) for e in rng.integers(0, 2**31, self.per_slot)]

    def _core(self, p: int) -> _Core:
        idle = self._idle.setdefault(p, [])
        if idle:
            return idle.pop()
        env = BatchedEnv(plan=self.plans[p], batch_size=self.per_slot, **self.options)
        view = self._views.get(p)
        if view is None:
            view = self._views[p] = RelativeView(env.plan, self.k, self.regions)
        strike = StrikeAction(env, self.strike_start) if self.action_kind == "strike" else None
        return env, view, strike

    def _rows(self, s: int) -> slice:
        return slice(s * self.per_slot, (s + 1) * self.per_slot)

    def _start(self, s: int) -> NDArray[np.float32]:
        """Slot ``s`` draws its next plan and starts its episodes; their first observations."""
        old = self._slot_env[s]
        if old is not None:
            self._idle[int(self.plan_index[s * self.per_slot])].append(old)
        p, seeds = self._draw(s)
        env, view, strike = core = self._core(p)
        self._slot_env[s] = core
        rows = self._rows(s)
        self.plan_index[rows] = p
        self.episode_seed[rows] = seeds
        self._ret[rows] = 0.0
        self._len[rows] = 0
        out = env.reset(seeds)
        if strike is not None:
            strike.reset(seeds=seeds)
        return view(out.attacker_obs)

    # --- the VecEnv ---------------------------------------------------------------------------
    def reset(self) -> NDArray[np.float32]:
        """New episodes in every slot, each slot's next plan drawn (the streams go on, as
        :class:`~secenv.env.attacker.AttackerVecEnv`'s do; :meth:`seed` restarts them)."""
        obs = np.zeros((self.num_envs, self.attacker_layout.size), np.float32)
        for s in range(self.slots):
            obs[self._rows(s)] = self._start(s)
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = check_batch_action(actions, (self.num_envs, self._dim), "attacker")

    def step_wait(
        self,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_async() first")
        obs = np.zeros((self.num_envs, self.attacker_layout.size), np.float32)
        rew = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for s in range(self.slots):
            core = self._slot_env[s]
            if core is None:
                raise RuntimeError("call reset() before step()")
            env, view, strike = core
            rows = self._rows(s)
            act = self._actions[rows]
            out = env.step_checked(None, act if strike is None else strike(act))
            rew[rows] = out.attacker_reward
            self._ret[rows] += out.attacker_reward
            self._len[rows] += 1
            feats = view(out.attacker_obs)
            if out.done.all():
                outcome = env.core.outcome(env.state)
                for j in range(self.per_slot):
                    g = s * self.per_slot + j
                    infos[g] = {
                        "terminal_observation": feats[j].copy(),
                        **outcome_info(outcome, j),
                        "plan": int(self.plan_index[g]),
                        "episode_seed": int(self.episode_seed[g]),
                        "episode": {"r": float(self._ret[g]), "l": int(self._len[g])},
                    }
                dones[rows] = True
                feats = self._start(s)
            elif out.done.any():  # pragma: no cover - a fixed horizon ends a slot at once
                raise RuntimeError("episodes of one slot ended at different steps")
            obs[rows] = feats
        self._actions = None
        return obs, rew, dones, infos
