"""``mbcd simulate``: run the virtual robot and write a project CSV log
(:func:`mbcd.workflow.simulate.simulate_run`)."""
from __future__ import annotations

from typing import Optional

import typer

from . import options as opt
from .options import (AsJson, Overwrite, Robot, Seed, SimCollisions, SimDuration, SimNoise, SimPayload, SimPayloadCom,
                      SimPayloadInertia, SimPreset, SimRate, SimTrajectory)
from .output import err_console, print_json


def simulate(
    out: opt.out("output log (.csv or .parquet)"),
    robot: Robot = "ur10e",
    trajectory: SimTrajectory = None,
    preset: SimPreset = "ptp",
    duration: SimDuration = 10.0,
    rate: SimRate = 500.0,
    collision: SimCollisions = [],
    noise: SimNoise = "on",
    payload: SimPayload = None,
    payload_com: SimPayloadCom = None,
    payload_inertia: SimPayloadInertia = None,
    seed: Seed = 0,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Simulate the virtual robot (MuJoCo, true dynamics, sensors, collisions) into a log."""
    from rich.progress import Progress

    from mbcd.errors import InputError
    from mbcd.io.atomic import check_writable
    from mbcd.robots import load_robot
    from mbcd.workflow.simulate import simulate_run

    check_writable(out, overwrite)  # fail before the work, not after it
    if noise not in ("on", "off"):
        raise InputError(f"--noise {noise!r}; expected on or off")
    com = _payload_com(payload, payload_com)
    inertia = _payload_inertia(payload, payload_inertia)
    nominal = load_robot(robot)
    with Progress(console=err_console, transient=True) as bar:
        task = bar.add_task("simulating", total=1.0)
        res = simulate_run(nominal, out, trajectory=trajectory, preset=preset, duration=duration, rate=rate,
                           collisions=collision, noise=noise == "on", payload=payload, payload_com=com,
                           payload_inertia=inertia, seed=seed,
                           overwrite=overwrite, progress=lambda f: bar.update(task, completed=f))
    s, stop = res.summary(), res.protective_stop
    if as_json:
        print_json(s)
        return
    err_console.print(f"wrote {res.path}: {s['samples']} samples at {rate:g} Hz, {s['collision_samples']} in "
                      f"collision, max tracking error {s['max_tracking_error_rad']:.2e} rad")
    if stop is not None:
        err_console.print(f"protective stop at t = {stop['time']:.3f} s (joint {stop['joint']} deviated from "
                          "its path): the arm decelerated to rest and held its pose")


def _payload_com(payload: Optional[float], text: Optional[str]) -> tuple:
    """--payload-com x,y,z (m; default on the flange axis), only with --payload."""
    from mbcd.errors import InputError

    if text is not None and payload is None:
        raise InputError("--payload-com without --payload; expected the payload mass too (kg)")
    return (0.0, 0.0, 0.0) if text is None else tuple(opt.parse_floats(text, 3, "--payload-com"))


def _payload_inertia(payload: Optional[float], text: Optional[str]):
    """--payload-inertia Ixx,Ixy,Ixz,Iyy,Iyz,Izz (kg*m^2), only with --payload; None: a point mass."""
    from mbcd.errors import InputError

    if text is not None and payload is None:
        raise InputError("--payload-inertia without --payload; expected the payload mass too (kg)")
    return None if text is None else tuple(opt.parse_floats(text, 6, "--payload-inertia"))


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to the mbcd app."""
    app.command("simulate")(simulate)
