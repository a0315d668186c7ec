"""Collision detection (paper sections 2.3, 3.4): synthetic tau_d streams with known
crossing samples, margins, JSON round trip and refusals, time-varying LP fit, band-pass,
OR-fusion and metrics."""
import json

import numpy as np
import pytest

from mbcd import _core
from mbcd.detection import (Run, StaticThresholds, TimeVaryingThresholds, band_pass, causal_acceleration,
                            detect_multi, detectable_force, evaluate_run, load_thresholds, model_identity,
                            observer_identity, summarize)
from mbcd.errors import FitError, InputError

RNG = np.random.default_rng(7)
DT = 0.002


def quiet_run(N=5000, n=3, scale=(1.0, 2.0, 0.5), offset=(0.0, 0.5, -0.2), seed=0):
    rng = np.random.default_rng(seed)
    t = 100.0 + DT * np.arange(N)
    x = np.asarray(offset) + np.asarray(scale) * np.clip(rng.standard_normal((N, n)), -3, 3) / 3
    return x, t


def test_static_fit_margin_definition():
    x, t = quiet_run()
    thr = StaticThresholds.fit(x, t, margin=0.1)
    lo, hi = x.min(0), x.max(0)
    h = (hi - lo) / 2
    np.testing.assert_allclose(thr.lower, lo - 0.1 * h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(thr.upper, hi + 0.1 * h, rtol=0, atol=1e-12)
    # symmetric zero-centred data: the paper's +-(1+margin) max|tau_d|
    y = np.array([[-2.0], [1.0], [2.0]])
    s = StaticThresholds.fit(y, np.arange(3.0), margin=0.05)
    assert s.lower[0] == pytest.approx(-2.1) and s.upper[0] == pytest.approx(2.1)
    # global bounds from several runs cover all of them
    x2, t2 = quiet_run(seed=1, offset=(1.0, 0.0, 0.0))
    g = StaticThresholds.fit([(x, t), (x2, t2)], margin=0.0)
    assert np.all(g.upper >= np.maximum(x.max(0), x2.max(0))) and g.upper[0] == pytest.approx(x2[:, 0].max())
    # no false alarm on the training data itself
    assert not thr.detect(x, t).detected


def test_detection_at_exact_sample_latch_and_min_duration():
    x, t = quiet_run()
    thr = StaticThresholds.fit(x, t, margin=0.1, min_duration=1)
    y = np.zeros_like(x)
    k0 = 1234
    y[k0:k0 + 40, 1] = thr.upper[1] + 0.01          # joint 2 above from sample k0
    y[k0 + 10:k0 + 40, 2] = thr.lower[2] - 0.3       # joint 3 below 10 samples later
    y[3000:3005, 0] = thr.upper[0] * 1.5             # a second excursion
    r = thr.detect(y, t)
    assert len(r.events) == 1                        # latched
    e = r.events[0]
    assert e.sample == k0 and e.time == pytest.approx(t[k0], abs=1e-12)
    assert e.first_joint == 1 and e.joints == [1] and e.sign[1] == 1
    assert e.joint_time[2] == pytest.approx(t[k0 + 10]) and e.sign[2] == -1
    assert e.joint_time[0] == pytest.approx(t[3000])  # recorded while latched
    d = r.to_dict()
    assert d["detected"] and d["joints"]["2"] == pytest.approx(t[k0]) and d["events"][0]["sign"] == {"1": 1, "2": 1, "3": -1}
    # re-armed: one event per excursion
    r2 = thr.detect(y, t, rearm=True)
    assert [ev.sample for ev in r2.events] == [k0, 3000]
    # min_duration 5: a 3-sample spike is ignored, a 5-sample run fires at its 5th sample
    thr.min_duration = 5
    z = np.zeros_like(x)
    z[100:103, 0] = 10.0
    z[200:260, 0] = 10.0
    r3 = thr.detect(z, t)
    assert len(r3.events) == 1 and r3.events[0].sample == 204


def test_core_step_reset_and_status():
    det = _core.StaticThresholdDetector(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), 2)
    S = _core.DetectionStatus
    assert det.step(np.array([0.0, 1.5]), 0.0) == S.PENDING
    assert det.step(np.array([0.0, 1.5]), 0.1) == S.DETECTED
    assert det.step(np.array([0.0, 0.0]), 0.2) == S.LATCHED
    assert det.event["time"] == 0.1 and det.event["first_joint"] == 1
    det.reset()
    assert not det.event["detected"] and det.status == S.NOT_STARTED
    with pytest.raises(ValueError, match="min_duration"):
        _core.StaticThresholdDetector(np.array([-1.0]), np.array([1.0]), 0)
    with pytest.raises(ValueError, match="not below"):
        _core.StaticThresholdDetector(np.array([1.0]), np.array([1.0]), 1)


def test_json_round_trip_and_refusals(tmp_path):
    x, t = quiet_run()
    ident = model_identity("ur10e", np.arange(84.0))
    obs = observer_identity("momentum", {"gain": np.array([30.0] * 3)})
    thr = StaticThresholds.fit(x, t, margin=0.07, min_duration=3, model=ident, observer=obs, settling_time=0.5)
    p = tmp_path / "thr.json"
    thr.to_json(p)
    back = load_thresholds(p)
    assert isinstance(back, StaticThresholds)
    np.testing.assert_array_equal(back.lower, thr.lower)
    np.testing.assert_array_equal(back.upper, thr.upper)
    assert back.min_duration == 3 and back.margin == 0.07
    assert back.observer == {"kind": "momentum", "tuning": {"gain": [30.0, 30.0, 30.0]}}
    with pytest.raises(Exception, match="thr.json"):
        thr.to_json(p)  # never overwritten silently
    # the same identity passes
    back.check_compatible(robot="ur10e", parameters_hash=ident["parameters_hash"], observer_kind="momentum",
                          tuning={"gain": [30.0, 30.0, 30.0]}, n_joints=3)
    with pytest.raises(InputError, match="robot 'ur10e', not 'panda'") as ei:
        back.check_compatible(robot="panda")
    assert str(p) in str(ei.value)
    with pytest.raises(InputError, match="'momentum' observer, not 'ndob'"):
        back.check_compatible(observer_kind="ndob")
    with pytest.raises(InputError, match="tuning"):
        back.check_compatible(observer_kind="momentum", tuning={"gain": [5.0, 5.0, 5.0]})
    other = model_identity("ur10e", np.arange(84.0) + 1e-9)
    with pytest.raises(InputError, match="different identified model"):
        back.check_compatible(parameters_hash=other["parameters_hash"])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "something"}))
    with pytest.raises(InputError, match="not an mbcd thresholds file"):
        load_thresholds(bad)


def test_refuses_run_shorter_than_settling_time():
    x, t = quiet_run(N=200)  # 0.398 s
    with pytest.raises(InputError, match="settling time"):
        StaticThresholds.fit([Run(x, t, source="short.csv")], settling_time=5 * 0.1)
    StaticThresholds.fit(x, t, settling_time=0.3)
    with pytest.raises(FitError, match="joint 1 is constant"):
        StaticThresholds.fit(np.ones((10, 2)), np.arange(10.0))
    x[5, 1] = np.nan
    with pytest.raises(InputError, match="row 6, column 'tau_d2'"):
        StaticThresholds.fit(x, t)


def synthetic_motion(N=8000, seed=3):
    """tau_d whose spread grows with |qd| and near reversal (friction the model lacks)."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(N)
    qd = np.column_stack([1.2 * np.sin(2 * np.pi * 0.3 * t), 0.6 * np.sin(2 * np.pi * 0.17 * t + 1)])
    qdd = causal_acceleration(t, qd)
    tau = (0.8 * np.abs(qd) * rng.uniform(-1, 1, qd.shape) + 1.5 * np.exp(-np.abs(qd) / 0.05)
           * rng.uniform(-1, 1, qd.shape) + 0.1 * rng.uniform(-1, 1, qd.shape))
    return Run(tau, t, qd, qdd)


def test_time_varying_fit_covers_training_and_is_tighter():
    run = synthetic_motion()
    tv = TimeVaryingThresholds.fit([run], margin=0.0)
    st = StaticThresholds.fit([run], margin=0.0)
    lo, up = tv.bounds(run.qd, run.qdd)
    assert np.all(up >= run.tau_d - 1e-9) and np.all(lo <= run.tau_d + 1e-9)
    width_tv = (up - lo).mean(axis=0)
    width_st = st.upper - st.lower
    assert np.all(width_tv < 0.8 * width_st), (width_tv, width_st)
    # the detector in C++ uses the same bounds: no alarm on training data, margin 0
    assert not tv.detect(run.tau_d, run.t, qd=run.qd, qdd=run.qdd).detected
    # a 1.0 N*m step while moving fast is caught by the time-varying bound, not the static one
    k = int(np.argmax(np.abs(run.qd[:, 1]) * (np.abs(run.qd[:, 0]) > 1.0)))
    y = run.tau_d.copy() * 0
    y[k:, 1] = 0.5 * (st.upper[1] + up[k, 1])
    r_tv = tv.detect(y, run.t, qd=run.qd, qdd=run.qdd)
    assert r_tv.detected and r_tv.events[0].sample == k
    # JSON round trip keeps the coefficients
    back = TimeVaryingThresholds.from_json(tv.to_json())
    lo2, up2 = back.bounds(run.qd, run.qdd)
    np.testing.assert_array_equal(up2, up)


def test_multi_channel_first_fires():
    x, t = quiet_run(n=2, scale=(1, 1), offset=(0, 0))
    slow = StaticThresholds.fit(x, t, margin=0.1)           # tight bounds on a slow estimate
    fast = StaticThresholds.fit(3 * x, t, margin=0.1)       # wider bounds on a fast estimate
    k0 = 2000
    ramp = np.clip((t - t[k0]) / 0.1, 0, None)[:, None] * np.array([[0.0, 5.0]])
    fast_est = ramp.copy()                                   # the fast observer follows the ramp
    slow_est = np.zeros_like(ramp)
    slow_est[k0 + 200:, 1] = 10.0                            # the slow one reacts late
    r = detect_multi([(slow, slow_est), (fast, fast_est)], t)
    kf = k0 + int(np.flatnonzero(ramp[k0:, 1] > fast.upper[1])[0])
    assert r.events[0].channel == 1 and r.events[0].sample == kf
    assert r.channel_times[0] == pytest.approx(t[k0 + 200]) and r.channel_times[1] == pytest.approx(t[kf])


def _mixed_channels(n=2):
    """A time-varying channel (+-2 N*m, widening 4 N*m*s/rad |qd|) and a standstill channel
    (motion bounds +-5, rest band 0.5 around the settled estimate, rest while |qd| <= 0.01)."""
    from mbcd.detection.multi import MultiThresholds
    from mbcd.detection.standstill import StandstillThresholds

    coef = np.zeros((3, n))
    coef[0] = 4.0
    tv = TimeVaryingThresholds(np.full(n, -2.0), np.full(n, 2.0), coef, coef)
    motion = TimeVaryingThresholds(np.full(n, -5.0), np.full(n, 5.0), np.zeros((3, n)), np.zeros((3, n)))
    ss = StandstillThresholds(motion, np.full(n, 0.5), rest_velocity=0.01, settle_time=0.1, startup_time=0.1,
                              drift_time=np.inf, min_duration=2)
    return tv, ss, MultiThresholds([tv, ss], ["tv", "standstill"])


def test_multi_standstill_and_time_varying_fused_in_core():
    """Any channel mix runs in the one C++ fused detector: the first event is the earliest
    channel's (its sample and index, as the channels run alone give it), and with rearm one
    excursion seen by both channels is one event (run alone, each channel counts it)."""
    tv, ss, multi = _mixed_channels()
    N = 1500
    t = 10.0 + 0.01 * np.arange(N)
    qd = np.zeros((N, 2))
    qd[600:900, 0] = 0.5                        # a motion between two holds
    qdd = causal_acceleration(t, qd)
    x = np.zeros((N, 2))
    x[:600, 1] = 0.4                            # held friction; the rest band is 0.4 +- 0.5
    x[300:320, 1] = 1.2                         # a light push at rest: standstill channel only
    x[700:720, 0] = 4.5                         # in motion: beyond the time-varying band (4) only
    x[1200:1230, 1] = 6.0                       # a hard push: both channels
    for rearm in (False, True):
        r = multi.detect([x, x], t, qd=qd, qdd=qdd, rearm=rearm)
        alone = [c.detect(x, t, qd=qd, qdd=qdd, rearm=rearm) for c in (tv, ss)]
        first = min((a.events[0].time, k) for k, a in enumerate(alone) if a.events)
        assert (r.events[0].time, r.events[0].channel) == first
        assert r.events[0].sample == 301 and r.events[0].channel == 1  # min_duration 2
        np.testing.assert_allclose(r.channel_times, [alone[0].first_time, alone[1].first_time])
        if rearm:
            assert [(e.sample, e.channel) for e in r.events] == [(301, 1), (700, 0), (1200, 0)]
            assert [e.sample for e in alone[0].events] == [700, 1200]
            assert [e.sample for e in alone[1].events] == [301, 1201]  # the hard push counted by both alone
    # a standstill channel needs the motion; one that watches the command needs the command
    with pytest.raises(InputError, match="qd and qdd"):
        multi.detect([x, x], t)
    ss.command_tolerance = np.full(2, 0.1)
    with pytest.raises(InputError, match="command"):
        multi.detect([x, x], t, qd=qd, qdd=qdd)
    r = multi.detect([x, x], t, qd=qd, qdd=qdd, command=np.zeros((N, 2)), rearm=True)
    assert [(e.sample, e.channel) for e in r.events] == [(301, 1), (700, 0), (1200, 0)]


def test_band_pass_matches_scipy_and_removes_slow_motion():
    sp = pytest.importorskip("scipy.signal")
    fs = 500.0
    t = np.arange(5000) / fs
    x = np.column_stack([np.sin(2 * np.pi * 0.1 * t) * 5, np.sin(2 * np.pi * 8 * t)])
    y = band_pass(x, t, 3.0, 20.0)
    f = _core.BiquadFilter.band_pass(3.0, 20.0, fs, 2)
    b, a = f.coefficients
    zi = sp.lfilter_zi(b, a)
    ref = np.column_stack([sp.lfilter(b, a, x[:, j], zi=zi * x[0, j])[0] for j in range(2)])
    np.testing.assert_allclose(y, ref, atol=1e-10)
    w, h = sp.freqz(b, a, worN=[np.sqrt(60.0)], fs=fs)
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-9)          # pre-warped: 0 dB at f0
    assert np.abs(y[1000:, 0]).max() < 0.2 * 5                 # slow motion mostly removed


def test_metrics_delay_false_alarms_missed():
    x, t = quiet_run(N=20000, n=2, scale=(1, 1), offset=(0, 0))
    thr = StaticThresholds.fit(x, t, margin=0.1)
    y = np.zeros_like(x)
    coll = np.zeros(t.size, bool)
    coll[5000:5100] = True
    y[5000 + 7:5100, 0] = 5.0       # detected 7 samples after onset
    coll[9000:9050] = True          # missed: nothing crosses
    y[15000:15010, 1] = -5.0        # false alarm
    r = thr.detect(y, t, rearm=True)
    ev = evaluate_run(r, t, coll)
    assert ev["n_collisions"] == 2 and ev["detected"] == 1 and ev["missed"] == 1
    assert ev["collisions"][0]["delay"] == pytest.approx(7 * DT)
    assert ev["collisions"][0]["joint_delays"]["1"] == pytest.approx(7 * DT)
    assert ev["false_alarms"] == 1
    assert ev["false_alarms_per_hour"] == pytest.approx(3600 / (t[-1] - t[0]))
    s = summarize([ev, ev])
    assert s["detection_rate"] == 0.5 and s["median_delay"] == pytest.approx(7 * DT) and s["false_alarms"] == 2


def test_detectable_force_simple_map():
    # contact on a link: tau = J^T F with J^T = [[1, 0, 0], [0, 2, 0]] (m); bounds +-3, +-4 N*m
    JT = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    r = detectable_force(JT, np.array([-3.0, -4.0]), np.array([3.0, 4.0]),
                         directions=np.array([[1, 0, 0], [0, -1, 0], [1, 1, 0], [0, 0, 1]]))
    np.testing.assert_allclose(r["force"][:3], [3.0, 2.0, 2 * np.sqrt(2)], rtol=1e-12)
    assert np.isinf(r["force"][3])


def test_every_fit_refuses_a_negative_margin():
    rng = np.random.default_rng(0)
    t = np.arange(500) * 1e-3
    tau_d = rng.normal(0, 0.3, (500, 2))
    qd = np.tile(np.sin(t)[:, None], 2)
    run = dict(tau_d=tau_d, t=t, qd=qd, qdd=np.zeros_like(qd))
    for fit in (lambda m: StaticThresholds.fit([(tau_d, t)], margin=m),
                lambda m: TimeVaryingThresholds.fit([run], margin=m),
                lambda m: TimeVaryingThresholds.fit_friction_aware([run], [1.0, 1.0], margin=m)):
        with pytest.raises(InputError, match="margin -0.5"):
            fit(-0.5)


def test_fits_take_a_false_alarm_rate_and_keep_the_margin_rule_by_default():
    x, t = quiet_run(N=30000)
    a = StaticThresholds.fit(x, t, margin=0.1)
    b = StaticThresholds.fit(x, t, margin=0.1, false_alarm_rate=None)
    np.testing.assert_array_equal(a.upper, b.upper)
    assert a.fit_info["method"] == "margin"
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = StaticThresholds.fit(x, t, margin=0.1, false_alarm_rate=100.0)
    assert c.fit_info["method"] == "pot_gpd" and c.margin == 0.0 and np.all(c.lower < c.upper)
    d = json.loads(c.to_json())
    assert d["fit"]["false_alarm_rate"] == 100.0 and len(d["fit"]["channels"]) == 6


def test_bounds_widen_beyond_the_fitted_speed(tmp_path):
    """Time-varying and friction-aware fits record the largest |qd_i| of the fit data
    (``fitted_speed``); beyond it the band widens about its centre by |qd_i| / fitted_speed_i
    (C++ TimeVaryingThresholdConfig::bounds), within it the bounds are unchanged; the field
    survives the JSON (a file without it reads as off) and export-cpp's rows."""
    from mbcd.detection import load_thresholds
    from mbcd.io.control_files import time_varying_rows

    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.002)
    qd = np.column_stack([0.8 * np.sin(0.7 * t), 0.4 * np.cos(0.3 * t)])
    x = rng.standard_normal((t.size, 2)) * [0.2, 0.05] + [0.3, -0.1]  # biased: the centre is not 0
    run = Run(x, t, qd, causal_acceleration(t, qd))
    fa = TimeVaryingThresholds.fit_friction_aware([run], [2.0, 0.5], margin=0.1)
    np.testing.assert_allclose(fa.fitted_speed, np.abs(qd).max(axis=0), rtol=0, atol=0)
    tv = TimeVaryingThresholds.fit([run], margin=0.1)
    np.testing.assert_allclose(tv.fitted_speed, np.abs(qd).max(axis=0), rtol=0, atol=0)
    v = fa.fitted_speed
    q_in, q_out = np.array([[0.9 * v[0], 0.9 * v[1]]]), np.array([[1.5 * v[0], -2.0 * v[1]]])
    zero = np.zeros((1, 2))
    lo_in, up_in = fa.bounds(q_in, zero)
    off = TimeVaryingThresholds(fa.lower0, fa.upper0, fa.upper_coef, fa.lower_coef,
                                reversal_velocity=fa.reversal_velocity)
    np.testing.assert_allclose(np.vstack(fa.bounds(q_in, zero)), np.vstack(off.bounds(q_in, zero)), atol=0)
    lo, up = fa.bounds(q_out, zero)
    lo0, up0 = off.bounds(q_out, zero)
    c, h = 0.5 * (up0 + lo0), 0.5 * (up0 - lo0)
    np.testing.assert_allclose(up, c + h * [1.5, 2.0], rtol=1e-12)
    np.testing.assert_allclose(lo, c - h * [1.5, 2.0], rtol=1e-12)
    assert c[0, 0] > 0.1  # the centre is kept, not 0
    fa.to_json(tmp_path / "fa.json")
    back = load_thresholds(tmp_path / "fa.json")
    np.testing.assert_allclose(back.fitted_speed, fa.fitted_speed, atol=0)
    d = json.loads((tmp_path / "fa.json").read_text())
    del d["fitted_speed"]
    (tmp_path / "old.json").write_text(json.dumps(d))
    assert load_thresholds(tmp_path / "old.json").fitted_speed is None
    rows = dict(time_varying_rows("x", fa.lower0, fa.upper0, fa.upper_coef, fa.lower_coef, fa.reversal_velocity,
                                  fa.fitted_speed))
    np.testing.assert_allclose(rows["fitted_speed"], fa.fitted_speed, atol=0)
    with pytest.raises(Exception, match="fitted_speed"):
        TimeVaryingThresholds(fa.lower0, fa.upper0, fa.upper_coef, fa.lower_coef, fitted_speed=[-1.0, 1.0]).detector()
