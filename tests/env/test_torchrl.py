"""TorchRL takes the PettingZoo env with no glue: its wrapper builds specs from our spaces and
numeric infos, and ``check_env_specs`` (a rollout checked against the specs) passes."""

import torch
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import secenv


def test_torchrl_pettingzoo_wrapper_and_check_env_specs():
    env = PettingZooWrapper(
        env=secenv.parallel_env(), use_mask=False, categorical_actions=False, seed=0
    )
    check_env_specs(env)
    td = env.rollout(25)  # past the horizon (20): the episode ends, nothing breaks
    assert td["attacker", "info", "compromised"].dtype == torch.float32
    assert set(td["attacker", "info"].keys()) == {
        "t",
        "alarms",
        "compromised",
        "intrusions",
        "engaged",
    }
    assert td.batch_size[0] <= 25


def test_robots_and_attacker_as_two_groups():
    """Separate policies: the robots as one group (they share spaces, so one shared policy
    needs no padding) and the attacker as another."""
    pz = secenv.parallel_env()
    robots = [a for a in pz.possible_agents if a != "attacker"]
    env = PettingZooWrapper(
        env=pz,
        group_map={"robots": robots, "attacker": ["attacker"]},
        use_mask=False,
        categorical_actions=False,
        seed=0,
    )
    check_env_specs(env)
    td = env.rollout(3)
    assert td["robots", "observation"].shape == (
        3,
        len(robots),
        pz.observation_space(robots[0]).shape[0],
    )
    assert td["robots", "action"].shape == (3, len(robots), 2)
    assert td["attacker", "action"].shape == (3, 1, 3)


def test_readable_infos_are_what_torchrl_cannot_take():
    """The control: the readable infos (names, lists) are what broke the wrapper before."""
    import pytest

    with pytest.raises(TypeError, match="invalid data type 'str'"):
        env = PettingZooWrapper(
            env=secenv.parallel_env(infos="readable"),
            use_mask=False,
            categorical_actions=False,
            seed=0,
        )
        check_env_specs(env)
