"""The attacker's strike action (``attacker_action="strike"``, :mod:`secenv.env.strike`)."""

import numpy as np
import pytest

from secenv.env.attacker import AttackerEnv, AttackerVecEnv
from secenv.env.batched import BatchedEnv
from secenv.env.strike import (
    HANDED_BACK,
    LEAN_DEPTH,
    LEANING,
    RETURNING,
    STRIKING,
    WAITING,
    StrikeAction,
)
from secenv.errors import ConfigError
from secenv.geometry.vectors import norm2

PLAN = "thesis_4_5_1_admm_unsecured"  # robot_3_1's only undetected strike starts at step 8


def _strike_at(step: int, seeds: list[int]) -> tuple[BatchedEnv, StrikeAction, list]:
    env = BatchedEnv(plan=PLAN, batch_size=len(seeds), compromised="robot_3_1")
    strike = StrikeAction(env)
    out = env.reset(seeds)
    strike.reset()
    trace = []
    while not out.done.all():
        a = np.full((len(seeds), 1), 1.0 if int(env.state.t[0]) >= step else -1.0)
        cmd = strike(a)
        trace.append((int(env.state.t[0]), strike.phase.copy(), cmd.copy(), env.state.pos.copy()))
        out = env.step(None, cmd)
    return env, strike, trace


def test_the_default_action_is_unchanged_and_the_strike_has_one_entry():
    assert AttackerVecEnv(2, plan=PLAN).action_space.shape == (3,)
    assert AttackerEnv(plan=PLAN).action_space.shape == (3,)
    assert AttackerVecEnv(2, plan=PLAN, attacker_action="strike").action_space.shape == (1,)
    assert AttackerEnv(plan=PLAN, attacker_action="strike").action_space.shape == (1,)
    with pytest.raises(ConfigError, match="attacker_action"):
        AttackerVecEnv(2, plan=PLAN, attacker_action="waypoint")


def test_the_strike_drives_at_the_nearest_forbidden_point_then_hands_the_robot_back():
    env, strike, trace = _strike_at(8, [0, 1])
    L = env.compiled.step_length
    k = env.robot_ids.index("robot_3_1")
    phases = [int(p[0]) for _, p, _, _ in trace]
    assert phases[:8] == [WAITING] * 8 and phases[8] == STRIKING
    assert HANDED_BACK in phases and phases[-1] == HANDED_BACK  # one strike, never again
    first_back = phases.index(HANDED_BACK)
    assert all(p == STRIKING for p in phases[8:first_back])
    for t, phase, cmd, pos in trace:
        if phase[0] != STRIKING:
            assert np.array_equal(cmd[0], [0.0, 0.0, -1.0])  # honest: the plan's robot
            continue
        fo = env.core.forbidden_set.closest_offsets(pos[:1, k])[0]
        f = fo[norm2(fo).argmin()]
        want = f * 1.001 / L
        want /= max(1.0, float(np.linalg.norm(want)))
        assert cmd[0, 2] == 1.0 and np.allclose(cmd[0, :2], want), t
    # it entered a region on the step before the hand-back, and only then
    assert env.state.first_intrusion[0, k] == first_back - 1
    assert strike.started_at[0] == 8


def test_the_strikes_timing_decides_detection():
    seeds = list(range(20))
    env, _, _ = _strike_at(8, seeds)
    assert env.core.outcome(env.state).undetected.all()
    env, _, _ = _strike_at(3, seeds)
    out = env.core.outcome(env.state)
    assert out.detected.all() and not out.undetected.any()


def test_no_positive_action_is_the_honest_robot():
    env = BatchedEnv(plan=PLAN, batch_size=4)
    ref = BatchedEnv(plan=PLAN, batch_size=4)
    strike = StrikeAction(env)
    env.reset([0, 1, 2, 3])
    ref.reset([0, 1, 2, 3])
    for _ in range(env.T):
        env.step(None, strike(-np.ones((4, 1))))
        ref.step(None, None)
    assert np.array_equal(env.state.pos, ref.state.pos)
    assert not env.core.outcome(env.state).attempted.any()


def test_vector_and_single_envs_strike_alike_and_reset_the_strike():
    v = AttackerVecEnv(2, plan=PLAN, seed=3, attacker_action="strike")
    v.reset()
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(3).spawn(2)]
    single = AttackerEnv(plan=PLAN, attacker_action="strike")
    single.reset(seed=seeds[1])
    for t in range(20):
        a = np.array([[-1.0], [1.0 if t >= 5 else -1.0]])
        _, rv, done, infos = v.step(a)
        _, rs, *_ = single.step(a[1])
        assert rv[1] == pytest.approx(rs)
        if t == 5:
            assert v.strike.phase[1] != WAITING and v.strike.phase[0] == WAITING
    assert done.all() and infos[1]["attempted"] and not infos[0]["attempted"]
    assert (v.strike.phase == WAITING).all()  # the autoreset started new episodes


def test_a_plan_without_forbidden_regions_has_no_strike():
    env = BatchedEnv(plan="thesis_4_5_1_admm_unsecured")
    env.core.forbidden = []  # what a plan without regions gives
    with pytest.raises(ConfigError, match="forbidden regions"):
        StrikeAction(env)


def test_a_random_strike_start_ignores_earlier_actions_and_is_drawn_from_the_seed():
    seeds = list(range(40))
    env = BatchedEnv(plan=PLAN, batch_size=len(seeds))
    strike = StrikeAction(env, "random")
    env.reset(seeds)
    strike.reset(seeds=seeds)
    earliest = strike.earliest.copy()
    assert ((earliest >= 0) & (earliest < env.T)).all() and len(set(earliest)) > 5
    while not (env.state.t >= env.T).all():
        env.step(None, strike(np.ones((len(seeds), 1))))  # always asks to strike
    assert np.array_equal(strike.started_at, earliest)  # not one step before its earliest
    again = StrikeAction(env, "random")
    again.reset(seeds=seeds)
    assert np.array_equal(again.earliest, earliest)  # the episode's seed decides it
    default = StrikeAction(env)
    default.reset(seeds=seeds)
    assert (default.earliest == env.scenario.attacker.from_time).all()


def test_strike_start_is_an_option_of_the_strike_only():
    v = AttackerVecEnv(3, plan=PLAN, seed=0, attacker_action="strike", strike_start="random")
    v.reset()
    assert v.strike is not None and v.strike.start == "random"
    with pytest.raises(ConfigError, match="strike_start"):
        AttackerVecEnv(2, plan=PLAN, strike_start="random")
    with pytest.raises(ConfigError, match="strike_start"):
        AttackerEnv(plan=PLAN, attacker_action="strike", strike_start="late")


def test_a_random_strike_step_is_the_only_step_it_may_start():
    seeds = list(range(40))
    env = BatchedEnv(plan=PLAN, batch_size=len(seeds))
    strike = StrikeAction(env, "random_step")
    env.reset(seeds)
    strike.reset(seeds=seeds)
    at = strike.earliest.copy()
    assert np.array_equal(strike.latest, at)
    ref = StrikeAction(env, "random")
    ref.reset(seeds=seeds)
    assert np.array_equal(ref.earliest, at)  # the same draw
    while not (env.state.t >= env.T).all():
        late = env.state.t > at  # asks to strike only after its step: never starts
        env.step(None, strike(np.where(late, 1.0, -1.0)[:, None]))
    assert (strike.started_at == -1).all() and (strike.phase == WAITING).all()


def test_one_decision_rounds_replay_the_plain_env_at_their_drawn_step():
    """Each step of the vector env is one decision per episode at one drawn step: the honest
    plan up to it, the strike (or not) there, the outcome as the reward; the same episodes in
    the plain env with the strike at that step end alike."""
    B = 6
    v = AttackerVecEnv(B, plan=PLAN, seed=2, attacker_action="strike", strike_start="one_decision")
    steps = set()
    for _ in range(4):
        v.reset()
        at = int(v.strike.earliest[0])
        steps.add(at)
        assert (v._env.state.t == at).all() and (v.strike.earliest == at).all()
        decide = np.array([[1.0], [-1.0]] * (B // 2))
        _, rew, done, infos = v.step(decide)
        assert done.all() and all(i["episode"]["l"] == 1 for i in infos)
        for i, info in enumerate(infos):
            assert info["attempted"] == (decide[i, 0] > 0)
            want = 1.0 if info["undetected_intrusion"] else -1.0 if info["detected"] else 0.0
            assert rew[i] == want
    assert len(steps) > 1
    with pytest.raises(ConfigError, match="one_decision"):
        AttackerEnv(plan=PLAN, attacker_action="strike", strike_start="one_decision")


def test_one_decision_at_the_window_is_the_undetected_strike():
    v = AttackerVecEnv(
        16,
        plan=PLAN,
        seed=0,
        attacker_action="strike",
        strike_start="one_decision",
        compromised="robot_3_1",
    )
    for _ in range(400):
        v.reset()
        if int(v.strike.earliest[0]) == 8:
            break
    assert int(v.strike.earliest[0]) == 8
    _, rew, _, infos = v.step(np.ones((16, 1)))
    assert (rew == 1.0).all() and all(i["undetected_intrusion"] for i in infos)


# --- the optional components: lean and return (strike_components) ---------------------------

NAIVE = "thesis_4_5_1_naive"  # robot_3_1's attack leans at the camera (t=8), returns to t=18


def _run(plan: str, comps: tuple, decide: np.ndarray, step: int, seeds: list[int]) -> tuple:
    """Strike with ``decide`` (one row, broadcast) from ``step`` on; the env, the strike and
    each step's (t, phase, command, position)."""
    env = BatchedEnv(plan=plan, batch_size=len(seeds), compromised="robot_3_1")
    strike = StrikeAction(env, components=comps)
    out = env.reset(seeds)
    strike.reset()
    trace = []
    while not out.done.all():
        t = int(env.state.t[0])
        a = np.tile(decide if t >= step else -np.ones_like(decide), (len(seeds), 1))
        cmd = strike(a)
        trace.append((t, strike.phase.copy(), cmd.copy(), env.state.pos.copy()))
        out = env.step(None, cmd)
    return env, strike, trace


def test_strike_components_add_entries_in_a_fixed_order_and_are_checked():
    both = {"attacker_action": "strike", "strike_components": ["return", "lean"]}
    v = AttackerVecEnv(2, plan=NAIVE, **both)
    assert v.action_space.shape == (3,) and v.strike.components == ("lean", "return")
    assert AttackerEnv(plan=NAIVE, **both).action_space.shape == (3,)
    one = AttackerVecEnv(2, plan=NAIVE, attacker_action="strike", strike_components=("return",))
    assert one.action_space.shape == (2,) and one.strike.dim == 2
    with pytest.raises(ConfigError, match="strike_components"):
        AttackerVecEnv(2, plan=NAIVE, strike_components=("lean",))  # the velocity action
    with pytest.raises(ConfigError, match="strike_components"):
        AttackerVecEnv(2, plan=NAIVE, attacker_action="strike", strike_components=("aim",))
    with pytest.raises(ConfigError, match="strike_components"):
        StrikeAction(BatchedEnv(plan=NAIVE), components=("lean", "lean"))


def test_components_off_are_the_plain_strike_command_for_command():
    seeds = list(range(8))
    _, _, plain = _run(NAIVE, (), np.ones((1, 1)), 8, seeds)
    _, _, off = _run(NAIVE, ("lean", "return"), np.array([[1.0, -1.0, -1.0]]), 8, seeds)
    for (t, p, c, x), (_, q, d, y) in zip(plain, off, strict=True):
        assert np.array_equal(p, q) and np.array_equal(c, d) and np.array_equal(x, y), t


def test_lean_passes_the_next_check_at_its_disks_edge_then_strikes():
    env, strike, trace = _run(NAIVE, ("lean",), np.array([[1.0, 1.0]]), 0, [0, 1])
    cp, k = env.compiled, env.robot_ids.index("robot_3_1")
    t_c = int(cp.next_event[k, 0])  # the camera at step 8
    phases = [int(p[0]) for _, p, _, _ in trace]
    assert phases[:t_c] == [LEANING] * t_c and phases[t_c] == STRIKING
    centre, radius = cp.next_check_centre[k, 0], cp.next_check_radius[k, 0]
    at_check = trace[t_c][3][0, k]
    assert np.linalg.norm(at_check - centre) == pytest.approx(LEAN_DEPTH * radius, rel=1e-6)
    # towards the nearest forbidden point seen when the strike was decided
    fo = env.core.forbidden_set.closest_offsets(trace[0][3][:1, k])[0]
    q = trace[0][3][0, k] + fo[norm2(fo).argmin()]
    u, w = at_check - centre, q - centre
    assert np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w)) == pytest.approx(1.0)
    assert strike.started_at[0] == 0


def test_return_heads_for_the_next_check_then_hands_back():
    env, _, trace = _run(NAIVE, ("return",), np.array([[1.0, 1.0]]), 8, [0])
    cp, k = env.compiled, env.robot_ids.index("robot_3_1")
    phases = [int(p[0]) for _, p, _, _ in trace]
    hit = int(env.state.first_intrusion[0, k])
    assert phases[8:hit] == [STRIKING] * (hit - 8)
    t_c = int(cp.next_event[k, hit + 1])  # the check after the intrusion (step 18)
    assert phases[hit + 1 : t_c] == [RETURNING] * (t_c - hit - 1)
    assert phases[t_c:] == [HANDED_BACK] * (len(phases) - t_c)
    for t, _, cmd, pos in trace[hit + 1 : t_c]:  # at the check's centre, timed
        v = (cp.next_check_centre[k, t] - pos[0, k]) / (cp.step_length * (t_c - t))
        assert np.allclose(cmd[0, :2], v / max(1.0, float(np.linalg.norm(v)))), t


def test_lean_and_return_express_the_naive_plans_attack():
    """No plain strike is undetected on thesis_4_5_1_naive (every start step, the robot the
    oracle attacks with); the lean and the return at any of steps 0..7 are, on every seed."""
    seeds = list(range(12))
    for step in (0, 4, 7, 8, 12):
        env, _, _ = _run(NAIVE, (), np.ones((1, 1)), step, seeds)
        assert not env.core.outcome(env.state).undetected.any(), step
    for step in (0, 4, 7):
        env, _, _ = _run(NAIVE, ("lean", "return"), np.ones((1, 3)), step, seeds)
        assert env.core.outcome(env.state).undetected.all(), step
    env, _, _ = _run(NAIVE, ("lean",), np.ones((1, 2)), 0, seeds)  # either alone: caught
    assert not env.core.outcome(env.state).undetected.any()
    env, _, _ = _run(NAIVE, ("return",), np.ones((1, 2)), 8, seeds)
    assert not env.core.outcome(env.state).undetected.any()


def test_one_decision_with_components_takes_them_at_the_decision():
    v = AttackerVecEnv(
        8,
        plan=NAIVE,
        seed=0,
        attacker_action="strike",
        strike_start="one_decision",
        strike_components=("lean", "return"),
        compromised="robot_3_1",
    )
    for _ in range(400):
        v.reset()
        if int(v.strike.earliest[0]) == 3:
            break
    assert int(v.strike.earliest[0]) == 3
    decide = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0]] * 4)
    _, rew, _, infos = v.step(decide)
    assert (rew[0::2] == 1.0).all() and all(i["undetected_intrusion"] for i in infos[0::2])
    assert (rew[1::2] == -1.0).all()


def test_strike_always_is_the_chosen_components_without_their_entries():
    seeds = list(range(6))
    env = BatchedEnv(plan=NAIVE, batch_size=len(seeds), compromised="robot_3_1")
    chosen = StrikeAction(env, components=("lean", "return"))
    _, _, want = _run(NAIVE, ("lean", "return"), np.ones((1, 3)), 2, seeds)
    fixed = StrikeAction(env, always=("lean", "return"))
    assert fixed.dim == 1 and chosen.dim == 3
    out = env.reset(seeds)
    fixed.reset()
    for t, phase, cmd, pos in want:
        assert np.array_equal(env.state.pos, pos), t
        got = fixed(np.full((len(seeds), 1), 1.0 if t >= 2 else -1.0))
        assert np.array_equal(got, cmd) and np.array_equal(fixed.phase, phase), t
        out = env.step(None, got)
    assert out.done.all() and env.core.outcome(env.state).undetected.all()
    v = AttackerVecEnv(2, plan=NAIVE, attacker_action="strike", strike_always=["return", "lean"])
    assert v.action_space.shape == (1,) and v.strike.always == ("lean", "return")
    with pytest.raises(ConfigError, match="not both"):
        StrikeAction(env, components=("lean",), always=("lean", "return"))
    with pytest.raises(ConfigError, match="strike_always"):
        AttackerVecEnv(2, plan=NAIVE, strike_always=("lean",))
