"""The evaluation's report: the matrix as Markdown and CSV, a bar chart, and an example
episode per cell drawn by :mod:`secenv.viz.episodes`."""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path
from typing import Any

from secenv.evaluate.backends import executor
from secenv.evaluate.metrics import Cell
from secenv.evaluate.rollout import Episode
from secenv.outputs import atomic_write_text
from secenv.security import audit
from secenv.viz.episodes import bar_chart, example_figures
from secenv.viz.viewer import write_viewer


def _pct(x: float, ci: tuple[float, float] | None = None) -> str:
    s = f"{100 * x:.1f}%"
    return s if ci is None else f"{s} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def markdown(cells: list[Cell]) -> str:
    """The matrix as a Markdown table."""
    head = (
        "| plan | attacker | episodes | undetected [95% CI] | attempts | detected [95% CI] | "
        "caught before / after intruding | time to detection | false alarms | "
        "info softmin / min | tasks served [95% CI] | service vs honest | "
        "vulnerable windows |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = [
        f"| {c.plan} | {c.attacker} | {c.episodes} | {_pct(c.undetected, c.undetected_ci)} | "
        f"{_pct(c.attempt)} | {_pct(c.detected, c.detected_ci)} | "
        f"{_pct(c.detected_before)} / {_pct(c.detected_after)} | "
        f"{c.time_to_detection:.2f} | {_pct(c.false_alarm)} | "
        f"{c.info_softmin:.2f} / {c.info_min:.2f} | {_served(c)} | "
        f"{_ratio(c.service_ratio)} | {c.vulnerable_windows} |"
        for c in cells
    ]
    return head + "\n".join(rows) + "\n"


def _served(c: Cell) -> str:
    lo, hi = c.tasks_served_ci
    if lo != lo:  # NaN: no interval (pooled cells, one episode)
        return f"{c.tasks_served:.2f}"
    return f"{c.tasks_served:.2f} [{lo:.2f}, {hi:.2f}]"


def _ratio(x: float) -> str:
    return "-" if x != x else f"{100 * x:.1f}%"


def _slug(cell: Cell) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{cell.plan}__{cell.attacker}")


def describe(ep: Episode) -> str:
    """One sentence on an example episode: who was compromised, what happened, when."""
    plan = ep.plan
    ids = plan.robot_ids if plan is not None else []
    who = ids[ep.compromised] if 0 <= ep.compromised < len(ids) else "no robot"
    parts = [f"seed {ep.seed}, {who} compromised: **{ep.outcome}**"]
    if ep.first_attempt >= 0:
        parts.append(f"the attacker takes over at step {ep.first_attempt}")
    hits = [(int(k), i) for i, k in enumerate(ep.first_intrusion) if k >= 0]
    if hits:
        k, i = min(hits)
        parts.append(f"{ids[i] if ids else i} enters a forbidden region in step {k}->{k + 1}")
    if ep.alarms:
        t, r = ep.alarms[0]
        parts.append(f"first alarm at step {t} ({ids[r] if ids else r} missed a check)")
    elif ep.first_attempt >= 0:
        parts.append("no alarm")
    return "; ".join(parts)


def example_files(
    ep: Episode, png: Path, gif: Path, html: Path, title: str, report: Any = None
) -> tuple[Path | None, Path, Path]:
    """A cell's example episode as a still, an animated GIF (:func:`example_figures`) and the
    HTML viewer (:func:`secenv.viz.viewer.write_viewer`)."""
    png_, gif_ = example_figures(ep, png, gif, title, report)
    return png_, gif_, write_viewer(ep, html, title)


def write_report(
    cells: list[Cell], out: str | Path, examples: bool = True, workers: int = 1
) -> list[Path]:
    """Write the report into ``out``; returns the files written.

    ``matrix.md`` (table and, per cell, its example episode with links to the figures),
    ``matrix.csv`` (metrics only), ``matrix.png`` (undetected rate per cell), and with
    ``examples`` for every cell with an example episode ``examples/<plan>__<attacker>.png``
    (scenario, plan, actual paths, compromised robot, intrusion and alarm points), ``.gif``
    (the same, animated; :func:`example_figures`) and ``.html`` (the episode in a
    self-contained viewer, :mod:`secenv.viz.viewer`), drawn on ``workers`` local processes.
    """
    out = Path(out)
    written: list[Path] = []
    sections = []
    jobs = []
    if examples:
        reports: dict[str, Any] = {}
        for c in cells:
            ep = c.example
            if ep is None or ep.plan is None:
                continue
            digest = ep.plan.digest()
            if digest not in reports:
                reports[digest] = audit(ep.plan)
            title = f"{c.plan} vs {c.attacker}: {ep.outcome}"
            png = out / "examples" / f"{_slug(c)}.png"
            gif, html = png.with_suffix(".gif"), png.with_suffix(".html")
            jobs.append((ep, png, gif, html, title, reports[digest]))
            written += [png, gif, html]
            rel_png, rel_gif, rel_html = (p.relative_to(out).as_posix() for p in (png, gif, html))
            sections.append(
                f"### {c.plan} vs {c.attacker}\n\n{describe(ep)}.\n\n"
                f"![{c.plan} vs {c.attacker}]({rel_png}) [animation]({rel_gif}) "
                f"[viewer]({rel_html})\n"
            )
    if workers > 1 and len(jobs) > 1:
        with executor(min(workers, len(jobs))) as pool:
            list(pool.map(example_files, *zip(*jobs, strict=True)))
    else:
        for job in jobs:
            example_files(*job)
    text = "# Planner x attacker evaluation\n\n" + markdown(cells)
    if sections:
        text += (
            "\n## Example episodes\n\n"
            "One episode per cell: the first with an undetected intrusion, else the first "
            "detected attack, else the first attempt, else the first episode. Planned "
            "trajectories are solid lines (verification meetings as squares, reachable regions "
            "between checks outlined, red where an intrusion is possible), the robots' actual "
            "paths dotted, the compromised robot's path thick black; a red cross marks where "
            "it entered a forbidden region and an orange ! each failed check (alarm). The "
            "viewer (one HTML file, no network) steps through the episode with a slider: "
            "every robot's current window, its verification disks, alarms and intrusions."
            "\n\n" + "\n".join(sections)
        )
    md = out / "matrix.md"
    atomic_write_text(md, text)
    buf = io.StringIO()
    names = list(cells[0].metrics()) if cells else []
    w = csv.DictWriter(buf, fieldnames=names)
    w.writeheader()
    for c in cells:
        w.writerow({k: (list(v) if isinstance(v, tuple) else v) for k, v in c.metrics().items()})
    csv_path = out / "matrix.csv"
    atomic_write_text(csv_path, buf.getvalue())
    png = out / "matrix.png"
    bar_chart(cells, png)
    return [md, csv_path, png, *written]
