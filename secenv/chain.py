"""The chain machinery of the security model: one attacker's chain of checks, its margins and
its optimal attack, shared by the audit of planned chains (:mod:`secenv.security`) and the
certifier of realized chains (:mod:`secenv.runtime`).

A :class:`Chain` is the sequence of verification disks a compromised robot must pass on time.
For one window ``w`` of it (checks ``w -> w+1``) and one forbidden polygon ``F``:

1. **stage 1** (:func:`region_margins`, closed form, batched): ``dist(F, D1) + dist(F, D2) -
   v_max (t2 - t1)``; ``> 0`` proves the window safe on its own;
2. **stage 2** (:func:`chain_program` with ``seg=None``, a small SOCP): the same detour with the
   whole chain's reachability coupled in; ``chain_margin <= CHAIN_TOL`` iff an undetected
   intrusion exists in continuous time;
3. **stage 3** (:func:`chain_program` with ``seg=(k, lam)``): an attack whose intrusion happens
   on a per-step straight move, every bound tightened by :data:`ROBUST`, checked independently
   (the route is re-checked by plain geometry before it is returned).

:func:`chain_attack` runs stages 2-3 for one window and polygon; :func:`best_attack` runs it for
every polygon stage 1 cannot clear and keeps the best (the one ranking rule: a per-step attack,
then any attack, then the smallest chain margin); :func:`window_status` names the outcome. The
security model these stages decide is explained in :mod:`secenv.security`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.ellipse import min_disk_distance_sum
from secenv.geometry.polygon import ConvexPolygon, halfspaces

if TYPE_CHECKING:
    import cvxpy as cp  # imported where the exact attack search runs (0.5 s)

Array = NDArray[np.float64]
#: A window's verdict: ``safe`` (stage 1 or 2 proves it), ``vulnerable`` (a per-step attack),
#: ``marginal`` (an attack in continuous time only) or ``not attackable``.
Status = Literal["safe", "vulnerable", "marginal", "not attackable"]

#: Chain margins at or below this (metres) count as reachable (solver accuracy is ~1e-8).
CHAIN_TOL = 1e-7
#: Every constraint of a realized per-step attack is tightened by this much (metres).
ROBUST = 1e-6


@dataclass(frozen=True)
class Attack:
    """An undetected route through a forbidden region, as a time-stamped polyline.

    The route runs from the compromise (or the first check after it) to the robot's last check,
    through every verification disk on time, and visits ``target`` (inside ``region``) at
    ``intrusion_time``. Between consecutive points the robot drives straight at constant speed,
    never faster than ``v_max``. ``realizable``: the intrusion happens at an integer step, so
    :meth:`steps` is a per-step path that really enters the region.
    """

    region: str
    target: Array
    intrusion_time: float
    times: Array
    points: Array
    realizable: bool

    def position(self, t: float | Array) -> Array:
        """Position on the route at time(s) ``t`` (in steps)."""
        t = np.asarray(t, dtype=np.float64)
        x = np.interp(t, self.times, self.points[:, 0])
        y = np.interp(t, self.times, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def steps(self) -> tuple[NDArray[np.int64], Array]:
        """Integer steps from the first to the last point and the positions at them."""
        ts = np.arange(math.ceil(self.times[0]), math.floor(self.times[-1]) + 1)
        return ts, self.position(ts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "region": self.region,
            "target": self.target.tolist(),
            "intrusion_time": self.intrusion_time,
            "times": self.times.tolist(),
            "points": self.points.tolist(),
            "realizable": self.realizable,
        }


def region_margins(
    regions: list[ConvexPolygon], c1: Array, r1: Array, c2: Array, r2: Array, budget: Array
) -> tuple[Array, NDArray[np.int64], Array]:
    """Stage 1 for a batch of windows against ``regions``: ``(margin, region_index, target)``.

    ``margin = min_{p in F} dist(p, D1) + dist(p, D2) - budget`` (metres of path, exact), the
    smallest over the regions, which region attains it (-1 without regions) and the minimizing
    point; ``margin = +inf`` without regions. ``margin > 0`` proves a window safe.
    """
    n = len(budget)
    best = np.full(n, np.inf)
    which = np.full(n, -1, dtype=np.int64)
    target = np.full((n, 2), np.nan)
    for k, poly in enumerate(regions):
        g, p = min_disk_distance_sum(poly.vertices, c1, r1, c2, r2)
        m = g - budget
        better = m < best
        best = np.where(better, m, best)
        which = np.where(better, k, which)
        target = np.where(better[:, None], p, target)
    return best, which, target


@dataclass(frozen=True)
class Chain:
    """The checks a compromised robot must pass, in time order: times (steps), disk centres
    and radii (accepted radii, :func:`secenv.plan.accepted`). The first check is where the
    attacker starts (the takeover point, radius 0, or the first check after it)."""

    times: NDArray[np.int64]
    centres: Array
    radii: Array


def chain_program(
    chain: Chain, w: int, poly: ConvexPolygon, step: float, seg: tuple[int, float] | None
) -> tuple[cp.Problem, cp.Variable, cp.Variable]:
    """Stage 2 (``seg=None``) or stage 3 (``seg=(k, lam)``) for window ``w`` and polygon ``F``.

    Stage 2 minimizes the detour through a point of ``F`` (variables: chain points ``y`` and the
    point ``p``). Stage 3 asks for the positions ``p[0], p[1]`` at steps ``k, k+1`` of the window
    such that the point at fraction ``lam`` of the step's segment lies in ``F``, every bound
    tightened by :data:`ROBUST`.
    """
    import cvxpy as cp

    m = len(chain.times)
    a, b = halfspaces(poly.vertices)
    y = cp.Variable((m, 2))
    shrink = 0.0 if seg is None else ROBUST

    def within(x: cp.Expression, bound: float) -> cp.Constraint:
        # a zero bound is an equality: conic solvers handle ``norm <= 0`` poorly
        return cp.norm(x) <= bound - shrink if bound - shrink > 0 else x == 0

    cons = [within(y[j] - chain.centres[j], float(chain.radii[j])) for j in range(m)]
    cons += [
        within(y[j + 1] - y[j], step * float(chain.times[j + 1] - chain.times[j]))
        for j in range(m - 1)
        if j != w
    ]
    t_w, t_n = float(chain.times[w]), float(chain.times[w + 1])
    if seg is None:
        p = cp.Variable(2)
        cons.append(a @ p <= b)
        detour = cp.norm(y[w] - p) + cp.norm(p - y[w + 1]) - step * (t_n - t_w)
        return cp.Problem(cp.Minimize(detour), cons), y, p
    k, lam = seg
    p = cp.Variable((2, 2))
    cons.append(a @ ((1 - lam) * p[0] + lam * p[1]) <= b - shrink)
    cons.append(within(p[0] - y[w], step * (k - t_w)))
    cons.append(within(p[1] - p[0], step))
    cons.append(within(y[w + 1] - p[1], step * (t_n - k - 1)))
    return cp.Problem(cp.Minimize(0), cons), y, p


def _solve(prob: cp.Problem) -> bool:
    """Solve with Clarabel; inaccurate solutions are accepted here and verified by the caller."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "solution may be inaccurate"
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return False
    return prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _route(
    chain: Chain, w: int, y: Array, times_in: list[float], pts_in: Array
) -> tuple[Array, Array]:
    """The chain's points with extra points inserted inside window ``w``."""
    times = np.concatenate([chain.times[: w + 1], times_in, chain.times[w + 1 :]]).astype(float)
    points = np.concatenate([y[: w + 1], pts_in, y[w + 1 :]])
    return times, points


def _route_ok(
    chain: Chain, times: Array, points: Array, poly: ConvexPolygon, step: float, target: Array
) -> bool:
    """Independent check of a realized route: disks on time, speed limit, target in ``F``."""
    at = np.stack([np.interp(chain.times, times, points[:, i]) for i in (0, 1)], axis=1)
    in_disks = np.all(np.linalg.norm(at - chain.centres, axis=1) <= chain.radii + 1e-9)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    fast = np.all(seg <= step * np.diff(times) + 1e-9)
    return bool(in_disks and fast and poly.contains(target, tol=0.0))


#: Fractions of a step tried for an intrusion between two steps (stage 3): sixteenths, coarse
#: to fine. A region thinner than 1/16 of a step, crossed mid-step, can stay "marginal".
_LAMBDAS = tuple(i / n for n in (2, 4, 8, 16) for i in range(1, n, 2))


def chain_attack(
    chain: Chain, w: int, poly: ConvexPolygon, step: float
) -> tuple[float, Attack | None]:
    """Stages 2 and 3 for one window ``w`` of a chain and one polygon."""
    prob, y, p = chain_program(chain, w, poly, step, None)
    if not _solve(prob):  # no consistent route at all (the plan itself is not followable)
        return math.inf, None
    chain_margin = float(prob.value)
    if chain_margin > CHAIN_TOL:
        return chain_margin, None
    y_c, p_c = np.array(y.value), np.array(p.value)
    t_w, t_n = int(chain.times[w]), int(chain.times[w + 1])
    tau = t_w + float(np.linalg.norm(p_c - y_c[w])) / step
    # steps k (segment k -> k+1) nearest the continuous intrusion time first
    ks = sorted(range(t_w, t_n), key=lambda k: abs(k + 0.5 - tau))
    frac = tau - math.floor(tau)
    tries = [(k, 0.0) for k in ks] + [(k, 1.0) for k in ks[:1]]
    tries += [(k, lam) for k in ks[:2] for lam in (frac, *_LAMBDAS) if 0.0 < lam < 1.0]
    for k, lam in tries:
        prob_k, y_k, p_k = chain_program(chain, w, poly, step, (k, lam))
        if not _solve(prob_k):
            continue
        yk, pk = np.array(y_k.value), np.array(p_k.value)
        target = (1 - lam) * pk[0] + lam * pk[1]
        times, points = _route(chain, w, yk, [float(k), float(k + 1)], pk)
        if _route_ok(chain, times, points, poly, step, target):
            return chain_margin, Attack(poly.name, target, k + lam, times, points, True)
    # continuous-time attack only: no per-step route found that enters F
    t_p = min(max(tau, float(t_w)), float(t_n))
    times, points = _route(chain, w, y_c, [t_p], p_c[None])
    return chain_margin, Attack(poly.name, p_c, t_p, times, points, False)


def rank(attack: Attack | None) -> int:
    """The order of :func:`best_attack`: no attack 0, a continuous-time attack 1, a per-step
    (replayable) attack 2."""
    return 0 if attack is None else (2 if attack.realizable else 1)


def best_attack(
    chain: Chain,
    w: int,
    regions: Sequence[ConvexPolygon],
    margins: Sequence[float] | Array,
    step: float,
) -> tuple[float, Attack | None, str | None]:
    """Stages 2-3 for window ``w`` of ``chain`` against every region whose stage-1 margin
    (``margins``, one per region) cannot prove the window safe (``<= 0``), and the best result:
    ``(chain_margin, attack, region)``.

    The one ranking of attacks: prefer a per-step attack, then any attack, then the smallest
    chain margin. ``region``: the region of the attack, or of the smallest chain margin when
    there is none (``None``: no region was tried, or none had a consistent route;
    ``chain_margin`` is then ``inf``).
    """
    best: tuple[float, Attack | None, str | None] = (math.inf, None, None)
    for poly, m in zip(regions, margins, strict=True):
        if m > 0.0:
            continue
        cm, att = chain_attack(chain, w, poly, step)
        if (rank(att), -cm) > (rank(best[1]), -best[0]):
            best = (cm, att, poly.name)
    return best


def window_status(attack: Attack | None) -> Status:
    """The status of an attackable window whose best attack (:func:`best_attack`) is ``attack``."""
    return "safe" if attack is None else ("vulnerable" if attack.realizable else "marginal")
