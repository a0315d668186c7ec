"""The user's report (``mbcd report``, issue 16): one identified model, and optionally others to
compare, validated on the user's runs exactly as ``mbcd validate`` does (raw current), their
parameters and LMI eigenvalues (eq. 8), their friction curves (eq. 1) over the velocities of the
runs, and with thresholds the detection of ``mbcd detect`` on each run.

This module computes; :mod:`mbcd.report.user` draws the HTML from the :class:`ReportData` it
returns (arrays and dicts only), and the CLI prints its :meth:`ReportData.summary`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..errors import InputError
from ..model.parameters import PARAMETER_NAMES

#: an LMI eigenvalue (eq. 8) below this counts as negative: the demo report's tolerance, so
#: that an SDP solution on the boundary (eigenvalue -1e-12) is not called inconsistent
LMI_TOLERANCE = -1e-8
#: points of each joint's friction curve
FRICTION_POINTS = 401
#: the half-width (rad/s) of a friction curve's range when a joint did not move in the runs
MIN_VELOCITY_SPAN = 0.1


@dataclass
class ModelInfo:
    """One model of the report: its ``label`` (file stem), ``path``, the IdentifiedModel ``model``,
    its eq. 8 ``lmi`` (n,) smallest pseudo-inertia eigenvalue per link and ``consistent``
    (every one >= :data:`LMI_TOLERANCE`)."""

    label: str
    path: Path
    model: object
    lmi: np.ndarray
    consistent: bool

    def friction_parameters(self) -> dict:
        """Per joint (lists): eq. 1's fv (N*m*s/rad), fc, fo (N*m) as the model's Robot uses
        them, i.e. the Stribeck model's on the joints it fits, and there also its fs (N*m),
        vst (rad/s) and ``stribeck`` True."""
        m = self.model
        out = {k: np.asarray(v, float).copy() for k, v in m.friction.items()}
        nf = m.nonlinear_friction
        n = m.n_joints
        fitted = np.zeros(n, bool) if nf is None else np.asarray(nf.fitted, bool)
        out["fs"], out["vst"] = np.full(n, np.nan), np.full(n, np.nan)
        for k in ("fv", "fc", "fo", "fs", "vst"):
            if nf is not None:
                out[k][fitted] = np.asarray(getattr(nf, k), float)[fitted]
        lists = {k: [None if np.isnan(x) else float(x) for x in v] for k, v in out.items()}  # JSON: no NaN
        return {**lists, "stribeck": fitted.tolist()}

    def summary(self) -> dict:
        m = self.model
        return {"label": self.label, "path": str(self.path), "robot": m.robot_name, "method": m.method,
                "n_base": int(m.base.size), "drive_gains": None if m.drive_gains is None else m.drive_gains.tolist(),
                "friction_sign": m.friction_sign, "friction_sign_velocity": m.friction_sign_velocity,
                "friction": self.friction_parameters(), "lmi_min_eigenvalues": self.lmi.tolist(),
                "physically_consistent": bool(self.consistent)}


@dataclass
class RunReport:
    """One run: the ``data`` spec as given (FILE or FILE@A:B), each model's
    :class:`mbcd.identification.validation.ValidationResult` in ``validations`` (the models'
    order), the ``detection`` (:class:`mbcd.workflow.detect.DetectRun`) and its plot arrays
    ``detection_plot`` (:func:`mbcd.workflow.detect.detection_plot_data`) with --thresholds."""

    data: str
    validations: list
    detection: object = None
    detection_plot: Optional[tuple] = None

    def summary(self, labels: Sequence[str]) -> dict:
        main = self.validations[0]
        out = {"data": self.data, "current": "raw", "samples": int(main.samples), "rms": main.rms.tolist(),
               "relative_error": main.relative_error.tolist(),
               "models": [{"model": lab, "rms": v.rms.tolist(), "relative_error": v.relative_error.tolist()}
                          for lab, v in zip(labels, self.validations)]}
        if self.detection is not None:
            out["detection"] = self.detection.summary()
        return out


@dataclass
class ReportData:
    """Everything :func:`mbcd.report.user.write_user_report` draws: the ``models`` (the first is
    the report's, the rest --compare), the ``runs``, the friction curves (``friction_qd`` (M, n)
    rad/s, one velocity grid per joint column, and per model label F (M, n) N*m) and the
    ``thresholds`` file (None: no detection)."""

    models: list
    runs: list
    friction_qd: np.ndarray
    friction: dict
    thresholds: Optional[Path] = None
    out: Optional[Path] = None
    figures: int = 0
    #: names of the 14 parameters of a joint's block (eq. 3), for the parameter table
    parameter_names: tuple = ()
    #: an LMI eigenvalue below this is negative (:data:`LMI_TOLERANCE`)
    lmi_tolerance: float = LMI_TOLERANCE

    @property
    def labels(self) -> list:
        return [m.label for m in self.models]

    def summary(self) -> dict:
        main = self.models[0]
        return {"kind": "mbcd.report_summary", "model": str(main.path),
                "compare": [str(m.path) for m in self.models[1:]],
                "thresholds": None if self.thresholds is None else str(self.thresholds),
                "out": None if self.out is None else str(self.out), "figures": self.figures,
                "models": [m.summary() for m in self.models],
                "runs": [r.summary(self.labels) for r in self.runs]}


def _labels(paths: Sequence[Path]) -> list:
    """Unique labels: the file stem, the parent folder added where two stems are equal."""
    stems = [Path(p).stem for p in paths]
    return [f"{Path(p).parent.name}/{s}" if stems.count(s) > 1 else s for p, s in zip(paths, stems)]


def load_models(paths: Sequence[Path]) -> list:
    """:class:`ModelInfo` of each model file (InputError naming a missing or bad one)."""
    from ..identification import IdentifiedModel, lmi_min_eigenvalues

    out = []
    for label, p in zip(_labels(paths), paths):
        im = IdentifiedModel.from_json(Path(p))
        lmi = lmi_min_eigenvalues(im.standard, "full")  # eq. 8: pseudo-inertia of each link
        out.append(ModelInfo(label, Path(p), im, lmi, bool(np.all(lmi >= LMI_TOLERANCE))))
    n = {m.model.n_joints for m in out}
    if len(n) > 1:
        raise InputError(f"the models have different joint counts ({', '.join(map(str, sorted(n)))}); "
                         "expected models of one robot", file=paths[0])
    return out


def velocity_grid(qd_min, qd_max, points: int = FRICTION_POINTS) -> np.ndarray:
    """(points + 1, n): per joint column a sorted velocity grid (rad/s) over [qd_min, qd_max],
    zero added when inside (where the Coulomb sign switches); a joint that did not move gets
    +-:data:`MIN_VELOCITY_SPAN`."""
    lo, hi = np.asarray(qd_min, float), np.asarray(qd_max, float)
    still = hi - lo < 1e-9
    lo, hi = np.where(still, lo - MIN_VELOCITY_SPAN, lo), np.where(still, hi + MIN_VELOCITY_SPAN, hi)
    cols = []
    for a, b in zip(lo, hi):
        g = np.linspace(a, b, points)
        cols.append(np.sort(np.append(g, 0.0 if a < 0.0 < b else b)))
    return np.stack(cols, axis=1)


def _check_out(out: Path, overwrite: bool) -> None:
    """Refuse an existing DIR/report.html or DIR/summary.json without ``overwrite``, before the work."""
    from ..io.atomic import check_writable

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("is a file; expected a directory for report.html and summary.json", file=out)
    if out.is_dir():
        for name in ("report.html", "summary.json"):
            check_writable(out / name, overwrite)
    elif not out.parent.is_dir():
        raise InputError(f"cannot create it: directory '{out.parent}' does not exist", file=out)


def compute_report(model: Path, data: Sequence[str], *, format: Optional[str] = None,
                   thresholds: Optional[Path] = None, compare: Sequence[Path] = (),
                   out: Optional[Path] = None, overwrite: bool = False) -> ReportData:
    """Validate ``model`` and each ``compare`` model on every run of ``data`` (FILE or FILE@A:B,
    1-based inclusive rows), as :func:`mbcd.workflow.identify.validate_run` does (raw current);
    with ``thresholds``, detect on each run as ``mbcd detect`` does
    (:func:`mbcd.workflow.detect.detect_run`); friction curves over the runs' velocities."""
    from ..identification import validate
    from .detect import detect_run, detection_plot_data
    from .identify import read_run

    if not data:
        raise InputError("no run given; expected --data RUN")
    if out is not None:
        _check_out(out, overwrite)
    if thresholds is not None and not Path(thresholds).is_file():
        raise InputError("thresholds file not found", file=thresholds)
    models = load_models([Path(model), *map(Path, compare)])
    runs, lo, hi = [], None, None
    for spec in data:
        log = read_run(spec, format)  # the reading of validate_run: K i from the model's gains
        vals = [validate(m.model, log, current="raw") for m in models]
        lo = log.qd.min(axis=0) if lo is None else np.minimum(lo, log.qd.min(axis=0))
        hi = log.qd.max(axis=0) if hi is None else np.maximum(hi, log.qd.max(axis=0))
        rep = RunReport(str(spec), vals)
        if thresholds is not None:
            rep.detection = detect_run(Path(thresholds), str(spec), model=Path(model), format=format)
            rep.detection_plot = detection_plot_data(rep.detection)
        runs.append(rep)
    grid = velocity_grid(lo, hi)
    # each model's own friction (eq. 1, with its sign and Stribeck term): the core's Robot.friction
    friction = {m.label: m.model.friction_torque(grid) for m in models}
    return ReportData(models, runs, grid, friction, None if thresholds is None else Path(thresholds),
                      None if out is None else Path(out), parameter_names=PARAMETER_NAMES)
