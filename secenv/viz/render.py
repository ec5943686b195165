"""Frames of a running episode (matplotlib, off-screen unless ``human``).

The world, the bases and the planned trajectories are drawn once per renderer; each frame
updates only the moving artists (robots, the compromised robot's ring, each robot's current
window, active tasks, alarms, the title). Off-screen (``rgb_array``) those artists are drawn
over a saved copy of the static background (matplotlib's blitting), so a frame costs a few
artist draws instead of a whole figure; in ``human`` mode the figure is redrawn in full, since
the GUI's own redraws would drop blitted artists.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from secenv.env.batched import BatchedEnv, StepOutput
from secenv.geometry.ellipse import reach_boundary
from secenv.sim.tasks import ACTIVE

if TYPE_CHECKING:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

#: alarm lines shown (the latest)
ALARM_LINES = 4


class Renderer:
    """Draws regions, planned trajectories, robots, current windows, tasks and alarms."""

    def __init__(self, env: BatchedEnv, human: bool = False) -> None:
        from matplotlib.patches import Circle, Polygon

        from secenv.viz.plotting import TEAM_COLORS, draw_scenario, offscreen

        self.env = env
        self.human = human
        if human:  # a window of the user's interactive backend (pyplot's)
            import matplotlib.pyplot as plt

            self.fig, self.ax = plt.subplots(figsize=(5, 5), dpi=80)
        else:  # off-screen: an Agg canvas of its own; the user's backend is left alone
            self.fig, self.ax = offscreen(figsize=(5, 5), dpi=80)
        self.alarm_log: list[str] = []
        #: each robot's window outline, by (robot, its last event, its next event)
        self._rings: dict[tuple[int, int, int], Any] = {}
        ax, moving = self.ax, not human
        draw_scenario(ax, env.scenario)
        teams = env.core.events.team
        colors = [TEAM_COLORS[(k - 1) % len(TEAM_COLORS)] for k in teams]
        ref = env.core.reference
        for i in range(env.n):
            ax.plot(ref[i, :, 0], ref[i, :, 1], "-", color=colors[i], alpha=0.35, lw=1)
        limits = ax.get_xlim(), ax.get_ylim()
        self.windows = [
            Polygon(np.zeros((3, 2)), closed=True, fill=False, ec="0.5", lw=0.6, visible=False)
            for _ in range(env.n)
        ]
        for window in self.windows:
            ax.add_patch(window)
        self.robots = ax.scatter(
            ref[:, 0, 0], ref[:, 0, 1], s=64, c=colors, edgecolors="k", zorder=5
        )
        self.ring = Circle((0.0, 0.0), 0.25, fill=False, ec="red", lw=2, zorder=6)
        ax.add_patch(self.ring)
        (self.tasks,) = ax.plot([], [], "P", color="tab:purple", ms=9, zorder=5)
        self.texts = [
            ax.text(
                0.02,
                0.97 - 0.05 * k,
                "",
                transform=ax.transAxes,
                color="red",
                fontsize=7,
                va="top",
            )
            for k in range(ALARM_LINES)
        ]
        self.title = ax.set_title("", fontsize=9)
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        self.moving = [*self.windows, self.robots, self.ring, self.tasks, *self.texts, self.title]
        for artist in self.moving:
            artist.set_animated(moving)
        self.background: Any = None
        if moving:  # the static layer, saved after every full draw
            self.fig.canvas.mpl_connect("draw_event", self._save_background)
            self.fig.canvas.draw()

    def _save_background(self, _event: Any = None) -> None:
        self.background = self._canvas().copy_from_bbox(self.fig.bbox)

    def _update(self, out: StepOutput | None) -> None:
        env = self.env
        st = env.state if env.started else None
        t = int(st.t[0]) if st is not None else 0
        for patch in self.windows:
            patch.set_visible(False)
        self.ring.set_visible(False)
        self.tasks.set_data([], [])
        if st is not None:
            rows = env._event_rows  # current window of every robot: last event -> next event
            for i in range(env.n):
                times = env.core.events.time[i]
                past = np.flatnonzero((times >= 0) & (times <= t))
                nxt = np.flatnonzero(times > t)
                if len(past) and len(nxt):
                    key = (i, int(past[-1]), int(nxt[0]))  # a window changes only at events
                    if key not in self._rings:
                        a, b = rows[i, key[1]], rows[i, key[2]]
                        budget = env.core.step_length * (times[key[2]] - times[key[1]])
                        self._rings[key] = reach_boundary(a[1:3], a[3], b[1:3], b[3], budget, n=64)
                    ring = self._rings[key]
                    if ring is not None:
                        self.windows[i].set_xy(ring)
                        self.windows[i].set_visible(True)
            self.robots.set_offsets(st.pos[0])
            comp = int(st.compromised[0])
            if comp >= 0:
                self.ring.set_center(st.pos[0, comp])
                self.ring.set_visible(True)
            active = np.flatnonzero(st.tasks.status[0] == ACTIVE)
            self.tasks.set_data(st.tasks.position[0, active, 0], st.tasks.position[0, active, 1])
        if out is not None:
            for a in out.alarms:
                self.alarm_log.append(f"t={a.t} {a.robot}: {a.kind} ({a.distance:.2f} m)")
        shown = self.alarm_log[-ALARM_LINES:]
        for k, text in enumerate(self.texts):
            text.set_text("ALARM " + shown[k] if k < len(shown) else "")
        self.title.set_text(f"{env.scenario.name}  t={t}/{env.T}")

    def draw(self, out: StepOutput | None) -> NDArray[np.uint8]:
        """The frame ``(H, W, 3)`` of the current state (and the alarms of ``out``)."""
        self._update(out)
        canvas = self._canvas()
        if self.human:
            import matplotlib.pyplot as plt

            canvas.draw()
            plt.pause(0.001)
        else:
            canvas.restore_region(self.background)
            for artist in self.moving:
                self.ax.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def _canvas(self) -> FigureCanvasAgg:
        """The figure's canvas, an Agg one: off-screen frames are Agg's, and the interactive
        backends that give frames (TkAgg, QtAgg, ...) draw with Agg."""
        return cast("FigureCanvasAgg", self.fig.canvas)

    def close(self) -> None:
        if self.human:  # only pyplot's windows need closing; an off-screen figure is freed
            import matplotlib.pyplot as plt

            plt.close(self.fig)

    def __getstate__(self) -> dict[str, Any]:  # figures do not pickle; a copy draws anew
        raise TypeError("renderers are not picklable")
