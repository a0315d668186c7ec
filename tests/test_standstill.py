"""Standstill-aware thresholds (issue 11): the Python fit and JSON around the C++
StandstillDetector, on synthetic runs with known holds, noise and pushes, and on the real
UR10e push log (skipped with a message when ../shared is absent)."""
from __future__ import annotations

import numpy as np
import pytest

from mbcd.detection import Run, load_thresholds
from mbcd.detection.onsets import label_push_onsets
from mbcd.detection.standstill import StandstillThresholds, command_signal
from mbcd.errors import FitError, InputError

DT = 0.01  # s
FC = np.array([10.0, 2.0])  # N*m, Coulomb friction of the two joints


def _run(seed, T=20.0, move=(8.0, 10.0), hold=(7.0, -1.0), after=(-6.0, 0.5), noise=(0.2, 0.05), push=None,
         name="run"):
    """A two-joint run: at rest holding `hold` N*m (stiction), a motion of joint 1 between
    move[0] and move[1] s (tau_d ~ noise while moving), at rest again holding `after`; a
    command that ramps 20 ms before the motion; optional push (t0, joint, N*m, rise s)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, T, DT)
    N = t.size
    moving = (t >= move[0]) & (t < move[1])
    x = np.where(t < move[0], hold[0], after[0])[:, None] * [1, 0] + np.where(t < move[0], hold[1], after[1])[:, None] * [0, 1]
    x[moving] = 0.0
    x = x + rng.standard_normal((N, 2)) * noise
    qd = np.zeros((N, 2))
    qd[moving, 0] = 0.5
    cmd = np.zeros((N, 2))
    cmd[(t >= move[0] - 0.02) & (t < move[1]), 0] = 3.0
    if push is not None:
        t0, j, amp, rise = push
        s = np.clip((t - t0) / rise, 0, 1)
        x[:, j] += amp * (0.5 - 0.5 * np.cos(np.pi * s)) * (t >= t0)
    qdd = np.vstack([np.zeros((1, 2)), np.diff(qd, axis=0) / DT])
    return Run(x, t, qd, qdd, source=name), cmd


def _fit(runs, **kw):
    return StandstillThresholds.fit([r for r, _ in runs], FC, commands=[c for _, c in runs], settling_time=0.25,
                                    **kw)


def test_rest_band_is_the_margin_rule_on_settled_deviations():
    runs = [_run(k, name=f"r{k}") for k in range(4)]
    # without the settle gate: the rest time below is the arithmetic of the settle timers alone
    thr = _fit(runs, margin=0.2, settle_gate=0)
    # the rest band: (1 + margin) max |tau_d - baseline| over the settled rest samples; the
    # noise is N(0, 0.2) / N(0, 0.05) over ~64 s at rest, so the max is ~3.6-4.5 sigma
    mx = np.asarray(thr.fit_info["rest_max_deviation"])
    np.testing.assert_allclose(thr.rest_bound, 1.2 * mx, rtol=1e-12)
    assert 3.0 * 0.2 < mx[0] < 5.5 * 0.2 and 3.0 * 0.05 < mx[1] < 5.5 * 0.05
    # far below the friction band the motion bounds must leave at rest
    assert thr.rest_bound[0] < 0.15 * FC[0]
    assert thr.fit_info["rest_seconds"] == pytest.approx(4 * (20.0 - 2.0 - 0.35 - 1.0), abs=1.0)
    assert thr.uses_command and np.all(thr.command_tolerance >= 0.05)
    # with the gate and no noise floor, white noise beyond half the band of the low-passed
    # deviation (~3 sigma of tau_d - b with this margin) now and then restarts a settle timer: a
    # little less rest (test_settle_gate_noise_floor: the floor restores it)
    gated = _fit(runs, margin=0.2, settle_gate=0.5, gate_floor_factor=0)
    assert 0.8 * thr.fit_info["rest_seconds"] < gated.fit_info["rest_seconds"] < thr.fit_info["rest_seconds"]


def test_push_on_a_still_arm_found_at_its_onset_and_motion_is_quiet():
    thr = _fit([_run(k, name=f"r{k}") for k in range(4)])
    for seed in (10, 11, 12):
        # held-out collision-free: no event, though the held value jumps from 7 to -6 N*m across the motion
        r, c = _run(seed)
        assert not thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).detected
        # a 3 N*m push rising over 0.3 s on joint 1 at rest, far inside the +-10 N*m friction band
        r, c = _run(seed, push=(15.0, 0, 3.0, 0.3))
        res = thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)
        assert res.detected and 15.0 <= res.first_time <= 15.2
        assert res.events[0].first_joint == 0
    # the same push is invisible to the motion bounds alone (the friction-aware band at rest)
    m = thr.motion.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd)
    assert not m.detected


def test_without_command_a_commanded_start_is_a_false_alarm():
    """The command ends the rest before breakaway moves tau_d; a fit without it cannot tell."""
    def start(seed):
        r, c = _run(seed)
        x = r.tau_d.copy()
        k = int(round(8.0 / DT))
        x[k - 2:k, 0] -= 4.0  # breakaway: tau_d leaves the held value 2 samples before qd does
        return Run(x, r.t, r.qd, r.qdd, source=r.source), c
    runs = [_run(k) for k in range(4)]
    with_cmd = _fit(runs)
    no_cmd = StandstillThresholds.fit([r for r, _ in runs], FC, settling_time=0.25)
    assert not no_cmd.uses_command
    r, c = start(20)

    def at_start(res):  # events around the start of the motion at 8 s
        return [e.time for e in res.events if 7.9 <= e.time <= 8.1]
    assert not at_start(with_cmd.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True))
    assert at_start(no_cmd.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, rearm=True)) == [pytest.approx(7.98)]
    with pytest.raises(InputError, match="command"):
        with_cmd.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd)


def test_json_round_trip_detects_the_same(tmp_path):
    thr = _fit([_run(k) for k in range(3)], false_alarm_rate=None)
    p = tmp_path / "thr.json"
    thr.to_json(p)
    back = load_thresholds(p)
    assert isinstance(back, StandstillThresholds)
    np.testing.assert_array_equal(back.rest_bound, thr.rest_bound)
    r, c = _run(5, push=(15.0, 1, 0.6, 0.1))
    a = thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
    b = back.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
    assert [e.time for e in a.events] == [e.time for e in b.events] and a.detected
    # the per-sample C++ step gives the batch's first event
    det = back.detector()
    first = None
    for k in range(r.t.size):
        s = det.step(r.tau_d[k], r.qd[k], r.qdd[k], r.t[k], c[k])
        if str(s).endswith("DETECTED") and first is None:
            first = r.t[k]
    assert first == a.first_time


def test_fit_refuses_runs_that_never_hold_still():
    r, c = _run(1, move=(0.0, 20.0))
    with pytest.raises(FitError, match="hold still"):
        _fit([(r, c)])


def test_command_signal_prefers_target_current():
    class L:
        i_target = np.ones((3, 2))
        tau_target = np.zeros((3, 2))
        meta = {}
    np.testing.assert_array_equal(command_signal(L, [10.0, 2.0]), [[10.0, 2.0]] * 3)
    L.i_target = None
    np.testing.assert_array_equal(command_signal(L), np.zeros((3, 2)))


def test_real_push_on_still_ur10e(ur10e_data):
    """The real push log: onsets labelled from the current; thresholds fitted on the shared
    holds and moving runs find the first push after its onset and within 100 ms (measured 84 ms
    with the momentum observer L = 20 /s), never before it."""
    from mbcd.detection import causal_acceleration
    from mbcd.identification import identify
    from mbcd.io import read_ur31
    from mbcd.observers import make_observer
    from mbcd.robots import ur10e

    K = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
    model, _ = identify(ur10e(), read_ur31(ur10e_data / "identification_data/ur-20_02_10-30sec_12harm.csv",
                                           rows="635:3510", drive_gains=K), method="sdp", drive_gains=K)
    obs = make_observer("momentum", model.robot(), gain=20.0)
    runs, cmds = [], []
    files = [f"validation_data/ur-20_01_17-p{k}.csv" for k in range(1, 6)] + [
        "identification_data/ur-20_02_10-30sec_12harm.csv", "identification_data/ur-20_02_12-50sec_12harm.csv",
        "identification_data/ur-20_02_19_14harm50sec.csv"]
    for f in files:
        log = read_ur31(ur10e_data / f, drive_gains=K)
        k1 = log.t.size if "p" in f.split("-")[-1][:2] else int(np.argmax(np.linalg.norm(np.diff(log.qd, axis=0),
                                                                                         axis=1)))
        td = obs.run(log)[:k1]
        runs.append(Run(td, log.t[:k1], log.qd[:k1], causal_acceleration(log.t, log.qd)[:k1], source=f))
        cmds.append(command_signal(log, K)[:k1])
    thr = StandstillThresholds.fit(runs, model.friction["fc"], commands=cmds, settling_time=obs.settling_time)
    log = read_ur31(ur10e_data / "collision/ur-20_01_22-push_pose_2.csv", drive_gains=K)
    onsets = label_push_onsets(log.t, log.current * K)
    assert len(onsets) == 6  # six pushes by hand
    assert onsets[0].joint == 0 and 0.5 < onsets[0].time - log.t[0] < 0.6
    res = thr.detect(obs.run(log), log.t, qd=log.qd, qdd=causal_acceleration(log.t, log.qd),
                     command=command_signal(log, K))
    delay = res.first_time - onsets[0].time
    assert 0.0 <= delay <= 0.1, delay


# -- detection-time friction sign (issue 11: the observers' Coulomb term at rest) -------------
def _velocity_run(seed, sigma=(2e-4, 5e-4), T=20.0):
    """qd of _run (joint 1 moves 8-10 s, command ramps at 7.98 s) plus Gaussian noise ``sigma``
    rad/s everywhere; returns (run, command, settled-rest mask by construction)."""
    r, c = _run(seed, T=T)
    rng = np.random.default_rng(100 + seed)
    qd = r.qd + rng.standard_normal(r.qd.shape) * np.asarray(sigma)
    # settled rest: 1 s after the log start until the command changes (7.98 s), and 1 s after
    # the motion ends (10 s) until the end
    t = r.t
    mask = ((t >= 1.0) & (t < 7.98 - 1e-9)) | (t >= 11.0)
    return Run(r.tau_d, t, qd, r.qdd, source=r.source), c, mask


def test_rest_velocity_noise_and_derived_dead_band_from_the_settled_rest_samples():
    from mbcd.detection.standstill import DEAD_BAND_NOISE_FACTOR, detection_friction_sign, rest_velocity_noise

    sigma = np.array([2e-4, 5e-4])
    items = [_velocity_run(k, sigma) for k in range(3)]
    runs, cmds = [r for r, _, _ in items], [c for _, c, _ in items]
    st = rest_velocity_noise(runs, cmds, settle_time=1.0)
    ref = np.vstack([r.qd[m] for r, _, m in items])  # the samples at rest by construction
    np.testing.assert_allclose(st["rms"], np.sqrt(np.mean(ref ** 2, axis=0)), rtol=0.01)
    np.testing.assert_allclose(st["rms"], sigma, rtol=0.05)  # ~4800 samples: 1 % of sigma
    np.testing.assert_allclose(st["max"], np.abs(ref).max(axis=0), rtol=1e-12)
    assert st["seconds"] == pytest.approx(3 * (6.98 + 9.0), abs=0.1)
    keys = detection_friction_sign("dead_band", runs, cmds, settle_time=1.0)
    assert keys["friction_sign"] == "dead_band"
    np.testing.assert_allclose(keys["friction_sign_velocity"],
                               np.maximum(DEAD_BAND_NOISE_FACTOR * st["rms"], st["max"]), rtol=1e-12)
    # a Gaussian's largest of ~4800 samples is ~3.5-4.5 sigma: 5 sigma sets the band
    np.testing.assert_allclose(keys["friction_sign_velocity"], DEAD_BAND_NOISE_FACTOR * st["rms"], rtol=1e-12)
    # without the command, the samples after the command changed (7.98-8 s) count as rest too
    assert rest_velocity_noise(runs, settle_time=1.0)["seconds"] > st["seconds"]
    assert detection_friction_sign("model", runs) is None
    assert detection_friction_sign("smooth", runs, velocity=0.02) == {
        "friction_sign": "smooth", "friction_sign_velocity": [0.02]}
    with pytest.raises(InputError, match="velocity"):
        detection_friction_sign("smooth", runs)
    with pytest.raises(InputError, match="expected one of"):
        detection_friction_sign("stribeck", runs)
    moving, c = _run(1, move=(0.0, 20.0))
    with pytest.raises(InputError, match="no settled rest"):
        detection_friction_sign("dead_band", [moving], [c])


def test_friction_robot_applies_the_sign_to_a_copy_and_the_observer_uses_it():
    from mbcd.observers import make_observer
    from mbcd.robots import ur10e
    from mbcd.sim.truth import default_truth
    from mbcd.workflow.channels import friction_robot, make_channel_observer

    r = default_truth(ur10e()).robot  # the paper's friction, Coulomb sign tanh(qd / 0.01)
    assert r.friction_sign == "smooth"
    p = r.parameters
    fv, fc, fo = np.asarray(p["fv"]), np.asarray(p.coulomb), np.asarray(p["fo"])
    qd = np.full(6, 0.002)  # rad/s, inside a 0.003 rad/s dead band
    before = r.friction(qd)
    db = friction_robot(r, {"friction_sign": "dead_band", "friction_sign_velocity": [0.003] * 6})
    np.testing.assert_allclose(db.friction(qd), fv * qd + fo, atol=1e-12)  # no Coulomb term inside the band
    np.testing.assert_allclose(db.friction(2 * qd), fv * 2 * qd + fc + fo, atol=1e-12)  # the sign beyond it
    np.testing.assert_array_equal(r.friction(qd), before)  # the original keeps its own sign
    assert friction_robot(r, {"gain": 30.0}) is r
    # the channel's observer runs on the copy: the same estimate as an observer built on it
    rng = np.random.default_rng(3)
    N, dt, L, sig = 3000, 0.002, 30.0, 1e-3
    t = np.arange(N) * dt
    q = np.tile([0.1, -1.2, 1.0, -1.4, -1.6, 0.0], (N, 1))
    qdm = rng.standard_normal((N, 6)) * sig  # a still arm's measured velocity: noise only
    tau = r.gravity(q) + rng.standard_normal((N, 6)) * 0.1
    band = {"friction_sign": "dead_band", "friction_sign_velocity": [6 * sig] * 6}  # no sample beyond it
    tuning = {"gain": L, **band}
    a = make_channel_observer("momentum", r, tuning).run(q, qdm, tau, t)
    b = make_observer("momentum", friction_robot(r, band), gain=L).run(q, qdm, tau, t)
    c = make_observer("momentum", r, gain=L).run(q, qdm, tau, t)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # with the model's sign the estimate follows fc tanh(qd / 0.01) of the noise through the
    # observer's first-order filter (gain a = L dt: std ratio sqrt(a / (2 - a))); the dead band
    # removes exactly that
    a_ = L * dt
    want = fc * np.tanh(qdm / 0.01).std(axis=0) * np.sqrt(a_ / (2 - a_))
    ratio = (a - c)[200:].std(axis=0) / want  # ~170 independent samples: ~6 % scatter per joint
    assert np.all(np.abs(ratio - 1) < 0.25) and 0.85 < ratio.mean() < 1.05, ratio
    with pytest.raises(InputError, match="friction sign"):
        friction_robot(r, {"friction_sign": "stribeck"})


# -- the creep rule (issue 11: settled means the arm has stopped creeping) ---------------------
# (the settle gate off: these tests isolate the creep rule)
def _quantised_rest_noise(r, seed, quantum=1e-4):
    """qd of ``r`` with a quantised velocity's rest noise: +-1 quantum on ~10 % of the samples,
    one 2-quantum reading at 5 s (the largest), as the UR's qd at settled rest."""
    rng = np.random.default_rng(200 + seed)
    qd = r.qd.copy()
    hit = rng.random(qd.shape) < 0.1
    qd[hit] += quantum * rng.choice([-1.0, 1.0], size=int(hit.sum()))
    qd[int(round(5.0 / DT)), 0] = 2 * quantum
    return Run(r.tau_d, r.t, qd, r.qdd, source=r.source)


def _creeping_start(seed, rate=6.0, creep_end=0.6, push=None):
    """A held-out run that starts while the arm still relaxes: joint 1 creeps at 8e-4 rad/s
    (below rest_velocity 0.01) for ``creep_end`` s while its estimate rises by ``rate`` N*m/s
    from 5 N*m, then holds."""
    r, c = _run(seed, hold=(5.0, -1.0), push=push)
    x, qd = r.tau_d.copy(), _quantised_rest_noise(r, seed).qd
    x[:, 0] += rate * np.minimum(r.t, creep_end) * (r.t < 8.0)  # the hold before the motion at 8 s
    qd[r.t < creep_end, 0] = 8e-4
    return Run(x, r.t, qd, r.qdd, source=r.source), c


def test_creep_velocity_fitted_from_the_settled_rest_velocity():
    from mbcd.detection.standstill import DEFAULT_CREEP_FACTOR, creep_velocity_from_noise

    runs = [(_quantised_rest_noise(r, k), c) for k, (r, c) in enumerate(_run(k, name=f"r{k}") for k in range(4))]
    thr = _fit(runs, settle_gate=0)
    # the settled arm's ceiling over the settled rest samples by construction (1 s after the
    # start until the command ramps at 7.98 s, 1 s after the motion ends at 10 s): the larger of
    # 5 x the RMS (~1.6e-4: 10 % of the samples read one quantum) and the largest reading (2e-4
    # on joint 1); creep velocity = 1.5 x that
    t = runs[0][0].t
    mask = ((t >= 1.0) & (t < 7.98 - 1e-9)) | (t >= 11.0)
    Q = np.vstack([r.qd[mask] for r, _ in runs])
    ceiling = np.maximum(5 * np.sqrt(np.mean(Q ** 2, axis=0)), np.abs(Q).max(axis=0))
    assert ceiling[0] == 2e-4 and 1.4e-4 < ceiling[1] < 1.8e-4
    assert thr.uses_creep and thr.fit_info["creep_factor"] == DEFAULT_CREEP_FACTOR
    np.testing.assert_allclose(thr.creep_velocity, DEFAULT_CREEP_FACTOR * ceiling, rtol=0.02)
    off = _fit(runs, creep_factor=None, settle_gate=0)
    assert off.creep_velocity is None and not off.uses_creep and off.fit_info["creep_factor"] is None
    # a joint that read exactly 0 at every settled sample takes the other joints' ceiling; the cap
    stats = {"rms": np.array([1e-5, 0.0]), "max": np.array([3e-4, 0.0]), "seconds": 10.0}
    np.testing.assert_allclose(creep_velocity_from_noise(stats, 2.0), [6e-4, 6e-4])
    np.testing.assert_allclose(creep_velocity_from_noise(stats, 100.0, rest_velocity=0.01), [0.01, 0.01])
    assert creep_velocity_from_noise(stats, 0) is None and creep_velocity_from_noise({**stats, "seconds": 0}) is None
    # the runs' velocity reads exactly 0 at rest (no evidence of the noise): no creep rule
    assert _fit([_run(k) for k in range(3)]).creep_velocity is None


def test_creep_at_start_delays_the_baseline_and_removes_the_false_alarm():
    """A log that starts while the arm still creeps: without the rule the baseline is captured
    startup_time s after the start, mid-relaxation, and the relaxation crosses the rest band; with
    it the baseline waits until the creep stops and a later push is still found at its onset."""
    runs = [(_quantised_rest_noise(r, k), c) for k, (r, c) in enumerate(_run(k, name=f"r{k}") for k in range(4))]
    with_creep, without = _fit(runs, settle_gate=0), _fit(runs, creep_factor=None, settle_gate=0)
    np.testing.assert_allclose(with_creep.rest_bound, without.rest_bound, rtol=0.05)  # no creep in the fit runs
    r, c = _creeping_start(30)
    early = without.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
    assert early.detected and early.first_time < 1.0  # the 3.6 N*m relaxation after a baseline at 0.35 s
    assert not with_creep.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).detected
    mode = with_creep.trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)[3]
    first_rest = r.t[np.flatnonzero(mode == 2)[0]]
    # settled startup_time (0.25 + 0.1 s) after the last creeping sample (0.59 s)
    assert first_rest == pytest.approx(0.59 + with_creep.startup_time, abs=DT + 1e-9)
    # a creep-free start captures at startup_time, as without the rule
    r0, c0 = runs[0]
    m0 = with_creep.trace(r0.tau_d, r0.t, qd=r0.qd, qdd=r0.qdd, command=c0)[3]
    m1 = without.trace(r0.tau_d, r0.t, qd=r0.qd, qdd=r0.qdd, command=c0)[3]
    assert np.flatnonzero(m0 == 2)[0] == np.flatnonzero(m1 == 2)[0]
    # a 3 N*m push at 15 s, after the creeping start: found at its onset
    r, c = _creeping_start(31, push=(15.0, 0, 3.0, 0.3))
    res = with_creep.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)
    assert res.detected and 15.0 <= res.first_time <= 15.2


def test_creep_velocity_json_round_trip_and_old_files_read_as_off(tmp_path):
    import json

    runs = [(_quantised_rest_noise(r, k), c) for k, (r, c) in enumerate(_run(k, name=f"r{k}") for k in range(3))]
    thr = _fit(runs, settle_gate=0)
    p = tmp_path / "thr.json"
    thr.to_json(p)
    back = load_thresholds(p)
    np.testing.assert_array_equal(back.creep_velocity, thr.creep_velocity)
    r, c = _creeping_start(40)
    a = thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
    assert [e.time for e in a.events] == [e.time for e in back.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c,
                                                                      rearm=True).events]
    # a file written before the rule (no creep_velocity key) loads with the rule off
    d = json.loads(p.read_text())
    del d["creep_velocity"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(d))
    o = load_thresholds(old)
    assert o.creep_velocity is None and not o.uses_creep
    off = StandstillThresholds(thr.motion, thr.rest_bound, command_tolerance=thr.command_tolerance,
                               settle_time=thr.settle_time, startup_time=thr.startup_time,
                               min_duration=thr.min_duration)
    ev_old = o.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).events
    ev_off = off.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).events
    assert [e.time for e in ev_old] == [e.time for e in ev_off] and ev_old  # the creeping start's alarm
    with pytest.raises(InputError, match="creep_velocity"):
        StandstillThresholds(thr.motion, thr.rest_bound, creep_velocity=[-1e-4, 1e-4])


def test_fused_detector_of_the_monitor_keeps_the_creep_rule():
    """The live monitor steps a C++ MultiDetector built from each channel's ``channel()``
    (mbcd.workflow.monitor): its config carries the creep velocity, so on a creeping start it
    stays quiet like the batch path, and a config without it raises the start-up alarm."""
    from mbcd import _core

    runs = [(_quantised_rest_noise(r, k), c) for k, (r, c) in enumerate(_run(k, name=f"r{k}") for k in range(4))]
    thr, off = _fit(runs, settle_gate=0), _fit(runs, creep_factor=None, settle_gate=0)
    r, c = _creeping_start(50)
    for th in (thr, off):
        multi = _core.MultiDetector([th.channel()])
        first = None
        for k in range(r.t.size):
            s = multi.step(r.tau_d[k][None, :], r.qd[k], r.qdd[k], r.t[k], c[k])
            if str(s).endswith("DETECTED"):
                first = r.t[k]
                break
        batch = th.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)
        assert first == batch.first_time
        assert (first is None) == (th is thr)


def test_fit_options_creep_factor_is_checked():
    from mbcd.workflow.schemes import FitOptions

    FitOptions(scheme="standstill", creep_factor=0.0).check()
    FitOptions(scheme="auto", creep_factor=2.0).check()
    with pytest.raises(InputError, match="creep_factor"):
        FitOptions(scheme="standstill", creep_factor=-1.0).check()
    with pytest.raises(InputError, match="--creep-factor tune the standstill scheme"):
        FitOptions(scheme="friction-aware", creep_factor=1.5).check()


# -- the settle gate (issue 11: settled means the estimate has stopped changing) --------------
def _ramping_start(seed, rate=20.0, ramp_end=0.6, push=None, start=-5.0):
    """A held-out run that starts while joint 1's estimate still moves with qd = 0 (the holding
    current relaxing at a log start; the creep rule sees nothing): +``rate`` N*m/s from ``start``
    N*m for ``ramp_end`` s (to 7 N*m by default, within the friction-aware motion bounds), then it
    holds."""
    r, c = _run(seed, hold=(start, -1.0), push=push)
    x = r.tau_d.copy()
    x[:, 0] += rate * np.minimum(r.t, ramp_end) * (r.t < 8.0)
    return Run(x, r.t, r.qd, r.qdd, source=r.source), c


def test_settle_gate_at_start_delays_the_baseline_and_removes_the_false_alarm():
    """Without the gate the baseline is captured startup_time s after the start, mid-ramp, and the
    rest of the ramp crosses the band; with it the settle timer restarts while |tau_d - b| >
    settle_gate * rest_bound, so the baseline is captured startup_time s after the ramp; a push
    afterwards is found at its onset. Without the noise floor (the gate alone; this ramp's lag,
    0.8 N*m, is ~5 sigma of this white noise, under a 6-sigma floor: test_settle_gate_noise_floor)."""
    runs = [_run(k, name=f"r{k}") for k in range(4)]
    gated, off = _fit(runs, settle_gate=0.5, gate_floor_factor=0), _fit(runs, settle_gate=0)
    assert gated.uses_settle_gate and gated.settle_gate == 0.5 and not off.uses_settle_gate
    # the fit runs start settled (noise only): the band hardly changes with the gate
    np.testing.assert_allclose(gated.rest_bound, off.rest_bound, rtol=0.1)
    assert gated.fit_info["rest_bound_passes"][0] == pytest.approx(off.rest_bound.tolist(), rel=1e-12)
    assert len(gated.fit_info["rest_bound_passes"]) == 2 and off.fit_info["settle_gate"] is None
    assert gated.settle_gate_floor is None and gated.fit_info["gate_floor_factor"] is None
    r, c = _ramping_start(60)
    early = off.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True)
    assert early.detected and early.first_time < 1.0
    assert not gated.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).detected
    # independent reference: the low-pass of the noise-free ramp lags it by 4 * 0.2 = 0.8 N*m after
    # each update (a = dt / baseline_time = 0.2), more than the gate (~0.6 N*m), until ~0.62 s
    g = 0.5 * gated.rest_bound[0]
    tt = np.arange(0, 2.0, DT)
    x = -5.0 + 20.0 * np.minimum(tt, 0.6)
    b, last = x[0], 0.0
    for k in range(1, tt.size):
        b += 0.2 * (x[k] - b)
        if abs(x[k] - b) > g:
            last = tt[k]
    assert 0.59 < last < 0.66
    mode = gated.trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)[3]
    first_rest = r.t[np.flatnonzero(mode == 2)[0]]
    assert first_rest == pytest.approx(last + gated.startup_time, abs=0.05)  # noise may trip it a sample later
    # a stable start captures at startup_time, as without the gate
    r0, c0 = runs[0]
    m0 = gated.trace(r0.tau_d, r0.t, qd=r0.qd, qdd=r0.qdd, command=c0)[3]
    m1 = off.trace(r0.tau_d, r0.t, qd=r0.qd, qdd=r0.qdd, command=c0)[3]
    assert np.flatnonzero(m0 == 2)[0] == np.flatnonzero(m1 == 2)[0]
    # a 3 N*m push at 15 s, after the ramping start: found at its onset
    r, c = _ramping_start(61, push=(15.0, 0, 3.0, 0.3))
    res = gated.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)
    assert res.detected and 15.0 <= res.first_time <= 15.2


def test_settle_gate_json_round_trip_and_old_files_read_as_off(tmp_path):
    import json

    thr = _fit([_run(k, name=f"r{k}") for k in range(3)], settle_gate=0.5, gate_floor_factor=6.0)
    assert thr.settle_gate_floor is not None
    p = tmp_path / "thr.json"
    thr.to_json(p)
    back = load_thresholds(p)
    assert back.settle_gate == 0.5
    np.testing.assert_array_equal(back.settle_gate_floor, thr.settle_gate_floor)
    r, c = _ramping_start(70, rate=30.0, start=-8.0)  # lag 1.2 N*m: above the floor (~1.0)
    ev = [e.time for e in thr.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).events]
    assert ev == [e.time for e in back.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).events]
    # a file written before the noise floor (settle_gate, no settle_gate_floor) reads as no floor
    d = json.loads(p.read_text())
    del d["settle_gate_floor"]
    nf = tmp_path / "nofloor.json"
    nf.write_text(json.dumps(d))
    o = load_thresholds(nf)
    assert o.settle_gate == 0.5 and o.settle_gate_floor is None and o.detector().settle_gate_floor is None
    # a file written before the gate (no settle_gate key) loads with it off: the start-up alarm
    del d["settle_gate"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(d))
    o = load_thresholds(old)
    assert o.settle_gate == 0.0 and not o.uses_settle_gate
    ev_old = [e.time for e in o.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).events]
    assert ev_old and ev_old[0] < 1.0 and not ev
    # off is not written (an ungated fit reads as before), nor is its floor
    d0 = _fit([_run(k) for k in range(3)], settle_gate=0).to_dict()
    assert "settle_gate" not in d0 and "settle_gate_floor" not in d0
    for bad in (-0.5, float("nan")):
        with pytest.raises(InputError, match="settle_gate"):
            StandstillThresholds(thr.motion, thr.rest_bound, settle_gate=bad)
    for bad in ([-0.1, 0.1], [0.1, float("nan")], [0.1, 0.1, 0.1]):
        with pytest.raises(InputError, match="settle_gate_floor"):
            StandstillThresholds(thr.motion, thr.rest_bound, settle_gate=0.5, settle_gate_floor=bad)
    with pytest.raises(InputError, match="gate_floor_factor"):
        _fit([_run(k) for k in range(3)], settle_gate=0.5, gate_floor_factor=-1.0)


def test_settle_gate_noise_floor_is_k_sigma_and_keeps_noise_from_restarting():
    """The floor is k x the at-rest sigma of tau_d - (its baseline_time low-pass): for white noise
    N(0, s) and a = dt / baseline_time = 0.2 that quantity is (1 - a)(x_k - b_{k-1}), of std
    s (1 - a) sqrt(2 / (2 - a)) = 0.843 s (0.169 and 0.042 N*m here). With the gate and a margin of
    0.2 (half the band ~2.8 of those sigma) the noise restarts settle timers: less rest in the fit,
    later captures on held-out runs; a 6-sigma floor undoes both exactly (white noise beyond 6
    sigma: ~2e-9 per sample), while a ramp whose low-pass lag (1.2 N*m at 30 N*m/s) is above the
    floor is still gated: no start-up false alarm."""
    from mbcd.detection.standstill import DEFAULT_SETTLE_GATE_FLOOR, gate_deviation

    runs = [_run(k, name=f"r{k}") for k in range(4)]
    off = _fit(runs, margin=0.2, settle_gate=0)
    bare = _fit(runs, margin=0.2, settle_gate=0.5, gate_floor_factor=0)
    floored = _fit(runs, margin=0.2, settle_gate=0.5, gate_floor_factor=6.0)
    sigma = np.asarray(floored.fit_info["rest_noise_sigma"])
    np.testing.assert_allclose(sigma, 0.8433 * np.array([0.2, 0.05]), rtol=0.05)
    np.testing.assert_allclose(floored.settle_gate_floor, 6.0 * sigma, rtol=1e-12)
    assert floored.fit_info["gate_floor_factor"] == 6.0
    # the floor is above half the band (the case it is for) and so sets the gate
    assert np.all(floored.settle_gate_floor > 0.5 * floored.rest_bound)
    # gate_deviation is the detector's own recursion (b_0 = x_0, b_k = b_{k-1} + a (x_k - b_{k-1}))
    r0 = runs[0][0]
    b, ref = r0.tau_d[0].copy(), np.zeros_like(r0.tau_d)
    for k in range(r0.t.size):
        b += 0.2 * (r0.tau_d[k] - b)
        ref[k] = r0.tau_d[k] - b
    np.testing.assert_allclose(gate_deviation(r0.tau_d, r0.t, 0.05), ref, atol=1e-12)
    # rest time of the fit: the bare gate loses some to noise; the floor gives all of it back
    assert bare.fit_info["rest_seconds"] < off.fit_info["rest_seconds"] - 1.0
    assert floored.fit_info["rest_seconds"] == pytest.approx(off.fit_info["rest_seconds"], abs=1.5 * DT)
    # held-out noise-only runs: first capture as without the gate; the bare gate is later on some
    late = 0
    for seed in range(10, 16):
        r, c = _run(seed)
        first = [r.t[np.flatnonzero(thr.trace(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c)[3] == 2)[0]]
                 for thr in (off, bare, floored)]
        assert first[2] == first[0]
        late += first[1] > first[0]
    assert late >= 1
    # a faster relaxation at the start (lag above the floor): gated, no false alarm; without: one
    r, c = _ramping_start(60, rate=30.0, start=-8.0)
    assert off.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).first_time < 0.5
    assert not floored.detect(r.tau_d, r.t, qd=r.qd, qdd=r.qdd, command=c, rearm=True).detected
    assert DEFAULT_SETTLE_GATE_FLOOR > 0


def test_fit_options_settle_gate_is_checked():
    from mbcd.workflow.schemes import FitOptions

    FitOptions(scheme="standstill", settle_gate=0.0).check()
    FitOptions(scheme="auto", settle_gate=0.5).check()
    for bad in (-0.5, float("inf"), float("nan")):
        with pytest.raises(InputError, match="settle_gate"):
            FitOptions(scheme="standstill", settle_gate=bad).check()
        with pytest.raises(InputError, match="gate_floor_factor"):
            FitOptions(scheme="standstill", gate_floor_factor=bad).check()
    FitOptions(scheme="standstill", gate_floor_factor=4.0).check()
    with pytest.raises(InputError, match="--gate-floor tune the standstill scheme"):
        FitOptions(scheme="static", gate_floor_factor=4.0).check()
    with pytest.raises(InputError, match="--settle-gate tune the standstill scheme"):
        FitOptions(scheme="friction-aware", settle_gate=0.5).check()
