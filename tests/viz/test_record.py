"""``secenv record`` and :func:`secenv.viz.record`: one episode to a GIF or the viewer."""

import numpy as np
import pytest
from PIL import Image

import secenv.viz
from baselines.attackers import BoldAttacker, OracleAttacker
from secenv.cli import main
from secenv.evaluate import evaluate_cell
from secenv.plan import load_plan
from secenv.viz.viewer import read_viewer
from tests.conftest import ROOT

UNSECURED = ROOT / "configs" / "plans" / "thesis_4_5_1_admm_unsecured.json"


def test_record_writes_the_episode_evaluate_runs_for_that_seed(tmp_path):
    plan = load_plan(UNSECURED)
    out = secenv.viz.record(plan, attacker="oracle", seed=0, out=tmp_path / "a" / "ep.html")
    assert out == tmp_path / "a" / "ep.html"
    data = read_viewer(out)
    # the episode of seed 0 in the evaluation's one-episode cell: same paths, same outcome
    ex = evaluate_cell(plan, "u", "oracle", OracleAttacker(plan), episodes=1, seed=0).example
    np.testing.assert_array_equal(data["positions"], ex.positions)
    assert data["outcome"] == ex.outcome == "undetected intrusion"
    assert data["title"] == "thesis_4_5_1 vs oracle, seed 0: undetected intrusion"
    # a factory class and a policy object give the same episode; a path names the plan too
    for attacker in (OracleAttacker, OracleAttacker(plan)):
        again = secenv.viz.record(str(UNSECURED), attacker, 0, tmp_path / "b.html")
        np.testing.assert_array_equal(read_viewer(again)["positions"], ex.positions)
    gif = secenv.viz.record(plan, BoldAttacker, seed=2, out=tmp_path / "ep.gif", max_frames=8)
    with Image.open(gif) as im:
        assert im.format == "GIF" and 2 <= im.n_frames <= 8
    assert not list(tmp_path.rglob(".*.tmp"))


def test_record_command(tmp_path, capsys):
    out = tmp_path / "ep.gif"
    assert main(["record", "thesis_4_5_1_admm_unsecured", "--attacker", "bold", "--seed", "3",
                 "--out", str(out), "--frames", "6"]) == 0  # fmt: skip
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    with Image.open(out) as im:
        assert 2 <= im.n_frames <= 6
    html = tmp_path / "ep.html"
    assert main(["record", str(UNSECURED), "--seed", "3", "-o", str(html)]) == 0  # oracle
    data = read_viewer(html)
    ex = secenv.viz.record_episode(load_plan(UNSECURED), "oracle", 3)
    np.testing.assert_array_equal(data["positions"], ex.positions)
    assert " vs oracle, seed 3" in data["title"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["thesis_4_5_1_admm", "--out", "ep.mp4"], "unknown extension '.mp4'; use one of .gif"),
        (["thesis_4_5_1", "--out", "ep.html"], "is a scenario, not a plan"),
        (["thesis_4_5_1_admm", "--attacker", "nobody", "--out", "ep.html"], "nobody"),
        (["thesis_4_5_1_admm", "--attacker", "oracle,bold", "--out", "ep.html"], "one name"),
        (["thesis_4_5_1_admm", "--attacker", "ppo", "--out", "ep.html"], "needs an argument"),
        (["thesis_4_5_1_admm", "--seed", "-1", "--out", "ep.html"], "--seed must be >= 0"),
        (["thesis_4_5_1_admm", "--defender", "nobody", "--out", "ep.html"], "nobody"),
        (["no_such_plan", "--out", "ep.html"], "no file, shipped plan or shipped scenario"),
    ],
)
def test_record_refuses_bad_input_in_one_line(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["record", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_record_takes_a_trained_model_checked_against_the_plan(tmp_path, capsys):
    from baselines.attackers.ppo import train
    from tests.conftest import tiny_training

    naive = str(ROOT / "configs/plans/thesis_4_5_1_naive.yaml")
    train(tiny_training(plan=naive, timesteps=512), tmp_path / "run", progress=False)
    out = tmp_path / "ppo.html"
    assert main(["record", naive, "--attacker", f"ppo:{tmp_path / 'run'}", "-o", str(out)]) == 0
    assert " vs ppo, seed 0" in read_viewer(out)["title"]
    other = ["record", str(UNSECURED), "--attacker", f"ppo:{tmp_path / 'run'}", "-o", str(out)]
    assert main(other) == 2
    assert "no PPO model given was trained on" in capsys.readouterr().err
