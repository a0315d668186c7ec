"""Nonlinear disturbance observer (paper eqs. 17-21, section 3.1.1 and 3.3.1) and the
design of Y = X^-1: the analytic rule of eq. 21 and the LMI of eq. 20 (offline, cvxpy).
Algorithm: cpp/include/mbcd/observers/ndob.hpp."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from ..errors import FitError, require
from .base import DisturbanceObserver, as_robot


@dataclass(frozen=True)
class InertiaBounds:
    """Bounds of the model over sampled states (section 2.2.1, eq. 21).

    ``sigma2``: upper bound of M(q) (M <= sigma2 I), kg*m^2; ``sigma1``: lower bound
    (smallest eigenvalue seen), kg*m^2; ``xi``: upper bound of ||M_dot(q, qd)||_2 over
    the joint ranges and speed limits, kg*m^2/s; ``samples``: states sampled.
    """

    sigma2: float
    sigma1: float
    xi: float
    samples: int

    def as_dict(self) -> dict:
        return {"sigma2": self.sigma2, "sigma1": self.sigma1, "xi": self.xi, "samples": self.samples}


def inertia_bounds(robot, *, samples: int = 2000, seed: int = 0, margin: float = 1.0,
                   default_range: float = np.pi, default_speed: float = np.pi) -> InertiaBounds:
    """sigma2 = max lambda_max(M(q)) and xi = max ||M_dot||_2 from ``samples`` random
    states: q uniform within the joint limits, qd uniform within +-velocity limit
    (joints without limits use +-``default_range`` rad and +-``default_speed`` rad/s).
    M_dot = sum_i qd_i dM/dq_i by a central difference of M along qd. Both bounds are
    multiplied by ``margin`` (>= 1) to cover states between the samples.
    """
    r = as_robot(robot)
    n = r.n_joints
    lo, hi = r.position_lower.copy(), r.position_upper.copy()
    lo[~np.isfinite(lo)] = -default_range
    hi[~np.isfinite(hi)] = default_range
    v = r.velocity_limit.copy()
    v[~np.isfinite(v)] = default_speed
    rng = np.random.default_rng(seed)
    q = rng.uniform(lo, hi, size=(samples, n))
    qd = rng.uniform(-v, v, size=(samples, n))
    M = r.mass_matrix(q)
    h = 1e-6
    Mdot = (r.mass_matrix(q + h * qd) - r.mass_matrix(q - h * qd)) / (2 * h)
    eig = np.linalg.eigvalsh(M)
    xi = float(np.max(np.linalg.norm(Mdot, ord=2, axis=(1, 2))))
    return InertiaBounds(sigma2=float(eig[:, -1].max()) * margin, sigma1=float(eig[:, 0].min()),
                         xi=xi * margin, samples=int(samples))


def ndob_gain_analytic(beta: float, bounds: InertiaBounds, n: int) -> np.ndarray:
    """Y = 0.5 (xi + 2 beta sigma2) I of eq. 21 (N*m*s); ``beta`` the minimum convergence rate, 1/s."""
    if not beta > 0:
        raise ValueError(f"beta = {beta}; expected a convergence rate > 0 (1/s)")
    return 0.5 * (bounds.xi + 2.0 * beta * bounds.sigma2) * np.eye(n)


def ndob_gain_lmi(bounds: InertiaBounds, gamma, *, beta=None, n: int | None = None) -> np.ndarray:
    """Y from the LMI of eq. 20, solved offline with cvxpy (Clarabel):

        [[Y + Y^T - xi I, Y^T], [Y, Gamma^-1]] >= 0,   Y symmetric,

    with Gamma = diag(``gamma``) (per joint, SPD). With ``beta`` (1/s, scalar or per
    joint) the per-joint rates are imposed as Y >= sigma2 diag(beta), so that
    L = Y M^-1 converges at least at beta_i along joint i; the smallest such Y
    (minimum trace: least noise amplification, section 3.3.1) is returned. Raises
    FitError when the LMI is infeasible (Gamma too large for the requested rates).
    """
    cp = require("cvxpy", "the NDOB LMI design (eq. 20)")
    g = np.asarray(gamma, float)
    n = n or g.size
    g = np.full(n, float(g)) if g.ndim == 0 else g
    if g.shape != (n,) or np.any(g <= 0):
        raise ValueError(f"gamma must be positive, scalar or ({n},)")
    Y = cp.Variable((n, n), symmetric=True)
    lmi = cp.bmat([[2 * Y - bounds.xi * np.eye(n), Y], [Y, np.diag(1.0 / g)]])
    cons = [0.5 * (lmi + lmi.T) >> 0]
    if beta is not None:
        b = np.asarray(beta, float)
        b = np.full(n, float(b)) if b.ndim == 0 else b
        cons.append(Y - bounds.sigma2 * np.diag(b) >> 0)
    else:
        cons.append(Y >> 1e-9 * np.eye(n))
    prob = cp.Problem(cp.Minimize(cp.trace(Y)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:  # pragma: no cover - solver crash
        raise FitError(f"NDOB LMI (eq. 20): solver failed: {exc}") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or Y.value is None:
        raise FitError(f"NDOB LMI (eq. 20) is {prob.status}: no Y for gamma={g} and beta={beta}; "
                       "lower gamma or beta")
    Yv = 0.5 * (Y.value + Y.value.T)
    # tiny solver negativity would make the C++ Cholesky check fail: lift to PD
    w = np.linalg.eigvalsh(Yv)
    if w[0] <= 0:
        Yv = Yv + (abs(w[0]) + 1e-9 * max(1.0, w[-1])) * np.eye(n)
    return Yv


class NonlinearDisturbanceObserver(DisturbanceObserver):
    """NDOB, eqs. 17-19: psi = Y qd, L = Y M^-1, z(0) = -psi, implicit Euler (C++).

    Give ``y`` (n x n SPD, N*m*s) directly, or ``beta`` (1/s): Y from eq. 21 with xi and
    sigma2 from :func:`inertia_bounds` (available afterwards as :attr:`bounds`).
    Every mode of the estimation error then converges at least at rate beta.
    """

    kind = "ndob"

    def __init__(self, robot, beta: float | None = None, *, y=None, bounds: InertiaBounds | None = None,
                 samples: int = 2000):
        super().__init__(robot)
        self.bounds = bounds
        if y is None and beta is None:
            beta = 20.0  # the default tuning, 1/s
        #: the guaranteed minimum convergence rate (1/s), None when only ``y`` was given
        self.beta = None if beta is None else float(beta)
        if y is None:
            if self.bounds is None:
                self.bounds = inertia_bounds(self.robot, samples=samples)
            y = ndob_gain_analytic(beta, self.bounds, self.n)
        Y = np.asarray(y, float)
        if Y.ndim == 0:
            Y = float(Y) * np.eye(self.n)
        c = _core.NdobConfig()
        c.y = Y
        self.config = c
        try:
            self._core = _core.NonlinearDisturbanceObserver(self.robot.core, c)
        except ValueError as exc:
            raise ValueError(f"NDOB: {exc}") from exc

    @property
    def time_constant(self):
        """1/beta per joint, s (beta: the guaranteed minimum convergence rate of eq. 21 or of the
        LMI of eq. 20), or None when only ``y`` was given."""
        return None if self.beta is None else np.full(self.n, 1.0 / self.beta)
