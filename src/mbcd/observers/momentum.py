"""Momentum observer (paper eq. 25) and its design as a linear state observer of eq. 28
by pole placement (section 3.3.2). The algorithms are in C++:
cpp/include/mbcd/observers/momentum.hpp and kalman.hpp (fixed-gain mode)."""
from __future__ import annotations

import numpy as np

from .. import _core
from .base import DisturbanceObserver, coriolis_method, per_joint


class MomentumObserver(DisturbanceObserver):
    """Momentum observer, eq. 25: tau_d = L {p - int(tau + C^T qd - g - F + tau_d) - p(0)}.

    ``gain`` L (1/s, scalar or per joint): each joint's estimate is a first-order lag of
    the true disturbance with time constant 1/L (section 3.3.2). Trapezoidal
    integration, integrator started at -p(0) (section 3.1.2). ``coriolis``:
    'analytic' or 'finite_difference' (eq. 37) for C^T qd.
    """

    kind = "momentum"

    def __init__(self, robot, gain=50.0, *, coriolis: str = "analytic", fd_step: float = 1e-6):
        super().__init__(robot)
        c = _core.MomentumConfig()
        c.gain = per_joint(gain, self.n, "gain", "1/s")
        c.coriolis = coriolis_method(coriolis)
        c.fd_step = float(fd_step)
        self.config = c
        self._core = _core.MomentumObserver(self.robot.core, c)

    @property
    def time_constant(self) -> np.ndarray:
        """1/L per joint, s."""
        return 1.0 / np.asarray(self.config.gain)


def pole_placement_gain(poles, dt: float) -> np.ndarray:
    """Measurement-update gain K (2n x n) of a linear state observer of eq. 28 with
    random-walk disturbance (G = 0), per joint, placing the observer poles.

    ``poles``: (n, 2) continuous-time poles in 1/s (real, negative; or complex
    conjugate pairs) per joint — 2n parameters (section 3.3.2 speaks of 12 for the
    UR10e). The discrete observer predicts with Phi = [[1, dt], [0, 1]] and corrects
    x += K (p - p_hat); its error dynamics (I - K C) Phi then has eigenvalues
    z = exp(pole * dt). Per joint (k1 on p, k2 on omega):
    k1 = 1 - z1 z2, k2 = (1 - z1)(1 - z2) / dt.
    """
    P = np.asarray(poles, dtype=complex)
    if P.ndim != 2 or P.shape[1] != 2:
        raise ValueError(f"poles has shape {P.shape}; expected (n, 2): two poles (1/s) per joint")
    if not (dt > 0):
        raise ValueError(f"dt = {dt}; expected > 0 s")
    if np.any(P.real >= 0):
        raise ValueError("every pole must have a negative real part (1/s) for a stable observer")
    z = np.exp(P * dt)
    k1 = 1.0 - z[:, 0] * z[:, 1]
    k2 = (1.0 - z[:, 0]) * (1.0 - z[:, 1]) / dt
    if np.max(np.abs(k1.imag)) > 1e-9 or np.max(np.abs(k2.imag)) > 1e-6:
        raise ValueError("complex poles must come in conjugate pairs within a joint")
    n = P.shape[0]
    K = np.zeros((2 * n, n))
    K[np.arange(n), np.arange(n)] = k1.real
    K[n + np.arange(n), np.arange(n)] = k2.real
    return K


class PolePlacementObserver(DisturbanceObserver):
    """Linear state observer of eq. 28 (random-walk disturbance) with gains from
    :func:`pole_placement_gain` (section 3.3.2). Runs in C++ as the Kalman observer's
    fixed-gain mode. ``poles`` (n, 2) in 1/s, or a scalar pair applied to every joint;
    ``dt`` the sampling time the gain is designed for (s)."""

    kind = "momentum_poles"

    def __init__(self, robot, poles=(-50.0, -250.0), *, dt: float = 1e-3, coriolis: str = "analytic"):
        super().__init__(robot)
        P = np.asarray(poles, dtype=complex)
        if P.shape == (2,):
            P = np.tile(P, (self.n, 1))
        self.poles = P
        c = _core.KalmanConfig()
        c.fixed_gain = pole_placement_gain(P, dt)
        c.dt = float(dt)
        c.coriolis = coriolis_method(coriolis)
        self.config = c
        self._core = _core.KalmanDisturbanceObserver(self.robot.core, c)

    @property
    def time_constant(self) -> np.ndarray:
        """1 / (slowest |Re(pole)|) per joint, s."""
        return 1.0 / np.min(np.abs(self.poles.real), axis=1)
