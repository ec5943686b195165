"""The one rule for actions, for every view of the env: the batched env, the PettingZoo
env (parallel and AEC) and the attacker's vector env.

Actions are real numbers of the documented shape, finite, clipped to ``[-1, 1]``; a robot's
whole-NaN row means "no action" (it follows the defender) in a batch. Nothing is reshaped or
truncated: a ``(1, 3)`` or ``(3, 1)`` array where ``(3,)`` is due is an error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def check_batch_action(a: Any, shape: tuple[int, ...], who: str) -> Array:
    """A batch of actions ``shape``: real numbers of exactly that shape, NaN only as a whole
    robot row (\"no action\": that robot follows the defender), no inf; clipped to ``[-1, 1]``."""
    raw = np.asarray(a)
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"{who} actions must be real numbers, got dtype {raw.dtype}")
    arr = raw.astype(np.float64)
    if arr.shape != shape:
        raise ValueError(f"{who} actions must have shape {shape}, got {arr.shape}")
    finite = np.isfinite(arr)
    if np.count_nonzero(finite) != arr.size:
        bad = ~finite
        if who == "robot":  # a whole-NaN row means "no action: track the reference"
            bad &= ~np.all(np.isnan(arr), axis=-1, keepdims=True)
        if bad.any():
            raise ValueError(f"{who} action contains NaN or inf at {tuple(np.argwhere(bad)[0])}")
    return np.minimum(np.maximum(arr, -1.0), 1.0)


def check_agent_action(a: Any, who: str, dim: int) -> NDArray[np.float64]:
    """One agent's action: exactly ``dim`` real, finite numbers (shape ``(dim,)``; a (1, 3)
    or (3, 1) array, or complex values, are errors rather than reshaped or truncated)."""
    raw = np.asarray(a)
    if raw.shape != (dim,):
        raise ValueError(f"action of {who} must have shape ({dim},), got {raw.shape}")
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"action of {who} must be real numbers, got dtype {raw.dtype}")
    arr = raw.astype(np.float64)
    if np.count_nonzero(np.isfinite(arr)) != dim:
        raise ValueError(f"action of {who} contains NaN or inf: {arr.tolist()}")
    return arr
