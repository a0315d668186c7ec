"""Payload identification on the virtual UR10e (issue 14): where the inertia error comes from.
Prints tables, writes JSON.

    python benchmarks/payload_sim.py [--trials 4] [--json benchmarks/results/payload_sim.json]

Truth: a 4.0 kg solid box 0.08 x 0.12 x 0.20 m with its centre of mass at (0.03, -0.02, 0.08) m
in the last joint's frame, turned (Rz 0.4 rad, Rx 0.3 rad) so that every product of inertia is
non-zero (a point mass, the simulator's default, has no inertia to compare against). Every run
is 30 s at 500 Hz with the default sensor noise (current 0.02 A, velocity 1e-3 rad/s, 2^20
encoder counts). Per trial (own seeds):

- the arm model: SDP (``mbcd.identification.identify``) on one unloaded 30 s ``excite`` preset
  run (random eq. 4 motion, |qd| <= 0.5 of the limits, |qdd| <= 1.5 rad/s^2), Table 2 gains
  and the truth's Coulomb sign (the gains are not the question here);
- two loaded motions: the ``excite`` preset (another random draw) and the payload-only
  excitation (``optimize_payload_excitation``, i.e. ``mbcd excite --payload-only``: cond of the
  10 payload columns, N = 4, T = 10 s, played 3 periods, joints 1-3 within 10 % of the limits
  below, 8 s budget);
- a tare: an unloaded run of the same motion with other noise (``identify_payload(...,
  reference=...)``).

Fits: ``identify_payload`` (its defaults: joint weights, and since issue 14's second stop the rows
of a joint slower than ``min_speed`` = 0.1 rad/s left out, the samples around its velocity
reversals) with (a) the truth's unloaded model as the arm model (the payload
fit sees noise only), (b) the SDP arm model (with its load-dependent friction, the default),
(c) the SDP arm model and the tare; on the first
trial also without sensor noise (what is left is not noise). Per inertia component: estimate,
truth, error, std (HAC), and whether the fit calls it determined (std <= 10 % of its value).
Last, the processing bias: a noise-free run fitted on the simulator's true states and on the
processed ones.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, machine, print_table, write_json  # noqa: E402

from mbcd import sim  # noqa: E402
from mbcd.identification import IdentifiedModel, compute_base_parameters, identify, identify_payload  # noqa: E402
from mbcd.identification.excitation import ExcitationLimits  # noqa: E402
from mbcd.identification.excitation.payload import optimize_payload_excitation  # noqa: E402
from mbcd.identification.payload import REPORTED_NAMES  # noqa: E402
from mbcd.robots import ur10e  # noqa: E402

MASS, COM = 4.0, (0.03, -0.02, 0.08)
DURATION, RATE = 30.0, 500.0
#: excitation limits of the payload-only motion on the virtual UR10e (within the UR10e's joint
#: velocity limits; wrist accelerations 4 rad/s^2)
QD_MAX, QDD_MAX = np.r_[1.0, 1, 1, 2, 2, 2], np.r_[2.0, 2, 2, 4, 4, 4]
#: per trial: (arm run, loaded preset, preset tare, loaded payload-only, payload-only tare, excitation search)
SEEDS = [(101 + 10 * k, 102 + 10 * k, 103 + 10 * k, 104 + 10 * k, 105 + 10 * k, k) for k in range(8)]


def box_inertia(mass, a, b, c, rz, rx):
    """Inertia (3, 3) kg*m^2 about the centre of a solid box a x b x c m, turned by Rz(rz) Rx(rx)."""
    I0 = mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    Rx = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
    Rz = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
    R = Rz @ Rx
    I = R @ I0 @ R.T
    return 0.5 * (I + I.T)


INERTIA = box_inertia(MASS, 0.08, 0.12, 0.20, 0.4, 0.3)
SIX = np.array([INERTIA[i, j] for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))])
TRUTH_VECTOR = np.r_[MASS, COM, SIX]


def payload_limits(r):
    return ExcitationLimits(q_min=-np.pi * np.ones(6), q_max=np.pi * np.ones(6), qd_max=QD_MAX, qdd_max=QDD_MAX,
                            q_start=sim.default_start_pose(r))


def truth_arm(r):
    """The simulator's unloaded truth as an IdentifiedModel (drive gains, Coulomb sign)."""
    tr = sim.default_truth(r)
    base = compute_base_parameters(r)
    pi = tr.robot.parameters.vector
    return IdentifiedModel(robot_name=r.name, robot_source=r.source, standard=pi, base=base.to_base(pi),
                           base_set=base, drive_gains=tr.drive_gains, friction_sign_velocity=tr.sign_velocity,
                           method="truth")


def preset_trajectory(r, seed):
    """The ``excite`` preset of ``simulate(seed=seed)`` as a trajectory (to replay it with other noise)."""
    return sim.excitation(r, np.random.default_rng([seed, 1]), q_start=sim.default_start_pose(r), duration=DURATION)


def run(r, traj, seed, payload=None, noise=True):
    return sim.simulate(r, trajectory=traj, duration=DURATION, rate=RATE, seed=seed, payload=payload, noise=noise).log


def record(fit) -> dict:
    d = fit.to_dict()
    est = np.r_[d["mass"], d["com"], d["inertia"]]
    std = np.r_[d["std"]["mass"], d["std"]["com"], d["std"]["inertia"]]
    err = est - TRUTH_VECTOR
    det = set(d["determined"])
    comp = {nm: {"estimate": float(est[k]), "truth": float(TRUTH_VECTOR[k]), "error": float(err[k]),
                 "relative_error": float(err[k] / abs(TRUTH_VECTOR[k])), "std": float(std[k]),
                 "relative_std": float(std[k] / max(abs(est[k]), 1e-300)), "determined": nm in det}
            for k, nm in enumerate(REPORTED_NAMES)}
    inert = [comp[nm] for nm in REPORTED_NAMES[4:]]
    det_err = [abs(c["relative_error"]) for c in inert if c["determined"]]
    return {"components": comp, "mass_relative_error": float(err[0] / MASS),
            "com_error_mm": float(1e3 * np.abs(err[1:4]).max()),
            "inertia_determined": [nm for nm in REPORTED_NAMES[4:] if comp[nm]["determined"]],
            "max_relative_error_determined": max(det_err) if det_err else None,
            "max_relative_error_all": float(max(abs(c["relative_error"]) for c in inert)),
            "status": d["status"], "rank": d["rank"], "lmi_min_eigenvalue": d["lmi_min_eigenvalue"],
            "covariance": d["info"]["covariance"]}


def trial(r, arm_t, lim, seeds, noise_free=False) -> dict:
    s_arm, s_pre, s_pre_ref, s_pl, s_pl_ref, s_ex = seeds
    pl = sim.Payload(MASS, COM, tuple(map(tuple, INERTIA)))
    tr = sim.default_truth(r)
    ts = time.perf_counter()
    unl = sim.simulate(r, preset="excite", duration=DURATION, rate=RATE, seed=s_arm).log
    arm, _ = identify(r, unl, method="sdp", drive_gains=tr.drive_gains, processing={"cutoff": 40.0},
                      friction_sign_velocity=tr.sign_velocity)
    o = 14 * 5
    out = {"seeds": dict(zip(("arm", "preset", "preset_tare", "payload_only", "payload_only_tare", "excitation"),
                             seeds)),
           "fits": {}}
    # the arm model's error in the last link's base parameters (what adds to the payload's)
    B = arm.base_set
    out["arm_link6_standard_error"] = [float(v) for v in (arm.standard - arm_t.standard)[o:o + 11]]
    out["arm_base_error_max"] = float(np.abs(B.to_base(arm.standard) - B.to_base(arm_t.standard)).max())
    ex = optimize_payload_excitation(r, lim, time_limit=8.0, seed=s_ex)
    out["excitation"] = {"cond": ex.cond, "seconds": ex.seconds, "limits_ok": ex.limits_ok}
    motions = {"preset": (preset_trajectory(r, s_pre), s_pre, s_pre_ref),
               "payload-only": (sim.from_excitation(ex.trajectory, DURATION), s_pl, s_pl_ref)}
    for mname, (traj, s_l, s_r) in motions.items():
        for noise in ((True, False) if noise_free else (True,)):
            loaded = run(r, traj, s_l, pl, noise)
            tare = run(r, traj, s_r, None, noise)
            for aname, am, ref in (("truth arm", arm_t, None), ("SDP arm", arm, None), ("SDP arm + tare", arm, tare)):
                _, fit = identify_payload(am, loaded, processing={"cutoff": 40.0}, reference=ref)
                out["fits"][f"{mname} | {aname} | {'noise' if noise else 'no noise'}"] = record(fit)
    out["seconds"] = time.perf_counter() - ts
    return out


def processing_bias(r, arm_t, lim) -> dict:
    """Noise-free payload-only run, the truth's arm model, plain least squares of the 10 payload
    columns: on the simulator's true q, qd, qdd the fit is exact; on the processed signals
    (zero-phase filter, qdd by differences) it is not. Rows of a joint whose filtered |qd| is
    below a threshold (near its velocity reversals, where the truth's Coulomb term
    fc tanh(qd / 0.01) switches within milliseconds) are dropped to see how much of it is there."""
    from mbcd.identification import process
    from mbcd.identification.payload import block_to_physical

    ex = optimize_payload_excitation(r, lim, time_limit=60.0, max_starts=1, seed=0)
    pl = sim.Payload(MASS, COM, tuple(map(tuple, INERTIA)))
    res = sim.simulate(r, trajectory=sim.from_excitation(ex.trajectory, DURATION), duration=DURATION, rate=RATE,
                       seed=1, payload=pl, noise=False)
    rob = arm_t.robot()

    def fit(q, qd, qdd, tau, keep_speed=0.0):
        Y = rob.regressor(q, qd, qdd).reshape(q.shape[0], 6, -1)[:, :, 70:80].reshape(-1, 10)
        y = (tau - rob.inverse_dynamics(q, qd, qdd)).reshape(-1)
        keep = (np.abs(qd) >= keep_speed).reshape(-1)
        phi = np.linalg.lstsq(Y[keep], y[keep], rcond=None)[0]
        m, c, Ic = block_to_physical(phi)
        return {"relative_error": [round(float(v), 3) for v in (Ic[np.triu_indices(3)] - SIX) / np.abs(SIX)],
                "mass_error_kg": float(m - MASS), "rows_kept": float(keep.mean())}

    out = {"true states": fit(res.q, res.qd, res.qdd, res.log.tau)}
    # the same run with the truth's Coulomb friction off (fc = 0 on every joint; arm model alike)
    import dataclasses

    tr = sim.default_truth(r, payload=pl)
    pi = tr.robot.parameters.vector.reshape(6, 14).copy()
    pi[:, 12] = 0.0
    rob_fc0 = tr.robot.with_parameters(pi.reshape(-1))
    rob_fc0.friction_sign_velocity = tr.sign_velocity
    res0 = sim.simulate(r, trajectory=sim.from_excitation(ex.trajectory, DURATION), duration=DURATION, rate=RATE,
                        seed=1, noise=False, truth=dataclasses.replace(tr, robot=rob_fc0))
    pa = pi.copy()
    pa[5, :10] -= pl.block()
    rob_keep, rob = rob, rob_fc0.with_parameters(pa.reshape(-1))
    rob.friction_sign_velocity = tr.sign_velocity
    pr0 = process(res0.log.t, res0.log.q, res0.log.qd, res0.log.tau, cutoff=40.0)
    out["truth without Coulomb friction (fc = 0), processed, cutoff 40 Hz"] = fit(pr0.q, pr0.qd, pr0.qdd, pr0.tau)
    out["qdd_rms_error_40hz_fc0"] = [round(float(v), 4) for v in np.sqrt(np.mean((pr0.qdd - res0.qdd) ** 2, 0))]
    rob = rob_keep
    for cut in (40.0, 20.0, 10.0):
        pr = process(res.log.t, res.log.q, res.log.qd, res.log.tau, cutoff=cut)
        out[f"processed, cutoff {cut:g} Hz"] = fit(pr.q, pr.qd, pr.qdd, pr.tau)
        if cut == 40.0:
            out["processed q, qd; true qdd"] = fit(pr.q, pr.qd, res.qdd, pr.tau)
            out["qdd_rms_error_40hz"] = [round(float(v), 4) for v in np.sqrt(np.mean((pr.qdd - res.qdd) ** 2, 0))]
            for v in (0.02, 0.1):
                out[f"processed, rows with |qd_j| >= {v} rad/s"] = fit(pr.q, pr.qd, pr.qdd, pr.tau, v)
    out["qdd_rms_true"] = [round(float(v), 3) for v in np.sqrt(np.mean(res.qdd ** 2, 0))]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "payload_sim.json"))
    args = ap.parse_args()
    r = ur10e()
    arm_t, lim = truth_arm(r), payload_limits(r)
    t0 = time.perf_counter()
    trials = [trial(r, arm_t, lim, SEEDS[k], noise_free=(k == 0)) for k in range(args.trials)]
    out = {"machine": machine(), "truth": {"mass": MASS, "com": list(COM), "inertia": SIX.tolist(),
                                           "body": "solid box 0.08 x 0.12 x 0.20 m, Rz 0.4 Rx 0.3 rad"},
           "duration_s": DURATION, "rate_hz": RATE, "limits_payload_only": {"qd_max": QD_MAX.tolist(),
                                                                         "qdd_max": QDD_MAX.tolist()},
           "determined_rule": "std <= 10 % of the component's estimate (identify_payload DETERMINED)",
           "trials": trials}
    # per-component table, first trial
    rows = []
    for key, f in trials[0]["fits"].items():
        for nm in REPORTED_NAMES[4:]:
            c = f["components"][nm]
            rows.append([key, nm, f"{c['estimate']:.5f}", f"{c['truth']:.5f}", f"{100 * c['relative_error']:+.0f} %",
                         f"{c['std']:.5f}", f"{100 * c['relative_std']:.0f} %", "yes" if c["determined"] else "no"])
    print_table(f"virtual UR10e payload inertia about the com, trial 0 (seeds {trials[0]['seeds']}); {machine()}",
                ["motion | arm model | noise", "entry", "estimate", "truth", "error", "std", "std/|est|",
                 "determined"], rows)
    # summary over trials
    rows, summary = [], {}
    for key in trials[0]["fits"]:
        fs = [t["fits"][key] for t in trials if key in t["fits"]]
        det_err = [f["max_relative_error_determined"] for f in fs]
        summary[key] = {
            "trials": len(fs), "mass_relative_error_max": max(abs(f["mass_relative_error"]) for f in fs),
            "com_error_mm_max": max(f["com_error_mm"] for f in fs),
            "determined_per_trial": [f["inertia_determined"] for f in fs],
            "max_relative_error_determined": [None if v is None else round(v, 3) for v in det_err],
            "max_relative_error_all": [round(f["max_relative_error_all"], 3) for f in fs],
            "meets_target": all(abs(f["mass_relative_error"]) <= 0.01 and f["com_error_mm"] <= 5.0
                                and (f["max_relative_error_determined"] or 0.0) <= 0.2 for f in fs)}
        s = summary[key]
        rows.append([key, len(fs), f"{100 * s['mass_relative_error_max']:.2f} %", f"{s['com_error_mm_max']:.2f}",
                     " ".join(str(len(d)) for d in s["determined_per_trial"]),
                     str(s["max_relative_error_determined"]), str(s["max_relative_error_all"]), str(s["meets_target"])])
    print_table("over trials (target: mass 1 %, com 5 mm, determined inertia entries 20 %)",
                ["motion | arm model | noise", "trials", "max |mass err|", "max com err mm", "# determined",
                 "max rel err (determined)", "max rel err (all six)", "meets"], rows)
    out["summary"] = summary
    out["arm_error"] = [{"link6_standard_error": t["arm_link6_standard_error"],
                         "base_error_max": t["arm_base_error_max"]} for t in trials]
    pb = processing_bias(r, arm_t, lim)
    out["processing_bias"] = pb
    print_table("noise-free payload-only run, truth arm model, least squares: relative error of the six entries",
                ["signals", "Ixx Ixy Ixz Iyy Iyz Izz", "mass error kg", "rows kept"],
                [[k, str(v["relative_error"]), f"{v['mass_error_kg']:+.4f}", f"{v['rows_kept']:.2f}"]
                 for k, v in pb.items() if isinstance(v, dict)])
    out["total_seconds"] = time.perf_counter() - t0
    write_json(args.json, out)


if __name__ == "__main__":
    main()
