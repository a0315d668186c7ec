"""``mbcd excite``, ``mbcd drive-gains``, ``mbcd identify``, ``mbcd validate`` (paper section 2.1).
The pipelines are in :mod:`mbcd.workflow.identify`."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from . import options as opt
from .options import (AsJson, DriveGains, FrictionSign, LogFormat, Model, Overwrite, Robot, Rows, Run, Runs,
                      SignVelocity, SplitGaps, Topic)
from ..errors import InputError
from .output import console, err_console, numbers, print_json


def excite(
    out: opt.out("trajectory JSON (coefficients of eq. 4)"),
    limits: Path = typer.Option(..., "--limits", help="LIMITS.json: q_min, q_max, qd_max, qdd_max, q_start"),
    robot: Robot = "ur10e",
    harmonics: Optional[int] = typer.Option(None, "--harmonics",
                                            help="number of harmonics N (eq. 4; default 12, --payload-only 4)"),
    period: Optional[float] = typer.Option(None, "--period", help="period T, s (default 30, --payload-only 10)"),
    criterion: str = typer.Option("cond", "--criterion", help="cond | logdet"),
    time_limit: Optional[float] = typer.Option(None, "--time-limit",
                                               help="wall-time budget, s (default 60, --payload-only 8)"),
    payload_only: bool = typer.Option(False, "--payload-only",
                                      help="excite the payload's 10 parameters only (for mbcd payload): a short "
                                           "motion mostly of the wrist, the other joints at 10 % of their limits"),
    csv: Optional[Path] = typer.Option(None, "--csv", help="also write a sampled CSV t,q..,qd..,qdd.."),
    rate: float = typer.Option(100.0, "--rate", help="sampling rate of the CSV, Hz"),
    seed: int = typer.Option(0, "--seed"),
    target: Optional[float] = typer.Option(None, "--target",
                                           help="stop as soon as the criterion is at or below this value"),
    max_starts: int = typer.Option(50, "--max-starts", help="random starts at most (within --time-limit)"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Optimise an exciting trajectory (eq. 4) for cond(W_b) or log det (--payload-only: of the
    payload's 10 regressor columns)."""
    from rich.progress import Progress

    from ..robots import load_robot

    r = load_robot(robot)
    search = dict(criterion=criterion, seed=seed, target=target, max_starts=max_starts)
    with Progress(console=err_console, transient=True, disable=as_json) as prog:
        task = prog.add_task("optimising", total=1.0)
        search["progress"] = lambda f, b: prog.update(task, completed=f)
        if payload_only:
            from ..workflow.payload import design_payload_excitation

            res = design_payload_excitation(r, limits, out=out, harmonics=_given(harmonics, 4),
                                            period=_given(period, 10.0), csv=csv, rate=rate, overwrite=overwrite,
                                            time_limit=time_limit, **search)
        else:
            from ..workflow.identify import design_excitation

            res = design_excitation(r, limits, _given(harmonics, 12), _given(period, 30.0), out=out, csv=csv,
                                    rate=rate, overwrite=overwrite, time_limit=_given(time_limit, 60.0), **search)
    if as_json:
        print_json({**res.summary(), "payload_only": payload_only})
    else:
        name = "cond(W_payload)" if payload_only else "cond(W_b)"
        console.print(f"{name} = {res.cond:.2f}, log det = {res.logdet:.2f}, {res.seconds:.1f} s, "
                      f"limits {'met' if res.limits_ok else 'NOT met: ' + '; '.join(res.violations)}; "
                      f"wrote {out}")


def _given(value, default):
    """The option's value, or its default when not given (None)."""
    return default if value is None else value


def drive_gains(
    unloaded: str = typer.Option(..., "--unloaded", help=f"unloaded run: {opt.RUN_HELP}"),
    loaded: str = typer.Option(..., "--loaded", help=f"loaded run: {opt.RUN_HELP}"),
    load_mass: float = typer.Option(..., "--load-mass", help="payload mass, kg"),
    robot: Robot = "ur10e",
    format: LogFormat = None,
    rows_unloaded: Optional[str] = typer.Option(None, "--rows-unloaded", metavar="A:B", help=opt.ROWS_HELP),
    rows_loaded: Optional[str] = typer.Option(None, "--rows-loaded", metavar="A:B", help=opt.ROWS_HELP),
    method: Optional[str] = typer.Option(None, "--method", help="ols | tls | constrained (default: all)"),
    fix_gain: List[str] = typer.Option([], "--fix-gain", help="J=K: joint J's gain (1-based) known a priori, "
                                                               "N*m/A, e.g. 1=10.0 (repeatable)"),
    friction_sign: FrictionSign = None,
    sign_velocity: SignVelocity = None,
    as_json: AsJson = False,
) -> None:
    """Drive gains K (N*m/A) from an unloaded and a loaded run (eqs. 9-10).

    Warns (stderr; "warnings" in --json) about gains the payload does not determine."""
    from ..robots import load_robot
    from ..workflow.identify import fit_drive_gains

    r = load_robot(robot)
    fixed = _fixed_gains(fix_gain, r.n_joints)
    res = fit_drive_gains(r, unloaded, loaded, load_mass, format=format, rows=(rows_unloaded, rows_loaded),
                          method=method, fixed=fixed, friction_sign=opt.friction_sign(friction_sign, sign_velocity))
    for w in res.warnings:
        err_console.print(f"warning: {w}")
    if as_json:
        print_json(res.results if method is None else res.results[method])
    else:
        for m, d in res.results.items():
            console.print(f"{m:12s} K = {numbers(d['gains'], '.4f')} N*m/A")


def _fixed_gains(texts: List[str], n: int):
    """--fix-gain J=K texts -> {joint index: K}; InputError naming the option."""
    from ..errors import InputError
    from ..identification.drive_gains import parse_fixed_gains

    try:
        return parse_fixed_gains(texts, n)
    except ValueError as exc:
        raise InputError(f"--fix-gain: {exc}") from None


def _joints(text: Optional[str], n: int):
    """0-based joints from '2,3' (1-based); InputError naming the option otherwise."""
    if text is None:
        return None
    try:
        js = [int(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise InputError(f"--load-friction-joints '{text}': expected 1-based joint numbers such as 2,3") from None
    bad = [j for j in js if not 1 <= j <= n]
    if bad:
        raise InputError(f"--load-friction-joints '{text}': joint(s) {bad} out of range; expected 1..{n}")
    return [j - 1 for j in js]


def identify(
    ctx: typer.Context,
    data: Runs,
    out: opt.out("MODEL.json to write"),
    robot: Robot = "ur10e",
    format: LogFormat = None,
    rows: Rows = None,
    topic: Topic = None,
    drive_gains: DriveGains = None,
    method: str = typer.Option("sdp", "--method", help="ols | wls | sdp"),
    consistency: str = typer.Option("full", "--consistency", help="semi (eq. 7) | full (eq. 8)"),
    mass_bound: Optional[float] = typer.Option(None, "--mass-bound", help="SDP: 0 <= m <= FACTOR * nominal mass"),
    friction_sign: FrictionSign = None,
    sign_velocity: SignVelocity = None,
    split_gaps: SplitGaps = False,
    load_friction: bool = typer.Option(
        True, "--load-friction/--no-load-friction",
        help="also fit friction rising with the transmitted torque, mu |tau| s(qd) (on the joints whose gravity "
             "torque reaches 3x their fc, or --load-friction-joints)"),
    load_friction_joints: Optional[str] = typer.Option(
        None, "--load-friction-joints", help="1-based joints for mu, e.g. 2,3 (default: by the gravity rule)"),
    stribeck: Optional[bool] = typer.Option(
        None, "--stribeck/--no-stribeck",
        help="also fit the Stribeck term (fs - fc) exp(-(qd/vst)^2) s(qd), alternating with the linear fit; a joint "
             "keeps it where it lowers its RMS by >= 5 % (default: on, off with --friction-sign dead_band)"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Identify the dynamic parameters (OLS, WLS or physically consistent SDP)."""
    from ..robots import load_robot
    from ..workflow.identify import identify_runs

    r = load_robot(robot)
    res = identify_runs(r, opt.runs(ctx, data), out=out, format=format, rows=rows, topic=topic,
                        drive_gains=opt.parse_floats(drive_gains, r.n_joints, "--drive-gains"), method=method,
                        consistency=consistency, mass_bound=mass_bound,
                        friction_sign=opt.friction_sign(friction_sign, sign_velocity), split_gaps=split_gaps,
                        overwrite=overwrite, load_friction=load_friction,
                        load_friction_joints=_joints(load_friction_joints, r.n_joints), stribeck=stribeck)
    if as_json:
        print_json(res.summary())
    else:
        mu = res.model.load_friction
        lf = "" if mu is None else f", load-dependent friction mu {numbers(mu, '.3f')}"
        st = res.model.meta.get("stribeck")
        if st is not None:
            lf += (f", Stribeck friction on joints {st['kept']}" if st["kept"] else
                   ", no Stribeck term (it lowers no joint's RMS by 5 %)")
        console.print(f"{method}: {res.fit.pi_b.size} base parameters{lf}, fit RMS against the filtered torque "
                      f"{numbers(res.fit.residual_rms, '.2f')} N*m (mbcd validate: against the raw current); "
                      f"wrote {out}")


def validate(
    model: Model,
    data: Run,
    format: LogFormat = None,
    rows: Rows = None,
    current: str = typer.Option("raw", "--current", help="raw | filtered measured current"),
    plot: opt.plot("measured vs predicted torque") = None,
    split_gaps: SplitGaps = False,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Per-joint torque RMS and relative error of a model on a run."""
    from ..workflow.identify import validate_run

    res = validate_run(model, data, format=format, rows=rows, current=current, plot=plot, split_gaps=split_gaps,
                       overwrite=overwrite)
    if as_json:
        print_json(res.summary())
    else:
        console.print(f"RMS against the measured torque ({current}) {numbers(res.rms)} N*m, relative "
                      f"{numbers(res.relative_error)}, {res.samples} samples")


def register(app: typer.Typer) -> None:
    """Add ``excite``, ``drive-gains``, ``identify`` and ``validate`` to the mbcd app."""
    app.command("excite")(excite)
    app.command("drive-gains")(drive_gains)
    app.command("identify", context_settings=opt.SEVERAL_RUNS)(identify)
    app.command("validate")(validate)
