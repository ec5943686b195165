"""Flow problem (Secs. 5.5-5.6): IP and min-cost flow vs brute force over path multisets."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.planners.flow.problem import (
    CheckpointGraph,
    CoverageError,
    FlowSolution,
    edge_weights,
    max_path_weight,
    plan_flows,
    rho_limit,
    solve_ip,
    solve_mcf,
)

SOLVERS = {"ip": solve_ip, "mcf": solve_mcf}


# --- independent references ----------------------------------------------------------------------


def all_paths(g: CheckpointGraph) -> list[tuple[int, ...]]:
    """Every v_p^0 -> v_r^e vertex path (a path may pass an end vertex and go on)."""
    starts, ends = set(g.starts().tolist()), set(g.ends().tolist())
    out: dict[int, list[int]] = {}
    for u, v in g.edges.tolist():
        out.setdefault(u, []).append(v)
    found = []

    def walk(p):
        if p[-1] in ends:
            found.append(tuple(p))
        for v in out.get(p[-1], []):
            walk([*p, v])

    for s in sorted(starts):
        walk([s])
    return found


def weight_of(g, path, w_t, w_c):
    """Sum of the (5.1) weights along a path, from team labels only."""
    return sum(w_c if g.team[a] != g.team[b] else -w_t for a, b in itertools.pairwise(path))


def brute_force(g, K, w_t=1.0, w_c=10.0, rho=0.01) -> float:
    """min (5.2a) over multisets of K paths (empty flows included) covering every checkpoint."""
    need = set(g.checkpoints.tolist())
    opts = [(frozenset(), 0.0)] + [
        (frozenset(p), 1.0 - rho * weight_of(g, p, w_t, w_c)) for p in all_paths(g)
    ]
    best = math.inf
    for combo in itertools.combinations_with_replacement(opts, K):
        if need <= frozenset().union(*(c[0] for c in combo)):
            best = min(best, sum(c[1] for c in combo))
    return best


def assert_valid(g, sol: FlowSolution, w_t=1.0, w_c=10.0, rho=0.01):
    """Paths follow edges from a start to an end, cover all checkpoints; objective recomputed."""
    assert sol.n_flows <= sol.K and sol.empty == sol.K - sol.n_flows
    if not sol.feasible:
        assert sol.paths == () and sol.status == "infeasible"
        return
    edges = set(map(tuple, g.edges.tolist()))
    starts, ends = set(g.starts().tolist()), set(g.ends().tolist())
    for p in sol.paths:
        assert p[0] in starts and p[-1] in ends
        assert all(e in edges for e in itertools.pairwise(p))
    covered = set().union(*map(set, sol.paths)) if sol.paths else set()
    assert set(g.checkpoints.tolist()) <= covered
    obj = sum(1.0 - rho * weight_of(g, p, w_t, w_c) for p in sol.paths)
    assert sol.objective == pytest.approx(obj, abs=1e-9)
    cross = {e for p in sol.paths for e in itertools.pairwise(p) if g.team[e[0]] != g.team[e[1]]}
    assert sol.cross_edges_covered == len(cross)


# --- random tiny DAGs ----------------------------------------------------------------------------


@st.composite
def tiny_graphs(draw):
    """2-3 sub-teams of 2-4 vertices (chains), 1-5 random forward cross edges."""
    team, time = [], []
    for p in range(1, draw(st.integers(2, 3)) + 1):
        n = draw(st.integers(2, 4))
        ts = sorted(draw(st.sets(st.integers(0, 8), min_size=n, max_size=n)))
        team += [p] * n
        time += ts
    V = len(team)
    edges = [(i, i + 1) for i in range(V - 1) if team[i] == team[i + 1]]
    cands = [(u, v) for u in range(V) for v in range(V) if team[u] != team[v] and time[u] < time[v]]
    if cands:
        n = draw(st.integers(1, min(5, len(cands))))
        edges += draw(st.lists(st.sampled_from(cands), min_size=n, max_size=n, unique=True))
    checkpoint = draw(st.lists(st.booleans(), min_size=V, max_size=V))
    return CheckpointGraph(np.array(team), np.array(time), np.array(checkpoint), np.array(edges))


WEIGHTS = st.sampled_from([(1.0, 10.0, 0.01), (1.0, 10.0, 0.05), (1.0, 3.0, 0.2), (2.0, 5.0, 0.3)])


@settings(max_examples=60, deadline=None)
@given(g=tiny_graphs(), K=st.integers(1, 3), weights=WEIGHTS)
def test_solvers_match_brute_force(g, K, weights):
    w_t, w_c, rho = weights
    ref = brute_force(g, K, w_t, w_c, rho)
    for name, solve in SOLVERS.items():
        sol = solve(g, K, w_t, w_c, rho)
        assert sol.method == name and sol.K == K
        assert_valid(g, sol, w_t, w_c, rho)
        if math.isinf(ref):
            assert not sol.feasible
        else:
            assert sol.status == "optimal"
            assert sol.objective == pytest.approx(ref, abs=1e-9)
            assert sol.bound == sol.objective


@settings(max_examples=25, deadline=None)
@given(g=tiny_graphs(), weights=WEIGHTS)
def test_plan_flows_stops_at_first_empty_flow(g, weights):
    w_t, w_c, rho = weights
    rho = min(rho, 0.99 * rho_limit(g, w_t, w_c))
    runs = {m: plan_flows(g, w_t, w_c, rho, method=m) for m in SOLVERS}
    objs = {m: [s.objective for s in seq] for m, (_, seq) in runs.items()}
    np.testing.assert_allclose(objs["ip"], objs["mcf"], rtol=0, atol=1e-9)
    for m, (chosen, seq) in runs.items():
        assert [s.K for s in seq] == list(range(1, len(seq) + 1))
        assert len(seq) <= len(g.checkpoints) + 1
        for s in seq:
            assert_valid(g, s, w_t, w_c, rho)
        last = seq[-1]
        prev = seq[-2].objective if len(seq) > 1 else math.inf
        # the last K admits an empty flow: opt(K) = opt(K-1), or the solver returned one
        assert last.feasible and (last.empty > 0 or last.objective >= prev - 1e-9)
        # and no earlier K did: objectives strictly decrease over the feasible prefix
        feas = [s.objective for s in seq[:-1] if s.feasible]
        assert all(a > b + 1e-9 for a, b in itertools.pairwise(feas))
        assert all(s.empty == 0 for s in seq[:-1] if s.feasible)
        best = min(s.objective for s in seq)
        assert chosen.objective == pytest.approx(best, abs=1e-9)
        assert chosen is next(s for s in seq if s.objective <= best + 1e-9)
        assert chosen.method == m
    # the chosen optimum equals brute force at its K (small K: the enumeration grows fast)
    chosen = runs["mcf"][0]
    if chosen.K <= 3:
        ref = brute_force(g, chosen.K, w_t, w_c, rho)
        assert chosen.objective == pytest.approx(ref, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(g=tiny_graphs(), weights=WEIGHTS)
def test_max_path_weight_brute_force(g, weights):
    w_t, w_c, _ = weights
    ref = max((weight_of(g, p, w_t, w_c) for p in all_paths(g)), default=-math.inf)
    assert max_path_weight(g, w_t, w_c) == pytest.approx(ref)
    w = edge_weights(g, w_t, w_c)
    assert np.array_equal(w, np.where(g.cross, w_c, -w_t))


# --- hand-written cases ---------------------------------------------------------------------------

#   team 1: 0 (t0) -> 1 (t5) -> 2 (t10);  team 2: 3 (t0) -> 4 (t5) -> 5 (t10)
TEAM, TIME = [1, 1, 1, 2, 2, 2], [0, 5, 10, 0, 5, 10]
CHAINS = [(0, 1), (1, 2), (3, 4), (4, 5)]


def parallel(checkpoint, cross):
    return CheckpointGraph(np.array(TEAM), np.array(TIME), np.array(checkpoint), CHAINS + cross)


@pytest.mark.parametrize("method", SOLVERS)
def test_parallel_one_cross_each_way(method):
    # 0 -> 4 (team 1 to 2) and 4 -> 2 (team 2 to 1); every vertex a checkpoint: vertex 1 is reached
    # only from 0 and leaves only to 2, vertex 5 only from 4: the two chains are forced.
    g = parallel([1] * 6, [(0, 4), (4, 2)])
    solve = SOLVERS[method]
    assert solve(g, 1).status == "infeasible"  # both starts are checkpoints
    s2 = solve(g, 2)
    assert s2.paths == ((0, 1, 2), (3, 4, 5))
    assert s2.objective == pytest.approx(2.04)
    assert s2.cross_edges_covered == 0
    # a third robot on 0 -> 4 -> 2 costs 1 - 0.01 * 20 > 0: not worth it
    assert solve(g, 3).objective == pytest.approx(2.04)
    chosen, seq = plan_flows(g, method=method)
    assert [s.K for s in seq] == [1, 2, 3] and chosen.K == 2
    # only starts and ends checkpoints: one robot may take the cross edges
    g2 = parallel([1, 0, 1, 1, 0, 1], [(0, 4), (4, 2)])
    s = solve(g2, 2)
    assert s.objective == pytest.approx(2 - 0.01 * (20 - 2))
    assert s.cross_edges_covered == 2


@pytest.mark.parametrize("method", SOLVERS)
def test_swap_crosses(method):
    # 0 -> 4 -> 2 and 3 -> 1 -> 5 cover everything with four cross edges
    g = parallel([1] * 6, [(0, 4), (3, 1), (1, 5), (4, 2)])
    s = SOLVERS[method](g, 2)
    assert s.paths == ((0, 4, 2), (3, 1, 5))
    assert s.objective == pytest.approx(2 - 0.01 * 40)
    assert s.cross_edges_covered == 4


@pytest.mark.parametrize("method", SOLVERS)
def test_extra_robot_pays(method):
    # team 1: 0 (t0), 1 (t1), 2 (t7), 3 (t8); team 2: 4 (t3), 5 (t4), 6 (t5); 1 -> 6, 4 -> 2.
    # K = 2: 0-1-2-3 and 4-5-6, 2 + 0.1 * 5 = 2.5; K = 3: 0-1-6, 4-2-3, 4-5-6, 3 - 0.1 * 16 = 1.4
    g = CheckpointGraph(
        np.array([1, 1, 1, 1, 2, 2, 2]),
        np.array([0, 1, 7, 8, 3, 4, 5]),
        np.array([1, 0, 1, 1, 1, 1, 0]),
        [(0, 1), (1, 2), (2, 3), (4, 5), (5, 6), (1, 6), (4, 2)],
    )
    assert max_path_weight(g) == 9.0
    chosen, seq = plan_flows(g, rho=0.1, method=method)
    np.testing.assert_allclose([s.objective for s in seq], [math.inf, 2.5, 1.4, 1.4])
    assert chosen.K == 3 and chosen.paths == ((0, 1, 6), (4, 2, 3), (4, 5, 6))
    assert chosen.cross_edges_covered == 2


@pytest.mark.parametrize("method", SOLVERS)
def test_no_checkpoints(method):
    g = parallel([0] * 6, [(0, 4), (4, 2)])
    chosen, seq = plan_flows(g, method=method)
    assert len(seq) == 1 and chosen.K == 1 and chosen.paths == () and chosen.objective == 0.0
    assert chosen.empty == 1


@pytest.mark.parametrize("method", SOLVERS)
def test_negative_flows(method):
    g = parallel([1] * 6, [(0, 4), (4, 2)])
    assert rho_limit(g) == pytest.approx(1 / 20)
    # rho = 0.1: 0 -> 4 -> 2 costs 1 - 2 = -1, so every extra robot lowers (5.2a)
    assert SOLVERS[method](g, 3, rho=0.1).objective == pytest.approx(2.4 - 1)
    assert SOLVERS[method](g, 4, rho=0.1).objective == pytest.approx(2.4 - 2)
    with pytest.raises(ValueError, match=r"rho=0\.1 is too large"):
        plan_flows(g, rho=0.1, method=method)
    chosen, seq = plan_flows(g, rho=0.1, method=method, K_max=3)
    assert len(seq) == 3 and chosen.K == 3


def test_unreachable_checkpoint():
    # vertex 1 is reached from 0 but has no way on to an end (1 -> 2 is missing; 0 -> 2 is there)
    edges = [(0, 1), (0, 2), (3, 4), (4, 5)]
    g = CheckpointGraph(np.array(TEAM), np.array(TIME), np.array([0, 1, 0, 0, 0, 0]), edges)
    for solve in (solve_ip, solve_mcf, lambda g, K: plan_flows(g)):
        with pytest.raises(CoverageError, match=r"vertex 1 \(team 1, t=5\)") as e:
            solve(g, 2)
        assert e.value.vertices == (1,)
    # a dead end that is not a checkpoint is harmless
    g = CheckpointGraph(np.array(TEAM), np.array(TIME), np.array([1, 0, 1, 1, 1, 1]), edges)
    for solve in SOLVERS.values():
        s = solve(g, 2)
        assert s.paths == ((0, 2), (3, 4, 5)) and s.objective == pytest.approx(2.03)


def test_ip_time_limit():
    rng = np.random.default_rng(0)
    V, P = 300, 3
    team = np.repeat(np.arange(1, P + 1), V // P)
    time = np.tile(np.arange(V // P), P)
    chain = np.flatnonzero(np.diff(team) == 0)
    u = rng.integers(0, V, 400)
    v = rng.integers(0, V, 400)
    ok = (team[u] != team[v]) & (time[u] < time[v])
    edges = np.unique(np.r_[np.c_[chain, chain + 1], np.c_[u, v][ok]], axis=0)
    g = CheckpointGraph(team, time, rng.random(V) < 0.8, edges)
    s = solve_ip(g, 6, rho=0.5 * rho_limit(g), time_limit=0.0)
    assert s.status == "time_limit"
    assert not s.feasible or s.bound <= s.objective


# --- bad input -----------------------------------------------------------------------------------

GOOD = {"team": [1, 1, 2, 2], "time": [0, 3, 0, 3], "checkpoint": [1, 0, 1, 0]}
EDGES = [(0, 1), (2, 3), (0, 3)]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"team": [1, 1, 2]}, "team: expected 4|time: expected 3"),
        ({"time": [0, 3, 0]}, "time: expected 4 entries"),
        ({"team": [0, 1, 2, 2]}, "1-based"),
        ({"time": [0, -3, 0, 3]}, "steps are >= 0"),
        ({"time": [0.0, np.nan, 0.0, 3.0]}, "time: NaN"),
        ({"time": [0.0, 1.5, 0.0, 3.0]}, "time: expected integers, got 1.5"),
        ({"team": ["a", "b", "c", "d"]}, "team: expected integers"),
        ({"team": [True, True, False, False]}, "team: expected integers"),
        ({"checkpoint": [1, 2, 0, 0]}, "checkpoint: expected booleans"),
        ({"checkpoint": [[1, 0, 1, 0]]}, "checkpoint: expected a 1-D"),
        ({"time": [0, 0, 0, 3]}, "vertices 0 and 1 are the same point"),
        ({"edges": [(0, 1), (2, 3), (3, 0)]}, r"edge 2 \(3 -> 0\) does not go forward"),
        ({"edges": [(0, 1), (2, 3), (0, 2)]}, r"edge 2 \(0 -> 2\) does not go forward"),
        ({"edges": [(0, 1), (2, 3), (0, 7)]}, "edge 2 .* not in"),
        ({"edges": [(0, 1), (2, 3), (0, 1)]}, r"edge \(0 -> 1\) appears more than once"),
        ({"edges": [(0, 1, 2)]}, r"edges: expected shape \(E, 2\)"),
        ({"edges": [0, 1]}, "edges: expected a 2-D"),
        ({"team": [], "time": [], "checkpoint": []}, "no vertices"),
    ],
)
def test_bad_graphs(change, match):
    kw = {**GOOD, "edges": EDGES, **change}
    with pytest.raises(ValueError, match=match):
        CheckpointGraph(**{k: np.asarray(v) for k, v in kw.items()})


def test_good_graph_helpers():
    g = CheckpointGraph(**GOOD, edges=[])
    assert g.n_edges == 0 and g.edges.shape == (0, 2)
    g = CheckpointGraph(np.array([2, 1, 2, 1]), np.array([5, 4, 1, 0]), [0, 0, 1, 1], EDGES[:0])
    assert g.teams.tolist() == [1, 2]
    assert g.starts().tolist() == [3, 2] and g.ends().tolist() == [1, 0]
    assert g.validate() is g
    with pytest.raises(ValueError, match="read-only"):
        g.time[0] = 3
    g = CheckpointGraph(**GOOD, edges=EDGES)
    assert g.cross.tolist() == [False, False, True]


@pytest.mark.parametrize("method", SOLVERS)
def test_bad_arguments(method):
    g = CheckpointGraph(**GOOD, edges=EDGES)
    for K in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="K must be a positive integer"):
            SOLVERS[method](g, K)
    with pytest.raises(ValueError, match="rho must be >= 0"):
        SOLVERS[method](g, 2, rho=-0.1)
    with pytest.raises(ValueError, match="w_c must be finite"):
        SOLVERS[method](g, 2, w_c=math.nan)
    with pytest.raises(ValueError, match="method must be one of"):
        plan_flows(g, method="lp")
