"""Global thresholds on the real UR10e (issue #6, "On the real UR10e"): fitted on holds p1..p5
and the 30sec/20sec runs, zero false alarms on the collision-free runs left out of the fit.

The procedure (rows used, program-stop exclusion, leave-one-run-out margin) is the one of
benchmarks/detection_real.py, imported from there so the test checks what the benchmark reports.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from mbcd.detection import StaticThresholds, TimeVaryingThresholds

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "detection_real.py"


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH.parent))
    spec = importlib.util.spec_from_file_location("detection_real", BENCH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["detection_real"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def setup(bench, ur10e_data):
    model = bench.identified_model(ur10e_data)
    segs = bench.load_runs(ur10e_data)
    return model, segs


@pytest.fixture(scope="module")
def setup_linear(bench, setup, ur10e_data):
    """The model with eq. 1's friction only (no load-dependent term): the paper's global schemes
    at its 10 % margin were characterised with it. With the default model (mu on joints 2-3,
    narrower moving residuals, hence a narrower 10 % band) they alarm once more in motion, on
    15harm50sec at 0.89 s, joint 2 at |qd| 0.16 rad/s: the margin rule's fragility (issue 11),
    which the default standstill scheme does not share."""
    return bench.identified_model(ur10e_data, load_friction=False), setup[1]


def test_segments_exclude_the_program_stop(bench, setup):
    _, segs = setup
    # the data set's README gives the stop rows of these runs
    for name, row in (("30sec_12harm", 3472), ("20sec_8harm", 2289), ("40sec_12harm", 4437),
                      ("50sec_12harm", 5079)):
        s = segs[name]
        assert s.stop_row == row
        assert s.rows[1] == row - 2
    # 15harm50secLoad: rows 2-10 are not samples, start at row 11 (+ the observer's skip)
    assert segs["15harm50secLoad"].log.meta["rows"][0] == 11
    assert all(s.rows[0] > 1 for s in segs.values())


def _check_bounds(lo, up):
    lo, up = np.asarray(lo), np.asarray(up)
    assert lo.shape == up.shape == (6,)
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(up))
    assert np.all(lo < 0) and np.all(up > 0) and np.all(lo < up)


def test_static_global_thresholds_no_false_alarm_on_held_out_runs(bench, setup):
    model, segs = setup
    runs = bench.estimates(model, segs, "momentum", {"gain": 20.0})
    fit_runs = [runs[n] for n in bench.FIT]
    margin, per_run = bench.loo_margin("static", fit_runs)
    assert set(per_run) == set(bench.FIT)
    # the margin comes from the fit runs only; it is the paper's 5-10 % or larger, not absurd
    assert 0.10 <= margin <= 1.0
    thr = StaticThresholds.fit(fit_runs, margin=margin)
    _check_bounds(thr.lower, thr.upper)
    held_out_s = 0.0
    for name in bench.TEST:
        r = runs[name]
        held_out_s += r.duration
        res = thr.detect(r.tau_d, r.t, rearm=True)
        assert not res.detected, f"false alarm on {name}: {res.to_dict()['events'][:3]}"
    assert held_out_s > 180.0  # > 3 minutes of held-out collision-free motion and holds
    # the static bounds hold the held-out estimates with the bound's own margin to spare on
    # every joint (not a near miss by round-off)
    worst = max(float(np.max(np.maximum(runs[n].tau_d - thr.upper, thr.lower - runs[n].tau_d)))
                for n in bench.TEST)
    assert worst < 0.0

    # the controller's eq. 38 estimate fitted the same way: also no false alarm; its bounds
    # are wider than the momentum observer's on the base joints (the model-based estimate
    # removes the dynamics the current error still carries)
    base = bench.estimates(model, segs, "eq38", {})
    b_fit = [base[n] for n in bench.FIT]
    m38, _ = bench.loo_margin("static", b_fit)
    thr38 = StaticThresholds.fit(b_fit, margin=m38)
    _check_bounds(thr38.lower, thr38.upper)
    for name in bench.TEST:
        assert not thr38.detect(base[name].tau_d, base[name].t, rearm=True).detected
    width, width38 = thr.upper - thr.lower, thr38.upper - thr38.lower
    assert np.all(width[:3] < width38[:3])


def test_paper_margin_false_alarms_are_wrist_joints_at_rest(bench, setup_linear):
    """The cause the benchmark documents: with 10 % the alarms are on a joint that is at rest or
    reversing (friction held by stiction, which tanh(qd/v_s) friction puts at 0). Model with eq.
    1's friction (setup_linear)."""
    model, segs = setup_linear
    runs = bench.estimates(model, segs, "momentum", {"gain": 20.0})
    thr = StaticThresholds.fit([runs[n] for n in bench.FIT], margin=0.10)
    alarms = [e for n in bench.TEST for e in bench.false_alarms(thr, runs[n])]
    assert alarms, "expected the 10 % margin to be too tight on the real robot"
    for e in alarms:
        assert max(e["abs_qd"]) < 0.1, e


def test_friction_aware_bounds_no_false_alarm_with_the_papers_margin(bench, setup_linear):
    """The fix for the joints at rest: the band of the moving samples with 10 % margin, plus the
    identified Coulomb coefficient at rest. Zero false alarms on the held-out runs, and on
    average over those runs a narrower band than the static bounds with the cross-validated margin.
    Model with eq. 1's friction (setup_linear; with the default model one alarm in motion)."""
    model, segs = setup_linear
    runs = bench.estimates(model, segs, "momentum", {"gain": 20.0})
    fit_runs = [runs[n] for n in bench.FIT]
    fc = model.friction["fc"]
    thr = TimeVaryingThresholds.fit_friction_aware(fit_runs, fc, margin=0.10)
    _check_bounds(thr.lower0, thr.upper0)
    np.testing.assert_allclose(thr.upper_coef[2], fc)
    np.testing.assert_allclose(thr.lower_coef[2], fc)
    assert not thr.upper_coef[:2].any() and not thr.lower_coef[:2].any()
    # at rest the C++ bound is the moving band widened by fc exactly
    lo, up = thr.bounds(np.zeros((1, 6)), np.zeros((1, 6)))
    np.testing.assert_allclose(up[0], thr.upper0 + fc, rtol=1e-12)
    np.testing.assert_allclose(lo[0], thr.lower0 - fc, rtol=1e-12)
    # even with margin 0 the samples at rest of the fit runs (not used for the band: the holds
    # p1..p5 entirely) lie inside: fc accounts for what a held joint shows
    thr0 = TimeVaryingThresholds.fit_friction_aware(fit_runs, fc, margin=0.0)
    for r in fit_runs:
        lo, up = thr0.bounds(r.qd, r.qdd)
        rest = np.abs(r.qd) <= thr0.reversal_velocity
        assert rest.any()
        assert ((r.tau_d >= lo) & (r.tau_d <= up))[rest].all(), r.source
    static = StaticThresholds.fit(fit_runs, margin=bench.loo_margin("static", fit_runs)[0])
    w_fa, w_st = [], []
    for name in bench.TEST:
        r = runs[name]
        res = thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, rearm=True)
        assert not res.detected, f"false alarm on {name}: {res.to_dict()['events'][:3]}"
        lo, up = thr.bounds(r.qd, r.qdd)
        w_fa.append(up - lo)
        w_st.append(np.broadcast_to(static.upper - static.lower, r.tau_d.shape))
    assert np.all(np.vstack(w_fa).mean(0) < np.vstack(w_st).mean(0))


@pytest.mark.slow
def test_time_varying_global_thresholds_no_false_alarm(bench, setup):
    model, segs = setup
    runs = bench.estimates(model, segs, "momentum", {"gain": 20.0})
    fit_runs = [runs[n] for n in bench.FIT]
    margin, _ = bench.loo_margin("time-varying", fit_runs)
    thr = TimeVaryingThresholds.fit(fit_runs, margin=margin)
    _check_bounds(thr.lower0, thr.upper0)
    assert np.all(thr.upper_coef >= 0) and np.all(thr.lower_coef >= 0)
    for name in bench.TEST:
        r = runs[name]
        assert not thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, rearm=True).detected, name


def test_friction_aware_fit_analytic_case():
    """Synthetic run (no data set needed): joint 1 moves with tau_d in [-1, 3] N*m and rests with
    tau_d = 2.5; joint 2 never moves. Bounds follow the documented rule exactly."""
    from mbcd.detection import Run
    from mbcd.errors import InputError

    t = np.arange(400) * 0.01
    qd = np.zeros((400, 2))
    qd[:200, 0] = 0.5  # moving, then at rest
    tau = np.zeros((400, 2))
    tau[:200, 0] = np.linspace(-1.0, 3.0, 200)
    tau[200:, 0] = 2.5
    tau[:, 1] = np.linspace(-0.2, 0.2, 400)
    run = Run(tau, t, qd, np.zeros_like(qd), source="synthetic")
    fc = np.array([1.5, 0.7])
    thr = TimeVaryingThresholds.fit_friction_aware([run], fc, margin=0.1, reversal_velocity=0.05)
    # joint 1: band of the moving samples [-1, 3], h = 2 -> [-1.2, 3.2]; joint 2: all samples, h = 0.2
    np.testing.assert_allclose(thr.lower0, [-1.2, -0.22], rtol=1e-12)
    np.testing.assert_allclose(thr.upper0, [3.2, 0.22], rtol=1e-12)
    lo, up = thr.bounds(np.array([[0.5, 0.0], [0.0, 0.0]]), np.zeros((2, 2)))
    np.testing.assert_allclose(up, [[3.2 + 1.5 * np.exp(-10.0), 0.22 + 0.7], [3.2 + 1.5, 0.22 + 0.7]], rtol=1e-12)
    np.testing.assert_allclose(lo, [[-1.2 - 1.5 * np.exp(-10.0), -0.22 - 0.7], [-1.2 - 1.5, -0.22 - 0.7]],
                               rtol=1e-12)
    assert not thr.detect(tau, t, qd=qd, qdd=np.zeros_like(qd)).detected
    # JSON round trip keeps the scheme (a time-varying file the C++ detector evaluates)
    from mbcd.detection.thresholds import _Base

    back = _Base.from_json(thr.to_json())
    assert back.fit_info["scheme"] == "friction_aware"
    np.testing.assert_array_equal(back.upper_coef, thr.upper_coef)
    with pytest.raises(InputError, match="Coulomb coefficients"):
        TimeVaryingThresholds.fit_friction_aware([run], [1.0], margin=0.1)
    with pytest.raises(InputError, match="need qd"):
        TimeVaryingThresholds.fit_friction_aware([Run(tau, t)], fc)


def test_ur10e_velocity_reads_zero_at_settled_rest(bench, ur10e_data):
    """Why a dead band from the at-rest velocity noise cannot help on the real UR10e (issue 11,
    benchmarks/detection_real.py --friction): over the settled rest samples of the 27 shared free
    runs (the standstill scheme's, command unchanged) the measured qd reads exactly 0 in nearly
    every sample, so tanh(qd / 0.002) is 0 there already, and the dead band derived from it
    (5 RMS or the largest |qd|) is below 1e-3 rad/s: it acts like the exact sign on the
    relaxation after a stop (measured with the creep rule: rest band of joint 2 6.6 N*m instead of
    2.0; before it 17.9 instead of 3.8)."""
    import _real_standstill as rs
    from mbcd.detection.standstill import command_signal, detection_friction_sign, rest_velocity_noise

    logs = rs.load(ur10e_data, bench.K)
    assert len(logs) == 27
    runs = [rs._Cut(log, k1) for log, k1 in logs.values()]
    cmds = [command_signal(log, bench.K)[:k1] for log, k1 in logs.values()]
    st = rest_velocity_noise(runs, cmds)
    assert st["seconds"] > 50.0  # the holds p1..p5 alone give ~38 s
    Q = np.vstack([r.qd[np.abs(r.qd).max(axis=1) <= 0.01] for r in runs])  # loose reference: |qd| <= 0.01
    assert np.all(st["rms"] < 2e-5), st["rms"]  # measured 0.3e-6 .. 1.4e-5 rad/s
    assert np.all(st["max"] <= 3.0001e-4), st["max"]
    # the loose selection (|qd| <= 0.01 without the command and settling) takes in slow motion
    assert np.all(np.sqrt(np.mean(Q ** 2, axis=0)) > 10 * st["rms"])
    keys = detection_friction_sign("dead_band", runs, cmds)
    assert max(keys["friction_sign_velocity"]) <= 3.0001e-4


def test_standstill_creep_rule_removes_the_log_start_false_alarm(bench, ur10e_data):
    """Issue 11, the creep rule: ur-19_09_27-15_11_06 starts while the arm still creeps (joint 2
    up to 1.4e-3 rad/s, under rest_velocity, for ~0.45 s). Left out of a fit on the other 26
    shared free runs (momentum L = 40 /s), the baseline captured startup_time s after the log
    start is left behind by the relaxation: a false alarm at ~0.25 s (benchmarks/detection_real.py
    --creep 0). With the creep rule the baseline waits until the creep stops (~0.69 s, before the
    program starts moving at ~0.8 s) and the run gives no alarm; a creep-free start (the hold p1)
    still captures at startup_time."""
    import _real_standstill as rs
    from mbcd.observers import make_observer

    model = bench.identified_model(ur10e_data)
    logs = rs.load(ur10e_data, bench.K)
    obs = make_observer("momentum", model.robot(), gain=40.0)
    runs = {n: rs.run_of(obs, log, k1, bench.K, n) for n, (log, k1) in logs.items()}
    fc, settle = model.friction["fc"], obs.settling_time
    name = "19_09_27-15_11_06"
    others = [runs[m] for m in runs if m != name]
    r, c = runs[name]
    capture = {}
    for creep in (0, None):  # off, the library default (the settle gate off: this isolates the creep rule)
        thr = rs.fit("standstill", [x for x, _ in others], [y for _, y in others], fc, settle, creep, 0)
        ev = [e.time - r.t[0] for e in rs.detect(thr, r, c).events]
        mode = thr.trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)[3]
        capture[creep] = r.t[np.flatnonzero(mode == 2)[0]] - r.t[0]
        if creep == 0:
            assert thr.creep_velocity is None and len(ev) == 1 and 0.2 < ev[0] < 0.35, ev
        else:
            assert thr.uses_creep and ev == [], ev
            # above every velocity of the settled arm (<= 3e-4 rad/s), far below the creep
            assert np.all(thr.creep_velocity <= 1e-3) and np.all(thr.creep_velocity > 0)
            rp, cp = runs["p1"]
            mp = thr.trace(rp.tau_d, rp.t, qd=rp.qd, qdd=rp.qdd, command=cp)[3]
            assert rp.t[np.flatnonzero(mp == 2)[0]] - rp.t[0] == pytest.approx(thr.startup_time, abs=0.011)
    assert capture[0] == pytest.approx(0.225, abs=0.011) and 0.6 < capture[None] < 0.8, capture


def test_standstill_settle_gate_removes_push_2s_early_event(bench, ur10e_data):
    """Issue 11, the settle gate (settled = the estimate stopped changing): push_pose_2's monitor
    restarts 1 s before push 2 while joint 3 still relaxes from push 1 (qd 2-3e-4 rad/s, within
    its creep velocity; the estimate still moves), so without the gate (settle_gate 0) the
    baseline is captured mid-relaxation and an event comes before push 2's onset. With the
    gate at half the rest band and the library's noise floor (k sigma of the at-rest noise of
    the gated quantity; fit on all 27 shared free runs, momentum L = 40 /s) every push is found
    within 80 ms of its onset and nothing comes before, as with the floor-free gate; the
    left-out unload run (its joint-1 current still moves at the log start with qd = 0) captures
    its baseline later (benchmarks/detection_real.py --settle-gate: 0.23 -> 0.38 s).
    Measured on this one push log only."""
    from mbcd.detection.standstill import DEFAULT_SETTLE_GATE_FLOOR
    import _real_standstill as rs
    from mbcd.detection import StaticThresholds
    from mbcd.observers import make_observer

    model = bench.identified_model(ur10e_data)
    logs = rs.load(ur10e_data, bench.K)
    obs = make_observer("momentum", model.robot(), gain=40.0)
    runs = {n: rs.run_of(obs, log, k1, bench.K, n) for n, (log, k1) in logs.items()}
    fc, settle = model.friction["fc"], obs.settling_time
    allr = list(runs.values())
    eq38 = StaticThresholds.fit([rs.run_of(None, log, k1, bench.K, n)[0] for n, (log, k1) in logs.items()],
                                margin=0.1)
    thr = {g: rs.fit("standstill", [r for r, _ in allr], [c for _, c in allr], fc, settle, None, g)
           for g in (0, 0.5)}
    bare = rs.fit("standstill", [r for r, _ in allr], [c for _, c in allr], fc, settle, None, 0.5, 0)
    p = rs.pushes(ur10e_data, bench.K, obs, {"off": thr[0], "gate": thr[0.5], "bare": bare}, eq38)["schemes"]
    assert not thr[0].uses_settle_gate and thr[0.5].settle_gate == 0.5 and bare.settle_gate_floor is None
    assert p["off"]["events_before_onset"][1] >= 1, p["off"]
    for k in ("gate", "bare"):
        assert p[k]["events_before_onset"] == [0] * 6, (k, p[k])
        assert all(d is not None and 0 <= d <= 80 for d in p[k]["delay_ms"]), (k, p[k])
    # the floor: k x the at-rest sigma, within the at-rest noise (std 0.05-0.25 N*m on the
    # push log; the wrists' here a little below)
    sigma = np.asarray(thr[0.5].fit_info["rest_noise_sigma"])
    assert np.all((sigma > 0.02) & (sigma < 0.3)), sigma
    if DEFAULT_SETTLE_GATE_FLOOR:
        np.testing.assert_allclose(thr[0.5].settle_gate_floor, DEFAULT_SETTLE_GATE_FLOOR * sigma, rtol=1e-12)
    # the fit's two passes: the first is the ungated fit; the gate narrows joint 1's band
    passes = thr[0.5].fit_info["rest_bound_passes"]
    np.testing.assert_allclose(passes[0], thr[0].rest_bound, rtol=1e-12)
    assert thr[0.5].rest_bound[0] < thr[0].rest_bound[0]
    name = next(n for n in runs if "unload" in n)
    others = [runs[m] for m in runs if m != name]
    r, c = runs[name]
    first = {}
    for g in (0, 0.5):
        th = rs.fit("standstill", [x for x, _ in others], [y for _, y in others], fc, settle, None, g)
        mode = th.trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)[3]
        first[g] = r.t[np.flatnonzero(mode == 2)[0]] - r.t[0]
        assert rs.detect(th, r, c).events == []
    assert first[0] == pytest.approx(th.startup_time, abs=0.011) and first[0.5] > first[0] + 0.1, first
