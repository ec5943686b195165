"""One kernel for every batch size? The polygon-set kernels three ways, side by side.

The library has two copies of its hot geometry kernels: vectorized numpy
(:class:`secenv.geometry.PolygonSet`, fast for many points) and plain Python floats
(``first_entry``, ``closest``: fast for the few points of a single env, where numpy's call
overhead dominates), with switch-over thresholds tuned on one machine. This script measures a
third option, one numba-compiled loop for every size, on the two kernels the env calls every
step (the first contact of step segments, and the closest point of each forbidden region),
for R = 3, 48 and 3,072 points, in one run. It checks that the three agree before timing.

    pip install -e '.[bench]'          # numba; the script stops when it is missing
    .venv/bin/python benchmarks/kernels.py
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from secenv.geometry.polygon_set import PolygonSet, closest, first_entry, first_min
from secenv.plan import load_plan
from secenv.scenario import CONFIG_DIR

try:
    import numba
except ImportError:  # a missing reference must not print a number
    sys.exit("numba is not installed: pip install -e '.[bench]' (this comparison needs it)")


def edge_table(ps) -> tuple[np.ndarray, np.ndarray]:
    """``(P, m, 8)`` edges ``(nx, ny, offset, sx, sy, ex, ey, |e|^2)`` and counts ``(P,)``."""
    tuples = ps.edge_tuples
    m = max(len(e) for e in tuples)
    out = np.zeros((len(tuples), m, 8))
    for k, e in enumerate(tuples):
        out[k, : len(e)] = e
    return out, np.array([len(e) for e in tuples], dtype=np.int64)


@numba.njit(cache=True)
def first_contact_nb(edges, counts, x0, y0, x1, y1, reach):  # pragma: no cover - compiled
    out = np.full(x0.shape[0], np.inf)
    for r in range(x0.shape[0]):
        dx, dy = x1[r] - x0[r], y1[r] - y0[r]
        for k in range(edges.shape[0]):
            near = True
            for j in range(counts[k]):
                if edges[k, j, 0] * x0[r] + edges[k, j, 1] * y0[r] - edges[k, j, 2] > reach:
                    near = False
                    break
            if not near:
                continue
            lo, hi, miss = 0.0, 1.0, False
            for j in range(counts[k]):
                nx, ny, off = edges[k, j, 0], edges[k, j, 1], edges[k, j, 2]
                num = off - (nx * x0[r] + ny * y0[r])
                den = nx * dx + ny * dy
                if den < 0:
                    lo = max(lo, num / den)
                elif den > 0:
                    hi = min(hi, num / den)
                elif num < 0:
                    miss = True
                    break
            if not miss and lo <= hi and lo < out[r]:
                out[r] = lo
    return out


@numba.njit(cache=True)
def closest_nb(edges, counts, x, y):  # pragma: no cover - compiled
    out = np.empty((x.shape[0], edges.shape[0], 2))
    for r in range(x.shape[0]):
        for k in range(edges.shape[0]):
            inside, best, bx, by = True, math.inf, x[r], y[r]
            for j in range(counts[k]):
                nx, ny, off, sx, sy, ex, ey, esq = edges[k, j]
                if nx * x[r] + ny * y[r] - off > 0.0:
                    inside = False
                s = min(max(((x[r] - sx) * ex + (y[r] - sy) * ey) / esq, 0.0), 1.0)
                qx, qy = sx + s * ex, sy + s * ey
                d2 = (x[r] - qx) ** 2 + (y[r] - qy) ** 2
                if d2 < best:
                    best, bx, by = d2, qx, qy
            out[r, k, 0] = x[r] if inside else bx
            out[r, k, 1] = y[r] if inside else by
    return out


def per_call(fn, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e6


def numpy_first_contact(ps, x0, y0, x1, y1):
    """The vectorized kernel alone (no plain-Python path below a threshold)."""
    hit, s_in = ps.segment_hits_xy(x0, y0, x1, y1)
    return np.where(hit, s_in, np.inf).min(axis=0)


def numpy_closest(ps, x, y):
    qx, qy, d2 = ps.edge_points_xy(x, y)
    bx, by = first_min(d2, qx, qy)[1:]
    inside = ps.depth_xy(x, y) <= 0.0
    return np.stack([np.where(inside, x, bx), np.where(inside, y, by)], -1).transpose(1, 0, 2)


def measure(ps, polys, edges, counts, start, end, reach) -> None:
    R = len(start)
    x0, y0 = start[:, 0].copy(), start[:, 1].copy()
    x1, y1 = end[:, 0].copy(), end[:, 1].copy()
    pairs = list(zip(start.tolist(), end.tolist(), strict=True))

    def python_first(pairs=pairs):
        return [first_entry(polys, *a, *b, reach) for a, b in pairs]

    pts = start.tolist()

    def python_closest():
        return [[closest(e, a, b) for e in polys] for a, b in pts]

    results = [
        ps.first_contact(start, end, reach),
        numpy_first_contact(ps, x0, y0, x1, y1),
        np.array(python_first()),
        first_contact_nb(edges, counts, x0, y0, x1, y1, reach),
    ]
    assert all(np.allclose(results[0], r) for r in results), "first contact: disagree"
    results = [
        ps.closest_points(start),
        numpy_closest(ps, x0, y0),
        np.array(python_closest()),
        closest_nb(edges, counts, x0, y0),
    ]
    assert all(np.allclose(results[0], r) for r in results), "closest points: disagree"
    reps = max(20, 20000 // R)
    row = [
        per_call(lambda s=start, e=end: ps.first_contact(s, e, reach), reps),
        per_call(lambda: numpy_first_contact(ps, x0, y0, x1, y1), reps),
        per_call(python_first, reps),
        per_call(lambda: first_contact_nb(edges, counts, x0, y0, x1, y1, reach), reps),
    ]
    print(f"{'first contact':<16}{R:>6}" + "".join(f"{t:>10.1f}" for t in row))
    row = [
        per_call(lambda s=start: ps.closest_points(s), reps),
        per_call(lambda: numpy_closest(ps, x0, y0), reps),
        per_call(python_closest, reps),
        per_call(lambda: closest_nb(edges, counts, x0, y0), reps),
    ]
    print(f"{'closest points':<16}{R:>6}" + "".join(f"{t:>10.1f}" for t in row))


def main() -> int:
    plan = load_plan(CONFIG_DIR / "plans" / "thesis_4_5_1_admm.json")
    sc = plan.scenario
    ps = PolygonSet(sc.obstacle_polygons() + sc.forbidden_polygons())
    polys = ps.edge_tuples
    edges, counts = edge_table(ps)
    rng = np.random.default_rng(0)
    reach = 0.75  # steps no longer than this (v_max dt = 0.5 here)
    print(f"numba {numba.__version__}, {len(ps)} polygons; us per call, lower is better")
    print(f"{'kernel':<16}{'R':>6}{'library':>10}{'numpy':>10}{'Python':>10}{'numba':>10}")
    lo, hi = np.asarray(sc.bounds)
    for R in (3, 48, 3072):
        start = rng.uniform(lo, hi, (R, 2))
        measure(ps, polys, edges, counts, start, start + rng.uniform(-0.35, 0.35, (R, 2)), reach)
    print(
        "library: PolygonSet as the env calls it (plain Python below its threshold); numpy: "
        "the vectorized kernel alone; Python: the plain-float twin alone; numba: one compiled "
        "loop for every size (compiled once, cached on disk)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
