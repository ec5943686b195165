"""Metrics of a cell (a plan against an attacker) from its episodes' outcomes, with Wilson
95% intervals for the proportions (the package docstring lists them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from secenv.evaluate.rollout import Episode, Runs
from secenv.plan import Plan


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95% by default), from scipy
    (``binomtest(k, n).proportion_ci(method="wilson")``); ``(0, 1)`` when ``n`` is 0."""
    if n == 0:
        return (0.0, 1.0)
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


@dataclass(frozen=True)
class Cell:
    """Metrics of one (plan, attacker) cell; see the module docstring.

    ``example`` (not a metric: left out of comparisons and of the CSV) is the cell's example
    episode.
    """

    plan: str
    attacker: str
    episodes: int
    undetected: float
    undetected_ci: tuple[float, float]
    attempt: float
    detected: float
    detected_ci: tuple[float, float]
    detected_before: float
    detected_after: float
    time_to_detection: float
    false_alarm: float
    false_alarm_ci: tuple[float, float]
    info_softmin: float
    info_min: float
    tasks_served: float
    tasks_served_ci: tuple[float, float]
    #: tasks served under this attacker / under the honest attacker, same plan and seeds
    #: (availability; NaN until :func:`with_service_ratios` sets it, when the honest run
    #: served none, and in pooled cells)
    service_ratio: float
    vulnerable_windows: int
    example: Episode | None = field(default=None, compare=False, repr=False)

    def metrics(self) -> dict[str, Any]:
        """The metric fields (everything but ``example``), in order."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "example"}


def mean_ci(x: np.ndarray, z: float = 1.959963984540054) -> tuple[float, float]:
    """Normal-approximation 95% interval of the mean of per-episode values ``x``."""
    n = len(x)
    if n < 2:
        return (float("nan"), float("nan"))
    half = z * float(np.std(x, ddof=1)) / math.sqrt(n)
    m = float(np.mean(x))
    return (m - half, m + half)


def with_service_ratios(cells: list[Cell], honest: dict[str, Cell]) -> list[Cell]:
    """``cells`` with ``service_ratio`` set: each cell's tasks served per episode over the
    honest run's (``honest``: the honest cell per plan name) on the same plan and seeds."""
    out = []
    for c in cells:
        h = honest.get(c.plan)
        ratio = (
            c.tasks_served / h.tasks_served
            if h is not None and h.episodes == c.episodes and h.tasks_served > 0
            else float("nan")
        )
        out.append(replace(c, service_ratio=ratio))
    return out


def pick_example(runs: Runs) -> Episode:
    """The first undetected intrusion, else detected attack, else attempt, else episode."""
    ex = runs.examples
    for good in (
        lambda e: e.undetected,
        lambda e: e.detected,
        lambda e: e.first_attempt >= 0,
    ):
        hit = next((e for e in ex if good(e)), None)
        if hit is not None:
            return hit
    return ex[0]


def cell_metrics(plan: Plan, name: str, attacker: str, runs: Runs, vulnerable: int) -> Cell:
    """A cell's metrics from its per-episode outcomes (what undetected, detected, before,
    after and false alarm mean is the core's: :class:`secenv.sim.core.Outcome`)."""
    n = len(runs.undetected)
    detected, false_alarm, undetected = runs.detected, runs.false_alarm, runs.undetected
    ttd = (runs.caught_at - runs.first_attempt)[detected]
    return Cell(
        plan=name,
        attacker=attacker,
        episodes=n,
        undetected=float(undetected.mean()),
        undetected_ci=wilson(int(undetected.sum()), n),
        attempt=float(runs.attempted.mean()),
        detected=float(detected.mean()),
        detected_ci=wilson(int(detected.sum()), n),
        detected_before=float(runs.detected_before.mean()),
        detected_after=float(runs.detected_after.mean()),
        time_to_detection=float(ttd.mean()) if ttd.size else float("nan"),
        false_alarm=float(false_alarm.mean()),
        false_alarm_ci=wilson(int(false_alarm.sum()), n),
        info_softmin=float(np.mean(runs.info_softmin)),
        info_min=float(np.mean(runs.info_min)),
        tasks_served=float(runs.served.mean()),
        tasks_served_ci=mean_ci(runs.served),
        service_ratio=float("nan"),
        vulnerable_windows=vulnerable,
        example=replace(pick_example(runs), plan=plan),
    )


def pooled(cells: list[Cell], label: str) -> list[Cell]:
    """One cell per attacker over every plan of ``cells``: episodes pooled, rates and Wilson
    intervals of the pooled counts, means weighted by episodes (time to detection by detected
    episodes), vulnerable windows summed; ``plan`` is ``label``."""
    out = []
    for attacker in dict.fromkeys(c.attacker for c in cells):
        mine = [c for c in cells if c.attacker == attacker]
        n = sum(c.episodes for c in mine)

        def count(rate: str, mine: list[Cell] = mine) -> int:
            return sum(round(getattr(c, rate) * c.episodes) for c in mine)

        def mean(metric: str, mine: list[Cell] = mine, n: int = n) -> float:
            return sum(getattr(c, metric) * c.episodes for c in mine) / n

        k_und, k_det, k_fa = count("undetected"), count("detected"), count("false_alarm")
        det = [(c.time_to_detection, round(c.detected * c.episodes)) for c in mine]
        det = [(t, k) for t, k in det if k and not math.isnan(t)]
        ttd = sum(t * k for t, k in det) / sum(k for _, k in det) if det else float("nan")
        out.append(
            Cell(
                plan=label,
                attacker=attacker,
                episodes=n,
                undetected=k_und / n,
                undetected_ci=wilson(k_und, n),
                attempt=mean("attempt"),
                detected=k_det / n,
                detected_ci=wilson(k_det, n),
                detected_before=mean("detected_before"),
                detected_after=mean("detected_after"),
                time_to_detection=ttd,
                false_alarm=k_fa / n,
                false_alarm_ci=wilson(k_fa, n),
                info_softmin=mean("info_softmin"),
                info_min=mean("info_min"),
                tasks_served=mean("tasks_served"),
                tasks_served_ci=(float("nan"), float("nan")),
                service_ratio=float("nan"),  # per plan only
                vulnerable_windows=sum(c.vulnerable_windows for c in mine),
            )
        )
    return out
