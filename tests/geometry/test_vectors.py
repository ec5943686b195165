"""Vector lengths on the hot paths against numpy's norm."""

import numpy as np

from secenv.geometry import norm2


def test_norm2_is_the_euclidean_length():
    rng = np.random.default_rng(0)
    for shape in ((3, 2), (1, 3, 2), (4, 5, 2), (2,)):
        v = rng.normal(0, 10, shape)
        got = norm2(v)
        assert got.shape == shape[:-1]
        np.testing.assert_allclose(got, np.linalg.norm(v, axis=-1), rtol=1e-15, atol=0)
        np.testing.assert_array_equal(got, np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2))
