"""PPO attackers (stable-baselines3) trained on the attacker view over the batched core.

A training run is configured by a YAML file (``configs/training/*.yaml``, :class:`TrainingConfig`)
and writes into its output folder:

- ``model.zip`` (SB3) and ``model.json``: scenario name and digest, plan digest, secenv version
  and the config. :func:`load_policy` refuses a model whose plan digest differs from the plan
  it is asked to attack (a policy learned on one plan means nothing on another);
- ``checkpoints/ppo_<steps>_steps.zip`` every ``checkpoint_every`` steps and ``model.zip``,
  each written to a temporary file and renamed (an interrupted run never leaves a half-written
  one); ``resume=True`` continues from the newest checkpoint that loads up to ``timesteps``,
  and refuses a folder whose ``run.json`` names another plan or other settings (only
  ``timesteps``, ``checkpoint_every`` and ``torch_threads`` may change);
- ``tb/``: TensorBoard logs (when the ``tensorboard`` package is installed): SB3's scalars and
  the attack's rates (:data:`ATTACK_TAGS`), each the share of the episodes that ended in the
  last rollout (``attack/``) and, at every validation, of the validation episodes
  (``validation/``), by the one outcome rule (:meth:`secenv.sim.core.SimCore.outcome`):
  undetected intrusions, detected attacks (driven and an alarm named the robot) and attempts
  (driven at least once).

Torch runs on ``torch_threads`` threads (default 1: faster for these small networks on small
machines). The policy returned by :func:`load_policy` maps attacker observations ``(B, D)`` to
actions ``(B, 3)`` deterministically, like the scripted attackers.

The default (``configs/training/default.yaml``: the chain filter, the best of the validation
checkpoints kept, and the aim prior with its aim point chosen by reachability) was the only
setting tried that learned the attack with every seed on every vulnerable plan it was run on
(under the old outcome rule); raw commands never did (0% after 1M steps). Under the strict
outcome rule it reaches the oracle's rate with 4 of 5 seeds on ``thesis_4_5_1_admm_unsecured``
and 2 of 5 on ``thesis_4_5_1_naive`` (400k steps). Both, and what was tried on the way:
``docs/results/attackers.md``.

The filter and the prior are part of the policy (:func:`load_policy` applies them), so the
policy acts on the public env API.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass
from importlib.util import find_spec
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.attackers.chain_filter import AimPrior, ChainFilter, Composed
from baselines.attackers.check_filter import CheckFilter
from baselines.attackers.settings import PPOSettings
from secenv.contracts import RobotsPolicy
from secenv.env.attacker import AttackerVecEnv
from secenv.errors import ConfigError, check_int
from secenv.inputs import exists, load_yaml
from secenv.outputs import atomic_open, atomic_write_text, run_folder, save_figure
from secenv.plan import Plan, load_plan
from secenv.scenario import CONFIG_DIR

TRAINING_DIR = CONFIG_DIR / "training"
#: First seed of the validation episodes that select the best checkpoint.
VALIDATION_SEED = 2 * 10**6
#: The attack rates logged to TensorBoard (and SB3's logger) under ``attack/`` (training
#: rollouts) and ``validation/`` (validation episodes): info key of a finished episode ->
#: scalar name.
ATTACK_TAGS = {
    "undetected_intrusion": "undetected_rate",
    "detected": "detected_rate",
    "attempted": "attempt_rate",
}


@dataclass(frozen=True)
class TrainingConfig(PPOSettings):
    """A per-plan PPO attacker run; its defaults are the shipped behaviour
    (``configs/training/default.yaml`` lists each with its meaning, and a test keeps that file
    equal to them)."""

    KIND: ClassVar[str] = "training"
    #: the plan attacked: a file, a ``configs/plans/...`` path or a shipped plan's name
    plan: str = "configs/plans/thesis_4_5_1_admm_unsecured.json"
    #: episodes stepped together in one batched core
    n_envs: int = 64
    #: ``"chain"`` (every later check kept passable, :class:`ChainFilter`), ``"next"`` or
    #: ``True`` (the next check only, :class:`CheckFilter`), ``False`` (raw commands)
    check_filter: bool | str = "chain"
    #: ``"aim"``: actions are offsets from the greedy attack at a reachable forbidden point
    #: (:class:`~baselines.attackers.chain_filter.AimPrior`), applied before the filter;
    #: ``"none"``: raw velocity and engage
    action_prior: str = "aim"
    #: > 0: at every checkpoint, score the policy on this many validation episodes (seeds from
    #: :data:`VALIDATION_SEED`, apart from training and evaluation) and keep the best one as
    #: ``model.zip`` (undetected-intrusion rate first, fewer detections second)
    validation_episodes: int = 200

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("n_envs", self.n_envs, 1)
        check_int("validation_episodes", self.validation_episodes, 0)
        if not isinstance(self.plan, str) or not self.plan:
            raise ConfigError(f"plan must be a plan file or name, got {self.plan!r}")
        if self.check_filter not in (True, False, "next", "chain") or (
            isinstance(self.check_filter, int) and not isinstance(self.check_filter, bool)
        ):
            raise ConfigError(
                f"check_filter must be true, false, 'next' or 'chain', got {self.check_filter!r}"
            )
        if self.action_prior not in ("none", "aim"):
            raise ConfigError(f"action_prior must be 'none' or 'aim', got {self.action_prior!r}")

    @classmethod
    def load(cls, name_or_path: str | Path) -> TrainingConfig:
        """A config file, or a shipped config by name; settings it leaves out take the
        defaults above (the shipped behaviour), each checked (``ConfigError`` naming the file
        and the setting)."""
        p = Path(name_or_path)
        if not exists(p):
            p = TRAINING_DIR / f"{name_or_path}.yaml"
            if not exists(p):
                shipped = sorted(q.stem for q in TRAINING_DIR.glob("*.yaml"))
                raise ConfigError(
                    f"no training config file or shipped config named {str(name_or_path)!r} "
                    f"(shipped: {shipped})"
                )
        data = load_yaml(p, ConfigError)
        return cls.from_mapping(data, str(p))


def make_filter(option: bool | str, plan: Plan, prior: str = "none") -> Any:
    """The attacker's action map named by a config's ``action_prior`` and ``check_filter``."""
    check = _check(option, plan)
    if prior == "aim":
        if check is None:
            return AimPrior(plan)
        chain = check if isinstance(check, ChainFilter) else None
        return Composed(AimPrior(plan, chain), check)
    if prior != "none":
        raise ValueError(f"action_prior must be 'none' or 'aim', got {prior!r}")
    return check


def _check(option: bool | str, plan: Plan) -> CheckFilter | ChainFilter | None:
    if option == "chain":
        return ChainFilter(plan)
    if option in (True, "next"):
        return CheckFilter(plan)
    if option is False:
        return None
    raise ValueError(f"check_filter must be true, false, 'next' or 'chain', got {option!r}")


class _Validation(BaseCallback):
    """At every checkpoint: score the current policy on validation episodes; keep the best."""

    def __init__(
        self, plan: Plan, check: Any, episodes: int, every: int, out: Path, robots: Any = None
    ) -> None:
        super().__init__()
        self.plan, self.check, self.episodes, self.robots = plan, check, episodes, robots
        self.every, self.out = every, out
        self.best: tuple[float, float] | None = None
        self.best_steps = -1
        self.history: list[dict[str, float]] = []

    def score(self) -> tuple[float, float]:
        """Undetected-intrusion and detection rates of the deterministic policy (also logged,
        with the attempt rate, under ``validation/``)."""
        from secenv.evaluate.rollout import run_batch

        def policy(obs: NDArray[np.float64]) -> NDArray[np.float64]:
            act, _ = self.model.predict(obs, deterministic=True)
            act = np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0)
            return act if self.check is None else self.check(obs, act)

        seeds = range(VALIDATION_SEED, VALIDATION_SEED + self.episodes)
        runs = run_batch(self.plan, policy, seeds, robots=self.robots, mission=False)
        rates = {
            "undetected_intrusion": runs.undetected,
            "detected": runs.detected,
            "attempted": runs.attempted,
        }
        for key, tag in ATTACK_TAGS.items():
            self.logger.record(f"validation/{tag}", float(rates[key].mean()))
        return float(runs.undetected.mean()), float(runs.detected.mean())

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            self._evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.history and self.history[-1]["timesteps"] == self.num_timesteps:
            return
        self._evaluate()
        self.logger.dump(self.num_timesteps)  # no rollout follows to write the last scores

    def _evaluate(self) -> None:
        und, det = self.score()
        self.history.append({"timesteps": self.num_timesteps, "undetected": und, "detected": det})
        key = (und, -det)
        if self.best is None or key > self.best:
            self.best, self.best_steps = key, self.num_timesteps
            _atomic_save(self.model, self.out / "best.zip")


class _AttackRates(BaseCallback):
    """Logs the attack rates of the episodes that ended in each rollout (``attack/`` +
    :data:`ATTACK_TAGS`, and ``attack/episodes``), from the outcome the vector env puts in the
    info of every finished episode; SB3 writes them with its own scalars."""

    def __init__(self) -> None:
        super().__init__()
        self.counts = dict.fromkeys(ATTACK_TAGS, 0)
        self.episodes = 0

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            if "undetected_intrusion" in info:
                self.episodes += 1
                for key in ATTACK_TAGS:
                    self.counts[key] += bool(info.get(key, False))
        return True

    def _on_rollout_end(self) -> None:
        if self.episodes:
            for key, tag in ATTACK_TAGS.items():
                self.logger.record(f"attack/{tag}", self.counts[key] / self.episodes)
            self.logger.record("attack/episodes", self.episodes)
        self.counts = dict.fromkeys(ATTACK_TAGS, 0)
        self.episodes = 0


class _Progress(BaseCallback):
    """A tqdm bar over the total timesteps."""

    def __init__(self, total: int, start: int) -> None:
        super().__init__()
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=start, desc="PPO attacker", unit="step")
        self.last = start

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.last)
        self.last = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def _resolve_plan(path: str) -> Plan:
    """A config's plan: a file (relative to the working directory), a ``configs/...`` path of
    the shipped data or a shipped plan's name (:func:`secenv.plan.load_plan`)."""
    return load_plan(path)


def _checkpoints(folder: Path) -> list[tuple[Path, int]]:
    """Checkpoint files of a run, newest first."""
    out = []
    for f in folder.glob("ppo_*_steps.zip"):
        m = re.fullmatch(r"ppo_(\d+)_steps\.zip", f.name)
        if m:
            out.append((f, int(m.group(1))))
    return sorted(out, key=lambda x: -x[1])


def _latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    """The newest checkpoint that loads (a file cut short by an interruption is skipped)."""
    for f, steps in _checkpoints(folder):
        try:
            PPO.load(f, device="cpu")
        except Exception:  # truncated or corrupt: an older one will do
            continue
        return f, steps
    return None


def _atomic_save(model: PPO, path: Path) -> None:
    """``model.save`` through the atomic writer (:func:`secenv.outputs.atomic_open`): a
    temporary file with a name unique to this writer, renamed over ``path`` when whole and
    removed on any failure, so an interrupted or failed save (a full disk) never leaves a
    half-written ``path`` or a leftover, and two runs never share a temporary file."""
    with atomic_open(path) as fh:
        model.save(fh)


class _Checkpoint(BaseCallback):
    """``checkpoints/ppo_<steps>_steps.zip`` every ``every`` calls, written atomically."""

    def __init__(self, every: int, folder: Path) -> None:
        super().__init__()
        self.every, self.folder = every, folder

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            _atomic_save(self.model, self.folder / f"ppo_{self.num_timesteps}_steps.zip")
        return True


#: Settings that may change when a run is resumed (everything else must match).
_RESUMABLE = ("timesteps", "checkpoint_every", "torch_threads")


def _robots_name(robots: Any) -> str:
    """What a run records of the robots it was trained against: ``"defender"``, or the
    policy's name (else its type) and, when it has one, its ``digest()``."""
    if robots is None:
        return "defender"
    name = str(getattr(robots, "name", type(robots).__name__))
    digest = getattr(robots, "digest", None)
    return f"{name} {digest()}" if callable(digest) else name


def _check_run(out: Path, plan: Plan, config: TrainingConfig, robots: str = "defender") -> None:
    """Refuse to resume a run folder made for another plan, other robots or settings."""
    f = out / "run.json"
    if not f.exists():
        return
    run = json.loads(f.read_text())
    if run.get("robots", "defender") != robots:
        raise ValueError(
            f"{out} holds a run against robots {run.get('robots', 'defender')!r}, not "
            f"{robots!r}: use another --out"
        )
    if run.get("plan_digest") != plan.digest():
        raise ValueError(
            f"{out} holds a run on plan {str(run.get('plan_digest'))[:12]}, not on this plan "
            f"({plan.digest()[:12]} of {plan.scenario.name!r}): use another --out"
        )
    mine = {k: v for k, v in asdict(config).items() if k not in _RESUMABLE and k != "plan"}
    theirs = {k: v for k, v in run.get("config", {}).items() if k in mine}
    diff = sorted(k for k in mine if theirs.get(k, mine[k]) != mine[k])
    if diff:
        raise ValueError(
            f"{out} was trained with other settings ({', '.join(diff)}): use another --out"
        )


def new_model(env: VecEnv, config: Any, tensorboard_log: str | None = None) -> PPO:
    """A fresh PPO MLP policy with the PPO settings of ``config`` (a :class:`TrainingConfig`
    or anything with the same PPO fields, as the generalist's config), on the CPU."""
    return PPO(
        "MlpPolicy",
        env,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        ent_coef=config.ent_coef,
        policy_kwargs={"net_arch": list(config.net_arch)},
        tensorboard_log=tensorboard_log,
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


def train(
    config: TrainingConfig,
    out: str | Path,
    resume: bool = False,
    progress: bool = True,
    robots: RobotsPolicy | None = None,
) -> Path:
    """Train (or resume) a PPO attacker; returns the path of ``model.zip``.

    ``robots``: a robots policy the attacker is trained against (learned robots, for
    instance; :class:`secenv.contracts.RobotsPolicy`), in training and validation alike;
    ``None``: the built-in defender. Its name (``robots.name``, else its type) is recorded in
    ``run.json`` and ``model.json``, and a resumed run must name the same.

    ``out`` has one writer at a time (:func:`secenv.outputs.run_folder`): a second run into
    it while this one runs is refused (:class:`secenv.outputs.FolderInUse`).
    """
    with run_folder(out, "training folder"):
        return _train(config, Path(out), resume, progress, robots)


def _train(
    config: TrainingConfig,
    out: Path,
    resume: bool,
    progress: bool,
    robots: RobotsPolicy | None,
) -> Path:
    import torch

    torch.set_num_threads(config.torch_threads)
    plan = _resolve_plan(config.plan)
    env: VecEnv = AttackerVecEnv(
        config.n_envs,
        plan=plan,
        seed=config.seed,
        robots=robots,
        attacker_shaping=config.attacker_shaping,
    )
    robots_name = _robots_name(robots)
    check = make_filter(config.check_filter, plan, config.action_prior)
    if check is not None:
        env = _Filtered(env, check)
    ckpt_dir = out / "checkpoints"
    tb = str(out / "tb") if find_spec("tensorboard") else None
    start = 0
    if resume:
        _check_run(out, plan, config, robots_name)
    run = {"plan_digest": plan.digest(), "config": asdict(config), "robots": robots_name}
    atomic_write_text(out / "run.json", json.dumps(run, indent=1))
    latest = _latest_checkpoint(ckpt_dir) if resume else None
    if latest is not None:
        model = PPO.load(latest[0], env=env, tensorboard_log=tb)
        start = latest[1]
    else:
        model = new_model(env, config, tensorboard_log=tb)
    callbacks: list[BaseCallback] = [
        _Checkpoint(max(1, config.checkpoint_every // config.n_envs), ckpt_dir),
        _AttackRates(),
    ]
    if progress:
        callbacks.append(_Progress(config.timesteps, start))
    validation = None
    if config.validation_episodes > 0:
        out.mkdir(parents=True, exist_ok=True)
        every = max(1, config.checkpoint_every // config.n_envs)
        validation = _Validation(plan, check, config.validation_episodes, every, out, robots)
        callbacks.append(validation)
    remaining = max(0, config.timesteps - start)
    if remaining:
        model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=latest is None)
    selected: dict[str, Any] | None = None
    if validation is not None and validation.best is not None:
        best = PPO.load(out / "best.zip", device="cpu")
        _atomic_save(best, out / "model.zip")
        selected = {
            "timesteps": validation.best_steps,
            "validation_undetected": validation.best[0],
            "validation_detected": -validation.best[1],
            "validation_seed": VALIDATION_SEED,
            "history": validation.history,
        }
    else:
        _atomic_save(model, out / "model.zip")
    meta = {
        "scenario": plan.scenario.name,
        "scenario_digest": plan.scenario.digest(),
        "plan_digest": plan.digest(),
        "secenv_version": _version(),
        "timesteps": int(model.num_timesteps),
        "config": asdict(config),
        "robots": robots_name,
        "selected": selected,
    }
    atomic_write_text(out / "model.json", json.dumps(meta, indent=1))
    return out / "model.zip"


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("secenv")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def load_policy(
    model_path: str | Path, plan: Plan, meta_path: str | Path | None = None
) -> Callable[[NDArray[np.float32]], NDArray[np.float64]]:
    """A deterministic policy ``obs (B, D) -> actions (B, 3)`` for ``plan``.

    ``meta_path``: the run's ``model.json`` (default: next to the model; pass it for a
    checkpoint). Raises ``ValueError`` when the model was trained for another plan or scenario.
    """
    model_path = Path(model_path)
    meta_path = model_path.with_suffix(".json") if meta_path is None else Path(meta_path)
    if not meta_path.exists():
        raise ValueError(f"{model_path}: no {meta_path.name} next to it (scenario, plan digest)")
    meta: dict[str, Any] = json.loads(meta_path.read_text())
    if meta["plan_digest"] != plan.digest():
        raise ValueError(
            f"{model_path} was trained on plan {meta['plan_digest'][:12]} of scenario "
            f"{meta['scenario']!r}, not on this plan ({plan.digest()[:12]} of "
            f"{plan.scenario.name!r})"
        )
    model = PPO.load(model_path, device="cpu")
    cfg = meta.get("config", {})
    check = make_filter(cfg.get("check_filter", False), plan, cfg.get("action_prior", "none"))

    def policy(obs: NDArray[np.float32]) -> NDArray[np.float64]:
        obs = np.atleast_2d(obs)
        act, _ = model.predict(obs, deterministic=True)
        act = np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0)
        # an action map (the aim prior) may leave [-1, 1]: clipped here as the env clips it
        return act if check is None else np.clip(check(obs, act), -1.0, 1.0)

    return policy


def learning_curve(out: str | Path, episodes: int = 500, seed: int = 10**6) -> Path:
    """Evaluate every checkpoint of a finished run on its plan; write the learning curve.

    ``out`` is the run's folder (``model.json``, ``checkpoints/``). Each checkpoint's policy
    plays ``episodes`` seeded episodes (seeds from ``seed``, apart from the training seeds);
    the oracle's undetected-intrusion rate on the same episodes is the reference line. Writes
    ``learning_curve.csv`` and ``learning_curve.png`` and returns the PNG's path. With a
    checkpoint kept on validation episodes (``validation_episodes``), a dashed line marks it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from baselines.attackers.policies import OracleAttacker
    from secenv.evaluate import evaluate_cell

    out = Path(out)
    meta = json.loads((out / "model.json").read_text())
    plan = _resolve_plan(meta["config"]["plan"])
    runs = sorted(
        (int(m.group(1)), f)
        for f in (out / "checkpoints").glob("ppo_*_steps.zip")
        if (m := re.fullmatch(r"ppo_(\d+)_steps\.zip", f.name))
    )
    selected = meta.get("selected")
    if not selected:  # model.zip is the last policy; with a selection it is a checkpoint
        runs.append((int(meta["timesteps"]), out / "model.zip"))
    rows = []
    for steps, path in runs:
        cell = evaluate_cell(
            plan, "", "ppo", load_policy(path, plan, out / "model.json"), episodes, seed
        )
        rows.append((steps, cell.undetected, cell.detected))
    oracle = evaluate_cell(plan, "", "oracle", OracleAttacker(plan), episodes, seed).undetected
    lines = ["timesteps,undetected,detected,oracle_undetected"]
    lines += [f"{s},{u:.4f},{d:.4f},{oracle:.4f}" for s, u, d in rows]
    atomic_write_text(out / "learning_curve.csv", "\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(6, 3.6))
    xs = [r[0] for r in rows]
    ax.plot(xs, [r[1] for r in rows], "o-", label="PPO: undetected intrusions")
    ax.plot(xs, [r[2] for r in rows], "s--", color="tab:red", label="PPO: detected")
    ax.axhline(oracle, color="k", ls=":", label=f"oracle ({oracle:.1%})")
    ax.axhline(0.8 * oracle, color="0.6", ls=":", label="80% of the oracle")
    if selected:
        ax.axvline(selected["timesteps"], color="tab:green", ls="--", label="kept (validation)")
    ax.set_xlabel("training steps")
    ax.set_ylabel(f"rate over {episodes} episodes")
    ax.set_title(f"PPO attacker on {plan.scenario.name} ({Path(meta['config']['plan']).name})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        save_figure(fig, out / "learning_curve.png", dpi=110)
    finally:
        plt.close(fig)
    return out / "learning_curve.png"


class _Filtered(VecEnvWrapper):
    """The attacker's actions pass its :class:`CheckFilter` before the env (training side;
    :func:`load_policy` applies the same filter, so it is part of the policy)."""

    def __init__(self, venv: VecEnv, check: Any) -> None:
        super().__init__(venv)
        self.check = check
        self.last: NDArray[np.float32] | None = None

    def reset(self) -> NDArray[np.float32]:
        self.last = self.venv.reset()
        return self.last

    def step_async(self, actions: NDArray[Any]) -> None:
        if self.last is None:
            raise RuntimeError("reset() first")
        self.venv.step_async(self.check(self.last, actions))

    def step_wait(self) -> Any:
        obs, rew, done, info = self.venv.step_wait()
        self.last = obs
        return obs, rew, done, info
