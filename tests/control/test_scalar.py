"""The plain-Python filter for a few robots equals the vectorized filter (its reference)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.control import scalar
from secenv.control.cbf import _certify_few, certify_commands
from secenv.control.qp2d import project, project_lens
from secenv.control.scalar import SCALAR_ROWS
from secenv.geometry import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
from tests.strategies import convex_polygons

ROWS = 2 * SCALAR_ROWS  # above the threshold: certify_commands runs the vectorized kernels


def _instances(rng: np.random.Generator, polys: list[ConvexPolygon], step: float):
    """Robots around the obstacles (outside them), random nominal commands and deadlines."""
    ps = PolygonSet(polys)
    far = rng.uniform(-6, 6, (2 * ROWS, 2))
    verts = np.concatenate([p.vertices for p in polys])
    near = verts[rng.integers(0, len(verts), 2 * ROWS)] + rng.normal(0, step, (2 * ROWS, 2))
    pos = np.concatenate([near, far])[rng.permutation(4 * ROWS)]
    pos = pos[np.all(ps.distances(pos) > 1e-3, axis=-1)][:ROWS]
    n = len(pos)
    steps_left = rng.integers(1, 8, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    reach = rng.uniform(0, 1.3, n) * step * steps_left  # some deadlines cannot be met
    target = pos + reach[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    budget = step * (steps_left - 1.0)
    active = rng.uniform(size=n) < 0.85
    u_nom = rng.uniform(-1.6, 1.6, (n, 2))
    u_nom[rng.uniform(size=n) < 0.2] = 0.0
    return pos, u_nom, target, budget, active, ps


@settings(max_examples=60, deadline=None)
@given(st.lists(convex_polygons(), min_size=1, max_size=3), st.integers(0, 2**32 - 1))
def test_scalar_filter_equals_vectorized_filter(polys, seed):
    rng = np.random.default_rng(seed)
    obstacles = [ConvexPolygon(f"o{i}", p) for i, p in enumerate(polys)]
    step = float(rng.choice([0.3, 0.5, 0.9]))
    pos, u_nom, target, budget, active, ps = _instances(rng, obstacles, step)
    if len(pos) <= SCALAR_ROWS:
        return
    u_vec, info_vec = certify_commands(pos, u_nom, target, budget, active, step, ps)
    u_sc, info_sc = _certify_few(pos, u_nom, target, budget, active, step, ps, 0.5, (len(pos),))
    np.testing.assert_allclose(u_sc, u_vec, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(info_sc.stage, info_vec.stage)
    np.testing.assert_array_equal(info_sc.infeasible, info_vec.infeasible)
    np.testing.assert_array_equal(info_sc.intervened, info_vec.intervened)
    np.testing.assert_allclose(info_sc.h, info_vec.h, rtol=0, atol=1e-12)


def test_scalar_path_covers_every_stage():
    """The random instances above reach all three stages (the comparison is not vacuous)."""
    rng = np.random.default_rng(5)
    wall = ConvexPolygon.from_vertices("w", [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    seen = set()
    for _ in range(20):
        pos, u_nom, target, budget, active, ps = _instances(rng, [wall], 0.5)
        _, info = _certify_few(pos, u_nom, target, budget, active, 0.5, ps, 0.5, (len(pos),))
        seen |= set(info.stage.tolist())
    assert seen == {0, 1, 2}


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_lens_projection_equals_the_general_projection(seed):
    """``project_lens`` (and its plain-Python twin) against ``project`` with the same two disks."""
    rng = np.random.default_rng(seed)
    n = 500
    ang, rad = rng.uniform(0, 2 * np.pi, n), np.sqrt(rng.uniform(0, 1, n))
    u0 = np.c_[rad * np.cos(ang), rad * np.sin(ang)]  # in the unit disk, as the filter's u0
    centre = rng.normal(0, 1.5, (n, 2))
    centre[:20] = 0.0  # concentric disks
    radius = rng.uniform(0, 2.5, n)
    u, ok = project_lens(u0, centre, radius)
    centres = np.stack([np.zeros_like(centre), centre], axis=1)
    radii = np.stack([np.ones(n), radius], axis=1)
    ref, ref_ok = project(u0, centres, radii, np.zeros((n, 0, 2)), np.zeros((n, 0)))
    np.testing.assert_array_equal(ok, ref_ok)
    np.testing.assert_allclose(u[ok], ref[ok], rtol=0, atol=1e-9)
    for i in range(0, n, 25):
        x, y, s_ok = scalar.lens(*u0[i], *centre[i], radius[i])
        assert s_ok == ok[i] and np.allclose([x, y], u[i], rtol=0, atol=1e-12)
