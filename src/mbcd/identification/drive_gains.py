"""Drive gains from an unloaded and a loaded run (paper eqs. 9-10, Gautier and Briot 2014).

With currents i_u, i_l (A), unknown base parameters pi_b, unknown payload parameters
pi_lu (its 9 inertial parameters other than the mass, in the last joint's frame) and the
known payload mass m_l (kg)::

    [     0     ]   [ W_b(u)   0      -I_u ] [ pi_b  ]
    [ -W_lk m_l ] = [ W_b(l)  W_lu    -I_l ] [ pi_lu ]                       (eq. 10)
                                             [  K    ]

(signs arranged so that K multiplies the measured currents, tau = K * i). I_u, I_l are the
stacked currents placed in joint columns: row k*n+j holds i_j(k) in column j.
Variants: ``'ols'`` (least squares), ``'tls'`` (total least squares on [A | y], smallest
right singular vector) and ``'constrained'`` (least squares with K >= k_min > 0, cvxpy).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FitError
from ..model.parameters import PARAMETERS_PER_JOINT
from .base_parameters import BaseParameters
from .estimation import check_excitation

METHODS = ("ols", "tls", "constrained")


@dataclass
class DriveGainResult:
    """``gains`` (n,) N*m/A, ``method``, ``payload`` (10,) [Ixx..Izz hx hy hz m] of the load in
    the last joint frame (m known), ``pi_b`` (r,) base parameters, ``residual_rms``."""

    gains: np.ndarray
    method: str
    payload: np.ndarray
    pi_b: np.ndarray
    residual_rms: float

    def summary(self) -> dict:
        return {"method": self.method, "gains": self.gains.tolist(),
                "payload": self.payload.tolist(), "residual_rms": self.residual_rms}


def _current_block(i) -> np.ndarray:
    i = np.asarray(i, float)
    N, n = i.shape
    out = np.zeros((N * n, n))
    out[np.arange(N * n), np.tile(np.arange(n), N)] = i.reshape(-1)
    return out


def drive_gain_system(robot, base: BaseParameters, unloaded, loaded, load_mass: float):
    """(A, y, column scales) of eq. 10. ``unloaded`` / ``loaded``: (q, qd, qdd, current)
    arrays (rad, rad/s, rad/s^2, A), e.g. from :func:`mbcd.identification.processing.process`."""
    n = robot.n_joints
    qu, qdu, qddu, iu = unloaded
    ql, qdl, qddl, il = loaded
    Wu = robot.regressor(qu, qdu, qddu)
    Wl = robot.regressor(ql, qdl, qddl)
    o = PARAMETERS_PER_JOINT * (n - 1)
    W_load = Wl[:, o:o + 10]  # a rigid payload on the last link adds to its 10 parameters
    Wbu, Wbl = base.regressor(Wu), base.regressor(Wl)
    check_excitation(np.vstack([Wbu, Wbl]), base)
    A = np.block([[Wbu, np.zeros((Wbu.shape[0], 9)), -_current_block(iu)],
                  [Wbl, W_load[:, :9], -_current_block(il)]])
    y = np.concatenate([np.zeros(Wbu.shape[0]), -W_load[:, 9] * float(load_mass)])
    s = np.linalg.norm(A, axis=0)
    s[s == 0] = 1.0
    return A, y, s


def estimate_drive_gains(robot, base: BaseParameters, unloaded, loaded, load_mass: float,
                         method: str = "ols", min_gain: float = 1e-3) -> DriveGainResult:
    """Drive gains K (N*m/A) by eq. 10 (see module docstring for ``method``)."""
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; expected one of {', '.join(METHODS)}")
    if not load_mass > 0:
        raise ValueError(f"load mass {load_mass} kg; expected > 0")
    n = robot.n_joints
    A, y, s = drive_gain_system(robot, base, unloaded, loaded, load_mass)
    As = A / s
    if method == "ols":
        z, *_ = np.linalg.lstsq(As, y, rcond=None)
    elif method == "tls":
        ys = np.linalg.norm(y)
        _, _, Vt = np.linalg.svd(np.column_stack([As, y / ys]), full_matrices=False)
        v = Vt[-1]
        if abs(v[-1]) < 1e-12:
            raise FitError("total least squares is degenerate (the load does not change the torques)")
        z = -v[:-1] / v[-1] * ys
    else:
        import cvxpy as cp

        zv = cp.Variable(A.shape[1])
        Q, R = np.linalg.qr(As)
        prob = cp.Problem(cp.Minimize(cp.sum_squares(R @ zv - Q.T @ y)),
                          [zv[-n:] >= min_gain * s[-n:]])
        prob.solve(solver="CLARABEL")
        if prob.status != "optimal":
            raise FitError(f"constrained drive-gain fit: solver CLARABEL returned status '{prob.status}'")
        z = np.asarray(zv.value)
    x = z / s
    r = base.n_base
    K = x[-n:]
    payload = np.concatenate([x[r:r + 9], [load_mass]])
    res = A @ x - y
    return DriveGainResult(gains=K, method=method, payload=payload, pi_b=x[:r],
                           residual_rms=float(np.sqrt(np.mean(res ** 2))))
