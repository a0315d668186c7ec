"""Held-out identification against the paper's own parameters on the real UR10e (issue 11,
"Identification", and issue 14's load-dependent friction). Prints a table, writes JSON.

    python benchmarks/identification_paper.py [--json benchmarks/results/identification_paper.json]

Models: the default ``mbcd identify`` (SDP, Table 2 gains, smooth sign, load-dependent friction
mu |tau| s on the joints the gravity rule picks) of ``ur-20_02_10-30sec_12harm.csv`` rows 635-3467,
the same without the load-dependent term (``--no-load-friction``), and the paper's own parameters
(``UR10E_parameters.txt`` through ``mbcd import-params``, exact sign). Validation
(:func:`mbcd.identification.validate`, raw current, gaps split) on every other shared run that
moves: the excitation runs (the 50 s and 40 s ones on the authors' row ranges, the loaded ones
excluded), the jointwise runs (one joint cruising, the others at rest) and the 2019 free runs,
plus the static holds p1-p5. Reported per run: each model's RMS per joint, the mean over joints
relative to the paper's, and the worst joint's excess over the paper's (the issue's targets:
mean <= 0.9x, no joint worse by more than 0.1 N*m). None of these runs is the held-out
point-to-point run the issue names (not in ``../shared``), so they stand in for it.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, machine, print_table, write_json  # noqa: E402

from mbcd.identification import IdentifiedModel, identify, validate  # noqa: E402
from mbcd.io import read_ur31  # noqa: E402
from mbcd.robots import ur10e  # noqa: E402
from mbcd.workflow.import_params import import_parameters  # noqa: E402

DS = REPO.parent / "shared" / "datasets" / "ur10e"
K = [10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232]  # paper Table 2, N*m/A
FIT = ("identification_data/ur-20_02_10-30sec_12harm.csv", "635:3467")
RUNS = [("identification_data/ur-20_02_12-50sec_12harm.csv", "355:5090"),
        ("identification_data/ur-20_02_12-40sec_12harm.csv", "500:4460"),
        *[(f"identification_data/ur-20_02_{d}.csv", None) for d in
          ("05-20sec_12harm", "05-20sec_8harm", "06-20sec_10harm", "06-20sec_5harm", "10-20sec_7harm")],
        ("identification_data/ur-20_02_19_14harm50sec.csv", "90:4930"),
        ("identification_data/ur-20_02_19_15harm50sec.csv", "162:5024"),
        ("identification_data/ur-19_12_23_free.csv", None),
        *[(f"identification_data/ur-19_{d}.csv", None) for d in
          ("09_27-15_11_06", "10_01-13_51_41", "10_01-14_04_13", "10_01-14_04_41")],
        *[(f"jointwise_motion/ur-20_01_22-joint_{j}.csv", None) for j in range(1, 7)],
        *[(f"validation_data/ur-20_01_17-p{j}.csv", None) for j in range(1, 6)]]


def _r(v, d=3):
    return [round(float(x), d) for x in v]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "identification_paper.json"))
    args = ap.parse_args()
    if not DS.is_dir():
        sys.exit(f"skipped: {DS} not found")
    r = ur10e()
    fit_log = read_ur31(DS / FIT[0], rows=FIT[1])
    with tempfile.TemporaryDirectory() as tmp:
        paper = import_parameters(r, DS / "UR10E_parameters.txt", "paper-ur10e", out=Path(tmp) / "paper.json").model
    models = {"default (mu)": identify(r, fit_log, method="sdp", drive_gains=K)[0],
              "no mu": identify(r, fit_log, method="sdp", drive_gains=K, load_friction=False)[0],
              "paper": paper}
    out = {"machine": machine(), "fit": {"run": FIT[0], "rows": FIT[1]},
           "mu": _r(models["default (mu)"].load_friction, 4), "runs": {}}
    rows = []
    ratios = {k: [] for k in models if k != "paper"}
    for f, rr in RUNS:
        path = DS / f
        if not path.is_file():
            continue
        lg = read_ur31(path, rows=rr)
        rms = {k: validate(m, lg, split_gaps=True).rms for k, m in models.items()}
        entry = {"rows": rr, "rms": {k: _r(v) for k, v in rms.items()}}
        for k in ratios:
            ratio = float(rms[k].mean() / rms["paper"].mean())
            excess = float(np.max(rms[k] - rms["paper"]))
            entry[k] = {"mean_ratio": ratio, "worst_excess": excess}
            ratios[k].append(ratio)
            rows.append([Path(f).name, k, str(_r(rms[k], 2)), str(_r(rms["paper"], 2)), f"{ratio:.3f}",
                         f"{excess:+.2f}"])
        out["runs"][f] = entry
    out["summary"] = {k: {"median_ratio": float(np.median(v)), "mean_ratio": float(np.mean(v)),
                          "runs_at_or_below_0.9": int(np.sum(np.asarray(v) <= 0.9)), "runs": len(v)}
                      for k, v in ratios.items()}
    print_table(f"held-out validation RMS vs the paper's parameters (fit: {FIT[0]} rows {FIT[1]}; "
                f"mu {out['mu']}); {machine()}",
                ["run", "model", "RMS j1..j6 N*m", "paper RMS", "mean / paper", "worst joint - paper"], rows)
    print_table("summary", ["model", "median ratio", "mean ratio", "runs <= 0.9x"],
                [[k, f"{v['median_ratio']:.3f}", f"{v['mean_ratio']:.3f}", f"{v['runs_at_or_below_0.9']}/{v['runs']}"]
                 for k, v in out["summary"].items()])
    write_json(args.json, out)


if __name__ == "__main__":
    main()
