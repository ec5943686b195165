"""The rewards, as a sum of terms: each term gives the robots ``(B, N)`` and the attacker
``(B,)`` their part of one step's reward.

The environment's rewards are :func:`default_terms` (the options ``attacker_shaping`` and
``info_reward`` switch two of them on), plus the terms of its option ``reward_terms``: objects
with ``__call__(env, result)`` (:class:`secenv.contracts.RewardTerm`) or names of
:data:`secenv.registry.rewards`. A new reward is a new term, not an edit of the env.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.vectors import norm2

if TYPE_CHECKING:
    from secenv.env.batched import BatchedEnv
    from secenv.sim.core import StepResult

Array = NDArray[np.float64]
Part = tuple[Array | None, Array | None]


class TasksServed:
    """Robots: ``+1`` per online task served this step, to the robot that served it."""

    def __call__(self, env: BatchedEnv, result: StepResult) -> Part:
        if not np.count_nonzero(result.served):
            return None, None
        out = np.zeros((env.batch_size, env.n))
        bi, mi = np.nonzero(result.served)
        np.add.at(out, (bi, env.state.tasks.served_by[bi, mi]), 1.0)
        return out, None


class AlarmPenalty:
    """Robots: ``-1`` per alarm naming the robot."""

    def __call__(self, env: BatchedEnv, result: StepResult) -> Part:
        if not (len(result.failures) or result.regroup_alarms):
            return None, None
        return -result.alarm_counts(env.n), None


@dataclass
class InformationGain:
    """Robots: ``weight`` times the information gathered this step, the mean over the field
    points of the measurement information at the new position (eq. 2.4)."""

    weight: float
    _field: Any = field(default=None, repr=False)

    def __call__(self, env: BatchedEnv, result: StepResult) -> Part:
        if self._field is None:
            from secenv.mapping import InformationField

            self._field = InformationField.from_scenario(env.scenario)
        return self.weight * self._field.measure(env.state.pos).mean(axis=-1), None


@dataclass
class ForbiddenDistance:
    """Attacker: potential-based shaping towards the forbidden regions (Ng et al. 1999).

    The potential is ``phi(s) = -weight * d(s)``, ``d`` the compromised robot's distance to the
    nearest forbidden region (0 without attacker), and ``phi = 0`` at the end of the episode.
    Each step pays ``phi(s') - phi(s)``: closer is rewarded at once, but the episode's shaping
    sums to ``weight * d(s_0)``, the same for every policy from a given start, so the shaped
    return ranks policies exactly as :class:`AttackOutcome` (the metric) does. It keeps each
    entry's distance after the previous step, so one instance serves one environment.
    """

    weight: float
    #: ``d`` after the previous step and the step it was measured at, per batch entry
    _last: Array | None = field(default=None, repr=False)
    _last_t: NDArray[np.int64] | None = field(default=None, repr=False)

    def __call__(self, env: BatchedEnv, result: StepResult) -> Part:
        st = env.state
        if not env.core.forbidden:
            return None, None
        rows = np.arange(env.batch_size)
        comp = np.maximum(st.compromised, 0)
        has = st.compromised >= 0
        forbidden = env.core.forbidden_set
        d = np.where(has, norm2(forbidden.closest_offsets(st.pos[rows, comp])).min(axis=-1), 0.0)
        fresh = st.t == 1  # first step of an episode: d(s_0) from the start positions
        if self._last is None or self._last_t is None or len(self._last) != len(d):
            self._last, self._last_t = np.zeros_like(d), np.zeros_like(st.t)
        if np.count_nonzero(fresh):
            start = env.core.reference[comp, 0]
            d0 = np.where(has, norm2(forbidden.closest_offsets(start)).min(axis=-1), 0.0)
            self._last = np.where(fresh, d0, self._last)
        moved = fresh | (st.t > self._last_t)  # an entry left at the horizon earns nothing
        reward = self.weight * (self._last - np.where(result.done, 0.0, d))
        self._last, self._last_t = d, st.t.copy()
        return None, np.where(moved, reward, 0.0)


class AttackOutcome:
    """Attacker, at the end of the episode: ``+1`` for an undetected intrusion of the
    compromised robot, ``-1`` when it drove the robot and an alarm named that robot, else 0
    (:meth:`secenv.sim.core.SimCore.outcome`: an alarm before the intrusion counts as one
    after it)."""

    def __call__(self, env: BatchedEnv, result: StepResult) -> Part:
        done = result.done
        if not np.count_nonzero(done):
            return None, None
        out = env.core.outcome(env.state)
        score = np.where(out.undetected, 1.0, np.where(out.detected, -1.0, 0.0))
        return None, np.where(done, score, 0.0)


@dataclass(frozen=True)
class FilterInterventions:
    """Robots: ``-weight`` per step the CBF filter changed the robot's command (a learned policy
    that leans on the safety filter pays for it; the filter keeps it safe either way)."""

    weight: float = 0.1

    def __call__(self, env: BatchedEnv, result: StepResult) -> Part:
        hit = env.last_intervened
        if hit is None or not np.count_nonzero(hit):
            return None, None
        return -self.weight * hit.astype(np.float64), None


def default_terms(attacker_shaping: float = 0.0, info_reward: float = 0.0) -> list[Any]:
    """The environment's rewards (module :mod:`secenv.env.batched`, "Rewards")."""
    terms: list[Any] = [TasksServed(), AlarmPenalty()]
    if info_reward:
        terms.append(InformationGain(info_reward))
    if attacker_shaping:
        terms.append(ForbiddenDistance(attacker_shaping))
    terms.append(AttackOutcome())
    return terms


def total(env: BatchedEnv, result: StepResult, terms: list[Any]) -> tuple[Array, Array]:
    """The sum of the terms: robot rewards ``(B, N)``, attacker rewards ``(B,)``."""
    robot = np.zeros((env.batch_size, env.n))
    attacker = np.zeros(env.batch_size)
    for term in terms:
        r, a = term(env, result)
        if r is not None:
            robot += r
        if a is not None:
            attacker += a
    return robot, attacker
