"""Benchmark (issue 6): collision detection on the virtual UR10e, every scheme on the same
collision set, with a model identified from simulated excitation runs (not the truth), sensor
noise and Stribeck friction the model lacks (benchmarks/_detection_scenarios.py).

    python benchmarks/detection.py [--minutes M] [--hard 12] [--pushes 8] [--json FILE]

- thresholds fitted on collision-free runs (ptp/excite/hold, their own seeds), never tested on;
- hard collisions with a rigid box (>= 10 poses/speeds) logged at 1 kHz and the same runs
  decimated to 100 Hz; pushes of 50-150 N rising over 100-300 ms on links 3-6, moving and still;
- false alarms on ``--minutes`` of held-out collision-free motion (other seeds) and before
  the onsets of the collision runs.

Prints a markdown table and (``--json``) writes the results; targets of the issue: every hard
collision detected with median delay <= 10 ms at 1 kHz and <= 30 ms at 100 Hz, every push
with median delay <= 60 ms, zero false alarms over >= 30 min.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _detection_scenarios as S  # noqa: E402
from _common import machine, write_json  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "detection.json"
TARGETS = {"hard_1khz_median": 0.010, "hard_100hz_median": 0.030, "push_median": 0.060}


def _ms(x):
    return "-" if x is None else f"{1e3 * x:.0f}"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0, help="held-out collision-free motion, min (>= 30 for the target)")
    ap.add_argument("--hard", type=int, default=12, help="hard collisions (>= 10)")
    ap.add_argument("--pushes", type=int, default=8)
    ap.add_argument("--schemes", nargs="*", default=list(S.SCHEMES), help="subset of the schemes")
    ap.add_argument("--margin", type=float, default=None, help="threshold margin (default: the scenario's)")
    ap.add_argument("--min-duration", type=int, default=None, help="samples above a bound before an event")
    ap.add_argument("--method", default="sdp", choices=("sdp", "ols"), help="identification method")
    ap.add_argument("--json", nargs="?", const=str(OUT), default=None, metavar="FILE",
                    help=f"write the results (default {OUT.relative_to(OUT.parents[2])})")
    a = ap.parse_args(argv)
    if a.margin is not None:
        S.MARGIN = a.margin
    if a.min_duration is not None:
        S.MIN_DURATION = a.min_duration
    wall = time.perf_counter()
    timing = {}

    t0 = time.perf_counter()
    sc = S.scenario(method=a.method)
    timing["identification_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fit = S.fit_logs(sc)
    fit100 = [S.decimate(lg, S.DECIMATE) for lg in fit]
    coll = S.collision_set(sc, n_hard=a.hard, n_push=a.pushes)
    timing["simulation_s"] = time.perf_counter() - t0
    hard = [lg for c, lg in coll if c.kind == "hard"]
    hard100 = [S.decimate(lg, S.DECIMATE) for lg in hard]
    push = [lg for c, lg in coll if c.kind == "push"]
    push100 = [S.decimate(lg, S.DECIMATE) for lg in push]
    sets = {"hard_1khz": hard, "hard_100hz": hard100, "push_1khz": push, "push_100hz": push100}

    t0 = time.perf_counter()
    dets = {s: (S.Detector(sc, s, fit), S.Detector(sc, s, fit100)) for s in a.schemes}
    timing["fit_s"] = time.perf_counter() - t0
    results = {s: {} for s in a.schemes}
    caches = {k: {} for k in sets}
    t0 = time.perf_counter()
    for s, (d1k, d100) in dets.items():
        for k, logs in sets.items():
            d = d100 if k.endswith("100hz") else d1k
            truth = sets[k.replace("100hz", "1khz")] if k.endswith("100hz") else None
            results[s][k] = S.evaluate(d, logs, est_cache=caches[k], truth=truth)
    # held-out collision-free motion, streamed (one run of 30 s at a time, all schemes)
    free = {s: {"1khz": [], "100hz": []} for s in a.schemes}
    for lg in S.held_out_free(sc, 60.0 * a.minutes):
        lg100 = S.decimate(lg, S.DECIMATE)
        c1, c2 = {}, {}
        for s, (d1k, d100) in dets.items():
            free[s]["1khz"].append(S.evaluate_run(d1k.run(lg, c1), lg.t, lg.collision))
            free[s]["100hz"].append(S.evaluate_run(d100.run(lg100, c2), lg100.t, lg100.collision))
    timing["detection_s"] = time.perf_counter() - t0
    for s in a.schemes:
        for k in ("1khz", "100hz"):
            results[s][f"free_{k}"] = {"summary": S.summarize(free[s][k]),
                                       "false_alarm_times": [e["false_alarm_times"] for e in free[s][k]]}

    rows, table = [], []
    header = ("| scheme | hard 1 kHz: detected, median / worst delay ms | hard 100 Hz: detected, median / worst ms "
              "| pushes 1 kHz: detected, median / worst ms | pushes 100 Hz | false alarms before onsets "
              "| false alarms per hour held-out 1 kHz / 100 Hz |")
    table += [header, "|" + "---|" * 7]
    for s in a.schemes:
        r = results[s]
        hs, hs100, ps, ps100 = (r[k]["summary"] for k in ("hard_1khz", "hard_100hz", "push_1khz", "push_100hz"))
        before = sum(e["false_alarms_before_onset"] for k in sets for e in r[k]["runs"])
        f1, f2 = r["free_1khz"]["summary"], r["free_100hz"]["summary"]
        ok = {
            "hard_1khz": hs["missed"] == 0 and hs["median_delay"] is not None
            and hs["median_delay"] <= TARGETS["hard_1khz_median"],
            "hard_100hz": hs100["missed"] == 0 and hs100["median_delay"] is not None
            and hs100["median_delay"] <= TARGETS["hard_100hz_median"],
            "push": ps["missed"] == 0 and ps["median_delay"] is not None and ps["median_delay"] <= TARGETS["push_median"],
            "no_false_alarm": f1["false_alarms"] == 0 and before == 0,
        }
        r["targets_met"] = ok
        r["false_alarms_before_onsets"] = before
        rows.append(s)
        table.append(f"| {s} | {hs['detected']}/{hs['collisions']}, {_ms(hs['median_delay'])} / {_ms(hs['worst_delay'])} "
                     f"| {hs100['detected']}/{hs100['collisions']}, {_ms(hs100['median_delay'])} / "
                     f"{_ms(hs100['worst_delay'])} | {ps['detected']}/{ps['collisions']}, {_ms(ps['median_delay'])} / "
                     f"{_ms(ps['worst_delay'])} | {ps100['detected']}/{ps100['collisions']}, "
                     f"{_ms(ps100['median_delay'])} / {_ms(ps100['worst_delay'])} | {before} | {f1['false_alarms_per_hour']:.1f} / "
                     f"{f2['false_alarms_per_hour']:.1f} |")
    minutes = results[a.schemes[0]]["free_1khz"]["summary"]["duration"] / 60.0
    meet_all = [s for s in a.schemes if all(results[s]["targets_met"].values())]
    timing["wall_s"] = time.perf_counter() - wall
    print("\n".join(table))
    print(f"\n{len(hard)} hard collisions, {len(push)} pushes; {minutes:.1f} min of held-out collision-free motion; "
          f"model: {sc.identification.get('method')}; margin {S.MARGIN:g}, min_duration {S.MIN_DURATION}")
    print("schemes meeting every target:", ", ".join(meet_all) if meet_all else "none")
    print("timings (s, machine shared and loaded):", {k: round(v, 1) for k, v in timing.items()})
    payload = {
        "benchmark": "detection", "machine": machine(), "timings_s": timing,
        "setup": {"identification": sc.identification, "margin": S.MARGIN, "min_duration": S.MIN_DURATION,
                  "stribeck_ratio": S.STRIBECK_RATIO, "fit_runs": [list(x[:3]) for x in S.FIT_RUNS],
                  "held_out_minutes": minutes, "targets": TARGETS,
                  "cases": [{"label": c.label, "kind": c.kind, "t": c.t, "link": c.link, "force": c.force,
                             "rise": c.rise, "preset": c.preset, "seed": c.seed, "speed": c.speed,
                             "impact_speed": c.impact_speed, "peak_force": c.peak_force} for c, _ in coll]},
        "table_markdown": "\n".join(table),
        "schemes_meeting_all_targets": meet_all,
        "results": {s: {k: (v["summary"] if isinstance(v, dict) and "summary" in v else v) for k, v in r.items()}
                    for s, r in results.items()},
        "per_case": {s: {k: [c for e in results[s][k]["runs"] for c in e["collisions"]] for k in sets}
                     for s in a.schemes},
    }
    if a.json:
        write_json(a.json, payload)
    return payload


if __name__ == "__main__":
    main()
