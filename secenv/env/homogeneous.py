"""One observation space and one action space for every agent: the padded parallel env.

The robots and the attacker of :func:`secenv.parallel_env` have spaces of their own (a robot:
``Box(2,)`` actions and ``Dr`` observations; the attacker: ``Box(3,)`` actions and ``Da``
observations). Libraries that stack every agent into one vector env, or share one policy
between agents, need a single pair of spaces: SuperSuit's ``pettingzoo_env_to_vec_env_v1``
(and ``concat_vec_envs_v1`` on top), Tianshou's ``PettingZooEnv``. ``homogeneous(env)`` (or
``secenv.parallel_env(homogeneous=True)``, ``secenv.env(homogeneous=True)`` for the AEC
version, ``secenv.make(ID, homogeneous=True)``) gives every agent

* observations ``Box(D + 1,)``, ``D = max(Dr, Da)``: the agent's own observation, unchanged,
  then zeros up to ``D``, then one entry naming the kind of agent, :data:`ROBOT` (0) or
  :data:`ATTACKER_KIND` (1). The bounds are the env's ``[-b, b]`` on the first ``D`` entries
  and ``[0, 1]`` on the last, the same for every agent;
* actions ``Box(-1, 1, (3,))``: the attacker's ``[vx, vy, engage]`` as before, a robot's
  ``[vx, vy, ignored]`` (its third entry is dropped, so it changes nothing). The rules of
  :mod:`secenv.env.actions` hold for all three entries (three finite real numbers); ``None``
  still lets a robot follow the defender.

Everything else (rewards, terminations, truncations, infos, ``state()``, ``render()``, the
layouts, ``alarms()``, ``plan``) is the wrapped env's; ``unwrapped`` is the wrapped env. The
padding is SuperSuit's ``pad_observations_v0`` and ``pad_action_space_v0`` (tested against
them) plus the kind entry, written out here so that it needs no SuperSuit; SuperSuit's own
``agent_indicator_v0`` cannot name secenv's kinds (it wants ``<type>_<n>`` names).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from secenv.env.actions import check_agent_action
from secenv.env.parallel import ATTACKER, SecEnvParallel
from secenv.errors import check_bool

#: the last observation entry of a robot
ROBOT = 0.0
#: the last observation entry of the attacker
ATTACKER_KIND = 1.0
#: every agent's action size (the attacker's)
ACTION_DIM = 3


class HomogeneousParallel(BaseParallelWrapper):
    """:class:`SecEnvParallel` with one observation and one action space for every agent
    (see the module docstring)."""

    def __init__(self, env: SecEnvParallel) -> None:
        if not isinstance(env, SecEnvParallel):
            raise TypeError(
                f"homogeneous() wraps a secenv parallel env (secenv.parallel_env()), got "
                f"{type(env).__name__}"
            )
        super().__init__(env)
        self.env: SecEnvParallel = env
        inner = {a: env.observation_space(a) for a in env.possible_agents}
        #: the padded size ``D`` (the observation is ``D + 1`` long)
        self.padded_dim = max(s.shape[0] for s in inner.values())
        bound = float(env.observation_space(ATTACKER).high.max())
        low = np.full(self.padded_dim + 1, -bound, np.float32)
        high = np.full(self.padded_dim + 1, bound, np.float32)
        low[-1], high[-1] = 0.0, 1.0
        obs_box = spaces.Box(low, high, dtype=np.float32)
        act_box = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_spaces = dict.fromkeys(env.possible_agents, obs_box)
        self.action_spaces = dict.fromkeys(env.possible_agents, act_box)
        self._kind = {a: ATTACKER_KIND if a == ATTACKER else ROBOT for a in env.possible_agents}

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._pad(obs), infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terminations, truncations, infos = self.env.step(self._cut(actions))
        return self._pad(obs), rewards, terminations, truncations, infos

    def _pad(self, obs: dict[str, NDArray[np.float32]]) -> dict[str, NDArray[np.float32]]:
        out = {}
        for agent, o in obs.items():
            row = np.zeros(self.padded_dim + 1, np.float32)
            row[: len(o)] = o
            row[-1] = self._kind[agent]
            out[agent] = row
        return out

    def _cut(self, actions: dict[str, Any]) -> dict[str, Any]:
        """Each action checked as ``(3,)``; a robot's cut to its ``(vx, vy)``."""
        out = {}
        for agent, a in actions.items():
            if a is None or agent not in self._kind:  # no action / the env names the unknown
                out[agent] = a
                continue
            a = check_agent_action(a, agent, ACTION_DIM)
            out[agent] = a if agent == ATTACKER else a[:2]
        return out


def homogeneous(env: SecEnvParallel) -> HomogeneousParallel:
    """``env`` with one observation and one action space for every agent (module docstring)."""
    return HomogeneousParallel(env)


def padded_if(flag: bool, env: SecEnvParallel) -> SecEnvParallel | HomogeneousParallel:
    """``homogeneous(env)`` where ``flag`` (the factories' ``homogeneous=`` option, ``True``
    or ``False`` only), else ``env``."""
    check_bool("homogeneous", flag)
    return HomogeneousParallel(env) if flag else env
