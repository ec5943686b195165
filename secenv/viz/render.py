"""Frames of a running episode (matplotlib, off-screen unless ``human``)."""

from __future__ import annotations

from typing import Any

import matplotlib
import numpy as np
from numpy.typing import NDArray

from secenv.env.batched import BatchedEnv, StepOutput
from secenv.geometry.ellipse import reach_boundary
from secenv.sim.tasks import ACTIVE


class Renderer:
    """Draws regions, planned trajectories, robots, current windows, tasks and alarms."""

    def __init__(self, env: BatchedEnv, human: bool = False) -> None:
        if not human:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.plt = plt
        self.env = env
        self.human = human
        self.fig, self.ax = plt.subplots(figsize=(5, 5), dpi=80)
        self.alarm_log: list[str] = []

    def draw(self, out: StepOutput | None) -> NDArray[np.uint8]:
        from matplotlib.patches import Circle, Polygon

        from secenv.viz.plotting import TEAM_COLORS, draw_scenario

        env, ax = self.env, self.ax
        st = env.state
        ax.clear()
        draw_scenario(ax, env.scenario)
        ref = env.core.reference
        t = int(st.t[0]) if st is not None else 0
        teams = env.core.events.team
        for i in range(env.n):
            c = TEAM_COLORS[(teams[i] - 1) % len(TEAM_COLORS)]
            ax.plot(ref[i, :, 0], ref[i, :, 1], "-", color=c, alpha=0.35, lw=1)
        if st is not None:
            rows = env._event_rows  # current window of every robot: last event -> next event
            for i in range(env.n):
                times = env.core.events.time[i]
                past = np.flatnonzero((times >= 0) & (times <= t))
                nxt = np.flatnonzero(times > t)
                if len(past) and len(nxt):
                    a, b = rows[i, past[-1]], rows[i, nxt[0]]
                    budget = env.core.step_length * (times[nxt[0]] - times[past[-1]])
                    ring = reach_boundary(a[1:3], a[3], b[1:3], b[3], budget, n=64)
                    if ring is not None:
                        ax.add_patch(Polygon(ring, closed=True, fill=False, ec="0.5", lw=0.6))
            for i in range(env.n):
                c = TEAM_COLORS[(teams[i] - 1) % len(TEAM_COLORS)]
                ax.plot(*st.pos[0, i], "o", color=c, ms=8, mec="k")
                if st.compromised[0] == i:
                    ax.add_patch(Circle(st.pos[0, i], 0.25, fill=False, ec="red", lw=2))
            tasks = st.tasks
            for m in np.flatnonzero(tasks.status[0] == ACTIVE):
                ax.plot(*tasks.position[0, m], "P", color="tab:purple", ms=9)
        if out is not None:
            for a in out.alarms:
                self.alarm_log.append(f"t={a.t} {a.robot}: {a.kind} ({a.distance:.2f} m)")
        for k, line in enumerate(self.alarm_log[-4:]):
            ax.text(
                0.02,
                0.97 - 0.05 * k,
                "ALARM " + line,
                transform=ax.transAxes,
                color="red",
                fontsize=7,
                va="top",
            )
        ax.set_title(f"{env.scenario.name}  t={t}/{env.T}", fontsize=9)
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self.plt.pause(0.001)
        return frame

    def close(self) -> None:
        self.plt.close(self.fig)

    def __getstate__(self) -> dict[str, Any]:  # figures do not pickle; a copy draws anew
        raise TypeError("renderers are not picklable")
