"""``mbcd serve``: the virtual robot as a UR controller's RTDE server (protocol version 2) on a
loopback address, paced in real time (:mod:`mbcd.sim.rtde_server`)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from . import options as opt
from .options import (AsJson, LoopbackHost, Overwrite, Robot, Seed, SimCollisions, SimDuration, SimNoise, SimPayload,
                      SimPreset, SimRate, SimTrajectory)
from .output import err_console, print_json


def serve(
    robot: Robot = "ur10e",
    trajectory: SimTrajectory = None,
    preset: SimPreset = "hold",
    duration: SimDuration = 10.0,
    rate: SimRate = 500.0,
    collision: SimCollisions = [],
    noise: SimNoise = "on",
    payload: SimPayload = None,
    seed: Seed = 0,
    rtde_port: int = typer.Option(opt.RTDE_PORT, "--rtde-port", help="RTDE port (ur_rtde always uses 30004)"),
    host: LoopbackHost = "127.0.0.1",
    log: Optional[Path] = typer.Option(None, "--log", help="write what was served as the project CSV "
                                       "(t = the RTDE timestamp; plus the truth tau_ext, collision)"),
    timing: Optional[Path] = typer.Option(None, "--timing", help="write every sample's due and send time, step "
                                          "time and the GC pauses (.npz; for drop diagnostics)"),
    catch_up_gap: float = typer.Option(0.25, "--catch-up-gap", help="least spacing of two sends while catching "
                                       "up after a delay, in periods (0: back to back)"),
    gc_freeze: opt.GcFreeze = True,
    rt_priority: opt.RtPriority = None,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Serve the virtual robot over RTDE: the run starts at a client's start and ends after --duration."""
    from mbcd.errors import InputError
    from mbcd.io import write_log
    from mbcd.io.atomic import check_writable
    from mbcd.io.rtde_stream import write_timing
    from mbcd.robots import load_robot
    from mbcd._realtime import DEFAULT_RT_PRIORITY, apply_realtime
    from mbcd.sim.rtde_server import RtdeServer
    from mbcd.workflow.monitor import build_served_run, check_loopback

    if noise not in ("on", "off"):
        raise InputError(f"--noise {noise!r}; expected on or off")
    check_loopback(host)
    if not 0.0 <= catch_up_gap < 1.0:
        raise InputError(f"--catch-up-gap {catch_up_gap:g}; expected 0 <= gap < 1 (periods)")
    for p in (log, timing):
        if p is not None:
            check_writable(p, overwrite)  # fail before the work, not after it
    run, meta = build_served_run(load_robot(robot), trajectory=trajectory, preset=preset, duration=duration,
                                 rate=rate, collisions=collision, noise=noise == "on", payload=payload, seed=seed,
                                 keep=log is not None)
    # before the server starts its listener and session threads: they inherit the policy
    restore = apply_realtime(rt_priority, DEFAULT_RT_PRIORITY["serve"],
                             lambda text: err_console.print(f"serve: {text}", highlight=False))
    try:
        server = RtdeServer(run, rate, host=host, port=rtde_port, min_gap=catch_up_gap, gc_freeze=gc_freeze)
    except OSError as exc:
        restore()
        raise InputError(f"cannot serve on {host}:{rtde_port} ({exc.strerror or exc}); expected a free port, "
                         "or another --host in 127.0.0.0/8") from None
    err_console.print(f"serving the virtual {robot} over RTDE on {host}:{server.port}; the run "
                      f"({duration:g} s at {rate:g} Hz) starts at a client's start", highlight=False)
    try:
        summary = server.serve()
    except KeyboardInterrupt:
        server.stop()
        summary = server._summary(run.served, 0.0)
    finally:
        if log is not None and run.rows:
            write_log(run.log(meta), log, overwrite=overwrite)
        if timing is not None:
            write_timing(timing, server.timing(), overwrite=overwrite)
        restore()
    summary["log"] = None if log is None else str(log)
    if as_json:
        print_json(summary)
    else:
        err_console.print(f"served {summary['samples']} samples ({summary['late_samples']} late, max "
                          f"{summary['max_lateness_ms']:.1f} ms; {summary['catch_up_sends']} catch-up sends)"
                          + (f"; wrote {log}" if log else ""), highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``serve`` to the mbcd app."""
    app.command("serve")(serve)
