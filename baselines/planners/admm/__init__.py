"""ADMM trajectory planner with co-observation and reachability constraints (thesis Ch. 3-4)."""

from baselines.planners.admm.feasibility import InfeasibleError
from baselines.planners.admm.planner import Margins, plan_admm, straight_lines
from baselines.planners.admm.solver import ADMMError, ADMMSettings, BudgetError

__all__ = [
    "ADMMError",
    "ADMMSettings",
    "BudgetError",
    "InfeasibleError",
    "Margins",
    "plan_admm",
    "straight_lines",
]
