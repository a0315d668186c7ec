"""Every option that more than one command takes, defined once (typer ``Annotated`` aliases).

A command annotates its parameter with one of these, e.g. ``robot: Robot = "ur10e"`` or
``data: Runs``; the spelling, type, metavar and help text come from here, so ``--format``
reads the same in every command. Options of one command only stay in its module.

Lists in the help texts are derived from the library (the log formats from :mod:`mbcd.io`,
the observer kinds from :mod:`mbcd.observers`, the export formats from
:mod:`mbcd.io.export`, the bundled robots from :mod:`mbcd.robots`), never written twice.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from ..io import log_formats
from ..io.export import EXPORT_FORMATS
from ..io.params_table import GAIN_COLUMN, TABLE_FORMATS
from ..model.parameters import PARAMETER_NAMES
from ..observers import KINDS
from ..robots import BUNDLED

ROBOT_HELP = f"bundled robot name ({', '.join(BUNDLED)}) or URDF/MJCF path"
RUN_HELP = "FILE or FILE@A:B (data rows A to B, 1-based, inclusive)"
ROWS_HELP = "data rows A:B (1-based, inclusive)"
FORMAT_HELP = f"log format: {' | '.join(log_formats())} (default: from the file)"

# -- robot, runs, log formats ----------------------------------------------------------
Robot = Annotated[str, typer.Option("--robot", help=ROBOT_HELP)]
JointOrder = Annotated[Optional[str], typer.Option(
    "--robot", help=f"ROS 2 bag: map the joint names to this robot's order ({ROBOT_HELP})")]
ModelRobot = Annotated[Optional[str], typer.Option(
    "--robot", help=f"{ROBOT_HELP} (default: the model's robot)")]
Runs = Annotated[List[str], typer.Option(
    "--data", help=f"run(s), each {RUN_HELP}; several: --data RUN1 RUN2 ... or --data RUN1 --data RUN2")]
Run = Annotated[str, typer.Option("--data", help=f"run: {RUN_HELP}")]
OptionalRun = Annotated[Optional[str], typer.Option("--data", help=f"run: {RUN_HELP}")]
Rows = Annotated[Optional[str], typer.Option(
    "--rows", metavar="A:B", help=f"{ROWS_HELP}, for every run given without its own @A:B")]
LogFormat = Annotated[Optional[str], typer.Option("--format", help=FORMAT_HELP)]
ExportFormat = Annotated[str, typer.Option("--format", help=f"output format: {' | '.join(EXPORT_FORMATS)}")]
TableFormat = Annotated[str, typer.Option(
    "--format", help=f"parameter table format: {' | '.join(TABLE_FORMATS)} (paper-ur10e: the paper's "
                     "UR10E_parameters.txt, in its URDF's joint frames; csv: a header of the 14 eq. 3 names "
                     f"{', '.join(PARAMETER_NAMES)} and optionally {GAIN_COLUMN}, then one row per joint in joint "
                     "order, in the robot's own frames)")]
Topic = Annotated[Optional[str], typer.Option(
    "--topic", help="ROS 2 bag: the JointState topic (default: the bag's only one; info: every one)")]
DriveGains = Annotated[Optional[str], typer.Option(
    "--drive-gains", metavar="K1,..,Kn", help="drive gains in N*m/A, one per joint: tau = K*i (eqs. 9-10)")]

#: context settings of a command taking ``Runs``: the runs after the first one of
#: ``--data RUN1 RUN2 ...`` arrive as extra arguments (click has no nargs=-1 options)
SEVERAL_RUNS = {"allow_extra_args": True}


def runs(ctx: typer.Context, data: List[str]) -> List[str]:
    """Every run of ``--data RUN1 RUN2 ...`` and ``--data RUN1 --data RUN2`` (SEVERAL_RUNS)."""
    return [*data, *ctx.args]


# -- models and outputs ----------------------------------------------------------------
Model = Annotated[Path, typer.Option("--model", help="identified model JSON (mbcd identify)")]
StoredModel = Annotated[Optional[Path], typer.Option(
    "--model", help="identified model JSON (default: the one named in THR.json)")]
LoadedModel = Annotated[Optional[Path], typer.Option(
    "--model", metavar="LOADED.json", help="loaded model (mbcd payload): also set its payload on the robot")]
#: --split-gaps: a log with gaps in its time column is processed as gap-free segments
SplitGaps = Annotated[bool, typer.Option("--split-gaps", help="process a log with gaps in its time column (a step > "
                                         "5x the median step) as separate gap-free segments instead of refusing it")]

Overwrite = Annotated[bool, typer.Option("--overwrite", help="replace existing output files")]
AsJson = Annotated[bool, typer.Option("--json", help="print a machine-readable JSON summary on stdout")]


def out(help: str):
    """``--out PATH`` with the command's own description of what it writes."""
    return Annotated[Path, typer.Option("--out", help=help)]


def plot(what: str):
    """``--plot FILE``: also draw ``what`` to a PNG/PDF (never replaced without --overwrite)."""
    return Annotated[Optional[Path], typer.Option("--plot", help=f"also draw {what} to this PNG/PDF file")]


# -- observers -------------------------------------------------------------------------
KIND_LIST = " | ".join(KINDS)
Observers = Annotated[Optional[List[str]], typer.Option(
    "--observer", metavar="KIND[:key=value,...]",
    help=f"observer channel KIND or KIND:key=value,... (KIND: {KIND_LIST}; keys: make_observer tunings gain, "
         "beta, cutoff, time_constant, ..., and band=F_LOW:F_HIGH Hz); repeat for several channels fused by OR, "
         "e.g. --observer ndob:beta=5 --observer ndob:beta=30 (default: momentum)")]
ExpectedObserver = Annotated[Optional[str], typer.Option(
    "--observer", metavar="KIND", help=f"refuse unless THR.json (one channel) was fitted on this observer ({KIND_LIST})")]
Gain = Annotated[Optional[float], typer.Option("--gain", help="momentum observer gain, 1/s")]
Beta = Annotated[Optional[float], typer.Option("--beta", help="NDOB convergence rate, 1/s")]
Cutoff = Annotated[Optional[float], typer.Option("--cutoff", help="fdyn/direct cut-off, rad/s")]
TimeConstant = Annotated[Optional[float], typer.Option("--time-constant", help="smo/kalman time constant, s")]
BandPass = Annotated[Optional[str], typer.Option(
    "--band-pass", metavar="F_LOW:F_HIGH",
    help="band-pass every channel's estimate between F_LOW and F_HIGH Hz (Ho and Song 2013) before the bounds")]
TwoChannel = Annotated[bool, typer.Option(
    "--two-channel", help="with --band-pass: each observer gives two channels, its raw estimate and the "
                          "band-passed one, fused by OR (Haddadin et al. 2008)")]


def tuning(**opts) -> dict:
    """The shared observer tuning options the user gave (None: not given)."""
    return {k: v for k, v in opts.items() if v is not None}


# -- identification --------------------------------------------------------------------
# literal (importing mbcd.identification costs a second at start-up); tests/test_cli_options.py
# checks that they name DEFAULT_SIGN_VELOCITY and DEAD_BAND_VELOCITY
FrictionSign = Annotated[Optional[str], typer.Option(
    "--friction-sign", help="Coulomb sign s(qd): exact | smooth (tanh(qd/v)) | dead-band (0 for |qd| < v); "
                            "default smooth with v = 0.002 rad/s")]
SignVelocity = Annotated[Optional[float], typer.Option(
    "--sign-velocity", help="v of the friction sign, rad/s (smooth default 0.002, dead-band default 0.002); "
                            "alone: smooth with this v, 0 = exact")]

#: import-params: the sign a published parameter set was identified with (its own default)
TableFrictionSign = Annotated[Optional[str], typer.Option(
    "--friction-sign", help="Coulomb sign s(qd) the table was identified with: exact | smooth (tanh(qd/v)) | "
                            "dead-band (default exact, eq. 1's sign(qd), as the paper's)")]


# -- turning option texts into values ------------------------------------------------------
def parse_floats(text: Optional[str], n: Optional[int] = None, name: str = "value"):
    """'10,10.7,8.46' -> array; checks the count when n is given (None: not given)."""
    import numpy as np

    from ..errors import InputError

    if text is None:
        return None
    try:
        v = np.array([float(x) for x in text.split(",") if x.strip()])
    except ValueError as exc:
        raise InputError(f"{name} '{text}' is not a comma-separated list of numbers") from exc
    if n is not None and v.size != n:
        raise InputError(f"{name} has {v.size} values; expected {n} (one per joint)")
    return v


def friction_sign(kind: Optional[str], velocity: Optional[float]) -> tuple:
    """(kind, v) from --friction-sign / --sign-velocity; InputError naming the options."""
    from ..errors import InputError
    from ..identification.estimation import friction_sign_setting

    try:
        return friction_sign_setting(kind, velocity)
    except ValueError as exc:
        raise InputError(f"--friction-sign/--sign-velocity: {exc}") from None


def band(text: Optional[str]) -> Optional[dict]:
    """--band-pass F_LOW:F_HIGH -> a band-pass spec (None: not given)."""
    from ..workflow.channels import parse_band

    return parse_band(text) if text else None


# -- the virtual robot's run (simulate, serve) and live monitoring ------------------------------
SimTrajectory = Annotated[Optional[Path], typer.Option("--trajectory", help="reference: a log (t, q) or eq. 4 JSON")]
SimPreset = Annotated[str, typer.Option("--preset", help="hold | ptp | excite")]
SimDuration = Annotated[float, typer.Option("--duration", help="s")]
SimRate = Annotated[float, typer.Option("--rate", help="log rate, Hz (100, 500, 1000)")]
SimCollisions = Annotated[List[str], typer.Option(
    "--collision", help="hard:t=..,link=.. | push:t=..,link=..,force=..")]
SimNoise = Annotated[str, typer.Option("--noise", help="on | off")]
SimPayload = Annotated[Optional[float], typer.Option("--payload", help="flange payload mass, kg")]
SimPayloadCom = Annotated[Optional[str], typer.Option(
    "--payload-com", help="payload centre of mass x,y,z in the last joint's frame, m (default on the flange axis: "
    "then it loads no joint-6 torque, and drive gains need an off-axis load)")]
SimPayloadInertia = Annotated[Optional[str], typer.Option(
    "--payload-inertia", help="payload inertia about its centre of mass Ixx,Ixy,Ixz,Iyy,Iyz,Izz in the last "
    "joint's frame, kg*m^2 (default 0: a point mass)")]
Seed = Annotated[int, typer.Option("--seed")]
#: ur_rtde's RTDEReceiveInterface always connects to this port
RTDE_PORT = 30004
LoopbackHost = Annotated[str, typer.Option(
    "--host", help="loopback address to serve on (all of 127.0.0.0/8 is loopback: give each served robot its own)")]
GcFreeze = Annotated[bool, typer.Option(
    "--gc-freeze/--no-gc-freeze", help="freeze the objects of the setup out of the garbage collector's reach before "
    "the run")]
RtPriority = Annotated[Optional[int], typer.Option(
    "--rt-priority", help="real-time scheduler (SCHED_FIFO; threads started later, e.g. ur_rtde's receive thread, "
    "inherit it) at this priority, 1-99 (needs root or an rtprio limit); default: tried (serve 10, monitor 11), "
    "else the normal scheduler with a note; 0: the normal scheduler")]
