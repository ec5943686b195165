"""The attacker's chain filter: polygon operations, feasible sets against brute force, and an
attacker driving at random that is never caught in free space."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.attackers.chain_filter import ChainFilter, clip, disk_polygon, minkowski_disk
from baselines.attackers.check_filter import CheckFilter
from secenv.env import BatchedEnv
from secenv.geometry import contains
from secenv.plan import Plan, load_plan
from tests.conftest import ROOT
from tests.strategies import convex_polygons


def _dist_to_poly(v: np.ndarray, pts: np.ndarray) -> np.ndarray:
    from secenv.geometry.polygon import closest_point

    return np.linalg.norm(pts - closest_point(v, pts), axis=1)


@settings(max_examples=40, deadline=None)
@given(convex_polygons(), st.floats(0.05, 2.0))
def test_minkowski_sum_with_a_disk_is_an_inner_approximation(poly, r):
    grown = minkowski_disk(poly, r)
    rng = np.random.default_rng(0)
    lo, hi = grown.min(axis=0), grown.max(axis=0)
    pts = rng.uniform(lo - 0.1, hi + 0.1, (4000, 2))
    inside = contains(grown, pts)
    d = _dist_to_poly(poly, pts)
    assert np.all(d[inside] <= r + 1e-9)  # inside the true sum
    assert np.all(inside[d <= r * np.cos(np.pi / 48) - 1e-9])  # and close to it


@settings(max_examples=40, deadline=None)
@given(convex_polygons(), convex_polygons())
def test_clip_is_the_intersection(a, b):
    out = clip(a, b)
    rng = np.random.default_rng(1)
    lo = np.minimum(a.min(axis=0), b.min(axis=0))
    hi = np.maximum(a.max(axis=0), b.max(axis=0))
    pts = rng.uniform(lo, hi, (4000, 2))
    both = contains(a, pts, tol=-1e-9) & contains(b, pts, tol=-1e-9)
    if out is None:
        assert not both.any()
        return
    got = contains(out, pts)
    assert np.all(got[both])
    assert np.all((contains(a, pts, tol=1e-9) & contains(b, pts, tol=1e-9))[got])


def _free_space(plan: Plan) -> Plan:
    d = plan.to_dict()
    d["scenario"]["obstacles"] = []
    d["scenario"]["name"] += "_free"
    return Plan.from_dict(d)


def test_feasible_sets_against_brute_force():
    """A point of a check's polygon can pass every later check (grid search from it), and a
    point the grid search shows feasible with room to spare lies in the polygon."""
    from scipy.ndimage import distance_transform_edt

    plan = _free_space(load_plan(ROOT / "configs/plans/thesis_4_5_1_admm_unsecured.json"))
    f = ChainFilter(plan)
    sc = plan.scenario
    L, h = sc.step_length, 0.04
    (x0, y0), (x1, y1) = sc.bounds
    gx, gy = np.meshgrid(np.arange(x0, x1 + 1e-9, h), np.arange(y0, y1 + 1e-9, h), indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    for i, r in enumerate(plan.robots):
        times = list(f.times[i])
        disks = {t: [plan.disk(r.id, e) for e in r.events if e.t == t] for t in times}
        feasible = None  # grid points feasible at check k, backwards
        for k in range(len(times) - 1, 0, -1):
            here = np.ones(len(pts), dtype=bool)
            for c, rad in disks[times[k]]:
                here &= np.linalg.norm(pts - c, axis=1) <= rad
            if feasible is not None:
                reach = L * (times[k + 1] - times[k])
                mask = feasible.reshape(gx.shape)
                grown = distance_transform_edt(~mask, sampling=h) <= reach + 1e-9
                here &= grown.ravel()
            feasible = here
            poly = f.sets[i][k]
            inside = np.zeros(len(pts), dtype=bool) if poly is None else contains(poly, pts)
            # sound: points of the polygon pass every later check (exact, on a sample)
            assert _feasible_exact(plan, i, k, f, pts[inside]).all()
            # tight: grid-feasible points (a real per-step path exists) a few cells inside
            # the grid's feasible set are in the polygon
            assert np.all(inside[_interior(feasible, gx.shape, 3)])


def _interior(mask: np.ndarray, shape: tuple[int, int], cells: int) -> np.ndarray:
    from scipy.ndimage import binary_erosion

    return binary_erosion(mask.reshape(shape), iterations=cells).ravel()


def _feasible_exact(plan: Plan, i: int, k: int, f: ChainFilter, pts: np.ndarray) -> np.ndarray:
    """Whether each point at check k can pass every later check: the audit's chain program
    (an SOCP) from that point, checked on a sample of the points."""
    import cvxpy as cp

    r = plan.robots[i]
    times = list(f.times[i])
    later = [(t, plan.disk(r.id, e)) for t in times[k + 1 :] for e in r.events if e.t == t]
    out = np.ones(len(pts), dtype=bool)
    rng = np.random.default_rng(k)
    for j in rng.permutation(len(pts))[:5]:
        y = cp.Variable((len(later), 2))
        cons, prev, tp = [], pts[j], times[k]
        for m, (t, (c, rad)) in enumerate(later):
            cons.append(cp.norm(y[m] - c) <= rad)
            cons.append(cp.norm(y[m] - prev) <= plan.scenario.step_length * (t - tp))
            prev, tp = y[m], t
        prob = cp.Problem(cp.Minimize(0), cons)
        prob.solve(solver=cp.CLARABEL)
        out[j] = prob.status in ("optimal", "optimal_inaccurate")
    return out


def test_random_attacker_through_the_chain_filter_is_never_caught_in_free_space():
    plan = _free_space(load_plan(ROOT / "configs/plans/thesis_4_5_1_admm_unsecured.json"))
    n = 400
    caught = {}
    for name, filt in (("chain", ChainFilter(plan)), ("next", CheckFilter(plan))):
        env = BatchedEnv(plan=plan, batch_size=n)
        out = env.reset(list(range(n)))
        rng = np.random.default_rng(0)
        alarmed = np.zeros(n, dtype=bool)
        while not out.done.all():
            act = np.concatenate([rng.uniform(-1, 1, (n, 2)), np.ones((n, 1))], axis=1)
            out = env.step(None, filt(out.attacker_obs, act))
            for a in out.alarms:
                alarmed[a.batch] = True
        caught[name] = alarmed.mean()
    assert caught["chain"] == 0.0
    assert caught["next"] > 0.1  # the next-check filter alone lets later checks fail


def test_disk_polygon_is_inscribed():
    v = disk_polygon(np.array([1.0, 2.0]), 0.5)
    assert np.allclose(np.linalg.norm(v - [1.0, 2.0], axis=1), 0.5)
