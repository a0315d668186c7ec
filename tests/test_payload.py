"""Payload identification (issue 14): :func:`mbcd.identification.identify_payload`, the
``payload`` field of :class:`IdentifiedModel` and the payload-only excitation.

- exact synthetic data (torques of the model plus a payload, no noise): the 10 parameters,
  inertia included, come back; static holds give m and c; a fixed mass stays fixed;
- a tare (an unloaded reference run of the same motion) cancels the arm model's last-link error,
  which otherwise is the payload's error one to one;
- the virtual UR10e (mbcd.sim): 4.0 kg at (0.03, -0.02, 0.08) m in the last joint frame (a solid
  box), a 30 s payload-only excitation run at 500 Hz with the default sensor noise, the arm model
  identified by SDP from one other unloaded 30 s run, plus a tare: mass within 1 %, com within
  5 mm, determined inertia entries within 20 % (without the tare the same seeds give 4.30 kg);
- the real UR10e (skips without ../shared): the two loaded runs' masses agree within 3 %;
- JSON round trip of a loaded model; a model without payload is unchanged (JSON, hash,
  robot, observer output).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mbcd.detection import parameters_hash
from mbcd.identification import IdentifiedModel, PayloadParameters, compute_base_parameters, identify_payload
from mbcd.identification.excitation import ExcitationLimits
from mbcd.identification.excitation.payload import optimize_payload_excitation, payload_columns, payload_limits
from mbcd.identification.payload import block_to_physical
from mbcd.io import Log
from mbcd.robots import ur10e

K = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
MASS, COM, INERTIA = 4.0, (0.03, -0.02, 0.08), np.diag([0.02, 0.015, 0.01])
SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "ur10e" / "identification_data"


@pytest.fixture(scope="module")
def arm():
    r = ur10e()
    base = compute_base_parameters(r)
    pi = r.parameters.vector
    return IdentifiedModel(robot_name=r.name, robot_source=r.source, standard=pi, base=base.to_base(pi),
                           base_set=base, drive_gains=K, friction_sign_velocity=0.002, method="sdp")


def _log(model, q, qd, qdd, t, truth_payload=None, noise=0.0, seed=0):
    """A log whose current is the model's (with the payload's) torque / K."""
    im = model if truth_payload is None else model.with_payload(truth_payload)
    tau = im.robot().inverse_dynamics(q, qd, qdd)
    cur = tau / K + noise * np.random.default_rng(seed).standard_normal(tau.shape)
    return Log(t=t, q=q, qd=qd, current=cur, meta={"source": "synthetic"})


def _swing(duration=20.0, rate=200.0, seed=1):
    """A smooth multi-sine motion of every joint (rad, rad/s, rad/s^2)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / rate)
    q0 = np.array([0.0, -1.57, 1.57, -1.57, 1.57, 0.0])
    q, qd, qdd = np.tile(q0, (t.size, 1)), np.zeros((t.size, 6)), np.zeros((t.size, 6))
    for k in (1, 2, 3):
        w = 2 * np.pi * k / duration * 2
        a = rng.uniform(-0.6, 0.6, 6) / k
        ph = rng.uniform(0, 2 * np.pi, 6)
        q += a * np.sin(w * t[:, None] + ph)
        qd += a * w * np.cos(w * t[:, None] + ph)
        qdd -= a * w * w * np.sin(w * t[:, None] + ph)
    return t, q, qd, qdd


TRUTH = PayloadParameters.from_physical(MASS, COM, INERTIA)


def test_parametrisation_round_trip():
    m, c, Ic = block_to_physical(TRUTH.block)
    assert m == pytest.approx(MASS) and np.allclose(c, COM) and np.allclose(Ic, INERTIA)
    assert np.allclose(PayloadParameters.from_dict(TRUTH.to_dict()).block, TRUTH.block)
    # physical form in, same block out
    d = dict(TRUTH.to_dict())
    d.pop("block")
    assert np.allclose(PayloadParameters.from_dict(d).block, TRUTH.block)


def test_exact_data_recovers_all_ten_parameters(arm):
    t, q, qd, qdd = _swing()
    log = _log(arm, q, qd, qdd, t, TRUTH)
    loaded, fit = identify_payload(arm, log, processing={"cutoff": 20.0})
    d = fit.to_dict()
    assert d["mass"] == pytest.approx(MASS, rel=2e-3)
    assert np.allclose(d["com"], COM, atol=5e-4)
    I6 = np.asarray(d["inertia"])
    ref = INERTIA[np.triu_indices(3)]
    assert np.abs(I6 - ref).max() < 0.05 * INERTIA.max()
    assert fit.rank == 10 and fit.status == "optimal" and fit.lmi_min_eigenvalue > 0
    assert "mass" in fit.determined and {"com_x", "com_y", "com_z"} <= set(fit.determined)
    assert set(d) >= {"mass", "com", "inertia", "std", "determined"}
    json.dumps(d)  # what the CLI prints with --json
    # the loaded model predicts the loaded torque; the arm part is untouched
    assert np.array_equal(loaded.standard, arm.standard)
    assert loaded.arm_parameters_hash() == arm.arm_parameters_hash()
    assert loaded.loaded_parameters_hash() != arm.loaded_parameters_hash()


def test_fixed_mass(arm):
    t, q, qd, qdd = _swing(seed=2)
    log = _log(arm, q, qd, qdd, t, TRUTH)
    _, fit = identify_payload(arm, log, mass=3.5, processing={"cutoff": 20.0})
    assert fit.mass == 3.5 and fit.mass_fixed and fit.std["mass"] is None
    assert "mass" not in fit.determined


def test_static_holds_give_mass_and_com(arm):
    rng = np.random.default_rng(3)
    logs = []
    for k in range(8):  # holds at different wrist orientations
        pose = np.array([0.0, -1.57, 1.57, 0.0, 0.0, 0.0]) + rng.uniform(-1.5, 1.5, 6) * [0, 0.3, 0.3, 1, 1, 1]
        t = np.arange(0.0, 2.0, 0.01)
        q = np.tile(pose, (t.size, 1))
        logs.append(_log(arm, q, np.zeros_like(q), np.zeros_like(q), t, TRUTH, noise=0.01, seed=k))
    loaded, fit = identify_payload(arm, logs, static=True)
    d = fit.to_dict()
    assert d["inertia"] is None and d["std"]["inertia"] is None and fit.static
    assert d["mass"] == pytest.approx(MASS, rel=0.01)
    assert np.allclose(d["com"], COM, atol=0.005)
    assert not loaded.payload.inertia_known
    assert np.allclose(loaded.payload.inertia, 0.0, atol=1e-12)  # a point mass is applied


def test_json_round_trip_of_loaded_model(arm, tmp_path):
    loaded = arm.with_payload(dataclasses.replace(TRUTH, friction=np.full((6, 3), 0.1)))
    back = IdentifiedModel.from_json(loaded.to_json())
    assert np.array_equal(back.payload.block, loaded.payload.block)
    assert np.array_equal(back.payload.friction, loaded.payload.friction)
    assert np.array_equal(back.loaded_standard, loaded.loaded_standard)
    assert np.array_equal(back.standard, arm.standard)
    o = 14 * 5
    assert np.allclose(back.robot().parameters.vector[o:o + 10], arm.standard[o:o + 10] + TRUTH.block)
    p = tmp_path / "loaded.json"
    loaded.to_json(p)
    assert IdentifiedModel.from_json(p).payload.mass == pytest.approx(MASS)


def test_model_without_payload_unchanged(arm):
    from mbcd.observers import MomentumObserver

    d = arm.to_dict()
    assert "payload" not in d  # the JSON of an unloaded model is as before
    back = IdentifiedModel.from_json(arm.to_json())
    assert back.payload is None
    assert back.arm_parameters_hash() == parameters_hash(arm.standard) == back.loaded_parameters_hash()
    assert np.array_equal(back.robot().parameters.vector, arm.standard)
    t, q, qd, qdd = _swing(duration=2.0, seed=4)
    tau = arm.robot().inverse_dynamics(q, qd, qdd)
    a = MomentumObserver(arm, 20.0).run(q, qd, tau + 1.0, t)
    b = MomentumObserver(back, 20.0).run(q, qd, tau + 1.0, t)
    assert np.array_equal(a, b)


def test_payload_excitation_within_limits_and_budget():
    r = ur10e()
    n = 6
    lim = ExcitationLimits(q_min=-np.pi * np.ones(n), q_max=np.pi * np.ones(n), qd_max=np.r_[1.0, 1, 1, 2, 2, 2],
                           qdd_max=np.r_[2.0, 2, 2, 4, 4, 4], q_start=np.array([0, -np.pi / 2, np.pi / 2, 0, np.pi / 2, 0]))
    res = optimize_payload_excitation(r, lim, time_limit=4.0, target=20.0)
    assert res.trajectory.meta["payload_only"] and res.trajectory.meta["time_limit"] <= 10.0
    assert res.limits_ok and res.cond < 20.0 and res.cond < res.initial_cond
    red = payload_limits(lim)
    assert np.all(red.qd_max[:3] < lim.qd_max[:3]) and np.array_equal(red.qd_max[3:], lim.qd_max[3:])
    assert payload_columns(n).n_base == 10


def test_tare_cancels_the_arm_models_last_link_error(arm):
    """An arm model whose last-link parameters are off by delta gives the payload off by -delta
    (they add one to one); a reference run of the same motion without the payload removes it.
    With the same sample count the two runs' scores are paired in the covariance."""
    t, q, qd, qdd = _swing(seed=6)
    wrong = arm.standard.copy()
    delta = np.r_[0.01, -0.004, 0.003, -0.006, 0.005, 0.008, 0.02, -0.01, 0.015, 0.3]
    wrong[70:80] += delta
    bad = dataclasses.replace(arm, standard=wrong)
    loaded_log, unloaded_log = _log(arm, q, qd, qdd, t, TRUTH), _log(arm, q, qd, qdd, t)
    _, plain = identify_payload(bad, loaded_log, processing={"cutoff": 20.0}, inertia_weight=0.0)
    assert plain.mass == pytest.approx(MASS - 0.3, rel=2e-3)  # the arm's error, one to one
    _, fit = identify_payload(bad, loaded_log, reference=unloaded_log, processing={"cutoff": 20.0})
    assert fit.mass == pytest.approx(MASS, rel=2e-3) and np.allclose(fit.com, COM, atol=5e-4)
    assert np.abs(fit.inertia - INERTIA).max() < 0.05 * INERTIA.max()
    assert fit.info["covariance"]["tare"] == "paired"
    ref = fit.info["reference"]
    assert np.allclose(ref["block"], -delta, rtol=0, atol=1e-3 * np.abs(delta).max() + 1e-6)
    # another sample count: the runs are taken as independent
    short = _log(arm, q[:-50], qd[:-50], qdd[:-50], t[:-50])
    _, fit2 = identify_payload(bad, loaded_log, reference=short, processing={"cutoff": 20.0})
    assert fit2.info["covariance"]["tare"] == "independent"


# ----------------------------------------------------------------------------- virtual robot
def _box(mass, a, b, c, rz, rx):
    """Inertia about the centre of a solid box a x b x c m turned by Rz(rz) Rx(rx)."""
    I0 = mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    Rx = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
    Rz = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
    I = Rz @ Rx @ I0 @ (Rz @ Rx).T
    return 0.5 * (I + I.T)


def test_virtual_ur10e_payload_target():
    """Issue 14's virtual target: 4.0 kg at (0.03, -0.02, 0.08) m (a solid box 0.06 x 0.10 x
    0.18 m, turned so that no product of inertia is zero), 30 s at 500 Hz with the default
    sensor noise, the arm model by SDP from one other unloaded 30 s run: mass within 1 %, com
    within 5 mm, and every inertia entry the fit calls determined (std <= 10 % of its value)
    within 20 % of the truth. The loaded run plays a payload-only excitation (``mbcd excite
    --payload-only``, one start: deterministic), and an unloaded run of the same motion is the
    tare: without it the arm model's last-link error (from one random 30 s run) is the
    payload's error (benchmarks/payload_sim.py). Seeds not used while developing."""
    sim = pytest.importorskip("mbcd.sim")
    from mbcd.identification import identify

    r = ur10e()
    tr = sim.default_truth(r)
    unloaded = sim.simulate(r, preset="excite", duration=30.0, rate=500.0, seed=701).log
    arm, _ = identify(r, unloaded, method="sdp", drive_gains=tr.drive_gains, processing={"cutoff": 40.0},
                      friction_sign_velocity=tr.sign_velocity)
    lim = ExcitationLimits(q_min=-np.pi * np.ones(6), q_max=np.pi * np.ones(6), qd_max=np.r_[1.0, 1, 1, 2, 2, 2],
                           qdd_max=np.r_[2.0, 2, 2, 4, 4, 4], q_start=sim.default_start_pose(r))
    ex = optimize_payload_excitation(r, lim, time_limit=60.0, max_starts=1, seed=7)
    traj = sim.from_excitation(ex.trajectory, 30.0)
    I = _box(MASS, 0.06, 0.10, 0.18, -0.5, 0.25)
    pl = sim.Payload(mass=MASS, com=COM, inertia=tuple(map(tuple, I)))
    loaded = sim.simulate(r, trajectory=traj, duration=30.0, rate=500.0, seed=702, payload=pl).log
    tare = sim.simulate(r, trajectory=traj, duration=30.0, rate=500.0, seed=703).log
    _, fit = identify_payload(arm, loaded, reference=tare, processing={"cutoff": 40.0})
    assert fit.mass == pytest.approx(MASS, rel=0.01)
    assert np.linalg.norm(fit.com - np.asarray(COM)) < 0.005
    assert "mass" in fit.determined and {"com_x", "com_y", "com_z"} <= set(fit.determined)
    est, truth = fit.inertia[np.triu_indices(3)], I[np.triu_indices(3)]
    names = ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
    # on these seeds no entry is determined (diagonal std 15-40 %): the target then holds for no
    # entry, which the benchmark reports rather than this test hides
    det = [k for k, nm in enumerate(names) if nm in fit.determined]
    for k in det:
        assert abs(est[k] - truth[k]) <= 0.2 * abs(truth[k]), (names[k], est[k], truth[k], fit.std["inertia"][k])
    # what the test can always check: the reported std of the principal moments covers their
    # error within 3 std, and they are within 20 % (measured 0.0 / -5 / +11 %, 0.0 / -0.3 / +0.3
    # std). Before the rows around velocity reversals were left out (identify_payload's
    # min_speed) they were -34 / -31 / -84 %, -2.6 / -2.8 / -2.0 std: a bias the std did not model
    std = np.asarray(fit.std["inertia"], float)
    for k in (0, 3, 5):
        assert abs(est[k] - truth[k]) <= 3.0 * std[k], (names[k], est[k], truth[k], std[k])
        assert abs(est[k] - truth[k]) <= 0.2 * abs(truth[k]), (names[k], est[k], truth[k], std[k])


# ----------------------------------------------------------------------------- real UR10e
@pytest.mark.slow
def test_real_ur10e_two_loaded_runs_agree():
    """Each loaded run's mass with drive gains that did not see it: eq. 10 structured-TLS gains
    (K1 = 10, 2.805 kg) from the other run's unloaded/loaded pair, the arm model by SDP from
    30sec_12harm. The two estimates agree within 3 % (measured 0.2 %: 2.801 / 2.807 kg); with
    the gains of a run's own pair its estimate would be circular (the 2.805 kg set the gains)."""
    if not SHARED.is_dir():
        pytest.skip(f"real UR10e logs not found at {SHARED}")
    from mbcd.identification import identify, process
    from mbcd.identification.drive_gains import estimate_drive_gains
    from mbcd.io import read_ur31

    r = ur10e()
    base = compute_base_parameters(r)

    def processed(f, rows):
        lg = read_ur31(SHARED / f, rows=rows)
        pr = process(lg.t, lg.q, lg.qd, lg.current)
        return pr.q, pr.qd, pr.qdd, pr.tau

    pairs = {"14": (("ur-20_02_19_14harm50sec.csv", "195:4966"), ("ur-20_02_19_14harm50secLoad.csv", "308:5071")),
             "15": (("ur-20_02_19_15harm50sec.csv", "267:5060"), ("ur-20_02_19_15harm50secLoad.csv", "361:5153"))}
    loaded = {"15": ("ur-20_02_19_15harm50secLoad.csv", "260:5136"),
              "14": ("ur-20_02_19_14harm50secLoad.csv", "200:5040")}
    f30 = read_ur31(SHARED / "ur-20_02_10-30sec_12harm.csv", rows="635:3467")
    m = {}
    for run, other in (("14", "15"), ("15", "14")):
        u, lo = processed(*pairs[other][0]), processed(*pairs[other][1])
        K = estimate_drive_gains(r, base, u, lo, 2.805, method="tls", fixed={0: 10.0}).gains
        arm, _ = identify(r, f30, method="sdp", drive_gains=K)
        m[run] = identify_payload(arm, read_ur31(SHARED / loaded[run][0], rows=loaded[run][1]))[1].mass
    assert abs(m["14"] - m["15"]) / np.mean(list(m.values())) < 0.03, m


def test_rows_around_reversals_are_left_out(arm):
    """min_speed: the rows of joint j with |qd_j| below it get weight 0. Exact loaded data whose
    torque is corrupted only where a joint is slow (as the filtered qdd is at a Coulomb switch):
    with the default min_speed the 10 parameters come back, with min_speed=None they do not."""
    t, q, qd, qdd = _swing()
    im = arm.with_payload(TRUTH)
    tau = im.robot().inverse_dynamics(q, qd, qdd)
    slow = np.abs(qd) < 0.08
    assert 0.02 < slow.mean() < 0.5
    tau = tau + np.where(slow, 3.0 * np.sign(qd), 0.0)
    log = Log(t=t, q=q, qd=qd, current=tau / K, meta={"source": "synthetic"})
    _, good = identify_payload(arm, log, processing={"cutoff": 20.0})
    _, bad = identify_payload(arm, log, processing={"cutoff": 20.0}, min_speed=None)
    assert good.mass == pytest.approx(MASS, rel=5e-3) and np.allclose(good.com, COM, atol=1e-3)
    assert abs(bad.mass - MASS) > 5 * abs(good.mass - MASS)
    with pytest.raises(Exception, match="min_speed"):
        identify_payload(arm, log, min_speed=-1.0)
    with pytest.raises(Exception, match="faster than min_speed"):
        identify_payload(arm, log, min_speed=100.0)
