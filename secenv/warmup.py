"""Compile every numba kernel once, ahead of the first real run (``secenv warmup``).

The hot loops (:mod:`secenv.geometry.kernels`, :mod:`secenv.control.kernels`,
:mod:`secenv.sim.kernels`, the relative attacker view of :mod:`secenv.env.relative`) are
compiled by numba on their first call and cached on disk, in ``__pycache__`` next to their
modules (or under ``NUMBA_CACHE_DIR`` where it is set; in numba's
user cache where the package folder is read-only). A fresh install has no cache, so the first
``secenv evaluate`` compiled in each of its worker processes at once: 51.6 s against 4.9 s
warm in the report of issue 34. :func:`warm` runs the library's own calls of every kernel on
small inputs, in this process, so that numba compiles each one with the argument types the
library gives it and writes the cache; later processes, pool workers included, load it.

Two places use it: ``make venv`` runs ``secenv warmup`` once after installing, and the process
and Ray pools of :func:`secenv.evaluate.evaluate` call :func:`ensure_cached` before they start
their workers, so that a pool on a cache nobody warmed compiles once, in the parent, rather
than once per worker at the same time. Measured by ``benchmarks/cold_start.py`` (``secenv
evaluate configs/plans/thesis_4_5_1_admm.json --episodes 200``, 2 workers, each case on a fresh
``NUMBA_CACHE_DIR``; "before" is the code without this module) on this repository's shared
2-core machine, three runs on 2026-12-22, each column one run (the load varied):

==========================  ===============  ===============  ===============
first run / second run      run 1, load 4-6  run 2, load ~2   run 3, load ~2
==========================  ===============  ===============  ===============
before                      74.4 s / 22.8 s  24.0 s / 8.4 s   45.8 s / 13.9 s
pool's ensure_cached alone  48.7 s / 20.2 s  23.3 s / 9.4 s   29.4 s / 12.4 s
after ``secenv warmup``     15.7 s / 19.0 s  8.7 s / 6.6 s    12.3 s / 14.3 s
``secenv warmup`` itself    25.4 s           15.2 s           21.2 s
==========================  ===============  ===============  ===============

After ``secenv warmup`` the first run is a warm one. The pool's warm-up helps where the cores
are busy (one compile rather than two competing), less on idle ones. Since then a matrix that
small runs in one process (:func:`secenv.evaluate.matrix_workers`): the first run after
``secenv warmup`` takes 5.5-5.6 s of CPU against 9.0-9.4 s with the pool
(``docs/results/cold_start.md``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

#: the modules that hold the compiled kernels
KERNEL_MODULES = (
    *("secenv.geometry.kernels", "secenv.control.kernels", "secenv.sim.kernels"),
    "secenv.env.relative",
)
#: the plan the evaluation kernels are warmed on (a shipped plan: runs from a wheel)
PLAN = "thesis_4_5_1_admm"
#: the kernels the library calls from Python (the others are compiled into them): numba's
#: cache holds these once :func:`warm` has run
ENTRY_KERNELS = (
    *("secenv.geometry.kernels.entries_all", "secenv.geometry.kernels.first_contact"),
    *("secenv.geometry.kernels.closest_all", "secenv.geometry.kernels.depth_all"),
    *("secenv.control.kernels.certify", "secenv.control.kernels.project_rows"),
    *("secenv.control.kernels.boxes_of", "secenv.control.kernels.certify_plan"),
    "secenv.sim.kernels.failed_events",
    "secenv.env.relative._relative_rows",
)


@dataclass(frozen=True)
class WarmupReport:
    """What :func:`warm` did: the signatures of the kernels it called (``module.name``; a
    kernel called only from other kernels is compiled into them and lists none when its
    callers came from the cache), and the time it took."""

    signatures: dict[str, tuple[str, ...]]
    seconds: float

    @property
    def compiled(self) -> int:
        """Signatures compiled or loaded in this process."""
        return sum(map(len, self.signatures.values()))


def kernel_modules() -> list[ModuleType]:
    import importlib

    return [importlib.import_module(m) for m in KERNEL_MODULES]


def signatures() -> dict[str, tuple[str, ...]]:
    """Every kernel of :data:`KERNEL_MODULES` (by ``module.name``) with the signatures
    compiled or loaded from the cache in this process so far."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for mod in kernel_modules():
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == mod.__name__:
                out[f"{mod.__name__}.{name}"] = tuple(sorted(map(str, obj.signatures)))
    return out


class _Drive:
    """An attacker that engages from the first step, driving east (alarms, intrusions)."""

    def __init__(self, plan: object = None) -> None:
        del plan

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.tile([1.0, 0.2, 1.0], (len(np.atleast_2d(obs)), 1))


def warm() -> WarmupReport:
    """Compile (or load from the cache) every kernel with the library's argument types."""
    start = time.perf_counter()
    from secenv.control.cbf import certify_commands
    from secenv.control.qp2d import project
    from secenv.env.batched import BatchedEnv
    from secenv.env.relative import RelativeView
    from secenv.evaluate.rollout import run_batch
    from secenv.geometry.polygon import ConvexPolygon
    from secenv.geometry.polygon_set import PolygonSet
    from secenv.plan import load_plan
    from secenv.security import audit

    plan = load_plan(PLAN)
    # the episode path: dynamics, CBF filter, the monitor's checks, the defender's certified
    # deviations (the assign defender sends spare robots), an attacker that drives its robot
    run_batch(plan, _Drive(), [0, 1])
    run_batch(plan, _Drive(), [2], defender="track")
    audit(plan)
    # the relative attacker view (attacker_view=k on a plan family, observation="relative")
    obs = BatchedEnv(plan=plan, batch_size=1, attacker_view=1).reset([0]).attacker_obs
    RelativeView(plan, 1)(obs)
    # the public per-robot filter and QP, and the polygon queries the sim does not ask
    box = ConvexPolygon("warmup", np.array([[1.0, -1.0], [2.0, -1.0], [2.0, 1.0], [1.0, 1.0]]))
    pos = np.array([[0.5, 0.0], [5.0, 5.0]])
    u = np.array([[1.0, 0.0], [0.0, 1.0]])
    certify_commands(pos, u, pos + 2.0, np.array([3.0, 3.0]), np.array([True, False]), 0.6, [box])
    project(np.zeros(2), np.zeros((1, 2)), np.ones(1), np.array([[1.0, 0.0]]), np.ones(1))
    PolygonSet([box]).depth(pos)
    return WarmupReport(signatures(), time.perf_counter() - start)


def _dispatcher(name: str) -> object:
    import importlib

    module, _, attr = name.rpartition(".")
    return getattr(importlib.import_module(module), attr)


def is_cached() -> bool:
    """Whether numba's cache holds a usable entry (same source file, same numba) for every
    kernel of :data:`ENTRY_KERNELS`: a test of the index files, nothing is compiled or loaded.
    An entry for another machine passes it (numba then compiles as before)."""
    try:
        return all(
            bool(_dispatcher(k)._cache._cache_file._load_index())  # type: ignore[attr-defined]
            for k in ENTRY_KERNELS
        )
    except Exception:  # numba's cache internals moved: take it as cold (warming is harmless)
        return False


def ensure_cached() -> WarmupReport | None:
    """:func:`warm` where :func:`is_cached` says the cache is cold (its report), else nothing
    (``None``)."""
    return None if is_cached() else warm()


def cache_dirs() -> list[str]:
    """Where numba keeps the kernels' cache (one folder per kernel module)."""
    from numba.core.caching import FunctionCache

    out = []
    for mod in kernel_modules():
        for obj in vars(mod).values():
            py_func = getattr(obj, "py_func", None)
            if py_func is not None and py_func.__module__ == mod.__name__:
                out.append(FunctionCache(py_func)._cache_path)
                break
    return out
