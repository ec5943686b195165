"""Sub-team planner: cross-trajectory co-observation by network flow (thesis Ch. 5)."""

from baselines.planners.flow.checkpoints import CheckpointError, place_checkpoints
from baselines.planners.flow.graph import GraphBuild, build_graph
from baselines.planners.flow.planner import FlowPlanError, FlowSettings, plan_flow
from baselines.planners.flow.problem import (
    CheckpointGraph,
    CoverageError,
    FlowSolution,
    plan_flows,
    solve_ip,
    solve_mcf,
)
from baselines.planners.flow.rrt import RRTSettings, rrt_star

__all__ = [
    "CheckpointError",
    "CheckpointGraph",
    "CoverageError",
    "FlowPlanError",
    "FlowSettings",
    "FlowSolution",
    "GraphBuild",
    "RRTSettings",
    "build_graph",
    "place_checkpoints",
    "plan_flow",
    "plan_flows",
    "rrt_star",
    "solve_ip",
    "solve_mcf",
]
