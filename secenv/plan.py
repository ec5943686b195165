"""Plans: reference trajectories, verification events, flows and regroup tables, as JSON files.

A :class:`Plan` gives every team a trajectory ``(T+1, 2)`` and every robot a chain of
:class:`VerificationEvent` s (start, co-observations, cameras, regroups, goal). Robots follow
their team's trajectory unless they carry a ``route`` of their own (cross-trajectory robots of
the sub-team planner, Ch. 5), described by ``flows``.

Files (``"format": "secenv.plan/1"``) embed the scenario they were planned for, are written
atomically (temporary file, fsync, ``os.replace``), reject NaN/inf both ways and are validated on
load: shapes, event times inside the horizon, events consistent with the trajectories (the
verified robot really is within the verification radius), speeds within ``v_max`` and segments
clear of obstacles. All violations are listed in one :class:`PlanError`.

A plan can also be written by hand (YAML or JSON) in a *simple* form, with just the scenario,
team trajectories and an optional co-observation list (default: the scenario's schedule); the
events follow from them and the scenario's cameras (:meth:`Plan.from_simple`). A trajectory is
either ``T+1`` points or ``{keyframes: [[t, x, y], ...]}``, interpolated linearly.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.errors import InputError
from secenv.inputs import check_digits, check_nesting, exists, load_yaml, no_gc, read_input
from secenv.outputs import atomic_write_text
from secenv.scenario import (
    CONFIG_DIR,
    MAX_ITEMS,
    MAX_ROBOTS,
    Scenario,
    ScenarioError,
    load_scenario,
    robot_id,
    shipped_path,
)

FORMAT = "secenv.plan/1"
#: file suffixes of shipped plans, in lookup order
PLAN_SUFFIXES = (".json", ".yaml")
EventKind = Literal["start", "goal", "coobs", "camera", "regroup"]
EVENT_KINDS: tuple[str, ...] = ("start", "goal", "coobs", "camera", "regroup")
BASE = "base"
#: Most verification events of a plan file, all robots together (with its robots, flows,
#: regroup tables and trajectories at most :data:`secenv.scenario.MAX_ROBOTS`, legs of all
#: flows and co-observations of a simple plan at most :data:`secenv.scenario.MAX_ITEMS`),
#: checked before its entries are read: a file of 40,000 robot entries ran past 120 s, one
#: robot of 440,000 events took 27 s to load. (The check of a plan's events costs about
#: 30 us each.)
MAX_EVENTS = 100_000
#: Slack (m) of every distance check: plans come from numerical optimizers. A check of radius
#: ``r`` accepts a robot within ``r + CHECK_TOL`` of its centre (:func:`accepted`), and that one
#: rule serves the monitor and every proof about it (the audit, the certifier of run-time
#: changes, the deviation tables, the world generators): a window whose margin with the nominal
#: radii is below the tolerance is vulnerable.
CHECK_TOL = 1e-6
#: Distance tolerance (m) of a plan's own speed and obstacle checks.
TOL = CHECK_TOL


def accepted(radius: Any) -> Any:
    """The radius a check of nominal radius ``radius`` accepts (float or array):
    ``radius + CHECK_TOL``."""
    return radius + CHECK_TOL


class PlanError(InputError):
    """A plan that cannot be read, written or trusted; the message lists every problem."""


def _library_version() -> str:
    try:
        return version("secenv")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


@dataclass(frozen=True)
class VerificationEvent:
    """A check of one robot at step ``t``.

    ``verifier`` is the observing robot's id (``coobs``, ``regroup``), a camera name
    (``camera``) or ``"base"`` (``start``, ``goal``).
    """

    t: int
    kind: EventKind
    verifier: str = BASE

    def to_dict(self) -> dict[str, Any]:
        return {"t": self.t, "kind": self.kind, "verifier": self.verifier}


@dataclass(frozen=True)
class FlowLeg:
    """A cross-trajectory robot rides team ``team``'s trajectory during ``[t_from, t_to]``."""

    team: int
    t_from: int
    t_to: int


@dataclass(frozen=True)
class Flow:
    """Route of one cross-trajectory robot as trajectory legs (transits between them)."""

    robot: str
    legs: tuple[FlowLeg, ...]


@dataclass(frozen=True)
class RobotPlan:
    """One robot: its team, its verification chain and, if it leaves its team, its route."""

    id: str
    team: int
    events: tuple[VerificationEvent, ...]
    route: NDArray[np.float64] | None = None


@dataclass
class Plan:
    """A multi-robot plan for ``scenario``; see the module docstring."""

    scenario: Scenario
    trajectories: NDArray[np.float64]
    robots: tuple[RobotPlan, ...]
    flows: tuple[Flow, ...] = ()
    regroup: dict[int, NDArray[np.int64]] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    # --- queries ------------------------------------------------------------------------------
    def robot(self, rid: str) -> RobotPlan:
        """The robot ``rid`` (the first of that id), looked up in an index of
        :attr:`robots` made again whenever that tuple is replaced (a scan of all robots per
        lookup made the check of a 1,000-robot plan O(events x robots): 24 s)."""
        cached = self.__dict__.get("_robot_index")
        if cached is None or cached[0] is not self.robots:
            index: dict[str, RobotPlan] = {}
            for r in self.robots:
                index.setdefault(r.id, r)
            cached = (self.robots, index)
            self.__dict__["_robot_index"] = cached
        try:
            return cached[1][rid]
        except (KeyError, TypeError):  # (an unhashable id cannot name a robot either)
            pass
        raise KeyError(f"no robot {rid!r} in the plan (robots: {[r.id for r in self.robots]})")

    @property
    def robot_ids(self) -> list[str]:
        return [r.id for r in self.robots]

    def positions(self, rid: str) -> NDArray[np.float64]:
        """Planned positions ``(T+1, 2)`` of a robot."""
        r = self.robot(rid)
        return r.route if r.route is not None else self.trajectories[r.team - 1]

    def end_team(self, rid: str) -> int:
        """The team whose goal a robot ends at: its own, or its flow's last leg's team."""
        for f in self.flows:
            if f.robot == rid and f.legs:
                return f.legs[-1].team
        return self.robot(rid).team

    def disk(self, rid: str, event: VerificationEvent) -> tuple[NDArray[np.float64], float]:
        """Verification disk ``(centre, radius)``: where the check accepts the robot at ``t``.

        Co-observation / regroup: within ``d_max`` of the verifier's planned position. Camera:
        within the camera's range of the camera. Start: exactly the team's start (the CE
        deployed it). Goal: within ``goal_radius`` of the goal of the team it ends with
        (:meth:`end_team`; a cross-trajectory robot may end on another team's trajectory).
        """
        sc = self.scenario
        team = sc.teams[self.robot(rid).team - 1]
        if event.kind == "start":
            return np.asarray(team.start, dtype=np.float64), 0.0
        if event.kind == "goal":
            goal = sc.teams[self.end_team(rid) - 1].goal
            return np.asarray(goal, dtype=np.float64), sc.goal_radius
        if event.kind == "camera":
            cam = next(c for c in sc.cameras if c.name == event.verifier)
            return np.asarray(cam.position, dtype=np.float64), cam.range
        return self.positions(event.verifier)[event.t], sc.d_max

    def digest(self) -> str:
        """SHA-256 of the plan's content (scenario, trajectories, robots, flows; not metadata)."""
        d = self.to_dict()
        d.pop("metadata")
        d.pop("secenv_version")
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    # --- validation ---------------------------------------------------------------------------
    def check(self) -> list[str]:
        """Every inconsistency of the plan with its scenario, as readable messages."""
        sc = self.scenario
        T = sc.horizon
        errs: list[str] = []
        traj = self.trajectories
        if traj.shape != (len(sc.teams), T + 1, 2):
            return [
                f"trajectories: expected shape {(len(sc.teams), T + 1, 2)} "
                f"(teams, horizon + 1, 2), got {traj.shape}"
            ]
        if not np.all(np.isfinite(traj)):
            return ["trajectories: contain NaN or inf"]
        ids = [r.id for r in self.robots]
        if not ids:
            return [f"robots: empty; the scenario has robots {sc.robot_ids()}"]
        if len(set(ids)) != len(ids):
            errs.append(f"robots: duplicate ids in {ids}")
        want = sc.robot_ids()
        if set(ids) != set(want):
            missing, extra = sorted(set(want) - set(ids)), sorted(set(ids) - set(want))
            errs.append(
                f"robots: ids must be the scenario's {want}"
                + (f"; missing {missing}" if missing else "")
                + (f"; not in the scenario {extra}" if extra else "")
            )
        for r in self.robots:
            if r.id in want and not r.id.startswith(f"robot_{r.team}_"):
                errs.append(f"robot {r.id}: team {r.team} does not match its id")
        shape = []  # every robot's team and route first: the event checks read positions
        for r in self.robots:
            if not 1 <= r.team <= len(sc.teams):
                shape.append(f"robot {r.id}: team {r.team} does not exist")
            elif r.route is not None and (
                r.route.shape != (T + 1, 2) or not np.all(np.isfinite(r.route))
            ):
                shape.append(
                    f"robot {r.id}: route must be finite with shape {(T + 1, 2)}, got "
                    f"{r.route.shape}"
                )
        if shape:
            return errs + shape
        cams = {c.name: c for c in sc.cameras}
        # sets for the membership tests of every event (lists made them O(events x robots))
        known = set(ids)
        active = {c.name: set(c.times) for c in sc.cameras}
        paths: list[tuple[str, NDArray[np.float64]]] = [
            (f"team {p}", traj[p - 1]) for p in range(1, len(sc.teams) + 1)
        ]
        for r in self.robots:
            where = f"robot {r.id}"
            if r.route is not None:
                paths.append((where, r.route))
            times = [e.t for e in r.events]
            if times != sorted(times):
                errs.append(f"{where}: events are not in time order")
            kinds = [e.kind for e in r.events]
            if not r.events or r.events[0].kind != "start" or r.events[0].t != 0:
                errs.append(f"{where}: the first event must be 'start' at t=0")
            if not r.events or r.events[-1].kind != "goal" or r.events[-1].t != T:
                errs.append(f"{where}: the last event must be 'goal' at t={T}")
            if kinds.count("start") > 1 or kinds.count("goal") > 1:
                errs.append(f"{where}: more than one start or goal event")
            pos = self.positions(r.id)
            for i, e in enumerate(r.events):
                at = f"{where} event {i} ({e.kind} t={e.t})"
                if e.kind not in EVENT_KINDS:
                    errs.append(f"{at}: unknown kind (known: {EVENT_KINDS})")
                    continue
                if not 0 <= e.t <= T:
                    errs.append(f"{at}: time outside [0, {T}]")
                    continue
                if e.kind in ("coobs", "regroup"):
                    if e.verifier not in known or e.verifier == r.id:
                        errs.append(
                            f"{at}: verifier {e.verifier!r} is not another robot of the plan"
                        )
                        continue
                    if e.kind == "regroup" and self.robot(e.verifier).team != r.team:
                        errs.append(f"{at}: a regroup is verified by a robot of the same team")
                elif e.kind == "camera":
                    if e.verifier not in cams:
                        errs.append(f"{at}: unknown camera {e.verifier!r}")
                        continue
                    if e.t not in active[e.verifier]:
                        errs.append(f"{at}: camera {e.verifier!r} is not active at t={e.t}")
                centre, radius = self.disk(r.id, e)
                gap = float(np.linalg.norm(pos[e.t] - centre))
                if gap > accepted(radius):
                    errs.append(
                        f"{at}: planned position is {gap:.4g} m from the verifier, "
                        f"more than the allowed {radius:.4g} m"
                    )
        step = sc.step_length
        obstacles = sc.obstacle_polygons()
        for where, path in paths:
            speed = np.linalg.norm(np.diff(path, axis=0), axis=1)
            bad = np.flatnonzero(speed > step + TOL)
            if bad.size:
                errs.append(
                    f"{where}: moves {speed[bad[0]]:.4g} m in step {bad[0]}->{bad[0] + 1}, "
                    f"more than v_max*dt = {step:.4g} m ({bad.size} such steps)"
                )
            for obs in obstacles:
                hit, _ = obs.segment_hits(path[:-1], path[1:], tol=-TOL)
                if np.any(hit):
                    k = int(np.flatnonzero(hit)[0])
                    errs.append(f"{where}: crosses obstacle {obs.name!r} in step {k}->{k + 1}")
        for f in self.flows:
            if f.robot not in ids:
                errs.append(f"flow of {f.robot!r}: no such robot")
            elif f.legs and f.legs[0].team != self.robot(f.robot).team:
                errs.append(f"flow of {f.robot!r}: its first leg is not on its own team")
            for leg in f.legs:
                if not (1 <= leg.team <= len(sc.teams) and 0 <= leg.t_from <= leg.t_to <= T):
                    errs.append(f"flow of {f.robot!r}: bad leg {leg}")
                elif f.robot in ids:
                    span = slice(leg.t_from, leg.t_to + 1)
                    off = np.abs(self.positions(f.robot)[span] - traj[leg.team - 1][span])
                    if off.size and off.max() > TOL:
                        errs.append(
                            f"flow of {f.robot!r}: the route leaves team {leg.team}'s "
                            f"trajectory during its leg [{leg.t_from}, {leg.t_to}]"
                        )
        for team, table in self.regroup.items():
            if not 1 <= team <= len(sc.teams) or np.shape(table) != (T + 1,):
                errs.append(
                    f"regroup[{team}]: expected a table of {T + 1} steps for an existing team"
                )
        return errs

    def validate(self) -> Plan:
        """Raise :class:`PlanError` listing every violation; return ``self`` when clean."""
        errs = self.check()
        if errs:
            raise PlanError(
                f"plan for scenario {self.scenario.name!r} is inconsistent:\n  " + "\n  ".join(errs)
            )
        return self

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_simple(
        cls,
        scenario: Scenario,
        trajectories: ArrayLike,
        coobservations: Iterable[Mapping[str, Any]] | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> Plan:
        """Build a plan from team trajectories and a co-observation list.

        Every robot gets its start and goal, a ``coobs`` event for each co-observation of its
        team (verified by the first robot of the other team) and a ``camera`` event for each
        active time of each camera watching its team. ``coobservations`` defaults to the
        scenario's schedule; items are ``{"teams": [a, b], "t": t}``.
        """
        traj = np.asarray(trajectories, dtype=np.float64)
        items: list[Mapping[str, Any]] = (
            [{"teams": c.teams, "t": c.t} for c in scenario.schedule]
            if coobservations is None
            else list(coobservations)
        )
        T = scenario.horizon
        robots = []
        for p, team in enumerate(scenario.teams, 1):
            events = [VerificationEvent(0, "start"), VerificationEvent(T, "goal")]
            for c in items:
                a, b = c["teams"]
                if p in (a, b):
                    other = b if p == a else a
                    events.append(VerificationEvent(int(c["t"]), "coobs", robot_id(other, 1)))
            for cam in scenario.cameras:
                if p in cam.teams:
                    events.extend(VerificationEvent(t, "camera", cam.name) for t in cam.times)
            order = {"start": 0, "coobs": 1, "camera": 1, "regroup": 1, "goal": 2}
            events.sort(key=lambda e: (e.t, order[e.kind]))
            for k in range(1, team.robots + 1):
                robots.append(RobotPlan(robot_id(p, k), p, tuple(events)))
        return cls(scenario, traj, tuple(robots), metadata=dict(metadata or {}))

    # --- serialization ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "secenv_version": _library_version(),
            "scenario": self.scenario.to_dict(),
            "trajectories": self.trajectories.tolist(),
            "robots": [
                {
                    "id": r.id,
                    "team": r.team,
                    "events": [e.to_dict() for e in r.events],
                    "route": None if r.route is None else r.route.tolist(),
                }
                for r in self.robots
            ],
            "flows": [
                {"robot": f.robot, "legs": [[g.team, g.t_from, g.t_to] for g in f.legs]}
                for f in self.flows
            ],
            "regroup": {str(k): np.asarray(v).tolist() for k, v in self.regroup.items()},
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>", base_dir: Path | None = None) -> Plan:
        """Parse a full (``format`` key) or simple plan mapping; does not validate consistency."""
        if not isinstance(data, dict):
            raise PlanError(f"{source}: a plan must be a mapping, got {type(data).__name__}")
        _check_sizes(data, source)
        scenario = _scenario_of(data, source, base_dir)
        if "format" not in data:
            unknown = set(data) - {"scenario", "trajectories", "coobservations", "metadata"}
            if unknown:
                raise PlanError(f"{source}: unknown keys in simple plan: {sorted(unknown)}")
            if "trajectories" not in data:
                raise PlanError(f"{source}: missing 'trajectories'")
            try:
                co = data.get("coobservations")
                traj = [
                    _keyframes(t, scenario.horizon, source, i)
                    if isinstance(t, dict)
                    else _array(t, source, f"trajectories[{i}]")
                    for i, t in enumerate(data["trajectories"])
                ]
                want = (scenario.horizon + 1, 2)
                for i, t in enumerate(traj):
                    if t.shape != want:
                        raise PlanError(
                            f"{source}: trajectories[{i}]: expected {want[0]} points "
                            f"(horizon + 1) of 2 coordinates, got shape {t.shape}"
                        )
                return cls.from_simple(
                    scenario,
                    np.stack(traj) if traj else np.zeros((0, *want)),
                    co,
                    data.get("metadata"),
                )
            except (KeyError, TypeError, ValueError) as exc:
                raise PlanError(f"{source}: bad co-observation list: {exc}") from None
        if data["format"] != FORMAT:
            raise PlanError(
                f"{source}: unsupported plan format {data['format']!r} (expected {FORMAT!r})"
            )
        required = {"format", "scenario", "trajectories", "robots"}
        missing = required - set(data)
        if missing:
            raise PlanError(f"{source}: missing keys {sorted(missing)}")
        allowed = required | {"secenv_version", "flows", "regroup", "metadata", "digest"}
        if set(data) - allowed:
            raise PlanError(f"{source}: unknown keys {sorted(set(data) - allowed)}")
        robots = _robots(data["robots"], source)
        if not isinstance(data.get("metadata") or {}, dict):
            raise PlanError(f"{source}: metadata: expected a mapping")
        try:
            flows = tuple(
                Flow(
                    str(f["robot"]), tuple(FlowLeg(int(a), int(b), int(c)) for a, b, c in f["legs"])
                )
                for f in data.get("flows", [])
            )
            regroup = {
                int(k): np.asarray(v, dtype=np.int64) for k, v in data.get("regroup", {}).items()
            }
        except (KeyError, TypeError, ValueError) as exc:
            raise PlanError(f"{source}: malformed robots/flows/regroup entry: {exc!r}") from None
        plan = cls(
            scenario,
            _array(data["trajectories"], source, "trajectories"),
            robots,
            flows,
            regroup,
            dict(data.get("metadata") or {}),
        )
        if "digest" in data and data["digest"] != plan.digest():
            raise PlanError(
                f"{source}: the content does not match its digest (the file was changed after "
                "it was written); re-save it with Plan.save, or remove 'digest' to accept the "
                "change"
            )
        _check_shipped(scenario, plan.metadata, source)
        return plan

    def save(self, path: str | Path) -> Path:
        """Validate, then write atomically: a crash leaves the previous file intact."""
        self.validate()
        try:
            text = json.dumps(self.to_file_dict(), indent=1, allow_nan=False, default=_json_default)
        except ValueError as exc:
            raise PlanError(f"cannot save plan: {exc} (NaN or inf in metadata?)") from None
        atomic_write_text(Path(path), text)
        return Path(path)

    def to_file_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` plus the content ``digest`` that loading verifies."""
        return {**self.to_dict(), "digest": self.digest()}


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"cannot serialize {type(o).__name__}")


def _keyframes(spec: dict[str, Any], horizon: int, source: str, i: int) -> NDArray[np.float64]:
    """``{"keyframes": [[t, x, y], ...]}``: positions interpolated linearly between keyframes."""
    where = f"trajectories[{i}]"
    if set(spec) != {"keyframes"}:
        raise PlanError(f"{source}: {where}: a mapping trajectory takes only 'keyframes'")
    kf = _array(spec["keyframes"], source, f"{where}.keyframes")
    if kf.ndim != 2 or kf.shape[1] != 3 or len(kf) < 1:
        raise PlanError(f"{source}: {where}.keyframes: expected rows [t, x, y]")
    t = kf[:, 0]
    if t[0] != 0 or t[-1] != horizon or np.any(np.diff(t) <= 0) or np.any(t != np.round(t)):
        raise PlanError(
            f"{source}: {where}.keyframes: integer times must increase from 0 to "
            f"the horizon {horizon}"
        )
    steps = np.arange(horizon + 1)
    return np.stack([np.interp(steps, t, kf[:, 1]), np.interp(steps, t, kf[:, 2])], axis=1)


def _array(value: Any, source: str, what: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise PlanError(f"{source}: {what} is not a numeric array") from None
    if not np.all(np.isfinite(arr)):
        raise PlanError(f"{source}: {what} contains NaN or inf")
    return arr


def _scenario_of(data: dict[str, Any], source: str, base_dir: Path | None) -> Scenario:
    sc = data.get("scenario")
    if sc is None:
        raise PlanError(f"{source}: missing 'scenario'")
    try:
        if isinstance(sc, dict):
            return Scenario.from_dict(sc, source=f"{source} (embedded scenario)")
        if isinstance(sc, str):
            p = Path(sc)
            if base_dir is not None and not p.is_absolute() and (base_dir / p).exists():
                p = base_dir / p
            try:
                return load_scenario(p if p.exists() else sc)
            except ScenarioError as exc:
                raise PlanError(f"{source}: its scenario {sc!r}: {exc}") from None
    except ScenarioError as exc:
        raise PlanError(str(exc)) from None
    raise PlanError(f"{source}: 'scenario' must be a mapping or a scenario name/path")


def _check_shipped(scenario: Scenario, metadata: dict[str, Any], source: str) -> None:
    """A plan's embedded scenario named like a shipped scenario must be that scenario: a
    deleted forbidden region must not make a plan audit secure. A deliberate change says so
    in ``metadata["scenario_override"]`` (a reason), or renames the scenario."""
    from secenv.scenario import SCENARIO_DIR

    if metadata.get("scenario_override") or not (SCENARIO_DIR / f"{scenario.name}.yaml").exists():
        return
    shipped = load_scenario(scenario.name)
    if shipped.digest() == scenario.digest():
        return
    a, b = shipped.to_dict(), scenario.to_dict()
    fields = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    raise PlanError(
        f"{source}: its scenario is named {scenario.name!r} like the shipped scenario but "
        f"differs in {fields}; rename it (scenario 'name') to use a modified copy, or set "
        "metadata.scenario_override to the reason"
    )


def _check_sizes(data: dict[str, Any], source: str) -> None:
    """The size limits (:data:`MAX_EVENTS`) on a plan mapping's lists, before any entry is
    read; every one over its limit named."""

    def n(value: Any) -> int:
        return len(value) if isinstance(value, (list, dict)) else 0

    errors = []
    for key, limit in (
        ("trajectories", MAX_ROBOTS),
        ("robots", MAX_ROBOTS),
        ("flows", MAX_ROBOTS),
        ("regroup", MAX_ROBOTS),
        ("coobservations", MAX_ITEMS),
    ):
        if n(data.get(key)) > limit:
            errors.append(f"{key}: {n(data.get(key)):,} entries, more than the limit {limit:,}")
    for key, inner, limit in (("robots", "events", MAX_EVENTS), ("flows", "legs", MAX_ITEMS)):
        entries = data.get(key)
        if isinstance(entries, list) and len(entries) <= MAX_ROBOTS:
            total = sum(n(e.get(inner)) for e in entries if isinstance(e, dict))
            if total > limit:
                errors.append(f"{key}: {total:,} {inner} in all, more than the limit {limit:,}")
    if errors:
        raise PlanError(f"{source}: " + "; ".join(errors))


def _strict_int(v: Any, where: str, source: str) -> int:
    """An integer field: ``8.9``, ``"8"`` and ``true`` are refused, not coerced."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise PlanError(f"{source}: {where}: expected an integer, got {v!r}")
    return v


def _robots(items: Any, source: str) -> tuple[RobotPlan, ...]:
    """The ``robots`` list of a full plan file, with strict types and no unknown keys."""
    if not isinstance(items, list) or not items:
        raise PlanError(f"{source}: robots: expected a non-empty list of robot entries")
    out = []
    for i, r in enumerate(items):
        where = f"robots[{i}]"
        if not isinstance(r, dict):
            raise PlanError(f"{source}: {where}: expected a mapping")
        unknown = set(r) - {"id", "team", "events", "route"}
        missing = {"id", "team", "events"} - set(r)
        if unknown or missing:
            raise PlanError(
                f"{source}: {where}: "
                + (f"unknown keys {sorted(unknown)}" if unknown else f"missing {sorted(missing)}")
            )
        if not isinstance(r["id"], str):
            raise PlanError(f"{source}: {where}.id: expected a string, got {r['id']!r}")
        team = _strict_int(r["team"], f"{where}.team", source)
        if not isinstance(r["events"], list):
            raise PlanError(f"{source}: {where}.events: expected a list")
        events = []
        for k, e in enumerate(r["events"]):
            at = f"{where}.events[{k}]"
            if not isinstance(e, dict):
                raise PlanError(f"{source}: {at}: expected a mapping")
            if set(e) - {"t", "kind", "verifier"} or not {"t", "kind"} <= set(e):
                raise PlanError(
                    f"{source}: {at}: keys must be t, kind and verifier, got {sorted(e)}"
                )
            verifier = e.get("verifier", BASE)
            if not isinstance(e["kind"], str) or not isinstance(verifier, str):
                raise PlanError(f"{source}: {at}: kind and verifier must be strings")
            kind = cast(EventKind, e["kind"])  # any string here: Plan.check names unknown kinds
            events.append(VerificationEvent(_strict_int(e["t"], f"{at}.t", source), kind, verifier))
        route = r.get("route")
        out.append(
            RobotPlan(
                id=r["id"],
                team=team,
                events=tuple(events),
                route=None if route is None else _array(route, source, f"{where}.route"),
            )
        )
    return tuple(out)


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """JSON objects with a key given twice are refused (``json`` keeps the last silently)."""
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise PlanError(f"duplicate key {k!r} in a JSON object")
        out[k] = v
    return out


def _finite_float(text: str) -> float:
    x = float(text)
    if not math.isfinite(x):
        raise PlanError(f"number {text[:20]} is out of range (not finite) in plan file")
    return x


def _reject_constant(name: str) -> float:
    raise PlanError(f"non-finite number {name} in plan file")


def shipped_plans() -> list[str]:
    """Names of the shipped plans (package data)."""
    return sorted(p.stem for p in (CONFIG_DIR / "plans").iterdir() if p.suffix in PLAN_SUFFIXES)


def resolve_plan_path(name_or_path: str | Path) -> Path:
    """A plan file as given (see :func:`secenv.scenario.shipped_path`), or a shipped plan by
    name; a path that names nothing is returned as is (reading it reports the error)."""
    p = shipped_path(Path(name_or_path))
    if exists(p) or p.suffix or len(p.parts) != 1:
        return p
    for suffix in PLAN_SUFFIXES:
        candidate = CONFIG_DIR / "plans" / f"{p.name}{suffix}"
        if exists(candidate):
            return candidate
    raise PlanError(
        f"no plan file or shipped plan named {str(name_or_path)!r} (shipped: {shipped_plans()})"
    )


def load_plan(path: str | Path, scenario: Scenario | None = None, strict: bool = True) -> Plan:
    """Load a plan file (full JSON, or simple YAML/JSON) and validate it.

    ``path``: a file, a ``configs/...`` path of the shipped data (from any directory), or the
    name of a shipped plan (``thesis_6_6_admm_unsecured``; ``secenv scenarios`` lists them).
    ``scenario``: when given, the plan must have been made for exactly this scenario.
    ``strict``: raise on any inconsistency (default); otherwise the problems are stored in
    ``plan.metadata["violations"]``.
    """
    path = resolve_plan_path(path)
    if path.suffix in (".yaml", ".yml"):
        data = load_yaml(path, PlanError)  # reads and bounds the file itself
        _reject_nonfinite(data, path)
    else:
        text = read_input(path, PlanError, "plan file")
        check_nesting(text, path, PlanError)
        check_digits(text, path, PlanError)
        try:
            with no_gc():
                data = json.loads(
                    text,
                    parse_constant=_reject_constant,
                    parse_float=_finite_float,
                    object_pairs_hook=_unique_keys,
                )
        except json.JSONDecodeError as exc:
            raise PlanError(
                f"{path}: not valid JSON (truncated or corrupt file?): {exc.msg} at "
                f"line {exc.lineno} column {exc.colno}"
            ) from None
        except PlanError as exc:
            raise PlanError(f"{path}: {exc}") from None
    plan = Plan.from_dict(data, source=str(path), base_dir=path.parent)
    if scenario is not None and plan.scenario.digest() != scenario.digest():
        raise PlanError(
            f"{path}: the plan was made for scenario {plan.scenario.name!r} "
            f"(digest {plan.scenario.digest()[:12]}), not for {scenario.name!r} "
            f"(digest {scenario.digest()[:12]})"
        )
    if strict:
        try:
            plan.validate()
        except PlanError as exc:
            raise PlanError(f"{path}: {exc}") from None
    else:
        plan.metadata["violations"] = plan.check()
    return plan


def _reject_nonfinite(data: Any, path: Path) -> None:
    stack: list[Any] = [data]
    while stack:
        x = stack.pop()
        if isinstance(x, float) and not math.isfinite(x):
            raise PlanError(f"{path}: non-finite number {x} in plan file")
        if isinstance(x, dict):
            stack.extend(x.values())
        elif isinstance(x, Sequence) and not isinstance(x, str):
            stack.extend(x)
