"""Generated worlds: valid, secure (or vulnerable) as promised, the same for the same seed."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.security import audit
from secenv.worlds import departure_probe_world, random_world, vulnerable_world


@pytest.mark.parametrize("seed", range(4))
def test_random_worlds_are_secure_valid_and_seeded(seed):
    plan = random_world(seed, tasks="poisson" if seed % 2 else "scripted")
    assert not plan.check() and audit(plan).secure
    assert any(t.robots >= 2 for t in plan.scenario.teams)
    assert random_world(seed, tasks="poisson" if seed % 2 else "scripted").digest() == plan.digest()
    assert random_world(seed + 100).digest() != plan.digest()


def test_probe_and_vulnerable_worlds():
    probe = departure_probe_world(3)
    assert audit(probe).secure and probe.metadata["generator"]["t_depart"] >= 4
    vul = vulnerable_world(3)
    assert any(w.status == "vulnerable" for w in audit(vul).windows)
    assert vul.scenario.tasks is None
    with pytest.raises(ValueError, match="tasks"):
        random_world(0, tasks="burst")


@settings(max_examples=5, deadline=None)
@given(
    st.integers(0, 10**6),
    st.one_of(st.none(), st.integers(1, 3)),
    st.one_of(st.none(), st.integers(1, 3)),
    st.booleans(),
)
def test_generated_worlds_validate_repeat_and_audit_like_brute_force(seed, teams, per, vul):
    """Any seed and size: the world validates (speed, bounds, obstacles, regions: the plan's
    own check and no planned path in a forbidden region), the same seed gives the same world,
    and the audit's labels agree with a brute-force grid search of attacks: every robot the
    search can attack has a vulnerable window (the audit misses nothing), and on vulnerable
    worlds the search finds the attack the audit reports."""
    from secenv.scenario import Scenario
    from secenv.security import plan_intrusions
    from tests.brute_force import grid_attack

    plan = vulnerable_world(seed) if vul else random_world(seed, teams=teams, robots_per_team=per)
    again = vulnerable_world(seed) if vul else random_world(seed, teams=teams, robots_per_team=per)
    assert again.digest() == plan.digest()
    assert not plan.check() and not plan_intrusions(plan)
    Scenario.from_dict(plan.scenario.to_dict(), source="roundtrip")  # the scenario validates
    if not vul and teams is not None:
        assert len(plan.scenario.teams) == teams
    if not vul and per is not None:
        assert all(t.robots == per for t in plan.scenario.teams)
    report = audit(plan)
    labelled = {w.robot for w in report.vulnerable}
    found = {r for r in plan.robot_ids if grid_attack(plan, r) is not None}
    assert found <= labelled  # brute force finds nothing the audit calls safe
    assert bool(labelled) == vul  # random worlds are secure, vulnerable ones are not
    if vul:
        assert found, "the brute-force search found none of the audit's attacks"


@settings(max_examples=6, deadline=None)
@given(
    st.integers(0, 10**6),
    st.sampled_from([6.0, 10.0, 16.0]),
    st.one_of(st.none(), st.integers(6, 30)),
    st.one_of(st.none(), st.integers(0, 5)),
    st.one_of(st.none(), st.integers(0, 3)),
    st.booleans(),
    st.sampled_from([0.0, 0.7, 1.0]),
)
def test_world_knobs_are_honoured_and_the_fast_plan_is_valid(
    seed, size, horizon, forbidden, obstacles, cameras, meet
):
    """Any knobs: the world has the bounds, horizon and at most the boxes asked for, no
    cameras when asked, no co-observation when teams never meet; its plan (the generator's
    keyframe plan, the fast one) keeps speed and bounds and touches no region; it audits
    secure, and the brute-force attack search agrees; the same knobs give the same world."""
    from secenv.security import plan_intrusions
    from tests.brute_force import grid_attack

    knobs = dict(size=size, horizon=horizon, forbidden=forbidden, obstacles=obstacles)
    knobs.update(cameras=cameras, meet=meet)
    plan = random_world(seed, teams=2, **knobs)
    assert random_world(seed, teams=2, **knobs).digest() == plan.digest()
    sc = plan.scenario
    assert [list(b) for b in sc.bounds] == [[0.0, 0.0], [size, size]]
    if horizon is not None:
        assert sc.horizon == horizon
    if forbidden is not None:
        assert len(sc.forbidden) <= forbidden
    assert len(sc.obstacles) <= (1 if obstacles is None else obstacles)
    if not cameras:
        assert not sc.cameras
    if meet == 0.0:
        assert not sc.schedule
    X = plan.trajectories
    steps = np.linalg.norm(np.diff(X, axis=1), axis=2)
    assert steps.max() <= sc.step_length + 1e-9
    assert X.min() >= 0.0 and X.max() <= size
    assert not plan.check() and not plan_intrusions(plan)
    assert audit(plan).secure
    assert all(grid_attack(plan, r) is None for r in plan.robot_ids)
    assert plan.metadata["generator"].get("knobs", {}).keys() <= set(knobs)


def test_world_knobs_refuse_bad_values_and_ask_for_more_boxes():
    for bad, match in (
        ({"size": 2.0}, "size"),
        ({"horizon": 3}, "horizon"),
        ({"forbidden": -1}, "forbidden"),
        ({"obstacles": True}, "obstacles"),
        ({"cameras": 1}, "cameras"),
        ({"meet": 1.5}, "meet"),
    ):
        with pytest.raises(ValueError, match=match):
            random_world(0, **bad)
    # asking for boxes gives more of them than the default draw (1 to 3), on the same seeds
    # (seed 1 draws none; a world whose windows reach everywhere takes none however asked)
    assert len(random_world(1).scenario.forbidden) == 0
    assert len(random_world(1, forbidden=5).scenario.forbidden) == 5
    none = random_world(1, forbidden=0, obstacles=0, cameras=False)
    assert not none.scenario.forbidden and not none.scenario.obstacles
    vul = vulnerable_world(2, size=14.0, horizon=16)
    assert vul.scenario.horizon == 16 and vul.scenario.bounds[1][0] == 14.0
    assert any(w.status == "vulnerable" for w in audit(vul).windows)


def test_speed_and_camera_gap_knobs():
    """``speed``: every leg at the speed asked for (legs clipped at the margin slower), each
    team's own within a range; ``camera_gap``: cameras of one trajectory that many steps
    apart; the default family is what it was (no knobs in its metadata); bad values refused."""
    plan = random_world(3, speed=0.95, teams=2, camera_gap=(1, 1))
    L = plan.scenario.step_length
    steps = np.linalg.norm(np.diff(plan.trajectories, axis=1), axis=2)
    assert steps.max() <= 0.95 * L + 1e-9 and np.median(steps) > 0.9 * L
    assert plan.metadata["generator"]["knobs"] == {"speed": 0.95, "camera_gap": (1, 1)}
    by_team: dict[int, list[int]] = {}
    for c in plan.scenario.cameras:
        by_team.setdefault(c.teams[0], []).extend(c.times)
    assert by_team and all(np.all(np.diff(sorted(t)) == 1) for t in by_team.values())
    ranged = random_world(4, speed=(0.9, 1.0), teams=3)
    per_team = np.linalg.norm(np.diff(ranged.trajectories, axis=1), axis=2).max(axis=1)
    assert np.all(per_team <= 1.0 * L + 1e-9) and np.median(per_team) >= 0.9 * L - 1e-9
    assert "knobs" not in random_world(3).metadata["generator"]
    for bad, match in (
        ({"speed": 1.5}, "speed"),
        ({"speed": (0.9, 0.5)}, "speed"),
        ({"camera_gap": (0, 2)}, "camera_gap"),
        ({"camera_gap": 3}, "camera_gap"),
    ):
        with pytest.raises(ValueError, match=match):
            random_world(0, **bad)
    with pytest.raises(ValueError, match="watch"):
        vulnerable_world(0, watch=(1, 0))


def test_watched_family_and_its_secured_twin():
    """The ``watched`` family: a vulnerable world with watch cameras at the planned positions
    just after each close approach to the target (so the audit still finds an attack), fast
    teams; its secured twin audits secure; ``family`` makes both and names the twin."""
    from secenv.geometry.polygon import signed_distance
    from secenv.worlds import WATCH_RANGE, family, secured_twin, watched_world

    plan = watched_world(5000)
    sc = plan.scenario
    watch = [c for c in sc.cameras if c.name.startswith("watch_")]
    assert watch and all(WATCH_RANGE[0] <= c.range <= WATCH_RANGE[1] for c in watch)
    target = next(f for f in sc.forbidden if f.name == "target")
    for c in watch:
        team, t = c.teams[0] - 1, c.times[0]
        d = signed_distance(np.asarray(target.vertices), plan.trajectories[team])
        assert 1 <= t - int(np.argmin(d)) <= 4  # gap 1, a run of 4
        assert np.allclose(c.position, plan.trajectories[team, t])
    assert any(w.status == "vulnerable" for w in audit(plan).windows)
    assert plan.metadata["generator"]["watch"] == [1, 4]
    assert secured_twin("watched") == "watched_secured" and secured_twin("vulnerable") == "secured"
    (twin,) = family("watched_secured", 5000, 1)
    assert audit(twin).secure and not any(f.name == "target" for f in twin.scenario.forbidden)
