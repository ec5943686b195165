"""The attacker's relative view: one fixed-size observation for every plan of a family.

The attacker's observation of :mod:`secenv.env.layout` has a plan-dependent size even with
``attacker_view=k``: ``7 + 3 N + 2 F + 4 k`` entries (``N`` robots, ``F`` forbidden regions),
and generated worlds differ in both (:func:`secenv.worlds.random_world` keeps only the boxes
that leave its plan secure, so even a family with fixed team sizes varies in ``F``). A policy
trained on a family of plans needs one shape, and one meaning per entry, on all of them.

:class:`RelativeView` is that observation, for ``attacker_view=k``. It is computed from the
env's own attacker observation (the view of the next ``k`` events) and three constants of the
scenario every attacker of it knows (the horizon ``T``, the step length ``L = v_max dt``, and
``attacker.from_time``), and from nothing else, so it shows no more than the view: no check
after the next ``k``, no planned trajectory, no audit result. It drops the compromised
robot's index and the other robots' positions (their count differs between plans).

Units: durations in steps, lengths in steps of travel (metres / ``L``), so a check's *slack*
``(t_m - t) + r_m - |c_m - x|`` is the steps the robot can spare before it must head for the
check. Offsets are from the compromised robot's position ``x``, in the world's axes (as the
actions are). Fields (:func:`relative_layout`), ``4 + 6 k + 6 + 4 R`` entries:

======================  ========  ==================================================================
field                   shape     meaning
======================  ========  ==================================================================
``time``                (1,)      ``t / T``
``steps_left``          (1,)      ``T - t``
``engaged``             (1,)      1 once the attacker has driven its robot
``armed``               (1,)      1 while ``t >= attacker.from_time`` (the attacker may drive)
``checks``              (k, 6)    its next ``k`` checks, time order: (1, steps to it, offset x,
                                  offset y to its disk's centre, radius, slack); zero rows past
                                  its last
``deviation``           (6,)      while away for an online task, its regroup check in the same
                                  form; zeros otherwise
``forbidden``           (R, 4)    the ``R`` nearest forbidden regions (option ``regions``):
                                  (1, offset x, offset y to the nearest point, distance); zero
                                  rows when the plan has fewer
======================  ========  ==================================================================

Every entry is clipped to ``[-RELATIVE_BOUND, RELATIVE_BOUND]``; an entry without a compromised
robot is all zeros.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from secenv.env.layout import AttackerView, ObservationLayout
from secenv.errors import ConfigError, check_int
from secenv.geometry.kernels import jit
from secenv.plan import Plan

#: entries of one check row of the relative view (present, steps, offset x, y, radius, slack)
CHECK_DIM = 6
#: entries of one region row (present, offset x, y, distance)
REGION_DIM = 4
#: bound of every entry (steps, or steps of travel)
RELATIVE_BOUND = 1.0e4
#: regions shown by default
DEFAULT_REGIONS = 2


def relative_layout(view: int | str, regions: int = DEFAULT_REGIONS) -> ObservationLayout:
    """The relative view's fields for ``attacker_view=view`` (``k``) and ``regions`` (``R``):
    the same for every plan."""
    k, r = check_view(view, regions)
    return ObservationLayout(
        "attacker (relative)",
        [
            ("time", (1,), "t / T"),
            ("steps_left", (1,), "T - t"),
            ("engaged", (1,), "1 once the attacker has driven its robot"),
            ("armed", (1,), "1 while t >= attacker.from_time"),
            (
                "checks",
                (k, CHECK_DIM),
                "next k checks: (1, steps to it, offset x, y to the centre, radius, slack), "
                "lengths in steps of travel; zeros past the last",
            ),
            ("deviation", (CHECK_DIM,), "the regroup check while away, as a check row"),
            (
                "forbidden",
                (r, REGION_DIM),
                "nearest regions first: (1, offset x, y to the nearest point, distance)",
            ),
        ],
    )


def check_view(view: object, regions: object) -> tuple[int, int]:
    """``(k, R)``, or a ``ConfigError``: the relative view needs a number of events."""
    if isinstance(view, (str, bool)) or not isinstance(view, (int, np.integer)):
        raise ConfigError(
            "observation='relative' needs attacker_view=k (a number of events k >= 1), got "
            f"{view!r}; for full knowledge of the checks give k at least the family's most "
            "events per robot"
        )
    check_int("attacker_view", view, 1)
    check_int("regions", regions, 0)
    assert isinstance(regions, (int, np.integer))  # checked
    return int(view), int(regions)


class RelativeView:
    """The relative view of one plan (module docstring): ``view(obs)`` maps the env's
    attacker observations ``(B, D)`` of ``attacker_view=k`` to ``(B, layout.size)``."""

    def __init__(self, plan: Plan, view: int | str, regions: int = DEFAULT_REGIONS) -> None:
        self.k, self.regions = check_view(view, regions)
        self.source = AttackerView.of(plan)
        #: the env observation it reads
        self.raw_layout = self.source.layout(self.k)
        self.layout = relative_layout(self.k, self.regions)
        sc = plan.scenario
        self.T, self.L, self.from_time = sc.horizon, sc.step_length, sc.attacker.from_time
        A = self.raw_layout
        #: where the kernel reads: time, compromised, engaged, positions, forbidden offsets,
        #: upcoming events, deviation
        self._at = np.array(
            [
                A.index("time"),
                A["compromised"].start,
                A.index("engaged"),
                A["positions"].start,
                A["forbidden_offsets"].start,
                A["upcoming_events"].start,
                A["deviation"].start,
            ],
            dtype=np.int64,
        )
        n, f = len(plan.robots), len(sc.forbidden)
        self._sizes = np.array([n, f, self.k, self.regions], dtype=np.int64)
        self._consts = np.array([self.T, self.L, self.from_time, RELATIVE_BOUND])

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        obs = np.atleast_2d(obs)
        if obs.ndim != 2 or obs.shape[-1] != self.raw_layout.size:
            raise ValueError(
                f"the relative view of attacker_view={self.k} reads observations of "
                f"{self.raw_layout.size} entries, got shape {obs.shape}"
            )
        out = np.empty((len(obs), self.layout.size), dtype=np.float32)
        _relative_rows(
            np.ascontiguousarray(obs, dtype=np.float32), out, self._at, self._sizes, self._consts
        )
        return out


@jit
def _relative_rows(obs, out, at, sizes, consts):  # pragma: no cover - compiled
    """The relative view of each row of ``obs`` into ``out`` (module docstring): ``at``, where
    the env's fields start; ``sizes``, ``(N, F, k, R)``; ``consts``, ``(T, L, from_time,
    bound)``."""
    i_time, i_comp, i_eng, i_pos, i_forb, i_ev, i_dev = at
    n, f, k, r = sizes
    T, L, from_time, bound = consts
    c_dev = 4 + 6 * k
    c_forb = c_dev + 6
    used = np.zeros(max(f, 1), dtype=np.bool_)
    for b in range(obs.shape[0]):
        row = obs[b]
        o = out[b]
        o[:] = 0.0
        me = -1
        for j in range(n):
            if row[i_comp + j] > 0.5:
                me = j
                break
        if me < 0:  # no compromised robot: nothing to know
            continue
        t = min(max(float(round(row[i_time] * T)), 0.0), T)
        x = float(row[i_pos + 2 * me])
        y = float(row[i_pos + 2 * me + 1])
        o[0] = t / T
        o[1] = T - t
        o[2] = row[i_eng]
        o[3] = 1.0 if t >= from_time else 0.0
        for j in range(k + 1):  # the next k checks, then the regroup check
            if j < k:  # (t/T, centre x, centre y, radius)
                e = i_ev + 4 * j
                present = row[e] > 0.0  # an upcoming check is at t_m > t >= 0
                steps = float(round(row[e] * T)) - t
                c = 4 + 6 * j
                e += 1
            else:  # (away, t_r/T, centre x, centre y, radius)
                e = i_dev
                present = row[e] > 0.5
                steps = float(round(row[e + 1] * T)) - t
                c = c_dev
                e += 2
            if not present:
                continue
            dx = (row[e] - x) / L
            dy = (row[e + 1] - y) / L
            rad = row[e + 2] / L
            o[c] = 1.0
            o[c + 1] = steps
            o[c + 2] = dx
            o[c + 3] = dy
            o[c + 4] = rad
            o[c + 5] = steps + rad - math.sqrt(dx * dx + dy * dy)
        used[:] = False
        for j in range(min(r, f)):  # the nearest regions, ties to the first (stable)
            best, best_d = -1, np.inf
            for q in range(f):
                if not used[q]:
                    ox, oy = row[i_forb + 2 * q], row[i_forb + 2 * q + 1]
                    d = math.sqrt(ox * ox + oy * oy)
                    if d < best_d:
                        best, best_d = q, d
            used[best] = True
            c = c_forb + 4 * j
            o[c] = 1.0
            o[c + 1] = row[i_forb + 2 * best] / L
            o[c + 2] = row[i_forb + 2 * best + 1] / L
            o[c + 3] = best_d / L
        for c in range(o.shape[0]):
            o[c] = min(max(o[c], -bound), bound)
