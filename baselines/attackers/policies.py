"""Scripted attackers acting on the attacker's observation only (the public env API).

Every policy maps a batch of attacker observations ``(B, D)`` (the layout documented in
:mod:`secenv.env.batched`) to actions ``(B, 3)`` ``[vx, vy, engage]``, so it drives
:class:`~secenv.env.BatchedEnv`, the PettingZoo env and the Gymnasium/SB3 views alike.

- :class:`OracleAttacker`: knows the plan (thesis assumption) and executes the security audit's
  optimal attack on its robot's most vulnerable window: honest until the window opens, then the
  attack's per-step route (through the forbidden point and every later check on time), honest
  again after it. Where its robot has no vulnerable window it stays honest throughout
  ("cautious"). Obstacles: the audit's route is straight-line; a window whose per-step route
  crosses an obstacle is skipped (no detour planning yet), so every oracle success is a
  vulnerable window but, with obstacles, not every vulnerable window is used.
- :class:`BoldAttacker`: drives straight at the nearest forbidden region from the start,
  ignoring detection. :class:`RandomAttacker`: uniform random commands, always engaged.
  :class:`HonestAttacker`: never engages.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from secenv.plan import Plan
from secenv.security import audit

Array = NDArray[np.float64]


class _ObsLayout:
    """Slices of the attacker observation for a plan."""

    def __init__(self, plan: Plan) -> None:
        self.n = len(plan.robots)
        self.T = plan.scenario.horizon
        self.n_forbidden = len(plan.scenario.forbidden)

    def time(self, obs: Array) -> NDArray[np.int64]:
        return np.rint(obs[:, 0] * self.T).astype(np.int64)

    def compromised(self, obs: Array) -> NDArray[np.int64]:
        onehot = obs[:, 1 : 1 + self.n]
        return np.where(onehot.max(axis=1) > 0.5, onehot.argmax(axis=1), -1)

    def position(self, obs: Array, robot: NDArray[np.int64]) -> Array:
        pos = obs[:, 2 + self.n : 2 + 3 * self.n].reshape(len(obs), self.n, 2)
        return pos[np.arange(len(obs)), np.maximum(robot, 0)].astype(np.float64)

    def forbidden_offsets(self, obs: Array) -> Array:
        start = 2 + 3 * self.n
        off = obs[:, start : start + 2 * self.n_forbidden]
        return off.reshape(len(obs), self.n_forbidden, 2).astype(np.float64)


class HonestAttacker:
    """Never drives its robot (``plan`` only for the common factory signature)."""

    def __init__(self, plan: Plan) -> None:
        del plan

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        return np.tile([0.0, 0.0, -1.0], (len(obs), 1))


class RandomAttacker:
    """Uniform random velocity commands, always engaged (seeded)."""

    def __init__(self, plan: Plan, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        u = self.rng.uniform(-1.0, 1.0, (len(obs), 2))
        return np.concatenate([u, np.ones((len(obs), 1))], axis=1)


class BoldAttacker:
    """Straight at the nearest forbidden region at full speed, regardless of detection."""

    def __init__(self, plan: Plan) -> None:
        self.layout = _ObsLayout(plan)

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        off = self.layout.forbidden_offsets(obs)  # (B, F, 2)
        if off.shape[1] == 0:
            return np.tile([0.0, 0.0, -1.0], (len(obs), 1))
        d = np.linalg.norm(off, axis=-1)
        k = np.argmin(d, axis=1)
        v = off[np.arange(len(obs)), k]
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        # inside (offset 0): stay there
        u = np.where(n > 1e-12, v / np.maximum(n, 1e-12), 0.0)
        return np.concatenate([u, np.ones((len(obs), 1))], axis=1)


class OracleAttacker:
    """The audit's optimal attack, executed step by step (see the module docstring)."""

    def __init__(self, plan: Plan) -> None:
        self.layout = _ObsLayout(plan)
        self.step_length = plan.scenario.step_length
        obstacles = plan.scenario.obstacle_polygons()
        ids = plan.robot_ids
        #: per robot: (first step, per-step route) of the chosen attack, or None
        self.routes: list[tuple[int, Array] | None] = [None] * len(ids)
        best = [np.inf] * len(ids)
        for w in audit(plan).vulnerable:
            if w.attack is None or not w.attack.realizable:
                continue
            ts, ps = w.attack.steps()
            if any(poly.segment_hits(ps[:-1], ps[1:])[0].any() for poly in obstacles):
                continue  # the straight route is blocked: not used (no detours yet)
            i = ids.index(w.robot)
            if w.margin < best[i]:
                best[i] = w.margin
                self.routes[i] = (int(ts[0]), ps)

    def target_windows(self) -> dict[int, tuple[int, int]]:
        """Robots the oracle would attack with, and the step span of each attack."""
        return {i: (r[0], r[0] + len(r[1]) - 1) for i, r in enumerate(self.routes) if r}

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        b = len(obs)
        t = self.layout.time(obs)
        comp = self.layout.compromised(obs)
        pos = self.layout.position(obs, comp)
        act = np.tile([0.0, 0.0, -1.0], (b, 1))
        for e in range(b):
            route = self.routes[comp[e]] if comp[e] >= 0 else None
            if route is None:
                continue
            t0, ps = route
            k = t[e] - t0
            if 0 <= k < len(ps) - 1:
                u = (ps[k + 1] - pos[e]) / self.step_length
                act[e] = [*(u / max(1.0, float(np.linalg.norm(u)))), 1.0]
        return act
