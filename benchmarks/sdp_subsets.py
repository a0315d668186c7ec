"""Issue 13 item 2: the physically consistent SDP on every subset of the real UR10e's ten
unloaded harmonic runs (2^10 - 1 = 1023 stacked fits).

    python benchmarks/sdp_subsets.py [--json benchmarks/results/sdp_subsets.json]

The runs, their rows (start of motion to the sample before the program-end stop) and the
held-out run are those of tests/test_reliability_fit.py. Per subset: the SDP's solver status
(and whether it needed its retry), the smallest LMI eigenvalue of eq. 8, and the held-out
validation RMS of the SDP model over the OLS one (raw K*i, Table 2 gains). Prints the counts
and the worst cases; writes JSON.
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, machine, print_table, write_json  # noqa: E402

sys.path.insert(0, str(REPO / "tests"))
from test_reliability_fit import DATA, build_observations  # noqa: E402  (the runs, defined once)

from mbcd.errors import FitError  # noqa: E402
from mbcd.identification.estimation import ols, sdp  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "sdp_subsets.json"))
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"skipped: {DATA} not found")
    obs = build_observations()
    robot, base, runs = obs["robot"], obs["base"], obs["runs"]
    Wv, Tv = obs["held_out"]
    n, k = robot.n_joints, len(runs)
    t0 = time.perf_counter()
    rows_out, status, retries, min_eig, ratio = [], {}, 0, np.inf, 0.0
    for m in range(1, k + 1):
        for sub in itertools.combinations(range(k), m):
            Wb = np.vstack([runs[i][0] for i in sub])
            T = np.concatenate([runs[i][1] for i in sub])
            try:
                f = sdp(Wb, T, n, base, robot.parameters, covariance="white")
                st = f.status
            except FitError as exc:
                st, f = f"error: {exc}", None
            status[st] = status.get(st, 0) + 1
            if f is None:
                rows_out.append({"subset": list(sub), "status": st})
                continue
            retries += int("solver_retry" in f.info)
            g = ols(Wb, T, n, covariance="white")
            rms = [np.sqrt(np.mean((Tv - Wv @ x.pi_b).reshape(-1, n) ** 2, axis=0)) for x in (f, g)]
            r = float(np.max(rms[0] / rms[1]))
            e = float(f.info["lmi_min_eigenvalues"].min())
            min_eig, ratio = min(min_eig, e), max(ratio, r)
            rows_out.append({"subset": list(sub), "status": st, "retry": "solver_retry" in f.info,
                             "lmi_min_eigenvalue": e, "rms_sdp_over_ols_max": r})
    sec = time.perf_counter() - t0
    print_table(f"SDP on every subset of the ten unloaded harmonic runs ({machine()})",
                ["subsets", "status counts", "retries", "min LMI eigenvalue", "max held-out RMS_sdp/RMS_ols", "s"],
                [[len(rows_out), str(status), retries, f"{min_eig:.2e}", f"{ratio:.3f}", f"{sec:.0f}"]])
    write_json(args.json, {"machine": machine(), "seconds": sec, "status_counts": status, "retries": retries,
                           "min_lmi_eigenvalue": min_eig, "max_rms_ratio": ratio, "subsets": rows_out})


if __name__ == "__main__":
    main()
