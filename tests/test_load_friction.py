"""Load-dependent friction mu |tau| s(qd) (issue 14; Model docs in cpp/include/mbcd/model.hpp).

- the core: inverse dynamics solves tau = x + mu |tau| s exactly; friction_at_torque is
  F(qd) + mu |tau| s with the model's sign (checked against the offline model_sign for the three
  sign kinds); rigid_body_torque is the torque of the same arm without friction; bad mu is
  refused naming the joint;
- the observers subtract the term at their measured tau: on exact data of a model with mu, that
  model's momentum observer and NDOB estimate ~0, the model without mu estimates the term;
- identification: exact data of a truth with mu on joints 2-3 give mu back (OLS and SDP), the
  gravity rule picks joints 2-3 of the UR10e, and the fit is better than without the term;
- the payload fit with an arm that has mu: exact loaded data give the 10 payload parameters;
- JSON round trip, the arm hash (unchanged without mu, changed by mu);
- the real UR10e (skips without ../shared): mu fitted on 30sec_12harm transfers to the loaded
  14harm50secLoad run: loaded RMS / unloaded twin RMS <= 1.15 (measured 1.07; 1.22 without mu).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mbcd.detection import parameters_hash
from mbcd.errors import ModelError
from mbcd.identification import IdentifiedModel, compute_base_parameters, identify, identify_payload, validate
from mbcd.identification.friction import load_friction_joints, model_sign
from mbcd.identification.payload import PayloadParameters
from mbcd.io import Log
from mbcd.observers import MomentumObserver, NonlinearDisturbanceObserver
from mbcd.robots import ur10e

MU = np.array([0.0, 0.08, 0.06, 0.0, 0.0, 0.0])
K = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "ur10e" / "identification_data"


#: friction of the real UR10e's order (fv N*m*s/rad, fc N*m, fo N*m per joint)
FRICTION = np.array([[8.0, 12.0, 0.3], [9.0, 13.0, -0.5], [5.0, 5.4, 0.2], [1.5, 2.0, 0.1], [1.5, 2.8, 0.0],
                     [1.5, 2.4, 0.1]])


def _arm():
    r = ur10e()
    p = r.parameters.vector.reshape(6, 14).copy()
    p[:, 11:14] = FRICTION
    return r.with_parameters(p.reshape(-1))


def _robot(mu=MU, sign=("smooth", 0.002)):
    r = _arm()
    r.set_friction_sign(*sign)
    if mu is not None:
        r.set_load_friction(mu)
    return r


def _swing(duration=20.0, rate=500.0, seed=3):
    """Smooth multi-sine motion of every joint around a pose where joints 2-3 carry gravity."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / rate)
    q0 = np.array([0.0, -1.2, 1.2, -1.57, 1.57, 0.0])
    q, qd, qdd = np.tile(q0, (t.size, 1)), np.zeros((t.size, 6)), np.zeros((t.size, 6))
    for k in (1, 2, 3, 5):
        w = 2 * np.pi * k / duration * 2
        a = rng.uniform(-0.5, 0.5, 6) / k
        ph = rng.uniform(0, 2 * np.pi, 6)
        q += a * np.sin(w * t[:, None] + ph)
        qd += a * w * np.cos(w * t[:, None] + ph)
        qdd -= a * w * w * np.sin(w * t[:, None] + ph)
    return t, q, qd, qdd


# ----------------------------------------------------------------------------- core
@pytest.mark.parametrize("sign", [("smooth", 0.002), ("exact", 0.0), ("dead_band", 0.003)])
def test_inverse_dynamics_solves_the_implicit_equation(sign):
    r, r0 = _robot(sign=sign), _robot(None, sign=sign)
    _, q, qd, qdd = _swing(duration=2.0)
    tau, x = r.inverse_dynamics(q, qd, qdd), r0.inverse_dynamics(q, qd, qdd)
    s = model_sign(r, qd)
    # tau = x + mu |tau| s, to rounding; and the term is not negligible (tens of N*m * 0.08)
    assert np.max(np.abs(tau - MU * np.abs(tau) * s - x)) < 1e-9
    assert np.max(np.abs(tau - x)[:, 1]) > 2.0
    # the sign helper is the core's: friction_at_torque - friction = mu |tau| s
    assert np.allclose(r.friction_at_torque(qd, tau) - r.friction(qd), MU * np.abs(tau) * s, atol=1e-12)
    # one sample = the batch
    assert np.allclose(r.inverse_dynamics(q[7], qd[7], qdd[7]), tau[7], atol=1e-12)
    assert np.allclose(r.friction_at_torque(qd[7], tau[7]), r.friction_at_torque(qd, tau)[7], atol=1e-12)


def test_rigid_body_torque_is_the_arm_without_friction():
    r = _robot()
    p = r.parameters.vector.copy().reshape(6, 14)
    p[:, 11:14] = 0.0  # fv fc fo
    bare = ur10e().with_parameters(p.reshape(-1))
    _, q, qd, qdd = _swing(duration=1.0)
    assert np.allclose(r.rigid_body_torque(q, qd, qdd), bare.inverse_dynamics(q, qd, qdd), atol=1e-9)


def test_bad_mu_is_refused_naming_the_joint():
    r = ur10e()
    with pytest.raises(ModelError, match="shoulder_lift_joint.*0 <= mu < 1"):
        r.set_load_friction([0, 1.0, 0, 0, 0, 0])
    with pytest.raises(ModelError, match="0 <= mu < 1"):
        r.set_load_friction([0, 0, -0.1, 0, 0, 0])
    with pytest.raises(ModelError, match="expected 6"):
        r.set_load_friction(np.zeros(5))
    assert r.load_friction is None  # unchanged
    r.set_load_friction(MU)
    r.clear_load_friction()
    assert r.load_friction is None


# ----------------------------------------------------------------------------- observers
@pytest.mark.parametrize("make", [lambda r: MomentumObserver(r, gain=50.0),
                                  lambda r: NonlinearDisturbanceObserver(r, beta=50.0)], ids=["momentum", "ndob"])
def test_observers_subtract_the_term_at_the_measured_torque(make):
    r, r0 = _robot(), _robot(None)
    t, q, qd, qdd = _swing(duration=6.0, rate=1000.0)
    tau = r.inverse_dynamics(q, qd, qdd)
    term = tau - r0.inverse_dynamics(q, qd, qdd)  # mu |tau| s
    late = t > 1.0
    own = make(r).run(q, qd, tau, t)
    other = make(r0).run(q, qd, tau, t)
    big = np.max(np.abs(term[late, 1]))
    assert big > 2.0
    # the model with mu sees no disturbance; the model without it sees the term as an external
    # torque -mu |tau| s (tau + tau_ext = model), through its 20 ms lag
    assert np.max(np.abs(own[late])) < 0.03 * big
    assert np.corrcoef(other[late, 1], -term[late, 1])[0, 1] > 0.9
    assert 0.7 < np.std(other[late, 1]) / np.std(term[late, 1]) < 1.1


# ----------------------------------------------------------------------------- identification
def _log_of(robot, noise=0.0, noise_seed=0, **kw):
    t, q, qd, qdd = _swing(**kw)
    tau = robot.inverse_dynamics(q, qd, qdd)
    tau = tau + noise * np.random.default_rng(noise_seed).standard_normal(tau.shape)
    return Log(t=t, q=q, qd=qd, tau=tau, meta={"source": "synthetic"})


#: a sign smooth enough that the zero-phase filter of identification does not smear its switch
#: (with 0.002 rad/s the filtered torque's Coulomb steps at reversals, not the fit, limit mu)
SMOOTH = ("smooth", 0.05)


@pytest.mark.parametrize("method", ["ols", "sdp"])
def test_identify_recovers_mu_on_the_gravity_joints(method):
    truth = _robot(sign=SMOOTH)
    log = _log_of(truth, noise=0.2)
    model, fit = identify(ur10e(), log, method=method, friction_sign="smooth", friction_sign_velocity=SMOOTH[1],
                          processing={"cutoff": 20.0})
    assert model.meta["load_friction"]["joints"] == [2, 3]
    assert np.allclose(model.load_friction, MU, atol=0.006), model.load_friction
    off, fit0 = identify(ur10e(), log, method=method, friction_sign="smooth", friction_sign_velocity=SMOOTH[1],
                         processing={"cutoff": 20.0}, load_friction=False)
    assert off.load_friction is None and "load_friction" not in off.meta
    # the term explains what a constant fc cannot: joints 2-3 fit at least 2x better
    assert np.all(fit.residual_rms[1:3] < 0.5 * fit0.residual_rms[1:3]), (fit.residual_rms, fit0.residual_rms)
    # and the model reproduces the truth's torque on another motion
    other = _log_of(truth, seed=11)
    on_rms, off_rms = (validate(m, other, current="filtered").rms for m in (model, off))
    assert np.all(on_rms[1:3] < 0.6 * off_rms[1:3]), (on_rms, off_rms)


def test_no_term_where_the_data_have_none():
    """A truth without the term: mu would only absorb noise (RMS gain < 2 %, threshold 10 %), so
    none is kept and the model is the linear one."""
    log = _log_of(_robot(None, sign=SMOOTH), noise=0.2)
    model, _ = identify(ur10e(), log, method="ols", friction_sign="smooth", friction_sign_velocity=SMOOTH[1],
                        processing={"cutoff": 20.0})
    assert model.load_friction is None
    gains = [g for g in model.meta["load_friction"]["rms_gain"] if g is not None]
    assert model.meta["load_friction"]["joints"] == [2, 3] and max(gains) < 0.02, gains


def test_gravity_rule_and_explicit_joints():
    g = np.array([[0.0, 100.0, 30.0, 3.0, 1.0, 0.1]])
    fc = np.array([12.0, 13.0, 5.0, 2.0, 2.8, 2.4])
    assert load_friction_joints(g, fc) == [1, 2]
    assert load_friction_joints(g, fc, ratio=1.0) == [1, 2, 3]
    log = _log_of(_robot(), duration=10.0)
    model, _ = identify(ur10e(), log, method="ols", load_friction_joints=[1], processing={"cutoff": 20.0})
    assert model.meta["load_friction"]["joints"] == [2] and model.load_friction[2] == 0.0
    # no joint asked for (or none passing the rule): no term, and no failure
    none, _ = identify(ur10e(), log, method="ols", load_friction_joints=[], processing={"cutoff": 20.0})
    assert none.load_friction is None and none.meta["load_friction"]["joints"] == []


# ----------------------------------------------------------------------------- payload, JSON, hash
def _arm_model(mu):
    r = _arm()
    b = compute_base_parameters(r)
    return IdentifiedModel.from_standard(r, r.parameters.vector, method="truth", base_set=b, drive_gains=K,
                                         friction_sign_velocity=0.002, load_friction=mu)


def test_payload_fit_with_load_friction_in_the_arm():
    arm = _arm_model(MU)
    truth = PayloadParameters.from_physical(4.0, (0.03, -0.02, 0.08), np.diag([0.02, 0.015, 0.01]))
    t, q, qd, qdd = _swing(duration=20.0, rate=200.0)
    tau = arm.with_payload(truth).robot().inverse_dynamics(q, qd, qdd)
    log = Log(t=t, q=q, qd=qd, current=tau / K, meta={"source": "synthetic"})
    loaded, fit = identify_payload(arm, log, processing={"cutoff": 20.0})
    assert fit.mass == pytest.approx(4.0, rel=3e-3)
    assert np.allclose(fit.com, (0.03, -0.02, 0.08), atol=1e-3)
    # the loaded model carries the arm's mu and fits the data as well as the truth does (the
    # RMS of both is the zero-phase filter's smearing of the Coulomb steps at reversals)
    assert np.array_equal(loaded.robot().load_friction, MU)
    own, ref = (validate(m, log, current="filtered").rms for m in (loaded, arm.with_payload(truth)))
    assert np.all(own <= 1.01 * ref + 0.01), (own, ref)


def test_json_round_trip_and_hash(tmp_path):
    plain, with_mu = _arm_model(None), _arm_model(MU)
    assert plain.arm_parameters_hash() == parameters_hash(plain.standard)  # old thresholds still match
    assert with_mu.arm_parameters_hash() != plain.arm_parameters_hash()
    back = IdentifiedModel.from_json(with_mu.to_json(tmp_path / "m.json"))
    assert np.array_equal(back.load_friction, MU) and back.arm_parameters_hash() == with_mu.arm_parameters_hash()
    assert "load_friction" not in plain.to_dict()
    assert np.array_equal(back.robot().load_friction, MU)
    with pytest.raises(Exception, match="0 <= mu < 1"):
        _arm_model(np.r_[0.0, 1.5, 0, 0, 0, 0])


# ----------------------------------------------------------------------------- real UR10e
@pytest.mark.slow
def test_real_ur10e_mu_transfers_to_the_loaded_run():
    """Arm model (SDP, Table 2 gains) from 30sec_12harm rows 635-3467 with mu (fitted there, on
    joints 2-3 by the gravity rule); payload on 14harm50secLoad rows 200-5040; the loaded model's
    RMS over its unloaded twin 14harm50sec rows 90-4930: <= 1.15 overall (measured 1.066; without
    mu 1.218) and the unloaded twin itself better with mu on joints 2-3 (3.68 -> 3.01, 1.57 -> 1.27)."""
    if not SHARED.is_dir():
        pytest.skip(f"real UR10e logs not found at {SHARED}")
    from mbcd.io import read_ur31

    f30 = read_ur31(SHARED / "ur-20_02_10-30sec_12harm.csv", rows="635:3467")
    unl = read_ur31(SHARED / "ur-20_02_19_14harm50sec.csv", rows="90:4930")
    ld = read_ur31(SHARED / "ur-20_02_19_14harm50secLoad.csv", rows="200:5040")
    out = {}
    for lf in (True, False):
        arm, _ = identify(ur10e(), f30, method="sdp", drive_gains=K, load_friction=lf)
        vu = validate(arm, unl).rms
        loaded, _ = identify_payload(arm, ld)
        va = validate(loaded, ld).rms
        out[lf] = (vu, float(np.sqrt(np.mean(va ** 2)) / np.sqrt(np.mean(vu ** 2))))
    assert out[True][1] <= 1.15, out
    assert out[False][1] > 1.15, out  # the rigid payload alone does not reach it
    assert np.all(out[True][0][1:3] < out[False][0][1:3] - 0.2), out


def test_real_ur10e_heldout_runs_beat_the_papers_parameters(tmp_path):
    """Issue 11's identification target on held-out shared runs that move (the point-to-point run
    it names is not in ../shared): the default model (SDP, Table 2 gains, mu on joints 2-3) of
    30sec_12harm rows 635-3467 against the paper's own parameters (mbcd import-params): mean RMS
    <= 0.9x theirs and no joint worse by more than 0.1 N*m (measured 0.86 / 0.79 / 0.85 / 0.33x,
    worst excess -0.01 / -0.05 / -0.04 / -0.49 N*m; without mu 0.96x on 50sec_12harm)."""
    if not SHARED.is_dir():
        pytest.skip(f"real UR10e logs not found at {SHARED}")
    from mbcd.io import read_ur31
    from mbcd.workflow.import_params import import_parameters

    paper = import_parameters(ur10e(), SHARED.parent / "UR10E_parameters.txt", "paper-ur10e",
                              out=tmp_path / "paper.json").model
    model, _ = identify(ur10e(), read_ur31(SHARED / "ur-20_02_10-30sec_12harm.csv", rows="635:3467"),
                        method="sdp", drive_gains=K)
    runs = [(SHARED / "ur-20_02_12-50sec_12harm.csv", "355:5090"), (SHARED / "ur-20_02_12-40sec_12harm.csv", "500:4460"),
            (SHARED / "ur-19_12_23_free.csv", None), (SHARED.parent / "jointwise_motion" / "ur-20_01_22-joint_5.csv", None)]
    for f, rows in runs:
        log = read_ur31(f, rows=rows)
        ours, theirs = validate(model, log, split_gaps=True).rms, validate(paper, log, split_gaps=True).rms
        assert ours.mean() <= 0.9 * theirs.mean(), (f.name, ours, theirs)
        assert np.all(ours <= theirs + 0.1), (f.name, ours, theirs)
