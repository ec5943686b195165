"""Where the episodes run: in this process, a local process pool or Ray; the matrix of cells.

Cells are split into chunks of contiguous seeds; chunks return per-episode outcomes, merged in
seed order, so the metrics do not depend on the backend, the number of workers or the
chunking (for policies whose actions in an episode depend on that episode only).
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import sys
from collections.abc import Callable, Generator, Iterator, Mapping
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from secenv.errors import InputError
from secenv.evaluate.metrics import Cell, cell_metrics, with_service_ratios
from secenv.evaluate.rollout import Runs, merge, run_batch
from secenv.plan import Plan
from secenv.security import audit
from secenv.warmup import ensure_cached

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

Policy = Callable[[NDArray[np.float32]], NDArray[np.float64]]

PolicyFactory = Callable[[Plan], Policy]

Backend = Literal["process", "ray", "serial"]

BACKENDS = ("process", "ray", "serial")

#: Smallest chunk a cell is split into for the pools (episodes).
MIN_CHUNK = 50
#: Most episodes in a cell (``episodes``): more would run for days; checked before any work.
MAX_EPISODES = 10**8
#: Largest episode seed (numpy and the policies take seeds as 64-bit integers).
MAX_SEED = 2**63 - 1
#: Fewest episodes in a whole matrix (cells x episodes) for which ``workers=None`` starts the
#: process pool; a smaller matrix runs in this process. The episodes are batched, so a cell of
#: 1,000 scripted episodes is a fraction of a second, less than a pool costs to start
#: (forkserver, secenv imported and numba's cache loaded in every worker): ``secenv evaluate
#: configs/plans/thesis_4_5_1_admm.json`` (5 cells) took 7.8-8.1 s of CPU with a pool of 2
#: workers against 5.3-5.4 s in this process at 200 episodes, 8.9-9.1 s against 6.2-7.0 s at
#: 1,000, and less wall time too (2-core machine at load 8-10; docs/results/cold_start.md).
POOL_MIN_EPISODES = 20_000
#: Memory one batch of episodes may take (bytes, estimated from the positions it keeps): a
#: cell that would need more runs in chunks of contiguous seeds, in this process too.
BATCH_BYTES = 512 * 2**20


def max_batch(plan: Plan) -> int:
    """Most episodes of ``plan`` in one batch within :data:`BATCH_BYTES` (at least 1)."""
    sc = plan.scenario
    n_robots = sum(t.robots for t in sc.teams)
    per_episode = 64 * (sc.horizon + 1) * n_robots  # positions kept twice, float64 x 2, slack
    return max(1, BATCH_BYTES // per_episode)


def check_budget(episodes: object, seed: object) -> None:
    """``episodes`` in ``[1, MAX_EPISODES]`` and seeds ``seed .. seed + episodes - 1`` in
    ``[0, MAX_SEED]``: ``ValueError`` naming the one that is not, before any work."""
    from secenv.errors import check_int

    check_int("episodes", episodes, 1, MAX_EPISODES)
    check_int("seed", seed, 0, MAX_SEED)
    if seed + episodes - 1 > MAX_SEED:  # type: ignore[operator]
        raise InputError(
            f"seed + episodes - 1 must be at most {MAX_SEED} (episode seeds are seed, seed + 1, "
            "...)"
        )


def _serial(plan: Plan, factory: PolicyFactory, start: int, stop: int, defender: str) -> Runs:
    """Seeds ``start .. stop - 1`` in this process: one batch, or chunks of at most
    :func:`max_batch` episodes (a policy per chunk, as in the pools) merged in seed order."""
    size = max_batch(plan)
    if stop - start <= size:
        return run_batch(plan, factory(plan), range(start, stop), defender)
    return merge(
        [
            run_batch(plan, factory(plan), range(lo, min(lo + size, stop)), defender)
            for lo in range(start, stop, size)
        ]
    )


def evaluate_cell(
    plan: Plan,
    name: str,
    attacker: str,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    defender: str = "assign",
) -> Cell:
    """Run one cell in this process, in one batch (module docstring), and return its metrics.
    ``episodes`` and ``seed`` are checked first (:func:`check_budget`); a cell larger than
    :func:`max_batch` runs in chunks of contiguous seeds (``policy`` reseeded for each)."""
    check_budget(episodes, seed)
    runs = _serial(plan, lambda _: policy, seed, seed + episodes, defender)
    return cell_metrics(plan, name, attacker, runs, len(audit(plan).vulnerable))


#: The attacker name whose cells are the honest run of a plan (availability baseline).
HONEST = "honest"


class NeverEngage:
    """The honest attacker (never drives its robot): the availability baseline of
    :func:`evaluate` when the matrix has no ``honest`` attacker."""

    def __init__(self, plan: Plan) -> None:
        del plan

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.tile([0.0, 0.0, -1.0], (len(np.atleast_2d(obs)), 1))


def _chunk(plan: Plan, factory: PolicyFactory, start: int, stop: int, defender: str) -> Runs:
    """A chunk in a worker: build the policy there, torch on one thread, run seeds."""
    policy = factory(plan)
    if "torch" in sys.modules:  # imported by the policy (PPO): one thread per worker
        sys.modules["torch"].set_num_threads(1)
    return run_batch(plan, policy, range(start, stop), defender)


def _init_worker() -> None:
    """Worker processes: numerical libraries imported later use one thread."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"


@dataclass(frozen=True)
class _Task:
    cell: int
    plan: Plan
    factory: PolicyFactory
    start: int
    stop: int
    defender: str


def _chunks(n_cells: int, episodes: int, workers: int) -> int:
    """Chunks per cell: enough tasks to keep ``workers`` busy, none under MIN_CHUNK episodes."""
    want = math.ceil(workers / n_cells)
    return max(1, min(want, episodes // MIN_CHUNK))


def executor(workers: int) -> ProcessPoolExecutor:
    """A local process pool safe with torch: forkserver (spawn where there is none)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["secenv.evaluate"])
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)


def _process_pool(tasks: list[_Task], workers: int) -> Generator[tuple[int, Runs], None, None]:
    from concurrent.futures import as_completed

    for t in tasks:
        try:
            pickle.dumps(t.factory)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise InputError(
                f"attacker factory {t.factory!r} cannot be sent to worker processes ({exc}); "
                "use a class or a module-level function, or backend='serial'"
            ) from None
    # a cold numba cache is filled here, once, rather than by every worker at the same time
    # (interruptible: before the workers start); a warm one costs a look at its index files
    ensure_cached()
    pool = executor(min(workers, len(tasks)))
    try:
        with _interrupts_deferred():  # the submits start the worker processes
            futures = {
                pool.submit(_chunk, t.plan, t.factory, t.start, t.stop, t.defender): k
                for k, t in enumerate(tasks)
            }
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    except BaseException:  # Ctrl-C, SIGTERM, a failed chunk, or the caller stopped reading
        _stop(pool)
        raise
    pool.shutdown(wait=True)


@contextlib.contextmanager
def _interrupts_deferred() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait for the block to end, then act as they would have (main
    thread only). Interrupted while it started its worker processes (a second or so: the
    forkserver imports secenv first), a pool left one half started, which printed a
    traceback after this process had gone."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []

    def note(signum: int, frame: object) -> None:
        came.append(signum)

    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, note)
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for signum in dict.fromkeys(came):
            signal.raise_signal(signum)


def _stop(pool: ProcessPoolExecutor) -> None:
    """End ``pool`` now: chunks not started are cancelled, running ones end with their
    worker processes. (Leaving a ``with`` block, ``shutdown(wait=True)`` ran every chunk
    submitted to the end first: SIGTERM took minutes to end ``secenv evaluate``.)"""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for w in workers:
        if w.is_alive():
            w.terminate()
    for w in workers:
        w.join(timeout=2)


def _ray_pool(tasks: list[_Task], workers: int) -> Generator[tuple[int, Runs], None, None]:
    try:
        import ray
    except ImportError:
        raise InputError(
            "backend 'ray' needs Ray, which is not installed: pip install -e '.[ray]'"
        ) from None
    started = not ray.is_initialized()
    if started:  # a local Ray: its workers share this machine's numba cache
        ensure_cached()
        ray.init(
            num_cpus=workers,
            include_dashboard=False,
            ignore_reinit_error=True,
            log_to_driver=False,
        )
    try:
        remote = ray.remote(num_cpus=1)(_ray_chunk)
        plans = {id(t.plan): ray.put(t.plan) for t in tasks}  # one copy per plan
        refs = {
            remote.remote(plans[id(t.plan)], t.factory, t.start, t.stop, t.defender): k
            for k, t in enumerate(tasks)
        }
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)
    finally:
        if started:
            ray.shutdown()


def _ray_chunk(plan: Plan, factory: PolicyFactory, start: int, stop: int, defender: str) -> Runs:
    """:func:`_chunk` in a Ray worker (thread limits as in the process pool)."""
    _init_worker()
    return _chunk(plan, factory, start, stop, defender)


def default_workers(backend: Backend) -> int:
    """Workers when none are given: this machine's CPUs, or a running Ray cluster's."""
    if backend == "ray" and "ray" in sys.modules and sys.modules["ray"].is_initialized():
        return max(1, int(sys.modules["ray"].cluster_resources().get("CPU", 1)))
    return os.cpu_count() or 1


def matrix_workers(backend: Backend, workers: int | None, n_episodes: int) -> int:
    """Workers for a matrix of ``n_episodes`` episodes in all (cells x episodes): ``workers``
    where given; else 1 (this process) for the process backend below
    :data:`POOL_MIN_EPISODES`, and :func:`default_workers` otherwise."""
    if workers is not None:
        return int(workers)
    if backend == "process" and n_episodes < POOL_MIN_EPISODES:
        return 1
    return default_workers(backend)


def evaluate(
    plans: Mapping[str, Plan],
    attackers: Mapping[str, PolicyFactory],
    episodes: int = 1000,
    seed: int = 0,
    progress: Callable[[Cell], None] | None = None,
    backend: Backend = "process",
    workers: int | None = None,
    chunk_size: int | None = None,
    defender: str = "assign",
) -> list[Cell]:
    """The whole matrix, plan-major; ``progress`` is called after every cell (as it finishes).

    Availability: every cell's ``service_ratio`` is its tasks served per episode over the
    honest attacker's on the same plan and seeds; without an attacker named ``honest`` in
    ``attackers`` the honest run is measured too (:class:`NeverEngage`, its cells not
    returned, but passed to ``progress``).

    ``backend`` and ``workers`` (default: :func:`matrix_workers`: in this process for a
    matrix of fewer than :data:`POOL_MIN_EPISODES` episodes, else :func:`default_workers`) as
    in the module docstring; ``workers=1`` with the process backend runs in this process, like
    ``serial``.
    ``chunk_size``: at most this many episodes per chunk for the pools, split evenly
    (default: just enough chunks to give
    every worker one, none under :data:`MIN_CHUNK` episodes; a cell is one batch otherwise,
    which is fastest). Whatever the backend, no batch holds more than :func:`max_batch`
    episodes (memory); ``episodes`` and ``seed`` are checked first (:func:`check_budget`).
    """
    if isinstance(episodes, int) and episodes < 1:
        raise ValueError("episodes must be >= 1")
    if isinstance(seed, int) and seed < 0:
        raise ValueError("seed must be >= 0 (episode seeds are seed .. seed + episodes - 1)")
    check_budget(episodes, seed)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    added = HONEST not in attackers  # the honest run is measured for the service ratios
    if added:
        attackers = {**attackers, HONEST: NeverEngage}
    keys = [(p, a) for p in plans for a in attackers]
    workers = matrix_workers(backend, workers, len(keys) * episodes)
    if workers < 1:
        raise ValueError("workers must be >= 1")
    vulnerable: dict[str, int] = {}

    def availability(cells: list[Cell]) -> list[Cell]:
        honest = {c.plan: c for c in cells if c.attacker == HONEST}
        out = with_service_ratios(cells, honest)
        return [c for c in out if not (added and c.attacker == HONEST)]

    def finish(k: int, runs: Runs) -> Cell:
        pname, aname = keys[k]
        if pname not in vulnerable:
            vulnerable[pname] = len(audit(plans[pname]).vulnerable)
        cell = cell_metrics(plans[pname], pname, aname, runs, vulnerable[pname])
        if progress is not None:
            progress(cell)
        return cell

    if backend == "serial" or (backend == "process" and workers == 1):
        return availability(
            [
                finish(k, _serial(plans[p], attackers[a], seed, seed + episodes, defender))
                for k, (p, a) in enumerate(keys)
            ]
        )
    if chunk_size is not None and chunk_size < 1:
        raise ValueError("chunk_size must be >= 1")
    per_cell = (
        _chunks(len(keys), episodes, workers)
        if chunk_size is None
        else math.ceil(episodes / chunk_size)
    )
    # no chunk larger than one batch may be (memory), whatever the number of workers
    per_cell = max(per_cell, math.ceil(episodes / min(max_batch(plans[p]) for p in plans)))
    bounds = np.linspace(seed, seed + episodes, per_cell + 1).round().astype(int)
    tasks = [
        _Task(k, plans[p], attackers[a], int(lo), int(hi), defender)
        for k, (p, a) in enumerate(keys)
        for lo, hi in pairwise(bounds.tolist())
    ]
    pool = _ray_pool if backend == "ray" else _process_pool
    parts: dict[int, dict[int, Runs]] = {k: {} for k in range(len(keys))}
    cells: dict[int, Cell] = {}
    with contextlib.closing(pool(tasks, workers)) as results:  # stopped at once on any error
        for i, runs in results:
            t = tasks[i]
            parts[t.cell][t.start] = runs
            if len(parts[t.cell]) == per_cell:
                merged = merge([parts[t.cell][s] for s in sorted(parts[t.cell])])
                cells[t.cell] = finish(t.cell, merged)
    return availability([cells[k] for k in range(len(keys))])
