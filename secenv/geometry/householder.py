"""Householder rotations (Sec. 4.2.2) and the canonical frame of a window (Sec. 4.4.2).

``H(nu_F, nu_E) = 2 u u^T - I`` with ``u = (nu_F + nu_E) / |nu_F + nu_E|`` maps ``nu_F`` to
``nu_E`` and back (it is symmetric and its own inverse). Its eigenvalues are ``1`` (along ``u``)
and ``-1`` on the orthogonal complement, so

* in 3-D, ``det H = (+1)(-1)(-1) = +1``: a proper rotation (Proposition 1);
* in 2-D, ``det H = (+1)(-1) = -1``: a *reflection*. The thesis obtains 2-D by embedding the
  plane as ``z = 0``; the 3-D rotation is then a half-turn about ``u``, which maps the plane to
  itself with the ``z`` axis flipped, so its restriction to the plane is the reflection above.
  Ellipse geometry is symmetric about the focal axis, so distances and containment computed in
  the reflected frame are still right, but polygon orientation flips (CCW becomes CW). For that
  reason :func:`canonical_frame` defaults to the proper 2-D rotation ``H diag(1, -1)``, which
  maps the first axis to the focal axis just the same.

Antiparallel case ``nu_F = -nu_E`` (``u' = 0``): ``u`` is undefined. We take ``u`` as the unit
vector orthogonal to ``nu_E`` built deterministically from the coordinate axes. In 2-D this is
the continuous extension (``H = [[x, y], [y, -x]]`` for ``nu_F = (x, y)``, ``nu_E = e_1``), so
``H`` and its differential are smooth everywhere. In 3-D no continuous choice exists (a
continuous map from the sphere to rotations sending ``nu`` to ``e_1`` would be a section of
``SO(3) -> S^2``, which has none), so there the differential is undefined and
:func:`householder_differential` raises.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

_ANTIPARALLEL_TOL = 1e-12


def _first_axis(d: int) -> Array:
    e = np.zeros(d)
    e[0] = 1.0
    return e


def _orthogonal_unit(v: Array) -> Array:
    """A deterministic unit vector orthogonal to each unit ``v`` (batched)."""
    d = v.shape[-1]
    if d == 2:
        return np.stack([-v[..., 1], v[..., 0]], axis=-1)
    # 3-D: cross with the coordinate axis least aligned with v
    axis = np.eye(3)[np.argmin(np.abs(v), axis=-1)]
    w = np.cross(v, axis)
    return w / np.linalg.norm(w, axis=-1, keepdims=True)


def _bisector(nu_f: Array, nu_e: Array) -> tuple[Array, Array]:
    """``u`` of eq. (4.3) and ``|u'|`` (zero in the antiparallel case, where ``u`` is chosen).

    ``u' = nu_F + nu_E`` is formed as ``(1 + c) nu_E + nu_perp`` with ``c = nu_F . nu_E`` and
    ``1 + c = |nu_perp|^2 / (1 - c)`` for ``c < 0``, which avoids the cancellation of the plain
    sum near the antiparallel point (both vectors are unit).
    """
    c = np.sum(nu_f * nu_e, axis=-1)
    perp = nu_f - c[..., None] * nu_e
    with np.errstate(divide="ignore", invalid="ignore"):
        one_plus_c = np.where(c < 0, np.sum(perp * perp, axis=-1) / (1.0 - c), 1.0 + c)
    up = one_plus_c[..., None] * nu_e + perp
    norm = np.linalg.norm(up, axis=-1)
    anti = norm <= _ANTIPARALLEL_TOL
    safe = np.where(anti, 1.0, norm)
    u = np.where(anti[..., None], _orthogonal_unit(nu_e), up / safe[..., None])
    return u, norm


def householder(nu_f: ArrayLike, nu_e: ArrayLike | None = None) -> Array:
    """Householder rotation ``H(nu_F, nu_E) = 2 u u^T - I`` (eq. 4.4), batched over ``(..., d)``.

    Both vectors are normalized first; ``nu_E`` defaults to the first axis. ``H nu_F = nu_E``.
    """
    nu_f = np.asarray(nu_f, dtype=np.float64)
    nu_f = nu_f / np.linalg.norm(nu_f, axis=-1, keepdims=True)
    d = nu_f.shape[-1]
    nu_e = np.broadcast_to(_first_axis(d) if nu_e is None else np.asarray(nu_e, float), nu_f.shape)
    nu_e = nu_e / np.linalg.norm(nu_e, axis=-1, keepdims=True)
    if d == 2:  # closed form: exact, and smooth through the antiparallel point
        return _householder_2d(nu_f, nu_e)
    u, _ = _bisector(nu_f, nu_e)
    return 2.0 * u[..., :, None] * u[..., None, :] - np.eye(d)


def _householder_2d(nu_f: Array, nu_e: Array) -> Array:
    """2-D closed form ``H = nu_F nu_E^T + nu_E nu_F^T - (nu_F . nu_E) I``.

    For unit vectors in the plane this equals ``2 u u^T - I`` (it is symmetric, maps ``nu_F`` to
    ``nu_E``, has trace 0 and det -1) but needs no ``u``, so it avoids the cancellation in
    ``nu_F + nu_E`` near the antiparallel point and is linear in ``nu_F``.
    """
    return (
        nu_f[..., :, None] * nu_e[..., None, :]
        + nu_e[..., :, None] * nu_f[..., None, :]
        - np.sum(nu_f * nu_e, axis=-1)[..., None, None] * np.eye(2)
    )


def householder_differential(
    nu_f: ArrayLike, nu_dot: ArrayLike, nu_e: ArrayLike | None = None
) -> Array:
    """``dH/dt`` along a curve of unit vectors ``nu_F(t)`` with velocity ``nu_dot``, ``nu_E`` fixed.

    Direct form of Proposition 2: ``H' = 2 (u' u^T + u u'^T)``, ``u' = (I - u u^T) nu' / |u'|``,
    valid in any dimension. ``nu_dot`` is projected on the tangent space of the unit sphere at
    ``nu_F`` (the ``(I - nu nu^T)`` factor of eq. 4.13). In 2-D the derivative of the linear
    closed form is used (smooth everywhere, the antiparallel point included); in 3-D the
    antiparallel point raises ``ValueError`` (``H`` is discontinuous there).
    """
    nu_f = np.asarray(nu_f, dtype=np.float64)
    nu_f = nu_f / np.linalg.norm(nu_f, axis=-1, keepdims=True)
    d = nu_f.shape[-1]
    nu_e = np.broadcast_to(_first_axis(d) if nu_e is None else np.asarray(nu_e, float), nu_f.shape)
    nu_e = nu_e / np.linalg.norm(nu_e, axis=-1, keepdims=True)
    nd = np.asarray(nu_dot, dtype=np.float64)
    nd = nd - np.sum(nd * nu_f, axis=-1, keepdims=True) * nu_f
    if d == 2:  # derivative of the linear closed form
        return _householder_2d(nd, nu_e)
    u, norm = _bisector(nu_f, nu_e)
    if np.any(norm <= _ANTIPARALLEL_TOL):
        raise ValueError(
            "the Householder differential is undefined for antiparallel vectors in 3-D"
        )
    u_dot = (nd - np.sum(u * nd, axis=-1, keepdims=True) * u) / norm[..., None]
    return 2.0 * (u_dot[..., :, None] * u[..., None, :] + u[..., :, None] * u_dot[..., None, :])


def _cross_matrix(v: Array) -> Array:
    """``[v]_x`` of eq. (4.10), batched."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], axis=-1),
            np.stack([v[..., 2], z, -v[..., 0]], axis=-1),
            np.stack([-v[..., 1], v[..., 0], z], axis=-1),
        ],
        axis=-2,
    )


def householder_differential_prop2(nu_f: ArrayLike, nu_dot: ArrayLike) -> Array:
    """Proposition 2 as printed, 3-D only: ``H' = -2 H [M nu']_x`` with M from eq. (4.13).

    Kept next to :func:`householder_differential` so tests can check the thesis's cross-product
    form against the direct one.
    """
    nu_f = np.asarray(nu_f, dtype=np.float64)
    nu_f = nu_f / np.linalg.norm(nu_f, axis=-1, keepdims=True)
    if nu_f.shape[-1] != 3:
        raise ValueError("Proposition 2 is stated for 3-D vectors")
    nu_e = np.broadcast_to(_first_axis(3), nu_f.shape)
    u, norm = _bisector(nu_f, nu_e)
    if np.any(norm <= _ANTIPARALLEL_TOL):
        raise ValueError(
            "the Householder differential is undefined for antiparallel vectors in 3-D"
        )
    eye = np.eye(3)
    proj_u = eye - u[..., :, None] * u[..., None, :]
    proj_nu = eye - nu_f[..., :, None] * nu_f[..., None, :]
    m = _cross_matrix(u) @ proj_u @ proj_nu / norm[..., None, None]
    h = 2.0 * u[..., :, None] * u[..., None, :] - eye
    w = np.einsum("...ij,...j->...i", m, np.asarray(nu_dot, dtype=np.float64))
    return -2.0 * h @ _cross_matrix(w)


def canonical_frame(q1: ArrayLike, q2: ArrayLike, proper: bool = True) -> tuple[Array, Array]:
    """Frame of a window's ellipse (eqs. 4.20-4.22): ``q_F = R q_E + o``, foci on the first axis.

    ``R = H(nu_F, e_1)`` maps the first axis to the focal direction ``nu_F = (q2 - q1)/|q2 - q1|``
    and ``o = (q1 + q2) / 2``. In 2-D with ``proper=True`` (default) ``R = H diag(1, -1)``, the
    rotation by the focal angle (det +1); ``proper=False`` returns the thesis's ``H`` itself
    (a reflection in 2-D, see the module docstring). For equal foci ``R = I``.
    """
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    o = 0.5 * (q1 + q2)
    v = q2 - q1
    d = v.shape[-1]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    same = n[..., 0] == 0.0
    nu = np.where(same[..., None], _first_axis(d), v / np.where(n == 0, 1.0, n))
    r = householder(nu)
    if proper and d == 2:
        r = r @ np.diag([1.0, -1.0])
    return r, o


def canonical_frame_differential(
    q1: ArrayLike, q2: ArrayLike, dq1: ArrayLike, dq2: ArrayLike, proper: bool = True
) -> tuple[Array, Array]:
    """``(dR, do)`` of :func:`canonical_frame` along the foci velocities ``(dq1, dq2)``.

    Chain rule: ``nu_F' = (I - nu nu^T)(dq2 - dq1) / |q2 - q1|`` into
    :func:`householder_differential`. Equal foci: the frame is constant (``dR = 0``) since the
    ellipse is then a circle and any frame is canonical.
    """
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    v = q2 - q1
    d = v.shape[-1]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    same = n[..., 0] == 0.0
    safe = np.where(n == 0, 1.0, n)
    nu = np.where(same[..., None], _first_axis(d), v / safe)
    nu_dot = (np.asarray(dq2, dtype=np.float64) - np.asarray(dq1, dtype=np.float64)) / safe
    dr = householder_differential(nu, nu_dot)
    dr = np.where(same[..., None, None], 0.0, dr)
    if proper and d == 2:
        dr = dr @ np.diag([1.0, -1.0])
    return dr, 0.5 * (np.asarray(dq1, dtype=np.float64) + np.asarray(dq2, dtype=np.float64))
