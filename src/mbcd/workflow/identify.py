"""Identification pipelines (paper sections 2.1 and 3.2): exciting trajectory design, the
(T, N) sweep, drive gains, identification and validation, from files to results.

Each function checks its output paths first (a refusal costs no minute of work), reads the
runs, calls the identification room and writes the result atomically. Robot objects and
parsed numbers come in; dataclasses or the room's own result types come out.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from ..errors import InputError


def read_run(spec: str, format: Optional[str] = None, rows: Optional[str] = None, drive_gains=None, *,
             joint_names=None, topic: Optional[str] = None):
    """Read one run, FILE or FILE@A:B (1-based inclusive data rows; ``rows`` is the range for a
    FILE without its own). ``joint_names``/``topic`` map a ROS 2 bag's JointState names to the
    model's joint order (ignored by the other formats)."""
    from ..io import read_log, split_data_spec

    path, r = split_data_spec(spec)
    if r is not None and rows is not None:
        raise InputError("give the row range either as FILE@A:B or with --rows, not both", file=path)
    return read_log(path, format=format, rows=r if r is not None else rows, drive_gains=drive_gains,
                    joint_names=joint_names, topic=topic)


def design_excitation(robot, limits: Path, harmonics: int, period: float, *, out: Path,
                      csv: Optional[Path] = None, rate: float = 100.0, overwrite: bool = False, progress=None,
                      **search):
    """Optimise an exciting trajectory (eq. 4; :func:`mbcd.identification.excitation.optimize_excitation`
    with ``search``: criterion, time_limit, seed, target, max_starts), write its JSON to ``out``
    and, if asked, a sampled CSV at ``rate`` Hz. Returns the search result."""
    from ..identification.excitation import ExcitationLimits, optimize_excitation
    from ..io.atomic import check_writable

    for path in (out, csv):  # fail before a minute of optimisation, not after it
        if path is not None:
            check_writable(path, overwrite)
    res = optimize_excitation(robot, ExcitationLimits.from_json(limits), harmonics, period, progress=progress,
                              **search)
    res.trajectory.to_json(out, overwrite=overwrite)
    if csv is not None:
        res.trajectory.to_csv(csv, rate=rate, overwrite=overwrite)
    return res


@dataclass
class SweepOutcome:
    """Every (T, N) pair's summary (``results``, with trajectories), the ``table`` of the
    numbers per pair, the ``best`` pair meeting every limit (None: none did) by ``key``."""

    results: list
    table: list
    best: Optional[dict]
    key: str

    def summary(self) -> dict:
        best = self.best
        return {"pairs": self.table, "best": None if best is None else
                {"period": best["period"], "harmonics": best["harmonics"], self.key: best[self.key]}}


def sweep_excitation(robot: str, limits: Path, periods: Sequence[float], harmonics: Sequence[int], *, out: Path,
                     criterion: str = "cond", overwrite: bool = False, **sweep_options) -> SweepOutcome:
    """:func:`mbcd.identification.excitation.sweep` over every (T, N) pair (``sweep_options``:
    time_limit, workers, scheduler, seed, progress), written to ``out`` with the best pair."""
    from ..identification.excitation import ExcitationLimits, sweep
    from ..io.atomic import check_writable, write_text
    from ..robots import load_robot

    check_writable(out, overwrite)  # fail before the work, not after it
    load_robot(robot)  # a bad robot fails here, not in every worker
    res = sweep(robot, ExcitationLimits.from_json(limits), periods, harmonics, criterion=criterion,
                **sweep_options)
    key = "cond" if criterion == "cond" else "logdet"
    ok = [r for r in res if r.get("limits_ok")]
    best = min(ok, key=lambda r: r[key]) if ok else None
    table = [{k: r.get(k) for k in ("period", "harmonics", "cond", "logdet", "seconds", "limits_ok")} for r in res]
    write_text(out, json.dumps({"robot": robot, "criterion": criterion, "results": res,
                                "best": None if best is None else {"period": best["period"],
                                                                   "harmonics": best["harmonics"],
                                                                   "trajectory": best["trajectory"]}},
                               indent=1), overwrite=overwrite)
    return SweepOutcome(res, table, best, key)


@dataclass
class DriveGainsOutcome:
    """Per method its summary (``gains`` N*m/A, ``warnings``, ...), and every warning once."""

    results: dict
    warnings: list


def fit_drive_gains(robot, unloaded: str, loaded: str, load_mass: float, *, format: Optional[str] = None,
                    rows: tuple = (None, None), method: Optional[str] = None, fixed=None,
                    friction_sign: tuple = (None, None)) -> DriveGainsOutcome:
    """Drive gains K from an unloaded and a loaded run (eqs. 9-10), by ``method`` or by every
    method of :data:`mbcd.identification.drive_gains.METHODS`; a disagreement of OLS and TLS
    is a warning of both."""
    from ..identification import compute_base_parameters, process
    from ..identification.drive_gains import METHODS, disagreement_warnings, estimate_drive_gains

    base = compute_base_parameters(robot)
    runs = []
    for spec, r in zip((unloaded, loaded), rows):
        log = read_run(spec, format, r)
        pr = process(log.t, log.q, log.qd, log.current, file=log.meta.get("source"), first_row=log.first_row)
        runs.append((pr.q, pr.qd, pr.qdd, pr.tau))
    methods = METHODS if method is None else (method,)
    results = {m: estimate_drive_gains(robot, base, runs[0], runs[1], load_mass, method=m, fixed=fixed,
                                       friction_sign=friction_sign[0],
                                       friction_sign_velocity=friction_sign[1]).summary()
               for m in methods}
    for w in disagreement_warnings(results):  # concerns both methods: in each one's --json warnings
        for m in ("ols", "tls"):
            results[m]["warnings"].append(w)
    return DriveGainsOutcome(results, list(dict.fromkeys(w for d in results.values() for w in d["warnings"])))


@dataclass
class IdentifyOutcome:
    """The identified ``model`` (written to ``out``) and the estimator's ``fit``."""

    model: object
    fit: object
    method: str
    out: Path

    def summary(self) -> dict:
        return {"method": self.method, "status": self.fit.status, "n_base": int(self.fit.pi_b.size),
                "friction_sign": self.model.friction_sign,
                "friction_sign_velocity": self.model.friction_sign_velocity,
                "load_friction": None if self.model.load_friction is None else self.model.load_friction.tolist(),
                "stribeck": self.model.meta.get("stribeck"),
                "residual_rms": self.fit.residual_rms.tolist(), "out": str(self.out)}


def identify_runs(robot, data: Sequence[str], *, out: Path, format: Optional[str] = None,
                  rows: Optional[str] = None, topic: Optional[str] = None, drive_gains=None, method: str = "sdp",
                  consistency: str = "full", mass_bound: Optional[float] = None,
                  friction_sign: tuple = (None, None), split_gaps: bool = False,
                  overwrite: bool = False, load_friction: bool = True,
                  load_friction_joints=None, stribeck: Optional[bool] = None) -> IdentifyOutcome:
    """Identify ``robot``'s dynamic parameters from the runs ``data`` (FILE or FILE@A:B each;
    :func:`mbcd.identification.identify`, with its load-dependent friction options; joints
    0-based) and write the model JSON to ``out``. ``stribeck``: fit the Stribeck term with the
    linear model (None: yes, unless the friction sign is a dead band, which the term cannot use;
    True with a dead band raises InputError)."""
    from ..identification import identify
    from ..io.atomic import check_writable

    check_writable(out, overwrite)  # fail before the work, not after it
    if rows is not None and len(data) > 1:
        raise InputError("--rows is for a single --data run; use FILE@A:B for several")
    logs = [read_run(d, format, rows, joint_names=robot.joint_names, topic=topic) for d in data]
    if stribeck is None:
        stribeck = friction_sign[0] != "dead_band"
    model, fit = identify(robot, logs, method=method, consistency=consistency, drive_gains=drive_gains,
                          friction_sign=friction_sign[0], friction_sign_velocity=friction_sign[1],
                          mass_upper_factor=mass_bound, split_gaps=split_gaps, load_friction=load_friction,
                          load_friction_joints=load_friction_joints, stribeck=stribeck)
    model.to_json(out, overwrite=overwrite)
    return IdentifyOutcome(model, fit, method, Path(out))


def validate_run(model: Path, data: str, *, format: Optional[str] = None, rows: Optional[str] = None,
                 current: str = "raw", plot: Optional[Path] = None, split_gaps: bool = False,
                 overwrite: bool = False):
    """Per-joint torque RMS and relative error of the model JSON ``model`` on the run ``data``
    (:func:`mbcd.identification.validate`); with ``plot``, measured vs predicted torque is drawn
    there. Returns the validation result."""
    from ..identification import IdentifiedModel, validate
    from ..io.atomic import check_writable

    if plot is not None:
        check_writable(plot, overwrite)  # fail before the work, not after it
    res = validate(IdentifiedModel.from_json(model), read_run(data, format, rows), current=current,
                   split_gaps=split_gaps)
    if plot is not None:
        from ..report.figures import save_figure, torque_comparison_figure

        rms = " ".join(f"{x:.2f}" for x in res.rms)
        fig = torque_comparison_figure(res.t - res.t[0], res.measured, res.predicted,
                                       title=f"{Path(data).name}: measured vs predicted torque (RMS {rms} N·m)")
        save_figure(fig, plot, overwrite=overwrite)
    return res
