"""An episode as a self-contained HTML viewer: one file, no network, to step through.

:func:`episode_data` turns an :class:`~secenv.evaluate.rollout.Episode` into a JSON document
(format ``secenv.episode/1``): the scenario's bounds, obstacles and forbidden regions; every
robot's planned and actual path; its **realized chain** of checks (planned verification events,
minus those a deviation removed, plus the departure and regroup checks of every deviation the
episode granted: :func:`secenv.runtime.realized_chain`) and the windows between consecutive
checks, each with its two verification disks, its reachability ellipse (foci the disk centres,
``2a = v_max (t2 - t1)``, :class:`secenv.geometry.ellipse.WindowEllipse`), the outline of the
exact reachable region ``dist(p, D1) + dist(p, D2) <= v_max (t2 - t1)``
(:func:`secenv.geometry.ellipse.reach_boundary`) and whether that region meets a forbidden
region (stage 1 of the audit, :func:`secenv.security.region_margins`); every alarm and the first
intrusion of every robot at their steps.

:func:`write_viewer` writes it into ``viewer.html`` (next to this module: inline CSS, JS and
SVG; the data inline as JSON), through the atomic writer. The page draws the world in SVG in
world coordinates (metres), with a timeline slider, a play button and the arrow keys; the
current step's state is ``window.secenvViewer`` (``step``, ``setStep(t)``, ``positions()``:
the robots' drawn positions read back from the page). :func:`read_viewer` reads the document
back from a page.
"""

from __future__ import annotations

import json
from itertools import pairwise
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from secenv.outputs import atomic_write_text

if TYPE_CHECKING:
    from secenv.evaluate.rollout import Episode

FORMAT = "secenv.episode/1"
#: the page, with ``__SECENV_EPISODE__`` where the episode's JSON goes
TEMPLATE = Path(__file__).with_name("viewer.html")
#: points on the outline of a window's exact reachable region
OUTLINE_POINTS = 64


def _colors() -> list[str]:
    """Team colours: matplotlib's default cycle, as in the figures and GIFs."""
    import matplotlib
    from matplotlib.colors import to_hex

    return [to_hex(c) for c in matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]]


def _ellipse(c1: np.ndarray, c2: np.ndarray, budget: float) -> dict[str, Any] | None:
    """The reachability ellipse ``|c1 - p| + |p - c2| <= budget`` as centre, semi-axes and the
    angle of the major axis (degrees); ``None`` where it is empty (``budget < |c2 - c1|``)."""
    a = budget / 2
    c = float(np.linalg.norm(c2 - c1)) / 2
    if a <= 0 or a < c:
        return None
    d = c2 - c1
    angle = float(np.degrees(np.arctan2(d[1], d[0]))) if c > 0 else 0.0
    centre = (c1 + c2) / 2
    return {"centre": centre.tolist(), "a": a, "b": float(np.sqrt(a * a - c * c)), "angle": angle}


def _windows(ep: Episode, robot: str) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The robot's realized chain of checks and the windows between them."""
    from secenv.geometry.ellipse import reach_boundary
    from secenv.runtime import realized_chain
    from secenv.security import region_margins

    plan = ep.plan
    assert plan is not None
    sc = plan.scenario
    checks = realized_chain(plan, robot, ep.deviations)
    rows = [
        {
            "t": int(c.t),
            "kind": c.kind,
            "verifier": c.verifier,
            "centre": np.asarray(c.centre, dtype=float).tolist(),
            "radius": float(c.radius),
            "planned": bool(c.planned),
        }
        for c in checks
    ]
    pairs = [(a, b) for a, b in pairwise(checks) if b.t > a.t]
    windows: list[dict[str, Any]] = []
    if not pairs:
        return rows, windows
    c1 = np.array([np.asarray(a.centre, dtype=float) for a, _ in pairs])
    c2 = np.array([np.asarray(b.centre, dtype=float) for _, b in pairs])
    r1 = np.array([a.radius for a, _ in pairs], dtype=float)
    r2 = np.array([b.radius for _, b in pairs], dtype=float)
    budget = sc.step_length * np.array([b.t - a.t for a, b in pairs], dtype=float)
    margin = region_margins(sc.forbidden_polygons(), c1, r1, c2, r2, budget)[0]
    for k, (a, b) in enumerate(pairs):
        ring = reach_boundary(c1[k], r1[k], c2[k], r2[k], budget[k], n=OUTLINE_POINTS)
        windows.append(
            {
                "t1": int(a.t),
                "t2": int(b.t),
                "first": f"{a.kind}@{a.t}",
                "second": f"{b.kind}@{b.t}",
                "c1": c1[k].tolist(),
                "r1": float(r1[k]),
                "c2": c2[k].tolist(),
                "r2": float(r2[k]),
                "budget": float(budget[k]),
                "ellipse": _ellipse(c1[k], c2[k], float(budget[k])),
                "region": None if ring is None else np.round(ring, 6).tolist(),
                "meets_forbidden": bool(margin[k] <= 0.0),
            }
        )
    return rows, windows


def episode_data(ep: Episode, title: str | None = None) -> dict[str, Any]:
    """The episode as the viewer's JSON document (module docstring); ``ep.plan`` must be set.
    Positions are kept at full precision: the page draws exactly the recorded ones."""
    from secenv.evaluate.report import describe
    from secenv.viz.episodes import _events

    plan = ep.plan
    if plan is None:
        raise ValueError("the episode has no plan attached (Episode.plan): nothing to draw")
    sc = plan.scenario
    colors = _colors()
    robots = []
    for i, r in enumerate(plan.robots):
        checks, windows = _windows(ep, r.id)
        robots.append(
            {
                "id": r.id,
                "team": int(r.team),
                "color": colors[(r.team - 1) % len(colors)],
                "compromised": i == ep.compromised,
                "planned": np.asarray(plan.positions(r.id), dtype=float).tolist(),
                "checks": checks,
                "windows": windows,
            }
        )
    intrusions, alarms = _events(ep)
    ids = plan.robot_ids
    intruders = [i for i, k in enumerate(ep.first_intrusion) if k >= 0]  # _events' order
    return {
        "format": FORMAT,
        "title": title or f"{sc.name}, seed {ep.seed}: {ep.outcome}",
        "summary": describe(ep),
        "outcome": ep.outcome,
        "scenario": sc.name,
        "plan_digest": plan.digest(),
        "seed": int(ep.seed),
        "T": int(len(ep.positions) - 1),
        "dt": float(sc.dt),
        "step_length": float(sc.step_length),
        "d_max": float(sc.d_max),
        "bounds": np.asarray(sc.bounds, dtype=float).tolist(),
        "obstacles": [
            {"name": o.name, "vertices": np.asarray(o.vertices).tolist()} for o in sc.obstacles
        ],
        "forbidden": [
            {"name": f.name, "vertices": np.asarray(f.vertices).tolist()} for f in sc.forbidden
        ],
        "robots": robots,
        "compromised": int(ep.compromised),
        "takeover": int(ep.first_attempt),
        "positions": np.asarray(ep.positions, dtype=float).tolist(),
        "alarms": [
            {"t": int(t), "robot": ids[r], "point": np.asarray(p, dtype=float).tolist()}
            for (t, p), (_, r) in zip(alarms, dict.fromkeys(ep.alarms), strict=True)
        ],
        "intrusions": [
            {"t": int(k), "robot": ids[i], "point": np.asarray(p, dtype=float).tolist()}
            for (k, p), i in zip(intrusions, intruders, strict=True)
        ],
        "deviations": [d.to_dict() for d in ep.deviations],
    }


def viewer_html(ep: Episode, title: str | None = None) -> str:
    """The viewer page of ``ep`` (one self-contained HTML document)."""
    data = json.dumps(episode_data(ep, title), allow_nan=False, separators=(",", ":"))
    # inside <script>: no "</script>" or "<!--" can end it early ("<" is valid escaped JSON)
    data = data.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    page = TEMPLATE.read_text(encoding="utf-8")
    if page.count("__SECENV_EPISODE__") != 1:  # pragma: no cover - the shipped template
        raise RuntimeError(f"{TEMPLATE}: expected one __SECENV_EPISODE__ placeholder")
    return page.replace("__SECENV_EPISODE__", data)


def read_viewer(path: str | Path) -> dict[str, Any]:
    """The episode document (:func:`episode_data`) of a viewer page written by
    :func:`write_viewer`."""
    text = Path(path).read_text(encoding="utf-8")
    head = '<script id="episode" type="application/json">'
    start = text.find(head)
    end = text.find("</script>", start)
    if start < 0 or end < 0:
        raise ValueError(f"{path}: not a secenv episode viewer (no episode data)")
    data = json.loads(text[start + len(head) : end])
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} document")
    return data


def write_viewer(ep: Episode, path: str | Path, title: str | None = None) -> Path:
    """Write the viewer page of ``ep`` to ``path`` (atomically); returns ``path``."""
    path = Path(path)
    atomic_write_text(path, viewer_html(ep, title))
    return path
