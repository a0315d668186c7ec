"""Standstill-aware thresholds (issue 11; paper sections 2.3 and 3.4).

A joint at rest holds any friction torque within about +-f_s (stiction): no model of q, qd
and i knows that value, so bounds on tau_d itself must be as wide as the friction band and
find a push on a still arm late. But while the arm stays at rest and its command does not
change, the held value stays put, and a push changes tau_d *relative to its value after the
arm settled*. :class:`StandstillThresholds` therefore has two parts:

- **motion bounds** (:class:`~mbcd.detection.thresholds.TimeVaryingThresholds`, by default
  the friction-aware band: the band of the samples where the joint moves, widened near rest
  by the model's Coulomb friction) that apply while the arm moves and while it settles;
- a **rest band** ``|tau_d_i - b_i| <= rest_bound_i`` (N*m) around the baseline b captured
  after ``settle_time`` s at rest, tracking a slow drift (``drift_time`` s) only while tau_d
  stays within ``drift_gate * rest_bound`` of it, so that a push is never absorbed.

*Settled means the arm has stopped creeping*: while settling (after a stop, and at the log
start, where the arm may have stopped just before), any |qd_i| above ``creep_velocity_i``
(rad/s) restarts the settle timer, so the baseline is not captured while the arm still relaxes
at a velocity below ``rest_velocity`` (on the real UR10e up to 1.4e-3 rad/s for 0.3-0.5 s at a
log start, while at settled rest its qd reads exactly 0 in 97-100 % of the samples). The fit
sets ``creep_velocity_i = creep_factor * v_i`` (at most rest_velocity: off), v_i the settled
arm's velocity-noise ceiling of the fit runs (:func:`rest_noise_velocity`: the larger of 5x the
RMS and the largest |qd_i| at settled rest). Once at rest the creep velocity plays no part. The wait is not limited in time:
while settling the motion bounds apply, so an arm that never stops creeping is watched as by
the friction-aware scheme.

*Settled also means the estimate has stopped changing* (the settle gate, ``settle_gate``; 0: off,
the default of files written before it): while settling, any |tau_d_i - b_i| above
``settle_gate * rest_bound_i`` restarts the settle timer too. The baseline follows tau_d through
the ``baseline_time`` low-pass while settling, so this fires while the estimate moves faster than
about ``settle_gate * rest_bound_i / baseline_time`` (N*m/s), e.g. a holding current that still
relaxes at a log start with qd = 0, which the creep rule cannot see. Since the rest band depends
on which samples are settled and the gate on the rest band, the fit runs twice: once without the
gate, then with the gate scaled by the first pass's band. The gate's threshold per joint is
``max(settle_gate * rest_bound_i, settle_gate_floor_i)``: the noise floor
``settle_gate_floor_i = gate_floor_factor * sigma_i`` (N*m) keeps white sensor noise from
restarting the timer where the rest band is itself a few sigma of that noise (a virtual robot's:
half its band is ~3 sigma), while a relaxing estimate still gates at half the band. sigma_i
(:func:`rest_noise_sigma`) is the at-rest noise of the very quantity the gate compares, in the
fit runs: tau_d_i minus its ``baseline_time`` low-pass (the settling baseline's recursion, run
over the whole run), over the settled rest samples of the first, gate-free pass, pooled over
the runs, as 1.4826 x its median absolute deviation about the median (robust: the few samples
of a relaxation or a drift step hardly move it; for white noise it is the std). A floor of k
sigma is then crossed by a settled arm's noise with the Gaussian tail probability of k sigma.

The arm is at rest while every |qd_i| <= ``rest_velocity`` (rad/s) *and* the command is within
``command_tolerance`` of its value when the rest began. Whole-arm rest, not per joint: a
joint at rest while others move sees their coupling and model error (measured on the real
UR10e: up to 3 N*m), so it keeps the motion bounds. The command is the robot's target motor
current times the drive gains (N*m; a UR's ``i_target`` follows the program's feed-forward,
not the feedback, so it does not react to a push but changes a sample or two before a
commanded motion starts, ahead of the breakaway friction that moves tau_d). Without it, rest
is decided from qd alone, and the start of a motion can look like a push.

The per-sample logic is the C++ ``mbcd::StandstillDetector`` (cpp/include/mbcd/detection/
standstill.hpp); this module fits it and stores it as JSON (type ``standstill``).

Fit (:meth:`StandstillThresholds.fit`): the motion bounds as
:meth:`TimeVaryingThresholds.fit_friction_aware`; then the C++ detector with an unbounded rest
band traces every fit run, and ``rest_bound_i`` is set from the deviations ``tau_d_i - b_i``
of the settled rest samples: ``(1 + margin) * max |deviation|`` (the margin rule), or with
``false_alarm_rate`` from the tail of the deviations (:mod:`mbcd.detection.tail`). The command
tolerance is the larger of 5x the largest command change seen at rest in the fit runs and a
quarter of the rest band (N*m): a push deflects the arm slightly, and the feed-forward at the
deflected pose moves by far less than the band, while a commanded start moves it by about the
friction feed-forward within a sample or two.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import FitError, InputError
from .bandpass import BUTTERWORTH_Q
from .time_varying import TimeVaryingThresholds
from .thresholds import (DEFAULT_MARGIN, DEFAULT_REVERSAL_VELOCITY, _as_runs, _Base,
                         _check_runs)

#: rad/s: every |qd_i| below this is "at rest" (a UR's measured velocity at rest is < 3e-4 rad/s;
#: a hand push on a held arm moves it by up to ~0.005 rad/s before it is detected)
DEFAULT_REST_VELOCITY = 0.01
#: s at rest after a stop before the baseline is captured: the holding controller and the
#: estimate relax after a motion (on the real UR10e the rest deviation of joints 1-2 halves
#: between 0.35 s and 1 s after a stop)
DEFAULT_SETTLE_TIME = 1.0
#: s added to the observer's settling time at the start of a log (the arm may have rested
#: long before; only the observer converges)
DEFAULT_STARTUP_EXTRA = 0.1
#: s, time constant of the baseline while settling
DEFAULT_BASELINE_TIME = 0.05
#: s, baseline drift tracking at rest: the holding controller lets a held joint's torque wander
#: by up to ~0.3 N*m/s (real UR10e holds); a push rises within tenths of a second and the gate
#: stops the tracking half-way to the band
DEFAULT_DRIFT_TIME = 1.0
#: relative widening of the motion and rest bands (the margin rule of mbcd.detection.thresholds):
#: the paper's 5-10 % leaves held-out runs beyond the band of the fit runs (leave-one-run-out on
#: the real UR10e and on the virtual robot: about 0.5 is needed)
STANDSTILL_MARGIN = 0.5
#: tracking only while |tau_d - b| < DEFAULT_DRIFT_GATE * rest_bound: open wide enough to follow a
#: held wrist's slow wander (its lag at 0.3 N*m/s is half a 0.6 N*m band), closed before a push
#: reaches the band
DEFAULT_DRIFT_GATE = 0.8
#: creep velocity (the settle timer restarts above it) in units of the settled arm's
#: velocity-noise ceiling v_i of the fit runs (:func:`rest_noise_velocity`): above every
#: velocity a settled arm showed in the fit runs by half again (a held-out run's noise may
#: exceed the fit runs' largest sample; a quantised velocity reads one quantum more), far
#: below a creep of ~1e-3 rad/s. None or 0: off (the settle timer runs from the rest entry)
DEFAULT_CREEP_FACTOR = 1.5
#: settle gate in units of the rest band (0: off): while settling, |tau_d - b| beyond this
#: fraction of the band (or the noise floor below, whichever is larger) restarts the settle timer.
#: Half the band (the drift gate's "half-way to the bound" argument): a baseline captured while
#: the estimate still moves away from its low-pass by more than half the band has spent half the
#: band before the rest begins. Measured on the real UR10e (benchmarks/detection_real.py
#: --settle-gate / --gate-floor, momentum L=40): it removes push_pose_2's early event (push
#: delays 84 10 20 44 20 34 -> 74 10 20 44 20 22 ms) without a leave-one-run-out false alarm.
#: Without the noise floor it did not generalise to the virtual robots (rest bands set by white
#: sensor noise, half the band ~3 sigma: a held-out false alarm on the UR10e, the Panda's gentle
#: still-arm median 113 -> 142 ms); with the floor it is the default
DEFAULT_SETTLE_GATE = 0.5
#: the settle gate's noise floor in units of the at-rest noise sigma_i of the gated quantity in
#: the fit runs (:func:`rest_noise_sigma`): threshold_i = max(settle_gate * rest_bound_i,
#: factor * sigma_i). Why 6: at 1 kHz one settle second on 7 joints is 7000 samples; white noise
#: crosses 4 sigma ~0.4 times in them, 6 sigma ~1e-5 times. Measured: on the real UR10e k = 4 and
#: 6 keep the gate's push_pose_2 delays (k = 8-10: push 1 74 -> 84 ms, k = 12: push 2's early
#: event is back); on the virtual Panda k = 4 still costs (still-arm median 142 ms, held-out false
#: alarms), k = 6 measures as the gate off (benchmarks/detection.py --settle-gate 0.5
#: --gate-floor K). None or 0: no floor (the gate is settle_gate * rest_bound alone)
DEFAULT_SETTLE_GATE_FLOOR = 6.0
#: 1.4826 x MAD is sigma for Gaussian noise
MAD_TO_SIGMA = 1.4826
#: fit passes with the settle gate on: the first without it (the band is not known yet), then
#: with the gate scaled by the previous pass's band
SETTLE_GATE_PASSES = 2
#: s of settled rest the fit runs must hold, at least, for a rest band
MIN_REST_SECONDS = 3.0
#: N*m: the command tolerance of the first pass of the fit (a hold's target current varies by
#: about 0.01 N*m), then COMMAND_FRACTION of the rest band (module docstring)
COMMAND_START_TOLERANCE = 0.05
COMMAND_FRACTION = 0.1
COMMAND_ITERATIONS = 3
#: Hz, the cut-off of the standstill scheme's low-pass channel (:func:`fit_low_pass_channel`):
#: the same observer's estimate through a 2nd-order Butterworth low-pass, a second channel
#: OR-fused with the raw one (Haddadin et al. 2008's slow-contact channel). A hand push rises
#: over 0.1-0.6 s (below ~5 Hz) and passes; white sensor noise above 20 Hz is cut, and where it
#: sets the rest band (a momentum observer passes L M(q) times the velocity noise straight to
#: tau_d) the band narrows. The price is ~11 ms of group delay, which the raw channel does not
#: pay, so the fused detector is never later than the raw one alone. Measured
#: (benchmarks/detection.py, detection_real.py): the virtual UR10e's rest bands of joints 1-3
#: 3.4 3.9 1.4 -> 0.9 1.4 0.45 N*m and its gentle still-arm median 155 -> 119 ms; on the real
#: UR10e (velocity quantised, 0 at rest) the bands narrow by 10-20 % and push 1 of push_pose_2
#: is found 22 ms sooner; no false alarm added on either
DEFAULT_LOW_PASS_CHANNEL = 20.0
#: the low-pass channel keeps joint i's rest band (and its motion bounds: the width
#: lower0..upper0) only where it is at most this fraction of the raw channel's (elsewhere: none,
#: the raw channel alone watches joint i at rest, or in motion). Where white
#: noise sets the raw band, the filter cuts it to ~0.2-0.4 of it (0.21 is the Butterworth noise
#: bandwidth ratio at 1 kHz); where the band is set by slow wander (a wrist creeping through its
#: unmodelled Stribeck friction, a real UR's held current), both channels see the same wander and
#: a slightly narrower band only spends the margin: measured on the virtual UR10e, joint 4 at
#: 0.69 of the raw band gave a held-out false alarm in 90 min; the real UR10e's bands come out at
#: 0.81-0.99, the virtual UR10e's joints 1-3 at 0.27-0.37, the Panda's joints 1-4 at 0.21-0.42.
#: In motion (a model identified with its Stribeck term; the low-pass channel's motion bounds
#: with LOW_PASS_MOTION_MARGIN_FACTOR x the margin) the virtual UR10e's joints 1-3 come out at
#: 0.25-0.33, its wrist at 0.93-1.09, the Panda's joints 1-3 at 0.48 / 0.52 / 0.47
LOW_PASS_MIN_NARROWING = 0.5

#: the low-pass channel's motion bounds are fitted with this many times the fit's margin (its
#: rest band with the margin itself). In motion what is left in the filtered estimate is partly
#: the identified model's error, whose tail is less certain than white noise's, and a narrow band
#: spends its margin sooner: on the virtual Panda, with the fit margin, one held-out run of 30 min
#: crossed joint 1's motion band (0.144 N*m) by 1 % at 1.4 rad/s
LOW_PASS_MOTION_MARGIN_FACTOR = 2.0
#: mode codes of the C++ detector (trace())
_MOVING, _SETTLING, _REST = 0, 1, 2


#: the dead-band half-width v_db of the detection-time Coulomb sign
#: (:func:`detection_friction_sign`), in units of the RMS of the measured velocity over the
#: settled whole-arm rest samples of the fit runs: a Gaussian sample beyond 5 sigma comes once
#: in ~1.7e6, so at rest the model's friction stays 0 instead of following the noise
DEAD_BAND_NOISE_FACTOR = 5.0
#: detection-time Coulomb signs (:func:`detection_friction_sign`): 'model' keeps the identified one
DETECTION_FRICTION_SIGNS = ("model", "dead_band", "smooth", "exact")


def rest_velocity_noise(runs, commands=None, *, rest_velocity: float = DEFAULT_REST_VELOCITY,
                        settle_time: float = DEFAULT_SETTLE_TIME) -> dict:
    """Statistics of the measured velocity over the settled rest samples of ``runs``, the noise
    a Coulomb sign evaluated on qd turns into estimate noise (fc tanh(qd / v_s): fc / v_s
    N*m per rad/s).

    ``runs``: anything with ``t`` (N,) s and ``qd`` (N, n) rad/s (Logs, Runs); ``commands``: per
    run (N, n) N*m (:func:`command_signal`) or None. The samples are those the standstill logic
    (the C++ detector, with the first-pass command tolerance) calls settled rest: the whole arm
    within ``rest_velocity`` and the command unchanged for ``settle_time`` s (also from the
    log start). They do not depend on tau_d. Returns ``{"rms": (n,), "max": (n,)}`` rad/s and
    ``"seconds"`` (NaN statistics and 0 s when no run rests)."""
    from .. import _core

    runs = list(runs)
    cmds = [None] * len(runs) if commands is None else list(commands)
    n = np.atleast_2d(np.asarray(runs[0].qd)).shape[1] if runs else 0
    big = np.full(n, 1e12)
    wide = TimeVaryingThresholds(-big, big, np.zeros((3, n)), np.zeros((3, n)))
    qs, seconds = [], 0.0
    for r, c in zip(runs, cmds):
        t = np.ascontiguousarray(r.t, dtype=float).reshape(-1)
        qd = np.ascontiguousarray(np.atleast_2d(r.qd), dtype=float)
        if t.size < 2:
            continue
        tol = None if c is None else np.full(n, COMMAND_START_TOLERANCE)
        probe = _core.StandstillDetector(wide.detector(), np.full(n, np.inf), rest_velocity=rest_velocity,
                                         command_tolerance=tol, settle_time=settle_time, startup_time=settle_time,
                                         baseline_time=DEFAULT_BASELINE_TIME, drift_time=DEFAULT_DRIFT_TIME,
                                         drift_gate=DEFAULT_DRIFT_GATE, min_duration=1)
        zero = np.zeros_like(qd)
        cc = None if c is None else np.ascontiguousarray(c, dtype=float)
        mode = probe.trace(zero, qd, zero, t, cc)[3]
        rest = mode == _REST
        if rest.any():
            qs.append(qd[rest])
            seconds += float(rest.sum()) * float(np.median(np.diff(t)))
    if not qs:
        return {"rms": np.full(n, np.nan), "max": np.full(n, np.nan), "seconds": 0.0}
    Q = np.vstack(qs)
    return {"rms": np.sqrt(np.mean(Q ** 2, axis=0)), "max": np.abs(Q).max(axis=0), "seconds": seconds}


def rest_noise_velocity(stats: dict, factor: float = DEAD_BAND_NOISE_FACTOR) -> np.ndarray:
    """The velocity-noise ceiling of a settled arm per joint, rad/s: the larger of ``factor`` x the
    RMS and the largest |qd_i| of :func:`rest_velocity_noise`'s ``stats`` (a Gaussian noise's
    tail beyond 5 sigma is ~1e-6 per sample; a quantised velocity that reads 0 at rest has an
    RMS below one quantum, so its largest reading counts). NaN where no sample was at rest."""
    return np.maximum(factor * np.asarray(stats["rms"], float), np.asarray(stats["max"], float))


def creep_velocity_from_noise(stats: dict, factor: float | None = DEFAULT_CREEP_FACTOR,
                              rest_velocity: float = DEFAULT_REST_VELOCITY) -> np.ndarray | None:
    """The creep velocity (n,) rad/s of the standstill logic from the settled rest velocity
    statistics of the fit runs (:func:`rest_velocity_noise`): ``factor`` x
    :func:`rest_noise_velocity`, at most ``rest_velocity`` (where the noise reaches that far, e.g.
    a virtual robot's Gaussian velocity noise of 1e-3 rad/s with its 5-6e-3 peaks, creep cannot
    be told from noise sample by sample: the rule is off for that joint, as a per-sample velocity
    above rest_velocity ends the rest anyway). A joint that read exactly 0 at every settled sample
    (no evidence of its noise) takes the largest of the other joints'.
    None (off) when ``factor`` is None or 0 or no sample was at rest."""
    if not factor or stats.get("seconds", 0.0) <= 0:
        return None
    v = rest_noise_velocity(stats)
    if not np.all(np.isfinite(v)) or not np.any(v > 0):
        return None
    v = np.where(v > 0, v, v.max())
    return np.minimum(float(factor) * v, rest_velocity)


def detection_friction_sign(kind: str, runs=None, commands=None, *, velocity=None,
                            factor: float = DEAD_BAND_NOISE_FACTOR,
                            rest_velocity: float = DEFAULT_REST_VELOCITY,
                            settle_time: float = DEFAULT_SETTLE_TIME) -> dict | None:
    """The Coulomb sign the observers evaluate at detection time (eq. 1's F inside eqs. 13-37),
    as observer tuning keys ``{"friction_sign": kind, "friction_sign_velocity": [v_1..v_n]}``
    (rad/s), or None for 'model' (the identified model's own sign).

    ``kind``: one of :data:`DETECTION_FRICTION_SIGNS`. 'dead_band' without ``velocity``:
    v_db,i = the larger of ``factor`` x the RMS of qd_i and the largest |qd_i| over the settled
    whole-arm rest samples of the fit ``runs`` (``commands``: theirs, :func:`rest_velocity_noise`),
    so that a resting arm's velocity noise leaves the model's friction at 0 (the largest |qd_i|:
    a quantised velocity that reads 0 at rest has an RMS below one quantum); 'smooth' needs
    ``velocity`` (v_s of tanh(qd / v_s)). Raises
    InputError when a dead band is asked without rest samples to derive it from."""
    if kind not in DETECTION_FRICTION_SIGNS:
        raise InputError(f"detection friction sign '{kind}'; expected one of {', '.join(DETECTION_FRICTION_SIGNS)}")
    if kind == "model":
        return None
    if kind == "exact":
        return {"friction_sign": "exact", "friction_sign_velocity": 0.0}
    if velocity is None:
        if kind == "smooth":
            raise InputError("a smooth detection friction sign needs its velocity v_s (rad/s)")
        stats = rest_velocity_noise(runs or [], commands, rest_velocity=rest_velocity, settle_time=settle_time)
        if stats["seconds"] <= 0 or not np.all(np.isfinite(stats["rms"])):
            raise InputError(f"no settled rest (every |qd| <= {rest_velocity:g} rad/s for {settle_time:g} s) in the "
                             "fit runs to derive the friction dead band from; expected holds in the fit runs")
        # a joint whose velocity reads exactly 0 at rest (quantised) still needs a band above
        # one quantum: the largest |qd| seen at rest
        velocity = rest_noise_velocity(stats, factor)
    v = np.asarray(velocity, float).reshape(-1)
    if not (np.all(np.isfinite(v)) and np.all(v > 0)):
        raise InputError(f"detection friction sign velocity {v.tolist()} rad/s; expected finite values > 0")
    return {"friction_sign": kind, "friction_sign_velocity": [float(x) for x in v]}


def gate_deviation(tau_d: np.ndarray, t: np.ndarray, baseline_time: float = DEFAULT_BASELINE_TIME) -> np.ndarray:
    """tau_d - b (N, n) N*m with b the settling baseline's low-pass of the C++ detector
    (b_k = b_{k-1} + a (tau_d_k - b_{k-1}), a = min(1, dt / baseline_time), dt the median sample
    period, b_0 = tau_d_0), run over the whole run: the quantity the settle gate compares, once
    the low-pass has forgotten the run's motion (>= 5 baseline_time s into a rest)."""
    from scipy.signal import lfilter

    x = np.atleast_2d(np.asarray(tau_d, float))
    if x.shape[0] < 2:
        return np.zeros_like(x)
    a = min(1.0, float(np.median(np.diff(np.asarray(t, float)))) / baseline_time)
    b, _ = lfilter([a], [1.0, a - 1.0], x, axis=0, zi=((1.0 - a) * x[0])[None, :])
    return x - b


def rest_noise_sigma(devs) -> np.ndarray:
    """The at-rest noise sigma_i (n,) N*m from ``devs`` (list of (M_k, n) arrays, the settled
    rest samples of :func:`gate_deviation` of each run): 1.4826 x the median absolute deviation
    about the median, pooled over the runs (robust: the few samples of a relaxation after a stop
    hardly move it; the std for white noise). NaN without samples."""
    devs = [np.atleast_2d(d) for d in devs if np.size(d)]
    if not devs:
        return np.full(0, np.nan)
    D = np.vstack(devs)
    return MAD_TO_SIGMA * np.median(np.abs(D - np.median(D, axis=0)), axis=0)


class NoRestError(FitError):
    """The fit runs do not hold still long enough for a rest band."""


def command_signal(log, drive_gains=None) -> np.ndarray | None:
    """The command the standstill logic watches, (N, n) N*m: ``K * i_target`` (the target
    motor current times the drive gains K, N*m/A) when the log has target currents, else
    ``tau_target`` (N*m), else None. ``drive_gains`` default: the log's meta or 1."""
    if getattr(log, "i_target", None) is not None:
        K = drive_gains
        if K is None:
            K = (getattr(log, "meta", None) or {}).get("drive_gains")
        K = np.ones(log.i_target.shape[1]) if K is None else np.asarray(K, float).reshape(-1)
        return np.asarray(log.i_target, float) * K
    if getattr(log, "tau_target", None) is not None:
        return np.asarray(log.tau_target, float)
    return None


def _commands(commands, runs):
    if commands is None:
        return [None] * len(runs)
    commands = list(commands)
    if len(commands) != len(runs):
        raise InputError(f"{len(commands)} command arrays for {len(runs)} runs; expected one per run (or None)")
    out = []
    for c, r in zip(commands, runs):
        if c is None:
            out.append(None)
            continue
        c = np.atleast_2d(np.asarray(c, float))
        if c.shape != r.tau_d.shape:
            raise InputError(f"command is {c.shape}; expected {r.tau_d.shape} like tau_d", file=r.source)
        out.append(np.ascontiguousarray(c))
    if any(c is None for c in out) and not all(c is None for c in out):
        raise InputError("some fit runs have a command signal (target current) and some do not; expected all or "
                         "none", file=next(r.source for c, r in zip(out, runs) if c is None))
    return out


@dataclass
class StandstillThresholds(_Base):
    """Motion bounds plus a rest band around the settled estimate (module docstring).

    ``motion``: the :class:`TimeVaryingThresholds` used while moving/settling; ``rest_bound``
    (n,) N*m; ``rest_velocity`` rad/s; ``command_tolerance`` (n,) N*m or None (no command);
    ``settle_time``, ``baseline_time``, ``drift_time`` s; ``drift_gate`` (0..1);
    ``creep_velocity`` (n,) rad/s or None (off; 0 or inf: off for that joint): while settling,
    any |qd_i| above it restarts the settle timer; ``settle_gate`` (>= 0; 0 or inf: off): while
    settling, any |tau_d_i - b_i| > max(settle_gate * rest_bound_i, settle_gate_floor_i) restarts
    it too; ``settle_gate_floor`` (n,) N*m or None (no floor); ``rest_only`` bool or (n,) bools
    (stored as (n,) bools): joint i fires through its rest band alone, never through the motion
    bounds (the low-pass channel, :func:`fit_low_pass_channel`; the C++
    ``StandstillConfig::rest_only``)."""

    motion: TimeVaryingThresholds
    rest_bound: np.ndarray
    rest_velocity: float = DEFAULT_REST_VELOCITY
    command_tolerance: np.ndarray | None = None
    settle_time: float = DEFAULT_SETTLE_TIME
    startup_time: float = -1.0
    baseline_time: float = DEFAULT_BASELINE_TIME
    drift_time: float = DEFAULT_DRIFT_TIME
    drift_gate: float = DEFAULT_DRIFT_GATE
    creep_velocity: np.ndarray | None = None
    settle_gate: float = 0.0
    settle_gate_floor: np.ndarray | None = None
    rest_only: bool | np.ndarray = False
    margin: float = field(default=STANDSTILL_MARGIN, kw_only=True)
    type: ClassVar[str] = "standstill"

    def __post_init__(self):
        self.rest_bound = np.asarray(self.rest_bound, float).reshape(-1)
        if self.rest_bound.size != self.motion.n_joints:
            raise InputError(f"rest_bound has {self.rest_bound.size} entries; expected {self.motion.n_joints}",
                             file=self.source)
        if self.command_tolerance is not None:
            self.command_tolerance = np.asarray(self.command_tolerance, float).reshape(-1)
        if self.creep_velocity is not None:
            self.creep_velocity = np.asarray(self.creep_velocity, float).reshape(-1)
        if self.settle_gate_floor is not None:
            self.settle_gate_floor = np.asarray(self.settle_gate_floor, float).reshape(-1)
        ro = np.asarray(self.rest_only, bool).reshape(-1)
        if ro.size not in (1, self.motion.n_joints):
            raise InputError(f"rest_only has {ro.size} entries; expected 1 or {self.motion.n_joints} (one per joint)",
                             file=self.source)
        self.rest_only = np.broadcast_to(ro, (self.motion.n_joints,)).copy()
        try:
            self.detector()  # the C++ config validates every field and names the first problem
        except ValueError as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(str(exc), file=self.source) from None

    @property
    def n_joints(self) -> int:
        return self.motion.n_joints

    @property
    def uses_command(self) -> bool:
        return self.command_tolerance is not None

    @property
    def uses_creep(self) -> bool:
        c = self.creep_velocity
        return c is not None and bool(np.any((c > 0) & np.isfinite(c)))

    @property
    def uses_settle_gate(self) -> bool:
        return bool(self.settle_gate > 0 and math.isfinite(self.settle_gate))

    @classmethod
    def fit(cls, runs, coulomb, *, commands=None, margin: float = STANDSTILL_MARGIN,
            settling_time: float | None = None, rest_velocity: float = DEFAULT_REST_VELOCITY,
            settle_time: float = DEFAULT_SETTLE_TIME, startup_time: float | None = None, baseline_time: float = DEFAULT_BASELINE_TIME,
            drift_time: float = DEFAULT_DRIFT_TIME, drift_gate: float = DEFAULT_DRIFT_GATE,
            reversal_velocity: float = DEFAULT_REVERSAL_VELOCITY, min_duration: int = 1,
            false_alarm_rate: float | None = None, rest_margin: float | None = None,
            creep_factor: float | None = DEFAULT_CREEP_FACTOR, settle_gate: float | None = DEFAULT_SETTLE_GATE,
            gate_floor_factor: float | None = DEFAULT_SETTLE_GATE_FLOOR,
            settle_gate_passes: int = SETTLE_GATE_PASSES, model: dict | None = None,
            observer: dict | None = None, filter: dict | None = None) -> "StandstillThresholds":
        """Fit on collision-free runs (:class:`~mbcd.detection.thresholds.Run` with tau_d, t,
        qd, qdd), some of which hold still (holds, the pauses of a program).

        ``coulomb`` fc (n,) N*m: the identified model's Coulomb coefficients (motion bounds
        near rest). ``commands``: per run (N, n) N*m (:func:`command_signal`) or None.
        ``settling_time`` s: the observer's (5 time constants). The baseline is captured
        ``settle_time`` s after the arm comes to rest from a motion, and ``startup_time`` s
        after the observer starts (default: settling_time + 0.1 s).
        ``false_alarm_rate`` (per hour): set the motion and rest bounds from the tail of the
        fit data instead of the margin rule. ``rest_margin``: the margin of the rest band
        (default ``margin``). ``creep_factor``: the creep velocity in units of the settled
        arm's velocity-noise ceiling of the fit runs (:func:`creep_velocity_from_noise`; None
        or 0: no creep rule). ``settle_gate``: in units of the rest band (None or 0: off); fitted
        in ``settle_gate_passes`` passes (module docstring), with the noise floor
        ``gate_floor_factor`` x :func:`rest_noise_sigma` of the first pass (N*m; None or 0: no
        floor; only with the gate on). Raises FitError when the runs hold still for
        less than 3 s in all (no rest band can be fitted)."""
        from .. import _core

        rs = _as_runs(runs)
        n = _check_runs(rs, settling_time, margin)
        cmds = _commands(commands, rs)
        # a rate is split equally between the motion bounds and the rest band
        fa = {} if false_alarm_rate is None else {"false_alarm_rate": 0.5 * float(false_alarm_rate)}
        motion = TimeVaryingThresholds.fit_friction_aware(
            rs, coulomb, margin=margin, reversal_velocity=reversal_velocity, settling_time=settling_time,
            min_duration=min_duration, model=model, observer=observer, filter=filter, **fa)
        if startup_time is None:
            startup_time = (settling_time or 0.0) + DEFAULT_STARTUP_EXTRA
        # the creep velocity from the velocity of the settled arm (samples independent of tau_d)
        noise = rest_velocity_noise(rs, None if cmds[0] is None else cmds, rest_velocity=rest_velocity,
                                    settle_time=settle_time)
        creep = creep_velocity_from_noise(noise, creep_factor, rest_velocity)
        # the rest band and the command tolerance depend on each other (a command change ends
        # the rest; the tolerance is a fraction of the band): a fixed point from a tight start
        has_cmd = cmds[0] is not None
        gate = float(settle_gate or 0.0)
        if not (gate >= 0):
            raise InputError(f"settle_gate {settle_gate!r}; expected a number >= 0 (0: off)")
        gated = gate > 0 and math.isfinite(gate)
        kf = float(gate_floor_factor or 0.0)
        if not (kf >= 0 and math.isfinite(kf)):
            raise InputError(f"gate_floor_factor {gate_floor_factor!r}; expected a finite number >= 0 (0: no floor)")
        floor = None  # settle_gate_floor (n,) N*m from the first pass's at-rest noise
        sigma = None
        passes = []  # rest_bound (n,) N*m after each gate pass
        gate_band = None  # the band the gate scales: none in the first pass
        tol = np.full(n, COMMAND_START_TOLERANCE) if has_cmd else None
        for p in range(max(2, int(settle_gate_passes)) if gated else 1):
            if p > 0:
                gate_band = rest_bound.copy()
                if p == 1:
                    sigma = rest_noise_sigma(gdevs)
                    floor = kf * sigma if kf > 0 and sigma.size == n and np.all(np.isfinite(sigma)) else None
            for _ in range(COMMAND_ITERATIONS if has_cmd else 1):
                devs, cmd_dev, rest_s, used, dt, gdevs = _rest_deviations(rs, cmds, motion, tol, rest_velocity, settle_time,
                                                                   startup_time, baseline_time, drift_time, drift_gate,
                                                                   min_duration, creep, gate if p > 0 else 0.0,
                                                                   gate_band, floor)
                if rest_s < MIN_REST_SECONDS:
                    raise NoRestError(f"the fit runs hold still for {rest_s:.2f} s after settling ({settle_time:.3g} s at "
                                   f"rest, |qd| <= {rest_velocity:g} rad/s, command unchanged); expected at least "
                                   f"{MIN_REST_SECONDS:g} s to set the rest band: add collision-free holds (the robot "
                                   "standing still) to the fit runs")
                D = np.vstack(devs)
                if false_alarm_rate is None:
                    rest_bound = (1.0 + (margin if rest_margin is None else rest_margin)) * np.abs(D).max(axis=0)
                else:
                    rest_bound, tail_info = _rest_bound_for_rate(devs, dt, 0.5 * false_alarm_rate, settling_time)
                rest_bound = np.maximum(rest_bound, 1e-9)
                if has_cmd:
                    tol = np.maximum(COMMAND_FRACTION * rest_bound, COMMAND_START_TOLERANCE)
            passes.append(rest_bound.tolist())
        info = {"scheme": "standstill", "rest_seconds": rest_s,
                "rest_runs": used,
                "rest_max_deviation": np.abs(D).max(axis=0).tolist(), "rest_std": D.std(axis=0).tolist(),
                "motion": motion.fit_info}
        if false_alarm_rate is None:
            info["rest_rule"] = "(1 + margin) max |tau_d - baseline| over the settled rest samples"
            info["rest_margin"] = float(margin if rest_margin is None else rest_margin)
        else:
            info["rest_rule"] = "tail fit of |tau_d - baseline| for the false-alarm rate"
            info["rest_tail"] = tail_info
        if has_cmd:
            info["command_rest_max_change"] = cmd_dev.tolist()
        info["rest_velocity_noise"] = {"rms": noise["rms"].tolist(), "max": noise["max"].tolist(),
                                       "seconds": noise["seconds"]}
        info["creep_factor"] = None if creep is None else float(creep_factor)
        info["settle_gate"] = gate if gated else None
        if gated:
            info["settle_gate_band"] = gate_band.tolist()
            info["rest_bound_passes"] = passes
            info["rest_noise_sigma"] = sigma.tolist()
            info["gate_floor_factor"] = kf if floor is not None else None
        return cls(motion, rest_bound, rest_velocity=float(rest_velocity), command_tolerance=tol, creep_velocity=creep,
                   settle_time=float(settle_time), startup_time=float(startup_time), baseline_time=float(baseline_time), drift_time=float(drift_time),
                   drift_gate=float(drift_gate), settle_gate=gate if gated else 0.0,
                   settle_gate_floor=floor if gated else None, margin=float(margin), min_duration=int(min_duration), model=model,
                   observer=observer, filter=filter, fit_info=info)

    # -- the C++ detector --------------------------------------------------------------
    def detector(self):
        """A fresh C++ :class:`mbcd._core.StandstillDetector`."""
        from .. import _core

        return _core.StandstillDetector(
            self.motion.detector(), self.rest_bound, rest_velocity=self.rest_velocity,
            command_tolerance=self.command_tolerance, settle_time=self.settle_time, startup_time=self.startup_time,
            baseline_time=self.baseline_time, drift_time=self.drift_time, drift_gate=self.drift_gate,
            min_duration=self.min_duration, creep_velocity=self.creep_velocity, settle_gate=self.settle_gate,
            settle_gate_floor=self.settle_gate_floor, rest_only=[bool(v) for v in self.rest_only])

    def _inputs(self, tau_d, t, qd, qdd, command, source):
        from .detector import _prepare

        if qd is None or qdd is None:
            raise InputError("standstill thresholds need qd and qdd of the run", file=source)
        tau_d, t = _prepare(tau_d, t, self.n_joints, source)
        x = np.ascontiguousarray(self.prefilter(tau_d, t))
        c = None
        if self.uses_command:
            if command is None:
                raise InputError("these standstill thresholds watch the robot's command (target current) and the "
                                 "run has none; expected a log with target currents (i_target) like the fit runs",
                                 file=source)
            c = np.ascontiguousarray(command, dtype=float)
        return x, t, np.ascontiguousarray(qd, dtype=float), np.ascontiguousarray(qdd, dtype=float), c

    def detect(self, tau_d, t, *, qd=None, qdd=None, command=None, rearm: bool = False, source=None):
        """Run the C++ detector: tau_d (N, n) N*m, qd (N, n) rad/s, qdd (N, n) rad/s^2, t (N,) s,
        command (N, n) N*m (:func:`command_signal`; needed when :attr:`uses_command`)."""
        from .detector import DetectionResult

        x, t, qd, qdd, c = self._inputs(tau_d, t, qd, qdd, command, source)
        events = self.detector().run(x, qd, qdd, t, c, rearm)
        return DetectionResult.from_core(events, t, self.n_joints)

    def trace(self, tau_d, t, *, qd, qdd, command=None, source=None):
        """(lower, upper, baseline) (N, n) N*m and mode (N,) (0 moving, 1 settling, 2 rest)."""
        x, t, qd, qdd, c = self._inputs(tau_d, t, qd, qdd, command, source)
        return self.detector().trace(x, qd, qdd, t, c)

    def bounds(self, qd, qdd, tau_d=None, t=None, command=None):
        """(lower, upper) N*m over a run, (N, n) each. The rest band depends on the estimate
        itself (its baseline), so tau_d and t are needed; without them, the motion bounds."""
        if tau_d is None or t is None:
            lo, up = self.motion.bounds(qd, qdd)
            # a rest-only joint: no bounds but the rest band, which needs the estimate
            return np.where(self.rest_only, -np.inf, lo), np.where(self.rest_only, np.inf, up)
        lo, up, _, _ = self.trace(tau_d, t, qd=qd, qdd=qdd, command=command)
        return lo, up

    channel = detector

    def to_dict(self) -> dict:
        d = self._header()
        m = self.motion.to_dict()
        d.update(motion={k: m[k] for k in ("lower0", "upper0", "upper_coef", "lower_coef", "reversal_velocity",
                                           "fitted_speed") if k in m},
                 rest_bound=[None if math.isinf(v) else float(v) for v in self.rest_bound],  # null: no band
                 rest_velocity=self.rest_velocity,
                 command=None if self.command_tolerance is None else "target_current",
                 command_tolerance=None if self.command_tolerance is None else self.command_tolerance.tolist(),
                 settle_time=self.settle_time, startup_time=self.startup_time, baseline_time=self.baseline_time,
                 drift_time=None if math.isinf(self.drift_time) else self.drift_time, drift_gate=self.drift_gate)
        if self.creep_velocity is not None:  # absent: off (files written before the creep rule)
            d["creep_velocity"] = [None if math.isinf(v) else float(v) for v in self.creep_velocity]
        if self.rest_only.all():  # absent: false (files written before it)
            d["rest_only"] = True
        elif self.rest_only.any():  # per joint
            d["rest_only"] = [bool(v) for v in self.rest_only]
        if self.uses_settle_gate:  # absent: off (files written before the settle gate)
            d["settle_gate"] = float(self.settle_gate)
            if self.settle_gate_floor is not None:  # absent: no floor (files written before it)
                d["settle_gate_floor"] = [None if math.isinf(v) else float(v) for v in self.settle_gate_floor]
        return d

    @classmethod
    def from_dict(cls, d: dict, common: dict) -> "StandstillThresholds":
        """From the JSON dict of :meth:`to_dict` (``common``: the shared header fields)."""
        m = d["motion"]
        u, lo = m["upper_coef"], m["lower_coef"]
        motion = TimeVaryingThresholds(m["lower0"], m["upper0"], [u["qd"], u["qdd"], u["reversal"]],
                                       [lo["qd"], lo["qdd"], lo["reversal"]],
                                       reversal_velocity=m.get("reversal_velocity", DEFAULT_REVERSAL_VELOCITY),
                                       fitted_speed=m.get("fitted_speed"),
                                       margin=common.get("margin", DEFAULT_MARGIN),
                                       min_duration=common.get("min_duration", 1))
        drift = d.get("drift_time")
        creep = d.get("creep_velocity")
        if creep is not None:
            creep = [math.inf if v is None else v for v in creep]
        floor = d.get("settle_gate_floor")
        if floor is not None:
            floor = [math.inf if v is None else v for v in floor]
        rest = [math.inf if v is None else v for v in d["rest_bound"]]
        return cls(motion, rest, rest_velocity=d.get("rest_velocity", DEFAULT_REST_VELOCITY),
                   command_tolerance=d.get("command_tolerance"), settle_time=d["settle_time"],
                   startup_time=d.get("startup_time", -1.0),
                   baseline_time=d.get("baseline_time", DEFAULT_BASELINE_TIME),
                   drift_time=math.inf if drift is None else drift, drift_gate=d.get("drift_gate", DEFAULT_DRIFT_GATE),
                   creep_velocity=creep, settle_gate=d.get("settle_gate") or 0.0, settle_gate_floor=floor,
                   rest_only=d.get("rest_only", False), **common)


def fit_low_pass_channel(runs, coulomb, f_cut: float = DEFAULT_LOW_PASS_CHANNEL, *,
                         settling_time: float | None = None, q: float = BUTTERWORTH_Q,
                         raw: "StandstillThresholds | None" = None,
                         min_narrowing: float = LOW_PASS_MIN_NARROWING, **fit_kw) -> "StandstillThresholds | None":
    """The standstill scheme's low-pass channel (:data:`DEFAULT_LOW_PASS_CHANNEL`): thresholds
    fitted (:meth:`StandstillThresholds.fit`, keywords ``fit_kw``) on the runs' tau_d through a
    2nd-order low-pass at ``f_cut`` Hz (quality factor ``q``), which they store as their
    pre-filter and apply at detection. The observer's ``settling_time`` (s) is lengthened by
    the filter's (:func:`mbcd.detection.bandpass.filter_settling_time`): the filter starts at
    the observer's first output, so the channel's start-up lasts as long as both transients.
    Its motion bounds are fitted with :data:`LOW_PASS_MOTION_MARGIN_FACTOR` times the margin
    (keyword ``margin``, default :data:`STANDSTILL_MARGIN`; the rest band keeps ``rest_margin``,
    default the margin itself). OR-fuse it with the raw channel
    (:func:`mbcd.detection.detect_multi`, MultiThresholds).

    With ``raw`` (the raw channel's StandstillThresholds), each joint keeps a rest band, and
    watches the motion, only where this channel's band is at most ``min_narrowing`` of the raw
    one (:func:`as_low_pass_channel`); None is returned when no joint keeps either (the channel
    would never fire). Without ``raw`` it is rest-only on every joint."""
    from .bandpass import filter_settling_time, filtered_runs, low_pass_spec

    if not (f_cut > 0 and math.isfinite(f_cut)):
        raise InputError(f"low-pass channel cut-off {f_cut!r} Hz; expected a finite number > 0")
    spec = low_pass_spec(f_cut, q)
    settle = float(settling_time or 0.0) + filter_settling_time(spec)
    thr = StandstillThresholds.fit(filtered_runs(runs, spec), coulomb, settling_time=settle, filter=spec,
                                   **low_pass_margins(fit_kw))
    return as_low_pass_channel(thr, raw, min_narrowing)


def low_pass_margins(fit_kw: dict) -> dict:
    """The keywords of :meth:`StandstillThresholds.fit` for the low-pass channel from those of
    its raw channel: the motion bounds' ``margin`` times :data:`LOW_PASS_MOTION_MARGIN_FACTOR`,
    the rest band's ``rest_margin`` (default the raw ``margin``, default :data:`STANDSTILL_MARGIN`)
    unchanged. Returns a new dict."""
    kw = dict(fit_kw)
    margin = kw.get("margin")
    margin = STANDSTILL_MARGIN if margin is None else float(margin)
    if kw.get("rest_margin") is None:
        kw["rest_margin"] = margin
    kw["margin"] = LOW_PASS_MOTION_MARGIN_FACTOR * margin
    return kw


def as_low_pass_channel(lp: "StandstillThresholds", raw: "StandstillThresholds | None" = None,
                        min_narrowing: float = LOW_PASS_MIN_NARROWING) -> "StandstillThresholds | None":
    """Standstill thresholds ``lp`` fitted on the low-passed estimate, made the scheme's low-pass
    channel. Without ``raw`` it is rest-only on every joint. With ``raw`` (the raw channel's
    thresholds), per joint:

    - **rest:** a rest band only where it is at most ``min_narrowing`` times the raw one
      (:data:`LOW_PASS_MIN_NARROWING`: the joints whose raw band white noise sets), +inf (no
      band) elsewhere;
    - **motion:** the channel's motion bounds only where their width (lower0..upper0) is at most
      ``min_narrowing`` times the raw one's, rest-only (:attr:`StandstillThresholds.rest_only`)
      elsewhere. Where white noise sets the raw motion band (velocity noise through L M(q): the
      virtual UR10e's joints 1-3, 0.25-0.33 of it with a model identified with its Stribeck term),
      the fused channels find a gentle push in motion a median 41 ms sooner (30-117 ms over the
      benchmark's 8 pushes); where the model's error sets it,
      the narrower band would only spend the margin.

    None when no joint keeps either (the channel would never fire). The fitted band, the ratios
    and the joints are kept in ``fit_info``. Changes and returns ``lp``."""
    n = lp.n_joints
    if raw is None:
        lp.rest_only = np.ones(n, bool)
        lp.fit_info["rest_only"] = "the low-pass channel watches the rest; in motion the raw channel does"
        return lp
    if not (0 < min_narrowing <= 1):
        raise InputError(f"min_narrowing {min_narrowing!r}; expected a fraction in (0, 1]")
    ratio = lp.rest_bound / raw.rest_bound
    keep = ratio <= min_narrowing
    m, rm = lp.motion, raw.motion
    motion_ratio = (m.upper0 - m.lower0) / (rm.upper0 - rm.lower0)
    watch = motion_ratio <= min_narrowing
    lp.fit_info.update(low_pass_fitted_rest_bound=lp.rest_bound.tolist(), low_pass_band_ratio=ratio.tolist(),
                       low_pass_motion_band_ratio=motion_ratio.tolist(),
                       low_pass_min_narrowing=float(min_narrowing),
                       rest_only="joints the low-pass channel watches at rest only; in motion the raw channel does")
    if not (keep.any() or watch.any()):
        return None
    lp.rest_bound = np.where(keep, lp.rest_bound, np.inf)
    lp.rest_only = ~watch
    return lp


def _rest_deviations(rs, cmds, motion, tol, rest_velocity, settle_time, startup_time, baseline_time, drift_time, drift_gate,
                     min_duration, creep=None, settle_gate=0.0, gate_band=None, gate_floor=None):
    """Trace every fit run with an unbounded rest band (but with ``settle_gate`` > 0, the gate
    scaled by ``gate_band`` (n,) N*m, the band of the previous pass, with the noise floor
    ``gate_floor`` (n,) N*m or None): the deviations tau_d - baseline of the
    settled rest samples of each run (list of (M_k, n), N*m), the largest command change seen
    at rest (n,), the rest time (s), the runs that hold still, their median sample period (s)
    and the settled rest samples of :func:`gate_deviation` of each run (list of (M_k, n), N*m)."""
    from .. import _core

    n = motion.n_joints
    band = np.full(n, np.inf)
    if settle_gate > 0 and gate_band is not None:
        # the gate scales the rest band; the drift gate then scales it too, as in the fitted
        # detector (the deviations stay within 1 / (1 + margin) of it, so it hardly closes)
        band = np.asarray(gate_band, float)
    else:
        settle_gate, gate_floor = 0.0, None
    probe = _core.StandstillDetector(motion.detector(), band, rest_velocity=rest_velocity,
                                     command_tolerance=tol, settle_time=settle_time, startup_time=startup_time,
                                     baseline_time=baseline_time,
                                     drift_time=drift_time, drift_gate=drift_gate, min_duration=min_duration,
                                     creep_velocity=creep, settle_gate=settle_gate, settle_gate_floor=gate_floor)
    devs, cmd_devs, rest_s, used, dts = [np.zeros((0, n))], [np.zeros((0, n))], 0.0, [], []
    gdevs = []
    for r, c in zip(rs, cmds):
        _, _, b, mode = probe.trace(np.ascontiguousarray(r.tau_d), r.qd, r.qdd, r.t, c)
        rest = mode == _REST
        if rest.sum() < 2:
            continue
        devs.append(r.tau_d[rest] - b[rest])
        gdevs.append(gate_deviation(r.tau_d, r.t, baseline_time)[rest])
        dts.append(float(np.median(np.diff(r.t))))
        rest_s += float(rest.sum()) * dts[-1]
        used.append(r.source)
        if c is not None:
            cmd_devs.append(_command_deviation(c, mode))
    cd = np.vstack(cmd_devs)
    return (devs, (cd.max(axis=0) if cd.size else np.zeros(n)), rest_s, used, (float(np.median(dts)) if dts else 0.0),
            gdevs)


def _command_deviation(c: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """|command - its value at the start of each rest period| over the settled rest samples."""
    out = []
    start = None
    for k, m in enumerate(mode):
        if m == 0:
            start = None
            continue
        if start is None:
            start = k
        if m == 2:
            out.append(np.abs(c[k] - c[start]))
    return np.array(out) if out else np.zeros((0, c.shape[1]))


def _rest_bound_for_rate(devs: list, dt: float, rate: float, settling_time):
    """Per-joint rest band for a false-alarm rate (per hour at rest) from the tail of
    |tau_d - baseline| of the settled rest samples of each run (:func:`mbcd.detection.tail.tail_bounds`,
    one-sided on the absolute deviation); returns (bound (n,), JSON-ready info)."""
    from .tail import tail_bounds

    res = tail_bounds([np.abs(d) for d in devs if len(d)], rate, dt=dt, sides="upper",
                      min_run_length_s=settling_time)
    return np.asarray(res.upper, float), res.to_dict()
