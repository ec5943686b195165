"""The robots' own PettingZoo view: the attacker is part of the environment.

``secenv.robots_env(plan=..., attacker="oracle", **options)`` is a PettingZoo parallel env whose
agents are the robots only. Every robot has the same observation and action spaces (one agent
group), so tools that need homogeneous agents take it as it is: SuperSuit's
``pettingzoo_env_to_vec_env_v1`` (parameter sharing with SB3; ``examples/supersuit_robots.py``),
Tianshou, or a shared-parameter MAPPO. The full env with the attacker as a second policy is
:func:`secenv.parallel_env`.

* ``attacker``: drives the attacker agent each step, on the attacker's observation. A name of
  :data:`secenv.registry.attackers` (a factory ``plan -> policy``, built once per env), or a
  policy itself (``obs (1, D) -> actions (1, 3)``, :class:`secenv.contracts.AttackerPolicy`).
  Default ``"honest"``: it never engages. Which robot it holds is the env's draw, as in
  :func:`secenv.parallel_env` (the ``compromised`` info).
* **The built-in defender and the trainer.** The trainer's actions drive the robots: a robot
  given an action follows it (through the CBF filter, Sec. 6.5, whose deadline barrier keeps
  it able to meet its next check on its plan and whose obstacle barrier keeps it clear of
  obstacles, whatever the policy does; on a secured plan it so stays out of forbidden
  regions), and the defender neither commands it nor sends it on a deviation, nor makes it the
  verifier of a team-mate's deviation (the environment refuses such requests, and those whose
  verifier is off its plan; a verifier's deadline includes the team-mate's regroup). The
  monitor, the checks and the alarms are the env's, unchanged. A robot left out of the actions
  follows the defender. Measured: ``benchmarks/any_policy.py``, ``docs/results/guarantees.md``.
  With ``team_watch=True`` the promise does not hold: that option checks every step that a
  robot stays within ``d_max`` of its planned companions, which the filter does not enforce.
* The compromised robot stays an agent: while the attacker drives it, its action is not applied
  (info ``driven``), and its reward is the env's robot reward.
* Rewards, observations and infos are those of :func:`secenv.parallel_env` for the robots.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from secenv.contracts import as_attacker_policy
from secenv.env.parallel import ATTACKER, SecEnvParallel
from secenv.plan import Plan
from secenv.scenario import Scenario


class RobotsParallel(ParallelEnv):
    """The robots as agents; the attacker played by a fixed policy (module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {**SecEnvParallel.metadata, "name": "secenv_robots_v0"}

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        plan: Plan | str | None = None,
        attacker: Any = "honest",
        **options: Any,
    ) -> None:
        self.env = SecEnvParallel(scenario, plan, **options)
        self.render_mode = self.env.render_mode
        self.possible_agents = [a for a in self.env.possible_agents if a != ATTACKER]
        self.agents: list[str] = []
        self.observation_spaces = {a: self.env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}
        self.state_space = self.env.state_space
        if isinstance(attacker, str):
            from secenv import registry

            factory = registry.attackers.get(attacker)
            if not callable(factory):
                raise ValueError(f"attacker {attacker!r} is not a factory plan -> policy")
            attacker = factory(self.env.plan)
        elif not callable(attacker):
            raise ValueError(f"attacker must be a registered name or a policy, got {attacker!r}")
        #: the attacker's policy, told each episode's seed (a plain callable ignores it)
        self.attacker = as_attacker_policy(attacker)
        self._attacker_obs: NDArray[np.float32] | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def plan(self) -> Plan:
        return self.env.plan

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.attacker.seed_episodes([self.env.episode_seed])  # a stochastic one draws per episode
        self._attacker_obs = obs.pop(ATTACKER)
        infos.pop(ATTACKER)
        self.agents = list(self.possible_agents)
        return obs, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if self._attacker_obs is None:
            raise RuntimeError("call reset() before step()")
        if ATTACKER in actions:
            raise ValueError("the attacker is played by the env's attacker policy here")
        move = np.asarray(self.attacker(self._attacker_obs[None]), dtype=np.float64)
        obs, rewards, terms, truncs, infos = self.env.step({**actions, ATTACKER: move[0]})
        self._attacker_obs = obs.pop(ATTACKER)
        for d in (rewards, terms, truncs, infos):
            d.pop(ATTACKER)
        self.agents = list(self.env.agents and self.possible_agents)
        return obs, rewards, terms, truncs, infos

    def state(self) -> NDArray[np.float32]:
        return self.env.state()

    def render(self) -> NDArray[np.uint8] | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def attacker_info(self) -> dict[str, Any]:
        """The attacker agent's info of the last step (``compromised``, ``intrusions``, ...)."""
        if self.env._last is None:
            raise RuntimeError("call reset() first")
        return self.env._infos(self.env._last)[ATTACKER]


def robots_env(
    scenario: Scenario | str | None = None,
    plan: Plan | str | None = None,
    attacker: Any = "honest",
    **options: Any,
) -> RobotsParallel:
    """The robots' PettingZoo parallel env (module docstring)."""
    return RobotsParallel(scenario, plan, attacker, **options)
