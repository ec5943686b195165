"""Rollouts: one batch of seeded episodes of a plan against an attacker, to the horizon, and
the per-episode outcomes the metrics are computed from."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.contracts import RobotsPolicy, as_attacker_policy, as_robots_policy
from secenv.env.batched import BatchedEnv, StepOutput
from secenv.mapping import InformationField, softmin
from secenv.plan import Plan
from secenv.runtime import Deviation


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode, kept to be drawn: the robots' actual paths and what happened when.

    ``positions`` ``(T+1, N, 2)``; ``compromised`` robot index (-1: no attacker);
    ``first_attempt`` the step the attacker first drove its robot (-1: never);
    ``first_intrusion`` ``(N,)`` per robot the step ``k`` of the segment ``k -> k+1`` that
    first entered a forbidden region (-1: none); ``alarms`` ``(step, robot index)`` of every
    failed check; ``deviations`` every deviation for an online task granted in the episode
    (with the plan, each robot's realized chain of checks:
    :func:`secenv.runtime.realized_chain`). ``plan`` is attached by the evaluation (not
    shipped back by workers).
    """

    seed: int
    compromised: int
    positions: NDArray[np.float64]
    first_attempt: int
    first_intrusion: NDArray[np.int64]
    alarms: tuple[tuple[int, int], ...]
    undetected: bool
    deviations: tuple[Deviation, ...] = ()
    plan: Plan | None = field(default=None, compare=False, repr=False)
    #: the attacker drove its robot and an alarm named it (:class:`secenv.sim.core.Outcome`)
    detected: bool = False

    @property
    def caught(self) -> bool:
        """An alarm named the compromised robot."""
        return any(r == self.compromised for _, r in self.alarms)

    @property
    def outcome(self) -> str:
        """What happened, in words."""
        if self.undetected:
            return "undetected intrusion"
        attacked = self.first_attempt >= 0
        if self.detected:
            return "attack detected"
        if attacked and self.alarms:
            return "attack not detected, alarm on an honest robot (false alarm)"
        if attacked:
            return "attack without intrusion, no alarm"
        return "no attack, alarm raised (false alarm)" if self.alarms else "no attack"


@dataclass
class Runs:
    """Per-episode outcomes of a run of consecutive seeds, and its example candidates."""

    #: these five as the core says (:meth:`secenv.sim.core.SimCore.outcome`, whose
    #: :class:`~secenv.sim.core.Outcome` defines them): the metrics read them, never re-derive
    undetected: NDArray[np.bool_]
    attempted: NDArray[np.bool_]
    detected: NDArray[np.bool_]
    detected_before: NDArray[np.bool_]
    detected_after: NDArray[np.bool_]
    #: an alarm named a robot the attacker did not drive (``Outcome.false_alarm``)
    false_alarm: NDArray[np.bool_]
    #: the step of the first alarm on any robot, and on the compromised robot (-1: none)
    first_alarm: NDArray[np.int64]
    caught_at: NDArray[np.int64]
    #: the compromised robot's first intruding segment ``k -> k+1`` (-1: none)
    intruded_at: NDArray[np.int64]
    first_attempt: NDArray[np.int64]
    info_softmin: NDArray[np.float64]
    info_min: NDArray[np.float64]
    served: NDArray[np.float64]
    #: the run's first undetected / detected / attempted / any episode (distinct, seed order)
    examples: list[Episode]


def run_batch(
    plan: Plan,
    policy: Any,
    seeds: Sequence[int],
    defender: str = "assign",
    robots: RobotsPolicy | None = None,
    *,
    mission: bool = True,
    **env_options: Any,
) -> Runs:
    """Run one batch of episodes, one per seed, to the horizon (:func:`rollout` on a new
    :class:`~secenv.env.batched.BatchedEnv` of the plan, ``defender`` and ``env_options``).
    ``robots``: a robots policy (:class:`secenv.contracts.RobotsPolicy`, learned robots for
    instance) that drives the robots each step instead of ``defender`` (its NaN rows are left
    to the defender)."""
    env = BatchedEnv(plan=plan, batch_size=len(seeds), defender=defender, **env_options)
    return rollout(env, policy, seeds, robots, mission=mission)


def rollout(
    env: BatchedEnv,
    policy: Any,
    seeds: Sequence[int],
    robots: RobotsPolicy | None = None,
    *,
    mission: bool = True,
    on_step: Callable[[StepOutput], None] | None = None,
) -> Runs:
    """The episode loop every evaluation, validation and benchmark of attackers runs: reset
    ``env`` (``len(seeds)`` entries) to ``seeds``, step the attacker ``policy`` (and
    ``robots``, as in :func:`run_batch`) to the horizon, and read the outcome the core defines
    (:meth:`secenv.sim.core.SimCore.outcome`). The env's state stays for the caller to read.
    ``mission=False`` skips the information-field metrics (``info_softmin`` and ``info_min``
    are NaN): rates only. ``on_step`` is called with every step's output (a study that counts
    what :class:`Runs` does not hold, alarms by kind for instance)."""
    plan = env.plan
    policy = as_attacker_policy(policy)
    robots = as_robots_policy(robots, plan)
    policy.seed_episodes(list(seeds))
    b = len(seeds)
    if env.batch_size != b:
        raise ValueError(f"{b} seeds for an env of {env.batch_size} entries")
    out = env.reset(list(seeds))
    st = env.state
    first_attempt = np.full(b, -1)
    positions = [st.pos.copy()]
    alarms: list[tuple[int, int, int]] = []  # (entry, step, robot)
    served = np.zeros(b)
    while True:
        action = np.asarray(policy(out.attacker_obs), dtype=np.float64)
        t = st.t.copy()
        out = env.step(None if robots is None else robots(out.robot_obs), action)
        if out.driven is not None:  # set by every step
            first_attempt = np.where((first_attempt < 0) & out.driven, t, first_attempt)
        positions.append(st.pos.copy())
        alarms += [(a.batch, a.t, env.robot_ids.index(a.robot)) for a in out.alarms]
        served += out.served.sum(axis=1) if out.served is not None else 0.0
        if on_step is not None:
            on_step(out)
        if out.done.all():
            break
    outcome = env.core.outcome(st)
    undetected, attempted, detected = outcome.undetected, outcome.attempted.copy(), outcome.detected
    traj = np.stack(positions, axis=1)  # (B, T+1, N, 2)
    soft, mins = np.full(b, np.nan), np.full(b, np.nan)
    if mission:
        field_ = InformationField.from_scenario(plan.scenario)
        for e in range(b):
            y = field_.final_information(np.swapaxes(traj[e], 0, 1))
            soft[e] = softmin(y, field_.beta)
            mins[e] = float(y.min())
    picks = [np.flatnonzero(m)[:1] for m in (undetected, detected, attempted)]
    chosen = sorted({int(i) for p in picks for i in p} | {0})
    examples = [
        Episode(
            seed=int(seeds[e]),
            compromised=int(st.compromised[e]),
            positions=traj[e],
            first_attempt=int(first_attempt[e]),
            first_intrusion=st.first_intrusion[e].copy(),
            alarms=tuple((t, r) for i, t, r in alarms if i == e),
            undetected=bool(undetected[e]),
            deviations=tuple(st.deviations[e]),
            detected=bool(detected[e]),
        )
        for e in chosen
    ]
    return Runs(
        undetected=undetected,
        attempted=attempted,
        detected=detected,
        detected_before=outcome.detected_before,
        detected_after=outcome.detected_after,
        false_alarm=outcome.false_alarm,
        first_alarm=st.first_alarm.copy(),
        caught_at=outcome.first_alarm,
        intruded_at=outcome.first_intrusion,
        first_attempt=first_attempt,
        info_softmin=soft,
        info_min=mins,
        served=served,
        examples=examples,
    )


def merge(runs: Sequence[Runs]) -> Runs:
    """Runs of consecutive seed ranges, in seed order, as one run."""
    if len(runs) == 1:
        return runs[0]
    cat = {
        f.name: np.concatenate([getattr(r, f.name) for r in runs])
        for f in fields(Runs)
        if f.name != "examples"
    }
    return Runs(**cat, examples=[e for r in runs for e in r.examples])
