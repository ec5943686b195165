"""Single-integrator dynamics with a speed limit, workspace bounds and blocking obstacles.

A command is a normalized velocity ``u`` (``|u| <= 1`` after clipping: longer commands are
scaled to unit norm, so the box ``[-1, 1]^2`` never buys a speed above ``v_max``). A step moves
a robot by ``u v_max dt`` along a straight segment, clipped to the workspace; if that segment
meets an obstacle the robot stops just before the first contact (obstacles block, they are
never crossed). Non-finite commands are rejected before they reach the state.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.polygon import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
from secenv.geometry.vectors import norm2

#: How far (m) a blocked robot stops short of the obstacle it would hit.
STOP_SHORT = 1e-6


def clip_command(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Scale commands longer than 1 to unit norm; raise on NaN or inf."""
    u = np.asarray(u, dtype=np.float64)
    if np.count_nonzero(np.isfinite(u)) != u.size:
        bad = np.argwhere(~np.isfinite(u))[0]
        raise ValueError(f"non-finite velocity command at index {tuple(int(i) for i in bad)}")
    return u / np.maximum(norm2(u), 1.0)[..., None]


def move(
    pos: NDArray[np.float64],
    u: NDArray[np.float64],
    step: float,
    bounds: NDArray[np.float64],
    obstacles: Sequence[ConvexPolygon] | PolygonSet,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """New positions ``(..., 2)`` and which robots an obstacle blocked this step."""
    target = np.minimum(np.maximum(pos + clip_command(u) * step, bounds[0]), bounds[1])
    obs = obstacles if isinstance(obstacles, PolygonSet) else PolygonSet(obstacles)
    contact = obs.first_contact(pos, target, step * (1 + 1e-9))  # (...), inf when clear
    if not np.count_nonzero(contact <= 1.0):
        return target, np.zeros(pos.shape[:-1], dtype=bool)
    frac = np.minimum(contact, 1.0)
    blocked = frac < 1.0
    delta = target - pos
    length = norm2(delta)
    with np.errstate(divide="ignore", invalid="ignore"):
        back = np.where(length > 0, STOP_SHORT / length, 0.0)
    frac = np.where(blocked, np.maximum(frac - back, 0.0), frac)
    return pos + frac[..., None] * delta, blocked
