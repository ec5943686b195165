"""Planner x attacker evaluation: a matrix of plans and attacker policies over seeded episodes.

Each cell runs ``episodes`` episodes of one plan against one attacker in
:class:`~secenv.env.BatchedEnv` batches (one batch entry per episode, seeds
``seed .. seed+episodes-1``, the compromised robot drawn per episode from the scenario's
attacker settings). Robots follow a defender of :data:`secenv.registry.defenders` (option
``defender``; default ``"assign"``: their plan, and online tasks where a team has spare robots)
through the CBF filter. An attacker is built per plan by a factory ``plan -> policy``
(:class:`secenv.contracts.AttackerPolicy`: observations ``(B, D)`` to actions ``(B, 3)``, told
its batch's episode seeds by ``seed_episodes(seeds)`` before the run, so a stochastic policy can
draw per episode as :class:`baselines.attackers.RandomAttacker` does; a plain callable is taken
as a policy that ignores the seeds).

Metrics per cell, as rates with Wilson 95% intervals where they are proportions:

- ``undetected``: episodes in which the compromised robot entered a forbidden region and no
  alarm named it at any step (the attacker's win; :meth:`secenv.sim.core.SimCore.outcome`);
- ``attempt``: episodes in which the attacker drove its robot at least once;
- ``detected``: episodes with an attempt and an alarm naming the compromised robot; of them,
  ``detected_before`` / ``detected_after``: the robot intruded and was first alarmed at or
  before the step its intruding segment began / later (the rest of ``detected`` never
  intruded);
- ``time_to_detection``: mean steps from the first attempt to the first alarm on the
  compromised robot (detected ones);
- ``false_alarm``: episodes with an alarm naming a robot the attacker did not drive (an honest
  one, or the compromised one in an episode the attacker never drove it; must be 0);
  ``undetected``, ``detected``, ``detected_before`` / ``detected_after`` and ``false_alarm``
  are the core's (:class:`secenv.sim.core.Outcome`), carried per episode in
  :class:`~secenv.evaluate.rollout.Runs`;
- mission quality: ``info_softmin`` and ``info_min`` of the map information ``diag(Y_T)``
  gathered along the robots' actual paths (:mod:`secenv.mapping`), and ``tasks_served`` (mean
  online tasks served per episode, with a normal 95% interval ``tasks_served_ci``);
- availability: ``service_ratio``, the cell's tasks served per episode over the honest
  attacker's on the same plan and seeds (1 = the attacker costs the mission no service; a
  ``no-serve`` attacker, which takes tasks and does not serve them, lowers it without an
  alarm). The honest run is the matrix's ``honest`` attacker, or is run for the purpose when
  the matrix has none (its cells are not returned);
- the plan's audit: ``vulnerable_windows``.

Each cell also keeps one example :class:`Episode` (the first undetected intrusion, else the
first detected attack, else the first attempt, else the first episode), which
:func:`write_report` draws as a figure and an animated GIF.

Backends (:func:`evaluate`): ``"serial"`` runs every cell in this process, one batch per cell;
``"process"`` (default) splits cells into chunks of contiguous seeds run in a local process
pool (a matrix of fewer than :data:`POOL_MIN_EPISODES` episodes in all runs in this process
unless ``workers`` is given: a pool costs more to start than it saves there; ``forkserver``
start method where available, else ``spawn``; torch on one thread in the workers); ``"ray"``
runs the same chunks as Ray tasks (``pip install -e '.[ray]'``). Without a running Ray, a local
one is started with ``workers`` CPUs and shut down afterwards; to use a cluster, call
``ray.init(address=...)`` before :func:`evaluate`. Chunks return per-episode outcomes, merged
in seed order, so the metrics do not depend on the backend, the number of workers or the
chunking (for policies whose actions in an episode depend on that episode only, as all of
:mod:`baselines.attackers` do). For the pools, factories must be picklable (a class or a
module-level function, not a lambda); scripts need the usual ``if __name__ == "__main__":``
guard.
"""

from secenv.evaluate.backends import (
    BACKENDS,
    MIN_CHUNK,
    POOL_MIN_EPISODES,
    Backend,
    Policy,
    PolicyFactory,
    default_workers,
    evaluate,
    evaluate_cell,
    matrix_workers,
)
from secenv.evaluate.metrics import Cell, wilson
from secenv.evaluate.report import describe, markdown, write_report
from secenv.evaluate.rollout import Episode
from secenv.viz.episodes import example_figures

__all__ = [
    "BACKENDS",
    "MIN_CHUNK",
    "POOL_MIN_EPISODES",
    "Backend",
    "Cell",
    "Episode",
    "Policy",
    "PolicyFactory",
    "default_workers",
    "describe",
    "evaluate",
    "evaluate_cell",
    "example_figures",
    "markdown",
    "matrix_workers",
    "wilson",
    "write_report",
]
