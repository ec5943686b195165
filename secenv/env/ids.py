"""Versioned environment ids: pick an environment by name, as with PettingZoo's ``_v4`` modules.

``secenv.make(env_id, **options)`` returns the PettingZoo parallel env of a world;
``secenv.env_ids()`` lists the ids. Every id runs without extra files:

* ``secenv/<plan>-v0``: one per shipped plan (``secenv/thesis_4_5_1_admm-v0``, ...);
* ``secenv/<scenario>-v0``: one per shipped scenario that has a shipped plan, running that plan
  (the secured one where there is one: :func:`secenv.env.batched.shipped_plan_for`; the
  Sec. 5.7 scenario's only plan for exactly its robots is the unsecured one, as the flow plan
  adds robots);
* ``secenv/random-v0``: a generated secured world (:func:`secenv.worlds.random_world`) with
  world options ``seed`` (which world), ``teams``, ``robots_per_team``, ``tasks``
  (``"scripted"`` or ``"poisson"``), ``rate``, and the generator's knobs ``size``,
  ``horizon``, ``forbidden``, ``obstacles``, ``cameras``, ``meet`` and ``clearance``;
  ``vulnerable=True`` adds a forbidden box some window reaches
  (:func:`secenv.worlds.vulnerable_world`: a plan with an attack to find).

Other keyword options go to the env (:mod:`secenv.env.batched`). The version suffix changes
when an id's world or dynamics change in a way that changes results. Every shipped scenario has
a shipped plan; a scenario file of one's own needs a plan first (``secenv plan NAME``).

The attacker's single-agent view is registered with Gymnasium as ``secenv/attacker-v0``
(``gym.make("secenv/attacker-v0", world="secenv/random-v0", seed=3)``; the default world is the
unsecured Sec. 4.5.1 plan, which has an attack to find).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from secenv.plan import Plan, load_plan, shipped_plans
from secenv.scenario import SCENARIO_DIR

#: Gymnasium id of the attacker view
ATTACKER_ID = "secenv/attacker-v0"
#: the attacker view's default world
ATTACKER_WORLD = "secenv/thesis_4_5_1_admm_unsecured-v0"
#: the options of ``secenv/random-v0`` that choose the world (the rest go to the env)
RANDOM_OPTIONS = (
    *("seed", "teams", "robots_per_team", "tasks", "rate", "vulnerable"),
    *("size", "horizon", "forbidden", "obstacles", "cameras", "meet", "clearance"),
)


@dataclass(frozen=True)
class EnvId:
    """One registered id: how to get its plan."""

    id: str
    description: str
    plan: str | None = None  # the shipped plan it runs, or None for the generated family


@functools.cache
def _ids() -> dict[str, EnvId]:
    """The ids (built once per process: it reads every shipped plan, about 0.1 s)."""
    from secenv.env.batched import shipped_plan_for
    from secenv.scenario import load_scenario

    out: dict[str, EnvId] = {}
    for name in shipped_plans():
        out[f"secenv/{name}-v0"] = EnvId(f"secenv/{name}-v0", f"shipped plan {name}", name)
    for path in sorted(SCENARIO_DIR.glob("*.yaml")):
        try:
            name, _, secured = shipped_plan_for(load_scenario(path.stem))
        except ValueError:  # no shipped plan: it needs planning first
            continue
        kind = "secured" if secured else "not secured"
        out[f"secenv/{path.stem}-v0"] = EnvId(
            f"secenv/{path.stem}-v0", f"scenario {path.stem}: shipped plan {name} ({kind})", name
        )
    out["secenv/random-v0"] = EnvId(
        "secenv/random-v0",
        "generated world: seed, teams, robots_per_team, tasks, rate, size, horizon, "
        "forbidden, obstacles, cameras, meet, clearance; vulnerable=True for one with an attack",
    )
    return out


def env_ids() -> list[str]:
    """Every registered id."""
    return list(_ids())


def _world(env_id: str, **options: Any) -> tuple[Plan, dict[str, Any]]:
    """The plan of ``env_id`` and the options left for the env."""
    ids = _ids()
    if env_id not in ids:
        raise ValueError(f"unknown environment id {env_id!r}; registered: {list(ids)}")
    spec = ids[env_id]
    if spec.plan is not None:
        return load_plan(spec.plan), options
    from secenv.worlds import random_world, vulnerable_world

    mine = {k: options.pop(k) for k in RANDOM_OPTIONS if k in options}
    seed, vulnerable = mine.pop("seed", 0), mine.pop("vulnerable", False)
    if not isinstance(vulnerable, bool):
        raise ValueError(f"vulnerable must be True or False, got {vulnerable!r}")
    if vulnerable:
        mine.pop("tasks", None), mine.pop("rate", None)  # a vulnerable world has no tasks
        return vulnerable_world(seed, **mine), options
    return random_world(seed, **mine), options


def make(env_id: str, **options: Any) -> Any:
    """The PettingZoo parallel env of a registered id (see the module docstring)."""
    from secenv.env.parallel import parallel_env

    plan, rest = _world(env_id, **options)
    return parallel_env(plan=plan, **rest)


def make_attacker(world: str = ATTACKER_WORLD, **options: Any) -> Any:
    """The attacker's Gymnasium env of a registered world id (the entry point of
    :data:`ATTACKER_ID`)."""
    from secenv.env.attacker import AttackerEnv

    plan, rest = _world(world, **options)
    return AttackerEnv(plan=plan, **rest)


def register_gymnasium() -> None:
    """Register :data:`ATTACKER_ID` with Gymnasium (done by ``import secenv``)."""
    import gymnasium

    if ATTACKER_ID not in gymnasium.registry:
        gymnasium.register(ATTACKER_ID, entry_point="secenv.env.ids:make_attacker")
