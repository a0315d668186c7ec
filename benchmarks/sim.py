"""Benchmark: 30 s of simulated UR10e at 1 kHz logging with the 500 Hz controller
(MuJoCo 1 ms step, noise on, ptp preset). Target: <= 5 s wall. Prints a table and writes
benchmarks/results/sim.json."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from mbcd.robots import panda, ur10e
from mbcd.sim import VirtualRobot

OUT = Path(__file__).resolve().parent / "results" / "sim.json"


def main() -> None:
    rows = []
    for name, make in (("ur10e", ur10e), ("panda", panda)):
        t0 = time.perf_counter()
        vr = VirtualRobot(make())
        t_build = time.perf_counter() - t0
        traj = vr.preset("ptp", 30.0, np.random.default_rng(0))
        t0 = time.perf_counter()
        res = vr.run(traj, 30.0, rate=1000.0, seed=0)
        t_run = time.perf_counter() - t0
        rows.append({"robot": name, "sim_seconds": 30.0, "rate_hz": 1000.0, "build_s": t_build,
                     "run_s": t_run, "us_per_step": t_run / 30000 * 1e6,
                     "samples": res.log.n_samples, "target_s": 5.0, "ok": t_run <= 5.0})
    print(f"{'robot':8} {'build s':>8} {'run s':>8} {'us/step':>8} {'target s':>8}  ok")
    for r in rows:
        print(f"{r['robot']:8} {r['build_s']:8.2f} {r['run_s']:8.2f} {r['us_per_step']:8.1f} "
              f"{r['target_s']:8.1f}  {r['ok']}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"benchmark": "sim", "results": rows}, indent=2))


if __name__ == "__main__":
    main()
