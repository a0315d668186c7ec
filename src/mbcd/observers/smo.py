"""Sliding mode momentum observer (super-twisting, paper eqs. 29-30, section 3.1.3) and
its tuning helper (section 3.3.3). Algorithm: cpp/include/mbcd/observers/sliding_mode.hpp."""
from __future__ import annotations

import numpy as np

from .. import _core
from .base import DisturbanceObserver, coriolis_method, per_joint


def smo_tuning(n: int, s=400.0, *, t=None, time_constant=None, pole_ratio: float = 4.0, dt: float = 1e-3) -> dict:
    """Gains of eq. 30 following section 3.3.3 (Garofalo et al. 2019).

    * ``s`` S1 (N*m/s per joint), ``t`` T1; T1 = 1.5 sqrt(S1) when not given.
    * ``time_constant`` (s): adds the linear terms of eq. 30, read as a second-order
      linear filter with poles -1/tau and -pole_ratio/tau: T2 = (1 + r)/tau,
      S2 = r/tau^2 (1/s, 1/s^2). With r = 4 its step response is within 0.9 % after
      5 tau, so tau is the time constant this tuning prescribes. None: eq. 29 (T2 = S2 = 0).
    * ``tanh_slope`` k (1/(N*m*s)) of tanh(k e) is chosen so that explicit Euler at
      ``dt`` stays well inside its stability region: T1 sqrt(k) dt <= 0.5 and
      S1 k dt^2 <= 0.25.
    Returns keyword arguments for :class:`SlidingModeObserver`.
    """
    S1 = per_joint(s, n, "s", "N*m/s")
    T1 = 1.5 * np.sqrt(S1) if t is None else per_joint(t, n, "t", "(N*m)^0.5/s^0.5")
    out = {"t1": T1, "s1": S1}
    if time_constant is not None:
        tau = per_joint(time_constant, n, "time_constant", "s")
        out["t2"] = (1.0 + pole_ratio) / tau
        out["s2"] = pole_ratio / tau**2
    k_t = np.min((0.5 / (np.maximum(T1, 1e-12) * dt)) ** 2)
    k_s = np.min(0.25 / (np.maximum(S1, 1e-12) * dt * dt))
    out["tanh_slope"] = float(min(k_t, k_s))
    return out


class SlidingModeObserver(DisturbanceObserver):
    """Super-twisting momentum observer, eq. 30 (eq. 29 when t2 = s2 = 0).

    Diagonal gains per joint (scalar or (n,)): ``t1`` T1, ``s1`` S1 (N*m/s), ``t2`` T2
    (1/s), ``s2`` S2 (1/s^2). sgn is replaced by tanh(``tanh_slope`` * e), e = p_hat - p
    in N*m*s. Explicit Euler, p_hat(0) = p(0). See :func:`smo_tuning`.
    """

    kind = "smo"

    def __init__(self, robot, t1=30.0, s1=400.0, t2=0.0, s2=0.0, *, tanh_slope: float = 100.0,
                 max_substep: float = 2e-3, coriolis: str = "analytic", fd_step: float = 1e-6):
        super().__init__(robot)
        c = _core.SlidingModeConfig()
        c.t1 = per_joint(t1, self.n, "t1", "(N*m)^0.5/s^0.5")
        c.s1 = per_joint(s1, self.n, "s1", "N*m/s")
        c.t2 = per_joint(t2, self.n, "t2", "1/s")
        c.s2 = per_joint(s2, self.n, "s2", "1/s^2")
        c.tanh_slope = float(tanh_slope)
        c.max_substep = float(max_substep)
        c.coriolis = coriolis_method(coriolis)
        c.fd_step = float(fd_step)
        self.config = c
        self._core = _core.SlidingModeObserver(self.robot.core, c)

    @classmethod
    def tuned(cls, robot, s=400.0, *, time_constant=0.02, dt: float = 1e-3, **kw) -> "SlidingModeObserver":
        """Observer with gains from :func:`smo_tuning`."""
        from .base import as_robot

        r = as_robot(robot)
        return cls(r, **smo_tuning(r.n_joints, s, time_constant=time_constant, dt=dt), **kw)

    @property
    def time_constant(self):
        """(n,) s from the linear terms of eq. 30: the slower root of s^2 + T2 s + S2
        (as :func:`smo_tuning` places them); None for eq. 29 (T2 = S2 = 0), whose finite-time
        convergence depends on the disturbance, not on a time constant."""
        t2, s2 = np.asarray(self.config.t2), np.asarray(self.config.s2)
        if not (np.all(t2 > 0) and np.all(s2 > 0)):
            return None
        disc = np.sqrt(np.maximum(t2 * t2 - 4.0 * s2, 0.0))
        return 2.0 / (t2 - disc)  # 1 / slow pole, slow pole = (T2 - sqrt(T2^2 - 4 S2)) / 2
