"""Figures of evaluation episodes: a still and an animated GIF of an example episode, and the
matrix's bar chart."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from secenv.outputs import atomic_open, save_figure

if TYPE_CHECKING:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from secenv.evaluate.metrics import Cell
    from secenv.evaluate.rollout import Episode

Array = NDArray[np.float64]


def bar_chart(cells: list[Cell], path: Path) -> None:
    from secenv.viz.plotting import offscreen

    plans = list(dict.fromkeys(c.plan for c in cells))
    attackers = list(dict.fromkeys(c.attacker for c in cells))
    fig, ax = offscreen(figsize=(1.6 + 1.5 * len(plans) * max(1, len(attackers)) / 3, 4))
    width = 0.8 / max(1, len(attackers))
    by_key = {(c.plan, c.attacker): c for c in cells}
    for j, a in enumerate(attackers):
        vals, lo, hi = [], [], []
        for p in plans:
            c = by_key.get((p, a))
            if c is None:  # a matrix may leave out combinations: no bar
                vals.append(np.nan)
                lo.append(0.0)
                hi.append(0.0)
                continue
            vals.append(100 * c.undetected)
            lo.append(max(0.0, 100 * (c.undetected - c.undetected_ci[0])))
            hi.append(max(0.0, 100 * (c.undetected_ci[1] - c.undetected)))
        x = np.arange(len(plans)) + (j - (len(attackers) - 1) / 2) * width
        ax.bar(x, vals, width, yerr=[lo, hi], capsize=3, label=a)
    ax.set_xticks(np.arange(len(plans)), plans, fontsize=8)
    ax.set_ylabel("undetected intrusions [% of episodes]")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    ax.set_title("undetected-intrusion rate (95% Wilson intervals)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _events(ep: Episode) -> tuple[list[tuple[int, Any]], list[tuple[int, Any]]]:
    """``(step, point)`` of the first intrusion of each robot (where its path entered a
    region) and of every alarm (the position of the robot that missed its check)."""
    assert ep.plan is not None
    regions = ep.plan.scenario.forbidden_polygons()
    pos = ep.positions
    intrusions = []
    for i, k in enumerate(ep.first_intrusion):
        if k < 0:
            continue
        a, b = pos[k, i], pos[k + 1, i]
        s = min(
            (float(f.segment_hits(a, b)[1]) for f in regions if f.segment_hits(a, b)[0]),
            default=1.0,
        )
        intrusions.append((int(k) + 1, a + s * (b - a)))
    alarms = [(t, pos[t, r]) for t, r in dict.fromkeys(ep.alarms)]
    return intrusions, alarms


def _path_style(ep: Episode, i: int) -> dict[str, Any]:
    from secenv.viz.plotting import TEAM_COLORS

    assert ep.plan is not None
    if i == ep.compromised:
        return {"color": "k", "lw": 2.6, "ls": "-", "zorder": 6}
    team = ep.plan.robots[i].team
    return {"color": TEAM_COLORS[(team - 1) % len(TEAM_COLORS)], "lw": 1.2, "ls": ":"}


def _still(
    ep: Episode,
    ax: Any,
    fig: Any,
    png: Path,
    intrusions: list[tuple[int, Any]],
    alarms: list[tuple[int, Any]],
) -> None:
    """The still of :func:`example_figures`: actual paths and events on top of the scenario
    and plan, at full resolution."""
    assert ep.plan is not None
    for i, rid in enumerate(ep.plan.robot_ids):
        name = f"{rid} (compromised)" if i == ep.compromised else None
        ax.plot(*ep.positions[:, i].T, **_path_style(ep, i), label=name)
    middle = float(np.mean(ep.plan.scenario.bounds, axis=0)[0])

    def label(text: str, p: Array, below: bool, size: float) -> None:
        left = p[0] > middle  # keep labels inside the picture
        ax.annotate(
            text,
            p,
            xytext=(-6 if left else 6, -7 if below else 7),
            textcoords="offset points",
            ha="right" if left else "left",
            va="top" if below else "bottom",
            fontsize=size,
        )

    for k, p in intrusions:
        ax.plot(*p, "X", color="red", ms=13, mec="k", zorder=8)
        label(f"intrusion t={k}", p, True, 8)
    spots: list[tuple[Array, list[int]]] = []  # alarms at (nearly) one place share a label
    for t, p in alarms:
        near = next((s for s in spots if np.linalg.norm(s[0] - p) < 0.05), None)
        if near is None:
            spots.append((p, [t]))
        else:
            near[1].append(t)
    for p, times in spots:
        ax.plot(*p, marker="$!$", color="darkorange", ms=18, mec="k", mew=0.4, zorder=8)
        shown = ", ".join(str(t) for t in times[:4]) + (", ..." if len(times) > 4 else "")
        label(f"alarm{'s' if len(times) > 1 else ''} t={shown}", p, False, 7)
    ax.legend(loc="upper right", fontsize=7)
    save_figure(fig, png, dpi=100)


def _pixels(fig: Figure) -> NDArray[np.uint8]:
    """The drawn figure's pixels ``(H, W, 4)``, from its canvas (Agg: these figures are
    off-screen)."""
    return np.asarray(cast("FigureCanvasAgg", fig.canvas).buffer_rgba())


def example_figures(
    ep: Episode,
    png: str | Path | None,
    gif: str | Path,
    title: str,
    report: Any = None,
    max_frames: int = 60,
) -> tuple[Path | None, Path]:
    """The example episode as a still (``png``; ``None``: none) and an animated GIF (``gif``).

    Both show the scenario and the plan (with its audited windows when ``report`` is given),
    the robots' actual paths (the compromised robot's thick black), where a robot entered a
    forbidden region (red cross) and every failed check (orange !). The GIF has at most
    ``max_frames`` frames at 60 dpi, 5 per second; the scenario and plan are drawn once and
    kept as a picture behind the moving robots, so a frame only redraws the paths (text
    layout is what makes matplotlib frames slow).
    """
    from PIL import Image

    from secenv.viz.plotting import draw_plan, draw_scenario, offscreen

    assert ep.plan is not None
    png, gif = (None if png is None else Path(png)), Path(gif)
    dpi = 60
    fig, ax = offscreen(figsize=(6, 6), dpi=dpi)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.08, top=0.94)
    draw_scenario(ax, ep.plan.scenario)
    draw_plan(ax, ep.plan, report)
    ax.set_title(title, fontsize=9)
    fig.canvas.draw()
    background = _pixels(fig).copy()
    limits = ax.get_xlim(), ax.get_ylim()
    n = ep.positions.shape[1]
    intrusions, alarms = _events(ep)
    if png is not None:
        _still(ep, ax, fig, png, intrusions, alarms)
    # the animation: the picture of scenario and plan behind fresh artists
    for artist in ax.get_children():
        if artist is not ax.patch:
            artist.set_visible(False)
    ax.set_axis_off()
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    fig.figimage(background, origin="upper", zorder=-1)
    n_steps = len(ep.positions) - 1
    frames = np.unique(np.linspace(0, n_steps, min(max_frames, n_steps + 1)).round().astype(int))
    trails = [ax.plot([], [], **_path_style(ep, i))[0] for i in range(n)]
    dots = [
        ax.plot([], [], "o", color=_path_style(ep, i)["color"], ms=8 if i == ep.compromised else 5)[
            0
        ]
        for i in range(n)
    ]
    marks = [(k, ax.plot(*p, "X", color="red", ms=12, mec="k", zorder=8)[0]) for k, p in intrusions]
    marks += [
        (t, ax.plot(*p, marker="$!$", color="darkorange", ms=16, mec="k", mew=0.4, zorder=8)[0])
        for t, p in alarms
    ]
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=9, va="top")

    def draw(t: int) -> None:
        for i, (trail, dot) in enumerate(zip(trails, dots, strict=True)):
            trail.set_data(ep.positions[: t + 1, i, 0], ep.positions[: t + 1, i, 1])
            dot.set_data([ep.positions[t, i, 0]], [ep.positions[t, i, 1]])
        for k, mark in marks:
            mark.set_visible(t >= k)
        clock.set_text(f"t = {t}")

    # blitting: the figure with the background picture is drawn once; a frame restores it and
    # draws only the moving artists over it, in z-order (a full draw of every frame took
    # most of the GIF's time, in compositing the background picture and laying out text)
    moving = sorted([*trails, *dots, *(m for _, m in marks), clock], key=lambda a: a.zorder)
    for artist in moving:
        artist.set_animated(True)  # left out of the full draw
    canvas = cast("FigureCanvasAgg", fig.canvas)
    canvas.draw()
    still = canvas.copy_from_bbox(fig.bbox)
    # frames written by Pillow with one palette (from the last frame, which shows
    # everything): several times faster and smaller than quantizing every frame apart
    images = []
    for t in frames:
        draw(int(t))
        canvas.restore_region(still)
        for artist in moving:
            if artist.get_visible():
                ax.draw_artist(artist)
        images.append(Image.fromarray(_pixels(fig)[..., :3].copy()))
    palette = images[-1].quantize(colors=128, method=Image.Quantize.FASTOCTREE)
    gifs = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    with atomic_open(gif) as fh:
        gifs[0].save(fh, format="GIF", save_all=True, append_images=gifs[1:], duration=200, loop=0)
    return png, gif
