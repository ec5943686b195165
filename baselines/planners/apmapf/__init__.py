"""Attack-proof multi-agent path finding on a grid (APMAPF; Wardega et al. 2019, thesis
Sec. 4.5.1): the exact attack checker and the synthesizer of attack-proof plans."""

from baselines.planners.apmapf.grid import (
    SMALL,
    GridInstance,
    find_attack,
    horizon_lower_bound,
    is_attack,
    plan_errors,
)
from baselines.planners.apmapf.synth import Synthesis, meetings, solve_horizon, synthesize

__all__ = [
    "SMALL",
    "GridInstance",
    "Synthesis",
    "find_attack",
    "horizon_lower_bound",
    "is_attack",
    "meetings",
    "plan_errors",
    "solve_horizon",
    "synthesize",
]
