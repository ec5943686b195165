"""One kernel for every batch size: the compiled kernels against their numpy references.

The library's hot kernels (the first contact of step segments, the closest point of each
forbidden region, the CBF filter) are numba loops that serve every batch size
(:mod:`secenv.geometry.kernels`, :mod:`secenv.control.kernels`). Before them the library kept a
vectorized numpy copy of each (now the test reference in ``tests/reference/``) and a
plain-Python copy for small batches, with switch-over thresholds. This script times the
compiled kernel against the numpy reference for R = 3, 48 and 3,072 points (a single env, a
small batch, B = 1,024 envs of 3 robots), in one run, after checking that they agree.

    .venv/bin/python benchmarks/kernels.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tests/
from secenv.control import certify_commands
from secenv.geometry.polygon_set import PolygonSet
from secenv.plan import load_plan
from secenv.scenario import CONFIG_DIR
from tests.reference.cbf import certify_numpy
from tests.reference.polygon_set import NumpyPolygonSet


def per_call(fn, reps: int) -> float:
    """Microseconds per call (after one warm-up call, which compiles or loads the cache)."""
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e6


def numpy_first_contact(ref: NumpyPolygonSet, start, end):
    hit, s_in = ref.segment_hits_xy(start[:, 0], start[:, 1], end[:, 0], end[:, 1])
    return np.where(hit, s_in, np.inf).min(axis=0)


def numpy_closest(ref: NumpyPolygonSet, p):
    qx, qy = ref.closest_xy(p[:, 0], p[:, 1])
    return np.stack([qx.T, qy.T], axis=-1)


def main() -> int:
    plan = load_plan(CONFIG_DIR / "plans" / "thesis_4_5_1_admm.json")
    sc = plan.scenario
    polys = sc.obstacle_polygons() + sc.forbidden_polygons()
    ps, ref = PolygonSet(polys), NumpyPolygonSet(polys)
    obstacles = sc.obstacle_polygons()
    obs = PolygonSet(obstacles)
    rng = np.random.default_rng(0)
    reach, step = 0.75, 0.5  # steps no longer than the reach (v_max dt = 0.5 here)
    lo, hi = np.asarray(sc.bounds)
    print(f"{len(polys)} polygons ({len(obstacles)} obstacles); us per call, lower is better")
    print(f"{'kernel':<16}{'R':>6}{'compiled':>10}{'numpy':>10}{'ratio':>8}")
    for R in (3, 48, 3072):
        start = rng.uniform(lo, hi, (R, 2))
        end = start + rng.uniform(-0.35, 0.35, (R, 2))
        target = start + rng.uniform(-2, 2, (R, 2))
        budget, active = rng.uniform(0, 2, R), rng.uniform(size=R) < 0.85
        u_nom = rng.uniform(-1.5, 1.5, (R, 2))
        first = ps.first_contact(start, end, reach)
        assert np.allclose(first, numpy_first_contact(ref, start, end))
        assert np.allclose(ps.closest_points(start), numpy_closest(ref, start))
        args = (start, u_nom, target, budget, active, step)
        assert np.allclose(certify_commands(*args, obs)[0], certify_numpy(*args, obstacles)[0])
        reps = max(20, 20000 // R)
        rows = [
            (
                "first contact",
                lambda s=start, e=end: ps.first_contact(s, e, reach),
                lambda s=start, e=end: numpy_first_contact(ref, s, e),
            ),
            (
                "closest points",
                lambda s=start: ps.closest_points(s),
                lambda s=start: numpy_closest(ref, s),
            ),
            (
                "CBF filter",
                lambda a=args: certify_commands(*a, obs),
                lambda a=args: certify_numpy(*a, obstacles),
            ),
        ]
        for name, ours, theirs in rows:
            t_ours, t_ref = per_call(ours, reps), per_call(theirs, reps)
            print(f"{name:<16}{R:>6}{t_ours:>10.1f}{t_ref:>10.1f}{t_ref / t_ours:>7.1f}x")
    print("compiled: the library (numba, one loop for every size); numpy: tests/reference")
    return 0


if __name__ == "__main__":
    sys.exit(main())
