"""Stages 4-5 of a virtual-robot study: observers on collision-free runs, thresholds of
several schemes fitted on them (:func:`fit_detection`, :func:`fit_scheme`), and detection
scored against the simulator's contact flag (:func:`evaluate_detection`).

Scheme types (name -> ``(type, observers[, false-alarm rate per hour])``, as in
:mod:`mbcd.workflow.config`): ``static`` (one observer, constant bounds), ``multi`` (static
bounds of several observers, OR-fused), ``bandpass`` (unfiltered + band-pass channel of one
observer), ``time_varying``, ``friction_aware`` (one observer) and ``standstill`` (one observer: its
raw channel and, by default, its low-pass channel, OR-fused as ``mbcd thresholds`` fits them)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ...detection.standstill import DEFAULT_LOW_PASS_CHANNEL

#: scheme types whose bounds do not depend on the motion (no qd, qdd needed)
_STATIC = ("static", "multi")


@dataclass(frozen=True)
class SchemeSpec:
    """``type`` (module docstring), the ``observers`` it runs, a target ``false_alarm_rate``
    per hour (None: the margin rule)."""

    type: str
    observers: tuple
    false_alarm_rate: Optional[float] = None

    @classmethod
    def of(cls, entry) -> "SchemeSpec":
        """From a config entry ``(type, observers[, rate])``."""
        if isinstance(entry, SchemeSpec):
            return entry
        return cls(entry[0], tuple(entry[1]), entry[2] if len(entry) > 2 else None)


def make_study_observer(spec, model_robot, dt: Optional[float] = None):
    """The observer ``spec`` = (kind, tuning) on ``model_robot``; with ``dt`` (s), smo and kalman
    are tuned for that sample time."""
    from ...observers import make_observer

    kind, tuning = spec
    tuning = dict(tuning)
    if dt is not None and kind in ("smo", "kalman"):
        tuning["dt"] = dt
    return make_observer(kind, model_robot, **tuning)


@dataclass
class ObserverFit:
    """One observer over the collision-free fit logs: its ``estimates`` (N, n) N*m per log, the
    wall time ``seconds`` of those runs (C++ loop of step()) over ``samples`` samples, and
    ``settling_time`` (s, 5 time constants of its tuning, or None)."""

    name: str
    kind: str
    tuning: dict
    observer: object
    estimates: list
    seconds: float
    samples: int
    settling_time: Optional[float]

    @property
    def us_per_sample(self) -> float:
        """Table 3: mean µs per estimate."""
        return self.seconds / self.samples * 1e6


def observe_fit_logs(name: str, spec, model_robot, logs, dt: Optional[float] = None) -> ObserverFit:
    """Run observer ``name`` (spec (kind, tuning)) over ``logs``, timed."""
    obs = make_study_observer(spec, model_robot, dt)
    t0 = time.perf_counter()
    est = [obs.run(log) for log in logs]
    seconds = time.perf_counter() - t0
    return ObserverFit(name, spec[0], dict(spec[1]), obs, est, seconds, sum(log.n_samples for log in logs),
                       obs.settling_time)


@dataclass
class SchemeFit:
    """A scheme fitted on collision-free logs: ``channels`` [(observer name, thresholds)];
    ``run(log, est)`` detects on a log (rearmed: every excursion counts), ``est`` caching the
    observers' estimates of that log; ``grace`` s after a contact in which an event still
    belongs to it."""

    scheme: str
    type: str
    obs_names: list
    channels: list
    settling: dict
    observers: dict
    margin: float
    min_duration: int
    rate: Optional[float] = None
    drive_gains: Optional[np.ndarray] = None
    min_grace: float = 0.3

    @property
    def grace(self) -> float:
        """The slowest observer of the scheme needs ~5 time constants to decay after a long,
        large contact (e.g. NDOB beta = 5: 1 s); ``min_grace`` (0.3 s) at least for a short impact."""
        return max(self.min_grace, max((s or 0.0) for s in self.settling.values()))

    def command(self, log):
        """The standstill scheme's command, K_identified * i_target (N*m)."""
        from ...detection.standstill import command_signal

        return command_signal(log, self.drive_gains)

    def estimates(self, log, est: dict | None = None) -> dict:
        est = {} if est is None else est
        for o in self.obs_names:
            if o not in est:
                est[o] = self.observers[o].run(log)
        return est

    def run(self, log, est: dict | None = None):
        """Events over ``log`` (DetectionResult). ``est``: cached estimates per observer."""
        from ...detection import causal_acceleration, detect_multi

        est = self.estimates(log, est)
        chans = [(thr, est[o]) for o, thr in self.channels]
        qd, qdd = (None, None) if self.type in _STATIC else (log.qd, causal_acceleration(log.t, log.qd))
        command = self.command(log) if self.type == "standstill" else None
        if len(chans) == 1:
            thr, e = chans[0]
            if self.type == "standstill":
                return thr.detect(e, log.t, qd=qd, qdd=qdd, command=command, rearm=True)
            return thr.detect(e, log.t, qd=qd, qdd=qdd, rearm=True)
        return detect_multi(chans, log.t, qd=qd, qdd=qdd, command=command, rearm=True)


def _fit_channels(spec: SchemeSpec, o: str, runs, settling, kw, coulomb, commands, band, low_pass) -> list:
    from ...detection import StaticThresholds, TimeVaryingThresholds, fit_two_channels
    from ...detection.standstill import StandstillThresholds, fit_low_pass_channel

    t = spec.type
    if t in _STATIC:
        return [(o, StaticThresholds.fit(runs, settling_time=settling, **kw))]
    if t == "bandpass":
        slow, fast = fit_two_channels(runs, f_low=band[0], f_high=band[1], settling_time=settling, **kw)
        return [(o, slow), (o, fast)]
    if t == "time_varying":
        return [(o, TimeVaryingThresholds.fit(runs, settling_time=settling, **kw))]
    if t == "friction_aware":
        return [(o, TimeVaryingThresholds.fit_friction_aware(runs, coulomb, settling_time=settling, **kw))]
    if t == "standstill":  # the raw channel and (low_pass Hz > 0) its low-pass channel, as mbcd thresholds'
        raw = [(o, StandstillThresholds.fit(runs, coulomb, commands=commands, settling_time=settling, **kw))]
        if not low_pass:
            return raw
        lp = fit_low_pass_channel(runs, coulomb, low_pass, commands=commands, settling_time=settling,
                                  raw=raw[0][1], **kw)
        return raw if lp is None else raw + [(o, lp)]
    raise ValueError(t)


def fit_scheme(name: str, entry, model_robot, logs, observer_specs: dict, *, margin: float, min_duration: int,
               dt: Optional[float] = None, coulomb=None, drive_gains=None, band=(1.0, 20.0),
               fit_est: dict | None = None, min_grace: float = 0.3,
               low_pass: float | None = DEFAULT_LOW_PASS_CHANNEL) -> SchemeFit:
    """Scheme ``name`` (``entry``: :class:`SchemeSpec` or its config tuple) fitted on the
    collision-free ``logs``. ``observer_specs``: observer name -> (kind, tuning); ``dt``: the
    sample time smo and kalman are tuned for (None: their defaults); ``coulomb`` (n,) N*m the
    model's fc (friction-aware, standstill); ``drive_gains`` K of the standstill command;
    ``band`` Hz of the band-pass channel; ``fit_est`` {observer: [estimate per log]} shared by
    schemes fitted on the same logs (filled here); ``min_grace`` s: the shortest grace after a contact;
    ``low_pass`` Hz: the cut-off of a standstill scheme's low-pass channel
    (:func:`mbcd.detection.standstill.fit_low_pass_channel`; 0 or None: the raw channel only)."""
    from ...detection import Run, causal_acceleration

    spec = SchemeSpec.of(entry)
    observers = {o: make_study_observer(observer_specs[o], model_robot, dt) for o in spec.observers}
    settling = {o: obs.settling_time for o, obs in observers.items()}
    fit_est = {} if fit_est is None else fit_est
    for o in spec.observers:
        if o not in fit_est:
            fit_est[o] = [observers[o].run(lg) for lg in logs]
    kw = dict(margin=margin, min_duration=min_duration)
    if spec.false_alarm_rate is not None:
        kw["false_alarm_rate"] = spec.false_alarm_rate
    fit = SchemeFit(name, spec.type, list(spec.observers), [], settling, observers, margin, min_duration,
                    spec.false_alarm_rate, None if drive_gains is None else np.asarray(drive_gains, float), min_grace)
    commands = [fit.command(lg) for lg in logs] if spec.type == "standstill" else None
    for o in spec.observers:
        if spec.type in _STATIC:
            runs = [Run(e, lg.t, source=f"fit {i}") for i, (e, lg) in enumerate(zip(fit_est[o], logs))]
        else:
            runs = [Run(e, lg.t, qd=lg.qd, qdd=causal_acceleration(lg.t, lg.qd), source=f"fit {i}")
                    for i, (e, lg) in enumerate(zip(fit_est[o], logs))]
        fit.channels += _fit_channels(spec, o, runs, settling[o], kw, coulomb, commands, band, low_pass)
    return fit


@dataclass
class DetectionFit:
    """Every scheme of a study fitted on the same collision-free logs: ``observers`` (name ->
    :class:`ObserverFit`) and ``schemes`` (name -> :class:`SchemeFit`)."""

    observers: dict
    schemes: dict
    logs: int = 0
    seconds: float = 0.0


def fit_detection(model_robot, logs, schemes: dict, observer_specs: dict, *, margin: float, min_duration: int,
                  dt: Optional[float] = None, coulomb=None, drive_gains=None, band=(1.0, 20.0),
                  min_grace: float = 0.3, progress=None) -> DetectionFit:
    """Observers (each timed over the ``logs``: Table 3) and the thresholds of every scheme of
    ``schemes`` (name -> config entry) fitted on the collision-free ``logs``;
    ``progress(fraction)`` after each observer. Arguments as :func:`fit_scheme`."""
    used = [o for o in observer_specs if any(o in SchemeSpec.of(e).observers for e in schemes.values())]
    obs_fits = {}
    for i, o in enumerate(used):
        obs_fits[o] = observe_fit_logs(o, observer_specs[o], model_robot, logs, dt)
        if progress is not None:
            progress((i + 1) / len(used))
    fit_est = {o: f.estimates for o, f in obs_fits.items()}
    fits = {name: fit_scheme(name, entry, model_robot, logs, observer_specs, margin=margin,
                             min_duration=min_duration, dt=dt, coulomb=coulomb, drive_gains=drive_gains,
                             band=band, fit_est=fit_est, min_grace=min_grace)
            for name, entry in schemes.items()}
    return DetectionFit(obs_fits, fits, len(logs), float(sum(lg.t[-1] - lg.t[0] for lg in logs)))


@dataclass
class Evaluation:
    """A scheme on a set of logs: per log the scores of :func:`mbcd.detection.evaluate_run`
    (``runs``) and their :func:`mbcd.detection.summarize` (``summary``)."""

    summary: dict
    runs: list = field(default_factory=list)


def evaluate_log(fit: SchemeFit, log, est: dict | None = None, *, truth=None, merge_gap: float = 0.0):
    """(DetectionResult, evaluate_run scores) of ``fit`` on ``log`` with the scheme's grace;
    ``truth``: the log whose contact flag and times to score against (e.g. the 1 kHz log a
    decimated ``log`` came from)."""
    from ...detection import evaluate_run

    res = fit.run(log, est)
    ref = log if truth is None else truth
    return res, evaluate_run(res, ref.t, ref.collision, merge_gap=merge_gap, grace=fit.grace)


def evaluate_detection(fit: SchemeFit, logs, est_cache: dict | None = None, truth=None,
                       merge_gap: float = 0.0) -> Evaluation:
    """:func:`evaluate_log` over ``logs``; ``est_cache`` {log index: {observer: estimate}};
    ``truth``: the logs to score against, one per log (onsets and delays from the true 1 kHz
    contact flag, not from the first 100 Hz sample that happens to see it)."""
    from ...detection import summarize

    evs = []
    for i, lg in enumerate(logs):
        cache = None if est_cache is None else est_cache.setdefault(i, {})
        evs.append(evaluate_log(fit, lg, cache, truth=None if truth is None else truth[i], merge_gap=merge_gap)[1])
    return Evaluation(summarize(evs), evs)
