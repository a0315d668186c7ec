"""Exciting trajectories (paper eq. 4) and their optimisation (section 2.1 and 3.2).

Per joint i, with fundamental frequency w_f = 2 pi / T and N harmonics::

    q_i(t) = sum_k [ a_ik / (w_f k) sin(w_f k t) - b_ik / (w_f k) cos(w_f k t) ]
             + sum_{p=0..5} c_ip t^p                                          (eq. 4)

(t taken modulo T). The fifth-order polynomial c (n x 6, column p multiplies t^p: the
layout of the authors' MATLAB ``c_pol``) is not free: it is fixed by the six conditions
q(0) = q(T) = q_start, qd(0) = qd(T) = 0, qdd(0) = qdd(T) = 0, so it is linear in (a, b).
Hence q(t) - q_start, qd(t) and qdd(t) are linear in the free coefficients (a, b), and
the largest scale of a given (a, b) that keeps every limit is found exactly.

Optimisation: minimise cond(W_b) (the paper's criterion) or -log det(W_b^T W_b)
(D-optimality) of the base regressor (eq. 5) stacked over an optimisation grid
(``optimization_dt``, 0.25 s; the reported value uses ``observation_matrix``/``criteria`` on
``criterion_dt``, 0.1 s). Because q - q_start, qd, qdd are linear in x = (a, b), the limits
are linear inequalities in x on a grid, and dW_b/dx follows exactly from a few batched
regressor calls (see :class:`ExcitationProblem`). The search is L-BFGS-B with these exact
gradients on the criterion (a smooth bound of log cond, then log cond itself). The default
method ('scaled') removes the constraints: it minimises f(x / R(x)), R a soft maximum
(p-norm) of the relative limit use on the ``constraint_dt`` (0.05 s) grid, so every
iterate maps to a trajectory within the limits (about 10 times fewer evaluations than the
older 'penalty' method, a growing quadratic penalty on the violations). Every
``check_every`` evaluations the iterate is scaled by the largest factor that meets every
limit on a 1 kHz grid and kept if it is the best so far; the search stops at ``target``
or at the time limit (random starts repeat while time remains). Optional floor: the flange
stays above ``floor_height`` (:class:`FlangeHeight`, a penalty in the search, exact scaling
at the end).
"""
from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.atomic import write_text
from .base_parameters import BaseParameters, compute_base_parameters

CHECK_RATE = 1000.0  # Hz, the grid on which limits are verified


# ---------------------------------------------------------------------------- limits
@dataclass
class ExcitationLimits:
    """Joint limits for trajectory design: q_min, q_max (rad), qd_max (rad/s), qdd_max
    (rad/s^2) and the start (and end) pose q_start (rad), each (n,).

    Optional: ``floor_height`` (m), a floor below which the origin of ``flange_frame`` (default
    :attr:`mbcd.model.Robot.flange_frame`, the last link on the last joint: UR10e ``tool0``)
    must stay, as z in the robot's base frame (the frame gravity is expressed in). JSON keys
    ``floor_height``, ``flange_frame``."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    q_start: np.ndarray
    source: str | None = None
    floor_height: float | None = None
    flange_frame: str | None = None

    KEYS = ("q_min", "q_max", "qd_max", "qdd_max", "q_start")
    OPTIONAL = ("floor_height", "flange_frame")

    def __post_init__(self):
        for k in self.KEYS:
            setattr(self, k, np.asarray(getattr(self, k), float).reshape(-1))
        if self.floor_height is not None:
            try:
                self.floor_height = float(self.floor_height)
            except (TypeError, ValueError) as exc:
                raise InputError(f"'floor_height' is {self.floor_height!r}; expected a number (m)",
                                 file=self.source) from exc
            if not np.isfinite(self.floor_height):
                raise InputError("'floor_height' is not finite; expected a number (m)", file=self.source)
        if self.flange_frame is not None and not isinstance(self.flange_frame, str):
            raise InputError(f"'flange_frame' is {self.flange_frame!r}; expected a frame name", file=self.source)
        self.check()

    @property
    def n_joints(self) -> int:
        return self.q_min.size

    def check(self, n_joints: int | None = None) -> None:
        """Raise :class:`InputError` naming the infeasible limit."""
        f = self.source
        n = self.q_min.size if n_joints is None else n_joints
        for k in self.KEYS:
            v = getattr(self, k)
            if v.size != n:
                raise InputError(f"'{k}' has {v.size} values; expected {n} (one per joint)", file=f)
            if not np.all(np.isfinite(v)):
                raise InputError(f"'{k}' has a non-finite value; expected numbers (rad, rad/s, rad/s^2)", file=f)
        for j in range(n):
            if not self.q_min[j] < self.q_max[j]:
                raise InputError(f"infeasible limit: joint {j + 1} q_min {self.q_min[j]} >= q_max "
                                 f"{self.q_max[j]} rad; expected q_min < q_max", file=f)
            if not self.q_min[j] < self.q_start[j] < self.q_max[j]:
                raise InputError(f"infeasible limit: joint {j + 1} q_start {self.q_start[j]} rad is not "
                                 f"strictly inside [q_min, q_max] = [{self.q_min[j]}, {self.q_max[j]}]",
                                 file=f)
            for k in ("qd_max", "qdd_max"):
                if not getattr(self, k)[j] > 0:
                    raise InputError(f"infeasible limit: joint {j + 1} {k} = {getattr(self, k)[j]}; "
                                     "expected > 0", file=f)

    @classmethod
    def from_json(cls, path) -> "ExcitationLimits":
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError as exc:
            raise InputError("limits file not found", file=p) from exc
        except json.JSONDecodeError as exc:
            raise InputError(f"not valid JSON ({exc}); expected an object with keys "
                             f"{', '.join(cls.KEYS)}", file=p) from exc
        if not isinstance(d, dict):
            raise InputError(f"holds a {type(d).__name__}; expected an object with keys {', '.join(cls.KEYS)}",
                             file=p)
        missing = [k for k in cls.KEYS if k not in d]
        if missing:
            raise InputError(f"missing keys {', '.join(missing)}; expected {', '.join(cls.KEYS)}", file=p)
        unknown = [k for k in d if k not in cls.KEYS + cls.OPTIONAL]
        if unknown:  # a misspelt optional key must not be ignored silently
            raise InputError(f"unknown keys {', '.join(unknown)}; expected {', '.join(cls.KEYS + cls.OPTIONAL)}",
                             file=p)
        return cls(**{k: d[k] for k in cls.KEYS + cls.OPTIONAL if k in d}, source=str(p))

    def to_dict(self) -> dict:
        d = {k: getattr(self, k).tolist() for k in self.KEYS}
        d.update({k: getattr(self, k) for k in self.OPTIONAL if getattr(self, k) is not None})
        return d


class FlangeHeight:
    """Height z (m) of a frame's origin in the robot's base frame, and dz/dq (m/rad), by the
    C++ core's forward kinematics (:meth:`mbcd.model.Robot.frame_position`) on the robot's own
    model (locked joints included). Used for the optional floor constraint of the exciting
    trajectory (issue 4, section 2). ``frame`` defaults to :attr:`Robot.flange_frame` (the last
    link attached to the last joint: UR10e ``tool0``)."""

    def __init__(self, robot, frame: str | None = None):
        # Own copy: its workspace is not shared with whoever else evaluates the robot.
        self._robot = robot.copy()
        frames = self._robot.frame_names
        if frame is not None and frame not in frames:
            raise InputError(f"flange_frame {frame!r} is not a frame of {robot.source or robot.name}; "
                             f"frames are {frames}")
        self.frame = self._robot.flange_frame if frame is None else frame
        self.fid = self._robot.frame_id(self.frame)

    def z(self, q) -> np.ndarray:
        """(M,) z of the frame origin (m) at the poses q (M, n) (rad)."""
        q = np.atleast_2d(np.asarray(q, float))
        return self._robot.frame_position(q, self.frame)[:, 2]

    def z_and_gradient(self, q):
        """z (M,) in m and dz/dq (M, n) in m/rad (row 3 of the frame's position Jacobian)."""
        q = np.atleast_2d(np.asarray(q, float))
        return (self._robot.frame_position(q, self.frame)[:, 2],
                self._robot.frame_position_jacobian(q, self.frame)[:, 2, :])


# ---------------------------------------------------------------------------- trajectory
def _poly_matrix(T: float) -> np.ndarray:
    """(6, 6): rows q(0), qd(0), qdd(0), q(T), qd(T), qdd(T) of sum_p c_p t^p, columns c_p."""
    A = np.zeros((6, 6))
    for r, t in ((0, 0.0), (3, T)):
        for p in range(6):
            A[r, p] = t ** p
            A[r + 1, p] = p * t ** (p - 1) if p >= 1 else 0.0
            A[r + 2, p] = p * (p - 1) * t ** (p - 2) if p >= 2 else 0.0
    return A


def _fourier_basis(t, N: int, wf: float):
    """(M, 2N) bases of q, qd, qdd for x = [a_1..a_N, b_1..b_N] (Fourier part of eq. 4)."""
    t = np.asarray(t, float).reshape(-1)
    k = np.arange(1, N + 1)
    wk = wf * k
    s = np.sin(np.outer(t, wk))
    c = np.cos(np.outer(t, wk))
    Gq = np.hstack([s / wk, -c / wk])
    Gd = np.hstack([c, s])
    Gdd = np.hstack([-s * wk, c * wk])
    return Gq, Gd, Gdd


def _poly_basis(t):
    t = np.asarray(t, float).reshape(-1)
    p = np.arange(6)
    P = t[:, None] ** p
    Pd = np.zeros_like(P)
    Pd[:, 1:] = p[1:] * t[:, None] ** (p[1:] - 1)
    Pdd = np.zeros_like(P)
    Pdd[:, 2:] = p[2:] * (p[2:] - 1) * t[:, None] ** (p[2:] - 2)
    return P, Pd, Pdd


def evaluate_eq4(a, b, c, period: float, t):
    """Paper eq. 4 with an explicit polynomial: a, b (n, N) rad/s, c (n, 6) (column p
    multiplies t^p), period T s; t (M,) s, taken modulo T. Returns q, qd, qdd (M, n) in
    rad, rad/s, rad/s^2. (:class:`FourierTrajectory` fixes c by the rest conditions.)"""
    a = np.atleast_2d(np.asarray(a, float))
    b = np.atleast_2d(np.asarray(b, float))
    c = np.atleast_2d(np.asarray(c, float))
    T = float(period)
    t = np.atleast_1d(np.asarray(t, float))
    tm = t - np.floor(t / T) * T
    x = np.hstack([a, b])
    Gq, Gd, Gdd = _fourier_basis(tm, a.shape[1], 2 * np.pi / T)
    P, Pd, Pdd = _poly_basis(tm)
    return Gq @ x.T + P @ c.T, Gd @ x.T + Pd @ c.T, Gdd @ x.T + Pdd @ c.T


def trajectory_basis(t, N: int, T: float):
    """Bases (Phi_q, Phi_qd, Phi_qdd), each (M, 2N), with q_i(t) = q_start_i + Phi_q x_i,
    qd_i = Phi_qd x_i, qdd_i = Phi_qdd x_i for x_i = [a_i, b_i] (eq. 4 incl. the polynomial)."""
    wf = 2 * np.pi / T
    tm = np.mod(np.asarray(t, float), T)
    tm[np.isclose(np.asarray(t, float), T)] = T  # keep t = T at the end, not at 0
    Gq, Gd, Gdd = _fourier_basis(tm, N, wf)
    B = np.vstack(_fourier_basis(np.array([0.0]), N, wf) + _fourier_basis(np.array([T]), N, wf))
    Ainv = np.linalg.inv(_poly_matrix(T))
    Cx = -Ainv @ B  # (6, 2N): polynomial coefficients per unit x (q_start part is the constant)
    P, Pd, Pdd = _poly_basis(tm)
    return Gq + P @ Cx, Gd + Pd @ Cx, Gdd + Pdd @ Cx


@dataclass
class FourierTrajectory:
    """A trajectory of eq. 4: a, b (n, N) (rad/s), period T (s), q_start (n,) (rad)."""

    a: np.ndarray
    b: np.ndarray
    period: float
    q_start: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.a = np.atleast_2d(np.asarray(self.a, float))
        self.b = np.atleast_2d(np.asarray(self.b, float))
        self.q_start = np.asarray(self.q_start, float).reshape(-1)
        self.period = float(self.period)

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def n_joints(self) -> int:
        return self.a.shape[0]

    @property
    def wf(self) -> float:
        """Fundamental frequency w_f = 2 pi / T, rad/s."""
        return 2 * np.pi / self.period

    @property
    def x(self) -> np.ndarray:
        """(n, 2N) free coefficients [a_i, b_i] per joint."""
        return np.hstack([self.a, self.b])

    @property
    def c_pol(self) -> np.ndarray:
        """(n, 6) polynomial coefficients, column p multiplies t^p (eq. 4)."""
        B = np.vstack(_fourier_basis(np.array([0.0]), self.harmonics, self.wf)
                      + _fourier_basis(np.array([self.period]), self.harmonics, self.wf))
        rhs = -(B @ self.x.T)  # (6, n)
        rhs[0] += self.q_start
        rhs[3] += self.q_start
        return np.linalg.solve(_poly_matrix(self.period), rhs).T

    def evaluate(self, t):
        """q, qd, qdd (M, n) at times t (s), in rad, rad/s, rad/s^2."""
        Pq, Pd, Pdd = trajectory_basis(t, self.harmonics, self.period)
        X = self.x.T
        return self.q_start + Pq @ X, Pd @ X, Pdd @ X

    def sample(self, rate: float):
        """t (M,) from 0 to T inclusive at ``rate`` Hz, and q, qd, qdd."""
        t = np.linspace(0.0, self.period, int(round(self.period * rate)) + 1)
        return (t,) + self.evaluate(t)

    def limit_violations(self, limits: ExcitationLimits, rate: float = CHECK_RATE, tol: float = 1e-9,
                         robot=None, flange: "FlangeHeight | None" = None) -> list[str]:
        """Human-readable list of the limits exceeded on a ``rate`` Hz grid (empty when ok).
        With ``limits.floor_height`` set, the flange height is checked too, which needs the
        ``robot`` (or a ready :class:`FlangeHeight` as ``flange``)."""
        t, q, qd, qdd = self.sample(rate)
        out = []
        if limits.floor_height is not None:
            if flange is None:
                if robot is None:
                    raise ValueError("limits have a floor_height: pass robot= to check the flange height")
                flange = FlangeHeight(robot, limits.flange_frame)
            z = flange.z(q)
            k = int(np.argmin(z))
            if z[k] < limits.floor_height - tol:
                out.append(f"flange {flange.frame}: z {z[k]:.4f} < floor_height {limits.floor_height:.4f} m "
                           f"at t = {t[k]:.3f} s")
        for j in range(self.n_joints):
            if q[:, j].min() < limits.q_min[j] - tol:
                out.append(f"joint {j + 1}: q {q[:, j].min():.4f} < q_min {limits.q_min[j]:.4f} rad")
            if q[:, j].max() > limits.q_max[j] + tol:
                out.append(f"joint {j + 1}: q {q[:, j].max():.4f} > q_max {limits.q_max[j]:.4f} rad")
            if np.abs(qd[:, j]).max() > limits.qd_max[j] + tol:
                out.append(f"joint {j + 1}: |qd| {np.abs(qd[:, j]).max():.4f} > {limits.qd_max[j]} rad/s")
            if np.abs(qdd[:, j]).max() > limits.qdd_max[j] + tol:
                out.append(f"joint {j + 1}: |qdd| {np.abs(qdd[:, j]).max():.4f} > {limits.qdd_max[j]} rad/s^2")
        return out

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict:
        return {"kind": "mbcd.excitation", "equation": "paper eq. 4", "period": self.period,
                "harmonics": self.harmonics, "wf": self.wf, "q_start": self.q_start.tolist(),
                "a": self.a.tolist(), "b": self.b.tolist(), "c_pol": self.c_pol.tolist(),
                "c_pol_layout": "c_pol[i][p] multiplies t^p", "meta": self.meta}

    def to_json(self, path=None, overwrite: bool = False) -> str:
        text = json.dumps(self.to_dict(), indent=1)
        if path is not None:
            write_text(path, text, overwrite)
        return text

    @classmethod
    def from_json(cls, path) -> "FourierTrajectory":
        d = json.loads(Path(path).read_text())
        return cls(a=d["a"], b=d["b"], period=d["period"], q_start=d["q_start"], meta=d.get("meta", {}))

    @classmethod
    def from_mat(cls, path) -> "FourierTrajectory":
        """The authors' MATLAB file (e.g. ptrnSrch_N12T30QR.mat: a, b (n x N), c_pol (n x 6),
        traj_par.T and traj_par.q0). The start pose is the polynomial's constant c_pol[:, 0]
        (the Fourier sine terms vanish at t = 0, the cosine terms are in b)."""
        import scipy.io

        m = scipy.io.loadmat(str(path))
        tp = m["traj_par"][0, 0]
        T = float(np.asarray(tp["T"]).ravel()[0])
        q0 = np.asarray(tp["q0"], float).ravel()
        return cls(a=m["a"], b=m["b"], period=T, q_start=q0, meta={"source": str(path)})

    def to_csv(self, path, rate: float = 100.0, overwrite: bool = False) -> Path:
        """Sampled CSV with header t,q1..qn,qd1..qdn,qdd1..qddn (s, rad, rad/s, rad/s^2)."""
        from ..io.atomic import atomic_write

        t, q, qd, qdd = self.sample(rate)
        n = self.n_joints
        header = ",".join(["t"] + [f"q{j}" for j in range(1, n + 1)] + [f"qd{j}" for j in range(1, n + 1)]
                          + [f"qdd{j}" for j in range(1, n + 1)])
        data = np.column_stack([t, q, qd, qdd])
        with atomic_write(Path(path), overwrite=overwrite) as f:
            f.write(header + "\n")
            np.savetxt(f, data, delimiter=",", fmt="%.17g")
        return Path(path)


# ---------------------------------------------------------------------------- criteria
def observation_matrix(robot, base: BaseParameters, traj: FourierTrajectory, dt: float = 0.1) -> np.ndarray:
    """W_b (eq. 5) of ``traj`` sampled every ``dt`` s over one period (t = 0..T-dt)."""
    t = np.arange(0.0, traj.period - 1e-9, dt)
    q, qd, qdd = traj.evaluate(t)
    return base.regressor(robot.regressor(q, qd, qdd))


def criteria(Wb) -> dict:
    """{'cond': cond(W_b), 'logdet': log det(W_b^T W_b)} (the objective is -logdet)."""
    s = np.linalg.svd(Wb, compute_uv=False)
    return {"cond": float(s[0] / s[-1]) if s[-1] > 0 else float("inf"),
            "logdet": float(2 * np.sum(np.log(s))) if s[-1] > 0 else float("-inf")}


# ---------------------------------------------------------------------------- optimiser
@dataclass
class ExcitationResult:
    trajectory: FourierTrajectory
    cond: float
    logdet: float
    seconds: float
    limits_ok: bool
    violations: list
    starts: int
    evaluations: int
    initial_cond: float = float("nan")  # cond(W_b) of the (scaled) first start, same grid
    #: True when ``target`` was given and reached (the search stopped there), None without a target
    target_reached: bool | None = None
    #: every improvement of the best trajectory (1 kHz-feasible): dicts with seconds (wall since the
    #: call), cpu_seconds, evaluations (gradient evaluations so far), start (1-based), cond, logdet
    history: list = field(default_factory=list)
    #: one dict per finished L-BFGS-B stage: start, nit, nfev, message, seconds
    stages: list = field(default_factory=list)

    def summary(self) -> dict:
        return {"cond": self.cond, "logdet": self.logdet, "seconds": self.seconds,
                "limits_ok": self.limits_ok}


class _Budget(Exception):
    pass


class _Target(Exception):
    pass


@contextlib.contextmanager
def _single_thread_blas():
    """Run OpenBLAS on one thread inside the block (the optimiser's matrices are small: on a
    busy 2-core machine a multithreaded 1800 x 58 SVD is ~100x slower than a serial one).
    Only affects speed; a no-op where OpenBLAS' thread setter cannot be found."""
    setters = []
    try:
        import ctypes

        with open("/proc/self/maps") as f:
            libs = sorted({ln.split()[-1] for ln in f if len(ln.split()) >= 6 and "openblas" in ln.split()[-1]})
        for path in libs:
            lib = ctypes.CDLL(path)
            for pre in ("scipy_", ""):
                for suf in ("64_", ""):
                    get = getattr(lib, f"{pre}openblas_get_num_threads{suf}", None)
                    put = getattr(lib, f"{pre}openblas_set_num_threads{suf}", None)
                    if get is not None and put is not None:
                        setters.append((put, int(get())))
                        put(1)
    except (OSError, AttributeError, ValueError):
        pass
    try:
        yield
    finally:
        for put, k in setters:
            put(k)


class ExcitationProblem:
    """The optimisation problem of section 2.1 in the free coefficients x (n * 2N,), laid
    out joint by joint (``x.reshape(n, 2N)`` = :attr:`FourierTrajectory.x`).

    - :meth:`objective` gives log cond(W_b) (``'cond'``) or -log det(W_b^T W_b)
      (``'logdet'``) on the grid ``t = 0, dt, .., T - dt`` and its exact gradient. As
      q, qd, qdd are linear in x (eq. 4, polynomial fixed by the boundary conditions),
      dW_b/dx follows from dW_b/d(q, qd, qdd) chained through the bases; the state
      derivatives come from one batched regressor call: with ``difference='forward'`` (the
      default, 3n + 1 state blocks) forward differences in q and qd (h = 1e-7, 1e-6: relative
      error ~1e-7), with ``'central'`` (5n + 1 blocks) central differences in q (O(h^2)) and qd
      (exact: the rigid-body part is quadratic in qd, viscous friction linear); the Coulomb
      column sgn(qd) has derivative 0, or that of tanh(qd/v_s) when the robot smooths it
      (added analytically); a one-sided difference in qdd (exact: linear).
      With W_b = U S V^T, d sigma_i = u_i^T dW_b v_i.
    - :meth:`scaled_objective` is f(x / R(x)) with R = :meth:`soft_ratio`, the p-norm of the
      relative limit use (>= its maximum, so x / R meets every linear limit on the constraint
      grid), and its gradient: the constraint-free form the default search minimises.
    - :meth:`penalty` is sum of squared relative limit violations (position over the range
      q_max - q_min, velocity over qd_max, acceleration over qdd_max) on the constraint grid
      ``0, dt_c, .., T``, with its gradient; the limits are linear in x (method 'penalty').
    - :meth:`max_scale` is the largest factor s with s x within every limit on a grid;
      :meth:`floor_scale` the largest (by bisection) that also keeps the flange above the
      optional floor, which is nonlinear in x.
    """

    def __init__(self, robot, base: BaseParameters, limits: ExcitationLimits, harmonics: int, period: float,
                 *, dt: float = 0.1, constraint_dt: float = 0.05, criterion: str = "cond", h_q: float | None = None,
                 h_qd: float | None = None, h_qdd: float = 1.0, difference: str = "forward",
                 flange: FlangeHeight | None = None):
        if criterion not in ("cond", "logdet"):
            raise ValueError(f"criterion is {criterion!r}; expected 'cond' or 'logdet'")
        if difference not in ("forward", "central"):
            raise ValueError(f"difference is {difference!r}; expected 'forward' or 'central'")
        self.difference = difference
        # forward steps: truncation error O(h) relative, rounding O(eps / h): h ~ 1e-7..1e-6
        h_q = h_q if h_q is not None else (1e-6 if difference == "central" else 1e-7)
        h_qd = h_qd if h_qd is not None else (1e-2 if difference == "central" else 1e-6)
        self.robot, self.base, self.limits, self.criterion = robot, base, limits, criterion
        self.n, self.N, self.T = robot.n_joints, int(harmonics), float(period)
        self.h_q, self.h_qd, self.h_qdd = h_q, h_qd, h_qdd
        to = np.arange(0.0, self.T - 1e-9, dt)
        self.Oq, self.Od, self.Odd = trajectory_basis(to, self.N, self.T)
        tc = np.arange(0.0, self.T + 1e-12, constraint_dt)
        self.Cq, self.Cd, self.Cdd = trajectory_basis(tc, self.N, self.T)
        self.up = limits.q_max - limits.q_start
        self.lo = limits.q_start - limits.q_min
        self.rng_q = limits.q_max - limits.q_min
        #: floor constraint (limits.floor_height): flange heights from this FlangeHeight, and the
        #: weight (1/m^2) of its squared violation in :meth:`scaled_objective`
        self.flange = None
        self.floor_mu = 1e3
        if limits.floor_height is not None:
            self.flange = flange if flange is not None else FlangeHeight(robot, limits.flange_frame)
            z0 = float(self.flange.z(limits.q_start[None])[0])
            if not z0 > limits.floor_height:
                raise InputError(f"infeasible limit: floor_height {limits.floor_height} m is not below the "
                                 f"flange ({self.flange.frame}) at q_start, z = {z0:.4f} m", file=limits.source)
        # Coulomb columns in the base set and their joints (its regressor entry is sgn(qd_j) in row j)
        from ..model.parameters import INDEX, PARAMETERS_PER_JOINT

        bi = base.base_indices
        self._fc_std = bi[bi % PARAMETERS_PER_JOINT == INDEX["fc"]]  # standard indices of base fc
        self._fc_joint = self._fc_std // PARAMETERS_PER_JOINT
        self.evaluations = 0
        #: None: exact log cond; p > 0: the smooth bound of :meth:`objective` (criterion 'cond')
        self.smooth: float | None = None

    def X(self, x) -> np.ndarray:
        """(2N, n) coefficient matrix (column j = [a_j, b_j]) from the flat x."""
        return np.asarray(x, float).reshape(self.n, 2 * self.N).T

    def states(self, X):
        return self.limits.q_start + self.Oq @ X, self.Od @ X, self.Odd @ X

    def _W(self, q, qd, qdd):
        M = q.shape[0]
        return self.base.regressor(self.robot.regressor(q, qd, qdd)).reshape(M, self.n, -1)

    def value(self, x) -> float:
        q, qd, qdd = self.states(self.X(x))
        W = self._W(q, qd, qdd).reshape(q.shape[0] * self.n, -1)
        s = np.linalg.svd(W, compute_uv=False)
        if s[-1] <= 0:
            return float("inf")
        return float(np.log(s[0] / s[-1])) if self.criterion == "cond" else float(-2 * np.sum(np.log(s)))

    def objective(self, x):
        """(f, df/dx): f = log cond(W_b) or -log det(W_b^T W_b) (see class docstring)."""
        self.evaluations += 1
        n = self.n
        X = self.X(x)
        q, qd, qdd = self.states(X)
        M = q.shape[0]
        Y0 = self.robot.regressor(q, qd, qdd).reshape(M, n, -1)  # standard columns, reused below
        W = Y0[:, :, self.base.base_indices].reshape(M * n, -1)
        lam, V = np.linalg.eigh(W.T @ W)  # lam = sigma^2 ascending, V right singular vectors
        if lam[0] <= 0:
            return float("inf"), np.zeros_like(np.asarray(x, float))
        # d lam_i = 2 (W v_i)^T dW v_i  (= 2 sigma_i u_i^T dW v_i); G = df/dW
        if self.criterion == "cond" and self.smooth:
            # f = (1/2p) [log sum lam^p + log sum lam^-p] >= log cond (p = 1: tr(A) tr(A^-1))
            p, L = self.smooth, np.log(lam)
            a = np.exp(p * (L - L[-1]))
            b = np.exp(-p * (L - L[0]))
            f = float(0.5 * (L[-1] - L[0] + (np.log(a.sum()) + np.log(b.sum())) / p))
            G = (W @ (V * ((a / a.sum() - b / b.sum()) / lam))) @ V.T
        elif self.criterion == "cond":
            f = float(0.5 * np.log(lam[-1] / lam[0]))
            G = np.outer(W @ V[:, -1], V[:, -1]) / lam[-1] - np.outer(W @ V[:, 0], V[:, 0]) / lam[0]
        else:
            f = float(-np.sum(np.log(lam)))
            G = -2 * (W @ (V / lam)) @ V.T
        G3 = G.reshape(M, n, -1)
        E = np.eye(n)
        hq, hd, ha = self.h_q, self.h_qd, self.h_qdd
        central = self.difference == "central"
        # one batched regressor call over perturbed states, n blocks of M samples each:
        # central: q +- h e_j, qd +- h e_j, qdd + h e_j (5n); forward: q + h e_j, qd + h e_j, qdd + h e_j (3n)
        kq = 2 if central else 1
        Q = np.concatenate([q + hq * E[j] for j in range(n)] + ([q - hq * E[j] for j in range(n)] if central else [])
                           + [q] * ((kq + 1) * n))
        Qd = np.concatenate([qd] * (kq * n) + [qd + hd * E[j] for j in range(n)]
                            + ([qd - hd * E[j] for j in range(n)] if central else []) + [qd] * n)
        Qdd = np.concatenate([qdd] * (2 * kq * n) + [qdd + ha * E[j] for j in range(n)])
        # contract with G on the full standard columns (zero off the base set: no column copy)
        Gf = np.zeros((M, n, self.base.n_standard))
        Gf[:, :, self.base.base_indices] = G3
        Gc = Gf[:, :, self._fc_std].copy()
        Gf[:, :, self._fc_std] = 0.0  # sgn(qd) columns: handled analytically below
        Yp = self.robot.regressor(Q, Qd, Qdd).reshape(-1, M, n, Y0.shape[2])
        S = np.einsum("jkic,kic->jk", Yp, Gf)  # (blocks, M): <G, Y(perturbed state)> per sample
        S0 = np.einsum("kic,kic->k", Gf, Y0)
        if central:
            gq = ((S[:n] - S[n:2 * n]) / (2 * hq)).T
            gd = ((S[2 * n:3 * n] - S[3 * n:4 * n]) / (2 * hd)).T
        else:
            gq = ((S[:n] - S0[None]) / hq).T
            gd = ((S[n:2 * n] - S0[None]) / hd).T
        ga = ((S[2 * kq * n:] - S0[None]) / ha).T
        if self.robot.friction_sign == "smooth" and self._fc_std.size:
            # d tanh(qd_j / v_s,j) / d qd_j in row j with each joint's own v_s (0 a.e. for sgn)
            j = self._fc_joint
            vs = self.robot.friction_sign_velocities[j]
            on = vs > 0
            j, vs = j[on], vs[on]
            gd[:, j] += Gc[:, j, np.flatnonzero(on)] * (1 - np.tanh(qd[:, j] / vs) ** 2) / vs
        gX = self.Oq.T @ gq + self.Od.T @ gd + self.Odd.T @ ga  # (2N, n)
        return f, gX.T.reshape(-1)

    def _violations(self, X):
        lim = self.limits
        dq = self.Cq @ X
        vd = self.Cd @ X
        va = self.Cdd @ X
        return ((dq - self.up) / self.rng_q, (-dq - self.lo) / self.rng_q,
                (np.abs(vd) - lim.qd_max) / lim.qd_max, (np.abs(va) - lim.qdd_max) / lim.qdd_max, vd, va)

    def penalty(self, x):
        """(P, dP/dx), P = sum of squared relative violations on the constraint grid."""
        X = self.X(x)
        lim = self.limits
        a, b, c, d, vd, va = self._violations(X)
        a, b, c, d = (np.maximum(v, 0.0) for v in (a, b, c, d))
        P = float(np.sum(a * a) + np.sum(b * b) + np.sum(c * c) + np.sum(d * d))
        gX = (self.Cq.T @ (2 * (a - b) / self.rng_q) + self.Cd.T @ (2 * c * np.sign(vd) / lim.qd_max)
              + self.Cdd.T @ (2 * d * np.sign(va) / lim.qdd_max))
        Pf, gf = self.floor_penalty(X)  # floor: squared violation in m on the optimisation grid
        return P + Pf, (gX + gf).T.reshape(-1)

    def floor_scale(self, X, s_max: float, bq=None, iterations: int = 16) -> float:
        """Largest s in [0, s_max] found by bisection with the flange above the floor at
        s X on the position basis ``bq`` (default: the constraint grid); s_max itself when no
        floor is set or s_max already keeps it. q_start is above the floor, so s = 0 is feasible."""
        if self.flange is None:
            return s_max
        bq = self.Cq if bq is None else bq
        dq = bq @ X
        fl, q0 = self.limits.floor_height, self.limits.q_start

        def ok(sc):
            return bool(np.all(self.flange.z(q0 + sc * dq) >= fl))

        if ok(s_max):
            return s_max
        lo, hi = 0.0, s_max
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo

    def soft_ratio(self, X, p: float):
        """(R, dR/dX): R = ||r||_p >= max r over the relative limit use r >= 0 on the constraint
        grid (q - q_start over q_max - q_start or q_start - q_min, |qd| / qd_max, |qdd| / qdd_max).
        Since R >= max r, x / R meets every linear limit on that grid, and tends to touch one as p
        grows."""
        lim = self.limits
        dq, vd, va = self.Cq @ X, self.Cd @ X, self.Cdd @ X
        wq = np.where(dq > 0, 1.0 / self.up, -1.0 / self.lo)  # d r_q / d dq
        r = [dq * wq, np.abs(vd) / lim.qd_max, np.abs(va) / lim.qdd_max]
        m = max(float(v.max()) for v in r)
        if m <= 0:
            return 0.0, np.zeros_like(X)
        sp = sum(float(np.sum((v / m) ** p)) for v in r)
        R = m * sp ** (1.0 / p)
        d = [(v / R) ** (p - 1) for v in r]  # dR / dr
        gX = (self.Cq.T @ (d[0] * wq) + self.Cd.T @ (d[1] * np.sign(vd) / lim.qd_max)
              + self.Cdd.T @ (d[2] * np.sign(va) / lim.qdd_max))
        return R, gX

    def floor_penalty(self, X):
        """(P, dP/dX): sum of squared floor violations (m^2) on the optimisation grid (0 without a floor)."""
        if self.flange is None:
            return 0.0, np.zeros_like(X)
        lim = self.limits
        z, J = self.flange.z_and_gradient(lim.q_start + self.Oq @ X)
        v = np.maximum(lim.floor_height - z, 0.0)
        return float(np.sum(v * v)), -(self.Oq.T @ (2 * v[:, None] * J))

    def scaled_objective(self, x, p: float):
        """(F, dF/dx) with F(x) = f(x / R(x)), f the criterion of :meth:`objective` and R the soft
        maximum of the limit use (:meth:`soft_ratio`): every x maps to a trajectory that meets
        the linear limits on the constraint grid, so no penalty is needed (F is homogeneous of
        degree 0 in x)."""
        X = self.X(x)
        R, dR = self.soft_ratio(X, p)
        if R <= 0:
            return float("inf"), np.zeros_like(np.asarray(x, float))
        y = (X / R).T.reshape(-1)
        f, g = self.objective(y)
        gX = self.X(g)  # (2N, n)
        if self.flange is not None:  # the floor is nonlinear in x: a penalty on the scaled trajectory
            P, gP = self.floor_penalty(X / R)
            f, gX = f + self.floor_mu * P, gX + self.floor_mu * gP
        # d f(X / R) = g . (dX / R - X dR / R^2)
        gx = gX / R - (float(np.sum(gX * X)) / R ** 2) * dR
        return f, gx.T.reshape(-1)

    def max_scale(self, X, bases=None) -> float:
        """Largest s > 0 with s X within every limit on the grid of ``bases`` (default: the
        constraint grid)."""
        bq, bd, bdd = bases if bases is not None else (self.Cq, self.Cd, self.Cdd)
        lim = self.limits
        dq = bq @ X
        with np.errstate(divide="ignore"):
            sq = np.min(np.where(dq > 0, self.up / np.where(dq > 0, dq, 1),
                                 np.where(dq < 0, self.lo / np.where(dq < 0, -dq, 1), np.inf)))
            sd = np.min(lim.qd_max / np.max(np.abs(bd @ X), axis=0))
            sdd = np.min(lim.qdd_max / np.max(np.abs(bdd @ X), axis=0))
        return float(min(sq, sd, sdd))


#: search stages of method 'penalty': (smoothing p of the cond bound or None for exact, penalty mu,
#: L-BFGS iterations[, optimisation grid dt s])
PENALTY_STAGES = ((4.0, 1e2, 500), (16.0, 1e4, 500), (None, 1e5, 300))
#: search stages of method 'scaled' (the default): (smoothing p or None, exponent of the soft maximum
#: of the limit use, L-BFGS iterations[, optimisation grid dt s])
SCALED_STAGES = ((4.0, 16.0, 300), (16.0, 64.0, 400), (None, 256.0, 600))
STAGES = None  # method's own default


@contextlib.contextmanager
def _friction_sign(robot, kind: str, v):
    """Temporarily give the robot the friction sign (``kind``, ``v`` rad/s), then restore its
    own kind and per-joint velocities (a single v_s would lose a dead-band or per-joint sign)."""
    own = (robot.friction_sign, robot.friction_sign_velocities.copy())
    robot.set_friction_sign(kind, v)
    try:
        yield
    finally:
        robot.set_friction_sign(*own)


def _search_sign(robot, v_s):
    """The sign the search uses: tanh(qd / v) with v >= ``v_s`` on every joint (smooth
    gradients), or the robot's own sign when ``v_s`` is None."""
    if v_s is None:
        return robot.friction_sign, robot.friction_sign_velocities.copy()
    own = robot.friction_sign_velocities if robot.friction_sign == "smooth" else 0.0
    return "smooth", np.maximum(own, v_s)


def optimize_excitation(robot, limits: ExcitationLimits, harmonics: int, period: float, *,
                        criterion: str = "cond", time_limit: float = 60.0, seed: int = 0,
                        criterion_dt: float = 0.1, optimization_dt: float = 0.25,
                        constraint_dt: float = 0.05, base: BaseParameters | None = None, max_starts: int = 50,
                        initial: FourierTrajectory | None = None, progress=None,
                        stages=STAGES, search_sign_velocity: float | None = 0.02, target: float | None = None,
                        check_every: int = 20, method: str = "scaled") -> ExcitationResult:
    """Optimise the eq. 4 coefficients for cond(W_b) (``criterion='cond'``) or
    -log det(W_b^T W_b) (``'logdet'``) under ``limits``, within ``time_limit`` s of wall time.

    Method: from random starts (amplitudes ~ 1/k, scaled onto the limits; ``initial`` as the
    first start if given), L-BFGS-B with exact gradients (:class:`ExcitationProblem`) on the
    criterion on the ``optimization_dt`` grid (s), through ``stages`` of (p, e, iterations[, dt]):
    for 'cond', p > 0 minimises the smooth upper bound (1/2p) log(sum s^2p sum s^-2p) of
    log cond (p = None: log cond itself); dt (optional) runs that stage on its own grid.

    - ``method='scaled'`` (default; stages :data:`SCALED_STAGES`): minimises f(x / R(x)), R the
      soft maximum (exponent e) of the relative limit use on the ``constraint_dt`` grid, so
      each iterate meets the limits by construction (:meth:`ExcitationProblem.scaled_objective`).
    - ``method='penalty'`` (stages :data:`PENALTY_STAGES`): f(x) plus e times the squared
      relative limit violations (the method before issue 4's robustness work; kept to compare).

    During the search the Coulomb column sgn(qd) is smoothed as tanh(qd /
    ``search_sign_velocity``) (rad/s; None: as the robot has it), which removes the jumps of
    the criterion when a sample's velocity changes sign; the reported cond(W_b) uses the
    robot's own friction model on the ``criterion_dt`` grid (``observation_matrix``/``criteria``).
    Every ``check_every`` evaluations and after each stage, the iterate is scaled by the
    largest factor ('penalty': <= 1) that meets every limit on a 1 kHz grid (with a relative
    margin of 1e-6, so that it also holds between samples) and kept if it is the best so
    far: the result always meets every limit at 1 kHz (never clipped), and
    :attr:`ExcitationResult.history` records each improvement with its time.
    With ``limits.floor_height`` the flange stays above the floor (a penalty in the search,
    then the largest such scale, by bisection, checked at 1 kHz).

    ``target``: stop as soon as the best trajectory reaches it (cond(W_b) <= target for
    'cond', log det >= target for 'logdet'); ``result.target_reached`` tells. Without it the
    search uses the whole ``time_limit``, restarting from new random starts after a start's
    stages (``max_starts`` at most).

    ``progress(fraction, best_cond)`` is called at every check (best so far, criterion grid)."""
    with _single_thread_blas():
        return _optimize_excitation(robot, limits, harmonics, period, criterion, time_limit, seed, criterion_dt,
                                    optimization_dt, constraint_dt, base, max_starts, initial, progress,
                                    stages, search_sign_velocity, target, check_every, method)


def _optimize_excitation(robot, limits, harmonics, period, criterion, time_limit, seed, criterion_dt,
                         optimization_dt, constraint_dt, base, max_starts, initial, progress, stages,
                         search_sign_velocity, target, check_every, method):
    import scipy.optimize

    if criterion not in ("cond", "logdet"):
        raise ValueError(f"criterion is {criterion!r}; expected 'cond' or 'logdet'")
    if method not in ("scaled", "penalty"):
        raise ValueError(f"method is {method!r}; expected 'scaled' or 'penalty'")
    scaled = method == "scaled"
    if stages is None:
        stages = SCALED_STAGES if scaled else PENALTY_STAGES
    t0 = time.perf_counter()
    c0 = time.process_time()
    n = robot.n_joints
    limits.check(n)
    if base is None:
        base = compute_base_parameters(robot)
    N, T = int(harmonics), float(period)
    prob = ExcitationProblem(robot, base, limits, N, T, dt=optimization_dt or criterion_dt,
                             constraint_dt=constraint_dt, criterion=criterion)
    grids = {float(optimization_dt or criterion_dt): prob}  # a stage may run on its own grid (4th entry)
    cur = {"p": prob}
    n_eval = lambda: sum(g.evaluations for g in grids.values())  # noqa: E731
    tk = np.linspace(0.0, T, int(round(T * CHECK_RATE)) + 1)
    K = trajectory_basis(tk, N, T)
    rng = np.random.default_rng(seed)
    meta = {"criterion": criterion, "robot": robot.name, "criterion_dt": criterion_dt}
    best = {"key": np.inf, "traj": None, "c": None}
    first, history, stage_log = [], [], []
    own_sign = (robot.friction_sign, robot.friction_sign_velocities.copy())
    search_sign = _search_sign(robot, search_sign_velocity)
    # target as a key (smaller is better): cond, or -log det
    tkey = None if target is None else (float(target) if criterion == "cond" else -float(target))

    def consider(x):
        """Scale x into the limits at 1 kHz (floor: on the constraint grid, verified at 1 kHz at
        the end) and keep it if it is the best so far."""
        X = prob.X(x)
        s_lin = prob.max_scale(X, K) * (1 - 1e-6)  # 'scaled': x has no scale of its own, use the largest
        X = X * prob.floor_scale(X, s_lin if scaled else min(1.0, s_lin))
        tr = FourierTrajectory(a=X[:N].T, b=X[N:].T, period=T, q_start=limits.q_start, meta=dict(meta))
        with _friction_sign(robot, *own_sign):  # report with the robot's own sgn, not the search's
            c = criteria(observation_matrix(robot, base, tr, criterion_dt))
        key = c["cond"] if criterion == "cond" else -c["logdet"]
        if not first:
            first.append(c["cond"])
        if key < best["key"]:
            best.update(key=key, traj=tr, c=c)
            history.append({"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
                            "evaluations": n_eval(), "start": starts, "cond": c["cond"],
                            "logdet": c["logdet"]})
            if tkey is not None and key <= tkey:
                raise _Target

    state = {"mu": 1.0, "x": None, "calls": 0}
    deadline = t0 + time_limit - min(0.5, 0.02 * time_limit)  # reserve for the final 1 kHz scaling

    def report():
        if progress is not None and best["c"] is not None:
            progress(min(1.0, (time.perf_counter() - t0) / time_limit), best["c"]["cond"])

    def fun(x):
        if time.perf_counter() > deadline:
            raise _Budget
        if scaled:
            f, g = cur["p"].scaled_objective(x, state["mu"])
            P, gP = 0.0, 0.0
        else:
            f, g = cur["p"].objective(x)
            P, gP = cur["p"].penalty(x)
        state["x"] = x
        state["calls"] += 1
        if check_every and state["calls"] % check_every == 0:
            consider(x)  # keep the best iterate that meets every limit once scaled
            report()
        return f + state["mu"] * P, g + state["mu"] * gP

    k = np.arange(1, N + 1)
    amp = np.concatenate([1.0 / k, 1.0 / k])
    starts = 0
    reached = False
    try:
        while starts < max_starts and time.perf_counter() < deadline:
            if starts == 0 and initial is not None:
                x = np.asarray(initial.x, float).reshape(-1)
            else:
                x = (rng.standard_normal((n, 2 * N)) * amp).reshape(-1)
            X = prob.X(x)
            x = (X * prob.floor_scale(X, prob.max_scale(X, K))).T.reshape(-1)  # start on the limits
            starts += 1
            consider(x)
            for i_stage, stage in enumerate(stages):
                p, mu, iters = stage[:3]  # mu: penalty weight ('penalty') or soft-max exponent ('scaled')
                dt_s = float(stage[3]) if len(stage) > 3 and stage[3] else float(optimization_dt or criterion_dt)
                if dt_s not in grids:
                    grids[dt_s] = ExcitationProblem(robot, base, limits, N, T, dt=dt_s, constraint_dt=constraint_dt,
                                                    criterion=criterion, flange=prob.flange)
                cur["p"] = grids[dt_s]
                cur["p"].smooth = p if criterion == "cond" else None
                state["mu"], state["x"] = mu, None
                stop = False
                try:
                    with _friction_sign(robot, *search_sign):
                        r = scipy.optimize.minimize(fun, x, jac=True, method="L-BFGS-B",
                                                    options={"maxiter": int(iters), "maxcor": 20})
                    x = r.x
                    stage_log.append({"start": starts, "stage": i_stage, "nit": int(r.nit), "nfev": int(r.nfev),
                                      "message": str(r.message), "seconds": time.perf_counter() - t0})
                except _Budget:
                    stop = True
                    if state["x"] is not None:
                        x = state["x"]
                consider(x)
                report()
                if stop:
                    break
    except _Target:
        reached = True
    if best["traj"] is None:
        raise InputError(f"no trajectory evaluated within the time limit of {time_limit} s")
    traj, c = best["traj"], best["c"]
    if prob.flange is not None:  # the floor was kept on the constraint grid: make it hold at 1 kHz
        s = prob.floor_scale(traj.x.T, 1.0, K[0])
        if s < 1.0:
            X = traj.x.T * s
            traj = FourierTrajectory(a=X[:N].T, b=X[N:].T, period=T, q_start=limits.q_start, meta=dict(meta))
            c = criteria(observation_matrix(robot, base, traj, criterion_dt))
            history.append({"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
                            "evaluations": n_eval(), "start": starts, "cond": c["cond"], "logdet": c["logdet"],
                            "floor_rescaled": s})
            if tkey is not None:
                reached = (c["cond"] if criterion == "cond" else -c["logdet"]) <= tkey
    viol = traj.limit_violations(limits, flange=prob.flange)
    return ExcitationResult(trajectory=traj, cond=c["cond"], logdet=c["logdet"],
                            seconds=time.perf_counter() - t0, limits_ok=not viol, violations=viol,
                            starts=starts, evaluations=n_eval(), initial_cond=first[0], stages=stage_log,
                            target_reached=reached if target is not None else None, history=history)


# ---------------------------------------------------------------------------- sweep
def _sweep_task(robot_spec, limits_dict, N, T, criterion, time_limit, seed):
    from ..robots import load_robot

    robot = load_robot(robot_spec)
    lim = ExcitationLimits(**limits_dict)
    r = optimize_excitation(robot, lim, N, T, criterion=criterion, time_limit=time_limit, seed=seed)
    return {"harmonics": N, "period": T, **r.summary(), "trajectory": r.trajectory.to_dict()}


def sweep(robot_spec: str, limits: ExcitationLimits, periods=(20, 30, 40, 50), harmonics=(5, 8, 10, 12, 15),
          *, criterion: str = "cond", time_limit: float = 60.0, workers: int = 2, scheduler=None,
          seed: int = 0, progress=None) -> list[dict]:
    """Optimise every (T, N) pair (as the paper did) in parallel: local processes
    (``workers``) by default, or a Dask cluster when ``scheduler`` is an address (or a
    ``distributed.Client``). ``robot_spec`` is a bundled name or a URDF/MJCF path (each worker
    loads it). ``progress(done, total)`` after each pair. Returns one summary per pair (with
    the trajectory as a dict), sorted by (T, N)."""
    pairs = [(int(N), float(T)) for T in periods for N in harmonics]
    args = [(str(robot_spec), limits.to_dict(), N, T, criterion, time_limit, seed) for N, T in pairs]
    out = []
    if scheduler is not None:
        from ..errors import require

        distributed = require("distributed", "the Dask sweep (--scheduler)", "distributed")
        client = scheduler if isinstance(scheduler, distributed.Client) else distributed.Client(scheduler)
        try:
            futs = [client.submit(_sweep_task, *a, pure=False) for a in args]
            for k, fut in enumerate(distributed.as_completed(futs), 1):
                out.append(fut.result())
                if progress:
                    progress(k, len(futs))
        finally:
            if client is not scheduler:
                client.close()
    else:
        import concurrent.futures as cf

        with cf.ProcessPoolExecutor(max_workers=workers) as ex:
            futs = [ex.submit(_sweep_task, *a) for a in args]
            for k, fut in enumerate(cf.as_completed(futs), 1):
                out.append(fut.result())
                if progress:
                    progress(k, len(futs))
    return sorted(out, key=lambda d: (d["period"], d["harmonics"]))
