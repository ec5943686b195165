"""The extension points of secenv: what a planner, an attacker, a defender, a reward term and
a command must provide.

Each contract is a :class:`typing.Protocol`; an object that has the methods fits, no base
class is needed. :mod:`secenv.registry` keeps them by name, so that ``secenv plan``,
``secenv evaluate`` and the environment load them without hard-coding
(``docs/extending.md`` has a worked example of each).

- **Planner**: ``plan(source, settings, progress) -> Plan``. ``source`` is a scenario, or a plan
  to start from (an initialization, or a plan to secure). Planners that take options on the
  command line also implement :class:`PlannerOptions`.
- **Attacker**: a factory ``plan -> policy``; the policy maps attacker observations ``(B, D)``
  to actions ``(B, 3)`` and is told the episode seeds of its batch before the episodes run
  (:class:`AttackerPolicy`). A plain callable ``obs -> actions`` is accepted as a policy whose
  actions do not depend on the seeds (:func:`as_attacker_policy`). A family of attackers that
  needs an argument on the command line (a model file: ``ppo:PATH``) is an
  :class:`AttackerFamily`.
- **Defender**: a factory ``plan -> policy``; the policy gives the robots' nominal commands
  each step and its run-time deviation requests (:class:`DefenderPolicy`,
  :class:`DefenderCommands`); the environment certifies each request, runs its departure
  check and applies it (:meth:`secenv.sim.core.SimCore.deviate`).
- **Robots policy**: robot observations ``(B, N, Dr)`` to actions ``(B, N, 2)``, as trained
  robots act (:class:`RobotsPolicy`); the attacker's views, ``run_batch`` and PPO attacker
  training take one as ``robots=``, to put learned robots in place of the defender.
- **Reward term**: ``term(env, result) -> (robot rewards, attacker rewards)`` for a step
  (:class:`RewardTerm`, :mod:`secenv.env.rewards`).
- **Command**: a ``secenv`` sub-command (:class:`Command`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from secenv.plan import Plan
    from secenv.scenario import Scenario
    from secenv.sim.core import SimCore, SimState

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Progress:
    """One progress report of a planner: ``step`` of ``total`` (``None``: no count, e.g. a
    phase), a message and the values worth showing (objective, residual, ...)."""

    step: int
    total: int | None = None
    message: str = ""
    values: Mapping[str, Any] = field(default_factory=dict)


ProgressFn = Callable[[Progress], None]


@runtime_checkable
class Planner(Protocol):
    """Plans trajectories for a scenario, or improves / secures a given plan.

    Raise :class:`secenv.errors.InputError` for a bad input or a problem proved to have no
    plan (CLI exit 2), :class:`secenv.errors.SolverError` when no plan was found (exit 3).
    """

    summary: str

    def plan(
        self,
        source: Scenario | Plan,
        settings: Mapping[str, Any] | None = None,
        progress: ProgressFn | None = None,
    ) -> Plan: ...


@runtime_checkable
class PlannerOptions(Protocol):
    """A planner's command-line options (``secenv plan --planner NAME ...``)."""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Add the options (planners of one class add them once)."""
        ...

    def settings_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        """The ``settings`` of :meth:`Planner.plan` from the parsed options."""
        ...

    def summary_lines(self, plan: Plan) -> list[str]:
        """What ``secenv plan`` prints about a plan it made (objective, time, ...)."""
        ...


@runtime_checkable
class AttackerPolicy(Protocol):
    """Attacker observations ``(B, D)`` to actions ``(B, 3)`` ``[vx, vy, engage]``."""

    def __call__(self, obs: NDArray[np.float32]) -> Array: ...

    def seed_episodes(self, seeds: Sequence[int]) -> None:
        """The episode seed of each batch entry, before the batch runs (a stochastic policy
        draws per episode from them, so results do not depend on batching)."""
        ...


AttackerFactory = Callable[["Plan"], AttackerPolicy]


class RobotsPolicy(Protocol):
    """Robot observations ``(B, N, Dr)`` to actions ``(B, N, 2)`` (a NaN row: that robot
    follows the built-in defender), as the PettingZoo robots would act; the CBF filter and the
    checks apply to them as to any robot command (:mod:`secenv.env.attacker`). A policy trained
    for one plan may say so with a ``plan_digest`` attribute."""

    def __call__(self, obs: NDArray[np.float32]) -> Array: ...


def as_robots_policy(robots: Any, plan: Plan) -> RobotsPolicy | None:
    """``robots`` checked for ``plan``: ``None`` (the built-in defender drives), or a callable
    whose ``plan_digest``, when it has one, is the plan's (``ValueError`` otherwise)."""
    if robots is None:
        return None
    if not callable(robots):
        raise ValueError(
            f"robots must be a policy robot obs (B, N, Dr) -> (B, N, 2), got {robots!r}"
        )
    trained = getattr(robots, "plan_digest", None)
    if trained is not None and trained != plan.digest():
        name = getattr(robots, "name", type(robots).__name__)
        raise ValueError(
            f"robots {name!r} were trained on plan {str(trained)[:12]}, not on this plan "
            f"({plan.digest()[:12]} of {plan.scenario.name!r})"
        )
    return robots


@runtime_checkable
class AttackerFamily(Protocol):
    """Attackers named ``NAME:ARGUMENT`` on the command line (a trained model's path)."""

    def factory(self, arguments: Sequence[str], plans: Mapping[str, Plan]) -> Callable[[Plan], Any]:
        """One factory for the column ``NAME``, from every ``NAME:ARGUMENT`` given, checked
        against the plans to evaluate (raise ``InputError`` when they do not fit)."""
        ...


@dataclass(frozen=True)
class StatelessPolicy:
    """A plain ``obs -> actions`` callable as an :class:`AttackerPolicy`: its actions do not
    depend on the episode seeds, so it ignores them."""

    act: Callable[[NDArray[np.float32]], Any]

    def __call__(self, obs: NDArray[np.float32]) -> Array:
        return np.asarray(self.act(obs), dtype=np.float64)

    def seed_episodes(self, seeds: Sequence[int]) -> None:
        del seeds


def as_attacker_policy(policy: Any) -> AttackerPolicy:
    """``policy`` itself when it fits :class:`AttackerPolicy`; a plain callable wrapped in
    :class:`StatelessPolicy`; a ``TypeError`` naming the contract otherwise."""
    if isinstance(policy, AttackerPolicy):
        return policy
    if callable(policy):
        return StatelessPolicy(policy)
    raise TypeError(
        f"an attacker factory returned {policy!r}, not a policy: a callable obs (B, D) -> "
        "actions (B, 3), optionally with seed_episodes(seeds) (secenv.contracts.AttackerPolicy)"
    )


@dataclass
class DeviationRequest:
    """A defender asks that robot ``robot`` of batch entry ``entry`` leave its route now
    until step ``regroup``, checked out and back by its team-mate ``verifier`` (Sec. 6.3).

    The environment applies requests in order (:meth:`secenv.sim.core.SimCore.deviate`): it
    certifies each on the robot's realized chain (an uncertified request is a defender bug:
    ``ValueError``) and runs the departure check, then sets :attr:`granted`. A robot whose
    departure check failed (an alarm) gets its tracking command back and stays on its route.
    """

    entry: int
    robot: int
    regroup: int
    verifier: int
    #: set by the environment when it applies the request
    granted: bool | None = None


@dataclass
class EscortRequest(DeviationRequest):
    """A defender asks that team-mates ``robot`` and ``verifier`` of batch entry ``entry``
    leave their routes together now as an escort pair (each the other's verifier at every
    step), on the tracks ``track_robot`` and ``track_verifier`` (positions at the steps
    ``now..regroup``). The environment applies it with
    :meth:`secenv.sim.core.SimCore.escort` (certified again there, :func:`secenv.runtime.
    escort_problems`) and sets :attr:`granted`; refused, both robots get their tracking
    commands back."""

    track_robot: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    track_verifier: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass
class DefenderCommands:
    """A defender's step: the robots' commands ``(B, N, 2)`` in ``[-1, 1]`` and its deviation
    requests (a robot sent away gets its command towards the task here)."""

    commands: Array
    deviations: list[DeviationRequest] = field(default_factory=list)


@runtime_checkable
class DefenderPolicy(Protocol):
    """The robots' nominal commands each step, before the CBF filter."""

    def commands(self, core: SimCore, state: SimState, nominal: Array) -> DefenderCommands | Array:
        """The step's commands (``nominal``: tracking the plan) and deviation requests; a
        plain array is commands without requests. The policy reads ``core`` and ``state``
        and changes neither: the environment applies its requests."""
        ...

    def reset(self) -> None:
        """Forget per-episode memory (a new batch of episodes)."""
        ...


DefenderFactory = Callable[["Plan"], DefenderPolicy | None]


@runtime_checkable
class Command(Protocol):
    """A ``secenv`` sub-command (:data:`secenv.registry.commands`)."""

    help: str

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int:
        """Exit code (:mod:`secenv.errors`); raise ``InputError`` for bad input."""
        ...


@runtime_checkable
class RewardTerm(Protocol):
    """One additive term of the environment's rewards (:mod:`secenv.env.rewards`)."""

    def __call__(self, env: Any, result: Any) -> tuple[Array | None, Array | None]:
        """This step's part: robot rewards ``(B, N)`` and attacker rewards ``(B,)`` (``None``:
        nothing), from ``env`` (:class:`secenv.env.BatchedEnv`, its ``state`` after the step)
        and the core's ``result`` (:class:`secenv.sim.core.StepResult`)."""
        ...
