"""The attackers of this package by name, for ``secenv evaluate --attackers`` (entry points of
``pyproject.toml``, group ``secenv.attackers``): the scripted ``oracle``, ``bold``, ``random``
and ``honest`` are factories (their classes); ``ppo:PATH`` and ``generalist:PATH`` are
:class:`secenv.contracts.AttackerFamily` objects that load trained models.

Models load where the episodes run (the factories are picklable), so evaluation workers load
them themselves; torch and stable-baselines3 are imported only then.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from secenv.errors import InputError
from secenv.plan import Plan


@dataclass(frozen=True)
class PPOFactory:
    """Attacker factory: the PPO model trained for a plan (by plan digest)."""

    models: dict[str, str]

    def __call__(self, plan: Plan) -> Any:
        from baselines.attackers.ppo import load_policy

        if plan.digest() not in self.models:
            raise InputError(f"no PPO model for plan {plan.digest()[:12]} ({plan.scenario.name})")
        return load_policy(self.models[plan.digest()], plan)


@dataclass(frozen=True)
class GeneralistFactory:
    """Attacker factory: the plan-conditioned generalist (any plan,
    :mod:`baselines.attackers.generalist`)."""

    model: str

    def __call__(self, plan: Plan) -> Any:
        from baselines.attackers.generalist import load_generalist

        return load_generalist(self.model)(plan)


def _model(argument: str) -> Path:
    path = Path(argument)
    return path / "model.zip" if path.is_dir() else path


@dataclass(frozen=True)
class PPOFamily:
    """``ppo:PATH`` (repeatable): a model trained per plan (``model.zip`` or its run folder),
    checked against the plans' digests: every plan needs one."""

    summary: str = "PPO attackers trained per plan: ppo:PATH, one per plan (secenv train)"

    def factory(self, arguments: Sequence[str], plans: Mapping[str, Plan]) -> PPOFactory:
        models: dict[str, str] = {}
        for arg in arguments:
            model = _model(arg)
            meta = model.with_suffix(".json")
            if not model.exists() or not meta.exists():
                raise InputError(
                    f"ppo:{arg}: no trained model ({model} and {meta.name} next to it)"
                )
            models[json.loads(meta.read_text())["plan_digest"]] = str(model)
        missing = [name for name, p in plans.items() if p.digest() not in models]
        if missing:
            raise InputError(
                f"no PPO model given was trained on {missing} (models are checked against the "
                "plan digest: pass one ppo:PATH per plan)"
            )
        return PPOFactory(models)


@dataclass(frozen=True)
class GeneralistFamily:
    """``generalist:PATH``: one plan-conditioned model for every plan."""

    summary: str = (
        "a generalist PPO attacker for any plan: generalist:PATH "
        "(python -m baselines.attackers.generalist)"
    )

    def factory(self, arguments: Sequence[str], plans: Mapping[str, Plan]) -> GeneralistFactory:
        del plans
        if len(arguments) != 1:
            raise InputError(f"give one generalist:PATH, got {len(arguments)}")
        model = _model(arguments[0])
        if not model.exists() or not (model.parent / "generalist.json").exists():
            raise InputError(
                f"generalist:{arguments[0]}: no generalist run ({model} and generalist.json)"
            )
        return GeneralistFactory(str(model))


PPO = PPOFamily()
GENERALIST = GeneralistFamily()
