"""Observer speed on the UR10e, like the paper's Table 3: us per step from C++ (the
bench_observers binary), from Python step(), and batch samples/s from run().

    python benchmarks/observers.py [--json FILE]

Targets (C++): momentum, fdyn, smo <= 1.0 us; ndob <= 1.5 us; kalman <= 2.5 us;
Python batch >= 500k samples/s for momentum. Allocations per step come from the
C++ binary's counting operator new.
"""
from __future__ import annotations

import argparse
import glob
import json
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

import mbcd.observers as O
from mbcd.robots import ur10e

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("momentum", "fdyn", "smo", "ndob", "kalman")
TARGET = {"momentum": 1.0, "fdyn": 1.0, "smo": 1.0, "ndob": 1.5, "kalman": 2.5}


def cpp_numbers() -> dict:
    bins = sorted(glob.glob(str(ROOT / "build" / "cp*" / "cpp" / "tests" / "bench_observers")))
    if not bins:
        raise SystemExit("bench_observers not built: run `make build` first")
    out = subprocess.run([bins[0]], check=True, capture_output=True, text=True).stdout
    return json.loads(out)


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
    args = ap.parse_args()
    cpp = cpp_numbers()
    step_us, batch = python_numbers()
    res = {
        "cpp_us_per_step": {k: cpp["us_per_step"][k] for k in KEYS},
        "python_step_us": step_us,
        "python_batch_samples_per_s": batch,
        "allocations_per_step": {k: cpp["allocations_per_step"][k] for k in KEYS},
        "cpp_extra_us_per_step": {k: v for k, v in cpp["us_per_step"].items() if k not in KEYS},
        "machine": f"{platform.node()} {platform.processor() or platform.machine()} {platform.system()}",
    }
    print(f"{'observer':<10} {'C++ us/step':>12} {'target':>7} {'Py step us':>11} {'batch samples/s':>16} {'allocs/step':>12}")
    for k in KEYS:
        print(f"{k:<10} {res['cpp_us_per_step'][k]:>12.3f} {TARGET[k]:>7.1f} {step_us[k]:>11.2f} "
              f"{batch[k]:>16,.0f} {res['allocations_per_step'][k]:>12g}")
    for k, v in res["cpp_extra_us_per_step"].items():
        print(f"{k:<10} {v:>12.3f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
