"""The CE monitor's event check, compiled once by numba, for every batch.

:func:`failed_events` measures every event due at each entry's own step, whether the batch
moves in lockstep (a vector env reset together, a single env) or its entries sit at different
steps (entries reset at different times): one loop serves both (what it replaced:
``docs/results/kernels.md``).

Events due are a table sorted by step (:class:`secenv.sim.monitor.EventTable`): the events of
step ``t`` are rows ``start[t]:start[t + 1]``.
"""

from __future__ import annotations

import math

import numpy as np

from secenv.geometry.kernels import jit


@jit
def failed_events(  # pragma: no cover - compiled
    start, robot, centre_robot, pair, fixed, limit, watcher, pos, t, compromised
):
    """The failed checks at each entry's step: ``(entry, row, distance)`` arrays, entry-major
    then by row (robot-major).

    ``pos`` ``(B, N, 2)``, ``t`` ``(B,)``, ``compromised`` ``(B,)`` (robot index or -1). A
    row's centre is its verifier's actual position (``pair``) or a fixed point; it fails when
    the robot is farther than ``limit`` from it and its watcher (the verifier, -2 for fixed
    centres) is not the compromised robot (a compromised verifier reports no failure).
    """
    n_t = start.shape[0] - 1
    total = 0
    for b in range(pos.shape[0]):
        if 0 <= t[b] < n_t:
            total += start[t[b] + 1] - start[t[b]]
    entry = np.empty(total, dtype=np.int64)
    row = np.empty(total, dtype=np.int64)
    dist = np.empty(total)
    m = 0
    for b in range(pos.shape[0]):
        tb = t[b]
        if tb < 0 or tb >= n_t:
            continue
        for k in range(start[tb], start[tb + 1]):
            if pair[k]:
                cx, cy = pos[b, centre_robot[k], 0], pos[b, centre_robot[k], 1]
            else:
                cx, cy = fixed[k, 0], fixed[k, 1]
            dx, dy = pos[b, robot[k], 0] - cx, pos[b, robot[k], 1] - cy
            d = math.sqrt(dx * dx + dy * dy)
            if d > limit[k] and watcher[k] != compromised[b]:
                entry[m], row[m], dist[m] = b, k, d
                m += 1
    return entry[:m], row[:m], dist[:m]
