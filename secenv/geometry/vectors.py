"""Planar vectors on the simulator's hot paths."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def norm2(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(...)``: the length of each 2-vector ``(..., 2)``, ``sqrt(x x + y y)``.

    Squared first, then the strided halves added: arithmetic on the strided ``x``/``y`` views
    costs about twice as much for the few robots of a single env (6.3 us against 4.0 us for
    three vectors here). ``np.hypot`` would be cheaper still (2.4 us) but rounds differently,
    which moves every trajectory by an ulp.
    """
    sq = v * v
    return np.sqrt(sq[..., 0] + sq[..., 1])
