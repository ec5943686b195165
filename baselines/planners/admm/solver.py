"""Generalized ADMM with an adaptive penalty (Sec. 3.2, eqs. 3.3-3.8, Algorithm 1).

Problem: maximize ``Phi(q)`` subject to ``D_l(q) in zeta_l`` for every constraint ``l``. With
``z`` replicating ``D(q)`` and the scaled dual ``u``:

    q+ = argmin_q  -Phi(q) + rho/2 |D(q) - z + u|^2          (3.4a; quasi-Newton, L-BFGS-B)
    z+ = Pi_zeta(D(q+) + u)                                   (3.4b)
    u+ = u + D(q+) - z+                                       (3.4c)

Primal residual ``r = D(q+) - z+`` (3.5), dual residual ``s = rho (z+ - z)`` (3.6; the sign does
not matter for its norm). Penalty update (3.7): we follow Boyd et al. (2011, Sec. 3.4.1) --
``rho *= tau`` when ``|r| > mu |s|`` and ``rho /= tau`` when ``|s| > mu |r|``, with the scaled dual
rescaled by the inverse factor. Two additions keep the iterates from stalling just outside the
feasible set: the penalty is lowered only while the caller's feasibility test passes, and it is
raised every ``window`` iterations while that test fails and the primal residual has not fallen
by 10% over the window. Eq. (3.7) as printed has the two
conditions swapped, which would *lower* the penalty while the constraints are violated.
(3.4a) as printed evaluates ``Phi`` at ``q^k``, which would drop the objective from the
``q``-update; we minimize over ``Phi(q)``.

From iteration ``settle_after`` on (100) the penalty is never lowered and is raised every
``window`` iterations: the adaptive rule alone can cycle on these nonconvex problems (a
generated world went in and out of feasibility for 400 iterations with ``rho`` between 0.2 and
2), while a growing penalty freezes the iterate and the objective stalls. An unconverged solve
returns the feasible iterate of the highest objective seen, not the last one (``kept``).

The solver stops when the caller's feasibility test passes, the primal residual is below its
tolerance and either the dual residual is too or the objective has stopped moving (relative
change below ``tol_objective`` over ``window`` iterations). NaN or inf anywhere raises
:class:`ADMMError`; so does reaching ``max_iter`` at an infeasible iterate, and running out of
the wall-clock ``time_budget`` (seconds, checked after every inner quasi-Newton step, so it is
overrun by at most one step; :class:`BudgetError`) at an infeasible iterate. These errors name
the last residuals and the constraint family farthest from its feasible set, and carry the
last iterate (nothing is lost). A feasible iterate at ``max_iter`` or at the end of the budget
is returned with ``converged = False`` and ``stop`` saying which.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from baselines.planners.admm.constraints import Constraint, Linearization
from secenv.errors import SolverError

Array = NDArray[np.float64]
Objective = Callable[[Array], tuple[float, Array]]


class ADMMError(SolverError):
    """The ADMM iteration diverged, produced NaN, or did not converge in time."""

    def __init__(self, message: str, result: ADMMResult | None = None) -> None:
        super().__init__(message)
        self.result = result


class BudgetError(ADMMError):
    """The wall-clock budget (``ADMMSettings.time_budget``) ran out at an infeasible iterate."""


@dataclass
class ADMMResult:
    """Final iterate and the iteration log (one dict per outer iteration)."""

    X: Array
    objective: float
    iterations: int
    converged: bool
    primal_residual: float
    dual_residual: float
    rho: float
    solve_time: float
    log: list[dict[str, float]] = field(default_factory=list)
    stop: str = "converged"  # or "max_iter", "time_budget"
    kept: int = 0  # iteration of the returned iterate (0: the last one)


@dataclass(frozen=True)
class ADMMSettings:
    """Tuning of the outer loop; defaults are the thesis's ``mu = 2``, ``tau = 1.4``."""

    rho: float = 1.0
    mu: float = 2.0
    tau: float = 1.4
    rho_max: float = 1e6
    max_iter: int = 400
    inner_iter: int = 40
    tol_primal: float = 1e-2
    tol_dual: float = 1e-3
    tol_objective: float = 1e-4  # relative objective change over `window` iterations
    window: int = 10
    stall_raise: float = 0.9  # raise rho when infeasible and r > stall_raise * r a window ago
    time_budget: float | None = None  # wall-clock seconds for the whole solve (None: no limit)
    settle_after: int | None = 100  # from this iteration on, rho only grows (None: never)
    warm_rho: float = 0.1  # a warm-started solve (a later stage, a given init) starts at rho x this


def _kept(best: ADMMResult, iterations: int, elapsed: float, stop: str) -> ADMMResult:
    """The best feasible iterate, returned when the solver stops before converging."""
    best.iterations, best.solve_time, best.stop = iterations, elapsed, stop
    return best


def _evaluate(constraints: Sequence[Constraint], X: Array) -> list[Linearization]:
    return [c.evaluate(X) for c in constraints]


def family(c: Constraint) -> str:
    """Name of a constraint family: its kind, with the region for per-region families."""
    poly = getattr(c, "polygon", None)
    return c.kind if poly is None else f"{c.kind} ({poly.name})"


def family_violations(constraints: Sequence[Constraint], X: Array) -> dict[str, float]:
    """Largest distance of ``D(X)`` from its feasible set per family (0: the family holds)."""
    out: dict[str, float] = {}
    for c in constraints:
        v = c.evaluate(X).value
        gap = np.linalg.norm(v - c.project(v), axis=-1)
        name = family(c)
        out[name] = max(out.get(name, 0.0), float(gap.max(initial=0.0)))
    return out


def _worst(constraints: Sequence[Constraint], X: Array) -> str:
    fam = family_violations(constraints, X)
    if not fam:
        return "no constraints"
    name = max(fam, key=fam.__getitem__)
    return f"most violated constraint family: {name} ({fam[name]:.3g})"


def solve(
    objective: Objective,
    constraints: Sequence[Constraint],
    X0: Array,
    free: NDArray[np.bool_],
    feasible: Callable[[Array], bool],
    settings: ADMMSettings | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
    started: float | None = None,
) -> ADMMResult:
    """Run ADMM from ``X0``; only coordinates with ``free`` (same shape as ``X0``) move.

    ``objective(X) -> (Phi, dPhi/dX)`` is maximized. ``feasible(X)`` is the caller's
    independent check of the true constraints, required for convergence. ``started``: the
    ``time.perf_counter()`` the time budget counts from (default: now; a staged caller passes
    its own start, so the budget covers all its stages).
    """
    settings = settings or ADMMSettings()
    start = time.perf_counter() if started is None else started
    budget = settings.time_budget
    if budget is not None and not budget > 0:
        raise ValueError(f"time_budget must be positive seconds or None, got {budget}")
    deadline = np.inf if budget is None else start + budget

    def out_of_time() -> bool:
        return time.perf_counter() >= deadline

    def check_time(_: object) -> None:  # L-BFGS-B callback: stop the inner solve in time
        if out_of_time():
            raise StopIteration

    X = np.array(X0, dtype=np.float64)
    if not np.all(np.isfinite(X)):
        raise ADMMError("initial trajectories contain NaN or inf")
    mask = free.ravel()
    size = X.size
    lins = _evaluate(constraints, X)
    z = [c.project(lin.value) for c, lin in zip(constraints, lins, strict=True)]
    u = [np.zeros_like(zi) for zi in z]
    rho = settings.rho
    log: list[dict[str, float]] = []

    def augmented(x: Array) -> tuple[float, Array]:
        Xk = X.copy().ravel()
        Xk[mask] = x
        Xk = Xk.reshape(X.shape)
        phi, dphi = objective(Xk)
        val = -phi
        grad = -dphi.ravel().copy()
        for c, zi, ui in zip(constraints, z, u, strict=True):
            lin = c.evaluate(Xk)
            res = lin.value - zi + ui
            val += 0.5 * rho * float(np.sum(res * res))
            grad += rho * lin.vjp(res, size)
        return val, grad[mask]

    r_norm = s_norm = np.inf
    best: ADMMResult | None = None  # the feasible iterate of the highest objective so far
    for k in range(1, settings.max_iter + 1):
        opt = minimize(
            augmented,
            X.ravel()[mask],
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": settings.inner_iter},
            callback=None if budget is None else check_time,
        )
        flat = X.ravel().copy()
        flat[mask] = opt.x
        X = flat.reshape(X.shape)
        if not np.all(np.isfinite(X)):
            raise ADMMError(f"iteration {k}: NaN/inf in the trajectories (rho = {rho:g})")
        lins = _evaluate(constraints, X)
        r2 = s2 = 0.0
        for i, (c, lin) in enumerate(zip(constraints, lins, strict=True)):
            v = lin.value + u[i]
            zn = c.project(v)
            r2 += float(np.sum((lin.value - zn) ** 2))
            s2 += float(np.sum((zn - z[i]) ** 2))
            u[i] = v - zn
            z[i] = zn
        r_norm, s_norm = float(np.sqrt(r2)), float(rho * np.sqrt(s2))
        phi = objective(X)[0]
        ok = feasible(X)
        entry = {
            "iter": k,
            "objective": phi,
            "primal": r_norm,
            "dual": s_norm,
            "rho": rho,
            "feasible": float(ok),
        }
        log.append(entry)
        if progress is not None:
            progress(entry)
        if not np.isfinite(r_norm + s_norm + phi):
            raise ADMMError(f"iteration {k}: residuals or objective not finite")
        stalled = k > settings.window and abs(phi - log[-1 - settings.window]["objective"]) <= (
            settings.tol_objective * max(1.0, abs(phi))
        )
        if ok and r_norm <= settings.tol_primal and (s_norm <= settings.tol_dual or stalled):
            return ADMMResult(
                X, phi, k, True, r_norm, s_norm, rho, time.perf_counter() - start, log
            )
        if ok and (best is None or phi > best.objective):
            best = ADMMResult(X, phi, k, False, r_norm, s_norm, rho, 0.0, log, kept=k)
        if out_of_time():
            elapsed = time.perf_counter() - start
            result = ADMMResult(
                X, phi, k, False, r_norm, s_norm, rho, elapsed, log, stop="time_budget"
            )
            if best is not None:  # feasible but still moving: usable, reported as not converged
                return _kept(best, k, elapsed, "time_budget")
            its = f"{k} iteration" + "s" * (k != 1)
            raise BudgetError(
                f"time budget of {budget:g} s ran out after {its} ({elapsed:.2f} s) "
                f"at an infeasible iterate: primal residual {r_norm:.3g}, dual residual "
                f"{s_norm:.3g}, rho {rho:.3g}; {_worst(constraints, X)}",
                result,
            )
        factor = 1.0
        settling = settings.settle_after is not None and k >= settings.settle_after
        stuck = (
            (settling or not ok)
            and k % settings.window == 0
            and (settling or r_norm > settings.stall_raise * log[-settings.window]["primal"])
        )
        if r_norm > settings.mu * s_norm or stuck:
            factor = settings.tau if rho * settings.tau <= settings.rho_max else 1.0
        elif s_norm > settings.mu * r_norm and ok and not settling:
            factor = 1.0 / settings.tau
        if factor != 1.0:
            rho *= factor
            u = [ui / factor for ui in u]
    elapsed = time.perf_counter() - start
    result = ADMMResult(
        X, objective(X)[0], settings.max_iter, False, r_norm, s_norm, rho, elapsed, log, "max_iter"
    )
    if best is not None:  # feasible but still moving: usable, reported as not converged
        return _kept(best, settings.max_iter, elapsed, "max_iter")
    raise ADMMError(
        f"no convergence in {settings.max_iter} iterations (primal residual {r_norm:.3g}, "
        f"dual residual {s_norm:.3g}, rho {rho:.3g}, feasible False; "
        f"{_worst(constraints, X)})",
        result,
    )
