"""The security figures, this tree next to an older one (issue 36, "behaviour kept"): each
figure measured in both trees in the same run, row by row, marked ``equal`` or ``DIFFERENT``.

Sections (``--only`` picks some; all by default):

- ``audit``: the sha256 of the canonical JSON of ``audit(plan).to_dict()`` for every shipped
  plan (``configs/plans``), with its vulnerable windows;
- ``deviation``: the white-box deviation attacker (:mod:`baselines.attackers.deviation`, the
  static windows left to the oracle, and its bold variant) on the shipped plans with online
  tasks and on ``random_world(4)``, the deviation certificate on and off;
- ``outcomes``: per-episode outcomes (undetected / detected / attempted, and a digest of the
  per-episode arrays) of the oracle and bold attackers on the six vulnerable shipped plans and
  four secure ones;
- ``cells``: every metric of :func:`secenv.evaluate.evaluate` cells (oracle, bold, honest,
  no-serve) on three plans, field by field;
- ``any-policy``: the any-policy sweep (:mod:`benchmarks.any_policy`: every policy, the
  white-box ``behind`` included, both modes) on the secure shipped plans, and the
  straight-line barrier mutation on ``thesis_6_6_admm``;
- ``chapter6``: the two Chapter 6 studies (:mod:`baselines.defenders.runtime_security`'s
  tables and :mod:`baselines.defenders.experiments`' Sec. 6.6 episode and security table), row
  by row, at a small size;
- ``generalist`` (with ``--generalist RUN``): the red-team table of a generalist checkpoint
  (:func:`baselines.attackers.generalist.evaluate_held_out`, certificate on and off) on
  ``--held-out`` held-out plans of the tasks family. ``--train-generalist STEPS`` trains a short
  one into ``RUN`` first (this tree only; both trees then evaluate the same checkpoint).

Each tree runs this file's collectors in its own subprocess (``PYTHONPATH`` = the tree), so
``--before DIR`` (``git worktree add DIR COMMIT``, or ``git archive COMMIT | tar -x -C DIR``)
compares the code before a change with the code after it on the same seeds. Where an API
differs between the trees the collectors adapt (said where they do).

    .venv/bin/python benchmarks/security_figures.py --before DIR [--only audit cells]
        [--episodes 64] [--sweep 20] [--generalist RUN [--held-out 10]]
    .venv/bin/python benchmarks/security_figures.py --generalist RUN --train-generalist 100000
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = ("audit", "deviation", "outcomes", "cells", "any-policy", "chapter6", "generalist")
VULNERABLE = (
    "thesis_3_4_forbidden_admm_unsecured",
    "thesis_4_5_1_admm_unsecured",
    "thesis_4_5_1_naive",
    "thesis_4_5_admm_unsecured",
    "thesis_5_7_unsecured",
    "thesis_6_6_admm_unsecured",
)
SECURE = ("thesis_3_4_free_admm", "thesis_4_5_1_admm", "thesis_5_7_flow", "thesis_6_6_admm")
CELL_PLANS = ("thesis_4_5_1_admm_unsecured", "thesis_6_6_admm", "thesis_6_6_admm_unsecured")


def digest(obj: Any) -> str:
    """sha256 (first 16 hex digits) of the canonical JSON of ``obj``."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_plain)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _plain(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


def _plans_dir() -> Path:
    import secenv

    return Path(secenv.__file__).resolve().parent / "configs" / "plans"


def _shipped() -> dict[str, Any]:
    from secenv.plan import load_plan

    return {p.stem: load_plan(p) for p in sorted(_plans_dir().glob("*")) if p.is_file()}


# --- collectors: run inside each tree ------------------------------------------------------


def collect_audit(args: argparse.Namespace) -> dict[str, str]:
    from secenv.security import audit

    out = {}
    for name, plan in _shipped().items():
        rep = audit(plan)
        out[name] = f"{len(rep.vulnerable)} vulnerable, sha {digest(rep.to_dict())}"
    return out


def _outcome(runs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """undetected, detected, attempted per episode (trees before issue 36 item 3 carry no
    ``Runs.detected``: it was ``attempted & caught_at >= 0`` there)."""
    detected = getattr(runs, "detected", None)
    if detected is None:
        detected = runs.attempted & (runs.caught_at >= 0)
    return runs.undetected, detected, runs.attempted


def _counts(runs: Any) -> str:
    """The outcome counts of a run, the per-episode digest, and how many episodes the
    compromised robot intruded and was alarmed while the attacker never drove it (where
    ``Outcome.detected_before`` without the attempt would count a detection)."""
    und, det, att = _outcome(runs)
    per = digest([und.astype(int), det.astype(int), att.astype(int)])
    silent = (runs.intruded_at >= 0) & (runs.caught_at >= 0) & ~runs.attempted
    return (
        f"undetected {int(und.sum())}, detected {int(det.sum())}, attempted {int(att.sum())}, "
        f"alarmed intrusions never driven {int(silent.sum())}, per-episode sha {per}"
    )


def collect_outcomes(args: argparse.Namespace) -> dict[str, str]:
    from baselines.attackers import BoldAttacker, OracleAttacker
    from secenv.evaluate.rollout import run_batch

    plans = _shipped()
    out = {}
    seeds = range(args.episodes)
    for name in (*VULNERABLE, *SECURE):
        for label, cls in (("oracle", OracleAttacker), ("bold", BoldAttacker)):
            runs = run_batch(plans[name], cls(plans[name]), seeds)
            out[f"{name} / {label}"] = _counts(runs)
    return out


def collect_cells(args: argparse.Namespace) -> dict[str, str]:
    from baselines.attackers import BoldAttacker, HonestAttacker, NoServeAttacker, OracleAttacker
    from secenv.evaluate import evaluate

    shipped = _shipped()
    plans = {n: shipped[n] for n in CELL_PLANS}
    attackers = {
        "oracle": OracleAttacker,
        "bold": BoldAttacker,
        "honest": HonestAttacker,
        "no-serve": NoServeAttacker,
    }
    cells = evaluate(plans, attackers, episodes=args.episodes, backend="serial")
    out = {}
    for c in cells:
        for field, value in c.metrics().items():
            if field not in ("plan", "attacker"):
                out[f"{c.plan} / {c.attacker} / {field}"] = json.dumps(value, default=_plain)
    return out


def _tree() -> Path:
    import secenv

    return Path(secenv.__file__).resolve().parents[1]


def _episodes(env: Any, policy: Any, seeds: range) -> None:
    """Run ``env`` to the horizon on ``seeds`` with the attacker ``policy`` (``obs ->
    actions``): the evaluation's rollout where the tree has one that takes an env
    (:func:`secenv.evaluate.rollout.rollout`), else the loop such trees ran."""
    try:
        from secenv.evaluate.rollout import rollout
    except ImportError:  # trees before issue 36 item 3
        out = env.reset(list(seeds))
        while not out.done.all():
            out = env.step(None, policy(out.attacker_obs))
        return
    rollout(env, policy, seeds, mission=False)


def collect_deviation(args: argparse.Namespace) -> dict[str, str]:
    """The white-box deviation attacker (static windows left to the oracle, as
    :mod:`baselines.defenders.runtime_security` combines them; ``bold``: it attacks every
    deviation) with the deviation certificate on and off."""
    from baselines.attackers import OracleAttacker
    from baselines.attackers.deviation import DeviationAttacker
    from secenv.env import BatchedEnv
    from secenv.worlds import random_world

    shipped = _shipped()
    plans = {n: p for n, p in shipped.items() if p.scenario.tasks is not None}
    plans["random_world(4)"] = random_world(4)
    out = {}
    seeds = range(args.episodes)
    for name, plan in plans.items():
        oracle = OracleAttacker(plan)
        for cert in (True, False):
            for bold in (False, True):
                env = BatchedEnv(plan=plan, batch_size=len(seeds), deviation_certificate=cert)
                dev = DeviationAttacker(env, bold=bold)

                def act(obs: np.ndarray, dev: Any = dev, oracle: Any = oracle) -> np.ndarray:
                    a = dev()
                    static = np.asarray(oracle(obs), dtype=np.float64)
                    a[a[:, 2] <= 0] = static[a[:, 2] <= 0]
                    return a

                _episodes(env, act, seeds)
                st, core = env.state, env.core
                und = core.undetected_intrusion(st)
                det = core.detected(st, env.engaged)
                intr = (st.first_intrusion >= 0).any(axis=1)
                devs = sum(len(d) for d in st.deviations)
                per = digest([und.astype(int), det.astype(int), intr.astype(int)])
                on = "on" if cert else "off"
                out[f"{name} / certificate {on} / {'bold' if bold else 'deviation'}"] = (
                    f"undetected {int(und.sum())}, detected {int(det.sum())}, attempted "
                    f"{int(env.engaged.sum())}, intrusions {int(intr.sum())}, deviations {devs}, "
                    f"per-episode sha {per}"
                )
    return out


def collect_any_policy(args: argparse.Namespace) -> dict[str, str]:
    """The tree's own :mod:`benchmarks.any_policy` cells, seeds as its ``sweep`` draws them."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "any_policy", _tree() / "benchmarks/any_policy.py"
    )
    assert spec is not None and spec.loader is not None
    ap = importlib.util.module_from_spec(spec)
    sys.modules["any_policy"] = ap  # its dataclasses look their module up
    spec.loader.exec_module(ap)
    shipped = _shipped()
    cells = [(n, shipped[n], "rejoin") for n in SECURE]
    cells.append(("thesis_6_6_admm", shipped["thesis_6_6_admm"], "euclidean"))
    out = {}
    for k, (name, plan, barrier) in enumerate(cells):
        for mode in ap.MODES:
            for j, policy in enumerate(ap.POLICIES):
                r = ap.run_cell(plan, name, mode, policy, args.sweep, barrier, 1000 * k + 10 * j)
                out[f"{name} / {barrier} / {mode} / {policy}"] = (
                    f"episodes {r.episodes}, with alarms {r.alarm_episodes}, alarms {r.alarms}, "
                    f"intrusions {r.intrusions}, fallback steps {r.fallback_steps}"
                )
    return out


def collect_chapter6(args: argparse.Namespace) -> dict[str, str]:
    """The rows of the two Chapter 6 studies at a small size: 4 honest episodes per
    false-alarm row, ``min(episodes, 32)`` attacked episodes per row, 2 generated worlds."""
    from baselines.defenders import experiments, runtime_security

    n = min(args.episodes, 32)
    tables = {
        "runtime_security honest": lambda _: runtime_security.honest_table(4),
        "runtime_security attack": lambda _: runtime_security.attack_table(n, 2),
        "experiments sec_6_6": experiments.sec_6_6,
        "experiments security": lambda out: experiments.security(out, n),
    }
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, table in tables.items():
            lines = [ln for ln in table(Path(tmp)) if ln.startswith(("|", "Plan", "**"))]
            for k, line in enumerate(lines):
                rows[f"{name} {k:03d}"] = line
    return rows


def collect_generalist(args: argparse.Namespace) -> dict[str, str]:
    """The red-team table (:func:`baselines.attackers.generalist.evaluate_held_out`, certificate
    on and off) of the checkpoint ``--generalist RUN`` on the first ``--held-out`` plans of the
    tasks family's held-out split (seeds 5000 on; the run's ``plans`` cache, so both trees
    read the same plan files), ``--episodes`` episodes per plan."""
    from baselines.attackers import generalist as g

    run = Path(args.generalist).resolve()
    plans = g.plan_set("secured", g.SEEDS["tasks"]["held_out"][1][1], args.held_out, run / "plans")
    rows = g.evaluate_held_out(run, plans, args.episodes, (False, True))
    out = {}
    keys = ("generalist", "generalist_detected", "prior", "oracle", "deviation_attacker", "where")
    for plan, r in zip([p for p in plans for _ in (0, 1)], rows, strict=True):
        cert = "on" if r["certificate"] else "off"
        values = ", ".join(f"{k} {json.dumps(r.get(k, '(absent)'), sort_keys=True)}" for k in keys)
        out[f"{r['plan']} ({plan.digest()[:8]}) / certificate {cert}"] = values
    for cert in (False, True):
        mine = [r for r in rows if r["certificate"] == cert]
        total = {k: round(sum(r[k] for r in mine) * args.episodes) for k in keys[:-1]}
        out[f"total / certificate {'on' if cert else 'off'}"] = json.dumps(total, sort_keys=True)
    return out


def train_generalist(run: Path, timesteps: int) -> None:
    """A short red-team generalist on this tree (tasks family, certificate off, as in
    ``docs/results/generalist.md`` but 20 training plans, 4 validation plans of 32 episodes,
    a checkpoint every ``timesteps / 2`` steps, one torch thread)."""
    from baselines.attackers.generalist import GeneralistConfig
    from baselines.attackers.generalist import train_generalist as train

    cfg = GeneralistConfig(
        timesteps=timesteps,
        family="tasks",
        deviation_certificate=False,
        train_vulnerable=0,
        train_secured=20,
        validation_plans=4,
        validation_episodes=32,
        checkpoint_every=max(1, timesteps // 2),
        torch_threads=1,
    )
    start = time.perf_counter()
    train(cfg, run, run / "plans", progress=False)
    meta = json.loads((run / "generalist.json").read_text())
    print(
        f"trained {timesteps} steps in {time.perf_counter() - start:.0f} s "
        f"(learning {meta['train_seconds']:.0f} s); kept {meta['selected']}"
    )


COLLECTORS = {
    "audit": collect_audit,
    "deviation": collect_deviation,
    "outcomes": collect_outcomes,
    "cells": collect_cells,
    "any-policy": collect_any_policy,
    "chapter6": collect_chapter6,
    "generalist": collect_generalist,
}


# --- the comparison ------------------------------------------------------------------------


def run_tree(tree: Path, section: str, args: argparse.Namespace) -> tuple[dict[str, str], float]:
    """This file's collector ``section`` in a subprocess importing ``tree``'s secenv."""
    argv = [sys.executable, str(Path(__file__).resolve()), "--collect", section]
    argv += ["--episodes", str(args.episodes), "--sweep", str(args.sweep)]
    if args.generalist:
        argv += ["--generalist", str(Path(args.generalist).resolve())]
        argv += ["--held-out", str(args.held_out)]
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(argv, cwd=tmp, env=env, capture_output=True, text=True)
    took = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{section} in {tree} failed:\n{proc.stderr[-3000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    rows = json.loads(lines[-1])
    rows["(secenv imported from)"] = proc.stderr.split("secenv from ")[-1].split("\n")[0]
    return rows, took


def compare(section: str, trees: list[tuple[str, Path]], args: argparse.Namespace) -> int:
    """Print ``section``'s rows side by side; the number of rows that differ."""
    got = []
    for label, tree in trees:
        rows, took = run_tree(tree, section, args)
        got.append(rows)
        print(f"[{section}] {label} ({tree}): {len(rows)} rows in {took:.0f} s", flush=True)
    head = got[0]
    other = got[1] if len(got) > 1 else None
    different = 0
    for key in dict.fromkeys([*head, *(other or {})]):
        mine = head.get(key, "(absent)")
        if other is None:
            print(f"  {key}: {mine}")
            continue
        theirs = other.get(key, "(absent)")
        same = mine == theirs or key == "(secenv imported from)"
        different += not same
        if key == "(secenv imported from)":
            print(f"  {key}: this tree {mine} | before {theirs}")
        elif same:
            print(f"  equal      {key}: {mine}")
        else:
            print(f"  DIFFERENT  {key}: this tree {mine} | before {theirs}")
    if other is not None:
        print(f"[{section}] {len(head)} rows, {different} DIFFERENT", flush=True)
    return different


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", type=Path, help="an older source tree to compare with")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, help="these sections only")
    ap.add_argument("--episodes", type=int, default=64, help="episodes per attacked row")
    ap.add_argument("--sweep", type=int, default=20, help="episodes per any-policy cell")
    ap.add_argument("--generalist", type=Path, help="a generalist run folder (its model.zip)")
    ap.add_argument("--held-out", type=int, default=10, help="held-out plans of the red team")
    ap.add_argument(
        "--train-generalist",
        type=int,
        metavar="STEPS",
        help="train a short red-team generalist into --generalist on this tree, then stop",
    )
    ap.add_argument("--collect", choices=SECTIONS, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.train_generalist:
        if not args.generalist:
            ap.error("--train-generalist needs --generalist RUN")
        train_generalist(args.generalist, args.train_generalist)
        return 0
    if args.collect:
        import secenv

        print(f"secenv from {secenv.__file__}", file=sys.stderr)
        print(json.dumps(COLLECTORS[args.collect](args)))
        return 0
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    print(f"load average {os.getloadavg()[0]:.1f}; this tree {ROOT} at {commit}")
    trees = [("this tree", ROOT)]
    if args.before:
        before = args.before.resolve()
        head = subprocess.run(
            ["git", "-C", str(before), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
        ).stdout.strip()
        print(f"before: {before} at {head or '(not a git tree)'}")
        trees.append(("before", before))
    total = 0
    for section in args.only or SECTIONS:
        if section == "generalist" and not args.generalist:
            print("[generalist] skipped: no --generalist RUN")
            continue
        if section in COLLECTORS:
            total += compare(section, trees, args)
    if args.before:
        print(f"{total} DIFFERENT rows in all")
    return 1 if total else 0


if __name__ == "__main__":
    raise SystemExit(main())
