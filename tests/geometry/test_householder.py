import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from secenv.geometry import (
    canonical_frame,
    canonical_frame_differential,
    householder,
    householder_differential,
    householder_differential_prop2,
)

comp = st.floats(-3.0, 3.0, allow_nan=False)


def vec(d):
    return st.lists(comp, min_size=d, max_size=d).map(np.array)


def unit(v):
    return v / np.linalg.norm(v)


def tangent(nu, w):
    return w - (w @ nu) * nu


@settings(max_examples=100, deadline=None)
@given(st.sampled_from([2, 3]).flatmap(lambda d: st.tuples(vec(d), vec(d))))
def test_householder_maps_focal_axis_and_is_orthogonal(pair):
    v, _ = pair
    assume(np.linalg.norm(v) > 1e-3)
    nu = unit(v)
    d = len(v)
    h = householder(nu)
    assert np.allclose(h @ nu, np.eye(d)[0], atol=1e-12)
    assert np.allclose(h.T @ h, np.eye(d), atol=1e-12)
    assert np.allclose(h, h.T)
    # proper rotation in 3-D; a reflection in 2-D (see the module docstring)
    assert np.linalg.det(h) == pytest.approx(1.0 if d == 3 else -1.0)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from([2, 3]).flatmap(lambda d: st.tuples(vec(d), vec(d))))
def test_householder_differential_matches_finite_differences(pair):
    v, w = pair
    assume(np.linalg.norm(v) > 1e-2)
    nu = unit(v)
    assume(np.linalg.norm(nu + np.eye(len(v))[0]) > 1e-2)  # away from the antiparallel point
    nd = tangent(nu, w)
    eps = 1e-6

    def curve(t):  # a curve on the sphere through nu with velocity nd
        return unit(nu + t * nd)

    fd = (householder(curve(eps)) - householder(curve(-eps))) / (2 * eps)
    assert np.allclose(householder_differential(nu, nd), fd, atol=1e-5 * (1 + np.abs(fd).max()))
    if len(v) == 3:  # Proposition 2's cross-product form equals the direct form
        assert np.allclose(householder_differential_prop2(nu, nd), householder_differential(nu, nd))


def test_antiparallel_case():
    # 2-D: u' = 0 is handled by the smooth continuation, derivative included
    nu = np.array([-1.0, 0.0])
    assert np.allclose(householder(nu), np.diag([-1.0, 1.0]))
    eps = 1e-6
    th = np.pi

    def h(t):
        return householder(np.array([np.cos(t), np.sin(t)]))

    fd = (h(th + eps) - h(th - eps)) / (2 * eps)
    assert np.allclose(householder_differential(nu, np.array([0.0, -1.0])), fd, atol=1e-6)
    # 3-D: still a rotation mapping nu to e1, but the differential does not exist
    nu3 = np.array([-1.0, 0.0, 0.0])
    h3 = householder(nu3)
    assert np.allclose(h3 @ nu3, [1, 0, 0]) and np.linalg.det(h3) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="undefined"):
        householder_differential(nu3, np.array([0.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="undefined"):
        householder_differential_prop2(nu3, np.array([0.0, 1.0, 0.0]))


@settings(max_examples=100, deadline=None)
@given(vec(2), vec(2), vec(2), vec(2), st.booleans())
def test_canonical_frame_and_its_differential(q1, q2, dq1, dq2, proper):
    assume(np.linalg.norm(q2 - q1) > 1e-2)
    r, o = canonical_frame(q1, q2, proper=proper)
    c = np.linalg.norm(q2 - q1) / 2
    # foci land on the first axis at -c and +c
    assert np.allclose(r.T @ (q1 - o), [-c, 0], atol=1e-9)
    assert np.allclose(r.T @ (q2 - o), [c, 0], atol=1e-9)
    assert np.linalg.det(r) == pytest.approx(1.0 if proper else -1.0)
    eps = 1e-6
    rp, op = canonical_frame(q1 + eps * dq1, q2 + eps * dq2, proper=proper)
    rm, om = canonical_frame(q1 - eps * dq1, q2 - eps * dq2, proper=proper)
    dr, do = canonical_frame_differential(q1, q2, dq1, dq2, proper=proper)
    scale = 1 + np.linalg.norm(dq1) + np.linalg.norm(dq2)
    assert np.allclose(dr, (rp - rm) / (2 * eps), atol=1e-5 * scale / min(c, 1.0))
    assert np.allclose(do, (op - om) / (2 * eps), atol=1e-6 * scale)


def test_canonical_frame_equal_foci_and_antiparallel_axis():
    r, o = canonical_frame(np.array([1.0, 1.0]), np.array([1.0, 1.0]))
    assert np.allclose(r, np.eye(2)) and np.allclose(o, [1, 1])
    dr, _ = canonical_frame_differential(np.ones(2), np.ones(2), np.ones(2), np.zeros(2))
    assert np.allclose(dr, 0)
    # focal axis pointing along -x (the antiparallel case of H): a half-turn
    r, _ = canonical_frame(np.array([1.0, 0.0]), np.array([-1.0, 0.0]))
    assert np.allclose(r, -np.eye(2))


def test_batched():
    rng = np.random.default_rng(0)
    q1, q2 = rng.normal(size=(4, 3, 2)), rng.normal(size=(4, 3, 2))
    r, o = canonical_frame(q1, q2)
    assert r.shape == (4, 3, 2, 2) and o.shape == (4, 3, 2)
    dr, _ = canonical_frame_differential(q1, q2, q1, q2)
    assert dr.shape == (4, 3, 2, 2)
