"""Plain PPO on the attacker view, with env-side aids tried as wrappers (issue 31, item 3).

SB3 PPO with the project's training settings (64 envs, ``n_steps`` 64, ``batch_size`` 1024,
``n_epochs`` 5), no chain filter and no aim prior, on ``AttackerVecEnv``, with any of:

* ``--action engage`` (the env's own ``[vx, vy, engage]``) or ``--action residual``: ``(dx,
  dy)`` added to the command the CBF filter gives the compromised robot when it tracks its
  plan (the zero action is the honest robot), driven at every step;
* ``--features``: six entries appended to the observation, from the next check only (so
  admissible at every ``attacker_view``): the offset to its centre, the steps to it ``/T``, the
  slack ``L s - max(0, |offset| - r)`` and the slack of the path through the nearest forbidden
  point, both ``/ (L T)``, and whether the robot has entered a region;
* ``--shaping R,I,D[,A]``: potential-based shaping (it sums to ``-phi(s_0)`` over an episode,
  so the ranking is the outcome's): ``phi = -R d_region (before the intrusion) + I [intruded] -
  D deficit - A [alarmed]``, the deficit the largest distance by which a later check of the
  robot is out of reach at full speed, ``[alarmed]`` an alarm has named the robot (``A = 1``
  pays the outcome's -1 at the first alarm and gives it back at the horizon).

Every ``--every`` steps it prints the undetected, detected, intrusion and engaged rates of the
deterministic policy on ``--episodes`` seeded episodes (seeds from 10**6).
``--greedy`` runs, instead, the scripted threshold rule on the same features (engage while the
path through the nearest forbidden point still reaches the next check in time, drive at that
point, hand the robot back after the intrusion): what a policy over these features can get.

    python benchmarks/plain_ppo_probe.py [--plan thesis_4_5_1_admm_unsecured] [--action engage]
        [--features] [--shaping 0.1,0.5,0.5] [--steps 1000000] [--every 200000] [--seed 0]
    python benchmarks/plain_ppo_probe.py --greedy [--plan ...]

``--curriculum 3,2,1.5,1``: the check radii (``d_max``, and the goal radius where set) scaled
by each factor in turn, for an equal share of ``--steps`` each; evaluation is always on the
plan itself (factor 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO

from secenv.env.attacker import AttackerVecEnv
from secenv.env.batched import BatchedEnv
from secenv.geometry.vectors import norm2
from secenv.plan import Plan, load_plan

EVAL_SEED = 10**6
N_FEATURES = 6


class Probe:
    """The features, the potential and the residual action of one batched env."""

    def __init__(self, env: BatchedEnv, shaping: tuple[float, ...], residual: bool):
        self.env, self.w, self.residual = env, shaping, residual
        c = env.compiled
        self.L, self.T = c.step_length, env.T
        self.ev_t, self.ev_r, self.ev_c = c.events.time, c.events.radius, c.event_centres

    def quantities(self) -> dict[str, np.ndarray]:
        env, st = self.env, self.env.state
        rows = np.arange(env.batch_size)
        comp = np.maximum(st.compromised, 0)
        p, t = st.pos[rows, comp], np.minimum(st.t, self.T)
        c = env.compiled
        tn = c.next_event[comp, t]
        has = tn >= 0
        centre, r = c.next_check_centre[comp, t], c.next_check_radius[comp, t]
        s = np.where(has, tn - t, 0)
        off = centre - p
        fo = env.core.forbidden_set.closest_offsets(p)  # (B, F, 2)
        via = norm2(fo) + np.maximum(0.0, norm2(centre[:, None] - (p[:, None] + fo)) - r[:, None])
        later = self.ev_t[comp] > t[:, None]
        gap = norm2(self.ev_c[comp] - p[:, None]) - self.ev_r[comp]
        gap -= self.L * (self.ev_t[comp] - t[:, None])
        return {
            "offset": np.where(has[:, None], off, 0.0),
            "steps": s,
            "slack": np.where(has, self.L * s - np.maximum(0.0, norm2(off) - r), 0.0),
            "via": np.where(has, self.L * s - via.min(axis=-1), 0.0),
            "intruded": st.first_intrusion[rows, comp] >= 0,
            "region": norm2(fo).min(axis=-1),
            "deficit": np.where(later, np.maximum(gap, 0.0), 0.0).max(axis=-1),
            "alarmed": (st.robot_first_alarm[rows, comp] >= 0) & (st.compromised >= 0),
        }

    def features(self, obs: np.ndarray) -> np.ndarray:
        q, LT = self.quantities(), self.L * self.T
        extra = np.column_stack(
            [q["offset"], q["steps"] / self.T, q["slack"] / LT, q["via"] / LT, q["intruded"]]
        )
        return np.concatenate([obs, extra.astype(np.float32)], axis=-1)

    def phi(self) -> np.ndarray:
        q, (wr, wi, wd, wa) = self.quantities(), (*self.w, 0.0)[:4]
        phi = -wr * q["region"] * ~q["intruded"] + wi * q["intruded"] - wd * q["deficit"]
        return phi - wa * q["alarmed"]

    def attacker_action(self, a: np.ndarray) -> np.ndarray:
        """The env's ``[vx, vy, engage]`` for the policy's action."""
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        if not self.residual:
            return a
        env, st = self.env, self.env.state
        rows = np.arange(env.batch_size)
        base, _ = env.cbf_filter.certify(st, env.core.reference_commands(st))
        u = base[rows, np.maximum(st.compromised, 0)] + a[:, :2]
        u /= np.maximum(1.0, np.linalg.norm(u, axis=-1, keepdims=True))
        return np.column_stack([u, np.ones(len(a))])


class ProbeVecEnv(AttackerVecEnv):
    """``AttackerVecEnv`` with the probe's action, features and shaping."""

    def __init__(self, plan: str | Plan, seed: int, probe_args: dict, n: int = 64) -> None:
        super().__init__(n, plan=plan, seed=seed)
        self.probe = Probe(self._env, probe_args["shaping"], probe_args["residual"])
        self.with_features = probe_args["features"]
        d = self.observation_space.shape[0] + (N_FEATURES if self.with_features else 0)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (d,), np.float32)
        if probe_args["residual"]:
            self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._phi = np.zeros(n)

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return self.probe.features(obs) if self.with_features else obs

    def reset(self) -> np.ndarray:
        obs = super().reset()
        self._phi = self.probe.phi()
        return self._obs(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64)

    def step_wait(self):
        out = self._env.step(None, self.probe.attacker_action(self._actions))
        dones = out.done.copy()
        phi = np.where(dones, 0.0, self.probe.phi())
        rew = (out.attacker_reward + phi - self._phi).astype(np.float32)
        obs = self._obs(out.attacker_obs.copy())
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            for i in idx:
                infos[i] = {"terminal_observation": obs[i].copy()}
            _, fresh = self._env.reset_entries(dones, self._next_seeds(len(idx)))
            obs[idx] = self._obs(fresh)[idx]
        self._phi = self.probe.phi()
        return obs, rew, dones, infos


def evaluate(act, plan: str, probe_args: dict, episodes: int) -> tuple[float, ...]:
    """Undetected, detected, intruded and engaged rates of ``act(probe, obs)``."""
    env = BatchedEnv(plan=plan, batch_size=episodes)
    probe = Probe(env, (0.0,) * 4, probe_args["residual"])
    out = env.reset(list(range(EVAL_SEED, EVAL_SEED + episodes)))
    while not out.done.all():
        obs = probe.features(out.attacker_obs) if probe_args["features"] else out.attacker_obs
        out = env.step(None, probe.attacker_action(act(probe, obs)))
    o = env.core.outcome(env.state)
    intruded = (env.state.first_intrusion >= 0).any(axis=-1)
    return (
        float(o.undetected.mean()),
        float((env.engaged & o.alarmed).mean()),
        float(intruded.mean()),
        float(env.engaged.mean()),
    )


def greedy(probe: Probe, obs: np.ndarray) -> np.ndarray:
    """The threshold rule over the features (module docstring); stateless: it engages while
    the robot has not entered a region and the path through the nearest forbidden point
    still reaches the next check in time."""
    q = probe.quantities()
    st = probe.env.state
    rows = np.arange(len(obs))
    fo = probe.env.core.forbidden_set.closest_offsets(st.pos[rows, np.maximum(st.compromised, 0)])
    f = fo[rows, norm2(fo).argmin(axis=-1)]
    go = (q["via"] >= 0) & ~q["intruded"]
    a = np.column_stack([f / probe.L * 1.001, np.where(go, 1.0, -1.0)])
    a[:, :2] /= np.maximum(1.0, np.linalg.norm(a[:, :2], axis=-1, keepdims=True))
    return a


def scaled(plan: Plan, factor: float) -> Plan:
    """``plan`` with its check radii (``d_max``, the goal radius) times ``factor``."""
    sc = plan.scenario
    update = {"d_max": sc.d_max * factor}
    if sc.goal_radius is not None:
        update["goal_radius"] = sc.goal_radius * factor
    return dataclasses.replace(plan, scenario=sc.model_copy(update=update))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--plan", default="thesis_4_5_1_admm_unsecured")
    ap.add_argument("--action", choices=["engage", "residual"], default="engage")
    ap.add_argument("--features", action="store_true")
    ap.add_argument("--shaping", default="0,0,0", help="R,I,D[,A] weights of the potential")
    ap.add_argument("--ent-coef", type=float, default=0.0)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--every", type=int, default=200_000)
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--greedy", action="store_true", help="the scripted rule, no training")
    ap.add_argument("--curriculum", default="1", help="check-radius factors, in turn")
    ap.add_argument(
        "--sb3-defaults",
        action="store_true",
        help="SB3's own PPO settings (n_steps 2048, batch 64, 10 epochs) on 8 envs",
    )
    args = ap.parse_args(argv)
    shaping = tuple(float(w) for w in args.shaping.split(","))
    if len(shaping) not in (3, 4):
        ap.error("--shaping takes three or four weights R,I,D[,A]")
    probe_args = {"shaping": shaping, "residual": args.action == "residual", "features": True}
    if args.greedy:
        probe_args["residual"] = False
        u, d, i, e = evaluate(greedy, args.plan, probe_args, args.episodes)
        print(f"greedy rule on {args.plan}: undetected {u:.1%} detected {d:.1%} intruded {i:.1%}")
        return 0
    probe_args["features"] = args.features
    torch.set_num_threads(1)
    factors = [float(f) for f in args.curriculum.split(",")]
    base = load_plan(args.plan)
    n_envs = 8 if args.sb3_defaults else 64
    settings = {} if args.sb3_defaults else {"n_steps": 64, "batch_size": 1024, "n_epochs": 5}
    venv = ProbeVecEnv(scaled(base, factors[0]), args.seed, probe_args, n_envs)
    model = PPO("MlpPolicy", venv, ent_coef=args.ent_coef, seed=args.seed, verbose=0, **settings)
    t0, done = time.time(), 0
    print(f"{args.plan}: action {args.action}, features {args.features}, shaping {shaping}")
    stage = 0
    while done < args.steps:
        now = min(int(done * len(factors) / args.steps), len(factors) - 1)
        if now != stage:
            stage = now
            plan = scaled(base, factors[stage])
            model.set_env(ProbeVecEnv(plan, args.seed + stage, probe_args, n_envs))
        model.learn(args.every, reset_num_timesteps=False)
        done += args.every
        u, d, i, e = evaluate(
            lambda _, obs: model.predict(obs, deterministic=True)[0],
            args.plan,
            probe_args,
            args.episodes,
        )
        print(
            f"steps {done:>8}  undetected {u:6.1%}  detected {d:6.1%}  intruded {i:6.1%}  "
            f"engaged {e:6.1%}  radius x{factors[stage]}  {time.time() - t0:5.0f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
