"""``mbcd import-params``: a published parameter set as a model JSON (issue 16). The pipeline
is :func:`mbcd.workflow.import_params.import_parameters`."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from . import options as opt
from .options import AsJson, Overwrite, Robot, SignVelocity, TableFormat, TableFrictionSign
from .output import console, numbers, print_json


def import_params(
    table: Annotated[Path, typer.Option("--table", help="the parameter table to read")],
    format: TableFormat,
    out: opt.out("MODEL.json to write"),
    robot: Robot = "ur10e",
    frames: Optional[Path] = typer.Option(None, "--frames", metavar="URDF",
                                          help="paper-ur10e: the URDF whose joint frames the table is in "
                                               "(default: ur10e.urdf next to the table)"),
    friction_sign: TableFrictionSign = None,
    sign_velocity: SignVelocity = None,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Turn a published parameter set into a model JSON for validate, report, thresholds and
    detect: standard (eq. 3) and base parameters in the robot's joint frames, drive gains,
    Coulomb sign."""
    from ..robots import load_robot
    from ..workflow.import_params import import_parameters

    sign = None if friction_sign is None and sign_velocity is None else opt.friction_sign(friction_sign,
                                                                                          sign_velocity)
    res = import_parameters(load_robot(robot), table, format, out=out, frames=frames, friction_sign=sign,
                            overwrite=overwrite)
    if as_json:
        print_json(res.summary())
        return
    m = res.model
    gains = "none (give them to validate/detect with --drive-gains)" if m.drive_gains is None else \
        f"{numbers(m.drive_gains, '.4f')} N*m/A"
    console.print(f"{res.table.format} table {table}: {m.base.size} base parameters of {m.robot_name}, drive gains "
                  f"{gains}, friction sign {m.friction_sign}"
                  + (f" (v = {m.friction_sign_velocity:g} rad/s)" if m.friction_sign_velocity else ""))
    if res.frame_map is not None:
        fm = res.frame_map
        k = int(fm.origin_offsets.argmax())
        console.print(f"frames {res.frames} -> {m.robot_name}: joint frame origins moved by up to "
                      f"{1e3 * fm.origin_offsets[k]:.3f} mm (joint {k + 1}), rotated by up to "
                      f"{fm.rotation_angles.max():.3g} rad; axis lines apart by up to "
                      f"{1e3 * fm.axis_offsets.max():.3f} mm")
    console.print(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add ``import-params`` to the mbcd app."""
    app.command("import-params")(import_params)
