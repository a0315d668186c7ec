"""Stages 1-3 of a virtual-robot study: the excitation, the simulated identification runs,
the drive gains (eqs. 9-10), the dynamic parameters (eqs. 6-8, OLS or SDP with fallbacks)
and the validation on another trajectory."""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np


# ----------------------------------------------------------------------------- excitation
def excitation_stages(iterations):
    """The optimiser's scaled stages with ``iterations`` (one int per stage, or None)."""
    from ...identification.excitation import SCALED_STAGES

    if iterations is None:
        return SCALED_STAGES
    if len(iterations) != len(SCALED_STAGES):
        raise ValueError(f"excitation_iterations has {len(iterations)} values; expected {len(SCALED_STAGES)}")
    return tuple((p, e, int(k)) for (p, e, _), k in zip(SCALED_STAGES, iterations))


@dataclass
class ExcitationDesign:
    """An optimised eq. 4 trajectory: ``result`` (ExcitationResult), its ``summary`` (incl. the
    deterministic budget and whether the wall-time safety net was hit) and ``warnings``."""

    result: object
    summary: dict
    warnings: list = field(default_factory=list)


def design_excitation(robot, base, limits: dict, *, harmonics: int, period: float, seed: int, starts: int,
                      iterations=None, time_cap: float = 120.0, progress=None) -> ExcitationDesign:
    """Eq. 4's trajectory for ``robot`` with a deterministic budget (``starts`` random starts,
    each through the scaled stages of at most ``iterations`` L-BFGS-B iterations): every start
    runs all its stages to their caps or to convergence unless the wall-time safety net
    ``time_cap`` (s) stops it, which the summary (``budget.time_cap_hit``) and a warning report
    (the result then depends on the machine's speed)."""
    from ...identification.excitation import ExcitationLimits, optimize_excitation

    stages = excitation_stages(iterations)
    exc = optimize_excitation(robot, ExcitationLimits(**limits), harmonics, period, criterion="cond",
                              time_limit=time_cap, seed=seed, base=base, max_starts=starts, stages=stages,
                              progress=None if progress is None else (lambda f, best: progress(f)))
    done, planned = len(exc.stages), starts * len(stages)
    cap_hit = done < planned  # stage_log only records stages that finished on their own
    summary = {**exc.summary(), "n_base_parameters": int(base.n_base),
               "budget": {"starts": starts, "iterations_per_stage": [int(st[2]) for st in stages],
                          "evaluations": int(exc.evaluations), "stages_completed": done,
                          "time_cap_s": time_cap, "time_cap_hit": bool(cap_hit)},
               "initial_cond": float(exc.initial_cond)}
    warn = []
    if cap_hit:
        warn.append(f"excitation: the wall-time safety net ({time_cap:g} s) stopped the search after "
                    f"{done} of {planned} stages: this run's numbers depend on the machine's speed")
    return ExcitationDesign(exc, summary, warn)


def per_joint_excitation(robot, rng, q0, speed, accel, period, harmonics, margin):
    """Random eq. 4 coefficients, each joint scaled to its own limits (the Panda's position
    limits bind). q - q0, qd and qdd of joint j are linear in (a_j, b_j) (c follows
    linearly), so one scale per joint is exact."""
    from ...sim.trajectories import fourier_poly_trajectory, polynomial_for_rest

    n, wf = robot.n, 2 * np.pi / period
    a, b = rng.uniform(-1, 1, (2, n, harmonics))
    q, qd, qdd = fourier_poly_trajectory({"wf": wf, "a": a, "b": b, "c": polynomial_for_rest(a, b, wf, q0)},
                                         np.linspace(0, period, 4001))
    dq = q - q0
    with np.errstate(divide="ignore"):
        up = np.where(dq.max(0) > 0, (robot.position_upper - margin - q0) / dq.max(0), np.inf)
        down = np.where(dq.min(0) < 0, (q0 - robot.position_lower - margin) / -dq.min(0), np.inf)
    k = np.min([speed * robot.velocity_limit / np.abs(qd).max(0), accel / np.abs(qdd).max(0), up, down], axis=0)
    a, b = a * k[:, None], b * k[:, None]
    return {"wf": wf, "a": a, "b": b, "c": polynomial_for_rest(a, b, wf, q0)}


# ----------------------------------------------------------------------------- simulation
@dataclass
class IdentificationRuns:
    """The unloaded and loaded runs (SimResults) of the drive-gain pair and the virtual robots
    that ran them (``robots``: unloaded, loaded)."""

    unloaded: object
    loaded: object
    robots: tuple

    @property
    def logs(self) -> tuple:
        return self.unloaded.log, self.loaded.log

    @property
    def saturated(self) -> dict:
        """Samples at the torque limit per run (the identification assumes none)."""
        return {k: int(r.log.meta["sim"]["saturated_samples"]) for k, r in
                (("unloaded", self.unloaded), ("loaded", self.loaded))}


def simulate_identification_runs(nominal, truths, duration: float, *, rate: float, seed: int, sensors,
                                 trajectory=None, draw: Optional[Callable] = None, controller=None,
                                 progress=None) -> IdentificationRuns:
    """The unloaded (seed ``seed``) and loaded (``seed + 1``) runs of ``duration`` s at ``rate``
    Hz: the same ``trajectory`` for both, or ``draw(vr, rng)`` per run with rng
    ``default_rng([seed_k, 1])``. ``progress(fraction)`` after each run."""
    from ... import sim

    kw = {} if controller is None else {"controller": controller}
    robots = tuple(sim.VirtualRobot(nominal, tr, sensors=sensors, **kw) for tr in (truths.unloaded, truths.loaded))
    out = []
    for k, vr in enumerate(robots):
        s = seed + k
        traj = trajectory if draw is None else draw(vr, np.random.default_rng([s, 1]))
        out.append(vr.run(traj, duration, rate=rate, seed=s))
        if progress is not None:
            progress(0.4 * (k + 1))
    return IdentificationRuns(out[0], out[1], robots)


# ----------------------------------------------------------------------------- drive gains
@dataclass
class DriveGainEstimate:
    """Eq. 10's gains by each of ``results`` (method -> DriveGainResult); ``method`` is the one
    the identification uses."""

    method: str
    results: dict

    @property
    def gains(self) -> np.ndarray:
        return self.results[self.method].gains

    def summary(self, true_gains) -> dict:
        K = np.asarray(true_gains, float)
        return {"method": self.method, "estimated": self.gains.tolist(), "true": K.tolist(),
                "relative_error": (np.abs(self.gains - K) / K).tolist(),
                "methods": {m: {"gains": r.gains.tolist(), "std": None if r.std is None else r.std.tolist(),
                                "relative_error": (np.abs(r.gains - K) / K).tolist()}
                            for m, r in self.results.items()}}


def estimate_gains(robot, base, logs, payload_mass: float, *, processing: dict, sign_velocity: float,
                   method: str = "tls", methods=None) -> DriveGainEstimate:
    """Drive gains (eqs. 9-10) from the (unloaded, loaded) ``logs`` processed with
    ``processing``, with the Coulomb sign tanh(qd / ``sign_velocity``) of the truth, by
    ``method`` and each of ``methods`` (default: ``method`` only)."""
    from ...identification import process
    from ...identification.drive_gains import estimate_drive_gains

    runs = []
    for log in logs:
        pr = process(log.t, log.q, log.qd, log.current, **processing)
        runs.append((pr.q, pr.qd, pr.qdd, pr.tau))
    results = {m: estimate_drive_gains(robot, base, runs[0], runs[1], payload_mass, method=m,
                                       friction_sign_velocity=sign_velocity)
               for m in (methods or (method,))}
    return DriveGainEstimate(method, results)


# ----------------------------------------------------------------------------- identification
@dataclass
class VirtualIdentification:
    """The first of the ``attempts`` ((method, consistency) pairs) that fitted: ``model``
    (IdentifiedModel) and ``fit`` (None when every attempt failed), its ``method`` and
    ``consistency``, the solver's ``warnings``, and the ``failures`` before it
    ((method, consistency, message))."""

    model: object
    fit: object
    method: str
    consistency: Optional[str]
    warnings: list = field(default_factory=list)
    failures: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.model is not None

    @property
    def label(self) -> str:
        return self.method if self.consistency is None else f"{self.method} ({self.consistency})"

    def summary(self, true_base) -> dict:
        """The demo's record of this fit against the truth's base parameters ``true_base``."""
        from ...identification import lmi_min_eigenvalues

        if not self.ok:
            return {"consistency": self.consistency, "status": self.failures[-1][2]}
        fit = self.fit
        rel_err = np.abs(fit.pi_b - true_base) / np.abs(true_base)
        good = fit.relative_std < 0.01
        return {
            "consistency": self.consistency, "status": "ok", "solver_status": fit.status,
            "warnings": list(self.warnings),
            # eq. 8's LMI per link (pseudo-inertia, full consistency) of the standard vector;
            # OLS: the dependent parameters are the nominal ones
            "lmi_min_eigenvalue": lmi_min_eigenvalues(self.model.standard, "full").tolist(),
            "base_parameters": {
                "n": int(fit.pi_b.size), "n_relative_std_below_1pct": int(good.sum()),
                "max_relative_error_where_std_below_1pct": float(rel_err[good].max()) if good.any() else None,
                "max_relative_error_where_std_below_0.5pct":
                    float(rel_err[fit.relative_std < 0.005].max()) if (fit.relative_std < 0.005).any() else None}}


def identify_virtual(robot, logs, drive_gains, attempts, *, base, processing: dict,
                     sign_velocity: float, stribeck: bool = False) -> VirtualIdentification:
    """Identify (eqs. 6-8) from ``logs`` with ``drive_gains`` (and with ``stribeck``, the
    Stribeck term: ``identify(stribeck=True)``), trying ``attempts``
    ((method, consistency) pairs, e.g. SDP full, SDP semi, OLS) in turn; a FitError moves to
    the next one and is kept in ``failures`` (reported, never hidden). Solver warnings of the
    fit are recorded, not printed."""
    from ...errors import FitError
    from ...identification import identify

    failures = []
    for method, consistency in attempts:
        kw = {} if consistency is None else {"consistency": consistency}
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                model, fit = identify(robot, list(logs), method=method, drive_gains=drive_gains,
                                      friction_sign_velocity=sign_velocity, processing=processing, base=base,
                                      stribeck=stribeck, **kw)
        except FitError as exc:
            failures.append((method, consistency, str(exc)))
            continue
        return VirtualIdentification(model, fit, method, consistency, [str(w.message) for w in caught], failures)
    method, consistency, _ = failures[-1]
    return VirtualIdentification(None, None, method, consistency, [], failures)


# ----------------------------------------------------------------------------- validation
def truth_rms(log, truth, processing: dict) -> np.ndarray:
    """(n,) RMS, N*m, of K_true * current (raw) minus the truth model's inverse dynamics (eq. 1)
    on the processed motion: the validation floor of a perfect identification."""
    from ...identification import process
    from ...identification.validation import torque_errors

    pr = process(log.t, log.q, log.qd, log.current * np.asarray(truth.drive_gains, float), **processing)
    return torque_errors(pr.tau_raw, truth.robot.inverse_dynamics(pr.q, pr.qd, pr.qdd))[0]


def injected_torque_noise(log, drive_gains) -> np.ndarray:
    """Injected torque noise std per joint (N*m) = K * current noise std recorded by the sim."""
    sensors = log.meta.get("sim", {}).get("sensors", {})
    sigma_i = np.broadcast_to(np.asarray(sensors.get("current_noise", 0.0), float), np.shape(drive_gains))
    return np.asarray(drive_gains) * sigma_i


@dataclass
class VirtualValidation:
    """Validation on a run the identification never saw: per model ``results``
    (ValidationResult), the ``injected_noise`` (n,) N*m it is measured against and the floor
    ``truth_model_rms`` (n,) N*m (the truth's own model on the same processed data)."""

    results: dict
    injected_noise: np.ndarray
    truth_model_rms: np.ndarray


def validate_virtual(models: dict, log, truth, *, processing: dict) -> VirtualValidation:
    """Every model of ``models`` (name -> IdentifiedModel) on ``log`` against the noise
    injected there and against the truth's own model."""
    from ...identification import validate

    noise = np.asarray(injected_torque_noise(log, np.asarray(truth.drive_gains, float)))
    results = {m: validate(model, log, **processing) for m, model in models.items()}
    return VirtualValidation(results, noise, truth_rms(log, truth, processing))


@dataclass
class VelocityNoiseCheck:
    """The validation trajectory again with ``velocity_noise`` rad/s: the controller's Kd
    (``kd`` (n,) N*m*s/rad at the start pose) turns it into real motor torque that no model of
    the filtered motion predicts; ``rms`` of ``model`` and the truth's own ``truth_model_rms``
    (n,) N*m."""

    velocity_noise: float
    model: str
    kd: np.ndarray
    rms: np.ndarray
    truth_model_rms: np.ndarray

    def summary(self) -> dict:
        return {"velocity_noise_rad_s": self.velocity_noise, "model": self.model, "kd": self.kd.tolist(),
                "controller_torque_noise": (self.kd * self.velocity_noise).tolist(),
                "rms": self.rms.tolist(), "truth_model_rms": self.truth_model_rms.tolist(),
                "rms_over_truth_model": (self.rms / self.truth_model_rms).tolist()}


def velocity_noise_check(nominal, truth, trajectory, duration: float, model, name: str, *, velocity_noise: float,
                         current_noise: float, rate: float, seed: int, processing: dict) -> VelocityNoiseCheck:
    """Simulate ``trajectory`` with ``velocity_noise`` rad/s and validate ``model`` (named
    ``name``) and the truth's own model on it."""
    from ... import sim
    from ...identification import validate

    vr = sim.VirtualRobot(nominal, truth, sensors=sim.SensorConfig(velocity_noise=velocity_noise,
                                                                   current_noise=current_noise))
    run = vr.run(trajectory, duration, rate=rate, seed=seed)
    kd = vr.gains(trajectory(0.0)[0][0])[1]  # Kd, N*m*s/rad, as the sim tunes it at the start pose
    res = validate(model, run.log, **processing)
    return VelocityNoiseCheck(velocity_noise, name, kd, res.rms, truth_rms(run.log, truth, processing))
