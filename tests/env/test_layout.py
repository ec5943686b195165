"""The named observation layouts are the env's: every field decodes to the state it names."""

import numpy as np
import pytest

from secenv.env import BatchedEnv
from secenv.env.layout import AttackerView, attacker_layout, robot_layout
from secenv.plan import load_plan, shipped_plans
from tests.conftest import ROOT

PLANS = ["thesis_4_5_1_admm.json", "thesis_6_6_admm.json", "thesis_5_7_flow.json"]


@pytest.mark.parametrize("name", PLANS)
@pytest.mark.parametrize("view", ["plan", 2])
def test_fields_decode_to_the_state(name, view):
    plan = load_plan(ROOT / "configs" / "plans" / name)
    env = BatchedEnv(plan=plan, batch_size=6, attacker_view=view, max_tasks=3)
    A, R = env.attacker_layout, env.robot_layout
    assert A.size == env.attacker_obs_dim and R.size == env.robot_obs_dim
    # built from the plan alone, as a policy would
    assert [f for f in attacker_layout(plan, view)] == list(A)
    assert [f for f in robot_layout(plan, 3)] == list(R)
    out = env.reset(list(range(6)))
    rng = np.random.default_rng(0)
    for _ in range(5):
        act = np.c_[rng.uniform(-1, 1, (6, 2)), np.ones(6)]
        out = env.step(None, act)
    st = env.state
    a = A.as_dict(out.attacker_obs)
    r = R.as_dict(out.robot_obs)
    T = plan.scenario.horizon
    np.testing.assert_allclose(a["time"][:, 0], st.t / T, rtol=1e-6)
    np.testing.assert_allclose(a["positions"], st.pos, atol=1e-5)
    comp = st.compromised
    has = comp >= 0
    assert np.array_equal(a["compromised"].argmax(axis=1)[has], comp[has])
    assert np.all(a["compromised"][~has] == 0)
    np.testing.assert_array_equal(a["engaged"][:, 0] > 0, env.engaged)
    if view == "plan":
        np.testing.assert_allclose(a["planned"][has], env.core.reference[comp[has]], atol=1e-5)
        ev = env.core.events.time[comp[has]]  # (B, E): -1 padding
        np.testing.assert_allclose(
            a["events"][has][..., 0], np.where(ev >= 0, ev / T, 0.0), atol=1e-6
        )
    else:
        assert a["upcoming_events"].shape == (6, view, 4)
    np.testing.assert_allclose(r["position"], st.pos, atol=1e-5)
    np.testing.assert_allclose(r["time"][..., 0], np.broadcast_to(st.t[:, None] / T, (6, env.n)))
    np.testing.assert_allclose(
        r["planned"], env.core.reference[:, st.t].transpose(1, 0, 2), atol=1e-5
    )
    np.testing.assert_allclose(
        r["positions"], np.broadcast_to(st.pos[:, None], (6, env.n, env.n, 2)), atol=1e-5
    )
    assert r["tasks"].shape == (6, env.n, 3, 3)


def test_layout_errors_name_the_fields():
    plan = load_plan(ROOT / "configs" / "plans" / "thesis_4_5_1_admm.json")
    A = attacker_layout(plan)
    with pytest.raises(KeyError, match="fields: \\['time', 'compromised'"):
        A["nope"]
    with pytest.raises(ValueError, match=f"{A.size} entries"):
        A.view(np.zeros((2, A.size + 1)), "time")
    with pytest.raises(ValueError, match="use layout"):
        A.index("positions")
    assert "| `deviation` |" in A.table()


@pytest.mark.parametrize("view", [1, 2, "plan"])
def test_scripted_attackers_read_every_attacker_view(view):
    """The attackers' decoders find the layout from the observation size, for any view."""
    from baselines.attackers import BoldAttacker, OracleAttacker
    from secenv.env.layout import attacker_layout_for

    plan = load_plan(ROOT / "configs" / "plans" / "thesis_4_5_1_admm_unsecured.json")
    env = BatchedEnv(plan=plan, batch_size=4, attacker_view=view)
    assert list(attacker_layout_for(plan, env.attacker_obs_dim)) == list(env.attacker_layout)
    for make in (BoldAttacker, OracleAttacker):
        policy = make(plan)
        out = env.reset([0, 1, 2, 3])
        while not out.done.all():
            out = env.step(None, policy(out.attacker_obs))
    with pytest.raises(ValueError, match="no attacker view"):
        attacker_layout_for(plan, env.attacker_layout.size + 1)


def test_the_global_state_decodes_to_the_state():
    """``state()`` fields against the simulator state, with online tasks and deviations."""
    plan = load_plan(ROOT / "configs" / "plans" / "thesis_6_6_admm.json")
    env = BatchedEnv(plan=plan, batch_size=8, max_tasks=3)
    env.reset(list(range(8)))
    T = plan.scenario.horizon
    seen_away = seen_task = False
    while True:
        st = env.state
        g = env.state_layout.as_dict(env.global_state())
        np.testing.assert_allclose(g["time"][:, 0], st.t / T, rtol=1e-6)
        np.testing.assert_allclose(g["positions"], st.pos, atol=1e-5)
        np.testing.assert_allclose(
            g["planned"], env.core.reference[:, st.t].transpose(1, 0, 2), atol=1e-5
        )
        away = st.regroup_at >= 0
        np.testing.assert_array_equal(g["away"][..., 0] > 0.5, away)
        np.testing.assert_allclose(
            g["away"][..., 1], np.where(away, st.regroup_at / T, 0), atol=1e-6
        )
        for b in range(8):
            for i, r in enumerate(plan.robots):
                later = [e.t for e in r.events if e.t > st.t[b]]
                t_n = st.regroup_at[b, i] if away[b, i] else (min(later) if later else -1)
                want = 0.0 if t_n < 0 else (t_n - st.t[b]) / T
                assert g["next_event"][b, i, 0] == pytest.approx(want, abs=1e-6)
                if t_n >= 0:
                    np.testing.assert_allclose(
                        g["next_event"][b, i, 1:], env.core.reference[i, t_n], atol=1e-5
                    )
        live = st.tasks.status == 1
        assert np.array_equal(g["tasks"][..., 2].sum(axis=1), np.minimum(live.sum(axis=1), 3))
        seen_away |= bool(away.any())
        seen_task |= bool(live.any())
        if env.step(None, None).done.all():
            break
    assert seen_away and seen_task  # the checks above met deviations and tasks


def test_pettingzoo_state_test_passes():
    from pettingzoo.test import state_test

    import secenv

    env = secenv.parallel_env()
    assert env.state_space.shape == (env._env.state_layout.size,)
    state_test(secenv.env(), secenv.parallel_env())


def test_a_view_of_more_events_than_a_robot_has_pads_with_zeros():
    """``attacker_view=k`` larger than every robot's number of events (the Sec. 3.4 plan has
    two per robot): the rows past the robot's last event are zeros, the others its events
    after now, soonest first."""
    plan = load_plan(ROOT / "configs" / "plans" / "thesis_3_4_forbidden_admm_unsecured.json")
    env = BatchedEnv(plan=plan, batch_size=4, attacker_view=5)
    out = env.reset(list(range(4)))
    rows = env.attacker_layout.view(out.attacker_obs, "upcoming_events")  # (4, 5, 4)
    comp = env.state.compromised
    T = plan.scenario.horizon
    for e in range(4):
        times = env.core.events.time[comp[e]]
        times = np.sort(times[times > 0])
        assert len(times) < 5
        np.testing.assert_allclose(rows[e, : len(times), 0], times / T, atol=1e-6)
        assert np.all(rows[e, len(times) :] == 0.0)


def _event_row(plan, rid, ev):
    """An event as the attacker sees it, from the plan alone: ``(t/T, centre, radius)``."""
    centre, radius = plan.disk(rid, ev)
    return [ev.t / plan.scenario.horizon, *np.asarray(centre, dtype=float), float(radius)]


@pytest.mark.parametrize("name", shipped_plans())
@pytest.mark.parametrize("view", [1, 3, "plan"])
def test_attacker_view_decodes_what_the_env_encodes(name, view):
    """Round trip: the env encodes its state into attacker observations, :class:`AttackerView`
    decodes them, field by field equal to the state (and to the plan, computed here from the
    plan alone), every step of an episode in which half the attackers drive their robot."""
    plan = load_plan(name)
    B = 6
    env = BatchedEnv(plan=plan, batch_size=B, attacker_view=view, max_tasks=2)
    dec = AttackerView.of(plan)
    d_max = plan.scenario.d_max
    forbidden = plan.scenario.forbidden_polygons()
    out = env.reset(list(range(B)))
    rng = np.random.default_rng(1)
    seen_away = False
    while True:
        obs, st = out.attacker_obs, env.state
        assert dec.layout_for(obs.shape[-1]) is env.attacker_layout
        comp = st.compromised
        assert np.array_equal(dec.compromised(obs), comp)
        assert np.array_equal(dec.time(obs), st.t)
        assert np.array_equal(dec.engaged(obs) > 0.5, env.engaged)
        np.testing.assert_allclose(dec.positions(obs), st.pos, atol=1e-5)
        away, t_r, centre, radius = dec.deviation(obs)
        offsets, rows = dec.forbidden_offsets(obs), dec.events(obs)
        if view == "plan":
            planned = dec.planned(obs)
        else:
            with pytest.raises(ValueError, match="plan view only"):
                dec.planned(obs)
        for b in range(B):
            i = int(comp[b])
            if i < 0:  # no attacker: nothing of a robot to know
                assert not away[b] and np.all(offsets[b] == 0) and np.all(rows[b] == 0)
                continue
            rid = plan.robots[i].id
            me = st.pos[b, i]
            np.testing.assert_allclose(dec.position(obs, comp)[b], me, atol=1e-5)
            for f, poly in enumerate(forbidden):
                want = np.asarray(poly.closest_point(me)) - me
                np.testing.assert_allclose(offsets[b, f], want, atol=1e-4)
            r_at = int(st.regroup_at[b, i])
            assert bool(away[b]) == (r_at >= 0)
            if r_at >= 0:
                seen_away = True
                v = int(st.regroup_with[b, i])
                assert t_r[b] == r_at and radius[b] == pytest.approx(d_max)
                np.testing.assert_allclose(centre[b], plan.positions(plan.robots[v].id)[r_at])
            else:
                assert t_r[b] == 0 and np.all(centre[b] == 0) and radius[b] == 0
            events = sorted(plan.robots[i].events, key=lambda e: e.t)
            if view == "plan":
                np.testing.assert_allclose(planned[b], plan.positions(rid), atol=1e-5)
                want_rows = [_event_row(plan, rid, e) for e in plan.robots[i].events]
            else:
                later = [e for e in events if e.t > st.t[b]][:view]
                want_rows = [_event_row(plan, rid, e) for e in later]
            want = np.zeros_like(rows[b])
            if want_rows:
                want[: len(want_rows)] = want_rows
            np.testing.assert_allclose(rows[b], want, atol=1e-5)
        if out.done.all():
            break
        drive = np.r_[np.ones(B // 2), -np.ones(B - B // 2)]  # half drive, half stay honest
        out = env.step(None, np.c_[rng.uniform(-1, 1, (B, 2)), drive])
    if plan.scenario.tasks is not None and name.startswith("thesis_6_6"):
        assert seen_away  # the deviation block was met, not only its zeros


def test_attacker_view_is_built_once_per_plan():
    """One :class:`AttackerView` per plan content: the same object for the same plan, for
    another load of its file, and behind every env of it (``env.attacker_layout`` is its
    layout); another plan has its own."""
    plan = load_plan("thesis_4_5_1_admm")
    view = AttackerView.of(plan)
    assert AttackerView.of(plan) is view
    assert AttackerView.of(load_plan("thesis_4_5_1_admm")) is view  # same content
    assert view.layout(3) is view.layout(3) and view.layout("plan") is view.layout()
    a = BatchedEnv(plan=plan, batch_size=2, attacker_view=3)
    b = BatchedEnv(plan=load_plan("thesis_4_5_1_admm"), batch_size=5, attacker_view=3)
    assert a.attacker_layout is b.attacker_layout is view.layout(3)
    assert BatchedEnv(plan=plan, batch_size=1).attacker_layout is view.layout("plan")
    assert view.layout_for(view.layout(2).size) is view.layout(2)
    other = AttackerView.of(load_plan("thesis_6_6_admm"))
    assert other is not view and other.n == 5
    with pytest.raises(ValueError, match="no attacker view"):
        view.layout_for(view.layout().size + 1)
    with pytest.raises(ValueError, match="attacker_view must be"):
        view.layout(0)
    # no attacker: every decoder says so
    env = BatchedEnv(plan=plan, batch_size=3, compromised=None)
    obs = env.reset([0, 1, 2]).attacker_obs
    assert np.all(view.compromised(obs) == -1)
