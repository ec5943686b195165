"""The CBF filters and their 2-D QP, compiled once by numba, robot by robot, for every batch size.

:func:`certify_plan` is the rejoin-the-plan filter of :mod:`secenv.control.cbf` (the env's):
per robot the anchor choice (its deadline point in sight and within budget, else the valid
planned point in sight of largest slack), stage 0 (the (D) disk around the anchor, the (O)
lines of the obstacles within a step and the walls within a step, accepted only when the anchor
stays in sight from the next position), stage 1 (the (O) lines built around the segment to the
anchor, whose polytope keeps both the step and the next sight line clear; the straight step to
the anchor when the closed form misses by rounding) and the fallback for a robot outside
``W_t``. With no obstacle within a step and the deadline point in sight (the common case), stage
0 is the closed-form two-disk :func:`lens` and one sight-line test, on a fast path that gives
the same command bit for bit; with no obstacle box within a step of the segment to the deadline
point, not even the sight-line tests (the Euclidean filter's cost). The polygons are read by
index (``edges[k, j, .]``), never as views ``edges[k]`` passed to a compiled call: each such
view costs reference counting per robot and polygon (it about doubled the per-robot cost).

:func:`certify` is the Euclidean filter (a given target disk: the attackers' filters, and the
``"euclidean"`` research switch): the (D) disk around the target, the (O) lines, the
closed-form projection and its stages and fallback. Its vectorized numpy reference is
``tests/reference/cbf.py`` (with the same QPs through cvxpy beside it; what the kernel
replaced: ``docs/results/kernels.md``).

One loop serves a single env's robots and a batch of 3,072 (numba removes numpy's per-call
overhead on the few and its temporaries on the many).

Shapes (:func:`certify`): ``pos``, ``u_nom``, ``target`` ``(R, 2)``; ``budget`` ``(R,)``;
``active`` ``(R,)`` bool; (:func:`certify_plan`): ``(B, N, ...)`` with the plan's tables.
Obstacles as the edge table of :mod:`secenv.geometry.kernels`. Disks are rows ``(cx, cy, r)``
and lines rows ``(ax, ay, b)`` meaning ``ax ux + ay uy <= b``.
"""

from __future__ import annotations

import math

import numpy as np

from secenv.geometry.kernels import jit

#: Feasibility slack of a candidate command (in the units of ``u``): a candidate within it of
#: every constraint counts as feasible (:func:`secenv.control.qp2d.project` and the filter).
FEAS_TOL = 1e-9

#: ``(ax, ay, b)``: a line no command with ``|u| <= 1`` can violate (an obstacle out of reach)
FREE_LINE = (1.0, 0.0, 10.0)


@jit
def _entry_k(edges, counts, k, x0, y0, x1, y1):  # pragma: no cover - compiled
    """:func:`secenv.geometry.kernels.entry` (``tol = 0``) of polygon ``k`` by index: a view
    ``edges[k]`` passed to a compiled call costs reference counting, per robot and polygon."""
    lo, hi = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for j in range(counts[k]):
        nx, ny = edges[k, j, 0], edges[k, j, 1]
        num = edges[k, j, 2] - (nx * x0 + ny * y0)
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
def _within_k(edges, counts, k, x, y, reach):  # pragma: no cover - compiled
    """:func:`secenv.geometry.kernels.within` of polygon ``k`` by index."""
    for j in range(counts[k]):
        if edges[k, j, 0] * x + edges[k, j, 1] * y - edges[k, j, 2] > reach:
            return False
    return True


@jit
def _closest_k(edges, counts, k, x, y):  # pragma: no cover - compiled
    """:func:`secenv.geometry.kernels.closest` of polygon ``k`` by index."""
    inside = True
    best, bx, by = math.inf, x, y
    for j in range(counts[k]):
        if edges[k, j, 0] * x + edges[k, j, 1] * y - edges[k, j, 2] > 0.0:
            inside = False
        sx, sy, ex, ey = edges[k, j, 3], edges[k, j, 4], edges[k, j, 5], edges[k, j, 6]
        s = ((x - sx) * ex + (y - sy) * ey) / edges[k, j, 7]
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        qx, qy = sx + s * ex, sy + s * ey
        d2 = (x - qx) * (x - qx) + (y - qy) * (y - qy)
        if d2 < best:
            best, bx, by = d2, qx, qy
    if inside:
        return x, y
    return bx, by


@jit
def obstacle_line(edges, counts, k, x, y, ux, uy, step, gamma):  # pragma: no cover - compiled
    """(O) for one robot and obstacle ``k`` (see :mod:`secenv.control.cbf`): the supporting
    line that separates the obstacle from the step ``x -> x + step u`` when that step is clear,
    else the one at the obstacle point nearest ``x``; as ``(ax, ay, b)``."""
    n = counts[k]
    x1, y1 = x + step * ux, y + step * uy
    hit = not math.isnan(_entry_k(edges, counts, k, x, y, x1, y1))
    c0x, c0y = _closest_k(edges, counts, k, x, y)
    if hit:
        px, py, rx, ry = c0x, c0y, x - c0x, y - c0y
    else:  # closest pair: an end point against the polygon, or a vertex against the segment
        dx, dy = x1 - x, y1 - y
        dd = max(dx * dx + dy * dy, 1e-300)
        dv, qvx, qvy, vx, vy = math.inf, x, y, x, y
        for j in range(n):
            sx, sy = edges[k, j, 3], edges[k, j, 4]
            s = min(max(((sx - x) * dx + (sy - y) * dy) / dd, 0.0), 1.0)
            qx, qy = x + s * dx, y + s * dy
            g2 = (qx - sx) ** 2 + (qy - sy) ** 2
            if g2 < dv:
                dv, qvx, qvy, vx, vy = g2, qx, qy, sx, sy
        c1x, c1y = _closest_k(edges, counts, k, x1, y1)
        d0 = (x - c0x) ** 2 + (y - c0y) ** 2
        d1 = (x1 - c1x) ** 2 + (y1 - c1y) ** 2
        if d0 <= min(d1, dv):
            qx, qy, px, py = x, y, c0x, c0y
        elif d1 <= dv:
            qx, qy, px, py = x1, y1, c1x, c1y
        else:
            qx, qy, px, py = qvx, qvy, vx, vy
        rx, ry = qx - px, qy - py
    gap = math.sqrt(rx * rx + ry * ry)
    if gap > 1e-12:
        nx, ny = rx / gap, ry / gap
    else:  # touching: the normal of the (first) edge whose line the robot is on
        best, jb = -math.inf, 0
        for j in range(n):
            v = edges[k, j, 0] * x + edges[k, j, 1] * y - edges[k, j, 2]
            if v > best:
                best, jb = v, j
        nx, ny = edges[k, jb, 0], edges[k, jb, 1]
    now = nx * (x - px) + ny * (y - py)
    rhs = (1.0 - gamma) * now
    if not hit:
        rhs = min(rhs, nx * (x1 - px) + ny * (y1 - py))
    return -nx, -ny, (now - rhs) / step


@jit
def _feasible(x, y, disks, nd, lines, nk):  # pragma: no cover - compiled
    if not (math.isfinite(x) and math.isfinite(y)):
        return False
    for i in range(nd):
        gx, gy = x - disks[i, 0], y - disks[i, 1]
        if gx * gx + gy * gy > (disks[i, 2] + FEAS_TOL) ** 2:
            return False
    for j in range(nk):
        if x * lines[j, 0] + y * lines[j, 1] > lines[j, 2] + FEAS_TOL:
            return False
    return True


@jit
def _keep(x, y, ux, uy, disks, nd, lines, nk, best, bx, by):  # pragma: no cover - compiled
    """The better of the incumbent ``(best, bx, by)`` and the candidate ``(x, y)`` (the
    incumbent on ties, so the first candidate in order wins)."""
    if _feasible(x, y, disks, nd, lines, nk):
        cost = (x - ux) ** 2 + (y - uy) ** 2
        if cost < best:
            return cost, x, y
    return best, bx, by


@jit
def project(ux, uy, disks, nd, lines, nk):  # pragma: no cover - compiled
    """Closest point to ``(ux, uy)`` in the first ``nd`` disks and ``nk`` half-planes:
    ``(x, y, feasible)``; ``(ux, uy, False)`` when the set is empty.

    Active-set enumeration in closed form (2-D: at most two constraints are active at the
    optimum): ``u0``, its projection on each constraint, then the pairwise boundary points
    (circle-circle, circle-line, line-line); the closest feasible candidate is the
    projection (it is unique). Candidates are taken in that order, the first on ties.
    """
    best, bx, by = _keep(ux, uy, ux, uy, disks, nd, lines, nk, math.inf, ux, uy)
    for i in range(nd):  # projections onto the disks
        cx, cy, r = disks[i, 0], disks[i, 1], disks[i, 2]
        rx, ry = ux - cx, uy - cy
        d = math.sqrt(rx * rx + ry * ry)
        x, y = (cx + r / d * rx, cy + r / d * ry) if d > 0 else (cx + r, cy)
        best, bx, by = _keep(x, y, ux, uy, disks, nd, lines, nk, best, bx, by)
    for j in range(nk):  # projections onto the lines
        ax, ay = lines[j, 0], lines[j, 1]
        viol = max(ax * ux + ay * uy - lines[j, 2], 0.0)
        best, bx, by = _keep(
            ux - viol * ax, uy - viol * ay, ux, uy, disks, nd, lines, nk, best, bx, by
        )
    for sign in (-1.0, 1.0):  # circle-circle corners: every pair's first point, then second
        for i in range(nd):
            for j in range(i + 1, nd):
                x1, y1, r1 = disks[i, 0], disks[i, 1], disks[i, 2]
                dx, dy = disks[j, 0] - x1, disks[j, 1] - y1
                d = math.sqrt(dx * dx + dy * dy)
                if d == 0:
                    continue
                a = (r1 * r1 - disks[j, 2] ** 2 + d * d) / (2 * d)
                h2 = r1 * r1 - a * a
                if h2 < -FEAS_TOL:
                    continue
                h = sign * math.sqrt(max(h2, 0.0))
                ex, ey = dx / d, dy / d
                mx, my = x1 + a * ex, y1 + a * ey
                best, bx, by = _keep(
                    mx + h * ey, my - h * ex, ux, uy, disks, nd, lines, nk, best, bx, by
                )
    for sign in (-1.0, 1.0):  # circle-line corners
        for i in range(nd):
            cx, cy, r = disks[i, 0], disks[i, 1], disks[i, 2]
            for j in range(nk):
                ax, ay = lines[j, 0], lines[j, 1]
                off = lines[j, 2] - (ax * cx + ay * cy)
                fx, fy = cx + off * ax, cy + off * ay
                h2 = r * r - off * off
                if h2 < -FEAS_TOL:
                    continue
                h = sign * math.sqrt(max(h2, 0.0))
                best, bx, by = _keep(
                    fx + h * ay, fy - h * ax, ux, uy, disks, nd, lines, nk, best, bx, by
                )
    for i in range(nk):  # line-line corners
        for j in range(i + 1, nk):
            ax1, ay1, b1 = lines[i, 0], lines[i, 1], lines[i, 2]
            ax2, ay2, b2 = lines[j, 0], lines[j, 1], lines[j, 2]
            det = ax1 * ay2 - ay1 * ax2
            if det != 0:
                x, y = (b1 * ay2 - b2 * ay1) / det, (ax1 * b2 - ax2 * b1) / det
                best, bx, by = _keep(x, y, ux, uy, disks, nd, lines, nk, best, bx, by)
    return bx, by, best < math.inf


@jit
def project_rows(u0, centres, radii, a, b):  # pragma: no cover - compiled
    """:func:`project` for ``n`` rows: ``u0 (n, 2)``, ``centres (n, D, 2)``, ``radii (n, D)``,
    ``a (n, K, 2)``, ``b (n, K)``; returns ``(u (n, 2), feasible (n,))``."""
    n, nd, nk = u0.shape[0], centres.shape[1], a.shape[1]
    disks, lines = np.empty((nd, 3)), np.empty((nk, 3))
    out, ok = np.empty((n, 2)), np.empty(n, dtype=np.bool_)
    for r in range(n):
        for i in range(nd):
            disks[i, 0], disks[i, 1], disks[i, 2] = centres[r, i, 0], centres[r, i, 1], radii[r, i]
        for j in range(nk):
            lines[j, 0], lines[j, 1], lines[j, 2] = a[r, j, 0], a[r, j, 1], b[r, j]
        out[r, 0], out[r, 1], ok[r] = project(u0[r, 0], u0[r, 1], disks, nd, lines, nk)
    return out, ok


@jit
def lens(ux, uy, cx, cy, r):  # pragma: no cover - compiled
    """Closest point to ``u`` (inside the unit disk) in the unit disk intersected with the
    disk ``(c, r)``: ``u`` if it lies in the second disk; else its projection on that disk if
    this lies in the unit disk; else the nearer corner of the lens. ``(ux, uy, False)`` when
    the lens is empty. Equals :func:`project` with those two disks (tested)."""
    rx, ry = ux - cx, uy - cy
    d = math.sqrt(rx * rx + ry * ry)
    if d <= r + FEAS_TOL:
        return ux, uy, True
    scale = r / d
    px, py = cx + scale * rx, cy + scale * ry
    if px * px + py * py <= (1.0 + FEAS_TOL) ** 2:
        return px, py, True
    dc = math.sqrt(cx * cx + cy * cy)
    if not (dc > 0 and dc <= 1.0 + r + FEAS_TOL):
        return ux, uy, False
    along = (1.0 - r * r + dc * dc) / (2.0 * dc)
    half = math.sqrt(max(1.0 - along * along, 0.0))
    ex, ey = cx / dc, cy / dc
    mx, my = along * ex, along * ey
    side = half if (ux - mx) * -ey + (uy - my) * ex >= 0 else -half
    return mx - side * ey, my + side * ex, True


@jit
def _lines_for(edges, counts, near, x, y, ux, uy, step, gamma, out):  # pragma: no cover
    """(O) of every obstacle for one robot into ``out`` (``FREE_LINE`` for those out of reach)."""
    for k in range(edges.shape[0]):
        if near[k]:
            out[k, 0], out[k, 1], out[k, 2] = obstacle_line(
                edges, counts, k, x, y, ux, uy, step, gamma
            )
        else:
            out[k, 0], out[k, 1], out[k, 2] = FREE_LINE


@jit
def certify(pos, u_nom, target, budget, active, step, edges, counts, gamma):  # pragma: no cover
    """The filter for ``R`` robots. Returns ``(u (R, 2), infeasible, stage, intervened, h)``:
    the command, whether the QP was infeasible (the fallback was used), the stage (0: (O) lines
    around the nominal step, 1: around the direct drive, 2: fallback), whether the command
    changed, and the deadline barrier ``h`` before the step (``inf`` without a deadline)."""
    n_rob, n_obs = pos.shape[0], edges.shape[0]
    u = np.empty((n_rob, 2))
    infeasible = np.zeros(n_rob, dtype=np.bool_)
    stage = np.zeros(n_rob, dtype=np.int8)
    intervened = np.zeros(n_rob, dtype=np.bool_)
    h = np.empty(n_rob)
    disks, lines, near = np.empty((2, 3)), np.empty((n_obs, 3)), np.empty(n_obs, dtype=np.bool_)
    for i in range(n_rob):
        x, y = pos[i, 0], pos[i, 1]
        norm = math.sqrt(u_nom[i, 0] ** 2 + u_nom[i, 1] ** 2)
        s = 1.0 / norm if norm > 1.0 else 1.0
        ux, uy = u_nom[i, 0] * s, u_nom[i, 1] * s
        # (D) in u-space: |u - w| <= budget / step; robots without a deadline get a redundant disk
        wx, wy = (target[i, 0] - x) / step, (target[i, 1] - y) / step
        on = active[i]
        cx, cy = (wx, wy) if on else (0.0, 0.0)
        r = max(budget[i], 0.0) / step if on else 2.0
        lx, ly, ok = lens(ux, uy, cx, cy, r)
        lens_ok = ok
        any_near = False
        for k in range(n_obs):
            near[k] = _within_k(edges, counts, k, x, y, step + 1e-9)
            any_near = any_near or near[k]
        st = 0
        if any_near:
            disks[0, 0], disks[0, 1], disks[0, 2] = 0.0, 0.0, 1.0
            disks[1, 0], disks[1, 1], disks[1, 2] = cx, cy, r
            _lines_for(edges, counts, near, x, y, ux, uy, step, gamma, lines)
            if ok:
                for k in range(n_obs):
                    if lx * lines[k, 0] + ly * lines[k, 1] > lines[k, 2] + FEAS_TOL:
                        lx, ly, ok = project(ux, uy, disks, 2, lines, n_obs)
                        break
            if not ok:  # lines around the direct drive, then the fallback without (D)
                s = 1.0 / max(math.sqrt(wx * wx + wy * wy), 1.0)
                _lines_for(edges, counts, near, x, y, wx * s, wy * s, step, gamma, lines)
                ok2 = False
                if lens_ok:
                    lx, ly, ok2 = project(ux, uy, disks, 2, lines, n_obs)
                if not ok2:
                    lx, ly, _ = project(wx, wy, disks, 1, lines, n_obs)
                st = 1 if ok2 else 2
                ok = ok2
        elif not ok:  # fallback: as close to the deadline target as the speed limit allows
            s = 1.0 / max(math.sqrt(wx * wx + wy * wy), 1.0)
            lx, ly, st = wx * s, wy * s, 2
        u[i, 0], u[i, 1] = lx, ly
        infeasible[i] = not ok
        stage[i] = st
        intervened[i] = (lx - ux) ** 2 + (ly - uy) ** 2 > 1e-18
        gx, gy = x - target[i, 0], y - target[i, 1]
        h[i] = budget[i] + step - math.sqrt(gx * gx + gy * gy) if on else math.inf
    return u, infeasible, stage, intervened, h


# --- the rejoin-the-plan deadline barrier ------------------------------------------------------
#: Slack (m) on an anchor's budget ``|x - a_s| <= L (s - t)`` (float error of a straight step).
ANCHOR_TOL = 1e-9


@jit
def boxes_of(edges, counts):  # pragma: no cover - compiled
    """``(P, 4)``: every polygon's bounding box ``(min x, min y, max x, max y)``."""
    out = np.empty((edges.shape[0], 4))
    for k in range(edges.shape[0]):
        out[k, 0], out[k, 1] = math.inf, math.inf
        out[k, 2], out[k, 3] = -math.inf, -math.inf
        for j in range(counts[k]):
            vx, vy = edges[k, j, 3], edges[k, j, 4]
            out[k, 0], out[k, 1] = min(out[k, 0], vx), min(out[k, 1], vy)
            out[k, 2], out[k, 3] = max(out[k, 2], vx), max(out[k, 3], vy)
    return out


@jit
def _box_meets(boxes, k, x0, y0, x1, y1, pad):  # pragma: no cover - compiled
    """Does the bounding box of the segment, grown by ``pad``, meet polygon ``k``'s box?"""
    return not (
        max(x0, x1) + pad < boxes[k, 0]
        or min(x0, x1) - pad > boxes[k, 2]
        or max(y0, y1) + pad < boxes[k, 1]
        or min(y0, y1) - pad > boxes[k, 3]
    )


@jit
def _boxes_clear(boxes, x0, y0, x1, y1, pad):  # pragma: no cover - compiled
    """Does the bounding box of the segment, grown by ``pad``, miss every polygon's box?"""
    for k in range(boxes.shape[0]):
        if _box_meets(boxes, k, x0, y0, x1, y1, pad):
            return False
    return True


@jit
def segment_clear(edges, counts, boxes, x0, y0, x1, y1):  # pragma: no cover - compiled
    """Does the closed segment miss every (closed) polygon? Bounding boxes first."""
    for k in range(edges.shape[0]):
        if _box_meets(boxes, k, x0, y0, x1, y1, 0.0):
            if not math.isnan(_entry_k(edges, counts, k, x0, y0, x1, y1)):
                return False
    return True


@jit
def _bounds_lines(bounds, x, y, step, lines, at):  # pragma: no cover - compiled
    """The workspace walls within a step of ``(x, y)`` as lines ``x + step u`` inside the box,
    appended from row ``at``; returns the new row count."""
    for d in range(2):
        p = x if d == 0 else y
        if bounds[1, d] - p <= step:
            lines[at, 0], lines[at, 1] = (1.0, 0.0) if d == 0 else (0.0, 1.0)
            lines[at, 2] = (bounds[1, d] - p) / step
            at += 1
        if p - bounds[0, d] <= step:
            lines[at, 0], lines[at, 1] = (-1.0, 0.0) if d == 0 else (0.0, -1.0)
            lines[at, 2] = (p - bounds[0, d]) / step
            at += 1
    return at


@jit
def _near_lines(edges, counts, near, x, y, ux, uy, step, gamma, out):  # pragma: no cover
    """(O) of the obstacles flagged ``near`` around the step ``x -> x + step u``, packed from
    row 0; returns the row count."""
    m = 0
    for k in range(edges.shape[0]):
        if near[k]:
            out[m, 0], out[m, 1], out[m, 2] = obstacle_line(
                edges, counts, k, x, y, ux, uy, step, gamma
            )
            m += 1
    return m


@jit
def _violates(x, y, lines, nk):  # pragma: no cover - compiled
    for k in range(nk):
        if x * lines[k, 0] + y * lines[k, 1] > lines[k, 2] + FEAS_TOL:
            return True
    return False


@jit
def _anchor(x, y, t, tm, ref, lb, i, step, edges, counts, boxes):  # pragma: no cover - compiled
    """The anchor ``s*`` of one robot at step ``t`` with deadline ``tm`` (see
    :mod:`secenv.control.cbf`): ``tm`` itself when its planned point is in sight and within
    ``step (tm - t)``, else the valid anchor ``s`` in ``(t, tm]`` (plan clear from ``s`` to
    ``tm``: ``lb[i, tm - 1] < s``) of largest slack ``step (s - t) - |x - a_s|`` whose segment
    from ``x`` is clear; ``(s*, slack)``, ``s* = -1`` when there is none (``x`` not in W_t).
    ``ref``, ``lb``: every robot's tables, ``i`` this robot (indices, not views)."""
    gx, gy = ref[i, tm, 0] - x, ref[i, tm, 1] - y
    slack = step * (tm - t) - math.sqrt(gx * gx + gy * gy)
    if slack >= -ANCHOR_TOL and segment_clear(
        edges, counts, boxes, x, y, ref[i, tm, 0], ref[i, tm, 1]
    ):
        return tm, slack
    best, sb = -math.inf, -1
    first = max(t + 1, lb[i, tm - 1] + 1)
    for s in range(tm - 1, first - 1, -1):  # later anchors first on ties
        gx, gy = ref[i, s, 0] - x, ref[i, s, 1] - y
        sl = step * (s - t) - math.sqrt(gx * gx + gy * gy)
        if sl >= -ANCHOR_TOL and sl > best:
            if segment_clear(edges, counts, boxes, x, y, ref[i, s, 0], ref[i, s, 1]):
                best, sb = sl, s
    return sb, best


@jit
def certify_plan(
    pos,
    u_nom,
    t,
    regroup_at,
    next_event,
    ref,
    last_blocked,
    step,
    edges,
    counts,
    boxes,
    bounds,
    gamma,
):  # pragma: no cover - compiled
    """The rejoin-the-plan filter of :mod:`secenv.control.cbf` for ``B x N`` robots.

    ``pos``, ``u_nom`` ``(B, N, 2)``; ``t`` ``(B,)``; ``regroup_at`` ``(B, N)`` (``>= 0``: a
    deviation's regroup step, the deadline); ``next_event`` ``(T+1, N)`` (-1: none);
    ``ref`` ``(N, T+1, 2)`` the planned positions (the anchors); ``last_blocked`` ``(N, T+1)``;
    ``boxes`` the obstacles' bounding boxes (:func:`boxes_of`); ``bounds`` the workspace.
    Returns ``(u, infeasible, stage, intervened, h)``, each ``(B, N, ...)``; ``h`` is the chosen
    anchor's slack before the step (the Euclidean barrier to ``x_ref(t_m)`` without one,
    ``inf`` without a deadline)."""
    nb, nr, n_obs = pos.shape[0], pos.shape[1], edges.shape[0]
    u = np.empty((nb, nr, 2))
    infeasible = np.zeros((nb, nr), dtype=np.bool_)
    stage = np.zeros((nb, nr), dtype=np.int8)
    intervened = np.zeros((nb, nr), dtype=np.bool_)
    h = np.empty((nb, nr))
    disks, lines = np.empty((2, 3)), np.empty((n_obs + 4, 3))
    near = np.empty(n_obs, dtype=np.bool_)
    lo0, lo1, hi0, hi1 = bounds[0, 0], bounds[0, 1], bounds[1, 0], bounds[1, 1]
    reach = step * (1.0 + 1e-6)  # bounds |x' - x| for every command |u| <= 1 + FEAS_TOL
    for b in range(nb):
        tb = t[b]
        for i in range(nr):
            x, y = pos[b, i, 0], pos[b, i, 1]
            norm = math.sqrt(u_nom[b, i, 0] ** 2 + u_nom[b, i, 1] ** 2)
            sc = 1.0 / norm if norm > 1.0 else 1.0
            ux, uy = u_nom[b, i, 0] * sc, u_nom[b, i, 1] * sc
            tm = regroup_at[b, i] if regroup_at[b, i] >= 0 else next_event[tb, i]
            on = tm > tb
            any_near = False
            for k in range(n_obs):
                near[k] = _within_k(edges, counts, k, x, y, step + 1e-9)
                any_near = any_near or near[k]
            walls = x - lo0 <= step or hi0 - x <= step or y - lo1 <= step or hi1 - y <= step
            if on and not any_near:
                # The fast path, exactly stage 0 below when it has no (O) line: the deadline
                # point a = x_ref(t_m) is the anchor (within budget, in sight), the lens point
                # x' clears the walls and keeps a in sight. ``far``: the box of [x, a] grown by
                # a step meets no obstacle's box, so both sight lines are clear untested (any
                # x' within a step of x has seg(x', a) inside that grown box).
                ax, ay = ref[i, tm, 0], ref[i, tm, 1]
                gx, gy = ax - x, ay - y
                slack = step * (tm - tb) - math.sqrt(gx * gx + gy * gy)
                fast = slack >= -ANCHOR_TOL
                far = fast and _boxes_clear(boxes, x, y, ax, ay, reach)
                if fast and not far:
                    fast = segment_clear(edges, counts, boxes, x, y, ax, ay)
                if fast:
                    r = float(max(tm - tb - 1, 0))
                    lx, ly, fast = lens(ux, uy, gx / step, gy / step, r)
                if fast and walls:
                    m = _bounds_lines(bounds, x, y, step, lines, 0)
                    fast = not _violates(lx, ly, lines, m)
                if fast and not far:
                    nx_, ny_ = x + step * lx, y + step * ly
                    fast = segment_clear(edges, counts, boxes, nx_, ny_, ax, ay)
                if fast:  # stage 0, feasible (the zeros)
                    u[b, i, 0], u[b, i, 1] = lx, ly
                    intervened[b, i] = (lx - ux) ** 2 + (ly - uy) ** 2 > 1e-18
                    h[b, i] = slack
                    continue
            s_star, slack = -1, math.inf
            if on:
                s_star, slack = _anchor(
                    x, y, tb, tm, ref, last_blocked, i, step, edges, counts, boxes
                )
            st = 0
            ok = True
            if on and s_star >= 0:  # x in W_t: keep it in W_{t+1}
                ax, ay = ref[i, s_star, 0], ref[i, s_star, 1]
                wx, wy = (ax - x) / step, (ay - y) / step
                r = float(max(s_star - tb - 1, 0))
                lx, ly, ok = lens(ux, uy, wx, wy, r)
                if any_near or walls:  # stage 0 with today's (O) lines (and the walls)
                    disks[0, 0], disks[0, 1], disks[0, 2] = 0.0, 0.0, 1.0
                    disks[1, 0], disks[1, 1], disks[1, 2] = wx, wy, r
                    m = _near_lines(edges, counts, near, x, y, ux, uy, step, gamma, lines)
                    m = _bounds_lines(bounds, x, y, step, lines, m)
                    if ok and _violates(lx, ly, lines, m):
                        lx, ly, ok = project(ux, uy, disks, 2, lines, m)
                if ok and n_obs:  # accept only with the anchor in sight from x'
                    nx_, ny_ = x + step * lx, y + step * ly
                    ok = segment_clear(edges, counts, boxes, nx_, ny_, ax, ay)
                    if ok and any_near:
                        ok = segment_clear(edges, counts, boxes, x, y, nx_, ny_)
                if not ok:  # stage 1: lines separating each obstacle from [x, a*]
                    st = 1
                    disks[0, 0], disks[0, 1], disks[0, 2] = 0.0, 0.0, 1.0
                    disks[1, 0], disks[1, 1], disks[1, 2] = wx, wy, r
                    for k in range(n_obs):
                        near[k] = _box_meets(boxes, k, x, y, ax, ay, step + 1e-9)
                    m = _near_lines(edges, counts, near, x, y, wx, wy, step, gamma, lines)
                    m = _bounds_lines(bounds, x, y, step, lines, m)
                    lx, ly, ok = project(ux, uy, disks, 2, lines, m)
                    if ok:
                        nx_, ny_ = x + step * lx, y + step * ly
                        ok = segment_clear(
                            edges, counts, boxes, nx_, ny_, ax, ay
                        ) and segment_clear(edges, counts, boxes, x, y, nx_, ny_)
                    if not ok:  # the straight step toward a* (the induction's witness)
                        d = math.sqrt(wx * wx + wy * wy)
                        sc = 1.0 / d if d > 1.0 else 1.0
                        lx, ly, ok = wx * sc, wy * sc, True
            else:  # no deadline, or x outside W_t (the fallback aims at x_ref(t_m))
                wx, wy = (ref[i, max(tm, 0), 0] - x) / step, (ref[i, max(tm, 0), 1] - y) / step
                if on:
                    d = math.sqrt(wx * wx + wy * wy)
                    sc = 1.0 / d if d > 1.0 else 1.0
                    lx, ly, st, ok = wx * sc, wy * sc, 2, False
                else:
                    lx, ly = ux, uy
                if any_near or walls:  # (O) lines around this command, and the walls
                    disks[0, 0], disks[0, 1], disks[0, 2] = 0.0, 0.0, 1.0
                    m = _near_lines(edges, counts, near, x, y, lx, ly, step, gamma, lines)
                    m = _bounds_lines(bounds, x, y, step, lines, m)
                    if _violates(lx, ly, lines, m):
                        px, py = (wx, wy) if on else (ux, uy)
                        lx, ly, _ = project(px, py, disks, 1, lines, m)
            u[b, i, 0], u[b, i, 1] = lx, ly
            infeasible[b, i] = not ok
            stage[b, i] = st
            intervened[b, i] = (lx - ux) ** 2 + (ly - uy) ** 2 > 1e-18
            if not on:
                h[b, i] = math.inf
            elif s_star >= 0:
                h[b, i] = slack
            else:
                gx, gy = x - ref[i, tm, 0], y - ref[i, tm, 1]
                h[b, i] = step * (tm - tb) - math.sqrt(gx * gx + gy * gy)
    return u, infeasible, stage, intervened, h
