"""Planners, attackers, defenders and commands by name: what the CLI and the env list and load.

Five registries (:data:`planners`, :data:`attackers`, :data:`defenders`, :data:`commands`,
:data:`rewards`),
each holding objects that fit one contract of :mod:`secenv.contracts`. A name is found, in
this order:

1. registered in this process: ``secenv.registry.attackers.register("toy", ToyAttacker)``;
2. an entry point of an installed package, in the groups ``secenv.planners``,
   ``secenv.attackers``, ``secenv.defenders``, ``secenv.commands`` and ``secenv.rewards``
   (loaded on first use; this project's ``baselines`` registers its planners, attackers and
   the ``train`` and ``demo`` commands so, in ``pyproject.toml``);
3. a reference ``package.module:attribute`` given as the name (importable in worker
   processes too, so it also works with the process and Ray backends of evaluation).

The library itself registers only what it owns: the defenders ``track``, ``assign``,
``assign-backup``, ``assign-escort`` (escort pairs in teams of two), and the research switches
``assign-unconfirmed`` and ``assign-latest``.
It imports nothing from ``baselines``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from secenv.errors import InputError


@dataclass(frozen=True)
class Entry:
    """A registered object, or where to import it from (``module:attribute``)."""

    name: str
    target: str = ""
    obj: Any = None
    summary: str = ""

    def load(self) -> Any:
        if self.obj is not None or not self.target:
            return self.obj
        return resolve(self.target)


def resolve(target: str) -> Any:
    """The object a ``package.module:attribute`` reference names (``InputError`` if none)."""
    module, _, attr = target.partition(":")
    if not module or not attr:
        raise InputError(f"{target!r} is not a reference of the form package.module:attribute")
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as exc:
        raise InputError(f"{target!r}: cannot import {module!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise InputError(f"{target!r}: {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


class Registry:
    """Named objects of one kind (see the module docstring for the lookup order)."""

    def __init__(self, kind: str, group: str) -> None:
        self.kind = kind
        self.group = group
        self._local: dict[str, Entry] = {}
        self._installed: dict[str, Entry] | None = None

    def register(self, name: str, obj: Any = None, *, target: str = "", summary: str = "") -> None:
        """Register ``obj`` (or the reference ``target``, imported on first use) as ``name``;
        a later registration of the same name replaces the earlier one."""
        if not isinstance(name, str) or not name or ":" in name or "," in name:
            raise ValueError(f"a {self.kind} name must be a non-empty string without ':' or ','")
        if (obj is None) == (not target):
            raise ValueError("register exactly one of obj and target")
        if not summary and obj is not None:
            summary = _first_paragraph(obj)
        self._local[name] = Entry(name, target, obj, summary)

    def unregister(self, name: str) -> None:
        """Remove a name registered in this process."""
        self._local.pop(name, None)

    def _entry_points(self) -> dict[str, Entry]:
        if self._installed is None:
            self._installed = {
                ep.name: Entry(ep.name, ep.value) for ep in metadata.entry_points(group=self.group)
            }
        return self._installed

    def entries(self) -> dict[str, Entry]:
        """Every known name (this process's registrations win over installed ones)."""
        return {**self._entry_points(), **self._local}

    def names(self) -> list[str]:
        return sorted(self.entries())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.entries()

    def get(self, name: str) -> Any:
        """The object registered as ``name``, or the ``module:attribute`` it names; an
        ``InputError`` listing the known names otherwise."""
        entry = self.entries().get(name)
        if entry is not None:
            return entry.load()
        if ":" in name:
            return resolve(name)
        raise InputError(
            f"unknown {self.kind} {name!r}; known: {', '.join(self.names()) or 'none'} (or a "
            "reference package.module:attribute)"
        )

    def summary(self, name: str) -> str:
        """One line about ``name`` (its summary, else its docstring's first paragraph)."""
        entry = self.entries()[name]
        if entry.summary:
            return entry.summary
        return _first_paragraph(entry.load())


def _first_paragraph(obj: Any) -> str:
    """An object's ``summary`` (or a command's ``help``), else its docstring's first paragraph."""
    text = getattr(obj, "summary", "") or getattr(obj, "help", "") or (obj.__doc__ or "")
    return " ".join(str(text).strip().split("\n\n")[0].split())


planners = Registry("planner", "secenv.planners")
attackers = Registry("attacker", "secenv.attackers")
defenders = Registry("defender", "secenv.defenders")
commands = Registry("command", "secenv.commands")
rewards = Registry("reward term", "secenv.rewards")


def _track(plan: Any) -> None:
    """Robots follow their plan (no online tasks)."""
    del plan


def _assign(plan: Any) -> Any:
    """The Ch. 6 baseline: robots of teams with spare robots serve online tasks through
    certified deviations and the distributed assignment (secenv.defenders)."""
    from secenv.defenders.policy import AssignmentDefender

    return AssignmentDefender(plan)


def _assign_unconfirmed(plan: Any) -> Any:
    """Research switch: the Ch. 6 baseline as the thesis has it: no service confirmation (a
    task given to a robot is not offered again while it is away, served or not) and the latest
    certified regroup step (secenv.defenders.policy)."""
    from secenv.defenders.policy import AssignmentDefender

    return AssignmentDefender(plan, confirm=False, earliest=False)


def _assign_latest(plan: Any) -> Any:
    """Research switch: the baseline with service confirmation but the thesis's latest
    certified regroup step instead of the earliest the visit allows (secenv.defenders.policy)."""
    from secenv.defenders.policy import AssignmentDefender

    return AssignmentDefender(plan, earliest=False)


def _assign_backup(plan: Any) -> Any:
    """The baseline with service confirmation and a backup robot: each task also gets a second
    spare robot where one is free (secenv.defenders.policy)."""
    from secenv.defenders.policy import AssignmentDefender

    return AssignmentDefender(plan, backup=True)


def _assign_escort(plan: Any) -> Any:
    """The baseline with escort pairs: a team of two sends both robots to a task, each the
    other's verifier at every step (secenv.defenders.policy, secenv.runtime.Escort)."""
    from secenv.defenders.policy import AssignmentDefender

    return AssignmentDefender(plan, escort=True)


defenders.register("track", _track)
defenders.register("assign", _assign)
defenders.register("assign-unconfirmed", _assign_unconfirmed)
defenders.register("assign-backup", _assign_backup)
defenders.register("assign-latest", _assign_latest)
defenders.register("assign-escort", _assign_escort)

for _name, _term in (
    ("tasks-served", "TasksServed"),
    ("alarm-penalty", "AlarmPenalty"),
    ("attack-outcome", "AttackOutcome"),
    ("filter-interventions", "FilterInterventions"),
):
    rewards.register(_name, target=f"secenv.env.rewards:{_term}")
