"""Environments: the batched core view, the PettingZoo parallel env, attacker views."""

from secenv.env.batched import BatchedEnv, StepOutput
from secenv.env.parallel import ATTACKER, SecEnvParallel, env, parallel_env

__all__ = ["ATTACKER", "BatchedEnv", "SecEnvParallel", "StepOutput", "env", "parallel_env"]
