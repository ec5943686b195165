"""Attackers: scripted policies on the attacker observation (oracle, bold, random, honest,
no-serve)."""

from baselines.attackers.policies import (
    BoldAttacker,
    HonestAttacker,
    NoServeAttacker,
    OracleAttacker,
    RandomAttacker,
)

__all__ = ["BoldAttacker", "HonestAttacker", "NoServeAttacker", "OracleAttacker", "RandomAttacker"]
