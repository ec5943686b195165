"""Attackers: scripted policies on the attacker observation (oracle, bold, random, honest)."""

from baselines.attackers.policies import (
    BoldAttacker,
    HonestAttacker,
    OracleAttacker,
    RandomAttacker,
)

__all__ = ["BoldAttacker", "HonestAttacker", "OracleAttacker", "RandomAttacker"]
