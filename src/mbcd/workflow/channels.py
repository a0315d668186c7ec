"""Runs and observer channels (paper sections 2.2 and 3.4).

A **channel** is one disturbance observer with one tuning, optionally followed by a pre-filter
of its estimate (the band-pass channel of Ho and Song 2013 / Haddadin et al. 2008,
:mod:`mbcd.detection.bandpass`). Several channels fused by OR is the paper's conclusion
(section 3.4). A channel is written ``KIND`` or ``KIND:key=value,key=value``:

- ``KIND``: an observer kind of :func:`mbcd.observers.make_observer` (momentum, ndob, smo,
  kalman, fdyn, ...);
- ``key=value``: a tuning keyword of make_observer (``gain`` 1/s, ``beta`` 1/s, ``cutoff``
  rad/s, ``time_constant`` s, ...; ``-`` and ``_`` are the same in keys); a per-joint value is
  written ``a/b/c/...`` (one number per joint);
- ``band=F_LOW:F_HIGH`` (Hz): band-pass the estimate (not an observer keyword);
- ``low_pass=F`` (Hz): low-pass the estimate (2nd-order Butterworth; the standstill scheme's
  low-pass channel, :func:`with_low_pass_channels`).

E.g. ``ndob:beta=5``, ``momentum:gain=30,band=1:20``, ``momentum:low_pass=20``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..errors import InputError

#: which observer kinds take each of the CLI's shared tuning options (--gain, --beta, ...)
SHARED_TUNING = {"gain": ("momentum",), "beta": ("ndob",), "cutoff": ("fdyn", "direct"),
                 "time_constant": ("smo", "kalman")}
FILTER_KEYS = ("band", "low_pass")
#: tuning keys that are not make_observer keywords but the Coulomb sign the channel's observer
#: evaluates its model's friction with (:func:`mbcd.detection.standstill.detection_friction_sign`;
#: absent: the identified model's own sign)
FRICTION_KEYS = ("friction_sign", "friction_sign_velocity")
#: tuning keys derived from the fit runs, not written by the user (left out of a channel's name)
DERIVED_KEYS = ("dt", "q_ref", *FRICTION_KEYS)


def _number(text: str, where: str):
    """'30' -> 30.0; '30/30/20' -> [30.0, 30.0, 20.0]."""
    try:
        vals = [float(x) for x in text.split("/")]
    except ValueError:
        raise InputError(f"{where}: '{text}' is not a number; expected a number or per-joint numbers a/b/c/...") \
            from None
    return vals[0] if len(vals) == 1 else vals


def parse_band(text: str, where: str = "--band-pass") -> dict:
    """'F_LOW:F_HIGH' (Hz) -> a band-pass filter spec (:func:`mbcd.detection.band_pass_spec`)."""
    from ..detection import band_pass_spec

    parts = text.split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"{where} '{text}': expected F_LOW:F_HIGH in Hz, e.g. 1:20") from None
    if not (0 < lo < hi and np.isfinite(hi)):
        raise InputError(f"{where} '{text}': expected 0 < F_LOW < F_HIGH (Hz)")
    return band_pass_spec(lo, hi)


def parse_low_pass(text: str, where: str = "low_pass") -> dict:
    """'F' (Hz) -> a low-pass filter spec (:func:`mbcd.detection.low_pass_spec`)."""
    from ..detection import low_pass_spec

    try:
        f = float(text)
    except ValueError:
        raise InputError(f"{where} '{text}': expected a cut-off in Hz, e.g. 20") from None
    if not (f > 0 and np.isfinite(f)):
        raise InputError(f"{where} '{text}': expected a cut-off > 0 Hz")
    return low_pass_spec(f)


def with_low_pass_channels(specs: Sequence[ChannelSpec], f_cut: float) -> list[ChannelSpec]:
    """``specs`` and, after each channel without a filter, the same observer low-passed at
    ``f_cut`` Hz (the standstill scheme's low-pass channel,
    :data:`mbcd.detection.standstill.DEFAULT_LOW_PASS_CHANNEL`), unless the user gave it."""
    from ..detection import low_pass_spec

    out = list(specs)
    names = {s.name for s in specs}
    for s in specs:
        if s.filter:
            continue
        lp = ChannelSpec(s.kind, dict(s.tuning), low_pass_spec(f_cut))
        if lp.name not in names:
            out.insert(out.index(s) + 1, lp)
            names.add(lp.name)
    return out


def _fmt(v) -> str:
    if isinstance(v, (list, tuple, np.ndarray)):
        return "/".join(f"{float(x):g}" for x in v)
    return f"{float(v):g}" if isinstance(v, (int, float)) else str(v)


@dataclass
class ChannelSpec:
    """One channel as the user wrote it: observer ``kind``, its ``tuning`` (make_observer
    keywords) and an optional pre-filter spec ``filter`` (band-pass or low-pass)."""

    kind: str
    tuning: dict = field(default_factory=dict)
    filter: Optional[dict] = None

    @property
    def name(self) -> str:
        """Canonical text, e.g. ``ndob:beta=5`` or ``momentum:gain=30,band=1:20``."""
        items = [f"{k}={_fmt(v)}" for k, v in sorted(self.tuning.items()) if k not in DERIVED_KEYS]
        if self.filter and self.filter.get("kind") == "low_pass":
            items.append(f"low_pass={self.filter['f_cut']:g}")
        elif self.filter:
            items.append(f"band={self.filter['f_low']:g}:{self.filter['f_high']:g}")
        return self.kind + (":" + ",".join(items) if items else "")


def parse_channel(text: str) -> ChannelSpec:
    """``KIND[:key=value,...]`` (module docstring) -> :class:`ChannelSpec`."""
    where = f"--observer '{text}'"
    kind, sep, rest = text.strip().partition(":")
    if not kind:
        raise InputError(f"{where}: no observer kind; expected KIND or KIND:key=value,... (e.g. ndob:beta=5)")
    tuning, filt = {}, None
    for item in (rest.split(",") if sep else []):
        key, eq, value = item.strip().partition("=")
        key = key.strip().replace("-", "_")
        if not eq or not key or not value.strip():
            raise InputError(f"{where}: '{item}' is not key=value; expected KIND:key=value,key=value "
                             "(e.g. ndob:beta=5)")
        if key in tuning or (key in FILTER_KEYS and filt is not None):
            raise InputError(f"{where}: '{key}' is given twice or with another filter; expected each key once "
                             "and at most one of band=, low_pass=")
        if key == "band":
            filt = parse_band(value.strip(), f"{where}: band")
        elif key == "low_pass":
            filt = parse_low_pass(value.strip(), f"{where}: low_pass")
        else:
            tuning[key] = _number(value.strip(), f"{where}: {key}")
    return ChannelSpec(kind.strip(), tuning, filt)


def channel_specs(observers: Sequence[str], shared: dict, *, band: Optional[dict] = None,
                  two_channel: bool = False) -> list[ChannelSpec]:
    """The channels of ``--observer`` texts (default: one momentum observer).

    ``shared``: the CLI's shared tuning options that were given (gain, beta, cutoff,
    time_constant): each goes to every channel of a kind that takes it (:data:`SHARED_TUNING`;
    a kind not listed there takes them all) unless the channel sets that key itself; an option
    no channel takes is refused. ``band``: a band-pass spec for every channel without its own
    filter. ``two_channel``: each observer gives an unfiltered channel and a band-passed one
    (Haddadin et al. 2008; needs ``band``)."""
    specs = [parse_channel(o) for o in (observers or ["momentum"])]
    for key, value in shared.items():
        takers = [s for s in specs if s.kind in SHARED_TUNING.get(key, ()) or not any(
            s.kind in kinds for kinds in SHARED_TUNING.values())]
        if not takers:
            raise InputError(f"--{key.replace('_', '-')} tunes the {'/'.join(SHARED_TUNING.get(key, ()))} "
                             f"observer, and no --observer channel is one ({', '.join(s.kind for s in specs)}); "
                             "expected the option of the observer you use, or KIND:key=value")
        for s in takers:
            s.tuning.setdefault(key, value)
    if two_channel:
        if band is None:
            raise InputError("--two-channel needs --band-pass F_LOW:F_HIGH (the fast channel's band, Hz)")
        if any(s.filter for s in specs):
            raise InputError("--two-channel gives each observer a raw and a band-passed channel; expected no "
                             "band= in the --observer channels")
        specs = [c for s in specs for c in (ChannelSpec(s.kind, dict(s.tuning)),
                                             ChannelSpec(s.kind, dict(s.tuning), dict(band)))]
    elif band is not None:
        for s in specs:
            if s.filter is None:
                s.filter = dict(band)
    names = [s.name for s in specs]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise InputError(f"the channel {dup} is given twice; expected different observers, tunings or filters")
    return specs


# -- runs ---------------------------------------------------------------------------------
def read_runs(data: Sequence[str], format: Optional[str], rows: Optional[str], model,
              topic: Optional[str] = None) -> list[tuple[str, object]]:
    """Read each run (FILE or FILE@A:B) for ``model`` (an IdentifiedModel): ``(path, Log)``
    pairs. A ROS 2 bag's joints are mapped by name to the model's robot (``topic`` picks the
    JointState topic), and a log that has motor currents but no joint torque (UR 31-column,
    ur_rtde) gets tau = K i with the model's drive gains (eqs. 9-10). A log with its own tau
    keeps it."""
    from ..io import read_log, split_data_spec
    from ..io.rosbag import is_rosbag

    names = None
    logs = []
    for spec in data:
        path, rng = split_data_spec(spec)
        if names is None and (format == "rosbag" or is_rosbag(path)):
            names = model.robot().joint_names
        log = read_log(path, format=format, rows=rng or rows, joint_names=names, topic=topic)
        if log.tau is None and log.current is not None:
            if model.drive_gains is None:
                raise InputError("the run has motor currents but no joint torque, and the model has no drive "
                                 "gains; expected a model identified with --drive-gains", file=path)
            log = log.with_torque_from_current(model.drive_gains)
        logs.append((str(path), log))
    return logs


def motion(log):
    """qd (rad/s) and causal qdd (rad/s^2) of a log, for time-varying and standstill bounds."""
    from ..detection import causal_acceleration

    return log.qd, causal_acceleration(log.t, log.qd)


def sampled_tuning(observer: str, tuning: dict, logs) -> dict:
    """The tuning plus what depends on the runs: the sliding-mode and Kalman tunings are
    designed for a sampling time (``dt``, s, the first run's median step) and the Kalman R_p =
    M R_qd M^T at a pose (``q_ref``, rad, the first run's first sample). Runs sampled at another
    rate (more than 5 % off) are refused: one tuning cannot serve both."""
    # exactly when make_observer designs the gains itself (smo: unless T1/S1 are given; kalman:
    # from a time constant)
    tuned = (observer == "smo" and not {"t1", "s1"} & tuning.keys()) or (
        observer == "kalman" and "time_constant" in tuning)
    if not tuned:
        return tuning
    (path0, log0), *rest = logs
    for path, log in rest:
        if abs(log.dt - log0.dt) > 0.05 * log0.dt:
            raise InputError(f"sampled every {log.dt:.6g} s, but {path0} every {log0.dt:.6g} s; the {observer} "
                             "tuning is designed for one sampling time, expected runs at the same rate", file=path)
    out = {**tuning, "dt": float(log0.dt)}
    if observer == "kalman":
        out["q_ref"] = [float(x) for x in log0.q[0]]
    return out


def friction_robot(robot, tuning: dict):
    """``robot`` (a Robot or an identified model), or a copy of it with the Coulomb sign of the
    tuning's :data:`FRICTION_KEYS` (the detection-time sign stored with the thresholds). A copy:
    observers share their robot's C++ model, and other channels keep their own sign."""
    from ..errors import ModelError
    from ..observers.base import as_robot

    r = as_robot(robot)
    if "friction_sign" not in tuning:
        return r
    r = r.copy()
    try:
        r.set_friction_sign(str(tuning["friction_sign"]), tuning.get("friction_sign_velocity", 0.0))
    except (ModelError, ValueError) as exc:
        raise InputError(f"the channel's friction sign {tuning['friction_sign']!r} "
                         f"(velocity {tuning.get('friction_sign_velocity')!r} rad/s): {exc}") from None
    return r


def make_channel_observer(kind: str, robot, tuning: dict, where: str = "--observer"):
    """:func:`mbcd.observers.make_observer` on ``robot`` with the tuning's detection-time
    friction sign applied (:func:`friction_robot`), with a tuning keyword the observer does
    not take reported as an InputError naming it."""
    from ..observers import make_observer

    robot = friction_robot(robot, tuning)
    tuning = {k: v for k, v in tuning.items() if k not in FRICTION_KEYS}
    try:
        return make_observer(kind, robot, **tuning)
    except TypeError as exc:
        bad = str(exc).rsplit("argument", 1)[-1].strip(" '\"") if "unexpected keyword" in str(exc) else str(exc)
        raise InputError(f"{where}: the {kind} observer takes no tuning '{bad}' (given {sorted(tuning)}); "
                         "expected its own keywords (momentum: gain; ndob: beta; smo/kalman: time_constant; "
                         "fdyn: cutoff)") from None


@dataclass
class Channel:
    """A built channel: its spec, the tuning used (with the run-dependent dt/q_ref), and the
    observer. :meth:`estimate` gives the observer's tau_d (N, n) N*m of a log (unfiltered; the
    thresholds apply their stored filter)."""

    spec: ChannelSpec
    tuning: dict
    observer: object

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def settling_time(self) -> float:
        """s, 5 time constants of the observer's tuning, plus the pre-filter's settling time
        (:func:`mbcd.detection.filter_settling_time`: the filter starts at the observer's first
        output, so the channel's start-up lasts as long as both transients)."""
        from ..detection import filter_settling_time

        return float(self.observer.settling_time) + filter_settling_time(self.spec.filter)

    def identity(self) -> dict:
        from ..detection import observer_identity

        return observer_identity(self.spec.kind, self.tuning)

    def estimate(self, log) -> np.ndarray:
        return self.observer.run(log)

    def signal(self, log) -> np.ndarray:
        """The channel's statistic: the estimate, pre-filtered when the channel has a filter."""
        from ..detection import apply_filter

        tau_d = self.estimate(log)
        return apply_filter(tau_d, log.t, self.spec.filter) if self.spec.filter else tau_d


def build_channels(specs: Sequence[ChannelSpec], robot, logs) -> list[Channel]:
    """Observers for the channels, tuned for the runs ``logs`` ((path, Log) pairs)."""
    out = []
    for s in specs:
        tuning = sampled_tuning(s.kind, dict(s.tuning), logs)
        out.append(Channel(s, tuning, make_channel_observer(s.kind, robot, tuning, f"--observer {s.name}")))
    return out


def estimates(channels: Sequence[Channel], log) -> list[np.ndarray]:
    """Each channel's estimate of one log (N, n) N*m, running an observer once when two
    channels share it (the two-channel scheme)."""
    import json

    cache, out = {}, []
    for c in channels:
        key = json.dumps(c.identity(), sort_keys=True)
        if key not in cache:
            cache[key] = c.estimate(log)
        out.append(cache[key])
    return out


def model_path_identity(im, path) -> dict:
    """The model identity stored with thresholds: robot, the arm's parameter hash
    (:meth:`IdentifiedModel.arm_parameters_hash`: eq. 3 vector, load-dependent and Stribeck
    friction, without a payload), resolved path."""
    return {"robot": str(im.robot_name), "parameters_hash": im.arm_parameters_hash(), "path": str(Path(path).resolve())}


def signals(channels: Sequence[Channel], log) -> list[np.ndarray]:
    """Each channel's statistic on one log (N, n) N*m: its estimate, pre-filtered when the
    channel has a filter (observers shared between channels run once)."""
    from ..detection import apply_filter

    return [apply_filter(x, log.t, c.spec.filter) if c.spec.filter else x
            for c, x in zip(channels, estimates(channels, log))]


def write_channel_csv(path, t, names: Sequence[str], sigs: Sequence[np.ndarray], *, overwrite: bool = False):
    """Write ``t`` (s) and each channel's tau_d (N*m) as a CSV, atomically. One channel:
    ``t,tau_d1..n`` (as :func:`mbcd.observers.write_estimate_csv`); several: a first line
    ``# channels: 1=NAME 2=NAME ...`` and columns ``t,ch1_tau_d1..n,ch2_tau_d1..n,...``."""
    from ..io.atomic import atomic_write

    t = np.asarray(t, float)
    n = sigs[0].shape[1]
    if len(sigs) == 1:
        cols, comment = [f"tau_d{j + 1}" for j in range(n)], ""
    else:
        cols = [f"ch{k + 1}_tau_d{j + 1}" for k in range(len(sigs)) for j in range(n)]
        comment = "# channels: " + " ".join(f"{k + 1}={name}" for k, name in enumerate(names)) + "\n"
    with atomic_write(path, overwrite=overwrite, newline="") as f:
        f.write(comment)
        np.savetxt(f, np.column_stack([t, *sigs]), delimiter=",", header=",".join(["t", *cols]), comments="",
                   fmt="%.17g")
    return path
