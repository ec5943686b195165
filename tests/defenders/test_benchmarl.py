"""The robots as a BenchMARL task: the batched robots' view reports what the evaluation
measures, and a tiny BenchMARL MAPPO experiment trains on it with the env's rules kept."""

import math

import numpy as np
import pytest

pytest.importorskip("benchmarl")

import torch
from torchrl.envs.utils import check_env_specs

from baselines.defenders.benchmarl_task import (
    BenchmarlRobots,
    SecEnvTask,
    batch_metrics,
    mappo_experiment,
    robots_task,
)
from secenv import registry
from secenv.env.batched import resolve
from secenv.env.torchrl import SecEnvRobotsTorch
from secenv.evaluate.rollout import run_batch


def _wander(obs):
    """A fixed robots policy that leaves the plan (the filter corrects it)."""
    return np.stack([np.sin(7.0 * obs[..., 1]), np.cos(5.0 * obs[..., 2])], axis=-1)


@pytest.mark.parametrize(
    ("plan", "attacker", "measured"),
    [
        ("thesis_4_5_1_naive", "oracle", "undetected"),  # a plan with vulnerable windows
        ("thesis_6_6_admm", "bold", "served"),  # online tasks
    ],
)
def test_robots_view_reports_what_run_batch_measures(plan, attacker, measured):
    """Per episode: tasks served, undetected intrusions and false alarms of the TorchRL view's
    info keys equal :func:`run_batch`'s with the same robots policy, attacker and seeds."""
    B = 6
    env = SecEnvRobotsTorch(plan=plan, attacker=attacker, batch_size=B, seed=4)
    check_env_specs(env)
    td = env.reset()
    seeds = [int(s) for s in env._episode_seeds]
    steps = []
    for _ in range(env.core.T):
        obs = td["robots", "observation"].numpy()
        td["robots", "action"] = torch.from_numpy(_wander(obs).astype(np.float32))
        td = env.step(td)
        steps.append(td["next"].clone())
        td = td["next"]
    assert bool(td["done"].all())
    served = sum(s["robots", "info", "served"].sum(dim=(1, 2)) for s in steps).numpy()
    undetected = steps[-1]["info", "undetected"][:, 0].numpy()
    false_alarm = steps[-1]["info", "false_alarm"][:, 0].numpy()
    policy = registry.attackers.get(attacker)(env.core.plan)
    runs = run_batch(env.core.plan, policy, seeds, robots=_wander, mission=False)
    np.testing.assert_array_equal(served, runs.served)
    np.testing.assert_array_equal(undetected, runs.undetected.astype(np.float32))
    np.testing.assert_array_equal(false_alarm, runs.false_alarm.astype(np.float32))
    assert {"served": served, "undetected": undetected}[measured].sum() > 0  # not all zeros
    assert all(float(s["info", "undetected"].sum()) == 0 for s in steps[:-1])
    assert float(sum(s["robots", "info", "cbf_intervened"].sum() for s in steps)) > 0


def test_task_builds_the_vectorized_env_benchmarl_reads():
    task = robots_task("thesis_6_6_admm", "bold")
    assert SecEnvTask.ROBOTS.associated_class() is type(task)
    env = task.get_env_fun(num_envs=3, continuous_actions=True, seed=1, device="cpu")()
    assert env.batch_size == torch.Size([3])
    assert task.group_map(env) == {"robots": env.core.robot_ids}
    assert task.max_steps(env) == env.core.T
    assert set(task.observation_spec(env).keys(True, True)) == {("robots", "observation")}
    assert set(task.info_spec(env)["robots", "info"].keys()) == {
        "served",
        "alarms",
        "cbf_intervened",
    }
    assert set(task.action_spec(env).keys(True, True)) == {("robots", "action")}
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(num_envs=3, continuous_actions=False, seed=1, device="cpu")


def test_tiny_mappo_experiment_trains_with_the_guarantee_kept(tmp_path):
    """Two BenchMARL MAPPO iterations against the bold attacker on thesis_6_6_admm: finite
    losses, the actor's weights move, whole episodes collected, bold caught every episode
    (alarms), no undetected intrusion and no false alarm."""
    torch.set_num_threads(1)
    task = robots_task("thesis_6_6_admm", "bold")
    exp, record = mappo_experiment(
        task, tmp_path, iterations=2, frames=200, n_envs=10, minibatch=50, epochs=2, seed=0
    )
    assert exp.test_env.reward_keys == [("robots", "reward")]
    before = [p.detach().clone() for p in exp.policy.parameters()]
    exp.run()
    after = list(exp.policy.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))
    assert len(record.rows) == 2
    for row in record.rows:
        for key in ("robots/loss_objective", "robots/loss_critic", "reward"):
            assert math.isfinite(row[key])
        assert row["robots/loss_critic"] > 0
        assert row["secenv/episodes"] == 10  # 200 frames: 10 entries x the 20-step horizon
        assert row["secenv/alarms_per_episode"] >= 1  # bold attacks and is caught
        assert row["secenv/undetected"] == 0
        assert row["secenv/false_alarm"] == 0
    robots = BenchmarlRobots(exp)  # the trained robots drive the evaluation's rollout
    plan = exp.test_env.base_env.core.plan
    runs = run_batch(plan, registry.attackers.get("bold")(plan), [5, 6, 7], robots=robots)
    assert runs.attempted.all() and runs.detected.all()
    assert not runs.undetected.any() and not runs.false_alarm.any()
    with pytest.raises(ValueError, match="trained on plan"):
        other = resolve(None, "thesis_4_5_1_admm")
        run_batch(other, registry.attackers.get("honest")(other), [1], robots=robots)


def test_batch_metrics_count_ended_episodes():
    env = SecEnvRobotsTorch(plan="thesis_6_6_admm", attacker="honest", batch_size=2, seed=0)
    td = env.rollout(env.core.T, break_when_any_done=False)  # random actions
    m = batch_metrics(td)
    assert m["secenv/episodes"] == 2
    assert m["secenv/undetected"] == 0 and m["secenv/alarms_per_episode"] == 0
