"""Cross-trajectory flow problem on the checkpoint graph (thesis Secs. 5.5-5.6).

**Flow graph (Sec. 5.5).** ``V = V_q ∪ {v+, v-}``; ``E = E_q ∪ {(v+, v_p^0)}_p ∪ {(v_p^e, v-)}_p``
with ``v_p^0`` / ``v_p^e`` the earliest / latest vertex of sub-team ``p``
(:meth:`CheckpointGraph.starts`, :meth:`CheckpointGraph.ends`). A flow is one cross-trajectory
robot: a vertex path ``v_p^0 ... v_r^e`` (the source and sink are left out of
:attr:`FlowSolution.paths`). An end vertex may have cross edges of its own, so a path may pass an
end and go on.

**Problem (5.2)** with ``K`` commodities ``f^k in {0, 1}^E``::

    min  sum_k sum_p f^k_{+p}  -  rho sum_k sum_(ij) w_ij f^k_ij                  (5.2a)
    s.t. inflow = outflow of every v in V_q, for every k                        (5.2b)
         sum_k inflow(v) >= 1 for every checkpoint v (V_p^s)                     (5.2c)
         sum_p f^k_{+p} <= 1 for every k                                         (added)

with the weights (5.1) ``w_ij = -w_t`` on same-sub-team edges, ``w_c`` on cross edges, 0 on the
source and sink edges. The last row is not in (5.2): without it one commodity could leave ``v+``
several times and stand for several robots, so ``K`` would not bound the robots. ``f^k`` are per
commodity, so several flows may use one edge. Since ``G_q`` is acyclic (every edge goes forward in
time), each non-empty ``f^k`` is one ``v+ -> v-`` path.

**Two exact methods.**

- :func:`solve_ip`: (5.2) itself as a MILP (cvxpy + HiGHS, gap 0). The ``K`` commodities are
  ordered by source use (``s_1 >= s_2 >= ...``; any solution can be permuted into that order, so
  the optimum is unchanged) to cut symmetric branches.
- :func:`solve_mcf` (default): robots are interchangeable and the graph is acyclic, so (5.2)
  equals one integer flow ``x`` of value ``<= K`` from ``v+`` to ``v-``: cost 1 per unit on source
  edges and ``-rho w_ij`` on ``E_q`` edges, capacity ``K`` per edge, and throughput ``>= 1`` at
  every checkpoint. (Sum the commodities of a solution of (5.2) to get ``x``; conversely an
  integer flow on a DAG splits into unit paths, one per commodity.) The throughput bound is the
  lower bound 1 on the arc ``v_in -> v_out`` of a split checkpoint; with that arc's flow
  eliminated (it equals the inflow) the rows are ``inflow - outflow = 0``, ``inflow >= 1`` and
  ``source outflow <= K``. The split network's matrix is totally unimodular and the elimination is
  an integral bijection of the polytopes, so every vertex is integral: the LP, solved by dual
  simplex (``scipy.optimize.linprog(method="highs-ds")``, a basic solution), gives an integral
  optimum in polynomial time. The solution is rounded and checked (``1e-9``) and split into vertex
  paths greedily on the DAG.

Both report the objective recomputed from the returned paths (:func:`path_objective`), so the two
methods are compared on the same formula. ``solve_time`` is the wall time of the whole call
(model building, solve, decomposition).

**Infeasibility.** A checkpoint on no ``start -> end`` path can never be covered: both solvers and
:func:`plan_flows` raise :class:`CoverageError` naming it. Too small a ``K`` (fewer flows than the
checkpoints need) is a normal outcome: a :class:`FlowSolution` with ``status="infeasible"``,
``paths=()`` and ``objective=inf``.

**Choosing K (Sec. 5.6).** :func:`plan_flows` solves ``K = 1, 2, ...`` and stops at the first
feasible ``K`` whose optimum *admits* an empty flow. That holds iff ``opt(K) = opt(K-1)`` (an
optimum with an empty flow is feasible for ``K-1``; conversely the ``K-1`` optimum plus an empty
flow is optimal for ``K`` since ``opt`` does not increase with ``K``), so the rule is tested as
"the solution has an empty flow, or its objective is not below the previous one" (relative
tolerance ``1e-9``), which does not depend on how a solver breaks ties. The chosen solution is the
first of the sequence attaining the sequence's best objective: the fewest robots with the best
value (the ``K_stop - 1`` solution, all of whose flows are used, unless ``K_stop = 1``).

``K_max`` defaults to the number of checkpoints plus one. Every flow costs
``1 - rho sum w >= 0`` when ``rho * max_path_weight <= 1`` (the thesis's condition on ``rho``);
then an optimum with the fewest flows has no flow whose checkpoints are all covered by others
(dropping it would not raise the cost), so it uses at most ``C`` flows and the stop comes by
``K = C + 1``. When ``rho`` breaks the condition a path has negative cost, ``opt(K)`` decreases
without end and no ``K`` stops: :func:`plan_flows` then refuses to run without an explicit
``K_max`` (and with one, returns the ``K_max`` solution if no stop came).
"""

from __future__ import annotations

import itertools
import math
import operator
import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog
from scipy.sparse.csgraph import breadth_first_order

from secenv.errors import InputError

Index = NDArray[np.int64]
Array = NDArray[np.float64]

METHODS = ("ip", "mcf")
#: Relative tolerance of objective comparisons in :func:`plan_flows`.
OBJECTIVE_RTOL = 1e-9
_INTEGRAL_TOL = 1e-9
_MIP_INTEGRAL_TOL = 1e-6


class CoverageError(ValueError):
    """A checkpoint lies on no path from a sub-team start to a sub-team end: no flow covers it."""

    def __init__(self, message: str, vertices: tuple[int, ...]) -> None:
        super().__init__(message)
        self.vertices = vertices


def _int_array(name: str, x: ArrayLike, ndim: int) -> Index:
    a = np.asarray(x)
    if ndim == 2 and a.size == 0:
        a = a.reshape(0, 2)
    if a.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-D array, got shape {a.shape}")
    if a.dtype == np.bool_ or not (
        np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)
    ):
        raise ValueError(f"{name}: expected integers, got dtype {a.dtype}")
    if np.issubdtype(a.dtype, np.floating):
        bad = ~np.isfinite(a)
        if bad.any():
            raise ValueError(f"{name}: NaN or inf at index {np.argwhere(bad)[0].tolist()}")
        frac = a != np.round(a)
        if frac.any():
            i = np.argwhere(frac)[0]
            raise ValueError(f"{name}: expected integers, got {a[tuple(i)]} at {i.tolist()}")
    out = a.astype(np.int64)
    out.setflags(write=False)
    return out


def _bool_array(name: str, x: ArrayLike) -> NDArray[np.bool_]:
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {a.shape}")
    if a.dtype != np.bool_:
        if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
            raise ValueError(f"{name}: expected booleans, got dtype {a.dtype}")
        bad = ~np.isin(a, (0, 1))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}: expected booleans (0/1), got {a[i]} at index {i}")
    out = a.astype(np.bool_)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class CheckpointGraph:
    """The checkpoint graph G_q (Sec. 5.4): vertices are (sub-team, time) points; edges go forward
    in time. Arrays are converted and checked on construction (:meth:`validate`), read-only."""

    team: Index  # (V,) sub-team p of each vertex, 1-based
    time: Index  # (V,) step t of each vertex
    checkpoint: NDArray[np.bool_]  # (V,) must be covered by a flow (V_p^s of (5.2c))
    edges: Index  # (E, 2) directed edges (u, v) of E_q, time[u] < time[v]

    def __post_init__(self) -> None:
        object.__setattr__(self, "team", _int_array("team", self.team, 1))
        object.__setattr__(self, "time", _int_array("time", self.time, 1))
        object.__setattr__(self, "checkpoint", _bool_array("checkpoint", self.checkpoint))
        object.__setattr__(self, "edges", _int_array("edges", self.edges, 2))
        self.validate()

    def validate(self) -> CheckpointGraph:
        """Check shapes, indices, forward edges, duplicates; raise ValueError naming the problem."""
        V = self.team.shape[0]
        if V == 0:
            raise ValueError("the checkpoint graph has no vertices")
        for name in ("time", "checkpoint"):
            n = getattr(self, name).shape[0]
            if n != V:
                raise ValueError(f"{name}: expected {V} entries (one per vertex), got {n}")
        if self.edges.shape[1] != 2:
            raise ValueError(f"edges: expected shape (E, 2), got {self.edges.shape}")
        if (self.team < 1).any():
            i = int(np.flatnonzero(self.team < 1)[0])
            raise ValueError(f"team: sub-teams are 1-based, vertex {i} has team {self.team[i]}")
        if (self.time < 0).any():
            i = int(np.flatnonzero(self.time < 0)[0])
            raise ValueError(f"time: steps are >= 0, vertex {i} has time {self.time[i]}")
        order = np.lexsort((self.time, self.team))
        same = (np.diff(self.team[order]) == 0) & (np.diff(self.time[order]) == 0)
        if same.any():
            a, b = order[np.flatnonzero(same)[0] : np.flatnonzero(same)[0] + 2]
            raise ValueError(
                f"vertices {a} and {b} are the same point (team {self.team[a]}, "
                f"time {self.time[a]})"
            )
        u, v = self.edges[:, 0], self.edges[:, 1]
        bad = (self.edges < 0) | (self.edges >= V)
        if bad.any():
            i = int(np.argwhere(bad)[0, 0])
            raise ValueError(f"edge {i} {self.edges[i].tolist()}: vertex index not in [0, {V})")
        back = self.time[u] >= self.time[v]
        if back.any():
            i = int(np.flatnonzero(back)[0])
            raise ValueError(
                f"edge {i} ({u[i]} -> {v[i]}) does not go forward in time "
                f"({self.time[u[i]]} -> {self.time[v[i]]})"
            )
        key = u * V + v
        uniq, first, counts = np.unique(key, return_index=True, return_counts=True)
        if (counts > 1).any():
            k = uniq[np.flatnonzero(counts > 1)[0]]
            i = int(first[np.flatnonzero(uniq == k)[0]])
            raise ValueError(f"edge ({u[i]} -> {v[i]}) appears more than once")
        return self

    @property
    def n_vertices(self) -> int:
        """``|V_q|``."""
        return int(self.team.shape[0])

    @property
    def n_edges(self) -> int:
        """``|E_q|``."""
        return int(self.edges.shape[0])

    @cached_property
    def teams(self) -> Index:
        """Sorted sub-team ids present in the graph."""
        return np.unique(self.team)

    @cached_property
    def cross(self) -> NDArray[np.bool_]:
        """(E,) True for cross-trajectory edges (``team[u] != team[v]``), E_c of Sec. 5.3."""
        return self.team[self.edges[:, 0]] != self.team[self.edges[:, 1]]

    @cached_property
    def checkpoints(self) -> Index:
        """Indices of the checkpoint vertices."""
        return np.flatnonzero(self.checkpoint)

    @cached_property
    def _team_order(self) -> tuple[Index, Index]:
        order = np.lexsort((self.time, self.team))
        t = self.team[order]
        first = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
        last = np.r_[first[1:] - 1, len(t) - 1]
        return order[first], order[last]

    def starts(self) -> Index:
        """(P,) earliest vertex ``v_p^0`` of each sub-team of :attr:`teams`."""
        return self._team_order[0]

    def ends(self) -> Index:
        """(P,) latest vertex ``v_p^e`` of each sub-team of :attr:`teams`."""
        return self._team_order[1]

    def describe(self, v: int) -> str:
        """``"vertex v (team p, t=...)"`` for messages."""
        return f"vertex {v} (team {self.team[v]}, t={self.time[v]})"


@dataclass(frozen=True)
class FlowSolution:
    """Flows of cross-trajectory robots for one ``K`` (a solution of (5.2)); infeasible or
    time-limited solves keep ``status`` and, for the IP, HiGHS's dual ``bound``."""

    paths: tuple[tuple[int, ...], ...]  # one vertex path per non-empty flow, v_p^0 ... v_r^e
    objective: float  # value of (5.2a); inf when infeasible or no incumbent
    K: int  # the number of flows allowed
    method: str  # "ip" or "mcf"
    solve_time: float  # seconds, whole call
    status: str = "optimal"  # "optimal", "infeasible" or "time_limit" (ip only)
    bound: float = math.nan  # lower bound on (5.2a): = objective when optimal
    cross_edges_covered: int = 0  # distinct cross edges used by the paths

    @property
    def n_flows(self) -> int:
        """Non-empty flows (robots used)."""
        return len(self.paths)

    @property
    def empty(self) -> int:
        """Empty flows, ``K - n_flows``."""
        return self.K - len(self.paths)

    @property
    def feasible(self) -> bool:
        """The paths cover every checkpoint (optimal or a time-limited incumbent)."""
        return math.isfinite(self.objective)


def edge_weights(graph: CheckpointGraph, w_t: float = 1.0, w_c: float = 10.0) -> Array:
    """Weights (5.1) of the E_q edges: ``-w_t`` in-trajectory, ``w_c`` cross-trajectory."""
    _check_finite(w_t=w_t, w_c=w_c)
    return np.where(graph.cross, float(w_c), -float(w_t))


def path_objective(
    graph: CheckpointGraph,
    paths: tuple[tuple[int, ...], ...] | list[tuple[int, ...]],
    w_t: float = 1.0,
    w_c: float = 10.0,
    rho: float = 0.01,
) -> float:
    """(5.2a) of vertex paths: ``len(paths) - rho * sum of (5.1) weights along them``."""
    if not paths:
        return 0.0
    wmap = dict(zip(map(tuple, graph.edges.tolist()), edge_weights(graph, w_t, w_c), strict=True))
    total = sum(wmap[(a, b)] for p in paths for a, b in itertools.pairwise(p))
    return float(len(paths) - rho * total)


def check_paths(graph: CheckpointGraph, paths: tuple[tuple[int, ...], ...]) -> None:
    """Raise ValueError unless every path starts at a ``v_p^0``, follows E_q, ends at a ``v_r^e``,
    and together they cover every checkpoint."""
    starts, ends = set(graph.starts().tolist()), set(graph.ends().tolist())
    edges = set(map(tuple, graph.edges.tolist()))
    seen: set[int] = set()
    for i, p in enumerate(paths):
        if not p:
            raise ValueError(f"path {i} is empty")
        if p[0] not in starts or p[-1] not in ends:
            raise ValueError(f"path {i} {p} does not run from a sub-team start to an end")
        for a, b in itertools.pairwise(p):
            if (a, b) not in edges:
                raise ValueError(f"path {i} uses ({a} -> {b}), not an edge of E_q")
        seen.update(p)
    missing = sorted(set(graph.checkpoints.tolist()) - seen)
    if missing:
        raise ValueError(f"checkpoints {missing} are covered by no path")


def max_path_weight(graph: CheckpointGraph, w_t: float = 1.0, w_c: float = 10.0) -> float:
    """Largest ``sum w_ij`` (5.1) over ``v_p^0 -> v_r^e`` paths (``-inf`` if there is none); Sec.
    5.6 needs ``rho * max_path_weight < 1`` so that every flow costs more than nothing."""
    w = edge_weights(graph, w_t, w_c)
    best = np.full(graph.n_vertices, -np.inf)
    best[graph.starts()] = 0.0
    u, v = graph.edges[:, 0], graph.edges[:, 1]
    order = np.argsort(graph.time[v], kind="stable")
    ht = graph.time[v][order]
    cuts = np.flatnonzero(np.r_[True, ht[1:] != ht[:-1], True])
    for a, b in itertools.pairwise(cuts):
        g = order[a:b]
        np.maximum.at(best, v[g], best[u[g]] + w[g])
    return float(best[graph.ends()].max())


def rho_limit(graph: CheckpointGraph, w_t: float = 1.0, w_c: float = 10.0) -> float:
    """Sup of the ``rho`` with every flow's cost ``1 - rho sum w > 0`` (Sec. 5.6); inf if any."""
    W = max_path_weight(graph, w_t, w_c)
    return math.inf if W <= 0 else 1.0 / W


# --- the flow graph ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _FlowGraph:
    """Arcs of G: ``[E_q edges | v+ -> v_p^0 | v_p^e -> v-]``; ``V`` is v+, ``V + 1`` is v-."""

    tail: Index
    head: Index
    cost: Array  # per unit: -rho w on E_q, 1 on source arcs, 0 on sink arcs
    E: int
    P: int
    conservation: sp.csr_matrix  # (V, M) inflow - outflow
    inflow: sp.csr_matrix  # (C, M) inflow of each checkpoint
    source: slice = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "source", slice(self.E, self.E + self.P))

    @property
    def M(self) -> int:
        return int(self.tail.shape[0])


def _check_finite(**values: float) -> None:
    for k, x in values.items():
        if not math.isfinite(float(x)):
            raise ValueError(f"{k} must be finite, got {x}")


def _check_args(K: int, rho: float) -> int:
    if isinstance(K, bool):
        raise ValueError(f"K must be a positive integer, got {K!r}")
    try:
        K = operator.index(K)
    except TypeError:
        raise ValueError(f"K must be a positive integer, got {K!r}") from None
    if K < 1:
        raise ValueError(f"K must be a positive integer, got {K}")
    _check_finite(rho=rho)
    if rho < 0:
        raise ValueError(f"rho must be >= 0, got {rho}")
    return K


def _check_coverable(graph: CheckpointGraph) -> None:
    """Raise CoverageError for checkpoints on no start -> end path."""
    V = graph.n_vertices
    u, v = graph.edges[:, 0], graph.edges[:, 1]
    s, e = graph.starts(), graph.ends()
    ones = np.ones(len(u) + len(s), dtype=np.int8)
    fwd = sp.csr_matrix((ones, (np.r_[u, np.full(len(s), V)], np.r_[v, s])), shape=(V + 1, V + 1))
    bwd = sp.csr_matrix((ones, (np.r_[v, np.full(len(e), V)], np.r_[u, e])), shape=(V + 1, V + 1))
    ok = np.zeros(V + 1, dtype=np.int8)
    ok[breadth_first_order(fwd, V, directed=True, return_predecessors=False)] += 1
    ok[breadth_first_order(bwd, V, directed=True, return_predecessors=False)] += 1
    bad = np.flatnonzero(graph.checkpoint & (ok[:V] < 2))
    if bad.size:
        names = ", ".join(graph.describe(int(b)) for b in bad[:5])
        more = f" and {bad.size - 5} more" if bad.size > 5 else ""
        raise CoverageError(
            f"checkpoint {names}{more} lies on no path from a sub-team start to a sub-team end: "
            "no flow can cover it",
            tuple(int(b) for b in bad),
        )


def _flow_graph(graph: CheckpointGraph, w_t: float, w_c: float, rho: float) -> _FlowGraph:
    V, E = graph.n_vertices, graph.n_edges
    s, e = graph.starts(), graph.ends()
    P = len(s)
    tail = np.r_[graph.edges[:, 0], np.full(P, V), e].astype(np.int64)
    head = np.r_[graph.edges[:, 1], s, np.full(P, V + 1)].astype(np.int64)
    cost = np.r_[-rho * edge_weights(graph, w_t, w_c), np.ones(P), np.zeros(P)]
    M = len(tail)
    arcs = np.arange(M)
    hin, tin = head < V, tail < V
    cons = sp.csr_matrix(
        (
            np.r_[np.ones(hin.sum()), -np.ones(tin.sum())],
            (np.r_[head[hin], tail[tin]], np.r_[arcs[hin], arcs[tin]]),
        ),
        shape=(V, M),
    )
    row = np.full(V + 2, -1)
    row[graph.checkpoints] = np.arange(len(graph.checkpoints))
    into = row[head] >= 0
    inflow = sp.csr_matrix(
        (np.ones(into.sum()), (row[head[into]], arcs[into])), shape=(len(graph.checkpoints), M)
    )
    return _FlowGraph(tail, head, cost, E, P, cons, inflow)


def _decompose(fg: _FlowGraph, x: Index) -> list[tuple[int, ...]]:
    """Split an integer v+ -> v- flow on the DAG into unit vertex paths (greedy)."""
    V = fg.conservation.shape[0]
    pos = np.flatnonzero(x > 0)
    order = pos[np.argsort(fg.tail[pos], kind="stable")]
    tails = fg.tail[order]
    ptr = np.searchsorted(tails, np.arange(V + 2), side="left")
    stop = np.searchsorted(tails, np.arange(V + 2), side="right")
    left = x.copy()
    head = fg.head
    paths = []
    for _ in range(int(x[fg.source].sum())):
        node, path = V, []
        while node != V + 1:
            while True:
                if ptr[node] >= stop[node]:
                    raise RuntimeError("flow decomposition failed: conservation is violated")
                a = order[ptr[node]]
                if left[a] > 0:
                    break
                ptr[node] += 1
            left[a] -= 1
            node = int(head[a])
            if node < V:
                path.append(node)
        paths.append(tuple(path))
    return paths


def _solution(
    graph: CheckpointGraph,
    paths: list[tuple[int, ...]],
    K: int,
    method: str,
    t0: float,
    w_t: float,
    w_c: float,
    rho: float,
    status: str = "optimal",
    bound: float | None = None,
) -> FlowSolution:
    paths_t = tuple(sorted(paths))
    check_paths(graph, paths_t)
    obj = path_objective(graph, paths_t, w_t, w_c, rho)
    cross = {(a, b) for p in paths_t for a, b in itertools.pairwise(p)}
    n_cross = sum(graph.team[a] != graph.team[b] for a, b in cross)
    return FlowSolution(
        paths=paths_t,
        objective=obj,
        K=K,
        method=method,
        solve_time=time.perf_counter() - t0,
        status=status,
        bound=obj if bound is None else float(bound),
        cross_edges_covered=int(n_cross),
    )


def _infeasible(
    K: int, method: str, t0: float, status: str = "infeasible", bound: float = math.inf
) -> FlowSolution:
    return FlowSolution((), math.inf, K, method, time.perf_counter() - t0, status, float(bound))


def _check_reported(obj: float, reported: float, method: str) -> None:
    if abs(obj - reported) > 1e-6 * max(1.0, abs(obj)):
        raise RuntimeError(f"{method}: solver objective {reported} != recomputed {obj}")


# --- solvers -------------------------------------------------------------------------------------


def solve_mcf(
    graph: CheckpointGraph, K: int, w_t: float = 1.0, w_c: float = 10.0, rho: float = 0.01
) -> FlowSolution:
    """(5.2) as one min-cost integer flow of value ``<= K`` (LP, totally unimodular; module doc)."""
    t0 = time.perf_counter()
    K = _check_args(K, rho)
    _check_coverable(graph)
    fg = _flow_graph(graph, w_t, w_c, rho)
    C = fg.inflow.shape[0]
    src = sp.csr_matrix((np.ones(fg.P), (np.zeros(fg.P), np.arange(fg.E, fg.E + fg.P))), (1, fg.M))
    res = linprog(
        fg.cost,
        A_ub=sp.vstack([-fg.inflow, src], format="csr"),
        b_ub=np.r_[-np.ones(C), K],
        A_eq=fg.conservation,
        b_eq=np.zeros(graph.n_vertices),
        bounds=(0, K),
        method="highs-ds",
    )
    if res.status == 2:
        return _infeasible(K, "mcf", t0)
    if res.status != 0:
        raise RuntimeError(f"mcf: linprog failed ({res.status}): {res.message}")
    x = np.rint(res.x)
    err = float(np.abs(res.x - x).max(initial=0.0))
    if err > _INTEGRAL_TOL:
        raise RuntimeError(f"mcf: the LP solution is not integral (max deviation {err:.3g})")
    sol = _solution(graph, _decompose(fg, x.astype(np.int64)), K, "mcf", t0, w_t, w_c, rho)
    _check_reported(sol.objective, float(res.fun), "mcf")
    return sol


def solve_ip(
    graph: CheckpointGraph,
    K: int,
    w_t: float = 1.0,
    w_c: float = 10.0,
    rho: float = 0.01,
    time_limit: float | None = None,
) -> FlowSolution:
    """(5.2) with ``K`` binary commodities, as a MILP (cvxpy + HiGHS, gap 0).

    With ``time_limit`` (seconds) the solve may stop early: ``status="time_limit"``, the best
    incumbent's paths and objective (``inf`` and no paths without one) and HiGHS's dual bound.
    """
    import cvxpy as cp

    t0 = time.perf_counter()
    K = _check_args(K, rho)
    _check_coverable(graph)
    fg = _flow_graph(graph, w_t, w_c, rho)
    f = cp.Variable((fg.M, K), boolean=True)
    used = cp.sum(f[fg.source, :], axis=0)  # (K,) source use of each flow
    cons = [fg.conservation @ f == 0, used <= 1]
    if fg.inflow.shape[0]:
        cons.append(fg.inflow @ cp.sum(f, axis=1) >= 1)
    if K > 1:
        cons.append(used[:-1] >= used[1:])
    prob = cp.Problem(cp.Minimize(fg.cost @ cp.sum(f, axis=1)), cons)
    opts: dict[str, float] = {"mip_rel_gap": 0.0, "mip_abs_gap": 1e-9}
    if time_limit is not None:
        _check_finite(time_limit=time_limit)
        opts["time_limit"] = float(time_limit)
    with warnings.catch_warnings():
        # a time limit makes cvxpy warn "Solution may be inaccurate"; the status is handled below
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        prob.solve(solver=cp.HIGHS, **opts)
    info = prob.solver_stats.extra_stats
    if prob.status == cp.INFEASIBLE:
        return _infeasible(K, "ip", t0)
    limited = prob.status == cp.USER_LIMIT
    if limited:
        bound = float(getattr(info, "mip_dual_bound", math.nan))
        if f.value is None or getattr(info, "primal_solution_status", 0) != 2:
            return _infeasible(K, "ip", t0, status="time_limit", bound=bound)
    elif prob.status != cp.OPTIMAL:
        raise RuntimeError(f"ip: HiGHS ended with status {prob.status}")
    x = np.rint(f.value)
    err = float(np.abs(f.value - x).max(initial=0.0))
    if err > _MIP_INTEGRAL_TOL:
        raise RuntimeError(f"ip: the MILP solution is not binary (max deviation {err:.3g})")
    x = x.astype(np.int64)
    paths = [p for k in range(K) for p in _decompose(fg, x[:, k])]
    if limited:
        return _solution(graph, paths, K, "ip", t0, w_t, w_c, rho, "time_limit", bound)
    sol = _solution(graph, paths, K, "ip", t0, w_t, w_c, rho)
    _check_reported(sol.objective, float(prob.value), "ip")
    return sol


#: Largest integer program accepted by :func:`plan_flows` with ``method="ip"``: binaries of the
#: last ``K`` tried (flow-graph edges x ``K_max``). HiGHS takes minutes well below it; the
#: min-cost flow method (the default) solves the same problem in polynomial time at any size.
MAX_IP_BINARIES = 2_000_000


def check_ip_size(graph: CheckpointGraph, K_max: int) -> None:
    """Refuse, before solving, an integer program with more than :data:`MAX_IP_BINARIES`
    binaries (an ``InputError`` naming the sizes)."""
    M = graph.n_edges + 2 * len(graph.teams)
    if M * K_max > MAX_IP_BINARIES:
        raise InputError(
            f"the integer program would have {M:,} edges x K_max = {K_max} = {M * K_max:,} "
            f"binaries (limit {MAX_IP_BINARIES:,}); use method 'mcf' (the default, exact and "
            "polynomial) or a smaller K_max"
        )


def plan_flows(
    graph: CheckpointGraph,
    w_t: float = 1.0,
    w_c: float = 10.0,
    rho: float = 0.01,
    method: str = "mcf",
    K_max: int | None = None,
) -> tuple[FlowSolution, list[FlowSolution]]:
    """Sec. 5.6: solve ``K = 1, 2, ...`` until an optimum admits an empty flow.

    Returns ``(chosen, sequence)``: ``sequence`` holds every solved ``K`` in order, infeasible ones
    included (``objective=inf``); ``chosen`` is the first attaining the best objective (the fewest
    robots with the best value). See the module docstring for the stop rule and ``K_max``.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    solve = solve_mcf if method == "mcf" else solve_ip
    _check_args(1, rho)
    _check_coverable(graph)
    if K_max is None:
        W = max_path_weight(graph, w_t, w_c)
        if rho * W > 1.0 + 1e-12:
            raise ValueError(
                f"rho={rho} is too large: a flow has rho * sum(w) = {rho * W:.6g} > 1, so its cost "
                f"is negative and K would grow without bound (Sec. 5.6); use rho <= {1.0 / W:.6g} "
                "or pass K_max"
            )
        K_max = len(graph.checkpoints) + 1
    K_max = _check_args(K_max, rho)
    if method == "ip":
        check_ip_size(graph, K_max)
    seq: list[FlowSolution] = []
    for K in range(1, K_max + 1):
        sol = solve(graph, K, w_t, w_c, rho)
        seq.append(sol)
        if not sol.feasible:
            continue
        prev = seq[-2] if len(seq) > 1 else None
        tol = OBJECTIVE_RTOL * max(1.0, abs(sol.objective))
        if sol.empty > 0 or (prev is not None and sol.objective >= prev.objective - tol):
            break
    feasible = [s for s in seq if s.feasible]
    if not feasible:
        raise CoverageError(
            f"no K <= K_max={K_max} covers every checkpoint; raise K_max",
            tuple(int(c) for c in graph.checkpoints),
        )
    best = min(s.objective for s in feasible)
    tol = OBJECTIVE_RTOL * max(1.0, abs(best))
    chosen = next(s for s in feasible if s.objective <= best + tol)
    return chosen, seq
