"""Record one episode of a plan against an attacker, as an animated GIF or an HTML viewer.

:func:`record` runs one seeded episode through the evaluation's rollout
(:func:`secenv.evaluate.rollout.run_batch`, a batch of one: the same episode ``secenv evaluate
--seed S --episodes 1`` runs) and draws it with the machinery of the evaluation's example
episodes: :func:`secenv.viz.episodes.example_figures` for ``.gif``,
:func:`secenv.viz.viewer.write_viewer` for ``.html``. ``secenv record`` is its command line.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from secenv.errors import InputError
from secenv.outputs import check_file

if TYPE_CHECKING:
    from secenv.evaluate.rollout import Episode
    from secenv.plan import Plan

#: what :func:`record` writes, by the suffix of ``out``
SUFFIXES = (".gif", ".html")


def _plan(plan: Plan | str | Path) -> Plan:
    from secenv.plan import Plan

    if isinstance(plan, Plan):
        return plan
    from secenv.cli.common import load_any

    obj = load_any(plan)
    if not isinstance(obj, Plan):
        raise InputError(f"{str(plan)!r} is a scenario, not a plan (make one with secenv plan)")
    return obj


def attacker_policy(plan: Plan, attacker: Any) -> tuple[str, Any]:
    """``(name, policy)`` for ``plan``: ``attacker`` is a name as ``secenv evaluate
    --attackers`` takes one (``oracle``, ``ppo:RUN``, ``package.module:factory``), a factory
    class (called with the plan) or a policy (``obs -> actions``)."""
    if isinstance(attacker, str):
        from secenv.cli.common import attacker_factories

        spec = attacker.strip()
        if not spec or "," in spec:
            raise InputError(f"attacker: give one name (secenv list attackers), got {attacker!r}")
        (name, factory), *_ = attacker_factories([spec], {plan.scenario.name: plan}).items()
        return name, factory(plan)
    if isinstance(attacker, type):
        return attacker.__name__, attacker(plan)
    if not callable(attacker):
        raise TypeError(f"attacker must be a name, a factory class or a policy, got {attacker!r}")
    return type(attacker).__name__, attacker


def record_episode(
    plan: Plan | str | Path, attacker: Any = "oracle", seed: int = 0, defender: str = "assign"
) -> Episode:
    """One episode of ``plan`` (a :class:`~secenv.plan.Plan`, a plan file or a shipped plan's
    name) against ``attacker`` (:func:`attacker_policy`) with episode seed ``seed`` and the
    robots' ``defender``; the :class:`~secenv.evaluate.rollout.Episode` has its plan attached."""
    from dataclasses import replace

    from secenv.errors import check_int
    from secenv.evaluate.backends import MAX_SEED
    from secenv.evaluate.rollout import run_batch

    check_int("seed", seed, 0, MAX_SEED)
    plan = _plan(plan)
    _, policy = attacker_policy(plan, attacker)
    runs = run_batch(plan, policy, [int(seed)], defender)
    return replace(runs.examples[0], plan=plan)


def write_episode(
    ep: Episode, out: str | Path, title: str | None = None, max_frames: int = 60
) -> Path:
    """Draw ``ep`` into ``out``: an animated GIF (``.gif``: scenario, plan with its audited
    windows, the robots' paths, intrusions and alarms) or the HTML viewer (``.html``)."""
    out = check_file(out, SUFFIXES, "episode file (--out)")
    assert ep.plan is not None
    title = title or f"{ep.plan.scenario.name}, seed {ep.seed}: {ep.outcome}"
    if out.suffix.lower() == ".html":
        from secenv.viz.viewer import write_viewer

        return write_viewer(ep, out, title)
    from secenv.security import audit
    from secenv.viz.episodes import example_figures

    example_figures(ep, None, out, title, audit(ep.plan), max_frames=max_frames)
    return out


def record(
    plan: Plan | str | Path,
    attacker: Any = "oracle",
    seed: int = 0,
    out: str | Path = "episode.html",
    defender: str = "assign",
    title: str | None = None,
    max_frames: int = 60,
) -> Path:
    """Run one episode (:func:`record_episode`) and write it to ``out`` (:func:`write_episode`:
    ``.gif`` or ``.html``, by the suffix); returns the path written. ``out`` is checked before
    the episode runs."""
    check_file(out, SUFFIXES, "episode file (--out)")
    plan = _plan(plan)
    name, policy = attacker_policy(plan, attacker)
    ep = record_episode(plan, policy, seed, defender)
    if title is None:
        title = f"{plan.scenario.name} vs {name}, seed {seed}: {ep.outcome}"
    return write_episode(ep, out, title, max_frames)
