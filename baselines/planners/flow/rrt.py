"""RRT* from one point to many goals among convex obstacles (thesis Sec. 5.2.1, Algorithm 2).

Used for the cross-trajectory edges (Sec. 5.4.2): one tree grown from a checkpoint, with every
waypoint of the other trajectories as a goal, gives the shortest path found to each of them;
paths are travelled in either direction.

Differences from Algorithm 2, all of them standard:

- the goals start in the vertex set with infinite cost and no parent (line 2 of the algorithm);
  a goal whose straight segment from the root is free gets the root as parent at once, so in
  free space every cost is exact before the first sample;
- Nearest and the parent choice only consider vertices already in the tree (finite cost);
- rewiring a vertex propagates the change of cost to its whole subtree (Algorithm 2 leaves this
  implicit in ``Cost``);
- the near set is the ball of radius ``min(gamma sqrt(log n / n), near_max)`` (Karaman and
  Frazzoli 2011, with ``gamma`` from the free area), which keeps the tree asymptotically optimal.

Every segment of the tree is tested against every blocking polygon (obstacles, and forbidden
regions: an honest robot must not cross them either) and must stay inside the bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.errors import InputError
from secenv.geometry.polygon import ConvexPolygon

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RRTSettings:
    """Iteration budget and step sizes of :func:`rrt_star`."""

    iterations: int = 400
    eta: float = 1.0  # Steer's step (m)
    near_max: float = 2.0  # upper bound of the rewiring radius (m)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.eta <= 0 or self.near_max <= 0:
            raise InputError(f"RRTSettings need iterations >= 0, eta > 0, near_max > 0: {self}")


@dataclass(frozen=True)
class RRTResult:
    """The tree: ``nodes (V, 2)``, ``parent (V,)`` (-1: root or unreached), ``cost (V,)`` (path
    length from the root, ``inf`` when unreached); the goals are ``nodes[goal_index]``."""

    nodes: Array
    parent: NDArray[np.int64]
    cost: Array
    goal_index: NDArray[np.int64]

    @property
    def goal_cost(self) -> Array:
        return self.cost[self.goal_index]

    def path(self, goal: int) -> Array:
        """Polyline ``(k, 2)`` from the root to goal number ``goal``; raises if unreached."""
        v = int(self.goal_index[goal])
        if not np.isfinite(self.cost[v]):
            raise ValueError(f"goal {goal} was not reached")
        out = [v]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return self.nodes[out[::-1]].copy()


class Blockers:
    """All blocking polygons stacked (half-spaces padded to one count) for one-call tests.

    Same Liang-Barsky test as :func:`secenv.geometry.polygon.segment_hits` (closed polygons,
    touching counts as a hit), for every polygon at once: the RRT* inner loop calls it thousands
    of times, where one call per polygon dominated the run time.
    """

    def __init__(self, polygons: list[ConvexPolygon], bounds: ArrayLike) -> None:
        h = max((len(p.offsets) for p in polygons), default=1)
        self.normals = np.zeros((len(polygons), h, 2))
        self.offsets = np.ones((len(polygons), h))  # padding: 0 . x <= 1 always holds
        for i, poly in enumerate(polygons):
            k = len(poly.offsets)
            self.normals[i, :k] = poly.normals
            self.offsets[i, :k] = poly.offsets
        self.bounds = np.asarray(bounds, dtype=np.float64)

    def inside(self, points: Array) -> NDArray[np.bool_]:
        """Which points ``(n, 2)`` lie in a polygon or outside the bounds."""
        val = np.einsum("phk,nk->nph", self.normals, points) - self.offsets
        lo, hi = self.bounds
        out = np.any((points < lo) | (points > hi), axis=-1)
        return np.any(np.all(val <= 0.0, axis=-1), axis=-1) | out

    def free(self, a: Array, b: Array) -> NDArray[np.bool_]:
        """Which segments ``a[i] -> b[i]`` miss every polygon (endpoints within bounds)."""
        a = np.atleast_2d(a)
        b = np.atleast_2d(b)
        a, b = np.broadcast_arrays(a, b)
        lo, hi = self.bounds
        ok = np.all((a >= lo) & (a <= hi) & (b >= lo) & (b <= hi), axis=-1)
        if not len(self.normals):
            return ok
        num = self.offsets[None] - np.einsum("phk,nk->nph", self.normals, a)
        den = np.einsum("phk,nk->nph", self.normals, b - a)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = num / den
        s_lo = np.max(np.where(den < 0, ratio, 0.0), axis=-1, initial=0.0)
        s_hi = np.min(np.where(den > 0, ratio, 1.0), axis=-1, initial=1.0)
        hit = (s_lo <= s_hi) & ~np.any((den == 0) & (num < 0), axis=-1)
        return ok & ~np.any(hit, axis=-1)


def rrt_star(
    root: ArrayLike,
    goals: ArrayLike,
    blocking: list[ConvexPolygon],
    bounds: ArrayLike,
    settings: RRTSettings | None = None,
) -> RRTResult:
    """Grow an RRT* tree from ``root`` for ``settings.iterations`` samples (Algorithm 2)."""
    s = settings or RRTSettings()
    bounds = np.asarray(bounds, dtype=np.float64)
    root = np.asarray(root, dtype=np.float64)
    goals = np.atleast_2d(np.asarray(goals, dtype=np.float64))
    if root.shape != (2,) or goals.ndim != 2 or goals.shape[1] != 2:
        raise ValueError(f"root must be (2,), goals (G, 2); got {root.shape}, {goals.shape}")
    if not (np.all(np.isfinite(root)) and np.all(np.isfinite(goals))):
        raise ValueError("root and goals must be finite")
    rng = np.random.default_rng(s.seed)
    block = Blockers(blocking, bounds)
    cap = 1 + len(goals) + s.iterations
    nodes = np.empty((cap, 2))
    parent = np.full(cap, -1, dtype=np.int64)
    cost = np.full(cap, np.inf)
    children: list[list[int]] = [[] for _ in range(cap)]
    nodes[0], cost[0] = root, 0.0
    n = 1 + len(goals)
    nodes[1:n] = goals
    goal_index = np.arange(1, n, dtype=np.int64)
    direct = block.free(root, goals)
    for g in goal_index[direct]:
        parent[g], cost[g] = 0, float(np.linalg.norm(nodes[g] - root))
        children[0].append(int(g))
    lo, hi = bounds
    area = float(np.prod(hi - lo))
    gamma = 2.0 * math.sqrt(1.5) * math.sqrt(area / math.pi)

    def propagate(v: int, delta: float) -> None:
        stack = list(children[v])
        while stack:
            w = stack.pop()
            cost[w] -= delta
            stack.extend(children[w])

    samples = rng.uniform(lo, hi, size=(s.iterations, 2))
    samples = samples[~block.inside(samples)]  # Sample: i.i.d. from the free space
    for x_rand in samples:
        rel = nodes[:n] - x_rand
        d = np.einsum("ij,ij->i", rel, rel)
        d[~np.isfinite(cost[:n])] = np.inf
        i_near = int(np.argmin(d))
        x_near = nodes[i_near]
        step = x_rand - x_near
        dist = float(np.linalg.norm(step))
        x_new = x_rand if dist <= s.eta else x_near + step * (s.eta / dist)
        if not block.free(x_near, x_new)[0]:
            continue
        radius = min(gamma * math.sqrt(math.log(n + 1) / (n + 1)), s.near_max)
        rel = nodes[:n] - x_new
        dn = np.sqrt(np.einsum("ij,ij->i", rel, rel))
        near = np.flatnonzero(dn <= radius)
        near = near[block.free(nodes[near], x_new)]
        dn_near = dn[near]
        # choose the parent (lines 11-19): the cheapest tree vertex in the near set
        best, best_cost = i_near, cost[i_near] + float(np.linalg.norm(x_new - x_near))
        via = cost[near] + dn_near
        if near.size and np.min(via) < best_cost:
            k = int(np.argmin(via))
            best, best_cost = int(near[k]), float(via[k])
        v = n
        n += 1
        nodes[v], parent[v], cost[v] = x_new, best, best_cost
        children[best].append(v)
        # rewire (lines 20-27): near vertices (goals included) that get cheaper through x_new
        cheaper = near[(best_cost + dn_near < cost[near]) & (near != best)]
        for w in cheaper:
            w = int(w)
            new_cost = best_cost + float(np.linalg.norm(nodes[w] - x_new))
            old = cost[w]
            if parent[w] >= 0:
                children[int(parent[w])].remove(w)
            parent[w] = v
            children[v].append(w)
            cost[w] = new_cost
            if np.isfinite(old):  # an unreached goal has no subtree yet
                propagate(w, old - new_cost)
    return RRTResult(nodes[:n].copy(), parent[:n].copy(), cost[:n].copy(), goal_index)
