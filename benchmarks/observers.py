"""Observer speed on the UR10e, like the paper's Table 3: us per step from C++ (the
bench_observers binary), from Python step(), and batch samples/s from run().

    python benchmarks/observers.py [--json FILE] [--repeats R] [--baseline OLD_BINARY]

Targets (C++): momentum, fdyn, smo <= 1.0 us; ndob <= 1.5 us; kalman <= 2.5 us;
Python batch >= 500k samples/s for momentum; issue 15: ndob <= 0.4x the paper's reference
library (REFERENCE_US, measured on this machine with a hand-coded UR10e model, issue 5; that
build is not in this repository, so its numbers are fixed here). Allocations per step come
from the C++ binary's counting operator new.

The machine is shared: the C++ binary runs R times (each run: best of 5 rounds per observer)
and the table gives the median over runs and the fastest run (the closest to a quiet machine),
with the load average before and after. With
--baseline (a bench_observers binary of an earlier build) the two binaries alternate, run by
run, so that both see the same load.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

import mbcd.observers as O
from mbcd.robots import ur10e

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("momentum", "fdyn", "smo", "ndob", "kalman")
TARGET = {"momentum": 1.0, "fdyn": 1.0, "smo": 1.0, "ndob": 1.5, "kalman": 2.5}
# us per step of the paper's reference C++ library (github.com/mikhel1984/ext_observer) with a
# hand-coded UR10e model, built on this machine (issue 5); issue 15: ndob <= 0.4x of it.
REFERENCE_US = {"momentum": 2.0, "fdyn": 2.1, "smo": 2.05, "ndob": 3.3, "kalman": 5.4}


def run_binary(path: str, reps: int) -> dict:
    urdf = str(ROOT / "src" / "mbcd" / "robots" / "ur10e.urdf")
    out = subprocess.run([path, urdf, str(reps)], check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def cpp_numbers(repeats: int, baseline: str | None, reference: str | None,
                reps: int) -> tuple[dict, dict | None, dict | None, dict]:
    """Median over `repeats` runs of the bench_observers binary (and of `baseline` and
    `reference`, alternated run by run)."""
    bins = sorted(glob.glob(str(ROOT / "build" / "cp*" / "cpp" / "tests" / "bench_observers")))
    if not bins:
        raise SystemExit("bench_observers not built: run `make build` first")
    load = {"before": list(os.getloadavg())}
    runs, base_runs, ref_runs = [], [], []
    for _ in range(repeats):
        if baseline:
            base_runs.append(run_binary(baseline, reps))
        if reference:
            ref_runs.append(run_binary(reference, reps))
        runs.append(run_binary(bins[0], reps))
    load["after"] = list(os.getloadavg())

    def summarise(rs: list[dict]) -> dict:
        names = rs[0]["us_per_step"]
        return {"us_per_step": {k: statistics.median(r["us_per_step"][k] for r in rs) for k in names},
                "us_per_step_min": {k: min(r["us_per_step"][k] for r in rs) for k in names},
                "us_per_step_runs": {k: [r["us_per_step"][k] for r in rs] for k in names},
                "allocations_per_step": {k: max(r["allocations_per_step"][k] for r in rs) for k in names}}

    cur = summarise(runs)

    def versus(other_runs: list[dict]) -> dict | None:
        if not other_runs:
            return None
        out = summarise(other_runs)
        # Ratio within each alternated pair (same load), then the median over pairs.
        out["paired_ratio"] = {k: statistics.median(r["us_per_step"][k] / b["us_per_step"][k]
                                                    for r, b in zip(runs, other_runs))
                               for k in out["us_per_step"] if k in cur["us_per_step"]}
        return out

    return cur, versus(base_runs), versus(ref_runs), load


def python_numbers(N: int = 200_000, steps: int = 20_000):
    r = ur10e()
    pi = r.parameters.vector.copy().reshape(6, 14)
    pi[:, 10] = 0.1  # rotor inertia, so NDOB / Kalman see a well-conditioned M
    r.set_parameters(pi.ravel())
    t = np.arange(N) * 1e-3
    w = 1.0 + 0.3 * np.arange(6)
    q = 0.8 * np.sin(w * t[:, None])
    qd = 0.8 * w * np.cos(w * t[:, None])
    tau = 10 * np.sin(2 * t[:, None] + np.arange(6))
    tuning = {"momentum": dict(gain=50.0), "fdyn": dict(cutoff=50.0), "smo": dict(s=400.0, time_constant=0.02),
              "ndob": dict(beta=20.0, samples=200), "kalman": dict(q_omega=1e4, r_qd=1e-6)}
    step_us, batch = {}, {}
    for k in KEYS:
        obs = O.make_observer(k, r, **tuning[k])
        obs.step(q[0], qd[0], tau[0], 1e-3)
        t0 = time.perf_counter()
        for i in range(1, steps):
            obs.step(q[i], qd[i], tau[i], 1e-3)
        step_us[k] = (time.perf_counter() - t0) / (steps - 1) * 1e6
        best = 1e300
        for _ in range(3):
            t0 = time.perf_counter()
            obs.run(q, qd, tau, t)
            best = min(best, time.perf_counter() - t0)
        batch[k] = N / best
    return step_us, batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", type=Path, help="write the results to this file")
    ap.add_argument("--repeats", type=int, default=7, help="runs of the C++ binary (median reported)")
    ap.add_argument("--baseline", help="bench_observers binary of an earlier build, run alternately")
    ap.add_argument("--reference", help="a binary timing the reference library's observers on this UR10e "
                    "(same arguments and JSON as bench_observers; built outside the repo: its code is not ours), "
                    "run alternately")
    ap.add_argument("--reference-label", default="", help="what the --reference binary times (stored in the JSON)")
    ap.add_argument("--reps", type=int, default=100_000, help="steps per timing round of the C++ binary")
    args = ap.parse_args()
    cpp, base, ref, load = cpp_numbers(args.repeats, args.baseline, args.reference, args.reps)
    step_us, batch = python_numbers()
    res = {
        "cpp_us_per_step": {k: cpp["us_per_step"][k] for k in KEYS},
        "cpp_us_per_step_runs": {k: cpp["us_per_step_runs"][k] for k in KEYS},
        # The fastest run: the closest to a quiet machine, like the reference numbers.
        "cpp_us_per_step_min": {k: cpp["us_per_step_min"][k] for k in KEYS},
        "ratio_to_reference_min": {k: cpp["us_per_step_min"][k] / REFERENCE_US[k] for k in KEYS},
        "reference_us_per_step": REFERENCE_US,
        "ratio_to_reference": {k: cpp["us_per_step"][k] / REFERENCE_US[k] for k in KEYS},
        "repeats": args.repeats,
        "steps_per_round": args.reps,
        "load_average_1_5_15min": load,
        "python_step_us": step_us,
        "python_batch_samples_per_s": batch,
        "allocations_per_step": {k: cpp["allocations_per_step"][k] for k in KEYS},
        "cpp_extra_us_per_step": {k: v for k, v in cpp["us_per_step"].items() if k not in KEYS},
        "machine": f"{platform.node()} {platform.processor() or platform.machine()} {platform.system()}",
    }
    if base:
        res["baseline"] = {"binary": args.baseline,
                           "cpp_us_per_step": {k: base["us_per_step"][k] for k in KEYS},
                           "cpp_us_per_step_runs": {k: base["us_per_step_runs"][k] for k in KEYS},
                           "cpp_us_per_step_min": {k: base["us_per_step_min"][k] for k in KEYS},
                           "ratio_to_reference": {k: base["us_per_step"][k] / REFERENCE_US[k] for k in KEYS},
                           "paired_ratio_current_over_baseline": {k: base["paired_ratio"][k] for k in KEYS}}
    if ref:
        res["reference_side_by_side"] = {
            "binary": args.reference,
            "label": args.reference_label,
            "cpp_us_per_step": {k: ref["us_per_step"][k] for k in KEYS},
            "cpp_us_per_step_runs": {k: ref["us_per_step_runs"][k] for k in KEYS},
            "cpp_us_per_step_min": {k: ref["us_per_step_min"][k] for k in KEYS},
            "paired_ratio_current_over_reference": {k: ref["paired_ratio"][k] for k in KEYS}}
    print(f"C++: median of {args.repeats} runs; load average (1/5/15 min) before "
          f"{'/'.join(f'{x:.2f}' for x in load['before'])}, after {'/'.join(f'{x:.2f}' for x in load['after'])}")
    print(f"{'observer':<10} {'C++ us/step':>12} {'fastest':>8} {'target':>7} {'ref us':>7} {'x ref':>6} {'fastest x ref':>13} {'Py step us':>11} "
          f"{'batch samples/s':>16} {'allocs/step':>12}" + (f" {'baseline us':>12} {'fastest':>8} {'x ref':>6} {'new/old':>8}" if base else ""))
    for k in KEYS:
        line = (f"{k:<10} {res['cpp_us_per_step'][k]:>12.3f} {res['cpp_us_per_step_min'][k]:>8.3f} {TARGET[k]:>7.1f} "
                f"{REFERENCE_US[k]:>7.2f} {res['ratio_to_reference'][k]:>6.3f} {res['ratio_to_reference_min'][k]:>13.3f} {step_us[k]:>11.2f} {batch[k]:>16,.0f} "
                f"{res['allocations_per_step'][k]:>12g}")
        if base:
            b = res["baseline"]
            line += (f" {b['cpp_us_per_step'][k]:>12.3f} {b['cpp_us_per_step_min'][k]:>8.3f} {b['ratio_to_reference'][k]:>6.3f} "
                     f"{b['paired_ratio_current_over_baseline'][k]:>8.3f}")
        print(line)
    for k, v in res["cpp_extra_us_per_step"].items():
        print(f"{k:<10} {v:>12.3f}")
    if ref:
        r = res["reference_side_by_side"]
        print("reference binary, alternated: " + ", ".join(
            f"{k} {r['cpp_us_per_step'][k]:.3f} us, fastest {r['cpp_us_per_step_min'][k]:.3f} "
            f"(mbcd/ref {r['paired_ratio_current_over_reference'][k]:.3f})"
            for k in KEYS))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(res, indent=2) + "\n")
        tmp.replace(args.json)  # atomic: a reader never sees half a file


if __name__ == "__main__":
    main()
