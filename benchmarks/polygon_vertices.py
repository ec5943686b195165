"""Planning around many-vertex polygons (issue 35, bounded work): the ADMM on Sec. 3.4 with a
regular N-gon forbidden disk added, and the polygon queries the planner asks per iteration,
each next to its reference measured in the same run.

- ``secenv plan`` (``admm-unsecured --solver admm --max-iter 20``) with an 8-gon and an N-gon;
  ``--before DIR`` also runs another source tree (``git archive COMMIT | tar -x -C DIR``) on the
  same scenarios, so the code before a change and after it are timed in one run.
- The inside depth of sampled segment points (:func:`secenv.geometry.depth`, what the violation
  check asks) against ``max(0, -signed_distance)``, the query it replaced.

    .venv/bin/python benchmarks/polygon_vertices.py [--vertices 1000] [--before DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "configs/scenarios/thesis_3_4_forbidden.yaml"


def scenario(n: int, folder: Path) -> Path:
    """Sec. 3.4 with a regular ``n``-gon of radius 0.8 m at (5, 7) among its forbidden regions."""
    sc = yaml.safe_load(BASE.read_text())
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    disk = np.c_[5 + 0.8 * np.cos(a), 7 + 0.8 * np.sin(a)].round(6).tolist()
    sc["name"] = f"gon{n}"
    sc["forbidden"] = [*sc["forbidden"], {"name": "disk", "vertices": disk}]
    path = folder / f"gon{n}.yaml"
    path.write_text(yaml.safe_dump(sc))
    return path


def plan_time(tree: Path, path: Path, out: Path) -> float:
    """Wall time of one ``secenv plan`` from source tree ``tree`` (its exit must be 0)."""
    code = "import sys; from secenv.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = [sys.executable, "-c", code, "plan", str(path), "--planner", "admm-unsecured"]
    argv += ["--max-iter", "20", "-o", str(out)]
    if (tree / "baselines/planners/ipopt.py").exists():  # trees before --solver have one solver
        argv += ["--solver", "admm"]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    proc = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True)
    took = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"secenv plan {path.name} from {tree} failed: {proc.stderr[-2000:]}")
    return took


def queries(n: int, points: int = 6_300, repeat: int = 20) -> tuple[float, float]:
    """Seconds per call: ``depth`` and ``max(0, -signed_distance)`` on the same points."""
    from secenv.geometry import ConvexPolygon, depth, signed_distance

    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    poly = ConvexPolygon("disk", np.c_[5 + 0.8 * np.cos(a), 7 + 0.8 * np.sin(a)])
    p = np.random.default_rng(0).uniform(0, 10, (points, 2))
    ours, ref = depth(poly, p), np.maximum(0.0, -signed_distance(poly, p))
    assert np.allclose(ours, ref, atol=1e-12), "depth differs from the signed distance"
    out = []
    for f in (lambda: depth(poly, p), lambda: np.maximum(0.0, -signed_distance(poly, p))):
        start = time.perf_counter()
        for _ in range(repeat):
            f()
        out.append((time.perf_counter() - start) / repeat)
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vertices", type=int, default=1000)
    ap.add_argument("--before", type=Path, help="another source tree to time on the same plans")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}")
    for n in (8, args.vertices):
        d, s = queries(n)
        print(
            f"{n:5d}-gon queries, 6,300 points: depth {1e3 * d:.2f} ms, "
            f"signed distance {1e3 * s:.2f} ms ({s / d:.1f}x)"
        )
    trees = [("this tree", ROOT)] + ([("before", args.before.resolve())] if args.before else [])
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = {n: scenario(n, folder) for n in (8, args.vertices)}
        for name, tree in trees:
            t = {n: plan_time(tree, p, folder / f"{name[:4]}{n}.json") for n, p in paths.items()}
            small, big = t[8], t[args.vertices]
            print(
                f"{name}: plan 8-gon {small:.1f} s, {args.vertices}-gon {big:.1f} s "
                f"({big / small:.1f}x the 8-gon)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
