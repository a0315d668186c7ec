"""Live collision monitoring, independent of the source (issue 15): stream -> observer ->
detector -> events, one sample at a time.

:class:`Monitor` is fed :class:`mbcd.io.rtde_stream.StreamSample` objects (robot clock ``t``
s, q rad, qd rad/s, current A, target current A, or a torque N*m) by ``mbcd monitor`` (ur_rtde
or stdin), by :func:`monitor_log` (a recorded Log, for the offline equivalence) or by a ROS 2
node (README "ROS 2"). Per sample:

1. tau = K * current (the model's drive gains, eqs. 9-10) unless the sample has a torque;
   dt = t - t_prev; qdd = (qd - qd_prev) / dt (the causal difference of
   :func:`mbcd.detection.causal_acceleration`);
2. each channel's C++ observer ``step(q, qd, tau, dt)`` (the observers stored in THR.json),
   its pre-filter (C++ biquad) when the channel has one;
3. one ``step`` of the C++ fused detector (``mbcd._core.MultiDetector``, the one ``mbcd
   detect`` runs for a batch) over every channel's estimate, for any mix of static,
   time-varying and standstill-aware channels (with the command K * target current);
4. an event when the fused detector fires (``channel``: the channel that fired first); it
   re-arms (reset) at its first later sample where no channel has a joint beyond its bounds,
   as ``mbcd detect --rearm`` does: the events of a recording are those ``mbcd detect
   --rearm`` reports, at the same samples, one per excursion however many channels saw it.

Dropped samples: a time step of more than 1.5 nominal periods counts the missing samples as
dropped. qdd is never differentiated across a gap (the last value is held); the observers
integrate across a short gap with its true dt, and a gap longer than ``restart_gap`` s
restarts every channel (observers and detectors), as a new run.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..errors import InputError


@dataclass
class MonitorEvent:
    """A collision event: ``time`` s (robot clock), ``sample`` (0-based index in the stream),
    ``channel`` index and name, per crossing joint (1-based) the ``sign`` (+1 above the upper
    bound, -1 below the lower), ``magnitude`` (tau_d, N*m) and ``bound`` (N*m)."""

    time: float
    sample: int
    channel: int
    channel_name: str
    joints: list
    sign: dict
    magnitude: dict
    bound: dict

    def to_dict(self) -> dict:
        return {"time": self.time, "sample": self.sample, "channel": self.channel_name, "joints": self.joints,
                "sign": self.sign, "magnitude": self.magnitude, "bound": self.bound}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


class _Channel:
    """One observer + optional pre-filter of a thresholds channel (its bounds run in the
    Monitor's fused detector)."""

    def __init__(self, name, thr, observer, filt, source: int):
        # source: index of the channel whose observer this one shares (its own index if none:
        # the standstill scheme's low-pass channel filters the raw channel's estimate)
        self.name, self.thr, self.obs, self.filt, self.source = name, thr, observer, filt, source
        self.x = self.raw = None  # the last estimate after the pre-filter, and the observer's own

    def reset(self) -> None:
        self.obs.reset()
        if self.filt is not None:
            self.filt.reset()


@dataclass
class MonitorStats:
    samples: int = 0
    dropped: int = 0
    gaps: int = 0
    restarts: int = 0
    events: int = 0
    latencies: list = field(default_factory=list)


class Monitor:
    """The live loop's core (module docstring). ``thresholds``: a thresholds object
    (:func:`mbcd.detection.load_thresholds`), ``model``: its IdentifiedModel, ``rate`` Hz:
    the nominal sample rate (gaps, pre-filters)."""

    def __init__(self, thresholds, model, *, rate: float = 500.0, restart_gap: float = 0.1):
        from .. import _core
        from ..detection.bandpass import make_filter
        from ..detection.multi import MultiThresholds, channels_of
        from .channels import make_channel_observer
        from .schemes import _standstill_gains

        if not (rate > 0 and np.isfinite(rate)):
            raise InputError(f"sample rate {rate!r} Hz; expected a positive number")
        self.thr, self.im, self.rate = thresholds, model, float(rate)
        self.period = 1.0 / self.rate
        self.restart_gap = float(restart_gap)
        chans = channels_of(thresholds)
        names = list(thresholds.names) if isinstance(thresholds, MultiThresholds) else [
            (thresholds.observer or {}).get("kind", "tau_d")]
        robot = model.robot()
        self.n = thresholds.n_joints
        self.channels = []
        shared = {}  # observer identity -> index of the first channel that runs it
        for k, (name, c) in enumerate(zip(names, chans)):
            if not c.observer:
                raise InputError("the thresholds name no observer; expected a file written by `mbcd thresholds`",
                                 file=c.source or getattr(thresholds, "source", None))
            key = json.dumps(c.observer, sort_keys=True)
            src = shared.setdefault(key, k)
            obs = self.channels[src].obs if src != k else make_channel_observer(
                c.observer["kind"], robot, dict(c.observer.get("tuning") or {}), name)
            filt = make_filter(c.filter, self.rate, self.n) if c.filter else None
            self.channels.append(_Channel(name, c, obs, filt, src))
        self.det = _core.MultiDetector([c.channel() for c in chans])  # the C++ fused detector
        self.waiting = False  # after an event: until no channel has a joint beyond its bounds
        self._X = np.zeros((len(chans), self.n))
        self.K = None if model.drive_gains is None else np.asarray(model.drive_gains, float)
        self.uses_command = self.det.uses_command
        self.K_command = _standstill_gains(chans, model) if self.uses_command else None
        self.stats = MonitorStats()
        self.events: list[MonitorEvent] = []
        self._t = self._qd = None
        self._qdd = np.zeros(self.n)

    # ------------------------------------------------------------------ per sample
    def torque(self, s) -> np.ndarray:
        if s.tau is not None:
            return np.asarray(s.tau, float)
        if s.current is None:
            raise InputError("a sample has neither a torque nor motor currents; expected one")
        if self.K is None:
            raise InputError("the stream has motor currents but the model has no drive gains; expected a model "
                             "identified with --drive-gains")
        return s.current * self.K

    def command(self, s):
        if not self.uses_command:
            return None
        if s.i_target is None:
            raise InputError("these standstill thresholds watch the robot's command (target current) and the stream "
                             "has none; expected target currents (RTDE target_current, CSV i_target1..n)")
        K = self.K_command
        return np.asarray(s.i_target, float) * (1.0 if K is None else K)

    def step(self, s) -> list[MonitorEvent]:
        """Feed one sample; returns the events it raised (usually none)."""
        t = float(s.t)
        qd = np.asarray(s.qd, float)
        st = self.stats
        k = st.samples
        if self._t is None:
            dt, qdd = 0.0, np.zeros(self.n)
        else:
            dt = t - self._t
            if not dt > 0:
                raise InputError(f"time {t!r} s is not after the previous sample ({self._t!r} s); expected "
                                 "increasing time", row=k + 1, column="t")
            if dt > 1.5 * self.period:
                st.gaps += 1
                st.dropped += max(int(round(dt / self.period)) - 1, 1)
                qdd = self._qdd  # never differentiated across a gap
                if dt > self.restart_gap:
                    st.restarts += 1
                    for c in self.channels:
                        c.reset()
                    self.det.reset()
                    self.waiting = False
                    dt, qdd = 0.0, np.zeros(self.n)
            else:
                qdd = (qd - self._qd) / dt
        self._t, self._qd, self._qdd = t, qd, qdd
        q = np.asarray(s.q, float)
        tau = self.torque(s)
        cmd = self.command(s)
        for i, c in enumerate(self.channels):
            if c.source == i:  # each observer steps once; a channel sharing it comes after it
                c.raw = c.obs.step(q, qd, tau, dt)
            x = self.channels[c.source].raw
            if c.filt is not None:
                x = c.filt.step(x)
            c.x = x
            self._X[i] = x
        name = self.det.step(self._X, qd, qdd, t, cmd).name
        out = []
        if self.waiting:
            if name != "HELD_NON_FINITE" and not self.det.any_beyond:
                self.det.reset()
                self.waiting = False
        elif name == "DETECTED":
            out.append(self._event(k))
            self.waiting = True
        st.samples += 1
        if out:
            st.events += len(out)
            self.events.extend(out)
        return out

    def _event(self, k: int) -> MonitorEvent:
        from ..detection.detector import Event

        core = self.det.event
        e = Event.from_core(core).to_dict()
        i = int(core["channel"])
        return MonitorEvent(time=e["time"], sample=k, channel=i, channel_name=self.channels[i].name,
                            joints=e["joints"], sign=e["sign"], magnitude=e["magnitude"], bound=e["bound"])

    # ------------------------------------------------------------------ views
    def view(self) -> list:
        """Per channel (name, tau_d (n,), lower (n,), upper (n,)) at the last sample, N*m."""
        out = []
        for k, c in enumerate(self.channels):
            if c.x is None:
                continue
            lo, up = self.det.channel_bounds(k)
            out.append((c.name, np.asarray(c.x), np.asarray(lo), np.asarray(up)))
        return out

    def summary(self) -> dict:
        """{"samples", "dropped", "events", "latency_ms_p50", "latency_ms_p99"} (+ gaps, restarts)."""
        st = self.stats
        lat = np.asarray(st.latencies, float) * 1e3
        p = (lambda q: float(np.percentile(lat, q))) if lat.size else (lambda q: None)
        return {"samples": st.samples, "dropped": st.dropped, "events": st.events, "latency_ms_p50": p(50),
                "latency_ms_p99": p(99), "gaps": st.gaps, "restarts": st.restarts}


def monitor_log(thresholds, model, log, *, rate: Optional[float] = None) -> Monitor:
    """Feed a recorded Log through a :class:`Monitor` sample by sample (the offline side of the
    live/offline equivalence); ``rate`` default: from the log's median step."""
    from ..io.rtde_stream import StreamSample

    if rate is None:
        rate = 1.0 / float(np.median(np.diff(log.t)))
    m = Monitor(thresholds, model, rate=rate)
    # the torque column wins over K * current, as in mbcd detect (channels.read_runs) and the
    # stdin reader: one rule for every path
    cur, it, tau = log.current, log.i_target, log.tau
    for k in range(log.n_samples):
        m.step(StreamSample(float(log.t[k]), log.q[k], log.qd[k], None if cur is None else cur[k],
                            None if it is None else it[k], None if tau is None else tau[k]))
    return m


def load_monitor(thresholds_path, model_path=None, *, rate: float = 500.0) -> Monitor:
    """A Monitor for THR.json (and its model, or ``model_path``), checked as ``mbcd detect`` checks."""
    from ..detection import load_thresholds
    from .detect import check_observer, model_of

    thr = load_thresholds(thresholds_path)
    im = model_of(thr, model_path, thresholds_path)
    check_observer(thr, im, None, {}, thresholds_path)
    return Monitor(thr, im, rate=rate)


# ---------------------------------------------------------------------- the live loop
class EventCommand:
    """``--on-event CMD``: run ``CMD`` (a shell command) once per event without waiting for it;
    the event's JSON is in the environment variable ``MBCD_EVENT``. Finished commands are
    reaped as the loop goes on."""

    def __init__(self, command: str):
        self.command = command
        self.running: list = []
        self.started = 0

    def __call__(self, event: MonitorEvent) -> None:
        import os
        import subprocess

        self.reap()
        env = {**os.environ, "MBCD_EVENT": event.to_json()}
        self.running.append(subprocess.Popen(self.command, shell=True, env=env, stdin=subprocess.DEVNULL))
        self.started += 1

    def reap(self) -> None:
        self.running = [p for p in self.running if p.poll() is None]

    def wait(self, timeout: float = 5.0) -> None:
        for p in self.running:
            try:
                p.wait(timeout)
            except Exception:  # noqa: BLE001 - a hung command must not hang the monitor's exit
                p.kill()
        self.running = []


def run_monitor(monitor: Monitor, source, *, duration: Optional[float] = None, recorder=None,
                on_event=None, on_tick=None, tick: float = 0.25) -> Monitor:
    """Feed ``source`` (an iterable of StreamSample) through ``monitor`` until it ends or
    ``duration`` s of robot time have passed. ``recorder``: a StreamRecorder for every
    sample; ``on_event(event)`` per event; ``on_tick(monitor, rate_hz)`` every ``tick`` s of
    wall time (a live view). The latency of each sample (from reading it to its detector
    decision) goes to ``monitor.stats.latencies``."""
    import time

    perf = time.perf_counter
    lat = monitor.stats.latencies
    t_first = None
    next_tick, tick_count = perf() + tick, 0
    try:
        for s in source:
            events = monitor.step(s)
            lat.append(perf() - s.received)
            if recorder is not None:
                recorder.write(s)
            if events and on_event is not None:
                for e in events:
                    on_event(e)
            if t_first is None:
                t_first = s.t
            tick_count += 1
            if on_tick is not None and perf() >= next_tick:
                on_tick(monitor, tick_count / tick)
                tick_count, next_tick = 0, perf() + tick
            if duration is not None and s.t - t_first >= duration - 0.5 * monitor.period:
                break
    finally:
        if hasattr(source, "stop"):
            source.stop()
        if hasattr(source, "close"):
            source.close()
        if recorder is not None:
            recorder.close()
    return monitor


def build_served_run(nominal, *, trajectory=None, preset: str = "hold", duration: float = 10.0,
                     rate: float = 500.0, collisions=(), noise: bool = True, payload: Optional[float] = None,
                     seed: int = 0, keep: bool = True):
    """The virtual robot's run for ``mbcd serve`` (``keep``: every served sample, for --log): a reset stepper (the same request as
    ``mbcd simulate``) wrapped as a :class:`mbcd.sim.rtde_server.ServedRun`."""
    from ..sim.rtde_server import ServedRun
    from .simulate import virtual_run

    truth, vr, traj, colls = virtual_run(nominal, trajectory=trajectory, preset=preset, duration=duration,
                                         collisions=collisions, noise=noise, payload=payload, seed=seed)
    st = vr.stepper().reset(traj, duration, rate=rate, seed=seed, collisions=colls)
    meta = {"robot": nominal.name, "rate_hz": float(rate), "source": "mbcd serve (RTDE)",
            "drive_gains": truth.drive_gains.tolist(), "sim": {"preset": preset, "seed": seed,
                                                               "collisions": list(collisions)}}
    return ServedRun(st, 0.0 if payload is None else payload, keep=keep), meta


def check_loopback(host: str) -> str:
    """``host`` if it is a loopback address (127.0.0.0/8, ::1, localhost), else InputError."""
    import ipaddress
    import socket

    try:
        addr = ipaddress.ip_address(socket.gethostbyname(host))
    except (OSError, ValueError):
        raise InputError(f"--host {host!r} is not an address; expected a loopback address such as 127.0.0.1") from None
    if not addr.is_loopback:
        raise InputError(f"--host {host} is not a loopback address; the virtual robot serves on 127.0.0.0/8 only")
    return host
