"""The attacker's strike action: one decision, when to attack (option ``attacker_action``).

The env's own attacker action ``[vx, vy, engage]`` asks a learner to find, by random
exploration, a run of full-speed steps at the right time: on ``thesis_4_5_1_admm_unsecured``
the only undetected attack starts at step 8 of 20 (a 10-step detour with 0.47 m of slack), and
a Gaussian policy, or one that drives at the nearest forbidden point on a random 10-50% of the
steps, enters a region undetected in none of 2,000 episodes (``docs/results/attackers.md``,
"Plain PPO").

``attacker_action="strike"`` (:class:`secenv.env.attacker.AttackerVecEnv` and
:class:`~secenv.env.attacker.AttackerEnv`) is the action in the task's own terms: one entry,
and the first step it is ``> 0`` while the attacker may drive (``t >= attacker.from_time``)
starts the *strike*: from that step on the env drives the compromised robot at full speed at
the nearest point of the nearest forbidden region (the command ``[vx, vy, 1]`` of the env's
action towards that point, clipped to the unit disk, so it stops just inside), until the step
on which the robot enters a region; from then on the robot is handed back and follows its plan
like any other robot (reference tracking through the CBF filter, under the defender) to the end
of the episode. There is one strike per episode; the action is read only until it starts. What
is left to learn is the decision that detection turns on, when (and whether) to strike, and a
policy that strikes at random starts within the window often enough for the outcome reward to
reach it (2.1% undetected on that plan at a 10% chance per step).

The strike does not read the plan beyond the forbidden regions' nearest points (which the
env's attacker observation shows too): no reachability, no later check, no chain filter or
aim prior of :mod:`baselines.attackers`. The outcome, the reward and the defender are the
env's own.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from secenv.errors import ConfigError
from secenv.geometry.vectors import norm2

if TYPE_CHECKING:
    from secenv.env.batched import BatchedEnv

#: the values of the option ``attacker_action``
ATTACKER_ACTIONS = ("velocity", "strike")
#: the command's overshoot past the nearest forbidden point, so the step ends inside
OVERSHOOT = 1.001

#: strike phases per batch entry
WAITING, STRIKING, HANDED_BACK = 0, 1, 2


def attacker_action_option(options: dict[str, Any]) -> str:
    """Take ``attacker_action`` (``"velocity"``, default, or ``"strike"``) out of
    ``options``."""
    kind = options.pop("attacker_action", "velocity")
    if kind not in ATTACKER_ACTIONS:
        raise ConfigError(f"attacker_action must be one of {ATTACKER_ACTIONS}, got {kind!r}")
    return str(kind)


class StrikeAction:
    """The strike (module docstring) over one :class:`~secenv.env.batched.BatchedEnv`:
    :meth:`__call__` maps the learner's ``(B, 1)`` action to the env's ``(B, 3)`` one and
    advances each entry's phase; :meth:`reset` starts entries anew (after the env's reset)."""

    def __init__(self, env: BatchedEnv) -> None:
        if not env.core.forbidden:
            raise ConfigError("attacker_action='strike' needs a plan with forbidden regions")
        self.env = env
        #: ``(B,)`` the phase of each entry: WAITING, STRIKING or HANDED_BACK
        self.phase = np.zeros(env.batch_size, dtype=np.int8)
        #: ``(B,)`` the step each entry's strike started (-1: not yet)
        self.started_at = np.full(env.batch_size, -1, dtype=np.int64)
        self._rows = np.arange(env.batch_size)

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Every entry (``mask=None``) or those of ``mask`` back to waiting."""
        sel = slice(None) if mask is None else mask
        self.phase[sel] = WAITING
        self.started_at[sel] = -1

    def __call__(self, action: NDArray[Any]) -> NDArray[np.float64]:
        """The env's ``[vx, vy, engage]`` ``(B, 3)`` for the strike action ``(B, 1)``."""
        env, st, rows = self.env, self.env.state, self._rows
        a = np.asarray(action, dtype=np.float64).reshape(env.batch_size, -1)[:, 0]
        has = st.compromised >= 0
        comp = np.maximum(st.compromised, 0)
        entered = has & (st.first_intrusion[rows, comp] >= 0)
        self.phase[(self.phase == STRIKING) & entered] = HANDED_BACK
        armed = has & (st.t >= env.scenario.attacker.from_time) & (st.t < env.T)
        start = (self.phase == WAITING) & (a > 0.0) & armed
        self.phase[start] = STRIKING
        self.started_at[start] = st.t[start]
        out = np.zeros((env.batch_size, 3))
        out[:, 2] = -1.0
        drive = self.phase == STRIKING
        if np.count_nonzero(drive):
            fo = env.core.forbidden_set.closest_offsets(st.pos[rows, comp])  # (B, F, 2)
            f = fo[rows, norm2(fo).argmin(axis=-1)] * (OVERSHOOT / env.compiled.step_length)
            f /= np.maximum(1.0, np.linalg.norm(f, axis=-1, keepdims=True))
            out[drive, :2] = f[drive]
            out[drive, 2] = 1.0
        return out
