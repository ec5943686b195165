"""secenv: multi-robot security against plan-deviation attacks.

Scenarios (:mod:`secenv.scenario`), plans (:mod:`secenv.plan`), the security audit
(:mod:`secenv.security`), the certifier of run-time deviations (:mod:`secenv.runtime`),
generated worlds (:mod:`secenv.worlds`) and the geometry they rest on (:mod:`secenv.geometry`).
"""

import secenv.env as env  # the package, callable: env() is the AEC env
from secenv.env import parallel_env, robots_env
from secenv.env.ids import env_ids, make, register_gymnasium
from secenv.plan import Plan, PlanError, VerificationEvent, load_plan
from secenv.runtime import Certificate, Deviation, DeviationTable, certify
from secenv.scenario import Scenario, ScenarioError, load_scenario
from secenv.security import AuditReport, audit, regroup_table

__all__ = [
    "AuditReport",
    "Certificate",
    "Deviation",
    "DeviationTable",
    "Plan",
    "PlanError",
    "Scenario",
    "ScenarioError",
    "VerificationEvent",
    "audit",
    "certify",
    "env",
    "env_ids",
    "load_plan",
    "load_scenario",
    "make",
    "parallel_env",
    "regroup_table",
    "robots_env",
]

register_gymnasium()  # gym.make("secenv/attacker-v0", world=...)
