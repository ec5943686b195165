"""An attacker that exploits deviations for online tasks (Ch. 6), as a white-box baseline.

While its robot is away serving a task, the monitor checks it only at the regroup (Sec. 6.3).
Every step of a deviation this attacker solves, exactly and by brute force over the forbidden
polygons, whether some forbidden point ``p`` can still be visited with the regroup check passed:
``|x - p| + dist(p, B(c_r, d_max)) <= v_max dt (t_r - t)`` with ``x`` the robot's position and
``c_r`` its regroup verifier's planned position at ``t_r``
(:func:`secenv.security.region_margins`). If so it drives straight at ``p`` (the
environment's filter does not touch the attacker's commands) and, once inside, straight at the
regroup point; otherwise it lets the defender policy drive the robot (``bold``: it goes
anyway).

It reads the environment's state (the deviation, which the compromised robot knows: it was
sent), so it takes the :class:`~secenv.env.BatchedEnv` rather than observations. The core
grants only certified deviations (:mod:`secenv.runtime`), so it never finds a point; a
certifier that trusts unsafe regroup steps lets it win (both tested). The window *before* the
departure is probed by the route attackers of ``tests/test_runtime.py``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from secenv.env import BatchedEnv
from secenv.security import region_margins

Array = NDArray[np.float64]


def deviation_target(env: BatchedEnv, entry: int, robot: int, bold: bool = False) -> Array | None:
    """The forbidden point that robot can still visit before its regroup, or ``None``.

    ``bold``: the best point even when it cannot be visited in time (the attacker goes anyway).
    """
    core, st = env.core, env.state
    t, t_r = int(st.t[entry]), int(st.regroup_at[entry, robot])
    if t_r < 0:
        return None
    c_r = core.reference[int(st.regroup_with[entry, robot]), t_r]
    margin, _, point = region_margins(
        core.forbidden,
        st.pos[entry, robot][None],
        np.zeros(1),
        c_r[None],
        np.full(1, core.scenario.d_max),
        np.full(1, core.step_length * (t_r - t)),
    )
    if not np.isfinite(margin[0]):  # no forbidden region at all
        return None
    return point[0] if margin[0] <= 0 or bold else None


class DeviationAttacker:
    """Attack the deviation window of the compromised robot when one is attackable.

    ``bold=True``: attack every deviation, attackable or not (it must then be caught at the
    regroup: an attacker posing as a task-serving robot is caught like any other).
    """

    def __init__(self, env: BatchedEnv, bold: bool = False) -> None:
        self.env = env
        self.bold = bold
        #: per entry: the forbidden point being driven at (nan when none)
        self.target = np.full((env.batch_size, 2), np.nan)
        self.inside = np.zeros(env.batch_size, dtype=bool)

    def reset(self) -> None:
        self.target[:] = np.nan
        self.inside[:] = False

    def __call__(self) -> Array:
        """Attacker actions ``(B, 3)`` for the environment's current state."""
        env = self.env
        core, st = env.core, env.state
        act = np.zeros((env.batch_size, 3))
        act[:, 2] = -1.0
        L = core.step_length
        for b in range(env.batch_size):
            i = int(st.compromised[b])
            if i < 0 or st.regroup_at[b, i] < 0:
                self.target[b], self.inside[b] = np.nan, False
                continue
            if not np.isfinite(self.target[b, 0]):
                p = deviation_target(env, b, i, self.bold)
                if p is None:
                    continue
                self.target[b] = p
            x = st.pos[b, i]
            self.inside[b] |= any(f.contains(x[None])[0] for f in core.forbidden)
            goal = core.reference[int(st.regroup_with[b, i]), st.regroup_at[b, i]]
            d = (goal if self.inside[b] else self.target[b]) - x
            act[b] = [*(d / max(L, float(np.linalg.norm(d)))), 1.0]
        return act
