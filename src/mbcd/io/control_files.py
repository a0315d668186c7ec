"""Plain-text files for a C++ control loop (``examples/cpp/collision_monitor``): the identified
standard parameters of eq. 3 and the collision thresholds, one keyed line each, so that a
controller can load them without a JSON library. Written atomically.

Grammar (both files): a line is ``KEY v1 v2 ...`` (a word, then numbers written with repr
precision: every digit of the double survives), a line of bare numbers, or a line with a
bare ``KEY`` and no numbers; ``#`` starts a comment; blank lines are ignored. Numbers are
C ``strtod``-readable, including ``inf`` (an unbounded value, where allowed below).

Parameter file: an optional friction-sign line (``sign_velocity V``: smooth tanh(qd / V), V = 0
the exact sign; or ``dead_band V``: 0 for |qd| < V, rad/s), an optional ``load_friction mu1..mun``
line (the load-dependent Coulomb coefficients, dimensionless: friction gains mu |tau| s(qd)),
optional ``stribeck_fs fs1..fsn`` and ``stribeck_vst v1..vn`` lines (N*m, rad/s: the Stribeck
term (fs - fc) exp(-(qd / vst)^2) s(qd) of ``identify(stribeck=True)``; ``nan`` fs and vst: no
term on that joint), then one line per joint of the 14
eq. 3 values ``Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo`` (kg m^2, kg m, kg, kg m^2,
N*m*s/rad, N*m, N*m; inertia about the joint frame origin).

Threshold file, **format version 2** for one detection channel, **version 3**
(:data:`THRESHOLD_FORMAT_VERSION`) for several OR-fused channels (below). n = joint count;
"n" below means n numbers, one per joint in the model's order:

- ``version 2``: the format version (a file without it is version 1: static only, below).
- exactly one bare scheme keyword: ``static``, ``time_varying`` or ``standstill``.
- ``momentum_gain L``: the momentum observer gain the bounds were fitted with (1/s, all
  joints; paper eq. 25). The bounds are valid for that observer only.
- ``min_duration K``: consecutive samples beyond a bound before an event (>= 1).
- optional, at most one of (absent: the bounds apply to the raw estimate, as in files
  written before the row)::

    low_pass F_CUT Q         Hz, dimensionless: 2nd-order low-pass, cut-off F_CUT (> 0), quality Q (> 0)
    band_pass F_LOW F_HIGH   Hz: 2nd-order band-pass between 0 < F_LOW < F_HIGH

  the channel's bounds apply to the estimate after this causal biquad (``mbcd::BiquadFilter``
  of cpp/include/mbcd/detection/filter.hpp, bilinear transform with pre-warping, the first
  sample initialising it to the steady state), run at the loop's sample rate, which must
  exceed twice the highest frequency given (the thresholds' ``filter`` spec of
  :mod:`mbcd.detection.bandpass`).

``static`` (StaticThresholdConfig, section 3.4)::

    lower l1..ln            N*m
    upper u1..un            N*m (> lower)

``time_varying`` (TimeVaryingThresholdConfig of cpp/include/mbcd/detection/threshold.hpp;
also the friction-aware scheme: qd and qdd coefficients 0, reversal = the model's fc)::

    lower0 n, upper0 n                         N*m, the bounds at rest far from a reversal
    upper_qd n, upper_qdd n, upper_reversal n  a (N*m*s/rad), c (N*m*s^2/rad), d (N*m), >= 0
    lower_qd n, lower_qdd n, lower_reversal n  the same for the lower bound (widen downwards)
    reversal_velocity v0                       rad/s (> 0)
    fitted_speed n                             rad/s (>= 0; 0: off), optional: the largest |qd_i| of
                                               the fit data; beyond it the band widens about its
                                               centre by |qd_i| / fitted_speed_i (absent: off)

  upper_i = upper0_i + upper_qd_i |qd_i| + upper_qdd_i |qdd_i| + upper_reversal_i exp(-|qd_i|/v0),
  lower_i = lower0_i - (lower_qd_i |qd_i| + lower_qdd_i |qdd_i| + lower_reversal_i exp(-|qd_i|/v0)).

``standstill`` (StandstillConfig of cpp/include/mbcd/detection/standstill.hpp): every
``time_varying`` key above (the ``motion`` config; its min_duration is the file's), and::

    rest_bound n             N*m, > 0 (inf: that joint has no rest band)
    rest_velocity V          rad/s: at rest while every |qd_i| <= V
    settle_time S            s at rest after a stop before the baseline is captured
    startup_time S0          s, the same for the rest beginning at the start (< 0: settle_time)
    baseline_time Tb         s, baseline low-pass while settling (> 0)
    drift_time Td            s, baseline drift tracking at rest (inf: no tracking)
    drift_gate g             tracking only while |tau_d - b| < g * rest_bound (0..1)
    command_tolerance n      N*m (> 0); absent: the command is not used (rest from qd alone)
    creep_velocity n         rad/s (>= 0; 0 or inf: off for that joint); while settling, any
                             |qd_i| above it restarts the settle timer (settled = stopped
                             creeping); absent: off (files written before it read as before)
    settle_gate G            (>= 0; 0 or inf: off) while settling, any |tau_d_i - b_i| above
                             G * rest_bound_i restarts the settle timer (settled = the estimate
                             stopped changing); absent: off (files written before it read as before)
    settle_gate_floor n      N*m (>= 0; inf: gate off for that joint), only with settle_gate: the
                             gate's threshold is max(G * rest_bound_i, settle_gate_floor_i) (the
                             at-rest noise floor); absent: no floor
    rest_only R | n          1: the channel fires through its rest band alone, never through the
                             motion bounds (the standstill scheme's low-pass channel); n values
                             (1/0): per joint; absent or 0: both (files written before it read
                             as before)
    command_drive_gains n    N*m/A; present with command_tolerance: the command is
                             command_i = command_drive_gains_i * i_target_i (the log's target
                             motor current, A), N*m

A version-1 reader (lower/upper/min_duration, unknown keys ignored) reads a version-2
``static`` file unchanged.

**Version 3**: several channels (one momentum observer each, paper section 3.4's several
observers), fused by OR in one ``mbcd::MultiDetector`` (cpp/include/mbcd/detection/multi.hpp)::

    version 3
    channels K               the number of channels (>= 1)
    command_drive_gains n    N*m/A, once for the file, when some standstill channel has a
                             command_tolerance (the command K * i_target is one robot signal)
    channel 1                starts channel 1's block: a version-2 body (scheme keyword,
    static | ...             momentum_gain, the scheme's keys, min_duration) without
    momentum_gain L          command_drive_gains, with its own optional low_pass / band_pass
    ...                      row; '# name' after the number names it
    channel 2
    ...

Each ``channel k`` line ends the previous block; blocks come in order 1..K. A single-channel
export stays version 2, so a version-2 reader keeps reading it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from mbcd.errors import InputError

from .atomic import write_text

SIGN_KEYS = {"smooth": "sign_velocity", "exact": "sign_velocity", "dead_band": "dead_band"}
THRESHOLD_FORMAT_VERSION = 3   # several channels; one channel is written as version 2
SINGLE_CHANNEL_VERSION = 2
SCHEMES = ("static", "time_varying", "standstill")
#: the optional pre-filter rows of a channel: key -> the spec keys of its two numbers (Hz, or Q)
FILTER_KEYS = {"low_pass": ("f_cut", "q"), "band_pass": ("f_low", "f_high")}
_TV_KEYS = ("lower0", "upper0", "upper_qd", "upper_qdd", "upper_reversal", "lower_qd", "lower_qdd",
            "lower_reversal")


def _row(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def payload_comment(mass: float, com, n_joints: int) -> str:
    """The params.txt comment of a loaded model: the standard parameters include the payload
    (mass kg, centre of mass m in the last joint's frame) in the last joint's line."""
    c = ", ".join(f"{float(x):.4f}" for x in com)
    return (f"loaded standard parameters: joint {n_joints}'s line includes the payload (mbcd payload) of "
            f"{float(mass):.4f} kg at ({c}) m in its frame")


def write_parameter_file(path, standard, *, friction_sign: str = "smooth", sign_velocity: float = 0.0,
                         comments: Sequence[str] = (), overwrite: bool = False, load_friction=None, stribeck=None):
    """Write ``standard`` (14 n,) eq. 3 parameters, the friction sign, the optional
    ``load_friction`` (n,) mu and the optional Stribeck term ``stribeck`` {'fs': (n,) N*m,
    'vst': (n,) rad/s}, NaN fs for a joint without one (rows ``stribeck_fs``, ``stribeck_vst``:
    F gains (fs - fc) exp(-(qd/vst)^2) s(qd)) to ``path``."""
    pi = np.asarray(standard, float).reshape(-1)
    if pi.size == 0 or pi.size % 14 or not np.all(np.isfinite(pi)):
        raise InputError(f"{pi.size} standard parameters (or a non-finite one); expected 14 finite values per joint "
                         "(eq. 3)", file=path)
    if friction_sign not in SIGN_KEYS:
        raise InputError(f"friction sign '{friction_sign}'; expected one of {', '.join(SIGN_KEYS)}", file=path)
    v = 0.0 if friction_sign == "exact" else float(sign_velocity)
    lines = [f"# {c}" for c in comments]
    lines += ["# Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo (eq. 3), one joint per line",
              f"{SIGN_KEYS[friction_sign]} {v!r}"]
    if load_friction is not None:
        mu = np.asarray(load_friction, float).reshape(-1)
        if mu.size != pi.size // 14 or not np.all((mu >= 0) & (mu < 1)):
            raise InputError(f"load_friction {mu.tolist()}; expected {pi.size // 14} coefficients, each 0 <= mu < 1",
                             file=path)
        lines.append(f"load_friction {_row(mu)}")
    if stribeck is not None:
        n = pi.size // 14
        fs = np.asarray(stribeck["fs"], float).reshape(-1)
        vst = np.asarray(stribeck["vst"], float).reshape(-1)
        on = ~np.isnan(fs)
        if fs.size != n or vst.size != n or not np.all(np.isfinite(fs[on])) or not np.all(vst[on] > 0) \
                or not np.all(np.isfinite(vst[on])) or not on.any():
            raise InputError(f"Stribeck fs {fs.tolist()} N*m, vst {vst.tolist()} rad/s; expected {n} each: a finite "
                             "fs and a finite vst > 0 per joint (fs NaN: no term), on at least one joint", file=path)
        lines += [f"stribeck_fs {_row(fs)}", f"stribeck_vst {_row(np.where(on, vst, np.nan))}"]
    lines += [_row(b) for b in pi.reshape(-1, 14)]
    return write_text(path, "\n".join(lines) + "\n", overwrite=overwrite)


def _vec(name: str, v, n: Optional[int], path, *, allow_inf: bool = False, positive: bool = False,
         nonneg: bool = False) -> np.ndarray:
    a = np.asarray(v, float).reshape(-1)
    if n is not None and a.size != n:
        raise InputError(f"{name} has {a.size} values; expected {n} (one per joint)", file=path)
    ok = ~np.isnan(a) & (np.isfinite(a) | (allow_inf & (a > 0)))
    if positive:
        ok &= a > 0
    if nonneg:
        ok &= a >= 0
    if not np.all(ok):
        j = int(np.flatnonzero(~ok)[0])
        want = "> 0" if positive else (">= 0" if nonneg else "finite")
        raise InputError(f"{name} of joint {j + 1} is {float(a[j])!r}; expected a number {want}", file=path)
    return a


def _scalar(name: str, v, path, *, lo: float = -math.inf, allow_inf: bool = False) -> float:
    x = float(v)
    if math.isnan(x) or x < lo or (math.isinf(x) and not allow_inf):
        raise InputError(f"{name} is {x!r}; expected a finite number >= {lo:g}", file=path)
    return x


def _check_filter(key: str, values, path, row=None) -> tuple:
    """The checked ``(key, (a, b))`` of a pre-filter row (:data:`FILTER_KEYS`)."""
    if key not in FILTER_KEYS:
        raise InputError(f"filter kind '{key}'; expected one of {', '.join(FILTER_KEYS)}", file=path, row=row)
    v = [float(x) for x in np.atleast_1d(np.asarray(values, float))]
    want = "F_CUT Q (Hz, > 0; quality factor > 0)" if key == "low_pass" else "F_LOW F_HIGH (Hz, 0 < F_LOW < F_HIGH)"
    if len(v) != 2:
        raise InputError(f"'{key}' has {len(v)} numbers; expected 2: {key} {want}", file=path, row=row)
    ok = all(math.isfinite(x) and x > 0 for x in v) and (key == "low_pass" or v[0] < v[1])
    if not ok:
        raise InputError(f"'{key} {v[0]!r} {v[1]!r}'; expected {key} {want}", file=path, row=row)
    return key, tuple(v)


def filter_row(path, spec) -> Optional[tuple]:
    """The checked ``(key, (a, b))`` row of a thresholds ``filter`` spec
    (:mod:`mbcd.detection.bandpass`: ``{"kind": "low_pass", "f_cut": Hz, "q": Q}`` or
    ``{"kind": "band_pass", "f_low": Hz, "f_high": Hz}``); None for no filter."""
    if not spec:
        return None
    kind = spec.get("kind")
    if kind not in FILTER_KEYS:
        raise InputError(f"a '{kind}' filter of the estimate ({spec}); expected one of {', '.join(FILTER_KEYS)}",
                         file=path)
    defaults = {"q": 0.7071067811865476}  # mbcd.detection.bandpass.BUTTERWORTH_Q (io imports model only)
    try:
        values = [spec[k] if k in spec else defaults[k] for k in FILTER_KEYS[kind]]
    except KeyError as exc:
        raise InputError(f"filter spec {spec} lacks {exc.args[0]!r}", file=path) from None
    return _check_filter(kind, values, path)


def filter_spec(block: dict) -> Optional[dict]:
    """The ``filter`` spec (:mod:`mbcd.detection.bandpass`) of one channel's {key: [floats]}
    (:func:`read_channel_file`), or None: the inverse of :func:`filter_row`."""
    for key, names in FILTER_KEYS.items():
        if key in block:
            return {"kind": key, **{k: float(x) for k, x in zip(names, block[key])}}
    return None


@dataclass
class ChannelRows:
    """One channel of a threshold file: its ``scheme`` (:data:`SCHEMES`), the checked
    ``(key, values)`` ``rows`` of that scheme (:func:`static_rows`, :func:`time_varying_rows`,
    :func:`standstill_rows`), ``min_duration`` (samples), the momentum ``gain`` (1/s, or
    None), a ``name`` (a comment in version 3) and the pre-filter of the estimate the bounds
    apply to: ``filter`` ``(key, (a, b))`` of :func:`filter_row` (Hz), or None (raw estimate)."""

    scheme: str
    rows: list
    min_duration: int = 1
    gain: Optional[float] = None
    name: str = ""
    filter: Optional[tuple] = None

    @property
    def uses_command(self) -> bool:
        return any(k == "command_tolerance" for k, _ in self.rows)


def _body(path, ch: ChannelRows) -> list:
    if ch.scheme not in SCHEMES:
        raise InputError(f"scheme '{ch.scheme}'; expected one of {', '.join(SCHEMES)}", file=path)
    if int(ch.min_duration) < 1:
        raise InputError(f"min_duration {ch.min_duration}; expected >= 1 sample", file=path)
    lines = [ch.scheme]
    if ch.gain is not None:
        lines.append(f"momentum_gain {_scalar('momentum_gain', ch.gain, path, lo=0.0)!r}")
    if ch.filter is not None:
        key, values = _check_filter(*ch.filter, path)
        lines.append(f"{key} {_row(values)}")
    for key, values in ch.rows:
        lines.append(f"{key} {_row(np.atleast_1d(values))}")
    lines.append(f"min_duration {int(ch.min_duration)}")
    return lines


def _drive_gains(path, channels, command_drive_gains, n: int) -> list:
    uses = any(c.uses_command for c in channels)
    if uses != (command_drive_gains is not None):
        raise InputError("a standstill command needs both its tolerance and the drive gains K of K * i_target",
                         file=path)
    return [("command_drive_gains", _vec("command_drive_gains", command_drive_gains, n, path, positive=True))] \
        if uses else []


def write_channel_file(path, channel: ChannelRows, *, command_drive_gains=None, comments: Sequence[str] = (),
                       overwrite: bool = False):
    """One channel as a version-2 file (``command_drive_gains`` (n,) N*m/A with a standstill
    channel's command_tolerance, else None)."""
    n = len(channel.rows[0][1])
    body = _body(path, channel)
    extra = [f"{k} {_row(v)}" for k, v in _drive_gains(path, [channel], command_drive_gains, n)]
    lines = [f"# {c}" for c in comments] + [f"version {SINGLE_CHANNEL_VERSION}"] + body[:-1] + extra + body[-1:]
    return write_text(path, "\n".join(lines) + "\n", overwrite=overwrite)


def write_multi_file(path, channels: Sequence[ChannelRows], *, command_drive_gains=None,
                     comments: Sequence[str] = (), overwrite: bool = False):
    """Several channels as a version-3 file (module docstring); ``command_drive_gains`` (n,)
    N*m/A when some standstill channel watches the command, else None."""
    if not channels:
        raise InputError("no detection channel to write; expected at least one", file=path)
    n = {len(c.rows[0][1]) for c in channels}
    if len(n) != 1:
        raise InputError(f"channels for {sorted(n)} joints; expected one joint count", file=path)
    lines = [f"# {c}" for c in comments] + [f"version {THRESHOLD_FORMAT_VERSION}", f"channels {len(channels)}"]
    lines += [f"{k} {_row(v)}" for k, v in _drive_gains(path, channels, command_drive_gains, n.pop())]
    for k, c in enumerate(channels, start=1):
        lines.append(f"channel {k}" + (f"  # {c.name}" if c.name else ""))
        lines += _body(path, c)
    return write_text(path, "\n".join(lines) + "\n", overwrite=overwrite)


def static_rows(path, lower, upper) -> list:
    """The checked rows of ``static`` bounds ``lower`` < ``upper`` ((n,) N*m)."""
    lo, up = np.asarray(lower, float).reshape(-1), np.asarray(upper, float).reshape(-1)
    if lo.shape != up.shape or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(up)) and np.all(lo < up)):
        raise InputError("expected finite per-joint bounds with lower < upper", file=path)
    return [("lower", lo), ("upper", up)]


def write_threshold_file(path, lower, upper, min_duration: int = 1, *, gain: Optional[float] = None,
                         comments: Sequence[str] = (), overwrite: bool = False):
    """Write static bounds ``lower`` < ``upper`` ((n,) N*m) and ``min_duration`` to ``path``
    (``static`` scheme; ``gain``: the momentum observer gain, 1/s)."""
    return write_channel_file(path, ChannelRows("static", static_rows(path, lower, upper), min_duration, gain),
                              comments=comments, overwrite=overwrite)


def time_varying_rows(path, lower0, upper0, upper_coef, lower_coef, reversal_velocity, fitted_speed=None) -> list:
    """The checked rows of a ``time_varying`` config: ``lower0``/``upper0`` (n,) N*m,
    ``upper_coef`` / ``lower_coef`` (3, n) rows qd, qdd, reversal (>= 0), ``reversal_velocity`` rad/s,
    ``fitted_speed`` (n,) rad/s (>= 0) or None (no row)."""
    up0 = _vec("upper0", upper0, None, path)
    n = up0.size
    lo0 = _vec("lower0", lower0, n, path)
    if not np.all(lo0 < up0):
        j = int(np.flatnonzero(~(lo0 < up0))[0])
        raise InputError(f"lower0 {lo0[j]!r} of joint {j + 1} is not below upper0 {up0[j]!r}", file=path)
    uc, lc = np.asarray(upper_coef, float).reshape(3, n), np.asarray(lower_coef, float).reshape(3, n)
    rows = [("lower0", lo0), ("upper0", up0)]
    for side, c in (("upper", uc), ("lower", lc)):
        for k, term in enumerate(("qd", "qdd", "reversal")):
            rows.append((f"{side}_{term}", _vec(f"{side}_{term}", c[k], n, path, nonneg=True)))
    v0 = _scalar("reversal_velocity", reversal_velocity, path, lo=0.0)
    if not v0 > 0:
        raise InputError(f"reversal_velocity {v0!r} rad/s; expected > 0", file=path)
    rows.append(("reversal_velocity", v0))
    if fitted_speed is not None:
        rows.append(("fitted_speed", _vec("fitted_speed", fitted_speed, n, path, nonneg=True)))
    return rows


def write_time_varying_file(path, lower0, upper0, upper_coef, lower_coef, *, reversal_velocity: float,
                            min_duration: int = 1, gain: Optional[float] = None, comments: Sequence[str] = (),
                            overwrite: bool = False):
    """Write a ``time_varying`` config (:func:`time_varying_rows`)."""
    rows = time_varying_rows(path, lower0, upper0, upper_coef, lower_coef, reversal_velocity)
    return write_channel_file(path, ChannelRows("time_varying", rows, min_duration, gain), comments=comments,
                              overwrite=overwrite)


def standstill_rows(path, lower0, upper0, upper_coef, lower_coef, *, reversal_velocity: float, rest_bound,
                    rest_velocity: float, settle_time: float, startup_time: float, baseline_time: float,
                    drift_time: float, drift_gate: float, command_tolerance=None, creep_velocity=None,
                    settle_gate: float = 0.0, settle_gate_floor=None, rest_only=False,
                    fitted_speed=None) -> list:
    """The checked rows of a ``standstill`` config (module docstring): the motion config as
    :func:`time_varying_rows`, then the rest band and its timing; ``command_tolerance`` (n,)
    N*m or None (no command); ``creep_velocity`` (n,) rad/s or None (no creep rule: no row);
    ``settle_gate`` (0 or inf: off, no row); ``settle_gate_floor`` (n,) N*m or None (no floor:
    no row; no row either while the gate is off); ``rest_only`` bool or (n,) bools (every joint:
    a ``rest_only 1`` row; some: a row of n 1/0; none: no row); ``fitted_speed`` of the motion config (:func:`time_varying_rows`)."""
    rows = time_varying_rows(path, lower0, upper0, upper_coef, lower_coef, reversal_velocity, fitted_speed)
    n = len(rows[0][1])
    rows += [("rest_bound", _vec("rest_bound", rest_bound, n, path, allow_inf=True, positive=True)),
             ("rest_velocity", _scalar("rest_velocity", rest_velocity, path)),
             ("settle_time", _scalar("settle_time", settle_time, path, lo=0.0)),
             ("startup_time", _scalar("startup_time", startup_time, path)),
             ("baseline_time", _scalar("baseline_time", baseline_time, path, lo=0.0)),
             ("drift_time", _scalar("drift_time", drift_time, path, lo=0.0, allow_inf=True)),
             ("drift_gate", _scalar("drift_gate", drift_gate, path, lo=0.0))]
    if command_tolerance is not None:
        rows.append(("command_tolerance", _vec("command_tolerance", command_tolerance, n, path, positive=True)))
    if creep_velocity is not None:
        rows.append(("creep_velocity", _vec("creep_velocity", creep_velocity, n, path, allow_inf=True, nonneg=True)))
    g = _scalar("settle_gate", settle_gate, path, lo=0.0, allow_inf=True)
    if 0.0 < g < math.inf:
        rows.append(("settle_gate", g))
        if settle_gate_floor is not None:
            rows.append(("settle_gate_floor", _vec("settle_gate_floor", settle_gate_floor, n, path, allow_inf=True,
                                                   nonneg=True)))
    ro = np.asarray(rest_only, bool).reshape(-1)
    if ro.size not in (1, n):
        raise InputError(f"rest_only has {ro.size} entries; expected 1 or {n} (one per joint)", file=path)
    if ro.all():
        rows.append(("rest_only", 1.0))
    elif ro.any():
        rows.append(("rest_only", ro.astype(float)))
    return rows


def write_standstill_file(path, lower0, upper0, upper_coef, lower_coef, *, reversal_velocity: float,
                          rest_bound, rest_velocity: float, settle_time: float, startup_time: float,
                          baseline_time: float, drift_time: float, drift_gate: float,
                          command_tolerance=None, command_drive_gains=None, min_duration: int = 1,
                          gain: Optional[float] = None, comments: Sequence[str] = (), overwrite: bool = False,
                          creep_velocity=None, settle_gate: float = 0.0, settle_gate_floor=None):
    """Write a ``standstill`` config (:func:`standstill_rows`). ``command_tolerance`` (n,) N*m
    with ``command_drive_gains`` (n,) N*m/A, or both None (no command); ``creep_velocity`` (n,)
    rad/s or None (no creep rule); ``settle_gate`` (0: off) and its ``settle_gate_floor`` (n,)
    N*m or None (no floor)."""
    rows = standstill_rows(path, lower0, upper0, upper_coef, lower_coef, reversal_velocity=reversal_velocity,
                           rest_bound=rest_bound, rest_velocity=rest_velocity, settle_time=settle_time,
                           startup_time=startup_time, baseline_time=baseline_time, drift_time=drift_time,
                           drift_gate=drift_gate, command_tolerance=command_tolerance,
                           creep_velocity=creep_velocity, settle_gate=settle_gate,
                           settle_gate_floor=settle_gate_floor)
    return write_channel_file(path, ChannelRows("standstill", rows, min_duration, gain),
                              command_drive_gains=command_drive_gains, comments=comments, overwrite=overwrite)


def _keyed_lines(path):
    """(line number, key, numbers) of each non-blank line of a control file (a bare-number line: key "")."""
    from pathlib import Path

    for no, line in enumerate(Path(path).read_text().splitlines(), start=1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        try:
            float(words[0])
            key, vals = "", words
        except ValueError:
            key, vals = words[0], words[1:]
        try:
            nums = [float(w) for w in vals]
        except ValueError:
            raise InputError(f"'{line.strip()}' has a word that is not a number", file=path, row=no) from None
        yield no, key, nums


def _keyed(lines, path) -> dict:
    out: dict = {}
    for no, key, nums in lines:
        if key and key in out:
            raise InputError(f"'{key}' is given twice; expected each key once", file=path, row=no)
        out.setdefault(key, []).extend(nums)
    return out


def read_keyed_file(path) -> dict:
    """The ``KEY v1 v2 ...`` lines of a control file as {key: [floats]} (a bare key: []), and
    the bare-number lines under ``""`` (concatenated). For tests and tools; a key given twice
    is refused."""
    return _keyed(_keyed_lines(path), path)


def _channel_block(lines, path) -> dict:
    """{key: [floats]} of one channel's lines, its pre-filter row checked (count, values, at
    most one per channel) with the line that is wrong."""
    seen = None
    for no, key, nums in lines:
        if key in FILTER_KEYS:
            if seen is not None:
                raise InputError(f"a second filter row '{key}' (the first: '{seen[1]}' on line {seen[0]}); expected "
                                 "at most one low_pass or band_pass row per channel", file=path, row=no)
            _check_filter(key, nums, path, row=no)
            seen = (no, key)
    return _keyed(lines, path)


def read_channel_file(path) -> tuple:
    """A threshold file of any version as ``(header, channels)``: the keys before the first
    ``channel`` line, and one {key: [floats]} per channel (version 1 and 2: the whole file is
    the one channel and the header is {}). A channel's optional ``low_pass`` / ``band_pass``
    row is checked here (:func:`filter_spec` turns it into the thresholds' spec); one in the
    version-3 header is refused (it belongs to a channel)."""
    lines = list(_keyed_lines(path))
    starts = [i for i, (_, key, _) in enumerate(lines) if key == "channel"]
    if not starts:
        return {}, [_channel_block(lines, path)]
    for no, key, _ in lines[:starts[0]]:
        if key in FILTER_KEYS:
            raise InputError(f"'{key}' before the first 'channel' line; expected it inside the block of the channel "
                             "it filters", file=path, row=no)
    header = _keyed(lines[:starts[0]], path)
    blocks = [_channel_block(lines[a + 1:b], path) for a, b in zip(starts, starts[1:] + [len(lines)])]
    return header, blocks
