"""Planner x attacker evaluation: a matrix of plans and attacker policies over seeded episodes.

Each cell runs ``episodes`` episodes of one plan against one attacker in a single
:class:`~secenv.env.BatchedEnv` (one batch entry per episode, seeds ``seed .. seed+episodes-1``,
the compromised robot drawn per episode from the scenario's attacker settings). Robots track
their plan through the CBF filter. An attacker is any callable mapping attacker observations
``(B, D)`` to actions ``(B, 3)`` (e.g. :mod:`baselines.attackers`); it is built per plan by a
factory ``plan -> policy``.

Metrics per cell, as rates with Wilson 95% intervals where they are proportions:

- ``undetected``: episodes ending with an undetected intrusion (the attacker's win);
- ``attempt``: episodes in which the attacker drove its robot at least once;
- ``detected``: episodes with an attempt and an alarm;
- ``time_to_detection``: mean steps from the first attempt to the first alarm (detected ones);
- ``false_alarm``: episodes *without* an attempt in which an alarm was raised (must be 0);
- mission quality: ``info_softmin`` and ``info_min`` of the map information ``diag(Y_T)``
  gathered along the robots' actual paths (:mod:`secenv.mapping`), and ``tasks_served`` (mean
  online tasks served per episode);
- the plan's audit: ``vulnerable_windows``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from secenv.env.batched import BatchedEnv
from secenv.mapping import InformationField, softmin
from secenv.plan import Plan, atomic_write_text
from secenv.security import audit

Policy = Callable[[NDArray[np.float32]], NDArray[np.float64]]
PolicyFactory = Callable[[Plan], Policy]


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95% by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class Cell:
    """Metrics of one (plan, attacker) cell; see the module docstring."""

    plan: str
    attacker: str
    episodes: int
    undetected: float
    undetected_ci: tuple[float, float]
    attempt: float
    detected: float
    detected_ci: tuple[float, float]
    time_to_detection: float
    false_alarm: float
    false_alarm_ci: tuple[float, float]
    info_softmin: float
    info_min: float
    tasks_served: float
    vulnerable_windows: int


def evaluate_cell(
    plan: Plan, name: str, attacker: str, policy: Policy, episodes: int, seed: int = 0
) -> Cell:
    """Run one cell (module docstring) and return its metrics."""
    env = BatchedEnv(plan=plan, batch_size=episodes)
    out = env.reset(list(range(seed, seed + episodes)))
    st = env.state
    first_attempt = np.full(episodes, -1)
    positions = [st.pos.copy()]
    served = np.zeros(episodes)
    while True:
        action = np.asarray(policy(out.attacker_obs), dtype=np.float64)
        drive = (action[:, 2] > 0) & (st.compromised >= 0)
        drive &= st.t >= plan.scenario.attacker.from_time
        first_attempt = np.where((first_attempt < 0) & drive, st.t, first_attempt)
        out = env.step(None, action)
        positions.append(st.pos.copy())
        served += out.served.sum(axis=1) if out.served is not None else 0.0
        if out.done.all():
            break
    attempted = env.engaged.copy()
    first_alarm = st.first_alarm  # (B,): step of the episode's first alarm, or -1
    any_alarm = first_alarm >= 0
    undetected = env.core.undetected_intrusion(st)
    detected = attempted & any_alarm
    false_alarm = ~attempted & any_alarm
    ttd = (first_alarm - first_attempt)[detected]
    field = InformationField.from_scenario(plan.scenario)
    traj = np.stack(positions, axis=1)  # (B, T+1, N, 2)
    soft, mins = [], []
    for b in range(episodes):
        y = field.final_information(np.swapaxes(traj[b], 0, 1))
        soft.append(softmin(y, field.beta))
        mins.append(float(y.min()))
    n = episodes
    return Cell(
        plan=name,
        attacker=attacker,
        episodes=n,
        undetected=float(undetected.mean()),
        undetected_ci=wilson(int(undetected.sum()), n),
        attempt=float(attempted.mean()),
        detected=float(detected.mean()),
        detected_ci=wilson(int(detected.sum()), n),
        time_to_detection=float(ttd.mean()) if ttd.size else float("nan"),
        false_alarm=float(false_alarm.mean()),
        false_alarm_ci=wilson(int(false_alarm.sum()), n),
        info_softmin=float(np.mean(soft)),
        info_min=float(np.mean(mins)),
        tasks_served=float(served.mean()),
        vulnerable_windows=len(audit(plan).vulnerable),
    )


def evaluate(
    plans: Mapping[str, Plan],
    attackers: Mapping[str, PolicyFactory],
    episodes: int = 1000,
    seed: int = 0,
    progress: Callable[[Cell], None] | None = None,
) -> list[Cell]:
    """The whole matrix, plan-major; ``progress`` is called after every cell."""
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    cells = []
    for pname, plan in plans.items():
        for aname, factory in attackers.items():
            cell = evaluate_cell(plan, pname, aname, factory(plan), episodes, seed)
            cells.append(cell)
            if progress is not None:
                progress(cell)
    return cells


def _pct(x: float, ci: tuple[float, float] | None = None) -> str:
    s = f"{100 * x:.1f}%"
    return s if ci is None else f"{s} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def markdown(cells: list[Cell]) -> str:
    """The matrix as a Markdown table."""
    head = (
        "| plan | attacker | episodes | undetected [95% CI] | attempts | detected [95% CI] | "
        "time to detection | false alarms | info softmin / min | tasks served | "
        "vulnerable windows |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = [
        f"| {c.plan} | {c.attacker} | {c.episodes} | {_pct(c.undetected, c.undetected_ci)} | "
        f"{_pct(c.attempt)} | {_pct(c.detected, c.detected_ci)} | "
        f"{c.time_to_detection:.2f} | {_pct(c.false_alarm)} | "
        f"{c.info_softmin:.2f} / {c.info_min:.2f} | {c.tasks_served:.2f} | "
        f"{c.vulnerable_windows} |"
        for c in cells
    ]
    return head + "\n".join(rows) + "\n"


def write_report(cells: list[Cell], out: str | Path) -> list[Path]:
    """``matrix.md``, ``matrix.csv`` and ``matrix.png`` (undetected rate per cell) in ``out``."""
    out = Path(out)
    md = out / "matrix.md"
    atomic_write_text(md, "# Planner x attacker evaluation\n\n" + markdown(cells))
    buf = io.StringIO()
    fields = list(asdict(cells[0]).keys()) if cells else []
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for c in cells:
        w.writerow({k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(c).items()})
    csv_path = out / "matrix.csv"
    atomic_write_text(csv_path, buf.getvalue())
    png = out / "matrix.png"
    _bar_chart(cells, png)
    return [md, csv_path, png]


def _bar_chart(cells: list[Cell], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plans = list(dict.fromkeys(c.plan for c in cells))
    attackers = list(dict.fromkeys(c.attacker for c in cells))
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(plans) * max(1, len(attackers)) / 3, 4))
    width = 0.8 / max(1, len(attackers))
    for j, a in enumerate(attackers):
        vals, lo, hi = [], [], []
        for p in plans:
            c = next(c for c in cells if c.plan == p and c.attacker == a)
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
