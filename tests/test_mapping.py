import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.mapping import InformationField, softmin, softmin_weights
from secenv.scenario import load_scenario


def _field(q: float = 0.0, beta: float = 4.0) -> InformationField:
    sc = load_scenario("thesis_4_5_1")
    f = InformationField.from_scenario(sc, beta=beta)
    return InformationField(f.points, f.sigma, f.gain, f.sensing_range, q, beta)


def _trajectories(seed: int, P: int = 3, T: int = 12) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(0.5, 7.5, (P, T + 1, 2))


def test_information_matches_matrix_form_of_eq_2_2():
    """Point-wise recursion == the full-matrix information filter of eq. (2.2)."""
    f = _field(q=0.3)
    x = _trajectories(0)
    meas = f.measurements(x)
    L = meas.shape[1]
    Y = np.zeros((L, L))
    Qm = 0.3 * np.eye(L)
    for j in range(1, len(meas)):
        Y = np.linalg.solve(np.eye(L) + Y @ Qm, Y) + np.diag(meas[j])
    np.testing.assert_allclose(f.final_information(x), np.diag(Y), rtol=1e-12, atol=1e-12)


def test_measurement_is_continuous_at_the_sensing_range_and_zero_beyond():
    f = _field()
    c = f.points[0]
    R = f.sensing_range
    for r in (R - 1e-9, R + 1e-9, R + 1.0):
        x = np.array([[[c[0] + r, c[1]]] * 2])
        assert abs(f.measurements(x)[1, 0]) < 1e-8


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.2]), st.sampled_from([1.0, 4.0, 20.0]))
def test_gradient_matches_central_differences(seed, q, beta):
    f = _field(q=q, beta=beta)
    x = _trajectories(seed, T=6)
    v, g = f.value_and_gradient(x)
    assert np.isclose(v, f.objective(x))
    num = np.zeros_like(x)
    h = 1e-6
    for idx in np.ndindex(x.shape):
        xp = x.copy()
        xp[idx] += h
        xm = x.copy()
        xm[idx] -= h
        num[idx] = (f.objective(xp) - f.objective(xm)) / (2 * h)
    assert np.all(g[:, 0] == 0)
    scale = max(1e-3, np.abs(num).max())
    assert np.abs(g - num).max() / scale < 1e-5


@given(st.lists(st.floats(-50, 50), min_size=1, max_size=40), st.floats(0.1, 50))
def test_softmin_is_a_lower_bound_within_log_n_over_beta(a, beta):
    a = np.array(a)
    s = softmin(a, beta)
    assert s <= a.min() + 1e-9
    assert s >= a.min() - np.log(len(a)) / beta - 1e-9
    w = softmin_weights(a, beta)
    assert np.isclose(w.sum(), 1.0) and np.all(w >= 0)
