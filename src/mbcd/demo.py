"""The main job (``mbcd demo``): the paper's whole roadmap on the virtual UR10e.

1. design an exciting trajectory (eq. 4, small optimisation budget);
2. simulate it unloaded and with a payload of known mass; identify the drive gains
   (eqs. 9-10), then the dynamic parameters by OLS and by physically consistent SDP;
3. validate on a different trajectory against the injected noise level;
4. run the observers on collision-free and collision runs, and time them (Table 3);
5. fit thresholds on collision-free runs, detect a hard collision with a box and a soft
   push, and compare detection times with the true onsets (Tables 4 and 5).

The virtual robot's truth (the paper's identified UR10e, made physically consistent)
differs from the nominal URDF the identification starts from. Results are returned as
a dict (written to ``summary.json``) plus an HTML report; printing is the CLI's job.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STAGES = ("excitation", "simulation", "identification", "validation", "observers", "detection", "report")

# Trajectory-design limits for the UR10e demo: the paper's (section 3.2) joint ranges,
# speeds and accelerations, rad, rad/s, rad/s^2.
UR10E_LIMITS = {
    "q_min": [-np.pi, -np.pi, -np.pi / 2, -np.pi, -np.pi / 2, -np.pi / 2],
    "q_max": [np.pi, 0.0, np.pi / 2, 0.0, np.pi / 2, np.pi / 2],
    "qd_max": [1.57, 1.57, 1.57, 3.14, 3.14, 3.14],
    "qdd_max": [2.5, 1.0, 1.0, 1.0, 1.0, 2.5],
    "q_start": [0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0],
}
PAYLOAD_KG = 5.0
# Where the payload sits, m in the last joint frame (wrist_3: y is the joint axis, the flange
# is 0.117 m along it). Off the axes on purpose: a mass on a joint's axis leaves that
# joint's drive gain unidentifiable by eq. 10.
PAYLOAD_COM = (0.1, 0.2, 0.1)
# Zero-phase filter cut-off for 200 Hz logs: 5 Hz smears the Coulomb step at each
# velocity reversal of the fast virtual trajectory.
PROCESSING = {"cutoff": 20.0}
PAYLOAD_INERTIA = ((0.004, 0.0, 0.0), (0.0, 0.003, 0.0), (0.0, 0.0, 0.004))


@dataclass
class DemoConfig:
    out: Path = Path("demo_out")
    harmonics: int = 5
    period: float = 20.0          # s
    excitation_budget: float = 20.0  # s of optimisation
    rate: float = 200.0           # Hz, logging rate of the identification runs
    detection_rate: float = 1000.0  # Hz, logging rate of the collision runs
    seed: int = 7
    overwrite: bool = True


def run_demo(cfg: DemoConfig, progress=None) -> dict:
    """Run the roadmap; ``progress(stage, fraction)`` is called as work proceeds."""
    from . import sim
    from .identification import compute_base_parameters, identify, process, validate
    from .identification.drive_gains import estimate_drive_gains
    from .identification.excitation import ExcitationLimits, optimize_excitation
    from .robots import ur10e

    def tick(stage, frac):
        if progress is not None:
            progress(stage, frac)

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    summary: dict = {"config": {"harmonics": cfg.harmonics, "period": cfg.period, "rate": cfg.rate,
                                "seed": cfg.seed, "payload_kg": PAYLOAD_KG}}
    figures: dict = {}
    nominal = ur10e()
    n = nominal.n_joints

    # 1. excitation ---------------------------------------------------------------
    t0 = time.perf_counter()
    limits = ExcitationLimits(**UR10E_LIMITS)
    base = compute_base_parameters(nominal)
    exc = optimize_excitation(nominal, limits, cfg.harmonics, cfg.period, criterion="cond",
                              time_limit=cfg.excitation_budget, seed=cfg.seed, base=base,
                              progress=lambda f, best: tick("excitation", f))
    timings["excitation"] = time.perf_counter() - t0
    summary["excitation"] = {**exc.summary(), "n_base_parameters": int(base.n_base)}
    figures["excitation"] = exc.trajectory.sample(100.0)
    tick("excitation", 1.0)

    # 2. simulation + drive gains + identification ---------------------------------
    t0 = time.perf_counter()
    truth = sim.default_truth(nominal)
    truth_loaded = sim.default_truth(nominal, payload=sim.Payload(mass=PAYLOAD_KG, com=PAYLOAD_COM,
                                                                   inertia=PAYLOAD_INERTIA))
    traj = sim.from_excitation(exc.trajectory)
    run_unloaded = sim.simulate(nominal, trajectory=traj, duration=cfg.period, rate=cfg.rate,
                                seed=cfg.seed, truth=truth)
    tick("simulation", 0.4)
    run_loaded = sim.simulate(nominal, trajectory=traj, duration=cfg.period, rate=cfg.rate,
                              seed=cfg.seed + 1, truth=truth_loaded)
    tick("simulation", 0.8)
    run_validation = sim.simulate(nominal, preset="ptp", duration=20.0, rate=cfg.rate, seed=cfg.seed + 2,
                                  truth=truth)
    timings["simulation"] = time.perf_counter() - t0
    tick("simulation", 1.0)

    t0 = time.perf_counter()
    K_true = np.asarray(truth.drive_gains, float)
    runs = []
    for log in (run_unloaded.log, run_loaded.log):
        pr = process(log.t, log.q, log.qd, log.current, **PROCESSING)
        runs.append((pr.q, pr.qd, pr.qdd, pr.tau))
    dg = estimate_drive_gains(nominal, base, runs[0], runs[1], PAYLOAD_KG, method="ols")
    summary["drive_gains"] = {"estimated": dg.gains.tolist(), "true": K_true.tolist(),
                              "relative_error": (np.abs(dg.gains - K_true) / K_true).tolist()}
    tick("identification", 0.3)
    models = {}
    from .errors import FitError

    summary["identification"] = {}
    for method in ("ols", "sdp"):
        attempts = [("full",), ("semi",)] if method == "sdp" else [(None,)]
        for (consistency,) in attempts:
            try:
                kw = {} if consistency is None else {"consistency": consistency}
                model, fit = identify(nominal, [run_unloaded.log], method=method, drive_gains=dg.gains,
                                      friction_sign_velocity=truth.sign_velocity, processing=PROCESSING, **kw)
                summary["identification"][method] = {"consistency": consistency, "status": "ok"}
                break
            except FitError as exc:  # reported in the summary, never hidden
                summary["identification"][method] = {"consistency": consistency, "status": str(exc)}
        else:
            continue
        models[method] = model
        model.to_json(out / f"model_{method}.json", overwrite=cfg.overwrite)
        tick("identification", 0.3 + 0.35 * (1 + (method == "sdp")))
    timings["identification"] = time.perf_counter() - t0

    # 3. validation ----------------------------------------------------------------
    t0 = time.perf_counter()
    noise_torque = np.asarray(summary_noise(run_validation.log, K_true))
    summary["validation"] = {"injected_torque_noise": noise_torque.tolist()}
    for method, model in models.items():
        res = validate(model, run_validation.log, **PROCESSING)
        summary["validation"][method] = res.summary()
        figures[f"validation_{method}"] = res
    timings["validation"] = time.perf_counter() - t0
    tick("validation", 1.0)

    # 4. observers -------------------------------------------------------------------
    t0 = time.perf_counter()
    best = models.get("sdp", models["ols"])
    _observers_and_detection(cfg, best.robot(), nominal, truth, summary, figures, tick)
    timings["observers+detection"] = time.perf_counter() - t0

    summary["timings_s"] = timings
    return {"summary": summary, "figures": figures, "models": models, "truth": truth,
            "runs": {"unloaded": run_unloaded, "loaded": run_loaded, "validation": run_validation}}


OBSERVERS = {  # name -> (kind, tuning): the paper's slow and fast NDOB (beta = 5, 30) and others
    "momentum L=30": ("momentum", {"gain": 30.0}),
    "ndob beta=5": ("ndob", {"beta": 5.0}),
    "ndob beta=30": ("ndob", {"beta": 30.0}),
    "smo": ("smo", {}),
    "fdyn w=30": ("fdyn", {"cutoff": 30.0}),
}


def _observers_and_detection(cfg, model_robot, nominal, truth, summary, figures, tick):
    from . import sim
    from .detection import StaticThresholds, evaluate_run
    from .observers import make_observer

    rate = cfg.detection_rate
    free = [sim.simulate(nominal, preset="ptp", duration=15.0, rate=rate, seed=cfg.seed + 10 + k,
                         truth=truth).log for k in range(2)]
    tick("observers", 0.3)
    push = sim.Push(t=6.0, link=3, force=80.0, rise=0.2)
    runs = {"soft push (link 4, 80 N)": sim.simulate(nominal, preset="ptp", duration=10.0, rate=rate,
                                                      seed=cfg.seed + 20, truth=truth, collisions=[push]).log}
    for t_hit in (5.0, 5.5, 6.5, 7.0, 4.0):
        try:
            runs["hard collision (box, forearm)"] = sim.simulate(
                nominal, preset="ptp", duration=10.0, rate=rate, seed=cfg.seed + 21, truth=truth,
                collisions=[sim.HardCollision(t=t_hit, link="forearm_link")]).log
            break
        except Exception:  # the forearm may be at rest at that instant: try another time
            continue
    tick("observers", 0.6)
    obs_summary, det = {}, {}
    est_plot = {}
    collision_runs = list(runs.items())
    for i, (name, (kind, tuning)) in enumerate(OBSERVERS.items()):
        obs = make_observer(kind, model_robot, **tuning)
        t0 = time.perf_counter()
        free_est = [obs.run(log) for log in free]
        per = (time.perf_counter() - t0) / sum(log.n_samples for log in free) * 1e6
        obs_summary[name] = {"us_per_sample": per,
                             "max_abs_collision_free": np.max([np.abs(e).max(0) for e in free_est], 0).tolist()}
        settle = getattr(obs, "time_constant", None)
        settle = None if settle is None else float(5 * np.max(settle))
        # global bounds from both collision-free runs
        thr = StaticThresholds.fit([(e, log.t) for e, log in zip(free_est, free)], margin=0.1,
                                   settling_time=settle)
        for rname, log in collision_runs:
            est = obs.run(log)
            res = thr.detect(est, log.t, rearm=True)
            ev = evaluate_run(res, log.t, log.collision)
            onset = float(log.t[np.flatnonzero(log.collision)[0]]) if log.collision.any() else None
            first = res.events[0].time if res.events else None
            d = det.setdefault(f"{rname} / {name}", {"true_onset": onset})
            d.update({"first_time": None if first is None else float(first),
                      "delay_ms": None if (first is None or onset is None) else 1e3 * (first - onset),
                      "false_alarms": int(ev["false_alarms"]), "detected": bool(ev["detected"]),
                      "first_joint": None if not res.events else int(res.events[0].first_joint) + 1})
            if rname.startswith("soft") and kind in ("ndob", "momentum"):
                est_plot[name] = est
        tick("observers", 0.6 + 0.4 * (i + 1) / len(OBSERVERS))
    summary["observers"] = obs_summary
    summary["detection"] = {"collisions": det}
    push_log = runs["soft push (link 4, 80 N)"]
    figures["observers"] = (push_log.t, est_plot, push_log.tau_ext)
    tick("detection", 1.0)


def summary_noise(log, drive_gains) -> np.ndarray:
    """Injected torque noise std per joint (N*m) = K * current noise std recorded by the sim."""
    sensors = log.meta.get("sim", {}).get("sensors", {})
    sigma_i = np.broadcast_to(np.asarray(sensors.get("current_noise", 0.0), float), np.shape(drive_gains))
    return np.asarray(drive_gains) * sigma_i


def write_report(result: dict, out: Path, overwrite: bool = True) -> Path:
    """DIR/report.html (figures embedded) and DIR/summary.json from :func:`run_demo`'s result."""
    from .io.atomic import atomic_write
    from .report import Report
    from .report.figures import estimates_figure, torque_comparison_figure, trajectory_figure

    s = result["summary"]
    figs = result["figures"]
    rep = Report("mbcd demo: model-based collision detection on the virtual UR10e")
    rep.paragraph("The paper's roadmap (Mamedov and Mikhel 2020) on a MuJoCo UR10e whose true dynamics "
                  "(the paper's identified model, made physically consistent) differ from the nominal URDF.")
    rep.heading("1. Exciting trajectory (eq. 4)")
    e = s["excitation"]
    rep.paragraph(f"N = {s['config']['harmonics']} harmonics, T = {s['config']['period']} s: "
                  f"cond(W_b) = {e['cond']:.1f}, limits met at 1 kHz: {e['limits_ok']}, "
                  f"{e['n_base_parameters']} base parameters, {e['seconds']:.1f} s of optimisation.")
    t, q, qd, qdd = figs["excitation"]
    rep.figure(trajectory_figure(t, q, qd, qdd), "Optimised exciting trajectory.")
    rep.heading("2. Drive gains (eqs. 9-10)")
    dg = s["drive_gains"]
    rep.table(["joint", "estimated K, N·m/A", "true K", "relative error"],
              [[j + 1, dg["estimated"][j], dg["true"][j], dg["relative_error"][j]] for j in range(len(dg["true"]))])
    rep.heading("3. Validation on a different trajectory")
    v = s["validation"]
    n = len(v["injected_torque_noise"])
    ms = [m for m in ("ols", "sdp") if m in v]
    rep.table(["joint", "injected noise σ, N·m"] + [f"RMS {m.upper()}, N·m" for m in ms],
              [[j + 1, v["injected_torque_noise"][j]] + [v[m]["rms"][j] for m in ms] for j in range(n)])
    for m, d in s.get("identification", {}).items():
        rep.paragraph(f"{m.upper()}: consistency {d['consistency']}, {d['status']}")
    res = figs.get("validation_sdp", figs["validation_ols"])
    rep.figure(torque_comparison_figure(res.t, res.measured, res.predicted, labels=("measured K·i", "SDP model")),
               "Measured against predicted torque (SDP model), validation trajectory.")
    if "observers" in s:
        rep.heading("4. Disturbance observers (Table 3 on this machine)")
        rep.table(["observer", "µs per sample (C++ batch)", "max |τd| collision-free, N·m"],
                  [[k, d["us_per_sample"], max(d["max_abs_collision_free"])] for k, d in s["observers"].items()])
        t_c, est, truth = figs["observers"]
        rep.figure(estimates_figure(t_c, est, truth), "Observer estimates against the true external torque.")
    if "detection" in s:
        rep.heading("5. Collision detection (Tables 4 and 5)")
        rows = []
        for name, d in s["detection"]["collisions"].items():
            rows.append([name, d["true_onset"], d.get("first_time"), d.get("delay_ms"), d.get("first_joint")])
        rep.table(["collision", "true onset, s", "detected, s", "delay, ms", "first joint"], rows)
        for cap, fig in figs.get("detection", []):
            rep.figure(fig, cap)
    rep.heading("Timings")
    rep.table(["stage", "s"], [[k, v] for k, v in s["timings_s"].items()])
    path = rep.write(out / "report.html", overwrite=overwrite)
    with atomic_write(out / "summary.json", overwrite=overwrite) as f:
        json.dump(s, f, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    return path
