"""Batched simulation core: dynamics, online tasks, CE monitor."""

from secenv.sim.core import SimCore, SimState, StepResult
from secenv.sim.dynamics import clip_command, move
from secenv.sim.monitor import Alarm, EventTable, Failures, check_events
from secenv.sim.tasks import TaskState, sample_tasks, update_tasks

__all__ = [
    "Alarm",
    "EventTable",
    "Failures",
    "SimCore",
    "SimState",
    "StepResult",
    "TaskState",
    "check_events",
    "clip_command",
    "move",
    "sample_tasks",
    "update_tasks",
]
