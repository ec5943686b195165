"""The compiled filter equals the former vectorized numpy filter (its reference), at every
batch size, and its closed-form pieces equal the general projection."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.control import kernels
from secenv.control.cbf import certify_commands
from secenv.control.qp2d import project
from secenv.geometry import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
from tests.reference.cbf import certify_numpy, project_lens
from tests.strategies import convex_polygons

ROWS = 96  # robots per random instance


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
def test_compiled_filter_equals_numpy_filter(polys, seed):
    """All robots as one batch, and the first three alone (a single env's size)."""
    rng = np.random.default_rng(seed)
    obstacles = [ConvexPolygon(f"o{i}", p) for i, p in enumerate(polys)]
    step = float(rng.choice([0.3, 0.5, 0.9]))
    pos, u_nom, target, budget, active, ps = _instances(rng, obstacles, step)
    ref, ref_info = certify_numpy(pos, u_nom, target, budget, active, step, obstacles)
    for rows in (slice(None), slice(0, 3)):
        args = (pos[rows], u_nom[rows], target[rows], budget[rows], active[rows])
        u, info = certify_commands(*args, step, ps)
        np.testing.assert_allclose(u, ref[rows], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(info.stage, ref_info.stage[rows])
        np.testing.assert_array_equal(info.infeasible, ref_info.infeasible[rows])
        np.testing.assert_array_equal(info.intervened, ref_info.intervened[rows])
        np.testing.assert_allclose(info.h, ref_info.h[rows], rtol=0, atol=1e-12)


def test_random_instances_cover_every_stage():
    """The random instances above reach all three stages (the comparison is not vacuous)."""
    rng = np.random.default_rng(5)
    wall = ConvexPolygon.from_vertices("w", [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    seen = set()
    for _ in range(20):
        pos, u_nom, target, budget, active, ps = _instances(rng, [wall], 0.5)
        _, info = certify_commands(pos, u_nom, target, budget, active, 0.5, ps)
        seen |= set(info.stage.tolist())
    assert seen == {0, 1, 2}


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_lens_projection_equals_the_general_projection(seed):
    """The compiled ``lens`` and the numpy ``project_lens`` against the compiled general
    ``project`` with the same two disks."""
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
        x, y, s_ok = kernels.lens(*u0[i], *centre[i], radius[i])
        assert s_ok == ok[i] and np.allclose([x, y], u[i], rtol=0, atol=1e-12)
