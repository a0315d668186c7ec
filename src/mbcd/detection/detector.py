"""Detection results and runs of the C++ detectors (paper section 3.4).

The per-sample detectors live in the C++ core (``mbcd._core.StaticThresholdDetector``,
``TimeVaryingThresholdDetector``, ``StandstillDetector``, ``MultiDetector``;
cpp/include/mbcd/detection/). This
module turns their events into :class:`Event` / :class:`DetectionResult` and runs several
channels fused by OR (:func:`detect_multi`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import first_non_increasing
from ..errors import InputError


@dataclass
class Event:
    """A detected collision.

    ``time`` s (the log's own time base) and ``sample`` (0-based row of the run) where the
    event fired; ``first_joint`` 0-based; ``channel`` that fired first (multi-detector);
    per joint (n,): ``joint_time`` s (NaN: the joint never crossed during this event),
    ``sign`` (+1 above the upper bound, -1 below the lower, 0 none), ``value`` tau_d N*m at
    the joint's crossing, ``bound`` N*m the bound crossed."""

    time: float
    sample: int
    first_joint: int
    channel: int
    joint_time: np.ndarray
    sign: np.ndarray
    value: np.ndarray
    bound: np.ndarray

    @property
    def joints(self) -> list[int]:
        """0-based joints that crossed at the event's sample."""
        return [int(i) for i in np.flatnonzero(self.joint_time == self.time)]

    def to_dict(self) -> dict:
        """JSON-ready; joints are 1-based as the user sees them."""
        return {
            "time": float(self.time), "sample": int(self.sample), "channel": int(self.channel),
            "first_joint": int(self.first_joint) + 1,
            "joints": [j + 1 for j in self.joints],
            "sign": {str(j + 1): int(self.sign[j]) for j in range(self.sign.size) if self.sign[j] != 0},
            "magnitude": {str(j + 1): float(self.value[j]) for j in range(self.value.size) if self.sign[j] != 0},
            "bound": {str(j + 1): float(self.bound[j]) for j in range(self.bound.size) if self.sign[j] != 0},
            "joint_time": {str(j + 1): (None if np.isnan(v) else float(v)) for j, v in enumerate(self.joint_time)},
        }

    @classmethod
    def from_core(cls, d: dict) -> "Event":
        return cls(float(d["time"]), int(d["sample"]), int(d["first_joint"]), int(d["channel"]),
                   np.asarray(d["joint_time"], float).copy(), np.asarray(d["sign"], int).copy(),
                   np.asarray(d["value"], float).copy(), np.asarray(d["bound"], float).copy())


@dataclass
class DetectionResult:
    """Events of one run; ``t`` (N,) s of the run, ``n`` joints."""

    events: list[Event]
    t: np.ndarray
    n: int
    channel_times: np.ndarray | None = field(default=None)

    @classmethod
    def from_core(cls, events, t, n) -> "DetectionResult":
        return cls([Event.from_core(e) for e in events], np.asarray(t, float), int(n))

    @property
    def detected(self) -> bool:
        return bool(self.events)

    @property
    def first_time(self) -> float | None:
        """s, time of the first event (None when nothing was detected)."""
        return self.events[0].time if self.events else None

    @property
    def joint_times(self) -> np.ndarray:
        """(n,) s: when each joint first crossed during the first event (NaN: never); cf. Tables 4, 5."""
        return self.events[0].joint_time.copy() if self.events else np.full(self.n, np.nan)

    def to_dict(self) -> dict:
        """``{"detected", "first_time", "joints": {"1": s | None, ...}, "events": [...]}`` (CLI --json)."""
        jt = self.joint_times
        return {"detected": self.detected, "first_time": self.first_time,
                "joints": {str(j + 1): (None if np.isnan(v) else float(v)) for j, v in enumerate(jt)},
                "events": [e.to_dict() for e in self.events]}


def _prepare(tau_d, t, n: int, source=None):
    tau_d = np.ascontiguousarray(np.atleast_2d(np.asarray(tau_d, float)))
    t = np.ascontiguousarray(np.asarray(t, float).reshape(-1))
    if tau_d.shape[1] != n:
        raise InputError(f"tau_d has {tau_d.shape[1]} columns; the thresholds have {n} joints", file=source)
    if tau_d.shape[0] != t.size:
        raise InputError(f"tau_d has {tau_d.shape[0]} rows but t has {t.size} samples", file=source)
    return tau_d, t


def causal_acceleration(t, qd) -> np.ndarray:
    """qdd (N, n) rad/s^2 by a backward difference of qd (rad/s) over t (s): the value an
    online detector has at each sample (row 0: 0)."""
    t = np.asarray(t, float).reshape(-1)
    qd = np.atleast_2d(np.asarray(qd, float))
    out = np.zeros_like(qd)
    dt = np.diff(t)
    k = first_non_increasing(t)
    if k is not None:
        raise InputError(f"time {t[k]!r} s is not after the previous sample; expected increasing time",
                         row=k + 1, column="t")
    out[1:] = np.diff(qd, axis=0) / dt[:, None]
    return out


def detect_multi(channels, t, *, qd=None, qdd=None, command=None, rearm: bool = False,
                 source=None) -> DetectionResult:
    """OR-fusion of several channels in the C++ ``MultiDetector`` (section 3.4's conclusion;
    Haddadin et al. 2008), any mix of static, time-varying and standstill-aware channels.

    ``channels``: list of ``(thresholds, tau_d)`` with tau_d (N, n) N*m of the observer that
    set those thresholds (each channel's pre-filter is applied). qd (N, n) rad/s and qdd
    (N, n) rad/s^2: needed for time-varying and standstill channels (zeros otherwise);
    ``command`` (N, n) N*m: the robot's command (:func:`mbcd.detection.standstill.command_signal`),
    needed when a standstill channel watches it. The events' ``channel`` is the index of the
    channel that fired first; with ``rearm`` one event per excursion of the fused detector
    (an excursion seen by several channels is one event). ``channel_times`` (K,) s gives
    when each channel fired during the first event (NaN: never)."""
    from .. import _core

    if not channels:
        raise InputError("no detection channel given", file=source)
    t = np.ascontiguousarray(np.asarray(t, float).reshape(-1))
    n = channels[0][0].n_joints
    cores, xs = [], []
    for thr, tau_d in channels:
        x, _ = _prepare(tau_d, t, n, source)
        xs.append(np.ascontiguousarray(thr.prefilter(x, t)))
        cores.append(thr.channel())
    if qd is None or qdd is None:
        if any(thr.type == "standstill" for thr, _ in channels):
            raise InputError("standstill thresholds need qd and qdd of the run", file=source)
        qd = np.zeros((t.size, n)) if qd is None else qd
        qdd = np.zeros((t.size, n)) if qdd is None else qdd
    qd, qdd = np.ascontiguousarray(qd, dtype=float), np.ascontiguousarray(qdd, dtype=float)
    det = _core.MultiDetector(cores)
    if det.uses_command and command is None:
        raise InputError("these standstill thresholds watch the robot's command (target current) and the run has "
                         "none; expected a log with target currents (i_target) like the fit runs", file=source)
    c = None if command is None or not det.uses_command else np.ascontiguousarray(command, dtype=float)
    events = det.run(xs, qd, qdd, t, command=c, rearm=rearm)
    res = DetectionResult.from_core(events, t, n)
    # when each channel first fired: the multi-detector records it, since every channel keeps
    # stepping after the fused event; a rearmed run has reset it, so read it off one plain run
    if rearm:
        det.run(xs, qd, qdd, t, command=c, rearm=False)
    res.channel_times = np.array([det.channel_time(k) for k in range(len(cores))])
    return res
