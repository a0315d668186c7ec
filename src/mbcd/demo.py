"""The main job (``mbcd demo``): the paper's whole roadmap on the virtual UR10e.

1. design an exciting trajectory (eq. 4) with a deterministic budget (random starts and
   L-BFGS-B iterations, not wall time: the same seed gives the same numbers everywhere);
2. simulate it unloaded and with a payload of known mass; identify the drive gains
   (eqs. 9-10; structured TLS, OLS and constrained reported), then the dynamic parameters by
   OLS and by physically consistent SDP (eq. 8's LMI minimum eigenvalues for both);
3. validate on a different trajectory against the injected noise level and against the
   truth's own model, and show what velocity noise does through the controller;
4. run the paper's five observers on collision-free and collision runs, and time them
   (Table 3: mean µs per step of the C++ loop on this machine, next to the paper's);
5. fit global static thresholds (section 3.4, 10 % margin, an event needs
   ``min_duration`` consecutive samples beyond a bound) on ``free_runs`` collision-free
   point-to-point runs, then detect on a held-out collision-free run (false alarms) and on
   a hard collision with a box and a soft push (different trajectories from the fit):
   detection time, delay per joint and false alarms (before the onset and after the contact:
   an event with no contact is a false alarm) (Tables 4 and 5), for each observer and for the
   OR of the slow and fast NDOB (section 3.4's advice). The box blocks the arm; the virtual
   robot's protective stop on following error (``sim.ControllerConfig``) then brings it to
   rest there, as a real UR stops, instead of letting a wound-up controller fling it off the box later.

The virtual robot's truth (the paper's identified UR10e, made physically consistent)
differs from the nominal URDF the identification starts from. This module is a driver: the
stages are :mod:`mbcd.workflow.study`'s, the numbers :mod:`mbcd.workflow.config`'s, the
report :mod:`mbcd.report.demo`'s. The result is a :class:`DemoResult` whose ``summary`` is
written to ``summary.json``; printing is the CLI's job.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .workflow.config import (DEMO_COLLISION_DURATION, DEMO_HARD_LINK, DEMO_HARD_TIMES, DEMO_IDENTIFICATIONS,
                              DEMO_PUSH, DEMO_SCHEMES, DRIVE_GAIN_METHOD, DRIVE_GAIN_METHODS, GRACE_S, HARD_NAME,
                              JOINT_WINDOW, MULTI, MULTI_NAME, OBSERVERS, PAPER_TABLE3_MS, PAYLOAD_COM,
                              PAYLOAD_INERTIA, PAYLOAD_KG, PROCESSING, PUSH_NAME, SEED_FIT, SEED_HARD, SEED_HELDOUT,
                              SEED_PUSH, STAGES, UR10E_LIMITS, VALIDATION_DURATION, DemoConfig)
from .workflow.study.identification import excitation_stages, injected_torque_noise, truth_rms as _truth_rms

__all__ = ["STAGES", "DemoConfig", "DemoResult", "run_demo", "write_report", "design_excitation",
           "excitation_stages", "OBSERVERS", "MULTI", "MULTI_NAME", "PUSH_NAME", "HARD_NAME", "PAPER_TABLE3_MS",
           "JOINT_WINDOW", "GRACE_S", "UR10E_LIMITS", "PAYLOAD_KG", "PAYLOAD_COM", "PAYLOAD_INERTIA", "PROCESSING",
           "DRIVE_GAIN_METHOD", "DRIVE_GAIN_METHODS"]


@dataclass
class DemoResult:
    """What :func:`run_demo` found: ``summary`` (the JSON document of ``summary.json``),
    ``figures`` (the data the report draws), the identified ``models`` (method ->
    IdentifiedModel), the ``truth`` and the identification ``runs`` (SimResults). Indexing by
    those names (``result["summary"]``) reads the fields."""

    summary: dict
    figures: dict
    models: dict
    truth: object
    runs: dict = field(default_factory=dict)

    def __getitem__(self, key: str):
        if key not in ("summary", "figures", "models", "truth", "runs"):
            raise KeyError(key)
        return getattr(self, key)


def design_excitation(cfg: DemoConfig, robot, base, progress=None):
    """Stage 1 with ``cfg``'s budget (:func:`mbcd.workflow.study.design_excitation`):
    (ExcitationResult, its summary dict, warnings)."""
    from .workflow.study import design_excitation as design

    d = design(robot, base, UR10E_LIMITS, harmonics=cfg.harmonics, period=cfg.period, seed=cfg.seed,
               starts=cfg.excitation_starts, iterations=cfg.excitation_iterations, time_cap=cfg.excitation_time_cap,
               progress=progress)
    return d.result, d.summary, d.warnings


def truth_rms(log, truth) -> np.ndarray:
    """(n,) RMS, N*m, of the truth's own model on ``log`` (the validation floor)."""
    return _truth_rms(log, truth, PROCESSING)


def summary_noise(log, drive_gains) -> np.ndarray:
    """Injected torque noise std per joint (N*m) = K * current noise std recorded by the sim."""
    return injected_torque_noise(log, drive_gains)


class _Clock:
    """Stage timings (s) and progress ticks."""

    def __init__(self, progress):
        self.progress, self.timings, self._t0 = progress, {}, None

    def tick(self, stage, frac):
        if self.progress is not None:
            self.progress(stage, frac)

    def start(self):
        self._t0 = time.perf_counter()

    def stop(self, name):
        self.timings[name] = time.perf_counter() - self._t0


def run_demo(cfg: DemoConfig, progress=None) -> DemoResult:
    """Run the roadmap; ``progress(stage, fraction)`` is called as work proceeds."""
    from . import sim
    from .identification import compute_base_parameters
    from .robots import ur10e
    from .workflow.study import make_truth, simulate_identification_runs
    from .workflow.study.runs import preset_trajectory

    clock = _Clock(progress)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"config": {"harmonics": cfg.harmonics, "period": cfg.period, "rate": cfg.rate,
                                "seed": cfg.seed, "payload_kg": PAYLOAD_KG, "payload_com_m": list(PAYLOAD_COM)}}
    figures: dict = {}
    nominal = ur10e()
    truths = make_truth(nominal, payload=dict(mass=PAYLOAD_KG, com=PAYLOAD_COM, inertia=PAYLOAD_INERTIA))
    truth = truths.unloaded
    # The identification model has the truth's friction structure: Coulomb sign smoothed as
    # tanh(qd / v_s) with the truth's v_s (rad/s). The nominal URDF has the exact sign; with it,
    # eq. 10 (OLS) on the same runs gives gains 2-13 % low, K1 and K5 worst (fc = 12.5 N*m on
    # joint 1 flips at every slow sample of the filtered velocity).
    ident = nominal.copy()
    ident.friction_sign_velocity = truth.sign_velocity

    clock.start()  # 1. excitation
    base = compute_base_parameters(ident)
    exc, summary["excitation"], warn = design_excitation(cfg, ident, base,
                                                         progress=lambda f: clock.tick("excitation", f))
    summary.setdefault("warnings", []).extend(warn)
    clock.stop("excitation")
    figures["excitation"] = exc.trajectory.sample(100.0)
    clock.tick("excitation", 1.0)

    clock.start()  # 2. simulation
    sensors = sim.SensorConfig(velocity_noise=cfg.identification_velocity_noise, current_noise=cfg.current_noise)
    id_runs = simulate_identification_runs(nominal, truths, cfg.period, rate=cfg.rate, seed=cfg.seed, sensors=sensors,
                                           trajectory=sim.from_excitation(exc.trajectory),
                                           progress=lambda f: clock.tick("simulation", f))
    vr = id_runs.robots[0]
    val_traj = preset_trajectory(vr, "ptp", cfg.seed + 2, VALIDATION_DURATION)
    run_validation = vr.run(val_traj, VALIDATION_DURATION, rate=cfg.rate, seed=cfg.seed + 2)
    clock.stop("simulation")
    summary["config"]["identification_sensors"] = {
        "current_noise_A": cfg.current_noise, "velocity_noise_rad_s": cfg.identification_velocity_noise,
        "encoder_resolution_rad": sensors.encoder_resolution}
    summary["config"]["friction_sign_velocity"] = truth.sign_velocity
    summary["config"]["saturated_samples"] = {
        **id_runs.saturated, "validation": int(run_validation.log.meta["sim"]["saturated_samples"])}
    clock.tick("simulation", 1.0)

    clock.start()  # 3. drive gains and identification
    models = _identify(cfg, ident, base, truth, id_runs, out, summary, clock)
    clock.stop("identification")

    clock.start()  # 4. validation
    _validate(cfg, nominal, truth, models, val_traj, run_validation, summary, figures)
    clock.stop("validation")
    clock.tick("validation", 1.0)

    clock.start()  # 5. observers and detection
    best = models.get("sdp", models["ols"])
    _observers_and_detection(cfg, best.robot(), nominal, truth, summary, figures, clock.tick)
    clock.stop("observers+detection")

    summary["timings_s"] = clock.timings
    return DemoResult(summary, figures, models, truth,
                      {"unloaded": id_runs.unloaded, "loaded": id_runs.loaded, "validation": run_validation})


def _identify(cfg, ident, base, truth, id_runs, out, summary, clock) -> dict:
    """Drive gains by every method (the identification uses DRIVE_GAIN_METHOD's), then OLS and
    SDP (full, else semi consistency); models written to DIR/model_{method}.json."""
    from .workflow.study import estimate_gains, identify_virtual

    gains = estimate_gains(ident, base, id_runs.logs, PAYLOAD_KG, processing=PROCESSING,
                           sign_velocity=truth.sign_velocity, method=DRIVE_GAIN_METHOD, methods=DRIVE_GAIN_METHODS)
    summary["drive_gains"] = gains.summary(truth.drive_gains)
    clock.tick("identification", 0.3)
    summary["identification"] = {}
    pb_true = base.to_base(truth.robot.parameters.vector)
    fits = {}
    for method, attempts in DEMO_IDENTIFICATIONS.items():
        vi = identify_virtual(ident, [id_runs.unloaded.log], gains.gains, attempts, base=base,
                              processing=PROCESSING, sign_velocity=truth.sign_velocity,
                              stribeck=True)  # as `mbcd identify`
        summary["identification"][method] = vi.summary(pb_true)  # a failure is reported, never hidden
        if not vi.ok:
            continue
        fits[method] = vi
        vi.model.to_json(out / f"model_{method}.json", overwrite=cfg.overwrite)
        clock.tick("identification", 0.3 + 0.35 * (1 + (method == "sdp")))
    if len(fits) == 2:
        # OLS and SDP predict the same torques when the OLS base parameters already admit a
        # consistent standard vector: then eq. 8 only picks the unidentifiable (dependent) part
        f_o, f_s = fits["ols"].fit, fits["sdp"].fit
        summary["identification"]["ols_vs_sdp_max_difference_in_ols_std"] = float(
            np.max(np.abs(f_s.pi_b - f_o.pi_b) / np.maximum(f_o.std, 1e-300)))
    return {m: vi.model for m, vi in fits.items()}


def _validate(cfg, nominal, truth, models, val_traj, run_validation, summary, figures) -> None:
    """Validation RMS against the injected noise and the truth's own model; with velocity
    noise, the controller's Kd * noise is real motor torque, white up to the 500 Hz control
    rate, that no model of the filtered motion predicts (nor does the truth's own model): it
    adds about Kd * sigma_v per joint, more on joints 1 and 3, coupled to the shaking of joint 2."""
    from .workflow.study import validate_virtual, velocity_noise_check

    val = validate_virtual(models, run_validation.log, truth, processing=PROCESSING)
    v = summary["validation"] = {"injected_torque_noise": val.injected_noise.tolist(), "trajectory": "ptp",
                                 "seed": cfg.seed + 2}
    for method, res in val.results.items():
        v[method] = {**res.summary(), "rms_over_noise": (res.rms / val.injected_noise).tolist()}
        figures[f"validation_{method}"] = res
    v["truth_model_rms"] = val.truth_model_rms.tolist()
    if cfg.check_velocity_noise > 0 and models:
        m = "sdp" if "sdp" in models else "ols"
        v["velocity_noise_check"] = velocity_noise_check(
            nominal, truth, val_traj, VALIDATION_DURATION, models[m], m, velocity_noise=cfg.check_velocity_noise,
            current_noise=cfg.current_noise, rate=cfg.rate, seed=cfg.seed + 2, processing=PROCESSING).summary()


def _detection_runs(cfg, vr, tick):
    """Collision-free fit runs, the held-out run and the collision runs (all their own seeds)."""
    from . import sim
    from .workflow.study import placed_box_run, preset_run

    rate = cfg.detection_rate
    fit_seeds = [cfg.seed + SEED_FIT + k for k in range(cfg.free_runs)]
    free = []
    for k, s in enumerate(fit_seeds):
        free.append(preset_run(vr, "ptp", s, cfg.free_duration, rate=rate).log)
        tick("observers", 0.4 * (k + 1) / len(fit_seeds))
    heldout = preset_run(vr, "ptp", cfg.seed + SEED_HELDOUT, cfg.heldout_duration, rate=rate).log
    runs = {PUSH_NAME: preset_run(vr, "ptp", cfg.seed + SEED_PUSH, DEMO_COLLISION_DURATION, rate=rate,
                                  collisions=[sim.Push(**DEMO_PUSH)]).log,
            HARD_NAME: placed_box_run(vr, cfg.seed + SEED_HARD, DEMO_COLLISION_DURATION, DEMO_HARD_LINK,
                                      DEMO_HARD_TIMES, rate=rate).log}
    tick("observers", 0.5)
    return fit_seeds, free, heldout, runs


def _observer_summary(dfit) -> dict:
    out = {}
    for name, o in dfit.observers.items():
        thr = dfit.schemes[name].channels[0][1]
        out[name] = {"kind": o.kind, "tuning": OBSERVERS[name][1], "us_per_sample": o.us_per_sample,
                     "grace_s": dfit.schemes[name].grace, "paper_ms": PAPER_TABLE3_MS.get(o.kind),
                     "max_abs_collision_free": np.max([np.abs(e).max(0) for e in o.estimates], 0).tolist(),
                     "lower": thr.lower.tolist(), "upper": thr.upper.tolist()}
    return out


def _score(res, ev, log, onset) -> dict:
    """Tables 4/5 row of one scheme on one collision run."""
    c = ev["collisions"][0]  # the first contact (a hard collision bounces: several intervals)
    return {
        "detected": bool(c["detected"]), "time": c.get("time"),
        "delay_ms": None if c["delay"] is None else 1e3 * c["delay"],
        "first_joint": c.get("first_joint"),
        # per joint: first crossing during the first contact (+ JOINT_WINDOW); a joint crossing
        # only when the arm is pulled off the box seconds later is not a detection of the impact
        "joint_delay_ms": None if c["joint_delays"] is None else
        {j: (None if v is None or onset + v > c["end"] + JOINT_WINDOW else 1e3 * v)
         for j, v in c["joint_delays"].items()},
        "false_alarms_before_onset": int(sum(e.time < onset for e in res.events)),
        # events outside every contact window (+ the observer's grace) after the onset: with no
        # contact there, they are false alarms like any other
        "events_after_contact": [float(x) for x in ev["false_alarm_times"] if x >= onset],
        "false_alarms": int(ev["false_alarms"]),
    }


def _collision_results(dfit, runs, est) -> tuple[dict, dict]:
    from .workflow.study import evaluate_log

    det, events = {}, {}
    for rname, log in runs.items():
        onset = float(log.t[np.flatnonzero(log.collision)[0]])
        end = float(log.t[np.flatnonzero(log.collision)[-1]])
        rows = {}
        for name, fit in dfit.schemes.items():
            res, ev = evaluate_log(fit, log, est[rname])
            events[(rname, name)] = [(e.time, j) for e in res.events for j in e.joints]
            rows[name] = _score(res, ev, log, onset)
        sim_meta = log.meta.get("sim", {})
        det[rname] = {"true_onset": onset, "end": end,
                      "max_abs_tau_ext": np.abs(log.tau_ext).max(0).tolist(), "observers": rows,
                      # the virtual robot's own safety layer (sim.ControllerConfig): a hard collision that
                      # blocks the arm trips its following-error protective stop, as on a real UR; the
                      # arm then holds the pose (and may keep touching the box) instead of winding up
                      "protective_stop": sim_meta.get("protective_stop"),
                      "velocity_limit_ratio": sim_meta.get("velocity_limit_ratio")}
    return det, events


def _observers_and_detection(cfg, model_robot, nominal, truth, summary, figures, tick):
    """Stages 4 and 5: observers on collision-free and collision runs (Table 3), global static
    thresholds fitted on ``cfg.free_runs`` collision-free point-to-point runs, then detection on
    a held-out collision-free run and on the collision runs (Tables 4 and 5). The fitting runs,
    the held-out run and the collision runs all have different seeds (different trajectories)."""
    from . import sim
    from .workflow.study import evaluate_log, fit_detection

    fit_seeds, free, heldout, runs = _detection_runs(cfg, sim.VirtualRobot(nominal, truth), tick)
    dfit = fit_detection(model_robot, free, DEMO_SCHEMES, OBSERVERS, margin=cfg.margin,
                         min_duration=cfg.min_duration, min_grace=GRACE_S,
                         progress=lambda f: tick("observers", 0.5 + 0.5 * f))
    summary["observers"] = _observer_summary(dfit)
    est = {"heldout": {}, **{r: {} for r in runs}}
    heldout_fa = {}
    for name, fit in dfit.schemes.items():
        ev = evaluate_log(fit, heldout, est["heldout"])[1]
        heldout_fa[name] = {"false_alarms": int(ev["false_alarms"]), "times": ev["false_alarm_times"]}
    det, events = _collision_results(dfit, runs, est)
    # the brief of the demo: every collision detected in time and no false alarm, neither on the
    # held-out collision-free run nor in a collision run (before the onset or after the contact)
    ok = all(r["detected"] and r["false_alarms"] == 0 and r["delay_ms"] <= cfg.max_delay_ms
             for d in det.values() for r in d["observers"].values())
    ok = ok and all(v["false_alarms"] == 0 for v in heldout_fa.values())
    summary["detection"] = {
        "fit": {"runs": len(free), "seeds": fit_seeds, "duration_s": dfit.seconds,
                "margin": cfg.margin, "min_duration_samples": cfg.min_duration, "rate_hz": cfg.detection_rate,
                "trajectory": "ptp"},
        "heldout": {"seed": cfg.seed + SEED_HELDOUT, "duration_s": float(heldout.t[-1] - heldout.t[0]),
                    "false_alarms": heldout_fa},
        "collisions": det, "max_delay_ms": cfg.max_delay_ms, "all_ok": bool(ok)}
    _detection_figures(dfit, runs, est, det, events, figures)
    tick("detection", 1.0)


def _detection_figures(dfit, runs, est, det, events, figures) -> None:
    push_log = runs[PUSH_NAME]
    figures["observers"] = (push_log.t, {k: est[PUSH_NAME][k] for k in ("momentum L=30", *MULTI)}, push_log.tau_ext)
    figures["detection"] = {}
    for rname, log in runs.items():
        # around the first contact, so that the bands (a few N*m) stay visible next to the impact
        t_on = det[rname]["true_onset"]
        t_end = t_on + 0.5 if rname == HARD_NAME else det[rname]["end"] + 0.5
        w = (log.t >= t_on - 1.0) & (log.t <= t_end)
        thr = {m: dfit.schemes[m].channels[0][1] for m in MULTI}
        figures["detection"][rname] = {
            "t": log.t[w], "collision": log.collision[w],
            "estimates": {m: est[rname][m][w] for m in MULTI},
            "bounds": {m: (thr[m].lower, thr[m].upper) for m in MULTI},
            "events": {m: [e for e in events[(rname, m)] if t_on - 1.0 <= e[0] <= t_end] for m in MULTI}}


def write_report(result: DemoResult, out: Path, overwrite: bool = True) -> Path:
    """DIR/report.html (figures embedded) and DIR/summary.json from :func:`run_demo`'s result
    (:func:`mbcd.report.demo.write_demo_report`)."""
    from .report.demo import write_demo_report

    return write_demo_report(result, out, overwrite=overwrite)
