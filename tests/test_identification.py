"""Identification pipeline on synthetic data (exact dynamics from the C++ core) and on the
real UR10e logs of the paper (skipped when ../shared is absent)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from mbcd.errors import FitError, InputError
from mbcd.identification import (IdentifiedModel, compute_base_parameters, identify, lmi_min_eigenvalues,
                                 observation, ols, sdp, validate, wls)
from mbcd.identification.base_parameters import BaseParameters
from mbcd.identification.drive_gains import estimate_drive_gains
from mbcd.identification.excitation import FourierTrajectory
from mbcd.identification.processing import check_time_steps, lowpass, period_average, process
from mbcd.model.parameters import rigid_body_block
from mbcd.robots import panda, ur10e

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e"
K_TABLE2 = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])


def _truth(robot, seed=3):
    """Nominal parameters plus rotor inertia and friction (the 'true' robot)."""
    rng = np.random.default_rng(seed)
    p = robot.parameters.vector.copy().reshape(robot.n, 14)
    p[:, 10] = rng.uniform(0.05, 0.5, robot.n)
    p[:, 11] = rng.uniform(1.0, 10.0, robot.n)
    p[:, 12] = rng.uniform(1.0, 5.0, robot.n)
    p[:, 13] = rng.uniform(-0.5, 0.5, robot.n)
    return p.reshape(-1)


def _trajectory(n, seed=0, N=5, T=10.0, amp=0.5):
    rng = np.random.default_rng(seed)
    k = np.arange(1, N + 1)
    return FourierTrajectory(a=rng.standard_normal((n, N)) * amp / k, b=rng.standard_normal((n, N)) * amp / k,
                             period=T, q_start=rng.uniform(-0.5, 0.5, n))


def _synthetic(robot, truth, seed=0, noise=0.3, rate=200.0, periods=2, **kw):
    tr = _trajectory(robot.n, seed, **kw)
    t, q, qd, qdd = tr.sample(rate)
    t = np.concatenate([t[:-1] + k * tr.period for k in range(periods)])
    q, qd, qdd = (np.tile(x[:-1], (periods, 1)) for x in (q, qd, qdd))
    rt = robot.with_parameters(truth)
    rt.friction_sign_velocity = 0.01
    tau = rt.inverse_dynamics(q, qd, qdd)
    return t, q, qd, qdd, tau + np.random.default_rng(seed + 100).normal(0, noise, tau.shape)


# ---------------------------------------------------------------------------- base parameters
def test_ur10e_base_parameters_40_plus_18():
    b = compute_base_parameters(ur10e())
    assert (b.n_rigid, b.n_friction, b.n_base) == (40, 18, 58)
    assert b.meta["rank_gap"][0] > 1e-4 > 1e-12 > b.meta["rank_gap"][1]


@pytest.mark.parametrize("make", [ur10e, panda])
def test_base_map_reproduces_torques_and_round_trips(make, tmp_path):
    r = make()
    b = compute_base_parameters(r)
    rng = np.random.default_rng(7)
    q, qd, qdd = rng.uniform(-2, 2, (3, 50, r.n))
    W = r.regressor(q, qd, qdd)
    pi = rng.normal(size=14 * r.n)
    # W pi = W_b pi_b for any standard vector (independent states from those used for QR)
    np.testing.assert_allclose(b.regressor(W) @ b.to_base(pi), W @ pi, rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(b.matrix() @ pi, b.to_base(pi), atol=1e-12)
    # back to standard with the dependent entries of another vector: same base parameters
    nom = r.parameters.vector
    pstd = b.to_standard(b.to_base(pi), nom)
    np.testing.assert_allclose(b.to_base(pstd), b.to_base(pi), atol=1e-10)
    np.testing.assert_array_equal(pstd[b.dependent_indices], nom[b.dependent_indices])
    b.to_json(tmp_path / "b.json")
    b2 = BaseParameters.from_json(tmp_path / "b.json")
    np.testing.assert_array_equal(b2.beta, b.beta)
    np.testing.assert_array_equal(b2.base_indices, b.base_indices)
    assert b2.labels == b.labels and len(b.labels) == b.n_base


# ---------------------------------------------------------------------------- processing
def test_lowpass_zero_phase_and_timestep_report():
    fs = 100.0
    t = np.arange(0, 20, 1 / fs)
    x = np.sin(2 * np.pi * 0.4 * t)
    noisy = x + 0.2 * np.sin(2 * np.pi * 30 * t)
    y = lowpass(noisy, fs)
    assert np.max(np.abs(y - x)[200:-200]) < 2e-3  # no delay, 30 Hz removed
    t2 = t.copy()
    t2[500:] += 0.05  # a gap of 6 steps
    rep = check_time_steps(t2)
    assert rep.gaps == [(501, pytest.approx(0.06))] and rep.rate == pytest.approx(100.0)
    with pytest.raises(InputError, match="row 11"):
        check_time_steps(np.r_[t[:10], t[9], t[11:]])


def test_acceleration_from_velocity_matches_analytic():
    tr = _trajectory(3, seed=1)
    for rate in (100.0, 1000.0):
        t, q, qd, qdd = tr.sample(rate)
        pr = process(t, q, qd + np.random.default_rng(0).normal(0, 1e-3, qd.shape))
        inner = slice(int(rate), -int(rate))
        err = np.abs(pr.qdd - qdd)[inner].max()
        assert err < 0.02 * np.abs(qdd).max(), (rate, err)


def test_period_average():
    t = np.arange(0, 30, 0.01)
    x = np.sin(2 * np.pi * t / 10)[:, None] + np.random.default_rng(0).normal(0, 0.1, (t.size, 1))
    grid, mean, n = period_average(t, x, 10.0)
    assert n == 3
    assert np.std(mean[:, 0] - np.sin(2 * np.pi * grid / 10)) < 0.1 / np.sqrt(3) * 1.3


# ---------------------------------------------------------------------------- estimation
@pytest.mark.parametrize("make", [ur10e, panda])
def test_ols_wls_sdp_recover_base_parameters(make):
    r = make()
    r.friction_sign_velocity = 0.01
    truth = _truth(r)
    b = compute_base_parameters(r)
    t, q, qd, qdd, tau = _synthetic(r, truth)
    Wb, T = observation(r, b, q, qd, qdd, tau)
    pb_true = b.to_base(truth)
    for fit in (ols(Wb, T, r.n, b, r.parameters), wls(Wb, T, r.n, b, r.parameters),
                sdp(Wb, T, r.n, b, r.parameters, consistency="full"),
                sdp(Wb, T, r.n, b, r.parameters, consistency="semi")):
        good = fit.relative_std < 0.01
        assert good.sum() >= 10
        rel = np.abs(fit.pi_b - pb_true)[good] / np.abs(pb_true[good])
        assert rel.max() < 0.02, (fit.method, rel.max())
        np.testing.assert_allclose(fit.residual_rms, 0.3, rtol=0.1)
    # the SDP result is physically consistent (eq. 8) and has J, fv, fc >= 0
    full = sdp(Wb, T, r.n, b, r.parameters, consistency="full", mass_upper_factor=1.1)
    assert full.status == "optimal"
    assert lmi_min_eigenvalues(full.pi_standard, "full").min() >= -1e-8
    p = full.pi_standard.reshape(r.n, 14)
    assert (p[:, 10:13] >= -1e-8).all() and (p[:, 9] <= 1.1 * r.parameters.mass + 1e-6).all()
    np.testing.assert_allclose(b.to_base(full.pi_standard), full.pi_b, atol=1e-9)


def test_non_excited_joint_is_named():
    r = ur10e()
    b = compute_base_parameters(r)
    t, q, qd, qdd, tau = _synthetic(r, _truth(r), periods=1)
    q[:, 5] = 0.3
    qd[:, 5] = 0.0
    qdd[:, 5] = 0.0
    Wb, T = observation(r, b, q, qd, qdd, tau)
    with pytest.raises(FitError, match=r"fv_6.*fc_6|fc_6.*fv_6"):
        ols(Wb, T, r.n, b)


def test_identified_model_json_round_trip_and_robot(tmp_path):
    r = ur10e()
    truth = _truth(r)
    t, q, qd, qdd, tau = _synthetic(r, truth, noise=0.0, periods=1)
    from mbcd.io import Log

    log = Log(t=t, q=q, qd=qd, tau=tau, meta={"source": "synthetic"})
    model, fit = identify(r, log, method="ols", nominal=truth, processing={"cutoff": 20.0})
    model.to_json(tmp_path / "m.json")
    m2 = IdentifiedModel.from_json(tmp_path / "m.json")
    np.testing.assert_array_equal(m2.standard, model.standard)
    np.testing.assert_array_equal(m2.base, model.base)
    np.testing.assert_array_equal(m2.std, model.std)
    assert m2.to_json() == model.to_json()
    rr = m2.robot()
    from mbcd.identification.estimation import DEFAULT_SIGN_VELOCITY

    # the default sign is stored in the JSON and applied by robot()
    assert json.loads(model.to_json())["friction_sign"] == "smooth"
    assert json.loads(model.to_json())["friction_sign_velocity"] == DEFAULT_SIGN_VELOCITY == 0.002
    assert (rr.friction_sign, rr.friction_sign_velocity) == ("smooth", DEFAULT_SIGN_VELOCITY)
    np.testing.assert_allclose(rr.friction(np.full(6, 0.003)) - rr.friction(np.zeros(6)),
                               m2.parameters.viscous * 0.003 + m2.parameters.coulomb * np.tanh(1.5), rtol=1e-12)
    # the identified robot predicts the true torques (noise-free data; filtering error only)
    pred = rr.inverse_dynamics(q, qd, qdd)
    assert np.sqrt(np.mean((pred - tau) ** 2, axis=0)).max() < 0.05 * np.abs(tau).max()


# ---------------------------------------------------------------------------- drive gains
@pytest.mark.parametrize("make", [ur10e, panda])
def test_drive_gains_recovered(make):
    r = make()
    r.friction_sign_velocity = 0.01
    truth = _truth(r)
    b = compute_base_parameters(r)
    K = np.linspace(8.0, 11.0, r.n)
    t, q, qd, qdd, tau_u = _synthetic(r, truth, noise=0.0, amp=1.0)
    loaded = truth.copy().reshape(r.n, 14)
    loaded[-1, :10] += rigid_body_block(2.805, [0.05, 0.03, 0.08], np.diag([0.01, 0.012, 0.008]))
    rl = r.with_parameters(loaded.reshape(-1))
    tau_l = rl.inverse_dynamics(q, qd, qdd)
    rng = np.random.default_rng(5)
    iu = tau_u / K + rng.normal(0, 0.003, tau_u.shape)  # A (about 0.03 N*m)
    il = tau_l / K + rng.normal(0, 0.003, tau_l.shape)
    for method in ("ols", "tls", "constrained"):
        # the truth's sign (_synthetic: tanh(qd / 0.01)), not the default
        res = estimate_drive_gains(r, b, (q, qd, qdd, iu), (q, qd, qdd, il), 2.805, method=method,
                                   friction_sign="smooth", friction_sign_velocity=0.01)
        np.testing.assert_allclose(res.gains, K, rtol=0.02, err_msg=method)
        assert (res.gains > 0).all()


# ---------------------------------------------------------------------------- real UR10e
def _paper_parameters():
    txt = (SHARED / "UR10E_parameters.txt").read_text()

    def get(name):
        return np.array([float(x) for x in re.search(name + r" = \[([^\]]*)\]", txt).group(1).split()])

    fr = get("pi_frcn").reshape(6, 3)
    return get("drvGains"), np.hstack([get("pi_rgd").reshape(6, 10), get("pi_drvs")[:, None], fr]).reshape(-1)


needs_shared = pytest.mark.skipif(not (SHARED / "identification_data").is_dir(),
                                  reason=f"real UR10e logs not found in {SHARED}")


@needs_shared
def test_real_ur10e_identification_beats_paper():
    from mbcd.io import read_ur31

    d = SHARED / "identification_data"
    r = ur10e()
    log = read_ur31(d / "ur-20_02_10-30sec_12harm.csv", rows="635:3510", drive_gains=K_TABLE2)
    v50 = read_ur31(d / "ur-20_02_12-50sec_12harm.csv", rows="355:5090")
    v40 = read_ur31(d / "ur-20_02_12-40sec_12harm.csv", rows="500:4460")
    K, pi = _paper_parameters()
    b = compute_base_parameters(r)
    paper = IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, drive_gains=K)
    # our validation reproduces the reference numbers for the paper's parameters
    ref50 = validate(paper, v50).rms
    ref40 = validate(paper, v40).rms
    np.testing.assert_allclose(ref50, [2.80, 3.72, 1.42, 0.51, 0.60, 0.43], atol=0.06)
    np.testing.assert_allclose(ref40, [2.68, 4.47, 1.90, 0.55, 0.62, 0.50], atol=0.06)
    model, fit = identify(r, log, method="sdp", drive_gains=K_TABLE2)
    assert fit.status == "optimal"
    assert lmi_min_eigenvalues(model.standard).min() >= -1e-8
    rms50 = validate(model, v50).rms
    rms40 = validate(model, v40).rms
    # the default sign tanh(qd / 0.002) (issue 11) trades a little at the fast reversals of these
    # harmonic runs for slow motion: lower mean, no joint more than 0.05 N*m above the paper's
    # (measured: mean 0.95x / 0.93x, worst joint +0.015 / +0.04 N*m)
    for rms, ref in ((rms50, ref50), (rms40, ref40)):
        assert rms.mean() < 0.97 * ref.mean() and (rms < ref + 0.05).all(), (rms, ref)
    # the smooth sign tanh(qd / 0.01) (the default before) is below the paper's on every joint
    m01, _ = identify(r, log, method="sdp", drive_gains=K_TABLE2, friction_sign_velocity=0.01)
    assert (validate(m01, v50).rms < ref50).all() and (validate(m01, v40).rms < ref40).all()
    ols_model, _ = identify(r, log, method="ols", drive_gains=K_TABLE2)
    assert (validate(ols_model, v50).rms < ref50 + 0.1).all()  # measured worst +0.085 (joint 4)


@needs_shared
def test_default_friction_sign_serves_slow_motion_and_rest():
    """Issue 11, item 5. The default Coulomb sign tanh(qd / DEFAULT_SIGN_VELOCITY) is the smallest
    that leaves a robot at rest free of Coulomb flicker (the holds' filtered velocity is within
    REST_VELOCITY, where the sign is <= 5 %). Fitted on 30sec_12harm rows 635-3467 and checked
    on runs not used for the fit against the paper's parameters (exact sign): on sustained slow
    motion (2e-3 < |qd| < 3e-2 rad/s for >= 0.3 s, ten harmonic runs) no joint is more than
    0.1 N*m above the paper's, while tanh(qd / 0.01) was 0.9 N*m above on joint 1; on the short
    moves from rest (ur-19_*) it stays well below the paper's; on the holds it keeps the rest
    RMS of joints 5 and 6 that the exact sign loses."""
    from mbcd.identification import process
    from mbcd.identification.friction_sign import DEFAULT_SIGN_VELOCITY, REST_VELOCITY
    from mbcd.identification.friction import sustained_motion_mask
    from mbcd.io import read_ur31

    d = SHARED / "identification_data"
    holds = [read_ur31(SHARED / "validation_data" / f"ur-20_01_17-p{k}.csv") for k in range(1, 6)]
    rest = max(np.abs(process(h.t, h.q, h.qd, h.current).qd).max() for h in holds)
    assert rest <= REST_VELOCITY  # measured 1.03e-4 rad/s
    assert np.tanh(REST_VELOCITY / DEFAULT_SIGN_VELOCITY) <= 0.06
    r = ur10e()
    b = compute_base_parameters(r)
    K, pi = _paper_parameters()
    paper = IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, drive_gains=K)
    log = read_ur31(d / "ur-20_02_10-30sec_12harm.csv", rows="635:3467", drive_gains=K_TABLE2)
    new, _ = identify(r, log, drive_gains=K_TABLE2, base=b)
    assert (new.friction_sign, new.friction_sign_velocity) == ("smooth", DEFAULT_SIGN_VELOCITY)
    old, _ = identify(r, log, drive_gains=K_TABLE2, base=b, friction_sign_velocity=0.01)
    exact, _ = identify(r, log, drive_gains=K_TABLE2, base=b, friction_sign="exact")
    models = {"paper": paper, "new": new, "old": old, "exact": exact}
    # sustained slow motion
    se, count = {k: np.zeros(6) for k in models}, np.zeros(6)
    for f in ("ur-20_02_12-50sec_12harm", "ur-20_02_12-40sec_12harm", "ur-20_02_05-20sec_12harm",
              "ur-20_02_05-20sec_8harm", "ur-20_02_06-20sec_10harm", "ur-20_02_06-20sec_5harm",
              "ur-20_02_10-20sec_7harm", "ur-20_02_19_14harm50sec", "ur-20_02_19_15harm50sec",
              "ur-20_01_31-unload"):
        run = read_ur31(d / f"{f}.csv")
        pr = process(run.t, run.q, run.qd, run.current)
        mask = sustained_motion_mask(pr.qd)
        count += mask.sum(axis=0)
        for k, m in models.items():
            e = pr.tau_raw * m.drive_gains - m.robot().inverse_dynamics(pr.q, pr.qd, pr.qdd)
            se[k] += np.sum(e ** 2 * mask, axis=0)
    assert count.min() > 300  # measured 359-639 samples per joint
    slow = {k: np.sqrt(v / count) for k, v in se.items()}
    print("slow-motion RMS", {k: v.round(2).tolist() for k, v in slow.items()})
    assert (slow["new"] <= slow["paper"] + 0.1).all()      # measured worst +0.09 (joint 3)
    assert slow["new"].mean() < slow["paper"].mean()        # 2.30 vs 2.39
    assert (slow["old"] - slow["paper"]).max() > 0.5        # 3.59 vs 2.68 on joint 1
    # short moves from rest (20-48 % at rest): far below the paper's exact sign
    for f, rows in (("ur-19_09_27-15_11_06", None), ("ur-19_10_01-14_04_41", None),
                    ("ur-19_09_27-11_32_02", "21:1139")):  # 11_32_02: garbage in lines 1-20
        run = read_ur31(d / f"{f}.csv", rows=rows)
        rn, rp = validate(new, run).rms, validate(paper, run).rms
        assert rn.mean() < 0.85 * rp.mean() and (rn < rp + 0.1).all(), (f, rn, rp)  # 0.73x, 0.63x, 0.80x
    # holds, worst of p1..p5: the rest RMS of joints 5 and 6
    worst = {k: np.max([validate(models[k], h).rms for h in holds], axis=0) for k in ("new", "exact")}
    assert (worst["new"][4:] < 0.9).all() and (worst["exact"][4:] > 2.0).all(), worst  # 0.61 0.81 vs 2.91 2.49


# ---------------------------------------------------------------------------- nonlinear friction
def test_stribeck_fit_recovers_parameters_and_round_trips(tmp_path):
    from mbcd.identification.friction import StribeckFriction, dead_band_sign, fit_stribeck, stribeck

    true = np.array([[3.0, 2.0, 3.0, 0.01, 0.08, 0.1], [20.0, 12.5, 16.0, 0.02, 0.05, -0.3]])
    rng = np.random.default_rng(4)
    qd = np.column_stack([rng.uniform(-1, 1, 4000) * rng.uniform(0, 1, 4000) ** 2 for _ in range(2)])
    y = np.column_stack([stribeck(qd[:, j], *true[j]) for j in range(2)])
    fr = fit_stribeck(qd, y + rng.normal(0, 0.05, y.shape))
    got = np.column_stack([fr.fv, fr.fc, fr.fs, fr.vs, fr.vst, fr.fo])
    np.testing.assert_allclose(got[:, :3], true[:, :3], rtol=0.03)
    np.testing.assert_allclose(got[:, 3:5], true[:, 3:5], rtol=0.15)
    np.testing.assert_allclose(got[:, 5], true[:, 5], atol=0.03)
    np.testing.assert_allclose(fr.rms, 0.05, rtol=0.1)
    # stored in the IdentifiedModel and back, exactly
    r = ur10e()
    b = compute_base_parameters(r)
    pi = r.parameters.vector
    m = IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, nonlinear_friction=StribeckFriction(
        *np.vstack([got, np.tile(got[1], (4, 1))]).T))
    m2 = IdentifiedModel.from_json(m.to_json())
    assert m2.to_json() == m.to_json()
    q6 = np.tile(qd[:5, :1], (1, 6))
    np.testing.assert_array_equal(m2.friction_torque(q6), m.friction_torque(q6))
    assert dead_band_sign([-0.02, -0.001, 0.0, 0.004, 0.3], 0.005).tolist() == [-1, 0, 0, 0, 1]


# ---------------------------------------------------------------------------- bad input, CLI
def _cli(*args):
    from typer.testing import CliRunner

    from mbcd.cli.app import app

    r = CliRunner().invoke(app, [str(a) for a in args])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    assert r.exit_code == 0, r.stderr
    return r


def test_sdp_solver_failure_reports_its_status():
    """An infeasible SDP (every link mass <= -1 x nominal against pseudo-inertia > 0) names the
    solver status; data in which a joint never moves name the parameters before solving."""
    r = ur10e()
    r.friction_sign_velocity = 0.01
    b = compute_base_parameters(r)
    t, q, qd, qdd, tau = _synthetic(r, _truth(r), periods=1)
    Wb, T = observation(r, b, q, qd, qdd, tau)
    with pytest.raises(FitError, match=r"CLARABEL returned status '(primal_)?infeasible"):
        sdp(Wb, T, r.n, b, r.parameters, mass_upper_factor=-1.0)
    q[:, 0], qd[:, 0], qdd[:, 0] = 0.2, 0.0, 0.0  # joint 1 never moves: named before solving
    Wb, T = observation(r, b, q, qd, qdd, tau)
    with pytest.raises(FitError, match=r"do not excite .*fv_1.*fc_1"):
        sdp(Wb, T, r.n, b, r.parameters)


def _write_bag(path, t, names, q, qd, tau, topic):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JS, Header, Time = (ts.types[k] for k in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                               "builtin_interfaces/msg/Time"))
    stamps = 1_700_000_000 * 10**9 + np.round(t * 1e9).astype(np.int64)
    with Writer(path, version=9) as w:
        conn = w.add_connection(topic, JS.__msgtype__, typestore=ts)
        for k, st in enumerate(stamps):
            msg = JS(header=Header(stamp=Time(sec=int(st) // 10**9, nanosec=int(st) % 10**9), frame_id=""),
                     name=list(names), position=np.ascontiguousarray(q[k]),
                     velocity=np.ascontiguousarray(qd[k]), effort=np.ascontiguousarray(tau[k]))
            w.write(conn, int(st), ts.serialize_cdr(msg, JS.__msgtype__))
    return path


def test_identify_cli_maps_shuffled_bag_joints_to_the_model(tmp_path):
    """`mbcd identify` on a ROS 2 bag whose JointState lists the joints in another order
    (and on a non-default topic): the names are mapped to the model's joints, so the model
    predicts the true torques (would be nonsense with the bag's column order)."""
    pytest.importorskip("rosbags", reason="rosbags is not installed")
    r = ur10e()
    truth = _truth(r)
    t, q, qd, qdd, tau = _synthetic(r, truth, noise=0.0, periods=1, amp=0.8)
    perm = [3, 0, 5, 1, 4, 2]
    names = [r.joint_names[j] for j in perm]
    bag = _write_bag(tmp_path / "bag", t, names, q[:, perm], qd[:, perm], tau[:, perm], "/arm/joint_states")
    out = tmp_path / "m.json"
    res = _cli("identify", "--robot", "ur10e", "--data", bag, "--topic", "/arm/joint_states",
               "--method", "ols", "--sign-velocity", "0.01", "--out", out, "--json")  # the truth's sign
    assert json.loads(res.stdout)["n_base"] == 58
    model = IdentifiedModel.from_json(out)
    pred = model.robot().inverse_dynamics(q, qd, qdd)
    rel = np.sqrt(((pred - tau) ** 2).mean(axis=0) / (tau ** 2).mean(axis=0))
    assert np.all(rel < 0.03), rel


def test_drive_gains_cli_warns_on_weak_joint_1_and_fixes_it(ur10e_data):
    """Real 14harm50sec pair (2.805 kg): joint 1 is barely loaded by the payload; OLS gives
    K1 = 3.16 (Table 2: 10.0; 3.49 with the smooth sign tanh(qd / 0.01) used before issue 11),
    and the weak payload signal flags it.
    ``--fix-gain 1=10.0`` fixes it; the other gains move towards Table 2."""
    d = ur10e_data / "identification_data"
    args = ["drive-gains", "--robot", "ur10e", "--unloaded", d / "ur-20_02_19_14harm50sec.csv@195:4966",
            "--loaded", d / "ur-20_02_19_14harm50secLoad.csv@308:5071", "--load-mass", "2.805",
            "--format", "ur31", "--method", "ols", "--json"]
    res = _cli(*args)
    out = json.loads(res.stdout)
    assert out["gains"][0] == pytest.approx(3.16, abs=0.05)
    assert out["poorly_determined"] == [True] + [False] * 5
    assert len(out["warnings"]) == 1 and out["warnings"][0].startswith("joint 1:")
    assert "joint 1" in " ".join(res.stderr.split()) and "--fix-gain 1=" in " ".join(res.stderr.split())
    assert out["payload_signal"][0] < 2.0 <= min(out["payload_signal"][1:])
    fixed = json.loads(_cli(*args, "--fix-gain", "1=10.0").stdout)
    assert fixed["gains"][0] == 10.0 and fixed["fixed"] == [True] + [False] * 5
    assert fixed["warnings"] == [] and fixed["std"][0] == 0.0
    # with K1 anchored the others are within 5 % of Table 2 (measured: K2..K6 10.75 8.51 9.10 9.89
    # 10.35, 0.5-4.4 % off; with tanh(qd / 0.01) 10.91 8.70 9.54 10.26 10.56, up to 8.2 % off)
    np.testing.assert_allclose(fixed["gains"], K_TABLE2, rtol=0.05)


# ---------------------------------------------------------------------------- std, friction sign (H10)
def test_hac_std_matches_the_exact_sampling_std_of_ar1_noise():
    """Least squares with AR(1) noise (rho = 0.9, like a zero-phase filtered residual): the exact
    covariance is B X^T Sigma X B (Sigma_ij = s^2 rho^|i-j| / (1 - rho^2), B = (X^T X)^-1). Over
    200 noise draws the prewhitened HAC std averages within 8 % of it and covers the error at
    2 std ~95 % of the time; without prewhitening it is ~10 % low; the white std is
    ~sqrt((1 + rho) / (1 - rho)) = 4.4x low."""
    import scipy.signal

    from mbcd.identification.covariance import hac_covariance

    N, rho, s = 4000, 0.9, 0.3
    t = np.linspace(0, 40, N)
    X = np.column_stack([np.ones(N), np.sin(0.7 * t), np.cos(1.3 * t) * t / 40])  # one joint, r = 3
    lag = np.abs(np.subtract.outer(np.arange(N), np.arange(N)))
    Sigma = s ** 2 * rho ** lag / (1 - rho ** 2)
    B = np.linalg.inv(X.T @ X)
    exact = np.sqrt(np.diag(B @ X.T @ Sigma @ X @ B))
    p_true = np.array([1.0, -2.0, 0.5])
    rng = np.random.default_rng(4)
    est, hac, plain, white = [], [], [], []
    for _ in range(200):
        e = scipy.signal.lfilter([1.0], [1.0, -rho], rng.normal(0, s, N + 300))[300:]  # stationary AR(1)
        y = X @ p_true + e
        fit = ols(X, y, 1)
        assert fit.info["covariance"]["kind"] == "hac"
        est.append(fit.pi_b)
        hac.append(fit.std)
        C, L = hac_covariance(X, y - X @ fit.pi_b, 1, prewhiten=False)
        plain.append(np.sqrt(np.diag(C)))
        white.append(ols(X, y, 1, covariance="white").std)
    est, hac, plain, white = map(np.array, (est, hac, plain, white))
    np.testing.assert_allclose(est.std(axis=0), exact, rtol=0.15)  # the reference itself
    np.testing.assert_allclose(hac.mean(axis=0), exact, rtol=0.08)
    cover = np.mean(np.abs(est - p_true) < 2 * hac, axis=0)
    assert np.all((cover > 0.9) & (cover < 0.99)), cover
    assert np.all(plain.mean(axis=0) < 0.97 * exact) and np.all(plain.mean(axis=0) > 0.75 * exact)
    assert L > 20  # Andrews' bandwidth on the raw AR(1) scores
    assert np.all(white.mean(axis=0) < exact / 3)
    # L = 0 is White's heteroskedasticity-consistent form: on homoskedastic data ~ the white std
    C0, L0 = hac_covariance(X, y - X @ fit.pi_b, 1, bandwidth=0, prewhiten=False)
    assert L0 == 0
    np.testing.assert_allclose(np.sqrt(np.diag(C0)), white[-1], rtol=0.1)
    # two runs: no lag crosses the boundary; halves of one run give nearly the same std
    Ch, _ = hac_covariance(X, y - X @ fit.pi_b, 1, bandwidth=30, segments=[N // 2, N - N // 2])
    Cf, _ = hac_covariance(X, y - X @ fit.pi_b, 1, bandwidth=30)
    np.testing.assert_allclose(np.sqrt(np.diag(Ch)), np.sqrt(np.diag(Cf)), rtol=0.05)
    with pytest.raises(ValueError, match="segments"):
        hac_covariance(X, y, 1, segments=[10])


def test_friction_sign_setting():
    from mbcd.identification.friction_sign import DEFAULT_SIGN_VELOCITY, friction_sign_setting
    from mbcd.identification.friction import DEAD_BAND_VELOCITY

    assert friction_sign_setting() == ("smooth", DEFAULT_SIGN_VELOCITY)
    assert friction_sign_setting(None, 0.0) == ("exact", 0.0)
    assert friction_sign_setting(None, 0.03) == ("smooth", 0.03)
    assert friction_sign_setting("dead-band") == ("dead_band", DEAD_BAND_VELOCITY)
    assert friction_sign_setting("dead_band", 0.005) == ("dead_band", 0.005)
    assert friction_sign_setting("exact") == ("exact", 0.0)
    for bad in (("exact", 0.01), ("smooth", 0.0), ("sign", None), (None, -1.0), ("smooth", float("nan"))):
        with pytest.raises(ValueError):
            friction_sign_setting(*bad)


def test_identify_and_drive_gains_take_the_friction_sign(tmp_path):
    """Data made with a dead-band sign (v = 0.05 rad/s, wide so that many samples are inside):
    identify() and estimate_drive_gains() fitted with that sign recover the truth exactly
    (noise-free), store the sign, and the default smooth sign does not."""
    r = ur10e()
    truth = _truth(r)
    b = compute_base_parameters(r)
    rt = r.with_parameters(truth)
    rt.set_friction_sign("dead_band", 0.05)
    tr = _trajectory(r.n, 1, amp=0.3)
    t, q, qd, qdd = tr.sample(200.0)
    tau = rt.inverse_dynamics(q, qd, qdd)
    assert np.mean(np.abs(qd) < 0.05) > 0.05
    from mbcd.io import Log

    log = Log(t=t, q=q, qd=qd, tau=tau, meta={"source": "synthetic"})
    noproc = {"cutoff": 90.0}
    m_db, fit_db = identify(r, log, method="ols", friction_sign="dead_band", friction_sign_velocity=0.05,
                            processing=noproc)
    m_sm, fit_sm = identify(r, log, method="ols", processing=noproc)
    assert (m_db.friction_sign, m_db.friction_sign_velocity) == ("dead_band", 0.05)
    assert m_db.meta["friction_sign"] == {"kind": "dead_band", "velocity": 0.05}
    from mbcd.identification.estimation import DEFAULT_SIGN_VELOCITY

    assert (m_sm.friction_sign, m_sm.friction_sign_velocity) == ("smooth", DEFAULT_SIGN_VELOCITY)
    back = IdentifiedModel.from_json(m_db.to_json(tmp_path / "m.json"))
    assert (back.friction_sign, back.friction_sign_velocity) == ("dead_band", 0.05)
    assert back.robot().friction_sign == "dead_band"
    # filtering at 90 Hz of 200 Hz data leaves a small error; the dead-band fit is far better
    assert fit_db.residual_rms.max() < 0.2 * fit_sm.residual_rms.max(), (fit_db.residual_rms, fit_sm.residual_rms)
    # drive gains with the exact states (no filtering): exact with the right sign
    K = np.linspace(8.0, 11.0, r.n)
    loaded = truth.copy().reshape(r.n, 14)
    loaded[-1, :10] += rigid_body_block(2.805, [0.05, 0.03, 0.08], np.diag([0.01, 0.012, 0.008]))
    rl = r.with_parameters(loaded.reshape(-1))
    rl.set_friction_sign("dead_band", 0.05)
    iu, il = tau / K, rl.inverse_dynamics(q, qd, qdd) / K
    runs = ((q, qd, qdd, iu), (q, qd, qdd, il))
    res = estimate_drive_gains(r, b, *runs, 2.805, friction_sign="dead_band", friction_sign_velocity=0.05)
    np.testing.assert_allclose(res.gains, K, rtol=1e-7)
    assert (res.friction_sign, res.friction_sign_velocity) == ("dead_band", 0.05)
    assert res.summary()["friction_sign"] == "dead_band"
    dflt = estimate_drive_gains(r, b, *runs, 2.805)
    assert dflt.friction_sign == "smooth" and np.abs(dflt.gains / K - 1).max() > 1e-4
    assert r.friction_sign == "exact"  # the caller's robot is not changed


def test_cli_friction_sign_options(tmp_path):
    r = ur10e()
    truth = _truth(r)
    t, q, qd, qdd, tau = _synthetic(r, truth, noise=0.05, periods=1, amp=0.8)
    from mbcd.io import Log
    from mbcd.io.csv import write_csv

    f = tmp_path / "run.csv"
    write_csv(Log(t=t, q=q, qd=qd, tau=tau), f)
    out = tmp_path / "m.json"
    res = json.loads(_cli("identify", "--robot", "ur10e", "--data", f, "--method", "ols", "--friction-sign",
                          "dead-band", "--out", out, "--json").stdout)
    assert res["friction_sign"] == "dead_band" and res["friction_sign_velocity"] == 0.002
    m = IdentifiedModel.from_json(out)
    assert (m.friction_sign, m.friction_sign_velocity) == ("dead_band", 0.002)
    from typer.testing import CliRunner

    from mbcd.cli.app import app

    bad = CliRunner().invoke(app, ["identify", "--robot", "ur10e", "--data", str(f), "--friction-sign",
                                   "exact", "--sign-velocity", "0.01", "--out", str(tmp_path / "x.json")])
    assert isinstance(bad.exception, InputError) and "--friction-sign" in str(bad.exception)
    assert not (tmp_path / "x.json").exists()
    # drive-gains takes the same options (and reports the sign it used)
    fl = tmp_path / "loaded.csv"
    loaded = truth.copy().reshape(r.n, 14)
    loaded[-1, :10] += rigid_body_block(2.805, [0.05, 0.03, 0.08], np.diag([0.01, 0.012, 0.008]))
    rl = r.with_parameters(loaded.reshape(-1))
    rl.set_friction_sign("smooth", 0.01)
    K = np.linspace(8.0, 11.0, r.n)
    write_csv(Log(t=t, q=q, qd=qd, current=tau / K), tmp_path / "unloaded.csv")
    write_csv(Log(t=t, q=q, qd=qd, current=rl.inverse_dynamics(q, qd, qdd) / K), fl)
    dg = json.loads(_cli("drive-gains", "--robot", "ur10e", "--unloaded", tmp_path / "unloaded.csv", "--loaded", fl,
                         "--load-mass", "2.805", "--method", "ols", "--friction-sign", "exact", "--json").stdout)
    assert dg["friction_sign"] == "exact" and dg["friction_sign_velocity"] == 0.0


def test_dead_band_fit_predicts_real_holds_without_coulomb(ur10e_data):
    """Fitted (not only evaluated) with the dead-band sign on 30sec_12harm rows 635-3510 with
    Table 2 gains: on the static holds p1..p5 the model has no +-fc (F = fv qd + fo on the raw
    qd), and its worst hold RMS on joint 6 is far below an exact-sign fit's."""
    from mbcd.identification.friction import DEAD_BAND_VELOCITY
    from mbcd.io import read_ur31

    log = read_ur31(ur10e_data / "identification_data" / "ur-20_02_10-30sec_12harm.csv", rows="635:3510",
                    drive_gains=K_TABLE2)
    # the sign alone is compared: without the load-dependent term, which each sign's fit would
    # size differently (with it, joint 2's worst hold is 2.8 % worse for the dead band)
    m_db, _ = identify(ur10e(), log, method="sdp", drive_gains=K_TABLE2, friction_sign="dead_band",
                       load_friction=False)
    m_ex, _ = identify(ur10e(), log, method="sdp", drive_gains=K_TABLE2, friction_sign="exact", load_friction=False)
    assert (m_db.friction_sign, m_db.friction_sign_velocity) == ("dead_band", DEAD_BAND_VELOCITY)
    db = m_db.robot()
    worst = {"db": np.zeros(6), "ex": np.zeros(6)}
    for k in range(1, 6):
        hold = read_ur31(ur10e_data / "validation_data" / f"ur-20_01_17-p{k}.csv")
        np.testing.assert_allclose(db.friction(hold.qd), db.parameters.viscous * hold.qd + db.parameters.offset,
                                   rtol=0, atol=1e-12)
        for key, mm in (("db", m_db), ("ex", m_ex)):
            worst[key] = np.maximum(worst[key], validate(mm, hold).rms)
    print("worst hold RMS dead-band fit", worst["db"].round(2), "exact-sign fit", worst["ex"].round(2))
    fc6 = m_db.parameters.coulomb[5]
    assert fc6 > 0.5
    assert worst["ex"][5] > worst["db"][5] + 0.5 * fc6
    assert np.all(worst["db"] <= 1.02 * worst["ex"])  # measured: equal within 1 % on joints 1-4


def test_drive_gain_methods_that_disagree_are_flagged():
    """OLS is biased towards 0 by the current noise inside eq. 10 (errors in variables) and its
    own std does not show it: a joint whose OLS and TLS gains differ by > 5 % is flagged."""
    from mbcd.identification.drive_gains import disagreement_warnings

    res = {"ols": {"gains": [2.99, 10.50, 8.29, 9.05, 8.61, 9.89]},
           "tls": {"gains": [9.71, 10.73, 8.46, 9.01, 9.51, 10.13]}}
    w = disagreement_warnings(res)
    assert [x.split(":")[0] for x in w] == ["joint 1", "joint 5"]
    assert "--fix-gain 1=" in w[0] and "69%" in w[0]
    assert disagreement_warnings({"ols": res["ols"]}) == []  # needs both methods


def test_trim_by_rows_and_by_time():
    from mbcd.identification.processing import trim

    t = np.arange(10) * 0.1
    x = np.arange(20.0).reshape(10, 2)
    tt, xx, none = trim(t, x, None, rows=(3, 5))
    np.testing.assert_array_equal(tt, t[2:5])
    np.testing.assert_array_equal(xx, x[2:5])
    assert none is None
    tt, xx = trim(t, x, time=(0.25, 0.65))
    np.testing.assert_allclose(tt, [0.3, 0.4, 0.5, 0.6])
    with pytest.raises(InputError, match="rows 0:3 outside 1:10"):
        trim(t, x, rows=(0, 3))
    with pytest.raises(InputError, match="no samples between"):
        trim(t, x, time=(2.0, 3.0))
    with pytest.raises(ValueError, match="not both"):
        trim(t, x, rows=(1, 2), time=(0, 1))


# ---------------------------------------------------------------------------- issue 13 item 4
def _mbcd(*args):
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("mbcd")
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=300)


def _run_csv(tmp_path, name="run.csv", gap_at=None, gap=3600.0, n=None):
    """A synthetic UR10e run (200 Hz) written as CSV; ``gap_at``: 0-based sample from which t
    is shifted by ``gap`` s. Returns (path, robot, t, q, qd, tau)."""
    from mbcd.io import Log
    from mbcd.io.csv import write_csv

    r = ur10e()
    t, q, qd, qdd, tau = _synthetic(r, _truth(r), noise=0.05, periods=1, amp=0.8)
    if n is not None:
        t, q, qd, tau = t[:n], q[:n], qd[:n], tau[:n]
    if gap_at is not None:
        t = t.copy()
        t[gap_at:] += gap
    f = tmp_path / name
    write_csv(Log(t=t, q=q, qd=qd, tau=tau), f)
    return f, r, t, q, qd, tau


def _nominal_model(tmp_path):
    r = ur10e()
    b = compute_base_parameters(r)
    m = IdentifiedModel(robot_name=r.name, robot_source=r.source, standard=r.parameters.vector,
                        base=b.to_base(r.parameters.vector), base_set=b)
    path = tmp_path / "model.json"
    m.to_json(path, overwrite=True)
    return m, path


def test_too_few_samples_to_filter_is_an_input_error_naming_the_file(tmp_path):
    """A 3-row log gave a traceback (ValueError: 3 samples are too few to filter)."""
    from mbcd.identification.processing import min_filter_samples
    from mbcd.io import read_log

    f, r, t, q, qd, tau = _run_csv(tmp_path, "three.csv", n=3)
    assert min_filter_samples() == 22
    with pytest.raises(InputError, match=r"three.csv: the run has 3 samples, too few to filter.*at least 22"):
        process(t, q, qd, tau, file=f)
    with pytest.raises(InputError, match="expected at least 22"):
        lowpass(q, 200.0)
    log = read_log(f)
    with pytest.raises(InputError, match=r"three.csv: .*3 samples.*at least 22") as e:
        identify(r, log, method="ols")
    assert e.value.file == str(f)
    _, model_path = _nominal_model(tmp_path)
    with pytest.raises(InputError, match=r"three.csv: .*3 samples"):
        validate(IdentifiedModel.from_json(model_path), log)
    # 22 samples are enough for the filter
    process(*_run_csv(tmp_path, "ok.csv", n=22)[2:])
    for args in (("identify", "--data", f, "--method", "ols", "--out", tmp_path / "m.json"),
                 ("validate", "--model", model_path, "--data", f)):
        p = _mbcd(*args)
        assert p.returncode == 2, (args[0], p.stderr)
        assert "Traceback" not in p.stderr and str(f) in p.stderr and "at least 22" in p.stderr, p.stderr
    assert not (tmp_path / "m.json").exists()


def test_gap_in_time_is_an_error_naming_the_row(tmp_path):
    """A one-hour jump in the time column was filtered and differentiated across silently."""
    from mbcd.io import read_log

    f, r, t, *_ = _run_csv(tmp_path, "gap.csv", gap_at=1000)
    log = read_log(f, rows=(11, t.size))  # sample 1000 (0-based) is data row 1001 of the file
    model, model_path = _nominal_model(tmp_path)
    for call in (lambda: identify(r, log, method="ols"), lambda: validate(model, log)):
        with pytest.raises(InputError, match=r"gap.csv: row 1001, column 't': time jumps by 3600.* s .*"
                                              r"x the median step of 0.005 s: a gap") as e:
            call()
        assert e.value.row == 1001
    p = _mbcd("identify", "--data", f"{f}@11:{t.size}", "--method", "ols", "--out", tmp_path / "m.json")
    assert p.returncode == 2 and "row 1001" in p.stderr and "Traceback" not in p.stderr, p.stderr
    p = _mbcd("validate", "--model", model_path, "--data", f)
    assert p.returncode == 2 and "row 1001" in p.stderr and "a gap" in p.stderr, p.stderr
    # a dropped packet or two is not a gap: steps of up to 3.4x the median occur in the real
    # UR10e logs (ur-20_02_05-20sec_12harm.csv row 2); the rule is > 5x
    t2 = t.copy()
    t2[1000:] = t[1000:] - 3600.0 + 2.4 * 0.005
    process(t2, *_run_csv(tmp_path, "ok.csv")[3:])


def test_split_gaps_processes_each_segment_on_its_own(tmp_path):
    from mbcd.identification.processing import process_segments
    from mbcd.io import read_log

    f, r, t, q, qd, tau = _run_csv(tmp_path, "gap.csv", gap_at=1000)
    log = read_log(f)
    model, fit = identify(r, log, method="ols", split_gaps=True)
    pieces = [log.slice_rows(1, 1000), log.slice_rows(1001, log.n_samples)]
    assert [p.meta["rows"] for p in log.split_at_gaps()] == [p.meta["rows"] for p in pieces]
    _, fit2 = identify(r, pieces, method="ols")
    np.testing.assert_array_equal(fit.pi_b, fit2.pi_b)  # same as the two pieces given as runs
    d = model.meta["data"][0]
    assert d["segments"] == [[1, 1000], [1001, log.n_samples]] and d["skipped_segments"] == []
    assert d["samples"] == log.n_samples
    v = validate(model, log, split_gaps=True)
    v1, v2 = (validate(model, p) for p in pieces)
    np.testing.assert_allclose(v.predicted, np.vstack([v1.predicted, v2.predicted]))
    assert v.samples == log.n_samples and v.summary()["segments"] == [[1, 1000], [1001, log.n_samples]]
    # an island too short to filter (10 samples between two gaps) is left out and listed
    t3 = t + 60.0 * (np.arange(t.size) >= 1000) + 60.0 * (np.arange(t.size) >= 1010)
    seg = process_segments(t3, q, qd, tau, split_gaps=True, first_row=5)
    assert seg.rows == [(5, 1004), (1015, t.size + 4)] and seg.skipped == [(1005, 1014)]
    assert seg.samples == [1000, t.size - 1010]
    with pytest.raises(InputError, match="every gap-free segment .* shorter than the 22 samples"):
        process_segments(np.r_[np.arange(10) * 0.01, 100 + np.arange(10) * 0.01], q[:20], qd[:20],
                         split_gaps=True)


# ---------------------------------------------------------------------------- Stribeck term
def _stribeck_data(stribeck: bool, noise: float = 0.05, seed: int = 1):
    """Slow Fourier motion (many samples inside the Stribeck region) of a truth with smooth sign
    tanh(qd / 0.01) and, with ``stribeck``, fs = 1.25 fc, vst = 0.05 rad/s on every joint."""
    from mbcd.io import Log

    r = ur10e()
    truth = _truth(r)
    rt = r.with_parameters(truth)
    rt.set_friction_sign("smooth", 0.01)
    fc = truth.reshape(r.n, 14)[:, 12]
    if stribeck:
        rt.set_friction_stribeck(1.25 * fc, np.full(r.n, 0.05))
    tr = _trajectory(r.n, seed, amp=0.3)
    t, q, qd, qdd = tr.sample(200.0)
    tau = rt.inverse_dynamics(q, qd, qdd) + np.random.default_rng(seed + 7).normal(0, noise, (t.size, r.n))
    assert np.mean(np.abs(qd) < 0.05) > 0.05  # the data do visit the Stribeck region
    return r, truth, Log(t=t, q=q, qd=qd, tau=tau, meta={"source": "synthetic"})


def test_identify_with_stribeck_recovers_it_and_unbiases_fc(tmp_path):
    """identify(stribeck=True) on data of a truth with a Stribeck term: fs and vst per joint
    recovered, fc within 1 % (the linear fit alone puts fc 10-15 % high: its Coulomb term
    absorbs the breakaway excess); the term reaches the model's robot() and its JSON."""
    r, truth, log = _stribeck_data(True)
    fc = truth.reshape(r.n, 14)[:, 12]
    kw = dict(method="ols", friction_sign="smooth", friction_sign_velocity=0.01, processing={"cutoff": 40.0},
              load_friction=False)
    lin, _ = identify(r, log, **kw)
    m, fit = identify(r, log, stribeck=True, **kw)
    info = m.meta["stribeck"]
    assert info["kept"] == list(range(1, r.n + 1))
    nf = m.nonlinear_friction
    np.testing.assert_allclose(nf.fs, 1.25 * fc, rtol=0.01)
    np.testing.assert_allclose(nf.vst, 0.05, rtol=0.1)  # the grid: 8.6 % steps
    err_st = np.abs(m.robot().parameters.coulomb / fc - 1)
    err_lin = np.abs(lin.robot().parameters.coulomb / fc - 1)
    assert err_st.max() < 0.01 and err_lin.min() > 0.08
    assert 1 < info["passes"] <= 12
    assert min(info["rms_gain"]) > 0.1
    # the model evaluates it: its torque matches the truth's far better than the linear model's
    rt = r.with_parameters(truth)
    rt.set_friction_sign("smooth", 0.01)
    rt.set_friction_stribeck(1.25 * fc, np.full(r.n, 0.05))
    qd = np.tile(np.linspace(-0.2, 0.2, 81)[:, None], (1, r.n))
    f_true = rt.friction(qd)
    assert np.abs(m.robot().friction(qd) - f_true).max() < 0.4 * np.abs(lin.robot().friction(qd) - f_true).max()
    back = IdentifiedModel.from_json(m.to_json(tmp_path / "m.json"))
    np.testing.assert_allclose(back.robot().friction(qd), m.robot().friction(qd), rtol=0, atol=1e-12)


def test_stribeck_model_json_is_strict_and_keeps_unfitted_joints():
    """A model whose Stribeck term is on some joints only: its JSON has no NaN (an unfitted
    joint's rms is null) and reads back to the same friction."""
    r, truth, log = _stribeck_data(True)
    m, _ = identify(r, log, method="ols", friction_sign="smooth", friction_sign_velocity=0.01,
                    processing={"cutoff": 40.0}, load_friction=False, stribeck=True, stribeck_joints=[0, 1])
    text = m.to_json()
    assert "NaN" not in text and json.loads(text)["nonlinear_friction"]["rms"][2:] == [None] * 4
    back = IdentifiedModel.from_json(text)
    assert back.nonlinear_friction.fitted.tolist() == [True, True, False, False, False, False]
    # the term is part of the arm's identity (thresholds fitted with it name it)
    assert back.arm_parameters_hash() == m.arm_parameters_hash()
    plain = IdentifiedModel.from_json(text)
    plain.nonlinear_friction = None
    assert plain.arm_parameters_hash() != m.arm_parameters_hash()
    qd = np.tile(np.linspace(-0.2, 0.2, 41)[:, None], (1, r.n))
    np.testing.assert_array_equal(back.robot().friction(qd), m.robot().friction(qd))


def test_identify_with_stribeck_keeps_none_without_one_and_refuses_a_dead_band():
    """A truth without the term: no joint gains 2 %, the model is the linear fit's, and a
    dead-band sign (which zeroes s(qd) where the term lives) is refused by name."""
    r, truth, log = _stribeck_data(False)
    kw = dict(method="ols", friction_sign="smooth", friction_sign_velocity=0.01, processing={"cutoff": 40.0},
              load_friction=False)
    lin, _ = identify(r, log, **kw)
    m, _ = identify(r, log, stribeck=True, **kw)
    assert m.meta["stribeck"]["kept"] == [] and m.nonlinear_friction is None
    np.testing.assert_allclose(m.standard, lin.standard, rtol=0, atol=1e-9)
    with pytest.raises(InputError, match="dead_band"):
        identify(r, log, method="ols", friction_sign="dead_band", friction_sign_velocity=0.01, stribeck=True)


def test_fit_stribeck_excess_on_an_analytic_residual():
    """The excess delta exp(-(qd/vst)^2) s(qd) plus a linear part, no noise: delta and vst to
    the grid's resolution; a negative excess gives delta = 0."""
    from mbcd.identification.friction import STRIBECK_VST_CANDIDATES, STRIBECK_VST_RANGE, fit_stribeck_excess

    qd = np.linspace(-0.6, 0.6, 2001)
    s = np.tanh(qd / 0.01)
    y = 0.4 * qd + 0.2 * s - 0.1 + 1.5 * np.exp(-(qd / 0.04) ** 2) * s
    d, v, rms = fit_stribeck_excess(qd, y, s)
    step = (STRIBECK_VST_RANGE[1] / STRIBECK_VST_RANGE[0]) ** (1 / (STRIBECK_VST_CANDIDATES - 1))
    assert v == pytest.approx(0.04, rel=step - 1) and d == pytest.approx(1.5, rel=0.1) and rms < 0.05
    d, v, rms = fit_stribeck_excess(qd, 0.2 * s - 1.0 * np.exp(-(qd / 0.04) ** 2) * s, s)
    assert d == 0.0
