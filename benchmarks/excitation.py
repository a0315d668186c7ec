"""Benchmark (issue 4): UR10e exciting trajectory, N = 12 harmonics, T = 30 s, under the
limits of ../shared/datasets/ur10e/excitation_limits.json, within a 60 s wall budget, for
several seeds (the target must hold for every seed, not for a lucky one).

Compares cond(W_b) with the authors' saved solution ptrnSrch_N12T30QR.mat, both evaluated
by the same code (``observation_matrix`` + ``criteria``: same base-parameter set, same
0.1 s grid); target: ours meets every limit at 1 kHz and cond <= 0.7 x theirs within 60 s.
Each seed runs the whole budget; ``seconds_to_target`` is the wall time (from the call) at
which the optimiser first held a trajectory meeting the target (``ExcitationResult.history``),
``cpu_to_target`` the process CPU time then (a proxy for the wall time on an idle machine).
With ``--stop`` each seed stops at the target instead (faster; its cond is then just below it).
Prints a table and writes benchmarks/results/excitation.json: the per-seed rows under
``per_seed`` and the summary keys over all seeds (worst case: largest cond, ratio and
seconds_to_target; limits_ok and target_met for all seeds), with the load average.

Usage: python benchmarks/excitation.py [time_limit_s] [seeds, e.g. 0,1,2,3,4] [--stop]
"""
import json
import os
import sys
import time
from pathlib import Path

from mbcd.identification.base_parameters import compute_base_parameters
from mbcd.identification.excitation import (ExcitationLimits, FourierTrajectory, criteria, observation_matrix,
                                            optimize_excitation)
from mbcd.io.atomic import write_text
from mbcd.robots import ur10e

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
S = ROOT.parent / "shared" / "datasets" / "ur10e"
if not (S / "ptrnSrch_N12T30QR.mat").is_file():
    sys.exit(f"skipped: {S / 'ptrnSrch_N12T30QR.mat'} not found")
args = [a for a in sys.argv[1:] if not a.startswith("--")]
stop = "--stop" in sys.argv[1:]
limit = float(args[0]) if args else 60.0
seeds = [int(s) for s in args[1].split(",")] if len(args) > 1 else [0, 1, 2, 3, 4]
BUDGET, RATIO = 60.0, 0.7

r = ur10e()
base = compute_base_parameters(r)
lim = ExcitationLimits.from_json(S / "excitation_limits.json")
theirs = FourierTrajectory.from_mat(S / "ptrnSrch_N12T30QR.mat")
c_theirs = criteria(observation_matrix(r, base, theirs))["cond"]
target = RATIO * c_theirs
load_before = os.getloadavg()
rows = []
print(f"{'seed':>4s} {'cond(W_b)':>10s} {'ratio':>7s} {'s-to-target':>11s} {'cpu-to-target':>13s} "
      f"{'limits_ok@1kHz':>15s} {'starts':>6s} {'evals':>6s}")
for seed in seeds:
    t0 = time.perf_counter()
    res = optimize_excitation(r, lim, 12, 30.0, time_limit=limit, base=base, seed=seed,
                              target=target if stop else None)
    wall = time.perf_counter() - t0
    hit = next((h for h in res.history if h["cond"] <= target), None)
    row = {"seed": seed, "cond": res.cond, "ratio": res.cond / c_theirs, "seconds": wall,
           "seconds_to_target": None if hit is None else hit["seconds"],
           "cpu_to_target": None if hit is None else hit["cpu_seconds"],
           "evaluations_to_target": None if hit is None else hit["evaluations"],
           "limits_ok": res.limits_ok, "violations": res.violations, "initial_cond": res.initial_cond,
           "starts": res.starts, "evaluations": res.evaluations,
           "target_met": bool(res.limits_ok and hit is not None and hit["seconds"] <= BUDGET)}
    rows.append(row)
    fmt = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
    print(f"{seed:4d} {res.cond:10.2f} {row['ratio']:7.3f} {fmt(row['seconds_to_target']):>11s} "
          f"{fmt(row['cpu_to_target']):>13s} {str(res.limits_ok):>15s} {res.starts:6d} {res.evaluations:6d}",
          flush=True)
authors_violations = theirs.limit_violations(lim)
print(f"{'.mat':>4s} {c_theirs:10.2f} {1.0:7.3f} {'-':>11s} {'-':>13s} {str(not authors_violations):>15s}"
      "   (authors' solution)")
worst = max(rows, key=lambda d: d["cond"])
tt = [d["seconds_to_target"] for d in rows]
summary = {"robot": "ur10e", "harmonics": 12, "period": 30.0, "n_base": base.n_base, "criterion_dt": 0.1,
           "time_limit": limit, "seeds": seeds, "stop_at_target": stop, "cond": worst["cond"],
           "cond_authors": c_theirs, "ratio": worst["ratio"], "target_cond": target,
           "initial_cond": max(d["initial_cond"] for d in rows),
           "seconds": max(d["seconds"] for d in rows),
           "seconds_to_target": None if None in tt else max(tt),
           "limits_ok": all(d["limits_ok"] for d in rows),
           "violations": sorted({v for d in rows for v in d["violations"]}),
           "authors_violations": authors_violations,
           "starts": max(d["starts"] for d in rows), "evaluations": max(d["evaluations"] for d in rows),
           "target_met": all(d["target_met"] for d in rows),
           "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
           "cpu_count": os.cpu_count(), "machine": machine(), "per_seed": rows}
print(f"target cond <= {RATIO} x {c_theirs:.2f} = {target:.2f} at 1 kHz-feasible within {BUDGET:.0f} s: "
      f"{'MET' if summary['target_met'] else 'NOT met'} for {'all' if summary['target_met'] else 'not all'} "
      f"of seeds {seeds} (worst ratio {summary['ratio']:.3f}, slowest to target "
      f"{fmt(summary['seconds_to_target'])} s; load average {load_before[0]:.1f} -> {os.getloadavg()[0]:.1f} "
      f"on {os.cpu_count()} cores)")
out = ROOT / "benchmarks" / "results" / "excitation.json"
out.parent.mkdir(parents=True, exist_ok=True)
write_text(out, json.dumps(summary, indent=1), True)
