"""Benchmark: whole identification of the real 30 s UR10e log (read, filter, regressor, SDP/OLS)
and validation RMS against the paper's parameters. Prints a table, writes JSON."""
import json, sys, time
from pathlib import Path

import numpy as np

from mbcd.identification import identify, validate
from mbcd.io import read_ur31
from mbcd.robots import ur10e

D = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e" / "identification_data"
K = [10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232]
if not D.is_dir():
    sys.exit(f"skipped: {D} not found")
r = ur10e()
out = {}
for method in ("ols", "sdp"):
    t0 = time.perf_counter()
    log = read_ur31(D / "ur-20_02_10-30sec_12harm.csv", rows="635:3510", drive_gains=K)
    model, fit = identify(r, log, method=method, drive_gains=K)
    sec = time.perf_counter() - t0
    rms = {name: validate(model, read_ur31(D / f, rows=rows)).rms.round(3).tolist()
           for name, f, rows in (("50sec", "ur-20_02_12-50sec_12harm.csv", "355:5090"),
                                 ("40sec", "ur-20_02_12-40sec_12harm.csv", "500:4460"))}
    out[method] = {"seconds": sec, **rms}
    print(f"{method:4s} {sec:6.2f} s  50sec {rms['50sec']}  40sec {rms['40sec']}")
print("paper      50sec [2.80 3.72 1.42 0.51 0.60 0.43]  40sec [2.68 4.47 1.90 0.55 0.62 0.50]")
Path("benchmarks/results/identification.json").write_text(json.dumps(out, indent=1))
