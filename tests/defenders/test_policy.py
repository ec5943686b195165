"""Deviations for online tasks (monitor, CBF deadline) and the assignment defender (Ch. 6)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.attackers.deviation import DeviationAttacker
from baselines.defenders.experiments import with_spares
from secenv.defenders.eligibility import visit_route
from secenv.defenders.policy import AssignmentDefender
from secenv.env import BatchedEnv
from secenv.plan import Plan, load_plan
from secenv.runtime import DeviationTable
from secenv.security import audit
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def secured_with_tasks() -> Plan:
    """The shipped secured thesis_4_5_1 plan, team 1 of three robots, Poisson online tasks."""
    base = load_plan(ROOT / "configs/plans/thesis_4_5_1_admm.json")
    tasks = {"kind": "poisson", "rate": 0.3, "radius": 0.3, "lifetime": 6}
    plan = with_spares(base, 1, 3, tasks)
    assert audit(plan).secure
    return plan


@pytest.fixture(scope="module")
def plan_6_6() -> Plan:
    return load_plan(ROOT / "configs/plans/thesis_6_6_admm_unsecured.json")


def test_deviate_refuses_what_breaks_the_monitor(plan_6_6):
    env = BatchedEnv(plan=plan_6_6, defender="track")
    env.reset([0])
    core, st = env.core, env.state
    ids = core.robot_ids
    r11, r12, r13, r21 = (
        ids.index(x) for x in ("robot_1_1", "robot_1_2", "robot_1_3", "robot_2_1")
    )
    with pytest.raises(ValueError, match="same team"):
        core.deviate(st, 0, r12, 10, r21)
    with pytest.raises(ValueError, match="regroup step"):
        core.deviate(st, 0, r12, 0, r11)
    with pytest.raises(ValueError, match="verifies another robot"):
        core.deviate(st, 0, r11, 10, r12)  # robot_1_1 is team 2's co-observer at t = 8
    t_r = core.deviation_table.latest_regroup(r12, r11, 0)
    assert 0 < t_r <= 20
    st.pos[0, r13] += 5.0  # off its plan: the departure check fails, an alarm, no deviation
    assert core.deviate(st, 0, r13, t_r, r11) is False
    assert st.regroup_at[0, r13] == -1 and st.last_alarm[0] == 0
    out = env.step(None, None)
    assert [(a.kind, a.robot, a.verifier, a.t) for a in out.alarms][:1] == [
        ("departure", "robot_1_3", "robot_1_1", 0)
    ]
    env.reset([0])
    st = env.state
    assert core.deviate(st, 0, r12, t_r, r11) is True
    with pytest.raises(ValueError, match="already deviating"):
        core.deviate(st, 0, r12, t_r, r11)
    with pytest.raises(ValueError, match="itself deviating"):
        core.deviate(st, 0, r13, t_r, r12)
    with pytest.raises(ValueError, match="checks the regroup"):
        core.deviate(st, 0, r11, t_r, r13)


def test_the_monitor_suspends_events_while_away_and_checks_the_regroup(plan_6_6):
    env = BatchedEnv(plan=plan_6_6, defender="track", batch_size=2, cbf=False)  # no return
    env.reset([0, 1])
    core, st = env.core, env.state
    i = core.robot_ids.index("robot_1_2")
    v = core.robot_ids.index("robot_1_1")
    t_r = 12  # the co-observation at 8 is inside the deviation
    assert core.deviation_table.certified(i, v, 0, t_r)
    for b in (0, 1):
        assert core.deviate(st, b, i, t_r, v)
    away = np.array([[0.0, 1.0], [0.0, 1.0]])
    alarms = []
    for t in range(t_r):
        acts = np.full((2, env.n, 2), np.nan)
        if t < 6:  # both entries leave; entry 1 comes back, entry 0 stays away
            acts[:, i] = away
        elif t >= 6:
            acts[1, i] = np.nan
            acts[0, i] = [0.0, 0.0]
        out = env.step(acts, None)
        alarms += out.alarms
    # the co-observation of robot_1_2 at t = 8 was suspended; the regroup failed in entry 0
    assert [(a.batch, a.t, a.kind, a.robot, a.verifier) for a in alarms] == [
        (0, t_r, "regroup", "robot_1_2", "robot_1_1")
    ]
    assert (st.regroup_at == -1).all()


def test_cbf_brings_a_deviating_robot_back_under_any_command(plan_6_6):
    rng = np.random.default_rng(0)
    env = BatchedEnv(plan=plan_6_6, defender="track", batch_size=64)
    env.reset(list(range(64)))
    core, st = env.core, env.state
    i, v = core.robot_ids.index("robot_1_2"), core.robot_ids.index("robot_1_1")
    for _ in range(3):
        env.step(None, None)
    t_r = core.deviation_table.latest_regroup(i, v, 3)
    assert t_r > 3
    for b in range(64):
        assert core.deviate(st, b, i, t_r, v)
    alarms = []
    while not env.state.t[0] >= plan_6_6.scenario.horizon:
        acts = np.full((64, env.n, 2), np.nan)
        acts[:, i] = rng.uniform(-1, 1, (64, 2))  # any command, through the filter
        alarms += env.step(acts, None).alarms
    assert alarms == []


def test_sec_6_6_tasks_1_and_2_served_by_spare_robots(plan_6_6):
    """Tasks 1 and 2 of Sec. 6.6 are served through certified deviations that regroup at the
    earliest certified step from which the visit is drivable: robot_1_2 is back after task 1
    (t = 4), so two robots are free at t = 15 and one of them serves task 2."""
    env = BatchedEnv(plan=plan_6_6, batch_size=1)
    env.reset([0])
    alarms = []
    out = None
    while out is None or not out.done.all():
        out = env.step(None, None)
        alarms += out.alarms
    assert alarms == []
    dec = [(d.t, d.robot, d.task, d.regroup, d.verifier) for d in env.defender.decisions]
    table = DeviationTable(plan_6_6)
    ids = plan_6_6.robot_ids
    sc = plan_6_6.scenario
    tasks = env.state.tasks

    def earliest(robot: str, verifier: str, t: int, m: int) -> int:
        i, v = ids.index(robot), ids.index(verifier)
        for t_r in table.regroups(i, v, t, earliest=True):  # certified steps, earliest first
            route = visit_route(
                table.positions[i, t],
                tasks.position[0, m],
                float(tasks.radius[0, m]),
                table.positions[i, t_r],
                t,
                t_r,
                sc.step_length,
                sc.obstacle_polygons(),
                sc.bounds,
                int(tasks.expire[0, m]),
            )
            if route is not None:
                return t_r
        return -1

    t1 = earliest("robot_1_2", "robot_1_1", 4, 0)
    t2 = earliest("robot_1_1", "robot_1_2", 15, 1)
    assert 4 < t1 < table.latest_regroup(ids.index("robot_1_2"), ids.index("robot_1_1"), 4)
    assert dec == [(4, "robot_1_2", 0, t1, "robot_1_1"), (15, "robot_1_1", 1, t2, "robot_1_2")]
    ids = env.robot_ids
    assert ids[tasks.served_by[0, 0]] == "robot_1_2" and ids[tasks.served_by[0, 1]] == "robot_1_1"
    assert tasks.served_by[0, 2] == -1  # task 3: no robot left for it


def test_security_under_deviations(secured_with_tasks):
    """With online tasks served, an attacker on any robot (deviating ones included) gets no
    undetected intrusion, and no honest robot misses a regroup or co-observation."""
    plan = secured_with_tasks
    n = 300
    env = BatchedEnv(plan=plan, batch_size=n, compromised="robot_1_2")
    env.reset(list(range(n)))
    attacker = DeviationAttacker(env)
    alarms, tried = [], np.zeros(n, dtype=bool)
    out = None
    while out is None or not out.done.all():
        act = attacker()
        tried |= act[:, 2] > 0
        out = env.step(None, act)
        alarms += out.alarms
    assert len(env.defender.decisions) > n // 4  # tasks are served, robot_1_2 deviates often
    assert not tried.any()  # the regroup table leaves no reachable forbidden point
    assert not env.core.undetected_intrusion(env.state).any()
    assert alarms == []


def test_security_check_fails_with_a_wrong_certifier(secured_with_tasks, monkeypatch):
    """The same attacker wins when the core trusts regroup steps that are not safe."""
    plan = secured_with_tasks
    n = 100
    T = plan.scenario.horizon
    everything = np.triu(np.ones((T + 1, T + 1), dtype=bool), 1)
    monkeypatch.setattr(DeviationTable, "_tables", lambda self, i, v: (everything, everything))
    env = BatchedEnv(plan=plan, batch_size=n, compromised="robot_1_2")
    env.reset(list(range(n)))
    attacker = DeviationAttacker(env)
    out = None
    while out is None or not out.done.all():
        out = env.step(None, attacker())
    assert env.core.undetected_intrusion(env.state).any()


def test_track_option_never_deviates(secured_with_tasks):
    env = BatchedEnv(plan=secured_with_tasks, batch_size=20, defender="track")
    env.reset(list(range(20)))
    out = None
    while out is None or not out.done.all():
        out = env.step(None, None)
        assert (env.state.regroup_at < 0).all()
    with pytest.raises(ValueError, match="defender"):
        BatchedEnv(plan=secured_with_tasks, defender="greedy")
    assert isinstance(BatchedEnv(plan=secured_with_tasks).defender, AssignmentDefender)


def test_a_bold_attacker_posing_as_a_task_serving_robot_is_caught(secured_with_tasks):
    n = 150
    env = BatchedEnv(plan=secured_with_tasks, batch_size=n, compromised="robot_1_2")
    env.reset(list(range(n)))
    attacker = DeviationAttacker(env, bold=True)
    tried, alarmed = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    out = None
    while out is None or not out.done.all():
        act = attacker()
        tried |= act[:, 2] > 0
        out = env.step(None, act)
        for a in out.alarms:
            alarmed[a.batch] = True
    intruded = (env.state.first_intrusion >= 0).any(axis=1)
    assert intruded.sum() > 10
    assert not (alarmed & ~tried).any()  # nothing but an attack alarms
    assert alarmed[intruded].all()  # every intrusion is caught
    # every attack is caught but those on deviations too short to reach the region or to miss
    # the regroup (the defender regroups as early as the visit allows): 91% here
    assert alarmed[tried].mean() > 0.85
    assert not (tried & ~alarmed & intruded).any()
    assert not env.core.undetected_intrusion(env.state).any()


def test_the_env_applies_defender_requests_and_reports_them(plan_6_6):
    """Defenders return commands and deviation requests; the env certifies, runs the
    departure check and applies them (a failed check: an alarm, tracking command back; a
    request whose honest pair is visibly apart is refused without a check)."""
    import numpy as np

    from secenv.contracts import DefenderCommands, DeviationRequest

    probe = BatchedEnv(plan=plan_6_6, defender="track")
    ids = probe.core.robot_ids
    r11, r12, r13 = (ids.index(x) for x in ("robot_1_1", "robot_1_2", "robot_1_3"))
    t_r = probe.core.deviation_table.latest_regroup(r12, r11, 0)

    class Requester:
        def __init__(self):
            self.sent = []

        def reset(self):
            self.sent = []

        def commands(self, core, state, nominal):
            if int(state.t[0]) != 0:
                return nominal
            u = nominal.copy()
            u[:, r12] = [1.0, 0.0]  # towards "its task"
            u[:, r13] = [1.0, 0.0]
            self.sent = [DeviationRequest(b, r12, t_r, r11) for b in range(2)]
            self.sent.append(DeviationRequest(1, r13, t_r, r11))
            return DefenderCommands(u, list(self.sent))

    # an honest robot off its plan: the environment does not put its request to the check
    # (the CE sees where it is; the check would be a false alarm)
    d = Requester()
    env = BatchedEnv(plan=plan_6_6, defender=d, batch_size=2, cbf=False, compromised=None)
    env.reset([0, 1])
    env.state.pos[1, r13] += 5.0
    out = env.step(None, None)
    assert [r.granted for r in d.sent] == [True, True, False] and not out.alarms
    # the compromised robot, driven by the attacker before, claims to be on its plan: the
    # departure check runs on where it is and fails
    d = Requester()
    env = BatchedEnv(plan=plan_6_6, defender=d, batch_size=2, cbf=False, compromised="robot_1_3")
    env.reset([0, 1])
    st = env.state
    st.engaged[1] = True
    st.pos[1, r13] += 5.0  # entry 1: robot_1_3 is off its plan, its departure check fails
    tracking = env.core.reference_commands(st)
    before = st.pos.copy()
    out = env.step(None, None)
    assert [r.granted for r in d.sent] == [True, True, False]
    assert list(st.regroup_at[:, r12]) == [t_r, t_r] and st.regroup_at[1, r13] == -1
    assert any(a.kind == "departure" and a.robot == "robot_1_3" for a in out.alarms)
    moved = st.pos - before
    a, b = moved[1, r13], tracking[1, r13]  # back towards its plan, not along +x
    assert a @ b / (np.linalg.norm(a) * np.linalg.norm(b)) > 0.99
    assert moved[0, r12, 0] > 0 and moved[0, r13, 0] > 0  # entry 0: no request for r13


def test_the_assignment_defender_only_requests(plan_6_6, monkeypatch):
    """The Ch. 6 defender never changes the core itself: every deviation goes through the env."""
    from secenv.sim.core import SimCore

    env = BatchedEnv(plan=plan_6_6, batch_size=8)
    calls = []
    real = SimCore.deviate

    def spy(self, *args):
        calls.append(args[1:])
        return real(self, *args)

    monkeypatch.setattr(SimCore, "deviate", spy)
    env.reset(list(range(8)))
    in_defender = []
    commands = env.defender.commands

    def watched(core, state, nominal):
        n = len(calls)
        out = commands(core, state, nominal)
        in_defender.append(len(calls) - n)
        return out

    env.defender.commands = watched
    while not env.step(None, None).done.all():
        pass
    assert calls, "the episode had deviations"
    assert sum(in_defender) == 0
    assert len(env.defender.decisions) == sum(
        1 for d in env.defender.requested if d.request.granted
    )


def test_honest_robots_drive_the_certified_route_without_the_filter():
    """With ``cbf=False`` the default robots raise no alarm on a generated world with obstacles
    and Poisson tasks: a deviating robot drives the route its eligibility proved (in the task
    disk at the route's arrival step, at its own planned position at the regroup). The Ch. 6
    chase of the task centre raised a false alarm in these 25 episodes."""
    from secenv.worlds import random_world

    plan = random_world(6, tasks="poisson", rate=0.5, obstacles=4)
    assert plan.scenario.obstacles
    n = 25
    env = BatchedEnv(plan=plan, batch_size=n, cbf=False, compromised=None)
    env.reset(list(range(n)))
    trips = {}
    out = None
    while out is None or not out.done.all():
        t = env.state.t.copy()
        out = env.step(None, None)
        for d in env.defender.decisions:
            trips[(d.entry, d.robot, d.t)] = d
        for (b, rid, _), d in trips.items():
            if d.route is not None and d.route.t_regroup == env.state.t[b] > t[b]:
                i = env.robot_ids.index(rid)
                assert np.allclose(env.state.pos[b, i], env.core.reference[i, d.route.t_regroup])
    st = env.state
    assert len(trips) > 10
    assert not env.core.honest_alarm(st).any()
    for (b, _, _), d in trips.items():
        assert st.tasks.status[b, d.task] == 2  # served (by it or earlier by another)
        assert st.tasks.served_at[b, d.task] <= d.route.t_arrive


def _served_and_alarms(plan, defender, attacker_cls, n=40):
    env = BatchedEnv(plan=plan, batch_size=n, defender=defender)
    attacker = attacker_cls(plan)
    out = env.reset(list(range(n)))
    served = 0.0
    while not out.done.all():
        out = env.step(None, attacker(out.attacker_obs))
        served += float(out.served.sum())
    st = env.state
    return served / n, int((st.robot_first_alarm >= 0).any(axis=1).sum()), env


def test_the_no_serve_attacker_denies_service_without_an_alarm_and_the_defences(plan_6_6):
    """``no-serve`` takes a task, stays on its route and regroups on time: fewer tasks served,
    no alarm. Confirmation marks it suspect; a backup robot serves every task it was sent to."""
    from baselines.attackers import HonestAttacker, NoServeAttacker

    honest, a0, _ = _served_and_alarms(plan_6_6, "assign-unconfirmed", HonestAttacker)
    denied, a1, _ = _served_and_alarms(plan_6_6, "assign-unconfirmed", NoServeAttacker)
    assert a0 == a1 == 0 and denied < honest
    confirmed, a2, env = _served_and_alarms(plan_6_6, "assign", NoServeAttacker)
    st = env.state
    assert a2 == 0 and confirmed >= denied
    suspects = env.defender.suspect
    assert suspects and all(i == st.compromised[b] for b, i in suspects)  # only the attacker
    backup_honest, a3, _ = _served_and_alarms(plan_6_6, "assign-backup", HonestAttacker)
    backup, a4, _ = _served_and_alarms(plan_6_6, "assign-backup", NoServeAttacker)
    assert a3 == a4 == 0 and backup == backup_honest
