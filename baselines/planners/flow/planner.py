"""The sub-team planner: secure an unsecured plan with cross-trajectory robots (thesis Ch. 5).

``plan_flow(plan)`` keeps every team trajectory of ``plan`` and its *reference robot*
(``robot_<p>_1``, which follows it), builds the checkpoint graph (:mod:`.graph`), solves the
co-observation flow problem for K = 1, 2, ... until a flow comes back empty (:mod:`.problem`,
Sec. 5.6), and turns each flow into a *cross-trajectory robot* ``robot_<p>_<k>`` (``k >= 2``)
of the sub-team ``p`` whose start the flow leaves from:

- its route rides the trajectories along in-trajectory edges and drives the RRT* path of each
  cross-trajectory edge at ``v_max`` (waiting at the far end until the meeting time);
- at every vertex of its flow it meets that trajectory's reference robot and both verify each
  other (``coobs`` events both ways); it starts at its team's start and ends at the goal of the
  trajectory it finishes on.

Only the start, goal and these co-observations are kept as events: the input plan's schedule
and cameras are not needed (every checkpoint is covered), so they are dropped. The result passes
:func:`secenv.security.audit` with no vulnerable window when every checkpoint is covered; the
planner checks it and raises :class:`FlowPlanError` otherwise.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.planners.flow.checkpoints import MARGIN
from baselines.planners.flow.graph import GraphBuild, build_graph, drive
from baselines.planners.flow.problem import CoverageError, FlowSolution, plan_flows
from baselines.planners.flow.rrt import RRTSettings
from secenv.errors import InputError, SolverError
from secenv.plan import Flow, FlowLeg, Plan, RobotPlan, VerificationEvent
from secenv.scenario import robot_id

Array = NDArray[np.float64]


class FlowPlanError(SolverError):
    """The flow planner could not secure the plan; the message says why."""


@dataclass(frozen=True)
class FlowSettings:
    """Weights of eq. (5.1)-(5.2), the solver and the graph construction."""

    w_t: float = 1.0
    w_c: float = 10.0
    rho: float = 0.01
    method: str = "mcf"  # "mcf" (min-cost flow) or "ip" (the K-commodity integer program)
    K_max: int | None = None
    cover_ends: bool = True
    margin: float = MARGIN
    rrt: RRTSettings = field(default_factory=RRTSettings)

    def __post_init__(self) -> None:
        for name in ("w_t", "w_c", "rho", "margin"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"flow setting {name} must be a finite number, got {v!r}")
            if v < 0:
                raise InputError(f"flow setting {name} must be >= 0, got {v!r}")
        if self.method not in ("mcf", "ip"):
            raise InputError(f"flow setting method must be 'mcf' or 'ip', got {self.method!r}")
        if self.K_max is not None and (isinstance(self.K_max, bool) or self.K_max < 1):
            raise InputError(f"flow setting K_max must be None or >= 1, got {self.K_max!r}")


def _route(
    build: GraphBuild, traj: Array, path: tuple[int, ...], step_length: float
) -> tuple[Array, list[FlowLeg]]:
    """Per-step positions of one flow and its legs on the trajectories."""
    g = build.graph
    pieces = [traj[g.team[path[0]] - 1][: g.time[path[0]] + 1]]
    legs: list[FlowLeg] = []
    leg_start = 0
    for a, b in itertools.pairwise(path):
        ta, tb = int(g.time[a]), int(g.time[b])
        if g.team[a] == g.team[b]:
            pieces.append(traj[g.team[a] - 1][ta + 1 : tb + 1])
            continue
        legs.append(FlowLeg(int(g.team[a]), leg_start, ta))
        leg_start = tb
        pieces.append(drive(build.transits[(a, b)].path, tb - ta, step_length)[1:])
    last = path[-1]
    legs.append(FlowLeg(int(g.team[last]), leg_start, int(g.time[last])))
    return np.concatenate(pieces), legs


def plan_flow(
    plan: Plan,
    settings: FlowSettings | None = None,
    progress: Callable[[str], None] | None = None,
    build: GraphBuild | None = None,
) -> Plan:
    """Secure ``plan`` with cross-trajectory robots; see the module docstring.

    ``build``: a checkpoint graph of ``plan`` made earlier with :func:`build_graph` (e.g. to
    compare solvers on one graph); by default it is built here from ``settings``.
    """
    s = settings or FlowSettings()
    if s.method not in ("mcf", "ip"):
        raise ValueError(f"method must be 'mcf' or 'ip', got {s.method!r}")
    say = progress or (lambda _msg: None)
    sc = plan.scenario
    T = sc.horizon
    t0 = time.perf_counter()
    if build is None:
        say("checkpoints and cross-trajectory edges (RRT*)")
        build = build_graph(plan, s.rrt, s.margin, s.cover_ends)
    say(
        f"graph: {build.stats['vertices']} vertices, {build.stats['cross_edges']} cross edges; "
        f"flows ({s.method})"
    )
    try:
        chosen, sequence = plan_flows(build.graph, s.w_t, s.w_c, s.rho, s.method, s.K_max)
    except CoverageError as exc:
        raise FlowPlanError(f"no flow plan can cover every checkpoint: {exc}") from exc
    if not chosen.paths:
        raise FlowPlanError(
            f"no flow plan covers every checkpoint (tried K = 1..{len(sequence)}): "
            "some checkpoint cannot be reached by any cross-trajectory robot"
        )
    traj = plan.trajectories
    n_teams = len(sc.teams)
    counts = [1] * n_teams
    flow_ids: list[str] = []
    routes: list[Array] = []
    flows: list[Flow] = []
    for path in chosen.paths:
        p = int(build.graph.team[path[0]])
        counts[p - 1] += 1
        rid = robot_id(p, counts[p - 1])
        route, legs = _route(build, traj, path, sc.step_length)
        flow_ids.append(rid)
        routes.append(route)
        flows.append(Flow(rid, tuple(legs)))
    # co-observations: flow robot <-> the reference robot of each vertex it visits
    ref_events: dict[int, dict[int, str]] = {p: {} for p in range(1, n_teams + 1)}
    flow_events: list[list[VerificationEvent]] = []
    for rid, path in zip(flow_ids, chosen.paths, strict=True):
        ev = [VerificationEvent(0, "start")]
        for v in path:
            p, t = int(build.graph.team[v]), int(build.graph.time[v])
            if 0 < t < T:
                ev.append(VerificationEvent(t, "coobs", robot_id(p, 1)))
                ref_events[p].setdefault(t, rid)
        ev.append(VerificationEvent(T, "goal"))
        flow_events.append(ev)
    robots: list[RobotPlan] = []
    for p in range(1, n_teams + 1):
        ev = [VerificationEvent(0, "start")]
        ev += [VerificationEvent(t, "coobs", ref_events[p][t]) for t in sorted(ref_events[p])]
        ev.append(VerificationEvent(T, "goal"))
        robots.append(RobotPlan(robot_id(p, 1), p, tuple(ev)))
        for rid, route, fev in zip(flow_ids, routes, flow_events, strict=True):
            if rid.startswith(f"robot_{p}_"):
                robots.append(RobotPlan(rid, p, tuple(fev), route))
    teams = [t.model_copy(update={"robots": c}) for t, c in zip(sc.teams, counts, strict=True)]
    scenario = sc.model_copy(update={"teams": teams})
    meta: dict[str, Any] = {
        "planner": "flow",
        "input_planner": plan.metadata.get("planner", "unknown"),
        "input_digest": plan.digest(),
        "objective": chosen.objective,
        "objective_name": "eq. (5.2a): flows - rho * sum w_ij f_ij",
        "K": chosen.K,
        "flows": len(chosen.paths),
        "cross_edges_covered": chosen.cross_edges_covered,
        "sequence": [
            {
                "K": f.K,
                "status": f.status,
                "objective": f.objective if f.feasible else None,
                "flows": f.n_flows,
                "cross_edges_covered": f.cross_edges_covered,
                "time_s": f.solve_time,
            }
            for f in sequence
        ],
        "graph": dict(build.stats),
        "checkpoints": {str(p): c.tolist() for p, c in build.checkpoints.items()},
        "rrt_time_s": build.rrt_time,
        "solve_time_s": time.perf_counter() - t0,
        "settings": {**asdict(s), "rrt": asdict(s.rrt)},
        # the scenario keeps its name with more robots per team: said so explicitly, so that
        # loading the plan does not refuse it as a tampered copy of the shipped scenario
        "scenario_override": "flow planner: cross-trajectory robots added to the teams",
    }
    out = Plan(scenario, traj.copy(), tuple(robots), tuple(flows), metadata=meta).validate()
    from secenv.security import audit

    rep = audit(out)
    if not rep.secure:
        bad = [w for w in rep.windows if w.status in ("vulnerable", "marginal")]
        raise FlowPlanError(
            f"the flow plan is not secure: {len(bad)} window(s) attackable, first: {bad[0]}"
        )
    out.metadata["audit"] = {"windows": len(rep.windows), "vulnerable": 0}
    return out


__all__ = ["FlowPlanError", "FlowSettings", "FlowSolution", "plan_flow"]
