"""Static figures of scenarios, plans and audits (matplotlib, headless).

Figures are drawn on matplotlib's object API (:func:`offscreen`: a ``Figure`` on an Agg
canvas), not through pyplot: importing or drawing never switches the user's backend, so a
notebook or a ``render_mode="human"`` window keeps its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from secenv.geometry.ellipse import reach_boundary
from secenv.outputs import save_figure
from secenv.plan import Plan
from secenv.scenario import Scenario, ScriptedTasks
from secenv.security import AuditReport

TEAM_COLORS = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]


def offscreen(**figure_kwargs: Any) -> tuple[Figure, Axes]:
    """A figure and its one axes on an Agg canvas of their own, outside pyplot: nothing to
    close, no global backend or figure state touched (``figure_kwargs`` go to ``Figure``)."""
    fig = Figure(**figure_kwargs)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _xy(p: list[float]) -> tuple[float, float]:
    """A scenario point as the pair matplotlib's annotations and patches are typed with."""
    return p[0], p[1]


def draw_scenario(ax: Axes, sc: Scenario) -> None:
    """Bounds, obstacles (grey), forbidden regions (red), bases, cameras and waypoints."""
    (x0, y0), (x1, y1) = sc.bounds
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.5, color="k"))
    for reg in sc.obstacles:
        ax.add_patch(Polygon(reg.vertices, closed=True, fc="0.55", ec="0.3", alpha=0.9))
        ax.annotate(reg.name, np.mean(reg.vertices, axis=0), ha="center", va="center", fontsize=8)
    for reg in sc.forbidden:
        ax.add_patch(
            Polygon(reg.vertices, closed=True, fc="tab:red", ec="darkred", alpha=0.3, hatch="//")
        )
        ax.annotate(
            reg.name,
            np.mean(reg.vertices, axis=0),
            ha="center",
            va="center",
            fontsize=8,
            color="darkred",
        )
    for p, team in enumerate(sc.teams, 1):
        c = TEAM_COLORS[(p - 1) % len(TEAM_COLORS)]
        ax.plot(*team.start, "o", color=c, ms=7)
        ax.plot(*team.goal, "*", color=c, ms=11)
        ax.annotate(
            f"team {p}",
            _xy(team.start),
            xytext=(4, -10),
            textcoords="offset points",
            fontsize=7,
            color=c,
        )
    for cam in sc.cameras:
        ax.plot(*cam.position, "^", color="k", ms=8)
        ax.add_patch(Circle(_xy(cam.position), cam.range, fill=False, ls=":", color="k"))
        ax.annotate(
            f"{cam.name} t={cam.times}",
            _xy(cam.position),
            xytext=(5, 5),
            textcoords="offset points",
            fontsize=7,
        )
    for w in sc.waypoints:
        ax.plot(*w.position, "D", color="tab:purple", ms=6)
    if isinstance(sc.tasks, ScriptedTasks):
        for k, task in enumerate(sc.tasks.items, 1):
            ax.plot(*task.position, "P", color="tab:purple", ms=8)
            ax.annotate(
                f"task {k} t={task.t}",
                _xy(task.position),
                xytext=(5, -9),
                textcoords="offset points",
                fontsize=7,
                color="tab:purple",
            )
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_plan(ax: Axes, plan: Plan, report: AuditReport | None = None) -> None:
    """Trajectories, verification events and (with a report) every window's reachable set.

    Safe windows are outlined in grey, vulnerable ones filled red with the attack drawn dashed.
    """
    sc = plan.scenario
    for p in range(1, len(sc.teams) + 1):
        q = plan.trajectories[p - 1]
        ax.plot(
            q[:, 0],
            q[:, 1],
            "-",
            color=TEAM_COLORS[(p - 1) % len(TEAM_COLORS)],
            lw=1.6,
            marker=".",
            ms=3,
            label=f"team {p}",
        )
    for r in plan.robots:
        if r.route is not None:
            ax.plot(r.route[:, 0], r.route[:, 1], "--", lw=1.0, color="0.2")
        pos = plan.positions(r.id)
        for e in r.events:
            if e.kind in ("coobs", "regroup"):
                other = plan.positions(e.verifier)[e.t]
                ax.plot([pos[e.t, 0], other[0]], [pos[e.t, 1], other[1]], ":", color="k", lw=1.0)
                ax.plot(*pos[e.t], "s", mfc="none", color="k", ms=6)
                ax.annotate(
                    f"t={e.t}", pos[e.t], xytext=(4, 4), textcoords="offset points", fontsize=7
                )
    if report is None:
        return
    for w in report.windows:
        if w.budget <= 0:
            continue
        ring = reach_boundary(w.centre1, w.radius1, w.centre2, w.radius2, w.budget)
        if ring is None:
            continue
        if w.vulnerable:
            ax.add_patch(Polygon(ring, closed=True, fc="tab:red", ec="red", alpha=0.12, lw=1.2))
        else:
            ax.add_patch(Polygon(ring, closed=True, fill=False, ec="0.45", lw=0.6))
    for w in report.vulnerable:
        assert w.attack is not None
        pts = w.attack.points
        ax.plot(pts[:, 0], pts[:, 1], "--", color="red", lw=1.3)
        ax.plot(*w.attack.target, "x", color="red", ms=9, mew=2)


def draw_information(ax: Axes, plan: Plan) -> None:
    """Filled contour of the final map information ``diag(Y_T)`` (Sec. 2.4) under the plan."""
    from secenv.mapping import InformationField

    sc = plan.scenario
    field = InformationField.from_scenario(sc)
    y = field.final_information(plan.trajectories)
    pts = field.points
    xs, ys = np.unique(pts[:, 0]), np.unique(pts[:, 1])
    grid = np.full((len(ys), len(xs)), np.nan)
    grid[np.searchsorted(ys, pts[:, 1]), np.searchsorted(xs, pts[:, 0])] = y
    cs = ax.contourf(xs, ys, grid, levels=12, cmap="Greens", alpha=0.55, zorder=0)
    ax.figure.colorbar(cs, ax=ax, shrink=0.7, label="information diag(Y_T)")


def figure(
    obj: Scenario | Plan,
    path: str | Path,
    report: AuditReport | None = None,
    title: str | None = None,
    information: bool = False,
) -> Path:
    """Draw a scenario or a plan (with its audit, optionally the map information) and save it."""
    fig, ax = offscreen(figsize=(7.5, 7) if information else (7, 7))
    sc = obj if isinstance(obj, Scenario) else obj.scenario
    if information and isinstance(obj, Plan):
        draw_information(ax, obj)
    draw_scenario(ax, sc)
    if isinstance(obj, Plan):
        draw_plan(ax, obj, report)
        ax.legend(loc="upper right", fontsize=8)
    if title is None:
        title = sc.name
        if report is not None:
            title += f": {len(report.vulnerable)} of {len(report.windows)} windows vulnerable"
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
