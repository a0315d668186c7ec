"""End-to-end identification on the virtual robot (issue 4, "Done when: on the virtual robot").

The MuJoCo virtual robot (mbcd.sim) with the default truth (UR10e: the paper's Tables 1-2
made consistent; Panda: nominal + friction) runs an eq. 4 excitation unloaded and with
a payload of known mass; we identify the drive gains from the pair (eqs. 9-10), the base
parameters by OLS and SDP (eqs. 6-8) with those gains, and validate on a different run.

Sensor set-up: current noise sigma_i = 0.02 A (torque noise K*sigma_i, the "injected torque
noise"), encoder quantisation 2*pi/2^20 rad, and *no* velocity noise: the sim's controller
feeds measured velocity through Kd (~1000 N*m*s/rad on UR10e joint 2), so 1e-3 rad/s of
velocity noise becomes ~1.6 N*m of real, high-frequency motor torque that no model of the
filtered motion predicts; it is not measurement noise and would dominate the validation RMS.
The identification uses the truth's smooth sign (``friction_sign_velocity = truth.sign_velocity``).

Processing: 40 Hz zero-phase cut-off at 200 Hz logging. At each velocity reversal the
truth's Coulomb torque (fc = 13.3 N*m on UR10e joint 2) switches within v_s = 0.01 rad/s,
i.e. in ~10-20 ms; the controller cannot follow, so the real acceleration has a short spike
that a 20 Hz filter smears (the model then predicts the full friction step with a smoothed
inertial term). Measured on validation seed 27: the *truth's own* RMS is 1.33x the injected
noise on joint 2 at 20 Hz (so no identified model can reach 1.2x), 1.09x at 40 Hz; the
encoder quantisation fed through Kp (0.05 N*m on joint 2) and the logged torque (equal to the
truth's inverse dynamics at the exact state, to 1e-12) are not the cause. The default 5 Hz is
worse still (~0.7 N*m bias on joints 1-2).

The payload is 5 kg with its centre 0.1 m off every flange axis (the paper's remark after
eq. 10: a heavy load not aligned with the end-effector axis); with a light on-axis load the
current noise in the regressor of eq. 10 (errors in variables) biases the weakly loaded
gains (K1, K5) by 10-40 %.

Excitation: eq. 4 with random coefficients. For the Panda each joint is scaled on its own
to its velocity (0.8 of the limit), acceleration (3 rad/s^2) and position limits
(:func:`_coeffs`). The sim's ``excite`` preset (used for the UR10e, whose +-2 pi joints never
hit a position limit) scales all joints by one factor, which on the Panda is set by
joint 2 (start -0.79 rad, limit -1.76 rad) to 9 %: the arm then moves < 0.3 rad/s and
< 1 rad/s^2, K1 comes out 1.2 for 10 and the SDP data are nearly rank deficient; no one
identifies a robot on such a run. Period 10 s (3 periods in the 30 s run) for more
acceleration at the same position range. The identification runs (unloaded and loaded) are
the best of :data:`CANDIDATES` random draws by the paper's criterion cond(W_b) (a cheap
excitation design) among those whose nominal torque (with the known payload) stays below
:data:`TORQUE_MARGIN` of the effort limits; the validation run is one plain random draw. A
single random draw is not an exciting trajectory: UR10e seed 31 (cond 67; the best of 8 is
22) barely separates joint 2's gravity terms from its offset fo_2, and its model predicts
validation run 37 at 1.38x the noise on joint 2 (the truth: 1.03x); its HAC prediction std
on that run (0.14 N*m) says so. Panda: 5 kg at these accelerations needs 1.04-1.28x the
87 N*m / 12 N*m limits on some draws (seeds 22, 32), hence the torque screen.
Controller: the Panda's runs at 1 kHz (the rate of Franka's FCI). At the sim's default 500 Hz
the PD gains, tuned on the start pose's inertia, make joint 3 a discrete-time limit cycle at
poses where its inertia is lower (qdd +-1200 rad/s^2, bang-bang at 87 N*m: "seed 21
saturating"); at 1 kHz it is stable.
Drive gains for the identification come from the
structured TLS (errors in the currents, :func:`mbcd.identification.drive_gains.structured_tls`):
OLS is biased by the current noise (Panda K1 -1.5 %, ~12 of its own sigmas).

Parameter std: the HAC (prewhitened Newey-West) covariance of
:mod:`mbcd.identification.estimation`. With the white-noise std, only 55-79 % of the UR10e's
base parameters are within 2 std of the truth (5 seeds); with HAC 86-93 %, and the issue's
"within 2 % where the relative std < 1 %" holds on every seed (:func:`test_seed_robustness`).
"""
from __future__ import annotations

import numpy as np
import pytest

from mbcd.errors import FitError
from mbcd.identification import (compute_base_parameters, identify, lmi_min_eigenvalues, observation, ols,
                                 process, validate)
from mbcd.identification.drive_gains import estimate_drive_gains
from mbcd.robots import panda, ur10e

sim = pytest.importorskip("mbcd.sim")

RATE = 200.0
DURATION = 60.0
CURRENT_NOISE = 0.02  # A
PROCESSING = {"cutoff": 40.0}
PAYLOAD_MASS = 5.0
PAYLOAD = dict(mass=PAYLOAD_MASS, com=(0.1, 0.1, 0.1), inertia=np.diag([0.01, 0.012, 0.008]))
#: UR10e: the sim's preset (one scale for all joints; its joints have +-2 pi, so position
#: limits do not bind); Panda: each joint scaled to its own limits (module docstring)
EXCITE = {"ur10e": {"speed": 0.8, "accel": 3.0, "period": 15.0, "harmonics": 6},
          "panda": {"speed": 0.8, "accel": 3.0, "period": 10.0, "harmonics": 5, "margin": 0.1}}
#: controller rate, Hz (module docstring: Panda at the FCI's 1 kHz)
CONTROL_RATE = {"ur10e": 500.0, "panda": 1000.0}
#: random eq. 4 draws per identification run; the one with the lowest cond(W_b) is used
CANDIDATES = 8
#: fewest base parameters with a relative (HAC) std < 1 % for the criterion not to be empty
#: (measured 22-28 of 58 on the UR10e; 9 of 69 on the Panda at seed 1: its light links have
#: small parameters, so few reach 1 %)
MIN_WELL_DETERMINED = {"ur10e": 15, "panda": 5}
#: a candidate's nominal inverse-dynamics torque must stay below this fraction of the limits
TORQUE_MARGIN = 0.8


def _fit(setup, method):
    f = setup["fits"][method]
    if isinstance(f, FitError):
        raise f
    return f


def _coeffs(robot, seed, speed, accel, period, harmonics, margin, draw=0):
    """Random eq. 4 coefficients (wf, a, b, c), each joint scaled to its own limits: |qd| <=
    speed * velocity limit (rad/s), |qdd| <= accel (rad/s^2), q inside the position limits
    less ``margin`` (rad), at rest at the start pose at 0 and T (the study's stage function
    :func:`mbcd.workflow.study.identification.per_joint_excitation`)."""
    from mbcd.sim.simulator import default_start_pose
    from mbcd.workflow.study.identification import per_joint_excitation

    rng = np.random.default_rng(_rng_key(seed, draw))
    return per_joint_excitation(robot, rng, default_start_pose(robot), speed, accel, period, harmonics, margin)


def _rng_key(seed, draw):
    return [seed, 1] if draw == 0 else [seed, 1, draw]  # draw 0: the historical single draw


def _trajectory(vr, robot, seed, draw=0):
    if robot.name == "panda":
        return vr.preset("excite", DURATION, None, coeffs=_coeffs(robot, seed, **EXCITE["panda"], draw=draw))
    return vr.preset("excite", DURATION, np.random.default_rng(_rng_key(seed, draw)), **EXCITE[robot.name])


def _design(vr, robot, base, seed, payload=None):
    """The identification trajectory: of :data:`CANDIDATES` random draws, those whose nominal
    torque (with the known payload) stays within TORQUE_MARGIN of the effort limits, the one
    with the lowest cond of the column-scaled W_b (eq. 5, one period at 20 Hz). Returns
    (trajectory, draw index, cond)."""
    from mbcd.sim.truth import with_payload

    period = EXCITE[robot.name]["period"]
    t = np.arange(0.0, period, 0.05)
    planner = robot.with_parameters(with_payload(robot.parameters.vector, payload))
    best = None
    for draw in range(CANDIDATES):
        traj = _trajectory(vr, robot, seed, draw)
        q, qd, qdd = traj(t)
        if np.any(np.abs(planner.inverse_dynamics(q, qd, qdd)) > TORQUE_MARGIN * robot.effort_limit):
            continue
        Wb = base.regressor(robot.regressor(q, qd, qdd))
        c = float(np.linalg.cond(Wb / np.linalg.norm(Wb, axis=0)))
        if best is None or c < best[2]:
            best = (traj, draw, c)
    assert best is not None, f"no candidate excitation within the torque limits (seed {seed})"
    return best


def _run(robot, truth, seed, base=None, payload=None):
    """A 30 s run; with ``base`` the designed identification trajectory (:func:`_design`),
    without it one random draw (validation)."""
    from mbcd.sim.simulator import ControllerConfig

    vr = sim.VirtualRobot(robot, truth, controller=ControllerConfig(rate=CONTROL_RATE[robot.name]),
                          sensors=sim.SensorConfig(velocity_noise=0.0, current_noise=CURRENT_NOISE))
    traj = _trajectory(vr, robot, seed) if base is None else _design(vr, robot, base, seed, payload)[0]
    res = vr.run(traj, DURATION, rate=RATE, seed=seed)
    assert res.log.meta["sim"]["saturated_samples"] == 0, (robot.name, seed)
    return res


def _identify_case(robot, seed, methods=("ols", "sdp"), covariance="hac"):
    """The whole pipeline for one seed: identification runs ``seed`` (unloaded) and ``seed + 1``
    (loaded), validation run ``seed + 6``."""
    payload = sim.Payload(**PAYLOAD)
    truth = sim.default_truth(robot)
    truth_l = sim.default_truth(robot, payload=payload)
    robot.friction_sign_velocity = truth.sign_velocity
    base = compute_base_parameters(robot)
    unloaded = _run(robot, truth, seed, base)
    loaded = _run(robot, truth_l, seed + 1, base, payload)
    other = _run(robot, truth, seed + 6)
    runs = []
    for s in (unloaded, loaded):
        pr = process(s.log.t, s.log.q, s.log.qd, s.log.current, **PROCESSING)
        runs.append((pr.q, pr.qd, pr.qdd, pr.tau))
    gains = estimate_drive_gains(robot, base, runs[0], runs[1], PAYLOAD_MASS, method="tls",
                                 friction_sign_velocity=truth.sign_velocity)
    fits = {}
    for m in methods:
        try:
            fits[m] = identify(robot, unloaded.log, method=m, drive_gains=gains.gains,
                               friction_sign_velocity=truth.sign_velocity, base=base,
                               processing=PROCESSING, covariance=covariance)
        except FitError as exc:  # reported by the tests that need it
            fits[m] = exc
    return dict(robot=robot, truth=truth, base=base, runs=runs, gains=gains, fits=fits, other=other,
                unloaded=unloaded)


@pytest.fixture(scope="module", params=["ur10e", "panda"])
def setup(request):
    robot = {"ur10e": ur10e, "panda": panda}[request.param]()
    return _identify_case(robot, 1)


def test_drive_gains_within_2_percent(setup):
    K = setup["truth"].drive_gains
    err = {}
    for method in ("ols", "tls", "constrained"):
        res = setup["gains"] if method == "tls" else estimate_drive_gains(
            setup["robot"], setup["base"], *setup["runs"], PAYLOAD_MASS, method=method,
            friction_sign_velocity=setup["truth"].sign_velocity)
        # the 2 % holds for the structured TLS (the default of the demo and the README);
        # OLS and its constrained variant carry the errors-in-variables bias of the current
        # noise inside eq. 10's matrix (attenuation towards 0, which more data does not remove:
        # Panda K1 comes out 2.0 % low on 60 s runs): they are held to 3 %
        np.testing.assert_allclose(res.gains, K, rtol=0.02 if method == "tls" else 0.03, err_msg=method)
        assert not res.poorly_determined.any() and not res.warnings
        err[method] = np.abs(res.gains / K - 1)
    # the TLS std is consistent with its error (no gain off by > 5 sigma + 0.1 %); OLS's is
    # not meant to be: its error is mostly the errors-in-variables bias, not covered by std
    res = setup["gains"]
    assert (np.abs(res.gains - K) <= 5 * res.std + 0.001 * K).all(), (res.gains, res.std)
    # and the structured TLS removes that bias where it matters: the worst gain is better
    assert err["tls"].max() < err["ols"].max(), err


def test_fixed_reference_gain(setup):
    K = setup["truth"].drive_gains
    res = estimate_drive_gains(setup["robot"], setup["base"], *setup["runs"], PAYLOAD_MASS,
                               fixed={0: float(K[0])}, friction_sign_velocity=setup["truth"].sign_velocity)
    assert res.gains[0] == K[0] and res.std[0] == 0 and res.fixed[0] and not res.fixed[1:].any()
    np.testing.assert_allclose(res.gains, K, rtol=0.02)


def _base_errors(setup, fit):
    base, truth = setup["base"], setup["truth"]
    pb_true = base.to_base(truth.robot.parameters.vector)
    return fit.pi_b - pb_true, np.abs(fit.pi_b - pb_true) / np.abs(pb_true)


@pytest.mark.parametrize("method", ["ols", "sdp"])
def test_base_parameters_match_truth(setup, method):
    """The issue's criterion with the HAC std: every base parameter whose relative std is
    below 1 % is within 2 % of the truth; and the std is honest: >= 80 % of all base
    parameters within 2 std (nominal 95 %; the bias of the filtered Coulomb transient and of
    MuJoCo's implicit damping, J_j + h fv_j, is not in any std)."""
    model, fit = _fit(setup, method)
    labels = np.array(setup["base"].labels)
    err, rel_err = _base_errors(setup, fit)
    assert fit.info["covariance"]["kind"] == "hac"
    good = fit.relative_std < 0.01
    print(setup["robot"].name, method, "std < 1 %:", int(good.sum()), "of", good.size, "worst error",
          rel_err[good].max(), "within 2 std:", np.mean(np.abs(err) < 2 * fit.std))
    assert good.sum() >= MIN_WELL_DETERMINED[setup["robot"].name], good.sum()
    assert rel_err[good].max() < 0.02, (method, labels[good][np.argmax(rel_err[good])], rel_err[good].max())
    assert np.mean(np.abs(err) < 2 * fit.std) >= 0.8


@pytest.mark.parametrize("method", ["ols", "sdp"])
def test_validation_rms_near_injected_noise(setup, method):
    model, _ = setup["fits"][method]
    v = validate(model, setup["other"].log, **PROCESSING)
    noise = setup["truth"].drive_gains * CURRENT_NOISE  # N*m, the injected torque noise
    assert (v.rms <= 1.2 * noise).all(), (method, v.rms / noise)
    assert (v.rms >= 0.9 * noise).all()  # it cannot beat the noise it is compared against


def test_sdp_consistent_where_ols_need_not_be(setup):
    sdp_model, sdp_fit = _fit(setup, "sdp")
    assert sdp_fit.status == "optimal"
    assert lmi_min_eigenvalues(sdp_model.standard, "full").min() >= -1e-8
    p = sdp_model.standard.reshape(-1, 14)
    assert (p[:, 10:13] >= -1e-8).all()
    ols_model, ols_fit = _fit(setup, "ols")
    # OLS standard vector (dependent parameters nominal) reports its own LMI values; no claim
    lmi_min_eigenvalues(ols_model.standard, "full")
    # the SDP reached its optimum: the (consistent) truth is a feasible point, so the SDP's
    # residual cannot exceed the truth's on the same data; and it cannot beat OLS
    robot, truth = setup["robot"], setup["truth"]
    assert lmi_min_eigenvalues(truth.robot.parameters.vector, "full").min() > 1e-7
    q, qd, qdd, cur = setup["runs"][0]
    Wb, T = observation(robot, setup["base"], q, qd, qdd, cur * setup["gains"].gains)
    ssr = {k: float(np.sum((T - Wb @ v) ** 2)) for k, v in
           (("sdp", sdp_fit.pi_b), ("ols", ols_fit.pi_b), ("truth", setup["base"].to_base(truth.robot.parameters.vector)))}
    assert ssr["ols"] * (1 - 1e-9) <= ssr["sdp"] <= ssr["truth"] * (1 + 1e-6), ssr


#: seeds of the robustness check (identification runs seed, seed + 1; validation seed + 6)
SEEDS = {"ur10e": (1, 11, 21, 31, 41), "panda": (1, 11, 21, 31, 41)}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur10e", "panda"])
def test_seed_robustness(name):
    """The issue's virtual-robot criteria on several seeds (module docstring for the set-up):
    no saturation; drive gains within 2 %; the truth itself and the OLS and SDP models within
    1.2x the injected torque noise on the validation run; base parameters with relative std
    < 1 % within 2 % of the truth; and, pooled over the seeds, the fraction of base parameters
    within 2 HAC std of the truth close to the nominal 95 % (>= 85 %; the white std: far less).
    Measured (UR10e, 5 seeds): validation <= 1.09x; worst error among the < 1 % std parameters
    1.9 %; HAC coverage 0.86-0.93 per seed (pooled 0.89), white 0.55-0.79 (0.67); Panda (5
    seeds): <= 1.02x, 0.85 %, HAC 0.99-1.0 (0.991: slightly conservative), white 0.61-0.83."""
    from mbcd.identification import IdentifiedModel

    robot = {"ur10e": ur10e, "panda": panda}[name]()
    cover = {"hac": [], "white": []}
    report = []
    for seed in SEEDS[name]:
        case = _identify_case(robot, seed)
        truth, base = case["truth"], case["base"]
        np.testing.assert_allclose(case["gains"].gains, truth.drive_gains, rtol=0.02, err_msg=str(seed))
        noise = truth.drive_gains * CURRENT_NOISE
        tm = IdentifiedModel(robot_name=robot.name, robot_source=robot.source,
                             standard=truth.robot.parameters.vector,
                             base=base.to_base(truth.robot.parameters.vector), base_set=base,
                             drive_gains=truth.drive_gains, friction_sign_velocity=truth.sign_velocity)
        ratio_truth = validate(tm, case["other"].log, **PROCESSING).rms / noise
        assert (ratio_truth <= 1.2).all(), (seed, ratio_truth)
        for m in ("ols", "sdp"):
            model, fit = _fit(case, m)
            ratio = validate(model, case["other"].log, **PROCESSING).rms / noise
            assert (ratio <= 1.2).all(), (seed, m, ratio, ratio_truth)
            err, rel_err = _base_errors(case, fit)
            good = fit.relative_std < 0.01
            assert good.sum() >= MIN_WELL_DETERMINED[name], (seed, m, good.sum())
            assert rel_err[good].max() < 0.02, (seed, m, rel_err[good].max())
            report.append((seed, m, float(ratio.max()), float(rel_err[good].max())))
        _, fit = _fit(case, "ols")
        err, _ = _base_errors(case, fit)
        cover["hac"].append(np.abs(err) < 2 * fit.std)
        white = ols(*observation(robot, base, *case["runs"][0][:3], case["runs"][0][3] * case["gains"].gains),
                    robot.n_joints, covariance="white")
        cover["white"].append(np.abs(white.pi_b - base.to_base(truth.robot.parameters.vector)) < 2 * white.std)
    frac = {k: float(np.mean(np.concatenate(v))) for k, v in cover.items()}
    print(name, "seed, method, max validation RMS / noise, max rel. error (std < 1 %):", report)
    print(name, "fraction of base parameters within 2 std:", frac,
          {k: [round(float(np.mean(c)), 2) for c in v] for k, v in cover.items()})
    assert 0.85 <= frac["hac"] <= 0.995, frac
    assert frac["white"] < frac["hac"] - 0.1, frac


def test_sdp_is_optimal_on_a_plain_simulated_excitation_run():
    """What a user gets from `mbcd simulate --preset excite --duration 30 --rate 200` then
    `mbcd identify --method sdp`: Clarabel stopped at 'optimal_inaccurate' on this run when
    the objective was the squared norm; as one second-order cone it is optimal and consistent."""
    from mbcd.identification import identify

    log = sim.simulate(ur10e(), preset="excite", duration=30.0, rate=200.0, seed=1).log
    model, fit = identify(ur10e(), [log], method="sdp", drive_gains=np.asarray(log.meta["drive_gains"]))
    assert fit.status == "optimal" and fit.info.get("solver_retry") is None
    assert lmi_min_eigenvalues(model.standard, "full").min() >= -1e-8
