"""Shared planner fixtures: one small two-team problem, planned once per test session."""

import pytest

from baselines.planners.admm import plan_admm
from baselines.planners.admm.problems import SMALL_SECURED
from secenv.scenario import Scenario

SMALL = SMALL_SECURED

#: a small generated world family for the grid pipeline (6 m, 12 steps, two teams, no cameras)
GRID_WORLD = {
    "size": 6.0,
    "horizon": 12,
    "teams": 2,
    "robots_per_team": 1,
    "cameras": False,
    "meet": 1.0,
    "forbidden": 2,
    "clearance": 0.4,
}


def grid_world_file(path, seed: int = 2):
    """The scenario of ``random_world(seed, **GRID_WORLD)`` without its schedule, written to
    ``path`` (JSON, which is YAML); seed 2 has a forbidden region and a covering grid plan."""
    import json

    from secenv.worlds import random_world

    world = random_world(seed, **GRID_WORLD)
    path.write_text(json.dumps({**world.scenario.to_dict(), "schedule": []}))
    return path


@pytest.fixture(scope="session")
def small_plans():
    """``(scenario, unsecured plan, secured plan)`` of :data:`SMALL` from the defaults."""
    sc = Scenario.from_dict(SMALL)
    return sc, plan_admm(sc, secured=False), plan_admm(sc, secured=True)
