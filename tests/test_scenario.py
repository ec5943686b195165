import numpy as np
import pytest
import yaml

from secenv.scenario import SCENARIO_DIR, Scenario, ScenarioError, load_scenario

GOOD = """
name: tiny
bounds: [[0, 0], [8, 8]]
horizon: 20
v_max: 0.5
d_max: 1.0
obstacles:
  - {name: wall, vertices: [[3, 3], [5, 3], [5, 4], [3, 4]]}
forbidden:
  - {name: zone, vertices: [[6, 6], [6, 7], [7, 7], [7, 6]]}   # clockwise on purpose
teams:
  - {start: [1, 1], goal: [1, 7]}
  - {start: [7, 1], goal: [4, 7], robots: 2}
schedule:
  - {teams: [1, 2], t: 8}
cameras:
  - {name: cam, position: [2, 5], range: 1.0, times: [8], teams: [1]}
tasks: {kind: poisson, rate: 0.1, radius: 0.3, lifetime: 5}
"""


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenarios_load(path):
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert len(sc.field_points()) > 0
    # the embedded form round-trips exactly
    assert Scenario.from_dict(sc.to_dict()).digest() == sc.digest()


def test_good_scenario_and_derived_values(write):
    sc = load_scenario(write("s.yaml", GOOD))
    assert sc.robot_ids() == ["robot_1_1", "robot_2_1", "robot_2_2"]
    assert sc.step_length == 0.5 and sc.goal_radius == 1.0
    v = np.array(sc.forbidden[0].vertices)
    x, y = v[:, 0], v[:, 1]
    assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # normalized to CCW
    assert sc.field_points().shape == (64, 2)
    assert load_scenario("thesis_4_5_1").name == "thesis_4_5_1"  # by name


def test_thesis_numbers():
    s34 = load_scenario("thesis_3_4_free")
    assert (s34.bounds, s34.v_max, s34.field.sigma_c, s34.field.sensing_range) == (
        [[0, 0], [10, 10]],
        0.5,
        1.0,
        3.0,
    )
    assert len(s34.teams) == 3 and not s34.forbidden
    assert len(load_scenario("thesis_3_4_forbidden").forbidden) == 2
    s45 = load_scenario("thesis_4_5")
    assert [(c.teams, c.t) for c in s45.schedule] == [([1, 2], 40), ([1, 3], 70)]
    assert s45.waypoints[0].position == [7.0, 7.0]
    s451 = load_scenario("thesis_4_5_1")
    assert s451.horizon == 20 and s451.bounds == [[0, 0], [8, 8]]
    assert [o.name for o in s451.obstacles] == ["zone1"]
    assert [f.name for f in s451.forbidden] == ["zone2", "zone3"]
    assert [(c.teams, c.t) for c in s451.schedule] == [([1, 2], 8), ([1, 2], 14), ([2, 3], 18)]
    assert s451.cameras[0].teams == [3] and s451.cameras[0].times == [8]
    s66 = load_scenario("thesis_6_6")
    assert [t.robots for t in s66.teams] == [3, 1, 1]
    assert sorted({t.t for t in s66.tasks.items}) == [4, 15]


def _mutate(text_edit):
    data = yaml.safe_load(GOOD)
    text_edit(data)
    return yaml.safe_dump(data)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d.update(colour="red"), "colour: Extra inputs are not permitted"),
        (lambda d: d["teams"][0].update(speed=1), "teams[0].speed: Extra inputs"),
        (lambda d: d.update(v_max=float("nan")), "v_max: Input should be a finite number"),
        (lambda d: d.update(d_max=float("inf")), "d_max: Input should be a finite number"),
        (lambda d: d.update(v_max="0.5"), "v_max: Input should be a valid number"),
        (lambda d: d.update(v_max=True), "v_max: Input should be a valid number"),
        (lambda d: d.update(horizon=20.5), "horizon: Input should be a valid integer"),
        (lambda d: d.update(v_max=-1), "v_max: Input should be greater than 0"),
        (
            lambda d: d["forbidden"][0].update(
                vertices=[[6, 6], [7, 6], [6.5, 6.2], [7, 7], [6, 7]]
            ),
            "forbidden[0].vertices: polygon is not convex",
        ),
        (
            lambda d: d["obstacles"][0].update(vertices=[[3, 3], [4, 3], [5, 3]]),
            "obstacles[0].vertices: polygon is degenerate",
        ),
        (
            lambda d: d["forbidden"][0].update(vertices=[[6, 6], [9, 6], [9, 7], [6, 7]]),
            "forbidden[0].vertices: vertex 1 [9.0, 6.0] is outside the bounds",
        ),
        (
            lambda d: d["teams"][0].update(start=[3.5, 3.5]),
            "teams[0].start: [3.5, 3.5] lies inside obstacle 'wall'",
        ),
        (
            lambda d: d["schedule"].append({"teams": [1, 3], "t": 4}),
            "schedule[1].teams: team 3 does not exist",
        ),
        (
            lambda d: d["schedule"].append({"teams": [1, 2], "t": 40}),
            "schedule[1].t: 40 is after the horizon 20",
        ),
        (lambda d: d["cameras"][0].update(teams=[5]), "cameras[0].teams: team 5 does not exist"),
        (lambda d: d.update(tasks={"kind": "sometimes"}), "tasks"),
        (
            lambda d: d.update(tasks={"kind": "poisson", "rate": 1.0, "area": [[0, 0], [9, 9]]}),
            "tasks.area: [[0.0, 0.0], [9.0, 9.0]] is not inside the bounds",
        ),
        (lambda d: d.update(attacker={"robots": ["robot_9_1"]}), "attacker.robots: unknown robot"),
        (lambda d: d.pop("teams"), "teams: Field required"),
    ],
)
def test_bad_scenarios_name_the_field(write, edit, expected):
    with pytest.raises(ScenarioError) as err:
        load_scenario(write("bad.yaml", _mutate(edit)))
    assert expected in str(err.value)
    assert "bad.yaml" in str(err.value)


def test_nan_written_in_yaml_is_rejected(write):
    with pytest.raises(ScenarioError, match="v_max: Input should be a finite number"):
        load_scenario(write("nan.yaml", GOOD.replace("v_max: 0.5", "v_max: .nan")))


def test_duplicate_keys_are_rejected(write):
    with pytest.raises(ScenarioError, match="duplicate key 'horizon'") as err:
        load_scenario(write("dup.yaml", GOOD.replace("horizon: 20", "horizon: 20\nhorizon: 30")))
    assert "line" in str(err.value)


def test_malformed_yaml(write):
    with pytest.raises(ScenarioError, match="malformed YAML"):
        load_scenario(write("broken.yaml", "name: [unclosed\nbounds: {"))
    with pytest.raises(ScenarioError, match="must be a mapping"):
        load_scenario(write("list.yaml", "- 1\n- 2\n"))


def test_unknown_name_lists_shipped():
    with pytest.raises(ScenarioError, match="thesis_4_5_1"):
        load_scenario("no_such_world")
