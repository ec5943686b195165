"""Distributed task assignment inside a sub-team by consensus ADMM (Sec. 6.4).

The team's agents share a trajectory task ``P`` (follow the plan, make the co-observations) and
``K`` online tasks ``O_m``. Weights (Sec. 6.4): ``w_iP = 1 / (|q_P - x_i| + eps)`` and
``w_iOm = 1 / (|q_Om - x_i| + eps)``, all ``<= 1/eps``. The LP (6.3) is made square (6.4) first:

- more agents than tasks: ``|A| - |T|`` *secondary trajectory tasks* ``P'`` with weight
  ``1 / (|q_P - x_i| + eps2)``, ``eps2 >> eps`` (assigned only once ``P`` and every ``O_m`` are,
  Prop. 5);
- more tasks than agents: ``|T| - |A|`` *shadow agents*, virtual replicas of real agents (same
  position, same links), with weight ``-M`` (``M > 2/eps``) for ``P`` and
  ``-1 / (|q_Om - x| + eps)`` for online tasks; a task given to a shadow is abandoned, and ``P``
  never is (Prop. 6).

The square LP ``max tr(W^T alpha)`` over doubly stochastic ``alpha`` is split as in (6.5)-(6.9):
each agent keeps its row ``alpha_i`` (local constraint ``1^T alpha_i = 1``, ``0 <= alpha_i``) and
the replica ``z`` carries the column constraints ``1^T z_j = 1``. One ADMM iteration:

1. ``alpha_i = Pi_simplex(z_i - u_i + w_i / rho)``: the local QP (6.11), solved exactly by the
   sort-based Euclidean projection onto the probability simplex (with ``sum = 1`` and
   ``alpha >= 0`` the upper bound 1 holds automatically, so the capped simplex is the simplex);
2. ``z``: the projection (6.12)-(6.13) onto ``1^T z_j = 1``, by ``inner`` rounds of the
   Laplacian projected-gradient iteration (6.15), ``z <- z - e L (z - alpha - u)``, which keeps
   the column sums of ``z`` (Lemma 4) and needs one message exchange with the neighbours per
   round (:func:`laplacian_round`). (Eq. 6.18 as printed garbles the neighbour sum; we implement
   6.15, of which 6.18 is meant to be the per-agent form.)
3. ``u_i += alpha_i - z_i`` (6.14), local.

Every step an agent takes reads only its own row and, in step 2, its neighbours' rows; the code
keeps that structure (:func:`local_update` is row-wise, :func:`laplacian_round` touches only
neighbour rows; :func:`laplacian_round_messages` is the same round written as messages) and a
test checks it.

Rounding (documented choice): each real agent takes the task with its largest ``alpha_ij``;
conflicts (two agents on one task) are settled by the larger ``alpha``, the loser taking its best
free task, repeated until every task has at most one agent; if ``P`` would end on a shadow agent
it is handed to the real agent with the largest ``alpha_iP``. A shadow's task is abandoned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

EPS = 0.1
"""Default ``epsilon`` of the weights (metres): weights are at most ``1/EPS``."""

EPS_SECONDARY = 10.0
"""Default ``epsilon'`` of the secondary trajectory tasks (``>> EPS``)."""


@dataclass(frozen=True)
class SquareProblem:
    """The square assignment problem (6.4) built from a team's situation."""

    W: Array  # (n, n): rows agents (real then shadow), columns tasks (P, O_1..O_K, P'...)
    adjacency: NDArray[np.bool_]  # (n, n) communication graph over all rows
    owner: NDArray[np.int64]  # (n,): the real agent behind each row (itself if real)
    n_real: int
    n_online: int

    @property
    def n(self) -> int:
        return self.W.shape[0]

    def task_name(self, j: int) -> str:
        if j == 0:
            return "P"
        if j <= self.n_online:
            return f"O{j}"
        return "P'"


def square_problem(
    agents: ArrayLike,
    trajectory_point: ArrayLike,
    tasks: ArrayLike,
    adjacency: ArrayLike,
    eps: float = EPS,
    eps_secondary: float = EPS_SECONDARY,
    M: float | None = None,
) -> SquareProblem:
    """Weights and graph of (6.4) for agent positions ``(A, 2)`` and online tasks ``(K, 2)``.

    ``adjacency (A, A)``: symmetric, connected communication graph of the real agents.
    Shadow agents are spread round-robin over the real agents.
    """
    x = np.atleast_2d(np.asarray(agents, dtype=np.float64))
    q = np.asarray(tasks, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(trajectory_point, dtype=np.float64)
    adj = np.asarray(adjacency, dtype=bool)
    A, K = len(x), len(q)
    if A < 1:
        raise ValueError("need at least one agent")
    if adj.shape != (A, A) or not np.array_equal(adj, adj.T):
        raise ValueError(f"adjacency must be a symmetric ({A}, {A}) matrix")
    if not eps > 0 or not eps_secondary > eps:
        raise ValueError("need 0 < eps < eps_secondary")
    M = 2.0 / eps + 1.0 if M is None else float(M)
    if not M > 2.0 / eps:
        raise ValueError(f"M must exceed 2/eps = {2 / eps} (Prop. 6)")
    adj = adj & ~np.eye(A, dtype=bool)
    if not _connected(adj):
        raise ValueError("the communication graph must be connected")
    n = max(A, K + 1)
    owner = np.concatenate([np.arange(A), np.arange(n - A) % A]).astype(np.int64)
    pos = x[owner]
    dP = np.linalg.norm(pos - p, axis=1)
    dO = np.linalg.norm(pos[:, None, :] - q[None, :, :], axis=2)  # (n, K)
    W = np.empty((n, n))
    W[:, 0] = 1.0 / (dP + eps)
    W[:, 1 : K + 1] = 1.0 / (dO + eps)
    W[:, K + 1 :] = (1.0 / (dP + eps_secondary))[:, None]
    shadow = np.arange(n) >= A
    W[shadow, 0] = -M
    W[shadow, 1 : K + 1] *= -1.0
    W[shadow, K + 1 :] = 0.0  # never both: shadows exist only when there is no P'
    big = adj[np.ix_(owner, owner)] | (owner[:, None] == owner[None, :])
    np.fill_diagonal(big, False)
    return SquareProblem(W, big, owner, A, K)


def _connected(adj: NDArray[np.bool_]) -> bool:
    seen = np.zeros(len(adj), dtype=bool)
    seen[0] = True
    frontier = seen.copy()
    while frontier.any():
        frontier = adj[frontier].any(axis=0) & ~seen
        seen |= frontier
    return bool(seen.all())


def project_simplex(v: ArrayLike) -> Array:
    """Euclidean projection of each row onto ``{a >= 0, sum(a) = 1}`` (exact, sort-based)."""
    v = np.atleast_2d(np.asarray(v, dtype=np.float64))
    s = np.sort(v, axis=1)[:, ::-1]
    css = np.cumsum(s, axis=1) - 1.0
    k = np.arange(1, v.shape[1] + 1)
    cond = s - css / k > 0
    r = v.shape[1] - 1 - np.argmax(cond[:, ::-1], axis=1)
    theta = css[np.arange(len(v)), r] / (r + 1)
    return np.maximum(v - theta[:, None], 0.0)


def local_update(z: Array, u: Array, w: Array, rho: float) -> Array:
    """Step 1, the local QP (6.11): row ``i`` uses agent ``i``'s own ``z_i, u_i, w_i`` only."""
    return project_simplex(z - u + w / rho)


def laplacian_round(z: Array, y: Array, adjacency: NDArray[np.bool_], step: float) -> Array:
    """One communication round of (6.15), ``z <- z - step L (z - y)``, for all agents at once.

    Row ``i`` is ``z_i - step * sum_j a_ij ((z_i - y_i) - (z_j - y_j))``: agent ``i``'s own
    values and its neighbours' only (:func:`laplacian_round_messages` is the per-agent form).
    """
    g = z - y
    a = adjacency.astype(np.float64)
    return z - step * (a.sum(axis=1)[:, None] * g - a @ g)


def laplacian_round_messages(
    z: Array, y: Array, adjacency: NDArray[np.bool_], step: float
) -> Array:
    """:func:`laplacian_round` written agent by agent, as the messages it needs (test form)."""
    out = np.empty_like(z)
    for i in range(len(z)):
        nb = np.flatnonzero(adjacency[i])
        mine = z[i] - y[i]
        received = [z[j] - y[j] for j in nb]  # one message per neighbour
        out[i] = z[i] - step * (len(nb) * mine - np.sum(received, axis=0))
    return out


@dataclass
class AssignmentResult:
    """Rounded assignment and the iteration record."""

    task_of: NDArray[np.int64]  # (n_real,): column of (6.4) per real agent (0 = P)
    alpha: Array  # (n, n): relaxed solution of the last iteration
    iterations: int
    primal_residual: float
    objective: float  # tr(W^T X) of the rounded permutation X over all rows
    abandoned: list[int] = field(default_factory=list)  # online tasks (1-based) given to shadows

    def names(self, problem: SquareProblem) -> list[str]:
        return [problem.task_name(int(j)) for j in self.task_of]


def assign(
    problem: SquareProblem,
    rho: float = 1.0,
    inner: int = 5,
    max_iter: int = 2000,
    tol: float = 1e-6,
) -> AssignmentResult:
    """Run the distributed ADMM of the module docstring and round its result."""
    n = problem.n
    W = problem.W
    alpha = np.full((n, n), 1.0 / n)
    z = alpha.copy()  # column sums 1 from the start; the Laplacian rounds keep them (Lemma 4)
    u = np.zeros((n, n))
    step = 1.0 / (1.0 + problem.adjacency.sum(axis=1).max())  # < 2 / lambda_max(L)
    r = np.inf
    k = 0
    while k < max_iter:
        k += 1
        alpha = local_update(z, u, W, rho)
        y = alpha + u
        z_old = z
        for _ in range(inner):
            z = laplacian_round(z, y, problem.adjacency, step)
        u = u + alpha - z  # step 3, (6.14): local
        r = float(np.abs(alpha - z).max())
        s = rho * float(np.abs(z - z_old).max())
        if r < tol and s < tol:
            break
    perm = _round(alpha, problem)
    obj = float(problem.W[np.arange(n), perm].sum())
    abandoned = sorted(
        int(perm[i]) for i in range(problem.n_real, n) if 1 <= perm[i] <= problem.n_online
    )
    return AssignmentResult(perm[: problem.n_real], alpha, k, r, obj, abandoned)


def _round(alpha: Array, problem: SquareProblem) -> NDArray[np.int64]:
    """A permutation from the relaxed ``alpha`` (see the module docstring)."""
    n = len(alpha)
    perm = np.full(n, -1, dtype=np.int64)
    taken = np.zeros(n, dtype=bool)
    order = np.dstack(np.unravel_index(np.argsort(-alpha, axis=None), alpha.shape))[0]
    for i, j in order:  # largest alpha first: argmax per agent, conflicts to the larger alpha
        if perm[i] < 0 and not taken[j]:
            perm[i] = j
            taken[j] = True
    s = int(np.flatnonzero(perm == 0)[0])
    if s >= problem.n_real:  # P on a shadow: give it to the real agent with the largest alpha_iP
        i = int(np.argmax(alpha[: problem.n_real, 0]))
        perm[s], perm[i] = perm[i], 0
    return perm


def assign_centralized(problem: SquareProblem) -> tuple[float, Array]:
    """Reference: the square LP (6.4) by scipy's HiGHS, ``(objective, alpha)``."""
    from scipy.optimize import linprog

    n = problem.n
    rows = np.kron(np.eye(n), np.ones((1, n)))  # sum_j alpha_ij = 1
    cols = np.kron(np.ones((1, n)), np.eye(n))  # sum_i alpha_ij = 1
    res = linprog(
        -problem.W.ravel(),
        A_eq=np.vstack([rows, cols]),
        b_eq=np.ones(2 * n),
        bounds=(0.0, 1.0),
        method="highs",
    )
    if res.status != 0:
        raise RuntimeError(f"linprog failed: {res.message}")
    return -float(res.fun), res.x.reshape(n, n)
