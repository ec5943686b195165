"""The CBF filter for a few robots, in plain Python floats.

A single env filters three or four robots per step. There the vectorized filter
(:func:`secenv.control.cbf.certify_commands`) is all numpy call overhead: about 0.9 ms for three
robots near an obstacle, for a few hundred flops. This module computes the same answers robot
by robot with ``math`` (about 0.1 ms for the same three), formula for formula and in the same
candidate order, so the results agree to rounding (tested against the vectorized filter, which
stays the reference, as cvxpy is its own). ``certify_commands`` uses it for batches of up to
:data:`SCALAR_ROWS` robots, and for the robots near an obstacle when there are that few.
"""

from __future__ import annotations

import math

from secenv.control.qp2d import FEAS_TOL
from secenv.geometry.polygon_set import Edges, closest, hits, within

#: Largest number of robots filtered here rather than vectorized. Measured (ad hoc, this
#: machine): 3 robots near an obstacle 100 us here against 890 us vectorized, 48 robots
#: 1.5 ms against 2.6 ms, 96 robots 3.0 ms against 2.7 ms.
SCALAR_ROWS = 48

#: ``ax ux + ay uy <= b`` that no command with ``|u| <= 1`` can violate (an obstacle out of reach)
FREE_LINE = (1.0, 0.0, 10.0)

Point = tuple[float, float]
Line = tuple[float, float, float]  # ax, ay, b: ax ux + ay uy <= b
Disk = tuple[float, float, float]  # cx, cy, r


def line(edges: Edges, x: float, y: float, ux: float, uy: float, step: float, gamma: float) -> Line:
    """The (O) line of :func:`secenv.control.cbf._obstacle_lines_xy` for one robot."""
    x1, y1 = x + step * ux, y + step * uy
    hit = hits(edges, x, y, x1, y1)
    c0x, c0y = closest(edges, x, y)
    if hit:
        px, py, rx, ry = c0x, c0y, x - c0x, y - c0y
    else:  # closest pair: an end point against the polygon, or a vertex against the segment
        dx, dy = x1 - x, y1 - y
        dd = max(dx * dx + dy * dy, 1e-300)
        dv, qvx, qvy, vx, vy = math.inf, x, y, x, y
        for _, _, _, sx, sy, _, _, _ in edges:
            s = min(max(((sx - x) * dx + (sy - y) * dy) / dd, 0.0), 1.0)
            qx, qy = x + s * dx, y + s * dy
            g2 = (qx - sx) ** 2 + (qy - sy) ** 2
            if g2 < dv:
                dv, qvx, qvy, vx, vy = g2, qx, qy, sx, sy
        c1x, c1y = closest(edges, x1, y1)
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
    else:  # touching: the normal of the edge whose line the robot is on
        viol = [enx * x + eny * y - off for enx, eny, off, _, _, _, _, _ in edges]
        nx, ny = edges[viol.index(max(viol))][:2]
    now = nx * (x - px) + ny * (y - py)
    rhs = (1.0 - gamma) * now
    if not hit:
        rhs = min(rhs, nx * (x1 - px) + ny * (y1 - py))
    return -nx, -ny, (now - rhs) / step


def _feasible(x: float, y: float, disks: list[Disk], lines: list[Line]) -> bool:
    if not (math.isfinite(x) and math.isfinite(y)):
        return False
    for cx, cy, r in disks:
        if (x - cx) * (x - cx) + (y - cy) * (y - cy) > (r + FEAS_TOL) ** 2:
            return False
    return all(x * ax + y * ay <= b + FEAS_TOL for ax, ay, b in lines)


def project(
    ux: float, uy: float, disks: list[Disk], lines: list[Line]
) -> tuple[float, float, bool]:
    """:func:`secenv.control.qp2d.project_xy` for one point, candidates in the same order."""
    cands: list[Point] = [(ux, uy)]
    for cx, cy, r in disks:
        rx, ry = ux - cx, uy - cy
        d = math.sqrt(rx * rx + ry * ry)
        cands.append((cx + r / d * rx, cy + r / d * ry) if d > 0 else (cx + r, cy))
    for ax, ay, b in lines:
        viol = max(ax * ux + ay * uy - b, 0.0)
        cands.append((ux - viol * ax, uy - viol * ay))
    minus, plus = [], []
    for i in range(len(disks)):
        for j in range(i + 1, len(disks)):
            (x1, y1, r1), (x2, y2, r2) = disks[i], disks[j]
            dx, dy = x2 - x1, y2 - y1
            d = math.sqrt(dx * dx + dy * dy)
            if d == 0:
                continue
            a = (r1 * r1 - r2**2 + d * d) / (2 * d)
            h2 = r1 * r1 - a * a
            if h2 < -FEAS_TOL:
                continue
            h = math.sqrt(max(h2, 0.0))
            ex, ey = dx / d, dy / d
            mx, my = x1 + a * ex, y1 + a * ey
            minus.append((mx - h * ey, my + h * ex))
            plus.append((mx + h * ey, my - h * ex))
    cands += minus + plus
    minus, plus = [], []
    for cx, cy, r in disks:
        for ax, ay, b in lines:
            off = b - (ax * cx + ay * cy)
            fx, fy = cx + off * ax, cy + off * ay
            h2 = r * r - off * off
            if h2 < -FEAS_TOL:
                continue
            h = math.sqrt(max(h2, 0.0))
            minus.append((fx - h * ay, fy + h * ax))
            plus.append((fx + h * ay, fy - h * ax))
    cands += minus + plus
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            (ax1, ay1, b1), (ax2, ay2, b2) = lines[i], lines[j]
            det = ax1 * ay2 - ay1 * ax2
            if det != 0:
                cands.append(((b1 * ay2 - b2 * ay1) / det, (ax1 * b2 - ax2 * b1) / det))
    best, bx, by = math.inf, ux, uy
    for x, y in cands:
        if _feasible(x, y, disks, lines):
            cost = (x - ux) ** 2 + (y - uy) ** 2
            if cost < best:
                best, bx, by = cost, x, y
    return bx, by, best < math.inf


def lens(ux: float, uy: float, cx: float, cy: float, r: float) -> tuple[float, float, bool]:
    """:func:`secenv.control.qp2d.project_lens` for one point."""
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


def certify_rows(
    rows: list[tuple[float, float, float, float, float, float, float, bool]],
    step: float,
    polygons: list[Edges],
    gamma: float,
) -> list[tuple[float, float, bool, int, bool, float]]:
    """Filter robots ``(x, y, u_x, u_y, target_x, target_y, budget, active)``: for each, the
    command, whether the QP was infeasible (the fallback), the stage, whether the command
    changed and the deadline barrier ``h`` before the step (``inf`` without a deadline), as in
    ``certify_commands``."""
    out = []
    for x, y, nux, nuy, tx, ty, budget, active in rows:
        norm = math.sqrt(nux * nux + nuy * nuy)
        s = 1.0 / norm if norm > 1.0 else 1.0
        ux, uy = nux * s, nuy * s
        wx, wy = (tx - x) / step, (ty - y) / step
        cx, cy = (wx, wy) if active else (0.0, 0.0)
        r = (budget if budget > 0.0 else 0.0) / step if active else 2.0
        lx, ly, ok = lens(ux, uy, cx, cy, r)
        lens_ok = ok
        near = [within(e, x, y, step + 1e-9) for e in polygons]
        stage = 0
        if any(near):
            disks = [(0.0, 0.0, 1.0), (cx, cy, r)]
            lines = [
                line(e, x, y, ux, uy, step, gamma) if k else FREE_LINE
                for e, k in zip(polygons, near, strict=True)
            ]
            if ok and not all(lx * ax + ly * ay <= b + FEAS_TOL for ax, ay, b in lines):
                lx, ly, ok = project(ux, uy, disks, lines)
            if not ok:  # lines around the direct drive, then the fallback without (D)
                s = 1.0 / max(math.sqrt(wx * wx + wy * wy), 1.0)
                lines2 = [
                    line(e, x, y, wx * s, wy * s, step, gamma) if k else FREE_LINE
                    for e, k in zip(polygons, near, strict=True)
                ]
                ok2 = False
                if lens_ok:
                    lx, ly, ok2 = project(ux, uy, disks, lines2)
                if not ok2:
                    lx, ly, _ = project(wx, wy, disks[:1], lines2)
                stage, ok = (1 if ok2 else 2), ok2
        elif not ok:
            s = 1.0 / max(math.sqrt(wx * wx + wy * wy), 1.0)
            lx, ly, stage = wx * s, wy * s, 2
        dx, dy = lx - ux, ly - uy
        gx, gy = x - tx, y - ty
        h = budget + step - math.sqrt(gx * gx + gy * gy) if active else math.inf
        out.append((lx, ly, not ok, stage, dx * dx + dy * dy > 1e-18, h))
    return out
