"""Attack-proof multi-agent path finding on a grid (Wardega et al. 2019; thesis Sec. 4.5.1).

The grid problem, in our words:

* **World.** An ``N x N`` 4-connected grid with obstacle cells and *safe* cells (the forbidden
  regions). ``R`` robots, each with a start and a goal. Times ``0..H-1`` (``H`` positions).
* **Valid plan.** Each robot starts at its start and at each step moves to a 4-neighbour or
  waits; it stays on the grid, off obstacles and off safes, and visits its goal at some time. No
  two robots share a cell at one time.
* **Attack** on robot ``i``: ``H`` cells from ``i``'s start with the same motion rules, which
  may enter safes and must enter at least one; never in a cell another robot's plan holds at
  that time; and undetected to the end: at every time ``k``, for every other robot ``j``, if
  ``plan_j[k]`` is within Manhattan distance 1 of ``plan_i[k]``, or the attacker's cell is
  within distance 1 of ``plan_j[k]``, the attacker is exactly at ``plan_i[k]``.
* **Attack-proof plan**: no robot has an attack.

:func:`find_attack` decides the attack question exactly in polynomial time: the conditions at
time ``k`` involve only the attacker's cell at ``k``, so an attack is a path through the
time-expanded grid of allowed cells, with one bit for "has entered a safe". A breadth-first
search over ``H x cells x 2`` states finds one (the counterexample) or proves there is none.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

Cell = tuple[int, int]
Path_ = tuple[Cell, ...]

#: the moves of one step: wait, then the four neighbours
MOVES: tuple[Cell, ...] = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


def manhattan(a: Cell, b: Cell) -> int:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


@dataclass(frozen=True)
class GridInstance:
    """An APMAPF instance (see the module docstring)."""

    size: int
    starts: tuple[Cell, ...]
    goals: tuple[Cell, ...]
    obstacles: frozenset[Cell] = field(default_factory=frozenset)
    safes: frozenset[Cell] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if self.size < 1:
            raise ValueError(f"grid size must be at least 1, got {self.size}")
        if len(self.starts) != len(self.goals) or not self.starts:
            raise ValueError("one goal per start, and at least one robot")
        if self.obstacles & self.safes:
            raise ValueError(f"cells both obstacle and safe: {sorted(self.obstacles & self.safes)}")
        for name, cells in (("start", self.starts), ("goal", self.goals)):
            for c in cells:
                if not self.on_grid(c):
                    raise ValueError(f"{name} {c} is off the {self.size} x {self.size} grid")
                if c in self.obstacles or c in self.safes:
                    raise ValueError(f"{name} {c} is on an obstacle or a safe cell")
        if len(set(self.starts)) != len(self.starts):
            raise ValueError("two robots start in one cell")

    @property
    def robots(self) -> int:
        return len(self.starts)

    def on_grid(self, c: Cell) -> bool:
        return 0 <= c[0] < self.size and 0 <= c[1] < self.size

    def cells(self) -> list[Cell]:
        """Every cell a robot's plan may use (on the grid, off obstacles and safes)."""
        return [
            (x, y)
            for x in range(self.size)
            for y in range(self.size)
            if (x, y) not in self.obstacles and (x, y) not in self.safes
        ]

    def steps(self, c: Cell, plan_cells: bool = True) -> list[Cell]:
        """Cells one step from ``c`` (waiting included): for a plan (off safes) or an attacker
        (safes allowed); never off the grid or on an obstacle."""
        out = []
        for dx, dy in MOVES:
            d = (c[0] + dx, c[1] + dy)
            if self.on_grid(d) and d not in self.obstacles and not (plan_cells and d in self.safes):
                out.append(d)
        return out

    @classmethod
    def from_json(cls, path: str | Path) -> GridInstance:
        """Read the reference's ``.dat`` JSON (``N``, ``starts``, ``goals``, ``obstacles``,
        ``safes``; other keys, such as a ``control`` plan, are ignored)."""
        d = json.loads(Path(path).read_text())
        return cls.from_dict(d)

    @classmethod
    def from_dict(cls, d: dict) -> GridInstance:
        def cells(key: str) -> tuple[Cell, ...]:
            return tuple((int(a), int(b)) for a, b in d.get(key, []))

        return cls(
            int(d["N"]),
            cells("starts"),
            cells("goals"),
            frozenset(cells("obstacles")),
            frozenset(cells("safes")),
        )


#: the anchor instance (``small.dat`` of the reference): the reference finds UNSAT for
#: H = 10..14 and a plan at H = 15
SMALL = GridInstance(
    8,
    ((0, 0), (1, 1)),
    ((5, 5), (4, 4)),
    frozenset({(3, 3), (3, 1), (3, 0), (3, 5), (3, 6)}),
    frozenset({(3, 2), (3, 4)}),
)


def plan_errors(inst: GridInstance, plan: Sequence[Sequence[Cell]]) -> list[str]:
    """Why ``plan`` (one path of ``H`` cells per robot) is not a valid plan (empty: valid)."""
    errs: list[str] = []
    if len(plan) != inst.robots:
        return [f"{len(plan)} paths for {inst.robots} robots"]
    lengths = {len(p) for p in plan}
    if len(lengths) != 1 or 0 in lengths:
        return [f"paths of different or zero lengths: {sorted(lengths)}"]
    free = set(inst.cells())
    for i, p in enumerate(plan):
        if tuple(p[0]) != inst.starts[i]:
            errs.append(f"robot {i} starts at {p[0]}, not {inst.starts[i]}")
        for t, c in enumerate(p):
            if tuple(c) not in free:
                errs.append(f"robot {i} at t={t} is on {c}: off the grid, an obstacle or a safe")
            if t and manhattan(p[t - 1], c) > 1:
                errs.append(f"robot {i} jumps from {p[t - 1]} to {c} at t={t}")
        if inst.goals[i] not in {tuple(c) for c in p}:
            errs.append(f"robot {i} never visits its goal {inst.goals[i]}")
    for t in range(len(plan[0])):
        at = [tuple(p[t]) for p in plan]
        if len(set(at)) != len(at):
            errs.append(f"two robots share a cell at t={t}: {at}")
    return errs


def allowed(inst: GridInstance, plan: Sequence[Sequence[Cell]], i: int, t: int, c: Cell) -> bool:
    """May the attacker holding robot ``i`` be in cell ``c`` at time ``t`` (the collision and
    detection conditions of the module docstring; motion is checked elsewhere)?"""
    if not inst.on_grid(c) or c in inst.obstacles:
        return False
    mine = plan[i][t]
    others = [plan[j][t] for j in range(len(plan)) if j != i]
    if any(o == c for o in others):
        return False
    if c == mine:
        return True
    return all(manhattan(o, mine) > 1 and manhattan(c, o) > 1 for o in others)


def find_attack(inst: GridInstance, plan: Sequence[Sequence[Cell]], i: int) -> Path_ | None:
    """An attack on robot ``i`` (its ``H`` cells), or ``None`` when there is none (exact)."""
    plan = [tuple(tuple(c) for c in p) for p in plan]
    H = len(plan[0])
    start = inst.starts[i]
    if not allowed(inst, plan, i, 0, start):
        return None  # the plan is invalid at t = 0 (a collision at the start)
    first = (start, start in inst.safes)
    layer = {first: None}
    parents: list[dict[tuple[Cell, bool], tuple[Cell, bool] | None]] = [layer]
    for t in range(1, H):
        nxt: dict[tuple[Cell, bool], tuple[Cell, bool] | None] = {}
        for c, flag in layer:
            for d in inst.steps(c, plan_cells=False):
                state = (d, flag or d in inst.safes)
                if state not in nxt and allowed(inst, plan, i, t, d):
                    nxt[state] = (c, flag)
        parents.append(nxt)
        layer = nxt
        if not layer:
            return None
    return _entered_path(parents)


def _entered_path(parents: list[dict[tuple[Cell, bool], tuple[Cell, bool] | None]]) -> Path_ | None:
    """The cells of a path to a final state that has entered a safe, traced back through the
    time-expanded search's ``parents`` (one dict per time), or ``None`` when there is none."""
    end = next((s for s in parents[-1] if s[1]), None)
    if end is None:
        return None
    path = [end]
    for t in range(len(parents) - 1, 0, -1):
        path.append(parents[t][path[-1]])
    return tuple(s[0] for s in reversed(path))


def is_attack(inst: GridInstance, plan: Sequence[Sequence[Cell]], i: int, attack: Path_) -> bool:
    """Is ``attack`` an attack on robot ``i`` against ``plan`` (every condition checked)?"""
    plan = [tuple(tuple(c) for c in p) for p in plan]
    if len(attack) != len(plan[0]) or attack[0] != inst.starts[i]:
        return False
    if not any(c in inst.safes for c in attack):
        return False
    for t, c in enumerate(attack):
        if t and manhattan(attack[t - 1], c) > 1:
            return False
        if not allowed(inst, plan, i, t, c):
            return False
    return True


def bfs_distances(inst: GridInstance, source: Cell, plan_cells: bool = True) -> dict[Cell, int]:
    """Steps from ``source`` to every reachable cell (for a plan: off safes)."""
    dist = {source: 0}
    frontier = [source]
    while frontier:
        nxt = []
        for c in frontier:
            for d in inst.steps(c, plan_cells):
                if d not in dist:
                    dist[d] = dist[c] + 1
                    nxt.append(d)
        frontier = nxt
    return dist


def horizon_lower_bound(inst: GridInstance) -> int:
    """The fewest positions ``H`` a valid plan can have: one more than the longest shortest
    path of a robot to its goal, off obstacles and safes. ``ValueError`` if a goal is cut off.

    (The reference reports its bound as the longest distance with safes passable, 10 on
    ``small.dat``; ours, 15 there, is the exact reachability bound, so H = 10..14 are
    infeasible before any attack is considered.)"""
    worst = 0
    for i in range(inst.robots):
        d = bfs_distances(inst, inst.starts[i]).get(inst.goals[i])
        if d is None:
            raise ValueError(f"robot {i} cannot reach its goal {inst.goals[i]}")
        worst = max(worst, d)
    return worst + 1


# --- the grid attacker that covers the continuous one (for the continuous pipeline) ---------

#: the attacker's moves in the covering model: wait and the eight neighbours
KING: tuple[Cell, ...] = tuple((a, b) for a in (-1, 0, 1) for b in (-1, 0, 1))


def disk_offsets(radius: float, cell: float) -> frozenset[Cell]:
    """Offsets ``(dx, dy)`` of the cells whose square meets the disk of ``radius`` metres about
    the centre of cell ``(0, 0)`` (cells of side ``cell``): where a robot checked within
    ``radius`` of a planned cell centre may be."""
    k = math.ceil(radius / cell + 0.5)
    out = set()
    for dx in range(-k, k + 1):
        for dy in range(-k, k + 1):
            # the nearest point of the square [dx - 1/2, dx + 1/2] x [dy - 1/2, dy + 1/2]
            gx, gy = max(abs(dx) - 0.5, 0.0), max(abs(dy) - 0.5, 0.0)
            if math.hypot(gx, gy) * cell <= radius + 1e-12:
                out.add((dx, dy))
    return frozenset(out)


def entered(inst: GridInstance, c: Cell, d: Cell) -> bool:
    """Can a continuous path of at most one cell length, from a point of cell ``c`` to a point
    of cell ``d``, touch a safe cell? Every point of such a path lies within one cell length of
    both ends, so in the 3 x 3 blocks about ``c`` and about ``d``: the path can touch exactly
    the safe cells of their intersection (for a wait, ``c = d``, the whole block: a robot next
    to a forbidden region can dip into it and come back within one step)."""
    return any(
        (x, y) in inst.safes
        for x in range(max(c[0], d[0]) - 1, min(c[0], d[0]) + 2)
        for y in range(max(c[1], d[1]) - 1, min(c[1], d[1]) + 2)
    )


def covering_allowed(
    plan: Sequence[Sequence[Cell]],
    i: int,
    t: int,
    d: Cell,
    offsets: frozenset[Cell],
    goal_offsets: frozenset[Cell],
) -> bool:
    """May the covering attacker holding robot ``i`` be in cell ``d`` at time ``t``? At the
    end only within the goal check (``plan_i[H-1] + goal_offsets``). Before, for every robot
    ``j`` whose planned cell is within Manhattan distance 1 of ``plan_i[t]`` (a co-observation
    of the schedule), within ``d_max`` of ``j``'s planned cell centre: ``plan_j[t] + offsets``
    (the continuous check's disk is about the verifier's planned point). Unchecked: anywhere."""
    H = len(plan[0])
    if t == H - 1:
        mine = plan[i][t]
        return (d[0] - mine[0], d[1] - mine[1]) in goal_offsets
    for j, p in enumerate(plan):
        if j != i and manhattan(plan[i][t], p[t]) <= 1:
            if (d[0] - p[t][0], d[1] - p[t][1]) not in offsets:
                return False
    return True


def find_covering_attack(
    inst: GridInstance,
    plan: Sequence[Sequence[Cell]],
    i: int,
    offsets: frozenset[Cell],
    goal_offsets: frozenset[Cell] | None = None,
) -> Path_ | None:
    """An attack on robot ``i`` in the covering model, or ``None`` (exact for that model).

    The covering attacker is at least as strong as a continuous attacker of speed ``cell /
    dt`` that the continuous audit checks only at its verification events: it starts at the
    start cell; moves to any of the eight neighbours or waits, obstacles and safes included (a
    continuous step of at most one cell length ends in a neighbouring cell); "enters" on a move
    that can touch a safe cell (:func:`entered`); and where it may be at each time is
    :func:`covering_allowed`: within ``d_max`` of every co-observing robot's planned cell
    centre (``offsets``: :func:`disk_offsets`), within the goal check at the end
    (``goal_offsets``, default ``offsets``), anywhere otherwise. Nothing else detects it (no
    area denial, no collisions)."""
    plan = [tuple(tuple(c) for c in p) for p in plan]
    H = len(plan[0])
    goal_offsets = offsets if goal_offsets is None else goal_offsets
    start = inst.starts[i]
    layer: dict[tuple[Cell, bool], tuple[Cell, bool] | None] = {(start, start in inst.safes): None}
    parents = [layer]
    for t in range(1, H):
        nxt: dict[tuple[Cell, bool], tuple[Cell, bool] | None] = {}
        for c, flag in layer:
            for dx, dy in KING:
                d = (c[0] + dx, c[1] + dy)
                if not inst.on_grid(d):
                    continue
                if not covering_allowed(plan, i, t, d, offsets, goal_offsets):
                    continue
                state = (d, flag or entered(inst, c, d))
                if state not in nxt:
                    nxt[state] = (c, flag)
        parents.append(nxt)
        layer = nxt
    return _entered_path(parents)
