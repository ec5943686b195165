"""Fault injection: every bad input, option or output path ends with a one-line error and the
documented exit code (secenv.errors), leaves nothing partial behind, and no loader hangs or
raises anything but an InputError on corrupt files (hypothesis)."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baselines.attackers.ppo import TrainingConfig
from secenv.cli import main, plan_names
from secenv.errors import ConfigError, InputError
from secenv.inputs import MAX_INPUT_BYTES
from secenv.plan import load_plan
from secenv.scenario import load_scenario
from tests.conftest import ROOT, raise_in_a_command

PLANS = ROOT / "configs" / "plans"
SCENARIOS = ROOT / "configs" / "scenarios"
UNSECURED = PLANS / "thesis_4_5_1_admm_unsecured.json"
SCENARIO = SCENARIOS / "thesis_4_5_1.yaml"
DEFAULT_CONFIG = ROOT / "configs" / "training" / "default.yaml"


def _plan_json(**change) -> str:
    data = json.loads(UNSECURED.read_text())
    for k, v in change.items():
        data[k] = v
    return json.dumps(data)


def _plan_text(old: str, new: str) -> str:
    text = UNSECURED.read_text()
    assert old in text
    return text.replace(old, new, 1)


def _scenario_text(old: str, new: str) -> str:
    text = SCENARIO.read_text()
    assert old in text
    return text.replace(old, new, 1)


def _config_text(old: str, new: str) -> str:
    text = DEFAULT_CONFIG.read_text()
    assert old in text, old
    return text.replace(old, new, 1)


def _plan_edit(edit) -> str:
    """The unsecured plan's JSON after ``edit(data)`` (in place)."""
    data = json.loads(UNSECURED.read_text())
    edit(data)
    return json.dumps(data)


def _set_event(key, value):
    def edit(d):
        d["robots"][0]["events"][1][key] = value

    return edit


def _set_robot(key, value):
    def edit(d):
        d["robots"][0][key] = value

    return edit


def _saved_then_changed() -> str:
    data = load_plan(UNSECURED).to_file_dict()
    data["trajectories"][0][3][0] += 0.25
    return json.dumps(data)


def _extra_robot(d):
    d["robots"].append({**d["robots"][0], "id": "robot_1_2"})


PLAN_EDITS = [
    ("plan-forbidden-deleted", lambda d: d["scenario"].update(forbidden=[]), "differs in"),
    ("plan-scenario-horizon", lambda d: d["scenario"].update(horizon=21), "horizon"),
    ("plan-event-t-float", _set_event("t", 8.9), "expected an integer"),
    ("plan-event-t-string", _set_event("t", "8"), "expected an integer"),
    ("plan-event-t-bool", _set_event("t", False), "expected an integer"),
    ("plan-event-t-huge", _set_event("t", 10**30), "time outside"),
    ("plan-event-kind", _set_event("kind", "teleport"), "unknown kind"),
    ("plan-event-kind-number", _set_event("kind", 3), "must be strings"),
    ("plan-event-extra-key", _set_event("when", 3), "keys must be"),
    ("plan-event-verifier", _set_event("verifier", 5), "must be strings"),
    ("plan-team-string", _set_robot("team", "1"), "expected an integer"),
    ("plan-team-float", _set_robot("team", 1.9), "expected an integer"),
    ("plan-team-missing", _set_robot("team", 7), "team 7 does not exist"),
    ("plan-robot-extra-key", _set_robot("colour", "red"), "unknown keys"),
    ("plan-robot-id-number", _set_robot("id", 11), "expected a string"),
    ("plan-robot-id-unknown", _set_robot("id", "bot_1_1"), "not in the scenario"),
    ("plan-robot-events-map", _set_robot("events", {}), "expected a list"),
    ("plan-robot-route-shape", _set_robot("route", [[0.0, 0.0]]), "route"),
    ("plan-robot-extra", _extra_robot, "not in the scenario"),
    ("plan-robot-not-map", lambda d: d["robots"].append(3), "expected a mapping"),
    ("plan-unknown-top-key", lambda d: d.update(extra=1), "unknown keys"),
    ("plan-format", lambda d: d.update(format="secenv.plan/9"), "unsupported plan format"),
    ("plan-trajectory-shape", lambda d: d.update(trajectories=[[0, 0]]), "trajectories"),
    ("plan-trajectory-string", lambda d: d.update(trajectories="abc"), "trajectories"),
]


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join(['*' + chr(97 + k)] * 9)}]\n" for k in range(8)
)

#: Corrupt input files: (id, file name, content (str or bytes), command kind, message).
#: kind: "plan" (secenv audit FILE), "scenario" (secenv plan FILE), "config" (secenv train).
CORRUPT: list[tuple[str, str, str | bytes, str, str]] = [
    ("plan-binary", "p.json", bytes(range(256)) * 4, "plan", "not UTF-8 text"),
    ("plan-latin1", "p.json", '{"name": "caf\xe9"}'.encode("latin-1"), "plan", "not UTF-8"),
    ("plan-utf16", "p.json", UNSECURED.read_text().encode("utf-16"), "plan", "not UTF-8"),
    ("plan-empty", "p.json", "", "plan", "not valid JSON"),
    ("plan-truncated", "p.json", UNSECURED.read_text()[:500], "plan", "not valid JSON"),
    ("plan-nested", "p.json", "[" * 20000 + "]" * 20000, "plan", "nested deeper"),
    ("plan-nested-dict", "p.json", '{"a":' * 5000 + "1" + "}" * 5000, "plan", "nested deeper"),
    ("plan-list", "p.json", "[1, 2, 3]", "plan", ""),
    ("plan-null", "p.json", "null", "plan", ""),
    ("plan-string", "p.json", '"plan"', "plan", ""),
    ("plan-nan", "p.json", _plan_text('"dt"', '"x": NaN, "dt"'), "plan", "non-finite"),
    ("plan-inf-literal", "p.json", _plan_text('"dt"', '"x": 1e999, "dt"'), "plan", "not finite"),
    (
        "plan-duplicate-key",
        "p.json",
        _plan_text('"format"', '"format": 1, "format"'),
        "plan",
        "duplicate key",
    ),
    ("plan-no-robots", "p.json", _plan_json(robots=[]), "plan", "robot"),
    ("plan-robots-not-list", "p.json", _plan_json(robots={"a": 1}), "plan", "robots"),
    ("plan-metadata-list", "p.json", _plan_json(metadata=[1, 2]), "plan", "metadata"),
    ("plan-no-scenario", "p.json", _plan_json(scenario=None), "plan", "scenario"),
    ("plan-scenario-number", "p.json", _plan_json(scenario=7), "plan", "scenario"),
    (
        "plan-scenario-missing-file",
        "p.json",
        _plan_json(scenario="nope/none.yaml"),
        "plan",
        "scenario",
    ),
    ("plan-digest-mismatch", "p.json", _saved_then_changed(), "plan", "does not match its digest"),
    *[(name, "p.json", _plan_edit(edit), "plan", msg) for name, edit, msg in PLAN_EDITS],
    ("plan-yaml-bomb", "p.yaml", BOMB, "plan", "expands to more than"),
    ("plan-yaml-deep", "p.yaml", "a: " + "[" * 100 + "]" * 100 + "\n", "plan", "nested deeper"),
    ("plan-yaml-tab", "p.yaml", "a:\n\t- 1\n", "plan", "malformed YAML"),
    ("plan-yaml-dup", "p.yaml", "a: 1\na: 2\n", "plan", "duplicate key"),
    ("plan-yaml-binary", "p.yaml", b"\xff\xfe\x00\x01" * 50, "plan", "not UTF-8"),
    ("plan-missing-file", "missing.json", None, "plan", "cannot read"),
    ("scenario-binary", "s.yaml", bytes(range(256)) * 4, "scenario", "not UTF-8"),
    ("scenario-utf16", "s.yaml", SCENARIO.read_text().encode("utf-16"), "scenario", "not UTF-8"),
    ("scenario-empty", "s.yaml", "", "scenario", ""),
    ("scenario-bomb", "s.yaml", BOMB, "scenario", "expands to more than"),
    (
        "scenario-deep",
        "s.yaml",
        "a: " + "[" * 2000 + "]" * 2000 + "\n",
        "scenario",
        "nested deeper",
    ),
    ("scenario-flow-deep", "s.yaml", "{a: " * 500 + "1" + "}" * 500, "scenario", "nested deeper"),
    (
        "scenario-dup",
        "s.yaml",
        SCENARIO.read_text() + "\nhorizon: 9\n",
        "scenario",
        "duplicate key",
    ),
    (
        "scenario-base60",
        "s.yaml",
        _scenario_text("horizon: 20", "horizon: 1:00"),
        "scenario",
        "horizon",
    ),
    (
        "scenario-horizon-float",
        "s.yaml",
        _scenario_text("horizon: 20", "horizon: 8.9"),
        "scenario",
        "horizon",
    ),
    (
        "scenario-horizon-string",
        "s.yaml",
        _scenario_text("horizon: 20", 'horizon: "20"'),
        "scenario",
        "horizon",
    ),
    (
        "scenario-horizon-bool",
        "s.yaml",
        _scenario_text("horizon: 20", "horizon: true"),
        "scenario",
        "horizon",
    ),
    (
        "scenario-horizon-huge",
        "s.yaml",
        _scenario_text("horizon: 20", "horizon: 1000000000"),
        "scenario",
        "horizon",
    ),
    (
        "scenario-vmax-negative",
        "s.yaml",
        _scenario_text("v_max: 0.5", "v_max: -7"),
        "scenario",
        "v_max",
    ),
    (
        "scenario-vmax-nan",
        "s.yaml",
        _scenario_text("v_max: 0.5", "v_max: .nan"),
        "scenario",
        "v_max",
    ),
    (
        "scenario-unknown-key",
        "s.yaml",
        SCENARIO.read_text() + "\nhorizn: 3\n",
        "scenario",
        "horizn",
    ),
    ("scenario-list", "s.yaml", "- 1\n- 2\n", "scenario", ""),
    (
        "scenario-planner-size",
        "s.yaml",
        _scenario_text("horizon: 20", "horizon: 2000").replace("spacing: 1.0", "spacing: 0.01"),
        "scenario",
        "too large for the ADMM planner",
    ),
    *[
        (f"scenario-{name}", "s.yaml", _scenario_text(old, new), "scenario", msg)
        for name, old, new, msg in [
            (
                "duplicate-camera",
                "cameras:\n",
                "cameras:\n  - {name: checkpoint, position: "
                "[5.0, 4.0], range: 0.5, times: [9], teams: [3]}\n",
                "duplicate names",
            ),
            ("duplicate-forbidden", "{name: zone3,", "{name: zone2,", "duplicate names"),
            ("robots-million", "robots: 1}", "robots: 1000000}", "robots"),
            ("field-spacing", "spacing: 1.0", "spacing: 0.0001", "field points"),
            ("dmax-negative", "d_max: 0.5", "d_max: -1", "d_max"),
            ("dt-zero", "dt: 1.0", "dt: 0", "dt"),
            ("bounds-inverted", "[[0.0, 0.0], [8.0, 8.0]]", "[[8.0, 8.0], [0.0, 0.0]]", "bounds"),
            ("start-outside", "start: [1.5, 0.5]", "start: [-3.0, 0.5]", "outside the bounds"),
            ("start-in-obstacle", "start: [4.0, 0.5]", "start: [4.0, 3.5]", "inside"),
            ("schedule-team", "teams: [2, 3], t: 18", "teams: [2, 9], t: 18", "does not exist"),
            ("schedule-late", "teams: [2, 3], t: 18", "teams: [2, 3], t: 99", "after the horizon"),
            ("camera-late", "times: [8]", "times: [80]", "after the horizon"),
            ("camera-team", "teams: [3]}", "teams: [7]}", "does not exist"),
            ("attacker-robot", "robots: null", "robots: [robot_9_1]", "unknown robot"),
            ("attacker-late", "from_time: 0", "from_time: 50", "after the horizon"),
            (
                "vertices-short",
                "[[7.2, 2.5], [7.9, 2.5], [7.9, 4.0], [7.2, 4.0]]",
                "[[7.2, 2.5], [7.9, 2.5]]",
                "vertices",
            ),
            ("horizon-zero", "horizon: 20", "horizon: 0", "horizon"),
            ("field-not-map", "field: {spacing: 1.0,", "field: [1.0,", "field"),
        ]
    ],
    ("scenario-missing", "nothing_here.yaml", None, "scenario", "cannot read"),
    ("config-binary", "c.yaml", bytes(range(256)), "config", "not UTF-8"),
    ("config-list", "c.yaml", "- 1\n", "config", "expected a mapping"),
    ("config-typo", "c.yaml", "timestep: 5\n", "config", "unknown training settings"),
    ("config-dup", "c.yaml", "seed: 1\nseed: 2\n", "config", "duplicate key"),
    (
        "config-timesteps-float",
        "c.yaml",
        _config_text("timesteps: 500000", "timesteps: 2.5"),
        "config",
        "timesteps must be an integer",
    ),
    (
        "config-timesteps-str",
        "c.yaml",
        _config_text("timesteps: 500000", "timesteps: abc"),
        "config",
        "timesteps must be an integer",
    ),
    (
        "config-timesteps-zero",
        "c.yaml",
        _config_text("timesteps: 500000", "timesteps: 0"),
        "config",
        "timesteps must be an integer >= 1",
    ),
    (
        "config-timesteps-negative",
        "c.yaml",
        _config_text("timesteps: 500000", "timesteps: -5"),
        "config",
        "timesteps",
    ),
    (
        "config-timesteps-bool",
        "c.yaml",
        _config_text("timesteps: 500000", "timesteps: true"),
        "config",
        "timesteps",
    ),
    (
        "config-lr-nan",
        "c.yaml",
        _config_text("learning_rate: 0.0003", "learning_rate: .nan"),
        "config",
        "learning_rate",
    ),
    (
        "config-lr-zero",
        "c.yaml",
        _config_text("learning_rate: 0.0003", "learning_rate: 0"),
        "config",
        "learning_rate",
    ),
    ("config-gamma", "c.yaml", _config_text("gamma: 0.99", "gamma: 1.5"), "config", "gamma"),
    (
        "config-arch",
        "c.yaml",
        _config_text("net_arch: [64, 64]", "net_arch: [64, -1]"),
        "config",
        "net_arch",
    ),
    (
        "config-filter",
        "c.yaml",
        _config_text("check_filter: chain", "check_filter: maybe"),
        "config",
        "check_filter",
    ),
    (
        "config-prior",
        "c.yaml",
        _config_text("action_prior: aim", "action_prior: 3"),
        "config",
        "action_prior",
    ),
    ("config-envs", "c.yaml", _config_text("n_envs: 64", "n_envs: 0"), "config", "n_envs"),
    ("config-base60", "c.yaml", _config_text("seed: 0", "seed: 1:00"), "config", "seed"),
    ("config-missing", "nothing.yaml", None, "config", "no training config"),
    ("config-bomb", "c.yaml", BOMB, "config", "expands to more than"),
]


def _command(kind: str, path: Path, tmp: Path) -> list[str]:
    if kind == "plan":
        return ["audit", str(path)]
    if kind == "scenario":
        return ["plan", str(path), "--max-iter", "1", "-o", str(tmp / "out.json")]
    return ["train", "--config", str(path), "--out", str(tmp / "run")]


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize(
    ("name", "file", "content", "kind", "message"), CORRUPT, ids=[c[0] for c in CORRUPT]
)
def test_corrupt_inputs_give_one_line_errors(tmp_path, capsys, name, file, content, kind, message):
    path = tmp_path / file
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    before = _files(tmp_path)
    t0 = time.perf_counter()
    code = main(_command(kind, path, tmp_path))
    assert time.perf_counter() - t0 < 2.0, "no hang"
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and "Traceback" not in err
    assert message in err
    assert _files(tmp_path) == before  # nothing partial left behind


def test_oversized_input_is_refused_before_it_is_read(tmp_path, capsys):
    for name, kind in (("big.json", "plan"), ("big.yaml", "scenario"), ("big.yaml", "config")):
        path = tmp_path / name
        with open(path, "wb") as fh:  # sparse: no disk used
            fh.truncate(MAX_INPUT_BYTES + 1)
        assert main(_command(kind, path, tmp_path)) == 2
        assert "larger than the limit of" in capsys.readouterr().err
        path.unlink()


#: Bad output paths and options: (id, argv builder (tmp -> argv), message).
def _bad_outputs(tmp: Path) -> list[tuple[str, list[str], str]]:
    afile = tmp / "afile"
    afile.write_text("x")
    folder = tmp / "folder"
    folder.mkdir()
    plan = str(UNSECURED)
    return [
        ("plan-parent-is-file", ["plan", "thesis_4_5_1", "-o", str(afile / "p.json")], "is a file"),
        ("plan-output-folder", ["plan", "thesis_4_5_1", "-o", str(folder)], "is a folder"),
        ("plan-output-suffix", ["plan", "thesis_4_5_1", "-o", str(tmp / "p.txt")], "extension"),
        (
            "plan-flow-parent-file",
            ["plan", plan, "--planner", "flow", "-o", str(afile / "f.json")],
            "is a file",
        ),
        (
            "plan-max-iter",
            ["plan", "thesis_4_5_1", "--max-iter", "-1", "-o", str(tmp / "p.json")],
            "--max-iter",
        ),
        (
            "plan-time-budget",
            ["plan", "thesis_4_5_1", "--time-budget", "-1", "-o", str(tmp / "p.json")],
            "--time-budget",
        ),
        (
            "plan-coobs",
            ["plan", "thesis_4_5_1", "--coobs", "1,1,3", "-o", str(tmp / "p.json")],
            "--coobs",
        ),
        (
            "flow-rrt-iterations",
            [
                "plan",
                "thesis_4_5_1",
                "--planner",
                "flow",
                "--rrt-iterations",
                "-1",
                "-o",
                str(tmp / "f.json"),
            ],
            "RRTSettings need iterations",
        ),
        (
            "flow-rrt-too-large",
            [
                "plan",
                "configs/plans/thesis_5_7_unsecured.json",
                "--planner",
                "flow",
                "--rrt-iterations",
                "3000000",
                "-o",
                str(tmp / "f.json"),
            ],
            "too large for the flow planner",
        ),
        (
            "flow-w-c",
            [
                "plan",
                "thesis_4_5_1",
                "--planner",
                "flow",
                "--w-c",
                "nan",
                "-o",
                str(tmp / "f.json"),
            ],
            "w_c must be a finite number",
        ),
        (
            "flow-rho-negative",
            [
                "plan",
                "thesis_4_5_1",
                "--planner",
                "flow",
                "--flow-rho",
                "-1",
                "-o",
                str(tmp / "f.json"),
            ],
            "rho must be >= 0",
        ),
        ("show-suffix", ["show", plan, "-o", str(tmp / "x.xyz")], "extension"),
        ("show-folder", ["show", plan, "-o", str(folder)], "is a folder"),
        ("show-parent-file", ["show", plan, "-o", str(afile / "x.png")], "is a file"),
        ("audit-json-folder", ["audit", plan, "--json", str(folder)], "is a folder"),
        ("audit-json-parent", ["audit", plan, "--json", str(afile / "r.json")], "is a file"),
        ("audit-json-suffix", ["audit", plan, "--json", str(tmp / "r.txt")], "extension"),
        ("audit-deviation", ["audit", plan, "--deviation", "robot_1_1,x"], "--deviation"),
        ("audit-scenario", ["audit", "thesis_4_5_1"], "is a scenario"),
        ("evaluate-out-file", ["evaluate", plan, "--out", str(afile)], "is a file"),
        ("evaluate-out-parent", ["evaluate", plan, "--out", str(afile / "sub")], "is a file"),
        (
            "evaluate-no-attackers",
            ["evaluate", plan, "--attackers", "", "--out", str(tmp / "e")],
            "no attacker named",
        ),
        (
            "evaluate-commas",
            ["evaluate", plan, "--attackers", ", ,", "--out", str(tmp / "e")],
            "no attacker named",
        ),
        (
            "evaluate-unknown",
            ["evaluate", plan, "--attackers", "sneaky", "--out", str(tmp / "e")],
            "unknown attacker 'sneaky'",
        ),
        (
            "evaluate-seed-negative",
            ["evaluate", plan, "--seed", "-1", "--out", str(tmp / "e")],
            "--seed must be >= 0",
        ),
        (
            "evaluate-defender-not-a-factory",
            ["evaluate", plan, "--defender", "secenv.registry:defenders", "--out", str(tmp / "e")],
            "is not a factory",
        ),
        (
            "evaluate-family-reference",
            [
                "evaluate",
                plan,
                "--attackers",
                f"baselines.attackers.registered:PPO:{tmp / 'nowhere'}",
                "--out",
                str(tmp / "e"),
            ],
            "no trained model",
        ),
        (
            "evaluate-episodes",
            ["evaluate", plan, "--episodes", "0", "--out", str(tmp / "e")],
            "--episodes",
        ),
        (
            "evaluate-workers",
            ["evaluate", plan, "--workers", "0", "--out", str(tmp / "e")],
            "--workers",
        ),
        (
            "evaluate-ppo-missing",
            ["evaluate", plan, "--attackers", "ppo:/no/run", "--out", str(tmp / "e")],
            "no trained model",
        ),
        (
            "evaluate-generalist-missing",
            ["evaluate", plan, "--attackers", "generalist:/no/run", "--out", str(tmp / "e")],
            "no generalist run",
        ),
        (
            "evaluate-scenario",
            ["evaluate", "thesis_4_5_1", "--out", str(tmp / "e")],
            "is a scenario",
        ),
        (
            "evaluate-missing-plan",
            ["evaluate", str(tmp / "none.json"), "--out", str(tmp / "e")],
            "cannot read",
        ),
        ("train-out-file", ["train", "--out", str(afile)], "is a file"),
        (
            "train-timesteps-zero",
            ["train", "--timesteps", "0", "--out", str(tmp / "r")],
            "timesteps must be an integer >= 1",
        ),
        (
            "train-timesteps-negative",
            ["train", "--timesteps", "-5", "--out", str(tmp / "r")],
            "timesteps",
        ),
        (
            "train-config-missing",
            ["train", "--config", "nope", "--out", str(tmp / "r")],
            "no training config",
        ),
        ("demo-out-file", ["demo", "--out", str(afile)], "is a file"),
        ("demo-episodes", ["demo", "--episodes", "0", "--out", str(tmp / "d")], "--episodes"),
        ("show-missing", ["show", str(tmp / "none.yaml"), "-o", str(tmp / "x.png")], "cannot read"),
    ]


with tempfile.TemporaryDirectory() as _tmp:
    _BAD_IDS = [c[0] for c in _bad_outputs(Path(_tmp))]


@pytest.mark.parametrize("case", _BAD_IDS)
def test_bad_output_paths_and_options_fail_before_any_work(tmp_path, capsys, case):
    cases = {c[0]: c for c in _bad_outputs(tmp_path)}
    _, argv, message = cases[case]
    before = _files(tmp_path)
    t0 = time.perf_counter()
    code = main(argv)
    assert time.perf_counter() - t0 < 5.0, "refused before the work"
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and message in err, err
    assert _files(tmp_path) == before


def test_audit_json_is_standard_json(tmp_path):
    out = tmp_path / "r.json"
    assert main(["audit", str(PLANS / "thesis_4_5_1_admm.json"), "--json", str(out)]) == 0

    def refuse(name: str) -> float:
        raise AssertionError(f"non-standard JSON token {name}")

    data = json.loads(out.read_text(), parse_constant=refuse)
    assert data["windows"]


def test_evaluate_names_plans_with_the_same_stem_apart(tmp_path):
    assert plan_names(["a/plan.json", "b/plan.json", "c.json"]) == ["a/plan", "b/plan", "c"]
    assert plan_names(["x/a.json", "x/a.json"]) == ["x/a", "x/a#2"]
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "plan.json").write_text(UNSECURED.read_text())
    out = tmp_path / "e"
    argv = [
        "evaluate",
        str(tmp_path / "a/plan.json"),
        str(tmp_path / "b/plan.json"),
        "--attackers",
        "honest",
        "--episodes",
        "2",
        "--out",
        str(out),
        "--backend",
        "serial",
    ]
    assert main(argv) == 0
    rows = (out / "matrix.csv").read_text().splitlines()
    assert len(rows) == 3 and "a/plan" in rows[1] and "b/plan" in rows[2]


def test_internal_errors_exit_4_with_a_traceback(monkeypatch, capsys):
    import secenv.cli as cli

    raise_in_a_command(monkeypatch, ZeroDivisionError("a bug"))
    assert cli.main(["scenarios"]) == 4
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err and "report" in err


def test_interrupts_exit_130_without_a_traceback(monkeypatch, capsys):
    import secenv.cli as cli

    raise_in_a_command(monkeypatch, KeyboardInterrupt())
    assert cli.main(["scenarios"]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err


# --- hypothesis: corrupt files never raise anything but InputError, and never hang ----------
_VALID = {
    "plan": UNSECURED.read_bytes(),
    "scenario": SCENARIO.read_bytes(),
    "config": DEFAULT_CONFIG.read_bytes(),
}


def _load(kind: str, path: Path) -> None:
    if kind == "plan":
        load_plan(path)
    elif kind == "scenario":
        load_scenario(path)
    else:
        TrainingConfig.load(path)


def _check_loader(kind: str, suffix: str, data: bytes, tmp: Path) -> None:
    path = tmp / f"input{suffix}"
    path.write_bytes(data)
    t0 = time.perf_counter()
    try:
        _load(kind, path)
    except (InputError, ConfigError):
        pass
    assert time.perf_counter() - t0 < 2.0


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    kind=st.sampled_from(["plan", "scenario", "config"]),
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=8),
)
def test_mutated_valid_files_never_crash_the_loaders(tmp_path, kind, cut, flips):
    data = bytearray(_VALID[kind])
    for where, byte in flips:
        data[int(where * (len(data) - 1))] = byte
    data = bytes(data[: max(1, int(cut * len(data)))])
    _check_loader(kind, ".json" if kind == "plan" else ".yaml", data, tmp_path)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    kind=st.sampled_from(["plan", "scenario", "config"]),
    data=st.one_of(
        st.binary(max_size=2000),
        st.text(max_size=500).map(str.encode),
        st.integers(1, 3000).map(lambda n: (b"[" * n) + (b"]" * n)),
        st.integers(1, 3000).map(lambda n: (b"{a: " * n) + b"1" + (b"}" * n)),
        st.recursive(
            st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
            lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=5), c, max_size=4),
            max_leaves=30,
        ).map(lambda v: json.dumps(v).encode()),
    ),
)
def test_random_bytes_and_structures_never_crash_the_loaders(tmp_path, kind, data):
    _check_loader(kind, ".json" if kind == "plan" else ".yaml", data, tmp_path)


# --- env options and API misuse: clear errors, no coercion ---------------------------------
@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("batch_size", 1.5, "batch_size must be an integer"),
        ("batch_size", "2", "batch_size must be an integer"),
        ("batch_size", True, "batch_size must be an integer"),
        ("batch_size", 0, "batch_size must be an integer >= 1"),
        ("cbf", "no", "cbf must be True or False"),
        ("team_watch", 1, "team_watch must be True or False"),
        ("deviation_certificate", None, "deviation_certificate must be True or False"),
        ("departure_window", "yes", "departure_window must be True or False"),
        ("max_tasks", -1, "max_tasks must be an integer >= 0"),
        ("max_tasks", 2.0, "max_tasks must be an integer"),
        ("attacker_shaping", float("nan"), "attacker_shaping must be a finite number"),
        ("attacker_shaping", -1.0, "attacker_shaping must be a finite number >= 0"),
        ("attacker_shaping", "0.1", "attacker_shaping must be a finite number"),
        ("info_reward", float("inf"), "info_reward must be a finite number"),
        ("attacker_view", 0, "attacker_view must be 'plan'"),
        ("attacker_view", True, "attacker_view must be 'plan'"),
        ("attacker_view", "all", "attacker_view must be 'plan'"),
        ("compromised", "robot_9_9", "compromised must be"),
        ("defender", "smart", "defender must be"),
        ("reward_terms", ["nope"], "reward_terms: unknown reward term 'nope'"),
        ("reward_terms", [42], "is not a reward term"),
    ],
)
def test_env_options_are_checked_without_coercion(option, value, message):
    from secenv.env import BatchedEnv

    with pytest.raises(ValueError, match=message):
        BatchedEnv(**{option: value})


def test_env_api_misuse_says_what_to_do():
    import numpy as np

    import secenv
    from secenv.env import BatchedEnv
    from secenv.env.attacker import AttackerVecEnv

    env = BatchedEnv(batch_size=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(None, None)
    env.reset([0, 1])
    with pytest.raises(ValueError, match="boolean array of shape"):
        env.reset_entries(np.array([True, False, True]), [1, 2])
    with pytest.raises(ValueError, match="one seed per entry"):
        env.reset_entries(np.array([True, False]), [1, 2])
    for bad in (np.zeros((3, 1)), np.zeros((1, 3)), np.zeros(3)):
        with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
            env.step(None, bad)
    with pytest.raises(ValueError, match="real numbers"):
        env.step(None, np.zeros((2, 3), dtype=complex))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(None, np.full((2, 3), np.inf))
    vec = AttackerVecEnv(2)
    vec.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        vec.step_async(np.zeros(6))
    par = secenv.parallel_env()
    with pytest.raises(RuntimeError, match=r"reset\(\) before step"):
        par.step({})


def test_atomic_writes_keep_modes_and_symlinks_and_leave_no_temporaries(tmp_path, monkeypatch):
    from secenv.outputs import atomic_write_text

    f = tmp_path / "secret.json"
    f.write_text("old")
    f.chmod(0o600)
    atomic_write_text(f, "new")
    assert f.read_text() == "new" and (f.stat().st_mode & 0o777) == 0o600
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write_text(link, "via link")
    assert link.is_symlink() and target.read_text() == "via link"

    def fail(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr("os.replace", fail)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(f, "interrupted")
    assert f.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json", "secret.json"]


def test_aec_env_reports_a_bad_action_at_its_agents_turn():
    import numpy as np

    import secenv

    aec = secenv.env()
    aec.reset(seed=0)
    first = aec.agent_selection
    with pytest.raises(ValueError, match=f"action of {first}"):
        aec.step(np.array([np.nan, 0.0]))
    aec.step(np.zeros(2, np.float32))  # a good action goes on as before
    assert aec.agent_selection != first


def test_a_killed_writers_stale_temporary_is_swept_by_the_next_write(tmp_path):
    import os

    from secenv.outputs import STALE_TEMPORARY_S, atomic_write_text

    f = tmp_path / "plan.json"
    # mkstemp's names: ".NAME." + 8 random characters + ".tmp"
    stale, live = tmp_path / ".plan.json.abc12345.tmp", tmp_path / ".plan.json.def45678.tmp"
    other = tmp_path / ".other.json.abc12345.tmp"
    longer = tmp_path / ".plan.json.json.abc12345.tmp"  # plan.json.json's, not plan.json's
    for p in (stale, live, other, longer):
        p.write_text("partial")
    old = os.stat(stale).st_mtime - STALE_TEMPORARY_S - 10
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    os.utime(longer, (old, old))
    atomic_write_text(f, "new")
    assert f.read_text() == "new"
    assert not stale.exists()  # a leftover of a kill -9
    assert live.exists() and other.exists()  # maybe another writer's; another file's
    assert longer.exists()


def test_flow_planner_sizes_are_checked_before_work():
    """RRT* work is bounded before any tree grows; the integer program's binaries before
    solving; both estimates follow the measured sizes."""
    import time

    from baselines.planners.flow.graph import MAX_RRT_WORK, build_graph, rrt_work
    from baselines.planners.flow.problem import MAX_IP_BINARIES, plan_flows
    from baselines.planners.flow.rrt import RRTSettings
    from secenv.errors import InputError
    from secenv.plan import load_plan

    plan = load_plan("configs/plans/thesis_5_7_unsecured.json")
    small = build_graph(plan, RRTSettings(iterations=20))
    trees = small.stats["rrt_trees"]
    assert rrt_work(3, plan.scenario.horizon, trees, RRTSettings(iterations=400)) < MAX_RRT_WORK
    huge = RRTSettings(iterations=MAX_RRT_WORK // trees // 6_000)
    start = time.perf_counter()
    with pytest.raises(InputError, match="too large for the flow planner"):
        build_graph(plan, huge)
    # refused after checkpoint placement, before any tree grows (1.4 s here, 2.2 s under load;
    # growing the trees would take more than 17 minutes)
    assert time.perf_counter() - start < 10.0
    M = small.graph.n_edges + 2 * len(small.graph.teams)
    with pytest.raises(InputError, match="binaries"):
        plan_flows(small.graph, method="ip", K_max=MAX_IP_BINARIES // M + 1)


def test_a_broken_plugin_leaves_the_other_commands_working(capsys):
    """A registered command or planner that cannot be imported is reported once; every other
    command still runs (exit 0, not 1, which audit uses for "not secure")."""
    from secenv import registry

    registry.commands.register("broken", target="nosuch_pkg.cmds:X")
    registry.planners.register("broken-planner", target="nosuch_pkg.planners:Y")
    try:
        assert main(["scenarios"]) == 0
        err = capsys.readouterr().err
        assert "command 'broken' is not available" in err
        assert "planner 'broken-planner' is not available" in err
        assert main(["list", "planners"]) == 0
        assert "(not available" in capsys.readouterr().out
    finally:
        registry.commands.unregister("broken")
        registry.planners.unregister("broken-planner")


def test_the_flow_planner_passes_init_to_its_unsecured_first_step():
    import argparse

    from baselines.planners.registered import FLOW

    parser = argparse.ArgumentParser()
    from baselines.planners.registered import SECURED

    SECURED.add_arguments(parser)
    FLOW.add_arguments(parser)
    settings = FLOW.settings_from_args(parser.parse_args(["--init", "x.json"]))
    assert settings["init"] == "x.json"
