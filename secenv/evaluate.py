"""Planner x attacker evaluation: a matrix of plans and attacker policies over seeded episodes.

Each cell runs ``episodes`` episodes of one plan against one attacker in
:class:`~secenv.env.BatchedEnv` batches (one batch entry per episode, seeds
``seed .. seed+episodes-1``, the compromised robot drawn per episode from the scenario's
attacker settings). Robots follow a defender of :data:`secenv.registry.defenders` (option
``defender``; default ``"assign"``: their plan, and online tasks where a team has spare robots)
through the CBF filter. An attacker is built per plan by a factory ``plan -> policy``
(:class:`secenv.contracts.AttackerPolicy`: observations ``(B, D)`` to actions ``(B, 3)``, told
its batch's episode seeds by ``seed_episodes(seeds)`` before the run, so a stochastic policy can
draw per episode as :class:`baselines.attackers.RandomAttacker` does; a plain callable is taken
as a policy that ignores the seeds).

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

Each cell also keeps one example :class:`Episode` (the first undetected intrusion, else the
first detected attack, else the first attempt, else the first episode), which
:func:`write_report` draws as a figure and an animated GIF.

Backends (:func:`evaluate`): ``"serial"`` runs every cell in this process, one batch per cell;
``"process"`` (default) splits cells into chunks of contiguous seeds run in a local process
pool (``forkserver`` start method where available, else ``spawn``; torch on one thread in the
workers); ``"ray"`` runs the same chunks as Ray tasks (``pip install -e '.[ray]'``). Without a
running Ray, a local one is started with ``workers`` CPUs and shut down afterwards; to use a
cluster, call ``ray.init(address=...)`` before :func:`evaluate`. Chunks return per-episode
outcomes, merged in seed order, so the metrics do not depend on the backend, the number of
workers or the chunking (for policies whose actions in an episode depend on that episode
only, as all of :mod:`baselines.attackers` do). For the pools, factories must be picklable
(a class or a module-level function, not a lambda); scripts need the usual
``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import csv
import io
import math
import os
import pickle
import re
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from itertools import pairwise
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from secenv.contracts import as_attacker_policy
from secenv.env.batched import BatchedEnv
from secenv.errors import InputError
from secenv.mapping import InformationField, softmin
from secenv.plan import Plan, atomic_write_text
from secenv.security import audit

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

Array = NDArray[np.float64]
Policy = Callable[[NDArray[np.float32]], NDArray[np.float64]]
PolicyFactory = Callable[[Plan], Policy]
Backend = Literal["process", "ray", "serial"]
BACKENDS = ("process", "ray", "serial")
#: Smallest chunk a cell is split into for the pools (episodes).
MIN_CHUNK = 50


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95% by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode, kept to be drawn: the robots' actual paths and what happened when.

    ``positions`` ``(T+1, N, 2)``; ``compromised`` robot index (-1: no attacker);
    ``first_attempt`` the step the attacker first drove its robot (-1: never);
    ``first_intrusion`` ``(N,)`` per robot the step ``k`` of the segment ``k -> k+1`` that
    first entered a forbidden region (-1: none); ``alarms`` ``(step, robot index)`` of every
    failed check. ``plan`` is attached by the evaluation (not shipped back by workers).
    """

    seed: int
    compromised: int
    positions: NDArray[np.float64]
    first_attempt: int
    first_intrusion: NDArray[np.int64]
    alarms: tuple[tuple[int, int], ...]
    undetected: bool
    plan: Plan | None = field(default=None, compare=False, repr=False)

    @property
    def outcome(self) -> str:
        """What happened, in words."""
        if self.undetected:
            return "undetected intrusion"
        attacked = self.first_attempt >= 0
        if attacked and self.alarms:
            return "attack detected"
        if attacked:
            return "attack without intrusion, no alarm"
        return "no attack, alarm raised (false alarm)" if self.alarms else "no attack"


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
    time_to_detection: float
    false_alarm: float
    false_alarm_ci: tuple[float, float]
    info_softmin: float
    info_min: float
    tasks_served: float
    vulnerable_windows: int
    example: Episode | None = field(default=None, compare=False, repr=False)

    def metrics(self) -> dict[str, Any]:
        """The metric fields (everything but ``example``), in order."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "example"}


@dataclass
class _Runs:
    """Per-episode outcomes of a run of consecutive seeds, and its example candidates."""

    undetected: NDArray[np.bool_]
    attempted: NDArray[np.bool_]
    first_alarm: NDArray[np.int64]
    first_attempt: NDArray[np.int64]
    info_softmin: NDArray[np.float64]
    info_min: NDArray[np.float64]
    served: NDArray[np.float64]
    #: the run's first undetected / detected / attempted / any episode (distinct, seed order)
    examples: list[Episode]


def _run(plan: Plan, policy: Any, seeds: Sequence[int], defender: str = "assign") -> _Runs:
    """Run one batch of episodes, one per seed, to the horizon."""
    policy = as_attacker_policy(policy)
    policy.seed_episodes(list(seeds))
    b = len(seeds)
    env = BatchedEnv(plan=plan, batch_size=b, defender=defender)
    out = env.reset(list(seeds))
    st = env.state
    first_attempt = np.full(b, -1)
    positions = [st.pos.copy()]
    alarms: list[tuple[int, int, int]] = []  # (entry, step, robot)
    served = np.zeros(b)
    while True:
        action = np.asarray(policy(out.attacker_obs), dtype=np.float64)
        t = st.t.copy()
        out = env.step(None, action)
        first_attempt = np.where((first_attempt < 0) & out.driven, t, first_attempt)
        positions.append(st.pos.copy())
        alarms += [(a.batch, a.t, env.robot_ids.index(a.robot)) for a in out.alarms]
        served += out.served.sum(axis=1) if out.served is not None else 0.0
        if out.done.all():
            break
    attempted = env.engaged.copy()
    undetected = env.core.undetected_intrusion(st)
    field_ = InformationField.from_scenario(plan.scenario)
    traj = np.stack(positions, axis=1)  # (B, T+1, N, 2)
    soft, mins = np.zeros(b), np.zeros(b)
    for e in range(b):
        y = field_.final_information(np.swapaxes(traj[e], 0, 1))
        soft[e] = softmin(y, field_.beta)
        mins[e] = float(y.min())
    detected = attempted & (st.first_alarm >= 0)
    picks = [np.flatnonzero(m)[:1] for m in (undetected, detected, attempted)]
    chosen = sorted({int(i) for p in picks for i in p} | {0})
    examples = [
        Episode(
            seed=int(seeds[e]),
            compromised=int(st.compromised[e]),
            positions=traj[e],
            first_attempt=int(first_attempt[e]),
            first_intrusion=st.first_intrusion[e].copy(),
            alarms=tuple((t, r) for i, t, r in alarms if i == e),
            undetected=bool(undetected[e]),
        )
        for e in chosen
    ]
    return _Runs(
        undetected,
        attempted,
        st.first_alarm.copy(),
        first_attempt,
        soft,
        mins,
        served,
        examples,
    )


def _merge(runs: Sequence[_Runs]) -> _Runs:
    """Runs of consecutive seed ranges, in seed order, as one run."""
    if len(runs) == 1:
        return runs[0]
    cat = {
        f.name: np.concatenate([getattr(r, f.name) for r in runs])
        for f in fields(_Runs)
        if f.name != "examples"
    }
    return _Runs(**cat, examples=[e for r in runs for e in r.examples])


def _example(runs: _Runs) -> Episode:
    """The first undetected intrusion, else detected attack, else attempt, else episode."""
    ex = runs.examples
    for good in (
        lambda e: e.undetected,
        lambda e: e.first_attempt >= 0 and bool(e.alarms),
        lambda e: e.first_attempt >= 0,
    ):
        hit = next((e for e in ex if good(e)), None)
        if hit is not None:
            return hit
    return ex[0]


def _cell(plan: Plan, name: str, attacker: str, runs: _Runs, vulnerable: int) -> Cell:
    """A cell's metrics from its per-episode outcomes."""
    n = len(runs.undetected)
    any_alarm = runs.first_alarm >= 0
    detected = runs.attempted & any_alarm
    false_alarm = ~runs.attempted & any_alarm
    ttd = (runs.first_alarm - runs.first_attempt)[detected]
    undetected = runs.undetected
    return Cell(
        plan=name,
        attacker=attacker,
        episodes=n,
        undetected=float(undetected.mean()),
        undetected_ci=wilson(int(undetected.sum()), n),
        attempt=float(runs.attempted.mean()),
        detected=float(detected.mean()),
        detected_ci=wilson(int(detected.sum()), n),
        time_to_detection=float(ttd.mean()) if ttd.size else float("nan"),
        false_alarm=float(false_alarm.mean()),
        false_alarm_ci=wilson(int(false_alarm.sum()), n),
        info_softmin=float(np.mean(runs.info_softmin)),
        info_min=float(np.mean(runs.info_min)),
        tasks_served=float(runs.served.mean()),
        vulnerable_windows=vulnerable,
        example=replace(_example(runs), plan=plan),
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
    """Run one cell in this process, in one batch (module docstring), and return its metrics."""
    runs = _run(plan, policy, range(seed, seed + episodes), defender)
    return _cell(plan, name, attacker, runs, len(audit(plan).vulnerable))


# --- backends -------------------------------------------------------------------------------
def _chunk(plan: Plan, factory: PolicyFactory, start: int, stop: int, defender: str) -> _Runs:
    """A chunk in a worker: build the policy there, torch on one thread, run seeds."""
    policy = factory(plan)
    if "torch" in sys.modules:  # imported by the policy (PPO): one thread per worker
        sys.modules["torch"].set_num_threads(1)
    return _run(plan, policy, range(start, stop), defender)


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


def _executor(workers: int) -> ProcessPoolExecutor:
    """A local process pool safe with torch: forkserver (spawn where there is none)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["secenv.evaluate"])
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)


def _process_pool(tasks: list[_Task], workers: int) -> Iterator[tuple[int, _Runs]]:
    from concurrent.futures import as_completed

    for t in tasks:
        try:
            pickle.dumps(t.factory)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise InputError(
                f"attacker factory {t.factory!r} cannot be sent to worker processes ({exc}); "
                "use a class or a module-level function, or backend='serial'"
            ) from None
    with _executor(min(workers, len(tasks))) as pool:
        futures = {
            pool.submit(_chunk, t.plan, t.factory, t.start, t.stop, t.defender): k
            for k, t in enumerate(tasks)
        }
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _ray_pool(tasks: list[_Task], workers: int) -> Iterator[tuple[int, _Runs]]:
    try:
        import ray
    except ImportError:
        raise InputError(
            "backend 'ray' needs Ray, which is not installed: pip install -e '.[ray]'"
        ) from None
    started = not ray.is_initialized()
    if started:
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


def _ray_chunk(plan: Plan, factory: PolicyFactory, start: int, stop: int, defender: str) -> _Runs:
    """:func:`_chunk` in a Ray worker (thread limits as in the process pool)."""
    _init_worker()
    return _chunk(plan, factory, start, stop, defender)


def default_workers(backend: Backend) -> int:
    """Workers when none are given: this machine's CPUs, or a running Ray cluster's."""
    if backend == "ray" and "ray" in sys.modules and sys.modules["ray"].is_initialized():
        return max(1, int(sys.modules["ray"].cluster_resources().get("CPU", 1)))
    return os.cpu_count() or 1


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

    ``backend`` and ``workers`` (default: :func:`default_workers`) as in the module
    docstring; ``workers=1`` with the process backend runs in this process, like ``serial``.
    ``chunk_size``: at most this many episodes per chunk for the pools, split evenly
    (default: just enough chunks to give
    every worker one, none under :data:`MIN_CHUNK` episodes; a cell is one batch otherwise,
    which is fastest).
    """
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    if seed < 0:
        raise ValueError("seed must be >= 0 (episode seeds are seed .. seed + episodes - 1)")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    workers = default_workers(backend) if workers is None else int(workers)
    if workers < 1:
        raise ValueError("workers must be >= 1")
    keys = [(p, a) for p in plans for a in attackers]
    vulnerable: dict[str, int] = {}

    def finish(k: int, runs: _Runs) -> Cell:
        pname, aname = keys[k]
        if pname not in vulnerable:
            vulnerable[pname] = len(audit(plans[pname]).vulnerable)
        cell = _cell(plans[pname], pname, aname, runs, vulnerable[pname])
        if progress is not None:
            progress(cell)
        return cell

    if backend == "serial" or (backend == "process" and workers == 1):
        return [
            finish(
                k, _run(plans[p], attackers[a](plans[p]), range(seed, seed + episodes), defender)
            )
            for k, (p, a) in enumerate(keys)
        ]
    if chunk_size is not None and chunk_size < 1:
        raise ValueError("chunk_size must be >= 1")
    per_cell = (
        _chunks(len(keys), episodes, workers)
        if chunk_size is None
        else math.ceil(episodes / chunk_size)
    )
    bounds = np.linspace(seed, seed + episodes, per_cell + 1).round().astype(int)
    tasks = [
        _Task(k, plans[p], attackers[a], int(lo), int(hi), defender)
        for k, (p, a) in enumerate(keys)
        for lo, hi in pairwise(bounds.tolist())
    ]
    pool = _ray_pool if backend == "ray" else _process_pool
    parts: dict[int, dict[int, _Runs]] = {k: {} for k in range(len(keys))}
    cells: dict[int, Cell] = {}
    for i, runs in pool(tasks, workers):
        t = tasks[i]
        parts[t.cell][t.start] = runs
        if len(parts[t.cell]) == per_cell:
            cells[t.cell] = finish(
                t.cell, _merge([parts[t.cell][s] for s in sorted(parts[t.cell])])
            )
    return [cells[k] for k in range(len(keys))]


# --- report ---------------------------------------------------------------------------------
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


def write_report(
    cells: list[Cell], out: str | Path, examples: bool = True, workers: int = 1
) -> list[Path]:
    """Write the report into ``out``; returns the files written.

    ``matrix.md`` (table and, per cell, its example episode with links to the figures),
    ``matrix.csv`` (metrics only), ``matrix.png`` (undetected rate per cell), and with
    ``examples`` for every cell with an example episode ``examples/<plan>__<attacker>.png``
    (scenario, plan, actual paths, compromised robot, intrusion and alarm points) and ``.gif``
    (the same, animated; :func:`example_figures`), drawn on ``workers`` local processes.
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
            gif = png.with_suffix(".gif")
            jobs.append((ep, png, gif, title, reports[digest]))
            written += [png, gif]
            rel_png, rel_gif = png.relative_to(out).as_posix(), gif.relative_to(out).as_posix()
            sections.append(
                f"### {c.plan} vs {c.attacker}\n\n{describe(ep)}.\n\n"
                f"![{c.plan} vs {c.attacker}]({rel_png}) [animation]({rel_gif})\n"
            )
    if workers > 1 and len(jobs) > 1:
        with _executor(min(workers, len(jobs))) as pool:
            list(pool.map(example_figures, *zip(*jobs, strict=True)))
    else:
        for job in jobs:
            example_figures(*job)
    text = "# Planner x attacker evaluation\n\n" + markdown(cells)
    if sections:
        text += (
            "\n## Example episodes\n\n"
            "One episode per cell: the first with an undetected intrusion, else the first "
            "detected attack, else the first attempt, else the first episode. Planned "
            "trajectories are solid lines (verification meetings as squares, reachable regions "
            "between checks outlined, red where an intrusion is possible), the robots' actual "
            "paths dotted, the compromised robot's path thick black; a red cross marks where "
            "it entered a forbidden region and an orange ! each failed check (alarm).\n\n"
            + "\n".join(sections)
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
    _bar_chart(cells, png)
    return [md, csv_path, png, *written]


def _bar_chart(cells: list[Cell], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plans = list(dict.fromkeys(c.plan for c in cells))
    attackers = list(dict.fromkeys(c.attacker for c in cells))
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(plans) * max(1, len(attackers)) / 3, 4))
    width = 0.8 / max(1, len(attackers))
    by_key = {(c.plan, c.attacker): c for c in cells}
    for j, a in enumerate(attackers):
        vals, lo, hi = [], [], []
        for p in plans:
            c = by_key.get((p, a))
            if c is None:  # a matrix may leave out combinations: no bar
                vals.append(np.nan)
                lo.append(0.0)
                hi.append(0.0)
                continue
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


# --- example episodes -----------------------------------------------------------------------
def _events(ep: Episode) -> tuple[list[tuple[int, Any]], list[tuple[int, Any]]]:
    """``(step, point)`` of the first intrusion of each robot (where its path entered a
    region) and of every alarm (the position of the robot that missed its check)."""
    assert ep.plan is not None
    regions = ep.plan.scenario.forbidden_polygons()
    pos = ep.positions
    intrusions = []
    for i, k in enumerate(ep.first_intrusion):
        if k < 0:
            continue
        a, b = pos[k, i], pos[k + 1, i]
        s = min(
            (float(f.segment_hits(a, b)[1]) for f in regions if f.segment_hits(a, b)[0]),
            default=1.0,
        )
        intrusions.append((int(k) + 1, a + s * (b - a)))
    alarms = [(t, pos[t, r]) for t, r in dict.fromkeys(ep.alarms)]
    return intrusions, alarms


def _path_style(ep: Episode, i: int) -> dict[str, Any]:
    from secenv.plotting import TEAM_COLORS

    assert ep.plan is not None
    if i == ep.compromised:
        return {"color": "k", "lw": 2.6, "ls": "-", "zorder": 6}
    team = ep.plan.robots[i].team
    return {"color": TEAM_COLORS[(team - 1) % len(TEAM_COLORS)], "lw": 1.2, "ls": ":"}


def example_figures(
    ep: Episode,
    png: str | Path,
    gif: str | Path,
    title: str,
    report: Any = None,
    max_frames: int = 60,
) -> tuple[Path, Path]:
    """The example episode as a still (``png``) and an animated GIF (``gif``).

    Both show the scenario and the plan (with its audited windows when ``report`` is given),
    the robots' actual paths (the compromised robot's thick black), where a robot entered a
    forbidden region (red cross) and every failed check (orange !). The GIF has at most
    ``max_frames`` frames at 60 dpi, 5 per second; the scenario and plan are drawn once and
    kept as a picture behind the moving robots, so a frame only redraws the paths (text
    layout is what makes matplotlib frames slow).
    """
    from PIL import Image

    from secenv.plotting import draw_plan, draw_scenario, plt

    assert ep.plan is not None
    png, gif = Path(png), Path(gif)
    png.parent.mkdir(parents=True, exist_ok=True)
    gif.parent.mkdir(parents=True, exist_ok=True)
    dpi = 60
    fig, ax = plt.subplots(figsize=(6, 6), dpi=dpi)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.08, top=0.94)
    draw_scenario(ax, ep.plan.scenario)
    draw_plan(ax, ep.plan, report)
    ax.set_title(title, fontsize=9)
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba()).copy()
    limits = ax.get_xlim(), ax.get_ylim()
    # the still: actual paths and events on top, at full resolution
    n = ep.positions.shape[1]
    for i, rid in enumerate(ep.plan.robot_ids):
        label = f"{rid} (compromised)" if i == ep.compromised else None
        ax.plot(*ep.positions[:, i].T, **_path_style(ep, i), label=label)
    intrusions, alarms = _events(ep)
    middle = float(np.mean(ep.plan.scenario.bounds, axis=0)[0])

    def label(text: str, p: Array, below: bool, size: float) -> None:
        left = p[0] > middle  # keep labels inside the picture
        ax.annotate(
            text,
            p,
            xytext=(-6 if left else 6, -7 if below else 7),
            textcoords="offset points",
            ha="right" if left else "left",
            va="top" if below else "bottom",
            fontsize=size,
        )

    for k, p in intrusions:
        ax.plot(*p, "X", color="red", ms=13, mec="k", zorder=8)
        label(f"intrusion t={k}", p, True, 8)
    spots: list[tuple[Array, list[int]]] = []  # alarms at (nearly) one place share a label
    for t, p in alarms:
        near = next((s for s in spots if np.linalg.norm(s[0] - p) < 0.05), None)
        if near is None:
            spots.append((p, [t]))
        else:
            near[1].append(t)
    for p, times in spots:
        ax.plot(*p, marker="$!$", color="darkorange", ms=18, mec="k", mew=0.4, zorder=8)
        shown = ", ".join(str(t) for t in times[:4]) + (", ..." if len(times) > 4 else "")
        label(f"alarm{'s' if len(times) > 1 else ''} t={shown}", p, False, 7)
    ax.legend(loc="upper right", fontsize=7)
    fig.savefig(png, dpi=100)
    # the animation: the picture of scenario and plan behind fresh artists
    for artist in ax.get_children():
        if artist is not ax.patch:
            artist.set_visible(False)
    ax.set_axis_off()
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    fig.figimage(background, origin="upper", zorder=-1)
    n_steps = len(ep.positions) - 1
    frames = np.unique(np.linspace(0, n_steps, min(max_frames, n_steps + 1)).round().astype(int))
    trails = [ax.plot([], [], **_path_style(ep, i))[0] for i in range(n)]
    dots = [
        ax.plot([], [], "o", color=_path_style(ep, i)["color"], ms=8 if i == ep.compromised else 5)[
            0
        ]
        for i in range(n)
    ]
    marks = [(k, ax.plot(*p, "X", color="red", ms=12, mec="k", zorder=8)[0]) for k, p in intrusions]
    marks += [
        (t, ax.plot(*p, marker="$!$", color="darkorange", ms=16, mec="k", mew=0.4, zorder=8)[0])
        for t, p in alarms
    ]
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=9, va="top")

    def draw(t: int) -> None:
        for i, (trail, dot) in enumerate(zip(trails, dots, strict=True)):
            trail.set_data(ep.positions[: t + 1, i, 0], ep.positions[: t + 1, i, 1])
            dot.set_data([ep.positions[t, i, 0]], [ep.positions[t, i, 1]])
        for k, mark in marks:
            mark.set_visible(t >= k)
        clock.set_text(f"t = {t}")

    # frames drawn here and written by Pillow with one palette (from the last frame, which
    # shows everything): several times faster and smaller than quantizing every frame apart
    images = []
    for t in frames:
        draw(int(t))
        fig.canvas.draw()
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()))
    palette = images[-1].quantize(colors=128, method=Image.Quantize.FASTOCTREE)
    gifs = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    tmp = gif.with_name(f".{gif.name}.tmp.gif")
    gifs[0].save(tmp, save_all=True, append_images=gifs[1:], duration=200, loop=0)
    os.replace(tmp, gif)
    plt.close(fig)
    return png, gif
