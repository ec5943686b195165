"""The ADMM planner's problem as one nonlinear program, for the reference solvers of
``benchmarks/planner.py``: scipy SLSQP (numpy rows with exact Jacobians) and IPOPT (the same
rows written as CasADi expressions, exact derivatives by CasADi's AD).

Variables: the free waypoints ``X[:, 1:T]`` (start and goal fixed, Sec. 3.3.2), in the order of
``X[free]``, with the workspace bounds (less the planner's margin) as variable bounds.
Objective: minimize ``-softmin_beta(diag(Y_T))`` (:class:`~secenv.mapping.InformationField`).
Constraints, all as ``g(X) >= 0`` with the planner's margins (:class:`Margins`):

* velocity, ``L^2 - |q_j - q_{j-1}|^2`` for every team and step (``L = v_max dt (1 - margin)``);
* co-observations of the schedule, ``d^2 - |q_a - q_b|^2`` (``d = d_max (1 - margin)``);
* secured only, reachability sampled: ``|p - f1| + |p - f2| - 2a`` at 64 points ``p`` along every
  forbidden region's boundary (and its vertices) for every window ellipse (foci ``f1, f2``,
  semi-major axis ``a`` with the audit's slack and the planner's margin: for a convex region
  this is the ellipse-disjointness test of the ADMM's reachability map, at sampled points).

Region avoidance (and obstacles, waypoints, cameras) is not part of the program: the benchmark's
problems have none of them, or (secured) the reachability rows keep every window's ellipse, which
holds the robot's whole path in the window, off the regions; the independent check
(:func:`~baselines.planners.admm.check.violations`) covers it. CasADi is imported only by the
functions that use it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.planners.admm.constraints import Focus
from baselines.planners.admm.planner import Margins, reachability_windows, straight_lines
from secenv.mapping import InformationField
from secenv.scenario import Scenario

Array = NDArray[np.float64]


def boundary(vertices: Array, n: int = 64) -> Array:
    """``n`` points spread along a polygon's boundary (its vertices among them)."""
    v = np.asarray(vertices, dtype=np.float64)
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(edges, axis=1)
    s = np.linspace(0.0, lengths.sum(), n, endpoint=False)
    k = np.minimum(np.searchsorted(np.cumsum(lengths), s, side="right"), len(v) - 1)
    before = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])[k]
    pts = v[k] + ((s - before) / lengths[k])[:, None] * edges[k]
    return np.vstack([pts, v])


def unsupported(scenario: Scenario, secured: bool) -> str | None:
    """What of ``scenario`` the program has no rows for (``None``: it expresses all of it):
    obstacles, waypoints, cameras, and the forbidden regions of an unsecured problem."""
    missing = [
        name
        for name, items in (
            ("obstacle", scenario.obstacles),
            ("waypoint", scenario.waypoints),
            ("camera", scenario.cameras),
        )
        if items
    ]
    if scenario.forbidden and not secured:
        missing.append("region-avoidance (unsecured, with forbidden regions)")
    return ", ".join(missing) if missing else None


@dataclass
class NLP:
    """One planning problem (module docstring); build it with :meth:`build`."""

    scenario: Scenario
    secured: bool
    field: InformationField
    X0: Array  # straight lines, (P, T+1, 2): the initialization and the fixed starts and goals
    free: NDArray[np.bool_]  # (P, T+1, 2): the variables
    lo: Array  # bounds of the variables
    hi: Array
    limit: float  # margined step length
    d: float  # margined co-observation distance
    pairs: list[tuple[int, int, int]]  # co-observations: (team a, team b, t), 0-based teams
    windows: list[tuple[Focus, Focus, float]] = field(default_factory=list)
    samples: Array = field(default_factory=lambda: np.zeros((0, 2)))

    @classmethod
    def build(
        cls,
        scenario: Scenario,
        secured: bool,
        margins: Margins | None = None,
        schedule: list[dict[str, Any]] | None = None,
        init: Array | None = None,
    ) -> NLP:
        """``schedule``: the co-observations (default: the scenario's); ``init``: trajectories
        ``(P, T+1, 2)`` to start from (default: straight lines; starts and goals stay the
        scenario's, waypoints are clipped into the variable bounds). Raises ``ValueError``
        naming what the program cannot express (:func:`unsupported`)."""
        m = margins or Margins()
        why = unsupported(scenario, secured)
        if why is not None:
            raise ValueError(f"the reference NLP has no {why} rows")
        T = scenario.horizon
        X0 = straight_lines(scenario)
        free = np.zeros_like(X0, dtype=bool)
        free[:, 1:T] = True
        (x0b, y0b), (x1b, y1b) = scenario.bounds
        lo = np.broadcast_to([x0b + m.bounds, y0b + m.bounds], X0.shape)[free]
        hi = np.broadcast_to([x1b - m.bounds, y1b - m.bounds], X0.shape)[free]
        if init is not None:
            given = np.asarray(init, dtype=np.float64)
            if given.shape != X0.shape:
                raise ValueError(f"init trajectories have shape {given.shape}, need {X0.shape}")
            X0[free] = np.clip(given[free], lo, hi)
        if schedule is None:
            schedule = [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
        pairs = [(c["teams"][0] - 1, c["teams"][1] - 1, c["t"]) for c in schedule]
        windows: list[tuple[Focus, Focus, float]] = []
        samples = np.zeros((0, 2))
        if secured and scenario.forbidden:
            windows = reachability_windows(scenario, schedule, m.reach)
            samples = np.vstack([boundary(p.vertices) for p in scenario.forbidden_polygons()])
        return cls(
            scenario,
            secured,
            InformationField.from_scenario(scenario),
            X0,
            free,
            lo.copy(),
            hi.copy(),
            scenario.step_length * (1 - m.velocity),
            scenario.d_max * (1 - m.coobservation),
            pairs,
            windows,
            samples,
        )

    @property
    def n(self) -> int:
        return int(self.free.sum())

    @property
    def n_rows(self) -> int:
        """Rows of :meth:`constraints`: velocity, co-observations, sampled reachability."""
        P, T = self.X0.shape[0], self.X0.shape[1] - 1
        return P * T + len(self.pairs) + len(self.windows) * len(self.samples)

    @property
    def schedule(self) -> list[dict[str, Any]]:
        return [{"teams": [a + 1, b + 1], "t": t} for a, b, t in self.pairs]

    def full(self, x: Array) -> Array:
        X = self.X0.copy()
        X[self.free] = x
        return X

    # --- numpy (SLSQP) ------------------------------------------------------------------------
    def objective(self, x: Array) -> tuple[float, Array]:
        """``-phi`` and its gradient over the variables (to be minimized)."""
        v, g = self.field.value_and_gradient(self.full(x))
        return -v, -g[self.free]

    def velocity(self, X: Array) -> Array:
        d = np.diff(X, axis=1)
        return self.limit**2 - np.einsum("ptk,ptk->pt", d, d).ravel()

    def velocity_jac(self, X: Array) -> Array:
        """Jacobian over all of ``X`` (``(P T, P (T+1) 2)``)."""
        P, T = X.shape[0], X.shape[1] - 1
        d = np.diff(X, axis=1)
        J = np.zeros((P, T, P, T + 1, 2))
        for p in range(P):
            for t in range(T):
                J[p, t, p, t + 1] = -2 * d[p, t]
                J[p, t, p, t] = 2 * d[p, t]
        return J.reshape(P * T, -1)

    def _focus(self, X: Array, f: Focus) -> Array:
        return X[f.team, f.t] if f.team >= 0 else np.asarray(f.point, dtype=np.float64)

    def rows(self, X: Array) -> Array:
        """Co-observation and reachability rows (``>= 0``)."""
        out = [self.d**2 - np.sum((X[a, t] - X[b, t]) ** 2) for a, b, t in self.pairs]
        for f1, f2, a in self.windows:
            p1, p2 = self._focus(X, f1), self._focus(X, f2)
            dist = np.linalg.norm(self.samples - p1, axis=1)
            out.extend(dist + np.linalg.norm(self.samples - p2, axis=1) - 2 * a)
        return np.array(out)

    def rows_jac(self, X: Array) -> Array:
        shape = X.shape
        J = []
        for a, b, t in self.pairs:
            row = np.zeros(shape)
            row[a, t] = -2 * (X[a, t] - X[b, t])
            row[b, t] = 2 * (X[a, t] - X[b, t])
            J.append(row.ravel())
        for f1, f2, _ in self.windows:
            block = np.zeros((len(self.samples), *shape))
            for f in (f1, f2):
                if f.team >= 0:
                    diff = X[f.team, f.t] - self.samples
                    block[:, f.team, f.t] += diff / np.linalg.norm(diff, axis=1, keepdims=True)
            J.extend(block.reshape(len(self.samples), -1))
        return np.array(J).reshape(-1, X.size)

    def constraints(self, X: Array) -> Array:
        """Every row, velocity first (the order of :meth:`casadi_rows`)."""
        return np.concatenate([self.velocity(X), self.rows(X)])

    # --- CasADi (IPOPT) -----------------------------------------------------------------------
    def casadi_X(self, x: Any) -> list[list[Any]]:
        """``X[p][t]``: a CasADi ``(2, 1)`` expression (a variable pair or a fixed point)."""
        import casadi as ca

        P, T1 = self.X0.shape[:2]
        out, k = [], 0
        for p in range(P):
            row = []
            for t in range(T1):
                if self.free[p, t, 0]:
                    row.append(x[k : k + 2])
                    k += 2
                else:
                    row.append(ca.DM(self.X0[p, t]))
            out.append(row)
        return out

    def casadi_kernel(self) -> Any:
        """Eq. (2.4) for one position: a CasADi function ``q (2, 1) -> I (L, 1)``."""
        import casadi as ca

        f = self.field
        q = ca.SX.sym("q", 2)
        c = f.points
        s2, R2 = f.sigma**2, f.sensing_range**2
        r2 = (q[0] - ca.DM(c[:, 0])) ** 2 + (q[1] - ca.DM(c[:, 1])) ** 2
        e_R = float(np.exp(-R2 / (2 * s2)))
        g = ca.if_else(r2 < R2, f.gain * (ca.exp(-r2 / (2 * s2)) - e_R), 0.0)
        return ca.Function("kernel", [q], [g])

    def casadi_measurements(self, x: Any) -> Any:
        """``[I_1 .. I_T]`` (eq. 2.4, summed over the robots) as a CasADi ``(L, T)`` expression
        of ``x`` (``I_0`` is never used: ``Y_0 = 0``). The kernel is mapped over the free
        waypoints (one node in an MX graph); the goals' information is a constant."""
        import casadi as ca

        P, T1 = self.X0.shape[:2]
        T, N = T1 - 1, self.n // 2
        kernel = self.casadi_kernel()
        G = kernel.map(N)(ca.reshape(x, 2, N))  # (L, N): waypoint i = (p, t) is p (T-1) + t-1
        select = np.zeros((N, T))
        for p in range(P):
            for t in range(1, T):
                select[p * (T - 1) + t - 1, t - 1] = 1.0
        goals = self.field.measure(self.X0[:, T]).sum(axis=0)  # (L,)
        const = np.zeros((len(goals), T))
        const[:, T - 1] = goals
        return ca.mtimes(G, ca.DM(ca.Sparsity.triplet(N, T, *np.nonzero(select)), 1.0)) + const

    def casadi_step(self, y: Any, meas: Any) -> Any:
        """One step of eq. (2.2): ``y_j`` from ``y_{j-1}`` and ``I_j``."""
        q = self.field.process_noise
        return y + meas if q == 0.0 else y / (1.0 + q * y) + meas

    def casadi_information(self, x: Any) -> Any:
        """``diag(Y_T)`` as a CasADi ``(L, 1)`` expression of ``x``."""
        import casadi as ca

        M = self.casadi_measurements(x)
        if self.field.process_noise == 0.0:
            return ca.sum2(M)
        y = M[:, 0]
        for j in range(1, M.shape[1]):
            y = self.casadi_step(y, M[:, j])
        return y

    def casadi_negsoftmin(self, y: Any) -> Any:
        """``-softmin_beta(y)``: CasADi's ``logsumexp`` is shifted by its largest entry."""
        import casadi as ca

        return ca.logsumexp(-self.field.beta * y) / self.field.beta

    def casadi_objective(self, x: Any) -> Any:
        """``-softmin_beta(diag(Y_T))`` as a CasADi expression of the variables ``x``."""
        return self.casadi_negsoftmin(self.casadi_information(x))

    def casadi_rows(self, x: Any) -> Any:
        """Every row of :meth:`constraints` (``>= 0``) as one CasADi column: the velocity and
        co-observation rows, then :meth:`casadi_distances` less ``2a`` window by window."""
        import casadi as ca

        X = self.casadi_X(x)
        P, T1 = self.X0.shape[:2]
        rows = []
        for p in range(P):
            for t in range(T1 - 1):
                dq = X[p][t + 1] - X[p][t]
                rows.append(self.limit**2 - ca.sumsqr(dq))
        for a, b, t in self.pairs:
            rows.append(self.d**2 - ca.sumsqr(X[a][t] - X[b][t]))
        for f1, f2, a in self.windows:
            d1, d2 = (self.casadi_distances(self._casadi_focus(X, f)) for f in (f1, f2))
            rows.append(d1 + d2 - 2 * a)
        return ca.vertcat(*rows)

    def casadi_distances(self, q: Any) -> Any:
        """``|p - q|`` for every boundary sample ``p``: a CasADi ``(S, 1)`` expression."""
        import casadi as ca

        S = ca.DM(self.samples.T)  # (2, S)
        return ca.sqrt(ca.sum1((S - ca.repmat(q, 1, S.shape[1])) ** 2)).T

    def _casadi_focus(self, X: list[list[Any]], f: Focus) -> Any:
        import casadi as ca

        return X[f.team][f.t] if f.team >= 0 else ca.DM(f.point)


@dataclass
class IpoptResult:
    X: Array
    time: float  # wall seconds of IPOPT's solve
    setup: float  # wall seconds to build the expressions, their derivatives and the solver
    status: str  # IPOPT's return status (``Maximum_WallTime_Exceeded`` at the time budget)
    iterations: int
    success: bool
    stop: str = "converged"  # or "time_budget", "max_iter", "caller", "failed"
    log: list[dict[str, float]] = field(default_factory=list)  # iter, objective, primal


FORMULATIONS = ("lifted", "direct", "callback")
"""How :func:`solve_ipopt` hands the objective to IPOPT:

* ``lifted``: ``diag(Y_T)`` (every ``Y_j`` with process noise) as extra variables ``y`` with the
  equality rows ``y = sum_j I_j(q_j)`` (eq. 2.2 step by step with noise); the objective is
  ``-softmin(y)``. The same optimum in ``X``; the Lagrangian's Hessian is sparse (``2 x 2``
  blocks per waypoint plus the ``L x L`` softmin block), so IPOPT's exact Newton steps stay cheap;
* ``direct``: ``-softmin(diag(Y_T)(X))`` as one expression: its Hessian is dense in ``X``
  (the softmin couples every waypoint), expensive to build and to factor;
* ``callback``: the numpy value and gradient (:meth:`NLP.objective`) through a CasADi callback
  (limited-memory Hessian only); the constraint rows stay symbolic.
"""

#: IPOPT's return statuses that count as converged
CONVERGED = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})


class _HeldSignals:
    """SIGINT and SIGTERM held while IPOPT runs, delivered to their handlers after it.

    CasADi turns a ``KeyboardInterrupt`` raised inside its solve (by Python's handler, in the
    iteration callback or CasADi's own signal check) into a warning and a failed solve
    (``NonIpopt_Exception_Thrown``): the interrupt would be lost and the command go on. Here the
    signal only sets :attr:`caught`; the iteration callback then stops IPOPT, and on leaving
    the block the signal's own handler runs (``KeyboardInterrupt`` for Ctrl-C, and for SIGTERM
    under ``secenv``'s CLI). Outside the main thread nothing is held."""

    def __init__(self) -> None:
        self.caught: list[int] = []
        self.previous: dict[int, Any] = {}

    def __enter__(self) -> _HeldSignals:
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(sig)
            if handler is None or handler == signal.SIG_IGN:  # not Python's, or ignored
                continue
            self.previous[sig] = signal.signal(sig, self._hold)
        return self

    def _hold(self, signum: int, frame: Any) -> None:
        self.caught.append(signum)

    def __exit__(self, *exc: object) -> None:
        import os
        import signal

        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        if not self.caught:
            return
        sig = self.caught[0]
        handler = self.previous[sig]
        if callable(handler):
            handler(sig, None)
        elif sig == signal.SIGINT:
            raise KeyboardInterrupt
        else:  # SIG_DFL: the default action, now that it is restored
            os.kill(os.getpid(), sig)


def _iteration_callback(n_x: int, n_g: int, on_iteration: Callable[[Any, Any, Any], bool]) -> Any:
    """A CasADi ``iteration_callback``: ``on_iteration(x, f, g)`` each IPOPT iteration (its
    truth stops the solve: ``User_Requested_Stop``)."""
    import casadi as ca

    class Iteration(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("iteration", {})

        def get_n_in(self) -> int:
            return int(ca.nlpsol_n_out())

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return str(ca.nlpsol_out(i))

        def get_name_out(self, i: int) -> str:
            return "ret"

        def get_sparsity_in(self, i: int) -> Any:
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(n_x)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(n_g)
            return ca.Sparsity(0, 0)

        def eval(self, arg: Any) -> list[Any]:
            out = ca.nlpsol_out()
            get = {name: arg[i] for i, name in enumerate(out)}
            return [1 if on_iteration(get["x"], get["f"], get["g"]) else 0]

    return Iteration()


def solve_ipopt(
    nlp: NLP,
    time_budget: float | None = None,
    hessian: str = "exact",
    formulation: str = "lifted",
    tol: float = 1e-8,
    max_iter: int = 3000,
    on_iteration: Callable[[dict[str, float]], bool] | None = None,
) -> IpoptResult:
    """IPOPT (through CasADi) on ``nlp`` from ``nlp.X0`` (straight lines unless built from an
    ``init``).

    ``hessian``: ``"exact"`` (CasADi's AD) or ``"limited-memory"`` (IPOPT's L-BFGS);
    ``formulation``: one of :data:`FORMULATIONS`. ``time_budget`` caps the whole call in wall
    seconds, set-up included: IPOPT's ``max_wall_time`` is what the set-up left of it, and the
    iteration callback stops the solve at the first iteration past the budget (CasADi's solver
    construction, which cannot be cut short, comes before it); either way the status is
    ``Maximum_WallTime_Exceeded``. ``on_iteration`` gets each iteration's ``iter``,
    ``objective`` (the information objective, ``-f``) and ``primal`` (the largest row
    violation, margins included); a true return stops the solve (``stop = "caller"``).
    Ctrl-C and SIGTERM stop the solve at the next iteration and are then delivered as usual
    (:class:`_HeldSignals`): the call raises ``KeyboardInterrupt`` under the CLI.
    """
    import casadi as ca

    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    if formulation == "callback" and hessian == "exact":
        raise ValueError("a callback objective has no exact Hessian: use limited-memory")
    t0 = time.perf_counter()
    n = nlp.n
    if n == 0:  # a horizon of one step: no waypoint is free, the plan is its start and goal
        return IpoptResult(nlp.X0.copy(), 0.0, 0.0, "No_Free_Waypoints", 0, True, "converged")
    x = ca.SX.sym("x", n)
    rows = nlp.casadi_rows(x)
    lbg, ubg = np.zeros(rows.shape[0]), np.full(rows.shape[0], np.inf)
    z0 = nlp.X0[nlp.free]
    keep: list[Any] = []  # CasADi holds callbacks by a weak reference
    if formulation == "lifted":
        problem, derivatives, (z0, lbx, ubx, lbg, ubg) = _lifted(nlp, x, rows, lbg, ubg)
    else:
        derivatives = {}
        lbx, ubx = nlp.lo, nlp.hi
        if formulation == "direct":
            problem = {"x": x, "f": nlp.casadi_objective(x), "g": rows}
        else:
            cb = _callback(nlp, keep)
            xm = ca.MX.sym("x", n)
            problem = {"x": xm, "f": cb(xm), "g": ca.Function("rows", [x], [rows])(xm)}
    if time_budget is not None and time.perf_counter() - t0 > time_budget:  # before nlpsol
        return IpoptResult(
            nlp.X0.copy(),
            0.0,
            time.perf_counter() - t0,
            "Maximum_WallTime_Exceeded",
            0,
            False,
            "time_budget",
        )
    log: list[dict[str, float]] = []
    why: dict[str, str] = {}
    held = _HeldSignals()

    def iteration(z: Any, f: Any, g: Any) -> bool:
        gv = np.asarray(g).ravel()
        primal = float(max(0.0, np.max(lbg - gv, initial=0.0), np.max(gv - ubg, initial=0.0)))
        entry = {"iter": float(len(log)), "objective": -float(f), "primal": primal}
        log.append(entry)
        if held.caught:
            why["stop"] = "interrupted"
        elif time_budget is not None and time.perf_counter() - t0 > time_budget:
            why["stop"] = "time_budget"
        elif on_iteration is not None and on_iteration(entry):
            why["stop"] = "caller"
        return bool(why)

    callback = _iteration_callback(
        int(problem["x"].shape[0]), int(problem["g"].shape[0]), iteration
    )
    keep.append(callback)
    opts: dict[str, Any] = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.max_iter": max_iter,
        "ipopt.hessian_approximation": hessian,
        "iteration_callback": callback,
    }
    opts.update(derivatives if hessian == "exact" else {"jac_g": derivatives.get("jac_g")})
    opts = {k: v for k, v in opts.items() if v is not None}
    if time_budget is not None:  # IPOPT's clock starts with the solve: the set-up is taken off
        opts["ipopt.max_wall_time"] = max(time_budget - (time.perf_counter() - t0), 1e-3)
    solver = ca.nlpsol("ipopt", "ipopt", problem, opts)
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    with held:
        res = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    elapsed = time.perf_counter() - t1
    stats = solver.stats()
    status = str(stats["return_status"])
    stop = "converged" if status in CONVERGED else "failed"
    if status == "Maximum_WallTime_Exceeded" or why.get("stop") == "time_budget":
        status, stop = "Maximum_WallTime_Exceeded", "time_budget"
    elif status == "Maximum_Iterations_Exceeded":
        stop = "max_iter"
    elif why.get("stop") == "caller":
        stop = "caller"
    X = nlp.full(np.asarray(res["x"]).ravel()[:n])
    return IpoptResult(
        X,
        elapsed,
        setup,
        status,
        int(stats.get("iter_count", -1)),
        bool(stats["success"]),
        stop,
        log,
    )


def _lifted(nlp: NLP, x: Any, rows: Any, lbg: Array, ubg: Array) -> tuple[Any, ...]:
    """The lifted program (:data:`FORMULATIONS`) and its constraint Jacobian and Lagrangian
    Hessian, assembled by their structure from CasADi's AD of the parts.

    CasADi's own derivatives of the whole program are exact too but slow to build: every
    ``y_l`` depends on every waypoint (the kernel's cut-off at the sensing range is data, not
    structure), so the constraint Jacobian has dense rows next to the many sparse
    reachability rows and no seeding serves both (70 s to build for 8 teams x 40 steps against
    about 1 s here). The parts: the rows' Jacobian and Hessian (sparse) by AD; the measurement
    block ``dI/dq`` and its Hessian (a ``2 x 2`` block per waypoint) by the AD of the
    one-position kernel mapped over the waypoints; the softmin's ``L x L`` block by AD.
    """
    import casadi as ca

    N = nlp.n // 2
    P, T1 = nlp.X0.shape[:2]
    T = T1 - 1
    L = len(nlp.field.points)
    noisy = nlp.field.process_noise != 0.0
    k = T if noisy else 1  # lifted blocks: y_1..y_T with noise, y_T alone without
    M = nlp.casadi_measurements(x)  # (L, T)
    y = ca.SX.sym("y", L, k)
    if noisy:  # y_1 = I_1, y_j = step(y_{j-1}, I_j)
        ey = [y[:, 0]] + [
            y[:, j] - nlp.casadi_step(y[:, j - 1], ca.DM.zeros(L)) for j in range(1, k)
        ]
        eq = ca.vertcat(*[ey[j] - M[:, j] for j in range(k)])
        y0 = nlp.field.information(nlp.X0)[1:].T
    else:
        ey = [y[:, 0]]
        eq = y[:, 0] - ca.sum2(M)
        y0 = nlp.field.final_information(nlp.X0)[:, None]
    ey_all = ca.vertcat(*ey)
    z = ca.vertcat(x, ca.vec(y))
    f = nlp.casadi_negsoftmin(y[:, -1])
    g = ca.vertcat(rows, eq)
    m = L * k
    # the step of every waypoint i = p (T-1) + t-1 (its lifted block: t-1 with noise, else 0)
    block = [(t - 1 if noisy else 0) for p in range(P) for t in range(1, T)]
    # constraint Jacobian: [[d rows/dx, 0], [-dI/dx, d ey/dy]]
    q, mu = ca.SX.sym("q", 2), ca.SX.sym("mu", L)
    kernel = nlp.casadi_kernel()
    kj = ca.Function("kernel_jac", [q], [ca.jacobian(kernel(q), q)])  # (L, 2)
    kh = ca.Function("kernel_hess", [q, mu], [ca.hessian(ca.dot(mu, kernel(q)), q)[0]])
    Q = ca.reshape(x, 2, N)
    KJ = kj.map(N)(Q)  # (L, 2N): waypoint i in columns 2i, 2i+1
    if noisy:  # the rows of y_j: the columns of the waypoints at step j
        cols = [[i for i, b in enumerate(block) if b == j] for j in range(k)]
        JM = ca.vertcat(
            *[
                ca.horzcat(
                    *[KJ[:, 2 * i : 2 * i + 2] if i in set(c) else ca.SX(L, 2) for i in range(N)]
                )
                for c in cols
            ]
        )
    else:
        JM = KJ
    J = ca.vertcat(
        ca.horzcat(ca.jacobian(rows, x), ca.SX(rows.shape[0], m)),
        ca.horzcat(-JM, ca.jacobian(ey_all, ca.vec(y))),
    )
    p_sym = ca.SX.sym("p", 0)
    jac_g = ca.Function("nlp_jac_g", [z, p_sym], [g, J], ["x", "p"], ["g", "jac_g_x"])
    # Lagrangian Hessian: sigma f'' (y) + the velocity and co-observation rows'' (x) + per
    # waypoint 2 x 2 blocks (the measurements' -sum_l mu_l I_l'' and the distances' sum of
    # their multipliers' lam_s |p_s - q|'', a focus' windows pooled) + the steps' y''
    sigma = ca.SX.sym("lam_f")
    lam = ca.SX.sym("lam_g", g.shape[0])
    n_pair = rows.shape[0] - len(nlp.windows) * len(nlp.samples)
    lam_pair = lam[:n_pair]
    lam_w = ca.reshape(lam[n_pair : rows.shape[0]], len(nlp.samples), len(nlp.windows))
    lam_e = ca.reshape(lam[rows.shape[0] :], L, k)
    MU = ca.horzcat(*[lam_e[:, b] for b in block])  # (L, N)
    KH = kh.map(N)(Q, MU)  # (2, 2N)
    blocks = [-KH[:, 2 * i : 2 * i + 2] for i in range(N)]
    pooled: dict[int, Any] = {}
    for w, (f1, f2, _) in enumerate(nlp.windows):
        for focus in (f1, f2):
            if focus.team >= 0 and 0 < focus.t < T:  # a variable focus
                i = focus.team * (T - 1) + focus.t - 1
                pooled[i] = lam_w[:, w] if i not in pooled else pooled[i] + lam_w[:, w]
    if pooled:
        nu = ca.SX.sym("nu", len(nlp.samples))
        dh = ca.Function(
            "distance_hess", [q, nu], [ca.hessian(ca.dot(nu, nlp.casadi_distances(q)), q)[0]]
        )
        foci = sorted(pooled)
        DH = dh.map(len(foci))(Q[:, foci], ca.horzcat(*[pooled[i] for i in foci]))
        for j, i in enumerate(foci):
            blocks[i] = blocks[i] + DH[:, 2 * j : 2 * j + 2]
    pair_rows = rows[:n_pair]
    Hx = ca.hessian(ca.dot(lam_pair, pair_rows), x)[0] + ca.diagcat(*blocks)
    yv = ca.vec(y)
    Hy = ca.hessian(sigma * f + ca.dot(lam[rows.shape[0] :], ey_all), yv)[0]
    H = ca.triu(ca.diagcat(Hx, Hy))
    hess = ca.Function(
        "nlp_hess_l",
        [z, p_sym, sigma, lam],
        [H],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )
    problem = {"x": z, "f": f, "g": g}
    bounds = (
        np.concatenate([nlp.X0[nlp.free], y0.ravel(order="F")]),
        np.concatenate([nlp.lo, np.full(m, -np.inf)]),
        np.concatenate([nlp.hi, np.full(m, np.inf)]),
        np.concatenate([lbg, np.zeros(m)]),
        np.concatenate([ubg, np.zeros(m)]),
    )
    return problem, {"jac_g": jac_g, "hess_lag": hess}, bounds


def _callback(nlp: NLP, keep: list[Any]) -> Any:
    """:meth:`NLP.objective` as a CasADi function with its gradient (both numpy)."""
    import casadi as ca

    n = nlp.n

    class Gradient(ca.Callback):  # type: ignore[misc]
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("objective_gradient", {})

        def get_n_in(self) -> int:
            return 2  # x and the objective's nominal output

        def get_n_out(self) -> int:
            return 1

        def get_sparsity_in(self, i: int) -> Any:
            return ca.Sparsity.dense(n, 1) if i == 0 else ca.Sparsity.dense(1, 1)

        def get_sparsity_out(self, i: int) -> Any:
            return ca.Sparsity.dense(1, n)

        def eval(self, arg: list[Any]) -> list[Any]:
            return [nlp.objective(np.asarray(arg[0]).ravel())[1][None, :]]

    class Objective(ca.Callback):  # type: ignore[misc]
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("objective", {"enable_fd": False})

        def get_n_in(self) -> int:
            return 1

        def get_n_out(self) -> int:
            return 1

        def get_sparsity_in(self, i: int) -> Any:
            return ca.Sparsity.dense(n, 1)

        def get_sparsity_out(self, i: int) -> Any:
            return ca.Sparsity.dense(1, 1)

        def eval(self, arg: list[Any]) -> list[Any]:
            return [nlp.objective(np.asarray(arg[0]).ravel())[0]]

        def has_jacobian(self) -> bool:
            return True

        def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> Any:
            grad = Gradient()
            keep.append(grad)
            return grad

    obj = Objective()
    keep.append(obj)
    return obj
