"""Detection scenarios on the virtual UR10e and Panda (issues 6 and 11), shared by
``benchmarks/detection.py`` and ``tests/test_detection_sim.py``.

A thin driver: the stages are the application layer's (:mod:`mbcd.workflow.study`: truth,
identification runs, drive gains, identification with fallbacks, fit and held-out runs,
collision cases, scheme fits, evaluation), the numbers :mod:`mbcd.workflow.config`'s
(:class:`~mbcd.workflow.config.DetectionStudyConfig`, :data:`~mbcd.workflow.config.ROBOTS`),
shared with the demo. The module-level names below are that config's, kept for the benchmark
and the tests (``MARGIN`` and ``MIN_DURATION`` may be set before fitting: ``--margin``).

Set-up (one :class:`Scenario` per robot, :data:`ROBOTS`):

- the truth: DRAWN from a truth seed (:func:`drawn_truth`, seeds in :data:`ROBOTS` that no
  other test or benchmark uses): the robot's default truth (UR10e: the paper's Tables 1-2
  made consistent; Panda: nominal + friction) with each link's rigid body scaled by
  U(0.92, 1.08) (stays physically consistent), rotor inertia x U(0.8, 1.2), fv and fc
  x U(0.8, 1.25), fo x U(0.5, 1.5), drive gains x U(0.95, 1.05), plus Stribeck friction
  the identification model F(qd) = fv qd + fc tanh(qd/v_s) + fo lacks (static friction
  U(1.1, 1.4) x fc per joint, v_st U(0.03, 0.08) rad/s). Nothing in the thresholds or the
  scenario was tuned on these draws;
- the model: IDENTIFIED from simulated excitation runs (eqs. 9-10 drive gains by structured
  TLS from an unloaded/loaded pair, then eqs. 6-8 SDP, OLS if the SDP fails), not the truth;
- the detection runs: sensor noise on (encoder 2^20 counts/rev, velocity 1e-3 rad/s, motor
  current 0.02 A) and tau = K_identified * current (what a real robot logs), 1 kHz logging;
  the 100 Hz set is the same runs decimated by 10. The log's ``i_target`` (the reference's
  feed-forward / K, as a UR's target current) gives the standstill scheme its command;
- thresholds are fitted on collision-free runs (:data:`FIT_RUNS`: point-to-point,
  excitation, point-to-point runs with long stops and three holds, 5 min, a third of it at
  rest like the held-out operation) that are never used for testing; false alarms are
  counted on other seeds (``HELD_OUT_SEED0``+): point-to-point, excitation, point-to-point
  with 2.5-4 s stops and holds at random poses not in the fit.

Schemes (:data:`SCHEMES`): each observer with static bounds, the multi-observer scheme
(NDOB beta = 5 and beta = 30, OR), band-pass two channels (unfiltered + 1-20 Hz band on
the momentum observer), time-varying bounds, friction-aware bounds and the standstill-aware
scheme (:mod:`mbcd.detection.standstill`) on the momentum observer, and, when the fits accept
``false_alarm_rate=``, static / friction-aware / standstill bounds for a target false-alarm
rate (:data:`TARGET_RATE` per hour).

Collision set: hard impacts on a rigid box, firm pushes (50-150 N over 100-300 ms, issue 6)
and gentle pushes (issue 11, :func:`gentle_cases`: 8-20 N rising over 0.3-0.6 s, on an arm
holding a pose after a move and on a moving arm).

Margin: ``MARGIN = 0.5`` (bounds widened by half the observed half-range on each side), not
the paper's 5-10 %. With 0.1 every scheme raised false alarms on held-out collision-free
motion (momentum: ~590 per hour, time-varying: ~2500 per hour, 5 min at 1 kHz). They were
not at velocity reversals (Stribeck) but on the wrist joints, whose bounds are only
0.4-0.7 N*m: on trajectories the fit never saw, the identified model's error there plus the
noise exceeds the fitted extremes by a few hundredths of a N*m. Widening by 0.5 h adds
~0.2-0.4 N*m on those joints and 1-2 N*m on joints 1-2, costs ~3 ms of median push delay,
and gave zero false alarms over 30 min (benchmarks/results/detection.json).

Hard collisions chatter (the box bounces), so contact flags closer than ``MERGE_GAP`` are one
collision; the 100 Hz runs are scored against the 1 kHz flag they were decimated from, so
their delays count from the true onset.
"""
from __future__ import annotations

import functools
import warnings

import numpy as np

from mbcd.detection import evaluate_run, summarize  # noqa: F401  (used by benchmarks/detection.py)
from mbcd.errors import FitError
from mbcd.workflow import study
from mbcd.detection.standstill import DEFAULT_LOW_PASS_CHANNEL  # noqa: E402
from mbcd.workflow.config import BENCH_OBSERVERS, BENCH_SCHEMES, DETECTION_STUDY, ROBOTS, TARGET_RATE  # noqa: F401
from mbcd.workflow.study import Case, SchemeFit, Study, decimate as _decimate
from mbcd.workflow.study import collision_set, fit_logs, free_run, held_out_free, materialise  # noqa: F401

C = DETECTION_STUDY
RATE = C.rate               # Hz, logging rate of the detection runs
DECIMATE = C.decimate       # 1 kHz -> 100 Hz
#: Hz, the standstill scheme's low-pass channel (0: the raw channel only; ``--low-pass-channel``)
LOW_PASS = DEFAULT_LOW_PASS_CHANNEL
MARGIN = C.margin           # relative widening (see the module docstring: why not the paper's 5-10 %)
MIN_DURATION = C.min_duration  # samples above the bound before an event
MERGE_GAP = C.merge_gap     # s: contact flags this close are one collision (a rigid impact bounces)
ID_RATE = C.id_rate
DRIVE_GAIN_METHOD = C.drive_gain_method  # eq. 10 (mbcd.identification.drive_gains)
PAYLOAD = ROBOTS["ur10e"].payload
FIT_RUNS = C.fit_runs
HELD_OUT_SEED0 = C.held_out_seed0  # collision-free test runs use seeds from here on
HELD_OUT_KINDS = C.held_out_kinds
OBSERVERS = BENCH_OBSERVERS
SCHEMES = BENCH_SCHEMES
HARD_BOX_HALF_SIZE = C.hard_box_half_size
BAND = C.band
GENTLE_FORCES, GENTLE_RISES = C.gentle_forces, C.gentle_rises
Scenario = Study
drawn_truth = study.drawn_truth


def make_obs(name: str, model_robot, dt: float):
    return study.make_study_observer(OBSERVERS[name], model_robot, dt)


def decimate(log, k: int):
    """Every k-th sample of a log (what a k-times slower logger records)."""
    return _decimate(log, k, RATE)


@functools.lru_cache(maxsize=4)
def scenario(seed: int = 1, method: str = "sdp", robot: str = "ur10e", truth_seed: int | None = None) -> Study:
    """Build the (drawn) truth, identify the model from simulated excitation runs, make the
    virtual robot. ``seed``: identification runs; ``truth_seed`` default :data:`ROBOTS`'s."""
    from mbcd import sim
    from mbcd.identification import compute_base_parameters
    from mbcd.sim.simulator import default_start_pose

    cfg = ROBOTS[robot]
    ts = cfg.truth_seed if truth_seed is None else int(truth_seed)
    nominal = cfg.robot()
    truths = study.make_truth(nominal, payload=cfg.payload, truth_seed=ts)  # sets nominal's Coulomb sign
    truth = truths.unloaded
    base = compute_base_parameters(nominal)
    ctrl = sim.ControllerConfig(rate=cfg.control_rate)

    def draw(vr, rng):
        if cfg.id_per_joint:
            cf = study.identification.per_joint_excitation(nominal, rng, default_start_pose(nominal), **cfg.id_excite)
            return vr.preset("excite", cfg.id_duration, None, coeffs=cf)
        return vr.preset("excite", cfg.id_duration, rng, **cfg.id_excite)

    # identification runs: no velocity noise (the sim feeds it through Kd into real torque;
    # see tests/test_identification_sim.py), current noise as on the detection runs
    runs = study.simulate_identification_runs(nominal, truths, cfg.id_duration, rate=C.id_rate, seed=seed, draw=draw,
                                              sensors=sim.SensorConfig(velocity_noise=0.0,
                                                                       current_noise=C.id_current_noise),
                                              controller=ctrl)
    # structured TLS: the errors are in the currents; OLS is biased by them and by the Stribeck
    # friction the model lacks (drawn UR10e truth: K1 34 % low with OLS, 0.4 % with TLS)
    dg = study.estimate_gains(nominal, base, runs.logs, cfg.payload["mass"], processing=cfg.id_processing,
                              sign_velocity=truth.sign_velocity, method=C.drive_gain_method)
    info = {"robot": robot, "truth_seed": ts, "drive_gain_method": C.drive_gain_method,
            "drive_gains": dg.gains.tolist(),
            "drive_gains_true": truth.drive_gains.tolist(), "identification_saturated_samples": runs.saturated,
            "stribeck_fs_over_fc": (np.asarray(truth.stribeck.fs) / truth.robot.parameters.coulomb).tolist(),
            "stribeck_v_st": truth.stribeck.v_st}
    vi = study.identify_virtual(nominal, [runs.unloaded.log], dg.gains,
                                C.sdp_attempts if method == "sdp" else ((method, None),), base=base,
                                processing=cfg.id_processing, sign_velocity=truth.sign_velocity,
                                stribeck=C.id_stribeck)
    failed = [f"{m} {c}: {msg}" for m, c, msg in vi.failures]  # reported in the results, never hidden
    if not vi.ok:
        raise FitError("identification failed: " + "; ".join(failed))
    if failed:
        info["failed"] = failed
    info["method"] = vi.label
    for w in vi.warnings:
        warnings.warn(w)
    vr = sim.VirtualRobot(nominal, truth, controller=ctrl)  # default sensors: all noise on
    return Study(nominal, truth, vi.model, vi.model.robot(), vr, info, robot, C)


def random_pose(sc: Study, rng: np.random.Generator, span: float = np.pi / 3, margin: float = 0.2) -> np.ndarray:
    return study.random_pose(sc.vr, rng, span, margin)


def move_and_hold(sc: Study, rng: np.random.Generator, duration: float, speed: float = 0.5, t_move: float = 0.5):
    return study.move_and_hold(sc.vr, rng, duration, speed, t_move)


def push_direction(sc: Study, q, link: int, rng: np.random.Generator | None = None) -> np.ndarray:
    return study.push_direction(sc.vr, q, link, rng)


def hard_cases(count: int = 12, robot: str = "ur10e") -> list[Case]:
    return study.hard_cases(count, robot, C)


def push_cases(count: int = 8, robot: str = "ur10e") -> list[Case]:
    return study.push_cases(count, robot, C)


def gentle_cases(count: int = 8, preset: str = "still", robot: str = "ur10e") -> list[Case]:
    return study.gentle_cases(count, preset, robot, C)


def friction_robot(sc: Study, variant: str, fit: list):
    """(the model robot with a detection-time Coulomb sign, its tuning keys) for ``variant``:
    ``model`` (the identified sign), ``dead_band`` (v_db from the at-rest velocity noise of
    the fit logs, :func:`mbcd.detection.standstill.detection_friction_sign`), ``dead_band:V``,
    ``smooth:V`` (V rad/s) or ``exact``."""
    from mbcd.detection.standstill import detection_friction_sign
    from mbcd.workflow.channels import friction_robot as apply

    kind, _, v = variant.partition(":")
    keys = detection_friction_sign(kind, fit, velocity=float(v) if v else None)
    return apply(sc.model_robot, keys or {}), keys


def Detector(sc: Study, scheme: str, fit: list, *, margin: float | None = None, min_duration: int | None = None,
             fit_est: dict | None = None, robot=None) -> SchemeFit:
    """Scheme ``scheme`` of :data:`SCHEMES` fitted on the collision-free logs ``fit``
    (``run(log) -> DetectionResult``); margin and min_duration default to this module's
    :data:`MARGIN` and :data:`MIN_DURATION`; ``fit_est`` shares the fit estimates between schemes
    (of one ``robot``: the observers' model, default the identified one, :func:`friction_robot`)."""
    return study.fit_scheme(scheme, SCHEMES[scheme], sc.model_robot if robot is None else robot, fit, OBSERVERS,
                            margin=MARGIN if margin is None else margin,
                            min_duration=MIN_DURATION if min_duration is None else min_duration,
                            dt=float(np.median(np.diff(fit[0].t))), coulomb=sc.coulomb,
                            drive_gains=sc.model.drive_gains, band=BAND, fit_est=fit_est, low_pass=LOW_PASS)


def grace(detector: SchemeFit) -> float:
    """s after a contact ends during which an event still belongs to it (SchemeFit.grace)."""
    return detector.grace


def evaluate(detector: SchemeFit, logs, est_cache=None, truth=None) -> dict:
    """summarize() over logs, plus the per-run evaluations (``truth``: the 1 kHz logs the
    decimated ``logs`` came from)."""
    ev = study.evaluate_detection(detector, logs, est_cache, truth, merge_gap=MERGE_GAP)
    return {"summary": ev.summary, "runs": ev.runs}
