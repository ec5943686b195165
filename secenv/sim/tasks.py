"""Online tasks (Ch. 6): arrivals, service and expiry, batched over environments.

All arrivals of an episode are drawn at reset (scripted list, or a seeded Poisson process with
``rate`` arrivals per step, uniform in ``area``), so an episode is reproducible from its seed and
stepping does no sampling. A task is *active* from its arrival step until it is served (any robot
within its radius at a step) or expires (``lifetime`` steps after arrival).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from secenv.scenario import PoissonTasks, Scenario, ScriptedTasks

PADDING, PENDING, ACTIVE, SERVED, EXPIRED = -1, 0, 1, 2, 3


@dataclass
class TaskState:
    """Tasks of every batch entry, padded to a common count ``M``."""

    position: NDArray[np.float64]  # (B, M, 2)
    radius: NDArray[np.float64]  # (B, M)
    appear: NDArray[np.int64]  # (B, M)
    expire: NDArray[np.int64]  # (B, M), step at which an unserved task disappears
    status: NDArray[np.int8]  # (B, M)
    served_by: NDArray[np.int64]  # (B, M) robot index or -1
    served_at: NDArray[np.int64]  # (B, M) step or -1

    def repeat(self, b: int) -> TaskState:
        """A new state with every entry's tasks repeated ``b`` times (a copy)."""
        return TaskState(*(getattr(self, f.name).repeat(b, axis=0) for f in fields(self)))


def _draw(
    scenario: Scenario, rng: np.random.Generator | None
) -> list[tuple[int, float, float, float, int]]:
    """One episode's tasks as ``(t, x, y, radius, lifetime)`` (``rng``: Poisson arrivals only)."""
    spec = scenario.tasks
    never = scenario.horizon + 1
    if spec is None:
        return []
    if isinstance(spec, ScriptedTasks):
        return [
            (it.t, it.position[0], it.position[1], it.radius, it.lifetime or never)
            for it in spec.items
        ]
    assert isinstance(spec, PoissonTasks) and rng is not None
    (x0, y0), (x1, y1) = spec.area if spec.area is not None else scenario.bounds
    out = []
    for t in range(1, scenario.horizon + 1):
        for _ in range(rng.poisson(spec.rate)):
            out.append((t, rng.uniform(x0, x1), rng.uniform(y0, y1), spec.radius, spec.lifetime))
    return out


def sample_tasks(scenario: Scenario, seeds: list[int]) -> TaskState:
    """Every entry's tasks for a new episode (seeded Poisson arrivals: from each entry's seed).

    Without tasks, or with a scripted list, no generator is built: every entry gets the same
    tasks, laid out for the whole batch at once.
    """
    if not isinstance(scenario.tasks, PoissonTasks):
        return _layout([_draw(scenario, None)]).repeat(len(seeds))
    return _layout([_draw(scenario, np.random.default_rng(s)) for s in seeds])


def _layout(drawn: list[list[tuple[int, float, float, float, int]]]) -> TaskState:
    """Drawn tasks as a padded :class:`TaskState`."""
    b, m = len(drawn), max([len(d) for d in drawn] + [0])
    st = TaskState(
        position=np.zeros((b, m, 2)),
        radius=np.zeros((b, m)),
        appear=np.zeros((b, m), dtype=np.int64),
        expire=np.zeros((b, m), dtype=np.int64),
        status=np.full((b, m), PADDING, dtype=np.int8),
        served_by=np.full((b, m), -1, dtype=np.int64),
        served_at=np.full((b, m), -1, dtype=np.int64),
    )
    for i, tasks in enumerate(drawn):
        for j, (t, x, y, r, life) in enumerate(tasks):
            st.position[i, j] = (x, y)
            st.radius[i, j] = r
            st.appear[i, j] = t
            st.expire[i, j] = t + life
            st.status[i, j] = PENDING
    return st


def update_tasks(
    st: TaskState, pos: NDArray[np.float64], t: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """Advance tasks to step ``t`` (``(B,)``) given robot positions ``(B, N, 2)``.

    Arrivals first, then service, then expiry. Returns the mask ``(B, M)`` of tasks served now.
    """
    if not st.status.shape[1]:
        return np.zeros(st.status.shape, dtype=bool)
    tt = t[:, None]
    st.status[(st.status == PENDING) & (st.appear <= tt)] = ACTIVE
    active = st.status == ACTIVE
    dist = np.linalg.norm(pos[:, None, :, :] - st.position[:, :, None, :], axis=-1)  # (B, M, N)
    near = dist <= st.radius[..., None]
    served = active & near.any(axis=-1)
    st.status[served] = SERVED
    st.served_by[served] = np.argmax(near, axis=-1)[served]
    st.served_at[served] = np.broadcast_to(tt, served.shape)[served]
    st.status[(st.status == ACTIVE) & (st.expire <= tt)] = EXPIRED
    return served
