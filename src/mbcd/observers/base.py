"""Common Python face of the C++ disturbance observers (paper section 2.2, 3.1).

Every observer estimates the lumped disturbance tau_d of eq. 13 (N*m) from q (rad),
qd (rad/s) and tau (N*m). The per-sample work is done in C++ (``mbcd._core``); this
module only validates input and converts arrays. An observer takes a
:class:`mbcd.model.Robot` (or any object with a ``.robot()`` method returning one, such
as an identified model): the robot's C++ model is shared, not copied, so the observer
sees the robot's current parameters.
"""
from __future__ import annotations

import numpy as np

from .. import _core
from .._checks import first_non_finite, first_non_increasing
from ..errors import InputError

#: Status codes of the last step (``observer.status``): see cpp/include/mbcd/observers/observer.hpp.
StepStatus = _core.StepStatus
CoriolisMethod = _core.CoriolisMethod


def as_robot(robot_or_model):
    """A :class:`Robot` from a Robot or an identified model with ``.robot()``."""
    if hasattr(robot_or_model, "core") and hasattr(robot_or_model, "n_joints"):
        return robot_or_model
    if hasattr(robot_or_model, "robot") and callable(robot_or_model.robot):
        return robot_or_model.robot()
    raise TypeError(
        f"expected a mbcd.model.Robot or an identified model with .robot(); got {type(robot_or_model).__name__}")


def coriolis_method(name: str) -> "_core.CoriolisMethod":
    """'analytic' (O(n) kinetic-energy gradient) or 'finite_difference' (paper eq. 37)."""
    if name == "analytic":
        return _core.CoriolisMethod.analytic
    if name in ("finite_difference", "eq37"):
        return _core.CoriolisMethod.finite_difference
    raise ValueError(f"coriolis is '{name}'; expected 'analytic' or 'finite_difference'")


def per_joint(value, n: int, name: str, unit: str) -> np.ndarray:
    """Broadcast a scalar or check an (n,) vector of a per-joint setting."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}; expected a scalar or ({n},) in {unit}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} = {a}: every entry must be finite ({unit})")
    return a


def _rows_of(log_or_q, qd, tau, t):
    """(q, qd, tau, t, file, first_row) from a Log or from arrays."""
    if qd is None and tau is None and t is None:
        log = log_or_q
        for attr in ("q", "qd", "tau", "t"):
            if getattr(log, attr, None) is None:
                raise InputError(f"the log has no '{attr}' data; the observer needs t, q, qd and tau",
                                 file=(getattr(log, "meta", {}) or {}).get("source"))
        meta = getattr(log, "meta", {}) or {}
        first = getattr(log, "first_row", 1)
        return log.q, log.qd, log.tau, log.t, meta.get("source"), first
    if qd is None or tau is None or t is None:
        raise TypeError("run() takes a Log, or the four arrays q, qd, tau, t")
    return log_or_q, qd, tau, t, None, 1


def check_inputs(q, qd, tau, t, n: int, *, file=None, first_row: int = 1):
    """Validated c-contiguous float arrays. Raises InputError naming the first bad row/column.

    Rows in messages are 1-based (``first_row`` is the row of sample 0, e.g. a Log's
    file row). Checks: shapes (N, n) and (N,), all values finite, t strictly increasing.
    """
    arrays = {}
    for name, a in (("q", q), ("qd", qd), ("tau", tau)):
        a = np.ascontiguousarray(a, dtype=float)
        if a.ndim != 2 or a.shape[1] != n:
            raise InputError(f"{name} has shape {a.shape}; expected (N, {n}), one column per joint", file=file,
                             column=name)
        arrays[name] = a
    t = np.ascontiguousarray(t, dtype=float)
    N = arrays["q"].shape[0]
    if t.shape != (N,):
        raise InputError(f"t has shape {t.shape}; expected ({N},), one time per sample", file=file, column="t")
    for name in ("qd", "tau"):
        if arrays[name].shape[0] != N:
            raise InputError(f"{name} has {arrays[name].shape[0]} rows; q has {N}", file=file, column=name)
    bad = first_non_finite([("t", t), ("q", arrays["q"]), ("qd", arrays["qd"]), ("tau", arrays["tau"])])
    if bad is not None:
        k, name, j, value = bad
        col = "t" if name == "t" else f"{name}{j + 1}"
        raise InputError(f"value {value} is not finite; expected a number", file=file,
                         row=int(first_row + k), column=col)
    k = first_non_increasing(t)
    if k is not None:
        raise InputError(f"time {t[k]!r} s is not after the previous sample's {t[k - 1]!r} s; expected strictly "
                         "increasing time (dt > 0)", file=file, row=int(first_row + k), column="t")
    return arrays["q"], arrays["qd"], arrays["tau"], t


class DisturbanceObserver:
    """Python face shared by every observer: ``step``, ``run``, ``reset``, ``status``.

    Subclasses build ``self._core`` (a ``mbcd._core.Observer``) in ``__init__``.
    """

    kind = "observer"

    def __init__(self, robot):
        self.robot = as_robot(robot)
        self.n = self.robot.n_joints
        self._core = None

    def step(self, q, qd, tau, dt: float) -> np.ndarray:
        """One sample (q rad, qd rad/s, tau N*m, dt s since the previous call) -> tau_d (n,) N*m.

        The first valid call initialises the observer and returns 0 (section 3.1). A sample
        with NaN/inf, or dt <= 0, leaves the state unchanged and returns the last estimate;
        :attr:`status` says which (hold-last-value policy, never an exception).
        """
        return self._core.step(np.asarray(q, float), np.asarray(qd, float), np.asarray(tau, float), float(dt))

    def run(self, log_or_q, qd=None, tau=None, t=None) -> np.ndarray:
        """Reset, then estimate tau_d over a whole run in C++: ``run(log)`` or ``run(q, qd, tau, t)``.

        q, qd, tau are (N, n) arrays (rad, rad/s, N*m), t is (N,) in s; dt is taken from t.
        Returns tau_d as (N, n) in N*m (row 0 is 0: initialisation). Raises
        :class:`mbcd.errors.InputError` naming the row and column of the first NaN/inf or
        of a time that does not increase.
        """
        q, qd, tau, t, file, first = _rows_of(log_or_q, qd, tau, t)
        q, qd, tau, t = check_inputs(q, qd, tau, t, self.n, file=file, first_row=first)
        out, status = self._core.run(q, qd, tau, t)
        self.last_run_status = status
        return out

    def reset(self) -> None:
        """Forget the state; the next valid sample initialises again."""
        self._core.reset()

    @property
    def time_constant(self):
        """(n,) s: the time constant of each joint's estimate as its tuning prescribes (the
        estimate follows a step of true disturbance as a first-order-like lag), or None when
        the tuning does not set one (e.g. the pure super-twisting observer of eq. 29)."""
        return None

    @property
    def settling_time(self):
        """5 time constants of the slowest joint, s (the start-up transient a threshold fit
        must not see, section 3.4), or None when the tuning sets no time constant."""
        tc = self.time_constant
        return None if tc is None else 5.0 * float(np.max(tc))

    @property
    def status(self) -> "_core.StepStatus":
        return self._core.status

    @property
    def estimate(self) -> np.ndarray:
        """Last tau_d, N*m."""
        return self._core.estimate

    @property
    def core(self):
        """The C++ observer (mbcd._core)."""
        return self._core

    def __repr__(self) -> str:
        return f"{type(self).__name__}(robot={self.robot.name!r}, n={self.n})"


def residual_summary(tau_d) -> dict:
    """Per-joint ``max`` (max |tau_d|) and ``rms`` of a disturbance estimate (N, n) in N*m:
    on a collision-free run the residual is the model error (section 3.4)."""
    a = np.asarray(tau_d, float)
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"tau_d has shape {a.shape}; expected (N, n) with N >= 1")
    return {"max": np.max(np.abs(a), axis=0), "rms": np.sqrt(np.mean(a * a, axis=0))}


def write_estimate_csv(path, t, tau_d, *, overwrite: bool = False):
    """Write ``t`` (s) and ``tau_d1..n`` (N*m) as a CSV with a header row, atomically
    (refuses to replace an existing file unless ``overwrite``). Returns the path."""
    from ..io.atomic import atomic_write

    t = np.asarray(t, float)
    a = np.asarray(tau_d, float)
    if a.ndim != 2 or t.shape != (a.shape[0],):
        raise ValueError(f"t {t.shape} and tau_d {a.shape} do not match; expected (N,) and (N, n)")
    header = ",".join(["t"] + [f"tau_d{j + 1}" for j in range(a.shape[1])])
    with atomic_write(path, overwrite=overwrite, newline="") as f:
        np.savetxt(f, np.column_stack([t, a]), delimiter=",", header=header, comments="", fmt="%.17g")
    return path
