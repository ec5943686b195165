"""Control: the CBF safety filter and its closed-form 2-D QP."""

from secenv.control.cbf import CBFInfo, DeadlineFilter, certify_commands
from secenv.control.qp2d import project

__all__ = ["CBFInfo", "DeadlineFilter", "certify_commands", "project"]
