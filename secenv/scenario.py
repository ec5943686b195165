"""Scenario model: the world a plan is made for, loaded strictly from YAML.

A scenario holds the workspace bounds, obstacles and forbidden regions (convex polygons), the
teams (start, goal, number of robots), the time grid (horizon ``T`` steps of ``dt`` seconds), the
speed limit ``v_max`` and sensing distance ``d_max``, the sensing field of the mapping objective
(Sec. 2.4), fixed cameras, the co-observation schedule and waypoints a planner must satisfy, the
online-task process (Ch. 6) and the attacker's settings.

Loading is strict: unknown keys, NaN/inf, duplicate YAML keys and type coercions (``"1"`` for a
number, ``true`` for a number, ``1.5`` for an integer) are errors, and every error names the path
of the offending field, e.g. ``forbidden[1].vertices: polygon is not convex``.

Numbering: teams are numbered from 1 in the order they are listed (as in the thesis: "robot 1",
"robot 2"); robot ``k`` (from 1) of team ``p`` has the id ``robot_<p>_<k>``.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import importlib.resources
import json
import math
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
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


#: Largest input file read (bytes): scenarios and plans are kilobytes; a bigger file is a
#: mistake or an attack, refused before it is parsed.
MAX_INPUT_BYTES = 16 * 2**20
#: Most YAML/JSON values a document may expand to, aliases counted once per use (an
#: "alias bomb" of a kilobyte expands to billions).
MAX_INPUT_NODES = 1_000_000
#: Most values (scalars, lists and mappings, each alias once) a YAML document may hold,
#: counted while it is parsed: the parse stops there. Scenarios and configs hold hundreds,
#: a hand-written plan thousands; a larger plan is a JSON file (``Plan.save``). (A 9.7 MB
#: YAML list took 31.7 s to parse before the size of its result was refused; the parse of
#: 100,000 values takes a second or two, with libyaml.)
MAX_YAML_NODES = 100_000
#: Deepest nesting of lists and mappings accepted.
MAX_INPUT_DEPTH = 64
#: Most digits in a row in an input file: Python refuses to read an integer of more (its
#: int-conversion limit, 4,300), which ended in a traceback; checked before parsing.
MAX_INPUT_DIGITS = 4_300


def _file_kind(mode: int) -> str | None:
    """What a file that is not a regular file is (``None`` for a regular file)."""
    for test, kind in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return kind
    return None if stat.S_ISREG(mode) else "a special file"


def read_input(path: str | Path, error: type[Exception], what: str = "file") -> str:
    """The text of an input file, refused with ``error`` (one line, naming the file) when it
    cannot be read, is not a regular file (a folder, FIFO, socket or device: ``/dev/zero``
    never ends, a FIFO with no writer never opens), is larger than :data:`MAX_INPUT_BYTES`
    or is not UTF-8 text.

    The file is checked with ``stat`` before it is opened (a device or socket is never
    opened), opened non-blocking (a FIFO put in its place meanwhile cannot block), checked
    again on the open descriptor, and read for at most the limit plus one byte, whatever its
    size claims."""
    path = Path(path)
    limit = MAX_INPUT_BYTES

    def too_large(size: str) -> Exception:
        cap = f"{limit:,} bytes" + (f" ({limit / 2**20:g} MiB)" if limit >= 2**20 else "")
        return error(f"{path}: {size}, larger than the limit of {cap} for a {what}")

    try:
        kind = _file_kind(os.stat(path).st_mode)
        if kind is not None:
            raise error(f"{path} is {kind}, not a regular file: give a {what}")
        flags = (
            os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
        )
        fd = os.open(path, flags)
        try:
            st = os.fstat(fd)
            kind = _file_kind(st.st_mode)
            if kind is not None:
                raise error(f"{path} is {kind}, not a regular file: give a {what}")
            if st.st_size > limit:
                raise too_large(f"{st.st_size:,} bytes")
            chunks, total = [], 0
            while total <= limit:
                chunk = os.read(fd, min(limit + 1 - total, 2**20))
                if not chunk:
                    break
                chunks.append(chunk)
                total += len(chunk)
            if total > limit:  # it grew while read, or its size lied
                raise too_large("more than the limit read")
        finally:
            os.close(fd)
        data = b"".join(chunks)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: not UTF-8 text (a binary file, or another encoding?): byte "
            f"0x{data[exc.start]:02x} at offset {exc.start}"
        ) from None


class _Bound(Exception):
    """A YAML document past :data:`MAX_YAML_NODES` values or :data:`MAX_INPUT_DEPTH` levels,
    found while it is parsed (``what``: the limit, for the message)."""

    def __init__(self, what: str, line: int) -> None:
        super().__init__(what)
        self.what, self.line = what, line


#: libyaml's parser where PyYAML has it (its wheels do), else PyYAML's own (5 to 10 times
#: slower): the node counts and the constructors are the same
_BaseLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _StrictLoader(_BaseLoader):
    """SafeLoader that rejects duplicate mapping keys (PyYAML silently keeps the last one) and
    reads integers and floats the YAML 1.2 way: no base-60 (``1:00`` is a string, not 60).

    Its values and their nesting are counted as they are parsed (each node descends once),
    so a document past :data:`MAX_YAML_NODES` values or :data:`MAX_INPUT_DEPTH` levels stops
    there (:class:`_Bound`) instead of being parsed whole first."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._nodes = 0
        self._level = 0

    def descend_resolver(self, current_node: Any, current_index: Any) -> None:
        self._nodes += 1
        self._level += 1
        if self._nodes > MAX_YAML_NODES or self._level > MAX_INPUT_DEPTH:
            mark = getattr(current_node, "start_mark", None)  # of the list or mapping
            line = mark.line + 1 if mark is not None else 0
            if self._nodes > MAX_YAML_NODES:
                raise _Bound(f"more than {MAX_YAML_NODES:,} values", line)
            raise _Bound(f"nested deeper than {MAX_INPUT_DEPTH} levels", line)
        super().descend_resolver(current_node, current_index)

    def ascend_resolver(self) -> None:
        self._level -= 1
        super().ascend_resolver()


# YAML 1.1's implicit int and float resolvers, minus their sexagesimal alternatives
_StrictLoader.yaml_implicit_resolvers = {
    k: [
        (tag, rx)
        for tag, rx in v
        if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
    ]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:int",
    re.compile(
        r"""^(?:[-+]?0b[0-1_]+
        |[-+]?0[0-7_]+
        |[-+]?(?:0|[1-9][0-9_]*)
        |[-+]?0x[0-9a-fA-F_]+)$""",
        re.X,
    ),
    list("-+0123456789"),
)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _expanded_size(node: yaml.Node, limit: int) -> int:
    """Values the node graph expands to (aliases once per use), stopping past ``limit``."""
    memo: dict[int, int] = {}
    order: list[yaml.Node] = []
    stack, seen = [node], set()
    while stack:  # post-order without recursion
        n = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        order.append(n)
        if isinstance(n, yaml.SequenceNode):
            stack.extend(n.value)
        elif isinstance(n, yaml.MappingNode):
            stack.extend(x for kv in n.value for x in kv)
    for n in reversed(order):
        if isinstance(n, yaml.SequenceNode):
            total = 1 + sum(memo.get(id(c), 1) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1 + sum(memo.get(id(c), 1) for kv in n.value for c in kv)
        else:
            total = 1
        memo[id(n)] = min(total, limit + 1)
    return memo[id(node)]


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if not isinstance(key, (str, int, float, bool)) and key is not None:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found a {type(key).__name__} as a key (keys are names or numbers)",
                key_node.start_mark,
            )
        if key in out:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found duplicate key {key!r}",
                key_node.start_mark,
            )
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file strictly (duplicate keys rejected; size, values, expansion and
    nesting bounded: :data:`MAX_INPUT_BYTES`, :data:`MAX_YAML_NODES` (while parsing),
    :data:`MAX_INPUT_NODES`, :data:`MAX_INPUT_DEPTH`); errors carry line and column."""
    path = Path(path)
    text = read_input(path, ScenarioError, "YAML file")
    check_nesting(text, path, ScenarioError)
    check_digits(text, path, ScenarioError)
    loader = None
    try:
        loader = _StrictLoader(text)
        with no_gc():
            node = loader.get_single_node()
        if node is None:
            return None
        if _depth(node) > MAX_INPUT_DEPTH:
            raise ScenarioError(f"{path}: nested deeper than {MAX_INPUT_DEPTH} levels")
        if _expanded_size(node, MAX_INPUT_NODES) > MAX_INPUT_NODES:
            raise ScenarioError(
                f"{path}: expands to more than {MAX_INPUT_NODES:,} values (YAML aliases "
                "'*name' reused too often?)"
            )
        with no_gc():
            return loader.construct_document(node)
    except _Bound as exc:
        at = f" (in the list or mapping of line {exc.line:,})" if exc.line else ""
        hint = " (a large plan is a JSON file)" if exc.what.startswith("more") else ""
        raise ScenarioError(f"{path}: {exc.what}{at}, the limit of a YAML file{hint}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: malformed YAML: {exc}{_snippet(exc, text)}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: nested deeper than {MAX_INPUT_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()


#: per byte: 1 for a digit or ``_``, else 0 (:func:`check_digits`)
_DIGIT_OR_UNDERSCORE = np.zeros(256, dtype=np.int8)
_DIGIT_OR_UNDERSCORE[[*range(0x30, 0x3A), 0x5F]] = 1
#: per byte: +1 for ``[`` and ``{``, -1 for ``]`` and ``}`` (:func:`check_nesting`)
_BRACKET_STEP = np.zeros(256, dtype=np.int8)
_BRACKET_STEP[[0x5B, 0x7B]] = 1
_BRACKET_STEP[[0x5D, 0x7D]] = -1


def _snippet(exc: yaml.YAMLError, text: str) -> str:
    """The lines a YAML error points at (where it was, what was found), each with a caret
    under its column, where the error does not show them itself (libyaml's marks hold no
    text; PyYAML's own parser shows them)."""
    out, seen = "", set()
    for mark in (getattr(exc, "context_mark", None), getattr(exc, "problem_mark", None)):
        if mark is None or getattr(mark, "buffer", None) is not None:
            continue
        if (mark.line, mark.column) in seen:
            continue
        seen.add((mark.line, mark.column))
        start = 0
        for _ in range(mark.line):  # the start of its line, without splitting the text
            start = text.find("\n", start) + 1
            if start == 0:
                break
        else:
            end = text.find("\n", start)
            line = text[start : end if end >= 0 else len(text)]
            lo = max(0, mark.column - 40)
            out += f"\n    {line[lo : lo + 80]}\n    {' ' * (mark.column - lo)}^"
    return out


@contextlib.contextmanager
def no_gc() -> Iterator[None]:
    """Python's cyclic garbage collector paused for the block: parsing makes millions of
    lists and dicts and no cycles, and each collection it set off walked all of them again
    (half the time of a 16 MiB JSON file)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def check_digits(text: str, path: str | Path, error: type[Exception]) -> None:
    """Refuse a number of more than :data:`MAX_INPUT_DIGITS` digits (in a row) before a
    parser sees it; the message gives its line. Linear in the text: a run is tried once, at
    its first digit, and only when a window of that many digits or underscores exists."""
    b = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    run = MAX_INPUT_DIGITS + 1
    if b.size < run:
        return
    counts = np.cumsum(_DIGIT_OR_UNDERSCORE[b], dtype=np.int32)
    if counts[run - 1] < run and not np.any(counts[run:] - counts[:-run] == run):
        return  # no run that long: the common case, in a tenth of a second for 16 MiB
    # digits in a row, YAML's underscores between them allowed (``1_000`` is an integer there)
    m = re.search(rf"(?<![0-9_])[0-9](?:_*[0-9]){{{MAX_INPUT_DIGITS}}}", text)
    if m is not None:
        end = m.end()
        while end < len(text) and (text[end].isdigit() or text[end] == "_"):
            end += 1
        digits = sum(c.isdigit() for c in text[m.start() : end])
        line = text.count("\n", 0, m.start()) + 1
        raise error(
            f"{path}: line {line}: a number of {digits:,} digits, more than the limit "
            f"of {MAX_INPUT_DIGITS:,}"
        )


def check_nesting(text: str, path: str | Path, error: type[Exception]) -> None:
    """Refuse text nested deeper than :data:`MAX_INPUT_DEPTH` in ``[``/``{`` (JSON, YAML flow
    style), before a recursive parser sees it. Brackets inside strings count too: an
    over-estimate, which only matters for files no one writes."""
    b = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    if int(np.cumsum(_BRACKET_STEP[b], dtype=np.int32).max(initial=0)) > MAX_INPUT_DEPTH:
        raise error(f"{path}: nested deeper than {MAX_INPUT_DEPTH} levels")


def _depth(node: yaml.Node) -> int:
    """Nesting depth of a composed node graph (aliases followed once)."""
    best, stack, seen = 0, [(node, 1)], set()
    while stack:
        n, d = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        best = max(best, d)
        if best > MAX_INPUT_DEPTH:
            return best
        if isinstance(n, yaml.SequenceNode):
            stack.extend((c, d + 1) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            stack.extend((c, d + 1) for kv in n.value for c in kv)
    return best


def exists(path: Path) -> bool:
    """``path.exists()``, false for a name the system cannot even look up (too long, say):
    reading it then reports the cause, as an input error."""
    try:
        return path.exists()
    except OSError:
        return False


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
    return Scenario.from_dict(load_yaml(path), source=str(path))
