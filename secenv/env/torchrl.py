"""A batched TorchRL env: ``B`` episodes of one plan in one TensorDict, over :class:`BatchedEnv`.

TorchRL's ``PettingZooWrapper`` takes :func:`secenv.parallel_env` as it is, one episode per
env. This view steps ``B`` episodes at once with no per-episode Python loop: one
:class:`~secenv.env.batched.BatchedEnv` under TorchRL's ``EnvBase``, with the multi-agent key
layout TorchRL's MAPPO/IPPO parts use:

* ``("robots", "observation")`` ``(B, N, Dr)``, ``("robots", "action")`` ``(B, N, 2)``,
  ``("robots", "reward")`` ``(B, N, 1)``;
* ``("attacker", "observation")`` ``(B, 1, Da)``, ``("attacker", "action")`` ``(B, 1, 3)``,
  ``("attacker", "reward")`` ``(B, 1, 1)``;
* ``"state"`` ``(B, Ds)``: the global state (:attr:`BatchedEnv.state_layout`);
* ``done`` / ``terminated`` / ``truncated`` ``(B, 1)``, and per group (``("robots", "done")``
  ``(B, N, 1)``, ...): every agent of an episode ends together, at the horizon (``terminated``;
  ``truncated`` is always false).

Actions are clipped to ``[-1, 1]`` and checked as everywhere (:mod:`secenv.env.actions`;
shapes exactly as above). Resets: a full reset draws ``B`` episode seeds from the env's seed
(:meth:`set_seed`); a partial reset (``"_reset"`` set for some entries, at the root as TorchRL's
collectors send it after ``done``, or in a group) starts new episodes in those entries only.

:class:`SecEnvRobotsTorch` is the robots' own view batched (the TorchRL form of
:func:`secenv.robots_env`): the group ``"robots"`` only, the attacker played by a registered
policy, and per-step metrics under ``info`` keys (module of the BenchMARL task,
:mod:`baselines.defenders.benchmarl_task`).

Needs ``torchrl`` (the ``torchrl`` extra, in ``dev``); ``import secenv`` does not import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from secenv.contracts import as_attacker_policy
from secenv.env.actions import check_batch_action
from secenv.env.batched import BatchedEnv, StepOutput
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.sim.seeding import check_seed


class SecEnvTorch(EnvBase):
    """``B`` episodes of a plan as one batched TorchRL env (module docstring)."""

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        batch_size: int = 64,
        seed: int = 0,
        **options: Any,
    ) -> None:
        self.core = BatchedEnv(scenario, plan, batch_size=batch_size, **options)
        super().__init__(batch_size=torch.Size([batch_size]), device="cpu")
        B, N = batch_size, self.core.n
        dr, da = self.core.robot_obs_dim, self.core.attacker_obs_dim
        ds = self.core.state_layout.size
        bound = float(self.core.obs_bound)

        def box(shape: tuple[int, ...], low: float, high: float) -> Bounded:
            return Bounded(low, high, shape, dtype=torch.float32)

        def done(shape: tuple[int, ...]) -> Composite:
            flag = Categorical(2, (*shape, 1), dtype=torch.bool)
            return Composite(
                done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=shape
            )

        self.observation_spec = Composite(
            robots=Composite(observation=box((B, N, dr), -bound, bound), shape=(B, N)),
            attacker=Composite(observation=box((B, 1, da), -bound, bound), shape=(B, 1)),
            state=Unbounded((B, ds), dtype=torch.float32),
            shape=(B,),
        )
        self.action_spec = Composite(
            robots=Composite(action=box((B, N, 2), -1.0, 1.0), shape=(B, N)),
            attacker=Composite(action=box((B, 1, 3), -1.0, 1.0), shape=(B, 1)),
            shape=(B,),
        )
        self.reward_spec = Composite(
            robots=Composite(reward=Unbounded((B, N, 1)), shape=(B, N)),
            attacker=Composite(reward=Unbounded((B, 1, 1)), shape=(B, 1)),
            shape=(B,),
        )
        root = done((B,))
        self.done_spec = Composite(
            done=root["done"],
            terminated=root["terminated"],
            truncated=root["truncated"],
            robots=done((B, N)),
            attacker=done((B, 1)),
            shape=(B,),
        )
        self._seeds = np.random.SeedSequence(check_seed(seed))

    def _next_seeds(self, k: int) -> list[int]:
        return [int(s.generate_state(1)[0]) for s in self._seeds.spawn(k)]

    def _set_seed(self, seed: int | None) -> None:
        self._seeds = np.random.SeedSequence(check_seed(seed))

    def _observe(self, ended: NDArray[np.bool_], robot_obs: Any, attacker_obs: Any) -> TensorDict:
        B, N = self.core.batch_size, self.core.n
        done = torch.from_numpy(np.asarray(ended, dtype=bool)).reshape(B, 1)
        never = torch.zeros_like(done)

        def flags(k: int) -> dict[str, torch.Tensor]:
            d = done[:, None, :].expand(B, k, 1).clone()
            return {"done": d, "terminated": d.clone(), "truncated": torch.zeros_like(d)}

        robots = TensorDict(
            {"observation": torch.from_numpy(robot_obs), **flags(N)}, batch_size=(B, N)
        )
        attacker = TensorDict(
            {"observation": torch.from_numpy(attacker_obs)[:, None], **flags(1)},
            batch_size=(B, 1),
        )
        return TensorDict(
            {
                "robots": robots,
                "attacker": attacker,
                "state": torch.from_numpy(self.core.global_state()),
                "done": done,
                "terminated": done.clone(),
                "truncated": never,
            },
            batch_size=self.batch_size,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        B = self.core.batch_size
        mask = None
        if tensordict is not None:  # "_reset" at the root or per group (any agent: the entry)
            for key in ("_reset", ("robots", "_reset"), ("attacker", "_reset")):
                flag = tensordict.get(key, None)
                if flag is not None:
                    entry = flag.reshape(B, -1).any(dim=1).numpy()
                    mask = entry if mask is None else mask | entry
        if mask is None or not self.core.started or mask.all():
            out = self.core.reset(self._next_seeds(self.core.batch_size))
            return self._observe(out.done, out.robot_obs, out.attacker_obs)
        robot_obs, attacker_obs = self.core.reset_entries(mask, self._next_seeds(int(mask.sum())))
        return self._observe(self.core.state.t >= self.core.T, robot_obs, attacker_obs)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        B, N = self.core.batch_size, self.core.n
        ra = check_batch_action(tensordict["robots", "action"].detach().numpy(), (B, N, 2), "robot")
        aa = check_batch_action(
            tensordict["attacker", "action"].detach().numpy(), (B, 1, 3), "attacker"
        )[:, 0]
        out = self.core.step_checked(ra, aa)
        td = self._observe(out.done, out.robot_obs, out.attacker_obs)
        td["robots", "reward"] = torch.from_numpy(out.robot_reward.astype(np.float32))[..., None]
        td["attacker", "reward"] = torch.from_numpy(out.attacker_reward.astype(np.float32)).reshape(
            B, 1, 1
        )
        return td


#: per-robot metrics of a step, under ``("robots", "info")`` (each ``(B, N, 1)``)
ROBOT_INFO = ("served", "alarms", "cbf_intervened")
#: per-episode outcomes, under ``"info"`` (each ``(B, 1)``), set at the step the episode ends
EPISODE_INFO = ("undetected", "false_alarm")


class SecEnvRobotsTorch(EnvBase):
    """The robots' own view as a batched TorchRL env: ``B`` episodes, one group ``"robots"``,
    the attacker played by ``attacker`` (a name of :data:`secenv.registry.attackers` or a
    policy, :class:`secenv.contracts.AttackerPolicy`), as in :func:`secenv.robots_env`.

    Keys: ``("robots", "observation")`` ``(B, N, Dr)``, ``("robots", "action")`` ``(B, N, 2)``,
    ``("robots", "reward")`` ``(B, N, 1)`` (the env's robot reward), ``"state"`` ``(B, Ds)``,
    the done flags as in :class:`SecEnvTorch`, and the metrics of each step: per robot
    ``("robots", "info", k)`` for ``k`` in :data:`ROBOT_INFO` (tasks it served, alarms naming
    it, whether the CBF filter changed its command) and per entry ``("info", k)`` for ``k`` in
    :data:`EPISODE_INFO` (the outcome of :meth:`secenv.sim.core.SimCore.outcome`, at the step
    the episode ends; 0 before). The filter, the certifier and the monitor are the env's: the
    robots' actions are requests like any trainer's (:mod:`secenv.env.robots`).

    The attacker is told its episodes' seeds (``seed_episodes``) at every reset; every entry
    ends at the horizon at the same step, so TorchRL's collectors reset the whole batch at once.
    """

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        attacker: Any = "honest",
        batch_size: int = 64,
        seed: int = 0,
        **options: Any,
    ) -> None:
        self.core = BatchedEnv(scenario, plan, batch_size=batch_size, **options)
        super().__init__(batch_size=torch.Size([batch_size]), device="cpu")
        if isinstance(attacker, str):
            from secenv import registry

            factory = registry.attackers.get(attacker)
            if not callable(factory):
                raise ValueError(f"attacker {attacker!r} is not a factory plan -> policy")
            attacker = factory(self.core.plan)
        elif not callable(attacker):
            raise ValueError(f"attacker must be a registered name or a policy, got {attacker!r}")
        self.attacker = as_attacker_policy(attacker)
        B, N = batch_size, self.core.n
        dr, ds = self.core.robot_obs_dim, self.core.state_layout.size
        bound = float(self.core.obs_bound)
        flag = Categorical(2, (B, N, 1), dtype=torch.bool)
        self.observation_spec = Composite(
            robots=Composite(
                observation=Bounded(-bound, bound, (B, N, dr), dtype=torch.float32),
                info=Composite(
                    {k: Unbounded((B, N, 1), dtype=torch.float32) for k in ROBOT_INFO},
                    shape=(B, N),
                ),
                shape=(B, N),
            ),
            info=Composite(
                {k: Unbounded((B, 1), dtype=torch.float32) for k in EPISODE_INFO}, shape=(B,)
            ),
            state=Unbounded((B, ds), dtype=torch.float32),
            shape=(B,),
        )
        self.action_spec = Composite(
            robots=Composite(
                action=Bounded(-1.0, 1.0, (B, N, 2), dtype=torch.float32), shape=(B, N)
            ),
            shape=(B,),
        )
        self.reward_spec = Composite(
            robots=Composite(reward=Unbounded((B, N, 1)), shape=(B, N)), shape=(B,)
        )
        root = Categorical(2, (B, 1), dtype=torch.bool)
        self.done_spec = Composite(
            done=root,
            terminated=root.clone(),
            truncated=root.clone(),
            robots=Composite(
                done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(B, N)
            ),
            shape=(B,),
        )
        self._seeds = np.random.SeedSequence(check_seed(seed))
        self._episode_seeds = np.zeros(B, dtype=np.int64)
        self._attacker_obs: NDArray[np.float32] | None = None

    @property
    def group_map(self) -> dict[str, list[str]]:
        """The one agent group: every robot, in plan order."""
        return {"robots": list(self.core.robot_ids)}

    def _next_seeds(self, k: int) -> list[int]:
        return [int(s.generate_state(1)[0]) for s in self._seeds.spawn(k)]

    def _set_seed(self, seed: int | None) -> None:
        self._seeds = np.random.SeedSequence(check_seed(seed))

    def _observe(self, out: StepOutput | None, robot_obs: Any, attacker_obs: Any) -> TensorDict:
        B, N = self.core.batch_size, self.core.n
        st = self.core.state
        ended = st.t >= self.core.T
        done = torch.from_numpy(ended).reshape(B, 1)
        self._attacker_obs = attacker_obs
        info = {k: np.zeros((B, N), dtype=np.float32) for k in ROBOT_INFO}
        episode = {k: np.zeros(B, dtype=np.float32) for k in EPISODE_INFO}
        if out is not None and out.result is not None:
            res = out.result
            if np.count_nonzero(res.served):
                bi, mi = np.nonzero(res.served)
                np.add.at(info["served"], (bi, st.tasks.served_by[bi, mi]), 1.0)
            info["alarms"] = res.alarm_counts(N).astype(np.float32)
            if out.cbf_intervened is not None:
                info["cbf_intervened"] = out.cbf_intervened.astype(np.float32)
            if ended.any():
                outcome = self.core.core.outcome(st)
                episode["undetected"] = np.where(ended, outcome.undetected, 0.0).astype(np.float32)
                episode["false_alarm"] = np.where(ended, outcome.false_alarm, 0.0).astype(
                    np.float32
                )
        d = done[:, None, :].expand(B, N, 1).clone()
        robots = TensorDict(
            {
                "observation": torch.from_numpy(robot_obs),
                "info": TensorDict(
                    {k: torch.from_numpy(v)[..., None] for k, v in info.items()},
                    batch_size=(B, N),
                ),
                "done": d,
                "terminated": d.clone(),
                "truncated": torch.zeros_like(d),
            },
            batch_size=(B, N),
        )
        return TensorDict(
            {
                "robots": robots,
                "info": TensorDict(
                    {k: torch.from_numpy(v)[:, None] for k, v in episode.items()},
                    batch_size=(B,),
                ),
                "state": torch.from_numpy(self.core.global_state()),
                "done": done,
                "terminated": done.clone(),
                "truncated": torch.zeros_like(done),
            },
            batch_size=self.batch_size,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        B = self.core.batch_size
        mask = None
        if tensordict is not None:
            for key in ("_reset", ("robots", "_reset")):
                flag = tensordict.get(key, None)
                if flag is not None:
                    entry = flag.reshape(B, -1).any(dim=1).numpy()
                    mask = entry if mask is None else mask | entry
        if mask is None or not self.core.started or mask.all():
            seeds = self._next_seeds(B)
            self._episode_seeds[:] = seeds
            out = self.core.reset(seeds)
            robot_obs, attacker_obs = out.robot_obs, out.attacker_obs
        else:
            seeds = self._next_seeds(int(mask.sum()))
            self._episode_seeds[mask] = seeds
            robot_obs, attacker_obs = self.core.reset_entries(mask, seeds)
        self.attacker.seed_episodes([int(s) for s in self._episode_seeds])
        return self._observe(None, robot_obs, attacker_obs)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        B, N = self.core.batch_size, self.core.n
        if self._attacker_obs is None:
            raise RuntimeError("call reset() before step()")
        ra = check_batch_action(tensordict["robots", "action"].detach().numpy(), (B, N, 2), "robot")
        aa = check_batch_action(
            np.asarray(self.attacker(self._attacker_obs), dtype=np.float64), (B, 3), "attacker"
        )
        out = self.core.step_checked(ra, aa)
        td = self._observe(out, out.robot_obs, out.attacker_obs)
        td["robots", "reward"] = torch.from_numpy(out.robot_reward.astype(np.float32))[..., None]
        return td
