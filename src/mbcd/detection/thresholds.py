"""Collision thresholds on the disturbance estimate tau_d (paper sections 2.3 and 3.4).

:class:`StaticThresholds`
    Per-joint bounds fitted from collision-free runs of one observer with one tuning
    (section 3.4: "choose bounds that exceed maximum and minimum values of tau_d,i by
    5-10 %"). **Margin rule** (one definition, documented here): with ``lo_i = min tau_d,i``
    and ``hi_i = max tau_d,i`` over all samples of all runs, centre ``c_i = (hi_i + lo_i)/2``
    and half-range ``h_i = (hi_i - lo_i)/2``::

        lower_i = c_i - (1 + margin) h_i = lo_i - margin * h_i
        upper_i = c_i + (1 + margin) h_i = hi_i + margin * h_i

    i.e. the observed band widened on each side by ``margin`` times its half-width. For an
    estimate centred on zero this is the paper's rule (bounds = +/-(1 + margin) max|tau_d|);
    unlike "margin times the bound" it never collapses when the band does not straddle 0.
    One run gives task-specific bounds; several runs covering the workspace give global
    bounds (same procedure).

:class:`TimeVaryingThresholds`
    Bounds in the spirit of Sotoudehnejad et al. (2012) (section 2.3)::

        upper_i(t) = u0_i + a_i |qd_i| + c_i |qdd_i| + d_i exp(-|qd_i| / v0)
        lower_i(t) = l0_i - (a'_i |qd_i| + c'_i |qdd_i| + d'_i exp(-|qd_i| / v0))

    (qd rad/s, qdd rad/s^2, coefficients >= 0) fitted per joint and side by linear
    programming on collision-free data: minimise the mean upper bound subject to
    ``upper_i(t_k) >= tau_d,i(t_k)`` at every sample (and symmetrically for the lower bound),
    then widened by the same ``margin * h_i`` as the static bounds.

**Bounds for a target false-alarm rate** (``false_alarm_rate=R`` alarms per hour of the
fitting data, in :meth:`StaticThresholds.fit` and :meth:`TimeVaryingThresholds.fit_friction_aware`):
the largest sample seen grows with the length of the recording, so instead each joint's
upper and lower bound is set from a peaks-over-threshold fit of the tail of tau_d,i (resp.
-tau_d,i), declustered so that one excursion counts once, with R split equally over the 2n
channels (:mod:`mbcd.detection.tail`, which states the assumptions: stationarity over the
fitting runs, independent clusters). The margin is then not used (stored as 0); ``fit_info``
records the method, the rate asked, the predicted total rate with its interval, the
per-channel tail parameters and any warning (e.g. data too short for R). With
``false_alarm_rate=None`` (default) the margin rule above applies.

Both are saved to JSON together with the observer (kind and tuning), the model identity
(robot name and a hash of the identified parameters) and an optional pre-filter of the
estimate (band-pass channel, :mod:`mbcd.detection.bandpass`), so detection always runs the
observer that set the bounds; :meth:`check_compatible` refuses anything else.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Sequence

import numpy as np

from .. import _json
from .._checks import first_non_finite
from ..errors import FitError, InputError

KIND = "mbcd.thresholds"
VERSION = 1
DEFAULT_MARGIN = 0.10
DEFAULT_REVERSAL_VELOCITY = 0.05  # v0, rad/s


def parameters_hash(parameters) -> str:
    """Identity of a parameter vector (e.g. the identified eq. 3 vector, 14n): the first 16
    hex digits of the SHA-256 of its values written as JSON with repr precision."""
    p = np.asarray(getattr(parameters, "vector", parameters), float).reshape(-1)
    text = json.dumps([float(x) for x in p])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def model_identity(robot_name: str, parameters) -> dict:
    """``{"robot": name, "parameters_hash": ...}`` stored with the thresholds."""
    return {"robot": str(robot_name), "parameters_hash": parameters_hash(parameters)}


def _canonical(obj):
    """Tuning values made JSON-comparable (arrays -> lists, numpy scalars -> Python)."""
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items())}
    if isinstance(obj, np.ndarray):
        return _canonical(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


def observer_identity(kind: str, tuning: dict | None = None) -> dict:
    """``{"kind": ..., "tuning": {...}}`` with JSON-comparable tuning values."""
    return {"kind": str(kind), "tuning": _canonical(dict(tuning or {}))}


@dataclass
class Run:
    """One collision-free run for fitting: tau_d (N, n) N*m, t (N,) s, optional qd (N, n)
    rad/s and qdd (N, n) rad/s^2 (time-varying bounds), and where it came from."""

    tau_d: np.ndarray
    t: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    source: str | None = None
    first_row: int = 1

    def __post_init__(self):
        self.tau_d = np.atleast_2d(np.asarray(self.tau_d, float))
        self.t = np.asarray(self.t, float).reshape(-1)
        if self.t.size != self.tau_d.shape[0]:
            raise InputError(f"tau_d has {self.tau_d.shape[0]} rows but t has {self.t.size} samples; "
                             "expected one time per row", file=self.source)
        for name in ("qd", "qdd"):
            v = getattr(self, name)
            if v is not None:
                v = np.atleast_2d(np.asarray(v, float))
                if v.shape != self.tau_d.shape:
                    raise InputError(f"{name} is {v.shape}; expected {self.tau_d.shape} like tau_d",
                                     file=self.source)
                setattr(self, name, v)
        _check_finite(self.tau_d, "tau_d", self.source, self.first_row)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size > 1 else 0.0


def _check_finite(a: np.ndarray, name: str, source, first_row: int) -> None:
    bad = first_non_finite([(name, a)])
    if bad is not None:
        r, _, c, value = bad
        raise InputError(f"{name} is {value!r}; expected a finite disturbance estimate (N*m)",
                         file=source, row=int(first_row + r), column=f"{name}{c + 1}")


def _as_runs(runs, t=None) -> list[Run]:
    """Accept Run objects, (tau_d, t) pairs, dicts, or a single array with t."""
    if isinstance(runs, np.ndarray):
        if t is None:
            raise InputError("a tau_d array needs its time vector t (s)")
        return [Run(runs, t)]
    if isinstance(runs, Run):
        return [runs]
    out = []
    for r in runs:
        if isinstance(r, Run):
            out.append(r)
        elif isinstance(r, dict):
            out.append(Run(**r))
        else:
            out.append(Run(*r))
    if not out:
        raise InputError("no runs given; expected at least one collision-free run")
    return out


def _check_runs(runs: list[Run], settling_time: float | None, margin: float, n: int | None = None) -> int:
    """Checks every fit shares: the margin, and runs of one joint count, >= 2 samples, longer
    than the observer's settling time (s). Returns the joint count."""
    if not (margin >= 0 and math.isfinite(margin)):
        raise InputError(f"margin {margin!r} is not a finite number >= 0; expected e.g. 0.1 for 10 %")
    n = n or runs[0].tau_d.shape[1]
    for r in runs:
        if r.tau_d.shape[1] != n:
            raise InputError(f"tau_d has {r.tau_d.shape[1]} joints; expected {n} like the first run", file=r.source)
        if r.tau_d.shape[0] < 2:
            raise InputError(f"run has {r.tau_d.shape[0]} sample(s); expected at least 2", file=r.source)
        if settling_time is not None and r.duration < settling_time:
            raise InputError(
                f"run lasts {r.duration:.4g} s, shorter than the observer's settling time {settling_time:.4g} s "
                "(5 time constants); its estimate has not converged, so bounds fitted on it would be "
                "meaningless. Expected a longer collision-free run (or more rows)", file=r.source)
    return n


def _range_bounds(lo: np.ndarray, hi: np.ndarray, margin: float):
    h = 0.5 * (hi - lo)
    return lo - margin * h, hi + margin * h, h


def _sample_period(runs: list[Run]) -> float:
    """Median sample period over all runs, s."""
    d = np.concatenate([np.diff(r.t) for r in runs])
    d = d[np.isfinite(d) & (d > 0)]
    if d.size == 0:
        raise InputError("time does not increase in any run; expected t (s) increasing to set a rate per hour")
    return float(np.median(d))


def _tail_band(runs: list[Run], rate, settling_time, masks=None, run_length_s=None, warn: bool = True):
    """Per-joint (lower, upper) N*m for a total false-alarm rate ``rate`` per hour over the
    2n channels (:func:`mbcd.detection.tail.tail_bounds`) and its JSON summary."""
    from .tail import tail_bounds

    n = runs[0].tau_d.shape[1]
    tb = tail_bounds([r.tau_d for r in runs], rate, dt=_sample_period(runs), sides="both", masks=masks,
                     run_length_s=run_length_s, min_run_length_s=settling_time,
                     names=[f"joint {j + 1}" for j in range(n)], warn=warn)
    return tb.lower, tb.upper, tb.to_dict()


def _degenerate(lo, hi, runs):
    flat = np.flatnonzero(~(hi > lo))
    if flat.size:
        j = int(flat[0])
        raise FitError(f"tau_d of joint {j + 1} is constant ({lo[j]!r} N*m) over all fitting runs; a band of zero "
                       "width cannot be widened by a relative margin. Expected runs in which the estimate varies "
                       "(motion, noise)")


@dataclass(kw_only=True)
class _Base:
    """What every thresholds class shares: the margin (module docstring) and the event's
    ``min_duration`` (samples), the identities of the model and observer that set the bounds,
    an optional pre-filter of tau_d (``filter``), what the fit recorded (``fit_info``), the file
    it was read from (``source``); and the JSON, identity and compatibility logic."""

    margin: float = DEFAULT_MARGIN
    min_duration: int = 1
    model: dict | None = None
    observer: dict | None = None
    filter: dict | None = None
    fit_info: dict = field(default_factory=dict)
    source: str | None = None
    type: ClassVar[str] = "base"

    def _header(self) -> dict:
        return {
            "kind": KIND, "version": VERSION, "type": self.type,
            "model": dict(self.model) if self.model else None,
            "observer": dict(self.observer) if self.observer else None,
            "filter": dict(self.filter) if self.filter else None,
            "n_joints": int(self.n_joints),
            "margin": float(self.margin),
            "min_duration": int(self.min_duration),
            "fit": self.fit_info,
        }

    def to_json(self, path=None, overwrite: bool = False) -> str:
        """JSON text; with ``path`` also written atomically (refuses to overwrite unless asked)."""
        return _json.save(self.to_dict(), path, overwrite, indent=2, allow_nan=False)

    @classmethod
    def from_json(cls, text_or_path):
        """Load from JSON text or a path; the right class for the stored ``type``."""
        d, file = _json.load(text_or_path, what="a thresholds file written by mbcd",
                             missing="thresholds file not found; expected a thresholds JSON file")
        return load_thresholds_dict(d, file=None if file is None else str(file))

    def check_compatible(self, *, robot: str | None = None, parameters_hash: str | None = None,
                         observer_kind: str | None = None, tuning: dict | None = None,
                         n_joints: int | None = None, file=None, parameters_detail: str | None = None) -> None:
        """Refuse to detect with thresholds set for another robot, model or observer.

        ``parameters_hash``: of the arm's parameters (``IdentifiedModel.arm_parameters_hash()``,
        without a payload: a model that differs only by its payload is the same arm);
        ``parameters_detail``: what differs, for the message. Raises :class:`InputError`
        naming what differs (and the file)."""
        file = file or self.source
        m = self.model or {}
        o = self.observer or {}
        if n_joints is not None and n_joints != self.n_joints:
            raise InputError(f"thresholds are for {self.n_joints} joints; the data has {n_joints}", file=file)
        if robot is not None and m.get("robot") is not None and robot != m.get("robot"):
            raise InputError(f"thresholds were fitted for robot '{m.get('robot')}', not '{robot}'; expected "
                             "thresholds fitted on this robot (run `mbcd thresholds` for it)", file=file)
        if parameters_hash is not None and m.get("parameters_hash") not in (None, parameters_hash):
            raise InputError(f"thresholds were fitted with arm parameters {m.get('parameters_hash')}, not "
                             f"{parameters_hash} (a different identified model of '{m.get('robot')}'"
                             f"{': ' + parameters_detail if parameters_detail else ''}); expected the model that "
                             "set the bounds (it may differ by its payload only)", file=file)
        if observer_kind is not None and o.get("kind") is not None and observer_kind != o.get("kind"):
            raise InputError(f"thresholds were fitted on the '{o.get('kind')}' observer, not '{observer_kind}'; "
                             "bounds depend on the observer (section 3.4), expected the same observer", file=file)
        if tuning is not None and o.get("tuning") is not None:
            want = _canonical(dict(tuning))
            if want != o.get("tuning"):
                raise InputError(f"thresholds were fitted with {o.get('kind')} tuning {o.get('tuning')}, not {want}; "
                                 "bounds depend on the convergence rate (section 3.4), expected the same tuning",
                                 file=file)

    def prefilter(self, tau_d: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Apply the stored pre-filter (band-/low-pass channel) to tau_d, or return it unchanged."""
        if not self.filter:
            return np.asarray(tau_d, float)
        from .bandpass import apply_filter

        return apply_filter(tau_d, t, self.filter)


@dataclass
class StaticThresholds(_Base):
    """Constant per-joint bounds, N*m (section 3.4). See the module docstring for the margin."""

    lower: np.ndarray
    upper: np.ndarray
    type: ClassVar[str] = "static"

    def __post_init__(self):
        self.lower = np.asarray(self.lower, float).reshape(-1)
        self.upper = np.asarray(self.upper, float).reshape(-1)
        if self.lower.shape != self.upper.shape:
            raise InputError(f"lower has {self.lower.size} entries and upper {self.upper.size}; expected one per joint",
                             file=self.source)
        bad = np.flatnonzero(~(self.lower < self.upper))
        if bad.size:
            j = int(bad[0])
            raise InputError(f"lower bound {self.lower[j]!r} N*m of joint {j + 1} is not below the upper bound "
                             f"{self.upper[j]!r} N*m", file=self.source)

    @property
    def n_joints(self) -> int:
        return int(self.upper.size)

    @classmethod
    def fit(cls, runs, t=None, *, margin: float = DEFAULT_MARGIN, settling_time: float | None = None,
            min_duration: int = 1, model: dict | None = None, observer: dict | None = None,
            filter: dict | None = None, false_alarm_rate: float | None = None,
            run_length_s: float | None = None) -> "StaticThresholds":
        """Fit from collision-free runs.

        ``runs``: a tau_d array (N, n) N*m with ``t`` (N,) s, or a list of :class:`Run` /
        ``(tau_d, t)`` pairs (several runs: global bounds). ``margin``: relative widening
        (module docstring; default 0.10, section 3.4 uses 5-10 %). ``settling_time`` (s):
        runs shorter than this are refused (the observer has not converged; pass 5 time
        constants of the observer). ``model`` / ``observer``: identities stored with the
        bounds (:func:`model_identity`, :func:`observer_identity`). ``filter``: the pre-filter
        already applied to these tau_d (stored so detection applies it too).

        ``false_alarm_rate`` R (alarms per hour of the runs' samples): bounds from the tail of
        tau_d instead of the margin rule (module docstring, :mod:`mbcd.detection.tail`); the
        declustering run length is ``run_length_s`` (s; default from the autocorrelation of
        tau_d, at least ``settling_time``). Warnings (e.g. runs too short for R) are issued as
        :class:`mbcd.detection.tail.TailWarning` and stored in ``fit_info["warnings"]``.
        """
        rs = _as_runs(runs, t)
        n = _check_runs(rs, settling_time, margin)
        lo = np.min([r.tau_d.min(axis=0) for r in rs], axis=0)
        hi = np.max([r.tau_d.max(axis=0) for r in rs], axis=0)
        _degenerate(lo, hi, rs)
        info = {"runs": [{"source": r.source, "samples": int(r.t.size), "duration": r.duration} for r in rs],
                "observed_min": lo.tolist(), "observed_max": hi.tolist(),
                "settling_time": settling_time}
        if false_alarm_rate is None:
            lower, upper, _ = _range_bounds(lo, hi, margin)
            info["method"] = "margin"
        else:
            lower, upper, tail = _tail_band(rs, false_alarm_rate, settling_time, run_length_s=run_length_s)
            info.update(tail)
            margin = 0.0
        return cls(lower, upper, margin=float(margin), min_duration=int(min_duration), model=model,
                   observer=observer, filter=filter, fit_info=info)

    def to_dict(self) -> dict:
        d = self._header()
        d.update(lower=self.lower.tolist(), upper=self.upper.tolist())
        return d

    def detector(self):
        """A fresh C++ :class:`mbcd._core.StaticThresholdDetector` with these bounds."""
        from .. import _core

        return _core.StaticThresholdDetector(self.lower, self.upper, self.min_duration)

    def channel(self):
        """These bounds as a channel of a :class:`mbcd._core.MultiDetector`."""
        from .. import _core

        return _core.TimeVaryingThresholdDetector(self.lower, self.upper, min_duration=self.min_duration)

    def bounds(self, qd=None, qdd=None, n_samples: int | None = None):
        """(lower, upper) N*m: (n,) each, or (N, n) when qd or n_samples is given."""
        N = n_samples if qd is None else np.asarray(qd).shape[0]
        if N is None:
            return self.lower.copy(), self.upper.copy()
        return np.tile(self.lower, (N, 1)), np.tile(self.upper, (N, 1))

    def detect(self, tau_d, t, *, qd=None, qdd=None, rearm: bool = False, source=None):
        """Run the C++ detector over a run: tau_d (N, n) N*m, t (N,) s -> :class:`DetectionResult`.

        The stored pre-filter (if any) is applied first. ``rearm=True`` gives one event per
        excursion beyond the bounds (false-alarm counting); otherwise the first event latches."""
        from .detector import DetectionResult, _prepare

        tau_d, t = _prepare(tau_d, t, self.n_joints, source)
        x = self.prefilter(tau_d, t)
        events = self.detector().run(np.ascontiguousarray(x), t, rearm)
        return DetectionResult.from_core(events, t, self.n_joints)


def load_thresholds_dict(d: dict, file=None):
    """Build :class:`StaticThresholds` or :class:`TimeVaryingThresholds` from a JSON dict."""
    if not isinstance(d, dict) or d.get("kind") != KIND:
        raise InputError(f"not an mbcd thresholds file (kind {d.get('kind') if isinstance(d, dict) else None!r}); "
                         f"expected kind '{KIND}'", file=file)
    if d.get("version") != VERSION:
        raise InputError(f"thresholds version {d.get('version')!r}; expected {VERSION}", file=file)
    if d.get("type") == "multi":  # several OR-fused channels (mbcd.detection.multi)
        from .multi import MultiThresholds

        return MultiThresholds.from_dict(d, file=file)
    common = dict(margin=d.get("margin", DEFAULT_MARGIN), min_duration=d.get("min_duration", 1),
                  model=d.get("model"), observer=d.get("observer"), filter=d.get("filter"),
                  fit_info=d.get("fit") or {}, source=None if file is None else str(file))
    try:
        if d.get("type") == "static":
            return StaticThresholds(d["lower"], d["upper"], **common)
        if d.get("type") == "time_varying":
            from .time_varying import TimeVaryingThresholds

            u, lo = d["upper_coef"], d["lower_coef"]
            return TimeVaryingThresholds(d["lower0"], d["upper0"],
                                         [u["qd"], u["qdd"], u["reversal"]], [lo["qd"], lo["qdd"], lo["reversal"]],
                                         reversal_velocity=d.get("reversal_velocity", DEFAULT_REVERSAL_VELOCITY),
                                         fitted_speed=d.get("fitted_speed"), **common)
        if d.get("type") == "standstill":  # mbcd.detection.standstill
            from .standstill import StandstillThresholds

            return StandstillThresholds.from_dict(d, common)
    except KeyError as exc:
        raise InputError(f"missing field {exc.args[0]!r}; expected a complete thresholds file", file=file) from exc
    raise InputError(f"unknown thresholds type {d.get('type')!r}; expected 'static', 'time_varying', "
                     "'standstill' or 'multi'", file=file)


def load_thresholds(path):
    """Load a thresholds JSON file (static or time-varying)."""
    return _Base.from_json(Path(path))
