"""One acceptance rule: the audit proves what the monitor accepts (``radius + CHECK_TOL``).

Windows on a line, whose exact answer is known in closed form, with a margin within a few
tolerances of 0: the audit's verdict must match what the simulator's monitor lets through. The
attack is built explicitly and run in :class:`secenv.sim.SimCore` (independent of the audit);
where the margin is positive, no attack exists by the lower bound (any route from the first
accepted disk through F to the second is at least ``k L + m`` long).
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.plan import CHECK_TOL
from secenv.security import audit
from secenv.sim import SimCore
from tests.test_security import window_plan

#: the attack stops this far inside F (a point on the boundary is left to rounding)
DEPTH = 1e-7


def line_window(r, L, a, b, m):
    """Camera disk ``B(0, r)`` at t1, co-observation disk ``B((D, 0), r)`` at t1 + a + b, and
    a box F beyond the second disk, placed so that the window's margin with the accepted disks
    (radius ``r + CHECK_TOL``) is exactly ``m``: out along the axis in ``a`` full steps to
    ``DEPTH`` inside F, back to the second disk's far edge in ``b`` steps."""
    tau = CHECK_TOL
    x0 = r + tau  # the first accepted disk's far edge
    p = x0 + a * L - DEPTH  # F's first point on the axis
    d = (a - b) * L - 2 * DEPTH - m  # margin: (p - x0) + (p - (d + r + tau)) - (a + b) L = m
    box = np.array([[p, -0.5], [p + 1, -0.5], [p + 1, 0.5], [p, 0.5]])
    return window_plan(box, np.zeros(2), r, np.array([d, 0.0]), r, a + b, v_max=L), x0, d


def run_attack(plan, x0, d, a, b):
    """Drive robot_1_1 along the axis attack; the verifier is placed at its planned checks."""
    core = SimCore(plan)
    state = core.reset([0], compromised=[0])
    t1 = plan.robots[0].events[1].t
    L, goal2 = core.step_length, plan.disk("robot_2_1", plan.robots[1].events[-1])[0]
    r = plan.disk("robot_1_1", plan.robots[0].events[1])[1]
    end = d + r + CHECK_TOL - 1e-9  # inside the second accepted disk, by rounding's margin
    out_to = x0 - 1e-9 + a * L
    while state.t[0] < core.horizon:
        t = int(state.t[0])
        state.pos[0, 1] = core.reference[1, t + 1] if t + 1 < core.horizon else goal2
        x = state.pos[0, 0, 0]
        if t < t1:
            goal = min(x0 - 1e-9, x + L)
        elif t < t1 + a:
            goal = min(out_to, x + L)
        elif t < t1 + a + b:
            goal = x - (x - end) / (t1 + a + b - t)
        else:
            goal = end
        u = np.zeros((1, 2, 2))
        u[0, 0, 0] = (goal - x) / L
        core.step(state, u)
    return core.outcome(state)


@settings(max_examples=25, deadline=None)
@given(
    r=st.floats(0.2, 1.0),
    L=st.floats(0.3, 1.0),
    a=st.integers(2, 4),
    b=st.integers(1, 2),
    k=st.floats(0.25, 4.0),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_the_audit_matches_the_monitor_within_a_few_tolerances(r, L, a, b, k, sign):
    m = sign * k * CHECK_TOL
    plan, x0, d = line_window(r, L, a, b, m)
    w = audit(plan).windows[1]
    assert abs(w.margin - m) < 1e-9  # the closed form agrees with the audit's stage 1
    out = run_attack(plan, x0, d, a, b)
    assert w.vulnerable == (m < 0)
    if m < 0:  # the attack passes every check of the monitor and intrudes: undetected
        assert out.undetected[0]
    else:  # the route is longer than the budget by m: the attack must miss a check
        assert out.intruded[0] and out.alarmed[0]
