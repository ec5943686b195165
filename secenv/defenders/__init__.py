"""The robots' defender policies that the environment runs (Ch. 6): online-task eligibility
from certified deviations (Sec. 6.3), distributed task assignment (Sec. 6.4) and the
:class:`AssignmentDefender` that combines them, the environment's default robot policy."""

from secenv.defenders.policy import AssignmentDefender, Decision

__all__ = ["AssignmentDefender", "Decision"]
