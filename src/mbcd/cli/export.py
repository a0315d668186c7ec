"""``mbcd export`` (trajectory -> URScript / CSV / ROS YAML; a loaded model's payload ->
URScript ``set_target_payload``), ``mbcd export-urdf`` (a loaded model's payload as a link fixed
to the flange) and ``mbcd export-cpp`` (the C++ example's text files; a loaded model's
parameters include the payload). Pipelines: :mod:`mbcd.workflow.export`,
:mod:`mbcd.workflow.controller`."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from . import options as opt
from .options import AsJson, ExportFormat, LoadedModel, Model, ModelRobot, Overwrite, Robot
from .output import console, print_json


def export(
    out: opt.out("output file"),
    trajectory: Optional[Path] = typer.Option(None, "--trajectory",
                                              help="eq. 4 JSON (mbcd.excitation) or sampled CSV t,q..,qd..[,qdd..]"),
    model: LoadedModel = None,
    robot: Robot = "ur10e",
    format: ExportFormat = "urscript",
    rate: float = typer.Option(500.0, "--rate", help="sampling rate for a JSON trajectory, Hz"),
    mode: str = typer.Option("speedj", "--mode", help="URScript playback: speedj (velocity, as the paper) | servoj"),
    precision: int = typer.Option(6, "--precision", help="URScript decimals (rad, rad/s)"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Export a trajectory for the real robot, after checking the joint limits.

    With --model LOADED.json (urscript) the program first sets the payload
    (set_target_payload, tool flange frame); --model alone writes a program that only sets it."""
    from mbcd.robots import load_robot
    from mbcd.workflow.export import export_trajectory_file

    res = export_trajectory_file(trajectory, load_robot(robot), format, out, rate=rate, mode=mode,
                                 precision=precision, model=model, overwrite=overwrite)
    if as_json:
        print_json(res.summary())
        return
    what = [] if res.samples is None else [f"{res.samples} samples, {res.duration:.3f} s"]
    if res.payload is not None:
        what.append(f"payload {res.payload[0]:.4f} kg (frame {res.flange})")
    tail = "" if res.samples is None else f"; joint limits of {res.robot} respected"
    console.print(f"wrote {res.out} ({res.format}, {', '.join(what)}){tail}", highlight=False)


def export_urdf(
    model: Model,
    out: opt.out("output URDF"),
    robot: ModelRobot = None,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Write the identified inertial parameters into a copy of the robot's URDF (a loaded
    model's payload: a link fixed to the flange)."""
    from mbcd.workflow.export import export_urdf as run_export

    res = run_export(model, out, robot, overwrite=overwrite)
    if as_json:
        print_json(res.summary())
        return
    pl = res.model.payload
    extra = "" if pl is None else f" and the payload ({pl.mass:.4f} kg, link mbcd_payload)"
    console.print(f"wrote {res.out}: identified inertials of {res.robot.n_joints} links of {res.robot.name}{extra}",
                  highlight=False)


def export_cpp(
    model: Model,
    thresholds: Path = typer.Option(..., "--thresholds", help="thresholds of momentum-observer channels (mbcd "
                                    "thresholds): static, time-varying, friction-aware or standstill, or "
                                    "several of them (multi)"),
    out_dir: Path = typer.Option(..., "--out-dir", help="directory for params.txt and thresholds.txt (created if missing)"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Write the model and thresholds as the text files examples/cpp/collision_monitor reads
    (thresholds.txt: format version 2 for one channel, 3 for several fused by OR, see
    mbcd.io.control_files; a loaded model's params.txt holds the loaded standard parameters,
    its last joint's line with the payload)."""
    from mbcd.workflow.controller import export_controller

    res = export_controller(model, thresholds, out_dir, overwrite=overwrite)
    if as_json:
        print_json(res.summary())
    else:
        console.print(f"wrote {res.params} and {res.thresholds} ({res.export.scheme}); run: {res.command}",
                      highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``export``, ``export-urdf`` and ``export-cpp`` to the mbcd app."""
    app.command("export")(export)
    app.command("export-urdf")(export_urdf)
    app.command("export-cpp")(export_cpp)
