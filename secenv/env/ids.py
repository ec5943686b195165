"""Versioned environment ids: pick an environment by name, as with PettingZoo's ``_v6`` modules.

Two kinds, named so that one is not taken for the other:

* **PettingZoo parallel envs** (robots and attacker), named in PettingZoo's style ``<name>_v0``
  (``thesis_6_6_v0``, ``random_v0``): ``secenv.make(env_id, **options)`` returns one,
  ``secenv.env_ids()`` lists them. They are not Gymnasium envs and Gymnasium does not know them.
* **Gymnasium envs** (one agent), named in Gymnasium's style ``secenv/<name>-v0`` and registered
  with ``gymnasium.register`` by ``import secenv``: ``secenv/attacker-v0``, the attacker's view,
  ``gymnasium.make("secenv/attacker-v0", world="random_v0", seed=3)`` on a world id, or
  ``gymnasium.make("secenv/attacker-v0", plan="my_plan.json")`` (or ``scenario=``) on one's own
  world; the default world is the unsecured Sec. 4.5.1 plan, which has an attack to find.
  ``render_mode="rgb_array"`` draws frames (``gymnasium.wrappers.RecordVideo`` takes them).

``secenv.env_ids(kind=None)`` lists both, :func:`env_specs` with their kind and description,
and ``secenv list envs`` prints them. The world ids were ``secenv/<name>-v0`` before, like
Gymnasium's; those old names still work with ``secenv.make`` (and as ``world=``), with a
``FutureWarning`` naming the new one.

Every world id runs without extra files:

* ``<plan>_v0``: one per shipped plan (``thesis_4_5_1_admm_v0``, ...);
* ``<scenario>_v0``: one per shipped scenario that has a shipped plan, running that plan (the
  secured one where there is one: :func:`secenv.env.batched.shipped_plan_for`; the Sec. 5.7
  scenario's only plan for exactly its robots is the unsecured one, as the flow plan adds
  robots);
* ``random_v0``: a generated secured world (:func:`secenv.worlds.random_world`) with world
  options ``seed`` (which world), ``teams``, ``robots_per_team``, ``tasks`` (``"scripted"`` or
  ``"poisson"``), ``rate``, and the generator's knobs ``size``, ``horizon``, ``forbidden``,
  ``obstacles``, ``cameras``, ``meet`` and ``clearance``; ``vulnerable=True`` adds a forbidden
  box some window reaches (:func:`secenv.worlds.vulnerable_world`: a plan with an attack to
  find).

Other keyword options go to the env (:mod:`secenv.env.batched`). The version suffix changes
when an id's world or dynamics change in a way that changes results. Every shipped scenario has
a shipped plan; a scenario file of one's own needs a plan first (``secenv plan NAME``), and a
plan of one's own runs with ``secenv.parallel_env(plan=PATH)``.
"""

from __future__ import annotations

import functools
import re
import warnings
from dataclasses import dataclass
from typing import Any

from secenv.plan import Plan, load_plan, shipped_plans
from secenv.scenario import SCENARIO_DIR

#: Gymnasium id of the attacker view
ATTACKER_ID = "secenv/attacker-v0"
#: the attacker view's default world
ATTACKER_WORLD = "thesis_4_5_1_admm_unsecured_v0"
#: the kinds of id: what makes them
KINDS = {"pettingzoo": "secenv.make", "gymnasium": "gymnasium.make"}
#: the options of ``random_v0`` that choose the world (the rest go to the env)
RANDOM_OPTIONS = (
    *("seed", "teams", "robots_per_team", "tasks", "rate", "vulnerable"),
    *("size", "horizon", "forbidden", "obstacles", "cameras", "meet", "clearance"),
)
#: the world ids' names before they took PettingZoo's style (``secenv/<name>-v<N>``)
_OLD_ID = re.compile(r"secenv/(?P<name>.+)-v(?P<version>[0-9]+)")


@dataclass(frozen=True)
class EnvId:
    """One registered id: its kind (:data:`KINDS`) and how to get its plan."""

    id: str
    description: str
    plan: str | None = None  # the shipped plan it runs, or None for the generated family
    kind: str = "pettingzoo"


def world_id(name: str, version: int = 0) -> str:
    """The id of a world (a PettingZoo parallel env) named ``name``: ``<name>_v<version>``."""
    return f"{name}_v{version}"


@functools.cache
def _ids() -> dict[str, EnvId]:
    """The world ids (built once per process: it reads every shipped plan, about 0.1 s)."""
    from secenv.env.batched import shipped_plan_for
    from secenv.scenario import load_scenario

    out: dict[str, EnvId] = {}
    for name in shipped_plans():
        out[world_id(name)] = EnvId(world_id(name), f"shipped plan {name}", name)
    for path in sorted(SCENARIO_DIR.glob("*.yaml")):
        try:
            name, _, secured = shipped_plan_for(load_scenario(path.stem))
        except ValueError:  # no shipped plan: it needs planning first
            continue
        kind = "secured" if secured else "not secured"
        out[world_id(path.stem)] = EnvId(
            world_id(path.stem), f"scenario {path.stem}: shipped plan {name} ({kind})", name
        )
    out[world_id("random")] = EnvId(
        world_id("random"),
        "generated world: seed, teams, robots_per_team, tasks, rate, size, horizon, "
        "forbidden, obstacles, cameras, meet, clearance; vulnerable=True for one with an attack",
    )
    return out


#: the Gymnasium ids (registered by :func:`register_gymnasium`)
GYMNASIUM_IDS = {
    ATTACKER_ID: EnvId(
        ATTACKER_ID,
        f"the attacker's view (one agent): world=ID (default {ATTACKER_WORLD}), or plan=PATH "
        "or scenario=NAME|PATH of one's own; render_mode='rgb_array'",
        kind="gymnasium",
    )
}


def env_specs() -> list[EnvId]:
    """Every registered id, the world ids (PettingZoo) first, then the Gymnasium ones."""
    return [*_ids().values(), *GYMNASIUM_IDS.values()]


def env_ids(kind: str | None = "pettingzoo") -> list[str]:
    """The registered ids of one kind: ``"pettingzoo"`` (default: the world ids
    :func:`make` takes), ``"gymnasium"`` (the ids ``gymnasium.make`` takes) or ``None``
    (both)."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)} or None, got {kind!r}")
    return [e.id for e in env_specs() if kind in (None, e.kind)]


def canonical_id(env_id: str) -> str:
    """``env_id`` itself, or the new name of an old world id (``secenv/thesis_6_6-v0`` is now
    ``thesis_6_6_v0``; a ``FutureWarning`` says so); an id that names no world is an error that
    lists them (and says where a Gymnasium id goes)."""
    ids = _ids()
    if env_id in ids:
        return env_id
    old = _OLD_ID.fullmatch(env_id) if isinstance(env_id, str) else None
    if old is not None and world_id(old["name"], int(old["version"])) in ids:
        new = world_id(old["name"], int(old["version"]))
        warnings.warn(
            f"{env_id!r} is the old name of the PettingZoo env id {new!r}: the world ids were "
            "renamed to PettingZoo's style so that they are not taken for Gymnasium ids (the "
            f"Gymnasium id is {ATTACKER_ID!r}); the old name works with secenv.make for now",
            FutureWarning,
            stacklevel=4,
        )
        return new
    if env_id in GYMNASIUM_IDS:
        raise ValueError(
            f"{env_id!r} is a Gymnasium env: gymnasium.make({env_id!r}, ...); secenv.make "
            f"takes the PettingZoo world ids: {list(ids)}"
        )
    raise ValueError(f"unknown environment id {env_id!r}; registered: {list(ids)}")


def _world(env_id: str, **options: Any) -> tuple[Plan, dict[str, Any]]:
    """The plan of ``env_id`` and the options left for the env."""
    ids = _ids()
    spec = ids[canonical_id(env_id)]
    for key in ("plan", "scenario"):
        if key in options:
            raise ValueError(
                f"{env_id!r} runs its own world, so it takes no {key}=; a {key} of one's own "
                f"runs with secenv.parallel_env({key}=...) or gymnasium.make({ATTACKER_ID!r}, "
                f"{key}=...)"
            )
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
    """The PettingZoo parallel env of a world id (see the module docstring)."""
    from secenv.env.parallel import parallel_env

    plan, rest = _world(env_id, **options)
    return parallel_env(plan=plan, **rest)


def make_attacker(
    world: str | None = None,
    scenario: Any = None,
    plan: Plan | str | None = None,
    **options: Any,
) -> Any:
    """The attacker's Gymnasium env (the entry point of :data:`ATTACKER_ID`): on a world id
    (``world``, default :data:`ATTACKER_WORLD`) or on a plan or scenario of one's own (a file,
    a shipped name or an object, as :class:`secenv.env.attacker.AttackerEnv` takes them)."""
    from secenv.env.attacker import AttackerEnv

    if plan is not None or scenario is not None:
        if world is not None:
            raise ValueError(
                f"world={world!r} is a world of its own: give world= or plan=/scenario=, not both"
            )
        return AttackerEnv(scenario, plan, **options)
    world_plan, rest = _world(ATTACKER_WORLD if world is None else world, **options)
    return AttackerEnv(plan=world_plan, **rest)


def register_gymnasium() -> None:
    """Register :data:`GYMNASIUM_IDS` with Gymnasium (done by ``import secenv``)."""
    import gymnasium

    if ATTACKER_ID not in gymnasium.registry:
        gymnasium.register(ATTACKER_ID, entry_point="secenv.env.ids:make_attacker")
