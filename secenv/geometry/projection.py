"""Reachability-ellipse constraint maps and their analytic differentials (Sec. 4.4, 2-D).

A window's ellipse has foci ``f1, f2`` and semi-major axis ``a`` (fixed by the window's time
budget). Every map here takes batches ``f1, f2 (n, 2)``, ``a (n,)`` and returns a displacement
``D (n, 2)`` that is zero exactly when the constraint holds, together with its Jacobian
``J (n, 2, 4)`` with respect to ``theta = (f1x, f1y, f2x, f2y)``:

- :func:`point_ellipse`: a point ``p`` outside the ellipse (eqs. 4.23-4.33). ``D`` is the
  displacement from ``p`` to its nearest point on the ellipse when ``p`` is inside, else 0. The
  nearest point solves ``x_p = (I + sQ)^{-1} x`` with ``F(s) = 0`` (eqs. 4.29-4.31, after Eberly
  2013), found by a monotone Newton iteration; the differential follows from the implicit
  function theorem on ``F`` (our derivation of Prop. 3, checked against finite differences).
- :func:`line_ellipse`: a line ``n.p = d`` not meeting the ellipse, through the *tangent
  interpolation point* ``p_L`` (Def. 4, eqs. 4.46-4.53): ``D = R (p_t - p_L)`` where ``p_t`` is
  the tangent point on ``p_L``'s side. (Eq. 4.53 adds ``o``; a displacement must not, so we drop
  it.) ``p_L`` is the midpoint of the chord the line cuts from the ellipse.
- :func:`segment_ellipse`: an edge ``[s1, s2]`` (eq. 4.66). The chord midpoint ``p_L`` inside the
  edge means the edge meets the ellipse iff the line does (line case); beyond an end point, the
  edge meets the ellipse iff that end point is inside it (point case). Eq. (4.66) as printed
  pairs each condition with the *other* end point; we use the end point ``p_L`` lies beyond.

Canonical frame (eqs. 4.20-4.22): ``p = R x + o`` with ``R`` the proper Householder rotation of
:func:`~secenv.geometry.householder.canonical_frame` and ``o = (f1+f2)/2``; in it the ellipse is
``x^T Q x <= 1`` with ``Q = diag(a^-2, b^-2)``, ``b = sqrt(a^2 - c^2)``, ``c = |f2 - f1|/2``.

Degenerate cases, handled explicitly: equal foci (a circle; the frame is then constant,
``dR = 0``, which is exact because a circle's maps do not depend on the frame), and ``c >= a``
(foci farther apart than the budget allows, which only happens in intermediate iterates of a
planner): ``b`` is clamped to ``B_FLOOR * a`` and treated as constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.geometry.householder import canonical_frame, canonical_frame_differential

Array = NDArray[np.float64]

B_FLOOR = 1e-6
"""Smallest semi-minor axis, relative to ``a``, used when the foci are too far apart."""

_NEWTON = 100
_BASIS = np.eye(4)


@dataclass(frozen=True)
class _Frame:
    """Canonical frame of a batch of ellipses and the differentials of its parts."""

    R: Array  # (n, 2, 2)
    dR: Array  # (n, 4, 2, 2): dR/dtheta_k
    o: Array  # (n, 2)
    do: Array  # (4, 2): do/dtheta_k
    a: Array  # (n,)
    b: Array  # (n,)
    db: Array  # (n, 4)


#: Relative foci distance below which the frame is held fixed (its derivative set to 0).
COINCIDENT_FOCI = 1e-9


def _frame(f1: Array, f2: Array, a: Array) -> _Frame:
    R, o = canonical_frame(f1, f2)
    n = len(f1)
    # the four directions theta_k in one batch, direction-major: row k * n + i
    e = np.repeat(_BASIS, n, axis=0)
    dR_rows, _ = canonical_frame_differential(
        np.tile(f1, (4, 1)), np.tile(f2, (4, 1)), e[:, :2], e[:, 2:]
    )
    dR = dR_rows.reshape(4, n, 2, 2).transpose(1, 0, 2, 3)
    do = np.concatenate([0.5 * np.eye(2), 0.5 * np.eye(2)], axis=0)  # rows: theta_k
    v = f2 - f1
    length = np.linalg.norm(v, axis=-1)
    # foci (nearly) together: a circle, whose maps do not turn with the frame. dR grows like
    # 1 / |f2 - f1| there and its terms would cancel only in exact arithmetic (1e80 at 1e-97).
    dR = np.where((length > COINCIDENT_FOCI * np.maximum(a, 1.0))[:, None, None, None], dR, 0.0)
    c = 0.5 * length
    nu = np.where(length[:, None] > 0, v / np.where(length > 0, length, 1.0)[:, None], 0.0)
    dc = 0.5 * np.concatenate([-nu, nu], axis=-1)  # (n, 4)
    b2 = a**2 - c**2
    floor = (B_FLOOR * a) ** 2
    clamped = b2 <= floor
    b = np.sqrt(np.where(clamped, floor, b2))
    db = np.where(clamped[:, None], 0.0, -(c / b)[:, None] * dc)
    return _Frame(R, dR, o, do, a, b, db)


def _to_canonical(fr: _Frame, p: Array) -> tuple[Array, Array]:
    """``x = R^T (p - o)`` and ``dx/dtheta (n, 4, 2)`` for fixed world points ``p (n, 2)``."""
    rel = p - fr.o
    x = np.einsum("nji,nj->ni", fr.R, rel)
    dx = np.einsum("nkji,nj->nki", fr.dR, rel) - np.einsum("nji,kj->nki", fr.R, fr.do)
    return x, dx


def _to_world(fr: _Frame, w: Array, dw: Array) -> tuple[Array, Array]:
    """World displacement ``R w`` and its Jacobian ``(n, 2, 4)`` from canonical ``w, dw``."""
    d = np.einsum("nij,nj->ni", fr.R, w)
    dd = np.einsum("nkij,nj->nik", fr.dR, w) + np.einsum("nij,nkj->nik", fr.R, dw)
    return d, dd


def _as_batch(f1: ArrayLike, f2: ArrayLike, a: ArrayLike) -> tuple[Array, Array, Array]:
    f1 = np.atleast_2d(np.asarray(f1, dtype=np.float64))
    f2 = np.atleast_2d(np.asarray(f2, dtype=np.float64))
    n = max(len(f1), len(f2))
    f1 = np.broadcast_to(f1, (n, 2)).copy()
    f2 = np.broadcast_to(f2, (n, 2)).copy()
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)).copy()
    if np.any(~(a > 0)):
        raise ValueError("semi-major axes must be > 0")
    return f1, f2, a


# --- point (4.4.4) ----------------------------------------------------------------------------
def _nearest_on_canonical(
    x: Array, dx: Array, a: Array, b: Array, db: Array
) -> tuple[Array, Array]:
    """Nearest ellipse point ``x_p`` to interior points ``x`` and ``dx_p/dtheta (n, 4, 2)``."""
    x1, x2 = np.abs(x[:, 0]), np.abs(x[:, 1])
    # On an axis up to rounding: snap, so the exact branches below apply.
    x1 = np.where(x1 < 1e-12 * a, 0.0, x1)
    x2 = np.where(x2 < 1e-12 * b, 0.0, x2)
    sg = np.where(x < 0, -1.0, 1.0)
    a2, b2 = a**2, b**2
    c2 = np.maximum(a2 - b2, 0.0)  # a^2 + s == c^2 + t, kept exact for tiny t
    # Root of F(s) = a^2 x1^2/(a^2+s)^2 + b^2 x2^2/(b^2+s)^2 - 1 on (-b^2, 0), in t = s + b^2:
    # F is convex and decreasing in t, and t0 = max(b x2, a x1 - c^2) <= root has F(t0) >= 0,
    # so Newton from t0 increases monotonically to the root (quadratically near it).
    t = np.maximum(b * x2, a * x1 - c2)
    live = t > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(_NEWTON):
            f = a2 * x1**2 / (c2 + t) ** 2 + b2 * x2**2 / t**2 - 1.0
            df = -2 * a2 * x1**2 / (c2 + t) ** 3 - 2 * b2 * x2**2 / t**3
            step = np.where(live & (f > 0), -f / df, 0.0)
            t = np.minimum(t + step, b2)
            if not np.any(step > 1e-17 * np.maximum(t, 1e-300)):
                break
    s = t - b2
    # Off-axis branch (Eberly): x2 == 0 and |x1| < c^2/a has no interior root; s = -b^2.
    # (The centre of a circle, x = 0 and c = 0, takes this branch too: any boundary point is
    # nearest and we return (0, b).)
    flat = (x2 == 0.0) & ((a * x1 < c2) | (x1 == 0.0))
    safe_c2 = np.where(c2 > 0, c2, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(flat, a2 * x1 / safe_c2, a2 * x1 / (c2 + t))
        v = np.where(flat, b * np.sqrt(np.clip(1.0 - (u / a) ** 2, 0.0, None)), b2 * x2 / t)
    # Differentials, signs folded: work with |x| and multiply back.
    dx1 = dx[:, :, 0] * sg[:, None, 0]
    dx2 = dx[:, :, 1] * sg[:, None, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        g_s = -2 * a2 * x1**2 / (c2 + t) ** 3 - 2 * b2 * x2**2 / t**3
        g_x1 = 2 * a2 * x1 / (c2 + t) ** 2
        g_x2 = 2 * b2 * x2 / t**2
        g_b = 2 * b * x2**2 * (s - b2) / t**3
        ds = -(g_x1[:, None] * dx1 + g_x2[:, None] * dx2 + g_b[:, None] * db) / g_s[:, None]
        du = (a2 / (c2 + t))[:, None] * dx1 - (a2 * x1 / (c2 + t) ** 2)[:, None] * ds
        dv = (
            (2 * b * x2 / t)[:, None] * db
            + (b2 / t)[:, None] * dx2
            - (b2 * x2 / t**2)[:, None] * (2 * b[:, None] * db + ds)
        )
        # Flat branch: u = a^2 x1 / c^2, v = b sqrt(1 - u^2/a^2), with d(c^2) = -2 b db.
        du_f = (a2 / safe_c2)[:, None] * dx1 + (a2 * x1 / safe_c2**2)[:, None] * 2 * b[:, None] * db
        root = np.sqrt(np.clip(1.0 - (u / a) ** 2, 1e-300, None))
        dv_f = root[:, None] * db - (b * u / (a2 * root))[:, None] * du_f
    du = np.where(flat[:, None], du_f, du)
    dv = np.where(flat[:, None], dv_f, dv)
    xp = np.stack([u, v], axis=-1) * sg
    dxp = np.stack([du * sg[:, None, 0], dv * sg[:, None, 1]], axis=-1)
    return xp, dxp


def point_ellipse(p: ArrayLike, f1: ArrayLike, f2: ArrayLike, a: ArrayLike) -> tuple[Array, Array]:
    """``D_p`` of eq. (4.33) for points ``p (n, 2)`` and its Jacobian ``(n, 2, 4)``."""
    f1, f2, a = _as_batch(f1, f2, a)
    p = np.broadcast_to(np.asarray(p, dtype=np.float64), f1.shape)
    fr = _frame(f1, f2, a)
    return _point(fr, p)


def _point(fr: _Frame, p: Array) -> tuple[Array, Array]:
    x, dx = _to_canonical(fr, p)
    inside = (x[:, 0] / fr.a) ** 2 + (x[:, 1] / fr.b) ** 2 < 1.0
    d = np.zeros_like(x)
    jac = np.zeros((len(x), 2, 4))
    if np.any(inside):
        k = np.flatnonzero(inside)
        xp, dxp = _nearest_on_canonical(x[k], dx[k], fr.a[k], fr.b[k], fr.db[k])
        sub = _Frame(fr.R[k], fr.dR[k], fr.o[k], fr.do, fr.a[k], fr.b[k], fr.db[k])
        d[k], jac[k] = _to_world(sub, xp - x[k], dxp - dx[k])
    return d, jac


# --- line (4.4.5) -----------------------------------------------------------------------------
def _line(fr: _Frame, n: Array, d: Array) -> tuple[Array, Array, Array]:
    """Line map for unit normals ``n`` and offsets ``d`` (lines ``n.p = d``).

    Returns ``D (n, 2)``, ``J (n, 2, 4)`` and the tangent interpolation point ``p_L`` in world
    coordinates (``D`` is zero where the line misses the ellipse).
    """
    ne = np.einsum("nji,nj->ni", fr.R, n)  # R^T n
    dne = np.einsum("nkji,nj->nki", fr.dR, n)
    de = d - np.einsum("ni,ni->n", n, fr.o)
    dde = -np.einsum("ni,ki->nk", n, fr.do)
    qi = np.stack([fr.a**2, fr.b**2], axis=-1)  # diag of Q^{-1}
    g = qi * ne
    dg = qi[:, None, :] * dne
    dg[:, :, 1] += 2 * (fr.b * ne[:, 1])[:, None] * fr.db
    dt = np.sqrt(np.einsum("ni,ni->n", ne, g))
    ddt = (np.einsum("nki,ni->nk", dne, g) + (fr.b * ne[:, 1] ** 2)[:, None] * fr.db) / dt[:, None]
    meets = np.abs(de) <= dt
    p_l = np.einsum("nij,nj->ni", fr.R, (de / dt**2)[:, None] * g) + fr.o
    sigma = np.where(de >= 0, 1.0, -1.0)
    kappa = np.where(meets, sigma / dt - de / dt**2, 0.0)
    dkappa = (
        -(sigma / dt**2)[:, None] * ddt - dde / (dt**2)[:, None] + (2 * de / dt**3)[:, None] * ddt
    )
    dkappa = np.where(meets[:, None], dkappa, 0.0)
    w = kappa[:, None] * g
    dw = dkappa[:, :, None] * g[:, None, :] + kappa[:, None, None] * dg
    D, J = _to_world(fr, w, dw)
    return D, J, p_l


def line_ellipse(
    normal: ArrayLike, offset: ArrayLike, f1: ArrayLike, f2: ArrayLike, a: ArrayLike
) -> tuple[Array, Array]:
    """``D_n`` (eq. 4.53, without the spurious ``+ o``) for lines ``normal . p = offset``."""
    f1, f2, a = _as_batch(f1, f2, a)
    n = np.broadcast_to(np.asarray(normal, dtype=np.float64), f1.shape)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    off = np.broadcast_to(np.asarray(offset, dtype=np.float64), a.shape) / np.linalg.norm(
        np.broadcast_to(np.asarray(normal, dtype=np.float64), f1.shape), axis=-1
    )
    D, J, _ = _line(_frame(f1, f2, a), n, off)
    return D, J


# --- segment (4.4.6) and polygon (4.4.7) ------------------------------------------------------
def _segment(fr: _Frame, s1: Array, s2: Array) -> tuple[Array, Array]:
    e = s2 - s1
    n = np.stack([e[:, 1], -e[:, 0]], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    D, J, p_l = _line(fr, n, np.einsum("ni,ni->n", n, s1))
    beyond2 = np.einsum("ni,ni->n", s2 - s1, p_l - s2) > 0
    beyond1 = np.einsum("ni,ni->n", s1 - s2, p_l - s1) > 0
    if np.any(beyond1 | beyond2):
        end = np.where(beyond2[:, None], s2, s1)
        Dp, Jp = _point(fr, end)
        use = beyond1 | beyond2
        D = np.where(use[:, None], Dp, D)
        J = np.where(use[:, None, None], Jp, J)
    return D, J


def segment_ellipse(
    s1: ArrayLike, s2: ArrayLike, f1: ArrayLike, f2: ArrayLike, a: ArrayLike
) -> tuple[Array, Array]:
    """``D_seg`` of eq. (4.66) for edges ``[s1, s2]``; zero iff the edge misses the ellipse."""
    f1, f2, a = _as_batch(f1, f2, a)
    s1 = np.broadcast_to(np.asarray(s1, dtype=np.float64), f1.shape)
    s2 = np.broadcast_to(np.asarray(s2, dtype=np.float64), f1.shape)
    return _segment(_frame(f1, f2, a), s1, s2)


def polygon_ellipse(
    vertices: ArrayLike, f1: ArrayLike, f2: ArrayLike, a: ArrayLike
) -> tuple[Array, Array]:
    """``D_cp`` of eq. (4.69) for a CCW convex polygon: ``(n, 2m + 1)`` and ``(n, 2m + 1, 4)``.

    Rows ``2k, 2k+1``: edge ``k``'s :func:`segment_ellipse`. Last row: the convex-region map
    of eq. (3.12) at the centre ``o`` (negative when ``o`` is inside), so an ellipse lying wholly
    inside the polygon is caught too. All rows zero iff the closed ellipse interior and the
    polygon are disjoint.
    """
    f1, f2, a = _as_batch(f1, f2, a)
    v = np.asarray(vertices, dtype=np.float64)
    fr = _frame(f1, f2, a)
    m = len(v)
    n = len(a)
    out = np.zeros((n, 2 * m + 1))
    jac = np.zeros((n, 2 * m + 1, 4))
    # every (ellipse, edge) pair in one batch, ellipse-major: row i * m + k is edge k of i
    rep = np.repeat(np.arange(n), m)
    pairs = _Frame(fr.R[rep], fr.dR[rep], fr.o[rep], fr.do, fr.a[rep], fr.b[rep], fr.db[rep])
    s1 = np.tile(v, (n, 1))
    s2 = np.tile(np.roll(v, -1, axis=0), (n, 1))
    D, J = _segment(pairs, s1, s2)
    out[:, : 2 * m] = D.reshape(n, 2 * m)
    jac[:, : 2 * m] = J.reshape(n, 2 * m, 4)
    e = np.roll(v, -1, axis=0) - v
    normals = np.stack([e[:, 1], -e[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.einsum("ij,ij->i", normals, v)
    dist = fr.o @ normals.T - offsets  # (n, m)
    k = np.argmax(dist, axis=1)
    worst = dist[np.arange(n), k]
    inside = worst < 0
    out[:, -1] = np.where(inside, worst, 0.0)
    jac[:, -1] = np.where(inside[:, None], normals[k] @ fr.do.T, 0.0)
    return out, jac
