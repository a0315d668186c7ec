"""``mbcd thresholds`` and ``mbcd detect`` (paper section 3.4): fit static bounds on
collision-free runs of one observer, then detect collisions with that same observer."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

#: observer tuning options of the CLI -> keyword of make_observer
_TUNING = ("gain", "beta", "cutoff", "time_constant", "s")


def _settling_time(obs) -> Optional[float]:
    """5 time constants of the observer, s, when it exposes one (else None)."""
    import numpy as np

    tc = getattr(obs, "time_constant", None)
    if callable(tc):
        tc = tc()
    if tc is None:
        return None
    return 5.0 * float(np.max(np.asarray(tc, float)))


def _read_runs(data: List[str], format: Optional[str], rows: Optional[str], drive_gains):
    from mbcd.io import read_log, split_data_spec

    logs = []
    for spec in data:
        path, rng = split_data_spec(spec)
        logs.append((str(path), read_log(path, format=format, rows=rng or rows, drive_gains=drive_gains)))
    return logs


def thresholds_cmd(
    model: Path = typer.Option(..., "--model", help="identified model JSON (mbcd identify)"),
    observer: str = typer.Option("momentum", "--observer", help="momentum | ndob | smo | kalman | fdyn"),
    gain: Optional[float] = typer.Option(None, "--gain", help="momentum observer gain, 1/s"),
    beta: Optional[float] = typer.Option(None, "--beta", help="NDOB convergence rate, 1/s"),
    cutoff: Optional[float] = typer.Option(None, "--cutoff", help="fdyn cut-off, rad/s"),
    time_constant: Optional[float] = typer.Option(None, "--time-constant", help="smo/kalman time constant, s"),
    data: List[str] = typer.Option(..., "--data", help="collision-free runs, each FILE or FILE@A:B"),
    format: Optional[str] = typer.Option(None, "--format", help="log format (ur31, csv, parquet)"),
    rows: Optional[str] = typer.Option(None, "--rows", help="A:B rows for every run without its own"),
    margin: float = typer.Option(0.1, "--margin", help="relative widening of the observed band"),
    min_duration: int = typer.Option(1, "--min-duration", help="samples beyond a bound before an event"),
    out: Path = typer.Option(..., "--out", help="thresholds JSON to write"),
    overwrite: bool = typer.Option(False, "--overwrite"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Fit static collision thresholds from collision-free runs (section 3.4)."""
    from rich.progress import Progress

    from mbcd.detection import Run, StaticThresholds, model_identity, observer_identity
    from mbcd.errors import MbcdError
    from mbcd.identification.model import IdentifiedModel
    from mbcd.observers import make_observer

    from .common import err_console, print_json

    try:
        im = IdentifiedModel.from_json(model)
        robot = im.robot()
        tuning = {k: v for k, v in dict(gain=gain, beta=beta, cutoff=cutoff, time_constant=time_constant).items()
                  if v is not None}
        obs = make_observer(observer, robot, **tuning)
        settle = _settling_time(obs)
        logs = _read_runs(data, format, rows, im.drive_gains if format == "ur31" else None)
        runs = []
        with Progress(transient=True, console=err_console) as progress:
            task = progress.add_task("observer", total=len(logs))
            for path, log in logs:
                runs.append(Run(obs.run(log), log.t, source=path, first_row=(log.meta.get("rows") or [1])[0]))
                progress.advance(task)
        thr = StaticThresholds.fit(runs, margin=margin, settling_time=settle, min_duration=min_duration,
                                   model={**model_identity(im.robot_name, im.standard),
                                          "path": str(Path(model).resolve())},
                                   observer=observer_identity(observer, tuning))
        thr.to_json(out, overwrite=overwrite)
    except MbcdError as exc:
        err_console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    summary = {"out": str(out), "lower": thr.lower, "upper": thr.upper, "runs": len(runs),
               "settling_time": settle}
    if as_json:
        print_json(summary)
    else:
        for j, (lo, up) in enumerate(zip(thr.lower, thr.upper)):
            typer.echo(f"joint {j + 1}: [{lo:+.3f}, {up:+.3f}] N*m")
        typer.echo(f"wrote {out}")


def detect_cmd(
    thresholds: Path = typer.Option(..., "--thresholds", help="thresholds JSON (mbcd thresholds)"),
    model: Optional[Path] = typer.Option(None, "--model",
                                         help="identified model (default: the one stored in THR.json)"),
    data: str = typer.Option(..., "--data", help="run to check: FILE or FILE@A:B"),
    format: Optional[str] = typer.Option(None, "--format"),
    rearm: bool = typer.Option(False, "--rearm", help="report every excursion, not only the first"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="draw estimates, bounds and events to this PNG"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Detect collisions in a run with the observer and bounds stored in THR.json."""
    from mbcd.detection import load_thresholds, parameters_hash
    from mbcd.errors import MbcdError
    from mbcd.identification.model import IdentifiedModel
    from mbcd.observers import make_observer

    from .common import err_console, print_json

    try:
        thr = load_thresholds(thresholds)
        im = IdentifiedModel.from_json(model or Path((thr.model or {}).get("path", "")))
        thr.check_compatible(robot=im.robot_name, parameters_hash=parameters_hash(im.standard),
                             n_joints=im.n_joints)
        obs = make_observer(thr.observer["kind"], im.robot(), **thr.observer["tuning"])
        (path, log), = _read_runs([data], format, None, im.drive_gains if format == "ur31" else None)
        tau_d = obs.run(log)
        res = thr.detect(tau_d, log.t, rearm=rearm, source=path)
        if plot is not None:
            from mbcd.report.detection_plot import plot_detection

            lab = thr.observer["kind"]
            plot_detection(log.t, {lab: thr.prefilter(tau_d, log.t)}, {lab: thr.bounds()},
                           {lab: [(e.time, j) for e in res.events for j in e.joints]},
                           collision=log.collision, path=plot)
    except MbcdError as exc:
        err_console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    out = res.to_dict()
    if as_json:
        print_json(out)
    else:
        typer.echo("collision detected at t = %.4f s" % out["first_time"] if out["detected"] else "no collision")


def register(app: typer.Typer) -> None:
    """Add ``thresholds`` and ``detect`` to the mbcd app."""
    app.command("thresholds")(thresholds_cmd)
    app.command("detect")(detect_cmd)
