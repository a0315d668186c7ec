"""Kalman disturbance observer (paper eqs. 26-28, sections 3.1.4 and 3.3.2) and its
tuning from data. Algorithm: cpp/include/mbcd/observers/kalman.hpp."""
from __future__ import annotations

import numpy as np

from .. import _core
from ..errors import InputError
from .base import DisturbanceObserver, as_robot, coriolis_method, per_joint


def velocity_noise_variance(qd) -> np.ndarray:
    """R_qd (rad/s)^2 per joint from a constant-velocity motion (section 3.3.2): the
    variance of qd minus its best straight-line fit over the segment ((N, n) or (N,))."""
    a = np.asarray(qd, float)
    a = a[:, None] if a.ndim == 1 else a
    if a.shape[0] < 3:
        raise InputError(f"a constant-velocity segment of {a.shape[0]} samples is too short; expected >= 3")
    k = np.arange(a.shape[0], dtype=float)
    A = np.column_stack([np.ones_like(k), k])
    coef, *_ = np.linalg.lstsq(A, a, rcond=None)
    return np.var(a - A @ coef, axis=0, ddof=2)


def unmodelled_torque_intensity(robot, log, joint: int) -> float:
    """q_p (N*m)^2*s of one joint from a log in which (mainly) that joint moves (section 3.3.2):
    tau_um = ID(q, qd, qdd) - tau with qdd the central difference of qd (offline), and
    q_p = var(tau_um) * dt (white noise sampled at dt). ``joint`` is 0-based."""
    r = as_robot(robot)
    t = np.asarray(log.t, float)
    qdd = np.gradient(np.asarray(log.qd, float), t, axis=0)
    res = r.inverse_dynamics(log.q, log.qd, qdd) - np.asarray(log.tau, float)
    dt = float(np.median(np.diff(t)))
    return float(np.var(res[1:-1, joint]) * dt)


def disturbance_intensity(time_constant, r_p, dt: float) -> np.ndarray:
    """q_omega (N*m)^2/s that gives the steady-state Kalman observer of one joint the
    envelope time constant ``time_constant`` (s): for the random-walk model with
    measurement variance r_p (N*m*s)^2 sampled at dt (intensity r_p dt) the observer is
    second order with w_n = (q_omega / (r_p dt))^(1/4) and damping 1/sqrt(2), so the
    error envelope decays as exp(-t/tau) with tau = sqrt(2)/w_n:
    q_omega = 4 r_p dt / tau^4."""
    tau = np.asarray(time_constant, float)
    return 4.0 * np.asarray(r_p, float) * dt / tau**4


def kalman_tuning(robot, time_constant, *, r_qd=1e-6, q_p=0.0, dt: float = 1e-3, q_ref=None) -> dict:
    """Keyword arguments for :class:`KalmanDisturbanceObserver`: R_qd (given or from
    :func:`velocity_noise_variance`), q_p (given or from :func:`unmodelled_torque_intensity`)
    and q_omega from :func:`disturbance_intensity` with R_p = M R_qd M^T taken at ``q_ref``
    (default: zero configuration) on the diagonal."""
    r = as_robot(robot)
    n = r.n_joints
    rq = per_joint(r_qd, n, "r_qd", "(rad/s)^2")
    q0 = np.zeros(n) if q_ref is None else np.asarray(q_ref, float)
    M = r.mass_matrix(q0)
    r_p = np.diag(M @ np.diag(rq) @ M.T)
    return {"q_omega": disturbance_intensity(per_joint(time_constant, n, "time_constant", "s"), r_p, dt),
            "r_qd": rq, "q_p": per_joint(q_p, n, "q_p", "(N*m)^2*s"), "dt": dt}


class KalmanDisturbanceObserver(DisturbanceObserver):
    """Kalman filter on the extended state [p; omega] of eq. 28, tau_d = omega (C++).

    ``q_omega`` (N*m)^2/s: random-walk intensity of the disturbance (the tuning knob,
    section 3.3.2); ``r_qd`` (rad/s)^2: velocity noise, R_p = M R_qd M^T; ``q_p``
    (N*m)^2*s: unmodelled torque. ``dt`` (s): nominal sampling time for the exact
    precomputed discretisation; ``g_matrix`` (n x n, 1/s): disturbance model of eq. 27
    (None: random walk). See :func:`kalman_tuning`.
    """

    kind = "kalman"

    def __init__(self, robot, q_omega=1e4, r_qd=1e-6, q_p=0.0, *, dt: float = 1e-3, g_matrix=None,
                 p0_omega=0.0, dt_tolerance: float = 1e-6, coriolis: str = "analytic", fd_step: float = 1e-6):
        super().__init__(robot)
        c = _core.KalmanConfig()
        c.q_omega = per_joint(q_omega, self.n, "q_omega", "(N*m)^2/s")
        c.r_qd = per_joint(r_qd, self.n, "r_qd", "(rad/s)^2")
        c.q_p = per_joint(q_p, self.n, "q_p", "(N*m)^2*s")
        c.p0_omega = per_joint(p0_omega, self.n, "p0_omega", "(N*m)^2")
        if g_matrix is not None:
            c.g_matrix = np.asarray(g_matrix, float)
        c.dt = float(dt)
        c.dt_tolerance = float(dt_tolerance)
        c.coriolis = coriolis_method(coriolis)
        c.fd_step = float(fd_step)
        self.config = c
        self._core = _core.KalmanDisturbanceObserver(self.robot.core, c)

    @classmethod
    def tuned(cls, robot, time_constant=0.02, **kw) -> "KalmanDisturbanceObserver":
        """Observer with q_omega from :func:`kalman_tuning` for the envelope time constant (s)."""
        extra = {k: kw.pop(k) for k in ("r_qd", "q_p", "dt", "q_ref") if k in kw}
        return cls(robot, **kalman_tuning(robot, time_constant, **extra), **kw)

    @property
    def covariance(self) -> np.ndarray:
        return self._core.covariance
