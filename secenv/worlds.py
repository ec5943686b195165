"""Generated worlds: random scenarios with secured plans and online tasks, from a seed.

Used to test run-time security on worlds nobody designed by hand (:mod:`secenv.runtime`): every
world is a :class:`~secenv.plan.Plan` that :func:`secenv.security.audit` calls secure, with
teams of 1 to 3 robots (at least one team with a spare robot), frequent verification events
(co-observations where teams meet, cameras along each trajectory), forbidden boxes placed as
close to the trajectories as the audit allows, an obstacle or none, and scripted or Poisson
online tasks. The same seed gives the same world.

How a world is made:

1. team trajectories: piecewise linear through three keyframes at ``0, T/2, T``, at most
   ``0.85 v_max``; a team may be routed to meet an earlier one at a random step, which becomes
   a scheduled co-observation;
2. cameras on most trajectories every 3 to 9 steps (``range`` 0.3-0.8 m, the camera within
   it);
3. forbidden boxes sampled near the trajectories (0.3 ``d_max`` to 3 m away), each kept only if
   every attackable window stays safe by the audit's closed-form test (stage 1) and no planned
   path touches it; the world is then audited once more;
4. an obstacle box kept only if every planned segment stays clear of it;
5. tasks: scripted items near the trajectories, or a Poisson process over the workspace.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from secenv.plan import Plan, PlanError, accepted
from secenv.scenario import Scenario, ScenarioError
from secenv.security import audit, plan_intrusions, window_margins

Array = NDArray[np.float64]
SIZE = 10.0  # the workspace is [0, SIZE]^2 (metres)
_FIELD = {"spacing": 2.0, "sigma_c": 1.0, "gain": 1.0, "sensing_range": 3.0, "process_noise": 0.0}


def _interp(keys: list[tuple[int, Array]], T: int) -> Array:
    t = np.arange(T + 1)
    kt = [k for k, _ in keys]
    pts = np.array([p for _, p in keys])
    return np.stack([np.interp(t, kt, pts[:, 0]), np.interp(t, kt, pts[:, 1])], axis=1)


def _step_from(
    rng: np.random.Generator, p: Array, reach: float, size: float = SIZE, exact: bool = False
) -> Array:
    """A random point at most ``reach`` from ``p``, inside the workspace margin (clipped to
    it). ``exact``: at ``reach``, in a direction drawn until the point lies inside the margin
    (up to 32 draws; then clipped)."""
    if exact:
        for _ in range(32):
            ang = rng.uniform(0, 2 * np.pi)
            q = p + reach * np.array([np.cos(ang), np.sin(ang)])
            if np.all((q >= 0.5) & (q <= size - 0.5)):
                return q
    ang = rng.uniform(0, 2 * np.pi)
    r = reach if exact else reach * np.sqrt(rng.uniform(0, 1))
    return np.clip(p + r * np.array([np.cos(ang), np.sin(ang)]), 0.5, size - 0.5)


def _box(c: Array, w: float, h: float) -> list[list[float]]:
    x0, y0, x1, y1 = c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def random_world(
    seed: int,
    tasks: Literal["scripted", "poisson"] = "scripted",
    rate: float = 1.0,
    max_teams: int = 3,
    max_robots: int = 3,
    teams: int | None = None,
    robots_per_team: int | None = None,
    clearance: float = 0.0,
    *,
    size: float = SIZE,
    horizon: int | None = None,
    forbidden: int | None = None,
    obstacles: int | None = None,
    cameras: bool = True,
    meet: float = 0.7,
    speed: float | tuple[float, float] = 0.85,
    camera_gap: tuple[int, int] = (3, 9),
) -> Plan:
    """A random secured plan with online tasks (see the module docstring).

    ``tasks``: ``"scripted"`` (2-5 items near the trajectories) or ``"poisson"`` (``rate`` per
    step over the workspace, lifetime 5). Sizes: ``1..max_teams`` teams of ``1..max_robots``
    robots (at least one team of two when ``max_robots >= 2``), drawn from the seed, or exactly
    ``teams`` teams and ``robots_per_team`` robots in each when given (1 to 8 each).

    ``clearance`` (metres, default 0: boxes as near as the audit allows) keeps every region
    box at least that far from the plan: each planned position's largest half-plane distance
    to the box, and every window's audit margin (all robots and all windows, also those the
    attacker model leaves out), must reach it. With a clearance above a planner's safety
    margins the generated trajectories are a witness that the planner's problem has a solution
    (the worlds on which ``benchmarks/admm_worlds.py`` measures the ADMM planner).

    The other knobs (keyword only; their defaults give the family as it always was):

    * ``size``: the workspace is ``[0, size]^2`` metres (4 to 50; default 10);
    * ``horizon``: steps ``T`` (6 to 200; default drawn from 12..24);
    * ``forbidden``: forbidden boxes wanted (0 to 12; default drawn from 1..3). Boxes are kept
      only where the plan stays secure, so a world may get fewer (``len(scenario.forbidden)``);
    * ``obstacles``: obstacle boxes tried (0 to 6; default one with probability 1/2), each kept
      only when clear of every planned segment, camera, start and goal;
    * ``cameras``: ``False`` for no cameras (default: cameras on about 60% of the trajectories);
    * ``meet``: the probability that a team is routed to meet an earlier one, which gives a
      scheduled co-observation (0 to 1; default 0.7);
    * ``speed``: the teams' cruising speed as a fraction of ``v_max`` (0.1 to 1), or a range
      ``(lo, hi)`` from which each team's own speed is drawn (from a stream of its own). By
      default each leg of a team has its own random speed of at most ``0.85 v_max``; with a
      speed asked for, every leg runs at it (legs clipped at the workspace's margin run
      slower), so a fast team has little to spare to catch up with its plan after a
      deviation;
    * ``camera_gap``: the steps between two cameras of one trajectory, drawn from ``lo..hi``
      (1 to 50; default ``(3, 9)``); ``(1, 2)`` gives dense camera corridors.
    """
    _check_knobs(size, horizon, forbidden, obstacles, cameras, meet)
    speed = _check_speed(speed)
    camera_gap = _check_gap(camera_gap)
    if not (isinstance(clearance, int | float) and 0.0 <= clearance < SIZE):
        raise ValueError(f"clearance must be metres in [0, {SIZE:g}), got {clearance!r}")
    if tasks not in ("scripted", "poisson"):
        raise ValueError(f"tasks must be 'scripted' or 'poisson', got {tasks!r}")
    for name, value in (("max_teams", max_teams), ("max_robots", max_robots)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer of at least 1, got {value!r}")
    for name, given in (("teams", teams), ("robots_per_team", robots_per_team)):
        if given is not None and (
            isinstance(given, bool) or not isinstance(given, int) or not 1 <= given <= 8
        ):
            raise ValueError(f"{name} must be an integer from 1 to 8, got {given!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(seed)
    sizes = (teams, robots_per_team)
    knobs = _Knobs(
        float(size), horizon, forbidden, obstacles, bool(cameras), float(meet), speed, camera_gap
    )
    for _ in range(50):  # a draw that does not validate is redrawn (rare)
        try:
            return _draw(
                rng, seed, tasks, rate, max_teams, max_robots, sizes, float(clearance), knobs
            )
        except (ScenarioError, PlanError):
            continue
    raise RuntimeError(f"no valid world for seed {seed} in 50 draws")  # pragma: no cover


@dataclass(frozen=True)
class _Knobs:
    """The keyword knobs of :func:`random_world` (``None``: drawn as always)."""

    size: float = SIZE
    horizon: int | None = None
    forbidden: int | None = None
    obstacles: int | None = None
    cameras: bool = True
    meet: float = 0.7
    speed: float | tuple[float, float] = 0.85
    camera_gap: tuple[int, int] = (3, 9)


def _check_gap(gap: Any) -> tuple[int, int]:
    """The ``camera_gap`` knob as an ordered pair of integers in ``[1, 50]``, or a
    ``ValueError``."""
    if (
        isinstance(gap, tuple | list)
        and len(gap) == 2
        and all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in gap)
        and 1 <= gap[0] <= gap[1] <= 50
    ):
        return (int(gap[0]), int(gap[1]))
    raise ValueError(
        f"camera_gap must be a range (lo, hi) of steps, 1 <= lo <= hi <= 50, got {gap!r}"
    )


def _check_speed(speed: Any) -> float | tuple[float, float]:
    """The ``speed`` knob as a float or an ordered pair in ``[0.1, 1]``, or a ``ValueError``."""

    def frac(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and 0.1 <= v <= 1.0

    if frac(speed):
        return float(speed)
    if (
        isinstance(speed, tuple | list)
        and len(speed) == 2
        and all(frac(v) for v in speed)
        and speed[0] <= speed[1]
    ):
        return (float(speed[0]), float(speed[1]))
    raise ValueError(
        f"speed must be a fraction of v_max in [0.1, 1] or a range (lo, hi), got {speed!r}"
    )


def _check_knobs(
    size: Any, horizon: Any, forbidden: Any, obstacles: Any, cameras: Any, meet: Any
) -> None:
    """A ``ValueError`` naming the first knob out of range."""

    def integer(value: Any) -> bool:
        return isinstance(value, int | np.integer) and not isinstance(value, bool)

    if not (isinstance(size, int | float) and not isinstance(size, bool) and 4.0 <= size <= 50.0):
        raise ValueError(f"size must be metres in [4, 50], got {size!r}")
    for name, value, lo, hi in (
        ("horizon", horizon, 6, 200),
        ("forbidden", forbidden, 0, 12),
        ("obstacles", obstacles, 0, 6),
    ):
        if value is not None and not (integer(value) and lo <= value <= hi):
            raise ValueError(f"{name} must be an integer from {lo} to {hi}, got {value!r}")
    if not isinstance(cameras, bool):
        raise ValueError(f"cameras must be True or False, got {cameras!r}")
    if not (isinstance(meet, int | float) and not isinstance(meet, bool) and 0.0 <= meet <= 1.0):
        raise ValueError(f"meet must be a probability in [0, 1], got {meet!r}")


def _draw(
    rng: np.random.Generator,
    seed: int,
    tasks: str,
    rate: float,
    max_teams: int,
    max_robots: int,
    sizes: tuple[int | None, int | None] = (None, None),
    clearance: float = 0.0,
    knobs: _Knobs = _Knobs(),
) -> Plan:
    W = knobs.size
    T = int(rng.integers(12, 25))  # drawn even when set, so the other draws stay as they were
    T = T if knobs.horizon is None else knobs.horizon
    L = 0.5  # v_max dt
    d_max = float(rng.uniform(0.6, 1.5))
    n_teams = int(rng.integers(1, max_teams + 1)) if sizes[0] is None else sizes[0]
    if sizes[1] is None:
        robots = [int(rng.integers(1, max_robots + 1)) for _ in range(n_teams)]
        if max_robots >= 2 and max(robots) < 2:
            robots[int(rng.integers(n_teams))] = 2  # a spare robot to send to tasks
    else:
        robots = [sizes[1]] * n_teams
    exact = knobs.speed != _Knobs().speed  # a speed asked for: every leg at that speed
    if isinstance(knobs.speed, tuple):  # each team's own speed, from a stream of its own
        lo, hi = knobs.speed
        speeds = np.random.default_rng([seed, 1]).uniform(lo, hi, n_teams) * L
    else:
        speeds = np.full(n_teams, knobs.speed * L)
    trajs: list[Array] = []
    schedule: list[dict[str, Any]] = []
    half = T // 2
    for p in range(n_teams):
        speed = float(speeds[p])
        if p > 0 and rng.uniform() < knobs.meet:  # meet an earlier team at t_m
            a = int(rng.integers(p))
            t_m = int(rng.integers(2, T - 1))
            meet = trajs[a][t_m] + (0.85 * d_max) * rng.uniform(-1, 1, 2) / np.sqrt(2)
            keys = [
                (0, _step_from(rng, meet, speed * t_m, W, exact)),
                (t_m, meet),
                (T, _step_from(rng, meet, speed * (T - t_m), W, exact)),
            ]
            q = _interp(keys, T)
            if np.linalg.norm(q[t_m] - trajs[a][t_m]) <= 0.9 * d_max:
                schedule.append({"teams": [a + 1, p + 1], "t": t_m})
        else:
            start = rng.uniform(1.0, W - 1.0, 2)
            mid = _step_from(rng, start, speed * half, W, exact)
            end = _step_from(rng, mid, speed * (T - half), W, exact)
            keys = [(0, start), (half, mid), (T, end)]
            q = _interp(keys, T)
        if np.any(np.linalg.norm(np.diff(q, axis=0), axis=1) > speed + 1e-9):
            raise ScenarioError("too fast")  # clipping at the border can lengthen a leg
        trajs.append(q)
    traj = np.stack(trajs)
    cameras = []
    for p in range(n_teams if knobs.cameras else 0):
        if rng.uniform() < 0.4:
            continue  # no cameras on this trajectory
        t = int(rng.integers(2, 6))
        k = 0
        while t < T - 1:
            rng_r = float(rng.uniform(0.3, 0.8))
            pos = traj[p, t] + 0.5 * rng_r * rng.uniform(-1, 1, 2) / np.sqrt(2)
            cameras.append(
                {
                    "name": f"cam_{p + 1}_{k}",
                    "position": pos.tolist(),
                    "range": rng_r,
                    "times": [t],
                    "teams": [p + 1],
                }
            )
            k += 1
            t += int(rng.integers(knobs.camera_gap[0], knobs.camera_gap[1] + 1))
    base: dict[str, Any] = {
        "name": f"generated_{seed}",
        "description": f"secenv.worlds.random_world({seed})",
        "bounds": [[0.0, 0.0], [W, W]],
        "horizon": T,
        "dt": 1.0,
        "v_max": L,
        "d_max": d_max,
        "obstacles": [],
        "forbidden": [],
        "teams": [
            {"start": traj[p, 0].tolist(), "goal": traj[p, -1].tolist(), "robots": robots[p]}
            for p in range(n_teams)
        ],
        "schedule": schedule,
        "cameras": cameras,
        "field": _FIELD,
        "attacker": {
            "robots": None,
            "from_time": 0 if rng.uniform() < 0.7 else int(rng.integers(1, T // 2)),
        },
    }
    plan = _plan(base, traj)
    want = int(rng.integers(1, 4))
    want = want if knobs.forbidden is None else knobs.forbidden
    # forbidden boxes as near as the audit (and the clearance) allows; with a clearance or a
    # number of boxes asked for, more are tried (the default family keeps its 40 tries and its
    # worlds)
    for k in range(40 if clearance == 0.0 and knobs.forbidden is None else 400):
        if len(base["forbidden"]) >= want:
            break
        p, t = int(rng.integers(n_teams)), int(rng.integers(T + 1))
        ang = rng.uniform(0, 2 * np.pi)
        dist = rng.uniform(0.3 * d_max, 3.0)
        c = traj[p, t] + dist * np.array([np.cos(ang), np.sin(ang)])
        w, h = rng.uniform(0.2, 1.5, 2)
        vert = _box(c, float(w), float(h))
        if np.min(vert) < 0.0 or np.max(vert) > W:
            continue
        trial = {**base, "forbidden": [*base["forbidden"], {"name": f"F{k}", "vertices": vert}]}
        try:
            cand = _plan(trial, traj)
        except (ScenarioError, PlanError):  # the box covers a start or a goal
            if sizes == (None, None) and knobs == _Knobs():
                raise  # the default family redraws the world (its worlds stay as they were)
            continue  # exact sizes or knobs: skip the box (with many boxes they are common)
        if _stage1_secure(cand, clearance) and _clear(traj, vert, clearance):
            base, plan = trial, cand
    tries = int(rng.uniform() < 0.5)  # one obstacle box clear of every planned segment, or none
    tries = tries if knobs.obstacles is None else knobs.obstacles
    for k in range(tries):
        c = rng.uniform(1.0, W - 1.0, 2)
        w, h = rng.uniform(0.3, 1.2, 2)
        vert = _box(c, float(w), float(h))
        box = {"name": "O" if k == 0 else f"O{k}", "vertices": vert}
        trial = {**base, "obstacles": [*base["obstacles"], box]}
        cand = _plan(trial, traj)
        clear = _clear(traj, vert, clearance)
        if not cand.check() and not _inside_any(cand) and clear:
            base, plan = trial, cand
    if tasks == "scripted":
        items = []
        for _ in range(int(rng.integers(2, 6))):
            p, t = int(rng.integers(n_teams)), int(rng.integers(1, T - 2))
            pos = _step_from(rng, traj[p, t], 2.5, W)
            items.append(
                {
                    "t": t,
                    "position": pos.tolist(),
                    "radius": 0.3,
                    "lifetime": int(rng.integers(3, 7)),
                }
            )
        base["tasks"] = {"kind": "scripted", "items": items}
    else:
        base["tasks"] = {"kind": "poisson", "rate": float(rate), "radius": 0.3, "lifetime": 5}
    plan = _plan(base, traj)
    if not audit(plan).secure:  # pragma: no cover - every box was checked
        raise RuntimeError(f"world {seed} does not audit secure")
    plan.metadata["generator"] = {"function": "secenv.worlds.random_world", "seed": seed}
    changed = {k: v for k, v in vars(knobs).items() if v != getattr(_Knobs(), k)}
    if changed:  # (the default family's metadata, and so its digests, stay as they were)
        plan.metadata["generator"]["knobs"] = changed
    return plan


def _clear(traj: Array, box: list[list[float]], clearance: float) -> bool:
    """Every planned position lies at least ``clearance`` outside one side of the box."""
    if clearance <= 0.0:
        return True
    (x0, y0), (x1, y1) = box[0], box[2]
    q = traj.reshape(-1, 2)
    side = np.stack([x0 - q[:, 0], q[:, 0] - x1, y0 - q[:, 1], q[:, 1] - y1], axis=1)
    return bool(side.max(axis=1).min() >= clearance)


def _stage1_secure(plan: Plan, clearance: float = 0.0) -> bool:
    """Every attackable window is safe by the audit's closed-form test (stage 1), and no
    planned path touches a forbidden region: secure, and cheap to decide. With a positive
    ``clearance`` every window of every robot must be safe by that margin."""
    if plan_intrusions(plan):
        return False
    sc, t_c = plan.scenario, plan.scenario.attacker.from_time
    every = clearance > 0.0
    rows = []
    for r in plan.robots:
        if not (every or sc.attackable(r.id)):
            continue
        for a, b in itertools.pairwise(r.events):
            if every or b.t > t_c:
                (c1, r1), (c2, r2) = plan.disk(r.id, a), plan.disk(r.id, b)
                rows.append((c1, accepted(r1), c2, accepted(r2), sc.step_length * (b.t - a.t)))
    if not rows:
        return True
    m, _, _ = window_margins(
        plan,
        np.array([w[0] for w in rows]),
        np.array([w[1] for w in rows], dtype=float),
        np.array([w[2] for w in rows]),
        np.array([w[3] for w in rows], dtype=float),
        np.array([w[4] for w in rows], dtype=float),
    )
    return bool(np.all(m > clearance))


def _inside_any(plan: Plan) -> bool:
    """Some camera, start or goal lies inside an obstacle or forbidden region."""
    sc = plan.scenario
    pts = (
        [c.position for c in sc.cameras] + [t.start for t in sc.teams] + [t.goal for t in sc.teams]
    )
    arr = np.asarray(pts, dtype=np.float64)
    polys = sc.obstacle_polygons() + sc.forbidden_polygons()
    return any(bool(np.any(poly.contains(arr))) for poly in polys)


def _plan(spec: dict[str, Any], traj: Array) -> Plan:
    sc = Scenario.from_dict(spec)
    plan = Plan.from_simple(sc, traj).validate()
    return plan


def departure_probe_world(seed: int) -> Plan:
    """A world built to probe the departure window (:mod:`secenv.runtime`, window (a)).

    Team 1 (two robots) and team 2 (one robot, not attackable) travel side by side at nearly
    full speed in a random direction, team 2 ahead by most of ``d_max``; they co-observe at a
    step ``t_m``. A small forbidden box is placed behind and beside team 1, just outside the
    sensing disk around team 1 at the step ``t_d`` an online task appears (a scripted task near
    the trajectory). The plan audits secure, but a compromised spare robot of team 1 that
    touches the box and is back with its team-mate at ``t_d`` would pass every check if it were
    granted the deviation: the window from its last check to the departure reaches the box.
    A box that makes the plan insecure is redrawn.
    """
    rng = np.random.default_rng(seed)
    for _ in range(200):
        T = int(rng.integers(16, 25))
        L, d_max = 0.5, float(rng.uniform(0.8, 1.2))
        speed = float(rng.uniform(0.9, 0.98)) * L
        ang = rng.uniform(0, 2 * np.pi)
        u = np.array([np.cos(ang), np.sin(ang)])
        n = np.array([-u[1], u[0]])
        length = speed * T
        start = np.array([SIZE / 2, SIZE / 2]) - u * length / 2
        ahead = float(rng.uniform(0.8, 0.95)) * d_max
        t = np.arange(T + 1)[:, None]
        q1 = start + t * speed * u
        q2 = q1 + ahead * u
        t_d = int(rng.integers(4, 9))
        t_m = t_d + int(rng.integers(2, 6))
        side = n if rng.uniform() < 0.5 else -n
        back = float(rng.uniform(0.5, 1.5))
        c = q1[t_d] + side * (d_max + float(rng.uniform(0.0, 0.3))) - u * back
        w, h = (float(x) for x in rng.uniform(0.15, 0.4, 2))
        task = q1[t_d] + u * float(rng.uniform(0.5, 1.5)) - side * float(rng.uniform(0.0, 0.5))
        spec: dict[str, Any] = {
            "name": f"departure_probe_{seed}",
            "description": f"secenv.worlds.departure_probe_world({seed})",
            "bounds": [[-2.0, -2.0], [SIZE + 2.0, SIZE + 2.0]],
            "horizon": T,
            "dt": 1.0,
            "v_max": L,
            "d_max": d_max,
            "obstacles": [],
            "forbidden": [{"name": "box", "vertices": _box(c, w, h)}],
            "teams": [
                {"start": q1[0].tolist(), "goal": q1[-1].tolist(), "robots": 2},
                {"start": q2[0].tolist(), "goal": q2[-1].tolist(), "robots": 1},
            ],
            "schedule": [{"teams": [1, 2], "t": t_m}],
            "field": _FIELD,
            "tasks": {
                "kind": "scripted",
                "items": [{"t": t_d, "position": task.tolist(), "radius": 0.3, "lifetime": 3}],
            },
            "attacker": {"robots": ["robot_1_1", "robot_1_2"], "from_time": 0},
        }
        if np.min(spec["forbidden"][0]["vertices"]) < -2.0 or np.max(q2) > SIZE + 2.0:
            continue
        try:
            plan = _plan(spec, np.stack([q1, q2]))
        except (ScenarioError, PlanError):
            continue
        if audit(plan).secure:
            plan.metadata["generator"] = {
                "function": "secenv.worlds.departure_probe_world",
                "seed": seed,
                "t_depart": t_d,
            }
            return plan
    raise RuntimeError(f"no secure probe world for seed {seed}")  # pragma: no cover


def vulnerable_world(
    seed: int,
    tries: int = 200,
    securable: bool = False,
    watch: tuple[int, int] | None = None,
    **knobs: Any,
) -> Plan:
    """A generated world (:func:`random_world`, no online tasks) with one more forbidden box,
    placed so that the audit finds at least one ``vulnerable`` window (a per-step attack) while
    no planned path touches it: a target for learned attackers. ``knobs`` go to
    :func:`random_world` (sizes and the keyword knobs).

    ``securable``: the box also leaves every single-step window of every team (with a
    co-observation disk of radius ``d_max`` at both ends, as checkpoints have) at least
    :data:`STEP_CLEARANCE` clear, so that more checks, such as the cross-trajectory robots of the
    flow planner (Ch. 5), can secure the plan; the box is drawn ``d_max + v_max dt`` farther
    out. (Without it the box may lie within one step's reach, which no checks can fix.)

    ``watch=(gap, run)``: cameras watch the approaches to the target, as a guard would: on
    every trajectory that passes within :data:`WATCH_REACH` of the box, ``run`` cameras at
    consecutive steps from ``gap`` steps after its closest approach (range drawn from
    :data:`WATCH_RANGE`, at the planned position), added before the audit looks for the
    vulnerable window; a box after which no window stays vulnerable is redrawn. An attacker
    that sees its next ``k`` checks sees a watch camera only once it is among them."""
    if not isinstance(securable, bool):
        raise ValueError(f"securable must be True or False, got {securable!r}")
    if watch is not None:
        ok = (
            isinstance(watch, tuple | list)
            and len(watch) == 2
            and all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in watch)
        )
        if not (ok and 0 <= watch[0] <= 20 and 1 <= watch[1] <= 20):
            raise ValueError(f"watch must be (gap, run), 0 <= gap <= 20, 1 <= run <= 20: {watch!r}")
        watch = (int(watch[0]), int(watch[1]))
    # a securable box does not fit every base world: up to 4 more are drawn, from the seeds
    # seed + k 10^7 (recorded as ``base_seed``); the plain family uses its seed's world only
    for base in [seed, *(seed + k * 10**7 for k in range(1, 5) if securable)]:
        cand = _with_target(random_world(base, **knobs), seed, tries, securable, watch)
        if cand is not None:
            cand.metadata["generator"] = {
                "function": "secenv.worlds.vulnerable_world",
                "seed": seed,
                **({"knobs": knobs} if knobs else {}),
                **({"watch": list(watch)} if watch is not None else {}),
                **({"securable": True, "base_seed": base} if securable else {}),
            }
            return cand
    raise RuntimeError(f"no vulnerable world for seed {seed} in {tries} tries")


#: metres from the target within which a trajectory's approach is watched (``watch``)
WATCH_REACH = 2.5
#: the range of a watch camera (metres), drawn uniformly
WATCH_RANGE = (0.25, 0.45)


def _watch_cameras(
    spec: dict[str, Any], traj: Array, box: list[list[float]], watch: tuple[int, int], rng: Any
) -> list[dict[str, Any]]:
    """The watch cameras of :func:`vulnerable_world` for the target ``box``."""
    from secenv.geometry.polygon import signed_distance

    gap, run = watch
    T = traj.shape[1] - 1
    out = []
    for p in range(traj.shape[0]):
        d = signed_distance(np.asarray(box, dtype=np.float64), traj[p])
        t0 = int(np.argmin(d))
        if d[t0] > WATCH_REACH:
            continue
        for j, t in enumerate(range(t0 + gap, min(t0 + gap + run, T))):
            if t < 1:
                continue
            out.append(
                {
                    "name": f"watch_{p + 1}_{j}",
                    "position": traj[p, t].tolist(),
                    "range": float(rng.uniform(*WATCH_RANGE)),
                    "times": [t],
                    "teams": [p + 1],
                }
            )
    return out


def _with_target(
    plan: Plan, seed: int, tries: int, securable: bool, watch: tuple[int, int] | None = None
) -> Plan | None:
    """The plan with the ``target`` box of :func:`vulnerable_world`, or None."""
    W = float(plan.scenario.bounds[1][0])
    out = plan.scenario.d_max + plan.scenario.step_length if securable else 0.0
    rng = np.random.default_rng(10**6 + seed)
    spec = plan.scenario.to_dict()
    spec["tasks"] = None
    spec["name"] = f"vulnerable_{seed}"
    spec["description"] = f"secenv.worlds.vulnerable_world({seed})"
    traj = plan.trajectories
    n_teams, T = traj.shape[0], plan.scenario.horizon
    for _ in range(tries):
        p, t = int(rng.integers(n_teams)), int(rng.integers(1, T))
        ang = rng.uniform(0, 2 * np.pi)
        c = traj[p, t] + (out + rng.uniform(0.6, 2.0)) * np.array([np.cos(ang), np.sin(ang)])
        w, h = (float(x) for x in rng.uniform(0.3, 1.0, 2))
        vert = _box(c, w, h)
        if np.min(vert) < 0.0 or np.max(vert) > W:
            continue
        trial = {**spec, "forbidden": [*spec["forbidden"], {"name": "target", "vertices": vert}]}
        if watch is not None:
            trial["cameras"] = [*spec["cameras"], *_watch_cameras(spec, traj, vert, watch, rng)]
        try:
            cand = _plan(trial, traj)
        except (ScenarioError, PlanError):
            continue
        if plan_intrusions(cand) or _inside_any(cand):
            continue
        if securable and _step_margin(cand) <= STEP_CLEARANCE:
            continue
        if any(w.status == "vulnerable" for w in audit(cand).windows):
            return cand
    return None


#: metres every single-step window keeps from the regions in a ``securable`` vulnerable world
STEP_CLEARANCE = 0.05


def _step_margin(plan: Plan) -> float:
    """The smallest audit margin of any single-step window ``(t, t + 1)`` of any team, with
    the checkpoint disks of the flow planner: the exact start, ``d_max`` around planned points,
    the goal base's disk at ``T``."""
    sc = plan.scenario
    X, T = plan.trajectories, sc.horizon
    c1, c2 = X[:, :-1].reshape(-1, 2), X[:, 1:].reshape(-1, 2)
    t = np.tile(np.arange(T), len(sc.teams))
    r1 = np.where(t == 0, 0.0, sc.d_max)
    r2 = np.where(t + 1 == T, sc.goal_radius, sc.d_max)
    starts = np.repeat([tm.start for tm in sc.teams], T, axis=0)
    goals = np.repeat([tm.goal for tm in sc.teams], T, axis=0)
    c1 = np.where((t == 0)[:, None], starts, c1)
    c2 = np.where((t + 1 == T)[:, None], goals, c2)
    m, _, _ = window_margins(
        plan, c1, accepted(r1), c2, accepted(r2), np.full(len(t), sc.step_length)
    )
    return float(np.min(m))


#: the generators of :func:`family`, by kind
FAMILIES = ("vulnerable", "secured", "watched", "watched_secured")
#: the knobs of the ``watched`` family (:func:`family`): teams cruising at 0.9 to 1 ``v_max``,
#: and 4 watch cameras from the step after each close approach to the target
WATCHED: dict[str, Any] = {"watch": (1, 4), "speed": (0.9, 1.0)}


def watched_world(seed: int, **knobs: Any) -> Plan:
    """The ``watched`` family: :func:`vulnerable_world` with :data:`WATCHED` (``knobs``
    override them), a family where what the attacker's view hides decides an attack: a raid
    through the next check must also pass the watch cameras after it, which a view of the
    next ``k`` checks shows only once they are among them."""
    return vulnerable_world(seed, **{**WATCHED, **knobs})


def watched_secured_world(seed: int, **knobs: Any) -> Plan:
    """The secured twin of :func:`watched_world`: the same base world (:func:`random_world`
    with the family's ``speed``, online tasks included), without the target box, so it audits
    secure."""
    speed = {"speed": WATCHED["speed"]}
    return random_world(seed, **{**speed, **knobs})


def secured_twin(kind: str) -> str:
    """The secured family of :func:`family` beside ``kind`` (the 0-undetected control)."""
    return {"vulnerable": "secured", "watched": "watched_secured"}.get(kind, kind)


def family(
    kind: str, first: int, count: int, cache: str | Path | None = None, **knobs: Any
) -> list[Plan]:
    """``count`` generated plans of one family, from seed ``first`` on: ``"vulnerable"``
    (:func:`vulnerable_world`, a plan with per-step attacks), ``"secured"``
    (:func:`random_world`, online tasks included), ``"watched"`` (:func:`watched_world`, the
    partial-information family) or ``"watched_secured"`` (its secured twin); a seed whose
    generator gives up is skipped, so the plans are those of the first ``count`` seeds that
    give one. Disjoint seed ranges make disjoint splits: ``family("vulnerable", 100, 180)``
    to train on, ``family("vulnerable", 1000, 50)`` held out. ``knobs`` go to the generator
    (sizes and the keyword knobs of :func:`random_world`).

    A plan takes 1 to 2 s to generate; ``cache``: a folder where each plan is saved once (as
    ``<kind>_<seed>.json``, with a digest of the knobs when there are any) and read back
    after."""
    import hashlib
    import json

    from secenv.plan import load_plan

    makers: dict[str, Callable[..., Plan]] = {
        "vulnerable": vulnerable_world,
        "secured": random_world,
        "watched": watched_world,
        "watched_secured": watched_secured_world,
    }
    make = makers.get(kind)
    if make is None:
        raise ValueError(f"kind must be one of {FAMILIES}, got {kind!r}")
    for name, value, lo in (("first", first, 0), ("count", count, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    folder = None if cache is None else Path(cache)
    tag = ""
    if knobs:
        text = json.dumps(knobs, sort_keys=True, default=str)
        tag = "_" + hashlib.sha256(text.encode()).hexdigest()[:10]
    out: list[Plan] = []
    seed = int(first)
    while len(out) < count:
        f = None if folder is None else folder / f"{kind}_{seed}{tag}.json"
        if f is not None and f.exists():
            out.append(load_plan(f))
        else:
            try:
                plan = make(seed, **knobs)
            except RuntimeError:  # no such world for this seed
                seed += 1
                continue
            if f is not None:
                f.parent.mkdir(parents=True, exist_ok=True)
                plan.save(f)
            out.append(plan)
        seed += 1
    return out
