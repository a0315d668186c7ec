"""``mbcd simulate``: run the virtual robot and write a project CSV log."""
from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer


def _trajectory_from_file(vr, path: Path, duration: float):
    from mbcd.errors import InputError
    from mbcd.io import read_log
    from mbcd.sim import excitation, from_samples

    if path.suffix.lower() == ".json":
        try:
            coeffs = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"cannot read eq. 4 coefficients ({exc}); expected the JSON of `mbcd excite` "
                             "or one with wf, a, b, c", file=path) from None
        if coeffs.get("kind") == "mbcd.excitation":  # written by `mbcd excite --out`
            from mbcd.identification.excitation import FourierTrajectory
            from mbcd.sim import from_excitation

            traj = FourierTrajectory.from_json(path)
            if traj.n_joints != vr.n:
                raise InputError(f"the trajectory has {traj.n_joints} joints; the robot has {vr.n}", file=path)
            return from_excitation(traj, duration)
        missing = {"wf", "a", "b", "c"} - set(coeffs)
        if missing:
            raise InputError(f"missing keys {sorted(missing)}; expected wf, a (n x N), b (n x N), "
                             "c (n x 6) of paper eq. 4", file=path)
        return excitation(vr.nominal, None, coeffs=coeffs, duration=duration)
    log = read_log(path)
    log.check_joints(vr.n, file=path)
    return from_samples(log.t, log.q)


def simulate_cmd(
    out: Path = typer.Option(..., "--out", help="output log (.csv or .parquet)"),
    robot: str = typer.Option("ur10e", "--robot", help="bundled name (ur10e, panda) or URDF path"),
    trajectory: Optional[Path] = typer.Option(None, "--trajectory",
                                              help="reference: a log (t, q) or eq. 4 JSON"),
    preset: str = typer.Option("ptp", "--preset", help="hold | ptp | excite"),
    duration: float = typer.Option(10.0, "--duration", help="s"),
    rate: float = typer.Option(500.0, "--rate", help="log rate, Hz (100, 500, 1000)"),
    collision: List[str] = typer.Option([], "--collision",
                                        help="hard:t=..,link=.. | push:t=..,link=..,force=.."),
    noise: str = typer.Option("on", "--noise", help="on | off"),
    payload: Optional[float] = typer.Option(None, "--payload", help="flange payload mass, kg"),
    payload_com: Optional[str] = typer.Option(None, "--payload-com",
                                              help="payload centre of mass x,y,z in the last joint's frame, m "
                                                   "(default on the flange axis: then it loads no joint-6 torque, "
                                                   "and drive gains need an off-axis load)"),
    seed: int = typer.Option(0, "--seed"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing output"),
    as_json: bool = typer.Option(False, "--json", help="print a JSON summary on stdout"),
) -> None:
    """Simulate the virtual robot (MuJoCo, true dynamics, sensors, collisions) into a log."""
    import numpy as np
    from rich.console import Console
    from rich.progress import Progress

    from mbcd.errors import InputError, MbcdError
    from mbcd.io import write_log
    from mbcd.robots import load_robot
    from mbcd.sim import Payload, SensorConfig, VirtualRobot, default_truth, parse_collision

    console = Console(stderr=True, soft_wrap=True)
    try:
        from mbcd.io.atomic import check_writable

        check_writable(out, overwrite)  # fail before the work, not after it
        if noise not in ("on", "off"):
            raise InputError(f"--noise {noise!r}; expected on or off")
        nominal = load_robot(robot)
        from .common import parse_floats

        if payload_com is not None and payload is None:
            raise InputError("--payload-com without --payload; expected the payload mass too (kg)")
        com = (0.0, 0.0, 0.0) if payload_com is None else tuple(parse_floats(payload_com, 3, "--payload-com"))
        truth = default_truth(nominal, payload=None if payload is None else Payload(mass=payload, com=com))
        vr = VirtualRobot(nominal, truth,
                          sensors=SensorConfig() if noise == "on" else SensorConfig.off())
        if trajectory is not None:
            traj = _trajectory_from_file(vr, trajectory, duration)
        else:
            traj = vr.preset(preset, duration, np.random.default_rng([seed, 1]))
        colls = [parse_collision(c) for c in collision]
        with Progress(console=console, transient=True) as bar:
            task = bar.add_task("simulating", total=1.0)
            res = vr.run(traj, duration, rate=rate, collisions=colls, seed=seed,
                         progress=lambda f: bar.update(task, completed=f))
        path = write_log(res.log, out, overwrite=overwrite)
    except MbcdError as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    summary = {"out": str(path), "samples": res.log.n_samples, "rate_hz": rate,
               "collision_samples": int(res.log.collision.sum()),
               "max_tracking_error_rad": float(np.abs(res.q - res.q_ref).max()),
               "saturated_samples": res.log.meta["sim"]["saturated_samples"]}
    stop = res.log.meta["sim"].get("protective_stop")
    summary["protective_stop_time"] = None if stop is None else stop["time"]
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        console.print(f"wrote {path}: {summary['samples']} samples at {rate:g} Hz, "
                      f"{summary['collision_samples']} in collision, max tracking error "
                      f"{summary['max_tracking_error_rad']:.2e} rad")
        if stop is not None:
            console.print(f"protective stop at t = {stop['time']:.3f} s (joint {stop['joint']} deviated from "
                          "its path): the arm decelerated to rest and held its pose")


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to the mbcd app."""
    app.command("simulate")(simulate_cmd)
