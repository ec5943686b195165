"""Minimum-uncertainty mapping objective (Sec. 2.4): information-form Kalman filter over a field.

The field is a grid of points ``c_l`` (:meth:`Scenario.field_points`), each carrying an
independent, slowly varying quantity. With independent points and a diagonal process noise ``Q``
the information matrix stays diagonal, so eq. (2.2) runs point-wise on its diagonal ``y``:

    y_0 = 0,    y_j = y_{j-1} / (1 + q y_{j-1}) + I_j(q_j),    j = 1..T            (2.2)

with the measurement information of eq. (2.4), a Gaussian of the robot-point distance ``r``:

    [I_j]_l = sum_i K * g(|c_l - q_ij|),   g(r) = exp(-r^2 / 2 sigma^2) - exp(-R^2 / 2 sigma^2)

for ``r < R`` (the sensing range) and 0 beyond. We subtract the Gaussian's value at ``R`` so that
the information falls *continuously* to zero at the sensing range (a hard cut-off would make the
objective discontinuous and break the quasi-Newton line searches of the planner).

The planner maximizes a smooth minimum of ``y_T``. Eq. (2.6) as printed, ``log sum exp(a_i)``, is a
smooth *maximum*; the smooth minimum it means is

    softmin_beta(a) = -(1/beta) log sum_l exp(-beta a_l)  <=  min_l a_l,

which tends to ``min a`` as the temperature ``beta`` grows (the gap is at most ``log(N)/beta``).
Everything is vectorized over time, robots and field points; :meth:`InformationField.gradient`
returns the analytic gradient with respect to every waypoint (a reverse sweep through eq. 2.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.scenario import Scenario

Array = NDArray[np.float64]

DEFAULT_BETA = 4.0
"""Default softmin temperature (1/m^0 units of information); gap to the true min <= log(N)/beta."""


def softmin(a: ArrayLike, beta: float = DEFAULT_BETA) -> float:
    """``-(1/beta) log sum exp(-beta a)``: a smooth lower bound of ``min(a)`` (see module doc)."""
    a = np.asarray(a, dtype=np.float64)
    m = a.min()
    return float(m - np.log(np.exp(-beta * (a - m)).sum()) / beta)


def softmin_weights(a: ArrayLike, beta: float = DEFAULT_BETA) -> Array:
    """Gradient of :func:`softmin` with respect to ``a``: softmax weights of ``-beta a``."""
    a = np.asarray(a, dtype=np.float64)
    w = np.exp(-beta * (a - a.min()))
    return w / w.sum()


@dataclass(frozen=True)
class InformationField:
    """The field points and sensor model of a scenario; evaluates ``y_T`` and the objective."""

    points: Array
    sigma: float
    gain: float
    sensing_range: float
    process_noise: float
    beta: float = DEFAULT_BETA

    @classmethod
    def from_scenario(cls, scenario: Scenario, beta: float = DEFAULT_BETA) -> InformationField:
        f = scenario.field
        if not beta > 0:
            raise ValueError(f"softmin temperature beta must be > 0, got {beta}")
        return cls(
            scenario.field_points(), f.sigma_c, f.gain, f.sensing_range, f.process_noise, beta
        )

    # --- eq. (2.4) ----------------------------------------------------------------------------
    def _kernel(self, x: Array) -> tuple[Array, Array]:
        """Information ``(..., L)`` of positions ``x (..., 2)`` and its derivative factor.

        Returns ``(g, dg)`` with ``dI/dx = dg[..., None] * (x - c)`` per point.
        """
        c = self.points
        r2 = np.einsum("...k,...k->...", x, x)[..., None] + np.einsum("lk,lk->l", c, c)
        r2 = np.maximum(r2 - 2.0 * (x @ c.T), 0.0)  # |x - c|^2 by one matrix product
        s2 = self.sigma**2
        inside = r2 < self.sensing_range**2
        e = np.exp(-r2 / (2 * s2))
        g = np.where(inside, self.gain * (e - np.exp(-(self.sensing_range**2) / (2 * s2))), 0.0)
        dg = np.where(inside, -self.gain * e / s2, 0.0)
        return g, dg

    def measure(self, positions: ArrayLike) -> Array:
        """Information ``(..., L)`` each position ``(..., 2)`` gives every field point (2.4)."""
        return self._kernel(np.asarray(positions, dtype=np.float64))[0]

    def measurements(self, trajectories: ArrayLike) -> Array:
        """``I_j`` for ``j = 0..T``: ``(T+1, L)``, summed over the robots (eq. 2.4)."""
        x = np.asarray(trajectories, dtype=np.float64)
        g, _ = self._kernel(np.swapaxes(x, 0, 1))  # (T+1, P, L)
        return g.sum(axis=1)

    # --- eq. (2.2) ----------------------------------------------------------------------------
    def _recursion(self, meas: Array) -> Array:
        q = self.process_noise
        if q == 0.0:  # no process noise: information just adds up
            y = np.cumsum(meas, axis=0)
            return y - meas[0]
        y = np.zeros_like(meas)
        for j in range(1, len(meas)):
            y[j] = y[j - 1] / (1.0 + q * y[j - 1]) + meas[j]
        return y

    def information(self, trajectories: ArrayLike) -> Array:
        """Diagonal of ``Y_j`` for ``j = 0..T`` (``(T+1, L)``); ``Y_0 = 0`` (no prior)."""
        return self._recursion(self.measurements(trajectories))

    def final_information(self, trajectories: ArrayLike) -> Array:
        """``diag(Y_T)``: the information of every field point at the end of the mission."""
        return self.information(trajectories)[-1]

    def objective(self, trajectories: ArrayLike) -> float:
        """``softmin_beta(diag(Y_T))`` (to be maximized)."""
        return softmin(self.final_information(trajectories), self.beta)

    def value_and_gradient(self, trajectories: ArrayLike) -> tuple[float, Array]:
        """Objective and its gradient ``(P, T+1, 2)`` with respect to every waypoint.

        Reverse sweep: ``lam_T = softmin weights``, ``lam_{j-1} = lam_j / (1 + q y_{j-1})^2``;
        ``dPhi/dq_ij = sum_l lam_jl dI_jl/dq_ij`` for ``j >= 1`` (``q_i0`` is never measured).
        """
        x = np.asarray(trajectories, dtype=np.float64)
        xt = np.swapaxes(x, 0, 1)  # (T+1, P, 2)
        g, dg = self._kernel(xt)  # (T+1, P, L)
        y = self._recursion(g.sum(axis=1))
        q = self.process_noise
        w_T = softmin_weights(y[-1], self.beta)
        if q == 0.0:
            lam = np.broadcast_to(w_T, y.shape)
        else:
            lam = np.empty_like(y)
            lam[-1] = w_T
            for j in range(len(y) - 1, 0, -1):
                lam[j - 1] = lam[j] / (1.0 + q * y[j - 1]) ** 2
        w = dg * lam[:, None, :]  # (T+1, P, L)
        # sum_l w_l (x - c_l) = x sum_l w_l - sum_l w_l c_l
        grad = xt * w.sum(axis=-1)[..., None] - w @ self.points
        grad[0] = 0.0
        return softmin(y[-1], self.beta), np.swapaxes(grad, 0, 1)

    def gradient(self, trajectories: ArrayLike) -> Array:
        """Gradient of :meth:`objective`, ``(P, T+1, 2)``."""
        return self.value_and_gradient(trajectories)[1]
