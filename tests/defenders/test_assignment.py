"""Distributed task assignment (Sec. 6.4) against the centralized LP and Props. 5-6."""

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from secenv.defenders.assignment import (
    assign,
    assign_centralized,
    laplacian_round,
    laplacian_round_messages,
    local_update,
    project_simplex,
    square_problem,
)


def random_instance(rng, A=None, K=None):
    A = int(rng.integers(2, 11)) if A is None else A
    K = int(rng.integers(0, 11)) if K is None else K
    while True:
        adj = np.triu(rng.random((A, A)) < 0.4, 1)
        adj = adj | adj.T
        try:
            return square_problem(
                rng.uniform(0, 8, (A, 2)), rng.uniform(0, 8, 2), rng.uniform(0, 8, (K, 2)), adj
            )
        except ValueError:  # disconnected draw
            continue


def test_distributed_equals_centralized_lp_on_random_instances():
    rng = np.random.default_rng(1)
    n, good, iters = 120, 0, []
    for _ in range(n):
        pr = random_instance(rng)
        res = assign(pr)
        ref, _ = assign_centralized(pr)
        good += abs(res.objective - ref) <= 1e-7 * max(1.0, abs(ref))
        iters.append(res.iterations)
    assert good >= 0.99 * n, (good, n)
    assert np.median(iters) < 500


def test_prop5_secondary_tasks_only_after_every_real_task():
    rng = np.random.default_rng(2)
    for _ in range(30):
        pr = random_instance(rng, A=int(rng.integers(3, 9)), K=int(rng.integers(0, 2)))
        names = assign(pr).names(pr)
        if "P'" in names:
            assert "P" in names and all(f"O{m}" in names for m in range(1, pr.n_online + 1))


def test_prop6_trajectory_task_never_goes_to_a_shadow_agent():
    rng = np.random.default_rng(3)
    for _ in range(30):
        pr = random_instance(rng, A=int(rng.integers(2, 5)), K=int(rng.integers(4, 10)))
        res = assign(pr)
        assert "P" in res.names(pr)  # a real agent holds P
        _, ref = assign_centralized(pr)
        assert ref[pr.n_real :, 0].max() < 1e-9  # the LP optimum agrees (Prop. 6)
        assert len(res.abandoned) == pr.n - pr.n_real  # every shadow abandons one online task


def test_agents_compute_from_their_own_and_their_neighbours_data_only():
    rng = np.random.default_rng(4)
    pr = random_instance(rng, A=7, K=6)
    n = pr.n
    z, y, u = rng.random((n, n)), rng.random((n, n)), rng.random((n, n))
    step = 0.1
    base = laplacian_round(z, y, pr.adjacency, step)
    np.testing.assert_allclose(base, laplacian_round_messages(z, y, pr.adjacency, step))
    for i in range(n):
        others = ~pr.adjacency[i]
        others[i] = False
        z2, y2 = z.copy(), y.copy()
        z2[others] += rng.random((others.sum(), n))  # non-neighbours change their data
        y2[others] -= 1.0
        np.testing.assert_array_equal(laplacian_round(z2, y2, pr.adjacency, step)[i], base[i])
        u2 = u.copy()
        u2[np.arange(n) != i] += 5.0  # the local QP ignores everybody else
        np.testing.assert_array_equal(
            local_update(z, u2, pr.W, 1.0)[i], local_update(z, u, pr.W, 1.0)[i]
        )


def test_laplacian_rounds_keep_column_sums_and_converge_to_the_projection():
    rng = np.random.default_rng(5)
    pr = random_instance(rng, A=6, K=5)
    n = pr.n
    z = np.full((n, n), 1.0 / n)
    y = rng.random((n, n))
    for _ in range(3000):
        z = laplacian_round(z, y, pr.adjacency, 0.1)
    np.testing.assert_allclose(z.sum(axis=0), 1.0, atol=1e-12)  # Lemma 4
    proj = y + (1.0 - y.sum(axis=0)) / n  # projection onto {1^T z_j = 1}
    np.testing.assert_allclose(z, proj, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=1, max_size=8))
@example([0.0, 2.0, 0.0, 2.9999999999999996])
@example([0.0, 2.5, 2.3125, 2.3125, -2.0, -2.0, -3.0])
def test_simplex_projection_matches_cvxpy(v):
    """Against two references: bisection on the KKT threshold (``x = max(v - tau, 0)`` with
    ``sum x = 1``, exact to 1e-12) always, and cvxpy/Clarabel where it reports "optimal"
    (at the tightest tolerance that solves: at v = [0, 2.5, 2.3125, 2.3125, -2, -2, -3]
    Clarabel fails at 1e-12 and returns a wrong "optimal_inaccurate" point at 1e-10)."""
    v = np.array(v)
    z = project_simplex(v)[0]
    lo, hi = v.min() - 1.0, v.max()
    for _ in range(200):
        tau = 0.5 * (lo + hi)
        lo, hi = (tau, hi) if np.maximum(v - tau, 0).sum() > 1 else (lo, tau)
    np.testing.assert_allclose(z, np.maximum(v - 0.5 * (lo + hi), 0), atol=1e-9)
    x = cp.Variable(len(v))
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x - v)), [x >= 0, cp.sum(x) == 1])
    for tol in (1e-12, 1e-10, 1e-8):
        try:
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        except cp.error.SolverError:
            continue
        if prob.status == cp.OPTIMAL:
            # by optimality, not coordinates: near a vertex the reference's iterate stops
            # ~1e-6 inside the simplex (v = [0, 2, 0, 3]: exact [0, 0, 0, 1])
            assert np.sum((z - v) ** 2) <= np.sum((x.value - v) ** 2) + 1e-9
            np.testing.assert_allclose(z, x.value, atol=1e-4)
            break


def test_bad_inputs_are_rejected():
    adj = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], dtype=bool)
    with pytest.raises(ValueError, match="connected"):
        square_problem(np.zeros((3, 2)), [0, 0], [[1, 1]], adj)
    with pytest.raises(ValueError, match="symmetric"):
        square_problem(np.zeros((2, 2)), [0, 0], [], [[0, 1], [0, 0]])
    with pytest.raises(ValueError, match="2/eps"):
        square_problem(np.zeros((2, 2)), [0, 0], [[1, 1]] * 3, [[0, 1], [1, 0]], M=5.0)
