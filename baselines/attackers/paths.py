"""Shortest paths around convex obstacles (visibility graph) and their per-step realization.

The oracle attacker uses these to detour around obstacles that block the audit's straight-line
attack (:class:`baselines.attackers.OracleAttacker`).

- :class:`VisibilityGraph`: the obstacles are inflated by ``inflate`` metres (every edge pushed
  out by that much, so the inflated polygon contains all points within ``inflate`` of the real
  one); the nodes are the inflated corners inside the workspace; two points see each other when
  the segment between them does not enter the interior of an inflated obstacle. A shortest path
  in the plane around convex obstacles bends only at their corners, so Dijkstra on this graph
  (``scipy.sparse.csgraph``) gives the shortest path around the inflated obstacles, which keeps
  ``inflate`` metres from the real ones. An end point closer than ``inflate`` to an obstacle is
  joined to the graph by segments tested against that obstacle's real outline.
- :meth:`VisibilityGraph.per_step`: a polyline as positions at consecutive steps, each step a
  straight move of at most ``step`` metres that does not touch a real obstacle (a step may cut
  a corner of the polyline only where that stays clear; otherwise it stops at the corner).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import dijkstra

from secenv.geometry.polygon import ConvexPolygon, halfspaces, segment_hits

Array = NDArray[np.float64]

#: Shrink (m) of the inflated polygons in visibility tests: segments may run along their edges.
_EDGE_TOL = 1e-9


def inflate_polygon(vertices: ArrayLike, margin: float) -> Array:
    """Vertices of a CCW convex polygon with every edge moved outward by ``margin`` metres."""
    v = np.asarray(vertices, dtype=np.float64)
    normals, _ = halfspaces(v)  # normal i belongs to edge v[i] -> v[i+1]
    prev = np.roll(normals, 1, axis=0)  # edge v[i-1] -> v[i]
    return v + margin * (prev + normals) / (1.0 + np.sum(prev * normals, axis=1))[:, None]


class VisibilityGraph:
    """Shortest obstacle-free paths in a workspace (see the module docstring)."""

    def __init__(
        self,
        obstacles: list[ConvexPolygon],
        bounds: ArrayLike | None = None,
        inflate: float = 1e-3,
    ) -> None:
        if inflate <= 0:
            raise ValueError("inflate must be > 0 (paths must keep off the obstacles)")
        self.obstacles = list(obstacles)
        self.inflated = [
            ConvexPolygon(o.name, inflate_polygon(o.vertices, inflate)) for o in self.obstacles
        ]
        self.bounds = None if bounds is None else np.asarray(bounds, dtype=np.float64)
        nodes = np.concatenate([p.vertices for p in self.inflated]) if self.obstacles else None
        nodes = np.zeros((0, 2)) if nodes is None else nodes
        # a corner out of bounds or inside another obstacle is no way round
        keep = self.in_bounds(nodes) & ~self._near(nodes).any(axis=-1)
        self.nodes = nodes[keep]
        n = len(self.nodes)
        free = np.zeros((n, len(self.obstacles)), dtype=bool)
        see = self._sees(self.nodes[:, None], self.nodes[None, :], free[:, None], free[None, :])
        #: edge lengths between mutually visible nodes (inf where blocked)
        self.weights = np.where(
            see, np.linalg.norm(self.nodes[:, None] - self.nodes[None, :], axis=-1), np.inf
        )

    # --- tests --------------------------------------------------------------------------------
    def in_bounds(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether points lie in the (closed) workspace; everywhere without bounds."""
        p = np.asarray(points, dtype=np.float64)
        if self.bounds is None:
            return np.ones(p.shape[:-1], dtype=bool)
        return np.all((p >= self.bounds[0]) & (p <= self.bounds[1]), axis=-1)

    def clear(self, start: ArrayLike, end: ArrayLike, tol: float = 1e-7) -> NDArray[np.bool_]:
        """Whether straight moves ``start -> end`` keep ``tol`` metres off every real obstacle."""
        s, e = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
        ok = np.ones(np.broadcast_shapes(s.shape, e.shape)[:-1], dtype=bool)
        for o in self.obstacles:
            ok &= ~segment_hits(o, s, e, tol=tol)[0]
        return ok

    def blocked(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Points no path can start or end at: in a real obstacle or out of bounds."""
        p = np.asarray(points, dtype=np.float64)
        inside = np.zeros(p.shape[:-1], dtype=bool)
        for o in self.obstacles:
            inside |= o.contains(p)
        return inside | ~self.in_bounds(p)

    def _near(self, points: Array) -> NDArray[np.bool_]:
        """``(..., P)``: the point lies inside obstacle ``k``'s inflation (closer than
        ``inflate`` to it, or in it)."""
        p = np.asarray(points, dtype=np.float64)
        out = [_interior(poly, p) for poly in self.inflated]
        return np.stack(out, axis=-1) if out else np.zeros((*p.shape[:-1], 0), dtype=bool)

    def _sees(
        self, a: Array, b: Array, near_a: NDArray[np.bool_], near_b: NDArray[np.bool_]
    ) -> NDArray[np.bool_]:
        """Visibility of segments ``a -> b`` (broadcast): they do not enter an inflated
        obstacle, or, where an end point lies in that inflation, the real obstacle."""
        ok = np.ones(np.broadcast_shapes(a.shape, b.shape)[:-1], dtype=bool)
        for k, poly in enumerate(self.inflated):
            hit = segment_hits(poly, a, b, tol=-_EDGE_TOL)[0]
            near = near_a[..., k] | near_b[..., k]
            if near.any():
                hit = np.where(near, segment_hits(self.obstacles[k], a, b)[0], hit)
            ok &= ~hit
        return ok

    # --- queries ------------------------------------------------------------------------------
    def shortest_paths(
        self, source: ArrayLike, targets: ArrayLike
    ) -> tuple[Array, list[Array | None]]:
        """Lengths ``(M,)`` and polylines (``None`` where unreachable) from ``source`` to
        each of ``targets`` ``(M, 2)``."""
        s = np.asarray(source, dtype=np.float64)
        t = np.atleast_2d(np.asarray(targets, dtype=np.float64))
        m, n = len(t), len(self.nodes)
        if self.blocked(s):
            return np.full(m, np.inf), [None] * m
        # Dijkstra from the source over the nodes; index n is the source itself
        pts = np.concatenate([self.nodes, s[None]])
        near_pts = self._near(pts)
        near_pts[:n] = False  # nodes lie on their own inflated outline, outside every other
        w = np.full((n + 1, n + 1), np.inf)
        w[:n, :n] = self.weights
        see = self._sees(s, self.nodes, near_pts[n], near_pts[:n])
        w[n, :n] = w[:n, n] = np.where(see, np.linalg.norm(self.nodes - s, axis=1), np.inf)
        # csgraph reads 0 in a dense matrix as "no edge"
        dist, pred = dijkstra(np.where(np.isfinite(w), w, 0.0), indices=n, return_predecessors=True)
        # last hop: from any node (or the source) the target sees
        see = self._sees(t[:, None], pts[None], self._near(t)[:, None], near_pts[None])
        total = np.where(see, dist + np.linalg.norm(t[:, None] - pts[None], axis=-1), np.inf)
        total[self.blocked(t)] = np.inf
        last = np.argmin(total, axis=1)
        lengths = total[np.arange(m), last]
        paths: list[Array | None] = [None] * m
        for j in np.flatnonzero(np.isfinite(lengths)):
            chain, k = [t[j]], int(last[j])
            while k != n:
                chain.append(pts[k])
                k = int(pred[k])
            chain.append(s)
            paths[j] = np.array(chain[::-1])
        return lengths, paths

    def shortest_path(self, source: ArrayLike, target: ArrayLike) -> tuple[float, Array | None]:
        """Length and polyline of the shortest path (``inf, None`` when there is none)."""
        lengths, paths = self.shortest_paths(source, np.asarray(target, dtype=np.float64)[None])
        return float(lengths[0]), paths[0]

    def per_step(self, path: ArrayLike, step: float, resolution: int = 64) -> Array:
        """Positions at consecutive steps along ``path`` (module docstring), first to last.

        Each step moves straight to the farthest point of the path (by arc length, among
        points every ``step / resolution`` metres and the corners, up to four steps of arc
        ahead, refined by bisection) that is at most ``step`` metres away and reachable
        without touching an obstacle, so a step cuts a corner where that stays clear.
        """
        p = np.asarray(path, dtype=np.float64)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0])
        p = p[keep]
        if len(p) == 1:
            return p.copy()
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        total = float(cum[-1])

        def at(s: Array) -> Array:
            return np.stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])], axis=-1)

        out = [p[0]]
        s = 0.0
        ahead = np.arange(1, 4 * resolution + 1) * (step / resolution)
        while s < total:
            here = at(np.array(s))
            cand = np.unique(np.concatenate([s + ahead, cum[cum > s]]).clip(max=total))
            cand = cand[cand > s]
            pts = at(cand)
            ok = np.linalg.norm(pts - here, axis=1) <= step
            ok &= self.clear(np.broadcast_to(here, pts.shape), pts)
            # the first candidate lies on the current segment of the (clear) path
            k = int(np.flatnonzero(ok)[-1]) if ok.any() else 0
            lo = float(cand[k])
            if k + 1 < len(cand):  # refine towards the next candidate
                hi = float(cand[k + 1])
                for _ in range(20):
                    mid = 0.5 * (lo + hi)
                    q = at(np.array(mid))
                    good = np.linalg.norm(q - here) <= step and bool(self.clear(here, q))
                    lo, hi = (mid, hi) if good else (lo, mid)
            out.append(at(np.array(lo)))
            s = lo
        return np.array(out)


def _interior(poly: ConvexPolygon, points: ArrayLike) -> NDArray[np.bool_]:
    """Whether points lie in the polygon's interior, shrunk by :data:`_EDGE_TOL`."""
    p = np.asarray(points, dtype=np.float64)
    return np.all(p @ poly.normals.T < poly.offsets - _EDGE_TOL, axis=-1)
