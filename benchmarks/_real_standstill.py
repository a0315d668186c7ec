"""Standstill-aware detection on the real UR10e (issue 11), used by detection_real.py.

- **False alarms by leave-one-run-out** over every shared collision-free unloaded run (holds
  p1..p5, the harmonic runs, the 2019 moves, the jointwise runs), the program-end stop and
  what follows excluded: each run is checked with thresholds fitted on all the others.
- **Real pushes** (``collision/ur-20_01_22-push_pose_2.csv``): onsets labelled from the motor
  current alone (:func:`mbcd.detection.onsets.label_push_onsets`); the detector runs over the
  whole log with rearm, and for each push the first event at or after its onset (and before
  the next) is reported, beside the first crossing of eq. 38 (K(i_target - i)) through its
  own static bounds fitted on the same runs. The first push is seen from the log start; for
  pushes 2-6 the detector is restarted 1 s before the onset (a robot that stops at the first
  detection is restarted before it is pushed again); events between that restart and the onset
  are counted (the arm may still relax from the previous push).
- **Detection-time friction sign** (:func:`friction_robot`): the observers evaluate the
  identified model's Coulomb term fc s(qd) on the measured velocity; the variants compared
  replace s at detection only (the model is identified as always): ``model`` (its own sign),
  ``dead_band`` (0 for |qd_i| < v_db,i, v_db from the at-rest velocity noise of the free runs,
  :func:`mbcd.detection.standstill.detection_friction_sign`), ``dead_band:V``, ``smooth:V``
  (tanh(qd / V)), ``exact``.
- **Semi-synthetic sensitivity**: a known torque pulse (cosine rise over ``rise`` s, held
  0.5 s) added to one joint's measured torque of a held-out free run (the current, tau/K: the
  drives answer a push on a held arm with torque, the feed-forward i_target is unchanged), at
  rest (holds p1..p5, at 5 s) and in motion (40sec/50sec_12harm at 10, 25 and 40 s); delay
  from the pulse start against amplitude (an event before the pulse, a false alarm of the run,
  is reported by the leave-one-run-out part), and the smallest amplitude whose median delay
  over the cases is within 100 ms.
- **Creep rule** (``creep`` of :func:`fit`, :func:`loro`, :func:`sensitivity`): the standstill
  fits' creep_factor (None: the library default; 0: off); :func:`loro` also reports when each
  left-out run's baseline was first captured.
"""
from __future__ import annotations

import numpy as np

from mbcd.detection import Run, StaticThresholds, TimeVaryingThresholds, causal_acceleration
from mbcd.detection.onsets import label_push_onsets
from mbcd.detection.multi import MultiThresholds, channels_of
from mbcd.detection.standstill import (DEFAULT_LOW_PASS_CHANNEL, StandstillThresholds, command_signal,
                                       fit_low_pass_channel)
from mbcd.io import read_ur31
from mbcd.observers import current_estimate, make_observer

_I = "identification_data/"
FREE = {**{f"p{k}": f"validation_data/ur-20_01_17-p{k}.csv" for k in range(1, 6)},
        **{n: f"{_I}ur-20_02_{n}.csv" for n in (
            "10-30sec_12harm", "05-20sec_12harm", "05-20sec_8harm", "06-20sec_10harm", "06-20sec_5harm",
            "10-20sec_7harm", "12-40sec_12harm", "12-50sec_12harm", "19_14harm50sec", "19_15harm50sec")},
        **{n: f"{_I}ur-{n}.csv" for n in ("19_09_27-15_11_06", "19_10_01-13_51_41", "19_10_01-14_04_13",
                                         "19_10_01-14_04_41", "19_12_23_free", "20_01_31-unload")},
        **{f"joint_{j}": f"jointwise_motion/ur-20_01_22-joint_{j}.csv" for j in range(1, 7)}}
PUSH = "collision/ur-20_01_22-push_pose_2.csv"
SCHEMES = ("static", "friction-aware", "standstill", "standstill R=1/h")
AMPLITUDES = (2.0, 5.0, 10.0, 20.0)  # N*m
RISES = (0.05, 0.3)                  # s
PULSE_HOLD = 0.5                     # s
RESTART = 1.0                        # s: the monitor restarts this long before pushes 2-6
WITHIN = 0.1                         # s: "found within 100 ms"
LOW_PASS = DEFAULT_LOW_PASS_CHANNEL  # Hz, the standstill scheme's low-pass channel (0: none; --low-pass-channel)


def _program_stop(log) -> int:
    dq = np.linalg.norm(np.diff(log.qd, axis=0), axis=1)
    return int(np.argmax(dq)) + 1


def load(data, K):
    """name -> (log, k1): the free runs (cut before the program stop) and the push log."""
    out = {}
    for name, f in FREE.items():
        log = read_ur31(data / f, drive_gains=K)
        k1 = log.t.size if name.startswith("p") else _program_stop(log) - 1
        out[name] = (log, k1)
    return out


def _estimate(obs, log, K):
    return current_estimate(log.i_target, log.current, K) if obs is None else obs.run(log)


def run_of(obs, log, k1, K, name):
    td = _estimate(obs, log, K)
    qdd = causal_acceleration(log.t, log.qd)
    sl = slice(0, k1)
    return Run(td[sl], log.t[sl], log.qd[sl], qdd[sl], source=name), command_signal(log, K)[sl]


def fit(scheme, runs, cmds, fc, settle, creep=None, gate=None, floor=None, low_pass=None):
    """``creep``: the standstill fit's creep_factor (None: the library default; 0: off);
    ``gate``: its settle_gate (None: the library default; 0: off); ``floor``: its
    gate_floor_factor (None: the library default; 0: no floor); ``low_pass``: the cut-off (Hz)
    of the standstill scheme's low-pass channel, fused by OR with the raw one as
    ``mbcd thresholds`` does (None: :data:`LOW_PASS`, the library default unless a sweep sets it;
    0: the raw channel only)."""
    rs = list(runs)
    if scheme == "static":
        return StaticThresholds.fit(rs, margin=0.1)
    if scheme == "friction-aware":
        return TimeVaryingThresholds.fit_friction_aware(rs, fc, margin=0.1)
    fa = {"false_alarm_rate": 1.0} if scheme.endswith("R=1/h") else {}
    if creep is not None:
        fa["creep_factor"] = creep
    if gate is not None:
        fa["settle_gate"] = gate
    if floor is not None:
        fa["gate_floor_factor"] = floor
    raw = StandstillThresholds.fit(rs, fc, commands=list(cmds), settling_time=settle, **fa)  # its default margin
    f = LOW_PASS if low_pass is None else float(low_pass)
    if not f:
        return raw
    lp = fit_low_pass_channel(rs, fc, f, commands=list(cmds), settling_time=settle, raw=raw, **fa)
    return raw if lp is None else MultiThresholds([raw, lp], ["raw", f"low-pass {f:g} Hz"])


def detect(thr, run, cmd, rearm=True):
    if isinstance(thr, MultiThresholds):
        return thr.detect([run.tau_d] * len(thr.channels), run.t, qd=run.qd, qdd=run.qdd, command=cmd, rearm=rearm)
    kw = {"command": cmd} if isinstance(thr, StandstillThresholds) else {}
    return thr.detect(run.tau_d, run.t, qd=run.qd, qdd=run.qdd, rearm=rearm, **kw)


def loro(runs: dict, fc, settle, schemes=SCHEMES, creep=None, capture=None, gate=None, floor=None) -> dict:
    """scheme -> {run: [event times from the run start, s]} with thresholds fitted on the others.
    ``capture``: a dict, filled with {run: s from the run start when the standstill detector first
    captured its baseline (None: never)} (the start-up settling, with or without the creep rule).
- **Settle gate** (``gate`` of :func:`fit`, :func:`loro`, :func:`sensitivity`): the standstill
  fits' settle_gate (None: the library default; 0: off); ``floor`` its gate_floor_factor."""
    out = {s: {} for s in schemes}
    names = list(runs)
    for n in names:
        others = [runs[m] for m in names if m != n]
        for s in schemes:
            thr = fit(s, [r for r, _ in others], [c for _, c in others], fc, settle, creep, gate, floor)
            r, c = runs[n]
            out[s][n] = [round(float(e.time - r.t[0]), 3) for e in detect(thr, r, c).events]
            if capture is not None and s == "standstill":
                mode = channels_of(thr)[0].trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)[3]
                k = np.flatnonzero(mode == 2)
                capture[n] = None if not k.size else round(float(r.t[k[0]] - r.t[0]), 3)
    return out


def pushes(data, K, obs, thresholds: dict, eq38_thr) -> dict:
    log = read_ur31(data / PUSH, drive_gains=K)
    ons = label_push_onsets(log.t, log.current * K)
    t0 = log.t[0]
    td = _estimate(obs, log, K)
    run = Run(td, log.t, log.qd, causal_acceleration(log.t, log.qd), source=PUSH)
    e38 = current_estimate(log.i_target, log.current, K)
    cmd = command_signal(log, K)
    per = {}
    for name, thr in [*thresholds.items(), ("eq. 38, static", eq38_thr)]:
        rows, early = [], []
        for i, o in enumerate(ons):
            # the monitor (re)started RESTART s before the onset (at the log start for the first)
            k0 = 0 if i == 0 else int(np.searchsorted(log.t, o.time - RESTART))
            nxt = ons[i + 1].time if i + 1 < len(ons) else np.inf
            sl = slice(k0, None)
            if name.startswith("eq. 38"):
                ev = eq38_thr.detect(e38[sl], log.t[sl], rearm=True).events
            else:
                r = Run(run.tau_d[sl], run.t[sl], run.qd[sl], run.qdd[sl], source=PUSH)
                ev = detect(thr, r, cmd[sl]).events
            times = [e.time for e in ev]
            hit = [x for x in times if o.time <= x < nxt]
            rows.append(None if not hit else round(1000 * (hit[0] - o.time)))
            early.append(len([x for x in times if x < o.time]))
        per[name] = {"delay_ms": rows, "events_before_onset": early}
    return {"onsets": [{"t": round(o.time - t0, 3), "joint": o.joint + 1, "peak_Nm": round(o.peak, 1)} for o in ons],
            "schemes": per}


def _pulse(t, t0, amp, rise):
    s = t - t0
    f = np.zeros_like(t)
    up = (s >= 0) & (s < rise)
    f[up] = 0.5 - 0.5 * np.cos(np.pi * s[up] / rise)
    f[(s >= rise) & (s < rise + PULSE_HOLD)] = 1.0
    return amp * f


def sensitivity(runs_logs: dict, runs: dict, obs, K, fc, settle, schemes=("static", "friction-aware", "standstill"),
                creep=None, gate=None, floor=None) -> dict:
    """scheme -> {"rest"|"moving": {joint: {amp: [delays ms or None]}}, "smallest_within_100ms": ...}."""
    cases = {"rest": [(f"p{k}", 5.0) for k in range(1, 6)],
             "moving": [(n, tt) for n in ("12-40sec_12harm", "12-50sec_12harm") for tt in (10.0, 25.0, 40.0)]}
    names = list(runs)
    out = {}
    for s in schemes:
        res = {}
        thr_cache = {}
        for phase, lst in cases.items():
            res[phase] = {}
            for j in range(6):
                res[phase][j + 1] = {}
                for amp in AMPLITUDES:
                    for rise in RISES:
                        key = f"{amp:g} N*m, rise {rise:g} s"
                        delays = []
                        for n, tt in lst:
                            if n not in thr_cache:
                                others = [runs[m] for m in names if m != n]
                                thr_cache[n] = fit(s, [r for r, _ in others], [c for _, c in others], fc, settle,
                                                   creep, gate, floor)
                            log, k1 = runs_logs[n]
                            t_on = log.t[0] + tt
                            cur = log.current.copy()
                            cur[:, j] += _pulse(log.t, t_on, amp, rise) / K[j]
                            pl = _with_current(log, cur, K)
                            r, c = run_of(obs, pl, k1, K, n)
                            ev = [e.time for e in detect(thr_cache[n], r, c).events]
                            hit = [x for x in ev if x >= t_on]
                            delays.append(None if not hit else round(1000 * (hit[0] - t_on)))
                        res[phase][j + 1][key] = delays
        # smallest amplitude whose median delay over the cases of a phase is <= 100 ms
        small = {}
        for phase in cases:
            small[phase] = {}
            for j in range(1, 7):
                small[phase][j] = {}
                for rise in RISES:
                    ok = [amp for amp in AMPLITUDES
                          if np.median([np.inf if d is None else d
                                        for d in res[phase][j][f"{amp:g} N*m, rise {rise:g} s"]]) <= 1000 * WITHIN]
                    small[phase][j][f"rise {rise:g} s"] = min(ok) if ok else None
        out[s] = {"delays_ms": res, "smallest_within_100ms_Nm": small}
    return out


def _with_current(log, current, K):
    """The log with another motor current (A) and tau = K i (N*m)."""
    from dataclasses import replace

    return replace(log, current=current, tau=current * np.asarray(K, float))


def friction_robot(model, variant: str, free_logs, K):
    """(robot, tuning keys) of a detection-time friction ``variant`` (module docstring):
    ``model``, ``dead_band`` (derived from the settled rest samples of ``free_logs``, (log, k1)
    pairs, each cut at k1, with their commands K i_target), ``dead_band:V``, ``smooth:V`` (V rad/s)
    or ``exact``."""
    from mbcd.detection.standstill import detection_friction_sign
    from mbcd.workflow.channels import friction_robot as apply

    kind, _, v = variant.partition(":")
    runs = [_Cut(log, k1) for log, k1 in free_logs]
    cmds = [command_signal(log, K)[:k1] for log, k1 in free_logs]
    keys = detection_friction_sign(kind, runs, cmds, velocity=float(v) if v else None)
    return apply(model.robot(), keys or {}), keys


class _Cut:
    """t and qd of a log up to k1 (what detection_friction_sign reads)."""

    def __init__(self, log, k1):
        self.t, self.qd = log.t[:k1], log.qd[:k1]
