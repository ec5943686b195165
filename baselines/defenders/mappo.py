"""Learned robots: MAPPO with TorchRL on the robots' own view.

The robots of a plan are trained as one TorchRL agent group (:func:`secenv.robots_env` through
TorchRL's ``PettingZooWrapper``; the attacker is played by a registered policy): a
``MultiAgentMLP`` actor with parameters shared by every robot, each on its own observation, and
a ``MultiAgentMLP`` critic that sees every robot's observation (``centralised=True``), trained
with TorchRL's ``ClipPPOLoss`` and GAE: MAPPO (Yu et al. 2022). ``centralised=False`` gives
IPPO. The robots' reward is the env's (+1 per task served, -1 per alarm naming the robot, and
the optional ``info_reward`` and ``filter-interventions`` terms: :mod:`secenv.env.rewards`).

The trained robots are a :class:`secenv.contracts.RobotsPolicy` (:class:`MappoRobots`): they
drive the robots of the batched env, of :func:`secenv.evaluate.rollout.run_batch`, and of the
attacker's views (``AttackerVecEnv(robots=...)``, to train an attacker against them). The CBF
filter and the checks apply to their commands as to any robot's.

TorchRL is imported only here (the ``dev`` extra, ``torchrl`` 0.11: the release BenchMARL 1.5.2
needs); the same robots as a BenchMARL task: :mod:`baselines.defenders.benchmarl_task`.
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.errors import ConfigError, check_int, check_number
from secenv.outputs import atomic_open, atomic_write_text
from secenv.plan import Plan


@dataclass(frozen=True)
class MappoConfig:
    """The MAPPO run: env, network and PPO settings."""

    attacker: str = "oracle"  # the registered attacker played while training
    iterations: int = 60
    frames: int = 400  # env steps per iteration
    epochs: int = 4
    minibatch: int = 100
    lr: float = 3e-4
    gamma: float = 0.99
    lmbda: float = 0.9
    entropy: float = 1e-3
    hidden: int = 64
    centralised: bool = True  # False: IPPO (each critic on its robot's observation)
    seed: int = 0
    env_options: dict[str, Any] = field(default_factory=dict)  # e.g. {"info_reward": 0.1}

    def __post_init__(self) -> None:
        for k in ("iterations", "frames", "epochs", "minibatch", "hidden"):
            check_int(k, getattr(self, k), 1)
        check_int("seed", self.seed, 0)
        for k in ("lr", "gamma", "lmbda"):
            check_number(k, getattr(self, k), 0.0, 1.0, open_low=True)
        check_number("entropy", self.entropy, 0.0)
        if self.minibatch > self.frames:
            raise ConfigError(f"minibatch ({self.minibatch}) must be <= frames ({self.frames})")


def _modules(n: int, obs_dim: int, cfg: MappoConfig) -> tuple[Any, Any]:
    """The actor (a ``ProbabilisticActor`` with a tanh-normal head on ``[-1, 1]^2``) and the
    critic, for ``n`` robots with ``obs_dim``-dimensional observations."""
    import torch
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.data import Bounded
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal

    act_spec = Bounded(-1.0, 1.0, (n, 2), dtype=torch.float32)

    def mlp(outputs: int, centralised: bool) -> MultiAgentMLP:
        return MultiAgentMLP(
            n_agent_inputs=obs_dim,
            n_agent_outputs=outputs,
            n_agents=n,
            centralised=centralised,
            share_params=True,
            depth=2,
            num_cells=cfg.hidden,
            activation_class=nn.Tanh,
        )

    act_dim = act_spec.shape[-1]
    actor = ProbabilisticActor(
        TensorDictModule(
            nn.Sequential(mlp(2 * act_dim, False), NormalParamExtractor()),
            in_keys=[("robots", "observation")],
            out_keys=[("robots", "loc"), ("robots", "scale")],
        ),
        spec=act_spec,
        in_keys=[("robots", "loc"), ("robots", "scale")],
        out_keys=[("robots", "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": act_spec.space.low, "high": act_spec.space.high},
        return_log_prob=True,
        log_prob_key=("robots", "sample_log_prob"),
    )
    critic = TensorDictModule(
        mlp(1, cfg.centralised),
        in_keys=[("robots", "observation")],
        out_keys=[("robots", "state_value")],
    )
    return actor, critic


def torchrl_env(plan: Plan | str, attacker: str = "oracle", seed: int = 0, **options: Any) -> Any:
    """The robots' own view as a TorchRL env, all robots in the group ``"robots"``."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import secenv

    pz = secenv.robots_env(plan=plan, attacker=attacker, **options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # TorchRL's PettingZoo version notice
        return PettingZooWrapper(
            env=pz,
            group_map={"robots": list(pz.possible_agents)},
            use_mask=False,
            categorical_actions=False,
            seed=seed,
        )


class MappoRobots:
    """Trained robots as a :class:`secenv.contracts.RobotsPolicy`: observations ``(B, N, Dr)``
    to the actor's deterministic actions ``(B, N, 2)``: ``tanh`` of the base normal's mean.

    ``plan_digest`` is the plan they were trained on: the attacker's views and ``run_batch``
    refuse them on another plan. ``name`` and :meth:`digest` (of the weights) identify them.
    """

    def __init__(
        self, actor: Any, plan_digest: str, config: MappoConfig, name: str, shape: tuple[int, int]
    ) -> None:
        self.actor, self.plan_digest, self.config, self.name = actor, plan_digest, config, name
        self.shape = shape  # (N, Dr) of the observations

    def digest(self) -> str:
        """A content digest of the actor's weights (hex, 12 characters)."""
        import hashlib

        import torch

        h = hashlib.sha256()
        for key, value in sorted(self.actor.state_dict().items()):
            if not isinstance(value, torch.Tensor):  # tensordict's batch size and device entries
                continue
            h.update(key.encode())
            h.update(value.detach().numpy().tobytes())
        return h.hexdigest()[:12]

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != self.shape:
            n, d = self.shape
            raise ValueError(
                f"{self.name} were trained for {n} robots with {d}-dimensional observations "
                f"(batch, {n}, {d}); got shape {obs.shape}"
            )
        td = TensorDict({"robots": {"observation": torch.from_numpy(obs)}}, batch_size=[len(obs)])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            act = self.actor(td)["robots", "action"]
        return act.numpy().astype(np.float64)

    def save(self, path: str | Path) -> Path:
        """The actor's weights (``.pt``) and a ``.json`` with the plan digest and config."""
        import torch

        path = Path(path)
        if path.suffix == ".json":
            raise ValueError(f"{path}: the weights need a name not ending in .json (e.g. .pt)")
        buf = io.BytesIO()  # (torch's zip writer turns a full disk into a RuntimeError)
        torch.save(self.actor.state_dict(), buf)
        with atomic_open(path) as fh:  # a full disk or a kill leaves the previous weights
            fh.write(buf.getvalue())
        meta = {
            "plan_digest": self.plan_digest,
            "config": asdict(self.config),
            "name": self.name,
            "digest": self.digest(),
        }
        atomic_write_text(path.with_suffix(".json"), json.dumps(meta, indent=1))
        return path


def load_mappo(path: str | Path, plan: Plan) -> MappoRobots:
    """Robots saved by :meth:`MappoRobots.save`, for ``plan`` (``ValueError`` for another)."""
    import torch

    path = Path(path)
    meta = json.loads(path.with_suffix(".json").read_text())
    if meta["plan_digest"] != plan.digest():
        raise ValueError(
            f"{path} was trained on plan {meta['plan_digest'][:12]}, not on this plan "
            f"({plan.digest()[:12]} of {plan.scenario.name!r})"
        )
    from secenv.env.batched import BatchedEnv

    cfg = MappoConfig(**meta["config"])
    env = BatchedEnv(plan=plan, batch_size=1, **cfg.env_options)
    actor, _ = _modules(env.n, env.robot_obs_dim, cfg)
    actor.load_state_dict(torch.load(path, weights_only=True))
    robots = MappoRobots(actor, plan.digest(), cfg, meta["name"], (env.n, env.robot_obs_dim))
    if robots.digest() != meta.get("digest", robots.digest()):
        raise ValueError(f"{path}: the weights do not match the digest of {path.stem}.json")
    return robots


def train_mappo(
    plan: Plan | str, config: MappoConfig | None = None, progress: bool = False
) -> tuple[MappoRobots, list[dict[str, float]]]:
    """Train the robots of ``plan`` with MAPPO (module docstring); returns the trained robots
    and, per iteration, the robots' mean reward per step and the last minibatch's losses."""
    import torch
    from torch import nn
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
    from torchrl.objectives import ClipPPOLoss, ValueEstimators
    from tqdm import tqdm

    from secenv.env.batched import resolve

    cfg = config or MappoConfig()
    plan = resolve(None, plan)
    torch.manual_seed(cfg.seed)
    env = torchrl_env(plan, cfg.attacker, cfg.seed, **cfg.env_options)
    n = len(env.group_map["robots"])
    obs_dim = env.observation_spec["robots", "observation"].shape[-1]
    actor, critic = _modules(n, obs_dim, cfg)
    collector = Collector(
        env,
        actor,
        frames_per_batch=cfg.frames,
        total_frames=cfg.frames * cfg.iterations,
    )
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(cfg.frames),
        sampler=SamplerWithoutReplacement(),
        batch_size=cfg.minibatch,
    )
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, entropy_coeff=cfg.entropy)
    loss.set_keys(
        reward=("robots", "reward"),
        action=("robots", "action"),
        sample_log_prob=("robots", "sample_log_prob"),
        value=("robots", "state_value"),
        done=("robots", "done"),
        terminated=("robots", "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=cfg.gamma, lmbda=cfg.lmbda)
    optim = torch.optim.Adam(loss.parameters(), cfg.lr)
    history: list[dict[str, float]] = []
    bar = tqdm(total=cfg.iterations, desc="MAPPO robots", unit="it", disable=not progress)
    for it, batch in enumerate(collector):
        with torch.no_grad():
            loss.value_estimator(
                batch,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        buffer.extend(batch.reshape(-1))
        terms: dict[str, float] = {}
        for _ in range(cfg.epochs):
            for _ in range(cfg.frames // cfg.minibatch):
                out = loss(buffer.sample())
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
                terms = {k: float(out[k].detach()) for k in ("loss_objective", "loss_critic")}
        reward = float(batch["next", "robots", "reward"].mean())
        history.append({"iteration": it, "reward": reward, **terms})
        bar.update(1)
        bar.set_postfix(reward=f"{reward:+.4f}")
    bar.close()
    collector.shutdown()
    kind = "MAPPO" if cfg.centralised else "IPPO"
    name = f"{kind} seed {cfg.seed}"
    return MappoRobots(actor, plan.digest(), cfg, name, (n, obs_dim)), history
