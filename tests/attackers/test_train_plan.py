"""``secenv train --plan PATH`` with the shipped defaults, and the attack rates it logs to
TensorBoard (issue 34 item 5)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from baselines.attackers.ppo import ATTACK_TAGS, TrainingConfig
from secenv.cli import main
from secenv.env.attacker import AttackerVecEnv
from secenv.plan import load_plan

PLAN = "configs/plans/thesis_4_5_1_admm_unsecured.json"
TAGS = {f"{group}/{tag}" for group in ("attack", "validation") for tag in ATTACK_TAGS.values()}


def _scalars(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (run,) = [p for p in folder.iterdir() if p.is_dir()]  # SB3 writes tb/PPO_1
    acc = EventAccumulator(str(run))
    acc.Reload()
    return {tag: [e.value for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_train_plan_with_shipped_defaults_logs_attack_rates(tmp_path, monkeypatch):
    pytest.importorskip("tensorboard")
    monkeypatch.chdir(tmp_path)  # the configs/ path resolves from any directory
    out = tmp_path / "run"
    # a few hundred steps: one rollout of the default 64 envs x 64 steps
    assert main(["train", "--plan", PLAN, "--timesteps", "300", "--out", str(out)]) == 0
    plan = load_plan(PLAN)
    model = json.loads((out / "model.json").read_text())
    run = json.loads((out / "run.json").read_text())
    assert model["plan_digest"] == run["plan_digest"] == plan.digest()
    default = TrainingConfig.load("default")
    # the shipped defaults, with the plan and the budget of the command line
    for key in ("check_filter", "action_prior", "validation_episodes", "n_envs", "seed"):
        assert run["config"][key] == getattr(default, key)
    assert load_plan(run["config"]["plan"]).digest() == plan.digest()
    scalars = _scalars(out / "tb")
    assert TAGS <= set(scalars), sorted(scalars)
    assert scalars["attack/episodes"][0] > 0
    for group in ("attack", "validation"):
        rate = {tag: scalars[f"{group}/{tag}"][-1] for tag in ATTACK_TAGS.values()}
        assert all(0.0 <= r <= 1.0 for r in rate.values())
        # an undetected intrusion or a detection needs an attempt
        assert rate["attempt_rate"] >= max(rate["undetected_rate"], rate["detected_rate"])
    # the logged validation rates are the ones the kept checkpoint was chosen by
    selected = model["selected"]
    assert scalars["validation/undetected_rate"][-1] == pytest.approx(
        selected["validation_undetected"]
    )
    assert scalars["validation/detected_rate"][-1] == pytest.approx(selected["validation_detected"])


def test_train_bad_plan_is_an_input_error_before_any_work(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--plan", str(tmp_path / "nope.json"), "--out", str(out)]) == 2
    assert "nope.json" in capsys.readouterr().err
    assert not (out / "run.json").exists()


@pytest.mark.parametrize("engage", [-1.0, 1.0])
def test_vec_env_reports_each_finished_episodes_outcome(engage):
    env = AttackerVecEnv(4, plan=load_plan(PLAN), seed=0)
    env.reset()
    infos: list[dict] = []
    while not infos:
        _, _, dones, step_infos = env.step(np.tile([1.0, 1.0, engage], (4, 1)))
        infos = [i for i, d in zip(step_infos, dones, strict=True) if d]
    assert len(infos) == 4
    for info in infos:
        assert info["attempted"] is (engage > 0)
        assert info["detected"] <= info["attempted"]
        assert info["undetected_intrusion"] <= info["attempted"]
    if engage > 0:  # driving the same way from every start: some robot is caught
        assert any(i["detected"] for i in infos)


def test_train_plan_by_name_or_local_file_keeps_the_shipped_settings(tmp_path, monkeypatch):
    """``--plan`` takes a shipped plan's name or a local file (recorded as an absolute path,
    so the run does not depend on the directory it is resumed from); every other setting is
    the config's."""
    import baselines.attackers.ppo as ppo

    seen = []

    def fake_train(cfg, out, resume=False):
        seen.append(cfg)
        return Path(out) / "model.zip"

    monkeypatch.setattr(ppo, "train", fake_train)
    monkeypatch.chdir(tmp_path)
    load_plan("thesis_4_5_1_naive").save("mine.json")
    for i, given in enumerate(("thesis_4_5_1_naive", "mine.json")):
        assert main(["train", "--plan", given, "--out", str(tmp_path / f"run{i}")]) == 0
    default = TrainingConfig.load("default")
    naive, mine = seen
    assert (
        Path(naive.plan).is_absolute()
        and load_plan(naive.plan).digest() == load_plan("thesis_4_5_1_naive").digest()
    )
    assert mine.plan == str(tmp_path / "mine.json")
    assert replace(naive, plan=default.plan) == default == replace(mine, plan=default.plan)
