"""The user's report (``mbcd report``): DIR/report.html with its figures embedded and
DIR/summary.json, drawn from :class:`mbcd.workflow.report.ReportData` (validation results,
parameters, friction curves, detections: arrays and dicts). Imports no algorithm; the figures
are the demo report's (:mod:`.figures`, :mod:`.detection_plot`)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .detection_plot import plot_detection
from .figures import friction_figure, residual_figure, torque_comparison_figure, torque_overlay_figure
from .html import Report


def write_user_report(data, out: Path, overwrite: bool = False) -> Path:
    """Write DIR/report.html and DIR/summary.json (atomically; existing files only with
    ``overwrite``) for ``data``, a :class:`mbcd.workflow.report.ReportData`; sets its ``out``
    and ``figures``. Returns the HTML path."""
    from ..io.atomic import atomic_write

    out = Path(out)
    main = data.models[0]
    rep = Report(f"mbcd report: {main.label}")
    _introduction(rep, data)
    _fit(rep, data)
    _parameters(rep, data)
    _consistency(rep, data)
    _friction(rep, data)
    if data.thresholds is not None:
        _detection(rep, data)
    out.mkdir(parents=True, exist_ok=True)
    path = rep.write(out / "report.html", overwrite=overwrite)
    data.out, data.figures = out, rep.n_figures
    with atomic_write(out / "summary.json", overwrite=overwrite) as f:
        json.dump(data.summary(), f, indent=1)
    return path


def _introduction(rep, data) -> None:
    m = data.models[0]
    im = m.model
    rep.paragraph(f"Model {m.path} ({im.robot_name}, {im.method or 'method not recorded'}, {im.base.size} base "
                  f"parameters, Coulomb sign {im.friction_sign} v = {im.friction_sign_velocity:g} rad/s"
                  + ("" if im.nonlinear_friction is None else ", Stribeck friction")
                  + ("" if im.load_friction is None else ", load-dependent friction mu "
                     + " ".join(f"{x:.3f}" for x in im.load_friction)) + ")"
                  + (f", compared with {', '.join(str(c.path) for c in data.models[1:])}" if len(data.models) > 1
                     else "") + f". Runs: {', '.join(r.data for r in data.runs)} (FILE@A:B: data rows A to B, "
                  "1-based, inclusive)."
                  + ("" if data.thresholds is None else f" Thresholds: {data.thresholds}."))
    rep.paragraph("Measured torque: K × raw motor current with the model's drive gains K (or the log's own "
                  "torque), as `mbcd validate` computes it; predicted: the model's inverse dynamics (eq. 1) on "
                  "the filtered q, qd, qdd. RMS and relative error (RMS of the error / RMS of the measured "
                  "torque) per joint, N·m.")


def _fit(rep, data) -> None:
    """Per run: the RMS table (a row per model) and the torque and residual figures."""
    rep.heading("1. Torque fit per run and joint")
    labels = data.labels
    n = data.models[0].model.n_joints
    for r in data.runs:
        rows = [[lab] + list(v.rms) + [float(np.mean(v.rms))] for lab, v in zip(labels, r.validations)]
        rows += [[f"{lab}, relative"] + list(v.relative_error) + [float(np.mean(v.relative_error))]
                 for lab, v in zip(labels, r.validations)]
        rep.table(["model"] + [f"J{j + 1}" for j in range(n)] + ["mean"], rows,
                  caption=f"{r.data}: RMS error (N·m) and relative error, raw current, "
                          f"{r.validations[0].samples} samples")
        v0 = r.validations[0]
        t = v0.t - v0.t[0]
        name = Path(r.data).name
        if len(labels) == 1:
            fig = torque_comparison_figure(t, v0.measured, v0.predicted, labels=("measured K·i", labels[0]),
                                           title=f"{name}: measured vs predicted torque")
        else:
            fig = torque_overlay_figure(t, v0.measured, {lab: v.predicted for lab, v in zip(labels, r.validations)},
                                        title=f"{name}: measured vs predicted torque")
        rep.figure(fig, f"{r.data}: measured and predicted torque (t from the run's first sample).")
        rep.figure(residual_figure(t, {lab: v.predicted - v.measured for lab, v in zip(labels, r.validations)},
                                   title=f"{name}: residual, predicted - measured"),
                   f"{r.data}: residual per joint, predicted - measured, with its RMS.")


def _cell(x):
    return "" if x is None or (isinstance(x, float) and not np.isfinite(x)) else float(x)


def _parameters(rep, data) -> None:
    """The model's base parameters with standard deviations, its standard vector and drive gains."""
    m = data.models[0]
    im = m.model
    rep.heading("2. Parameters")
    if im.drive_gains is not None:
        rep.table(["joint"] + [f"J{j + 1}" for j in range(im.n_joints)], [["K, N·m/A"] + list(im.drive_gains)],
                  caption="Drive gains (eqs. 9-10)")
    std = [None] * im.base.size if im.std is None else list(im.std)
    rel = [None] * im.base.size if im.relative_std is None else [100 * x for x in im.relative_std]
    rep.table(["#", "base parameter (eq. 5)", "value", "std", "relative std, %"],
              [[k + 1, lab, float(v), _cell(s), _cell(rs)]
               for k, (lab, v, s, rs) in enumerate(zip(im.base_set.labels, im.base, std, rel))],
              caption=f"{m.label}: base parameters" + (" (the model carries no standard deviations)"
                                                        if im.std is None else " and their standard deviations"))
    names = list(data.parameter_names)
    block = np.asarray(im.standard, float).reshape(im.n_joints, -1)
    rep.table(["joint"] + names, [[j + 1] + list(row) for j, row in enumerate(block)],
              caption=f"{m.label}: standard parameters (eq. 3; kg·m², kg·m, kg, N·m·s/rad, N·m), "
                      "the vector the model's inverse dynamics uses")


def _consistency(rep, data) -> None:
    """Eq. 8: the smallest eigenvalue of each link's pseudo-inertia, per model."""
    rep.heading("3. Physical consistency (eq. 8)")
    n = data.models[0].model.n_joints
    rep.table(["link"] + [f"{m.label}: min eigenvalue" for m in data.models],
              [[j + 1] + [float(m.lmi[j]) for m in data.models] for j in range(n)],
              caption=f"Smallest eigenvalue of each link's pseudo-inertia matrix (eq. 8's LMI; >= "
                      f"{data.lmi_tolerance:g}: consistent)")
    for m in data.models:
        bad = [str(j + 1) for j, x in enumerate(m.lmi) if not x >= data.lmi_tolerance]
        rep.paragraph(f"{m.label}: " + ("physically consistent (every link's pseudo-inertia is positive "
                                        "semidefinite)." if m.consistent else
                                        f"not physically consistent: negative eigenvalue on link(s) {', '.join(bad)}."))


def _friction(rep, data) -> None:
    """Friction curves F(qd) of eq. 1 over the runs' velocities, and their parameters."""
    rep.heading("4. Friction")
    rep.figure(friction_figure(data.friction_qd, data.friction),
               "Friction torque F(qd) = fv qd + fc s(qd) + fo (eq. 1; with the Stribeck term where the model "
               "has one) per joint, evaluated by each model's own friction function over the velocity range "
               "of the runs.")
    m = data.models[0]
    fp = m.friction_parameters()
    rep.table(["joint", "fv, N·m·s/rad", "fc, N·m", "fo, N·m", "Stribeck fs, N·m", "Stribeck vst, rad/s"],
              [[j + 1, fp["fv"][j], fp["fc"][j], fp["fo"][j], _cell(fp["fs"][j]), _cell(fp["vst"][j])]
               for j in range(m.model.n_joints)], caption=f"{m.label}: friction parameters")


def _detection(rep, data) -> None:
    """Per run: the estimate against the bounds with events marked (``mbcd detect``'s result)."""
    rep.heading("5. Collision detection")
    rep.paragraph(f"Every run checked with the observers and bounds of {data.thresholds} against the model "
                  f"{data.models[0].path}, exactly as `mbcd detect` does (times in the log's own clock).")
    for r in data.runs:
        s = r.detection.summary()
        if not s["detected"]:
            rep.paragraph(f"{r.data}: no collision detected.")
        else:
            multi = "channel" in s
            rep.table(["event", "time, s", "joints"] + (["channel"] if multi else []),
                      [[k + 1, e["time"], " ".join(map(str, e["joints"]))]
                       + ([r.detection.outcome.names[e["channel"]]] if multi else [])
                       for k, e in enumerate(s["events"])],
                      caption=f"{r.data}: collision detected at t = {s['first_time']:.4f} s")
        est, bounds, events, title = r.detection_plot
        log = r.detection.log
        rep.figure(plot_detection(log.t, est, bounds, events, collision=log.collision, title=title),
                   f"{r.data}: disturbance estimate against the bounds (dashed), events marked (dotted).")
