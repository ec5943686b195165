"""Benchmark suites: named lists of generated worlds, planned once and cached on disk.

A suite file (``configs/suites/NAME.yaml``, or any path) names generators of
:mod:`secenv.worlds` and seed ranges::

    description: 20 secured and 20 vulnerable generated worlds
    worlds:
      - {generator: random_world, seeds: [0, 20]}          # seeds 0..19
      - {generator: vulnerable_world, seeds: [0, 20], options: {}}

:func:`suite_plans` makes each world's plan, or reads it from the cache (``cache_dir``, one
JSON file per world, keyed by a digest of the generator, its seed, its options and
:data:`WORLDS_VERSION`), so a suite is generated once. ``secenv evaluate --suite NAME`` runs the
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
from secenv.plan import Plan, load_plan
from secenv.scenario import CONFIG_DIR, load_yaml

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
        if not isinstance(w, dict) or set(w) - {"generator", "seeds", "options"}:
            raise InputError(f"{at}: keys are generator, seeds, options")
        gen = w.get("generator")
        if gen not in GENERATORS:
            raise InputError(f"{at}.generator must be one of {list(GENERATORS)}, got {gen!r}")
        seeds = w.get("seeds")
        ok = (
            isinstance(seeds, list)
            and len(seeds) == 2
            and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
            and 0 <= seeds[0] < seeds[1]
        )
        if not ok:
            raise InputError(
                f"{at}.seeds must be [start, stop) with 0 <= start < stop, got {seeds!r}"
            )
        options = w.get("options") or {}
        if not isinstance(options, dict):
            raise InputError(f"{at}.options must be a mapping, got {options!r}")
        parts.append(SuitePart(gen, range(seeds[0], seeds[1]), dict(options)))
    return Suite(p.stem, str(data.get("description", "")), tuple(parts))


def world_key(generator: str, seed: int, options: dict[str, Any]) -> str:
    """The cache key of one world."""
    blob = json.dumps(
        {"generator": generator, "seed": seed, "options": options, "version": WORLDS_VERSION},
        sort_keys=True,
    )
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
            path = (
                None
                if cache is None
                else cache / f"{world_key(part.generator, seed, part.options)}.json"
            )
            if path is not None and path.exists():
                plan = load_plan(path)
            else:
                try:
                    plan = make(seed, **part.options)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"suite {suite.name}: {name}: {exc}") from None
                if path is not None:
                    plan.save(path)
            out[name] = plan
            if progress is not None:
                progress(name)
    return out
