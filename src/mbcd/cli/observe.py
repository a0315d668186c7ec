"""``mbcd observe`` (paper section 2.2): run one disturbance observer on a recorded run with
an identified model and write its estimate tau_d (N*m) per sample."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def observe_cmd(
    model: Path = typer.Option(..., "--model", help="identified model JSON (mbcd identify)"),
    observer: str = typer.Option("momentum", "--observer", help="momentum | ndob | smo | kalman | fdyn"),
    gain: Optional[float] = typer.Option(None, "--gain", help="momentum observer gain, 1/s"),
    beta: Optional[float] = typer.Option(None, "--beta", help="NDOB convergence rate, 1/s"),
    cutoff: Optional[float] = typer.Option(None, "--cutoff", help="fdyn cut-off, rad/s"),
    time_constant: Optional[float] = typer.Option(None, "--time-constant", help="smo/kalman time constant, s"),
    data: str = typer.Option(..., "--data", help="run: FILE or FILE@A:B"),
    format: Optional[str] = typer.Option(None, "--format", help="log format (csv, parquet, ur31, rtde, rosbag)"),
    topic: Optional[str] = typer.Option(None, "--topic", help="ROS 2 bag: the JointState topic (default: the only one)"),
    rows: Optional[str] = typer.Option(None, "--rows", help="A:B data rows (1-based, inclusive)"),
    out: Path = typer.Option(..., "--out", help="CSV to write: t, tau_d1..n (s, N*m)"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --out file"),
    as_json: bool = typer.Option(False, "--json", help="print per-joint max |tau_d| and RMS (N*m) as JSON"),
) -> None:
    """Estimate the disturbance torque of a run with one observer and write it to a CSV."""
    from mbcd.errors import MbcdError
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io.atomic import check_writable
    from mbcd.observers import make_observer, residual_summary, write_estimate_csv

    from .common import err_console, print_json
    from .detect import _read_runs, _sampled_tuning, _tuning

    try:
        check_writable(out, overwrite)  # fail before the work, not after it
        im = IdentifiedModel.from_json(model)
        (path, log), = _read_runs([data], format, rows, im, topic)
        tuning = _sampled_tuning(observer, _tuning(gain=gain, beta=beta, cutoff=cutoff,
                                                   time_constant=time_constant), [(path, log)])
        tau_d = make_observer(observer, im.robot(), **tuning).run(log)
        write_estimate_csv(out, log.t, tau_d, overwrite=overwrite)
    except (MbcdError, ValueError) as exc:
        err_console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    s = residual_summary(tau_d)
    summary = {"out": str(out), "data": path, "observer": observer,
               "tuning": {k: v for k, v in tuning.items() if k != "q_ref"},
               "samples": int(tau_d.shape[0]), "max": s["max"], "rms": s["rms"]}
    if as_json:
        print_json(summary)
    else:
        for j, (mx, rms) in enumerate(zip(s["max"], s["rms"])):
            typer.echo(f"joint {j + 1}: max |tau_d| {mx:.3f} N*m, RMS {rms:.3f} N*m")
        typer.echo(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add ``observe`` to the mbcd app."""
    app.command("observe")(observe_cmd)
