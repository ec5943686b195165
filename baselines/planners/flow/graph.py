"""Checkpoint graph of an unsecured plan (thesis Secs. 5.4.1-5.4.3, Algorithm 3).

Vertices are ``(sub-team, step)`` points on the reference trajectories:

- the *checkpoints* of every trajectory (:func:`place_checkpoints`), which flows must cover;
- for every checkpoint ``v`` of sub-team ``p`` and every other sub-team ``r``: the *earliest
  arrival node* (the earliest waypoint of ``r`` that a robot leaving ``v`` reaches in time) and
  the *latest departure node* (the latest waypoint of ``r`` from which a robot reaches ``v`` in
  time), each with a cross-trajectory edge ``v -> arrival`` or ``departure -> v``;
- in-trajectory edges between consecutive vertices of one sub-team (Sec. 5.4.3).

A cross-trajectory edge is feasible when the RRT* path (Sec. 5.2.1) can be driven in the time
between its ends and the transit window is safe: its reachability region (with the sensing-radius
slack of the two checks, :mod:`~baselines.planners.flow.checkpoints`) misses every forbidden
region. The drive time counts whole steps per path segment (a step never cuts a corner of the
path, so it never clips an obstacle): ``sum_i ceil(|segment_i| / (v_max dt))``.

Two departures from Algorithm 3, both in the thesis's prose: the arrival and the departure node
are added independently when each exists (the algorithm adds them only when both exist), and one
RRT* tree per checkpoint serves all other trajectories at once (its goals are all their
waypoints), which gives the same paths as one tree per trajectory at a fraction of the cost.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from baselines.planners.flow.checkpoints import (
    MARGIN,
    check_disks,
    place_checkpoints,
    window_margin,
)
from baselines.planners.flow.problem import CheckpointGraph
from baselines.planners.flow.rrt import RRTSettings, rrt_star
from secenv.errors import InputError
from secenv.plan import Plan
from secenv.scenario import Scenario

Array = NDArray[np.float64]


def drive_steps(path: Array, step_length: float) -> int:
    """Steps to drive a polyline at ``v_max``, stopping at each corner (see the module doc)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return int(np.sum(np.ceil(seg / step_length - 1e-9)))


def drive(path: Array, steps: int, step_length: float) -> Array:
    """Per-step positions ``(steps + 1, 2)`` along ``path``, then waiting at its end."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        k = math.ceil(float(np.linalg.norm(b - a)) / step_length - 1e-9)
        if k:
            s = np.arange(1, k + 1)[:, None] / k
            out.append(a + s * (b - a))
    pos = np.concatenate(out)
    if len(pos) > steps + 1:
        raise ValueError(f"path needs {len(pos) - 1} steps, only {steps} available")
    return np.concatenate([pos, np.repeat(pos[-1:], steps + 1 - len(pos), axis=0)])


@dataclass(frozen=True)
class Transit:
    """A cross-trajectory edge's path: polyline from its tail's point to its head's point."""

    path: Array
    steps: int  # drive time in whole steps (``drive_steps``)


@dataclass(frozen=True)
class GraphBuild:
    """The checkpoint graph with everything needed to turn flows into robot routes."""

    graph: CheckpointGraph
    positions: Array  # (V, 2) the vertices' points on their trajectories
    transits: dict[tuple[int, int], Transit]  # cross edges (u, v) -> path
    checkpoints: dict[int, NDArray[np.int64]]  # sub-team -> checkpoint steps
    rrt_time: float = 0.0
    stats: dict[str, int] = field(default_factory=dict)


#: Largest RRT* work accepted by :func:`build_graph`, in node visits (see :func:`rrt_work`):
#: about 17 minutes at the 4e-8 s per visit measured on the 2-core reference machine.
MAX_RRT_WORK = 25_000_000_000
#: Fixed cost of one RRT* sample (steering, collision tests) in node visits.
SAMPLE_VISITS = 6_000
#: Seconds per node visit on the 2-core reference machine (``thesis_5_7_unsecured``, 90 trees of
#: 400 samples: 9.0 s), for the estimate printed with the graph.
VISIT_S = 4e-8


def rrt_work(n_teams: int, horizon: int, trees: int, rrt: RRTSettings) -> int:
    """Node visits of the RRT* trees of :func:`build_graph`: one tree per checkpoint, whose goals
    are every waypoint of the other teams; each sample scans the tree (goals included) twice."""
    goals = (n_teams - 1) * (horizon + 1)
    return trees * rrt.iterations * (1 + goals + rrt.iterations + SAMPLE_VISITS)


def check_rrt_work(sc: Scenario, trees: int, rrt: RRTSettings) -> None:
    """Refuse, before growing any tree, a graph whose RRT* work exceeds :data:`MAX_RRT_WORK` (an
    ``InputError``: the CLI exits 2 naming the sizes and what to change)."""
    n_teams = len(sc.teams)
    if n_teams < 2:
        return
    work = rrt_work(n_teams, sc.horizon, trees, rrt)
    if work > MAX_RRT_WORK:
        raise InputError(
            f"the checkpoint graph of {sc.name!r} is too large for the flow planner: {trees} "
            f"checkpoints x {rrt.iterations} RRT* samples, each scanning "
            f"{(n_teams - 1) * (sc.horizon + 1) + rrt.iterations:,} tree nodes, is about "
            f"{work:.2g} node visits (limit {MAX_RRT_WORK:.2g}, about "
            f"{work * VISIT_S / 60:.0f} min on the reference machine); use fewer "
            "--rrt-iterations, a shorter horizon or fewer teams"
        )


def build_graph(
    plan: Plan,
    rrt: RRTSettings | None = None,
    margin: float = MARGIN,
    cover_ends: bool = True,
) -> GraphBuild:
    """Build the checkpoint graph ``G_q`` of ``plan``'s team trajectories.

    ``cover_ends``: the start and end vertices count as checkpoints to be covered (the thesis;
    then every sub-team has a partner robot from start to end). Without it only the interior
    checkpoints must be covered: the base verifies starts and goals anyway.
    """
    sc = plan.scenario
    T = sc.horizon
    traj = plan.trajectories
    n_teams = len(sc.teams)
    rrt = rrt or RRTSettings()
    blocking = sc.obstacle_polygons() + sc.forbidden_polygons()
    index: dict[tuple[int, int], int] = {}
    is_checkpoint: list[bool] = []

    def vertex(team: int, t: int, checkpoint: bool = False) -> int:
        key = (team, t)
        if key not in index:
            index[key] = len(is_checkpoint)
            is_checkpoint.append(False)
        if checkpoint:
            is_checkpoint[index[key]] = True
        return index[key]

    cps = {p: place_checkpoints(sc, p, traj[p - 1], margin) for p in range(1, n_teams + 1)}
    check_rrt_work(sc, sum(len(c) for c in cps.values()), rrt)
    for p, steps in cps.items():
        for t in steps:
            interior = 0 < t < T
            vertex(p, int(t), checkpoint=interior or cover_ends)
    transits: dict[tuple[int, int], Transit] = {}
    steps_all = np.arange(T + 1)
    t_rrt = 0.0
    n_trees = 0
    for p, steps in cps.items():
        for t_v in (int(t) for t in steps):
            others = [r for r in range(1, n_teams + 1) if r != p]
            if not others:
                continue
            goals = np.concatenate([traj[r - 1] for r in others])
            t0 = time.perf_counter()
            tree = rrt_star(traj[p - 1][t_v], goals, blocking, sc.bounds, rrt)
            t_rrt += time.perf_counter() - t0
            n_trees += 1
            cv, rv = check_disks(sc, p, traj[p - 1], t_v)
            for j, r in enumerate(others):
                gi = np.arange(j * (T + 1), (j + 1) * (T + 1))
                lower = np.ceil(tree.goal_cost[gi] / sc.step_length - 1e-9)  # inf: unreached
                cr, rr = check_disks(sc, r, traj[r - 1], steps_all)
                gap = np.abs(steps_all - t_v)
                safe = window_margin(sc, cv, rv, cr, rr, gap) > margin
                u = vertex(p, t_v)
                arrive = np.flatnonzero((steps_all > t_v) & safe & (lower <= gap))
                for t_a in arrive:  # earliest first
                    path = tree.path(int(gi[t_a]))
                    need = drive_steps(path, sc.step_length)
                    if need <= t_a - t_v:
                        transits[(u, vertex(r, int(t_a)))] = Transit(path, need)
                        break
                depart = np.flatnonzero((steps_all < t_v) & safe & (lower <= gap))
                for t_d in depart[::-1]:  # latest first
                    path = tree.path(int(gi[t_d]))[::-1].copy()
                    need = drive_steps(path, sc.step_length)
                    if need <= t_v - t_d:
                        transits[(vertex(r, int(t_d)), u)] = Transit(path, need)
                        break
    keys = sorted(index, key=lambda k: index[k])
    team = np.array([k[0] for k in keys], dtype=np.int64)
    tt = np.array([k[1] for k in keys], dtype=np.int64)
    edges = [list(e) for e in transits]
    for p in range(1, n_teams + 1):
        mine = np.flatnonzero(team == p)
        mine = mine[np.argsort(tt[mine])]
        edges += [[int(a), int(b)] for a, b in itertools.pairwise(mine)]
    graph = CheckpointGraph(
        team=team,
        time=tt,
        checkpoint=np.array(is_checkpoint, dtype=bool),
        edges=np.array(edges, dtype=np.int64).reshape(-1, 2),
    ).validate()
    positions = np.stack([traj[p - 1][t] for p, t in keys])
    stats = {
        "checkpoints": int(sum(len(c) for c in cps.values())),
        "vertices": len(keys),
        "cross_edges": len(transits),
        "trajectory_edges": len(edges) - len(transits),
        "rrt_trees": n_trees,
    }
    return GraphBuild(graph, positions, transits, cps, t_rrt, stats)
