"""``mbcd export`` (trajectory -> URScript / CSV / ROS YAML) and ``mbcd export-urdf``."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def _load_trajectory(path: Path, rate: float):
    """A sampled trajectory from an eq. 4 JSON (sampled at ``rate`` Hz) or a sampled CSV."""
    import json

    from mbcd.errors import InputError
    from mbcd.io.export import SampledTrajectory, read_trajectory_csv

    if path.suffix.lower() == ".json":
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise InputError("trajectory file not found", file=path) from None
        except json.JSONDecodeError as exc:
            raise InputError(f"not valid JSON ({exc}); expected an mbcd excitation "
                             "(kind 'mbcd.excitation', paper eq. 4)", file=path) from None
        if not isinstance(d, dict) or d.get("kind") != "mbcd.excitation":
            kind = d.get("kind") if isinstance(d, dict) else type(d).__name__
            raise InputError(f"'kind' is {kind!r}; expected 'mbcd.excitation' (a trajectory "
                             "written by mbcd's excitation design), or give a sampled CSV "
                             "t,q1..qn,qd1..qn[,qdd1..qddn]", file=path)
        from mbcd.identification.excitation import FourierTrajectory

        ft = FourierTrajectory.from_json(path)
        t, q, qd, qdd = ft.sample(rate)
        return SampledTrajectory(t=t, q=q, qd=qd, qdd=qdd,
                                 meta={"source": str(path), "rate_hz": rate, "period": ft.period})
    if not path.is_file():
        raise InputError("trajectory file not found", file=path)
    return read_trajectory_csv(path)


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export_cmd(
        trajectory: Path = typer.Option(..., "--trajectory",
                                        help="eq. 4 JSON (mbcd.excitation) or sampled CSV t,q..,qd..[,qdd..]"),
        out: Path = typer.Option(..., "--out", help="output file"),
        robot: str = typer.Option("ur10e", "--robot", help="bundled name (ur10e, panda) or URDF/MJCF path"),
        format: str = typer.Option("urscript", "--format", help="urscript | csv | ros-yaml"),
        rate: float = typer.Option(500.0, "--rate", help="sampling rate for a JSON trajectory, Hz"),
        mode: str = typer.Option("speedj", "--mode", help="URScript playback: speedj (velocity, as the paper) | servoj"),
        precision: int = typer.Option(6, "--precision", help="URScript decimals (rad, rad/s)"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing output"),
        as_json: bool = typer.Option(False, "--json", help="print a JSON summary on stdout"),
    ):
        """Export a trajectory for the real robot, after checking the joint limits."""
        from mbcd.errors import InputError
        from mbcd.io.export import check_limits, export_trajectory
        from mbcd.robots import load_robot

        from .common import console, print_json

        if not rate > 0:
            raise InputError(f"--rate {rate}: expected a positive rate in Hz")
        r = load_robot(robot)
        traj = _load_trajectory(trajectory, rate)
        options = {"mode": mode, "precision": precision} if format.lower() == "urscript" else {}
        path = export_trajectory(traj, r, format, out, overwrite=overwrite, **options)
        lim = check_limits(traj, r)
        summary = {"out": str(path), "format": format.lower(), "robot": r.name,
                   "samples": traj.n_samples, "duration": float(traj.t[-1] - traj.t[0]),
                   "qd_abs_max": lim["qd_abs_max"], "velocity_limit": lim["velocity_limit"]}
        if as_json:
            print_json(summary)
        else:
            console.print(f"wrote {path} ({format.lower()}, {traj.n_samples} samples, "
                          f"{summary['duration']:.3f} s); joint limits of {r.name} respected")

    @app.command("export-urdf")
    def export_urdf_cmd(
        model: Path = typer.Option(..., "--model", help="identified model JSON (mbcd identify)"),
        out: Path = typer.Option(..., "--out", help="output URDF"),
        robot: Optional[str] = typer.Option(None, "--robot",
                                            help="URDF to copy (default: the model's robot)"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing output"),
        as_json: bool = typer.Option(False, "--json", help="print a JSON summary on stdout"),
    ):
        """Write the identified inertial parameters into a copy of the robot's URDF."""
        from mbcd.identification.model import IdentifiedModel
        from mbcd.io.urdf_export import write_urdf
        from mbcd.robots import BUNDLED, load_robot

        from .common import console, print_json

        im = IdentifiedModel.from_json(model)
        spec = robot or (im.robot_name if im.robot_name in BUNDLED else (im.robot_source or im.robot_name))
        r = load_robot(spec)
        path = write_urdf(r, im.standard, out, overwrite=overwrite)
        if as_json:
            print_json({"out": str(path), "robot": r.name, "source": r.source,
                        "masses": im.parameters.mass})
        else:
            console.print(f"wrote {path}: identified inertials of {r.n_joints} links of {r.name}")

    @app.command("export-cpp")
    def export_cpp_cmd(
        model: Path = typer.Option(..., "--model", help="identified model JSON (mbcd identify)"),
        thresholds: Path = typer.Option(..., "--thresholds",
                                        help="static thresholds of the momentum observer (mbcd thresholds)"),
        out_dir: Path = typer.Option(..., "--out-dir", help="directory for params.txt and thresholds.txt"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace existing files"),
        as_json: bool = typer.Option(False, "--json", help="print a JSON summary on stdout"),
    ):
        """Write the model and thresholds as the text files examples/cpp/collision_monitor reads."""
        import numpy as np

        from mbcd.detection import StaticThresholds, load_thresholds, parameters_hash
        from mbcd.errors import InputError
        from mbcd.identification.model import IdentifiedModel
        from mbcd.io.atomic import check_writable
        from mbcd.io.control_files import write_parameter_file, write_threshold_file

        from .common import console, print_json

        params, thr_txt = out_dir / "params.txt", out_dir / "thresholds.txt"
        for path in (params, thr_txt):
            check_writable(path, overwrite)
        im = IdentifiedModel.from_json(model)
        thr = load_thresholds(thresholds)
        thr.check_compatible(robot=im.robot_name, parameters_hash=parameters_hash(im.standard),
                             n_joints=im.n_joints, observer_kind="momentum", file=thresholds)
        if not isinstance(thr, StaticThresholds) or thr.filter:
            raise InputError("the C++ example runs static bounds on the raw momentum estimate; expected thresholds "
                             "fitted with `mbcd thresholds --scheme static` (no band-pass or time-varying bounds)",
                             file=thresholds)
        if im.nonlinear_friction is not None:
            raise InputError("the model has nonlinear (Stribeck) friction, which the C++ example's parameter file "
                             "cannot carry; expected a model with the linear friction of eq. 1", file=model)
        gain = np.asarray(thr.observer["tuning"].get("gain", 50.0), float).reshape(-1)
        if gain.size > 1 and not np.all(gain == gain[0]):
            raise InputError(f"per-joint gains {gain.tolist()}; the C++ example takes one --gain for all joints",
                             file=thresholds)
        gain = float(gain[0])
        src = f"from {model.name} and {thresholds.name} (mbcd export-cpp)"
        write_parameter_file(params, im.standard, friction_sign=im.friction_sign,
                             sign_velocity=im.friction_sign_velocity, comments=[src], overwrite=overwrite)
        write_threshold_file(thr_txt, thr.lower, thr.upper, thr.min_duration,
                             comments=[src, f"momentum observer, gain {gain:g} 1/s: run with --gain {gain:g}"],
                             overwrite=overwrite)
        command = (f"collision_monitor {im.robot_source or im.robot_name + '.urdf'} {thr_txt} RUN.csv "
                   f"--params {params} --gain {gain:g}")
        if as_json:
            print_json({"params": str(params), "thresholds": str(thr_txt), "gain": gain, "command": command})
        else:
            console.print(f"wrote {params} and {thr_txt}; run: {command}")
