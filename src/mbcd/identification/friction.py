"""Friction near zero velocity and nonlinear friction (paper section 2.1, remark after eq. 8).

The model's friction is evaluated by the C++ core (``mbcd._core.friction``, used by
:meth:`mbcd.model.Robot.friction`, the inverse dynamics and every observer): eq. 1's
``fv qd + fc s(qd) + fo`` with the sign s chosen by :meth:`mbcd.model.Robot.set_friction_sign`
(exact, smooth ``tanh(qd / v_s)`` or a velocity dead-band that is 0 for ``|qd| < v_db``), plus an
optional per-joint Stribeck term. The functions here are offline helpers for fitting and for
choosing v_s / v_db; they are the same formulas (tests check them against the core) but are
never used per sample at run time.

Near zero velocity: a robot at rest has a quantised velocity that flips sign at random, so
the exact sign injects +-fc (about 1 N*m on the UR10e's joint 6). :data:`DEAD_BAND_VELOCITY`
(or a smooth sign) removes that.

Nonlinear (Stribeck) friction per joint (section 2.1 remark), fitted after the linear fit on
the residual torque ``tau - (tau_model - F_model)`` (N*m, :func:`rigid_residual`) by
:func:`scipy.optimize.least_squares`::

    F(qd) = fv qd + fc tanh(qd / vs) + (fs - fc) exp(-(qd / vst)^2) tanh(qd / vs) + fo

fv N*m*s/rad viscous, fc N*m Coulomb, fs N*m static (breakaway), vs rad/s smooth-sign
velocity, vst rad/s Stribeck velocity, fo N*m offset. ``fs = fc`` is the linear model of
eq. 1 with a smooth sign. It is not in the regressor (nonlinear in fs, vst). :class:`StribeckFriction`
holds one row per joint, is applied to a Robot by :meth:`StribeckFriction.apply` (the core then
evaluates it) and round-trips through JSON (stored in
:class:`mbcd.identification.IdentifiedModel` as ``nonlinear_friction``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FitError, InputError, ModelError

FIELDS = ("fv", "fc", "fs", "vs", "vst", "fo")

#: Velocity dead-band v_db (rad/s) for the Coulomb sign of a robot that may rest. On the
#: UR10e's static holds (validation_data p1..p5) the measured |qd| is mostly exactly 0 with
#: rare 1e-4..2e-4 rad/s quantisation steps; the exact sign turns those (smeared by the
#: zero-phase filter) into +-fc: joint 6 hold RMS 2.5 N*m instead of 0.8, joint 5 3.0 instead
#: of 0.6. A band 10x above that flicker removes it, and on the 50 s validation run (0.4-1 % of
#: samples inside the band) it is better than the exact sign on every joint and close to the
#: smooth signs tanh(qd / 0.01) and tanh(qd / 0.002) (the default since issue 11,
#: :data:`mbcd.identification.estimation.DEFAULT_SIGN_VELOCITY`; tests/test_friction.py checks
#: this on the data).
DEAD_BAND_VELOCITY = 2e-3

_INDEX = {"fv": 11, "fc": 12, "fo": 13}  # eq. 3 positions in a joint's 14-block


def sustained_motion_mask(qd, band=(2e-3, 3e-2), min_samples: int = 30) -> np.ndarray:
    """(N, n) bool: the samples of sustained slow motion, per joint: stretches of at least
    ``min_samples`` consecutive samples with band[0] < |qd| < band[1] (rad/s) and one sign.
    Offline analysis helper (benchmarks/identification_friction.py, tests): where the Coulomb
    sign s(qd) matters most and a joint is neither at rest nor passing a fast reversal."""
    qd = np.atleast_2d(np.asarray(qd, float))
    out = np.zeros(qd.shape, bool)
    for j in range(qd.shape[1]):
        v = qd[:, j]
        key = np.where((np.abs(v) > band[0]) & (np.abs(v) < band[1]), np.sign(v), 0.0)
        edges = np.flatnonzero(np.diff(np.r_[0.0, key, 0.0]) != 0)
        for a, b in zip(edges[:-1], edges[1:]):
            if key[a] != 0 and b - a >= min_samples:
                out[a:b, j] = True
    return out


def dead_band_sign(qd, v_db: float) -> np.ndarray:
    """sign(qd) with a dead-band: 0 where |qd| < v_db (rad/s), +-1 elsewhere. Offline helper:
    the model evaluates it in the core (``Robot.set_friction_sign('dead_band', v_db)``)."""
    qd = np.asarray(qd, float)
    v_db = np.asarray(v_db, float)  # scalar or per joint (broadcasts over the last axis)
    if not np.all(v_db >= 0):
        raise ValueError(f"dead-band {v_db!r} rad/s; expected >= 0")
    return np.where(np.abs(qd) < v_db, 0.0, np.sign(qd))


def smooth_sign(qd, vs: float) -> np.ndarray:
    """tanh(qd / vs) (vs rad/s; vs = 0: sign). Offline helper: the model evaluates it in the
    core (``Robot.set_friction_sign('smooth', vs)``)."""
    qd = np.asarray(qd, float)
    vs = np.asarray(vs, float)  # scalar or per joint (broadcasts over the last axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(vs > 0, np.tanh(qd / np.where(vs > 0, vs, 1.0)), np.sign(qd))


def stribeck(qd, fv, fc, fs, vs, vst, fo) -> np.ndarray:
    """F(qd) of the module docstring (N*m) for qd rad/s (broadcasts per joint). Offline helper
    (the fit's model function); a Robot evaluates it in the core after
    :meth:`StribeckFriction.apply`."""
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

    @property
    def fitted(self) -> np.ndarray:
        """(n,) bool: joints that have a fitted model (``rms`` finite; all when ``rms`` is None)."""
        if self.rms is None:
            return np.ones(self.n_joints, bool)
        return np.isfinite(self.rms)

    def apply(self, robot) -> None:
        """Make ``robot`` (a :class:`mbcd.model.Robot`, edited in place) evaluate this model on
        the fitted joints: their fv, fc, fo replace the standard parameters', their vs becomes
        the smooth-sign velocity and (fs, vst) the Stribeck term. Other joints keep their
        linear friction and sign velocity. Raises ModelError when the robot uses a dead-band
        sign on a joint that is not fitted (the core has one sign kind for all joints, and the
        fitted model needs tanh)."""
        n = robot.n_joints
        if n != self.n_joints:
            raise ModelError(f"nonlinear friction has {self.n_joints} joints; the robot has {n}")
        fit = self.fitted
        v = robot.friction_sign_velocities.copy()
        if robot.friction_sign == "dead_band" and np.any(v[~fit] > 0):
            raise ModelError(
                f"the robot's friction uses a dead-band sign (v_db {v[~fit].max():g} rad/s) on joints "
                f"{(np.flatnonzero(~fit) + 1).tolist()} that have no nonlinear friction, whose fitted "
                "model uses tanh(qd/vs); fit every joint or use a smooth sign")
        if robot.friction_sign == "dead_band":
            v[:] = 0.0
        pi = robot.parameters.vector.copy()
        for k, col in _INDEX.items():
            blk = pi.reshape(n, -1)[:, col]
            pi.reshape(n, -1)[:, col] = np.where(fit, getattr(self, k), blk)
        robot.set_parameters(pi)
        v[fit] = self.vs[fit]
        robot.set_friction_sign("smooth", v)
        robot.set_friction_stribeck(np.where(fit, self.fs, np.nan), np.where(fit, self.vst, 1.0))

    def evaluate(self, qd) -> np.ndarray:
        """F(qd) (N*m) for qd (n,) or (N, n) rad/s by the offline formula :func:`stribeck`
        (every joint, fitted or not)."""
        qd = np.asarray(qd, float)
        if qd.shape[-1] != self.n_joints:
            raise ValueError(f"qd has {qd.shape[-1]} joints; the friction model has {self.n_joints}")
        return stribeck(qd, self.fv, self.fc, self.fs, self.vs, self.vst, self.fo)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k).tolist() for k in FIELDS}
        # strict JSON: an unfitted joint's rms (NaN) is null
        d["rms"] = None if self.rms is None else [float(v) if np.isfinite(v) else None for v in self.rms]
        d["model"] = "fv*qd + fc*tanh(qd/vs) + (fs-fc)*exp(-(qd/vst)^2)*tanh(qd/vs) + fo"
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "StribeckFriction":
        missing = [k for k in FIELDS if k not in d]
        if missing:
            raise InputError(f"nonlinear friction lacks {', '.join(missing)}; expected {', '.join(FIELDS)}")
        rms = d.get("rms")
        if rms is not None:
            rms = [np.nan if v is None else v for v in rms]
        return cls(**{k: d[k] for k in FIELDS}, rms=rms)


def fit_stribeck_joint(qd, residual, *, x0=None, v_min: float = 1e-4, load=None) -> tuple[np.ndarray, float]:
    """Fit one joint's [fv fc fs vs vst fo] to ``residual`` torque (N*m) against ``qd``
    (rad/s) by nonlinear least squares (scipy ``least_squares``, trust-region reflective,
    vs, vst >= ``v_min``, fv, fc, fs >= 0). ``load``: mu |tau| (N*m) of a load-dependent term that
    stays in the model; it switches with the fitted sign tanh(qd / vs), so it is part of the
    model function. Returns (parameters, rms N*m)."""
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

    extra = 0.0 if load is None else np.asarray(load, float).reshape(-1)

    def f(x):
        return stribeck(qd, *x) + extra * np.tanh(qd / x[3]) - y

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


def model_sign(robot, qd) -> np.ndarray:
    """s(qd) of ``robot``'s friction sign (exact, smooth or dead-band with its per-joint
    velocities), (N, n) or (n,) for qd rad/s: the Coulomb column of the regressor. Offline
    helper; tests check it against the core."""
    kind, v = robot.friction_sign, robot.friction_sign_velocities
    if kind == "smooth":
        return smooth_sign(qd, v)
    if kind == "dead_band":
        return dead_band_sign(qd, v)
    return np.sign(np.asarray(qd, float))


#: upper bound of a fitted load-dependent coefficient mu (the core accepts mu < 1; a gear whose
#: friction is half its transmitted torque is already far outside any arm's range)
LOAD_FRICTION_MAX = 0.5


#: a joint's mu is fitted only where its gravity torque over the fit run reaches this many times
#: its Coulomb friction fc: elsewhere the transmitted torque is mostly the friction itself (UR10e
#: wrist: |tau| 2-6 N*m against fc 2-3 N*m), mu |tau| s then aliases the friction model and does
#: not transfer to a load (measured: mu = 0.5-1.0 on joints 5-6, loaded RMS 1.6-2.5x worse). On
#: the UR10e the ratio is 8.1 / 7.0 on joints 2-3 and at most 1.7 elsewhere.
LOAD_FRICTION_GRAVITY_RATIO = 3.0


def load_friction_joints(gravity, fc, ratio: float = LOAD_FRICTION_GRAVITY_RATIO) -> list:
    """0-based joints whose largest |gravity torque| (``gravity`` (N, n) N*m over the fit run)
    is at least ``ratio`` times their Coulomb friction ``fc`` (n,) N*m: where mu is fitted."""
    gmax = np.abs(np.atleast_2d(np.asarray(gravity, float))).max(axis=0)
    fc = np.abs(np.asarray(fc, float))
    return [int(j) for j in np.flatnonzero(gmax >= ratio * np.maximum(fc, 1e-12))]


#: a fitted mu_j is kept only where it lowers joint j's least-squares residual RMS by at least this
#: fraction (an effect size, not a significance test: a systematic bias is "significant" too):
#: the real UR10e's joints 2-3 gain 22-26 %; on the virtual robots, whose truth has no such term,
#: mu absorbs noise and the filtered Coulomb transients for up to 3.6 % (Panda joint 5, seed 11;
#: 0.7 % seed 1)
LOAD_FRICTION_MIN_GAIN = 0.10


def candidate_load_friction_joints(robot, base, Wb, T, q, ratio: float = LOAD_FRICTION_GRAVITY_RATIO) -> list:
    """:func:`load_friction_joints` of an identification: the gravity torque of ``robot`` (its
    description's masses) over the fit's positions ``q`` (N, n) rad, and fc from a plain least
    squares fit of eq. 5 (``Wb`` (N*n, r) on ``base``, ``T`` (N*n,) N*m; each fc_j is its own base
    column). Scaled normal equations: ~10x faster than lstsq's SVD of the tall Wb."""
    sc = np.linalg.norm(Wb, axis=0)
    sc[sc == 0] = 1.0
    Wn = Wb / sc
    x = np.linalg.lstsq(Wn.T @ Wn, Wn.T @ T, rcond=None)[0] / sc
    fc = [x[base.labels.index(f"fc_{j + 1}")] for j in range(robot.n_joints)]
    return load_friction_joints(robot.gravity(q), fc, ratio)


def fit_load_friction(Wb, T, tau, sign, joints, *, mu_max: float = LOAD_FRICTION_MAX,
                      min_gain: float = LOAD_FRICTION_MIN_GAIN) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint load-dependent Coulomb coefficient mu (n,) (Model docs: F gains mu |tau| s(qd)).

    One least-squares fit of eq. 5 with the observation matrix ``Wb`` (N*n, r) and torque ``T``
    (N*n,) N*m augmented by one column per joint of ``joints`` (0-based): |tau_j| s_j in joint
    j's rows, ``tau`` (N, n) the measured joint torque N*m and ``sign`` (N, n) the model's
    s(qd) (:func:`model_sign`). All base parameters are refitted with it (a constant fc has
    already absorbed mu |tau| at the run's mean load, so mu is what the variation of |tau|
    explains), with 0 <= mu_j <= ``mu_max``. A joint whose residual RMS falls by less than
    ``min_gain`` (a fraction) keeps mu_j = 0 and the rest is refitted. Returns (mu (n,), gain
    (n,): each joint's RMS reduction, NaN where not fitted); the caller's linear fit (OLS, WLS or
    SDP) then runs on tau - mu |tau| s. Raises FitError when a column is all zero (a joint that
    never moves)."""
    Wb, T = np.asarray(Wb, float), np.asarray(T, float).reshape(-1)
    tau, sign = np.atleast_2d(np.asarray(tau, float)), np.atleast_2d(np.asarray(sign, float))
    n = tau.shape[1]
    mu, gain = np.zeros(n), np.full(n, np.nan)
    joints = list(joints)
    if not joints:
        return mu, gain
    M = np.zeros((T.size, len(joints)))
    for c, j in enumerate(joints):
        M[j::n, c] = np.abs(tau[:, j]) * sign[:, j]
    zero = ~np.any(M, axis=0)
    if np.any(zero):
        raise FitError(f"load-dependent friction: joint(s) {[joints[c] + 1 for c in np.flatnonzero(zero)]} never "
                       "move in the fit data (s(qd) = 0); expected motion of every joint whose mu is fitted")
    # Normal equations of [Wb M] (a few tens of columns; the tall matrix is formed once), solved with
    # the bounds by an active set: a mu outside [0, mu_max] is fixed at its bound and the rest refitted.
    A = np.hstack([Wb, M])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    As = A / scale
    G, b = As.T @ As, As.T @ T
    r, k = Wb.shape[1], len(joints)

    def solve(use):
        """x (r + k,) scaled, with the mu of joints not in ``use`` fixed at 0."""
        fixed = np.where(use, np.nan, 0.0)
        for _ in range(k + 1):
            free = np.r_[np.ones(r, bool), np.isnan(fixed)]
            xs = np.zeros(r + k)
            xs[r:] = np.where(np.isnan(fixed), 0.0, fixed) * scale[r:]
            rhs = b[free] - G[np.ix_(free, ~free)] @ xs[~free]
            xs[free] = np.linalg.lstsq(G[np.ix_(free, free)], rhs, rcond=None)[0]
            m = xs[r:] / scale[r:]
            bad = np.isnan(fixed) & ((m < 0) | (m > mu_max))
            if not bad.any():
                return xs
            fixed[bad] = np.clip(m[bad], 0.0, mu_max)
        return xs

    def rms(xs):
        return np.sqrt(np.mean((T - As @ xs).reshape(-1, n) ** 2, axis=0))

    base_rms = rms(solve(np.zeros(k, bool)))
    use = np.ones(k, bool)
    xs = solve(use)
    gain[joints] = 1.0 - rms(xs)[joints] / np.maximum(base_rms[joints], 1e-300)
    weak = gain[joints] < min_gain
    if weak.any():
        use = ~weak
        xs = solve(use)
    mu[joints] = np.where(use, xs[r:] / scale[r:], 0.0)
    return mu, gain


def rigid_residual(robot, q, qd, qdd, tau) -> np.ndarray:
    """tau - (inverse dynamics - friction) of ``robot`` (N*m, (N, n)): the torque left for the
    friction model once the rigid-body and rotor part of eq. 1 is removed."""
    return np.asarray(tau, float) - robot.rigid_body_torque(q, qd, qdd)


def fit_jointwise(model, logs, *, robot=None, **processing) -> StribeckFriction:
    """Fit the Stribeck model of each joint on runs where that joint moves alone (for the
    UR10e, ``jointwise_motion/joint_k``), after the linear fit that gave ``model`` (an
    :class:`mbcd.identification.IdentifiedModel`). ``logs``: {0-based joint: Log}; the torque is
    ``drive_gains * current`` (or the log's tau when the model has no gains), filtered as in
    identification (:func:`mbcd.identification.process`, keywords ``processing``). Joints not
    in ``logs`` are left unfitted (rms NaN). A load-dependent term mu |tau| s of the model
    stays and is removed from the residual first (at the measured torque)."""
    from .processing import process
    from .validation import measured_torque

    r = model.robot(robot)
    r.clear_friction_stribeck()
    n = r.n_joints
    P = np.zeros((n, 6))
    P[:, 3:5] = 1.0
    rms = np.full(n, np.nan)
    for j, log in logs.items():
        src = log.meta.get("source")
        pr = process(log.t, log.q, log.qd, measured_torque(model, log), file=src,
                     first_row=log.first_row, **processing)
        res = rigid_residual(r, pr.q, pr.qd, pr.qdd, pr.tau)
        # the Stribeck term replaces the linear one; a load-dependent term stays (at the
        # measured torque, as the observers evaluate it, with the Stribeck fit's sign)
        load = None if r.load_friction is None else r.load_friction[j] * np.abs(pr.tau[:, j])
        try:
            P[j], rms[j] = fit_stribeck_joint(pr.qd[:, j], res[:, j], load=load)
        except FitError as exc:
            raise FitError(f"{src}: joint {j + 1}: {exc}") from exc
    return StribeckFriction(*P.T, rms=rms)


# ----------------------------------------------------------------------------- Stribeck in identification
#: a joint keeps the Stribeck term fitted with the linear model (:func:`fit_stribeck_excess`,
#: ``identify(stribeck=True)``) only where it lowers that joint's residual RMS by at least this
#: fraction. On data without the term the two extra parameters still fit the zero-phase filter's
#: smear of the velocity reversals and the noise: up to 2.6 % (an 8 s Fourier run at 100 Hz,
#: 0.05 N*m noise). With one, the virtual UR10e's joints gain 28-79 %; the virtual Panda (fs - fc
#: 0.1-0.15 N*m) and the real UR10e's excitation run give no positive excess on any joint
STRIBECK_MIN_GAIN = 0.05

#: at most this many passes of the alternation that finds each joint's vst (the excess on the
#: residual of a least-squares fit, then that fit on the torque minus the excess); it stops once
#: no vst changes and no excess moves by more than 1e-4 of the largest. On the synthetic
#: test data 3-5 passes; the alternation alone converges slowly in fc and fs - fc (they trade off
#: at low speed: fc 4 % high after 2 passes, 0.7 % after 5), so the excess is then solved for
#: jointly with the base parameters (least squares with one column per joint, vst fixed)
STRIBECK_PASSES = 12

#: candidate Stribeck velocities vst per joint: this many, log-spaced between
#: :data:`STRIBECK_VST_RANGE` (rad/s; the upper end is also capped at half the joint's fastest,
#: the lower end raised to twice the sign velocity). Below 0.01 rad/s the term only fits the
#: zero-phase filter's smear of each velocity reversal (measured: a 3 % "gain" with
#: vst = 4e-3 on data that have no Stribeck term); joint Stribeck velocities are 0.01-0.1 rad/s
STRIBECK_VST_CANDIDATES = 40
STRIBECK_VST_RANGE = (1e-2, 0.5)


def stribeck_excess(qd, sign, delta, vst) -> np.ndarray:
    """The Stribeck part of the core's friction, (fs - fc) exp(-(qd / vst)^2) s(qd) (N*m), for
    qd (N, n) rad/s, the model's sign s(qd) (N, n) (:func:`model_sign`), delta = fs - fc (n,)
    N*m and vst (n,) rad/s (> 0)."""
    qd = np.asarray(qd, float)
    return np.asarray(delta, float) * np.exp(-(qd / np.asarray(vst, float)) ** 2) * np.asarray(sign, float)


def fit_stribeck_excess(qd, residual, sign, *, v_min: float | None = None) -> tuple[float, float, float]:
    """One joint's Stribeck excess on the residual torque of a linear fit (N*m, (N,)): the
    least-squares delta = fs - fc >= 0 (N*m) and vst (rad/s) of delta exp(-(qd/vst)^2) s(qd),
    with a linear correction dfv qd + dfc s + dfo fitted alongside (the linear fit that follows
    takes it up). vst is searched on :data:`STRIBECK_VST_CANDIDATES` log-spaced values (the
    model is linear in everything else), from ``v_min`` (default the lower end of
    :data:`STRIBECK_VST_RANGE`). Returns (delta, vst, rms of what is left, N*m); delta = 0 when
    no candidate gives a positive excess."""
    qd = np.asarray(qd, float).reshape(-1)
    y = np.asarray(residual, float).reshape(-1)
    s = np.asarray(sign, float).reshape(-1)
    if not (qd.size == y.size == s.size) or qd.size < 12:
        raise FitError(f"Stribeck fit needs matching qd, sign and torque with >= 12 samples "
                       f"(got {qd.size}, {s.size} and {y.size})")
    vmax = float(np.max(np.abs(qd)))
    lo = STRIBECK_VST_RANGE[0] if v_min is None else float(v_min)
    hi = min(STRIBECK_VST_RANGE[1], 0.5 * vmax)
    A0 = np.column_stack([qd, s, np.ones_like(qd)])
    base_fit, *_ = np.linalg.lstsq(A0, y, rcond=None)
    best = (0.0, hi, float(np.sqrt(np.mean((y - A0 @ base_fit) ** 2))))
    if not hi > lo:
        return best
    for vst in np.geomspace(lo, hi, STRIBECK_VST_CANDIDATES):
        g = np.exp(-(qd / vst) ** 2) * s
        A = np.column_stack([A0, g])
        x, *_ = np.linalg.lstsq(A, y, rcond=None)
        if not x[3] > 0:
            continue
        rms = float(np.sqrt(np.mean((y - A @ x) ** 2)))
        if rms < best[2]:
            best = (float(x[3]), float(vst), rms)
    return best


def fit_stribeck_with_linear(robot, Wb, T, qd, fit, linear_fit, joints=None, *,
                             min_gain: float = STRIBECK_MIN_GAIN, passes: int = STRIBECK_PASSES):
    """The Stribeck term fitted together with the linear model (``identify(stribeck=True)``).

    1. vst per joint: alternately the excess (fs - fc) exp(-(qd/vst)^2) s(qd) of each joint on
       the residual of a least-squares fit of the base parameters (:func:`fit_stribeck_excess`)
       and that fit on T minus the excess, at most ``passes`` times (:data:`STRIBECK_PASSES`).
    2. delta = fs - fc per joint: least squares of the base parameters and one excess column per
       joint together (vst fixed); a joint whose delta comes out <= 0 is dropped and the rest refitted.
    3. the linear fit ``linear_fit(T')`` (a callable returning an estimation :class:`Fit`, e.g.
       the SDP) on T' = T minus the excess.

    Fitting the term after the linear fit alone leaves fc biased: the linear Coulomb term has
    absorbed part of the breakaway excess at low speed (virtual UR10e, fs / fc = 1.2: fc 5 % /
    3 % high on joints 1-2).

    ``robot``: the Robot whose friction sign the regressor uses (smooth or exact; a dead-band
    sign raises InputError: the core's Stribeck term switches with s(qd), which a dead band
    zeroes exactly where the excess lives). ``Wb`` (N*n, r), ``T`` (N*n,) N*m of eq. 5
    (sample-major), ``qd`` (N, n) rad/s of the same samples, ``fit`` the linear fit without
    the term. ``joints``: 0-based joints to fit (default all); a joint keeps the term only
    where it lowers its residual RMS (of ``linear_fit``) by ``min_gain`` (:data:`STRIBECK_MIN_GAIN`).

    Returns (StribeckFriction or None when no joint keeps it, the final linear Fit, info dict
    for the model's meta)."""
    n = robot.n_joints
    if robot.friction_sign == "dead_band":
        raise InputError("Stribeck friction needs a smooth or exact friction sign (the Stribeck term "
                         "switches with s(qd), which a dead band zeroes); expected --friction-sign smooth "
                         "or exact, got dead_band")
    joints = list(range(n)) if joints is None else sorted({int(j) for j in joints})
    bad = [j + 1 for j in joints if not 0 <= j < n]
    if bad:
        raise InputError(f"Stribeck joints {bad}; expected joints 1..{n}")
    qd = np.asarray(qd, float)
    sign = model_sign(robot, qd)
    v_sign = np.asarray(robot.friction_sign_velocities, float)
    rms0 = np.asarray(fit.residual_rms, float)
    T0 = np.asarray(T, float)
    Wb = np.asarray(Wb, float)
    # least squares of the base parameters, factorised once (columns scaled: the regressor's
    # columns span many orders of magnitude)
    scale = np.linalg.norm(Wb, axis=0)
    scale[scale == 0] = 1.0
    Q, R = np.linalg.qr(Wb / scale)

    def residual(Tp):
        return Tp - (Wb / scale) @ np.linalg.solve(R, Q.T @ Tp)

    delta, vst = np.zeros(n), np.ones(n)
    used = 0
    for used in range(1, max(1, int(passes)) + 1):
        X = stribeck_excess(qd, sign, delta, vst).reshape(-1)
        e = (residual(T0 - X) + X).reshape(-1, n)  # the residual with the excess put back
        old = delta.copy(), vst.copy()
        for j in joints:
            delta[j], vst[j], _ = fit_stribeck_excess(qd[:, j], e[:, j], sign[:, j],
                                                      v_min=max(STRIBECK_VST_RANGE[0], 2.0 * v_sign[j]))
        if np.array_equal(vst, old[1]) and np.max(np.abs(delta - old[0])) <= 1e-4 * max(np.max(np.abs(delta)), 1e-9):
            break
    # delta jointly with the base parameters, vst fixed
    on = [j for j in joints if delta[j] > 0]
    while on:
        G = np.zeros((qd.shape[0], n, len(on)))
        for c, j in enumerate(on):
            G[:, j, c] = np.exp(-(qd[:, j] / vst[j]) ** 2) * sign[:, j]
        G = G.reshape(-1, len(on))
        A = np.hstack([Wb / scale, G])
        x, *_ = np.linalg.lstsq(A, T0, rcond=None)
        d = x[Wb.shape[1]:]
        delta[:] = 0.0
        if np.all(d > 0):
            delta[on] = d
            break
        on = [j for j, dj in zip(on, d) if dj > 0]
    fit = linear_fit(T0 - stribeck_excess(qd, sign, delta, vst).reshape(-1))
    gain = 1.0 - np.asarray(fit.residual_rms, float) / rms0
    keep = np.zeros(n, bool)
    keep[joints] = (delta[joints] > 0) & (gain[joints] >= min_gain)
    if not np.all(keep[joints] | (delta[joints] == 0)):  # some dropped: refit without them
        delta = np.where(keep, delta, 0.0)
        fit = linear_fit(T0 - stribeck_excess(qd, sign, delta, vst).reshape(-1))
        gain = 1.0 - np.asarray(fit.residual_rms, float) / rms0
    info = {"joints": [j + 1 for j in joints], "kept": [int(j) + 1 for j in np.flatnonzero(keep)],
            "fs_minus_fc": delta.tolist(), "vst": vst.tolist(),
            "rms_gain": [float(g) if j in joints else None for j, g in enumerate(gain)],
            "min_gain": float(min_gain), "passes": int(used)}
    if not keep.any():
        return None, fit, info
    blk = np.asarray(fit.pi_standard, float).reshape(n, -1)
    fv, fc, fo = blk[:, _INDEX["fv"]], blk[:, _INDEX["fc"]], blk[:, _INDEX["fo"]]
    rms = np.where(keep, np.asarray(fit.residual_rms, float), np.nan)
    return StribeckFriction(fv=fv, fc=fc, fs=fc + delta, vs=v_sign, vst=np.where(keep, vst, 1.0), fo=fo,
                            rms=rms), fit, info
