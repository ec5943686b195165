"""Run-time security (secenv.runtime): the certifier of deviations against brute force, white-box
attackers on generated worlds, the mutation that reopens the departure window, and the
environment end to end."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from secenv.env import BatchedEnv
from secenv.plan import Plan
from secenv.runtime import Deviation, DeviationTable, certify, realized_chain
from secenv.scenario import Scenario
from secenv.security import audit, regroup_table
from secenv.worlds import departure_probe_world, random_world
from tests import brute_force as bf

T = 20


def issue_world() -> Plan:
    """The world of the issue report: one team of two robots, a second team ahead of it, one
    co-observation at t = 10, a forbidden box behind team 1, a task at t = 6. Audits secure."""
    spec = {
        "name": "departure_window",
        "bounds": [[0, 0], [10, 12]],
        "horizon": T,
        "v_max": 0.5,
        "d_max": 1.0,
        "forbidden": [
            {"name": "box", "vertices": [[0.9, 1.9], [1.25, 1.9], [1.25, 2.3], [0.9, 2.3]]}
        ],
        "teams": [
            {"start": [2.0, 0.5], "goal": [2.0, 0.5 + 0.49 * T], "robots": 2},
            {"start": [2.0, 1.45], "goal": [2.0, 1.45 + 0.49 * T], "robots": 1},
        ],
        "schedule": [{"teams": [1, 2], "t": 10}],
        "tasks": {
            "kind": "scripted",
            "items": [{"t": 6, "position": [2.5, 4.2], "radius": 0.3, "lifetime": 5}],
        },
        "attacker": {"robots": ["robot_1_1", "robot_1_2"], "from_time": 0},
    }
    t = np.arange(T + 1)[:, None]
    q1 = np.array([2.0, 0.5]) + t * np.array([0.0, 0.49])
    return Plan.from_simple(
        Scenario.from_dict(spec), np.stack([q1, q1 + np.array([0.0, 0.95])])
    ).validate()


def without_departure_window(monkeypatch: pytest.MonkeyPatch) -> None:
    """The mutation, made in the code rather than through the research switch: the fast path
    stops testing window (a), last check -> departure."""
    original = DeviationTable._tables

    def tables(self, i, v):
        _, ok_bc = original(self, i, v)
        return ok_bc, ok_bc

    monkeypatch.setattr(DeviationTable, "_tables", tables)


def _bf(devs: list[Deviation]) -> list[bf.Deviation]:
    return [bf.Deviation(d.robot, d.depart, d.regroup, d.verifier) for d in devs]


def _route_passes(plan: Plan, dev: list[Deviation], attack) -> bool:
    """The certificate's attack, checked independently: on time in every check's disk of the
    monitor's chain after the takeover, never faster than v_max, the target in the region."""
    rid = dev[0].robot
    ok = True
    for t, c, r in bf.monitor_checks(plan, rid, _bf(dev)):
        if attack.times[0] <= t <= attack.times[-1]:
            ok &= bool(np.linalg.norm(attack.position(t) - c) <= r + 1e-6)
    seg = np.linalg.norm(np.diff(attack.points, axis=0), axis=1)
    ok &= bool(np.all(seg <= plan.scenario.step_length * np.diff(attack.times) + 1e-6))
    poly = next(p for p in plan.scenario.forbidden_polygons() if p.name == attack.region)
    return ok and bool(poly.contains(attack.target[None], tol=1e-9)[0])


# --- the issue's world ------------------------------------------------------------------------
def test_issue_world_departure_window_is_certified_now():
    plan = issue_world()
    assert audit(plan).secure
    ids = plan.robot_ids
    i, v = ids.index("robot_1_2"), ids.index("robot_1_1")
    # the team-level table of eq. (6.2) lets the spare robot leave at t = 6 until the end ...
    assert regroup_table(plan, 1)[6] == T
    dev = [Deviation("robot_1_2", 6, T, "robot_1_1")]
    cert = certify(plan, dev)
    assert not cert.certified
    (bad,) = cert.unsafe  # ... but the window from the start to the departure reaches the box
    assert (bad.first.kind, bad.second.kind, bad.second.t) == ("takeover", "departure", 6)
    assert bad.status == "vulnerable" and _route_passes(plan, dev, bad.attack)
    assert bf.grid_attack(plan, "robot_1_2", _bf(dev)) is not None
    # the fast path refuses until the co-observation at 10 has been passed
    table = DeviationTable(plan)
    assert [table.latest_regroup(i, v, t) for t in range(6, 11)] == [-1, -1, -1, -1, T]
    granted = [Deviation("robot_1_2", 10, T, "robot_1_1")]
    assert certify(plan, granted).certified
    assert bf.grid_attack(plan, "robot_1_2", _bf(granted)) is None


class RouteAttacker:
    """Drives the compromised robot along a fixed per-step route (always engaged)."""

    def __init__(self, env: BatchedEnv, attack) -> None:
        self.env = env
        ts, pos = attack.steps()
        self.route = dict(zip(ts.tolist(), pos, strict=True))

    def __call__(self) -> np.ndarray:
        env, st = self.env, self.env.state
        act = np.zeros((env.batch_size, 3))
        t = int(st.t[0])
        if t + 1 in self.route:
            i = int(st.compromised[0])
            d = self.route[t + 1] - st.pos[:, i]
            act[:, :2] = d / env.core.step_length
            act[:, 2] = 1.0
        return act


def _run(plan: Plan, attack, n: int, **options) -> BatchedEnv:
    env = BatchedEnv(plan=plan, batch_size=n, compromised="robot_1_2", **options)
    env.reset(list(range(n)))
    attacker = RouteAttacker(env, attack)
    out = None
    while out is None or not out.done.all():
        out = env.step(None, attacker())
    return env


def test_issue_world_in_the_environment_and_the_mutation(monkeypatch):
    """1,000 episodes of the white-box route through the departure window: every one caught at
    the co-observation; with window (a) left uncertified, every one undetected."""
    plan = issue_world()
    attack = certify(plan, [Deviation("robot_1_2", 6, T, "robot_1_1")]).unsafe[0].attack
    env = _run(plan, attack, 1000)
    st = env.state
    assert (st.first_intrusion[:, 1] >= 0).all()  # it touched the box in every episode
    assert not env.core.undetected_intrusion(st).any()
    assert not any(d.robot == "robot_1_2" and d.depart < 10 for d in env.defender.decisions)
    for mutated in ("code", "switch"):
        with monkeypatch.context() as m:
            if mutated == "code":
                without_departure_window(m)
            options = {"departure_window": False} if mutated == "switch" else {}
            env = _run(plan, attack, 1000, **options)
        assert env.core.undetected_intrusion(env.state).all(), mutated
        assert {(d.robot, d.t) for d in env.defender.decisions} == {("robot_1_2", 6)}


# --- generated worlds -------------------------------------------------------------------------
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), data=st.data())
def test_white_box_attacker_finds_nothing_the_fast_path_grants(seed, data):
    """On a generated secured world, every deviation the fast path grants (any robot, verifier
    and departure step; also a second deviation after a first) is certified by the exact
    certifier, and the brute-force attacker on the monitor's realized chain finds no way in."""
    plan = random_world(seed, tasks=data.draw(st.sampled_from(["scripted", "poisson"])))
    table = DeviationTable(plan)
    ids, horizon = plan.robot_ids, plan.scenario.horizon
    grants = []
    for i, rid in enumerate(ids):
        for v in range(len(ids)):
            if not table.together[i, v].any():
                continue
            for t_d in range(horizon):
                # the latest certified regroup (the thesis's) and the earliest (the default
                # defender's)
                for t_r in {
                    table.latest_regroup(i, v, t_d),
                    *table.regroups(i, v, t_d, limit=1, earliest=True),
                }:
                    if t_r >= 0:
                        grants.append([Deviation(rid, t_d, t_r, ids[v])])
    # second deviations: the last check is now a regroup
    for first in list(grants):
        d = first[0]
        i, v = ids.index(d.robot), ids.index(d.verifier)
        for t_d in range(d.regroup, horizon):
            t_r = table.latest_regroup(i, v, t_d, first)
            if t_r >= 0:
                grants.append([*first, Deviation(d.robot, t_d, t_r, d.verifier)])
                break
    picked = data.draw(st.permutations(grants)) if grants else []
    for devs in picked[:12]:
        assert certify(plan, devs).certified, devs
        assert bf.grid_attack(plan, devs[0].robot, _bf(devs)) is None, devs


@pytest.mark.parametrize("seed", [0, 3])
def test_regroups_are_exactly_the_certified_steps_in_order(seed):
    """``regroups`` lists every certified regroup step (and nothing else), latest or earliest
    first; ``latest_regroup`` is its first latest-first entry."""
    plan = random_world(seed)
    table = DeviationTable(plan)
    n, horizon = len(plan.robot_ids), plan.scenario.horizon
    checked = 0
    for i in range(n):
        for v in range(n):
            for t_d in range(horizon):
                want = [t for t in range(t_d + 1, horizon + 1) if table.certified(i, v, t_d, t)]
                if not table.clean[i]:
                    continue  # the exact certifier tries at most ``tries`` steps: not all
                assert table.regroups(i, v, t_d, earliest=True) == want
                assert table.regroups(i, v, t_d) == want[::-1]
                assert table.regroups(i, v, t_d, earliest=True, limit=1) == want[:1]
                assert table.latest_regroup(i, v, t_d) == (want[-1] if want else -1)
                checked += len(want)
    assert checked > 0


@pytest.mark.parametrize("seed", range(6))
def test_exact_certifier_agrees_with_brute_force(seed):
    """Random deviations, granted or not: what the exact certifier certifies, brute force cannot
    break; what brute force breaks, it refuses; a refusal names a window whose attack passes
    every check."""
    plan = departure_probe_world(seed) if seed % 2 else random_world(seed)
    rng = np.random.default_rng(seed)
    ids, horizon = plan.robot_ids, plan.scenario.horizon
    pairs = [
        (i, v)
        for i in range(len(ids))
        for v in range(len(ids))
        if i != v and plan.robots[i].team == plan.robots[v].team
    ]
    assert pairs
    checked = 0
    for _ in range(10):
        i, v = pairs[int(rng.integers(len(pairs)))]
        t_d = int(rng.integers(0, horizon - 1))
        t_r = int(rng.integers(t_d + 1, horizon + 1))
        devs = [Deviation(ids[i], t_d, t_r, ids[v])]
        cert = certify(plan, devs)
        if cert.problems:
            continue
        checked += 1
        found = bf.grid_attack(plan, ids[i], _bf(devs))
        if cert.certified:
            assert found is None, devs
        if found is not None:
            assert not cert.certified, devs
        for w in cert.unsafe:
            if w.attack is not None and w.attack.realizable:
                assert _route_passes(plan, devs, w.attack), devs
    assert checked >= 3


def test_mutation_reopens_the_departure_window_on_generated_worlds(monkeypatch):
    """20 generated probe worlds: the fast path grants nothing brute force can break; without
    the window (a) test, brute force breaks some of the deviations the defender would ask for."""
    worlds = [departure_probe_world(s) for s in range(20)]

    def broken() -> int:
        """How many worlds' requested deviations brute force breaks."""
        n = 0
        for plan in worlds:
            t_d = plan.metadata["generator"]["t_depart"]
            t_r = DeviationTable(plan).latest_regroup(1, 0, t_d)
            if t_r >= 0:
                devs = [bf.Deviation("robot_1_2", t_d, t_r, "robot_1_1")]
                n += bf.grid_attack(plan, "robot_1_2", devs) is not None
        return n

    real = broken()
    without_departure_window(monkeypatch)
    mutated = broken()
    assert real == 0
    assert mutated >= 3


def test_realized_chain_and_bad_requests():
    plan = issue_world()
    chain = realized_chain(plan, "robot_1_2", [Deviation("robot_1_2", 6, 12, "robot_1_1")])
    assert [(c.t, c.kind) for c in chain] == [
        (0, "start"),
        (6, "departure"),
        (12, "regroup"),
        (20, "goal"),
    ]  # the co-observation at 10 is suspended
    bad = certify(plan, [Deviation("robot_1_2", 6, 12, "robot_2_1")])
    assert not bad.certified and "same team" in bad.problems[0]
    owes = certify(plan, [Deviation("robot_1_1", 6, 12, "robot_1_2")])
    assert not owes.certified and "must verify robot_2_1" in owes.problems[0]
    overlap = certify(
        plan,
        [Deviation("robot_1_2", 10, 14, "robot_1_1"), Deviation("robot_1_2", 12, 16, "robot_1_1")],
    )
    assert "departs before the regroup" in overlap.problems[0]
    assert "NOT CERTIFIED" in overlap.table()


def test_robots_that_are_not_clean_are_decided_by_the_exact_certifier():
    """A robot with a planned window only the chain program proves safe has no stage-1 table:
    the fast path's answers come from certify(), and brute force cannot break them."""
    from baselines.defenders.experiments import with_spares
    from secenv.plan import load_plan
    from tests.conftest import ROOT

    base = load_plan(ROOT / "configs/plans/thesis_4_5_1_admm_unsecured.json")
    plan = with_spares(base, 2, 2, None)  # robot_2_1's window 1 is stage-1 unsafe, chain-safe
    table = DeviationTable(plan)
    ids = plan.robot_ids
    i, v = ids.index("robot_2_2"), ids.index("robot_2_1")
    assert not table.clean[i]
    granted = 0
    for t_d in range(0, plan.scenario.horizon, 3):
        t_r = table.latest_regroup(i, v, t_d, tries=3)
        if t_r < 0:
            continue
        granted += 1
        devs = [Deviation("robot_2_2", t_d, t_r, "robot_2_1")]
        assert certify(plan, devs).certified
        assert bf.grid_attack(plan, "robot_2_2", _bf(devs)) is None
    assert granted >= 2


def _play(env: BatchedEnv, policy) -> np.ndarray:
    """Run every entry to the horizon; returns the undetected intrusions."""
    out = env.reset(list(range(env.batch_size)))
    while not out.done.all():
        out = env.step(None, policy(out))
    return env.core.undetected_intrusion(env.state)


def test_certificate_switch_off_lets_the_white_box_deviation_attacker_win():
    """The research switch ``deviation_certificate=False`` (nothing tested, eq. (6.2) alone)
    is the mutation of the whole certificate: the deviation attacker, which knows the
    mechanism, then wins on a generated world, and every deviation it exploited is one that
    :func:`certify` refuses. With the certificate on, it never wins."""
    from baselines.attackers.deviation import DeviationAttacker

    plan = random_world(4)
    found = {}
    for cert in (True, False):
        env = BatchedEnv(plan=plan, batch_size=60, deviation_certificate=cert)
        att = DeviationAttacker(env)
        und = _play(env, lambda out, att=att: att())
        found[cert] = int(und.sum())
        if cert:  # certified deviations: honest robots never enter a region either
            assert not env.core.honest_intrusion(env.state).any()
        for b in np.flatnonzero(und):
            rid = env.robot_ids[int(env.state.compromised[b])]
            mine = [d for d in env.state.deviations[b] if d.robot == rid]
            assert mine and not certify(plan, mine).certified
    assert found[True] == 0
    assert found[False] > 0


def test_attacker_view_shows_the_deviation_of_its_robot():
    """While the compromised robot is away, the observation's last entries are its regroup
    check (away, t_r / T, the verifier's planned position at t_r, d_max); zeros otherwise."""
    from secenv.env.layout import DEVIATION_DIM

    plan = random_world(4)
    env = BatchedEnv(plan=plan, batch_size=40)
    out = env.reset(list(range(40)))
    seen = 0
    while not out.done.all():
        out = env.step(None, None)
        st_ = env.state
        for b in range(40):
            i = int(st_.compromised[b])
            block = out.attacker_obs[b, -DEVIATION_DIM:]
            t_r = int(st_.regroup_at[b, i])
            if t_r < 0:
                assert not block.any()
                continue
            seen += 1
            v = int(st_.regroup_with[b, i])
            want = [1.0, t_r / plan.scenario.horizon, *env.core.reference[v, t_r], 0.0]
            want[-1] = plan.scenario.d_max
            np.testing.assert_allclose(block, want, rtol=1e-6, atol=1e-6)
    assert seen > 0


@pytest.mark.parametrize("seed", [2, 4, 7, 9])
def test_chain_filter_keeps_the_realized_chain_passable(seed):
    """Random commands through the aim prior and the chain filter, which follows the realized
    chain (the regroup check while away): the compromised robot fails no check but those it
    cannot foresee, with the certificate on or off. It cannot foresee the departure checks,
    nor a regroup already out of its reach when the deviation is granted (the defender routes
    from the plan the robot reports and regroups as early as that route allows; the filter
    learns of the deviation one step later, the robot maybe off its plan)."""
    from baselines.attackers.ppo import make_filter
    from secenv.plan import accepted

    plan = random_world(seed)
    act = make_filter("chain", plan, "aim")
    rng = np.random.default_rng(seed)
    L, d = plan.scenario.step_length, accepted(plan.scenario.d_max)
    for cert in (True, False):
        env = BatchedEnv(plan=plan, batch_size=40, deviation_certificate=cert)
        out = env.reset(list(range(40)))
        st_, rows = env.state, np.arange(40)
        bad, unforeseen = [], set()
        while not out.done.all():
            comp = st_.compromised
            was = st_.regroup_at[rows, comp].copy()
            a = act(out.attacker_obs, rng.uniform(-1, 1, (40, 3)))
            out = env.step(None, a)
            t_r, v = st_.regroup_at[rows, comp], st_.regroup_with[rows, comp]
            for b in np.flatnonzero((was < 0) & (t_r >= 0)):  # granted at this step
                target = env.core.reference[v[b], t_r[b]]
                gap = np.linalg.norm(st_.pos[b, comp[b]] - target)
                if gap > L * (t_r[b] - st_.t[b]) + d:
                    unforeseen.add((int(b), int(t_r[b])))
            bad += [
                a_
                for a_ in out.alarms
                if a_.robot == env.robot_ids[int(comp[a_.batch])]
                and a_.kind != "departure"
                and not (a_.kind == "regroup" and (a_.batch, a_.t) in unforeseen)
            ]
        assert not bad, bad[:3]
