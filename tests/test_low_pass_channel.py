"""The standstill scheme's low-pass channel (issue 11): the filter's settling time against its
simulated step response, the channel's rest band on white noise against the Butterworth noise
bandwidth, and the OR of the raw and the low-pass channel on synthetic holds with slow pushes."""
from __future__ import annotations

import numpy as np
import pytest

from mbcd.detection import (Run, apply_filter, band_pass_spec, detect_multi, filter_settling_time, filtered_runs,
                            low_pass_spec)
from mbcd.detection.standstill import (DEFAULT_LOW_PASS_CHANNEL, StandstillThresholds, fit_low_pass_channel)
from mbcd.errors import InputError

FS = 1000.0  # Hz
FC = np.array([10.0, 2.0])  # N*m, Coulomb friction of the two joints
SIGMA = np.array([0.3, 0.02])  # N*m, white noise of tau_d at rest (joint 1 noise-limited)
SETTLING = 0.1  # s, the observer's


def _settle_error(spec, fs=20000.0, T=1.0):
    """|step response - final value| of the filter (continuous-like at fs) from the step on."""
    t = np.arange(0.0, T, 1.0 / fs)
    x = np.where(t >= 0.1, 1.0, 0.0)[:, None]
    y = apply_filter(x, t, spec)[:, 0]
    final = 1.0 if spec["kind"] == "low_pass" else 0.0
    return t - 0.1, np.abs(y - final), float(np.abs(y - final)[t >= 0.1].max())


@pytest.mark.parametrize("spec", [low_pass_spec(20.0), low_pass_spec(5.0, q=1.2), band_pass_spec(1.0, 20.0)])
def test_filter_settling_time_is_where_the_step_transient_falls_below_one_percent(spec):
    T = filter_settling_time(spec)
    s, err, peak = _settle_error(spec)
    # 5 time constants of the decay exp(-w0 t / 2Q): < 1 % of the step's peak deviation after
    # T, but not already at 40 % of T (the formula is not just a large number)
    assert err[s >= T].max() < 0.01 * max(peak, 1.0)
    assert err[(s >= 0.4 * T)].max() > 0.01 * max(peak, 1.0)
    assert filter_settling_time(None) == 0.0
    with pytest.raises(InputError, match="unknown filter kind"):
        filter_settling_time({"kind": "notch"})


def _run(seed, T=20.0, move=(8.0, 10.0), push=None, name="run", wander=0.0, hold=True):
    """Two joints at rest (holding 5 and -1 N*m; ``hold`` False: 0), joint 1 moving between
    move[0] and move[1] s, at rest again (holding -4 and 0.5 N*m; or 0); white noise SIGMA; a
    command that ramps 20 ms before the motion; optional push (t0, joint, N*m, rise s, cosine
    rise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, T, 1.0 / FS)
    moving = (t >= move[0]) & (t < move[1])
    x = np.where(t[:, None] < move[0], [5.0, -1.0], [-4.0, 0.5]) * float(hold)
    x[moving] = 0.0
    x = x + rng.standard_normal(x.shape) * SIGMA
    # a slow wander of joint 2 (N*m, 0.7 Hz, random phase): what a creeping wrist's unmodelled
    # friction does at rest; the low-pass passes it
    x[:, 1] += wander * np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, 2 * np.pi))
    qd = np.zeros_like(x)
    qd[moving, 0] = 0.5
    cmd = np.zeros_like(x)
    cmd[(t >= move[0] - 0.02) & (t < move[1]), 0] = 3.0
    if push is not None:
        t0, j, amp, rise = push
        s = np.clip((t - t0) / rise, 0, 1)
        x[:, j] += amp * (0.5 - 0.5 * np.cos(np.pi * s)) * (t >= t0)
    qdd = np.vstack([np.zeros((1, 2)), np.diff(qd, axis=0) * FS])
    return Run(x, t, qd, qdd, source=name), cmd


@pytest.fixture(scope="module")
def fitted():
    runs = [_run(k, name=f"r{k}") for k in range(3)]
    kw = dict(commands=[c for _, c in runs], settling_time=SETTLING)
    raw = StandstillThresholds.fit([r for r, _ in runs], FC, **kw)
    lp = fit_low_pass_channel([r for r, _ in runs], FC, **kw)
    return raw, lp


def test_low_pass_channel_narrows_a_noise_set_rest_band_by_the_noise_bandwidth(fitted):
    raw, lp = fitted
    assert lp.filter == low_pass_spec(DEFAULT_LOW_PASS_CHANNEL)
    # the rest band of white noise scales with its std: through a 2nd-order Butterworth at f_c
    # the noise bandwidth is (pi / (2 sqrt 2)) f_c = 1.11 f_c of the FS / 2 = 500 Hz, so the std
    # ratio is sqrt(1.11 * 20 / 500) = 0.21; the band is the largest deviation, and the filtered
    # noise has fewer independent samples (a slightly lower extreme), so the ratio is about that
    ratio = lp.rest_bound / raw.rest_bound
    expected = np.sqrt(np.pi / (2 * np.sqrt(2)) * DEFAULT_LOW_PASS_CHANNEL / (FS / 2))
    assert ratio == pytest.approx([expected, expected], rel=0.3)
    # its start-up and settling wait for the filter's transient too
    assert lp.startup_time == pytest.approx(raw.startup_time + filter_settling_time(lp.filter), abs=1e-12)
    # fitted on the filtered estimate, applied by the thresholds themselves at detection
    r, _ = _run(7)
    np.testing.assert_allclose(lp.prefilter(r.tau_d, r.t), apply_filter(r.tau_d, r.t, lp.filter), atol=0)
    np.testing.assert_allclose(filtered_runs([r], lp.filter)[0].tau_d, apply_filter(r.tau_d, r.t, lp.filter), atol=0)


def test_or_of_both_channels_finds_a_slow_push_sooner_and_a_sharp_one_as_soon(fitted):
    raw, lp = fitted
    slow_raw, slow_or, sharp_raw, sharp_or = [], [], [], []
    for seed in (20, 21, 22):
        # collision-free held-out runs: no event from either channel
        r, c = _run(seed)
        both = detect_multi([(raw, r.tau_d), (lp, r.tau_d)], r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
        assert not both.detected
        for push, out_raw, out_or in (((15.0, 0, 3.0, 0.5), slow_raw, slow_or),
                                      ((15.0, 0, 20.0, 0.02), sharp_raw, sharp_or)):
            r, c = _run(seed, push=push)
            a = raw.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)
            b = detect_multi([(raw, r.tau_d), (lp, r.tau_d)], r.t, qd=r.qd, qdd=r.qdd, command=c)
            assert a.detected and b.detected and b.first_time <= a.first_time  # the OR is never later
            out_raw.append(a.first_time - 15.0)
            out_or.append(b.first_time - 15.0)
            if push[3] > 0.1:
                assert b.events[0].channel == 1  # the slow push: the low-pass channel fires first
    # a 3 N*m push rising over 0.5 s against joint 1's rest bands (raw ~1.5 N*m, low-pass ~0.3):
    # the cosine rise reaches them at ~0.22 s and ~0.1 s (+ ~11 ms of filter delay)
    assert np.median(slow_or) < np.median(slow_raw) - 0.06
    assert max(slow_or) < 0.16
    # a sharp 20 N*m step: the raw channel, within a few samples, as without the low-pass one
    assert sharp_or == pytest.approx(sharp_raw, abs=1e-12) and max(sharp_or) < 0.01


def test_low_pass_channel_is_rest_only_and_keeps_it_through_json(fitted, tmp_path):
    from mbcd.detection import load_thresholds
    from mbcd.detection.multi import MultiThresholds

    raw, lp = fitted
    assert lp.rest_only.all() and not raw.rest_only.any()  # fitted without the raw channel: rest-only
    r, c = _run(5)
    lo, up = lp.bounds(r.qd, r.qdd)  # no bounds but the rest band, which needs the estimate
    assert np.all(np.isinf(lo) & (lo < 0)) and np.all(np.isinf(up) & (up > 0))
    lo, up, _, mode = lp.trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)
    moving = mode != 2
    assert moving.any() and np.all(np.isinf(up[moving])) and np.all(np.isfinite(up[~moving]))
    # a 30 N*m excursion while moving: beyond the motion bounds (the raw channel fires), not the
    # low-pass channel's business
    x = r.tau_d.copy()
    x[(r.t > 8.5) & (r.t < 8.7), 0] += 30.0
    assert raw.detect(x, r.t, qd=r.qd, qdd=r.qdd, command=c).first_time == pytest.approx(8.5, abs=0.002)
    assert not lp.detect(x, r.t, qd=r.qd, qdd=r.qdd, command=c).detected
    MultiThresholds([raw, lp], ["momentum", "momentum:low_pass=20"]).to_json(tmp_path / "thr.json")
    back = load_thresholds(tmp_path / "thr.json")
    assert [ch.rest_only.tolist() for ch in back.channels] == [[False, False], [True, True]]
    assert back.channels[1].to_dict()["rest_only"] is True  # every joint: one flag, as before
    assert back.channels[1].filter == lp.filter
    d = raw.to_dict()
    assert "rest_only" not in d  # files written before it read as before


def test_low_pass_channel_keeps_only_the_joints_whose_band_it_narrows():
    from mbcd.detection.standstill import LOW_PASS_MIN_NARROWING, as_low_pass_channel

    runs = [_run(k, name=f"w{k}", wander=0.1) for k in range(3)]
    kw = dict(commands=[c for _, c in runs], settling_time=SETTLING)
    raw = StandstillThresholds.fit([r for r, _ in runs], FC, **kw)
    full = fit_low_pass_channel([r for r, _ in runs], FC, **kw)
    ratio = full.rest_bound / raw.rest_bound
    # joint 1: white noise, the band shrinks to ~0.2 of the raw one; joint 2: the 0.1 N*m wander
    # (5 sigma of its noise) sets both bands, the filter hardly narrows it
    assert ratio[0] < 0.35 and ratio[1] > 0.7
    lp = fit_low_pass_channel([r for r, _ in runs], FC, raw=raw, **kw)
    assert lp.rest_bound[0] == pytest.approx(full.rest_bound[0]) and np.isinf(lp.rest_bound[1])
    assert lp.fit_info["low_pass_band_ratio"] == pytest.approx(ratio.tolist())
    assert lp.to_dict()["rest_bound"][1] is None  # JSON: null, no band
    # no joint narrowed enough: no channel
    assert as_low_pass_channel(fit_low_pass_channel([r for r, _ in runs], FC, **kw), raw,
                               min_narrowing=0.9 * ratio.min()) is None
    assert LOW_PASS_MIN_NARROWING == 0.5
    # held-out: the wandering joint at rest never fires the low-pass channel, a slow push on
    # joint 1 still fires it first
    r, c = _run(30, wander=0.1, push=(15.0, 0, 3.0, 0.5))
    res = detect_multi([(raw, r.tau_d), (lp, r.tau_d)], r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
    assert res.events[0].channel == 1 and 15.0 < res.first_time < 15.16 and len(res.events) == 1


def test_low_pass_channel_refuses_a_bad_cut_off():
    r, c = _run(1)
    with pytest.raises(InputError, match="cut-off"):
        fit_low_pass_channel([r], FC, 0.0, commands=[c], settling_time=SETTLING)
    with pytest.raises(InputError, match="Hz"):  # at or above Nyquist
        fit_low_pass_channel([r], FC, 600.0, commands=[c], settling_time=SETTLING)


def test_low_pass_channel_watches_the_motion_where_it_narrows_the_motion_band(tmp_path):
    """Per joint in motion (no holding torque, so no step at the motion's start and end, which
    the filter would smear into the motion): joint 1's motion band is white noise (the filter
    narrows it), joint 2's the 0.1 N*m wander (it does not): the low-pass channel keeps motion bounds on joint 1
    only, fitted with LOW_PASS_MOTION_MARGIN_FACTOR x the margin, and fires on an excursion in
    motion that stays inside the raw band; the per-joint flags survive JSON and the C++ rows."""
    from mbcd.detection import load_thresholds
    from mbcd.detection.standstill import LOW_PASS_MOTION_MARGIN_FACTOR, STANDSTILL_MARGIN, low_pass_margins
    from mbcd.io.control_files import standstill_rows

    runs = [_run(k, name=f"w{k}", wander=0.1, hold=False) for k in range(3)]
    kw = dict(commands=[c for _, c in runs], settling_time=SETTLING)
    raw = StandstillThresholds.fit([r for r, _ in runs], FC, **kw)
    lp = fit_low_pass_channel([r for r, _ in runs], FC, raw=raw, **kw)
    ratio = np.asarray(lp.fit_info["low_pass_motion_band_ratio"])
    assert ratio[0] < 0.5 < ratio[1]
    assert lp.rest_only.tolist() == [False, True]
    # the margins: motion x the factor, rest band unchanged
    assert low_pass_margins({}) == {"margin": LOW_PASS_MOTION_MARGIN_FACTOR * STANDSTILL_MARGIN,
                                    "rest_margin": STANDSTILL_MARGIN}
    assert lp.motion.margin == pytest.approx(LOW_PASS_MOTION_MARGIN_FACTOR * raw.margin)
    # an excursion while joint 1 moves: 1.5x the low-pass motion band, inside the raw one
    r, c = _run(9, wander=0.1, hold=False)
    amp = 1.5 * lp.motion.upper0[0]
    assert amp < 0.6 * raw.motion.upper0[0]
    x = r.tau_d.copy()
    x[(r.t > 9.0) & (r.t < 9.3), 0] += amp
    res = lp.detect(x, r.t, qd=r.qd, qdd=r.qdd, command=c)
    assert res.detected and 9.0 < res.first_time < 9.05 and res.events[0].first_joint == 0
    a = raw.detect(x, r.t, qd=r.qd, qdd=r.qdd, command=c)  # only a noise peak could take it there
    assert not a.detected or a.first_time > res.first_time
    # the same excursion on joint 2 (rest-only in this channel): its bounds are infinite in motion
    lo, up = lp.bounds(r.qd, r.qdd)
    assert np.all(np.isinf(up[:, 1])) and np.all(np.isfinite(up[:, 0]))
    d = lp.to_dict()
    assert d["rest_only"] == [False, True]
    lp.to_json(tmp_path / "lp.json")
    assert load_thresholds(tmp_path / "lp.json").rest_only.tolist() == [False, True]
    m = lp.motion
    rows = dict(standstill_rows(tmp_path / "x.txt", m.lower0, m.upper0, m.upper_coef, m.lower_coef,
                                reversal_velocity=m.reversal_velocity, rest_bound=lp.rest_bound,
                                rest_velocity=lp.rest_velocity, settle_time=lp.settle_time,
                                startup_time=lp.startup_time, baseline_time=lp.baseline_time,
                                drift_time=lp.drift_time, drift_gate=lp.drift_gate, rest_only=lp.rest_only))
    assert np.asarray(rows["rest_only"]).tolist() == [0.0, 1.0]
    with pytest.raises(InputError, match="rest_only has 3 entries"):
        StandstillThresholds(lp.motion, lp.rest_bound, rest_only=[True, False, True])
