"""Detection and observation of one recorded run (paper sections 2.2 and 3.4): the thresholds'
model and observer checked, every channel run, OR-fused detection, the estimates written.

The threshold fit over several runs is :func:`mbcd.workflow.schemes.fit_channels`; this module
is the other end: one run, THR.json's channels, an outcome to print.
"""
from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from ..errors import InputError


def model_of(thr, model: Optional[Path], thresholds: Path):
    """The IdentifiedModel of ``model``, else the one named in the thresholds file."""
    from ..identification.model import IdentifiedModel

    model_path = model or (thr.model or {}).get("path")
    if not model_path:
        raise InputError("the thresholds name no model file; expected --model MODEL.json (the identified model "
                         "they were fitted with)", file=thresholds)
    return IdentifiedModel.from_json(Path(model_path))


def arm_difference(thr, im) -> Optional[str]:
    """What differs between the arm of ``im`` and the one the thresholds were fitted with (the
    model file they name, when it still loads): the joints and parameters (eq. 3) that differ,
    e.g. "joint 2: m 12.9 vs 14.2, hx ...". None when that model is not available."""
    import numpy as np

    from ..identification.model import IdentifiedModel
    from ..model.parameters import PARAMETERS_PER_JOINT

    path = (thr.model or {}).get("path")
    if not path or not Path(path).is_file():
        return None
    try:
        ref = IdentifiedModel.from_json(Path(path))
    except Exception:  # only a better message is at stake
        return None
    a, b = np.asarray(ref.standard, float), np.asarray(im.standard, float)
    if a.size != b.size:
        return f"{a.size // PARAMETERS_PER_JOINT} joints in {Path(path).name}, {b.size // PARAMETERS_PER_JOINT} here"
    mu_a, mu_b = (np.zeros(a.size // PARAMETERS_PER_JOINT) if m.load_friction is None else m.load_friction
                  for m in (ref, im))
    mu = (f"load-dependent friction mu [{', '.join(f'{x:.4g}' for x in mu_b)}] vs "
          f"[{', '.join(f'{x:.4g}' for x in mu_a)}]") if np.any(mu_a != mu_b) else None
    names = ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz", "hx", "hy", "hz", "m", "J", "fv", "fc", "fo")
    d = (a != b).reshape(-1, PARAMETERS_PER_JOINT)
    if not d.any():
        return None if mu is None else f"arm differs from {Path(path).name}'s: {mu}"
    A, B = a.reshape(d.shape), b.reshape(d.shape)
    parts = []
    for j in np.flatnonzero(d.any(axis=1)):
        ks = np.flatnonzero(d[j])
        k = ks[np.argmax(np.abs(A[j, ks] - B[j, ks]))]
        more = f" (and {ks.size - 1} more of its parameters)" if ks.size > 1 else ""
        parts.append(f"joint {j + 1} {names[k]} {B[j, k]:.4g} vs {A[j, k]:.4g}{more}")
    return f"arm parameters differ from {Path(path).name}'s: " + "; ".join(parts + ([mu] if mu else []))


def check_observer(thr, im, observer: Optional[str], tuning: dict, thresholds: Path) -> None:
    """Refuse bounds set for another robot, model or observer (section 3.4: bounds depend on them).
    The model is compared by its arm (:meth:`IdentifiedModel.arm_parameters_hash`): a loaded
    model (``mbcd payload``) of the same arm is accepted, and its ``robot()`` carries the payload."""
    from ..detection.multi import MultiThresholds, channels_of

    if tuning and observer is None:
        raise InputError("observer tuning options need --observer; the observer is taken from THR.json",
                         file=thresholds)
    # a multi file whose channels all run one observer (the standstill scheme's raw and low-pass
    # channels) is checked like a one-channel file
    if observer is not None and isinstance(thr, MultiThresholds) and len(
            {json.dumps(o, sort_keys=True) for o in thr.observers}) > 1:
        raise InputError(f"the thresholds hold {len(thr.channels)} channels of different observers "
                         f"({', '.join(thr.names)}); --observer checks the one observer of a file, expected no "
                         "--observer", file=thresholds)
    if tuning:  # the derived parts (dt, q_ref, the detection friction sign) are not the user's to repeat
        from .channels import DERIVED_KEYS

        tuning = {**{k: v for k, v in ((channels_of(thr)[0].observer or {}).get("tuning") or {}).items()
                     if k in DERIVED_KEYS}, **tuning}
    arm = im.arm_parameters_hash()
    detail = arm_difference(thr, im) if (thr.model or {}).get("parameters_hash") not in (None, arm) else None
    thr.check_compatible(robot=im.robot_name, parameters_hash=arm, n_joints=im.n_joints, observer_kind=observer,
                         tuning=tuning if observer is not None else None, parameters_detail=detail)


@dataclass
class DetectRun:
    """One run checked against THR.json: its ``path``, ``log``, the :class:`DetectOutcome`."""

    path: str
    log: object
    outcome: object

    def summary(self) -> dict:
        """The detection result's dict; several channels add the ``channel`` that fired first
        and every channel's first time."""
        o = self.outcome
        out = o.result.to_dict()
        if o.multi:
            first = out["events"][0]["channel"] if out["events"] else None
            out["channel"] = None if first is None else o.names[first]
            out["channels"] = [{"name": n, "first_time": t} for n, t in zip(o.names, o.channel_first_times())]
        return out


def detect_run(thresholds: Path, data: str, *, model: Optional[Path] = None, format: Optional[str] = None,
               topic: Optional[str] = None, observer: Optional[str] = None, tuning: Optional[dict] = None,
               rearm: bool = False, plot: Optional[Path] = None, overwrite: bool = False) -> DetectRun:
    """Detect collisions in the run ``data`` with the observers and bounds of ``thresholds``
    (checked against ``observer``/``tuning`` when given); ``plot``: draw estimates, bounds and
    events there (like the paper's Figures 7-8)."""
    from ..detection import load_thresholds
    from ..io.atomic import check_writable
    from .channels import read_runs
    from .schemes import detect_log

    if plot is not None:
        check_writable(plot, overwrite)  # fail before the work, not after it
    thr = load_thresholds(thresholds)
    im = model_of(thr, model, thresholds)
    check_observer(thr, im, observer, tuning or {}, thresholds)
    (path, log), = read_runs([data], format, None, im, topic)
    run = DetectRun(path, log, detect_log(thr, im, log, path, rearm=rearm))
    if plot is not None:
        save_detection_plot(run, plot, overwrite=overwrite)
    return run


def detection_plot_data(run: DetectRun) -> tuple:
    """The arrays :func:`mbcd.report.detection_plot.plot_detection` draws for ``run``: per
    channel name its pre-filtered estimate (N, n) N*m, its (lower, upper) bounds, its events as
    (time s, 0-based joint) pairs, and a title."""
    o, log = run.outcome, run.log
    est, bounds, events = {}, {}, {}
    for k, (name, thr, tau_d) in enumerate(zip(o.names, o.thresholds, o.estimates)):
        if thr.type == "static":
            b = thr.bounds()
        elif thr.type == "standstill":
            b = thr.bounds(o.qd, o.qdd, tau_d=tau_d, t=log.t, command=o.command)
        else:
            b = thr.bounds(o.qd, o.qdd)
        est[name], bounds[name] = thr.prefilter(tau_d, log.t), b
        events[name] = [(e.time, j) for e in o.result.events if e.channel == k or not o.multi for j in e.joints]
    return est, bounds, events, f"{Path(run.path).name}: {', '.join(o.names)}"


def save_detection_plot(run: DetectRun, plot: Path, *, overwrite: bool = False) -> None:
    """Estimates, bounds and events per channel (paper Figures 7-8), written atomically."""
    from ..report.detection_plot import plot_detection
    from ..report.figures import save_figure

    est, bounds, events, title = detection_plot_data(run)
    save_figure(plot_detection(run.log.t, est, bounds, events, collision=run.log.collision, title=title), plot,
                overwrite=overwrite)


@dataclass
class ObserveRun:
    """The channels' estimates of one run, written to ``out``: per channel a summary (observer,
    name, filter, tuning, samples, per-joint ``max`` |tau_d| and ``rms``, N*m)."""

    path: str
    out: Path
    channels: list

    def summary(self) -> dict:
        head = {"out": str(self.out), "data": self.path}
        return {**head, **self.channels[0]} if len(self.channels) == 1 else {**head, "channels": self.channels}


def observe_run(model: Path, data: str, out: Path, *, observers=None, tuning: Optional[dict] = None,
                band: Optional[dict] = None, two_channel: bool = False, format: Optional[str] = None,
                rows: Optional[str] = None, topic: Optional[str] = None, overwrite: bool = False) -> ObserveRun:
    """Run the observer channels (``--observer`` texts, :func:`mbcd.workflow.channel_specs`) on the
    run ``data`` and write their estimates (filtered where a channel has a band-pass) to ``out``."""
    from ..identification.model import IdentifiedModel
    from ..io.atomic import check_writable
    from ..observers import residual_summary
    from .channels import build_channels, channel_specs, read_runs, signals, write_channel_csv

    check_writable(out, overwrite)  # fail before the work, not after it
    specs = channel_specs(observers, tuning or {}, band=band, two_channel=two_channel)
    im = IdentifiedModel.from_json(model)
    (path, log), = read_runs([data], format, rows, im, topic)
    channels = build_channels(specs, im.robot(), [(path, log)])
    sigs = signals(channels, log)
    write_channel_csv(out, log.t, [c.name for c in channels], sigs, overwrite=overwrite)
    summaries = []
    for c, x in zip(channels, sigs):
        s = residual_summary(x)
        summaries.append({"observer": c.spec.kind, "name": c.name, "filter": c.spec.filter,
                          "tuning": {k: v for k, v in c.tuning.items() if k != "q_ref"},
                          "samples": int(x.shape[0]), "max": s["max"], "rms": s["rms"]})
    return ObserveRun(path, Path(out), summaries)


def fit_thresholds(model: Path, data, out: Path, options, *, observers=None, tuning: Optional[dict] = None,
                   band: Optional[dict] = None, two_channel: bool = False, format: Optional[str] = None,
                   rows: Optional[str] = None, topic: Optional[str] = None, overwrite: bool = False,
                   progress=None):
    """Fit one set of bounds per observer channel on the collision-free runs ``data``
    (:func:`mbcd.workflow.fit_channels` with ``options``, a :class:`FitOptions`) and write them
    to ``out``. ``progress(done, total)`` after each run. Returns the :class:`FitResult`."""
    from ..identification.model import IdentifiedModel
    from ..io.atomic import check_writable
    from .channels import build_channels, channel_specs, read_runs
    from .schemes import fit_channels

    check_writable(out, overwrite)  # fail before the work, not after it
    options.check()
    specs = channel_specs(observers, tuning or {}, band=band, two_channel=two_channel)
    im = IdentifiedModel.from_json(model)
    logs = read_runs(data, format, rows, im, topic)
    channels = build_channels(specs, im.robot(), logs)
    done = itertools.count(1)  # the auto scheme may run the observers twice
    fit = fit_channels(channels, logs, im, model, options,
                       progress=None if progress is None else lambda: progress(next(done), len(logs)))
    fit.thresholds.to_json(out, overwrite=overwrite)
    return fit
