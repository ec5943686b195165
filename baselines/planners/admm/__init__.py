"""ADMM trajectory planner with co-observation and reachability constraints (thesis Ch. 3-4)."""

from baselines.planners.admm.planner import (
    ADMMError,
    ADMMSettings,
    BudgetError,
    InfeasibleError,
    Margins,
    plan_admm,
    straight_lines,
)

__all__ = [
    "ADMMError",
    "ADMMSettings",
    "BudgetError",
    "InfeasibleError",
    "Margins",
    "plan_admm",
    "straight_lines",
]
