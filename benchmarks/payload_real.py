"""Payload identification on the real UR10e (issue 14). Prints tables, writes JSON.

    python benchmarks/payload_real.py [--json benchmarks/results/payload_real.json]

The 2.805 kg payload runs ``ur-20_02_19_15harm50secLoad.csv`` (rows 260-5136) and
``ur-20_02_19_14harm50secLoad.csv`` (rows 200-5040), the arm model identified by SDP from
``ur-20_02_10-30sec_12harm.csv`` rows 635-3467 (the default: with the load-dependent friction
mu |tau| s that :func:`mbcd.identification.identify` fits on joints 2-3, issue 14), with two
sets of drive gains: the paper's
Table 2 and the project's structured TLS gains from the 14harm pair (eq. 10, K1 fixed at 10,
``ur-20_02_19_14harm50sec.csv`` rows 195-4966 / ``...Load.csv`` rows 308-5071; note these
use the known 2.805 kg, so only the 15harm run is an independent check of them). Reported:

1. per run and gain set: mass, com, inertia (about c), std (HAC), determined, against 2.805 kg,
   joint-weighted (the default) and unweighted;
2. why Table 2's gains give ~13 % low: per-joint implied masses (each joint's payload torque
   scaled to its own data), leave-one-joint-out, the loaded-minus-unloaded difference of the
   14harm pair (the arm model's error cancels), load-dependent friction (per-joint
   mu_j (|tau| - |tau_arm|) s(qd) and friction changes [dfv dfc dfo]);
3. validation (mbcd.identification.validate, raw current): the loaded model's RMS on
   14harm50secLoad rows 200-5040 against the arm model's RMS on 14harm50sec rows 90-4930
   (target: at most 1.15x);
4. non-circular gains: eq. 10 gains also from the 15harm pair (15harm50sec rows 267-5060,
   15harm50secLoad rows 361-5153, the 14harm pair's rule), and each run's mass with the other
   pair's gains;
5. extra friction changes on top of the arm model's own mu (Table 2 gains; the study that led
   to mu in the model): each loaded run's validation RMS against its own
   unloaded twin with the payload alone, with a Coulomb term mu_j |tau_rb,j| s(qd_j) rising with
   the transmitted torque (the change with the load: mu_j (|tau_rb loaded| - |tau_rb arm|) s),
   and with constant friction changes, each fitted on the run itself and on the other run;
6. the payload-only excitation search (time, cond of the 10 payload columns).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, machine, print_table, write_json  # noqa: E402

from mbcd.identification import compute_base_parameters, identify, identify_payload, process, validate  # noqa: E402
from mbcd.identification.drive_gains import estimate_drive_gains  # noqa: E402
from mbcd.identification.payload import PayloadParameters, payload_system  # noqa: E402
from mbcd.identification.validation import measured_torque  # noqa: E402
from mbcd.io import read_ur31  # noqa: E402
from mbcd.robots import ur10e  # noqa: E402

D = REPO.parent / "shared" / "datasets" / "ur10e" / "identification_data"
TABLE2 = [10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232]
KNOWN_KG = 2.805
RUNS = {"15harm50secLoad": ("ur-20_02_19_15harm50secLoad.csv", "260:5136"),
        "14harm50secLoad": ("ur-20_02_19_14harm50secLoad.csv", "200:5040")}
UNLOADED_14 = ("ur-20_02_19_14harm50sec.csv", "90:4930")
#: the unloaded twin of 15harm50secLoad for validation: the rows of 14harm50sec's 90-4930 relative to
#: the motion (45 rows after its first moving row, 48 before its last; 15harm50sec moves in rows 117-5072)
UNLOADED_15 = ("ur-20_02_19_15harm50sec.csv", "162:5024")
#: drive-gain pairs (eq. 10, 2.805 kg): the README's 14harm pair, and the 15harm pair by the same rule
#: (150 rows after the first moving row, about 10 before the last; 15harm50secLoad moves in rows 211-5165)
GAIN_PAIRS = {"14harm": (("ur-20_02_19_14harm50sec.csv", "195:4966"), ("ur-20_02_19_14harm50secLoad.csv", "308:5071")),
              "15harm": (("ur-20_02_19_15harm50sec.csv", "267:5060"), ("ur-20_02_19_15harm50secLoad.csv", "361:5153"))}


def _r(v, d=4):
    return None if v is None else (round(float(v), d) if np.isscalar(v) else [_r(x, d) for x in v])


def _tls_gains(r, base, pair="14harm"):
    """{'ols', 'tls'}: eq. 10 gains (K1 fixed at 10) from one unloaded/loaded pair of GAIN_PAIRS."""
    def run(f, rows):
        lg = read_ur31(D / f, rows=rows)
        pr = process(lg.t, lg.q, lg.qd, lg.current)
        return pr.q, pr.qd, pr.qdd, pr.tau

    u, lo = (run(*x) for x in GAIN_PAIRS[pair])
    return {m: estimate_drive_gains(r, base, u, lo, KNOWN_KG, method=m, fixed={0: 10.0}).gains.tolist()
            for m in ("ols", "tls")}


def _cross_gains(r, base, f30, logs) -> tuple[dict, list]:
    """Masses with gains from each pair on both loaded runs: the run of the gains' own pair is
    circular (its 2.805 kg set the gains' scale), the other run is not."""
    out, rows = {}, []
    for pair in GAIN_PAIRS:
        g = _tls_gains(r, base, pair)
        out[pair] = {"gains": g}
        for m in ("tls", "ols"):
            arm, _ = identify(r, f30, method="sdp", drive_gains=g[m])
            for run, lg in logs.items():
                for w in ("joint", None):
                    mass = float(identify_payload(arm, lg, weights=w)[1].mass)
                    circ = run.startswith(pair)
                    out[pair].setdefault(m, {}).setdefault(run, {})["weighted" if w else "unweighted"] = {
                        "mass": mass, "vs_known": mass / KNOWN_KG - 1, "circular": circ}
                    rows.append([f"{m} {pair} pair", run, "joint" if w else "none", f"{mass:.3f}",
                                 f"{100 * (mass / KNOWN_KG - 1):+.2f} %", "yes (in-sample)" if circ else "no"])
    cross = {}
    for m in ("tls", "ols"):
        for w in ("weighted", "unweighted"):
            a = out["14harm"][m]["15harm50secLoad"][w]["mass"]  # 14harm gains, 15harm run
            b = out["15harm"][m]["14harm50secLoad"][w]["mass"]  # 15harm gains, 14harm run
            cross[f"{m} {w}"] = {"15harm50secLoad_with_14harm_gains": a, "14harm50secLoad_with_15harm_gains": b,
                                 "apart": abs(a - b) / np.mean([a, b])}
            rows.append([f"{m} cross (non-circular)", "both", w, f"{a:.3f} / {b:.3f}",
                         f"{100 * abs(a - b) / np.mean([a, b]):.2f} % apart", "no"])
    out["cross"] = cross
    return out, rows


# ----------------------------------------------------------------------------- load-dependent friction
def _rigid_body(model, pr):
    rob = model.robot()
    return rob.inverse_dynamics(pr.q, pr.qd, pr.qdd) - rob.friction(pr.qd)


def _load_columns(arm, loaded, pr):
    """(N, 6): (|tau_rb loaded| - |tau_rb arm|) s(qd_j), the change with the load of a Coulomb
    term mu_j |tau_rb,j| s(qd_j) (friction in the gears rising with the transmitted torque);
    tau_rb the rigid-body torque of each model (inverse dynamics without friction)."""
    v = arm.friction_sign_velocity
    sign = np.tanh(pr.qd / v) if v > 0 else np.sign(pr.qd)
    return (np.abs(_rigid_body(loaded, pr)) - np.abs(_rigid_body(arm, pr))) * sign


def _fit_load_friction(arm, lg, pr, joints, mu=None, iterations=3):
    """(loaded model, mu (6,)): the payload (least squares, 10 columns) with mu_j on ``joints``
    fitted too, or with ``mu`` given (fixed); the columns depend on the payload, so alternate."""
    S = payload_system(arm, lg)
    loaded, _ = identify_payload(arm, lg)
    n = 6
    for _ in range(iterations):
        Dm = _load_columns(arm, loaded, pr)
        if mu is not None:
            phi, m = np.linalg.lstsq(S.Y, S.y - (Dm * mu).reshape(-1), rcond=None)[0], np.asarray(mu, float)
        else:
            C = np.zeros((S.y.size, len(joints)))
            for c, j in enumerate(joints):
                C[j::n, c] = Dm[:, j]
            x = np.linalg.lstsq(np.hstack([S.Y, C]), S.y, rcond=None)[0]
            phi, m = x[:10], np.zeros(n)
            m[list(joints)] = x[10:]
        loaded = arm.with_payload(PayloadParameters(block=phi))
    return loaded, m


def _fit_friction_change(arm, lg, joints, kinds, fixed=None):
    """(loaded model, dfr (6, 3)): payload (least squares) with constant changes [dfv dfc dfo]
    (``kinds`` of them on ``joints``) fitted, or ``fixed``: what PayloadParameters.friction holds."""
    S = payload_system(arm, lg)
    n = 6
    col = {"fv": S.velocity, "fc": S.sign, "fo": np.ones(S.y.size)}
    idx = [(j, ("fv", "fc", "fo").index(k)) for j in joints for k in kinds]
    C = np.zeros((S.y.size, len(idx)))
    for c, (j, k) in enumerate(idx):
        C[j::n, c] = col[("fv", "fc", "fo")[k]][j::n]
    if fixed is None:
        x = np.linalg.lstsq(np.hstack([S.Y, C]), S.y, rcond=None)[0]
        fr = np.zeros((n, 3))
        for (j, k), v in zip(idx, x[10:]):
            fr[j, k] = v
    else:
        fr = np.asarray(fixed)
        x = np.linalg.lstsq(S.Y, S.y - C @ np.array([fr[j, k] for j, k in idx]), rcond=None)[0]
    return arm.with_payload(PayloadParameters(block=x[:10], friction=fr)), fr


def _rms_split(e, t, split_hz=10.0):
    """(RMS below split_hz, RMS above) per joint of a residual (zero-phase Butterworth, order 4)."""
    from scipy.signal import butter, filtfilt

    b, a = butter(4, 2.0 * float(np.median(np.diff(t))) * split_hz)
    lo = filtfilt(b, a, e, axis=0)
    return np.sqrt(np.mean(lo ** 2, 0)), np.sqrt(np.mean((e - lo) ** 2, 0))


def _load_friction(arm, logs, unloaded) -> tuple[dict, list]:
    """Validation (raw current) of each loaded run against its unloaded twin with: the payload
    alone; + mu_j |tau_rb| (joints 2-3, 2-4, all) fitted on the run itself and on the other run
    (transfer: the payload refitted here with the other run's mu fixed); + constant friction
    changes (dfc on joints 2-3; [dfv dfc dfo] on all) likewise."""
    pr = {k: process(lg.t, lg.q, lg.qd, measured_torque(arm, lg)) for k, lg in logs.items()}
    out, rows = {}, []
    for run, lg in logs.items():
        other = next(k for k in logs if k != run)
        ref_log = unloaded[run]
        pu = process(ref_log.t, ref_log.q, ref_log.qd, measured_torque(arm, ref_log))
        eu = pu.tau_raw - arm.robot().inverse_dynamics(pu.q, pu.qd, pu.qdd)
        ref = np.sqrt(np.mean(eu ** 2, 0))
        p = pr[run]

        def val(loaded, mu=0.0):
            e = p.tau_raw - loaded.robot().inverse_dynamics(p.q, p.qd, p.qdd) - _load_columns(arm, loaded, p) * mu
            return e, np.sqrt(np.mean(e ** 2, 0))

        def entry(label, v, extra):
            ratio = v / ref
            overall = float(np.sqrt(np.mean(v ** 2)) / np.sqrt(np.mean(ref ** 2)))
            rows.append([run, label, str(_r(extra, 3)), str(_r(ratio, 3)), f"{overall:.3f}"])
            return {"rms": _r(v, 3), "ratio": _r(ratio, 3), "overall_ratio": overall, "coefficients": _r(extra, 4)}

        res = {"reference_unloaded": {"run": ref_log.meta.get("source"), "rms": _r(ref, 3)}}
        l0, _ = _fit_load_friction(arm, lg, p, (), mu=np.zeros(6))
        e0, v0 = val(l0)
        res["payload (least squares)"] = entry("payload", v0, [])
        lo_u, hi_u = _rms_split(eu, pu.t)
        lo_l, hi_l = _rms_split(e0, p.t)
        res["below/above 10 Hz"] = {"unloaded": [_r(lo_u, 3), _r(hi_u, 3)], "loaded payload": [_r(lo_l, 3), _r(hi_l, 3)]}
        for lab, js in (("mu|tau| j2-j3", (1, 2)), ("mu|tau| j2-j4", (1, 2, 3)), ("mu|tau| all", tuple(range(6)))):
            l1, mu = _fit_load_friction(arm, lg, p, js)
            res[f"{lab}, own run"] = entry(f"{lab}, fitted here", val(l1, mu)[1], mu)
            _, mu_o = _fit_load_friction(arm, logs[other], pr[other], js)
            l2, _ = _fit_load_friction(arm, lg, p, js, mu=mu_o)
            res[f"{lab}, from {other}"] = entry(f"{lab}, from {other}", val(l2, mu_o)[1], mu_o)
        for lab, js, kinds in (("dfc j2-j3", (1, 2), ("fc",)), ("d[fv fc fo] all", tuple(range(6)), ("fv", "fc", "fo"))):
            l1, fr = _fit_friction_change(arm, lg, js, kinds)
            res[f"{lab}, own run"] = entry(f"{lab}, fitted here", val(l1)[1], fr[list(js)].ravel())
            _, fro = _fit_friction_change(arm, logs[other], js, kinds)
            l2, _ = _fit_friction_change(arm, lg, js, kinds, fixed=fro)
            res[f"{lab}, from {other}"] = entry(f"{lab}, from {other}", val(l2)[1], fro[list(js)].ravel())
        out[run] = res
    return out, rows


def _implied(arm, log, fit):
    """Per joint: the mass that scales the fitted payload torque to that joint's data."""
    S = payload_system(arm, log)
    pred, y = (S.Y @ fit.phi).reshape(-1, 6), S.y.reshape(-1, 6)
    return (pred * y).sum(0) / (pred * pred).sum(0) * fit.mass, np.sqrt((pred ** 2).mean(0))


def _friction_probe(arm, log):
    """LS with extra per-joint columns: mu_j (|tau_meas| - |tau_arm|) s(qd_j) (friction rising with
    the load torque), and [qd, s, 1] (friction changes); mass, coefficients, residual RMS."""
    S = payload_system(arm, log)
    n = 6
    mu, fr = np.zeros((S.y.size, n)), np.zeros((S.y.size, 3 * n))
    d = (np.abs(S.tau_meas) - np.abs(S.tau_arm)) * S.sign
    for j in range(n):
        mu[j::n, j] = d[j::n]
        fr[j::n, 3 * j:3 * j + 3] = np.c_[S.velocity[j::n], S.sign[j::n], np.ones(S.y.size // n)]
    out = {}
    for lab, A in (("payload", S.Y), ("payload + mu|tau|", np.hstack([S.Y, mu])),
                   ("payload + d[fv fc fo]", np.hstack([S.Y, fr]))):
        x = np.linalg.lstsq(A, S.y, rcond=None)[0]
        rr = np.sqrt(((S.y - A @ x).reshape(-1, n) ** 2).mean(0))
        out[lab] = {"mass": float(x[9]), "extra": _r(x[10:], 3), "residual_rms": _r(rr, 3)}
    return out


def _overall(v):
    return float(np.sqrt(np.mean(np.asarray(v) ** 2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "payload_real.json"))
    args = ap.parse_args()
    if not D.is_dir():
        sys.exit(f"skipped: {D} not found")
    r = ur10e()
    base = compute_base_parameters(r)
    t0 = time.perf_counter()
    g = _tls_gains(r, base)
    gains = {"table2": TABLE2, "tls_14harm_pair": g["tls"], "ols_14harm_pair": g["ols"]}
    f30 = read_ur31(D / "ur-20_02_10-30sec_12harm.csv", rows="635:3467")
    logs = {k: read_ur31(D / f, rows=rr) for k, (f, rr) in RUNS.items()}
    unl = read_ur31(D / UNLOADED_14[0], rows=UNLOADED_14[1])
    out = {"machine": machine(), "known_mass_kg": KNOWN_KG, "gains": gains, "runs": {}, "analysis": {},
           "validation": {}}
    rows, rows_j, rows_v = [], [], []
    arms = {}
    for gname, K in gains.items():
        arm, _ = identify(r, f30, method="sdp", drive_gains=K)
        arms[gname] = arm
        out["runs"][gname] = {}
        for run, lg in logs.items():
            res = {}
            for w in ("joint", None):
                ts = time.perf_counter()
                loaded, fit = identify_payload(arm, lg, weights=w)
                d = fit.to_dict()
                sec = time.perf_counter() - ts
                res["weighted" if w else "unweighted"] = {
                    "mass": d["mass"], "vs_known": d["mass"] / KNOWN_KG - 1, "com": d["com"], "inertia": d["inertia"],
                    "std": d["std"], "determined": d["determined"], "rank": d["rank"], "seconds": sec,
                    "residual_rms": d["residual_rms"], "residual_rms_arm": d["residual_rms_arm"]}
                rows.append([gname, run, "joint" if w else "none", d["mass"], f"{100 * (d['mass'] / KNOWN_KG - 1):+.1f} %",
                             f"{d['std']['mass']:.3f}", str(_r(d["com"], 3)), str(_r(d["inertia"], 4)),
                             ",".join(x for x in d["determined"]), f"{sec:.2f}"])
            out["runs"][gname][run] = res
        ms = [out["runs"][gname][k]["weighted"]["mass"] for k in RUNS]
        mu = [out["runs"][gname][k]["unweighted"]["mass"] for k in RUNS]
        out["runs"][gname]["agreement"] = {"weighted": abs(ms[0] - ms[1]) / np.mean(ms),
                                           "unweighted": abs(mu[0] - mu[1]) / np.mean(mu)}
    print_table(f"payload on the real UR10e (known {KNOWN_KG} kg); {machine()}",
                ["gains", "run", "weights", "mass kg", "vs known", "std kg", "com m", "inertia about c", "determined", "s"],
                rows)
    # ---------------------------------------------------------------- why low (Table 2 gains)
    an = {}
    for gname in ("table2", "tls_14harm_pair"):
        arm = arms[gname]
        an[gname] = {}
        for run, lg in logs.items():
            _, fit = identify_payload(arm, lg)
            imp, ptrms = _implied(arm, lg, fit)
            loo = [float(identify_payload(arm, lg, joints=[k for k in range(6) if k != j])[1].mass) for j in range(6)]
            an[gname][run] = {"implied_mass_per_joint": _r(imp, 3), "payload_torque_rms": _r(ptrms, 2),
                              "leave_one_joint_out": _r(loo, 3), "friction": _friction_probe(arm, lg)}
            rows_j.append([gname, run, str(_r(imp, 2)), str(_r(loo, 2)), str(_r(ptrms, 1))])
        Sl, Su = payload_system(arm, logs["14harm50secLoad"]), payload_system(arm, unl)
        x = np.linalg.lstsq(Sl.Y, Sl.y - Su.y, rcond=None)[0]
        an[gname]["difference_14harm"] = {"mass": float(x[9]), "com": _r(x[6:9] / x[9], 4)}
        rows_j.append([gname, "14harm loaded - unloaded", f"mass {x[9]:.3f}", "", ""])
    out["analysis"] = an
    print_table("implied mass per joint (kg; the payload torque of the fit scaled to each joint) and "
                "leave-one-joint-out mass", ["gains", "run", "implied j1..j6", "leave out j1..j6", "payload torque RMS N*m"],
                rows_j)
    fr_rows = []
    for gname in ("table2",):
        for run in RUNS:
            for lab, v in an[gname][run]["friction"].items():
                fr_rows.append([gname, run, lab, v["mass"], str(v["extra"][:6] if "mu" in lab else ""),
                                str(v["residual_rms"])])
    print_table("load-dependent friction (LS, Table 2 gains)", ["gains", "run", "model", "mass kg", "mu j1..j6",
                                                                "residual RMS N*m"], fr_rows)
    # ---------------------------------------------------------------- validation
    for gname in ("table2", "tls_14harm_pair"):
        arm = arms[gname]
        vu = validate(arm, unl).rms
        va = validate(arm, logs["14harm50secLoad"]).rms
        res = {"arm_on_unloaded": _r(vu, 3), "arm_on_loaded": _r(va, 3)}
        for lab, src, kw in (("payload from 14harm", "14harm50secLoad", {}),
                             ("payload + friction changes from 14harm", "14harm50secLoad", {"friction": True}),
                             ("payload from 15harm", "15harm50secLoad", {})):
            lm, _ = identify_payload(arm, logs[src], **kw)
            vl = validate(lm, logs["14harm50secLoad"]).rms
            ratio = vl / vu
            res[lab] = {"rms": _r(vl, 3), "ratio": _r(ratio, 3), "max_ratio": float(ratio.max()),
                        "overall_ratio": _overall(vl) / _overall(vu), "meets_1.15": bool(_overall(vl) / _overall(vu) <= 1.15)}
            rows_v.append([gname, lab, str(_r(vl, 2)), str(_r(ratio, 2)), f"{_overall(vl) / _overall(vu):.3f}"])
        rows_v.append([gname, "arm model, unloaded run (reference)", str(_r(vu, 2)), "1", "1"])
        rows_v.append([gname, "arm model, loaded run (no payload)", str(_r(va, 2)), str(_r(va / vu, 2)),
                       f"{_overall(va) / _overall(vu):.3f}"])
        out["validation"][gname] = res
    print_table("validation on 14harm50secLoad rows 200-5040 (raw current) vs the arm model on 14harm50sec rows "
                "90-4930; target <= 1.15x", ["gains", "model", "RMS j1..j6 N*m", "ratio j1..j6", "overall ratio"], rows_v)
    # ---------------------------------------------------------------- non-circular gains
    cg, rows_g = _cross_gains(r, base, f30, logs)
    out["gains_cross"] = cg
    print_table("masses with eq. 10 gains (structured TLS / OLS, K1 = 10) from each unloaded/loaded pair; the run of "
                "the gains' own pair is circular", ["gains", "run", "weights", "mass kg", "vs 2.805", "circular"], rows_g)
    # ---------------------------------------------------------------- load-dependent friction
    unl15 = read_ur31(D / UNLOADED_15[0], rows=UNLOADED_15[1])
    lf, rows_f = _load_friction(arms["table2"], logs, {"14harm50secLoad": unl, "15harm50secLoad": unl15})
    out["load_friction"] = {"gains": "table2", **lf}
    print_table("load-dependent friction, Table 2 gains: validation (raw current) of each loaded run / its unloaded "
                "twin (14harm50sec rows 90-4930, 15harm50sec rows 162-5024); payload by least squares",
                ["run", "model", "coefficients", "RMS ratio j1..j6", "overall"], rows_f)
    # ---------------------------------------------------------------- payload-only excitation
    import json

    from mbcd.identification.excitation import ExcitationLimits
    from mbcd.identification.excitation.payload import optimize_payload_excitation

    lim = ExcitationLimits.from_json(REPO.parent / "shared" / "datasets" / "ur10e" / "excitation_limits.json")
    ex = optimize_payload_excitation(r, lim, time_limit=8.0)
    out["excitation"] = {"seconds": ex.seconds, "time_limit": 8.0, "cond": ex.cond, "initial_cond": ex.initial_cond,
                         "limits_ok": ex.limits_ok, "harmonics": 4, "period": 10.0, "evaluations": ex.evaluations}
    print_table("payload-only excitation (UR10e excitation_limits.json, N = 4, T = 10 s)",
                ["seconds", "cond (10 payload columns)", "first start", "limits ok"],
                [[ex.seconds, ex.cond, ex.initial_cond, str(ex.limits_ok)]])
    out["total_seconds"] = time.perf_counter() - t0
    json.dumps(out)
    write_json(args.json, out)


if __name__ == "__main__":
    main()
