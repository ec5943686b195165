"""The reference program of ``benchmarks/planner.py`` (:mod:`baselines.planners.nlp`): its
CasADi expressions equal the numpy ones, the lifted formulation's hand-assembled derivatives
equal CasADi's own AD, and IPOPT's plan of the small secured problem meets its constraints."""

import numpy as np
import pytest

from baselines.planners.admm.check import violations
from baselines.planners.admm.problems import SMALL_SECURED
from baselines.planners.nlp import NLP, _lifted, solve_ipopt
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.security import audit

ca = pytest.importorskip("casadi", reason="casadi is not installed (pip install -e .)")


def _nlp(process_noise: float = 0.0) -> NLP:
    spec = {**SMALL_SECURED, "field": {"process_noise": process_noise}}
    return NLP.build(Scenario.from_dict(spec), secured=True)


@pytest.mark.parametrize("process_noise", [0.0, 0.1])
def test_casadi_objective_and_rows_equal_numpy_at_random_points(process_noise):
    nlp = _nlp(process_noise)
    x = ca.SX.sym("x", nlp.n)
    F = ca.Function("F", [x], [nlp.casadi_objective(x), nlp.casadi_rows(x)])
    rng = np.random.default_rng(0)
    for _ in range(5):
        xr = rng.uniform(nlp.lo, nlp.hi)
        f, g = F(xr)
        assert float(f) == pytest.approx(nlp.objective(xr)[0], abs=1e-9)
        np.testing.assert_allclose(
            np.asarray(g).ravel(), nlp.constraints(nlp.full(xr)), rtol=0, atol=1e-9
        )


@pytest.mark.parametrize("process_noise", [0.0, 0.1])
def test_lifted_derivatives_equal_casadi_ad(process_noise):
    nlp = _nlp(process_noise)
    x = ca.SX.sym("x", nlp.n)
    rows = nlp.casadi_rows(x)
    m = rows.shape[0]
    problem, derivs, (z0, *_) = _lifted(nlp, x, rows, np.zeros(m), np.full(m, np.inf))
    z, f, g = problem["x"], problem["f"], problem["g"]
    lam, sigma = ca.SX.sym("lam", g.shape[0]), ca.SX.sym("sigma")
    jac = ca.Function("auto_jacobian", [z], [ca.jacobian(g, z)])
    hess = ca.Function(
        "auto_hessian", [z, sigma, lam], [ca.triu(ca.hessian(sigma * f + ca.dot(lam, g), z)[0])]
    )
    rng = np.random.default_rng(1)
    for _ in range(3):
        zr = z0 + rng.normal(0.0, 0.3, z0.shape)
        lr, sr = rng.normal(0.0, 1.0, g.shape[0]), rng.uniform()
        J = derivs["jac_g"](zr, [])[1]
        H = derivs["hess_lag"](zr, [], sr, lr)
        assert float(ca.mmax(ca.fabs(ca.densify(J - jac(zr))))) <= 1e-9
        assert float(ca.mmax(ca.fabs(ca.densify(H - hess(zr, sr, lr))))) <= 1e-9


def test_ipopt_plan_of_the_small_secured_problem_meets_its_constraints():
    nlp = _nlp()
    r = solve_ipopt(nlp, time_budget=30.0)
    assert r.success, r.status
    assert nlp.constraints(r.X).min() >= -1e-6  # the margined rows
    sc = nlp.scenario
    assert max(violations(sc, r.X, secured=True).values()) <= 1e-6  # the true constraints
    assert audit(Plan.from_simple(sc, r.X, nlp.schedule)).secure
    assert nlp.field.objective(r.X) > nlp.field.objective(nlp.X0)
