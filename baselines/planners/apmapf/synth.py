"""Attack-proof plans with the fewest positions, from one SAT instance per horizon.

The reference solves ``exists plan . forall attack . valid(plan) and not attack(plan)`` with an
SMT solver. The universal quantifier is not needed: whether an attack exists is a reachability
question (:func:`~baselines.planners.apmapf.grid.find_attack`), and reachability has a
polynomial SAT encoding with the plan as the only free choice. For a horizon ``H``:

* ``x[i,t,c]``: robot ``i`` is planned in cell ``c`` at time ``t`` (plan cells only), exactly
  one per ``(i, t)``; the start at ``t = 0``; a step moves to a neighbour or waits; the goal at
  some ``t``; at most one robot per cell and time.
* ``adj[i,j,t]`` may be true only if ``plan_i[t]`` and ``plan_j[t]`` are within distance 1
  (one clause per cell of ``i``: ``x[i,t,c] and adj -> some x[j,t,c']`` near ``c``).
* ``ok[i,t,c]``, "the attacker of ``i`` may be in ``c`` at ``t``", is forced true whenever the
  conditions hold: ``x[i,t,c] -> ok`` (no other robot can be there in a valid plan), and
  ``ok`` or some ``adj[i,j,t]`` or some ``x[j,t,c']`` with ``c'`` within distance 1 of ``c``.
* ``reach[i,t,c,f]`` (the attacker can be in ``c`` at ``t``, ``f``: has entered a safe) is
  forced true along every allowed step from the start, and ``reach[i,H-1,c,1]`` is false.

Every forcing clause is an implication towards "the attacker can", so in any model ``reach``
contains the attacker's true reachable states: a model is an attack-proof plan. Conversely an
attack-proof plan, with the exact ``adj``, ``ok`` and ``reach``, satisfies every clause. So the
instance is satisfiable exactly when an attack-proof plan of ``H`` positions exists, and an
UNSAT answer proves none does. :func:`synthesize` tries ``H`` upward from a lower bound; each
plan found is checked again by the independent search of :func:`find_attack`.

Secondary objective: none yet (the first plan the solver finds at the minimal ``H``).

:func:`encode_covering` is the same construction for the covering attacker of
:func:`~baselines.planners.apmapf.grid.find_covering_attack` (the continuous pipeline's model):
``inD[j,t,d]`` is forced true for every ``d`` in ``plan_j[t] + offsets``; ``bad[i,j,t,d]``
("``j`` co-observes ``i`` and ``d`` is outside ``j``'s disk") may be true only if
``adj[i,j,t]`` is (which needs ``j`` truly adjacent) and ``inD[j,t,d]`` is false;
``ok[i,t,d]`` is forced true unless some ``bad[i,j,t,d]`` is, and at ``t = H - 1`` (the goal
check) for every ``d`` in ``plan_i[H-1] + goal_offsets``; ``reach`` follows the eight moves over
every cell, its flag set by :func:`~baselines.planners.apmapf.grid.entered`. ``hold_ends``
makes every robot wait one step at its start and at its goal, so that the exact start and goal
are one short step from a cell centre.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from baselines.planners.apmapf.grid import (
    KING,
    Cell,
    GridInstance,
    bfs_distances,
    entered,
    find_attack,
    horizon_lower_bound,
    manhattan,
    plan_errors,
)

#: the SAT solver (python-sat's name)
SOLVER = "cadical153"


@dataclass
class Synthesis:
    """The outcome: the minimal horizon and its plan (``None``: none up to ``h_max``), the
    horizons proven infeasible, and the time and size of each solve."""

    horizon: int | None
    plan: tuple[tuple[Cell, ...], ...] | None
    unsat: list[int] = field(default_factory=list)
    solves: list[dict] = field(default_factory=list)
    #: the horizons proven infeasible by reachability alone (a goal is farther than ``H - 1``
    #: steps, off safes), without a SAT call; the others in :attr:`unsat` by the solver
    unreachable: list[int] = field(default_factory=list)


def reference_lower_bound(inst: GridInstance) -> int:
    """The reference's starting horizon: the longest shortest start-goal distance with safe
    cells passable (10 on ``small.dat``)."""
    worst = 0
    for i in range(inst.robots):
        d = bfs_distances(inst, inst.starts[i], plan_cells=False).get(inst.goals[i])
        if d is None:
            raise ValueError(f"robot {i} cannot reach its goal {inst.goals[i]}")
        worst = max(worst, d)
    return worst


class _PlanCNF:
    """The valid-plan part of both encodings: ``x[i,t,c]`` (robot ``i`` in plan cell ``c`` at
    ``t``), exactly one per ``(i, t)``, the start, the moves, the goal (at ``H - 1`` with
    ``end_at_goal``, else at some time; ``hold_ends``: also at ``H - 2``, and the start at
    ``t = 1``), at most one robot per cell and time; and the decoder of a model."""

    def __init__(
        self, inst: GridInstance, H: int, end_at_goal: bool, hold_ends: bool = False
    ) -> None:
        from pysat.card import CardEnc, EncType
        from pysat.formula import IDPool

        self.pool = IDPool()
        self.cnf: list[list[int]] = []
        self.inst, self.H = inst, H
        self.plan_cells = inst.cells()
        self.free = set(self.plan_cells)
        x, cnf = self.x, self.cnf
        for i in range(inst.robots):
            for t in range(H):
                lits = [x(i, t, c) for c in self.plan_cells]
                card = CardEnc.equals(lits, 1, vpool=self.pool, encoding=EncType.seqcounter)
                cnf.extend(card.clauses)
            cnf.append([x(i, 0, inst.starts[i])])
            for t in range(H - 1):
                for c in self.plan_cells:
                    cnf.append([-x(i, t, c), *[x(i, t + 1, d) for d in inst.steps(c)]])
            if end_at_goal:
                cnf.append([x(i, H - 1, inst.goals[i])])
            else:
                cnf.append([x(i, t, inst.goals[i]) for t in range(H)])
            if hold_ends and H >= 3:
                cnf.append([x(i, 1, inst.starts[i])])
                cnf.append([x(i, H - 2, inst.goals[i])])
        for t in range(H):
            for c in self.plan_cells:
                for i in range(inst.robots):
                    for j in range(i + 1, inst.robots):
                        cnf.append([-x(i, t, c), -x(j, t, c)])

    def x(self, i: int, t: int, c: Cell) -> int:
        return self.pool.id(("x", i, t, c))

    def near(self, c: Cell) -> list[Cell]:
        """Plan cells within Manhattan distance 1 of ``c``."""
        return [
            d
            for d in ((c[0] + a, c[1] + b) for a, b in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)))
            if d in self.free
        ]

    def decode(self, model: list[int]) -> tuple[tuple[Cell, ...], ...]:
        true = {v for v in model if v > 0}
        return tuple(
            tuple(
                next(c for c in self.plan_cells if self.x(i, t, c) in true) for t in range(self.H)
            )
            for i in range(self.inst.robots)
        )


def encode(
    inst: GridInstance, H: int, end_at_goal: bool = False
) -> tuple[list[list[int]], Callable[[list[int]], tuple]]:
    """The CNF of horizon ``H`` (see the module docstring) and a decoder from a model to the
    plan. ``end_at_goal``: every robot is at its goal at ``t = H - 1`` (not only at some time;
    the continuous pipeline needs it, :mod:`~baselines.planners.apmapf.pipeline`)."""
    base = _PlanCNF(inst, H, end_at_goal)
    pool, cnf, x, near, free = base.pool, base.cnf, base.x, base.near, base.free
    R, plan_cells = inst.robots, base.plan_cells
    every = [
        (x, y) for x in range(inst.size) for y in range(inst.size) if (x, y) not in inst.obstacles
    ]
    # no attack on any robot
    for i in range(R):
        others = [j for j in range(R) if j != i]
        for t in range(H):
            for j in others:
                adj = pool.id(("adj", i, j, t))
                for c in plan_cells:
                    cnf.append([-x(i, t, c), -adj, *[x(j, t, d) for d in near(c)]])
            for c in every:
                ok = pool.id(("ok", i, t, c))
                if c in free:
                    cnf.append([-x(i, t, c), ok])
                watched = [x(j, t, d) for j in others for d in near(c)]
                cnf.append([ok, *[pool.id(("adj", i, j, t)) for j in others], *watched])

        def reach(t: int, c: Cell, f: int, i: int = i) -> int:
            return pool.id(("reach", i, t, c, f))

        start = inst.starts[i]
        cnf.append([reach(0, start, 0)])
        for t in range(H - 1):
            for c in every:
                for f in (0, 1):
                    for d in inst.steps(c, plan_cells=False):
                        g = 1 if (f or d in inst.safes) else 0
                        cnf.append(
                            [-reach(t, c, f), -pool.id(("ok", i, t + 1, d)), reach(t + 1, d, g)]
                        )
        for c in every:
            cnf.append([-reach(H - 1, c, 1)])

    return cnf, base.decode


def encode_covering(
    inst: GridInstance,
    H: int,
    offsets: frozenset[Cell],
    hold_ends: bool = True,
    goal_offsets: frozenset[Cell] | None = None,
) -> tuple[list[list[int]], Callable[[list[int]], tuple]]:
    """The CNF of horizon ``H`` for the covering attacker (module docstring): a model is a
    valid plan that ends at the goals with no covering attack, and a decoder to the plan
    (``goal_offsets``: the goal check's cells at ``H - 1``, default ``offsets``)."""
    base = _PlanCNF(inst, H, end_at_goal=True, hold_ends=hold_ends)
    pool, cnf, x, near = base.pool, base.cnf, base.x, base.near
    R, plan_cells = inst.robots, base.plan_cells
    every = [(x, y) for x in range(inst.size) for y in range(inst.size)]
    # inD[j,t,d]: d is within d_max of j's planned cell centre (forced true where it is)
    for j in range(R):
        for t in range(1, H - 1):
            for c in plan_cells:
                for dx, dy in offsets:
                    d = (c[0] + dx, c[1] + dy)
                    if inst.on_grid(d):
                        cnf.append([-x(j, t, c), pool.id(("inD", j, t, d))])
    for i in range(R):
        others = [j for j in range(R) if j != i]
        for t in range(1, H - 1):
            adj = {j: pool.id(("adj", i, j, t)) for j in others}  # only if truly adjacent
            for j, a in adj.items():
                for c in plan_cells:
                    cnf.append([-x(i, t, c), -a, *[x(j, t, d) for d in near(c)]])
            for d in every:
                # ok unless some co-observing j has d outside its disk (bad[i,j,t,d])
                bads = []
                for j, a in adj.items():
                    b = pool.id(("bad", i, j, t, d))
                    cnf.append([-b, a])
                    cnf.append([-b, -pool.id(("inD", j, t, d))])
                    bads.append(b)
                cnf.append([pool.id(("ok", i, t, d)), *bads])
        for c in plan_cells:  # the goal check at H - 1, always there
            for dx, dy in offsets if goal_offsets is None else goal_offsets:
                d = (c[0] + dx, c[1] + dy)
                if inst.on_grid(d):
                    cnf.append([-x(i, H - 1, c), pool.id(("ok", i, H - 1, d))])

        def reach(t: int, c: Cell, f: int, i: int = i) -> int:
            return pool.id(("reach", i, t, c, f))

        start = inst.starts[i]
        cnf.append([reach(0, start, int(start in inst.safes))])
        for t in range(H - 1):
            for c in every:
                for dx, dy in KING:
                    d = (c[0] + dx, c[1] + dy)
                    if not inst.on_grid(d):
                        continue
                    ok = pool.id(("ok", i, t + 1, d))
                    hit = entered(inst, c, d)
                    for f in (0, 1):
                        g = 1 if (f or hit) else 0
                        cnf.append([-reach(t, c, f), -ok, reach(t + 1, d, g)])
        for c in every:
            cnf.append([-reach(H - 1, c, 1)])

    return cnf, base.decode


def solve_horizon(
    inst: GridInstance,
    H: int,
    solver: str = SOLVER,
    end_at_goal: bool = False,
    covering: frozenset[Cell] | None = None,
    goal_offsets: frozenset[Cell] | None = None,
) -> tuple[tuple | None, dict]:
    """An attack-proof plan of ``H`` positions, or ``None`` (proven: none exists), and the
    solve's statistics (``end_at_goal``: see :func:`encode`). With ``covering`` (the check
    offsets of :func:`~baselines.planners.apmapf.grid.disk_offsets`), proof against the
    covering attacker instead (:func:`encode_covering`, ends held at start and goal)."""
    from pysat.solvers import Solver

    t0 = time.perf_counter()
    if covering is None:
        cnf, decode = encode(inst, H, end_at_goal)
    else:
        cnf, decode = encode_covering(inst, H, covering, goal_offsets=goal_offsets)
    t1 = time.perf_counter()
    with Solver(name=solver, bootstrap_with=cnf) as s:
        sat = s.solve()
        plan = decode(s.get_model()) if sat else None
    t2 = time.perf_counter()
    stats = {
        "H": H,
        "sat": bool(sat),
        "clauses": len(cnf),
        "variables": max((abs(v) for cl in cnf for v in cl), default=0),
        "encode_s": t1 - t0,
        "solve_s": t2 - t1,
    }
    return plan, stats


def synthesize(
    inst: GridInstance,
    h_min: int | None = None,
    h_max: int | None = None,
    solver: str = SOLVER,
) -> Synthesis:
    """The attack-proof plan with the fewest positions.

    Horizons from ``h_min`` (default: the reference's bound, :func:`reference_lower_bound`) up
    to ``h_max`` (default: twice the exact reachability bound) are tried in order. By default
    those below the exact reachability bound (:func:`horizon_lower_bound`: some goal is too
    far for any valid plan) are proven infeasible by that bound alone; given ``h_min``, every
    horizon goes to the solver. Either way every horizon below the answer is proven
    infeasible, and the plan found is checked by :func:`plan_errors` and :func:`find_attack`
    (an independent algorithm); a failure there raises ``AssertionError``.
    """
    reachable = horizon_lower_bound(inst)
    lo = reference_lower_bound(inst) if h_min is None else h_min
    hi = 2 * reachable if h_max is None else h_max
    out = Synthesis(None, None)
    for H in range(max(lo, 1), hi + 1):
        if h_min is None and H < reachable:
            out.unsat.append(H)
            out.unreachable.append(H)
            continue
        plan, stats = solve_horizon(inst, H, solver)
        out.solves.append(stats)
        if plan is None:
            out.unsat.append(H)
            continue
        errs = plan_errors(inst, plan)
        attacks = [find_attack(inst, plan, i) for i in range(inst.robots)]
        if errs or any(a is not None for a in attacks):
            raise AssertionError(f"H={H}: the SAT plan is not attack-proof: {errs} {attacks}")
        out.horizon, out.plan = H, plan
        return out
    return out


def meetings(plan: tuple[tuple[Cell, ...], ...]) -> list[tuple[int, int, int]]:
    """``(i, j, t)`` for every time two planned robots are within distance 1 (the
    co-observation schedule a grid plan implies)."""
    H = len(plan[0])
    return [
        (i, j, t)
        for t in range(H)
        for i in range(len(plan))
        for j in range(i + 1, len(plan))
        if manhattan(plan[i][t], plan[j][t]) <= 1
    ]
