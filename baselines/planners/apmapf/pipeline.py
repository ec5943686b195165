"""From a continuous scenario to a grid, an attack-proof grid plan, and back (Sec. 4.5.1).

The thesis's pipeline: the APMAPF solver runs on a grid version of the world (Fig. 4-6); its plan
gives the co-observation schedule (the times two robots are within one cell of each other) and
the initial trajectories, and the ADMM planner makes them continuous, information-optimal and
secured by reachability constraints (Fig. 4-7).

* :func:`discretize`: square cells of side ``cell`` over the workspace (one robot per team). A
  cell is an obstacle when its square overlaps an obstacle (positive area, separating-axis test
  on the convex polygons) or lies outside the bounds, and *safe* (forbidden) when it overlaps a
  forbidden region; conservative, so a grid plan never crosses a region the scenario has. A
  start or goal in a blocked cell is an error.
* Times are kept one to one, as in the thesis: grid time ``t`` is step ``t`` of the scenario
  (Sec. 4.5.1 uses 1 m cells and 0.5 m steps: the grid plan is no speed-feasible trajectory, it
  is an initialization, and the ADMM's velocity constraints take over). A grid plan of ``H``
  positions needs ``H <= T + 1``; its robots then wait at their goals.
* :func:`schedule_from_plan`: for each pair of robots, each maximal run of consecutive times at
  Manhattan distance <= 1 becomes one co-observation at the run's last time (the latest check
  before they part; a sparse schedule, which leaves the window inside a run unchecked: the
  covering pipeline uses every meeting instead, :func:`meeting_schedule`). Meetings at
  ``t = 0`` (the starts, checked anyway) are dropped.

Wardega's grid attacker (Manhattan moves, seen by any robot nearby) is weaker than the
continuous one, so a plan proof against it need not be secure in the continuous world (the
Sec. 4.5.1 world at 0.5 m cells has none ending at its goals, and the small test world's
schedule leaves a window every plan exposes). :func:`plan_grid` therefore plans against the
*covering* attacker (:func:`~baselines.planners.apmapf.grid.find_covering_attack`: eight
moves, checked only at co-observations, within ``d_max`` of each co-observing robot), which
can do whatever the continuous attacker can: its plan, with every meeting as a co-observation
(:func:`meeting_schedule`), is secure in the continuous world as it is, and
:func:`plan_apmapf_admm` hands it to the secured ADMM as initialization and schedule.
(:func:`schedule_from_plan`, one co-observation per run of meetings, is the sparser schedule
of a plan against Wardega's attacker.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from baselines.planners.admm.solver import ADMMSettings
from baselines.planners.apmapf.grid import Cell, GridInstance, manhattan
from secenv.errors import InputError
from secenv.geometry.polygon import ConvexPolygon
from secenv.plan import Plan
from secenv.scenario import Scenario

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GridMap:
    """Where the grid lies in the workspace: cell ``(i, j)`` is the square
    ``origin + [i, i + 1] x [j, j + 1] * cell``."""

    origin: tuple[float, float]
    cell: float
    size: int

    def cell_of(self, p: tuple[float, float]) -> Cell:
        i = math.floor((p[0] - self.origin[0]) / self.cell)
        j = math.floor((p[1] - self.origin[1]) / self.cell)
        return (min(max(i, 0), self.size - 1), min(max(j, 0), self.size - 1))

    def centre(self, c: Cell) -> tuple[float, float]:
        return (
            self.origin[0] + (c[0] + 0.5) * self.cell,
            self.origin[1] + (c[1] + 0.5) * self.cell,
        )

    def square(self, c: Cell) -> Array:
        x0, y0 = self.origin[0] + c[0] * self.cell, self.origin[1] + c[1] * self.cell
        s = self.cell
        return np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]])


def overlaps(square: Array, poly: ConvexPolygon, eps: float = 1e-9) -> bool:
    """Two convex polygons share interior (separating-axis theorem; touching is no overlap)."""
    for shape in (square, poly.vertices):
        edges = np.roll(shape, -1, axis=0) - shape
        for n in np.stack([edges[:, 1], -edges[:, 0]], axis=1):
            a, b = square @ n, poly.vertices @ n
            if a.max() <= b.min() + eps * np.linalg.norm(n) or b.max() <= a.min() + eps * (
                np.linalg.norm(n)
            ):
                return False
    return True


def discretize(scenario: Scenario, cell: float | None = None) -> tuple[GridInstance, GridMap]:
    """The grid instance of a scenario (module docstring); ``cell`` defaults to ``2 v_max dt``
    (1 m on the thesis worlds, as in Fig. 4-6)."""
    cell = 2.0 * scenario.step_length if cell is None else float(cell)
    if not cell > 0:
        raise InputError(f"cell size must be positive metres, got {cell}")
    (x0, y0), (x1, y1) = scenario.bounds
    size = max(math.ceil((x1 - x0) / cell - 1e-9), math.ceil((y1 - y0) / cell - 1e-9))
    if size > 64:
        raise InputError(f"a {size} x {size} grid is too large for APMAPF; use a larger cell")
    grid = GridMap((float(x0), float(y0)), cell, size)
    obstacles, safes = set(), set()
    blocking = scenario.obstacle_polygons()
    forbidden = scenario.forbidden_polygons()
    for i in range(size):
        for j in range(size):
            sq = grid.square((i, j))
            if sq[:, 0].max() > x1 + 1e-9 or sq[:, 1].max() > y1 + 1e-9:
                obstacles.add((i, j))  # a cell reaching beyond the bounds
            elif any(overlaps(sq, p) for p in blocking):
                obstacles.add((i, j))
            elif any(overlaps(sq, p) for p in forbidden):
                safes.add((i, j))
    starts = tuple(grid.cell_of(t.start) for t in scenario.teams)
    goals = tuple(grid.cell_of(t.goal) for t in scenario.teams)
    for k, (s, g) in enumerate(zip(starts, goals, strict=True), 1):
        for what, c in (("start", s), ("goal", g)):
            if c in obstacles or c in safes:
                raise InputError(
                    f"team {k}'s {what} lies in grid cell {c}, which overlaps an obstacle or a "
                    f"forbidden region at cell size {cell:g} m; use a smaller cell"
                )
    if len(set(starts)) < len(starts) or len(set(goals)) < len(goals):
        raise InputError(f"two teams share a start or goal cell at cell size {cell:g} m")
    inst = GridInstance(size, starts, goals, frozenset(obstacles), frozenset(safes))
    return inst, grid


def schedule_from_plan(plan: tuple[tuple[Cell, ...], ...]) -> list[dict]:
    """Co-observations ``{"teams": [a, b], "t": t}`` (1-based teams) of a grid plan."""
    H = len(plan[0])
    out = []
    for i in range(len(plan)):
        for j in range(i + 1, len(plan)):
            near = [manhattan(plan[i][t], plan[j][t]) <= 1 for t in range(H)]
            for t in range(1, H):
                if near[t] and (t == H - 1 or not near[t + 1]):
                    out.append({"teams": [i + 1, j + 1], "t": t})
    return sorted(out, key=lambda c: (c["t"], c["teams"]))


def initial_trajectories(
    plan: tuple[tuple[Cell, ...], ...], grid: GridMap, scenario: Scenario
) -> Array:
    """Cell centres of the grid plan, one per step, waiting at the goal after it ends; the
    scenario's exact starts and goals at both ends."""
    T = scenario.horizon
    H = len(plan[0])
    if H > T + 1:
        raise InputError(f"the grid plan has {H} positions, more than the {T + 1} steps of T = {T}")
    X = np.array([[grid.centre(path[min(t, H - 1)]) for t in range(T + 1)] for path in plan])
    X[:, 0] = [t.start for t in scenario.teams]
    X[:, -1] = [t.goal for t in scenario.teams]
    return X


def meeting_schedule(plan: tuple[tuple[Cell, ...], ...]) -> list[dict]:
    """Co-observations ``{"teams": [a, b], "t": t}`` (1-based) at every time ``t >= 1`` two
    robots of the grid plan are within Manhattan distance 1: the checks the covering attacker
    is held to (:func:`~baselines.planners.apmapf.grid.covering_allowed`)."""
    H = len(plan[0])
    return [
        {"teams": [i + 1, j + 1], "t": t}
        for t in range(1, H)
        for i in range(len(plan))
        for j in range(i + 1, len(plan))
        if manhattan(plan[i][t], plan[j][t]) <= 1
    ]


@dataclass(frozen=True)
class GridPlan:
    """The grid stage of the pipeline: the instance, where it lies, its covering plan, the
    schedule and the continuous plan it makes (cell centres, exact start and goal), and the
    SAT statistics."""

    instance: GridInstance
    grid: GridMap
    cells: tuple[tuple[Cell, ...], ...]
    schedule: list[dict]
    plan: Plan
    stats: dict


def plan_grid(scenario: Scenario) -> GridPlan:
    """An attack-proof grid plan against the covering attacker, as a continuous plan.

    Cells are ``v_max dt`` wide, so a plan step (one cell, four-connected) keeps the speed
    limit and a continuous attacker's step ends in a neighbouring cell. The covering attacker
    (:func:`~baselines.planners.apmapf.grid.find_covering_attack`) is held at every meeting to
    the cells within ``d_max`` of each co-observing robot's planned cell centre (the continuous
    check's disk is about the verifier's planned point), and at the end to those within the
    goal radius of the exact goal (``goal_radius + cell / sqrt 2`` about the goal cell's
    centre). So with the meetings as the schedule, every window of the continuous plan (cell
    centres; the robots wait one step at the exact start and goal) is safe: a continuous
    intrusion would be a covering attack. The audit checks this again. Raises ``InputError``
    when the SAT solver proves that no such plan of ``T + 1`` positions exists, or when
    ``d_max`` is below one cell (robots one cell apart could not co-observe)."""
    from baselines.planners.apmapf.grid import disk_offsets, find_covering_attack
    from baselines.planners.apmapf.synth import solve_horizon

    cell = scenario.step_length
    if scenario.d_max < cell - 1e-12:
        raise InputError(
            f"d_max = {scenario.d_max:g} m is below the grid's cell of v_max dt = {cell:g} m: "
            "robots one cell apart would not be within co-observation range"
        )
    inst, grid = discretize(scenario, cell)
    offsets = disk_offsets(scenario.d_max, cell)
    goal = disk_offsets(scenario.goal_radius + cell / math.sqrt(2), cell)
    H = scenario.horizon + 1
    cells, stats = solve_horizon(inst, H, covering=offsets, goal_offsets=goal)
    if cells is None:
        raise InputError(
            f"no grid plan of {H} positions on the {inst.size} x {inst.size} grid of {cell:g} m "
            "cells ends at the goals with no covering attack (proved by the SAT solver in "
            f"{stats['solve_s']:.1f} s): the horizon is too short for the meetings the "
            "forbidden regions need"
        )
    if any(find_covering_attack(inst, cells, i, offsets, goal) for i in range(inst.robots)):
        raise AssertionError("the SAT plan has a covering attack")  # pragma: no cover
    schedule = meeting_schedule(cells)
    X0 = initial_trajectories(cells, grid, scenario)
    plan = Plan.from_simple(scenario, X0, schedule)
    out = GridPlan(inst, grid, cells, schedule, plan, stats)
    plan.metadata["apmapf"] = grid_metadata(out)
    plan.metadata["planner"] = "apmapf"
    return out


def grid_metadata(g: GridPlan) -> dict:
    """What a plan records of its grid stage (``plan.metadata["apmapf"]``)."""
    return {
        "cell": g.grid.cell,
        "grid": g.instance.size,
        "positions": len(g.cells[0]),
        "obstacle_cells": sorted(g.instance.obstacles),
        "safe_cells": sorted(g.instance.safes),
        "grid_plan": [list(p) for p in g.cells],
        "schedule": g.schedule,
        "sat_s": g.stats["encode_s"] + g.stats["solve_s"],
    }


def plan_apmapf_admm(
    scenario: Scenario,
    settings: ADMMSettings | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
    strategy: str = "continuation",
    grid: GridPlan | None = None,
) -> Plan:
    """Sec. 4.5.1 end to end: the grid plan of :func:`plan_grid` (its schedule and initial
    trajectories; the scenario's own schedule is not used), then the secured ADMM planner from
    it (default strategy), which makes it information-optimal under reachability constraints.
    The ADMM keeps its best feasible iterate; when it finds none, its error is raised (the grid
    plan, secure by itself, is in :func:`plan_grid`). ``grid``: that grid plan, when the caller
    has made it already."""
    from baselines.planners.admm import plan_admm

    g = plan_grid(scenario) if grid is None else grid
    out = plan_admm(
        scenario,
        schedule=g.schedule,
        init=g.plan,
        secured=True,
        settings=settings,
        progress=progress,
        strategy=strategy,
    )
    out.metadata["apmapf"] = grid_metadata(g)
    out.metadata["planner"] = "apmapf+admm"
    return out
