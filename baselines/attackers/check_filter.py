"""The attacker's own deadline filter: commands that still pass the robot's next check.

A learning attacker that drives its robot at random is caught almost every time, so it learns
to stay honest before it ever finds an attack (measured: PPO with raw commands never finds one,
``docs/results/attackers.md``).
:class:`CheckFilter` restricts the attacker to deviations that still pass its *next*
verification event: the same closed-form CBF filter the robots use
(:func:`secenv.control.certify_commands`, barrier (D)), with the next check's disk as the target,

    |x + L u - c_m| <= L (t_m - t - 1) + r_m - margin,        L = v_max dt,

where ``c_m``, ``r_m`` are the verification disk of the robot's next event ``t_m`` (the
co-observer's planned position and ``d_max``, a camera and its range, the goal base; the
smallest disk when several checks fall on one step). Obstacles are respected as for the robots.
Everything it uses is in the attacker's observation (time, compromised robot, its position) and
the plan the attacker knows: it is part of the *policy*, and a filtered attacker acts on the
public env API like any other.

It guarantees the next check only: a robot at the far edge of one disk may be unable to reach
the following one in time. The policy learns the rest from the detection penalty, or
:class:`~baselines.attackers.chain_filter.ChainFilter` keeps every later check passable (the
ways tried to extend this filter instead: ``docs/results/attackers.md``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from secenv.control import certify_commands
from secenv.env.layout import AttackerView
from secenv.plan import Plan
from secenv.sim.compiled import compile_plan

Array = NDArray[np.float64]

#: Metres kept inside the next check's disk (absorbs the dynamics' rounding).
MARGIN = 1e-3


class CheckFilter:
    """Filter ``[vx, vy, engage]`` actions of a plan's attacker (see the module docstring)."""

    def __init__(self, plan: Plan, margin: float = MARGIN) -> None:
        self.layout = AttackerView.of(plan)
        compiled = compile_plan(plan)
        self.step = compiled.step_length
        self.obstacles = compiled.obstacle_set
        #: per robot and step: the next check's time (-1: none), centre and radius less the
        #: margin (the compiled plan's next-check tables)
        self.time = compiled.next_event
        self.centre = compiled.next_check_centre
        self.radius = np.maximum(compiled.next_check_radius - margin, 0.0)

    def __call__(self, obs: Array, action: Array) -> Array:
        """Actions whose commands keep the compromised robot able to pass its next check."""
        obs = np.atleast_2d(obs)
        act = np.array(action, dtype=np.float64, copy=True).reshape(len(obs), 3)
        comp = self.layout.compromised(obs)
        has = comp >= 0
        if not has.any():
            return act
        i = np.maximum(comp, 0)
        t = np.clip(self.layout.time(obs), 0, self.time.shape[1] - 1)
        t_m = self.time[i, t]
        u, _ = certify_commands(
            self.layout.position(obs, comp),
            np.clip(act[:, :2], -1.0, 1.0),
            self.centre[i, t],
            self.step * (t_m - t - 1) + self.radius[i, t],
            has & (t_m >= 0),
            self.step,
            self.obstacles,
        )
        act[:, :2] = np.where(has[:, None], u, act[:, :2])
        return act
