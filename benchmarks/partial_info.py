"""The partial-information table (issue 31, item 4): at ``attacker_view=k``, the full-knowledge
oracle, the best view-admissible analytic attacker and plain PPO trained on a family of plans,
on held-out plans of the same family, in one run.

    python benchmarks/partial_info.py [--kind watched] [--held-out 50] [--train 60]
        [--views 1,3] [--seeds 0] [--steps 1000000] [--action strike] [--episodes 50]
        [--secured 10]
        [--cache runs/partial_info/plans] [--models runs/partial_info/models] [--full-view]
        [--train-only]

Plans: :func:`secenv.worlds.family` of ``--kind``: training seeds from 100 (``--train``
plans), held-out seeds from 5000 (``--held-out`` plans), so the splits are disjoint, and
``--secured`` secured plans of the kind's secured twin from seed 5000 (the 0-undetected row).

Attackers, on the same seeded episodes of each held-out plan (``--episodes``, seeds from
10**6, the built-in defender):

* ``oracle``: :class:`baselines.attackers.OracleAttacker` (the whole plan; the upper bound);
* ``analytic``: :class:`baselines.attackers.view.ViewAttacker` in its four variants
  (``hand_back`` ``check`` / ``raid``, without and with ``pre_position``) at every view
  ``k' <= k`` (a view of ``k`` events may ignore the last ones); per view, the best single
  rule on the summed rate (``rule``), and the best rule per plan chosen with hindsight
  (``best``: an upper bound on what one analytic rule gets);
* plain PPO, seed ``S``: SB3 PPO (``MlpPolicy`` 64x64, the project's PPO settings: 64 envs,
  ``n_steps`` 64, ``batch_size`` 1024, ``n_epochs`` 5; SB3's defaults otherwise) trained
  ``--steps`` steps on :class:`secenv.env.family.AttackerFamilyVecEnv` over the training plans
  (``attacker_view=k``, the relative view, 8 slots of 8 episodes, seed ``S``), with the env's
  own reward (+1 undetected, -1 detected, no shaping) and the env's ``--action``: ``strike``
  (default; :mod:`secenv.env.strike`, the decision when to strike, ``strike_start="random"``
  in training) or ``velocity`` (``[vx, vy, engage]``). No chain filter, no aim prior, no
  checkpoint selection. The final policy, deterministic, is evaluated through the relative
  view of each held-out plan (the strike from ``attacker.from_time``, as the plain env has
  it). A model found in ``--models`` is loaded, not trained again (its training wall time is
  read from its ``.json``); ``--train-only`` trains the missing ones and stops.

Rates are undetected intrusions (no alarm on the compromised robot at any step,
:meth:`secenv.sim.core.SimCore.outcome`) per episode; sums are over the held-out plans. The
95% intervals are a bootstrap over plans (``--boot`` resamples of the held-out plans, the
2.5 and 97.5 percentiles of the resampled sum; the episodes of a plan are fixed seeds, so the
plans are the random draw); the learned-minus-analytic margin is bootstrapped paired (the same
resampled plans for both). Markdown on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.attackers import OracleAttacker
from baselines.attackers.view import ViewAttacker
from secenv.env import BatchedEnv
from secenv.env.relative import RelativeView
from secenv.env.strike import StrikeAction
from secenv.plan import Plan
from secenv.worlds import family, secured_twin

Array = NDArray[np.float64]
#: the evaluation episodes' first seed (that of ``benchmarks/view_attackers.py``)
EVAL_SEED = 10**6
#: the ViewAttacker variants (``benchmarks/view_attackers.py``): name -> (hand_back, pre_position)
VARIANTS = {
    "check": ("check", False),
    "raid": ("raid", False),
    "check+pre": ("check", True),
    "raid+pre": ("raid", True),
}
TRAIN_FIRST, HELD_OUT_FIRST = 100, 5000
#: PPO's settings (the project's plain-PPO settings; SB3 defaults otherwise)
PPO_KW: dict[str, Any] = {"n_steps": 64, "batch_size": 1024, "n_epochs": 5}
NUM_ENVS, PER_SLOT = 64, 8


def undetected(
    plan: Plan, make: Callable[[BatchedEnv], Callable[[Array], Array]], view: int | str, n: int
) -> tuple[float, float]:
    """Undetected and detected rates over the ``n`` evaluation episodes of ``plan`` of the
    policy ``make(env)`` (on the env's attacker observation of ``view``, to its
    ``[vx, vy, engage]``); detected: the attacker drove its robot and an alarm named it."""
    env = BatchedEnv(plan=plan, batch_size=n, attacker_view=view)
    policy = make(env)
    out = env.reset(list(range(EVAL_SEED, EVAL_SEED + n)))
    while not out.done.all():
        out = env.step(None, np.asarray(policy(out.attacker_obs), dtype=np.float64))
    o = env.core.outcome(env.state)
    return float(o.undetected.mean()), float((env.engaged & o.alarmed).mean())


def learned(model: Any, k: int, action: str) -> Callable[[BatchedEnv], Callable[[Array], Array]]:
    """The deterministic policy of an SB3 ``model`` trained on the relative view of ``k``
    with ``attacker_action=action`` (the strike from ``attacker.from_time``, as the plain env
    has it)."""

    def make(env: BatchedEnv) -> Callable[[Array], Array]:
        view = RelativeView(env.plan, k)
        strike = StrikeAction(env) if action == "strike" and env.core.forbidden else None

        def act(obs: Array) -> Array:
            if action == "strike" and strike is None:  # no region: nothing to strike at
                return np.tile([0.0, 0.0, -1.0], (len(obs), 1))
            a, _ = model.predict(view(obs), deterministic=True)
            a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
            return a if strike is None else strike(a)

        return act

    return make


def oracle_of(env: BatchedEnv) -> Callable[[Array], Array]:
    return OracleAttacker(env.plan)


def rule_of(hand_back: str, pre: bool) -> Callable[[BatchedEnv], Callable[[Array], Array]]:
    def make(env: BatchedEnv) -> Callable[[Array], Array]:
        return ViewAttacker(env.plan, hand_back=hand_back, pre_position=pre)

    return make


def boot_sum(x: Array, idx: NDArray[np.int64]) -> tuple[float, float]:
    """The 95% bootstrap interval of ``x.sum()`` over the resampled plan indices ``idx``."""
    s = x[idx].sum(axis=1)
    return float(np.percentile(s, 2.5)), float(np.percentile(s, 97.5))


def _progress(label: str) -> Any:
    """An SB3 callback printing, to stderr every ~50k steps, the training episodes' undetected
    and detected rates since the last print (the learning curve, in the log)."""
    import sys

    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.und = self.det = self.eps = 0
            self.next = 50_000
            self.t0 = time.time()

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "undetected_intrusion" in info:
                    self.eps += 1
                    self.und += int(info["undetected_intrusion"])
                    self.det += int(info["detected"])
            if self.num_timesteps >= self.next and self.eps:
                print(
                    f"{label}: {self.num_timesteps:,} steps, {time.time() - self.t0:.0f} s: "
                    f"undetected {self.und / self.eps:.3f}, detected {self.det / self.eps:.3f} "
                    f"({self.eps} episodes)",
                    file=sys.stderr,
                    flush=True,
                )
                self.und = self.det = self.eps = 0
                self.next += 50_000
            return True

    return Progress()


def train(plans: list[Plan], k: int, seed: int, steps: int, path: Path, action: str) -> float:
    """Train plain PPO at ``attacker_view=k`` with ``attacker_action=action`` (the strike
    with ``strike_start="random"``); saves ``path`` (.zip) and its wall time."""
    import torch
    from stable_baselines3 import PPO

    from secenv.env.family import AttackerFamilyVecEnv

    torch.set_num_threads(1)
    t0 = time.time()
    opts: dict[str, Any] = {"attacker_action": action}
    if action == "strike":
        opts["strike_start"] = "random"
    env = AttackerFamilyVecEnv(
        plans, NUM_ENVS, per_slot=PER_SLOT, seed=seed, attacker_view=k, **opts
    )
    model = PPO("MlpPolicy", env, seed=seed, verbose=0, **PPO_KW)
    model.learn(steps, callback=_progress(f"k={k} seed {seed}"))
    wall = time.time() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    meta = {"wall_s": wall, "steps": steps, "action": action, "plans": len(plans)}
    path.with_suffix(".json").write_text(json.dumps(meta))
    return wall


def model_path(args: argparse.Namespace, k: int, seed: int) -> Path:
    """Where the PPO model of ``k`` and ``seed`` is kept (with its ``.json``)."""
    name = f"{args.kind}_ppo_{args.action}_k{k}_s{seed}_{args.steps}_{args.train}.zip"
    return Path(args.models) / name


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--kind", default="watched")
    ap.add_argument("--held-out", type=int, default=50)
    ap.add_argument("--train", type=int, default=60)
    ap.add_argument("--secured", type=int, default=10)
    ap.add_argument("--views", default="1,3")
    ap.add_argument("--seeds", default="0", help="PPO seeds ('' for no learned rows)")
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument(
        "--action", default="strike", choices=["strike", "velocity"], help="attacker_action"
    )
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--boot", type=int, default=10_000)
    ap.add_argument("--cache", default="runs/partial_info/plans")
    ap.add_argument("--models", default="runs/partial_info/models")
    ap.add_argument("--full-view", action="store_true", help="the rules with the whole plan too")
    ap.add_argument("--train-only", action="store_true", help="train the missing models, stop")
    ap.add_argument("--no-train", action="store_true", help="leave out the models not trained yet")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    views = [int(v) for v in args.views.split(",")]
    seeds = [int(s) for s in args.seeds.split(",") if s != ""]
    n = args.episodes
    t_start = time.time()
    twin = secured_twin(args.kind)
    train_plans = family(args.kind, TRAIN_FIRST, args.train, cache=args.cache) if seeds else []
    if args.train_only:
        for k in views:
            for s in seeds:
                path = model_path(args, k, s)
                if not path.exists():
                    wall = train(train_plans, k, s, args.steps, path, args.action)
                    print(f"trained k={k} seed {s}: {wall:.0f} s -> {path}", flush=True)
        return 0
    held = family(args.kind, HELD_OUT_FIRST, args.held_out, cache=args.cache)
    secured = family(twin, HELD_OUT_FIRST, args.secured, cache=args.cache)
    t_plans = time.time() - t_start
    print(
        f"family `{args.kind}`: {len(train_plans)} training plans (seeds from {TRAIN_FIRST}), "
        f"{len(held)} held-out (seeds from {HELD_OUT_FIRST}), {len(secured)} secured "
        f"(`{twin}`, seeds from {HELD_OUT_FIRST}); {n} episodes per plan and attacker (seeds "
        f"from {EVAL_SEED}); plans in {t_plans:.0f} s\n",
        flush=True,
    )
    # --- oracle and analytic, per held-out plan -----------------------------------------
    t0 = time.time()
    P = len(held)
    oracle, oracle_det = np.array([undetected(p, oracle_of, "plan", n) for p in held]).T
    a_views: list[int | str] = [*sorted({1, *views}), *(["plan"] if args.full_view else [])]
    rule = {
        (kk, name): np.array([undetected(p, rule_of(h, pre), kk, n) for p in held]).T
        for kk in a_views
        for name, (h, pre) in VARIANTS.items()
    }
    t_analytic = time.time() - t0
    # --- learned ------------------------------------------------------------------------
    from stable_baselines3 import PPO

    rates: dict[tuple[int, int], Array] = {}
    walls: dict[tuple[int, int], float] = {}
    sec_learned: dict[tuple[int, int], float] = {}
    for k in views:
        for s in seeds:
            path = model_path(args, k, s)
            if args.no_train and not path.exists():
                print(f"(no model for k={k} seed {s}: left out)\n")
                continue
            if path.exists():
                walls[(k, s)] = json.loads(path.with_suffix(".json").read_text())["wall_s"]
            else:
                walls[(k, s)] = train(train_plans, k, s, args.steps, path, args.action)
            model = PPO.load(path, device="cpu")
            pol = learned(model, k, args.action)
            rates[(k, s)] = np.array([undetected(p, pol, k, n) for p in held]).T
            sec_learned[(k, s)] = sum(undetected(p, pol, k, n)[0] for p in secured)
    sec_oracle = sum(undetected(p, oracle_of, "plan", n)[0] for p in secured)
    sec_rule = {
        (kk, name): sum(undetected(p, rule_of(h, pre), kk, n)[0] for p in secured)
        for kk, name in rule
        for h, pre in [VARIANTS[name]]
    }
    # --- the table ----------------------------------------------------------------------
    idx = np.random.default_rng(0).integers(0, P, (args.boot, P))
    lo, hi = boot_sum(oracle, idx)
    print(f"(the oracle's detected rate, summed: {oracle_det.sum():.2f})\n")
    print(
        f"Sums over the {P} held-out plans of the undetected rate, 95% bootstrap interval over "
        f"plans ({args.boot} resamples); the oracle {oracle.sum():.2f} [{lo:.2f}, {hi:.2f}] "
        "at every view\n"
    )
    print(
        "| k | oracle | best analytic rule (k' <= k) | best rule per plan (hindsight) "
        "| learned (plain PPO) | learned - best rule | training wall |"
    )
    print("|---|---|---|---|---|---|---|")
    for k in views:
        cands = {key: v[0] for key, v in rule.items() if key[0] != "plan" and int(key[0]) <= k}
        best_key = max(cands, key=lambda key: float(cands[key].sum()))
        best, best_det = cands[best_key], rule[best_key][1]
        hind = np.max(np.stack(list(cands.values())), axis=0)
        b_lo, b_hi = boot_sum(best, idx)
        h_lo, h_hi = boot_sum(hind, idx)
        for j, s in enumerate(seeds or [-1]):
            cells = [str(k), f"{oracle.sum():.2f}", "", ""]
            if j == 0:
                cells[2] = f"{best.sum():.2f} [{b_lo:.2f}, {b_hi:.2f}] (`{best_key[1]}`, "
                cells[2] += f"k' = {best_key[0]}; detected {best_det.sum():.2f})"
                cells[3] = f"{hind.sum():.2f} [{h_lo:.2f}, {h_hi:.2f}]"
            if s < 0 or (k, s) not in rates:
                cells += [f"seed {s}: not trained" if s >= 0 else "-", "-", "-"]
            else:
                x, x_det = rates[(k, s)]
                l_lo, l_hi = boot_sum(x, idx)
                d_lo, d_hi = boot_sum(x - best, idx)
                cells += [
                    f"seed {s}: {x.sum():.2f} [{l_lo:.2f}, {l_hi:.2f}] (detected "
                    f"{x_det.sum():.2f})",
                    f"{x.sum() - best.sum():+.2f} [{d_lo:+.2f}, {d_hi:+.2f}]",
                    f"{walls[(k, s)]:.0f} s ({args.steps:,} steps)",
                ]
            print("| " + " | ".join(cells) + " |")
    if args.full_view:
        full = {key: v[0] for key, v in rule.items() if key[0] == "plan"}
        fk = max(full, key=lambda key: float(full[key].sum()))
        f_lo, f_hi = boot_sum(full[fk], idx)
        print(
            '\nThe same rules with the whole plan in view (`attacker_view="plan"`): best '
            f"`{fk[1]}` {full[fk].sum():.2f} [{f_lo:.2f}, {f_hi:.2f}]"
        )
    print(f"\nSecured held-out plans ({len(secured)}, {n} episodes each), undetected episodes:")
    print(f"- oracle: {sec_oracle * n:.0f}")
    print(f"- analytic (the most of any rule and view): {max(sec_rule.values()) * n:.0f}")
    for (k, s), v in sec_learned.items():
        print(f"- plain PPO k={k} seed {s}: {v * n:.0f}")
    print("\nPer held-out plan (undetected rates):\n")
    head = ["seed", "oracle", *(f"{name} k={kk}" for kk, name in rule)]
    head += [f"PPO k={k} s={s}" for k, s in rates]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for i, p in enumerate(held):
        cells = [str(p.metadata.get("generator", {}).get("seed", i)), f"{oracle[i]:.2f}"]
        cells += [f"{v[0, i]:.2f}" for v in rule.values()]
        cells += [f"{v[0, i]:.2f}" for v in rates.values()]
        print("| " + " | ".join(cells) + " |")
    print(
        f"\nwall: plans {t_plans:.0f} s, oracle and analytic {t_analytic:.0f} s, "
        f"total {time.time() - t_start:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
