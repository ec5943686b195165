"""The covering grid attacker (the continuous pipeline's model): its geometry against dense
sampling, its search against enumerating every attack path, and the SAT synthesis against
the search (both ways on tiny instances: every plan it returns has no attack, and when it
says UNSAT no valid plan of that horizon is attack-proof)."""

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.planners.apmapf.grid import (
    KING,
    MOVES,
    GridInstance,
    disk_offsets,
    entered,
    find_covering_attack,
    manhattan,
    plan_errors,
)
from baselines.planners.apmapf.synth import solve_horizon


@settings(max_examples=20, deadline=None)
@given(st.floats(0.2, 2.5), st.floats(0.3, 1.0))
def test_disk_offsets_are_the_cells_the_disk_meets(radius, cell):
    rng = np.random.default_rng(0)
    r = radius * np.sqrt(rng.uniform(0, 1, 20000))
    a = rng.uniform(0, 2 * np.pi, 20000)
    p = np.stack([r * np.cos(a), r * np.sin(a)], axis=1) / cell  # in cells, about a centre
    hit = {(int(x), int(y)) for x, y in np.floor(p + 0.5)}
    offsets = disk_offsets(radius, cell)
    assert hit <= offsets  # every sampled point of the disk lies in a listed cell
    for dx, dy in offsets:  # and every listed cell meets the disk (its nearest point)
        gx, gy = max(abs(dx) - 0.5, 0), max(abs(dy) - 0.5, 0)
        assert math.hypot(gx, gy) * cell <= radius + 1e-9


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10**6))
def test_a_path_of_one_cell_length_ends_in_a_neighbour_and_touches_only_what_entered_says(seed):
    """Continuous paths (random polylines) of at most one cell length: the end cell is a king
    neighbour, and the path touches a safe cell only if ``entered`` says so (dense points on
    the path); and ``entered`` is tight: each safe it counts is touched by some such path."""
    rng = np.random.default_rng(seed)
    safes = frozenset((int(x), int(y)) for x, y in rng.integers(0, 5, (6, 2))) - {(0, 0)}
    inst = GridInstance(5, ((0, 0),), ((4, 4),), safes=frozenset(safes) - {(4, 4)})
    for _ in range(150):
        a = rng.uniform(0.5, 4.5, 2)
        pts = [a]
        left = rng.uniform(0, 1)
        for _ in range(int(rng.integers(1, 4))):  # one to three legs, total length <= left
            ang = rng.uniform(0, 2 * np.pi)
            step = rng.uniform(0, left)
            left -= step
            pts.append(np.clip(pts[-1] + step * np.array([np.cos(ang), np.sin(ang)]), 0, 4.999))
        c, d = (int(a[0]), int(a[1])), (int(pts[-1][0]), int(pts[-1][1]))
        assert (d[0] - c[0], d[1] - c[1]) in KING
        path = np.concatenate(
            [p + np.linspace(0, 1, 100)[:, None] * (q - p) for p, q in itertools.pairwise(pts)]
        )
        touched = {(int(x), int(y)) for x, y in path} & inst.safes
        if touched:
            assert entered(inst, c, d)
    # tight: a cell of the intersection is reached by a path through the shared corner region
    one = GridInstance(3, ((0, 0),), ((2, 2),), safes=frozenset({(1, 2)}))
    assert entered(one, (1, 1), (2, 1)) and entered(one, (0, 1), (0, 1))
    assert not entered(one, (1, 0), (2, 0)) and not entered(one, (0, 0), (1, 0))


def _brute_covering(inst, plan, i, offsets):
    """Every king path of H cells from the start, checked against the definition."""
    H = len(plan[0])
    found = []

    def may(t, d):  # the definition: every co-observer's disk, the goal check at the end
        if t == H - 1:
            return (d[0] - plan[i][t][0], d[1] - plan[i][t][1]) in offsets
        seen_by = [p[t] for j, p in enumerate(plan) if j != i and manhattan(p[t], plan[i][t]) <= 1]
        return all((d[0] - q[0], d[1] - q[1]) in offsets for q in seen_by)

    def go(path, flag):
        t = len(path)
        if t == H:
            if flag:
                found.append(tuple(path))
            return
        c = path[-1]
        for dx, dy in KING:
            d = (c[0] + dx, c[1] + dy)
            if not inst.on_grid(d):
                continue
            if may(t, d):
                go([*path, d], flag or entered(inst, c, d))

    go([inst.starts[i]], inst.starts[i] in inst.safes)
    return found


def _random_instance(rng, n):
    while True:
        cells = [(x, y) for x in range(n) for y in range(n)]
        k = rng.permutation(len(cells))
        starts = (cells[k[0]], cells[k[1]])
        goals = (cells[k[2]], cells[k[3]])
        safes = frozenset(cells[j] for j in k[4 : 4 + int(rng.integers(1, 3))])
        obstacles = frozenset(cells[j] for j in k[6 : 6 + int(rng.integers(0, 2))])
        try:
            return GridInstance(n, starts, goals, obstacles, safes)
        except ValueError:
            continue


def _random_plan(rng, inst, H):
    plan = []
    for i in range(inst.robots):
        p = [inst.starts[i]]
        for _ in range(H - 1):
            steps = inst.steps(p[-1])
            p.append(steps[int(rng.integers(len(steps)))])
        plan.append(tuple(p))
    return tuple(plan)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.integers(3, 5), st.integers(2, 5), st.sampled_from([0.5, 1.2]))
def test_covering_search_agrees_with_enumerating_every_attack(seed, n, H, radius):
    rng = np.random.default_rng(seed)
    inst = _random_instance(rng, n)
    plan = _random_plan(rng, inst, H)
    offsets = disk_offsets(radius, 1.0)
    for i in range(inst.robots):
        attack = find_covering_attack(inst, plan, i, offsets)
        every = _brute_covering(inst, plan, i, offsets)
        assert (attack is None) == (not every)
        if attack is not None:
            assert attack in every


def _valid_plans(inst, H):
    """Every valid plan that ends at the goals and holds its ends (the synthesis's plans)."""
    per = []
    for i in range(inst.robots):
        paths = []

        def go(p, i=i, paths=paths):
            if len(p) == H:
                if p[-1] == inst.goals[i] and (H < 3 or (p[1] == p[0] and p[-2] == p[-1])):
                    paths.append(tuple(p))
                return
            for d in inst.steps(p[-1]):
                go([*p, d])

        go([inst.starts[i]])
        per.append(paths)
    for combo in itertools.product(*per):
        if not plan_errors(inst, combo):
            yield combo


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10**6))
def test_covering_synthesis_is_exact_on_tiny_instances(seed):
    rng = np.random.default_rng(seed)
    inst = _random_instance(rng, 3)
    offsets = disk_offsets(1.0, 1.0)
    for H in range(3, 7):
        plan, _ = solve_horizon(inst, H, covering=offsets)
        proof = [
            p
            for p in _valid_plans(inst, H)
            if all(find_covering_attack(inst, p, i, offsets) is None for i in range(2))
        ]
        if plan is None:
            assert not proof, (H, proof[:1])
        else:
            assert not plan_errors(inst, plan) and plan in proof
            assert all(plan[i][-1] == inst.goals[i] for i in range(2))


def test_moves_of_plans_are_a_subset_of_the_attackers():
    assert set(MOVES) <= set(KING) and len(KING) == 9
    assert all(manhattan((0, 0), m) <= 1 for m in MOVES)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10**6), st.sampled_from([0.5, 1.0]))
def test_covering_plans_have_no_covering_attack(seed, radius):
    """Two robots travel side by side, safes in the far half: the synthesis finds plans, and
    the search finds no covering attack on any of them."""
    rng = np.random.default_rng(seed)
    safes = frozenset((int(x), int(y)) for x, y in rng.integers(3, 6, (2, 2)))
    safes = frozenset((x + 1, y) for x, y in safes if x + 1 < 6)  # x >= 4: no plan touches one
    inst = GridInstance(6, ((0, 0), (0, 1)), ((2, 0), (2, 1)), frozenset(), safes)
    offsets = disk_offsets(radius, 1.0)
    plan = next(p for H in range(4, 9) if (p := solve_horizon(inst, H, covering=offsets)[0]))
    assert not plan_errors(inst, plan)
    assert all(find_covering_attack(inst, plan, i, offsets) is None for i in range(2))
