import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.plan import Plan, load_plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit
from secenv.sim import SimCore
from secenv.sim.tasks import ACTIVE, EXPIRED, PENDING, SERVED
from tests.conftest import ROOT, strip_plan
from tests.test_security import window_plan

NAIVE = ROOT / "configs" / "plans" / "thesis_4_5_1_naive.yaml"
UNSECURED = ROOT / "configs" / "plans" / "thesis_4_5_1_admm_unsecured.json"


def run(core, state, policy):
    """Step to the horizon; ``policy(state) -> commands``. Returns all alarms."""
    alarms = []
    while (state.t < core.horizon).any():
        alarms += core.step(state, policy(state)).alarms
    return alarms


def follow_attack(core, attack, robot):
    """Reference commands for everyone, the attack route's steps for the compromised robot."""
    ts, ps = attack.steps()

    def policy(state):
        u = core.reference_commands(state)
        t = int(state.t[0])
        if ts[0] <= t < ts[-1]:
            u[:, robot] = (ps[t + 1 - ts[0]] - state.pos[:, robot]) / core.step_length
        return u

    return policy


def test_honest_robots_follow_the_plan_without_alarms():
    plan = load_plan(NAIVE)
    core = SimCore(plan)
    state = core.reset([0, 1, 2], compromised=[-1, 0, 2])  # an attacker that stays honest
    assert run(core, state, core.reference_commands) == []
    assert np.allclose(state.pos, core.reference[None, :, -1])
    assert not core.undetected_intrusion(state).any()
    assert (state.first_intrusion == -1).all() and (state.first_alarm == -1).all()


@st.composite
def feasible_plans(draw):
    """Random speed-feasible team walks, with co-observations where teams happen to meet."""
    n_teams = draw(st.integers(2, 3))
    T = draw(st.integers(4, 12))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    L = 0.5
    traj = np.zeros((n_teams, T + 1, 2))
    traj[:, 0] = rng.uniform(1, 3, (n_teams, 2))
    for t in range(T):
        step = rng.normal(size=(n_teams, 2))
        step *= rng.uniform(0, L, (n_teams, 1)) / np.linalg.norm(step, axis=1, keepdims=True)
        traj[:, t + 1] = np.clip(traj[:, t] + step, 0.1, 3.9)
    d_max = 1.0
    co = [
        {"teams": [a + 1, b + 1], "t": t}
        for t in range(1, T)
        for a in range(n_teams)
        for b in range(a + 1, n_teams)
        if np.linalg.norm(traj[a, t] - traj[b, t]) <= d_max and rng.uniform() < 0.7
    ]
    sc = Scenario.from_dict(
        {
            "name": "walk",
            "bounds": [[0, 0], [4, 4]],
            "horizon": T,
            "v_max": L,
            "d_max": d_max,
            "teams": [
                {
                    "start": traj[p, 0].tolist(),
                    "goal": traj[p, -1].tolist(),
                    "robots": int(rng.integers(1, 3)),
                }
                for p in range(n_teams)
            ],
            "tasks": {"kind": "poisson", "rate": 0.3},
        }
    )
    return Plan.from_simple(sc, traj, co)


@settings(max_examples=30, deadline=None)
@given(feasible_plans(), st.integers(0, 1000), st.booleans())
def test_no_alarm_without_attack_on_any_feasible_plan(plan, seed, team_watch):
    assert plan.check() == []
    core = SimCore(plan, team_watch=team_watch)
    state = core.reset([seed], compromised=[-1])
    assert run(core, state, core.reference_commands) == []


@pytest.mark.parametrize("plan_file", [NAIVE, UNSECURED])
def test_audit_attacks_intrude_undetected_in_the_simulator(plan_file):
    plan = load_plan(plan_file)
    core = SimCore(plan)
    done = 0
    for w in audit(plan).vulnerable:
        if not w.attack.realizable:
            continue
        robot = plan.robot_ids.index(w.robot)
        state = core.reset([0], compromised=[robot])
        assert run(core, state, follow_attack(core, w.attack, robot)) == []
        assert state.first_intrusion[0, robot] >= 0
        assert core.undetected_intrusion(state)[0]
        done += 1
    assert done >= 1


def test_intrusions_in_safe_windows_are_detected():
    """Greedy raids through windows the audit proves safe always trip an alarm."""
    rng = np.random.default_rng(7)
    raids = 0
    for _ in range(40):
        c1, c2 = rng.uniform(-4, 4, 2), rng.uniform(-4, 4, 2)
        centre = rng.uniform(-3, 3, 2)
        square = centre + 0.6 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        try:
            plan = window_plan(square, c1, 0.5, c2, 0.5, int(rng.integers(2, 12)))
        except ValueError:
            continue
        w = audit(plan).windows[1]
        if w.vulnerable:
            continue
        core = SimCore(plan)
        target = square[rng.integers(4)] * 0.9 + 0.1 * centre  # a point inside F
        state = core.reset([0], compromised=[0])

        def raid(state, target=target, w=w, core=core):
            u = core.reference_commands(state)
            t = int(state.t[0])
            if w.t1 <= t < w.t2:  # go for F, then hurry to the next check
                inside = state.first_intrusion[0, 0] >= 0
                goal = w.centre2 if inside else target
                u[0, 0] = (goal - state.pos[0, 0]) / core.step_length
            elif t >= w.t2:
                u[0, 0] = (w.centre2 - state.pos[0, 0]) / core.step_length
            return u

        alarms = run(core, state, raid)
        if state.first_intrusion[0, 0] >= 0:
            raids += 1
            assert alarms and not core.undetected_intrusion(state)[0]
    assert raids >= 5


def test_thin_forbidden_region_cannot_be_jumped():
    core = SimCore(strip_plan(0.2))
    state = core.reset([0], compromised=[-1])
    res = core.step(state, core.reference_commands(state))
    assert res.intruded[0, 0] and state.first_intrusion[0, 0] == 0
    assert not ((state.pos[0, 0, 0] >= 0.4) & (state.pos[0, 0, 0] <= 0.45))


def test_team_watch_catches_a_robot_leaving_its_team():
    plan = load_plan(NAIVE)
    sc66 = load_scenario("thesis_6_6")
    plan = Plan.from_simple(sc66, plan.trajectories)  # team 1 now has three robots
    core = SimCore(plan, team_watch=True)
    state = core.reset([0], compromised=[1])  # robot_1_2

    def wander(state):
        u = core.reference_commands(state)
        u[:, 1] = [1.0, 0.0]
        return u

    res = core.step(state, wander(state))
    assert res.alarms == [] or res.alarms[0].robot == "robot_1_2"
    alarms = (
        res.alarms + core.step(state, wander(state)).alarms + core.step(state, wander(state)).alarms
    )
    assert any(a.kind == "team_watch" and a.robot == "robot_1_2" for a in alarms)
    # without the option the same wandering goes unnoticed until the next scheduled event
    quiet = SimCore(plan)
    s2 = quiet.reset([0], compromised=[1])
    assert sum(len(quiet.step(s2, wander(s2)).alarms) for _ in range(3)) == 0


def test_compromised_verifier_cannot_raise_false_alarms_and_cannot_cover_itself():
    plan = load_plan(NAIVE)
    core = SimCore(plan)
    state = core.reset([0], compromised=[1])  # robot_2_1 runs away before the t=8 meeting

    def away(state):
        u = core.reference_commands(state)
        u[:, 1] = [1.0, -1.0]
        return u

    alarms = run(core, state, away)
    assert {a.robot for a in alarms} == {"robot_2_1"}  # only the runaway is reported
    assert {a.verifier for a in alarms if a.kind == "coobs"} <= {"robot_1_1", "robot_3_1"}


def test_scripted_tasks_arrive_are_served_and_expire():
    sc = load_scenario("thesis_6_6")
    plan = Plan.from_simple(sc, load_plan(NAIVE).trajectories)
    core = SimCore(plan)
    state = core.reset([0], compromised=[-1])
    tasks = state.tasks
    assert tasks.appear[0].tolist() == [4, 15, 15, 4]  # tasks 1-4 in the thesis's numbering
    assert (tasks.status[0] == PENDING).all()
    for _ in range(4):
        core.step(state, core.reference_commands(state))
    assert (tasks.status[0, [0, 3]] == ACTIVE).all()
    # send robot_1_2 to task 1 at (1, 3): it is served when the robot comes within 0.3 m
    for _ in range(5):
        u = core.reference_commands(state)
        u[:, 1] = (tasks.position[0, 0] - state.pos[0, 1]) / core.step_length
        core.step(state, u)
    assert tasks.status[0, 0] == SERVED and tasks.served_by[0, 0] == 1
    assert 4 < tasks.served_at[0, 0] <= 9
    # task 4 at (6, 3) lies on robot_3_1's planned path: served in passing
    assert tasks.status[0, 3] == SERVED and tasks.served_by[0, 3] == 4
    run(core, state, core.reference_commands)
    # task 3 at (0, 6), lifetime 5 from t=15: nobody goes there, it expires at the horizon
    assert tasks.status[0, 2] == EXPIRED
    assert not (tasks.status[0] == ACTIVE).any()


def test_poisson_tasks_are_seeded():
    base = load_scenario("thesis_4_5_1").to_dict()
    sc = Scenario.from_dict({**base, "tasks": {"kind": "poisson", "rate": 0.5}})
    plan = Plan.from_simple(sc, load_plan(NAIVE).trajectories)
    core = SimCore(plan)
    a, b, c = (core.reset([s]).tasks for s in (3, 3, 4))
    assert np.array_equal(a.appear, b.appear) and np.array_equal(a.position, b.position)
    assert not (a.appear.shape == c.appear.shape and np.array_equal(a.position, c.position))
    assert a.appear.shape[1] > 0 and (a.appear >= 1).all() and (a.appear <= sc.horizon).all()


def test_batch_equals_separate_runs():
    plan = load_plan(NAIVE)
    core = SimCore(plan)
    seeds, comp = [5, 6, 7], [0, 1, -1]
    rng = np.random.default_rng(0)
    cmds = rng.uniform(-1.5, 1.5, (plan.scenario.horizon, 3, len(plan.robots), 2))
    batch = core.reset(seeds, compromised=comp)
    singles = [core.reset([s], compromised=[c]) for s, c in zip(seeds, comp, strict=True)]
    for k in range(plan.scenario.horizon):
        rb = core.step(batch, cmds[k])
        for i, s in enumerate(singles):
            r1 = core.step(s, cmds[k, i : i + 1])
            assert np.array_equal(batch.pos[i], s.pos[0])
            assert np.array_equal(rb.intruded[i], r1.intruded[0])
            assert [(a.robot, a.event) for a in rb.alarms if a.batch == i] == [
                (a.robot, a.event) for a in r1.alarms
            ]
    assert np.array_equal(
        batch.first_intrusion, np.concatenate([s.first_intrusion for s in singles])
    )


def test_bad_commands_never_reach_the_state():
    core = SimCore(load_plan(NAIVE))
    state = core.reset([0])
    before = state.pos.copy()
    u = np.zeros_like(state.pos)
    u[0, 1, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        core.step(state, u)
    with pytest.raises(ValueError, match="shape"):
        core.step(state, np.zeros((2, 2)))
    assert np.array_equal(state.pos, before) and state.t[0] == 0


@pytest.mark.parametrize("team_watch", [False, True])
def test_event_checks_equal_a_direct_reading_of_the_plan(team_watch):
    """Entries at one step (lockstep) and at mixed steps: the compiled check reports what a
    loop over the plan's own events reports, and adding an entry at another step changes
    nothing for the others."""
    from secenv.sim.monitor import CHECK_TOL, check_events

    plan = load_plan(UNSECURED)
    core = SimCore(plan)
    ids = plan.robot_ids
    rng = np.random.default_rng(1)
    ref = core.reference.transpose(1, 0, 2)  # (T+1, N, 2)
    b, n = 12, core.n_robots
    failed = 0
    for t in range(core.horizon + 1):
        pos = ref[t][None] + rng.normal(0, 0.8, (b + 1, n, 2))
        comp = rng.integers(-1, n, b + 1)
        steps = np.full(b + 1, t)
        steps[-1] = (t + 1) % (core.horizon + 1)
        args = (core.scenario.d_max, team_watch)
        lock = check_events(core.events, pos[:b], steps[:b], comp[:b], *args)
        mixed = check_events(core.events, pos, steps, comp, *args)
        assert lock.alarms() == mixed.select(mixed.batch < b).alarms()
        want = set()
        for e in range(b + 1):
            for i, r in enumerate(plan.robots):
                for j, ev in enumerate(r.events):
                    if ev.t != steps[e]:
                        continue
                    centre, radius = plan.disk(r.id, ev)
                    watcher = -2
                    if ev.kind in ("coobs", "regroup"):
                        watcher = ids.index(ev.verifier)
                        centre = pos[e, watcher]
                    gap = float(np.linalg.norm(pos[e, i] - centre))
                    if gap > radius + CHECK_TOL and watcher != comp[e]:
                        want.add((e, i, j))
        got = {(a.batch, ids.index(a.robot), a.event) for a in mixed.alarms() if a.event >= 0}
        assert got == want
        failed += len(lock)
    assert failed > 50  # the noise makes many checks fail: the comparison is not vacuous


def test_an_alarm_before_the_intrusion_detects_the_attack():
    """Regression (the old rule looked only at alarms at or after the first intrusion): the
    attacker misses its camera check on purpose, then raids F and meets its next check; the
    attack is detected (before the intrusion), not an undetected intrusion."""
    c1, c2 = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    square = np.array([2.0, 1.5]) + 0.4 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    plan = window_plan(square, c1, 0.5, c2, 0.5, 12)
    assert audit(plan).windows[1].vulnerable
    core = SimCore(plan)
    state = core.reset([0], compromised=[0])
    t1 = plan.robots[0].events[1].t
    goal2 = plan.disk("robot_2_1", plan.robots[1].events[-1])[0]

    def policy(state):
        t = int(state.t[0])
        # window_plan's verifier is placed, not driven (its plan jumps): put it at its checks
        state.pos[0, 1] = core.reference[1, t + 1] if t + 1 < core.horizon else goal2
        u = core.reference_commands(state)
        x = state.pos[0, 0]
        if t < t1:  # out of the camera's range at t1
            goal = np.array([0.0, 1.0])
        elif state.first_intrusion[0, 0] < 0:
            goal = np.array([2.0, 1.5])
        else:
            goal = c2
        d = goal - x
        u[0, 0] = d / max(np.linalg.norm(d), core.step_length) * (1 - 1e-9)
        return u

    alarms = run(core, state, policy)
    first = int(state.first_intrusion[0, 0])
    assert first >= t1 and [(a.t, a.kind, a.robot) for a in alarms] == [(t1, "camera", "robot_1_1")]
    assert state.last_alarm[0] < first + 1  # what the old rule scored as undetected
    # the core-only loop leaves state.engaged False: say the attacker drove the robot
    out = core.outcome(state, np.array([True]))
    assert out.intruded[0] and out.alarmed[0] and out.detected_before[0]
    assert not out.undetected[0] and not out.detected_after[0]
    assert out.first_alarm[0] == t1 and out.first_intrusion[0] == first
    never = core.outcome(state)  # never driven: no detection, before or after
    assert never.intruded[0] and never.alarmed[0]
    assert not (never.detected[0] or never.detected_before[0] or never.detected_after[0])
    assert not core.undetected_intrusion(state)[0]
    assert core.detected(state, np.array([True]))[0]


def test_alarms_on_honest_robots_are_not_detections():
    """The honest robots stand still and miss their checks, so alarms name them (false alarms)
    and, through the co-observations, the compromised robot too; an attacker that never drove
    its robot is not detected by them."""
    plan = load_plan(NAIVE)
    core = SimCore(plan)
    state = core.reset([0], compromised=[0])

    def policy(state):
        u = core.reference_commands(state)
        u[:, 1:] = 0.0  # every honest robot stands still: it misses its checks
        return u

    assert run(core, state, policy)
    assert core.honest_alarm(state)[0] and (state.robot_first_alarm[0, 1:] >= 0).all()
    out = core.outcome(state)
    assert out.alarmed[0] and not out.intruded[0] and not out.undetected[0]
    assert out.false_alarm[0] and core.outcome(state, np.array([True])).false_alarm[0]  # honest
    assert not core.detected(state, np.array([False]))[0]  # never engaged: not a detection
    assert core.detected(state, np.array([True]))[0]
