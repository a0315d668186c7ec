"""Friction near zero velocity and nonlinear friction (paper section 2.1, remark after eq. 8).

Velocity dead-band (:func:`dead_band_sign`): ``sgn_db(qd) = 0`` for ``|qd| < v_db`` and
``sign(qd)`` otherwise, so a robot at rest whose quantised velocity flips at random gets no
+-fc. The regressor and dynamics use the C++ ``friction_sign`` (smooth tanh(qd / v_s)); the
dead-band here is the Python reference of the same function for fitting and for choosing
v_db / v_s (:func:`select_sign_velocity`) until the C++ core offers it.

Nonlinear (Stribeck) friction per joint, fitted after the linear fit on the residual torque
``tau - tau_rigid`` (N*m) by :func:`scipy.optimize.least_squares`::

    F(qd) = fv qd + fc tanh(qd / vs) + (fs - fc) exp(-(qd / vst)^2) tanh(qd / vs) + fo

fv N*m*s/rad viscous, fc N*m Coulomb, fs N*m static (breakaway), vs rad/s smooth-sign
velocity, vst rad/s Stribeck velocity, fo N*m offset. ``fs = fc`` is the linear model of
eq. 1 with a smooth sign. :class:`StribeckFriction` holds one row per joint, evaluates F
(:meth:`StribeckFriction.evaluate`) and round-trips through JSON (stored in
:class:`mbcd.identification.IdentifiedModel` as ``nonlinear_friction``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FitError, InputError

FIELDS = ("fv", "fc", "fs", "vs", "vst", "fo")


def dead_band_sign(qd, v_db: float) -> np.ndarray:
    """sign(qd) with a dead-band: 0 where |qd| < v_db (rad/s), +-1 elsewhere."""
    qd = np.asarray(qd, float)
    if not v_db >= 0:
        raise ValueError(f"dead-band {v_db!r} rad/s; expected >= 0")
    return np.where(np.abs(qd) < v_db, 0.0, np.sign(qd))


def smooth_sign(qd, vs: float) -> np.ndarray:
    """tanh(qd / vs) (vs rad/s; vs = 0: sign), the function of the C++ ``friction_sign``."""
    qd = np.asarray(qd, float)
    return np.tanh(qd / vs) if vs > 0 else np.sign(qd)


def stribeck(qd, fv, fc, fs, vs, vst, fo) -> np.ndarray:
    """F(qd) of the module docstring (N*m) for qd rad/s (broadcasts per joint)."""
    qd = np.asarray(qd, float)
    s = np.tanh(qd / vs)
    return fv * qd + fc * s + (fs - fc) * np.exp(-(qd / vst) ** 2) * s + fo


@dataclass
class StribeckFriction:
    """Per-joint Stribeck friction: each of ``fv, fc, fs, vs, vst, fo`` is (n,) (units in the
    module docstring); ``rms`` (n,) N*m of the fit residual (or None)."""

    fv: np.ndarray
    fc: np.ndarray
    fs: np.ndarray
    vs: np.ndarray
    vst: np.ndarray
    fo: np.ndarray
    rms: np.ndarray | None = None

    def __post_init__(self):
        for k in FIELDS:
            setattr(self, k, np.atleast_1d(np.asarray(getattr(self, k), float)))
        if self.rms is not None:
            self.rms = np.atleast_1d(np.asarray(self.rms, float))

    @property
    def n_joints(self) -> int:
        return self.fv.size

    def evaluate(self, qd) -> np.ndarray:
        """F(qd) (N*m) for qd (n,) or (N, n) rad/s."""
        qd = np.asarray(qd, float)
        if qd.shape[-1] != self.n_joints:
            raise ValueError(f"qd has {qd.shape[-1]} joints; the friction model has {self.n_joints}")
        return stribeck(qd, self.fv, self.fc, self.fs, self.vs, self.vst, self.fo)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k).tolist() for k in FIELDS}
        d["rms"] = None if self.rms is None else self.rms.tolist()
        d["model"] = "fv*qd + fc*tanh(qd/vs) + (fs-fc)*exp(-(qd/vst)^2)*tanh(qd/vs) + fo"
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "StribeckFriction":
        missing = [k for k in FIELDS if k not in d]
        if missing:
            raise InputError(f"nonlinear friction lacks {', '.join(missing)}; expected {', '.join(FIELDS)}")
        return cls(**{k: d[k] for k in FIELDS}, rms=d.get("rms"))


def fit_stribeck_joint(qd, residual, *, x0=None, v_min: float = 1e-4) -> tuple[np.ndarray, float]:
    """Fit one joint's [fv fc fs vs vst fo] to ``residual`` torque (N*m) against ``qd``
    (rad/s) by nonlinear least squares (scipy ``least_squares``, trust-region reflective,
    vs, vst >= ``v_min``, fv, fc, fs >= 0). Returns (parameters, rms N*m)."""
    from scipy.optimize import least_squares

    qd = np.asarray(qd, float).reshape(-1)
    y = np.asarray(residual, float).reshape(-1)
    if qd.size != y.size or qd.size < 12:
        raise FitError(f"friction fit needs matching qd and torque with >= 12 samples "
                       f"(got {qd.size} and {y.size})")
    vmax = float(np.max(np.abs(qd)))
    if not vmax > 0:
        raise FitError("the joint never moves (qd = 0); cannot fit friction")
    if x0 is None:  # start from the linear fit fv qd + fc sign(qd) + fo
        A = np.column_stack([qd, np.sign(qd), np.ones_like(qd)])
        (fv0, fc0, fo0), *_ = np.linalg.lstsq(A, y, rcond=None)
        fv0, fc0 = max(fv0, 0.0), max(fc0, 1e-3)
        x0 = [fv0, fc0, 1.2 * fc0, max(0.01 * vmax, 2 * v_min), max(0.1 * vmax, 2 * v_min), fo0]
    lo = [0.0, 0.0, 0.0, v_min, v_min, -np.inf]
    hi = [np.inf, np.inf, np.inf, vmax, vmax, np.inf]
    x0 = np.clip(np.asarray(x0, float), np.array(lo) + 1e-12, np.array(hi) - 1e-12)

    def f(x):
        return stribeck(qd, *x) - y

    sol = least_squares(f, x0, bounds=(lo, hi), x_scale="jac", method="trf")
    if not sol.success:
        raise FitError(f"friction fit did not converge: {sol.message}")
    return sol.x, float(np.sqrt(np.mean(sol.fun ** 2)))


def fit_stribeck(qd, residual, joints=None, **kw) -> StribeckFriction:
    """Per-joint fit (:func:`fit_stribeck_joint`) of (N, n) ``qd`` (rad/s) and ``residual``
    torque (N*m) = measured torque minus the rigid-body (and rotor) part of the linear model.
    ``joints``: 0-based joints to fit (others get zeros and rms NaN)."""
    qd = np.atleast_2d(np.asarray(qd, float))
    res = np.atleast_2d(np.asarray(residual, float))
    n = qd.shape[1]
    P = np.zeros((n, 6))
    P[:, 3:5] = 1.0
    rms = np.full(n, np.nan)
    for j in (range(n) if joints is None else joints):
        P[j], rms[j] = fit_stribeck_joint(qd[:, j], res[:, j], **kw)
    return StribeckFriction(*P.T, rms=rms)


def select_sign_velocity(qd, residual_without_coulomb, fc, candidates, kind: str = "smooth"):
    """Choose v_s (``kind='smooth'``, tanh) or v_db (``'dead-band'``) among ``candidates``
    (rad/s) for one joint: the value that minimises the RMS (N*m) of
    ``residual_without_coulomb - fc * sgn(qd)``. Returns (best, rms per candidate)."""
    qd = np.asarray(qd, float)
    y = np.asarray(residual_without_coulomb, float)
    fn = smooth_sign if kind == "smooth" else dead_band_sign if kind == "dead-band" else None
    if fn is None:
        raise ValueError(f"kind is {kind!r}; expected 'smooth' or 'dead-band'")
    rms = np.array([np.sqrt(np.mean((y - fc * fn(qd, v)) ** 2)) for v in candidates])
    return float(np.asarray(candidates)[int(np.argmin(rms))]), rms
