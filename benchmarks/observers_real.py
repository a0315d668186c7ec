"""Residual of every disturbance observer on the real UR10e (issue #5; paper sections 2.2,
3.1, Table 2 and eq. 38), for the README.

    python benchmarks/observers_real.py [--json benchmarks/results/observers_real.json]

1. Identify the UR10e by SDP (eqs. 7-8) on ur-20_02_10-30sec_12harm.csv rows 635-3510
   with the drive gains of Table 2 (tau = K i), as benchmarks/identification.py does.
2. Run every observer with that model on the static holds validation_data/
   ur-20_01_17-p1..p5.csv (collision free, ~100 Hz: the residual is the model error) and,
   for comparison, on a moving run not used for the fit (ur-20_02_12-50sec_12harm.csv
   rows 355-5074: the authors' validation range up to the program's stop at row 5079).
   tau = K i from the logged current.
3. Report max |tau_d| and RMS per joint (N*m), after the observers' settling (5 time
   constants from the first sample: the observers start at 0, section 3.1), beside the
   controller's own estimate of eq. 38, diag(K)(i_target - i).

Prints markdown tables (pooled over p1..p5: max of the max, RMS over all samples; then
the moving run) and writes the per-file numbers as JSON with --json.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, write_json  # noqa: E402

import mbcd.observers as O  # noqa: E402
from mbcd.identification import identify  # noqa: E402
from mbcd.io import read_ur31  # noqa: E402
from mbcd.robots import ur10e  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e"
K = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])  # Table 2, N*m/A
TAU = 0.1          # s: every observer's time constant at ~100 Hz (L dt = 0.1)
DT = 0.01          # s, nominal sampling time of the UR logs
P_FILES = [f"ur-20_01_17-p{k}.csv" for k in range(1, 6)]
# the authors' validation range 355:5090 ends after the program's stop at row 5079 (the
# dataset README: a controller-side transient, not a collision): stop 5 rows before it
MOVING = ("ur-20_02_12-50sec_12harm.csv", "355:5074")

#: observer -> (make_observer kind, tuning, what the table says)
TUNINGS = {
    "momentum": ("momentum", dict(gain=1 / TAU), "gain L = 10 1/s"),
    "fdyn": ("fdyn", dict(cutoff=1 / TAU), "cut-off 10 rad/s (prewarped)"),
    "ndob": ("ndob", dict(beta=1 / TAU), "beta = 10 1/s (eq. 21)"),
    "smo": ("smo", dict(s=400.0, time_constant=TAU, dt=DT), "S1 = 400, T1 = 1.5 sqrt(S1), linear part tau = 0.1 s"),
    "kalman": ("kalman", dict(time_constant=TAU, dt=DT), "tau = 0.1 s, R_qd = var(qd) on p1 (floor 1e-10 (rad/s)^2: the hold reads qd = 0 on most joints), q_p floor of kalman_tuning"),
    "direct": ("direct", dict(cutoff=1 / TAU), "eq. 13, qdd through a 10 rad/s low-pass"),
}


def identified_model():
    log = read_ur31(DATA / "identification_data" / "ur-20_02_10-30sec_12harm.csv", rows="635:3510", drive_gains=K)
    model, _ = identify(ur10e(), log, method="sdp", drive_gains=K)
    return model


def residuals(robot, log, r_qd) -> dict:
    """{name: (N, 6) tau_d in N*m} of every observer in TUNINGS and eq. 38 on one log."""
    out = {}
    for name, (kind, tuning, _) in TUNINGS.items():
        tuning = dict(tuning)
        if kind == "kalman":
            tuning.update(r_qd=r_qd, q_ref=log.q[0])
        out[name] = O.make_observer(kind, robot, **tuning).run(log)
    out["eq38"] = O.current_estimate(log.i_target, log.current, K)
    return out


def settled(name: str, log) -> np.ndarray:
    """Samples after the observers' start-up (5 time constants); eq. 38 has none."""
    return np.ones(log.n_samples, bool) if name == "eq38" else log.t - log.t[0] >= 5 * TAU


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the numbers to this JSON file")
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"skipped: {DATA} not found")
    t0 = time.perf_counter()
    model = identified_model()
    t_id = time.perf_counter() - t0
    robot = model.robot()
    logs = {f: read_ur31(DATA / "validation_data" / f, drive_gains=K) for f in P_FILES}
    # R_qd from a constant-velocity motion (section 3.3.2): the p1 hold, velocity 0; its qd is
    # exactly 0 on most joints, so the variance is floored at 1e-10 (rad/s)^2 (stated in the table)
    r_qd = np.maximum(O.velocity_noise_variance(logs[P_FILES[0]].qd), 1e-10)
    per_file, pooled = {}, {}
    t1 = time.perf_counter()
    for f, log in logs.items():
        res = residuals(robot, log, r_qd)
        per_file[f] = {}
        for name, est in res.items():
            e = est[settled(name, log)]
            s = O.residual_summary(e)
            per_file[f][name] = {"max": s["max"].round(4).tolist(), "rms": s["rms"].round(4).tolist(),
                                 "samples": int(e.shape[0])}
            pooled.setdefault(name, []).append(e)
    mv = read_ur31(DATA / "identification_data" / MOVING[0], rows=MOVING[1], drive_gains=K)
    moving = {}
    for name, est in residuals(robot, mv, r_qd).items():
        s = O.residual_summary(est[settled(name, mv)])
        moving[name] = {"max": s["max"].round(4).tolist(), "rms": s["rms"].round(4).tolist()}
    t_obs = time.perf_counter() - t1
    pooled = {k: O.residual_summary(np.vstack(v)) for k, v in pooled.items()}

    label = {**{k: v[2] for k, v in TUNINGS.items()}, "eq38": "controller, diag(K)(i_target - i)"}

    def table(title, rows):
        print(f"\n{title}\n")
        print("| estimate | tuning | max abs per joint 1..6 (N·m) | RMS per joint 1..6 (N·m) |")
        print("|---|---|---|---|")
        for name, s in rows.items():
            mx = " ".join(f"{x:.2f}" for x in s["max"])
            rms = " ".join(f"{x:.2f}" for x in s["rms"])
            print(f"| {name} | {label[name]} | {mx} | {rms} |")

    table("Collision-free static holds p1..p5 (pooled; observers after 5 time constants = 0.5 s):", pooled)
    table(f"Moving run not used for the fit ({MOVING[0]} rows {MOVING[1]}):", moving)
    print(f"\nidentification (SDP) {t_id:.1f} s, observers on 6 runs {t_obs:.1f} s "
          "(machine shared and loaded: timings inflated)")
    write_json(args.json, {
        "machine": machine(),
        "model": {"data": "identification_data/ur-20_02_10-30sec_12harm.csv", "rows": "635:3510",
                  "method": "sdp", "drive_gains": K.tolist(), "friction_sign_velocity": model.friction_sign_velocity},
        "tunings": {k: {"kind": v[0], **{a: b for a, b in v[1].items()}, "note": v[2]} for k, v in TUNINGS.items()},
        "r_qd": r_qd.tolist(), "settling_s": 5 * TAU,
        "static_pooled": {k: {"max": v["max"].round(4).tolist(), "rms": v["rms"].round(4).tolist()}
                          for k, v in pooled.items()},
        "static_per_file": per_file,
        "moving": {"file": MOVING[0], "rows": MOVING[1], **moving},
        "seconds": {"identification": t_id, "observers": t_obs},
    })


if __name__ == "__main__":
    main()
