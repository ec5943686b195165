"""The polygon-set kernels, compiled once by numba and used for every batch size.

One loop per query serves a single env's three robots and a batch of 3,072 alike: numba
compiles it to machine code (cached on disk next to this file, so a process compiles only
the first time), which removes both numpy's per-call overhead on a few points and its
temporary arrays on many (measured in ``benchmarks/kernels.py``). Its numpy references, the
test oracles, are in ``tests/reference/`` (what the kernels replaced:
``docs/results/kernels.md``).

Table layout: ``edges`` ``(P, m, 8)``, per polygon its edges as rows ``(nx, ny, offset, sx,
sy, ex, ey, |e|^2)`` (outward unit normal and offset of the half-space ``n . p <= offset``,
start vertex, edge vector, its squared length), ``counts`` ``(P,)`` the number of edges of
each polygon (rows past it are padding and never read). Points are ``(R, 2)`` C-contiguous.

This module imports numba; :class:`secenv.geometry.polygon_set.PolygonSet` imports it on its
first query, so that ``import secenv`` stays light.
"""

from __future__ import annotations

import math

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)


# --- one polygon, one point ----------------------------------------------------------------
@jit
def within(edges, n, x, y, reach):  # pragma: no cover - compiled
    """Is the point's largest half-space violation (its depth) at most ``reach``?"""
    for j in range(n):
        if edges[j, 0] * x + edges[j, 1] * y - edges[j, 2] > reach:
            return False
    return True


@jit
def depth(edges, n, x, y):  # pragma: no cover - compiled
    """The largest half-space violation: ``<= 0`` inside, else a lower bound of the distance."""
    best = -math.inf
    for j in range(n):
        v = edges[j, 0] * x + edges[j, 1] * y - edges[j, 2]
        if v > best:
            best = v
    return best


@jit
def entry(edges, n, x0, y0, x1, y1, tol):  # pragma: no cover - compiled
    """Liang-Barsky: the fraction of the segment travelled at first contact with the closed
    polygon (enlarged by ``tol``), ``nan`` if the segment misses it."""
    lo, hi = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for j in range(n):
        nx, ny = edges[j, 0], edges[j, 1]
        num = edges[j, 2] + tol - (nx * x0 + ny * y0)
        den = nx * dx + ny * dy
        if den < 0.0:
            r = num / den
            if r > lo:
                lo = r
        elif den > 0.0:
            r = num / den
            if r < hi:
                hi = r
        elif num < 0.0:
            return math.nan
    return lo if lo <= hi else math.nan


@jit
def closest(edges, n, x, y):  # pragma: no cover - compiled
    """The closest point of the closed polygon (the point itself when inside); the first
    edge's point on ties."""
    inside = True
    best, bx, by = math.inf, x, y
    for j in range(n):
        if edges[j, 0] * x + edges[j, 1] * y - edges[j, 2] > 0.0:
            inside = False
        sx, sy, ex, ey = edges[j, 3], edges[j, 4], edges[j, 5], edges[j, 6]
        s = ((x - sx) * ex + (y - sy) * ey) / edges[j, 7]
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        qx, qy = sx + s * ex, sy + s * ey
        d2 = (x - qx) * (x - qx) + (y - qy) * (y - qy)
        if d2 < best:
            best, bx, by = d2, qx, qy
    if inside:
        return x, y
    return bx, by


# --- every polygon, every point ------------------------------------------------------------
@jit
def depth_all(edges, counts, p):  # pragma: no cover - compiled
    """``(R, P)``: :func:`depth` of every point against every polygon."""
    out = np.empty((p.shape[0], edges.shape[0]))
    for r in range(p.shape[0]):
        for k in range(edges.shape[0]):
            out[r, k] = depth(edges[k], counts[k], p[r, 0], p[r, 1])
    return out


@jit
def entries_all(edges, counts, p0, p1, tol):  # pragma: no cover - compiled
    """``(R, P)``: :func:`entry` of every segment ``p0 -> p1`` into every polygon."""
    out = np.empty((p0.shape[0], edges.shape[0]))
    for r in range(p0.shape[0]):
        for k in range(edges.shape[0]):
            out[r, k] = entry(edges[k], counts[k], p0[r, 0], p0[r, 1], p1[r, 0], p1[r, 1], tol)
    return out


@jit
def first_contact(edges, counts, p0, p1, reach):  # pragma: no cover - compiled
    """``(R,)``: the smallest entry fraction over the polygons, ``inf`` when clear. Segments are
    no longer than ``reach``, so polygons deeper than ``reach`` from the start are skipped."""
    out = np.full(p0.shape[0], math.inf)
    for r in range(p0.shape[0]):
        x0, y0 = p0[r, 0], p0[r, 1]
        for k in range(edges.shape[0]):
            if within(edges[k], counts[k], x0, y0, reach):
                s = entry(edges[k], counts[k], x0, y0, p1[r, 0], p1[r, 1], 0.0)
                if s < out[r]:  # False for nan (a miss)
                    out[r] = s
    return out


@jit
def closest_all(edges, counts, p):  # pragma: no cover - compiled
    """``(R, P, 2)``: :func:`closest` of every point on every polygon."""
    out = np.empty((p.shape[0], edges.shape[0], 2))
    for r in range(p.shape[0]):
        for k in range(edges.shape[0]):
            out[r, k, 0], out[r, k, 1] = closest(edges[k], counts[k], p[r, 0], p[r, 1])
    return out
