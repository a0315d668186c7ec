"""The main job (``mbcd demo``): the paper's whole roadmap on the virtual UR10e.

1. design an exciting trajectory (eq. 4, small optimisation budget);
2. simulate it unloaded and with a payload of known mass; identify the drive gains
   (eqs. 9-10), then the dynamic parameters by OLS and by physically consistent SDP;
3. validate on a different trajectory against the injected noise level;
4. run the paper's five observers on collision-free and collision runs, and time them
   (Table 3: mean µs per step of the C++ loop on this machine, next to the paper's);
5. fit global static thresholds (section 3.4, 10 % margin, an event needs
   ``min_duration`` consecutive samples beyond a bound) on ``free_runs`` collision-free
   point-to-point runs, then detect on a held-out collision-free run (false alarms) and on
   a hard collision with a box and a soft push (different trajectories from the fit):
   detection time, delay per joint and false alarms before the onset (Tables 4 and 5),
   for each observer and for the OR of the slow and fast NDOB (section 3.4's advice).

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
    # stage 5: global static thresholds (section 3.4) from several collision-free runs
    free_runs: int = 8            # collision-free point-to-point runs for the fit
    free_duration: float = 30.0   # s each
    heldout_duration: float = 30.0  # s, a further collision-free run never used in the fit
    margin: float = 0.1           # widening of the observed band (section 3.4: 5-10 %)
    min_duration: int = 5         # samples beyond a bound before an event (5 ms at 1 kHz): no spikes
    max_delay_ms: float = 200.0   # a detection later than this after the onset counts as a failure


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


OBSERVERS = {  # name -> (kind, tuning): the paper's Table 3 observers; slow and fast NDOB (beta = 5, 30)
    "momentum L=30": ("momentum", {"gain": 30.0}),
    "ndob b=5": ("ndob", {"beta": 5.0}),
    "ndob b=30": ("ndob", {"beta": 30.0}),
    "smo": ("smo", {}),
    "kalman T=0.02": ("kalman", {"time_constant": 0.02}),
    "fdyn w=30": ("fdyn", {"cutoff": 30.0}),
}
# Table 3 of the paper: average time per estimate, ms (Core i3 2.30 GHz laptop).
PAPER_TABLE3_MS = {"momentum": 0.028, "ndob": 0.146, "smo": 0.032, "kalman": 0.294, "fdyn": 0.028}
# Section 3.4's conclusion: several observers with different convergence rates, OR-fused.
MULTI = ("ndob b=5", "ndob b=30")
MULTI_NAME = "ndob b=5|30"
PUSH_NAME = "soft push (forearm, 80 N)"
# a joint's crossing counts for Tables 4/5 if it happens before the first contact interval ends + this, s
JOINT_WINDOW = 0.3
HARD_NAME = "hard collision (box, forearm)"


def _observers_and_detection(cfg, model_robot, nominal, truth, summary, figures, tick):
    """Stages 4 and 5: observers on collision-free and collision runs (Table 3), global static
    thresholds fitted on ``cfg.free_runs`` collision-free point-to-point runs, then detection on
    a held-out collision-free run and on the collision runs (Tables 4 and 5). The fitting runs,
    the held-out run and the collision runs all have different seeds (different trajectories)."""
    from . import sim
    from .detection import StaticThresholds, detect_multi, evaluate_run
    from .errors import InputError
    from .observers import make_observer

    rate = cfg.detection_rate
    vr = sim.VirtualRobot(nominal, truth)

    def run(seed, duration, collisions=()):
        traj = vr.preset("ptp", duration, np.random.default_rng([seed, 1]))
        return vr.run(traj, duration, rate=rate, seed=seed, collisions=collisions).log

    fit_seeds = [cfg.seed + 100 + k for k in range(cfg.free_runs)]
    free = []
    for k, s in enumerate(fit_seeds):
        free.append(run(s, cfg.free_duration))
        tick("observers", 0.4 * (k + 1) / len(fit_seeds))
    heldout_seed = cfg.seed + 200
    heldout = run(heldout_seed, cfg.heldout_duration)
    push = sim.Push(t=6.0, link=3, force=80.0, rise=0.2)
    runs = {PUSH_NAME: run(cfg.seed + 20, 10.0, [push])}
    tried = []
    for t_hit in (5.0, 5.5, 6.5, 7.0, 4.0):
        try:
            runs[HARD_NAME] = run(cfg.seed + 21, 10.0, [sim.HardCollision(t=t_hit, link="forearm_link")])
            break
        except InputError as exc:  # the forearm may be at rest or the box in the way: try another time
            tried.append(str(exc))
    else:
        raise InputError("no hard collision could be placed on the forearm's path: " + "; ".join(tried))
    tick("observers", 0.5)

    obs_summary, thresholds, estimates = {}, {}, {}
    for i, (name, (kind, tuning)) in enumerate(OBSERVERS.items()):
        obs = make_observer(kind, model_robot, **tuning)
        t0 = time.perf_counter()
        free_est = [obs.run(log) for log in free]
        # Table 3: mean time per estimate over all collision-free samples (C++ loop of step())
        per = (time.perf_counter() - t0) / sum(log.n_samples for log in free) * 1e6
        settle = getattr(obs, "time_constant", None)
        settle = None if settle is None else float(5 * np.max(settle))
        thr = StaticThresholds.fit([(e, log.t) for e, log in zip(free_est, free)], margin=cfg.margin,
                                   settling_time=settle, min_duration=cfg.min_duration)
        thresholds[name] = thr
        estimates[name] = {"heldout": obs.run(heldout), **{r: obs.run(log) for r, log in runs.items()}}
        obs_summary[name] = {"kind": kind, "tuning": tuning, "us_per_sample": per,
                             "paper_ms": PAPER_TABLE3_MS.get(kind),
                             "max_abs_collision_free": np.max([np.abs(e).max(0) for e in free_est], 0).tolist(),
                             "lower": thr.lower.tolist(), "upper": thr.upper.tolist()}
        tick("observers", 0.5 + 0.5 * (i + 1) / len(OBSERVERS))
    summary["observers"] = obs_summary

    def detect(name, est, log):
        if name == MULTI_NAME:
            return detect_multi([(thresholds[m], estimates[m][est]) for m in MULTI], log.t, rearm=True)
        return thresholds[name].detect(estimates[name][est], log.t, rearm=True)

    names = list(OBSERVERS) + [MULTI_NAME]
    heldout_fa = {}
    for name in names:
        ev = evaluate_run(detect(name, "heldout", heldout), heldout.t, heldout.collision)
        heldout_fa[name] = {"false_alarms": int(ev["false_alarms"]), "times": ev["false_alarm_times"]}
    det, events = {}, {}
    for rname, log in runs.items():
        onset = float(log.t[np.flatnonzero(log.collision)[0]])
        end = float(log.t[np.flatnonzero(log.collision)[-1]])
        rows = {}
        for name in names:
            res = detect(name, rname, log)
            ev = evaluate_run(res, log.t, log.collision)
            c = ev["collisions"][0]  # the first contact (a hard collision bounces: several intervals)
            events[(rname, name)] = [(e.time, j) for e in res.events for j in e.joints]
            rows[name] = {
                "detected": bool(c["detected"]), "time": c.get("time"),
                "delay_ms": None if c["delay"] is None else 1e3 * c["delay"],
                "first_joint": c.get("first_joint"),
                # per joint: first crossing during the first contact (+ JOINT_WINDOW); a joint
                # crossing only when the arm is pulled off the box seconds later is not a
                # detection of the impact
                "joint_delay_ms": None if c["joint_delays"] is None else
                {j: (None if v is None or onset + v > c["end"] + JOINT_WINDOW else 1e3 * v)
                 for j, v in c["joint_delays"].items()},
                "false_alarms_before_onset": int(sum(e.time < onset for e in res.events)),
                # events outside every contact window (+ 0.3 s grace) after the onset: e.g. the
                # transient when the arm, held by the box for seconds, is released
                "events_after_contact": [float(x) for x in ev["false_alarm_times"] if x >= onset],
                "false_alarms": int(ev["false_alarms"]),
            }
        det[rname] = {"true_onset": onset, "end": end,
                      "max_abs_tau_ext": np.abs(log.tau_ext).max(0).tolist(), "observers": rows}
    # the brief of the demo: every collision detected in time, no false alarm before an onset
    # nor on the held-out collision-free run (later events are listed, not hidden)
    ok = all(r["detected"] and r["false_alarms_before_onset"] == 0 and r["delay_ms"] <= cfg.max_delay_ms
             for d in det.values() for r in d["observers"].values())
    ok = ok and all(v["false_alarms"] == 0 for v in heldout_fa.values())
    summary["detection"] = {
        "fit": {"runs": len(free), "seeds": fit_seeds, "duration_s": float(sum(l.t[-1] - l.t[0] for l in free)),
                "margin": cfg.margin, "min_duration_samples": cfg.min_duration, "rate_hz": rate,
                "trajectory": "ptp"},
        "heldout": {"seed": heldout_seed, "duration_s": float(heldout.t[-1] - heldout.t[0]),
                    "false_alarms": heldout_fa},
        "collisions": det, "max_delay_ms": cfg.max_delay_ms, "all_ok": bool(ok)}
    push_log = runs[PUSH_NAME]
    figures["observers"] = (push_log.t, {k: estimates[k][PUSH_NAME] for k in ("momentum L=30", *MULTI)}, push_log.tau_ext)
    figures["detection"] = {}
    for rname, log in runs.items():
        # around the first contact, so that the bands (a few N*m) stay visible next to the impact
        t_on = det[rname]["true_onset"]
        t_end = t_on + 0.5 if rname == HARD_NAME else det[rname]["end"] + 0.5
        w = (log.t >= t_on - 1.0) & (log.t <= t_end)
        figures["detection"][rname] = {
            "t": log.t[w], "collision": log.collision[w],
            "estimates": {m: estimates[m][rname][w] for m in MULTI},
            "bounds": {m: (thresholds[m].lower, thresholds[m].upper) for m in MULTI},
            "events": {m: [e for e in events[(rname, m)] if t_on - 1.0 <= e[0] <= t_end] for m in MULTI}}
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
    from .report.detection_plot import plot_detection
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
        rep.paragraph("Mean time per estimate: wall time of the C++ loop of step() over all collision-free samples "
                      "divided by their number (measured while the demo runs; other load on the machine inflates it). "
                      "The paper's column is its Table 3 (Core i3 2.30 GHz laptop).")
        rep.table(["observer", "µs per step, this machine", "paper Table 3, µs", "max |τd| collision-free, N·m"],
                  [[k, d["us_per_sample"], "" if d.get("paper_ms") is None else 1e3 * d["paper_ms"],
                    max(d["max_abs_collision_free"])] for k, d in s["observers"].items()])
        t_c, est, truth = figs["observers"]
        rep.figure(estimates_figure(t_c, est, truth),
                   "Observer estimates against the true external torque (soft push).")
    if "detection" in s:
        dd = s["detection"]
        f = dd["fit"]
        rep.heading("5. Collision detection (Tables 4 and 5)")
        rep.paragraph(f"Global static thresholds (section 3.4) per observer from {f['runs']} collision-free "
                      f"point-to-point runs ({f['duration_s']:.0f} s at {f['rate_hz']:.0f} Hz, seeds {f['seeds']}), "
                      f"band widened by {100 * f['margin']:.0f} %, an event needs {f['min_duration_samples']} "
                      f"consecutive samples beyond a bound. Held-out collision-free run: "
                      f"{dd['heldout']['duration_s']:.0f} s, seed {dd['heldout']['seed']}. "
                      f"All detected within {dd['max_delay_ms']:.0f} ms with no false alarm: {dd['all_ok']}.")
        n_j = len(next(iter(s["observers"].values()))["upper"])
        rep.table(["observer"] + [f"J{j + 1} lower / upper, N·m" for j in range(n_j)],
                  [[k] + [f"{lo:.2f} / {up:.2f}" for lo, up in zip(d["lower"], d["upper"])]
                   for k, d in s["observers"].items()], caption="Thresholds")
        for rname, d in dd["collisions"].items():
            rows = []
            for oname, r in d["observers"].items():
                jd = r["joint_delay_ms"] or {}
                rows.append([oname, "yes" if r["detected"] else "NO", r["time"], r["delay_ms"], r["first_joint"]]
                            + ["" if jd.get(str(j + 1)) is None else jd[str(j + 1)] for j in range(n_j)]
                            + [r["false_alarms_before_onset"], dd["heldout"]["false_alarms"][oname]["false_alarms"],
                               " ".join(f"{x:.3f}" for x in r.get("events_after_contact", []))])
            rep.table(["observer", "detected", "time, s", "delay, ms", "first joint"]
                      + [f"J{j + 1} delay, ms" for j in range(n_j)]
                      + ["false alarms before onset", "false alarms, held-out run",
                         "events after the contact, s"], rows,
                      caption=f"{rname}: true onset {d['true_onset']:.3f} s")
        for rname, fd in figs.get("detection", {}).items():
            rep.figure(plot_detection(fd["t"], fd["estimates"], fd["bounds"], fd["events"], collision=fd["collision"],
                                      joints=[0, 1, 2], title=rname),
                       f"{rname}: NDOB β = 5 and β = 30 with their static thresholds (dashed) and detections "
                       "(dotted), like the paper's Figures 7 and 8; grey: true contact.")
    rep.heading("Timings")
    rep.table(["stage", "s"], [[k, v] for k, v in s["timings_s"].items()])
    path = rep.write(out / "report.html", overwrite=overwrite)
    with atomic_write(out / "summary.json", overwrite=overwrite) as f:
        json.dump(s, f, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    return path
