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


def _trainer_walks_the_partner_out(plan, seeds=tuple(range(16))):
    """The red team's attack (2026-12-22): once the pair is away, a robots policy (a trainer)
    drives the honest member robot_1_2 at full speed to 0.1 m short of the nearest
    forbidden region, and the compromised robot_1_1 stays within 0.95 d_max of the honest
    member's next (filtered) position, on the region's side, then hugs it back. Without the
    env's rule it intruded undetected in the episode of seed 3 of these 16."""
    sc = plan.scenario
    d, step = sc.d_max, sc.step_length
    polys = sc.forbidden_polygons()
    env = BatchedEnv(
        plan=plan, batch_size=len(seeds), defender="assign-escort", compromised="robot_1_1"
    )
    env.reset(list(seeds))
    b_n, n = env.batch_size, env.n
    inside = np.zeros(b_n, bool)
    while not (env.state.t >= env.T).all():
        st = env.state
        ra = np.full((b_n, n, 2), np.nan)
        aa = np.zeros((b_n, 3))
        aa[:, 2] = -1.0
        for b in np.flatnonzero((st.escort_with[:, 0] == 1) & (st.depart_at[:, 0] < st.t)):
            t, t_r = int(st.t[b]), int(st.regroup_at[b, 0])
            ph, pc = st.pos[b, 1], st.pos[b, 0]
            q = min(
                (p.closest_point(ph[None])[0] for p in polys), key=lambda q: np.linalg.norm(q - ph)
            )
            n_in = (q - ph) / max(float(np.linalg.norm(q - ph)), 1e-12)
            v = (q - 0.1 * n_in - ph) / step
            ra[b, 1] = v / max(float(np.linalg.norm(v)), 1.0)
            uh = np.zeros((b_n, n, 2))
            uh[b, 1] = ra[b, 1]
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
    policy for both members while the pair is away. Mutation: without that, the trainer walks
    the honest member to a region's edge and its compromised partner intrudes undetected."""
    out, honest_alarm = _trainer_walks_the_partner_out(world)
    assert not out.undetected.any() and not honest_alarm.any()
    monkeypatch.setattr(BatchedEnv, "_escorts_keep_their_tracks", lambda self, st, missing: missing)
    out, _ = _trainer_walks_the_partner_out(world)
    assert out.undetected.any()
