"""Benchmark (issue 4): UR10e exciting trajectory, N = 12 harmonics, T = 30 s, under the
limits of ../shared/datasets/ur10e/excitation_limits.json, within a 60 s wall budget.

Compares cond(W_b) with the authors' saved solution ptrnSrch_N12T30QR.mat, both evaluated
by the same code (``observation_matrix`` + ``criteria``: same base-parameter set, same
0.1 s grid); target: ours meets every limit at 1 kHz and cond <= 0.7 x theirs.
Prints a table and writes benchmarks/results/excitation.json.

Usage: python benchmarks/excitation.py [time_limit_s] [seed]
"""
import json
import sys
import time
from pathlib import Path

from mbcd.identification.base_parameters import compute_base_parameters
from mbcd.identification.excitation import (ExcitationLimits, FourierTrajectory, criteria, observation_matrix,
                                            optimize_excitation)
from mbcd.robots import ur10e

ROOT = Path(__file__).resolve().parents[1]
S = ROOT.parent / "shared" / "datasets" / "ur10e"
if not (S / "ptrnSrch_N12T30QR.mat").is_file():
    sys.exit(f"skipped: {S / 'ptrnSrch_N12T30QR.mat'} not found")
limit = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
r = ur10e()
base = compute_base_parameters(r)
lim = ExcitationLimits.from_json(S / "excitation_limits.json")
theirs = FourierTrajectory.from_mat(S / "ptrnSrch_N12T30QR.mat")
c_theirs = criteria(observation_matrix(r, base, theirs))["cond"]
t0 = time.perf_counter()
res = optimize_excitation(r, lim, 12, 30.0, time_limit=limit, base=base, seed=seed)
wall = time.perf_counter() - t0
ratio = res.cond / c_theirs
row = {"robot": "ur10e", "harmonics": 12, "period": 30.0, "n_base": base.n_base, "criterion_dt": 0.1,
       "time_limit": limit, "seed": seed, "cond": res.cond, "cond_authors": c_theirs, "ratio": ratio,
       "initial_cond": res.initial_cond, "seconds": wall, "limits_ok": res.limits_ok,
       "violations": res.violations, "authors_violations": theirs.limit_violations(lim),
       "starts": res.starts, "evaluations": res.evaluations,
       "target_met": bool(res.limits_ok and ratio <= 0.7 and wall <= 60.0)}
print(f"{'':14s} {'cond(W_b)':>10s} {'ratio':>7s} {'seconds':>8s} {'limits_ok@1kHz':>15s}")
print(f"{'mbcd':14s} {res.cond:10.2f} {ratio:7.3f} {wall:8.1f} {str(res.limits_ok):>15s}")
print(f"{'authors (.mat)':14s} {c_theirs:10.2f} {1.0:7.3f} {'-':>8s} {str(not row['authors_violations']):>15s}")
print(f"target ratio <= 0.7 within 60 s: {'MET' if row['target_met'] else 'NOT met'} "
      f"(starts {res.starts}, gradient evaluations {res.evaluations}, initial cond {res.initial_cond:.0f})")
out = ROOT / "benchmarks" / "results" / "excitation.json"
out.parent.mkdir(parents=True, exist_ok=True)
out.write_text(json.dumps(row, indent=1))
