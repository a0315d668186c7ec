"""Friction in the C++ model (issues #4, #5): the sign kinds (exact, smooth, dead-band) and the
Stribeck term evaluated by the core against the analytic formulas, IdentifiedModel.robot()
applying the nonlinear friction (so inverse dynamics and observers use it), and, on the real
UR10e logs, the Stribeck fit on the jointwise runs and the dead-band on static holds."""
from __future__ import annotations

import numpy as np
import pytest

from mbcd.errors import ModelError
from mbcd.identification import IdentifiedModel, compute_base_parameters
from mbcd.identification.friction import (
    DEAD_BAND_VELOCITY, StribeckFriction, dead_band_sign, fit_jointwise, rigid_residual, smooth_sign, stribeck,
)
from mbcd.robots import ur10e

FV = np.array([21.3, 20.2, 10.4, 3.6, 2.5, 3.0])
FC = np.array([12.5, 13.3, 5.0, 2.0, 2.7, 2.3])
FO = np.array([0.2, -0.75, 0.2, 0.05, -0.01, 0.04])


def _robot():
    r = ur10e()
    pi = r.parameters.vector.copy().reshape(6, -1)
    pi[:, 11], pi[:, 12], pi[:, 13] = FV, FC, FO
    r.set_parameters(pi.reshape(-1))
    return r


def _speeds(rng, n=6):
    # rest, quantisation-sized flicker, the Stribeck region and fast motion, both signs
    base = np.array([0.0, 1e-4, -2e-4, 1.5e-3, -2.5e-3, 0.004, -0.02, 0.05, -0.2, 0.9])
    return np.column_stack([rng.permutation(base) for _ in range(n)])


def test_core_sign_kinds_match_the_formulas():
    r = _robot()
    qd = _speeds(np.random.default_rng(1))
    v = np.array([0.01, 0.002, 0.005, 0.001, 0.003, 0.02])
    for kind, sgn in (("exact", lambda x: np.sign(x)), ("smooth", lambda x: smooth_sign(x, v)),
                      ("dead_band", lambda x: dead_band_sign(x, v))):
        r.set_friction_sign(kind, v)
        assert r.friction_sign == kind
        np.testing.assert_array_equal(r.friction_sign_velocities, 0 * v if kind == "exact" else v)
        want = FV * qd + FC * sgn(qd) + FO
        np.testing.assert_allclose(r.friction(qd), want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.friction(qd[3]), want[3], rtol=0, atol=1e-12)
    # dead-band: flicker below v_db gives no +-fc, just the offset (and the tiny viscous part)
    r.set_friction_sign("dead_band", 1e-3)
    flick = np.full(6, -3e-4)
    np.testing.assert_allclose(r.friction(flick), FV * flick + FO, atol=1e-12)
    # the legacy scalar selects the smooth sign for every joint
    r.friction_sign_velocity = 0.02
    assert r.friction_sign == "smooth" and np.all(r.friction_sign_velocities == 0.02)


def test_core_stribeck_matches_the_offline_formula_and_reaches_inverse_dynamics():
    r = _robot()
    rng = np.random.default_rng(2)
    qd = _speeds(rng)
    vs = np.array([0.01, 0.004, 0.006, 0.002, 0.003, 0.005])
    fs = np.array([15.0, np.nan, 4.0, 2.6, np.nan, 3.1])  # joint 3: fs < fc (a dip)
    vst = np.array([0.05, 1.0, 0.1, 0.02, 1.0, 0.2])
    r.set_friction_sign("smooth", vs)
    r.set_friction_stribeck(fs, vst)
    got = r.friction_stribeck
    np.testing.assert_array_equal(np.isnan(got["fs"]), np.isnan(fs))
    lin = FV * qd + FC * np.tanh(qd / vs) + FO
    want = np.where(np.isnan(fs), lin, stribeck(qd, FV, FC, np.nan_to_num(fs), vs, vst, FO))
    np.testing.assert_allclose(r.friction(qd), want, rtol=0, atol=1e-12)
    assert np.ptp(want - lin) > 1.0  # the Stribeck term is really exercised
    # inverse dynamics adds exactly the same friction; the regressor keeps the linear part
    q = rng.uniform(-2, 2, qd.shape)
    qdd = rng.uniform(-1, 1, qd.shape)
    r_lin = r.copy()
    r_lin.clear_friction_stribeck()
    assert r_lin.friction_stribeck is None and r.friction_stribeck is not None
    np.testing.assert_allclose(r.inverse_dynamics(q, qd, qdd) - r_lin.inverse_dynamics(q, qd, qdd),
                               want - lin, atol=1e-9)
    Y = r.regressor(q, qd, qdd)
    np.testing.assert_allclose((Y @ r.parameters.vector).reshape(qd.shape), r_lin.inverse_dynamics(q, qd, qdd),
                               atol=1e-9)


def test_setters_validate():
    r = _robot()
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(ModelError, match="friction sign velocity"):
            r.set_friction_sign("dead_band", bad)
    with pytest.raises(ModelError, match="expected one of exact, smooth, dead_band"):
        r.set_friction_sign("tanh", 0.01)
    with pytest.raises(ModelError, match="vst > 0"):
        r.set_friction_stribeck(np.full(6, 2.0), np.r_[0.1, 0.0, 0.1, 0.1, 0.1, 0.1])
    with pytest.raises(ModelError, match="shoulder_lift|joint"):
        r.set_friction_stribeck(np.r_[1.0, np.inf, 1, 1, 1, 1], np.full(6, 0.1))
    assert r.friction_stribeck is None and r.friction_sign == "exact"


def _identified(nonlinear, sign="smooth", v=0.01):
    r = _robot()
    b = compute_base_parameters(r)
    pi = r.parameters.vector
    return IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, friction_sign_velocity=v, friction_sign=sign,
                           nonlinear_friction=nonlinear)


def test_identified_model_robot_uses_the_nonlinear_friction(tmp_path):
    P = np.array([[20.0, 11.0, 14.0, 0.004, 0.05, 0.3], [19.0, 12.0, 9.0, 0.006, 0.08, -0.5]])
    nl = StribeckFriction(*np.vstack([P[0], np.zeros(6), P[1], np.zeros((3, 6))]).T,
                          rms=[0.5, np.nan, 0.4, np.nan, np.nan, np.nan])
    nl.vs[[1, 3, 4, 5]] = nl.vst[[1, 3, 4, 5]] = 1.0
    m = _identified(nl)
    qd = _speeds(np.random.default_rng(3))
    fitted = np.array([True, False, True, False, False, False])
    want = np.where(fitted, nl.evaluate(qd), FV * qd + FC * np.tanh(qd / 0.01) + FO)
    r = m.robot()
    np.testing.assert_allclose(r.friction(qd), want, atol=1e-12)
    np.testing.assert_allclose(m.friction_torque(qd), want, atol=1e-12)
    # the fitted joints' fv, fc, fo are the nonlinear model's; the others keep the linear fit
    np.testing.assert_allclose(r.parameters.coulomb, np.where(fitted, nl.fc, FC))
    # the JSON round trip keeps it, and the observers see it: a direct and a momentum observer
    # on the model, fed the torque of the linear model, estimate the Stribeck part as disturbance
    m2 = IdentifiedModel.from_json(m.to_json(tmp_path / "m.json"))
    np.testing.assert_allclose(m2.friction_torque(qd), want, atol=1e-12)
    from mbcd.observers import DirectObserver, MomentumObserver

    t = np.arange(2000) * 1e-3
    c = 0.03  # joint 1 turns at a constant 0.03 rad/s (inside the Stribeck region); M does not depend on q1
    q = np.tile([0.0, -1.2, 1.0, -1.4, 1.5, 0.2], (t.size, 1))
    q[:, 0] = c * t
    qd = np.zeros_like(q)
    qd[:, 0] = c
    lin = _identified(None).robot()
    tau = lin.inverse_dynamics(q, qd, np.zeros_like(q))
    expect = r.friction(qd[0]) - lin.friction(qd[0])
    assert abs(expect[0]) > 0.5
    for obs in (DirectObserver(r), MomentumObserver(r, gain=50.0)):
        np.testing.assert_allclose(obs.run(q, qd, tau, t)[-1], expect, atol=1e-6)


def test_dead_band_model_cannot_mix_with_partial_nonlinear_friction():
    nl = StribeckFriction(*np.tile([20.0, 11.0, 14.0, 0.004, 0.05, 0.3], (6, 1)).T,
                          rms=[0.5, np.nan, np.nan, np.nan, np.nan, np.nan])
    with pytest.raises(ModelError, match="dead-band"):
        _identified(nl, sign="dead_band", v=2e-3).robot()
    # a dead-band model without nonlinear friction round-trips its sign
    m = IdentifiedModel.from_json(_identified(None, "dead_band", 2e-3).to_json())
    r = m.robot()
    assert r.friction_sign == "dead_band" and np.all(r.friction_sign_velocities == 2e-3)


# ------------------------------------------------------------------ real UR10e logs
K_TABLE2 = [10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232]


@pytest.fixture(scope="module")
def ur10e_identified(ur10e_data):
    from mbcd.identification import identify
    from mbcd.io import read_ur31

    log = read_ur31(ur10e_data / "identification_data" / "ur-20_02_10-30sec_12harm.csv", rows="635:3510",
                    drive_gains=K_TABLE2)
    model, _ = identify(ur10e(), log, method="sdp", drive_gains=K_TABLE2)
    return model


def _jointwise_logs(data):
    from mbcd.io import read_ur31

    # joint_6 starts with every joint moving (rows 161-516): fit on the part where joint 6 moves alone
    rows = {5: "600:7627"}
    return {j: read_ur31(data / "jointwise_motion" / f"ur-20_01_22-joint_{j + 1}.csv", rows=rows.get(j))
            for j in range(6)}


def test_stribeck_fit_on_jointwise_runs_lowers_the_residual(ur10e_data, ur10e_identified):
    from mbcd.identification import process, validate
    from mbcd.io import read_ur31

    m = ur10e_identified
    logs = _jointwise_logs(ur10e_data)
    nl = fit_jointwise(m, logs)
    assert np.all(nl.fitted)
    m_nl = IdentifiedModel.from_dict({**m.to_dict(), "nonlinear_friction": nl.to_dict()})
    lin_r, nl_r = m.robot(), m_nl.robot()
    rms_lin, rms_nl = np.zeros(6), np.zeros(6)
    for j, log in logs.items():
        pr = process(log.t, log.q, log.qd, log.current * m.drive_gains)
        for r, out in ((lin_r, rms_lin), (nl_r, rms_nl)):
            # the model as the observers evaluate it: the whole friction at the measured torque
            pred = r.rigid_body_torque(pr.q, pr.qd, pr.qdd) + r.friction_at_torque(pr.qd, pr.tau)
            out[j] = np.sqrt(np.mean((pr.tau[:, j] - pred[:, j]) ** 2))
    # the fit's own rms (offline formula) is the residual of the core-evaluated model
    np.testing.assert_allclose(rms_nl, nl.rms, rtol=1e-6)
    print("jointwise RMS linear", rms_lin.round(3), "Stribeck", rms_nl.round(3))
    print("fitted", {k: getattr(nl, k).round(4).tolist() for k in ("fv", "fc", "fs", "vs", "vst", "fo")})
    # started from the linear fit, the nonlinear fit is never worse and clearly better overall
    # (measured: -5 % (joint 5) to -32 % (joints 1, 6), -19 % on the sum)
    assert np.all(rms_nl <= rms_lin * 1.001)
    assert rms_nl.sum() < 0.9 * rms_lin.sum()
    # on the harmonic validation run the jointwise friction does not help (run-to-run friction
    # changes and the fit absorbing model error of the jointwise poses): it stays in range
    v = ur10e_data / "identification_data" / "ur-20_02_12-50sec_12harm.csv"
    val_lin = validate(m, read_ur31(v, rows="355:5090")).rms
    val_nl = validate(m_nl, read_ur31(v, rows="355:5090")).rms
    print("50sec validation RMS linear", val_lin.round(3), "Stribeck", val_nl.round(3))
    assert np.all(val_nl < val_lin * 1.3)


def test_dead_band_removes_coulomb_at_rest_on_real_holds(ur10e_data, ur10e_identified):
    """validation_data p1..p5 are holds (|qd| <= 2e-4 rad/s, mostly exactly 0). The exact sign
    turns the velocity's rare quantisation steps (smeared by the zero-phase filter) into +-fc;
    a dead-band of DEAD_BAND_VELOCITY (or the smooth sign) leaves F = F(0) = fo."""
    from mbcd.identification import validate
    from mbcd.io import read_ur31

    m = ur10e_identified
    models = {kind: IdentifiedModel.from_dict({**m.to_dict(), "friction_sign": kind, "friction_sign_velocity": v})
              for kind, v in (("exact", 0.0), ("dead_band", DEAD_BAND_VELOCITY), ("smooth", m.friction_sign_velocity))}
    db = models["dead_band"].robot()
    worst = {k: np.zeros(6) for k in models}
    for k in range(1, 6):
        log = read_ur31(ur10e_data / "validation_data" / f"ur-20_01_17-p{k}.csv")
        assert np.abs(log.qd).max() < DEAD_BAND_VELOCITY / 5  # the band is well above the hold's flicker
        # the observers' input (raw measured qd): the dead-band leaves no Coulomb part, fv qd + fo
        np.testing.assert_allclose(db.friction(log.qd), db.parameters.viscous * log.qd + db.parameters.offset,
                                   rtol=0, atol=1e-12)
        for kind, mm in models.items():
            worst[kind] = np.maximum(worst[kind], validate(mm, log).rms)
    print("worst hold RMS per joint:", {k: v.round(2).tolist() for k, v in worst.items()})
    fc6 = m.parameters.coulomb[5]
    assert worst["exact"][5] > worst["dead_band"][5] + 0.5 * fc6  # measured 2.52 vs 0.81 N*m
    np.testing.assert_allclose(worst["dead_band"], worst["smooth"], atol=0.02)
    # during motion the band costs little: on the 50 s validation run it is no worse than exact sign
    v = read_ur31(ur10e_data / "identification_data" / "ur-20_02_12-50sec_12harm.csv", rows="355:5090")
    rms = {kind: validate(mm, v).rms for kind, mm in models.items()}
    print("50sec validation RMS:", {k: x.round(3).tolist() for k, x in rms.items()})
    assert np.all(rms["dead_band"] <= rms["exact"])
