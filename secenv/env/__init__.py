"""Environments: the batched core view, the PettingZoo parallel env, attacker views.

The package is also callable: ``secenv.env(...)`` is the AEC env (PettingZoo's module-level
``env()`` convention), while ``secenv.env.BatchedEnv`` and the other names stay reachable.
A plain function named ``env`` in ``secenv`` would hide this package.
"""

import sys
import types
from typing import Any

from secenv.env.batched import BatchedEnv, StepOutput
from secenv.env.parallel import ATTACKER, SecEnvParallel, env, parallel_env
from secenv.env.robots import RobotsParallel, robots_env

__all__ = [
    "ATTACKER",
    "BatchedEnv",
    "RobotsParallel",
    "SecEnvParallel",
    "StepOutput",
    "env",
    "parallel_env",
    "robots_env",
]


class _CallablePackage(types.ModuleType):
    """This package, callable as :func:`secenv.env.parallel.env` (the AEC env)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return env(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
