"""Global collision thresholds on the real UR10e (paper section 3.4; issue #6, "On the real UR10e").

    python benchmarks/detection_real.py [--json benchmarks/results/detection_real.json]

Every log of ``../shared/datasets/ur10e`` is collision-free. The model is the SDP model
identified on ``ur-20_02_10-30sec_12harm.csv`` rows 635-3510 with Table 2's drive gains
(as benchmarks/identification.py). Thresholds are fitted on the static holds
``validation_data/p1..p5`` and the moving runs ``30sec_12harm`` and ``20sec_{5,7,8,10,12}harm``,
and tested on runs left out of the fit: ``40sec_12harm``, ``50sec_12harm``, ``14harm50sec``,
``15harm50sec``. The two ``Load`` runs carry a 2.805 kg payload the model does not know: a
constant external load, so alarms there are reported separately (they are correct
detections of an unmodelled load, not false alarms of the collision-free robot).

Rows used (:func:`segment`): every row of the file where the robot holds or moves (the
holds before the trajectory start are included), minus the first ``SKIP`` s after the
observer starts (its initialisation transient, >= 5 time constants) and minus the program
-end stop and everything after it. The stop is the row with the largest one-sample jump
of the measured velocity (it reproduces the rows the data set's README gives: 3472, 2289,
4437, 5079); the controller's current transient starts up to one sample before it
(``20sec_7harm``: target current jumps at row 2448, velocity at 2449), so rows from one
sample before the snap on are dropped. ``15harm50secLoad`` rows 2-10 are not samples
(time jumps back) and its last line is truncated: rows 11-6106 are read.

Why the paper's 10 % is not enough here, and the fix. With static bounds and a 10 % margin the
momentum observer raises false alarms on held-out runs, each on a joint at rest or barely
moving (|qd_j| <= 0.05 rad/s): joint 4 held after the move to the start pose
(40sec_12harm), joint 4 almost stopped while the arm still moves (14harm50sec), joint 3 at
the start of the move (15harm50sec). A joint at rest holds any friction torque in about
+-fc (stiction) while the model's fc tanh(qd/v_s) puts it at 0, so the estimate of a held
joint sits anywhere in that band, in poses and after motions the fit runs do not all cover.
Two remedies a user can apply without looking at the test runs:

1. Friction-aware bounds (``TimeVaryingThresholds.fit_friction_aware``): the static band of
   the samples where the joint moves (|qd_i| > v0 = 0.05 rad/s, the library's default
   reversal velocity), widened by the 10 % margin, plus the identified model's own Coulomb
   coefficient fc_i times exp(-|qd_i|/v0) at rest. Nothing is fitted to the test runs: fc
   comes from identification.
2. A margin from leave-one-run-out cross-validation on the fit runs (:func:`loo_margin`):
   leave each fit run out, fit on the rest with margin 0, and take the largest excess of the
   left-out run over those bounds in units of the half-range h_i (the unit of the margin
   rule in mbcd.detection.thresholds), rounded up to 0.05, at least 0.10. It answers "how much
   wider than the band seen is the band of a run not seen" from the fit data alone.

Both are compared below with the static and the LP time-varying (Sotoudehnejad-style qd/qdd/
reversal terms) bounds, for the momentum observer (L = 20 and 10 /s: time constants of 5 and
10 samples at 100 Hz), NDOB (beta = 20 /s) and the controller's estimate of eq. 38,
K (i_target - i), fitted on the same rows.

Result (measured before identify fitted load-dependent friction by default; the current numbers
are in benchmarks/results/detection_real.json and the README): friction-aware bounds with the paper's
10 % margin give zero false alarms on the 3.4 min of held-out runs for every observer, with
a mean band on those runs narrower than the static bounds with the cross-validated margin
(momentum L = 20 /s: 24 38 13 4.1 4.1 2.9 N*m against 35 51 18 5.9 8.8 7.9). The
cross-validated margin (0.65 for the static momentum bounds) is conservative: it is set by
the most aggressive fit run (20sec_12harm, joint 2) and by the wrist joints held at rest.

Detection-time friction sign (issue 11; ``--friction model dead_band smooth:0.01 ...``, results in
benchmarks/results/detection_real_friction.json, rerun with the creep rule below): the standstill
scheme (momentum L = 40 /s) with the observers' Coulomb term evaluated with another sign at
detection, the model identified as always (tanh(qd / 0.002)). The model's own sign is best. The
dead band derived from the at-rest velocity noise is ~2-3e-4 rad/s (the UR's qd reads exactly 0 at
settled rest: RMS <= 1.4e-5 rad/s), so it acts like the exact sign on the relaxation after a stop:
rest band of joint 2 6.6 N*m (2.0 with the model's sign), 3 leave-one-run-out false alarms. Wider
signs (smooth v_s 0.005-0.02, dead band 1e-3 and 3e-3) give the model's rest bands (4.06 2.01 0.62
0.44 0.71 1.04 N*m) and no false alarm, but find the real pushes of push_pose_2 later (push 1 96 ms
instead of 84, push 2 20-62 instead of 10, push 3 40 instead of 20). Before the creep rule they
narrowed the rest bands of joints 2-3 (3.8 -> 2.2-2.3, 2.1 -> 0.7-1.0 N*m): the creep rule keeps
the same relaxation samples out of the fit with the model's sign. The exact sign: bands up to
14.9 N*m, 1 false alarm, push 6 150 ms.

Creep rule (issue 11; ``--creep 0 1 1.5 2 3 5``, results in benchmarks/results/detection_real_creep.json):
the standstill scheme (momentum L = 40 /s) with and without "settled means the arm has stopped
creeping" (while settling, any |qd_i| above the creep velocity, creep_factor x the settled arm's
velocity-noise ceiling of the fit runs, restarts the settle timer). Without it, one
leave-one-run-out false alarm: 19_09_27-15_11_06 at 0.253 s, its baseline captured at 0.225 s
while joint 2 still creeps (up to 1.4e-3 rad/s, under rest_velocity). With the default factor 1.5
(creep velocity 3.0 0.4 4.5 4.5 3.0 4.5 e-4 rad/s): none; that run's baseline waits until 0.69 s
(19_10_01-13_51_41: 0.37 s; the 25 other runs unchanged at 0.23 s). The fit's settled samples no
longer take in the creep after stops, so the rest bands of joints 2-4 narrow (3.80 2.11 0.53 ->
2.00 0.62 0.44 N*m): push_pose_2 84/280/-/44/50/34 -> 84/10/20/44/20/34 ms, events before the
onset 0/1/1/0/0/0 -> 0/1/0/0/0/0 (push 2's restart 1 s before its onset: joint 3 still relaxes
from push 1 at 2-3e-4 rad/s, within its creep velocity); smallest 0.3 s-rise pulse found within
100 ms at rest, joints 2-3: -/20 -> 20/5 N*m. Factors 1-5 all give no false alarm; 3 and 5 find
push 2 (and 5 push 3) late again.

Settle gate (issue 11; ``--settle-gate 0 0.25 0.5 0.75 1``, results in
benchmarks/results/detection_real_gate.json, L = 80 /s in detection_real_gate_L80.json): "settled
means the estimate has stopped changing" (while settling, any |tau_d_i - b_i| above settle_gate x
rest_bound_i restarts the settle timer; b follows tau_d through the 0.05 s low-pass). The fit runs
twice (without the gate, then with the gate scaled by the first band; a third pass changes nothing
at L = 40, at L = 80 it widens joint 1 4.32 -> 4.53). 0.5 (half the band, as the drift
gate's argument) is the value measured here. Alone (no noise floor) it did not generalise to the
virtual robots (a held-out false alarm on the UR10e, gentle-push delay on the Panda); with the noise
floor below it is the library default (mbcd.detection.standstill.DEFAULT_SETTLE_GATE; this sweep
was measured without the floor, before it existed). L = 40: LORO false alarms 0 -> 0; push_pose_2 84/10/20/44/20/34 -> 74/10/20/44/20/22
ms, events before the onset 0/1/0/0/0/0 -> none (push 2's restart during joint 3's relaxation);
rest bands 4.06 2.00 0.62 -> 3.74 2.00 0.57 N*m (the unload run's baseline waits 0.23 -> 0.38 s);
rest time of the fit 78.6 -> 76.5 s; smallest pulses unchanged. 0.25: push 2 334 ms (the narrower
joint-2 band 1.76 ... found late); 0.75 as 0.5; 1.0 keeps the early event. L = 80: the early event
goes too (push 2 366 -> 10 ms), but push 1 74 -> 84 and push 4 32 -> 44 ms, joint 1 4.20 -> 4.32 N*m.
With the gate on (measured while it was first the default; detection_real_creep.json and
detection_real_friction.json are without it, detection_real.json has the gate with its noise floor,
the default now): the creep rule no longer matters on
these runs (creep off: 0 false alarms instead of 1, push 1 84 ms, bands 4.02 1.93 0.67 N*m; factors
1-5 all as 1.5), and every wider friction sign finds push 1 at 84 instead of 96 ms and push 6 at 22
instead of 34; the exact sign gets 2 false alarms instead of 1. L = 20 with the gate: push_pose_2 96/290/20/54/30/34 -> 74/10/20/54/30/34 ms, the early
event gone, LORO still 1 false alarm (06-20sec_10harm at 20.36 s, in motion), joint-1 band 3.66 ->
3.25 N*m, smallest 0.05 s-rise pulse on joint 1 at rest 10 -> 5 N*m. The tail-fitted variant
(standstill R=1/h, not the default) loses at L = 40: push 1 84 -> 106 ms, push 3 found only before
its onset (1 early event; LORO 9 -> 8).

Settle gate noise floor (issue 11; ``--gate-floor 0 4 6 8 10 12 --with-gate 0.5``, results in
benchmarks/results/detection_real_gate_floor.json): the gate's threshold per joint is
max(0.5 x rest_bound_i, k x sigma_i), sigma_i the at-rest noise of the gated quantity (tau_d minus
its 0.05 s low-pass, 1.4826 x MAD over the settled rest samples of the first, gate-free pass of the
fit): on these runs 0.17 0.13 0.06 0.036 0.037 0.041 N*m (L = 40). k = 4, 6, 8: as without a floor
(push_pose_2 74/10/20/44/20/22 ms, nothing before any onset, LORO 0; the floor is below half the
band on joints 1-2, above it on the wrists: rest bands 3.74 2.00 0.57 -> 3.83 2.00 0.61 (k = 6),
3.89 2.00 0.65 (k = 8)). k = 10: push 1 84 ms; k = 12: push 2's early event is back (push 2 290 ms).
The library default is k = 6 (mbcd.detection.standstill.DEFAULT_SETTLE_GATE_FLOOR), the middle of
the range that changes nothing here; measured on this one push log only.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, write_json  # noqa: E402

from mbcd.detection import (Run, StaticThresholds, TimeVaryingThresholds, causal_acceleration,  # noqa: E402
                            detectable_force)
from mbcd.identification import identify  # noqa: E402
from mbcd.io import read_ur31  # noqa: E402
from mbcd.observers import current_estimate, make_observer  # noqa: E402
from mbcd.robots import ur10e  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e"
#: Table 2 drive gains, N*m/A
K = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
ID_FILE, ID_ROWS = "identification_data/ur-20_02_10-30sec_12harm.csv", "635:3510"
SKIP = 0.5  # s dropped after the observer starts: >= 5 time constants of every observer below

_V, _I = "validation_data/ur-20_01_17-", "identification_data/ur-20_02_"
FIT = {**{f"p{k}": (f"{_V}p{k}.csv", None) for k in range(1, 6)},
       "30sec_12harm": (f"{_I}10-30sec_12harm.csv", None),
       "20sec_12harm": (f"{_I}05-20sec_12harm.csv", None),
       "20sec_8harm": (f"{_I}05-20sec_8harm.csv", None),
       "20sec_10harm": (f"{_I}06-20sec_10harm.csv", None),
       "20sec_5harm": (f"{_I}06-20sec_5harm.csv", None),
       "20sec_7harm": (f"{_I}10-20sec_7harm.csv", None)}
TEST = {"40sec_12harm": (f"{_I}12-40sec_12harm.csv", None),
        "50sec_12harm": (f"{_I}12-50sec_12harm.csv", None),
        "14harm50sec": (f"{_I}19_14harm50sec.csv", None),
        "15harm50sec": (f"{_I}19_15harm50sec.csv", None)}
LOAD = {"14harm50secLoad": (f"{_I}19_14harm50secLoad.csv", None),
        "15harm50secLoad": (f"{_I}19_15harm50secLoad.csv", "11:6106")}

#: observers compared: label -> (kind, tuning); "eq38" is the controller's own estimate
OBSERVERS = {"momentum L=20/s": ("momentum", {"gain": 20.0}),
             "momentum L=10/s": ("momentum", {"gain": 10.0}),
             "NDOB beta=20/s": ("ndob", {"beta": 20.0}),
             "eq. 38 K(i_target - i)": ("eq38", {})}


#: contact points for "the smallest force per link the global thresholds detect": the distal
#: end of each link = the origin of the next link's frame (tool0 for the last link)
CONTACTS = {"upper arm (elbow)": "forearm_link", "forearm (wrist 1)": "wrist_1_link",
            "wrist 1 (wrist 2)": "wrist_2_link", "wrist 2 (wrist 3)": "wrist_3_link", "wrist 3 (flange)": "tool0"}
FORCE_EVERY = 0.5  # s between the held-out poses at which the detectable force is evaluated


@dataclass
class Segment:
    name: str
    log: object
    k0: int          # first sample used (0-based in the log)
    k1: int          # one past the last sample used
    stop_row: int | None

    @property
    def rows(self) -> tuple[int, int]:
        r0 = self.log.meta["rows"][0]
        return r0 + self.k0, r0 + self.k1 - 1


def program_stop(log) -> int:
    """0-based sample of the program-end stop: the largest one-sample jump of measured qd."""
    dq = np.linalg.norm(np.diff(log.qd, axis=0), axis=1)
    return int(np.argmax(dq)) + 1


def segment(name: str, log, hold: bool) -> Segment:
    """Rows where the robot holds or moves: drop SKIP s after the start and the stop onwards."""
    k0 = int(np.searchsorted(log.t, log.t[0] + SKIP))
    if hold:
        return Segment(name, log, k0, log.t.size, None)
    ks = program_stop(log)
    return Segment(name, log, k0, ks - 1, log.meta["rows"][0] + ks)


def load_runs(data: Path = DATA) -> dict:
    """name -> Segment for the fit, test and load runs."""
    out = {}
    for name, (f, rows) in {**FIT, **TEST, **LOAD}.items():
        log = read_ur31(data / f, rows=rows, drive_gains=K)
        out[name] = segment(name, log, hold=name.startswith("p"))
    return out


def identified_model(data: Path = DATA, load_friction: bool = True):
    """The default SDP model of ID_FILE (``load_friction=False``: eq. 1's friction only, the
    model the paper's section 3.4 schemes were measured with before issue 14's second stop)."""
    log = read_ur31(data / ID_FILE, rows=ID_ROWS, drive_gains=K)
    # with the Stribeck term, as `mbcd identify` (on this run it keeps none: no joint shows a
    # positive excess)
    model, _ = identify(ur10e(), log, method="sdp", drive_gains=K, load_friction=load_friction, stribeck=True)
    return model


def estimates(model, segs: dict, kind: str, tuning: dict) -> dict:
    """name -> Run(tau_d, t, qd, qdd) over the segment (the observer runs over the whole log)."""
    obs = None if kind == "eq38" else make_observer(kind, model.robot(), **tuning)
    out = {}
    for name, s in segs.items():
        L = s.log
        td = current_estimate(L.i_target, L.current, K) if obs is None else obs.run(L)
        qdd = causal_acceleration(L.t, L.qd)
        sl = slice(s.k0, s.k1)
        out[name] = Run(td[sl], L.t[sl], L.qd[sl], qdd[sl], source=name, first_row=s.rows[0])
    return out


SCHEMES = ("static", "time-varying", "friction-aware")


def fit(scheme: str, runs, margin: float, coulomb):
    """Thresholds of ``scheme`` on ``runs``: StaticThresholds.fit, TimeVaryingThresholds.fit (LP),
    or TimeVaryingThresholds.fit_friction_aware with the model's Coulomb coefficients (N*m)."""
    if scheme == "static":
        return StaticThresholds.fit(runs, margin=margin)
    if scheme == "time-varying":
        return TimeVaryingThresholds.fit(runs, margin=margin)
    return TimeVaryingThresholds.fit_friction_aware(runs, coulomb, margin=margin)


def bounds(thr, run: Run):
    """(lower, upper) N*m over the run, (N, n) or (n,)."""
    if isinstance(thr, TimeVaryingThresholds):
        return thr.bounds(run.qd, run.qdd)
    return thr.lower, thr.upper


def _excess(thr, run: Run) -> float:
    """Largest excess of run beyond thr in units of the fit's half-range h_i (the unit of the
    margin), <= 0 when the run stays inside."""
    fi = thr.fit_info
    lo, hi = np.asarray(fi.get("moving_min", fi["observed_min"])), np.asarray(fi.get("moving_max", fi["observed_max"]))
    h = 0.5 * (hi - lo)
    lower, upper = bounds(thr, run)
    return float(np.max(np.maximum((run.tau_d - upper) / h, (lower - run.tau_d) / h)))


def loo_margin(scheme: str, runs: list[Run], coulomb=None) -> tuple[float, dict]:
    """Leave-one-run-out margin: the largest relative excess of a left-out fit run over the
    bounds (margin 0) fitted on the others, rounded up to 0.05, at least 0.10."""
    per = {}
    for k, r in enumerate(runs):
        per[r.source] = _excess(fit(scheme, runs[:k] + runs[k + 1:], 0.0, coulomb), r)
    need = max(per.values())
    return max(0.10, math.ceil(need / 0.05 - 1e-9) * 0.05), per


def false_alarms(thr, run: Run) -> list[dict]:
    """Every separate excursion (rearm) of a collision-free run: time from the segment start,
    file row, joints (1-based) and |qd| of those joints."""
    res = thr.detect(run.tau_d, run.t, qd=run.qd, qdd=run.qdd, rearm=True)
    out = []
    for e in res.events:
        out.append({"t": round(float(e.time - run.t[0]), 3), "row": int(run.first_row + e.sample),
                    "joints": [j + 1 for j in e.joints],
                    "abs_qd": [round(float(abs(run.qd[e.sample, j])), 4) for j in e.joints]})
    return out


def evaluate(model, segs: dict, label: str, kind: str, tuning: dict) -> dict:
    runs = estimates(model, segs, kind, tuning)
    fit_runs = [runs[n] for n in FIT]
    fc = model.friction["fc"]
    out = {"kind": kind, "tuning": tuning, "schemes": {}}
    for scheme in SCHEMES:
        m_loo, per = loo_margin(scheme, fit_runs, fc)
        for margin, tag in ((0.10, "margin 0.10"), (m_loo, "LOO margin")):
            thr = fit(scheme, fit_runs, margin, fc)
            d = {"margin": margin, "false_alarms": {n: false_alarms(thr, runs[n]) for n in TEST},
                 "load_alarms": {n: len(false_alarms(thr, runs[n])) for n in LOAD}}
            if scheme == "static":
                d["lower"], d["upper"] = thr.lower.tolist(), thr.upper.tolist()
            else:
                d["lower0"], d["upper0"] = thr.lower0.tolist(), thr.upper0.tolist()
                d["upper_coef"], d["lower_coef"] = thr.upper_coef.tolist(), thr.lower_coef.tolist()
            # mean band width over the held-out samples: what a collision has to exceed
            widths = []
            for n in TEST:
                lo, up = bounds(thr, runs[n])
                widths.append(np.broadcast_to(up - lo, runs[n].tau_d.shape))
            d["mean_band_width_test"] = np.vstack(widths).mean(0).tolist()
            if tag == "LOO margin":
                d["loo_excess"] = per
            out["schemes"][f"{scheme}, {tag}"] = d
    return out


def smallest_forces(robot, segs: dict, lower, upper) -> dict:
    """Per contact point of :data:`CONTACTS`: the force (N) the bounds ``lower``/``upper`` (N*m,
    (n,)) detect whatever its direction (:func:`mbcd.detection.detectable_force`, worst over 200
    directions), at poses every FORCE_EVERY s of the held-out runs; median and max over poses."""
    out = {}
    for label, frame in CONTACTS.items():
        worst = []
        for n in TEST:
            sg = segs[n]
            t = sg.log.t[sg.k0:sg.k1]
            step = max(int(round(FORCE_EVERY / np.median(np.diff(t)))), 1)
            q = sg.log.q[sg.k0:sg.k1:step]
            J = robot.frame_position_jacobian(q, frame)  # (N, 3, n), m/rad
            worst += [detectable_force(Jk.T, lower, upper)["worst"] for Jk in J]
        worst = np.asarray(worst)
        out[label] = {"frame": frame, "poses": int(worst.size), "median_N": float(np.median(worst)),
                      "max_N": float(np.max(worst))}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="write the results to this JSON file")
    ap.add_argument("--print", dest="print_json", metavar="FILE", help="only print the tables of a results JSON")
    ap.add_argument("--friction", nargs="+", metavar="SIGN",
                    help="only compare detection-time friction signs of the observer (issue 11) on the "
                         "standstill scheme, momentum L=40/s: model, dead_band, dead_band:V, smooth:V, exact "
                         "(V rad/s); writes --json (default benchmarks/results/detection_real_friction.json)")
    ap.add_argument("--creep", nargs="+", type=float, metavar="F",
                    help="only compare creep factors of the standstill scheme (issue 11; the creep velocity in "
                         "units of the settled arm's velocity-noise ceiling, 0: no creep rule), momentum L=--gain, "
                         "the model's friction sign; writes --json (default "
                         "benchmarks/results/detection_real_creep.json)")
    ap.add_argument("--settle-gate", nargs="+", type=float, metavar="G",
                    help="only compare settle gates of the standstill scheme (issue 11; while settling, "
                         "|tau_d - baseline| > G x rest band restarts the settle timer, 0: off), momentum "
                         "L=--gain, the model's friction sign; writes --json (default "
                         "benchmarks/results/detection_real_gate.json)")
    ap.add_argument("--low-pass-channel", nargs="+", type=float, metavar="HZ",
                    help="only compare cut-offs of the standstill scheme's low-pass channel (issue 11; fused by "
                         "OR with the raw channel, 0: the raw channel alone), momentum L=--gain; writes --json "
                         "(default benchmarks/results/detection_real_low_pass.json)")
    ap.add_argument("--gate-floor", nargs="+", type=float, metavar="K",
                    help="only compare noise floors of the settle gate (issue 11; the gate's threshold is "
                         "max(G x rest band, K x the at-rest sigma of tau_d), 0: no floor) with the gate "
                         "--with-gate G, momentum L=--gain; writes --json (default "
                         "benchmarks/results/detection_real_gate_floor.json)")
    ap.add_argument("--with-gate", type=float, default=0.5, metavar="G",
                    help="the settle gate of --gate-floor (default 0.5); --settle-gate sweeps use the default floor")
    ap.add_argument("--gain", type=float, default=40.0,
                    help="momentum gain L (1/s) of --friction, --creep and --settle-gate")
    args = ap.parse_args(argv)
    for sweep in SWEEPS:
        if getattr(args, sweep):
            return sweep_main(args, sweep)
    if args.print_json:
        import json

        payload = json.loads(Path(args.print_json).read_text())
        if "variants" in payload:  # a --friction, --creep or --settle-gate results file
            print_friction(payload["variants"], label=payload.get("label", "friction sign at detection"))
        else:
            print_tables(payload)
        return payload
    if not DATA.is_dir():
        sys.exit(f"skipped: {DATA} not found")
    t0 = time.perf_counter()
    model = identified_model()
    segs = load_runs()
    res = {label: evaluate(model, segs, label, kind, tun) for label, (kind, tun) in OBSERVERS.items()}
    robot = model.robot()
    forces = {}
    for label in ("momentum L=20/s", "eq. 38 K(i_target - i)"):
        sch = res[label]["schemes"]
        forces[label] = {
            "friction-aware moving band, margin 0.10": smallest_forces(
                robot, segs, np.array(sch["friction-aware, margin 0.10"]["lower0"]),
                np.array(sch["friction-aware, margin 0.10"]["upper0"])),
            "static, LOO margin": smallest_forces(robot, segs, np.array(sch["static, LOO margin"]["lower"]),
                                                  np.array(sch["static, LOO margin"]["upper"]))}
    standstill = {f"L={g:g}": standstill_part(model, g) for g in (40.0, 20.0)}
    sec = time.perf_counter() - t0
    payload = {"standstill": standstill, "machine": machine(), "seconds": sec, "skip_s": SKIP, "drive_gains": K.tolist(),
               "segments": {n: {"rows": list(s.rows), "stop_row": s.stop_row,
                                "seconds": float(s.log.t[s.k1 - 1] - s.log.t[s.k0])} for n, s in segs.items()},
               "fit_runs": list(FIT), "test_runs": list(TEST), "load_runs": list(LOAD), "observers": res,
               "smallest_detected_force": forces}
    print_tables(payload)
    print(f"\n{sec:.1f} s in all")
    write_json(args.json, payload)
    return payload


def standstill_part(model, gain: float = 40.0, friction: str = "model", schemes=None, logs=None, creep=None,
                    gate=None, floor=None, low_pass=None) -> dict:
    """Issue 11: leave-one-run-out false alarms over every shared free run, the real pushes of
    push_pose_2 against onsets labelled from the current, and semi-synthetic torque pulses
    (benchmarks/_real_standstill.py) for the momentum observer with ``gain`` L (1/s), its
    friction evaluated with the detection-time sign ``friction`` (_real_standstill.friction_robot;
    "model": the identified sign). ``schemes``: a subset of _real_standstill.SCHEMES (default all;
    the sensitivity covers static / friction-aware / standstill among them). ``creep``: the
    standstill fits' creep_factor (None: the library default; 0: no creep rule); ``gate``: their
    settle_gate (None: the library default; 0: off); ``floor``: their gate_floor_factor (the gate's
    noise floor in units of the at-rest sigma; None: the library default; 0: no floor); ``low_pass``:
    the cut-off (Hz) of the standstill scheme's low-pass channel (None: the library default; 0: the
    raw channel alone)."""
    import _real_standstill as rs

    if low_pass is not None:
        saved = rs.LOW_PASS
        rs.LOW_PASS = float(low_pass)
        try:
            return standstill_part(model, gain, friction, schemes, logs, creep, gate, floor)
        finally:
            rs.LOW_PASS = saved

    schemes = tuple(schemes or rs.SCHEMES)
    logs = rs.load(DATA, K) if logs is None else logs
    robot, fkeys = rs.friction_robot(model, friction, list(logs.values()), K)
    obs = make_observer("momentum", robot, gain=gain)
    settle = obs.settling_time
    fc = model.friction["fc"]
    runs = {n: rs.run_of(obs, log, k1, K, n) for n, (log, k1) in logs.items()}
    capture = {}
    loro = rs.loro(runs, fc, settle, schemes, creep, capture, gate, floor)
    allr = list(runs.values())
    thr = {s: rs.fit(s, [r for r, _ in allr], [c for _, c in allr], fc, settle, creep, gate, floor) for s in schemes}
    e38_runs = {n: rs.run_of(None, log, k1, K, n)[0] for n, (log, k1) in logs.items()}
    eq38 = StaticThresholds.fit(list(e38_runs.values()), margin=0.1)
    push = rs.pushes(DATA, K, obs, thr, eq38)
    sens = rs.sensitivity(logs, runs, obs, K, fc, settle,
                          schemes=[s for s in ("static", "friction-aware", "standstill") if s in schemes], creep=creep,
                          gate=gate, floor=floor)
    from mbcd.detection.multi import channels_of

    st, *lp = channels_of(thr["standstill"])
    return {"observer": f"momentum L={gain:g}/s", "friction_sign": friction, "friction_keys": fkeys,
            "runs": list(runs), "loro_false_alarms": loro, "push_pose_2": push,
            "sensitivity": sens, "rest_bound": st.rest_bound.tolist(),
            "low_pass_channel": _low_pass_summary(lp, [r for r, _ in allr], [c for _, c in allr], fc, settle, st),
            "command_tolerance": None if st.command_tolerance is None else st.command_tolerance.tolist(),
            "settle_time": st.settle_time, "startup_time": st.startup_time,
            "creep_factor": st.fit_info.get("creep_factor"),
            "creep_velocity": None if st.creep_velocity is None else st.creep_velocity.tolist(),
            "settle_gate": st.fit_info.get("settle_gate"),
            "gate_floor_factor": st.fit_info.get("gate_floor_factor"),
            "rest_noise_sigma": st.fit_info.get("rest_noise_sigma"),
            "settle_gate_floor": None if st.settle_gate_floor is None else st.settle_gate_floor.tolist(),
            "rest_bound_passes": st.fit_info.get("rest_bound_passes"),
            "loro_first_capture_s": capture, "rest_seconds": st.fit_info["rest_seconds"]}


def _low_pass_summary(lp: list, runs, cmds, fc, settle, raw) -> dict:
    """The low-pass channel of the standstill fit on every run: its filter and rest band (null:
    no band on that joint), or, when no joint kept one (the channel dropped), the ratios of the
    band it would have had to the raw one (mbcd.detection.standstill.LOW_PASS_MIN_NARROWING)."""
    import _real_standstill as rs
    from mbcd.detection.standstill import fit_low_pass_channel

    if lp:
        c = lp[0]
        return {"filter": c.filter, "rest_bound": [None if np.isinf(v) else float(v) for v in c.rest_bound],
                "band_ratio": c.fit_info["low_pass_band_ratio"], "startup_time": c.startup_time}
    if not rs.LOW_PASS:
        return None
    full = fit_low_pass_channel(runs, fc, rs.LOW_PASS, commands=list(cmds), settling_time=settle)
    return {"dropped": "no joint's rest band narrowed to the kept fraction of the raw one",
            "fitted_rest_bound": full.rest_bound.tolist(),
            "band_ratio": (full.rest_bound / raw.rest_bound).tolist()}


#: the one-knob sweeps of the standstill scheme: flag -> (args attribute, standstill_part
#: keyword, table label, benchmark name, results file)
SWEEPS = {"friction": ("friction", "friction", "friction sign at detection", "--friction", "detection_real_friction.json"),
          "creep": ("creep", "creep", "creep factor", "--creep", "detection_real_creep.json"),
          "settle_gate": ("settle_gate", "gate", "settle gate", "--settle-gate", "detection_real_gate.json"),
          "gate_floor": ("gate_floor", "floor", "gate floor factor", "--gate-floor", "detection_real_gate_floor.json"),
          "low_pass_channel": ("low_pass_channel", "low_pass", "low-pass channel Hz", "--low-pass-channel",
                       "detection_real_low_pass.json")}


def sweep_main(args, sweep: str) -> dict:
    """--friction / --creep / --settle-gate: the standstill scheme with each value of one knob
    (one model, the same logs); prints one row per value and writes the JSON."""
    import _real_standstill as rs

    attr, kw, label, flag, default_file = SWEEPS[sweep]
    if not DATA.is_dir():
        sys.exit(f"skipped: {DATA} not found")
    t0 = time.perf_counter()
    model = identified_model()
    logs = rs.load(DATA, K)
    parts = {}
    for v in getattr(args, attr):
        t1 = time.perf_counter()
        key = v if sweep == "friction" else ("off" if v == 0 else f"{v:g}")
        extra = {"gate": args.with_gate} if sweep == "gate_floor" else {}
        parts[key] = standstill_part(model, args.gain, schemes=("standstill",), logs=logs, **{kw: v}, **extra)
        parts[key]["seconds"] = time.perf_counter() - t1
        print_friction({key: parts[key]}, header=not len(parts) - 1, flush=True, label=label)
    mdl = {"file": ID_FILE, "rows": ID_ROWS, "friction_sign": model.friction_sign}
    if sweep == "gate_floor":
        mdl |= {"settle_gate": args.with_gate}
    if sweep == "friction":
        mdl |= {"friction_sign_velocity": model.friction_sign_velocity, "fc": list(model.friction["fc"])}
    payload = {"benchmark": f"detection_real {flag}", "label": label, "machine": machine(),
               "seconds": time.perf_counter() - t0, "observer": f"momentum L={args.gain:g}/s", "scheme": "standstill",
               "drive_gains": K.tolist(), "model": mdl, "variants": parts}
    path = args.json or str(Path(__file__).resolve().parent / "results" / default_file)
    print(f"\n{payload['seconds']:.0f} s")
    write_json(path, payload)
    return payload


def print_friction(parts: dict, header: bool = True, flush: bool = False,
                   label: str = "friction sign at detection") -> None:
    """One row per detection-time friction sign (or creep factor, ``label``): v (rad/s; the
    friction sign's, or the creep velocity), rest band, LORO false alarms, push_pose_2 delays,
    and the smallest semi-synthetic pulse found within 100 ms."""
    if header:
        print(f"| {label} | v, 1e-4 rad/s (joints 1-6) | rest band N*m | LORO false alarms "
              "(runs) | push_pose_2 delay ms, pushes 1-6 | events before onset | smallest pulse within 100 ms "
              "at rest, rise 0.05 s / 0.3 s, N*m | in motion |")
        print("|---|---|---|---|---|---|---|---|")
    for v, p in parts.items():
        keys = p.get("friction_keys") or {}
        vel = p.get("creep_velocity") if label in ("creep factor", "settle gate") else keys.get("friction_sign_velocity")
        vtxt = "-" if vel is None else " ".join(f"{1e4 * x:.1f}" for x in np.broadcast_to(vel, (6,)))
        if label == "gate floor factor":  # the floor, N*m, in place of the velocity
            fl = p.get("settle_gate_floor")
            vtxt = "floor N*m: " + ("-" if fl is None else " ".join(f"{x:.2f}" for x in fl))
        fa = p["loro_false_alarms"]["standstill"]
        bad = ", ".join(f"{n} ({len(e)})" for n, e in fa.items() if e)
        d = p["push_pose_2"]["schemes"]["standstill"]
        sm = p["sensitivity"]["standstill"]["smallest_within_100ms_Nm"]

        def cell(phase):
            return " ".join("/".join("-" if x is None else f"{x:g}" for x in sm[phase][j].values())
                            for j in sm[phase])
        print(f"| {v} | {vtxt} | {' '.join(f'{b:.2f}' for b in p['rest_bound'])} | "
              f"{sum(len(e) for e in fa.values())} ({bad}) | "
              + " / ".join("-" if x is None else str(x) for x in d["delay_ms"])
              + f" | {' / '.join(str(x) for x in d['events_before_onset'])} | {cell('rest')} | {cell('moving')} |",
              flush=flush)


def print_standstill(s: dict) -> None:
    print(f"\nStandstill-aware detection ({s['observer']}), leave-one-run-out over {len(s['runs'])} free runs "
          "(false alarms: total, and the runs with any):\n")
    print("| scheme | false alarms | runs with alarms |")
    print("|---|---|---|")
    for sch, per in s["loro_false_alarms"].items():
        bad = {n: v for n, v in per.items() if v}
        print(f"| {sch} | {sum(len(v) for v in per.values())} | " + ", ".join(f"{n} ({len(v)})" for n, v in bad.items())
              + " |")
    p = s["push_pose_2"]
    print("\nReal pushes (push_pose_2), onsets from the current: " + ", ".join(
        f"{o['t']} s (joint {o['joint']}, {o['peak_Nm']} N*m)" for o in p["onsets"]))
    print("\n| scheme | first detection after the onset, ms, pushes 1-6 | events before the onset (restart 1 s before pushes 2-6) |")
    print("|---|---|---|")
    for sch, d in p["schemes"].items():
        print(f"| {sch} | " + " / ".join("-" if x is None else str(x) for x in d["delay_ms"])
              + " | " + " / ".join(str(x) for x in d["events_before_onset"]) + " |")
    print(f"\nrest band (N*m): {np.round(s['rest_bound'], 2).tolist()}; settled rest in the fit runs "
          f"{s['rest_seconds']:.0f} s")
    for sch, d in s["sensitivity"].items():
        print(f"\nSemi-synthetic pulses, {sch}: smallest amplitude (N*m, of 2/5/10/20) whose median delay is "
              "<= 100 ms, per joint (rise 0.05 s / 0.3 s):\n")
        print("| phase | " + " | ".join(f"joint {j}" for j in range(1, 7)) + " |")
        print("|---|" + "---|" * 6)
        for phase, per in d["smallest_within_100ms_Nm"].items():
            print(f"| {phase} | " + " | ".join(" / ".join("-" if v is None else f"{v:g}" for v in per[j].values())
                                              for j in per) + " |")


def print_tables(p: dict) -> None:
    for part in (p.get("standstill") or {}).values():
        print_standstill(part)
    test_min = sum(p["segments"][n]["seconds"] for n in p["test_runs"]) / 60
    print(f"Held-out collision-free runs: {', '.join(p['test_runs'])} ({test_min:.1f} min); "
          f"fit: {', '.join(p['fit_runs'])}\n")
    print("| observer | scheme | margin | false alarms per held-out run | mean band width on held-out runs, N*m "
          "(joints 1-6) | alarms on Load runs (2.805 kg) |")
    print("|---|---|---|---|---|---|")
    for label, o in p["observers"].items():
        for scheme, d in o["schemes"].items():
            fa = " / ".join(str(len(d["false_alarms"][n])) for n in p["test_runs"])
            la = " / ".join(str(v) for v in d["load_alarms"].values())
            w = " ".join(f"{x:.1f}" for x in d["mean_band_width_test"])
            print(f"| {label} | {scheme.split(',')[0]} | {d['margin']:.2f} | {fa} | {w} | {la} |")
    print("\nStatic global bounds, leave-one-run-out margin, N*m per joint (lower / upper):\n")
    print("| observer | margin | " + " | ".join(f"joint {j}" for j in range(1, 7)) + " |")
    print("|---|---|" + "---|" * 6)
    for label, o in p["observers"].items():
        d = o["schemes"]["static, LOO margin"]
        print(f"| {label} | {d['margin']:.2f} | " + " | ".join(
            f"{a:+.2f} / {b:+.2f}" for a, b in zip(d["lower"], d["upper"])) + " |")
    print("\nFriction-aware bounds, margin 0.10, N*m per joint: band of the moving samples (lower0 / upper0), "
          "widened at rest by fc_i exp(-|qd_i|/0.05) on both sides:\n")
    print("| observer | " + " | ".join(f"joint {j}" for j in range(1, 7)) + " |")
    print("|---|" + "---|" * 6)
    for label, o in p["observers"].items():
        d = o["schemes"]["friction-aware, margin 0.10"]
        print(f"| {label} | " + " | ".join(f"{a:+.2f} / {b:+.2f}" for a, b in zip(d["lower0"], d["upper0"])) + " |")
    print("| at rest: + fc (identified) | " + " | ".join(f"{c:.2f}" for c in d["upper_coef"][2]) + " |")
    if "smallest_detected_force" in p:
        print("\nSmallest force detected in any direction at a link's distal end, N (median / max over poses of "
              f"the held-out runs, every {FORCE_EVERY} s):\n")
        first = next(iter(p["smallest_detected_force"].values()))
        contacts = list(next(iter(first.values())))
        print("| estimate | bounds | " + " | ".join(contacts) + " |")
        print("|---|---|" + "---|" * len(contacts))
        for label, by in p["smallest_detected_force"].items():
            for bname, d in by.items():
                print(f"| {label} | {bname} | " + " | ".join(
                    f"{d[c]['median_N']:.0f} / {d[c]['max_N']:.0f}" for c in contacts) + " |")
    print("\nFalse alarms with the paper's 10 % static margin (joint, |qd| of that joint, rad/s):")
    for label, o in p["observers"].items():
        for n, evs in o["schemes"]["static, margin 0.10"]["false_alarms"].items():
            for e in evs:
                print(f"  {label}: {n} row {e['row']} t={e['t']} s joints {e['joints']} |qd| {e['abs_qd']}")


if __name__ == "__main__":
    main()
