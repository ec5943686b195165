"""The scripts of ``examples/`` run with tiny budgets and print what they trained (each is
skipped cleanly when its optional stack is missing)."""

import importlib.util
import math

import pytest

from tests.conftest import ROOT


def _example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sb3_attacker(capsys):
    pytest.importorskip("stable_baselines3")
    out = _example("sb3_attacker").main(["--timesteps", "256", "--envs", "4", "--episodes", "8"])
    assert out["episodes"] >= 8 and 0.0 <= out["undetected"] <= 1.0
    assert "PPO attacker on thesis_4_5_1_admm_unsecured: 256 timesteps" in capsys.readouterr().out


def test_cleanrl_loop_over_batched_env(capsys):
    pytest.importorskip("torch")
    rows = _example("cleanrl_batched").main(["--iterations", "2", "--batch", "8"])
    assert [r["iteration"] for r in rows] == [0, 1]
    assert all(0.0 <= r["undetected"] <= 1.0 for r in rows)
    assert "iteration   1: mean return" in capsys.readouterr().out


def test_torchrl_groups(capsys):
    pytest.importorskip("torchrl")
    shapes = _example("torchrl_groups").main(["--steps", "3"])
    (robots_obs, robots_act), (att_obs, att_act) = shapes["robots"], shapes["attacker"]
    assert robots_obs[:2] == (3, 5) and robots_act == (3, 5, 2)  # 5 robots share one group
    assert att_obs[:2] == (3, 1) and att_act == (3, 1, 3)
    assert "check_env_specs passed" in capsys.readouterr().out


def test_supersuit_robots_share_one_policy(capsys):
    pytest.importorskip("supersuit")
    out = _example("supersuit_robots").main(["--timesteps", "256", "--episodes", "1"])
    assert set(out) == {"learned", "defender"}
    assert all(row["intrusions"] == 0 for row in out.values())  # the honest attacker
    assert "trained with one shared PPO policy for 256 timesteps" in capsys.readouterr().out


def test_torchrl_mappo(capsys):
    pytest.importorskip("torchrl")
    rows = _example("torchrl_mappo").main(
        "--iterations 2 --frames 40 --minibatch 20 --epochs 1 --episodes 4".split()
    )
    assert [r["iteration"] for r in rows] == [0, 1]
    assert all(r["loss_critic"] >= 0 for r in rows)
    out = capsys.readouterr().out
    assert "TorchRL MAPPO: 5 robots, one shared actor" in out
    assert "MAPPO seed 0       vs oracle: tasks served" in out


def test_rllib_multiagent(capsys):
    pytest.importorskip("ray.rllib")
    rows = _example("rllib_multiagent").main(["--iterations", "1", "--batch", "40"])
    assert rows[0]["steps"] >= 40
    assert math.isfinite(rows[0]["robots"])  # a robot episode was completed
    assert "RLlib PPO: policies robots and attacker trained" in capsys.readouterr().out
