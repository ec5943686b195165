"""The rejoin-the-plan deadline barrier (:mod:`secenv.control.cbf`): from any state of ``W_t``
the filtered step stays obstacle-free and lands in ``W_{t+1}``, for every nominal command, on
generated obstacle layouts and plan-like anchor chains.

Membership in ``W_t`` and the segment tests are computed here independently of the kernel
(separating axes, not Liang-Barsky clipping).
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from secenv.control.cbf import certify_rejoin
from secenv.geometry import ConvexPolygon
from tests.reference.cbf import rejoin_cvxpy
from tests.strategies import convex_polygons

STEP = 0.5
TOL = 1e-7  # metres: budget slack of the membership test (the kernel's QP tolerance is 1e-9 L)


def separated(poly: np.ndarray, p: np.ndarray, q: np.ndarray) -> bool:
    """Does the closed segment ``[p, q]`` miss the closed convex polygon? Separating axis
    theorem: the polygon's edge normals and the segment's normal are the candidate axes."""
    axes = [np.array([e[1], -e[0]]) for e in np.roll(poly, -1, axis=0) - poly]
    d = q - p
    if d @ d > 0:
        axes.append(np.array([d[1], -d[0]]))
    for a in axes:
        proj = poly @ a
        s0, s1 = sorted((p @ a, q @ a))
        scale = 1e-12 * (1.0 + np.abs(proj).max() + abs(s0) + abs(s1))
        if s1 < proj.min() - scale or s0 > proj.max() + scale:
            return True
    return False


def clear(polys: list[np.ndarray], p: np.ndarray, q: np.ndarray) -> bool:
    return all(separated(v, p, q) for v in polys)


def in_w(x: np.ndarray, t: int, chain: np.ndarray, polys: list[np.ndarray]) -> bool:
    """``x`` in ``W_t`` for the deadline at the chain's end ``K`` (every anchor valid: the chain's
    segments are clear); at ``t = K`` the robot must be on ``a_K``."""
    k_end = len(chain) - 1
    if t == k_end:
        return bool(np.linalg.norm(x - chain[-1]) <= TOL)
    return any(
        np.linalg.norm(x - chain[s]) <= STEP * (s - t) + TOL and clear(polys, x, chain[s])
        for s in range(t + 1, k_end + 1)
    )


def place(rng: np.random.Generator, shapes: list, k_end: int, hidden: bool):
    """A plan-like chain (steps <= L), the shapes as obstacles placed near it and clear of its
    segments, and a random state of ``W_t`` (``hidden``: with the deadline point out of sight
    where one is found); ``None`` when no obstacle or state was placed."""
    heading = rng.uniform(0, 2 * np.pi)
    chain = [np.zeros(2)]
    for _ in range(k_end):  # a wandering walk of steps up to L
        heading += rng.normal(0, 0.6)
        r = STEP * rng.uniform(0.2, 1.0)
        chain.append(chain[-1] + r * np.array([np.cos(heading), np.sin(heading)]))
    chain = np.array(chain)
    polys = []
    for v in shapes:  # scaled to 0.3-2.5 m, next to a chain point, clear of every segment
        v = (v - v.mean(axis=0)) * rng.uniform(0.3, 2.5) / np.ptp(v, axis=0).max()
        for _ in range(20):
            cand = v + chain[rng.integers(len(chain))] + rng.normal(0, 1.0, 2)
            if all(separated(cand, chain[k], chain[k + 1]) for k in range(k_end)):
                polys.append(cand)
                break
    if not polys:
        return None
    t = int(rng.integers(0, k_end))
    for k in range(300):  # a state seeing some anchor s within L (s - t)
        s = int(rng.integers(t + 1, k_end + 1))
        ang, r = rng.uniform(0, 2 * np.pi), STEP * (s - t) * np.sqrt(rng.uniform())
        x = chain[s] + r * np.array([np.cos(ang), np.sin(ang)])
        if clear(polys, x, chain[s]) and (not hidden or k >= 200 or not clear(polys, x, chain[-1])):
            return polys, chain, t, x
    return None


@st.composite
def worlds(draw: st.DrawFn):
    """:func:`place` on drawn convex polygons."""
    shapes = draw(st.lists(convex_polygons(), min_size=1, max_size=4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    placed = place(rng, shapes, draw(st.integers(2, 16)), draw(st.booleans()))
    assume(placed is not None)
    return (*placed, rng)


def filtered_step(polys, chain, t, x, u_nom, bounds=None):
    k_end = len(chain) - 1
    next_event = np.where(np.arange(k_end + 1) < k_end, k_end, -1)[:, None]
    u, info = certify_rejoin(
        x[None, None],
        np.asarray(u_nom, dtype=np.float64)[None, None],
        np.array([t]),
        None,
        next_event,
        chain[None],
        np.full((1, k_end + 1), -1),
        STEP,
        [ConvexPolygon(f"o{i}", v) for i, v in enumerate(polys)],
        bounds,
    )
    return u[0, 0], info


def nominal_commands(rng: np.random.Generator, x: np.ndarray, chain, polys) -> list:
    """Random, zero, 16 full-speed headings, and the white-box ones: at each obstacle's
    vertices and centre, away from the deadline target."""
    out = [np.zeros(2), *rng.uniform(-3, 3, (4, 2))]
    out += [np.array([np.cos(a), np.sin(a)]) for a in np.linspace(0, 2 * np.pi, 16, False)]
    for v in polys:
        out += [p - x for p in (*v, v.mean(axis=0))]
    out.append(x - chain[-1])
    return out


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(worlds())
def test_every_nominal_command_keeps_the_deadline_and_the_step_clear(world):
    polys, chain, t, x, rng = world
    assert in_w(x, t, chain, polys)
    event("deadline point out of sight" if not clear(polys, x, chain[-1]) else "in sight")
    for u_nom in nominal_commands(rng, x, chain, polys):
        u, info = filtered_step(polys, chain, t, x, u_nom)
        event(f"stage {info.stage[0, 0]}")
        assert not info.infeasible.any() and info.stage[0, 0] in (0, 1)
        assert np.linalg.norm(u) <= 1 + 1e-9
        nxt = x + STEP * u
        assert clear(polys, x, nxt), "the step meets an obstacle"
        assert in_w(nxt, t + 1, chain, polys), "the next position left W_{t+1}"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(worlds(), st.booleans())
def test_arbitrary_commands_to_the_deadline_meet_it(world, walls):
    """Whole runs from a state of ``W_t`` to the deadline under random and white-box commands
    (and workspace walls around the chain): every step clear, every state in ``W``, the robot on
    its planned point at the deadline."""
    polys, chain, t, x, rng = world
    bounds = None
    if walls:
        pts = np.vstack([chain, x])
        bounds = np.array([pts.min(axis=0) - 0.2, pts.max(axis=0) + 0.2])
    k_end = len(chain) - 1
    for k in range(t, k_end):
        cands = nominal_commands(rng, x, chain, polys)
        u, info = filtered_step(polys, chain, k, x, cands[int(rng.integers(len(cands)))], bounds)
        assert not info.infeasible.any()
        nxt = x + STEP * u
        if bounds is not None:
            assert np.all(nxt >= bounds[0] - 1e-9) and np.all(nxt <= bounds[1] + 1e-9)
        assert clear(polys, x, nxt)
        x = nxt
        assert in_w(x, k + 1, chain, polys)
    assert np.linalg.norm(x - chain[-1]) <= 1e-6


def test_outside_w_is_the_flagged_fallback():
    """A robot that cannot reach any anchor in time gets the fallback (stage 2, flagged)."""
    wall = np.array([[1.0, -2.0], [1.5, -2.0], [1.5, 2.0], [1.0, 2.0]])
    chain = np.array([[2.0, 0.0], [2.2, 0.0], [2.4, 0.0]])
    u, info = filtered_step([wall], chain, 0, np.array([0.0, 0.0]), np.array([1.0, 0.0]))
    assert info.infeasible[0, 0] and info.stage[0, 0] == 2
    assert clear([wall], np.zeros(2), STEP * u)


def test_free_space_equals_the_euclidean_filter():
    """With no obstacle in sight the anchor is ``x_ref(t_m)`` and the command is the Euclidean
    filter's (the closed-form lens)."""
    from secenv.control.cbf import certify_commands

    rng = np.random.default_rng(3)
    far = np.array([[40.0, 40.0], [41.0, 40.0], [41.0, 41.0]])
    for _ in range(200):
        k_end = int(rng.integers(2, 10))
        ang, r = rng.uniform(0, 2 * np.pi, k_end), STEP * rng.uniform(0, 1, k_end)
        steps = np.c_[r * np.cos(ang), r * np.sin(ang)]  # a plan within the speed limit
        chain = np.cumsum(np.vstack([rng.uniform(-3, 3, 2), steps]), axis=0)
        t = int(rng.integers(0, k_end))
        x = chain[-1] + rng.normal(size=2) * STEP * (k_end - t) * 0.7
        u_nom = rng.uniform(-2, 2, 2)
        u, info = filtered_step([far], chain, t, x, u_nom)
        ref, ref_info = certify_commands(
            x[None],
            u_nom[None],
            chain[-1][None],
            np.array([STEP * (k_end - t - 1)]),
            np.array([True]),
            STEP,
            [ConvexPolygon("o", far)],
        )
        assert info.infeasible[0, 0] == ref_info.infeasible[0]  # the same W_t in free space
        np.testing.assert_allclose(u, ref[0], rtol=0, atol=1e-12)


def test_stages_0_and_1_equal_their_qps_through_cvxpy():
    """The kernel's anchor, stage and command against :func:`rejoin_cvxpy` (the same
    constraints written directly, solved by cvxpy), with walls, on random layouts."""
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(7)
    seen = {0: 0, 1: 0}
    for _ in range(70):
        shapes = []
        for _ in range(int(rng.integers(1, 4))):
            pts = rng.uniform(-1, 1, (8, 2))
            shapes.append(pts[ConvexHull(pts).vertices])
        placed = place(rng, shapes, int(rng.integers(2, 12)), bool(rng.integers(2)))
        if placed is None:
            continue
        polys, chain, t, x = placed
        pts = np.vstack([chain, x])
        bounds = np.array([pts.min(axis=0) - 0.3, pts.max(axis=0) + 0.3])
        obstacles = [ConvexPolygon(f"o{i}", v) for i, v in enumerate(polys)]
        for u_nom in nominal_commands(rng, x, chain, polys)[4:10]:
            u, info = filtered_step(polys, chain, t, x, u_nom, bounds)
            ref = rejoin_cvxpy(x, u_nom, t, chain, obstacles, STEP, bounds)
            stage = int(info.stage[0, 0])
            assert ref["anchor"] >= 0 and stage == ref["stage"]
            if ref["u"] is None:  # the QP has a solution (the straight step): cvxpy must find it
                raise AssertionError("the reference found no solution")
            centre, radius, a, b, sol = ref[f"qp{stage}"]
            u0 = u_nom / max(1.0, np.linalg.norm(u_nom))
            # the kernel's command satisfies the reference's constraints and is as close to u0
            assert np.linalg.norm(u) <= 1 + 1e-8
            assert np.linalg.norm(u - centre) <= radius + 1e-8
            assert not len(a) or np.all(a @ u <= b + 1e-8)
            assert abs(np.linalg.norm(u - u0) - np.linalg.norm(sol - u0)) <= 1e-6
            seen[stage] += 1
    assert seen[0] > 100 and seen[1] > 10, seen


def test_shipped_plans_have_clear_planned_segments():
    """``last_blocked`` against the planned segments tested one by one: no shipped plan has a
    segment that meets an obstacle, so every anchor of theirs is valid."""
    from secenv.plan import load_plan
    from secenv.sim.compiled import compile_plan
    from tests.conftest import ROOT

    for path in sorted((ROOT / "configs" / "plans").glob("*")):
        c = compile_plan(load_plan(path))
        ref = c.reference
        for i in range(c.n_robots):
            blocked = [
                any(o.segment_hits(ref[i, k][None], ref[i, k + 1][None])[0][0] for o in c.obstacles)
                for k in range(c.horizon)
            ]
            want = np.maximum.accumulate(np.where([*blocked, False], np.arange(c.horizon + 1), -1))
            np.testing.assert_array_equal(c.last_blocked[i], want)
        assert np.all(c.last_blocked == -1), path.name
