"""PPO attacker training: runs, checkpoints, resumes, records its plan and refuses others."""

import json
from dataclasses import replace

import numpy as np
import pytest

from baselines.attackers.chain_filter import AimPrior
from baselines.attackers.ppo import TrainingConfig, learning_curve, load_policy, make_filter, train
from secenv.env import BatchedEnv
from secenv.plan import load_plan
from tests.conftest import ROOT, tiny_training

PLANS = ROOT / "configs" / "plans"


def test_train_resume_and_load(tmp_path):
    cfg = tiny_training(validation_episodes=TrainingConfig.load("default").validation_episodes)
    path = train(cfg, tmp_path, progress=False)
    assert path.exists() and path.with_suffix(".json").exists()
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    resumed = train(replace(cfg, timesteps=2048), tmp_path, resume=True, progress=False)
    assert json.loads(resumed.with_suffix(".json").read_text())["timesteps"] >= 2048
    plan = load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json")
    policy = load_policy(resumed, plan)
    obs = BatchedEnv(plan=plan, batch_size=3).reset([0, 1, 2]).attacker_obs
    act = policy(obs)
    assert act.shape == (3, 3) and np.all(np.abs(act) <= 1.0)
    with pytest.raises(ValueError, match="trained on plan"):
        load_policy(resumed, load_plan(PLANS / "thesis_4_5_1_admm.json"))
    # the action prior and the check filter are part of the loaded policy
    raw = load_policy(resumed, plan, _without_filter(resumed, tmp_path))
    mapped = make_filter(cfg.check_filter, plan, cfg.action_prior)(obs, raw(obs))
    assert np.allclose(act, np.clip(mapped, -1.0, 1.0))
    curve = learning_curve(tmp_path, episodes=20)
    rows = (tmp_path / "learning_curve.csv").read_text().splitlines()
    n_ckpt = len(list((tmp_path / "checkpoints").glob("ppo_*_steps.zip")))
    kept = json.loads(resumed.with_suffix(".json").read_text())["selected"]
    assert curve.exists() and len(rows) == 1 + n_ckpt + (0 if kept else 1)
    assert all(0.0 <= float(x) <= 1.0 for r in rows[1:] for x in r.split(",")[1:])


def _without_filter(model, tmp_path):
    meta = json.loads(model.with_suffix(".json").read_text())
    meta["config"]["check_filter"] = False
    meta["config"]["action_prior"] = "none"
    path = tmp_path / "raw.json"
    path.write_text(json.dumps(meta))
    return path


def test_config_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("timesteps: 10\nlearning_rat: 0.1\n")
    with pytest.raises(ValueError, match="unknown training settings"):
        TrainingConfig.load(bad)
    bad.write_text("timesteps: 0\n")
    with pytest.raises(ValueError, match="timesteps must be"):
        TrainingConfig.load(bad)


def test_validation_keeps_the_best_checkpoint(tmp_path):
    cfg = tiny_training(timesteps=2048, validation_episodes=16)
    path = train(cfg, tmp_path, progress=False)
    kept = json.loads(path.with_suffix(".json").read_text())["selected"]
    hist = kept["history"]
    assert len(hist) >= 4  # every checkpoint and the end
    best = max(hist, key=lambda h: (h["undetected"], -h["detected"]))
    assert kept["validation_undetected"] == best["undetected"]
    assert kept["timesteps"] in {h["timesteps"] for h in hist}
    import torch
    from stable_baselines3 import PPO

    a = PPO.load(path, device="cpu").policy.state_dict()
    b = PPO.load(tmp_path / "best.zip", device="cpu").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_aim_prior_zero_action_is_the_greedy_engaged_attack():
    plan = load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json")
    env = BatchedEnv(plan=plan, batch_size=4)
    obs = env.reset([0, 1, 2, 3]).attacker_obs
    act = AimPrior(plan)(obs, np.zeros((4, 3)))
    st = env.state
    me = st.pos[np.arange(4), st.compromised]
    near = np.stack(
        [
            min(
                (f.closest_point(p[None])[0] for f in env.core.forbidden),
                key=lambda q: np.linalg.norm(q - p),
            )
            for p in me
        ]
    )
    want = (near - me) / np.linalg.norm(near - me, axis=1, keepdims=True)
    assert np.allclose(act[:, :2], want, atol=1e-5) and np.all(act[:, 2] == 1.0)


def test_killed_training_resumes_from_the_newest_good_checkpoint(tmp_path):
    """SIGKILL a training run mid-way (checkpoints being written), cut its newest checkpoint
    short as a kill inside a non-atomic write would, then resume: the run continues from the
    newest checkpoint that loads and finishes with a usable model."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cfg = tiny_training(timesteps=10**6)
    code = (
        "from dataclasses import replace; import json, sys\n"
        "from baselines.attackers.ppo import TrainingConfig, train\n"
        f"cfg = TrainingConfig(**json.loads({json.dumps(json.dumps(cfg.__dict__))}))\n"
        f"train(cfg, {str(tmp_path)!r}, progress=False)\n"
    )
    log = tmp_path / "stderr.txt"
    with log.open("w") as err:
        proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stderr=err)
    ckpt = tmp_path / "checkpoints"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(ckpt.glob("ppo_*_steps.zip"))) < 3:
        assert proc.poll() is None, log.read_text()[-3000:]  # it died early: say why
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    files = sorted(ckpt.glob("ppo_*_steps.zip"), key=lambda f: int(f.name.split("_")[1]))
    assert len(files) >= 3 and not (tmp_path / "model.zip").exists()
    files[-1].write_bytes(files[-1].read_bytes()[:100])  # cut short
    good = int(files[-2].name.split("_")[1])
    path = train(replace(cfg, timesteps=good + 1024), tmp_path, resume=True, progress=False)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert good < meta["timesteps"] <= good + 1024 + cfg.n_envs * cfg.n_steps
    plan = load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json")
    obs = BatchedEnv(plan=plan, batch_size=2).reset([0, 1]).attacker_obs
    assert load_policy(path, plan)(obs).shape == (2, 3)


def test_resume_refuses_another_plan_or_other_settings(tmp_path):
    cfg = tiny_training(timesteps=1024)
    train(cfg, tmp_path, progress=False)
    other = str(PLANS / "thesis_4_5_1_naive.yaml")
    with pytest.raises(ValueError, match="not on this plan"):
        train(replace(cfg, plan=other), tmp_path, resume=True, progress=False)
    with pytest.raises(ValueError, match="learning_rate"):
        train(replace(cfg, learning_rate=1e-3), tmp_path, resume=True, progress=False)
    more = train(replace(cfg, timesteps=2048), tmp_path, resume=True, progress=False)
    assert json.loads(more.with_suffix(".json").read_text())["timesteps"] >= 2048
