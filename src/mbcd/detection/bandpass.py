"""Band-pass and low-pass channels of the disturbance estimate (paper section 2.3).

Ho and Song (2013) band-pass the estimate so that the slow torques of the motion and the
fast noise are removed and a fast collision stands out; Haddadin et al. (2008) use two
channels: low-pass for slow (soft) contacts, band-pass for fast (hard) ones. The filter
is the C++ causal 2nd-order IIR (:class:`mbcd._core.BiquadFilter`, bilinear transform
with pre-warping; cpp/include/mbcd/detection/filter.hpp) run over the estimate stream.

A filter spec is a dict stored with the thresholds fitted on the filtered estimate:
``{"kind": "band_pass", "f_low": Hz, "f_high": Hz}`` or
``{"kind": "low_pass", "f_cut": Hz, "q": 0.7071}``. The sample rate is taken from the
run's time vector (median dt), so the same spec works at 100 Hz and at 1 kHz.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError


#: the quality factor of a 2nd-order Butterworth low-pass (maximally flat: 1 / sqrt(2))
BUTTERWORTH_Q = 0.7071067811865476


def band_pass_spec(f_low: float, f_high: float) -> dict:
    """Spec of a band-pass between f_low and f_high (Hz): f0 = sqrt(f_low f_high), Q = f0/(f_high - f_low)."""
    return {"kind": "band_pass", "f_low": float(f_low), "f_high": float(f_high)}


def low_pass_spec(f_cut: float, q: float = BUTTERWORTH_Q) -> dict:
    """Spec of a 2nd-order low-pass with cut-off f_cut (Hz) and quality factor q."""
    return {"kind": "low_pass", "f_cut": float(f_cut), "q": float(q)}


def sample_rate(t) -> float:
    """Hz, 1 / median(dt) of a time vector t (s)."""
    t = np.asarray(t, float).reshape(-1)
    if t.size < 2:
        raise InputError("a filter needs at least 2 samples to know the sample rate")
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise InputError(f"median time step {dt!r} s; expected increasing time")
    return 1.0 / dt


def filter_settling_time(spec: dict | None) -> float:
    """s, 5 time constants of the filter's slowest pole (0 for no filter): its start-up and
    step transients have died down to about 1 % by then. A 2nd-order section with
    characteristic frequency w0 and quality factor Q decays as exp(-w0 t / (2 Q)) when
    underdamped (Q >= 1/2: a Butterworth low-pass, Q = 0.707, at 20 Hz settles in 56 ms); an
    overdamped one (Q < 1/2, e.g. a band-pass 1-20 Hz, Q = f0 / (f_high - f_low) = 0.24) by its
    slow real pole w0 (1/(2Q) - sqrt(1/(4Q^2) - 1))."""
    if not spec:
        return 0.0
    kind = spec.get("kind")
    if kind == "low_pass":
        w0, q = 2 * np.pi * float(spec["f_cut"]), float(spec.get("q", BUTTERWORTH_Q))
    elif kind == "band_pass":
        f0 = np.sqrt(float(spec["f_low"]) * float(spec["f_high"]))
        w0, q = 2 * np.pi * f0, f0 / (float(spec["f_high"]) - float(spec["f_low"]))
    else:
        raise InputError(f"unknown filter kind {kind!r}; expected 'band_pass' or 'low_pass'")
    z = 1.0 / (2.0 * q)
    rate = w0 * z if z <= 1.0 else w0 * (z - np.sqrt(z * z - 1.0))
    return float(5.0 / rate)


def filtered_runs(runs, spec: dict | None) -> list:
    """The runs (:class:`mbcd.detection.thresholds.Run`) with tau_d passed through the filter
    ``spec`` (unchanged for None): what thresholds fitted with ``filter=spec`` are fitted on."""
    from .thresholds import Run, _as_runs

    rs = _as_runs(runs)
    if not spec:
        return rs
    return [Run(apply_filter(r.tau_d, r.t, spec), r.t, r.qd, r.qdd, source=r.source, first_row=r.first_row)
            for r in rs]


def make_filter(spec: dict, fs: float, n: int):
    """The C++ filter for a spec at sample rate fs (Hz) over n joints."""
    from .. import _core

    try:
        kind = spec["kind"]
        if kind == "band_pass":
            return _core.BiquadFilter.band_pass(spec["f_low"], spec["f_high"], fs, n)
        if kind == "low_pass":
            return _core.BiquadFilter.low_pass(spec["f_cut"], fs, n, spec.get("q", BUTTERWORTH_Q))
    except KeyError as exc:
        raise InputError(f"filter spec {spec} lacks {exc.args[0]!r}") from exc
    except ValueError as exc:
        raise InputError(f"filter spec {spec} at {fs:.6g} Hz: {exc}") from exc
    raise InputError(f"unknown filter kind {spec.get('kind')!r}; expected 'band_pass' or 'low_pass'")


def apply_filter(tau_d, t, spec: dict) -> np.ndarray:
    """Filter tau_d (N, n) N*m sampled at times t (N,) s with the spec; returns (N, n) N*m.
    The filter starts in the steady state of the first sample (no start-up transient)."""
    x = np.ascontiguousarray(np.atleast_2d(np.asarray(tau_d, float)))
    f = make_filter(spec, sample_rate(t), x.shape[1])
    return np.asarray(f.filter(x))


def band_pass(tau_d, t, f_low: float, f_high: float) -> np.ndarray:
    """Band-pass tau_d (N, n) N*m between f_low and f_high Hz (Ho and Song 2013)."""
    return apply_filter(tau_d, t, band_pass_spec(f_low, f_high))


def low_pass(tau_d, t, f_cut: float, q: float = BUTTERWORTH_Q) -> np.ndarray:
    """2nd-order low-pass of tau_d (N, n) N*m with cut-off f_cut Hz."""
    return apply_filter(tau_d, t, low_pass_spec(f_cut, q))


def fit_two_channels(runs, *, f_low: float, f_high: float, margin: float = 0.1, low_spec: dict | None = None,
                     **fit_kw):
    """Haddadin et al.'s two channels from the same collision-free runs of one observer:
    a low-pass (or unfiltered, ``low_spec=None``) channel and a band-pass channel, each with
    its own :class:`StaticThresholds` fitted on its filtered estimate. ``runs``: list of
    :class:`mbcd.detection.thresholds.Run`. Returns ``(slow, fast)`` thresholds; detect with
    :func:`mbcd.detection.detector.detect_multi` ``([(slow, tau_d), (fast, tau_d)], t)``."""
    from .thresholds import StaticThresholds

    spec = band_pass_spec(f_low, f_high)
    slow = StaticThresholds.fit(filtered_runs(runs, low_spec), margin=margin, filter=low_spec, **fit_kw)
    fast = StaticThresholds.fit(filtered_runs(runs, spec), margin=margin, filter=spec, **fit_kw)
    return slow, fast
