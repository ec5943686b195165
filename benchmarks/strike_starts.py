"""Which strikes the strike action can express: a strike started at a fixed step, per step and
variant of its components, against the oracle (issue 31, item 3).

For each plan and each variant (the plain strike, ``strike_always`` = the lean, the return,
both: :mod:`secenv.env.strike`) it strikes at one fixed start step in every episode (the same
``--episodes`` episodes seeded from 10**6 as the oracle's) and prints the undetected and the
detected rate per start step (every ``--every``-th step), how many starts reach 90% of the
best, and the oracle's undetected rate on the same episodes. A start whose rate is the
oracle's says the action contains the oracle's attack; a variant with none cannot express it.

    python benchmarks/strike_starts.py [--plans thesis_4_5_1_naive ...] [--episodes 1000]
        [--every 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.attackers.policies import OracleAttacker
from secenv.env.batched import BatchedEnv
from secenv.env.strike import StrikeAction
from secenv.evaluate import evaluate_cell
from secenv.plan import load_plan

EVAL_SEED = 10**6
VARIANTS: tuple[tuple[str, ...], ...] = ((), ("lean",), ("return",), ("lean", "return"))


def strike_at(env: BatchedEnv, strike: StrikeAction, step: int, first: int) -> tuple[float, float]:
    """Undetected and detected rates of the strike started at ``step`` in every episode
    (seeds ``first, first + 1, ...``)."""
    b = env.batch_size
    out = env.reset(list(range(first, first + b)))
    strike.reset()
    while not out.done.all():
        a = np.full((b, strike.dim), 1.0 if int(env.state.t[0]) >= step else -1.0)
        out = env.step(None, strike(a))
    o = env.core.outcome(env.state)
    return float(o.undetected.mean()), float(o.detected.mean())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--plans", nargs="+", default=["thesis_4_5_1_naive"])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--every", type=int, default=1, help="start steps 0, K, 2K, ...")
    args = ap.parse_args(argv)
    for name in args.plans:
        t0 = time.perf_counter()
        plan = load_plan(name)
        oracle = evaluate_cell(plan, "", "oracle", OracleAttacker(plan), args.episodes, EVAL_SEED)
        env = BatchedEnv(plan=plan, batch_size=args.episodes)
        starts = list(range(0, env.T, args.every))
        print(
            f"{name}: oracle {oracle.undetected:.1%} undetected on {args.episodes} episodes; "
            f"strikes started at steps {starts[0]}..{starts[-1]} (every {args.every})"
        )
        for always in VARIANTS:
            strike = StrikeAction(env, always=always)
            rates = [strike_at(env, strike, s, EVAL_SEED) for s in starts]
            und = np.array([u for u, _ in rates])
            best = float(und.max())
            good = int((und >= 0.9 * best).sum()) if best > 0 else 0
            print(
                f"  {'+'.join(always) or 'plain':<12} best {best:.1%}, starts >= 90% of it: "
                f"{good} of {len(starts)}; undetected per start "
                f"{[round(float(u), 3) for u in und]}; detected "
                f"{[round(d, 3) for _, d in rates]}",
                flush=True,
            )
        print(f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
