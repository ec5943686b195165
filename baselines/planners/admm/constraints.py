"""Constraint maps of the ADMM planner (Secs. 3.3, 4.3, 4.4): ``D(q)``, its Jacobian, ``Pi``.

Every constraint is a batch of *items*. For trajectories ``X (P, T+1, 2)`` it returns a
:class:`Linearization`: the value ``D (n, d)`` of each item, the flat indices ``idx (n, k)`` of the
coordinates of ``X`` the item depends on, and the local Jacobian ``jac (n, d, k)``. The solver
needs only ``D``, vector-Jacobian products and :meth:`Constraint.project`, the projection
``Pi_zeta`` onto the item's feasible set (eq. 3.4b).

Safety margins are built into the constraints (a tighter speed, a smaller co-observation
distance, enlarged regions and ellipses) so that a solution meeting them to solver accuracy meets
the true constraints exactly; :func:`baselines.planners.admm.check.violations` checks the true
ones independently of these maps.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.polygon import ConvexPolygon
from secenv.geometry.projection import polygon_ellipse

Array = NDArray[np.float64]
Index = NDArray[np.int64]


@dataclass(frozen=True)
class Linearization:
    """``D`` of a constraint at ``X`` with its sparse Jacobian (see the module docstring)."""

    value: Array  # (n, d)
    idx: Index  # (n, k)
    jac: Array  # (n, d, k)

    def vjp(self, w: Array, size: int) -> Array:
        """``J^T w`` as a flat gradient of length ``size`` for weights ``w (n, d)``."""
        g = np.zeros(size)
        np.add.at(g, self.idx.ravel(), np.einsum("nd,ndk->nk", w, self.jac).ravel())
        return g

    def dense(self, size: int) -> Array:
        """The full Jacobian ``(n*d, size)`` (tests and small problems)."""
        n, d, _ = self.jac.shape
        out = np.zeros((n, d, size))
        for i in range(n):
            for j, col in enumerate(self.idx[i]):
                out[i, :, col] += self.jac[i, :, j]
        return out.reshape(n * d, size)


def flat_index(T1: int, team: Index | int, t: Index | int) -> Index:
    """Flat index of the x coordinate of ``X[team, t]`` in ``X.ravel()`` (y is the next one)."""
    return (np.asarray(team) * T1 + np.asarray(t)) * 2


def _ball(v: Array, radius: float) -> Array:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > radius, v * (radius / np.where(n > 0, n, 1.0)), v)


class Constraint(ABC):
    """One family of constraint items."""

    kind: str
    size: int  # number of items

    @abstractmethod
    def evaluate(self, X: Array) -> Linearization:
        """``D(X)`` and its Jacobian."""

    @abstractmethod
    def project(self, v: Array) -> Array:
        """``Pi_zeta(v)``: the nearest point of the item's feasible set, per item."""


_PAIR_JAC = np.array([[1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, -1.0]])


class Velocity(Constraint):
    """``D_ij = q_ij - q_i(j-1)`` in the ball of radius ``limit`` (eqs. 3.9-3.11)."""

    kind = "velocity"

    def __init__(self, teams: int, horizon: int, limit: float) -> None:
        self.limit = float(limit)
        T1 = horizon + 1
        p, t = np.meshgrid(np.arange(teams), np.arange(1, T1), indexing="ij")
        p, t = p.ravel(), t.ravel()
        self._a = (p, t)
        self._b = (p, t - 1)
        ia, ib = flat_index(T1, p, t), flat_index(T1, p, t - 1)
        self._idx = np.stack([ia, ia + 1, ib, ib + 1], axis=1)
        self.size = len(p)

    def evaluate(self, X: Array) -> Linearization:
        v = X[self._a] - X[self._b]
        return Linearization(v, self._idx, np.broadcast_to(_PAIR_JAC, (self.size, 2, 4)))

    def project(self, v: Array) -> Array:
        return _ball(v, self.limit)


class Bounds(Constraint):
    """Waypoints at ``times`` inside the box ``[lo, hi]``: ``D = q``, ``Pi`` = clip."""

    kind = "bounds"

    def __init__(self, teams: int, horizon: int, times: range, lo: NDArray, hi: NDArray) -> None:
        self.lo, self.hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        p, t = np.meshgrid(np.arange(teams), np.asarray(times), indexing="ij")
        self._pt = (p.ravel(), t.ravel())
        i = flat_index(horizon + 1, *self._pt)
        self._idx = np.stack([i, i + 1], axis=1)
        self.size = len(i)
        self._jac = np.broadcast_to(np.eye(2), (self.size, 2, 2))

    def evaluate(self, X: Array) -> Linearization:
        return Linearization(X[self._pt], self._idx, self._jac)

    def project(self, v: Array) -> Array:
        return np.clip(v, self.lo, self.hi)


class CoObservation(Constraint):
    """``D = q_a(t) - q_b(t)`` in the ball of radius ``distance`` (eqs. 4.17-4.19)."""

    kind = "coobservation"

    def __init__(self, horizon: int, pairs: list[tuple[int, int, int]], distance: float) -> None:
        """``pairs``: ``(team_a, team_b, t)`` with 0-based team indices."""
        self.distance = float(distance)
        T1 = horizon + 1
        arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 3)
        self._a = (arr[:, 0], arr[:, 2])
        self._b = (arr[:, 1], arr[:, 2])
        ia, ib = flat_index(T1, arr[:, 0], arr[:, 2]), flat_index(T1, arr[:, 1], arr[:, 2])
        self._idx = np.stack([ia, ia + 1, ib, ib + 1], axis=1)
        self.size = len(arr)

    def evaluate(self, X: Array) -> Linearization:
        v = X[self._a] - X[self._b]
        return Linearization(v, self._idx, np.broadcast_to(_PAIR_JAC, (self.size, 2, 4)))

    def project(self, v: Array) -> Array:
        return _ball(v, self.distance)


class RegionAvoidance(Constraint):
    """Waypoints outside a convex region enlarged by ``margin`` (eqs. 3.12-3.16).

    ``D = min(n_k . q - m_k - margin, 0)`` per waypoint: zero outside, the (negative) distance
    to one of the region's half-planes inside; ``Pi = 0``. With ``margin >= v_max dt / 2`` the
    segments between waypoints stay out as well: a segment of length ``l`` crossing the region
    has an end point within ``l/2`` of it.

    Which half-plane: eq. (3.13) takes, per waypoint, the least-violated one. A path crossing the
    region then gets *torn*: the waypoints near the entry are pushed back out of the entry side
    and those near the exit out of the exit side, and the middle ones stay stuck (a local minimum
    we hit on the Sec. 3.4 experiment). We choose one half-plane per *run* of consecutive inside
    waypoints of a team, the one with the least total violation over the run, so the whole run
    leaves on the same side. Runs of two teams that must co-observe inside the region (``links``:
    ``(team_a, team_b, t)``, 0-based) are merged, so the two robots leave on the same side and
    can still meet (otherwise each is pushed out of its own nearest side while the
    co-observation pulls them together).
    """

    kind = "region"

    def __init__(
        self,
        polygon: ConvexPolygon,
        horizon: int,
        teams: int,
        times: range,
        margin: float,
        links: list[tuple[int, int, int]] = (),
    ) -> None:
        self.polygon = polygon
        self.margin = float(margin)
        T1 = horizon + 1
        p, t = np.meshgrid(np.arange(teams), np.asarray(times), indexing="ij")
        self._shape = p.shape
        pos = {int(tt): j for j, tt in enumerate(times)}
        n_t = len(pos)
        self._links = [(a * n_t + pos[tl], b * n_t + pos[tl]) for a, b, tl in links if tl in pos]
        self._pt = (p.ravel(), t.ravel())
        i = flat_index(T1, *self._pt)
        self._idx = np.stack([i, i + 1], axis=1)
        self.size = len(i)
        # Only waypoints in the bounding box of {a_k . x <= b_k + margin} can be inside. Its
        # corners are the offset edges' crossings v_k + margin (n_{k-1} + n_k) / (1 + n_{k-1} .
        # n_k) (a miter, farther out than margin at a sharp corner); inward (margin < 0) the
        # region lies in the polygon itself.
        v, n = polygon.vertices, polygon.normals
        prev = np.roll(n, 1, axis=0)
        corners = v + max(self.margin, 0.0) * (prev + n) / (1.0 + np.sum(prev * n, axis=1))[:, None]
        self._box = (corners.min(axis=0) - 1e-9, corners.max(axis=0) + 1e-9)

    def evaluate(self, X: Array) -> Linearization:
        q = X[self._pt]
        near = np.flatnonzero(np.all((q >= self._box[0]) & (q <= self._box[1]), axis=1))
        dist_near = q[near] @ self.polygon.normals.T - self.polygon.offsets - self.margin
        held = dist_near.max(axis=1, initial=-np.inf) < 0
        rows, dist_in = near[held], dist_near[held]  # the inside waypoints, ascending
        inside = np.zeros(len(q), dtype=bool)
        inside[rows] = True
        # label runs of consecutive inside waypoints per team (items are team-major)
        ins = inside.reshape(self._shape)
        starts = ins & ~np.pad(ins, ((0, 0), (1, 0)))[:, :-1]
        run = (np.cumsum(starts.ravel()) - 1) * inside
        n_runs = int(starts.sum())
        if self._links:
            run = self._merge(run, inside, n_runs)
        total = np.zeros((max(n_runs, 1), len(self.polygon.offsets)))
        np.add.at(total, run[rows], dist_in)
        k = np.argmax(total, axis=1)[run[rows]]  # each run's half-plane, for its waypoints
        val = np.zeros((len(q), 1))
        val[rows, 0] = dist_in[np.arange(len(rows)), k]
        jac = np.zeros((len(q), 1, 2))
        jac[rows, 0] = self.polygon.normals[k]
        return Linearization(val, self._idx, jac)

    def _merge(self, run: Index, inside: NDArray[np.bool_], n_runs: int) -> Index:
        """Relabel runs joined by co-observation links (union-find on run labels)."""
        parent = list(range(n_runs))

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for i, j in self._links:
            if inside[i] and inside[j]:
                parent[root(int(run[i]))] = root(int(run[j]))
        return np.where(inside, np.array([root(i) for i in range(n_runs)] or [0])[run], 0)

    def project(self, v: Array) -> Array:
        return np.zeros_like(v)


class WaypointWindow(Constraint):
    """A team passes within ``radius`` of ``point`` during ``[t1, t2]`` (eqs. 3.17-3.19).

    ``D`` is the distance from the point to the nearest trajectory segment of the window, so
    the visit may happen en route between waypoints; ``Pi(z) = min(z, radius)``. One item per
    waypoint; the Jacobian is that of the nearest segment (envelope theorem).
    """

    kind = "waypoint"

    def __init__(
        self, horizon: int, items: list[tuple[int, tuple[float, float], int, int, float]]
    ) -> None:
        """``items``: ``(team, point, t1, t2, radius)`` with a 0-based team index."""
        self._T1 = horizon + 1
        self._items = items
        self.size = len(items)

    def evaluate(self, X: Array) -> Linearization:
        vals = np.zeros((self.size, 1))
        idx = np.zeros((self.size, 4), dtype=np.int64)
        jac = np.zeros((self.size, 1, 4))
        for i, (team, point, t1, t2, _) in enumerate(self._items):
            p = np.asarray(point, dtype=np.float64)
            ts = np.arange(t1, max(t2, t1 + 1))
            tn = np.minimum(ts + 1, t2)
            a, b = X[team, ts], X[team, tn]
            e = b - a
            ee = np.einsum("ij,ij->i", e, e)
            lam = np.clip(np.einsum("ij,ij->i", p - a, e) / np.where(ee > 0, ee, 1.0), 0, 1)
            c = a + lam[:, None] * e
            d = np.linalg.norm(c - p, axis=1)
            j = int(np.argmin(d))
            vals[i, 0] = d[j]
            u = (c[j] - p) / d[j] if d[j] > 0 else np.zeros(2)
            ia, ib = flat_index(self._T1, team, ts[j]), flat_index(self._T1, team, tn[j])
            idx[i] = [ia, ia + 1, ib, ib + 1]
            jac[i, 0] = np.concatenate([(1 - lam[j]) * u, lam[j] * u])
        return Linearization(vals, idx, jac)

    def project(self, v: Array) -> Array:
        r = np.array([it[4] for it in self._items])[:, None]
        return np.minimum(v, r)


@dataclass(frozen=True)
class Focus:
    """A verification disk centre: a trajectory point ``(team, t)`` or a fixed ``point``."""

    team: int = -1
    t: int = 0
    point: tuple[float, float] = (0.0, 0.0)


class Reachability(Constraint):
    """Window ellipses disjoint from a convex forbidden region (Sec. 4.4.7, eq. 4.69).

    Item ``w``: foci ``f1, f2`` (trajectory points or fixed centres), semi-major axis
    ``a_w``; ``D`` = :func:`~secenv.geometry.projection.polygon_ellipse`, ``Pi = 0``.
    """

    kind = "reachability"

    def __init__(
        self, polygon: ConvexPolygon, horizon: int, windows: list[tuple[Focus, Focus, float]]
    ) -> None:
        self.polygon = polygon
        T1 = horizon + 1
        self.size = len(windows)
        self._a = np.array([w[2] for w in windows], dtype=np.float64)
        idx = np.zeros((self.size, 4), dtype=np.int64)
        self._mask = np.zeros((self.size, 4))
        self._fixed = np.zeros((self.size, 2, 2))
        for i, (f1, f2, _) in enumerate(windows):
            for j, f in enumerate((f1, f2)):
                if f.team >= 0:
                    k = flat_index(T1, f.team, f.t)
                    idx[i, 2 * j : 2 * j + 2] = [k, k + 1]
                    self._mask[i, 2 * j : 2 * j + 2] = 1.0
                else:
                    self._fixed[i, j] = f.point
        self._idx = idx

    def foci(self, X: Array) -> tuple[Array, Array]:
        flat = X.ravel()
        live = flat[self._idx].reshape(self.size, 2, 2)
        m = self._mask.reshape(self.size, 2, 2)
        f = np.where(m > 0, live, self._fixed)
        return f[:, 0], f[:, 1]

    def evaluate(self, X: Array) -> Linearization:
        f1, f2 = self.foci(X)
        val, jac = polygon_ellipse(self.polygon.vertices, f1, f2, self._a)
        return Linearization(val, self._idx, jac * self._mask[:, None, :])

    def project(self, v: Array) -> Array:
        return np.zeros_like(v)
