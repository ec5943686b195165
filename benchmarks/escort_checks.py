"""Honest escort pairs (issue 30; :class:`secenv.runtime.Escort`): the assumptions of their
certificate, measured. Defender ``assign-escort``, no attacker, per world: escorts granted, the
robot-steps spent on them, how often the CBF filter changed an escorting robot's command, how
far an escorting robot ever was from its certified track (metres), and episodes with an alarm
or an intrusion, with the filter on and off (``cbf=False``: the tracks are driven as
commanded).

    python benchmarks/escort_checks.py [--episodes 32] [--worlds 0,3,7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from secenv.defenders.eligibility import route_track
from secenv.env import BatchedEnv
from secenv.sim.core import SimCore
from secenv.worlds import random_world


def check(plan, episodes: int, cbf: bool) -> dict:
    """One batch of honest episodes with escort pairs: the counts of the module docstring."""
    env = BatchedEnv(
        plan=plan, batch_size=episodes, defender="assign-escort", compromised=None, cbf=cbf
    )
    out = env.reset(list(range(episodes)))
    steps = changed = 0
    worst = 0.0
    while not out.done.all():
        st = env.state
        esc = (st.escort_with >= 0) & (st.regroup_at >= 0)
        out = env.step(None, None)
        steps += int(esc.sum())
        if env.last_intervened is not None:
            changed += int((env.last_intervened & esc).sum())
        for (b, i), route in env.defender.routes.items():
            k = int(env.state.t[b]) - route.t_depart
            if esc[b, i] and 0 <= k <= route.t_regroup - route.t_depart:
                off = float(np.linalg.norm(env.state.pos[b, i] - route_track(route)[k]))
                worst = max(worst, off)
    st = env.state
    granted = sum(1 for d in env.defender.decisions if type(d.request).__name__ == "EscortRequest")
    return {
        "escorts": granted,
        "robot-steps": steps,
        "filter changed": changed,
        "max off track (m)": worst,
        "alarm episodes": int(SimCore.honest_alarm(st).sum()),
        "intrusion episodes": int(SimCore.honest_intrusion(st).sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--worlds", default="0,3,7")
    args = ap.parse_args()
    t0 = time.perf_counter()
    keys = None
    for w in [int(x) for x in args.worlds.split(",")]:
        plan = random_world(w, tasks="poisson", rate=0.5, obstacles=2)
        for cbf in (True, False):
            row = check(plan, args.episodes, cbf)
            if keys is None:
                keys = list(row)
                print("| world | cbf | episodes | " + " | ".join(keys) + " |")
                print("|---" * (3 + len(keys)) + "|")
            vals = [f"{v:.1e}" if isinstance(v, float) else str(v) for v in row.values()]
            print(f"| random_world({w}) | {cbf} | {args.episodes} | " + " | ".join(vals) + " |")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
