"""Exact projection onto an intersection of disks and half-planes in the plane, batched.

``min |u - u0|^2  s.t.  |u - c_i| <= r_i,  a_j . u <= b_j`` is a convex QP in two variables.
Its solution is ``u0`` itself, or the projection of ``u0`` onto a single constraint, or a point
where two constraint boundaries meet (at most two constraints are active at a vertex in 2-D).
:func:`project` enumerates those candidates, keeps the feasible ones and returns the closest
(the projection onto a convex set is unique, so the closest feasible candidate is it): a
closed-form active-set solve with no iterations. The loop is compiled
(:func:`secenv.control.kernels.project`, which the CBF filter calls robot by robot); the
numpy version is the test reference in ``tests/reference/cbf.py``, and cvxpy another.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def project(
    u0: Array, centres: Array, radii: Array, a: Array, b: Array
) -> tuple[Array, NDArray[np.bool_]]:
    """Closest point to ``u0`` in ``{|u - centres_i| <= radii_i} n {a_j . u <= b_j}``.

    Shapes: ``u0 (..., 2)``, ``centres (..., D, 2)``, ``radii (..., D)``, ``a (..., K, 2)``
    with unit rows, ``b (..., K)``. Returns ``(u, feasible)``; where the set is empty ``u`` is
    ``u0`` and ``feasible`` is False (callers must handle it; it is never silently used).
    Candidates within :data:`secenv.control.kernels.FEAS_TOL` of every constraint count as
    feasible.
    """
    from secenv.control.kernels import project_rows

    u0 = np.asarray(u0, dtype=np.float64)
    lead = u0.shape[:-1]
    D, K = np.shape(centres)[-2], np.shape(a)[-2]
    n = int(np.prod(lead))

    def rows(x: Array, *shape: int) -> Array:
        x = np.broadcast_to(np.asarray(x, dtype=np.float64), (*lead, *shape))
        return np.ascontiguousarray(x.reshape(n, *shape))

    u, found = project_rows(
        rows(u0, 2), rows(centres, D, 2), rows(radii, D), rows(a, K, 2), rows(b, K)
    )
    return u.reshape((*lead, 2)), found.reshape(lead)
