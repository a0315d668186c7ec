"""Fit every threshold scheme on observer channels, and detect with the result (paper
section 3.4; issue 11).

Schemes (the bound's shape; orthogonal to the channels and their pre-filters):

- ``static``: constant per-joint bounds (:class:`mbcd.detection.StaticThresholds`);
- ``time-varying``: bounds growing with |qd|, |qdd| and near reversal, LP fit
  (:meth:`mbcd.detection.TimeVaryingThresholds.fit`);
- ``friction-aware``: the band of the moving samples, widened at rest by the model's Coulomb
  friction (:meth:`mbcd.detection.TimeVaryingThresholds.fit_friction_aware`);
- ``standstill``: friction-aware motion bounds plus a rest band around the settled estimate
  (:class:`mbcd.detection.standstill.StandstillThresholds`);
- ``auto`` (the default): ``standstill`` when every fit run carries the robot's command (the
  target currents a UR logs), else ``friction-aware`` (without the command a commanded start
  cannot be told from a push on a still arm).

The bound level is the margin rule (``margin``) or a target false-alarm rate
(``false_alarm_rate`` per hour, :mod:`mbcd.detection.tail`). :data:`DEFAULT_SCHEME` is the
one place that says which scheme is used when none is asked for.
"""
from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..errors import InputError
from .channels import Channel, estimates, model_path_identity, motion

#: threshold schemes, in the CLI's spelling; "auto": standstill when every fit run carries the
#: robot's command (target currents), else friction-aware
SCHEMES = ("auto", "static", "time-varying", "friction-aware", "standstill")
#: the scheme used when none is asked for: what measures best on the real UR10e at rest and in
#: motion (benchmarks/detection_real.py; README "Detection on the real UR10e")
DEFAULT_SCHEME = "auto"
_RATE_SCHEMES = ("static", "friction-aware", "standstill")
#: the detection-time Coulomb sign of the observers when none is asked for (:class:`FitOptions`):
#: the identified model's own. Measured (benchmarks/detection_real.py --friction,
#: benchmarks/detection.py --friction): no other sign is better on every measure. On the real
#: UR10e the velocity reads 0 at settled rest, so a dead band from its noise acts as the exact
#: sign (rest bands up to 3.9x wider, 3 leave-one-run-out false alarms); wider signs give the same
#: rest bands (with the standstill creep rule) but find the real pushes later. On the virtual
#: UR10e every other sign widens the wrists' rest bands and raises false alarms.
DEFAULT_DETECTION_FRICTION = "model"


@dataclass
class FitOptions:
    """How to fit: ``scheme`` (:data:`SCHEMES`), ``margin`` (relative widening; None: the
    library default) or ``false_alarm_rate`` (per hour), ``min_duration`` (samples), and for
    ``standstill`` ``rest_velocity`` (rad/s) and ``settle_time`` (s) (None: the defaults of
    :mod:`mbcd.detection.standstill`). ``friction_sign``: the Coulomb sign the observers
    evaluate the model's friction with at detection (one of
    :data:`mbcd.detection.standstill.DETECTION_FRICTION_SIGNS`; 'model': the identified sign;
    None: :data:`DEFAULT_DETECTION_FRICTION`), with ``friction_sign_velocity`` rad/s (None: for a
    dead band, derived from the fit runs' at-rest velocity noise). It is stored in the
    thresholds' observer tuning, so detection applies the sign the bounds were fitted with.
    ``creep_factor`` (standstill): the creep velocity in units of the settled arm's velocity
    noise ceiling (None: :data:`mbcd.detection.standstill.DEFAULT_CREEP_FACTOR`; 0: no creep
    rule, the baseline is captured settle_time s after the rest entry even while the arm creeps).
    ``settle_gate`` (standstill): while settling, |tau_d - baseline| beyond this fraction of the
    rest band restarts the settle timer (None: :data:`mbcd.detection.standstill.DEFAULT_SETTLE_GATE`;
    0: off); ``gate_floor_factor`` (standstill): the gate's noise floor in units of the fit runs'
    at-rest noise sigma of tau_d (None: :data:`mbcd.detection.standstill.DEFAULT_SETTLE_GATE_FLOOR`;
    0: no floor). ``low_pass_channel`` (standstill) Hz: each observer channel without a filter
    gets a second channel, its estimate low-passed at this cut-off, OR-fused with it (None:
    :data:`mbcd.detection.standstill.DEFAULT_LOW_PASS_CHANNEL`; 0: none)."""

    scheme: str = DEFAULT_SCHEME
    margin: Optional[float] = None
    false_alarm_rate: Optional[float] = None
    min_duration: int = 1
    rest_velocity: Optional[float] = None
    settle_time: Optional[float] = None
    friction_sign: Optional[str] = None
    friction_sign_velocity: Optional[float] = None
    creep_factor: Optional[float] = None
    settle_gate: Optional[float] = None
    gate_floor_factor: Optional[float] = None
    low_pass_channel: Optional[float] = None

    def check(self) -> None:
        from ..detection.standstill import DETECTION_FRICTION_SIGNS

        if self.scheme not in SCHEMES:
            raise InputError(f"--scheme is '{self.scheme}'; expected one of {', '.join(SCHEMES)}")
        if self.friction_sign is not None and self.friction_sign not in DETECTION_FRICTION_SIGNS:
            raise InputError(f"detection friction sign '{self.friction_sign}'; expected one of "
                             f"{', '.join(DETECTION_FRICTION_SIGNS)}")
        if self.margin is not None and self.false_alarm_rate is not None:
            raise InputError("--margin and --false-alarm-rate both set the bound level; expected one of them")
        if self.creep_factor is not None and not (self.creep_factor >= 0 and np.isfinite(self.creep_factor)):
            raise InputError(f"creep_factor {self.creep_factor!r}; expected a finite number >= 0 (0: no creep rule)")
        if self.settle_gate is not None and not (self.settle_gate >= 0 and np.isfinite(self.settle_gate)):
            raise InputError(f"settle_gate {self.settle_gate!r}; expected a finite number >= 0 (0: off)")
        if self.gate_floor_factor is not None and not (self.gate_floor_factor >= 0
                                                       and np.isfinite(self.gate_floor_factor)):
            raise InputError(f"gate_floor_factor {self.gate_floor_factor!r}; expected a finite number >= 0 "
                             "(0: no floor)")
        if self.low_pass_channel is not None and not (self.low_pass_channel >= 0
                                                      and np.isfinite(self.low_pass_channel)):
            raise InputError(f"--low-pass-channel {self.low_pass_channel!r}; expected a cut-off >= 0 Hz (0: none)")
        if self.false_alarm_rate is not None:
            if not (self.false_alarm_rate > 0 and np.isfinite(self.false_alarm_rate)):
                raise InputError(f"--false-alarm-rate {self.false_alarm_rate!r}; expected a rate > 0 per hour")
            if self.scheme not in _RATE_SCHEMES:
                raise InputError(f"--false-alarm-rate is not available for --scheme {self.scheme} (its LP fit "
                                 f"has no tail model); expected --scheme {', '.join(_RATE_SCHEMES)}, or --margin")
        if self.scheme not in ("standstill", "auto"):
            given = _standstill_tunings(self)
            if given:
                raise InputError(f"{' and '.join(given)} tune the standstill scheme; expected --scheme standstill")


def _standstill_tunings(options: FitOptions) -> list:
    """The CLI names of the standstill-only options that ``options`` sets."""
    return [o for o, v in (("--rest-velocity", options.rest_velocity), ("--settle-time", options.settle_time),
                           ("--creep-factor", options.creep_factor), ("--settle-gate", options.settle_gate),
                           ("--gate-floor", options.gate_floor_factor),
                           ("--low-pass-channel", options.low_pass_channel)) if v is not None]


@dataclass
class RateSummary:
    """A predicted false-alarm rate of a fit (from its fit_info): ``part`` (e.g. "motion",
    "rest"), the rate asked and the predicted total (per hour) with its ``ci`` interval at
    ``ci_level``, and the fit's warnings."""

    channel: str
    part: str
    asked: float
    predicted: float
    ci: tuple
    ci_level: float
    warnings: list = field(default_factory=list)


@dataclass
class ChannelFit:
    name: str
    thresholds: object
    settling_time: float


@dataclass
class FitResult:
    """``thresholds``: what to write (one channel's thresholds, or a MultiThresholds);
    ``channels`` per-channel fits; ``runs`` the number of fit runs."""

    thresholds: object
    channels: list
    runs: int
    scheme: str = ""
    notes: list = field(default_factory=list)

    def rates(self) -> list[RateSummary]:
        return [r for c in self.channels for r in rate_summaries(c.thresholds, c.name)]


def rate_summaries(thr, name: str = "") -> list[RateSummary]:
    """The predicted rates recorded in a fit's ``fit_info`` (empty for margin fits)."""
    info = thr.fit_info or {}
    parts = [("motion", info.get("motion") or {}), ("rest", info.get("rest_tail") or {})] \
        if info.get("scheme") == "standstill" else [("bounds", info)]
    out = []
    for part, d in parts:
        if "predicted_rate" not in d:
            continue
        ci = d.get("predicted_rate_ci") or [np.nan, np.nan]
        out.append(RateSummary(name, part, float(d.get("false_alarm_rate", np.nan)), float(d["predicted_rate"]),
                               (float(ci[0]), float(ci[1])), float(d.get("ci_level", 0.95)),
                               list(d.get("warnings") or [])))
    return out


def _accepts(fn, keyword: str) -> bool:
    try:
        return keyword in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def _drive_gains(im, logs) -> Optional[np.ndarray]:
    """K (n,) N*m/A of the standstill command K * i_target: the model's, else the logs' own."""
    if im.drive_gains is not None:
        return np.asarray(im.drive_gains, float)
    k = (logs[0][1].meta or {}).get("drive_gains")
    return None if k is None else np.asarray(k, float)


def _commands(logs, K):
    from ..detection.standstill import command_signal

    cmds = [command_signal(log, K) for _, log in logs]
    return None if all(c is None for c in cmds) else cmds


def _fit_one(channel: Channel, runs, commands, im, options: FitOptions, model_id: dict, low_pass: bool = False):
    """One channel's thresholds; ``low_pass``: the standstill scheme's low-pass channel (its
    margins: :func:`mbcd.detection.standstill.low_pass_margins`)."""
    from ..detection import StaticThresholds, TimeVaryingThresholds

    kw = dict(settling_time=channel.settling_time, min_duration=options.min_duration, model=model_id,
              observer=channel.identity(), filter=channel.spec.filter)
    if options.margin is not None:
        kw["margin"] = options.margin
    s = options.scheme
    if s == "static":
        fit, args = StaticThresholds.fit, ()
    elif s == "time-varying":
        fit, args = TimeVaryingThresholds.fit, ()
    elif s == "friction-aware":
        fit, args = TimeVaryingThresholds.fit_friction_aware, (im.friction["fc"],)
    else:
        from ..detection.standstill import StandstillThresholds

        fit, args = StandstillThresholds.fit, (im.friction["fc"],)
        kw["commands"] = commands
        kw.update({k: v for k, v in (("rest_velocity", options.rest_velocity),
                                      ("settle_time", options.settle_time),
                                      ("creep_factor", options.creep_factor),
                                      ("settle_gate", options.settle_gate),
                                      ("gate_floor_factor", options.gate_floor_factor)) if v is not None})
    if options.false_alarm_rate is not None:
        if not _accepts(fit, "false_alarm_rate"):
            raise InputError(f"--false-alarm-rate: this version of the {s} fit ({fit.__qualname__}) takes no "
                             "false_alarm_rate yet; expected --margin for now")
        kw["false_alarm_rate"] = options.false_alarm_rate
    if low_pass and s == "standstill":
        from ..detection.standstill import low_pass_margins

        kw = low_pass_margins(kw)
    with warnings.catch_warnings():  # the tail fit's warnings are kept in fit_info (rate_summaries)
        warnings.simplefilter("ignore")
        return fit(runs, *args, **kw)


def fit_channels(channels: Sequence[Channel], logs, im, model_path, options: FitOptions,
                 progress=None) -> FitResult:
    """Fit ``options.scheme`` on collision-free ``logs`` ((path, Log) pairs) for each channel.

    ``im``: the IdentifiedModel (Coulomb fc for friction-aware / standstill, drive gains for the
    standstill command); ``progress``: called once per run after its observers ran. One
    channel gives its thresholds; several give a :class:`mbcd.detection.multi.MultiThresholds`."""
    from ..detection import Run
    from ..detection.multi import MultiThresholds

    options.check()
    if options.scheme == "auto":
        return _fit_auto(channels, logs, im, model_path, options, progress)
    channels = with_detection_friction(channels, logs, im, options)
    notes, companions = [], {}
    if options.scheme == "standstill":
        channels, companions = _with_low_pass(channels, logs, options, notes)
    need_motion = options.scheme != "static"
    per_channel = [[] for _ in channels]
    for path, log in logs:
        qd, qdd = motion(log) if need_motion else (None, None)
        first = (log.meta.get("rows") or [1])[0]
        for runs, ch, tau_d in zip(per_channel, channels, estimates(channels, log)):
            x = _filtered(tau_d, log.t, ch.spec.filter)
            runs.append(Run(x, log.t, qd, qdd, source=path, first_row=first))
        if progress is not None:
            progress()
    commands, K = None, None
    if options.scheme == "standstill":
        K = _drive_gains(im, logs)
        commands = _commands(logs, K)
    model_id = model_path_identity(im, model_path)
    from ..detection.standstill import LOW_PASS_MIN_NARROWING, as_low_pass_channel

    fits, fitted = [], {}
    for ch, runs in zip(channels, per_channel):
        thr = _fit_one(ch, runs, commands, im, options, model_id, low_pass=ch.name in companions)
        if ch.name in companions:  # a low-pass channel: on the joints it narrows
            parent = companions[ch.name]
            thr = as_low_pass_channel(thr, fitted[parent])
            if thr is None:
                notes.append(f"scheme standstill: no low-pass channel for {parent}: it narrows no joint's rest band or "
                             f"motion band to {LOW_PASS_MIN_NARROWING:g} of the raw channel's (sensor noise does not "
                             "set them)")
                continue
        if commands is not None:  # what the standstill command is, for a controller (export-cpp)
            thr.fit_info["command_signal"] = {"signal": "drive_gains * i_target", "unit": "N*m",
                                              "drive_gains": None if K is None else K.tolist()}
        fitted[ch.name] = thr
        fits.append(ChannelFit(ch.name, thr, ch.settling_time))
    out = fits[0].thresholds if len(fits) == 1 else MultiThresholds([f.thresholds for f in fits],
                                                                     [f.name for f in fits])
    return FitResult(out, fits, len(logs), options.scheme, notes)


def _with_low_pass(channels: Sequence[Channel], logs, options: FitOptions, notes: list) -> tuple:
    """The standstill scheme's channels: each unfiltered one followed by its low-pass channel
    (:func:`mbcd.workflow.channels.with_low_pass_channels`; the same observer, so it runs once),
    and {low-pass channel name: its raw channel's name}. Runs sampled too slowly for the cut-off
    (below 2.5 x it) get none, with a note, unless the cut-off was asked for: then they are
    refused."""
    from ..detection.standstill import DEFAULT_LOW_PASS_CHANNEL
    from .channels import ChannelSpec, with_low_pass_channels

    asked = options.low_pass_channel is not None
    f = DEFAULT_LOW_PASS_CHANNEL if not asked else float(options.low_pass_channel)
    if not f:
        return list(channels), {}
    path, slowest = max(logs, key=lambda pl: pl[1].dt)
    rate = 1.0 / slowest.dt
    if rate < 2.5 * f:
        msg = (f"no low-pass channel: the run is sampled at {rate:.4g} Hz, and a {f:g} Hz low-pass needs at least "
               f"{2.5 * f:.4g} Hz")
        if asked:
            raise InputError(f"--low-pass-channel {f:g}: {msg}; expected a lower cut-off or --low-pass-channel 0",
                             file=path)
        notes.append(f"scheme standstill: {msg} ({path})")
        return list(channels), {}
    by_name = {c.name: c for c in channels}
    out, companions = [], {}
    for spec in with_low_pass_channels([c.spec for c in channels], f):
        if spec.name in by_name:
            out.append(by_name[spec.name])
        else:  # the low-pass channel of an unfiltered one: its observer and tuning
            parent = by_name[ChannelSpec(spec.kind, spec.tuning).name]
            out.append(Channel(spec, parent.tuning, parent.observer))
            companions[spec.name] = parent.name
    return out, companions


def detection_friction(logs, options: FitOptions) -> Optional[dict]:
    """The observer tuning keys of the detection-time Coulomb sign of ``options`` for the fit
    ``logs`` ((path, Log) pairs), or None (the model's own sign)."""
    from ..detection.standstill import (DEFAULT_REST_VELOCITY, DEFAULT_SETTLE_TIME,
                                        detection_friction_sign)

    kind = options.friction_sign or DEFAULT_DETECTION_FRICTION
    return detection_friction_sign(
        kind, [log for _, log in logs], velocity=options.friction_sign_velocity,
        rest_velocity=options.rest_velocity or DEFAULT_REST_VELOCITY,
        settle_time=options.settle_time or DEFAULT_SETTLE_TIME)


def with_detection_friction(channels: Sequence[Channel], logs, im, options: FitOptions) -> list[Channel]:
    """The channels with their observers rebuilt on the model with the detection-time Coulomb
    sign of ``options`` (:func:`detection_friction`), recorded in each channel's tuning (and so
    in the thresholds' observer identity); unchanged when it is the model's own sign."""
    from .channels import make_channel_observer

    keys = detection_friction(logs, options)
    if keys is None:
        return list(channels)
    out = []
    for ch in channels:
        tuning = {**ch.tuning, **keys}
        out.append(Channel(ch.spec, tuning, make_channel_observer(ch.spec.kind, im.robot(), tuning,
                                                                  f"--observer {ch.name}")))
    return out


def _fit_auto(channels, logs, im, model_path, options: FitOptions, progress) -> FitResult:
    """The default scheme: standstill when every run carries the command and the runs hold
    still long enough, else friction-aware (with a note saying why)."""
    from dataclasses import replace

    from ..detection.standstill import NoRestError

    cmds = _commands(logs, _drive_gains(im, logs))
    if cmds is not None and all(c is not None for c in cmds):
        try:
            return fit_channels(channels, logs, im, model_path, replace(options, scheme="standstill"), progress)
        except NoRestError as exc:
            if _standstill_tunings(options):  # asked for standstill tunings: say why there is no standstill fit
                raise
            note = f"scheme auto: friction-aware, not standstill: {exc}"
    else:
        note = ("scheme auto: friction-aware, not standstill: the runs carry no target currents (i_target), so a "
                "commanded start could not be told from a push on a still arm")
    res = fit_channels(channels, logs, im, model_path, replace(options, scheme="friction-aware"), progress)
    res.notes.append(note)
    return res


def _filtered(tau_d, t, spec):
    from ..detection import apply_filter

    return apply_filter(tau_d, t, spec) if spec else tau_d


@dataclass
class DetectOutcome:
    """A detection run: ``result`` (DetectionResult; events' ``channel`` index into
    ``names``), per channel the ``estimates`` (N, n) N*m (unfiltered) and ``thresholds``, the
    run's ``qd``/``qdd`` and standstill ``command`` (or None)."""

    result: object
    names: list
    thresholds: list
    estimates: list
    qd: np.ndarray
    qdd: np.ndarray
    command: Optional[np.ndarray]
    multi: bool

    def channel_first_times(self) -> list:
        """s per channel when it first fired (None: never); a single channel: the result's."""
        if not self.multi:
            return [self.result.first_time]
        return [None if np.isnan(v) else float(v) for v in self.result.channel_times]


def detect_log(thr, im, log, path, *, rearm: bool = False) -> DetectOutcome:
    """Run every channel's observer (as stored in ``thr``) on ``log`` and detect, OR-fused
    across channels. ``im``: the IdentifiedModel the thresholds were fitted with."""
    from ..detection.multi import MultiThresholds, channels_of
    from ..detection.standstill import command_signal
    from .channels import ChannelSpec, make_channel_observer

    chans = channels_of(thr)
    names = list(thr.names) if isinstance(thr, MultiThresholds) else [
        (thr.observer or {}).get("kind", "tau_d")]
    built = []
    for name, c in zip(names, chans):
        if not c.observer:
            raise InputError("the thresholds name no observer; expected a file written by `mbcd thresholds`",
                             file=c.source or thr.source)
        spec = ChannelSpec(c.observer["kind"], dict(c.observer.get("tuning") or {}), c.filter)
        built.append(Channel(spec, spec.tuning, make_channel_observer(spec.kind, im.robot(), spec.tuning, name)))
    if log.n_joints != thr.n_joints:
        raise InputError(f"the run has {log.n_joints} joints; the thresholds are for {thr.n_joints}", file=path)
    tau_ds = estimates(built, log)
    qd, qdd = motion(log)
    command = None
    if any(getattr(c, "uses_command", False) for c in chans):
        command = command_signal(log, _standstill_gains(chans, im))
    if isinstance(thr, MultiThresholds):
        res = thr.detect(tau_ds, log.t, qd=qd, qdd=qdd, command=command, rearm=rearm, source=path)
    elif thr.type == "standstill":
        res = thr.detect(tau_ds[0], log.t, qd=qd, qdd=qdd, command=command, rearm=rearm, source=path)
    else:
        res = thr.detect(tau_ds[0], log.t, qd=qd, qdd=qdd, rearm=rearm, source=path)
    return DetectOutcome(res, names, chans, tau_ds, qd, qdd, command, isinstance(thr, MultiThresholds))


def _standstill_gains(chans, im):
    """K of the command the standstill fit used (recorded in fit_info), else the model's."""
    for c in chans:
        k = ((c.fit_info or {}).get("command_signal") or {}).get("drive_gains")
        if k is not None:
            return np.asarray(k, float)
    return None if im.drive_gains is None else np.asarray(im.drive_gains, float)
