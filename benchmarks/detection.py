"""Benchmark (issues 6 and 11): collision detection on the virtual UR10e and Panda, every
scheme on the same collision set, with a model identified from simulated excitation runs (not
the truth, which is drawn from a truth seed), sensor noise and Stribeck friction the model
lacks (benchmarks/_detection_scenarios.py).

    python benchmarks/detection.py [--robots ur10e panda] [--minutes 30] [--hard 12] [--pushes 8]
                                   [--gentle 8] [--quick] [--json [FILE]]

- thresholds fitted on collision-free runs (ptp/excite/ptp with stops/holds, 5 min, a third
  of it at rest, their own seeds), never tested on;
- hard collisions with a rigid box (>= 10 poses/speeds) logged at 1 kHz and the same runs
  decimated to 100 Hz; firm pushes of 50-150 N rising over 100-300 ms, moving and still;
- gentle pushes (issue 11) of 8-20 N rising over 0.3-0.6 s on an arm holding a pose (2-4 s
  after a move to a pose not in the fit) and on a moving arm;
- false alarms on ``--minutes`` of held-out collision-free motion (other seeds: ptp, excite,
  ptp with 2.5-4 s stops, holds at random poses) and before the onsets of the collision runs.

Prints a markdown table per robot and (``--json``) writes the results. Targets: every hard
collision detected with median delay <= 10 ms at 1 kHz and <= 30 ms at 100 Hz, every firm push
with median delay <= 60 ms; gentle pushes: >= 7 of 8 detected (still and moving each) with
median delay <= 150 ms; zero false alarms over >= 30 min. ``--quick``: a smoke test (3 hard, 2 firm, 3+3 gentle,
2 min held-out), not a result.

``--friction SIGN ...`` (issue 11): every scheme once per detection-time Coulomb sign of the
observers (model: the identified sign; dead_band: v_db from the fit runs' at-rest velocity
noise; dead_band:V; smooth:V; exact), the model identified as always. Result for the UR10e
standstill scheme (benchmarks/results/detection_friction.json): the model's own sign
(tanh(qd / 0.01)) is best; dead_band, smooth:0.03 and smooth:0.1 find the gentle still-arm
pushes later (median 198-216 ms against 155) and raise false alarms (14-24 per hour).

``--settle-gate G --gate-floor K`` (issue 11): every standstill fit with that settle gate (in
units of the rest band; 0: off) and noise floor (K x the at-rest sigma of the gated quantity; 0:
none) instead of the library defaults (0.5 and 6). Standstill scheme, 30 min held-out (still /
moving gentle medians ms, held-out false alarms at 1 kHz): gate off: UR10e 155 / 207, 0;
Panda 113 / 138, 1 (seed 1040). Gate 0.5, K = 0 (no floor; measured before the floor existed):
UR10e 1 false alarm, Panda still 142. Gate 0.5, K = 4: UR10e 155 / 207, 0; Panda 142 / 138, 2.
Gate 0.5, K = 6 (the default, benchmarks/results/detection.json): as the gate off on both robots
(the same false alarm); rerun on the later identification code, Panda gate off and K = 6 alike:
113 / 135, no false alarm. The identification code was being changed by others during these runs.

``--low-pass-channel HZ`` (issue 11): the standstill scheme's rest-only low-pass channel
(:func:`mbcd.detection.standstill.fit_low_pass_channel`; 0: the raw channel alone). Standstill
scheme, 30 min held-out (still / moving gentle medians ms, held-out false alarms at 1 kHz):
0 (raw alone): UR10e 155 / 202, 0; Panda 113 / 135, 0. 20 Hz (the default): UR10e 119 / 202, 0
(rest bands of joints 1-3 3.4 3.9 1.4 -> 0.92 1.43 0.45 N*m, the wrists keep none); Panda 80 / 135,
0 (joints 1-4). On 60 more minutes (held-out seeds from 3000) both give the same false alarms:
UR10e none, Panda 2 (ptp, in motion, the raw channel, joint 4 at 1.12-1.13 rad/s beyond the fit
runs' 1.00 rad/s), none since the bounds widen beyond the fitted speed (TimeVaryingThresholds.fitted_speed). Before the rule that keeps a low-pass rest
band only where it at least halves the raw one: UR10e 1 false alarm in 90 min (joint 4 at rest,
band 0.69 of the raw one); before the channel was rest-only: Panda 7 runs with false alarms in
60 min, its motion bounds (narrower, set by the model's error) firing in motion.
"""
from __future__ import annotations

import argparse
import hashlib
import math
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _detection_scenarios as S  # noqa: E402
from _common import machine, write_json  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "detection.json"
_DET = Path(S.__file__).resolve().parents[1] / "src" / "mbcd" / "detection"
#: the detection code this run imported (being finished by others while the benchmark is run)
SOURCES = {str(p.relative_to(_DET)): hashlib.sha256(p.read_bytes()).hexdigest()[:16]
           for p in sorted(_DET.rglob("*.py")) if p.name != "__init__.py" or p.parent != _DET}
TARGETS = {"hard_1khz_median": 0.010, "hard_100hz_median": 0.030, "push_median": 0.060,
           "gentle_median": 0.150, "gentle_detected_fraction": 7 / 8}
SETS = ("hard_1khz", "hard_100hz", "push_1khz", "push_100hz", "gentle_still", "gentle_moving")


def _ms(x):
    return "-" if x is None else f"{1e3 * x:.0f}"


def _cell(s):
    return f"{s['detected']}/{s['collisions']}, {_ms(s['median_delay'])} / {_ms(s['worst_delay'])}"


def _gentle_ok(s):
    n = s["collisions"]
    return (n > 0 and s["detected"] >= math.ceil(TARGETS["gentle_detected_fraction"] * n - 1e-9)
            and s["median_delay"] is not None and s["median_delay"] <= TARGETS["gentle_median"])


def run_robot(robot: str, a, timing: dict) -> dict:
    t0 = time.perf_counter()
    sc = S.scenario(method=a.method, robot=robot)
    timing["identification_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fit = S.fit_logs(sc)
    fit100 = [S.decimate(lg, S.DECIMATE) for lg in fit]
    gentle = S.gentle_cases(a.gentle, "still", robot) + S.gentle_cases(a.gentle, "moving", robot)
    refused = []  # cases the simulator cannot place (reported, never hidden)
    coll = S.collision_set(sc, n_hard=a.hard, n_push=a.pushes, gentle=gentle, refused=refused)
    for c, why in refused:
        print(f"{robot}: case not placed, left out: {why}", file=sys.stderr)
    timing["simulation_s"] = time.perf_counter() - t0
    hard = [lg for c, lg in coll if c.kind == "hard"]
    push = [lg for c, lg in coll if c.kind == "push"]
    sets = {"hard_1khz": hard, "hard_100hz": [S.decimate(lg, S.DECIMATE) for lg in hard],
            "push_1khz": push, "push_100hz": [S.decimate(lg, S.DECIMATE) for lg in push],
            "gentle_still": [lg for c, lg in coll if c.kind == "gentle" and c.preset == "still"],
            "gentle_moving": [lg for c, lg in coll if c.kind == "gentle" and c.preset == "moving"]}
    truth_of = {"hard_100hz": "hard_1khz", "push_100hz": "push_1khz"}

    t0 = time.perf_counter()
    # one entry per (scheme, detection-time friction sign); estimates are shared between the
    # schemes of one sign (the observers of one robot), never across signs
    dets, fit_info, variant_of, frictions = {}, {}, {}, {}
    for v in a.friction:
        rob1, keys = S.friction_robot(sc, v, fit)
        rob100, keys100 = S.friction_robot(sc, v, fit100)
        frictions[v] = {"1khz": keys, "100hz": keys100}
        fe1, fe2 = {}, {}
        for s in a.schemes:
            name = s if v == "model" else f"{s}, friction {v}"
            variant_of[name] = v
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                dets[name] = (S.Detector(sc, s, fit, fit_est=fe1, robot=rob1),
                              S.Detector(sc, s, fit100, fit_est=fe2, robot=rob100))
            fit_info[name] = _fit_summary(dets[name][0], sorted({str(x.message)[:300] for x in w}))
    names = list(dets)
    timing["fit_s"] = time.perf_counter() - t0
    results = {s: {} for s in names}
    caches = {(v, k): {} for v in a.friction for k in sets}
    t0 = time.perf_counter()
    for s, (d1k, d100) in dets.items():
        for k, logs in sets.items():
            d = d100 if k.endswith("100hz") else d1k
            truth = sets[truth_of[k]] if k in truth_of else None
            results[s][k] = S.evaluate(d, logs, est_cache=caches[variant_of[s], k], truth=truth)
    # held-out collision-free motion, streamed (one run of 30 s at a time, all schemes)
    free = {s: {"1khz": [], "100hz": []} for s in names}
    free_kinds = []
    for lg in S.held_out_free(sc, 60.0 * a.minutes):
        lg100 = S.decimate(lg, S.DECIMATE)
        free_kinds.append((lg.meta["seed"], lg.meta["sim"]["trajectory"]))
        c1, c2 = {v: {} for v in a.friction}, {v: {} for v in a.friction}
        for s, (d1k, d100) in dets.items():
            free[s]["1khz"].append(S.evaluate_run(d1k.run(lg, c1[variant_of[s]]), lg.t, lg.collision))
            free[s]["100hz"].append(S.evaluate_run(d100.run(lg100, c2[variant_of[s]]), lg100.t, lg100.collision))
    timing["detection_s"] = time.perf_counter() - t0
    for s in names:
        for k in ("1khz", "100hz"):
            results[s][f"free_{k}"] = {
                "summary": S.summarize(free[s][k]),
                "false_alarms": [{"seed": sd, "trajectory": kind, "times": e["false_alarm_times"]}
                                 for (sd, kind), e in zip(free_kinds, free[s][k]) if e["false_alarm_times"]]}

    table = [f"**{robot}** (truth seed {sc.identification['truth_seed']}, model {sc.identification['method']})", "",
             "| scheme | hard 1 kHz: found, median / worst ms | hard 100 Hz | firm pushes 1 kHz | "
             "gentle, still arm | gentle, moving arm | false alarms before onsets | "
             "false alarms per hour held-out 1 kHz / 100 Hz |", "|" + "---|" * 8]
    for s in names:
        r = results[s]
        sm = {k: r[k]["summary"] for k in SETS}
        before = sum(e["false_alarms_before_onset"] for k in sets for e in r[k]["runs"])
        f1, f2 = r["free_1khz"]["summary"], r["free_100hz"]["summary"]
        hs, hs100, ps = sm["hard_1khz"], sm["hard_100hz"], sm["push_1khz"]
        ok = {
            "hard_1khz": hs["missed"] == 0 and hs["median_delay"] is not None
            and hs["median_delay"] <= TARGETS["hard_1khz_median"],
            "hard_100hz": hs100["missed"] == 0 and hs100["median_delay"] is not None
            and hs100["median_delay"] <= TARGETS["hard_100hz_median"],
            "push": ps["collisions"] == 0 or (ps["missed"] == 0 and ps["median_delay"] <= TARGETS["push_median"]),
            "gentle_still": _gentle_ok(sm["gentle_still"]),
            "gentle_moving": _gentle_ok(sm["gentle_moving"]),
            "no_false_alarm": f1["false_alarms"] == 0 and before == 0,
        }
        r["targets_met"] = ok
        r["false_alarms_before_onsets"] = before
        table.append(f"| {s} | {_cell(hs)} | {_cell(hs100)} | {_cell(ps)} | {_cell(sm['gentle_still'])} | "
                     f"{_cell(sm['gentle_moving'])} | {before} | {f1['false_alarms_per_hour']:.1f} / "
                     f"{f2['false_alarms_per_hour']:.1f} |")
    minutes = results[names[0]]["free_1khz"]["summary"]["duration"] / 60.0
    meet_all = [s for s in names if all(results[s]["targets_met"].values())]
    return {
        "table": table, "meet_all": meet_all, "minutes": minutes, "n_hard": len(hard), "n_push": len(push),
        "setup": {"identification": sc.identification, "truth": sc.truth.summary()["source"],
                  "held_out_minutes": minutes, "held_out_kinds": [list(x) for x in S.HELD_OUT_KINDS],
                  "cases": [{"label": c.label, "kind": c.kind, "preset": c.preset, "t": c.t, "link": c.link,
                             "force": c.force, "rise": c.rise, "seed": c.seed, "speed": c.speed,
                             "settled_s": c.settled, "impact_speed": c.impact_speed, "peak_force": c.peak_force}
                            for c, _ in coll],
                  "not_placed": [{"label": c.label, "reason": why} for c, why in refused]},
        "fits": fit_info, "detection_friction": frictions,
        "results": {s: {k: (v["summary"] if isinstance(v, dict) and "summary" in v else v) for k, v in r.items()}
                    | {"held_out_false_alarms": r["free_1khz"]["false_alarms"],
                       "held_out_false_alarms_100hz": r["free_100hz"]["false_alarms"]}
                    for s, r in results.items()},
        "per_case": {s: {k: [dict(c, label=lab) for e, lab in zip(results[s][k]["runs"], _labels(coll, k))
                             for c in e["collisions"]] for k in sets} for s in names},
    }


def _labels(coll, k):
    kind = {"hard": "hard", "push": "push", "gentle": "gentle"}[k.split("_")[0]]
    return [c.label for c, _ in coll if c.kind == kind
            and (kind != "gentle" or c.preset == k.split("_")[1])]


def _fit_summary(det, warns) -> dict:
    """The fitted bounds of a scheme (N*m), for the JSON: what limits a detection."""
    out = {"warnings": warns, "channels": []}
    for o, thr in det.channels:
        d = {"observer": o, "type": thr.type}
        m = getattr(thr, "motion", thr)
        if hasattr(m, "lower0"):
            d.update(lower0=m.lower0.tolist(), upper0=m.upper0.tolist())
        elif hasattr(m, "lower"):
            d.update(lower=m.lower.tolist(), upper=m.upper.tolist())
        if hasattr(thr, "rest_bound"):
            d.update(rest_bound=thr.rest_bound.tolist(), rest_seconds=thr.fit_info.get("rest_seconds"),
                     rest_std=thr.fit_info.get("rest_std"),
                     command_tolerance=None if thr.command_tolerance is None else thr.command_tolerance.tolist())
        out["channels"].append(d)
    return out


def _standstill_overrides(gate, floor) -> dict:
    """--settle-gate / --gate-floor: every StandstillThresholds.fit of this process (the
    application layer's scheme fits call it without these keywords) takes them as its defaults.
    Returns the values in effect, for the JSON."""
    from mbcd.detection import standstill as ss

    kw = {k: v for k, v in (("settle_gate", gate), ("gate_floor_factor", floor)) if v is not None}
    if kw:
        orig = ss.StandstillThresholds.fit.__func__

        def fit(cls, *args, **kwargs):
            return orig(cls, *args, **{**kw, **kwargs})

        ss.StandstillThresholds.fit = classmethod(fit)
    return {"settle_gate": kw.get("settle_gate", ss.DEFAULT_SETTLE_GATE),
            "gate_floor_factor": kw.get("gate_floor_factor", ss.DEFAULT_SETTLE_GATE_FLOOR)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="*", default=list(S.ROBOTS), choices=list(S.ROBOTS))
    ap.add_argument("--minutes", type=float, default=30.0,
                    help="held-out collision-free motion, min (>= 30 for the target)")
    ap.add_argument("--hard", type=int, default=12, help="hard collisions (>= 10)")
    ap.add_argument("--pushes", type=int, default=8, help="firm pushes")
    ap.add_argument("--gentle", type=int, default=8, help="gentle pushes per condition (still, moving)")
    ap.add_argument("--schemes", nargs="*", default=list(S.SCHEMES), help="subset of the schemes")
    ap.add_argument("--margin", type=float, default=None, help="threshold margin (default: the scenario's)")
    ap.add_argument("--min-duration", type=int, default=None, help="samples above a bound before an event")
    ap.add_argument("--method", default="sdp", choices=("sdp", "ols"), help="identification method")
    ap.add_argument("--friction", nargs="+", default=["model"], metavar="SIGN",
                    help="detection-time Coulomb sign(s) of the observers, each run with every scheme "
                         "(issue 11): model (the identified sign), dead_band (v_db from the at-rest velocity "
                         "noise of the fit runs), dead_band:V, smooth:V (V rad/s), exact")
    ap.add_argument("--settle-gate", type=float, default=None, metavar="G",
                    help="settle gate of the standstill fits (issue 11; in units of the rest band, 0: off; "
                         "default: the library's DEFAULT_SETTLE_GATE)")
    ap.add_argument("--gate-floor", type=float, default=None, metavar="K",
                    help="the settle gate's noise floor of the standstill fits, in units of the at-rest sigma "
                         "of tau_d (0: no floor; default: the library's DEFAULT_SETTLE_GATE_FLOOR)")
    ap.add_argument("--low-pass-channel", type=float, default=None, metavar="HZ",
                    help="cut-off of the standstill scheme's low-pass channel (0: the raw channel only; default: "
                         "the library's DEFAULT_LOW_PASS_CHANNEL)")
    ap.add_argument("--quick", action="store_true", help="smoke test: 3 hard, 2 firm, 3+3 gentle, 2 min")
    ap.add_argument("--json", nargs="?", const=str(OUT), default=None, metavar="FILE",
                    help=f"write the results (default {OUT.relative_to(OUT.parents[2])})")
    a = ap.parse_args(argv)
    if a.quick:
        a.hard, a.pushes, a.gentle, a.minutes = 3, 2, 3, 2.0
    if a.margin is not None:
        S.MARGIN = a.margin
    if a.min_duration is not None:
        S.MIN_DURATION = a.min_duration
    if a.low_pass_channel is not None:
        S.LOW_PASS = a.low_pass_channel
    gate_setup = _standstill_overrides(a.settle_gate, a.gate_floor)
    wall = time.perf_counter()
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    timings, per_robot = {}, {}
    for robot in a.robots:
        timings[robot] = {}
        per_robot[robot] = run_robot(robot, a, timings[robot])
        pr = per_robot[robot]
        print("\n".join(pr["table"]))
        print(f"\n{pr['n_hard']} hard collisions, {pr['n_push']} firm pushes, {a.gentle} + {a.gentle} gentle pushes; "
              f"{pr['minutes']:.1f} min of held-out collision-free motion; margin {S.MARGIN:g}, "
              f"min_duration {S.MIN_DURATION}")
        print("schemes meeting every target:", ", ".join(pr["meet_all"]) if pr["meet_all"] else "none")
        print("timings (s, machine shared and loaded):", {k: round(v, 1) for k, v in timings[robot].items()}, "\n",
              flush=True)
    timings["wall_s"] = time.perf_counter() - wall
    payload = {
        "benchmark": "detection", "machine": machine(), "timings_s": timings, "quick": bool(a.quick),
        "detection_sources_sha256": SOURCES, "run_started": started,
        "setup": {"friction": a.friction, "standstill_settle_gate": gate_setup,
                  "standstill_low_pass_channel_hz": S.LOW_PASS, "margin": S.MARGIN, "min_duration": S.MIN_DURATION, "target_false_alarm_rate_per_hour": S.TARGET_RATE,
                  "fit_runs": [[x[0], x[1], x[2], x[3]] for x in S.FIT_RUNS],
                  "fit_seconds": sum(x[2] for x in S.FIT_RUNS), "targets": TARGETS,
                  "robots": {r: p["setup"] for r, p in per_robot.items()}},
        "table_markdown": "\n\n".join("\n".join(p["table"]) for p in per_robot.values()),
        "schemes_meeting_all_targets": {r: p["meet_all"] for r, p in per_robot.items()},
        "fits": {r: p["fits"] for r, p in per_robot.items()},
        "detection_friction": {r: p["detection_friction"] for r, p in per_robot.items()},
        "results": {r: p["results"] for r, p in per_robot.items()},
        "per_case": {r: p["per_case"] for r, p in per_robot.items()},
    }
    if a.json:
        write_json(a.json, payload)
    return payload


if __name__ == "__main__":
    main()
