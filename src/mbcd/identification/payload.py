"""Payload identification (issue 14): the inertial parameters of a tool or a picked-up part on
the flange, with the arm's identified parameters and drive gains held fixed.

Parametrisation. The payload is a rigid body fixed to the last link. Its 10 parameters are
those of eq. 3 in the **last joint's frame** (Pinocchio's joint frame after URDF parsing, the
frame of the last link's block of the standard vector)::

    phi = [Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m]

inertia about that frame's origin, h = m c. They add to the last link's first 10 standard
parameters, so eq. 2 gives the payload's torque as ``Y_6(q, qd, qdd) phi`` (the 10 columns of
the last link in the regressor) and, with the arm model fixed,

    K i - tau_arm(q, qd, qdd) = Y_6 phi + e                            (eq. 2 on the residual)

with tau_arm the arm model's inverse dynamics (eq. 1, its friction included) and K i the
measured torque with the model's drive gains (eqs. 9-10), both on the zero-phase filtered
signals of :func:`mbcd.identification.process` (as :func:`mbcd.identification.identify`).
The user-facing form (:meth:`PayloadFit.to_dict`) is the mass m (kg), the centre of mass
c = h / m (m, last joint frame) and the inertia about c, ``I_c = I_o - m (|c|^2 1 - c c^T)``
(kg*m^2, parallel-axis theorem, :func:`mbcd.model.parameters.rigid_body_block` the inverse).

Estimation. The rows of each joint are weighted by 1 / sigma_j (sigma_j the per-joint RMS of
the first, unweighted least-squares residual), which keeps the wrist joints (small torque
noise, most of the payload's inertial signal) from being drowned by the shoulder's model
error. The weighted least squares is reduced to a 10 x 10 triangle first
(:func:`mbcd.identification.estimation.reduce_least_squares` on column-scaled rows), so the
SDP does not grow with the samples; the SDP (cvxpy + Clarabel) minimises that triangle's norm
subject to eq. 8 for the payload body alone (its 4 x 4 pseudo-inertia >= ``lmi_margin`` I),
plus a small pull of the inertia about the joint frame towards 0 (``inertia_weight``, in units
of the smallest weighted column norm squared), which under the LMI is a pull towards a point
mass at c: it fixes the directions the data do not determine and does not move those they
do. ``mass=KG`` fixes m (its column moves to the known side). ``static=True`` uses qd = qdd = 0
(static holds: the gravity torque only), so only h and m (mass and centre of mass) enter; the
LMI then reduces to m >= 0 and the inertia about c is reported as None (a point mass is
applied).

What the data determine: the singular values of the column-scaled weighted payload columns
(:attr:`PayloadFit.singular_values`), their numerical rank (relative tolerance
:data:`RANK_TOLERANCE`), the poorly excited combinations of the 10 parameters
(:attr:`PayloadFit.combinations`), and the standard deviations of the reported quantities:
the HAC sandwich of :func:`mbcd.identification.covariance.hac_covariance` (as the project's
identification; ``covariance='white'`` for the textbook form) propagated to (m, c, I_c) by the
delta method. A reported quantity is in :attr:`PayloadFit.determined` when its std is within
:data:`DETERMINED` (mass 2 % of m, each com coordinate 5 mm, each inertia entry 10 % of its
own value). The std covers the noise only, not the bias of a wrong arm model or wrong drive
gains (README "Payload identification on the real UR10e").

Tare. The payload's 10 parameters add to the arm model's last-link parameters one to one, so
the arm model's error in those (base) parameters is the payload's error, and it can be as
large as a tool's inertia (``benchmarks/payload_sim.py``). With ``reference`` (unloaded runs of
the same motion), the residual's projection on the fitted columns is fitted on the reference
(least squares) and removed from the loaded runs' residual first (``y - Y_6 delta``, friction
columns too when fitted); the loaded model's payload is the change. The reference's noise
enters the covariance through the fit's linear dependence on delta: with the same sample
counts the two runs' scores are paired sample by sample (the arm model's error, common to
both, cancels in them), otherwise the runs are taken as independent (conservative).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import FitError, InputError
from ..model.parameters import pseudo_inertia_basis, rigid_body_block
from .covariance import COVARIANCES, _long_run_sum, _prewhiten, andrews_bandwidth, hac_covariance
from .estimation import CLARABEL_RETRY, reduce_least_squares
# the parameters and the regression system (re-exported: the public names stay importable from here)
from .payload_system import (KIND, PARAMETER_NAMES, STATIC_COLUMNS, PayloadParameters,  # noqa: F401
                             REVERSAL_SPEED, PayloadSystem, _physical_vector, block_to_physical, payload_system)

#: the reported quantities (mass kg, com m, inertia about the com kg*m^2)
REPORTED_NAMES = ("mass", "com_x", "com_y", "com_z", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
#: relative singular-value tolerance (column-scaled weighted payload columns) for the rank
RANK_TOLERANCE = 1e-3
#: std bounds for :attr:`PayloadFit.determined`: mass relative to m, com in m, each inertia entry
#: relative to its own estimate (10 %: two std inside the 20 % a user asks of an inertia, so a
#: near-zero product of inertia is never "determined" in relative terms)
DETERMINED = {"mass": 0.02, "com": 0.005, "inertia": 0.1}


@dataclass
class PayloadFit:
    """Result of :func:`identify_payload`.

    ``payload`` the :class:`PayloadParameters` found; ``phi`` (10,) its block; ``cov`` (10, 10)
    covariance of phi (zero rows/columns for a fixed mass and, in static mode, the inertia);
    ``std`` dict of the reported quantities' std (mass kg, com m, inertia kg*m^2 about c);
    ``determined`` the reported names within :data:`DETERMINED`; ``singular_values`` (k,) of the
    column-scaled weighted columns fitted, ``rank``, ``combinations`` (poorly excited directions
    of phi: label and relative singular value), ``residual_rms`` (nj,) N*m per joint used,
    ``residual_rms_arm`` (nj,) without the payload, ``joint_weights`` (nj,), ``status``,
    ``lmi_min_eigenvalue``, ``mass_fixed``, ``static``, ``info``."""

    payload: PayloadParameters
    phi: np.ndarray
    cov: np.ndarray
    std: dict
    determined: list
    singular_values: np.ndarray
    rank: int
    combinations: list
    residual_rms: np.ndarray
    residual_rms_arm: np.ndarray
    joint_weights: np.ndarray
    status: str
    lmi_min_eigenvalue: float
    mass_fixed: bool
    static: bool
    info: dict = field(default_factory=dict)

    @property
    def mass(self) -> float:
        return self.payload.mass

    @property
    def com(self) -> np.ndarray:
        return self.payload.com

    @property
    def inertia(self) -> np.ndarray | None:
        """(3, 3) kg*m^2 about c, or None when it was not identified (static mode)."""
        return self.payload.inertia if self.payload.inertia_known else None

    def to_dict(self) -> dict:
        """``{"mass", "com", "inertia" (6 entries about c, or None), "std", "determined", ...}``
        (what ``mbcd payload --json`` prints)."""
        I = self.inertia
        return {"mass": self.mass, "com": [float(x) for x in self.com],
                "inertia": None if I is None else
                [float(I[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))],
                "std": self.std, "determined": list(self.determined),
                "friction": None if self.payload.friction is None else self.payload.friction.tolist(),
                "frame": "last joint frame; inertia about the centre of mass",
                "block": [float(x) for x in self.phi], "mass_fixed": self.mass_fixed, "static": self.static,
                "rank": int(self.rank), "singular_values": [float(x) for x in self.singular_values],
                "combinations": self.combinations, "residual_rms": [float(x) for x in self.residual_rms],
                "residual_rms_arm": [float(x) for x in self.residual_rms_arm], "status": self.status,
                "lmi_min_eigenvalue": self.lmi_min_eigenvalue, "info": self.info}


def _label(v, names, tol=0.1) -> str:
    k = np.argsort(-np.abs(v))
    terms = [f"{v[i]:+.2f}*{names[i]}" for i in k if abs(v[i]) >= tol * np.abs(v).max()]
    return " ".join(terms).lstrip("+")


def _std_dict(std_phys, free_phys, static) -> dict:
    def val(k):
        return float(std_phys[k]) if free_phys[k] else None

    return {"mass": val(0), "com": [val(k) for k in (1, 2, 3)],
            "inertia": None if static else [val(k) for k in range(4, 10)]}


def _determined(phys, std_phys, free_phys, static) -> list:
    out = []
    m = phys[0]
    if free_phys[0] and std_phys[0] <= DETERMINED["mass"] * max(abs(m), 1e-12):
        out.append("mass")
    out += [REPORTED_NAMES[k] for k in (1, 2, 3) if free_phys[k] and std_phys[k] <= DETERMINED["com"]]
    if not static:
        out += [REPORTED_NAMES[k] for k in range(4, 10) if std_phys[k] <= DETERMINED["inertia"] * abs(phys[k])]
    return out


@dataclass
class _Design:
    """The weighted system of one payload fit: ``Aw`` (rows, k + nfr) weighted columns (the
    ``k`` free payload parameters, then ``nfr`` friction changes), ``yw`` weighted known side,
    ``s`` column norms of ``Aw``, ``E`` (10, k + nfr) free parameters to the block, ``fx`` (10,)
    the fixed part of the block, ``A`` unweighted columns, ``w`` (nj,) joint weights."""

    A: np.ndarray
    Aw: np.ndarray
    yw: np.ndarray
    s: np.ndarray
    E: np.ndarray
    fx: np.ndarray
    free: np.ndarray
    w: np.ndarray
    k: int
    nfr: int


def _check_options(covariance, weights, mass) -> None:
    if covariance not in COVARIANCES:
        raise ValueError(f"covariance is {covariance!r}; expected one of {', '.join(COVARIANCES)}")
    if weights not in (None, "joint"):
        raise ValueError(f"weights is {weights!r}; expected 'joint' or None")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise InputError(f"payload mass {mass!r} kg; expected a finite mass > 0")


def _column_names(free, joints, nfr) -> list:
    """Names of the fitted columns: the free payload parameters, then dfv_j dfc_j dfo_j."""
    return [PARAMETER_NAMES[k] for k in np.flatnonzero(free)] + [
        f"d{nm}_{j + 1}" for j in joints for nm in ("fv", "fc", "fo")][:nfr]


def _friction_columns(sysm: PayloadSystem) -> np.ndarray:
    """[qd_j, s(qd_j), 1] in the rows of joint j (friction changes [dfv dfc dfo] per joint)."""
    nj = sysm.joints.size
    rows = sysm.y.size
    F = np.zeros((rows, 3 * nj))
    for jj in range(nj):
        F[jj::nj, 3 * jj:3 * jj + 3] = np.c_[sysm.velocity[jj::nj], sysm.sign[jj::nj], np.ones(rows // nj)]
    return F


def _design(sysm: PayloadSystem, *, mass, static, friction, weights) -> _Design:
    """The columns and weights of the fit (module docstring): a fixed mass moves to the known
    side, static mode drops the inertia, ``friction`` appends the friction-change columns; the
    rows of joint j are weighted by 1 / sigma_j of a first unweighted least-squares fit."""
    nj = sysm.joints.size
    free = np.ones(10, bool)
    if static:
        free[:6] = False
    fx = np.zeros(10)
    if mass is not None:
        free[9] = False
        fx[9] = float(mass)
    y0 = sysm.y - sysm.Y @ fx  # known part of phi to the left side
    A = sysm.Y[:, free]
    nfr = 3 * nj if (friction and not static) else 0
    if nfr:
        A = np.hstack([A, _friction_columns(sysm)])
    if A.shape[0] <= A.shape[1]:
        raise InputError(f"{A.shape[0]} rows for {A.shape[1]} payload parameters; expected a longer run")
    w = np.ones(nj)
    keep = np.ones(A.shape[0], bool) if sysm.keep is None else sysm.keep
    if weights == "joint":
        x0 = np.linalg.lstsq(A[keep], y0[keep], rcond=None)[0]
        e2 = np.where(keep, y0 - A @ x0, 0.0).reshape(-1, nj) ** 2
        w = 1.0 / np.maximum(np.sqrt(e2.sum(axis=0) / np.maximum(keep.reshape(-1, nj).sum(axis=0), 1)), 1e-9)
    # rows left out (PayloadSystem.keep) get weight 0: the sample-major row layout, which the
    # HAC covariance relies on, stays
    wr = np.tile(w, A.shape[0] // nj) * keep
    Aw = A * wr[:, None]
    s = np.linalg.norm(Aw, axis=0)
    weak = s <= 1e-12 * max(s.max(), 1e-300)
    if np.any(weak):
        bad = [nm for nm, b in zip(_column_names(free, sysm.joints, nfr), weak) if b]
        raise FitError(f"the data do not excite the payload parameters {', '.join(bad)}; expected a run in "
                       "which the wrist moves (or static=True for holds)")
    k = int(free.sum())
    E = np.zeros((10, k + nfr))
    E[np.flatnonzero(free), np.arange(k)] = 1.0
    return _Design(A=A, Aw=Aw, yw=y0 * wr, s=s, E=E, fx=fx, free=free, w=w, k=k, nfr=nfr)


def _identifiability(d: _Design, joints) -> tuple[np.ndarray, int, list]:
    """(singular values of the column-scaled weighted columns, numerical rank, the poorly
    excited combinations: label and relative singular value)."""
    _, sv, Vt = np.linalg.svd(d.Aw / d.s, full_matrices=False)
    rank = int(np.sum(sv > RANK_TOLERANCE * sv[0]))
    names = _column_names(d.free, joints, d.nfr)
    combos = [{"combination": _label(Vt[i] / d.s / np.abs(Vt[i] / d.s).max(), names),
               "relative_singular_value": float(sv[i] / sv[0])} for i in range(sv.size)
              if sv[i] <= 10 * RANK_TOLERANCE * sv[0]]
    return sv, rank, combos


def _solve(d: _Design, *, static, mass, lmi_margin, inertia_weight, solver) -> tuple[np.ndarray, str]:
    """(x, status): the free parameters minimising the reduced weighted residual (a 10 x 10
    triangle of :func:`reduce_least_squares`) subject to eq. 8 on the payload body (static:
    m >= 0), with the small pull of the inertia about the joint origin towards 0."""
    import cvxpy as cp

    R, yr = reduce_least_squares(d.Aw / d.s, d.yw)
    nx = d.k + d.nfr
    z = cp.Variable(nx)  # scaled free parameters: phi = fx + E z / s
    phi = d.fx + d.E @ cp.multiply(1.0 / d.s, z)
    s2 = max(float(d.yw @ d.yw - yr @ yr), 1e-12 * float(d.yw @ d.yw), 1e-300) / max(d.Aw.shape[0] - nx, 1)
    terms = [R @ z - yr]
    if not static and inertia_weight > 0:
        # pull the inertia about the joint origin to 0: under the LMI, towards a point mass at c
        terms.append(np.sqrt(inertia_weight) * float(d.s.min()) * phi[:6])
    obj = cp.norm(cp.hstack(terms), 2) / np.sqrt(s2)
    if static:
        cons = [phi[9] >= 0] if mass is None else []
    else:
        basis = pseudo_inertia_basis()
        P = sum(phi[i] * basis[i] for i in range(10))
        cons = [0.5 * (P + P.T) >> lmi_margin * np.eye(4)]
    prob = cp.Problem(cp.Minimize(obj), cons)
    try:
        with warnings.catch_warnings():  # cvxpy warns on 'optimal_inaccurate'; re-solved below
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
        if prob.status == "optimal_inaccurate" and solver.upper() == "CLARABEL":
            prob = cp.Problem(cp.Minimize(obj), cons)
            prob.solve(solver=solver, **CLARABEL_RETRY)
    except cp.error.SolverError as exc:
        raise FitError(f"payload SDP solver {solver} failed: {exc}") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or z.value is None:
        raise FitError(f"payload SDP solver {solver} returned status '{prob.status}'; expected 'optimal'")
    x = np.asarray(z.value) / d.s
    if prob.status == "optimal_inaccurate":
        # Clarabel stops short of its tolerances when the optimum is a point mass (the data ask
        # for an inertia about c below 0, so the LMI is active and singular); with 10 variables
        # that solution is kept if it meets the LMI to round-off, with its status in the fit
        lam = np.linalg.eigvalsh(np.tensordot(d.fx + d.E @ x, pseudo_inertia_basis(), 1))
        if lam.min() < -1e-6 * max(lam.max(), 1e-12):
            raise FitError(f"payload SDP solver {solver} returned status '{prob.status}' with a pseudo-inertia "
                           f"eigenvalue {lam.min():.3g}; expected 'optimal'")
    return x, prob.status


def _covariance(d: _Design, x, covariance, nj, segments) -> tuple[np.ndarray, dict]:
    """Covariance of the free parameters (unconstrained least squares at the solution x):
    the HAC sandwich or the white form."""
    e = d.yw - d.Aw @ x
    if covariance == "hac":
        cov_x, L = hac_covariance(d.Aw, e, nj, segments=segments)
        return cov_x, {"kind": "hac", "kernel": "bartlett", "bandwidth_samples": L}
    cov_x = float(e @ e) / max(d.Aw.shape[0] - d.k - d.nfr, 1) * np.linalg.pinv(d.Aw.T @ d.Aw)
    return cov_x, {"kind": "white"}


def _physical_std(ph, cov, free) -> tuple[np.ndarray, np.ndarray]:
    """(m, c, I_c entries) of the block and their std by the delta method (central
    differences of :func:`_physical_vector` in the free parameters)."""
    J = np.zeros((10, 10))
    for i in np.flatnonzero(free):
        hstep = 1e-6 * max(abs(ph[i]), 1e-3)
        dd = np.zeros(10)
        dd[i] = hstep
        J[:, i] = (_physical_vector(ph + dd) - _physical_vector(ph - dd)) / (2 * hstep)
    return _physical_vector(ph), np.sqrt(np.clip(np.diag(J @ cov @ J.T), 0, None))


@dataclass
class _Reference:
    """The arm model's error along the fitted columns, measured on unloaded reference runs:
    ``delta`` (10 + nfr,) the last link's 10 columns then the friction columns, ``cov`` its
    covariance, ``influence`` (10 + nfr, rows) the least-squares map of the reference's
    weighted rows to delta and ``e`` (rows,) their weighted residual (for the paired
    covariance), ``segments``, ``sources``, ``residual_rms`` (nj,) N*m after delta."""

    delta: np.ndarray
    cov: np.ndarray
    influence: np.ndarray
    e: np.ndarray
    segments: list
    sources: list
    residual_rms: np.ndarray

    def to_dict(self) -> dict:
        return {"block": [float(v) for v in self.delta[:10]], "friction": [float(v) for v in self.delta[10:]],
                "std": [float(v) for v in np.sqrt(np.clip(np.diag(self.cov), 0, None))],
                "residual_rms": [float(v) for v in self.residual_rms], "data": self.sources}


def _influence(d: _Design) -> np.ndarray:
    """(k + nfr, rows): the unconstrained weighted least-squares map of d's rows to its free
    parameters, (Aw^T Aw)^-1 Aw^T, computed on the column-scaled rows."""
    As = d.Aw / d.s
    return np.linalg.solve(As.T @ As, As.T) / d.s[:, None]


def _reference(model, reference, *, static, rows, joints, processing, robot, friction, weights,
               covariance, min_speed=None) -> _Reference:
    """Least squares (joint-weighted like the fit, no LMI: an arm model's error is not a body)
    of all 10 last-link columns (static: h and m) and the friction columns on the unloaded
    ``reference`` runs; their covariance as the fit's (:func:`_covariance`)."""
    sysr = payload_system(model, reference, static=static, rows=rows, joints=joints, processing=processing,
                          robot=robot, min_speed=min_speed)
    d = _design(sysr, mass=None, static=static, friction=friction, weights=weights)
    G = _influence(d)
    x = G @ d.yw
    cov_x, _ = _covariance(d, x, covariance, sysr.joints.size, sysr.segments)
    Ef = _embed(d)
    e = d.yw - d.Aw @ x
    res = e.reshape(-1, sysr.joints.size) / d.w
    return _Reference(delta=Ef @ x, cov=Ef @ cov_x @ Ef.T, influence=Ef @ G, e=e, segments=list(sysr.segments),
                      sources=sysr.sources, residual_rms=np.sqrt(np.mean(res ** 2, axis=0)))


def _embed(d: _Design) -> np.ndarray:
    """(10 + nfr, k + nfr): the free parameters of ``d`` into [block (10), friction (nfr)]."""
    Ef = np.zeros((10 + d.nfr, d.k + d.nfr))
    Ef[:10, :d.k] = d.E[:, :d.k]
    Ef[10:, d.k:] = np.eye(d.nfr)
    return Ef


def _correct(sysm: PayloadSystem, ref: _Reference, nfr: int) -> PayloadSystem:
    """``sysm`` with the reference's arm error removed from its known side:
    y - [Y_6, F] delta (F the friction columns when they are fitted)."""
    C = sysm.Y if not nfr else np.hstack([sysm.Y, _friction_columns(sysm)])
    return replace(sysm, y=sysm.y - C @ ref.delta[:C.shape[1]])


def _reference_covariance(d: _Design, x, sysm: PayloadSystem, ref: _Reference, cov_x, cov_info, covariance):
    """Covariance of the free parameters with the tare. The fit is linear in delta:
    x = G (y - C delta), G the weighted least-squares map, C the corrected columns. When the
    reference has the loaded runs' sample counts (the same motion logged alike, sample k of
    one at the time of sample k of the other) and ``covariance='hac'``, the two runs' scores
    are paired, psi_k = G_k e_k - (G C) H_k e'_k (H the reference's map, e, e' the residuals),
    and their long-run covariance is taken (HAC, as :func:`hac_covariance`): the arm model's
    error, common to both runs, then cancels instead of counting twice as noise. Otherwise
    the runs are taken as independent: cov_x + (G C) cov_delta (G C)^T (conservative when
    they share the arm model's error)."""
    C = sysm.Y if not d.nfr else np.hstack([sysm.Y, _friction_columns(sysm)])
    wr = np.tile(d.w, C.shape[0] // d.w.size)
    GC = np.linalg.lstsq(d.Aw, C * wr[:, None], rcond=None)[0]
    p = C.shape[1]
    if covariance != "hac" or list(sysm.segments) != list(ref.segments):
        return cov_x + GC @ ref.cov[:p, :p] @ GC.T, {**cov_info, "tare": "independent"}
    nj, N = d.w.size, int(sum(sysm.segments))
    e = d.yw - d.Aw @ x
    psi = (_influence(d) * e).reshape(-1, N, nj).sum(2).T
    psi_ref = (ref.influence[:p] * ref.e).reshape(p, N, nj).sum(2).T
    g = psi - psi_ref @ GC.T
    u, usegs, D = _prewhiten(g, sysm.segments)
    L = andrews_bandwidth(u, usegs)
    S = D @ _long_run_sum(u, usegs, L) @ D.T
    return 0.5 * (S + S.T), {"kind": "hac", "kernel": "bartlett", "bandwidth_samples": L, "tare": "paired"}


def identify_payload(model, logs, *, mass: float | None = None, static: bool = False, rows=None,
                     joints=None, weights: str | None = "joint", processing: dict | None = None,
                     covariance: str = "hac", robot=None, lmi_margin: float = 1e-9,
                     inertia_weight: float = 1e-6, solver: str = "CLARABEL", friction: bool = False,
                     reference=None, reference_rows=None, meta: dict | None = None,
                     min_speed=REVERSAL_SPEED):
    """Identify the payload on the last link with the arm ``model`` (an :class:`IdentifiedModel`
    with drive gains or logs with torque) held fixed; returns ``(loaded model, PayloadFit)``.

    ``logs``: one or more runs with the payload (a short exciting motion; with ``static=True``
    static holds at several poses, which give m and c only). ``mass``: kg, fixed when given.
    ``rows``: (A, B) or one per log, 1-based samples of each log. ``joints``: the 0-based joints
    whose rows enter the fit (default all). ``weights``: 'joint' (rows of joint j weighted by
    1 / sigma_j from a first unweighted fit) or None. ``processing``: settings of
    :func:`mbcd.identification.process`. ``covariance``: 'hac' or 'white'. ``friction``: also fit
    per-joint changes [dfv dfc dfo] of the friction with the load on (not with ``static``), applied
    with the payload (:attr:`PayloadParameters.friction`; the friction of a UR10e's gears rises with
    the load torque, README "Payload identification on the real UR10e"). ``reference``: optional
    unloaded runs of the same motion (a tare; ``reference_rows`` as ``rows``): the arm model's
    error along the fitted columns is fitted on them (least squares) and removed from the loaded
    runs' residual first, so errors of the arm model's last-link parameters (which add to the
    payload's one to one) and of its friction cancel; the reference's noise is added to the
    covariance (module docstring). ``min_speed`` (rad/s, default :data:`REVERSAL_SPEED`; None:
    every row): rows of joint j with filtered |qd_j| below it, the samples around its velocity
    reversals, get weight 0 (:func:`payload_system`). The loaded model is the
    arm model with :attr:`IdentifiedModel.payload` set (any payload the model had is replaced;
    its ``standard`` and :meth:`IdentifiedModel.arm_parameters_hash` stay the arm's). Module
    docstring: parametrisation, constraints, what "determined" means."""
    _check_options(covariance, weights, mass)
    sysm = payload_system(model, logs, static=static, rows=rows, joints=joints, processing=processing, robot=robot,
                          min_speed=min_speed)
    nj = sysm.joints.size
    y_arm = sysm.y
    ref = None
    if reference is not None:
        ref = _reference(model, reference, static=static, rows=reference_rows, joints=joints, processing=processing,
                         robot=robot, friction=friction, weights=weights, covariance=covariance, min_speed=min_speed)
        sysm = _correct(sysm, ref, 3 * nj if (friction and not static) else 0)
    d = _design(sysm, mass=mass, static=static, friction=friction, weights=weights)
    sv, rank, combos = _identifiability(d, sysm.joints)
    x, status = _solve(d, static=static, mass=mass, lmi_margin=lmi_margin, inertia_weight=inertia_weight,
                       solver=solver)
    ph = d.fx + d.E @ x
    if static:  # not identified: a point mass at c
        m = ph[9]
        c = ph[6:9] / m if m > 0 else np.zeros(3)
        ph = rigid_body_block(m, c, np.zeros((3, 3))) if m > 0 else np.zeros(10)
    cov_x, cov_info = _covariance(d, x, covariance, nj, sysm.segments)
    if ref is not None:
        cov_x, cov_info = _reference_covariance(d, x, sysm, ref, cov_x, cov_info, covariance)
    cov = d.E @ cov_x @ d.E.T
    phys, std_phys = _physical_std(ph, cov, d.free)
    free_phys = np.r_[mass is None, [True] * 3, [not static] * 6]
    res = sysm.y - sysm.Y @ ph
    dfr = None
    if d.nfr:
        res = res - d.A[:, d.k:] @ x[d.k:]
        dfr = np.zeros((model.n_joints, 3))
        dfr[sysm.joints] = x[d.k:].reshape(nj, 3)
    res = res.reshape(-1, nj)
    pl = PayloadParameters(block=ph, inertia_known=not static, friction=dfr, meta={
        "method": "sdp", "static": static, "mass_fixed": mass is not None,
        "data": sysm.sources, "joints": sysm.joints.tolist(),
        **({"reference": ref.sources} if ref is not None else {}), **(meta or {})})
    std = _std_dict(std_phys, free_phys, static)
    if d.nfr:
        sf = np.full((model.n_joints, 3), np.nan)
        sf[sysm.joints] = np.sqrt(np.clip(np.diag(cov_x)[d.k:], 0, None)).reshape(nj, 3)
        std["friction"] = [[None if not np.isfinite(v) else float(v) for v in row] for row in sf]
    fit = PayloadFit(payload=pl, phi=ph, cov=cov[:10, :10], std=std,
                     determined=_determined(phys, std_phys, free_phys, static), singular_values=sv, rank=rank,
                     combinations=combos, residual_rms=np.sqrt(np.mean(res ** 2, axis=0)),
                     residual_rms_arm=np.sqrt(np.mean(y_arm.reshape(-1, nj) ** 2, axis=0)),
                     joint_weights=d.w, status=status,
                     lmi_min_eigenvalue=float(np.linalg.eigvalsh(np.tensordot(ph, pseudo_inertia_basis(), 1)).min()),
                     mass_fixed=mass is not None, static=static,
                     info={"covariance": cov_info, "samples": int(sum(sysm.segments)), "solver": solver,
                           **({"reference": ref.to_dict()} if ref is not None else {})})
    pl.meta["std"] = fit.std
    pl.meta["determined"] = fit.determined
    return model.with_payload(pl), fit
