"""Motion-dependent collision thresholds (paper section 2.3; Sotoudehnejad et al. 2012) and the
friction-aware bounds (:class:`TimeVaryingThresholds`; the margin rule, the JSON and the
compatibility checks are those of :mod:`mbcd.detection.thresholds`).

    upper_i(t) = u0_i + a_i |qd_i| + c_i |qdd_i| + d_i exp(-|qd_i| / v0)
    lower_i(t) = l0_i - (a'_i |qd_i| + c'_i |qdd_i| + d'_i exp(-|qd_i| / v0))

(qd rad/s, qdd rad/s^2, coefficients >= 0), evaluated per sample by the C++
``mbcd::TimeVaryingThresholdDetector``. Beyond the largest |qd_i| of the fit data
(``fitted_speed_i``, recorded by both fits) the bounds are extrapolated: the band widens about
its centre (upper + lower) / 2 by the factor |qd_i| / fitted_speed_i.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np

from ..errors import FitError, InputError
from .thresholds import (DEFAULT_MARGIN, DEFAULT_REVERSAL_VELOCITY, _Base, _as_runs, _check_runs, _degenerate, _range_bounds, _tail_band)


@dataclass
class TimeVaryingThresholds(_Base):
    """Motion-dependent bounds (Sotoudehnejad et al. 2012); see the module docstring.

    ``lower0``/``upper0`` N*m; ``upper_coef``/``lower_coef`` (3, n): rows a (N*m*s/rad),
    c (N*m*s^2/rad), d (N*m), all >= 0; ``reversal_velocity`` v0 rad/s; ``fitted_speed`` (n,)
    rad/s or None (off; 0: off for that joint): the largest |qd_i| of the fit data, beyond which
    the band is extrapolated and widens about its centre by |qd_i| / fitted_speed_i (the model's
    error in motion grows with speed: measured on the virtual Panda, joint 4 fitted up to 1.00
    rad/s, its two held-out false alarms in 60 min came at 1.12-1.13 rad/s)."""

    lower0: np.ndarray
    upper0: np.ndarray
    upper_coef: np.ndarray
    lower_coef: np.ndarray
    reversal_velocity: float = DEFAULT_REVERSAL_VELOCITY
    fitted_speed: np.ndarray | None = None
    type: ClassVar[str] = "time_varying"

    def __post_init__(self):
        self.lower0 = np.asarray(self.lower0, float).reshape(-1)
        self.upper0 = np.asarray(self.upper0, float).reshape(-1)
        n = self.upper0.size
        self.upper_coef = np.asarray(self.upper_coef, float).reshape(3, n)
        self.lower_coef = np.asarray(self.lower_coef, float).reshape(3, n)
        if self.fitted_speed is not None:
            self.fitted_speed = np.asarray(self.fitted_speed, float).reshape(-1)

    @property
    def n_joints(self) -> int:
        return int(self.upper0.size)

    @classmethod
    def fit(cls, runs, *, margin: float = DEFAULT_MARGIN, settling_time: float | None = None,
            reversal_velocity: float = DEFAULT_REVERSAL_VELOCITY, min_duration: int = 1,
            terms: Sequence[str] = ("qd", "qdd", "reversal"), model: dict | None = None,
            observer: dict | None = None, filter: dict | None = None) -> "TimeVaryingThresholds":
        """Fit by linear programming (scipy.optimize.linprog, HiGHS) on collision-free runs.

        Each run needs tau_d, t, qd and qdd (:class:`Run`; qdd e.g. from
        :func:`mbcd.detection.detector.causal_acceleration`). Per joint: minimise the mean of
        ``upper(t_k)`` over all samples subject to ``upper(t_k) >= tau_d(t_k)`` and
        coefficients >= 0 (likewise maximise the mean lower bound), then widen ``u0``/``l0``
        by ``margin`` times the observed half-range (as :class:`StaticThresholds`). The
        constant bound (static fit) is a feasible point, so the mean band is never wider
        than the static one with the same margin. ``terms`` selects the widening terms.
        """
        from scipy.optimize import linprog

        rs = _as_runs(runs)
        n = _check_runs(rs, settling_time, margin)
        for r in rs:
            if r.qd is None or r.qdd is None:
                raise InputError("time-varying thresholds need qd and qdd for every run; expected Run(tau_d, t, qd, "
                                 "qdd)", file=r.source)
        X = np.vstack([r.tau_d for r in rs])
        V = np.abs(np.vstack([r.qd for r in rs]))
        A = np.abs(np.vstack([r.qdd for r in rs]))
        R = np.exp(-V / reversal_velocity)
        use = np.array([k in terms for k in ("qd", "qdd", "reversal")])
        lo, hi = X.min(axis=0), X.max(axis=0)
        _degenerate(lo, hi, rs)
        _, _, h = _range_bounds(lo, hi, margin)
        up0, lo0 = np.empty(n), np.empty(n)
        ucoef, lcoef = np.zeros((3, n)), np.zeros((3, n))
        for i in range(n):
            F = np.column_stack([V[:, i], A[:, i], R[:, i]])[:, use]  # (N, m) features
            # scale the features for a well-conditioned LP
            scale = np.maximum(F.max(axis=0), 1e-12) if F.size else np.ones(0)
            Fs = F / scale
            c = np.concatenate([[1.0], Fs.mean(axis=0)])
            for side in (+1, -1):
                # side +1: upper = u0 + Fs w >= x   ->  -u0 - Fs w <= -x
                # side -1: lower = l0 - Fs w <= x   ->   l0 - Fs w <= x ; maximise mean lower = minimise -l0 + mean Fs w
                y = X[:, i]
                if side > 0:
                    A_ub = -np.column_stack([np.ones(len(y)), Fs])
                    b_ub = -y
                    cc = c
                else:
                    A_ub = np.column_stack([np.ones(len(y)), -Fs])
                    b_ub = y
                    cc = np.concatenate([[-1.0], Fs.mean(axis=0)])
                bounds = [(None, None)] + [(0, None)] * Fs.shape[1]
                res = linprog(cc, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
                if res.status != 0:
                    raise FitError(f"linear program for the {'upper' if side > 0 else 'lower'} bound of joint {i + 1} "
                                   f"failed: {res.message}")
                w = np.zeros(3)
                w[use] = res.x[1:] / scale
                # make the LP solution exactly feasible (solver tolerance ~1e-9)
                b = y - (F @ w[use]) if side > 0 else y + (F @ w[use])
                eps = 1e-9 * (1.0 + h[i])  # active constraints must not cross by round-off (C++ evaluation)
                if side > 0:
                    up0[i] = max(res.x[0], float(b.max())) + margin * h[i] + eps
                    ucoef[:, i] = w
                else:
                    lo0[i] = min(res.x[0], float(b.min())) - margin * h[i] - eps
                    lcoef[:, i] = w
        info = {"runs": [{"source": r.source, "samples": int(r.t.size), "duration": r.duration} for r in rs],
                "observed_min": lo.tolist(), "observed_max": hi.tolist(), "settling_time": settling_time,
                "terms": list(terms)}
        return cls(lo0, up0, ucoef, lcoef, reversal_velocity=float(reversal_velocity), fitted_speed=V.max(axis=0),
                   margin=float(margin), min_duration=int(min_duration), model=model, observer=observer,
                   filter=filter, fit_info=info)

    @classmethod
    def fit_friction_aware(cls, runs, coulomb, *, margin: float = DEFAULT_MARGIN,
                           reversal_velocity: float = DEFAULT_REVERSAL_VELOCITY,
                           settling_time: float | None = None, min_duration: int = 1,
                           model: dict | None = None, observer: dict | None = None,
                           filter: dict | None = None, false_alarm_rate: float | None = None,
                           run_length_s: float | None = None) -> "TimeVaryingThresholds":
        """Static bounds where the joint moves, widened at rest by the model's Coulomb friction.

        A joint at rest or reversing (|qd_i| below the model's smooth-sign velocity) holds any
        friction torque in about [-fc_i, fc_i] (stiction), while the model's
        ``fc tanh(qd / v_s)`` puts it at 0 there: the estimate of a held joint sits anywhere in
        that band, in poses and after motions the fit runs cannot all cover. So, per joint,
        ``lo_i``/``hi_i`` are the extremes of tau_d over the samples with |qd_i| > v0 (all
        samples if the joint never moves), widened by ``margin * h_i`` (module docstring), and

            upper_i(t) = hi_i + margin h_i + fc_i exp(-|qd_i| / v0)
            lower_i(t) = lo_i - margin h_i - fc_i exp(-|qd_i| / v0)

        ``coulomb`` fc (n,) N*m: the identified model's Coulomb coefficients (eq. 1, not fitted
        here); ``reversal_velocity`` v0 rad/s. Each run needs tau_d, t and qd (:class:`Run`).
        Stored and evaluated as a time-varying bound (reversal term only, C++ detector).

        ``false_alarm_rate`` R (alarms per hour of motion): ``lower0``/``upper0`` from the
        tail of tau_d,i over the samples where joint i moves (|qd_i| > v0; all samples if it
        never moves) instead of ``lo_i - margin h_i`` / ``hi_i + margin h_i``, R split over
        the 2n channels and counted per hour of those samples (:mod:`mbcd.detection.tail`);
        the Coulomb widening at rest stays (at rest it, not the tail fit, decides).
        ``run_length_s`` as in :meth:`StaticThresholds.fit`."""
        if not (reversal_velocity > 0 and math.isfinite(reversal_velocity)):
            raise InputError(f"reversal velocity {reversal_velocity!r} rad/s; expected a finite number > 0")
        rs = _as_runs(runs)
        n = _check_runs(rs, settling_time, margin)
        fc = np.asarray(coulomb, float).reshape(-1)
        if fc.shape != (n,) or not np.all(np.isfinite(fc)) or np.any(fc < 0):
            raise InputError(f"Coulomb coefficients {fc.tolist()} N*m; expected {n} finite values >= 0, one per joint")
        for r in rs:
            if r.qd is None:
                raise InputError("friction-aware thresholds need qd for every run; expected Run(tau_d, t, qd)",
                                 file=r.source)
        X = np.vstack([r.tau_d for r in rs])
        V = np.abs(np.vstack([r.qd for r in rs]))
        lo, hi = np.empty(n), np.empty(n)
        moving = V > reversal_velocity
        for i in range(n):
            x = X[moving[:, i], i] if moving[:, i].any() else X[:, i]
            lo[i], hi[i] = x.min(), x.max()
        _degenerate(lo, hi, rs)
        coef = np.zeros((3, n))
        coef[2] = fc
        info = {"runs": [{"source": r.source, "samples": int(r.t.size), "duration": r.duration} for r in rs],
                "observed_min": X.min(axis=0).tolist(), "observed_max": X.max(axis=0).tolist(),
                "moving_min": lo.tolist(), "moving_max": hi.tolist(), "settling_time": settling_time,
                "terms": ["reversal"], "scheme": "friction_aware", "coulomb": fc.tolist()}
        if false_alarm_rate is None:
            lower0, upper0, _ = _range_bounds(lo, hi, margin)
            info["method"] = "margin"
        else:
            never = ~moving.any(axis=0)
            masks = [np.abs(r.qd) > reversal_velocity for r in rs]
            for mk in masks:
                mk[:, never] = True
            lower0, upper0, tail = _tail_band(rs, false_alarm_rate, settling_time, masks=masks,
                                              run_length_s=run_length_s)
            info.update(tail)
            info["rate_counted_over"] = "samples with |qd_i| > reversal velocity (all if joint i never moves)"
            margin = 0.0
        return cls(lower0, upper0, coef, coef.copy(), reversal_velocity=float(reversal_velocity),
                   fitted_speed=V.max(axis=0), margin=float(margin), min_duration=int(min_duration), model=model,
                   observer=observer, filter=filter, fit_info=info)

    def to_dict(self) -> dict:
        d = self._header()
        d.update(lower0=self.lower0.tolist(), upper0=self.upper0.tolist(),
                 upper_coef={"qd": self.upper_coef[0].tolist(), "qdd": self.upper_coef[1].tolist(),
                             "reversal": self.upper_coef[2].tolist()},
                 lower_coef={"qd": self.lower_coef[0].tolist(), "qdd": self.lower_coef[1].tolist(),
                             "reversal": self.lower_coef[2].tolist()},
                 reversal_velocity=self.reversal_velocity)
        if self.fitted_speed is not None:  # absent: not extrapolated (files written before it)
            d["fitted_speed"] = self.fitted_speed.tolist()
        return d

    def detector(self):
        """A fresh C++ :class:`mbcd._core.TimeVaryingThresholdDetector`."""
        from .. import _core

        u, lc = self.upper_coef, self.lower_coef
        return _core.TimeVaryingThresholdDetector(
            self.lower0, self.upper0, upper_qd=u[0], upper_qdd=u[1], upper_reversal=u[2],
            lower_qd=lc[0], lower_qdd=lc[1], lower_reversal=lc[2],
            reversal_velocity=self.reversal_velocity, min_duration=self.min_duration,
            fitted_speed=self.fitted_speed)

    channel = detector

    def bounds(self, qd, qdd):
        """(lower, upper) N*m over a run, (N, n) each, evaluated in C++."""
        return self.detector().bounds(np.ascontiguousarray(qd, dtype=float), np.ascontiguousarray(qdd, dtype=float))

    def detect(self, tau_d, t, *, qd=None, qdd=None, rearm: bool = False, source=None):
        """Run the C++ detector: tau_d (N, n) N*m, qd (N, n) rad/s, qdd (N, n) rad/s^2, t (N,) s."""
        from .detector import DetectionResult, _prepare

        if qd is None or qdd is None:
            raise InputError("time-varying thresholds need qd and qdd of the run", file=source)
        tau_d, t = _prepare(tau_d, t, self.n_joints, source)
        x = self.prefilter(tau_d, t)
        events = self.detector().run(np.ascontiguousarray(x), np.ascontiguousarray(qd, dtype=float),
                                     np.ascontiguousarray(qdd, dtype=float), t, rearm)
        return DetectionResult.from_core(events, t, self.n_joints)
