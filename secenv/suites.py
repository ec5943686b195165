"""Benchmark suites: named lists of generated worlds, planned once and cached on disk.

A suite file (``configs/suites/NAME.yaml``, or any path) names generators of
:mod:`secenv.worlds` and seed ranges::

    description: 20 secured and 20 vulnerable generated worlds
    worlds:
      - {generator: random_world, seeds: [0, 20]}          # seeds 0..19
      - {generator: vulnerable_world, seeds: [0, 20], options: {}}
      - {generator: random_world, seeds: [0, 10], options: {clearance: 0.35},
         planner: admm, planner_options: {}}              # the world's scenario, replanned
      - {generator: vulnerable_world, seeds: [0, 10], options: {securable: true},
         planner: flow, source: plan}                     # the world's plan, secured

:func:`suite_plans` makes each world's plan, or reads it from the cache (``cache_dir``, one
JSON file per world, keyed by a digest of the generator, its seed, its options, the planner
and its options, and :data:`WORLDS_VERSION`), so a suite is generated and planned once. With
``planner`` (a name of :data:`secenv.registry.planners`, e.g. ``admm``, ``admm-unsecured``,
``flow``), the generated world's scenario is planned by it instead of taking the generator's
own trajectories; with ``source: plan`` the planner starts from the generator's plan instead
(the flow planner then adds cross-trajectory robots to it; the ADMM planners start from it). A
world the planner cannot plan stops the run with its error, and the worlds planned before it
stay in the cache. ``secenv evaluate --suite NAME`` runs the
planners x attackers matrix over a suite, with per-world rows and pooled rows per attacker.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from secenv.errors import InputError
from secenv.inputs import load_yaml
from secenv.plan import Plan, load_plan
from secenv.scenario import CONFIG_DIR

SUITE_DIR = CONFIG_DIR / "suites"
#: generators a suite may name (functions of :mod:`secenv.worlds`: ``seed, **options -> Plan``)
GENERATORS = ("random_world", "vulnerable_world")
#: bumped when a generator's worlds change, so that cached worlds of older code are not reused
WORLDS_VERSION = 1


@dataclass(frozen=True)
class SuitePart:
    generator: str
    seeds: range
    options: dict[str, Any]
    planner: str | None = None
    planner_options: dict[str, Any] | None = None
    source: str = "scenario"  # what the planner plans: the world's "scenario" or its "plan"


#: what a suite part's planner may start from
SOURCES = ("scenario", "plan")


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    parts: tuple[SuitePart, ...]

    def __len__(self) -> int:
        return sum(len(p.seeds) for p in self.parts)


def suite_names() -> list[str]:
    """The shipped suites."""
    return sorted(p.stem for p in SUITE_DIR.glob("*.yaml"))


def load_suite(name_or_path: str | Path) -> Suite:
    """A shipped suite by name, or a suite file; ``InputError`` naming the bad field."""
    p = Path(name_or_path)
    if not p.exists():
        candidate = SUITE_DIR / f"{name_or_path}.yaml"
        if not candidate.exists():
            raise InputError(
                f"no suite file or shipped suite named {str(name_or_path)!r} "
                f"(shipped: {suite_names()})"
            )
        p = candidate
    data = load_yaml(p)
    where = str(p)
    if not isinstance(data, dict) or not isinstance(data.get("worlds"), list) or not data["worlds"]:
        raise InputError(f"{where}: a suite needs a non-empty list 'worlds'")
    unknown = set(data) - {"description", "worlds"}
    if unknown:
        raise InputError(f"{where}: unknown keys {sorted(unknown)}")
    parts = []
    for k, w in enumerate(data["worlds"]):
        at = f"{where}: worlds[{k}]"
        keys = {"generator", "seeds", "options", "planner", "planner_options", "source"}
        if not isinstance(w, dict) or set(w) - keys:
            raise InputError(f"{at}: keys are {', '.join(sorted(keys))}")
        gen = w.get("generator")
        if gen not in GENERATORS:
            raise InputError(f"{at}.generator must be one of {list(GENERATORS)}, got {gen!r}")
        seeds = w.get("seeds")
        if not (
            isinstance(seeds, list)
            and len(seeds) == 2
            and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
            and 0 <= seeds[0] < seeds[1]
        ):
            raise InputError(
                f"{at}.seeds must be [start, stop) with 0 <= start < stop, got {seeds!r}"
            )
        options = w.get("options") or {}
        if not isinstance(options, dict):
            raise InputError(f"{at}.options must be a mapping, got {options!r}")
        planner = w.get("planner")
        if planner is not None:
            from secenv import registry

            if planner not in registry.planners.names():
                raise InputError(
                    f"{at}.planner must be one of {registry.planners.names()}, got {planner!r}"
                )
        popts = w.get("planner_options") or {}
        if not isinstance(popts, dict) or (popts and planner is None):
            raise InputError(f"{at}.planner_options must be a mapping, with a planner")
        source = w.get("source", "scenario")
        if source not in SOURCES or (source != "scenario" and planner is None):
            raise InputError(f"{at}.source must be one of {list(SOURCES)}, with a planner")
        rng = range(seeds[0], seeds[1])
        parts.append(SuitePart(gen, rng, dict(options), planner, dict(popts), source))
    return Suite(p.stem, str(data.get("description", "")), tuple(parts))


def world_key(
    generator: str,
    seed: int,
    options: dict[str, Any],
    planner: str | None = None,
    planner_options: dict[str, Any] | None = None,
    source: str = "scenario",
) -> str:
    """The cache key of one world (and of its plan, with a planner)."""
    key: dict[str, Any] = {
        "generator": generator,
        "seed": seed,
        "options": options,
        "version": WORLDS_VERSION,
    }
    if planner is not None:  # (keys without a planner stay as they were: old caches hold)
        key["planner"] = [planner, planner_options or {}]
    if source != "scenario":
        key["source"] = source
    blob = json.dumps(key, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def suite_plans(
    suite: Suite,
    cache_dir: str | Path | None = "runs/cache/worlds",
    progress: Callable[[str], None] | None = None,
) -> dict[str, Plan]:
    """Every world of ``suite`` as ``{name: plan}`` (``name``: ``generator/seed``), made or read
    from ``cache_dir`` (``None``: no cache)."""
    from secenv import worlds

    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    out: dict[str, Plan] = {}
    for part in suite.parts:
        make = getattr(worlds, part.generator)
        for seed in part.seeds:
            name = f"{part.generator}/{seed}"
            if part.options:
                name += "/" + ",".join(f"{k}={v}" for k, v in sorted(part.options.items()))
            if part.planner is not None:
                name += f"/{part.planner}" + ("(plan)" if part.source == "plan" else "")
            key = world_key(
                part.generator, seed, part.options, part.planner, part.planner_options, part.source
            )
            path = None if cache is None else cache / f"{key}.json"
            if path is not None and path.exists():
                plan = load_plan(path)
            else:
                try:
                    plan = make(seed, **part.options)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"suite {suite.name}: {name}: {exc}") from None
                if part.planner is not None:
                    plan = _replan(
                        suite.name, name, plan, part.planner, part.planner_options, part.source
                    )
                if path is not None:
                    plan.save(path)
            out[name] = plan
            if progress is not None:
                progress(name)
    return out


def _replan(
    suite: str,
    name: str,
    world: Plan,
    planner: str,
    options: dict[str, Any] | None,
    source: str = "scenario",
) -> Plan:
    """The world's scenario (or, with ``source="plan"``, its plan) planned by a registered
    planner; its errors name the world."""
    from secenv import registry
    from secenv.errors import SolverError

    start = world if source == "plan" else world.scenario
    try:
        plan = registry.planners.get(planner).plan(start, options or {})
    except (InputError, SolverError) as exc:
        exc.args = (f"suite {suite}: {name}: {exc}", *exc.args[1:])
        raise
    plan.metadata["generator"] = world.metadata.get("generator")
    return plan
