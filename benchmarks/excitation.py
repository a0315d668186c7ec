"""Benchmark: UR10e excitation N=12, T=30 s under ../shared limits within 60 s; cond(W_b)
against the authors' ptrnSrch_N12T30QR.mat on the same base set and grid (target <= 0.7x).
Prints a table, writes JSON."""
import json, sys
from pathlib import Path

from mbcd.identification.base_parameters import compute_base_parameters
from mbcd.identification.excitation import (ExcitationLimits, FourierTrajectory, criteria, observation_matrix,
                                            optimize_excitation)
from mbcd.robots import ur10e

S = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e"
if not S.is_dir():
    sys.exit(f"skipped: {S} not found")
limit = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
r = ur10e()
base = compute_base_parameters(r)
lim = ExcitationLimits.from_json(S / "excitation_limits.json")
theirs = FourierTrajectory.from_mat(S / "ptrnSrch_N12T30QR.mat")
c_theirs = criteria(observation_matrix(r, base, theirs))["cond"]
res = optimize_excitation(r, lim, 12, 30.0, time_limit=limit, base=base)
row = {"cond": res.cond, "cond_authors": c_theirs, "ratio": res.cond / c_theirs, "seconds": res.seconds,
       "limits_ok": res.limits_ok, "authors_violations": theirs.limit_violations(lim), "starts": res.starts,
       "evaluations": res.evaluations, "target_met": res.limits_ok and res.cond <= 0.7 * c_theirs}
for k, v in row.items():
    print(f"{k:20s} {v}")
Path("benchmarks/excitation.json").write_text(json.dumps(row, indent=1))
