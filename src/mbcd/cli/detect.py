"""``mbcd thresholds`` and ``mbcd detect`` (paper section 3.4): fit bounds on collision-free
runs of one or more observer channels, then detect collisions with those same channels
(fused by OR). The pipelines are in :mod:`mbcd.workflow`."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from mbcd.workflow.schemes import DEFAULT_SCHEME

from . import options as opt
from .options import (AsJson, BandPass, Beta, Cutoff, ExpectedObserver, Gain, LogFormat, Model, Observers,
                      Overwrite, Rows, Run, Runs, StoredModel, TimeConstant, Topic, TwoChannel)
from .output import err_console, print_json, warn

SCHEME_HELP = ("auto (default: standstill when the runs carry target currents, else friction-aware) | static "
               "(constant bounds) | time-varying (bounds grow with |qd|, |qdd|, near reversal; LP fit) | "
               "friction-aware (band of the moving samples, widened at rest by the model's Coulomb friction fc) | "
               "standstill (friction-aware while moving, a tight band around the settled estimate at rest; the "
               "fit runs must hold still >= 3 s)")


def thresholds(
    ctx: typer.Context,
    model: Model,
    data: Runs,
    out: opt.out("thresholds JSON to write"),
    observer: Observers = None,
    gain: Gain = None,
    beta: Beta = None,
    cutoff: Cutoff = None,
    time_constant: TimeConstant = None,
    band_pass: BandPass = None,
    two_channel: TwoChannel = False,
    format: LogFormat = None,
    topic: Topic = None,
    rows: Rows = None,
    scheme: str = typer.Option(DEFAULT_SCHEME, "--scheme", help=SCHEME_HELP),
    margin: Optional[float] = typer.Option(None, "--margin", help="relative widening of the observed band "
                                           "(default 0.5 for standstill, else 0.1, the paper's rule)"),
    false_alarm_rate: Optional[float] = typer.Option(
        None, "--false-alarm-rate", metavar="R", help="bounds for R false alarms per hour of the fit data "
                                                      "(tail fit; static, friction-aware, standstill) instead of --margin"),
    rest_velocity: Optional[float] = typer.Option(None, "--rest-velocity", help="standstill: at rest while every "
                                                  "|qd| <= this, rad/s (default 0.01)"),
    settle_time: Optional[float] = typer.Option(None, "--settle-time", help="standstill: s at rest after a stop "
                                                "before the baseline is captured (default 1)"),
    creep_factor: Optional[float] = typer.Option(
        None, "--creep-factor", metavar="F",
        help="standstill: while settling, |qd| above F x the settled arm's velocity-noise ceiling of the fit runs "
             "restarts the settle timer (default 1.5; 0: no creep rule)"),
    settle_gate: Optional[float] = typer.Option(
        None, "--settle-gate", metavar="G",
        help="standstill: while settling, |tau_d - baseline| above G x the rest band (or the noise floor) restarts "
             "the settle timer (default 0.5; 0: off)"),
    gate_floor: Optional[float] = typer.Option(
        None, "--gate-floor", metavar="K",
        help="standstill: the settle gate's noise floor, K x the fit runs' at-rest sigma of tau_d (default 6; "
             "0: none)"),
    low_pass_channel: Optional[float] = typer.Option(
        None, "--low-pass-channel", metavar="HZ",
        help="standstill: each observer channel gets a second one, its estimate low-passed at HZ (2nd-order "
             "Butterworth), fused by OR: narrower rest bands where sensor noise sets them (default 20; 0: none)"),
    min_duration: int = typer.Option(1, "--min-duration", help="samples beyond a bound before an event"),
    detection_friction_sign: Optional[str] = typer.Option(
        None, "--detection-friction-sign", metavar="KIND[:V]",
        help="Coulomb sign the observers evaluate the model's friction with at detection: model (default: the "
             "identified sign) | exact | smooth:V | dead_band[:V] (V rad/s; dead_band without V: from the fit runs' "
             "at-rest velocity noise); stored in THR.json and applied by detect, monitor and export-cpp"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Fit collision thresholds from collision-free runs (section 3.4), one set per channel."""
    from rich.progress import Progress

    from mbcd.workflow import FitOptions
    from mbcd.workflow.detect import fit_thresholds

    sign, sign_v = _detection_sign(detection_friction_sign)
    options = FitOptions(scheme, margin, false_alarm_rate, min_duration, rest_velocity, settle_time,
                         friction_sign=sign, friction_sign_velocity=sign_v, creep_factor=creep_factor,
                         settle_gate=settle_gate, gate_floor_factor=gate_floor, low_pass_channel=low_pass_channel)
    with Progress(transient=True, console=err_console) as progress:
        task = progress.add_task("observer", total=None)
        fit = fit_thresholds(model, opt.runs(ctx, data), out, options, observers=observer,
                             tuning=opt.tuning(gain=gain, beta=beta, cutoff=cutoff, time_constant=time_constant),
                             band=opt.band(band_pass), two_channel=two_channel, format=format, rows=rows,
                             topic=topic, overwrite=overwrite,
                             progress=lambda done, total: progress.update(task, completed=done, total=total))
    _print_fit(fit, fit.scheme or scheme, out, as_json)


def _detection_sign(text: Optional[str]) -> tuple:
    """--detection-friction-sign KIND[:V] -> (kind, V rad/s or None)."""
    if text is None:
        return None, None
    kind, _, v = text.partition(":")
    return kind, (opt.parse_floats(v, 1, "--detection-friction-sign")[0] if v else None)


def _bounds_of(thr) -> dict:
    """Per-joint summary of one channel's thresholds (base bounds of time-varying ones)."""
    if thr.type == "static":
        return {"lower": thr.lower, "upper": thr.upper}
    motion = thr.motion if thr.type == "standstill" else thr
    d = {"lower": motion.lower0, "upper": motion.upper0}
    if thr.type == "standstill":
        d["rest_bound"] = thr.rest_bound
    return d


def _print_fit(fit, scheme: str, out: Path, as_json: bool) -> None:
    rates = fit.rates()
    for n in fit.notes:
        warn(n)
    for r in rates:
        for w in r.warnings:
            warn(f"{r.channel} {r.part}: {w}")
    chans = [{"name": c.name, "settling_time": c.settling_time, **_bounds_of(c.thresholds)} for c in fit.channels]
    if as_json:
        summary = {"out": str(out), "scheme": scheme, "runs": fit.runs}
        if len(chans) == 1:
            summary.update({k: v for k, v in chans[0].items() if k != "name"})
        else:
            summary["channels"] = chans
        if rates:
            summary["false_alarm"] = [{"channel": r.channel, "part": r.part, "asked_per_hour": r.asked,
                                       "predicted_per_hour": r.predicted, "ci": list(r.ci), "ci_level": r.ci_level,
                                       "warnings": r.warnings} for r in rates]
        print_json(summary)
        return
    typer.echo(f"scheme: {scheme}")
    if scheme != "static":
        typer.echo("base bounds l0, u0 (the time-varying terms widen them with |qd|, |qdd| and near rest):")
    for c in chans:
        if len(chans) > 1:
            typer.echo(f"channel {c['name']}:")
        for j, (lo, up) in enumerate(zip(c["lower"], c["upper"])):
            rb = c.get("rest_bound")
            rest = "" if rb is None else (", no rest band" if not np.isfinite(rb[j]) else
                                          f", at rest +-{rb[j]:.3f} around the settled estimate")
            typer.echo(f"joint {j + 1}: [{lo:+.3f}, {up:+.3f}] N*m{rest}")
    for r in rates:
        typer.echo(f"{r.channel} {r.part}: predicted false-alarm rate {r.predicted:.3g} per hour "
                   f"({100 * r.ci_level:.0f} % interval {r.ci[0]:.3g} to {r.ci[1]:.3g}; asked {r.asked:g})")
    typer.echo(f"wrote {out}")


def detect(
    data: Run,
    thresholds: Path = typer.Option(..., "--thresholds", help="thresholds JSON (mbcd thresholds)"),
    model: StoredModel = None,
    format: LogFormat = None,
    topic: Topic = None,
    observer: ExpectedObserver = None,
    gain: Gain = None,
    beta: Beta = None,
    cutoff: Cutoff = None,
    time_constant: TimeConstant = None,
    rearm: bool = typer.Option(False, "--rearm", help="report every excursion, not only the first"),
    plot: opt.plot("the estimates, bounds and events") = None,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Detect collisions in a run with the observers and bounds stored in THR.json (several
    channels: fused by OR, the channel that fired is reported).

    --observer and its tuning options only check that THR.json was fitted on them."""
    from mbcd.workflow.detect import detect_run

    run = detect_run(thresholds, data, model=model, format=format, topic=topic, observer=observer,
                     tuning=opt.tuning(gain=gain, beta=beta, cutoff=cutoff, time_constant=time_constant),
                     rearm=rearm, plot=plot, overwrite=overwrite)
    out = run.summary()
    if as_json:
        print_json(out)
        return
    if not out["detected"]:
        typer.echo("no collision")
        return
    where = f" (channel {out['channel']})" if run.outcome.multi else ""
    typer.echo(f"collision detected at t = {out['first_time']:.4f} s{where}")
    for c in out.get("channels", []):
        typer.echo(f"  {c['name']}: " + ("never fired" if c["first_time"] is None else f"t = {c['first_time']:.4f} s"))


def register(app: typer.Typer) -> None:
    """Add ``thresholds`` and ``detect`` to the mbcd app."""
    app.command("thresholds", context_settings=opt.SEVERAL_RUNS)(thresholds)
    app.command("detect")(detect)
