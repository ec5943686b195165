"""Environment throughput: secenv vs PettingZoo MPE, our vector env, and the CBF filter vs cvxpy.

All in one run on this machine, random actions, CBF on, 3 robots + attacker (the default
scenario and plan):

* single env: ``secenv.parallel_env()`` vs MPE ``simple_spread_v4`` (``_v3`` with an older
  ``mpe2``; ``pip install -e '.[bench]'``; the script stops without it) with 4 agents too;
* vector env (:class:`secenv.env.BatchedEnv`) at B = 1, 32, 1024, in env-steps per second, and
  at B = 1024 with the Euclidean barrier swapped in (the filter as it was, for the ratio);
* the attacker's SB3 vector env (robots on their plan, random attacker) at B = 1, 32, 1024;
* an ``rgb_array`` frame of the single env vs MPE's (pygame), the step's own time taken off;
* the CBF filter's cost per robot, the env's ``DeadlineFilter(plan).certify`` (the rejoin
  barrier) beside ``barrier="euclidean"`` (the filter as it was) on the same states and nominal
  commands (5 defender steps after reset, random commands): 3,072 robots per call (B = 1,024)
  and the 3 robots of one env per call, with the ratio; and the Euclidean QP through cvxpy
  one robot at a time (the test reference in ``tests/reference/cbf.py``).

    .venv/bin/python benchmarks/env_step.py [--steps 2000]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys
import time
from pathlib import Path

import numpy as np

import secenv
from secenv.control.cbf import BARRIERS, DeadlineFilter
from secenv.env import BatchedEnv

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tests/
from tests.reference.cbf import certify_cvxpy


def time_parallel(env, steps: int, rng: np.random.Generator) -> float:
    env.reset(seed=0)
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    acts = [
        {a: rng.uniform(spaces[a].low, spaces[a].high).astype(np.float32) for a in spaces}
        for _ in range(64)
    ]
    t0 = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            env.reset(seed=k)
        env.step({a: acts[k % 64][a] for a in env.agents})
    return steps / (time.perf_counter() - t0)


def time_batched(b: int, steps: int, rng: np.random.Generator, barrier: str | None = None) -> float:
    env = BatchedEnv(batch_size=b)
    if barrier is not None:  # the env's filter with another deadline barrier
        env.cbf_filter = DeadlineFilter(env.plan, barrier=barrier)
    env.reset(list(range(b)))
    ra = rng.uniform(-1, 1, (8, b, env.n, 2))
    aa = rng.uniform(-1, 1, (8, b, 3))
    t0 = time.perf_counter()
    for k in range(steps):
        out = env.step(ra[k % 8], aa[k % 8])
        if out.done.any():
            env.reset_entries(out.done, [k * b + i for i in range(int(out.done.sum()))])
    return b * steps / (time.perf_counter() - t0)


def time_attacker_vec(b: int, steps: int, rng: np.random.Generator) -> float:
    from secenv.env.attacker import AttackerVecEnv

    vec = AttackerVecEnv(b)
    vec.reset()
    acts = rng.uniform(-1, 1, (8, b, 3))
    t0 = time.perf_counter()
    for k in range(steps):
        vec.step(acts[k % 8])
    return b * steps / (time.perf_counter() - t0)


def time_render(env, frames: int, rng: np.random.Generator) -> float:
    """Seconds per ``rgb_array`` frame (a step and a render, minus the step alone)."""
    env.reset(seed=0)
    env.render()  # the first frame builds the figure
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    t0 = time.perf_counter()
    for k in range(frames):
        if not env.agents:
            env.reset(seed=k)
        env.step(
            {a: rng.uniform(spaces[a].low, spaces[a].high).astype(np.float32) for a in env.agents}
        )
        frame = env.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8
    with_render = time.perf_counter() - t0
    return with_render / frames - 1.0 / time_parallel(env, frames, rng)


def time_filters(rng: np.random.Generator, repeats: int = 5) -> dict[str, tuple[float, float]]:
    """Seconds per robot of ``DeadlineFilter(plan, barrier).certify`` for each barrier, on the
    same states and commands: ``(3,072 robots per call, 3 per call)``; the best of ``repeats``
    interleaved rounds (the machine may be shared)."""
    env = BatchedEnv(batch_size=1024)
    env.reset(list(range(1024)))
    for _ in range(5):  # the defender's steps: off the start, some robots near the obstacle
        env.step(None, None)
    st = env.state
    u_nom = rng.uniform(-1, 1, st.pos.shape)
    few = [
        dataclasses.replace(
            st,
            pos=st.pos[k : k + 1].copy(),
            t=st.t[k : k + 1].copy(),
            regroup_at=st.regroup_at[k : k + 1].copy(),
        )
        for k in range(st.batch_size)
    ]
    u_few = [u_nom[k : k + 1].copy() for k in range(st.batch_size)]
    filters = {b: DeadlineFilter(env.plan, barrier=b) for b in BARRIERS}
    best = {b: [np.inf, np.inf] for b in BARRIERS}
    reps, reps_few = 20, 1000
    for _ in range(repeats):
        for b, f in filters.items():
            f.certify(st, u_nom)
            t0 = time.perf_counter()
            for _ in range(reps):
                f.certify(st, u_nom)
            best[b][0] = min(best[b][0], (time.perf_counter() - t0) / (reps * u_nom[..., 0].size))
            t0 = time.perf_counter()
            for k in range(reps_few):
                f.certify(few[k % len(few)], u_few[k % len(few)])
            best[b][1] = min(best[b][1], (time.perf_counter() - t0) / (reps_few * env.n))
    return {b: (v[0], v[1]) for b, v in best.items()}


def mpe_reference(**options):
    """MPE's ``simple_spread`` with 4 agents: the newest version ``mpe2`` ships (``v4`` since
    mpe2 1.1; ``v3`` before). Stops the script when there is none: a missing reference must
    fail loudly, not print ``nan``."""
    try:
        import mpe2
    except ImportError:
        sys.exit("mpe2 is not installed: pip install -e '.[bench]' (the MPE reference)")
    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            module = importlib.import_module(f"mpe2.{name}")
        except ImportError:
            continue
        return name, module.parallel_env(N=4, continuous_actions=True, max_cycles=25, **options)
    sys.exit(f"mpe2 {getattr(mpe2, '__version__', '?')} has no simple_spread_v4 or _v3")


def time_tensordict(b: int, steps: int) -> tuple[float, float]:
    """Env-steps/s of the batched TorchRL env (``SecEnvTorch``) and, for reference in the same
    run, of TorchRL's ``PettingZooWrapper`` over the single PettingZoo env (``(nan, nan)``
    without torchrl)."""
    try:
        import torch
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper

        from secenv.env.torchrl import SecEnvTorch
    except ImportError:
        return float("nan"), float("nan")
    torch.manual_seed(0)
    env = SecEnvTorch(batch_size=b)
    td = env.reset()
    acts = [env.rand_action(td.clone()) for _ in range(8)]
    t0 = time.perf_counter()
    for k in range(steps):
        td.update(acts[k % 8].select(("robots", "action"), ("attacker", "action")))
        _, td = env.step_and_maybe_reset(td)
    ours = b * steps / (time.perf_counter() - t0)
    wrapped = PettingZooWrapper(
        env=secenv.parallel_env(), use_mask=False, categorical_actions=False, seed=0
    )
    td = wrapped.reset()
    n = max(20, steps // 4)
    t0 = time.perf_counter()
    for _ in range(n):
        _, td = wrapped.step_and_maybe_reset(wrapped.rand_action(td))
    return ours, n / (time.perf_counter() - t0)


def print_filters(rng: np.random.Generator) -> None:
    """The CBF filter section: both barriers per robot (:func:`time_filters`) and cvxpy."""
    env = BatchedEnv(batch_size=1024)
    env.reset(list(range(1024)))
    pos = env.state.pos.reshape(-1, 2)
    target, budget, active = env.compiled.deadlines(env.state.t)
    target, budget, active = target.reshape(-1, 2), budget.ravel(), active.ravel()
    u_nom = rng.uniform(-1, 1, pos.shape)
    m, polygons, step = 50, list(env.compiled.obstacle_set.polygons), env.compiled.step_length
    certify_cvxpy(pos[0], u_nom[0], target[0], float(budget[0]), bool(active[0]), step, polygons)
    t0 = time.perf_counter()
    for i in range(m):
        certify_cvxpy(
            pos[i], u_nom[i], target[i], float(budget[i]), bool(active[i]), step, polygons
        )
    t_cvx = (time.perf_counter() - t0) / m
    per = time_filters(rng)
    (r_many, r_few), (e_many, e_few) = per["rejoin"], per["euclidean"]
    print(f"\n{'CBF filter, per robot (us)':<34} {'rejoin':>12} {'euclidean':>12} {'ratio':>8}")
    for label, r, e in (
        ("3072 robots per call (B = 1024)", r_many, e_many),
        ("3 robots per call (one env)", r_few, e_few),
    ):
        print(f"{label:<34} {r * 1e6:>12.3f} {e * 1e6:>12.3f} {r / e:>7.2f}x")
    print(f"{'cvxpy + Clarabel, one by one':<34} {t_cvx * 1e6:>12.1f}  (Euclidean QP)")
    print(
        f"speed-up of the env's filter (rejoin) over cvxpy: 3072 per call {t_cvx / r_many:,.0f}x,"
        f" 3 per call {t_cvx / r_few:,.0f}x (issue target: rejoin / euclidean <= 1.5x)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)

    ours = time_parallel(secenv.parallel_env(), args.steps, rng)
    name, mpe_env = mpe_reference()
    mpe = time_parallel(mpe_env, args.steps, rng)
    print(f"{'single env (4 agents)':<34} {'steps/s':>12}")
    print(f"{'secenv parallel_env, CBF on':<34} {ours:>12,.0f}")
    print(f"{'MPE ' + name + ' (N=4)':<34} {mpe:>12,.0f}")
    print(f"ratio secenv / MPE: {ours / mpe:.2f}x (issue target: 3x)\n")

    frames = 100
    ours_r = time_render(secenv.parallel_env(render_mode="rgb_array"), frames, rng)
    mpe_r = time_render(mpe_reference(render_mode="rgb_array")[1], frames, rng)
    print(f"{'rgb_array frame, single env':<34} {'ms/frame':>12}")
    print(f"{'secenv (matplotlib, blitted)':<34} {ours_r * 1e3:>12.1f}")
    print(f"{'MPE ' + name + ' (pygame)':<34} {mpe_r * 1e3:>12.1f}")
    print(f"ratio MPE / secenv: {mpe_r / ours_r:.2f}x (higher: secenv faster)\n")

    print(f"{'vector env (BatchedEnv)':<34} {'env-steps/s':>12}")
    for b in (1, 32, 1024):
        steps = max(20, args.steps // max(1, b // 16))
        note = "  (issue target: 200,000)" if b == 1024 else ""
        print(f"{'B = ' + str(b):<34} {time_batched(b, steps, rng):>12,.0f}{note}")
    steps, ours_b, eucl_b = max(20, args.steps // 64), 0.0, 0.0
    for _ in range(3):  # again, interleaved with the Euclidean barrier: the best of 3 each
        ours_b = max(ours_b, time_batched(1024, steps, rng))
        eucl_b = max(eucl_b, time_batched(1024, steps, rng, barrier="euclidean"))
    print(f"{'B = 1024, rejoin (best of 3)':<34} {ours_b:>12,.0f}")
    print(f"{'B = 1024, euclidean (best of 3)':<34} {eucl_b:>12,.0f}")
    print(f"ratio euclidean / rejoin: {eucl_b / ours_b:.2f}x (issue target: <= 1.5x)")

    print(f"\n{'attacker VecEnv (robots on plan)':<34} {'env-steps/s':>12}")
    for b in (1, 32, 1024):
        steps = max(20, args.steps // max(1, b // 16))
        print(f"{'B = ' + str(b):<34} {time_attacker_vec(b, steps, rng):>12,.0f}")

    td_ours, td_wrapped = time_tensordict(1024, max(20, args.steps // 64))
    print(f"\n{'TensorDict (TorchRL) env':<34} {'env-steps/s':>12}")
    print(f"{'SecEnvTorch, B = 1024':<34} {td_ours:>12,.0f}")
    print(f"{'TorchRL PettingZooWrapper, 1 env':<34} {td_wrapped:>12,.0f}")
    print(f"ratio batched / wrapper: {td_ours / td_wrapped:,.0f}x\n")

    print_filters(rng)


if __name__ == "__main__":
    main()
