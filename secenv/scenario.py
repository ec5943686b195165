"""Scenario model: the world a plan is made for, loaded strictly from YAML.

A scenario holds the workspace bounds, obstacles and forbidden regions (convex polygons), the
teams (start, goal, number of robots), the time grid (horizon ``T`` steps of ``dt`` seconds), the
speed limit ``v_max`` and sensing distance ``d_max``, the sensing field of the mapping objective
(Sec. 2.4), fixed cameras, the co-observation schedule and waypoints a planner must satisfy, the
online-task process (Ch. 6) and the attacker's settings.

Loading is strict: unknown keys, NaN/inf, duplicate YAML keys and type coercions (``"1"`` for a
number, ``true`` for a number, ``1.5`` for an integer) are errors, and every error names the path
of the offending field, e.g. ``forbidden[1].vertices: polygon is not convex``. The file itself
is read, bounded and parsed by :mod:`secenv.inputs`.

Numbering: teams are numbered from 1 in the order they are listed (as in the thesis: "robot 1",
"robot 2"); robot ``k`` (from 1) of team ``p`` has the id ``robot_<p>_<k>``.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from secenv.errors import InputError
from secenv.geometry.polygon import ConvexPolygon, check_convex_polygon
from secenv.inputs import exists, load_yaml

#: The shipped scenarios, plans and training settings: package data (``secenv/configs``, also
#: reachable as ``configs/`` from a source checkout), so an installed wheel has them too. An
#: installed package is a directory on disk (not a zip), so this is a real path.
CONFIG_DIR = Path(str(importlib.resources.files("secenv") / "configs"))
SCENARIO_DIR = CONFIG_DIR / "scenarios"
DEFAULT_SCENARIO = "thesis_4_5_1"

#: Largest magnitude of a number in a scenario (a coordinate or a length in metres, a rate,
#: a gain): squares and products of larger ones overflow float64 (a vertex at 1e300 ended in
#: an OverflowError) or leave no precision for a step of a robot.
MAX_MAGNITUDE = 1e9
#: Smallest value of a positive scale (``sigma_c``, ``d_max``, ``dt``, ...): the squares of
#: smaller ones underflow to zero (``sigma_c: 1e-300`` ended in a ZeroDivisionError).
MIN_POSITIVE = 1e-9


#: Size limits of a scenario (documented in ``docs/cli.md``), checked on the file's lists before
#: any of their items is validated: robots in all (and teams), positions per episode
#: (horizon x robots), information-field points; vertices of one polygon and of all, regions
#: (obstacles and forbidden regions together); items of the other lists (co-observations,
#: waypoints, cameras, the cameras' times together, scripted tasks); a name's characters.
#: The horizon (10,000 steps) and robots per team (1,000) are bounded in the fields.
#: (A 5,000-gon obstacle ran past 120 s of planning at --max-iter 20; a plan file with a
#: camera of 8 million times took 9 s to load, one of 700,000 co-observations 27 s.)
MAX_ROBOTS = 1_000
MAX_ROBOT_STEPS = 2_000_000
MAX_FIELD_POINTS = 1_000_000
MAX_POLYGON_VERTICES = 1_000
MAX_VERTICES = 10_000
MAX_REGIONS = 1_000
MAX_ITEMS = 10_000
MAX_NAME = 200


def _not_tiny(x: float) -> float:
    if x < MIN_POSITIVE:
        raise ValueError(f"{x:.3g} is too small: give at least {MIN_POSITIVE:g}")
    return x


Coordinate = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE)]
Point = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
NonNegInt = Annotated[int, Field(ge=0)]
Positive = Annotated[float, Field(gt=0, le=MAX_MAGNITUDE), AfterValidator(_not_tiny)]
NonNeg = Annotated[float, Field(ge=0, le=MAX_MAGNITUDE)]
Name = Annotated[str, Field(max_length=MAX_NAME)]


class ScenarioError(InputError):
    """A scenario that cannot be loaded; the message names the file and every bad field."""


def robot_id(team: int, k: int) -> str:
    """Id of robot ``k`` (from 1) of team ``team`` (from 1)."""
    return f"robot_{team}_{k}"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class Region(_Model):
    """A named convex polygon; vertices are validated and stored counter-clockwise."""

    name: Name
    vertices: Annotated[list[Point], Field(min_length=3)]

    @field_validator("vertices")
    @classmethod
    def _convex(cls, v: list[list[float]]) -> list[list[float]]:
        return check_convex_polygon(v).tolist()

    def polygon(self) -> ConvexPolygon:
        return ConvexPolygon(self.name, np.asarray(self.vertices, dtype=np.float64))


class Team(_Model):
    """A sub-team: robots sharing one reference trajectory from ``start`` to ``goal``."""

    start: Point
    goal: Point
    robots: Annotated[int, Field(ge=1, le=1000)] = 1


class CoObservation(_Model):
    """Two teams must be within ``d_max`` of each other at step ``t`` (Sec. 4.3)."""

    teams: Annotated[list[Annotated[int, Field(ge=1)]], Field(min_length=2, max_length=2)]
    t: NonNegInt


class Waypoint(_Model):
    """A team must pass within ``radius`` of ``position`` during the window (Sec. 3.3.5)."""

    team: Annotated[int, Field(ge=1)]
    position: Point
    window: Annotated[list[NonNegInt], Field(min_length=2, max_length=2)]
    radius: NonNeg = 0.0


class Camera(_Model):
    """A fixed camera (checkpoint) verifying robots of ``teams`` within ``range`` at ``times``."""

    name: Name
    position: Point
    range: Positive
    times: Annotated[list[NonNegInt], Field(min_length=1)]
    teams: Annotated[list[Annotated[int, Field(ge=1)]], Field(min_length=1)]


class Field_(_Model):
    """Sensing field of the mapping objective (Sec. 2.4, eqs. 2.2-2.4).

    Field points are the centres of a regular grid of cells of side ``spacing`` covering the
    bounds. ``sigma_c`` and ``gain`` (``K``) shape the Gaussian information of eq. (2.4);
    points farther than ``sensing_range`` from a robot receive no information from it (the
    Gaussian is shifted to reach 0 there continuously, see :mod:`secenv.mapping`);
    ``process_noise`` is the diagonal of ``Q`` in eq. (2.2).
    """

    spacing: Positive = 1.0
    sigma_c: Positive = 1.0
    gain: Positive = 1.0
    sensing_range: Positive = 3.0
    process_noise: NonNeg = 0.0


class ScriptedTask(_Model):
    """An online task appearing at step ``t`` at ``position``; served within ``radius``."""

    t: NonNegInt
    position: Point
    radius: Positive = 0.3
    lifetime: Annotated[int, Field(ge=1)] | None = None


class ScriptedTasks(_Model):
    kind: Literal["scripted"]
    items: list[ScriptedTask] = []


class PoissonTasks(_Model):
    """Tasks arriving as a Poisson process (``rate`` per step), uniform in ``area``."""

    kind: Literal["poisson"]
    rate: Positive
    area: Annotated[list[Point], Field(min_length=2, max_length=2)] | None = None
    radius: Positive = 0.3
    lifetime: Annotated[int, Field(ge=1)] = 10


class Attacker(_Model):
    """Which robots may be compromised (``None``: any) and from which step on."""

    robots: list[Name] | None = None
    from_time: NonNegInt = 0


class Security(_Model):
    """Verification radii of the base stations.

    A robot's start is known exactly (radius 0: the CE deployed it there). At the goal the base
    checks it within ``goal_radius`` (default ``d_max``).
    """

    goal_radius: NonNeg | None = None


def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "<root>"


class Scenario(_Model):
    """A validated world. Build it with :func:`load_scenario` or :meth:`from_dict`."""

    name: Name
    description: Annotated[str, Field(max_length=100 * MAX_NAME)] = ""
    bounds: Annotated[list[Point], Field(min_length=2, max_length=2)]
    horizon: Annotated[int, Field(ge=1, le=10_000)]
    dt: Positive = 1.0
    v_max: Positive
    d_max: Positive
    obstacles: list[Region] = []
    forbidden: list[Region] = []
    teams: Annotated[list[Team], Field(min_length=1)]
    schedule: list[CoObservation] = []
    waypoints: list[Waypoint] = []
    cameras: list[Camera] = []
    field: Field_ = Field_()
    tasks: Annotated[ScriptedTasks | PoissonTasks, Field(discriminator="kind")] | None = None
    attacker: Attacker = Attacker()
    security: Security = Security()

    @model_validator(mode="before")
    @classmethod
    def _sizes(cls, data: Any) -> Any:
        """The size limits on the lists as given, before their items are validated (a
        list of a million items took seconds to validate, then its checks more)."""
        if not isinstance(data, dict):
            return data

        def items(value: Any) -> list[Any]:
            return value if isinstance(value, list) else []

        errors: list[str] = []

        def over(what: str, n: int, limit: int, unit: str = "items") -> None:
            if n > limit:
                errors.append(f"{what}: {n:,} {unit}, more than the limit {limit:,}")

        over("teams", len(items(data.get("teams"))), MAX_ROBOTS, "teams")
        regions = len(items(data.get("obstacles"))) + len(items(data.get("forbidden")))
        over("obstacles and forbidden", regions, MAX_REGIONS, "regions")
        vertices = 0
        for group in ("obstacles", "forbidden"):
            for i, reg in enumerate(items(data.get(group))[: MAX_REGIONS + 1]):
                n = len(items(reg.get("vertices"))) if isinstance(reg, dict) else 0
                vertices += n
                over(f"{group}[{i}].vertices", n, MAX_POLYGON_VERTICES, "vertices")
        over("obstacles and forbidden", vertices, MAX_VERTICES, "vertices in all")
        for key in ("schedule", "waypoints", "cameras"):
            over(key, len(items(data.get(key))), MAX_ITEMS)
        times = sum(
            len(items(c.get("times")))
            for c in items(data.get("cameras"))[: MAX_ITEMS + 1]
            if isinstance(c, dict)
        )
        over("cameras", times, MAX_ITEMS, "times in all")
        tasks, attacker = data.get("tasks"), data.get("attacker")
        if isinstance(tasks, dict):
            over("tasks.items", len(items(tasks.get("items"))), MAX_ITEMS)
        if isinstance(attacker, dict):
            over("attacker.robots", len(items(attacker.get("robots"))), MAX_ROBOTS, "robots")
        if errors:
            raise ValueError("; ".join(errors))
        return data

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        errors: list[str] = []
        (x0, y0), (x1, y1) = self.bounds
        if not (x1 > x0 and y1 > y0):
            errors.append(
                f"bounds: need [[xmin, ymin], [xmax, ymax]] with max > min, got {self.bounds}"
            )

        def inside(p: list[float]) -> bool:
            return x0 <= p[0] <= x1 and y0 <= p[1] <= y1

        names: set[str] = set()
        for group in ("obstacles", "forbidden"):
            for i, reg in enumerate(getattr(self, group)):
                if reg.name in names:
                    errors.append(f"{group}[{i}].name: duplicate region name {reg.name!r}")
                names.add(reg.name)
                for j, v in enumerate(reg.vertices):
                    if not inside(v):
                        errors.append(
                            f"{group}[{i}].vertices: vertex {j} {v} is outside the bounds"
                        )
        blocked = [("obstacle", r) for r in self.obstacles]
        blocked += [("forbidden region", r) for r in self.forbidden]
        ends = [
            (i, key, getattr(spec, key))
            for i, spec in enumerate(self.teams)
            for key in ("start", "goal")
        ]
        points = np.asarray([p for _, _, p in ends], dtype=np.float64).reshape(-1, 2)
        # each region once, all starts and goals at a time (it was a polygon per point)
        within = [reg.polygon().contains(points) for _, reg in blocked]
        for k, (i, key, p) in enumerate(ends):
            if not inside(p):
                errors.append(f"teams[{i}].{key}: {p} is outside the bounds")
            for (g, reg), hit in zip(blocked, within, strict=True):
                if hit[k]:
                    errors.append(f"teams[{i}].{key}: {p} lies inside {g} {reg.name!r}")
        n_teams = len(self.teams)
        T = self.horizon
        n_robots = sum(t.robots for t in self.teams)
        if n_robots > MAX_ROBOTS:
            errors.append(f"teams: {n_robots} robots in all, more than the limit {MAX_ROBOTS}")
        if n_robots * (T + 1) > MAX_ROBOT_STEPS:
            errors.append(
                f"horizon x robots: {T + 1} steps x {n_robots} robots = {n_robots * (T + 1):,} "
                f"positions per episode, more than the limit {MAX_ROBOT_STEPS:,} (memory)"
            )
        if self.field is not None and x1 > x0 and y1 > y0:
            cells = math.ceil((x1 - x0) / self.field.spacing) * math.ceil(
                (y1 - y0) / self.field.spacing
            )
            if cells > MAX_FIELD_POINTS:
                errors.append(
                    f"field.spacing: {self.field.spacing} gives {cells:,} field points, more "
                    f"than the limit {MAX_FIELD_POINTS:,} (memory); use a larger spacing"
                )
        for i, c in enumerate(self.schedule):
            for team in c.teams:
                if team > n_teams:
                    errors.append(
                        f"schedule[{i}].teams: team {team} does not exist (there are {n_teams})"
                    )
            if c.teams[0] == c.teams[1]:
                errors.append(f"schedule[{i}].teams: a team cannot co-observe itself")
            if c.t > T:
                errors.append(f"schedule[{i}].t: {c.t} is after the horizon {T}")
        for i, w in enumerate(self.waypoints):
            if w.team > n_teams:
                errors.append(f"waypoints[{i}].team: team {w.team} does not exist")
            if not (w.window[0] <= w.window[1] <= T):
                errors.append(f"waypoints[{i}].window: need 0 <= start <= end <= horizon ({T})")
            if not inside(w.position):
                errors.append(f"waypoints[{i}].position: {w.position} is outside the bounds")
        for what, items in (
            ("cameras", self.cameras),
            ("obstacles", self.obstacles),
            ("forbidden", self.forbidden),
        ):
            listed = [x.name for x in items]
            dup = sorted({n for n in listed if listed.count(n) > 1})
            if dup:  # events and reports name them: two of one name cannot be told apart
                errors.append(f"{what}: duplicate names {dup}")
        for i, cam in enumerate(self.cameras):
            if not inside(cam.position):
                errors.append(f"cameras[{i}].position: {cam.position} is outside the bounds")
            for t in cam.times:
                if t > T:
                    errors.append(f"cameras[{i}].times: {t} is after the horizon {T}")
            for team in cam.teams:
                if team > n_teams:
                    errors.append(f"cameras[{i}].teams: team {team} does not exist")
        if isinstance(self.tasks, ScriptedTasks):
            for i, task in enumerate(self.tasks.items):
                if task.t > T:
                    errors.append(f"tasks.items[{i}].t: {task.t} is after the horizon {T}")
                if not inside(task.position):
                    errors.append(
                        f"tasks.items[{i}].position: {task.position} is outside the bounds"
                    )
        if isinstance(self.tasks, PoissonTasks) and self.tasks.area is not None:
            (ax0, ay0), (ax1, ay1) = self.tasks.area
            if not (ax1 > ax0 and ay1 > ay0):
                errors.append("tasks.area: need [[xmin, ymin], [xmax, ymax]] with max > min")
            if not (inside([ax0, ay0]) and inside([ax1, ay1])):
                errors.append(f"tasks.area: {self.tasks.area} is not inside the bounds")
        ids = set(self.robot_ids())
        for r in self.attacker.robots or []:
            if r not in ids:
                errors.append(f"attacker.robots: unknown robot {r!r} (known: {sorted(ids)})")
        if self.attacker.from_time > T:
            errors.append(f"attacker.from_time: {self.attacker.from_time} is after the horizon {T}")
        if errors:
            raise ValueError("; ".join(errors))
        return self

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> Scenario:
        """Validate a JSON-like mapping; raises :class:`ScenarioError` naming every bad field."""
        if not isinstance(data, dict):
            raise ScenarioError(
                f"{source}: a scenario must be a mapping, got {type(data).__name__}"
            )
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            lines = []
            for err in exc.errors():
                msg = err["msg"].removeprefix("Value error, ")
                loc = _loc(err["loc"])
                lines.append(msg if loc == "<root>" else f"{loc}: {msg}")
            raise ScenarioError(f"{source}: invalid scenario:\n  " + "\n  ".join(lines)) from None

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    def digest(self) -> str:
        """SHA-256 of the canonical JSON form (identifies the scenario a plan was made for)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    # --- derived quantities -------------------------------------------------------------------
    @property
    def step_length(self) -> float:
        """Longest distance a robot covers in one step, ``v_max * dt``."""
        return self.v_max * self.dt

    @property
    def goal_radius(self) -> float:
        return self.d_max if self.security.goal_radius is None else self.security.goal_radius

    def robot_ids(self) -> list[str]:
        return [
            robot_id(p, k)
            for p, team in enumerate(self.teams, 1)
            for k in range(1, team.robots + 1)
        ]

    def obstacle_polygons(self) -> list[ConvexPolygon]:
        return [r.polygon() for r in self.obstacles]

    def forbidden_polygons(self) -> list[ConvexPolygon]:
        return [r.polygon() for r in self.forbidden]

    def field_points(self) -> NDArray[np.float64]:
        """``(N, 2)`` centres of the field grid cells covering the bounds."""
        (x0, y0), (x1, y1) = self.bounds
        h = self.field.spacing
        xs = np.arange(x0 + h / 2, x1, h)
        ys = np.arange(y0 + h / 2, y1, h)
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx.ravel(), gy.ravel()], axis=1)

    def attackable(self, robot: str) -> bool:
        return self.attacker.robots is None or robot in self.attacker.robots


def shipped_path(path: Path) -> Path:
    """``path`` itself, or, when it does not exist and is relative and starts with
    ``configs/``, the same file in the shipped data (:data:`CONFIG_DIR`): the README's
    ``configs/...`` paths work from any directory and from an installed package."""
    if exists(path) or path.is_absolute() or path.parts[:1] != ("configs",):
        return path
    shipped = CONFIG_DIR.joinpath(*path.parts[1:])
    return shipped if shipped.exists() else path


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given (see :func:`shipped_path`), or a shipped scenario by name
    (``thesis_4_5_1``)."""
    p = shipped_path(Path(name_or_path))
    if p.suffix in (".yaml", ".yml", ".json") or exists(p):
        return p
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if exists(candidate):
        return candidate
    shipped = sorted(q.stem for q in SCENARIO_DIR.glob("*.yaml"))
    raise ScenarioError(
        f"no scenario file or shipped scenario named {str(name_or_path)!r} (shipped: {shipped})"
    )


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO) -> Scenario:
    """Load and validate a scenario from a YAML file or a shipped scenario's name."""
    path = resolve_scenario_path(name_or_path)
    return Scenario.from_dict(load_yaml(path, ScenarioError), source=str(path))
