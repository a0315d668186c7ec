"""Dynamics benchmark: per-call cost of M, C^T qd, g, regressor... on the UR10e, from C++
and from Python, and batch throughput.

    python benchmarks/dynamics.py [--json benchmarks/results/dynamics.json]

Target (issue 2): in C++ each of M, C^T qd, g and the regressor <= 1.5 us per sample.
"""
from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, print_table, run_cpp_json, write_json  # noqa: E402

from mbcd.robots import ur10e  # noqa: E402

TARGET_US = {"M": 1.5, "coriolis_transpose_qd": 1.5, "g": 1.5, "regressor": 1.5}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", help="write results to this JSON file")
    ap.add_argument("--samples", type=int, default=20000, help="batch size for throughput")
    args = ap.parse_args()

    cpp = run_cpp_json("bench_dynamics")
    r = ur10e()
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.uniform(-2, 2, (3, 6))
    calls = {
        "M": lambda: r.mass_matrix(q),
        "coriolis_transpose_qd": lambda: r.coriolis_transpose_qd(q, qd),
        "g": lambda: r.gravity(q),
        "momentum": lambda: r.momentum(q, qd),
        "inverse_dynamics": lambda: r.inverse_dynamics(q, qd, qdd),
        "regressor": lambda: r.regressor(q, qd, qdd),
    }
    py_us = {k: min(timeit.repeat(f, number=20000, repeat=3)) / 20000 * 1e6 for k, f in calls.items()}
    N = args.samples
    Q, QD, QDD = rng.uniform(-2, 2, (3, N, 6))
    batch = {
        "M": lambda: r.mass_matrix(Q),
        "coriolis_transpose_qd": lambda: r.coriolis_transpose_qd(Q, QD),
        "g": lambda: r.gravity(Q),
        "momentum": lambda: r.momentum(Q, QD),
        "inverse_dynamics": lambda: r.inverse_dynamics(Q, QD, QDD),
        "regressor": lambda: r.regressor(Q, QD, QDD),
    }
    batch_sps = {k: N / min(timeit.repeat(f, number=1, repeat=3)) for k, f in batch.items()}

    rows = []
    for k in calls:
        target = TARGET_US.get(k)
        ok = "" if target is None else ("yes" if cpp[k] <= target else "NO")
        rows.append([k, cpp[k], py_us[k], f"{batch_sps[k]:,.0f}", "-" if target is None else target, ok])
    rows.append(["coriolis_transpose_qd (eq. 37)", cpp["coriolis_transpose_qd_eq37"], "-", "-", "-", ""])
    rows.append(["p, C^T qd, g fused (momentum_terms)", cpp["momentum_terms"], "-", "-", "-", ""])
    print_table(f"UR10e dynamics, per sample ({machine()})",
                ["term", "C++ us/call", "Python us/call", "batch samples/s", "target us", "met"], rows)
    write_json(args.json, {
        "cpp_us_per_call": {k: cpp[k] for k in list(calls) + ["coriolis_transpose_qd_eq37", "momentum_terms", "friction"]},
        "python_us_per_call": py_us,
        "python_batch_samples_per_s": batch_sps,
        "targets_us": TARGET_US,
        "machine": machine(),
    })


if __name__ == "__main__":
    main()
