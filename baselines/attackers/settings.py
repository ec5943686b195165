"""The settings every PPO attacker run shares (per plan and for many plans).

Configs in secenv are frozen dataclasses whose defaults are the shipped behaviour, each value
checked in ``__post_init__`` by the checkers of :mod:`secenv.errors` (so a config file,
``dataclasses.replace`` and a CLI override are checked alike), a bad one a ``ConfigError``
naming the setting; :meth:`PPOSettings.from_mapping` makes one from a config file's mapping,
refusing unknown settings by name (``docs/extending.md``, "Configs"). This module imports no
learning library, so a config can be made and checked without loading torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Self

from secenv.errors import ConfigError, check_int, check_number

#: Largest training seed: PPO seeds numpy's legacy generator, which takes 32 bits.
MAX_SEED = 2**32 - 1


@dataclass(frozen=True)
class PPOSettings:
    """The PPO settings every attacker run shares, with the shipped per-plan defaults:
    :class:`~baselines.attackers.ppo.TrainingConfig` (one plan) and
    :class:`~baselines.attackers.generalist.GeneralistConfig` (many plans) extend them. Each
    is checked when the settings are made (a config file, ``dataclasses.replace`` and CLI
    overrides alike), a bad one a ``ConfigError`` naming it."""

    #: what the settings are of, in error messages
    KIND: ClassVar[str] = "PPO"
    #: environment steps in total (all envs together)
    timesteps: int = 500_000
    #: PPO's and the env's seed (numpy's and torch's seeds are 32-bit)
    seed: int = 0
    #: layer widths of the MLP of policy and value function
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    learning_rate: float = 3e-4
    #: rollout length per env between updates
    n_steps: int = 64
    batch_size: int = 1024
    n_epochs: int = 5
    gamma: float = 0.99
    ent_coef: float = 0.0
    #: reward ``-attacker_shaping x`` distance to the nearest forbidden region, per step
    attacker_shaping: float = 0.03
    #: steps between checkpoints (and validations)
    checkpoint_every: int = 50_000
    #: torch threads (one is faster for networks this small on small machines)
    torch_threads: int = 1

    def __post_init__(self) -> None:
        for k in ("timesteps", "n_steps", "batch_size", "n_epochs", "torch_threads"):
            check_int(k, getattr(self, k), 1)
        check_int("checkpoint_every", self.checkpoint_every, 1)
        check_int("seed", self.seed, 0, MAX_SEED)
        check_number("learning_rate", self.learning_rate, 0.0, open_low=True)
        check_number("gamma", self.gamma, 0.0, 1.0, open_low=True)
        check_number("ent_coef", self.ent_coef, 0.0)
        check_number("attacker_shaping", self.attacker_shaping, 0.0)
        arch = self.net_arch
        if not isinstance(arch, (list, tuple)) or not all(
            isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in arch
        ):
            raise ConfigError(f"net_arch must be a list of layer widths >= 1, got {arch!r}")
        object.__setattr__(self, "net_arch", list(arch))  # one type, as a config file gives

    @classmethod
    def from_mapping(cls, data: Any, source: str = "<settings>") -> Self:
        """Settings from a mapping (a config file's contents; ``None``: an empty file):
        every setting left out takes its default here, an unknown one is an error naming it
        and ``source``, and each value is checked as when the settings are made."""
        data = {} if data is None else data
        if not isinstance(data, dict):
            raise ConfigError(
                f"{source}: expected a mapping of settings, got {type(data).__name__}"
            )
        known = sorted(f.name for f in fields(cls))
        unknown = set(data) - set(known)
        if unknown:
            raise ConfigError(
                f"{source}: unknown {cls.KIND} settings {sorted(map(str, unknown))}; known: {known}"
            )
        try:
            return cls(**data)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
