"""Disturbance observers (paper sections 2.2, 3.1, 3.3) on the virtual robot (mbcd.sim).

Ground truth: the MuJoCo UR10e with the default truth (the paper's identified model made
consistent), the observers given the *exact* model (``vr.truth.robot``: same rigid body,
rotor inertia, friction and smooth-sign velocity), and the sim's logged external joint
torque ``tau_ext = J^T F`` of a Push. With sensors off the only model/plant differences
are MuJoCo's integrator (semi-implicit Euler, implicit viscous friction) and the 500 Hz
zero-order-hold command against the observers' trapezoidal integration at 1 kHz: about
0.1-0.2 % of the step here.

Tolerances: "within 1 % of the step after 5 time constants" is the issue's criterion,
per joint against that joint's own step. The time constants each tuning prescribes are
checked against independent references: the momentum, filtered-dynamics and Kalman
observers (first-order lag by construction, see kalman_tuning) against tau_ext passed
through the ideal continuous first-order lag 1/(tau s + 1) (bilinear, scipy); the NDOB
against exp(-beta t) (its guaranteed minimum rate); the sliding-mode observer's linear
part has poles -1/tau and -4/tau (smo_tuning), the super-twisting part only speeds it up.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mbcd.observers as O  # noqa: E402
from mbcd.robots import ur10e  # noqa: E402

TAU = 0.02          # s, time constant every observer is tuned for
T_PUSH = 0.5        # s, push onset
RATE = 1000.0       # Hz
# force at an offset point of the last link, so that every joint sees a torque
PUSH = dict(link=6, force=40.0, direction=(1.0, 1.0, -1.0), point=(0.08, 0.06, 0.0), hold=0.8, release=0.1)


@pytest.fixture(scope="module")
def vr():
    from mbcd.sim import SensorConfig, VirtualRobot

    return VirtualRobot(ur10e(), sensors=SensorConfig.off())


def _observers(model, q_ref):
    return {
        "momentum": O.make_observer("momentum", model, gain=1 / TAU),
        "fdyn": O.make_observer("fdyn", model, cutoff=1 / TAU),
        "ndob": O.make_observer("ndob", model, beta=1 / TAU),
        "smo": O.make_observer("smo", model, s=400.0, time_constant=TAU),
        "kalman": O.make_observer("kalman", model, time_constant=TAU, q_ref=q_ref),
    }


def _push_run(vr, rise):
    from mbcd.sim import Push

    traj = vr.preset("hold", 1.5, np.random.default_rng(0))
    return vr.run(traj, 1.5, rate=RATE, collisions=[Push(t=T_PUSH, rise=rise, **PUSH)]).log


@pytest.fixture(scope="module")
def step_log(vr):
    return _push_run(vr, 1e-3)  # the force rises within one sample: a step at 1 kHz


@pytest.fixture(scope="module")
def ramp_log(vr):
    return _push_run(vr, 0.2)   # smooth (cosine) ramp over 0.2 s


def _first_order_lag(x, tau, dt):
    from scipy import signal

    b, a = signal.bilinear([1.0], [tau, 1.0], fs=1 / dt)
    return signal.lfilter(b, a, x, axis=0)


@pytest.mark.parametrize("shape", ["step", "ramp"])
@pytest.mark.parametrize("kind", ["momentum", "fdyn", "ndob", "smo", "kalman"])
def test_tracks_true_external_torque(vr, step_log, ramp_log, kind, shape):
    log, rise = (step_log, 1e-3) if shape == "step" else (ramp_log, 0.2)
    t, ext = log.t, log.tau_ext
    obs = _observers(vr.truth.robot, log.q[0])[kind]
    est = obs.run(log)
    assert np.all(obs.last_run_status[1:] == O.StepStatus.ok.value)
    held = (t >= T_PUSH + rise) & (t < T_PUSH + rise + PUSH["hold"])
    size = np.abs(ext[held]).min(axis=0)  # the step on each joint, N*m
    assert size.min() > 0.3, f"every joint must see the push: {size}"
    before = (t > 0.1) & (t < T_PUSH)  # after the observers' and the hold's start-up transients
    assert np.all(np.abs(est[before]).max(axis=0) < 0.01 * size), "no estimate before the push"
    settled = held & (t >= T_PUSH + rise + 5 * TAU)
    err = np.abs(est[settled] - ext[settled]).max(axis=0)
    if kind == "ndob":
        # Y = y I, L = Y M^-1 couples the joints through M^-1 (eq. 21): its guarantee is on
        # the error norm, so 1 % of the step's norm (the small wrist steps see leakage)
        e = np.linalg.norm(est[settled] - ext[settled], axis=1).max()
        assert e < 0.01 * np.linalg.norm(size), f"ndob {shape}: |error| / |step| = {e / np.linalg.norm(size)}"
    else:
        assert np.all(err < 0.01 * size), f"{kind} {shape}: error / step {err / size} after 5 time constants"

    # the time constant of the tuning
    dt = 1 / RATE
    k0 = np.searchsorted(t, T_PUSH)
    if shape == "step":
        # not faster than a jump: one sample after the onset the estimate is far from the step
        # (NDOB: in norm; its rate along the light wrist joints is far above beta)
        k1 = k0 + 2
        e1 = np.abs(est[k1] - ext[k1])
        if kind == "ndob":
            assert np.linalg.norm(e1) > 0.5 * np.linalg.norm(size)
        else:
            assert np.all(e1 > 0.5 * size), f"{kind}: {e1 / size}"
    if kind in ("momentum", "fdyn", "kalman") and shape == "step":
        # a first-order lag reaches 1 - 1/e of the step one time constant after it (the
        # force rises over [T_PUSH, T_PUSH + 1 ms] as a cosine: centre T_PUSH + 0.5 ms)
        frac = est[k0 + 1:k0 + 300] / ext[k0 + 1:k0 + 300]  # within the hold
        for j in range(6):
            k = np.flatnonzero(frac[:, j] >= 1 - np.exp(-1))[0]
            # linear interpolation between the samples around the crossing
            a, b = frac[k - 1, j], frac[k, j]
            tc = t[k0 + k] + (1 - np.exp(-1) - a) / (b - a) * dt - (T_PUSH + 0.5e-3)
            tol = 0.05 if kind != "kalman" else 0.08
            assert abs(tc / TAU - 1) < tol, f"{kind} joint {j + 1}: time constant {tc:.4f} s"
    if kind in ("momentum", "fdyn", "kalman") and shape == "ramp":
        # the whole response is tau_ext through the ideal continuous lag 1/(TAU s + 1)
        ref = _first_order_lag(ext, TAU, dt)
        tol = 0.01 if kind != "kalman" else 0.03  # the Kalman is first order only in the limit q_p >> R_p
        dev = np.abs(est - ref)[k0:].max(axis=0)
        assert np.all(dev < tol * size), f"{kind} {shape}: not a lag of {TAU} s: {dev / size}"
    if kind == "ndob" and shape == "step":
        # every error mode converges at least at beta = 1/TAU: |e(t)| <= |e(0)| exp(-beta t)
        for k in (k0 + 20, k0 + 40, k0 + 60):
            e = np.linalg.norm(est[k] - ext[k]) / np.linalg.norm(ext[k])
            assert e < np.exp(-(t[k] - t[k0]) / TAU), (k - k0, e)


def test_momentum_equals_filtered_dynamics_on_a_sim_log(vr):
    """Van Damme et al.: the momentum observer with equal gains L is the filtered-dynamics
    observer with cut-off L (no prewarping), on a moving run with a push and sensor noise
    in the log (q, qd as logged)."""
    from mbcd.sim import Push, SensorConfig, VirtualRobot

    noisy = VirtualRobot(ur10e(), vr.truth, sensors=SensorConfig())
    traj = noisy.preset("ptp", 4.0, np.random.default_rng(2))
    log = noisy.run(traj, 4.0, rate=RATE, collisions=[Push(t=2.0, link=4, force=60.0, rise=0.1)], seed=3).log
    for w in (10.0, 40.0):
        m = O.MomentumObserver(vr.truth.robot, w).run(log)
        f = O.FilteredDynamicsObserver(vr.truth.robot, w, prewarp=False).run(log)
        assert np.abs(m).max() > 5.0
        assert np.max(np.abs(m - f)) < 1e-6, w


def _noise_bound(robot, q, gain, sigma_v, dt):
    """Bound (N*m) on the residual a first-order observer of gain L (1/s) makes from white
    velocity noise sigma_v (rad/s), 6 standard deviations per joint of two independent parts:
    - p = M qd carries M n, which r = L (p - p_hat) passes at gain L (the observer is a
      high-pass for measurement noise): std L sigma_v |M_j| (largest row norm over the run);
    - the friction F(qd) = fv qd + fc tanh(qd/v_s) in u carries at most (fv + fc/v_s) n
      (near rest, where tanh is steepest), which the lag L/(s + L) low-passes: white noise
      of variance s^2 sampled at dt leaves s^2 L dt / 2."""
    Ms = robot.mass_matrix(q[:: max(len(q) // 200, 1)])
    row = np.sqrt(np.max(np.sum(Ms**2, axis=2), axis=0))
    p = robot.parameters
    slope = p.viscous + p.coulomb / robot.friction_sign_velocity
    std = np.hypot(gain * sigma_v * row, slope * sigma_v * np.sqrt(gain * dt / 2))
    return 6.0 * std


@pytest.mark.slow
def test_no_drift_over_10_minutes(vr):
    """Collision-free 10 min point-to-point run at 1 kHz with sensor noise (encoder
    quantisation, qd noise 1e-3 rad/s) and the exact model: the last minute's residual is
    no larger than the first minute's (x 1.5) and within the band the velocity noise
    makes (see _noise_bound), for every observer."""
    from mbcd.sim import SensorConfig, VirtualRobot

    noisy = VirtualRobot(ur10e(), vr.truth, sensors=SensorConfig())
    duration = 600.0
    traj = noisy.preset("ptp", duration, np.random.default_rng(5))
    log = noisy.run(traj, duration, rate=RATE, seed=7).log
    assert not log.collision.any()
    minute = int(60 * RATE)
    sigma = noisy.sensors.velocity_noise
    for kind, obs in _observers(vr.truth.robot, log.q[0]).items():
        est = obs.run(log)
        first = np.abs(est[int(RATE):minute]).max(axis=0)
        last = np.abs(est[-minute:]).max(axis=0)
        assert np.all(last <= 1.5 * first + 1e-3), f"{kind}: drift {first} -> {last}"
        if kind in ("momentum", "fdyn", "kalman"):
            bound = _noise_bound(vr.truth.robot, log.q, 1 / TAU, sigma, 1 / RATE)
            assert np.all(last < bound), f"{kind}: last minute {last} N*m above the noise band {bound}"
