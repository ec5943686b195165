"""Brute-force attack search on a grid: the independent reference for run-time security tests.

Written from the monitor's rules alone (what the environment checks), not from
:mod:`secenv.runtime`: a compromised robot that holds one velocity per step moves between grid
points at most ``v_max dt`` apart; it must be inside every check's disk at the check's step; it
wins when it stands on a grid point strictly inside a forbidden polygon at some step and can
still pass every later check. Forward reachable sets and backward "can still pass" sets are
propagated by exact Euclidean distance transforms, so every attack found is a real per-step path
(an inner approximation: an attack needing sub-grid precision can be missed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from secenv.plan import Plan, accepted


@dataclass(frozen=True)
class Deviation:
    """A deviation as the monitor applies it (an independent copy of the rule)."""

    robot: str
    depart: int
    regroup: int
    verifier: str


@dataclass(frozen=True)
class EscortLeg:
    """``robot`` away on an escort pair from ``depart`` to ``regroup``, its honest partner on
    ``partner_track`` (positions at ``depart..regroup``): the monitor checks the robot within
    ``d_max`` of the partner at every one of those steps (an independent copy of the rule)."""

    robot: str
    depart: int
    regroup: int
    partner_track: np.ndarray


def monitor_checks(
    plan: Plan,
    robot: str,
    deviations: Sequence[Deviation],
    escorts: Sequence[EscortLeg] = (),
) -> list[tuple[int, np.ndarray, float]]:
    """``(t, centre, radius)`` of every check the monitor makes of ``robot``: its planned
    events except those strictly inside a deviation or escort, each deviation's departure and
    regroup checks (within ``d_max`` of the verifier, honest, so at its planned position), and
    each escort's check at every step from its departure to its regroup (within ``d_max`` of
    the partner on its track). Radii are the accepted ones (:func:`secenv.plan.accepted`), as
    the monitor checks them."""
    sc = plan.scenario
    away = [(d.depart, d.regroup) for d in (*deviations, *escorts) if d.robot == robot]
    out = []
    for e in plan.robot(robot).events:
        if any(t0 < e.t < t1 for t0, t1 in away):
            continue
        c, r = plan.disk(robot, e)
        out.append((e.t, np.asarray(c, dtype=float), accepted(float(r))))
    for d in deviations:
        if d.robot == robot:
            pv = plan.positions(d.verifier)
            out.append((d.depart, pv[d.depart], accepted(sc.d_max)))
            out.append((d.regroup, pv[d.regroup], accepted(sc.d_max)))
    for g in escorts:
        if g.robot == robot:
            for k, c in enumerate(np.asarray(g.partner_track, dtype=float)):
                out.append((g.depart + k, c, accepted(sc.d_max)))
    return sorted(out, key=lambda c: c[0])


def grid_attack(
    plan: Plan,
    robot: str,
    deviations: Sequence[Deviation] = (),
    h: float = 0.08,
    escorts: Sequence[EscortLeg] = (),
) -> tuple[int, np.ndarray] | None:
    """A step and grid point inside a forbidden region the compromised ``robot`` can visit
    without failing a check, or ``None``. Honest until ``attacker.from_time`` (on its route
    then); taken over while away on a deviation or escort, it is known to have left its route
    at the departure step."""
    sc = plan.scenario
    if not sc.attackable(robot):
        return None
    L = sc.step_length
    t_c = sc.attacker.from_time
    anchor_t = t_c
    for d in (*deviations, *escorts):
        if d.robot == robot and d.depart < t_c < d.regroup:
            anchor_t = d.depart
    anchor = plan.positions(robot)[anchor_t]
    (x0, y0), (x1, y1) = sc.bounds
    xs = np.arange(x0, x1 + 1e-9, h)
    ys = np.arange(y0, y1 + 1e-9, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    checks = [c for c in monitor_checks(plan, robot, deviations, escorts) if c[0] > anchor_t]
    if not checks:
        return None
    t_end = checks[-1][0]
    ok_at = {}
    for t, c, r in checks:
        inside = (np.linalg.norm(pts - c, axis=1) <= r).reshape(gx.shape)
        ok_at[t] = ok_at.get(t, np.ones(gx.shape, dtype=bool)) & inside
    region = np.zeros(gx.shape, dtype=bool)
    for poly in sc.forbidden_polygons():
        region |= poly.contains(pts, tol=-1e-9).reshape(gx.shape)
    if not region.any():
        return None

    def grow(mask: np.ndarray) -> np.ndarray:
        if not mask.any():
            return mask
        return distance_transform_edt(~mask, sampling=h) <= L * (1 + 1e-12)

    fwd = {anchor_t + 1: (np.linalg.norm(pts - anchor, axis=1) <= L).reshape(gx.shape)}
    for t in range(anchor_t + 1, t_end + 1):
        if t > anchor_t + 1:
            fwd[t] = grow(fwd[t - 1])
        if t in ok_at:
            fwd[t] = fwd[t] & ok_at[t]
    back = {t_end: ok_at[t_end].copy()}
    for t in range(t_end - 1, anchor_t, -1):
        back[t] = grow(back[t + 1])
        if t in ok_at:
            back[t] &= ok_at[t]
    for t in range(anchor_t + 1, t_end + 1):
        hit = fwd[t] & back[t] & region
        if hit.any():
            k = np.flatnonzero(hit.ravel())[0]
            return t, pts[k]
    return None
