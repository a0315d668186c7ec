"""``mbcd thresholds`` and ``mbcd detect`` (paper section 3.4): fit static bounds on
collision-free runs of one observer, then detect collisions with that same observer."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

#: threshold schemes of ``mbcd thresholds --scheme``
_SCHEMES = ("static", "time-varying", "friction-aware")


def _tuning(**opts) -> dict:
    """The tuning options the user gave (None: not given)."""
    return {k: v for k, v in opts.items() if v is not None}


def _sampled_tuning(observer: str, tuning: dict, logs) -> dict:
    """The tuning plus what depends on the runs: the sliding-mode and Kalman tunings are
    designed for a sampling time (``dt``, s, the first run's median step) and the Kalman R_p =
    M R_qd M^T at a pose (``q_ref``, rad, the first run's first sample). Runs sampled at another
    rate (more than 5 % off) are refused: one tuning cannot serve both."""
    from mbcd.errors import InputError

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


def _motion(log):
    """qd (rad/s) and causal qdd (rad/s^2) of a log, for time-varying bounds."""
    from mbcd.detection import causal_acceleration

    return log.qd, causal_acceleration(log.t, log.qd)


def _read_runs(data: List[str], format: Optional[str], rows: Optional[str], model, topic: Optional[str] = None):
    """Read each run (FILE or FILE@A:B) for ``model`` (an IdentifiedModel): a ROS 2 bag's joints
    are mapped by name to the model's robot (``topic`` picks the JointState topic), and a log
    that has motor currents but no joint torque (UR 31-column, ur_rtde) gets tau = K i with the
    model's drive gains (eqs. 9-10). A log with its own tau keeps it."""
    from mbcd.errors import InputError
    from mbcd.io import read_log, split_data_spec

    names = None
    logs = []
    for spec in data:
        path, rng = split_data_spec(spec)
        if names is None and (format == "rosbag" or _is_bag(path)):
            names = model.robot().joint_names
        log = read_log(path, format=format, rows=rng or rows, joint_names=names, topic=topic)
        if log.tau is None and log.current is not None:
            if model.drive_gains is None:
                raise InputError("the run has motor currents but no joint torque, and the model has no drive "
                                 "gains; expected a model identified with --drive-gains", file=path)
            log = log.with_torque_from_current(model.drive_gains)
        logs.append((str(path), log))
    return logs


def _is_bag(path) -> bool:
    from mbcd.io.rosbag import is_rosbag

    return is_rosbag(path)


def thresholds_cmd(
    ctx: typer.Context,
    model: Path = typer.Option(..., "--model", help="identified model JSON (mbcd identify)"),
    observer: str = typer.Option("momentum", "--observer", help="momentum | ndob | smo | kalman | fdyn"),
    gain: Optional[float] = typer.Option(None, "--gain", help="momentum observer gain, 1/s"),
    beta: Optional[float] = typer.Option(None, "--beta", help="NDOB convergence rate, 1/s"),
    cutoff: Optional[float] = typer.Option(None, "--cutoff", help="fdyn cut-off, rad/s"),
    time_constant: Optional[float] = typer.Option(None, "--time-constant", help="smo/kalman time constant, s"),
    data: List[str] = typer.Option(..., "--data", help="collision-free runs, each FILE or FILE@A:B "
                                                       "(--data RUN1 RUN2 ... or --data RUN1 --data RUN2)"),
    format: Optional[str] = typer.Option(None, "--format", help="log format (csv, parquet, ur31, rtde, rosbag)"),
    topic: Optional[str] = typer.Option(None, "--topic", help="ROS 2 bag: the JointState topic (default: the only one)"),
    rows: Optional[str] = typer.Option(None, "--rows", help="A:B rows for every run without its own"),
    margin: float = typer.Option(0.1, "--margin", help="relative widening of the observed band"),
    scheme: str = typer.Option("static", "--scheme",
                               help="static (constant bounds) | time-varying (bounds grow with |qd|, |qdd|, "
                                    "near reversal; LP fit) | friction-aware (band of the moving samples, "
                                    "widened at rest by the model's Coulomb friction fc)"),
    min_duration: int = typer.Option(1, "--min-duration", help="samples beyond a bound before an event"),
    out: Path = typer.Option(..., "--out", help="thresholds JSON to write"),
    overwrite: bool = typer.Option(False, "--overwrite"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Fit static collision thresholds from collision-free runs (section 3.4)."""
    from rich.progress import Progress

    from mbcd.detection import Run, StaticThresholds, TimeVaryingThresholds, model_identity, observer_identity
    from mbcd.errors import InputError, MbcdError
    from mbcd.identification.model import IdentifiedModel
    from mbcd.observers import make_observer

    from .common import err_console, print_json

    from mbcd.io.atomic import check_writable

    try:
        check_writable(out, overwrite)  # fail before the work, not after it
        if scheme not in _SCHEMES:
            raise InputError(f"--scheme is '{scheme}'; expected one of {', '.join(_SCHEMES)}")
        im = IdentifiedModel.from_json(model)
        robot = im.robot()
        # `--data RUN1 RUN2 ...`: the runs after the first arrive as extra arguments
        logs = _read_runs([*data, *ctx.args], format, rows, im, topic)
        tuning = _sampled_tuning(observer, _tuning(gain=gain, beta=beta, cutoff=cutoff,
                                                   time_constant=time_constant), logs)
        obs = make_observer(observer, robot, **tuning)
        settle = obs.settling_time  # 5 time constants of the tuning, s
        runs = []
        with Progress(transient=True, console=err_console) as progress:
            task = progress.add_task("observer", total=len(logs))
            for path, log in logs:
                qd, qdd = _motion(log) if scheme != "static" else (None, None)
                runs.append(Run(obs.run(log), log.t, qd, qdd, source=path,
                                first_row=(log.meta.get("rows") or [1])[0]))
                progress.advance(task)
        ident = dict(margin=margin, settling_time=settle, min_duration=min_duration,
                     model={**model_identity(im.robot_name, im.standard), "path": str(Path(model).resolve())},
                     observer=observer_identity(observer, tuning))
        if scheme == "static":
            thr = StaticThresholds.fit(runs, **ident)
        elif scheme == "time-varying":
            thr = TimeVaryingThresholds.fit(runs, **ident)
        else:
            thr = TimeVaryingThresholds.fit_friction_aware(runs, im.friction["fc"], **ident)
        thr.to_json(out, overwrite=overwrite)
    except (MbcdError, ValueError) as exc:
        err_console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    lower, upper = (thr.lower, thr.upper) if scheme == "static" else (thr.lower0, thr.upper0)
    summary = {"out": str(out), "scheme": scheme, "lower": lower, "upper": upper, "runs": len(runs),
               "settling_time": settle}
    if as_json:
        print_json(summary)
    else:
        if scheme != "static":
            typer.echo("base bounds l0, u0 (the time-varying terms widen them with |qd|, |qdd| and near rest):")
        for j, (lo, up) in enumerate(zip(lower, upper)):
            typer.echo(f"joint {j + 1}: [{lo:+.3f}, {up:+.3f}] N*m")
        typer.echo(f"wrote {out}")


def detect_cmd(
    thresholds: Path = typer.Option(..., "--thresholds", help="thresholds JSON (mbcd thresholds)"),
    model: Optional[Path] = typer.Option(None, "--model",
                                         help="identified model (default: the one stored in THR.json)"),
    data: str = typer.Option(..., "--data", help="run to check: FILE or FILE@A:B"),
    format: Optional[str] = typer.Option(None, "--format", help="log format (csv, parquet, ur31, rtde, rosbag)"),
    topic: Optional[str] = typer.Option(None, "--topic", help="ROS 2 bag: the JointState topic (default: the only one)"),
    observer: Optional[str] = typer.Option(None, "--observer",
                                           help="refuse unless THR.json was fitted on this observer"),
    gain: Optional[float] = typer.Option(None, "--gain", help="with --observer: expected momentum gain, 1/s"),
    beta: Optional[float] = typer.Option(None, "--beta", help="with --observer: expected NDOB beta, 1/s"),
    cutoff: Optional[float] = typer.Option(None, "--cutoff", help="with --observer: expected fdyn cut-off, rad/s"),
    time_constant: Optional[float] = typer.Option(None, "--time-constant",
                                                  help="with --observer: expected smo/kalman time constant, s"),
    rearm: bool = typer.Option(False, "--rearm", help="report every excursion, not only the first"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="draw estimates, bounds and events to this PNG"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --plot file"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Detect collisions in a run with the observer and bounds stored in THR.json."""
    from mbcd.detection import load_thresholds, parameters_hash
    from mbcd.errors import InputError, MbcdError
    from mbcd.io.atomic import check_writable
    from mbcd.identification.model import IdentifiedModel
    from mbcd.observers import make_observer

    from .common import err_console, print_json

    try:
        if plot is not None:
            check_writable(plot, overwrite)  # fail before the work, not after it
        thr = load_thresholds(thresholds)
        model_path = model or (thr.model or {}).get("path")
        if not model_path:
            raise InputError("the thresholds name no model file; expected --model MODEL.json (the identified model "
                             "they were fitted with)", file=thresholds)
        im = IdentifiedModel.from_json(Path(model_path))
        tuning = _tuning(gain=gain, beta=beta, cutoff=cutoff, time_constant=time_constant)
        if tuning and observer is None:
            raise InputError("observer tuning options need --observer; the observer is taken from THR.json",
                             file=thresholds)
        if tuning:  # the run-dependent parts (dt, q_ref) are not the user's to repeat
            tuning = {**{k: v for k, v in ((thr.observer or {}).get("tuning") or {}).items()
                         if k in ("dt", "q_ref")}, **tuning}
        # refuse bounds set for another robot, model or observer (section 3.4: bounds depend on them)
        thr.check_compatible(robot=im.robot_name, parameters_hash=parameters_hash(im.standard),
                             n_joints=im.n_joints, observer_kind=observer,
                             tuning=tuning if observer is not None else None)
        if not thr.observer:
            raise InputError("the thresholds name no observer; expected a file written by `mbcd thresholds`",
                             file=thresholds)
        obs = make_observer(thr.observer["kind"], im.robot(), **thr.observer["tuning"])
        (path, log), = _read_runs([data], format, None, im, topic)
        if log.n_joints != thr.n_joints:
            raise InputError(f"the run has {log.n_joints} joints; the thresholds are for {thr.n_joints}", file=path)
        tau_d = obs.run(log)
        qd, qdd = _motion(log)
        res = thr.detect(tau_d, log.t, qd=qd, qdd=qdd, rearm=rearm, source=path)
        if plot is not None:
            _save_plot(plot, overwrite, log, tau_d, thr, res, qd, qdd, path)
    except (MbcdError, ValueError) as exc:
        err_console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    out = res.to_dict()
    if as_json:
        print_json(out)
    else:
        typer.echo("collision detected at t = %.4f s" % out["first_time"] if out["detected"] else "no collision")


def _save_plot(plot: Path, overwrite: bool, log, tau_d, thr, res, qd, qdd, source) -> None:
    """Figure like the paper's Figures 7-8 (estimates, bounds, events), written atomically."""
    from mbcd.detection import TimeVaryingThresholds
    from mbcd.report.detection_plot import plot_detection
    from mbcd.report.figures import save_figure

    lab = thr.observer["kind"] if thr.observer else "tau_d"
    bounds = thr.bounds(qd, qdd) if isinstance(thr, TimeVaryingThresholds) else thr.bounds()
    fig = plot_detection(log.t, {lab: thr.prefilter(tau_d, log.t)}, {lab: bounds},
                         {lab: [(e.time, j) for e in res.events for j in e.joints]},
                         collision=log.collision, title=f"{Path(source).name}: {lab}")
    save_figure(fig, plot, overwrite=overwrite)


def register(app: typer.Typer) -> None:
    """Add ``thresholds`` and ``detect`` to the mbcd app."""
    app.command("thresholds", context_settings={"allow_extra_args": True})(thresholds_cmd)
    app.command("detect")(detect_cmd)
