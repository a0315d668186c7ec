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
(``optimization_dt``, 0.25 s, during the search; the reported value uses ``criterion_dt``,
0.1 s). The limits are enforced by scaling: the candidate
(a, b) is multiplied by the largest factor <= 1 that satisfies every position, velocity
and acceleration limit on the constraint grid (``constraint_dt``); the result is checked
on a 1 kHz grid and scaled again if needed, so it meets every limit at 1 kHz. The search
is L-BFGS-B with finite-difference gradients (the regressor is evaluated in batch by the
C++ core) from several random starts within a time budget.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .base_parameters import BaseParameters, compute_base_parameters, write_text_atomic

CHECK_RATE = 1000.0  # Hz, the grid on which limits are verified


# ---------------------------------------------------------------------------- limits
@dataclass
class ExcitationLimits:
    """Joint limits for trajectory design: q_min, q_max (rad), qd_max (rad/s), qdd_max
    (rad/s^2) and the start (and end) pose q_start (rad), each (n,)."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    q_start: np.ndarray
    source: str | None = None

    KEYS = ("q_min", "q_max", "qd_max", "qdd_max", "q_start")

    def __post_init__(self):
        for k in self.KEYS:
            setattr(self, k, np.asarray(getattr(self, k), float).reshape(-1))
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
        missing = [k for k in cls.KEYS if k not in d]
        if missing:
            raise InputError(f"missing keys {', '.join(missing)}; expected {', '.join(cls.KEYS)}", file=p)
        return cls(**{k: d[k] for k in cls.KEYS}, source=str(p))

    def to_dict(self) -> dict:
        return {k: getattr(self, k).tolist() for k in self.KEYS}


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

    def limit_violations(self, limits: ExcitationLimits, rate: float = CHECK_RATE, tol: float = 1e-9) -> list[str]:
        """Human-readable list of the limits exceeded on a ``rate`` Hz grid (empty when ok)."""
        _, q, qd, qdd = self.sample(rate)
        out = []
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
            write_text_atomic(path, text, overwrite)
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

    def summary(self) -> dict:
        return {"cond": self.cond, "logdet": self.logdet, "seconds": self.seconds,
                "limits_ok": self.limits_ok}


class _Budget(Exception):
    pass


def optimize_excitation(robot, limits: ExcitationLimits, harmonics: int, period: float, *,
                        criterion: str = "cond", time_limit: float = 60.0, seed: int = 0,
                        criterion_dt: float = 0.1, optimization_dt: float = 0.25, constraint_dt: float = 0.01,
                        base: BaseParameters | None = None, max_starts: int = 50,
                        initial: FourierTrajectory | None = None, progress=None) -> ExcitationResult:
    """Optimise the eq. 4 coefficients for cond(W_b) (``criterion='cond'``) or
    -log det(W_b^T W_b) (``'logdet'``) under ``limits``, within ``time_limit`` s of wall time.

    ``progress(fraction, best)`` is called after each start. The returned trajectory meets
    every limit on a 1 kHz grid (it is scaled down if the constraint grid missed a peak)."""
    import scipy.optimize

    if criterion not in ("cond", "logdet"):
        raise ValueError(f"criterion is {criterion!r}; expected 'cond' or 'logdet'")
    t0 = time.perf_counter()
    n = robot.n_joints
    limits.check(n)
    if base is None:
        base = compute_base_parameters(robot)
    N, T = int(harmonics), float(period)
    tc = np.arange(0.0, T + 1e-12, constraint_dt)
    Cq, Cd, Cdd = trajectory_basis(tc, N, T)
    to = np.arange(0.0, T - 1e-9, optimization_dt)
    Oq, Od, Odd = trajectory_basis(to, N, T)
    up = limits.q_max - limits.q_start
    lo = limits.q_start - limits.q_min
    rng = np.random.default_rng(seed)
    nev = [0]
    best = {"f": np.inf, "X": None}

    def max_scale(X, bq, bd, bdd):
        dq = bq @ X
        with np.errstate(divide="ignore"):
            sq = np.min(np.where(dq > 0, up / np.where(dq > 0, dq, 1), np.where(dq < 0, lo / np.where(dq < 0, -dq, 1), np.inf)))
            sd = np.min(limits.qd_max / np.max(np.abs(bd @ X), axis=0))
            sdd = np.min(limits.qdd_max / np.max(np.abs(bdd @ X), axis=0))
        return min(sq, sd, sdd)

    def value(X):
        q = limits.q_start + Oq @ X
        Wb = base.regressor(robot.regressor(q, Od @ X, Odd @ X))
        lam = np.linalg.eigvalsh(Wb.T @ Wb)  # squared singular values (58 x 58: fast)
        lam = np.maximum(lam, 1e-300)
        if criterion == "cond":
            return float(0.5 * np.log(lam[-1] / lam[0]))
        return float(-np.sum(np.log(lam)))

    def feasible(x):
        X = x.reshape(n, 2 * N).T
        s = max_scale(X, Cq, Cd, Cdd)
        return X * min(1.0, 0.999 * s)

    def f(x):
        if time.perf_counter() - t0 > time_limit:
            raise _Budget
        nev[0] += 1
        X = feasible(x)
        v = value(X)
        if v < best["f"]:
            best["f"], best["X"] = v, X.copy()
        return v

    k = np.arange(1, N + 1)
    starts = 0
    while starts < max_starts and time.perf_counter() - t0 < time_limit:
        if starts == 0 and initial is not None:
            x0 = initial.x.reshape(-1)
        else:
            amp = np.concatenate([1.0 / k, 1.0 / k])
            x0 = (rng.standard_normal((n, 2 * N)) * amp).reshape(-1)
            x0 = feasible(x0).T.reshape(-1)
        starts += 1
        try:
            scipy.optimize.minimize(f, x0, method="L-BFGS-B",
                                    options={"maxiter": 10_000, "eps": 1e-7, "maxfun": 10**7})
        except _Budget:
            break
        if progress is not None:
            progress(min(1.0, (time.perf_counter() - t0) / time_limit), best["f"])
    if best["X"] is None:
        raise InputError(f"no trajectory evaluated within the time limit of {time_limit} s")
    X = best["X"]
    # verify on 1 kHz and scale down if the constraint grid missed a peak
    tk = np.linspace(0.0, T, int(round(T * CHECK_RATE)) + 1)
    Kq, Kd, Kdd = trajectory_basis(tk, N, T)
    s = max_scale(X, Kq, Kd, Kdd)
    if s < 1.0:
        X = X * s * (1 - 1e-9)
    traj = FourierTrajectory(a=X[:N].T, b=X[N:].T, period=T, q_start=limits.q_start,
                             meta={"criterion": criterion, "robot": robot.name, "criterion_dt": criterion_dt})
    Wb = observation_matrix(robot, base, traj, criterion_dt)
    c = criteria(Wb)
    viol = traj.limit_violations(limits)
    return ExcitationResult(trajectory=traj, cond=c["cond"], logdet=c["logdet"],
                            seconds=time.perf_counter() - t0, limits_ok=not viol, violations=viol,
                            starts=starts, evaluations=nev[0])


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
