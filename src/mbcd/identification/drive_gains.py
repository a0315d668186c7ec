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

Identifiability: each gain gets a standard deviation from the least-squares covariance
``s^2 (A^T A)^-1`` (s^2 = residual variance) and a relative one std/|K|. A gain is only as
well determined as the payload changes that joint's torque: a payload on the flange barely
loads joint 1 of a UR arm about its vertical axis (only through m*(x^2+y^2)-type inertia
terms), so K1 is the least constrained gain. Caution: the covariance std covers noise
only, not bias: on the paper's 14harm50sec pair OLS gives K1 = 3.49 with a 2 % std against
Table 2's 10.0 (errors in the currents and model errors bias a weakly anchored gain; the
virtual robot shows the same with a light on-axis load). The paper's Table 2 has
K1 = 10.0000 exactly: a reference gain fixed a priori. ``fixed={j: K_j}`` (0-based joint
index) moves such gains to the known side of eq. 10; :data:`POORLY_DETERMINED` is the
relative std above which :attr:`DriveGainResult.poorly_determined` flags a joint.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FitError
from ..model.parameters import PARAMETERS_PER_JOINT
from .base_parameters import BaseParameters
from .estimation import check_excitation

METHODS = ("ols", "tls", "constrained")
#: relative standard deviation of a gain above which it is reported as poorly determined
POORLY_DETERMINED = 0.05


@dataclass
class DriveGainResult:
    """``gains`` (n,) N*m/A, ``method``, ``payload`` (10,) [Ixx..Izz hx hy hz m] of the load in
    the last joint frame (m known), ``pi_b`` (r,) base parameters, ``residual_rms`` (A-scaled
    torque units, N*m), ``std`` (n,) N*m/A and ``relative_std`` (n,) of each gain (0 for a
    fixed gain), ``fixed`` (n,) bool, ``condition``: condition number of the column-scaled
    eq. 10 matrix of the free unknowns."""

    gains: np.ndarray
    method: str
    payload: np.ndarray
    pi_b: np.ndarray
    residual_rms: float
    std: np.ndarray | None = None
    relative_std: np.ndarray | None = None
    fixed: np.ndarray | None = None
    condition: float = float("nan")

    @property
    def poorly_determined(self) -> np.ndarray:
        """(n,) bool: free gains whose relative std exceeds :data:`POORLY_DETERMINED`."""
        if self.relative_std is None:
            return np.zeros(self.gains.size, bool)
        free = ~self.fixed if self.fixed is not None else np.ones(self.gains.size, bool)
        return free & ~(self.relative_std <= POORLY_DETERMINED)

    def summary(self) -> dict:
        def fin(v):
            return None if v is None else [float(x) if np.isfinite(x) else None for x in v]

        return {"method": self.method, "gains": self.gains.tolist(),
                "std": fin(self.std), "relative_std": fin(self.relative_std),
                "fixed": None if self.fixed is None else self.fixed.tolist(),
                "poorly_determined": self.poorly_determined.tolist(),
                "condition": float(self.condition),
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


def parse_fixed_gains(specs, n_joints: int) -> dict:
    """``["1=10.0", ...]`` (1-based joint, N*m/A) -> {0: 10.0, ...}; ValueError when malformed."""
    out = {}
    for spec in specs or ():
        for part in str(spec).split(","):
            if not part.strip():
                continue
            try:
                j, v = part.split("=")
                j, v = int(j), float(v)
            except ValueError:
                raise ValueError(f"fixed gain {part!r}; expected JOINT=VALUE, e.g. 1=10.0") from None
            if not 1 <= j <= n_joints:
                raise ValueError(f"fixed gain {part!r}: joint {j}; expected 1..{n_joints}")
            if not v > 0:
                raise ValueError(f"fixed gain {part!r}: {v} N*m/A; expected > 0")
            out[j - 1] = v
    return out


def estimate_drive_gains(robot, base: BaseParameters, unloaded, loaded, load_mass: float,
                         method: str = "ols", min_gain: float = 1e-3,
                         fixed: dict | None = None) -> DriveGainResult:
    """Drive gains K (N*m/A) by eq. 10 (see module docstring for ``method``).

    ``fixed``: {joint index (0-based): K_j} gains known a priori (e.g. the reference gain
    K1 = 10 of the paper's Table 2); they are moved to the left side of eq. 10. The std of
    each free gain comes from the OLS covariance at the solution (for 'tls' and
    'constrained' too, as an approximation)."""
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; expected one of {', '.join(METHODS)}")
    if not load_mass > 0:
        raise ValueError(f"load mass {load_mass} kg; expected > 0")
    n = robot.n_joints
    fixed = dict(fixed or {})
    for j, v in fixed.items():
        if not (0 <= int(j) < n and v > 0):
            raise ValueError(f"fixed gain {j}: {v}; expected a joint index 0..{n - 1} and K > 0")
    A_all, y_all, s_all = drive_gain_system(robot, base, unloaded, loaded, load_mass)
    r = base.n_base
    kcols = A_all.shape[1] - n + np.arange(n)
    fixed_mask = np.zeros(n, bool)
    y = y_all.copy()
    for j, v in fixed.items():
        fixed_mask[int(j)] = True
        y = y - A_all[:, kcols[int(j)]] * float(v)
    keep = np.r_[np.arange(A_all.shape[1] - n), kcols[~fixed_mask]]
    A, s = A_all[:, keep], s_all[keep]
    nf = int((~fixed_mask).sum())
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
        cons = [zv[-nf:] >= min_gain * s[-nf:]] if nf else []
        prob = cp.Problem(cp.Minimize(cp.sum_squares(R @ zv - Q.T @ y)), cons)
        prob.solve(solver="CLARABEL")
        if prob.status != "optimal":
            raise FitError(f"constrained drive-gain fit: solver CLARABEL returned status '{prob.status}'")
        z = np.asarray(zv.value)
    x = z / s
    K = np.empty(n)
    K[~fixed_mask] = x[-nf:] if nf else []
    for j, v in fixed.items():
        K[int(j)] = float(v)
    payload = np.concatenate([x[r:r + 9], [load_mass]])
    res = A @ x - y
    dof = max(A.shape[0] - A.shape[1], 1)
    s2 = float(res @ res) / dof
    sv = np.linalg.svd(As, compute_uv=False)
    cov_z = s2 * np.linalg.pinv(As.T @ As)
    std_x = np.sqrt(np.clip(np.diag(cov_z), 0, None)) / s
    std = np.zeros(n)
    std[~fixed_mask] = std_x[-nf:] if nf else []
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(K != 0, std / np.abs(K), np.inf)
    return DriveGainResult(gains=K, method=method, payload=payload, pi_b=x[:r],
                           residual_rms=float(np.sqrt(np.mean(res ** 2))), std=std,
                           relative_std=rel, fixed=fixed_mask,
                           condition=float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"))
