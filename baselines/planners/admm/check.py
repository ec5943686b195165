"""Independent check of a plan's constraints (no use of the solver's constraint maps).

Every entry of :func:`violations` is the largest violation, in metres, of one constraint type
(0 when it holds): speeds against ``v_max dt``; waypoints and segments against obstacles and
forbidden regions (segments sampled densely, penetration depth by signed distance);
co-observation distances against ``d_max``; waypoint and camera visits against their radius
(segments sampled densely); reachability from the security audit (``-margin`` of the worst
window, by the audit's exact stage-1 margin: ``min over the region of dist(p, D1) + dist(p, D2)``
minus the window's budget, with the verification disks ``D1, D2`` of the plan's events).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.polygon import segment_hits
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.security import window_margins

Array = NDArray[np.float64]

_SAMPLES = 64


def _segments(X: Array) -> Array:
    """Points sampled along every segment, ``(P, T, S, 2)``."""
    lam = np.linspace(0.0, 1.0, _SAMPLES)[:, None]
    a, b = X[:, :-1, None, :], X[:, 1:, None, :]
    return a + lam * (b - a)


def violations(
    scenario: Scenario,
    X: Array,
    coobservations: Iterable[Mapping[str, Any]] | None = None,
    secured: bool = True,
) -> dict[str, float]:
    """Largest violation per constraint type of trajectories ``X (P, T+1, 2)``."""
    X = np.asarray(X, dtype=np.float64)
    out: dict[str, float] = {}
    step = np.linalg.norm(np.diff(X, axis=1), axis=-1)
    out["velocity"] = float(max(0.0, (step - scenario.step_length).max(initial=0.0)))
    starts = np.array([t.start for t in scenario.teams])
    goals = np.array([t.goal for t in scenario.teams])
    out["start_goal"] = float(max(np.abs(X[:, 0] - starts).max(), np.abs(X[:, -1] - goals).max()))
    pts = _segments(X)
    region = 0.0
    for poly in scenario.obstacle_polygons() + scenario.forbidden_polygons():
        depth = float(poly.depth(pts.reshape(-1, 2)).max(initial=0.0))
        hit, _ = segment_hits(poly, X[:, :-1].reshape(-1, 2), X[:, 1:].reshape(-1, 2))
        region = max(region, depth, 1e-12 if hit.any() else 0.0)
    out["region"] = region
    items = (
        [{"teams": c.teams, "t": c.t} for c in scenario.schedule]
        if coobservations is None
        else list(coobservations)
    )
    co = 0.0
    for c in items:
        a, b = c["teams"]
        d = np.linalg.norm(X[a - 1, c["t"]] - X[b - 1, c["t"]])
        co = max(co, d - scenario.d_max)
    out["coobservation"] = max(co, 0.0)
    wp = 0.0
    visits = [(w.team, w.position, w.window[0], w.window[1], w.radius) for w in scenario.waypoints]
    for cam in scenario.cameras:
        visits += [(team, cam.position, t, t, cam.range) for team in cam.teams for t in cam.times]
    for team, point, t1, t2, radius in visits:
        wp = max(wp, _distance_to_path(X[team - 1, t1 : max(t2, t1 + 1) + 1], point) - radius)
    out["waypoint"] = max(wp, 0.0)
    if secured:
        out["reachability"] = reachability_violation(scenario, X, items)
    return out


def reachability_violation(
    scenario: Scenario, X: Array, coobservations: list[Mapping[str, Any]]
) -> float:
    """How far (metres) the worst window of trajectories ``X`` with these co-observations is
    from safe by the audit's stage-1 margin (0 when every window is safe)."""
    margins = reach_margins(Plan.from_simple(scenario, X, coobservations))
    return float(max(0.0, -margins.min(initial=np.inf)))


def _distance_to_path(points: Array, target: Any) -> float:
    """Exact distance from ``target`` to the polyline through ``points`` (one point allowed)."""
    p = np.asarray(target, dtype=np.float64)
    if len(points) == 1:
        return float(np.linalg.norm(points[0] - p))
    a, e = points[:-1], np.diff(points, axis=0)
    ee = np.einsum("ij,ij->i", e, e)
    lam = np.clip(np.einsum("ij,ij->i", p - a, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
    return float(np.linalg.norm(a + lam[:, None] * e - p, axis=1).min())


def reach_margins(plan: Plan) -> Array:
    """Stage-1 audit margin of every window of every robot (negative: vulnerable)."""
    c1, r1, c2, r2, budget = [], [], [], [], []
    for r in plan.robots:
        for e1, e2 in zip(r.events[:-1], r.events[1:], strict=True):
            (a, ra), (b, rb) = plan.disk(r.id, e1), plan.disk(r.id, e2)
            c1.append(a)
            c2.append(b)
            r1.append(ra)
            r2.append(rb)
            budget.append(plan.scenario.step_length * (e2.t - e1.t))
    if not budget:
        return np.zeros(0)
    m, _, _ = window_margins(
        plan, np.array(c1), np.array(r1), np.array(c2), np.array(r2), np.array(budget)
    )
    return m
