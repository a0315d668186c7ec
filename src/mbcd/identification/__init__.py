"""Dynamic identification (paper section 2.1 and 3.2): base parameters, exciting
trajectories (:mod:`.excitation`), processing, OLS/WLS/SDP estimation (:mod:`.estimation`, with
the parameter covariance in :mod:`.covariance` and the Coulomb sign in :mod:`.friction_sign`),
drive gains and validation.

Imports :mod:`mbcd.model` (and :mod:`mbcd.io` for Logs); never ``sim`` or ``cli``.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .base_parameters import BaseParameters, compute_base_parameters
from .covariance import hac_covariance
from .estimation import Fit, check_excitation, lmi_min_eigenvalues, observation, ols, sdp, wls
from .friction_sign import DEFAULT_SIGN_VELOCITY, friction_sign_setting, with_friction_sign
from .model import IdentifiedModel
from .payload import PayloadFit, PayloadParameters, identify_payload
from .processing import Segments, check_time_steps, lowpass, min_filter_samples, process, process_log, process_segments
from .validation import ValidationResult, validate

METHODS = ("ols", "wls", "sdp")


def identify(robot, logs, *, method: str = "sdp", consistency: str = "full", drive_gains=None,
             friction_sign: str | None = None, friction_sign_velocity: float | None = None,
             mass_upper_factor: float | None = None, base: BaseParameters | None = None, nominal=None,
             processing: dict | None = None, covariance: str = "hac", split_gaps: bool = False,
             meta: dict | None = None, load_friction: bool = True,
             load_friction_joints=None, stribeck: bool = False,
             stribeck_joints=None) -> tuple[IdentifiedModel, Fit]:
    """Identify ``robot``'s parameters from one or more Logs (paper section 2.1).

    Each log is processed (:func:`process`: zero-phase filter, central-difference qdd) and
    its torque is ``log.tau`` (N*m), or ``drive_gains * log.current`` when ``drive_gains``
    (N*m/A) is given. ``method``: 'ols' (eq. 6), 'wls' or 'sdp' (eqs. 7-8 with
    ``consistency`` 'full' or 'semi'). The Coulomb term uses the sign ``friction_sign``
    ('exact', 'smooth' tanh(qd / v), 'dead_band' 0 for |qd| < v) with
    ``friction_sign_velocity`` v rad/s (defaults: :func:`friction_sign.friction_sign_setting`;
    with no kind, smooth with v = :data:`DEFAULT_SIGN_VELOCITY`, exact for v = 0); both are
    stored in the model. ``covariance``: 'hac' (default) or 'white' parameter std
    (:mod:`mbcd.identification.covariance`). Dependent parameters and mass bounds refer to
    ``nominal`` (default: the robot's description).

    A gap in a log's time column (a step > :data:`mbcd._checks.GAP_FACTOR` x the median step,
    ``processing`` may set ``gap_factor`` or ``max_gap`` s) raises :class:`InputError` naming
    the row after it; with ``split_gaps=True`` each gap-free segment is processed on its own
    and the segments are stacked (recorded in ``meta['data'][i]['segments']``, segments too
    short to filter in ``'skipped_segments'``).

    ``load_friction=True`` also fits the load-dependent Coulomb term mu_j |tau_j| s(qd_j) (gear
    friction rising with the transmitted torque; the Model docs, issue 14): mu from one least
    squares fit with the base parameters (:func:`mbcd.identification.friction.fit_load_friction`),
    then the ``method`` fit on tau - mu |tau| s. mu is fitted on ``load_friction_joints``
    (0-based), by default on the joints whose gravity torque (with the description's masses)
    reaches 3x their fc (least squares)
    (:func:`~mbcd.identification.friction.candidate_load_friction_joints`), and kept where it lowers that
    joint's residual by >= 10 % (:data:`~mbcd.identification.friction.LOAD_FRICTION_MIN_GAIN`);
    stored in the model and in ``meta['load_friction']`` (with each joint's RMS gain).

    ``stribeck=True`` also fits the Stribeck term (fs - fc) exp(-(qd/vst)^2) s(qd) of the
    core's friction (section 2.1 remark) with the linear model, alternating the two
    (:func:`mbcd.identification.friction.fit_stribeck_with_linear`) on ``stribeck_joints``
    (0-based, default all); a joint keeps it where it lowers its residual RMS by >= 5 %
    (:data:`~mbcd.identification.friction.STRIBECK_MIN_GAIN`). Stored as the model's
    ``nonlinear_friction`` and in ``meta['stribeck']``. It needs a smooth or exact sign."""
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; expected one of {', '.join(METHODS)}")
    logs = [logs] if not isinstance(logs, (list, tuple)) else list(logs)
    r, sign, v_sign = with_friction_sign(robot, friction_sign, friction_sign_velocity)
    nominal = r.parameters if nominal is None else nominal
    base = compute_base_parameters(r) if base is None else base
    K = None if drive_gains is None else np.asarray(drive_gains, float)
    Ws, Ts, sources, segments = [], [], [], []
    Qd, Qs = [], []
    for log in logs:
        src = log.meta.get("source")
        if K is not None:
            if log.current is None:
                raise InputError("drive gains given but the log has no current columns (i1..in)",
                                 file=src, column="i1")
            tau = log.current * K
        elif log.tau is not None:
            tau = log.tau
        else:
            raise InputError("the log has no torque (tau1..taun); give drive gains to use "
                             "tau = K*i", file=src, column="tau1")
        segs = process_segments(log.t, log.q, log.qd, tau, split_gaps=split_gaps, file=src,
                                first_row=log.first_row, **(processing or {}))
        for pr in segs.runs:
            Wb, T = observation(r, base, pr.q, pr.qd, pr.qdd, pr.tau)
            Ws.append(Wb)
            Ts.append(T)
            Qd.append(pr.qd)
            Qs.append(pr.q)
        segments += segs.samples
        entry = {"source": src, "rows": log.meta.get("rows"), "samples": int(sum(segs.samples)),
                 "processing": segs.runs[0].settings}
        if split_gaps:
            entry["segments"] = [list(x) for x in segs.rows]
            entry["skipped_segments"] = [list(x) for x in segs.skipped]
        sources.append(entry)
    Wb, T = np.vstack(Ws), np.concatenate(Ts)
    qd_all = np.vstack(Qd)
    n = r.n_joints
    kw = {"covariance": covariance, "segments": segments}

    def linear_fit(T):
        if method == "ols":
            return ols(Wb, T, n, base, nominal, **kw)
        if method == "wls":
            return wls(Wb, T, n, base, nominal, **kw)
        return sdp(Wb, T, n, base, nominal, consistency=consistency, mass_upper_factor=mass_upper_factor, **kw)

    mu = None
    if load_friction:
        from .friction import candidate_load_friction_joints, fit_load_friction, model_sign

        tau_m = T.reshape(-1, n)
        sgn = model_sign(r, qd_all)
        js = (candidate_load_friction_joints(r, base, Wb, T, np.vstack(Qs)) if load_friction_joints is None
              else [int(j) for j in load_friction_joints])
        mu, gain = fit_load_friction(Wb, T, tau_m, sgn, js)
        T = T - (mu * np.abs(tau_m) * sgn).reshape(-1)
        attempt = {"mu": mu.tolist(), "joints": [j + 1 for j in js],
                   "rms_gain": [None if not np.isfinite(g) else float(g) for g in gain]}
        mu = mu if mu.any() else None  # none kept: the model has no load-dependent term
    fit = linear_fit(T)
    nonlinear = None
    if stribeck:
        from .friction import fit_stribeck_with_linear

        nonlinear, fit, stribeck_info = fit_stribeck_with_linear(r, Wb, T, qd_all, fit, linear_fit, stribeck_joints)
    m = {"data": sources, "residual_rms": fit.residual_rms.tolist(),
         "friction_sign": {"kind": sign, "velocity": v_sign}}
    if "covariance" in fit.info:
        m["covariance"] = fit.info["covariance"]
    if method == "sdp":
        m["consistency"] = consistency
        m["mass_upper_factor"] = mass_upper_factor
    if load_friction:
        m["load_friction"] = attempt
    if stribeck:
        m["stribeck"] = stribeck_info
    m.update(meta or {})
    model = IdentifiedModel(robot_name=robot.name, robot_source=robot.source, standard=fit.pi_standard,
                            base=fit.pi_b, base_set=base, drive_gains=K, friction_sign=sign,
                            friction_sign_velocity=v_sign, std=fit.std,
                            relative_std=fit.relative_std, method=method, meta=m, load_friction=mu,
                            nonlinear_friction=nonlinear)
    return model, fit


__all__ = [
    "BaseParameters", "Fit", "IdentifiedModel", "ValidationResult", "check_excitation",
    "check_time_steps", "compute_base_parameters", "friction_sign_setting", "hac_covariance", "identify",
    "PayloadFit", "PayloadParameters", "identify_payload",
    "lmi_min_eigenvalues", "lowpass", "min_filter_samples", "observation", "ols", "process", "process_log",
    "process_segments", "Segments", "sdp", "validate",
    "with_friction_sign", "wls",
]
