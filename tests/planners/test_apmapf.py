"""APMAPF: the exact attack checker against brute-force enumeration of attack paths, the SAT
synthesizer against exhaustive enumeration of plans, and parity with the reference on
``small.dat`` (UNSAT for H = 10..14, a plan at H = 15)."""

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.planners.apmapf import (
    SMALL,
    GridInstance,
    find_attack,
    is_attack,
    plan_errors,
    solve_horizon,
    synthesize,
)

MOVES = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


def _dist(a, b):
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def _undetected_at(inst, plan, i, t, c):
    """The definition, written out again (not the checker's helper)."""
    for j in range(len(plan)):
        if j == i:
            continue
        if plan[j][t] == c:
            return False
        if _dist(plan[j][t], plan[i][t]) <= 1 and c != plan[i][t]:
            return False
        if _dist(c, plan[j][t]) <= 1 and c != plan[i][t]:
            return False
    return True


def brute_force_attacks(inst, plan, i, prune=False):
    """Every attack path on robot ``i``: all paths of the right length from the start over
    non-obstacle cells, each tested against the definition at the end (``prune``: prefixes
    failing a per-time condition are cut, for horizons too long to enumerate)."""
    H = len(plan[0])
    found = []

    def walk(path):
        t = len(path) - 1
        if prune and not _undetected_at(inst, plan, i, t, path[-1]):
            return
        if len(path) == H:
            if any(c in inst.safes for c in path) and all(
                _undetected_at(inst, plan, i, k, c) for k, c in enumerate(path)
            ):
                found.append(tuple(path))
            return
        x, y = path[-1]
        for dx, dy in MOVES:
            d = (x + dx, y + dy)
            if 0 <= d[0] < inst.size and 0 <= d[1] < inst.size and d not in inst.obstacles:
                walk([*path, d])

    walk([inst.starts[i]])
    return found


def _random_instance(rng, n, robots=2):
    cells = [(x, y) for x in range(n) for y in range(n)]
    pick = rng.permutation(len(cells))
    starts = tuple(cells[k] for k in pick[:robots])
    goals = tuple(cells[k] for k in pick[robots : 2 * robots])
    rest = [cells[k] for k in pick[2 * robots :]]
    k_obs, k_safe = int(rng.integers(0, 3)), int(rng.integers(1, 3))
    obstacles = frozenset(rest[:k_obs])
    safes = frozenset(rest[k_obs : k_obs + k_safe])
    return GridInstance(n, starts, goals, obstacles, safes)


def _random_plan(rng, inst, H):
    """Random walks over plan cells from the starts (collisions and goals not enforced: the
    checker must be exact for any plan)."""
    plan = []
    for i in range(inst.robots):
        path = [inst.starts[i]]
        for _ in range(H - 1):
            options = inst.steps(path[-1])
            path.append(options[int(rng.integers(len(options)))])
        plan.append(tuple(path))
    return plan


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 5), st.integers(2, 8))
def test_checker_finds_an_attack_exactly_when_enumeration_does(seed, n, H):
    rng = np.random.default_rng(seed)
    inst = _random_instance(rng, n)
    plan = _random_plan(rng, inst, H)
    for i in range(inst.robots):
        attack = find_attack(inst, plan, i)
        every = brute_force_attacks(inst, plan, i)
        assert (attack is not None) == bool(every)
        if attack is not None:
            assert attack in every and is_attack(inst, plan, i, attack)


def test_checker_and_enumeration_agree_on_a_mix_of_attackable_and_safe_plans():
    """The same comparison on 60 fixed draws, counting both outcomes (not vacuous)."""
    rng = np.random.default_rng(11)
    outcomes = {True: 0, False: 0}
    for _ in range(60):
        inst = _random_instance(rng, int(rng.integers(3, 6)))
        plan = _random_plan(rng, inst, int(rng.integers(2, 9)))
        for i in range(inst.robots):
            found = find_attack(inst, plan, i) is not None
            assert found == bool(brute_force_attacks(inst, plan, i))
            outcomes[found] += 1
    assert outcomes[True] >= 20 and outcomes[False] >= 20, outcomes


def test_checker_finds_attacks_on_an_unprotected_plan():
    """Not vacuous: a robot passing a safe with nobody near it is attackable, and stops being
    so when a team-mate walks beside it."""
    inst = GridInstance(4, ((0, 0), (0, 3)), ((3, 0), (3, 3)), frozenset(), frozenset({(1, 1)}))
    alone = [((0, 0), (1, 0), (2, 0), (3, 0)), ((0, 3), (1, 3), (2, 3), (3, 3))]
    attack = find_attack(inst, alone, 0)
    assert attack is not None and (1, 1) in attack and is_attack(inst, alone, 0, attack)
    guarded = GridInstance(4, ((0, 0), (0, 1)), ((3, 0), (3, 1)), frozenset(), frozenset({(1, 2)}))
    beside = [((0, 0), (1, 0), (2, 0), (3, 0)), ((0, 1), (1, 1), (2, 1), (3, 1))]
    assert find_attack(guarded, beside, 0) is None and find_attack(guarded, beside, 1) is None
    assert brute_force_attacks(guarded, beside, 1) == []


def _all_valid_plans(inst, H):
    per_robot = []
    for i in range(inst.robots):
        paths = []

        def walk(path, i=i, paths=paths):
            if len(path) == H:
                if inst.goals[i] in path:
                    paths.append(tuple(path))
                return
            for d in inst.steps(path[-1]):
                walk([*path, d])

        walk([inst.starts[i]])
        per_robot.append(paths)
    for combo in itertools.product(*per_robot):
        if not plan_errors(inst, combo):
            yield combo


def test_synthesizer_equals_exhaustive_search_over_plans():
    """On tiny worlds, a horizon is satisfiable exactly when some valid plan has no attack
    (every valid plan enumerated, each checked); some horizons have valid plans and no
    attack-proof one, so the attack-proof constraints are what decides."""
    rng = np.random.default_rng(7)
    decided_by_attacks = compared = 0
    for _ in range(40):
        inst = _random_instance(rng, 3)
        for H in range(2, 6):
            valid = list(_all_valid_plans(inst, H))
            proof = [p for p in valid if all(find_attack(inst, p, i) is None for i in range(2))]
            plan, _ = solve_horizon(inst, H)
            assert (plan is not None) == bool(proof), (inst, H)
            if plan is not None:
                assert plan in proof
            decided_by_attacks += bool(valid) and not proof
            compared += 1
    assert compared == 160 and decided_by_attacks >= 5


def test_parity_with_the_reference_on_small_dat():
    out = synthesize(SMALL)  # 10..14 by the reachability bound
    assert out.unsat == out.unreachable == [10, 11, 12, 13, 14] and out.horizon == 15
    solved = synthesize(SMALL, h_min=10)  # every horizon through the solver
    assert solved.unsat == [10, 11, 12, 13, 14] and not solved.unreachable
    assert [s["sat"] for s in solved.solves] == [False] * 5 + [True]
    assert not plan_errors(SMALL, out.plan)
    for i in range(SMALL.robots):
        assert find_attack(SMALL, out.plan, i) is None
        assert brute_force_attacks(SMALL, out.plan, i, prune=True) == []
