"""Learned robots as a BenchMARL task: the robots' own batched view under BenchMARL's algorithms.

:class:`SecEnvTask` is a BenchMARL ``Task`` enum (one member, ``ROBOTS``) whose
:class:`SecEnvRobotsClass` builds :class:`secenv.env.torchrl.SecEnvRobotsTorch`: ``num_envs``
episodes of one plan in one TorchRL env (vectorized: BenchMARL does not wrap it in a
``SerialEnv``), the robots as the group ``"robots"``, the attacker played by a registered
policy. The filter, the certifier and the monitor are the env's, so a BenchMARL-trained robot
can only request what the certifier grants (:mod:`secenv.env.robots`). The per-step metrics
(tasks served, alarms, filter corrections per robot; undetected intrusions and false alarms
per episode) are ``info`` keys, which BenchMARL logs and keeps out of training.

The task config: ``plan`` (a shipped plan's name or a path), ``attacker`` (a name of
:data:`secenv.registry.attackers`) and ``env_options`` (options of
:class:`secenv.env.batched.BatchedEnv`, e.g. ``{"info_reward": 0.1}``). :func:`robots_task`
makes one; :func:`mappo_experiment` a BenchMARL MAPPO (or IPPO) experiment on it, on the CPU,
with no logger and no files but its folder.

Needs the ``benchmarl`` extra (in ``dev``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.environments import Task, TaskClass
from benchmarl.experiment import Callback, Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase

from secenv.env.torchrl import EPISODE_INFO, ROBOT_INFO, SecEnvRobotsTorch

DEFAULT_CONFIG: dict[str, Any] = {
    "plan": "thesis_6_6_admm",
    "attacker": "oracle",
    "env_options": {},
}


class SecEnvRobotsClass(TaskClass):
    """How BenchMARL builds and reads :class:`SecEnvRobotsTorch` (module docstring)."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("the robots act with continuous velocities only")
        if str(device) != "cpu":
            raise ValueError(f"SecEnvRobotsTorch runs on the CPU, not {device}")
        cfg = {**DEFAULT_CONFIG, **self.config}
        options = dict(cfg["env_options"])
        return lambda: SecEnvRobotsTorch(
            plan=cfg["plan"],
            attacker=cfg["attacker"],
            batch_size=num_envs,
            seed=0 if seed is None else seed,
            **options,
        )

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(_core_env(env).core.T)

    def has_render(self, env: EnvBase) -> bool:
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return _core_env(env).group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for key in (("robots", "info"), "info", "state"):
            if key in spec.keys(True):
                del spec[key]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched.clone()
        for key in (("robots", "observation"), "info", "state"):
            if key in spec.keys(True):
                del spec[key]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None  # the critic sees every robot's observation (centralised), not the state

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "secenv"

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Per collected batch: :func:`batch_metrics`."""
        return batch_metrics(batch)


class SecEnvTask(Task):
    """The secenv tasks of BenchMARL: ``ROBOTS``, the robots of a plan against an attacker."""

    ROBOTS = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return SecEnvRobotsClass


def robots_task(plan: str = "thesis_6_6_admm", attacker: str = "oracle", **env_options: Any):
    """The BenchMARL task of ``plan``'s robots against ``attacker`` (module docstring)."""
    return SecEnvTask.ROBOTS.get_task(
        config={"plan": plan, "attacker": attacker, "env_options": env_options}
    )


def batch_metrics(batch: TensorDictBase) -> dict[str, float]:
    """The robots' metrics of a collected batch of :class:`SecEnvRobotsTorch` steps: the
    episodes ended in it (``episodes``); tasks served and alarms summed over its steps and
    robots, and the outcomes of :data:`EPISODE_INFO`, divided by those episodes (per episode
    when the batch holds whole episodes: ``frames`` a multiple of ``n_envs`` times the
    horizon); the share of robot-steps whose command the CBF filter corrected."""
    nxt = batch.get("next")
    episodes = float(nxt.get("done").sum())
    out: dict[str, float] = {"secenv/episodes": episodes}
    per = max(episodes, 1.0)
    for key in ROBOT_INFO:
        value = nxt.get(("robots", "info", key)).float()
        if key == "cbf_intervened":
            out[f"secenv/{key}"] = float(value.mean())
        else:
            out[f"secenv/{key}_per_episode"] = float(value.sum()) / per
    for key in EPISODE_INFO:
        out[f"secenv/{key}"] = float(nxt.get(("info", key)).sum()) / per
    return out


class Record(Callback):
    """Keeps, per iteration, the collected batch's :func:`batch_metrics`, its mean robot
    reward per step, and the mean of each loss term of the iteration's minibatches."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, float]] = []

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        reward = float(batch.get(("next", "robots", "reward")).mean())
        self.rows.append({"reward": reward, **batch_metrics(batch)})

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        for key, value in training_td.items():
            if str(key).startswith("loss_"):
                self.rows[-1][f"{group}/{key}"] = float(value.float().mean())


def mappo_experiment(
    task: TaskClass,
    folder: str | Path,
    iterations: int = 10,
    frames: int = 400,
    n_envs: int = 20,
    minibatch: int = 100,
    epochs: int = 4,
    lr: float = 3e-4,
    hidden: int = 64,
    seed: int = 0,
    centralised: bool = True,
) -> tuple[Experiment, Record]:
    """A BenchMARL MAPPO experiment (IPPO with ``centralised=False``) on ``task``:
    ``iterations`` x ``frames`` steps collected from ``n_envs`` batched episodes, ``epochs``
    passes of ``frames // minibatch`` minibatches each, an MLP actor and critic with two
    ``hidden``-unit layers (parameters shared by the robots), on the CPU, no evaluation, no
    logger; BenchMARL's own folder under ``folder``. Returns the experiment (``run()`` trains
    it) and the :class:`Record` of its iterations."""
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_iters = iterations
    cfg.max_n_frames = None
    cfg.on_policy_collected_frames_per_batch = frames
    cfg.on_policy_n_envs_per_worker = n_envs
    cfg.on_policy_minibatch_size = minibatch
    cfg.on_policy_n_minibatch_iters = epochs
    cfg.lr = lr
    cfg.evaluation = False
    cfg.evaluation_episodes = 1  # BenchMARL builds its test env all the same
    cfg.render = False
    cfg.loggers = []
    cfg.create_json = False
    cfg.checkpoint_interval = 0
    cfg.checkpoint_at_end = False
    Path(folder).mkdir(parents=True, exist_ok=True)
    cfg.save_folder = str(folder)
    algorithm = (MappoConfig if centralised else IppoConfig).get_from_yaml()
    model = MlpConfig.get_from_yaml()
    model.num_cells = [hidden, hidden]
    record = Record()
    experiment = Experiment(
        task=task,
        algorithm_config=algorithm,
        model_config=model,
        critic_model_config=MlpConfig(**{**model.__dict__}),
        seed=seed,
        config=cfg,
        callbacks=[record],
    )
    return experiment, record


def _core_env(env: EnvBase) -> SecEnvRobotsTorch:
    """The :class:`SecEnvRobotsTorch` under BenchMARL's transforms."""
    while not isinstance(env, SecEnvRobotsTorch):
        inner = getattr(env, "base_env", None)
        if inner is None or inner is env:
            raise TypeError(f"not a SecEnvRobotsTorch: {type(env).__name__}")
        env = inner
    return env


class BenchmarlRobots:
    """The robots of a BenchMARL experiment on :class:`SecEnvTask` as a
    :class:`secenv.contracts.RobotsPolicy`: observations ``(B, N, Dr)`` to the policy's
    deterministic actions ``(B, N, 2)`` (the mode of its tanh-normal), so
    :func:`secenv.evaluate.rollout.run_batch` and the attacker's views run them; the filter
    and the checks apply to their commands as to any robot's. ``plan_digest``: the plan of the
    experiment's task."""

    def __init__(self, experiment: Experiment, name: str = "BenchMARL MAPPO") -> None:
        env = _core_env(experiment.test_env)
        self.policy, self.name = experiment.policy, name
        self.plan_digest = env.core.plan.digest()
        self.shape = (env.core.n, env.core.robot_obs_dim)

    def __call__(self, obs: Any) -> Any:
        import numpy as np
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != self.shape:
            raise ValueError(f"{self.name}: observations (batch, *{self.shape}), got {obs.shape}")
        td = TensorDict({"robots": {"observation": torch.from_numpy(obs)}}, batch_size=[len(obs)])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            act = self.policy(td)["robots", "action"]
        return act.numpy().astype(np.float64)
