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
    envelope time constant ``time_constant`` (s) when the unmodelled torque is zero
    (q_p = 0): for the random-walk model with measurement variance r_p (N*m*s)^2 sampled
    at dt (intensity r_p dt) the observer is second order with
    w_n = (q_omega / (r_p dt))^(1/4) and damping 1/sqrt(2), so the error envelope decays
    as exp(-t/tau) with tau = sqrt(2)/w_n: q_omega = 4 r_p dt / tau^4. Scalar (one joint)
    only: :func:`kalman_tuning` explains why the coupled n-joint filter is not tuned so."""
    tau = np.asarray(time_constant, float)
    return 4.0 * np.asarray(r_p, float) * dt / tau**4


#: q_p floor of :func:`kalman_tuning`: q_p dt >= this factor times the largest eigenvalue of R_p.
Q_P_FLOOR_FACTOR = 10.0


def _filter_dare(Phi, C, Q, R, iterations: int = 80):
    """Prior covariance P of the steady-state Kalman filter,
    P = Phi P Phi^T - Phi P C^T (C P C^T + R)^-1 C P Phi^T + Q, by the structure-preserving
    doubling algorithm (quadratic convergence; ~100x faster than scipy's
    solve_discrete_are on the 2 x 2 problems of the tuning's bisection, same result)."""
    A = Phi.T.copy()
    G = C.T @ np.linalg.solve(R, C)
    H = Q.copy()
    I = np.eye(A.shape[0])
    for _ in range(iterations):
        W = np.linalg.inv(I + G @ H)
        A_new = A @ W @ A
        G_new = G + A @ W @ G @ A.T
        H_new = H + A.T @ H @ W @ A
        done = np.max(np.abs(H_new - H)) <= 1e-14 * max(np.max(np.abs(H_new)), 1e-300)
        A, G, H = A_new, G_new, H_new
        if done:
            break
    return 0.5 * (H + H.T)


def _scalar_closed_loop_pole(q_omega: float, q_p: float, r_p: float, dt: float) -> float:
    """Largest |eigenvalue| of the steady-state error dynamics (I - K C) Phi of one joint's
    Kalman observer of eq. 28 (random walk, exact Phi and Q_d for dt), from the discrete
    algebraic Riccati equation."""
    Phi = np.array([[1.0, dt], [0.0, 1.0]])
    Qd = np.array([[q_p * dt + q_omega * dt**3 / 3, q_omega * dt**2 / 2], [q_omega * dt**2 / 2, q_omega * dt]])
    C = np.array([[1.0, 0.0]])
    P = _filter_dare(Phi, C, Qd, np.array([[r_p]]))
    K = P @ C.T / (P[0, 0] + r_p)
    return float(np.max(np.abs(np.linalg.eigvals((np.eye(2) - K @ C) @ Phi))))


def _steady_state_gain(q_omega, q_p, R_p, dt):
    """Steady-state Kalman gain (2n x n) and error dynamics (I - K C) Phi (2n x 2n) of the
    full n-joint observer of eq. 28 (random walk) for a constant measurement covariance R_p."""
    from scipy.linalg import solve_discrete_are

    n = len(q_omega)
    I, Z = np.eye(n), np.zeros((n, n))
    Phi = np.block([[I, dt * I], [Z, I]])
    qw, qp = np.diag(q_omega), np.diag(q_p)
    Qd = np.block([[qp * dt + qw * dt**3 / 3, qw * dt**2 / 2], [qw * dt**2 / 2, qw * dt]])
    C = np.hstack([I, Z])
    P = solve_discrete_are(Phi.T, C.T, Qd, R_p)
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R_p)
    return K, (np.eye(2 * n) - K @ C) @ Phi


def kalman_time_constants(robot, q_omega, r_qd, q_p, *, dt: float = 1e-3, q_ref=None) -> np.ndarray:
    """Per-joint time constant (s) of the steady-state Kalman observer, from the full
    n-joint discrete Riccati equation with R_p = M(q_ref) R_qd M(q_ref)^T (section 3.3.2):
    tau_j = integral over t >= 0 of the error of omega_j after a unit step of the
    disturbance on joint j (the steady lag behind a ramp; for a first-order lag that is
    its time constant, for the q_p = 0 design of :func:`disturbance_intensity` the
    envelope time constant sqrt(2)/w_n). Sum of the error samples of
    e_{k+1} = (I - K C) Phi e_k, e_0 = [0; e_j], as a trapezoid: dt [(I - A)^-1 - I/2]_jj.
    The check of :func:`kalman_tuning`."""
    r = as_robot(robot)
    n = r.n_joints
    M = r.mass_matrix(np.zeros(n) if q_ref is None else np.asarray(q_ref, float))
    R_p = M @ np.diag(per_joint(r_qd, n, "r_qd", "(rad/s)^2")) @ M.T
    _, Acl = _steady_state_gain(per_joint(q_omega, n, "q_omega", "(N*m)^2/s"),
                                per_joint(q_p, n, "q_p", "(N*m)^2*s"), R_p, dt)
    S = np.linalg.inv(np.eye(2 * n) - Acl)
    return dt * (np.diag(S)[n:] - 0.5)


def kalman_tuning(robot, time_constant, *, r_qd=1e-6, q_p=None, dt: float = 1e-3, q_ref=None) -> dict:
    """Keyword arguments for :class:`KalmanDisturbanceObserver` whose steady-state gain
    gives joint j the time constant ``time_constant[j]`` (s) (section 3.3.2, eqs. 26-28).

    R_qd (rad/s)^2: given or from :func:`velocity_noise_variance`; R_p = M R_qd M^T at
    ``q_ref`` (rad; default the zero configuration, where the UR10e's inertia is largest).

    Method. R_p = M R_qd M^T is far from diagonal and badly conditioned (cond(M)^2, about
    1e4 on the UR10e) and it moves with M(q). If the gain is set by R_p (q_p = 0), a
    diagonal Q_omega cannot make the steady-state gain a per-joint (diagonal) one, and
    even the Q_omega that decouples it at one pose (M Q M^T) couples the joints again as
    M(q) changes: on the exact-model UR10e test a 10 N*m step then gave 110 N*m
    transients. So the unmodelled-torque intensity q_p (N*m)^2*s is kept at or above
    q_p dt = Q_P_FLOOR_FACTOR * lambda_max(R_p) (``q_p=None``: that floor; a given q_p
    is used as given, with a warning when below it). Then the momentum measurement is
    trusted over the model in every direction, the coupling of R_p enters the gain by
    at most 1/(1 + Q_P_FLOOR_FACTOR) and each joint is one scalar filter of eq. 28 with
    (q_p_j, q_omega_j, R_p[j, j]). For each joint q_omega_j is found by bisection (in
    log q_omega) on the scalar discrete Riccati equation (doubling algorithm, checked
    against scipy.linalg.solve_discrete_are) until the slowest closed-loop pole of the error dynamics is exp(-dt/tau_j): the
    disturbance estimate then lags like a first-order filter with time constant tau_j
    (q_omega ~ q_p / tau^2). :func:`kalman_time_constants` checks the result on the full
    n-joint Riccati equation.
    """
    import warnings

    r = as_robot(robot)
    n = r.n_joints
    rq = per_joint(r_qd, n, "r_qd", "(rad/s)^2")
    tau = per_joint(time_constant, n, "time_constant", "s")
    if np.any(tau <= 2 * dt):
        raise ValueError(f"time_constant = {tau} s; expected > 2 dt = {2 * dt} s for every joint")
    q0 = np.zeros(n) if q_ref is None else np.asarray(q_ref, float)
    M = r.mass_matrix(q0)
    R_p = M @ np.diag(rq) @ M.T
    floor = Q_P_FLOOR_FACTOR * float(np.linalg.eigvalsh(R_p).max()) / dt
    if q_p is None:
        qp = np.full(n, floor)
    else:
        qp = per_joint(q_p, n, "q_p", "(N*m)^2*s")
        if np.any(qp < floor):
            warnings.warn(f"kalman_tuning: q_p = {qp} (N*m)^2*s is below {floor:.3g}, where the coupling of "
                          "R_p = M R_qd M^T dominates the gain; the joints' time constants will not be the "
                          "requested ones", stacklevel=2)
    q_omega = np.empty(n)
    for j in range(n):
        target = np.exp(-dt / tau[j])
        # bracket in log10 q_omega around the continuous-time estimate of either regime
        # (q_p / tau^2 when q_p dominates, 4 R_p dt / tau^4 when R_p does); the pole
        # falls monotonically as q_omega grows
        centre = np.log10(qp[j] / tau[j] ** 2 + 4.0 * R_p[j, j] * dt / tau[j] ** 4)
        lo, hi = centre - 8.0, centre + 8.0
        for _ in range(45):  # 16 decades / 2^45: q_omega to ~1e-12 relative
            mid = 0.5 * (lo + hi)
            if _scalar_closed_loop_pole(10.0**mid, qp[j], R_p[j, j], dt) > target:
                lo = mid
            else:
                hi = mid
        q_omega[j] = 10.0 ** (0.5 * (lo + hi))
    return {"q_omega": q_omega, "r_qd": rq, "q_p": qp, "dt": dt}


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
        """Observer with q_omega (and q_p unless given) from :func:`kalman_tuning` for the
        per-joint time constant (s)."""
        extra = {k: kw.pop(k) for k in ("r_qd", "q_p", "dt", "q_ref") if k in kw}
        obs = cls(robot, **kalman_tuning(robot, time_constant, **extra), **kw)
        obs._time_constant = np.broadcast_to(np.asarray(time_constant, float), (obs.n,)).copy()
        return obs

    @property
    def time_constant(self) -> np.ndarray:
        """(n,) s: the per-joint time constant the tuning was made for (:meth:`tuned`), else the
        slowest disturbance pole of the steady-state filter at the zero configuration
        (:func:`kalman_time_constants`)."""
        tc = getattr(self, "_time_constant", None)
        if tc is None:
            c = self.config
            tc = kalman_time_constants(self.robot, np.asarray(c.q_omega), np.asarray(c.r_qd),
                                       np.asarray(c.q_p), dt=c.dt)
            self._time_constant = tc
        return tc

    @property
    def covariance(self) -> np.ndarray:
        return self._core.covariance
