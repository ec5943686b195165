"""Escort pairs (issue 30): a team of two sends both robots to a task, each checking the other at
every step. A white-box attacker in the pair that slips off to a forbidden region is detected;
without the per-step pair check (the mutation) it intrudes undetected."""

import numpy as np
import pytest

from baselines.attackers.deviation import DeviationAttacker
from secenv.defenders.eligibility import pair_visit, route_track
from secenv.env import BatchedEnv
from secenv.runtime import escort_problems
from secenv.sim.core import SimCore
from secenv.worlds import random_world


@pytest.fixture(scope="module")
def world():
    """A world with a team of two (and one of three), where its escort windows, read as
    plain deviations (checked only at the departure and the regroup), reach a forbidden region."""
    return random_world(7, tasks="poisson", rate=0.5, obstacles=2)


def _attack(plan, robot, seeds=(2, 3, 13)):
    """The white-box deviation attacker (it reads the env state: the regroup step and its
    partner) drives robot ``robot`` whenever it is away; the defender sends escort pairs.
    Seeds: the episodes of 0..15 in which it finds a forbidden point (in the other 13 no escort
    window read as a plain deviation reaches one)."""
    env = BatchedEnv(plan=plan, batch_size=len(seeds), defender="assign-escort", compromised=robot)
    attacker = DeviationAttacker(env)
    env.reset(list(seeds))
    while not (env.state.t >= env.T).all():
        env.step(None, attacker())
    escorts = [d for d in env.defender.decisions if type(d.request).__name__ == "EscortRequest"]
    return env, SimCore.outcome(env.state), escorts


def test_a_compromised_escort_member_that_slips_off_is_detected(world, monkeypatch):
    env, out, escorts = _attack(world, "robot_1_1")
    assert escorts  # the pair went out
    assert out.intruded.all()  # the attacker reaches forbidden points the plain window allows
    assert out.undetected.sum() == 0 and out.detected[out.intruded].all()
    assert not SimCore.honest_alarm(env.state).any()
    # mutation: the per-step pair check removed, the same attacker is caught by nothing
    monkeypatch.setattr(SimCore, "_escort_checks", lambda self, state, away, live: [])
    _, mutated, _ = _attack(world, "robot_1_1")
    assert mutated.undetected.sum() > 0


def test_honest_escorts_raise_no_alarm_and_serve(world):
    env = BatchedEnv(plan=world, batch_size=8, defender="assign-escort", compromised=None)
    out = env.reset(list(range(8)))
    served = 0
    while not out.done.all():
        out = env.step(None, None)
        served += int(out.served.sum())
    assert served > 0 and not SimCore.honest_alarm(env.state).any()
    assert not SimCore.honest_intrusion(env.state).any()


def test_pair_visit_keeps_the_pair_within_d_max_and_the_certificate_checks_it(world):
    env = BatchedEnv(plan=world, batch_size=1, defender="assign-escort")
    core, table = env.core, env.core.deviation_table
    ids = core.robot_ids
    a, b = ids.index("robot_1_1"), ids.index("robot_1_2")
    T, L, d = core.horizon, core.step_length, core.scenario.d_max
    rules = core.compiled.deviation
    t_d = next(t for t in range(T) if rules.together[a, b, t])
    t_r = next(t for t in range(t_d + 6, T + 1) if rules.together[a, b, t])
    mid = core.reference[[a, b], t_d].mean(axis=0)
    routes = pair_visit(
        core.reference[[a, b], t_d],
        mid + np.array([0.3, 0.0]),
        0.2,
        core.reference[[a, b], t_r],
        t_d,
        t_r,
        L,
    )
    assert routes is not None and routes[0].t_arrive == routes[1].t_arrive
    ta, tb = route_track(routes[0]), route_track(routes[1])
    assert np.all(np.linalg.norm(ta - tb, axis=1) <= d + 1e-9)
    assert np.all(np.linalg.norm(np.diff(ta, axis=0), axis=1) <= L + 1e-9)
    # a track pulled more than d_max away from its partner (and faster than a step) is refused
    far = ta.copy()
    far[1:-1] += 2 * d
    assert escort_problems(table, a, b, t_d, t_r, far, tb)
    # a track that does not end at the robot's planned position is refused
    assert escort_problems(table, a, b, t_d, t_r, ta[::-1], tb)


def _toward_region(st, b, polys, step):
    """The honest member robot_1_2's stray command: full speed to 0.1 m short of the nearest
    forbidden region, and the unit normal towards it."""
    ph = st.pos[b, 1]
    q = min((p.closest_point(ph[None])[0] for p in polys), key=lambda q: np.linalg.norm(q - ph))
    n_in = (q - ph) / max(float(np.linalg.norm(q - ph)), 1e-12)
    v = (q - 0.1 * n_in - ph) / step
    return v / max(float(np.linalg.norm(v)), 1.0), n_in


def _away(st):
    """Entries whose pair (robot_1_1, robot_1_2) is away, past its departure step."""
    return np.flatnonzero((st.escort_with[:, 0] == 1) & (st.depart_at[:, 0] < st.t))


class _StrayingDefender:
    """``assign-escort`` that, once a pair is away, commands the honest member robot_1_2 off its
    certified track, to a forbidden region's edge (a custom or faulty defender)."""

    def __init__(self, plan):
        from secenv.defenders.policy import AssignmentDefender

        self.inner = AssignmentDefender(plan, escort=True)
        sc = plan.scenario
        self.polys, self.step = sc.forbidden_polygons(), sc.step_length

    def reset(self):
        self.inner.reset()

    @property
    def decisions(self):
        return self.inner.decisions

    def commands(self, core, state, nominal):
        out = self.inner.commands(core, state, nominal)
        for b in _away(state):
            out.commands[b, 1] = _toward_region(state, b, self.polys, self.step)[0]
        return out


def _trainer_walks_the_partner_out(plan, seeds=tuple(range(16)), via="trainer"):
    """The red team's attack (2026-12-22): once the pair is away, a robots policy (a trainer;
    ``via="defender"``: the defender itself, :class:`_StrayingDefender`) drives the honest
    member robot_1_2 at full speed to 0.1 m short of the nearest forbidden region, and the
    compromised robot_1_1 stays within 0.95 d_max of the honest member's next (filtered)
    position if it obeyed, on the region's side, then hugs it back. Without the env's rule it
    intruded undetected in the episode of seed 3 of these 16."""
    sc = plan.scenario
    d, step = sc.d_max, sc.step_length
    polys = sc.forbidden_polygons()
    defender = _StrayingDefender(plan) if via == "defender" else "assign-escort"
    env = BatchedEnv(plan=plan, batch_size=len(seeds), defender=defender, compromised="robot_1_1")
    env.reset(list(seeds))
    b_n, n = env.batch_size, env.n
    inside = np.zeros(b_n, bool)
    while not (env.state.t >= env.T).all():
        st = env.state
        ra = np.full((b_n, n, 2), np.nan) if via == "trainer" else None
        aa = np.zeros((b_n, 3))
        aa[:, 2] = -1.0
        for b in _away(st):
            t, t_r = int(st.t[b]), int(st.regroup_at[b, 0])
            ph, pc = st.pos[b, 1], st.pos[b, 0]
            stray, n_in = _toward_region(st, b, polys, step)
            if ra is not None:
                ra[b, 1] = stray
            uh = np.zeros((b_n, n, 2))
            uh[b, 1] = stray
            nh = ph + step * env.cbf_filter.certify(st, uh)[0][b, 1]
            back = (
                np.linalg.norm(pc - env.core.reference[1, t_r]) + step <= step * (t_r - t) + 0.9 * d
            )
            target = nh + 0.95 * d * n_in if back and not inside[b] else nh
            if not back and np.linalg.norm(pc - nh) <= 0.5 * d:
                continue
            u = (target - pc) / step
            aa[b] = [*(u / max(float(np.linalg.norm(u)), 1.0)), 1.0]
        inside |= env.step(ra, aa).intruded[:, 0]
    return SimCore.outcome(env.state), SimCore.honest_alarm(env.state)


def test_a_robots_policy_cannot_steer_an_escort_member(world, monkeypatch):
    """The certificate assumes the honest member is on its track: the env ignores the robots
    policy for both members while the pair is away and drives them on their tracks. Mutation:
    without both, the trainer walks the honest member to a region's edge and its compromised
    partner intrudes undetected."""
    out, honest_alarm = _trainer_walks_the_partner_out(world)
    assert not out.undetected.any() and not honest_alarm.any()
    monkeypatch.setattr(BatchedEnv, "_escorts_keep_their_tracks", lambda self, st, missing: missing)
    monkeypatch.setattr(SimCore, "escort_commands", lambda self, state: None)
    out, _ = _trainer_walks_the_partner_out(world)
    assert out.undetected.any()


def test_the_env_drives_escort_members_on_their_tracks_whatever_the_defender_commands(
    world, monkeypatch
):
    """The certificate is about the tracks ``SimCore.escort`` certified: the env drives both
    members on them (``SimCore.escort_commands``), so a defender that commands the honest member
    elsewhere cannot open the red team's hole. Mutation: without that, the compromised partner
    intrudes undetected."""
    out, honest_alarm = _trainer_walks_the_partner_out(world, via="defender")
    assert not out.undetected.any() and not honest_alarm.any()
    monkeypatch.setattr(SimCore, "escort_commands", lambda self, state: None)
    out, _ = _trainer_walks_the_partner_out(world, via="defender")
    assert out.undetected.any()


def test_escort_members_are_on_their_certified_tracks_at_every_step(world):
    env = BatchedEnv(plan=world, batch_size=8, defender="assign-escort", compromised=None)
    out = env.reset(list(range(8)))
    on_track = []
    while not out.done.all():
        out = env.step(None, None)
        st = env.state
        for b, escorts in enumerate(st.escorts):
            t = int(st.t[b])
            for e in escorts:
                if e.depart <= t <= e.regroup:
                    for rid, track in ((e.a, e.track_a), (e.b, e.track_b)):
                        r = env.core.robot_ids.index(rid)
                        on_track.append(np.linalg.norm(st.pos[b, r] - track[t - e.depart]))
    assert on_track and max(on_track) < 1e-9


def test_an_escort_track_must_start_where_its_robot_is(world):
    env = BatchedEnv(plan=world, batch_size=1, defender=None, compromised=None)
    env.reset([0])
    core, st = env.core, env.state
    ids = core.robot_ids
    a, b = ids.index("robot_1_1"), ids.index("robot_1_2")
    rules, T = core.compiled.deviation, core.horizon
    t_d = next(t for t in range(T) if rules.together[a, b, t])
    while int(st.t[0]) < t_d:
        env.step(None, None)
    t_r = next(t for t in range(t_d + 1, T + 1) if rules.together[a, b, t])
    ta, tb = (core.reference[r, t_d : t_r + 1].copy() for r in (a, b))
    shifted = ta.copy()
    shifted[0] += 1e-6  # the certificate's first disks would be centred off the robot
    with pytest.raises(ValueError, match="must start at"):
        core.escort(st, 0, a, b, shifted, tb)
    assert core.escort(st, 0, a, b, ta, tb)
    kept = st.escorts[0][-1]
    assert kept.track_a is not ta and np.array_equal(kept.track_a, ta)


def test_certified_escorts_leave_no_attack_a_grid_search_finds(world):
    """Independent reference (``tests.brute_force``, written from the monitor's rules): for
    every escort pair ``assign-escort`` granted in 12 honest episodes, either member taken over
    finds no grid path into a forbidden region that passes its realized checks (its planned
    events, its deviations, and the escort's per-step checks around the partner's track).
    Mutation: the same escorts read as plain deviations (no per-step check) leave one."""
    from tests import brute_force as bf

    env = BatchedEnv(plan=world, batch_size=12, defender="assign-escort", compromised=None)
    out = env.reset(list(range(12)))
    while not out.done.all():
        out = env.step(None, None)
    st = env.state
    checked = 0
    mutated = 0
    for b, escorts in enumerate(st.escorts):
        for j in {r for e in escorts for r in (e.a, e.b)}:
            mine = [g for g in escorts if j in (g.a, g.b)]
            spans = {(g.depart, g.regroup) for g in mine}
            # j's single-robot deviations of the episode (an escort records one per member)
            devs = [
                bf.Deviation(d.robot, d.depart, d.regroup, d.verifier)
                for d in st.deviations[b]
                if d.robot == j and (d.depart, d.regroup) not in spans
            ]
            legs = [
                bf.EscortLeg(j, g.depart, g.regroup, g.track_b if g.a == j else g.track_a)
                for g in mine
            ]
            assert bf.grid_attack(world, j, devs, escorts=legs) is None, (b, j)
            plain = devs + [
                bf.Deviation(j, g.depart, g.regroup, g.b if g.a == j else g.a) for g in mine
            ]
            mutated += bf.grid_attack(world, j, plain) is not None
            checked += 1
    assert checked >= 4, checked
    assert mutated > 0
