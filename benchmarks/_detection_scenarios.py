"""Detection scenarios on the virtual UR10e (issue 6), shared by ``benchmarks/detection.py``
and ``tests/test_detection_sim.py``.

This helper may import everything (sim, identification, observers, detection); the library's
``mbcd.detection`` may not import sim or identification (architecture rules), so the
scenario code lives here, not in ``src/mbcd``.

Set-up (one :class:`Scenario`):

- the truth: the default UR10e truth (the paper's Tables 1-2 made consistent) plus Stribeck
  friction (static friction ``STRIBECK_RATIO`` x fc, v_st = 0.05 rad/s) that the
  identification model F(qd) = fv qd + fc tanh(qd/v_s) + fo lacks;
- the model: IDENTIFIED from simulated excitation runs (eqs. 9-10 drive gains from an
  unloaded/loaded pair, then eqs. 6-8 SDP, OLS if the SDP fails), not the truth;
- the detection runs: sensor noise on (encoder 2^20 counts/rev, velocity 1e-3 rad/s, motor
  current 0.02 A) and tau = K_identified * current (what a real robot logs), 1 kHz logging;
  the 100 Hz set is the same runs decimated by 10;
- thresholds are fitted on collision-free runs (ptp/excite/hold, seeds ``FIT_SEEDS``) that
  are never used for testing; false alarms are counted on other seeds (``HELD_OUT_SEED0``+).

Schemes (:data:`SCHEMES`): each observer with static bounds, the multi-observer scheme
(NDOB beta = 5 and beta = 30, OR), band-pass two channels (unfiltered + 1-20 Hz band on
the momentum observer) and time-varying bounds (momentum observer).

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

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from mbcd import sim
from mbcd.detection import (Run, StaticThresholds, TimeVaryingThresholds, causal_acceleration, detect_multi,
                            evaluate_run, fit_two_channels, summarize)
from mbcd.errors import FitError, InputError
from mbcd.io import Log
from mbcd.observers import make_observer
from mbcd.robots import ur10e

RATE = 1000.0               # Hz, logging rate of the detection runs
DECIMATE = 10               # 1 kHz -> 100 Hz
STRIBECK_RATIO = 1.2        # static friction fs = 1.2 fc (truth only)
STRIBECK_VELOCITY = 0.05    # rad/s
MARGIN = 0.50               # relative widening (see the module docstring: why not the paper's 5-10 %)
MIN_DURATION = 1            # samples above the bound before an event
MERGE_GAP = 0.5             # s: contact flags this close are one collision (a rigid impact bounces)
ID_RATE = 200.0
ID_DURATION = 30.0
ID_EXCITE = {"speed": 0.8, "accel": 3.0, "period": 15.0, "harmonics": 6}
ID_PROCESSING = {"cutoff": 20.0}
PAYLOAD = dict(mass=5.0, com=(0.1, 0.1, 0.1), inertia=((0.01, 0, 0), (0, 0.012, 0), (0, 0, 0.008)))

# collision-free fitting runs (kind, seed, duration s, preset options); never used for testing
FIT_RUNS = (
    ("ptp", 101, 30.0, {}), ("ptp", 102, 30.0, {"speed": 0.8, "accel": 2.0}), ("ptp", 103, 30.0, {"speed": 0.3}),
    ("ptp", 104, 30.0, {"speed": 0.6, "accel": 1.5}), ("ptp", 105, 30.0, {"speed": 0.7}),
    ("excite", 111, 30.0, {"speed": 0.5, "accel": 1.5}), ("excite", 112, 30.0, {"speed": 0.8, "accel": 2.5}),
    ("excite", 113, 30.0, {"speed": 0.6, "accel": 2.0}),
    ("hold", 121, 10.0, {}),
)
HELD_OUT_SEED0 = 1000       # collision-free test runs use seeds from here on

# observers: name -> (kind, tuning); tuning that depends on the sample time gets dt below
OBSERVERS = {
    "momentum": ("momentum", {"gain": 30.0}),
    "ndob b=30": ("ndob", {"beta": 30.0}),
    "ndob b=5": ("ndob", {"beta": 5.0}),
    "smo": ("smo", {"s": 400.0, "time_constant": 1 / 30.0}),
    "kalman": ("kalman", {"time_constant": 1 / 30.0}),
    "fdyn": ("fdyn", {"cutoff": 30.0}),
}
# scheme name -> description; "static:OBS" one observer, static bounds
SCHEMES = {
    "momentum (static)": ("static", ["momentum"]),
    "ndob b=30 (static)": ("static", ["ndob b=30"]),
    "smo (static)": ("static", ["smo"]),
    "kalman (static)": ("static", ["kalman"]),
    "fdyn (static)": ("static", ["fdyn"]),
    "multi: ndob b=5 + b=30": ("multi", ["ndob b=5", "ndob b=30"]),
    "band-pass two-channel (momentum)": ("bandpass", ["momentum"]),
    "time-varying (momentum)": ("time_varying", ["momentum"]),
}
HARD_BOX_HALF_SIZE = 0.06  # m: a 12 cm rigid plate (a 30 cm one is met by the neighbouring wrist links first)
BAND = (1.0, 20.0)  # Hz, the fast channel (Ho and Song 2013; below 50 Hz Nyquist at 100 Hz)


def make_obs(name: str, model_robot, dt: float):
    kind, tuning = OBSERVERS[name]
    tuning = dict(tuning)
    if kind in ("smo", "kalman"):
        tuning["dt"] = dt
    return make_observer(kind, model_robot, **tuning)


def decimate(log: Log, k: int) -> Log:
    """Every k-th sample of a log (what a k-times slower logger records)."""
    kw = {f.name: (None if getattr(log, f.name) is None else getattr(log, f.name)[::k].copy())
          for f in dataclasses.fields(log) if f.name != "meta"}
    meta = dict(log.meta, rate_hz=float(log.meta.get("rate_hz", RATE)) / k)
    return Log(**kw, meta=meta)


# ----------------------------------------------------------------------------- set-up
@dataclass
class Scenario:
    nominal: object
    truth: object
    model: object               # IdentifiedModel
    model_robot: object         # its Robot (observers run on it)
    vr: object                  # VirtualRobot at 1 ms, noise on
    identification: dict = field(default_factory=dict)

    def measured(self, log: Log) -> Log:
        """tau = K_identified * current (noisy), as a real robot would log it."""
        return log.with_torque_from_current(self.model.drive_gains, replace=True)


def truth_model(nominal, payload=None):
    t0 = sim.default_truth(nominal)
    fs = tuple(STRIBECK_RATIO * t0.robot.parameters.coulomb)
    return sim.default_truth(nominal, payload=payload, stribeck=sim.Stribeck(fs=fs, v_st=STRIBECK_VELOCITY))


@functools.lru_cache(maxsize=2)
def scenario(seed: int = 1, method: str = "sdp") -> Scenario:
    """Build the truth, identify the model from simulated excitation runs, make the virtual robot."""
    from mbcd.identification import compute_base_parameters, identify, process
    from mbcd.identification.drive_gains import estimate_drive_gains

    nominal = ur10e()
    truth = truth_model(nominal)
    # the regressor's Coulomb term must use the same smooth sign as the identification
    nominal.friction_sign_velocity = truth.sign_velocity
    truth_l = truth_model(nominal, sim.Payload(**PAYLOAD))
    base = compute_base_parameters(nominal)
    # identification runs: no velocity noise (the sim feeds it through Kd into real torque;
    # see tests/test_identification_sim.py), current noise as on the detection runs
    sens = sim.SensorConfig(velocity_noise=0.0, current_noise=0.02)
    runs = {}
    for name, tr, s in (("unloaded", truth, seed), ("loaded", truth_l, seed + 1)):
        vr = sim.VirtualRobot(nominal, tr, sensors=sens)
        traj = vr.preset("excite", ID_DURATION, np.random.default_rng([s, 1]), **ID_EXCITE)
        runs[name] = vr.run(traj, ID_DURATION, rate=ID_RATE, seed=s).log
    prs = [process(lg.t, lg.q, lg.qd, lg.current, **ID_PROCESSING) for lg in runs.values()]
    dg = estimate_drive_gains(nominal, base, *[(p.q, p.qd, p.qdd, p.tau) for p in prs], PAYLOAD["mass"],
                              method="ols")
    info = {"drive_gains": dg.gains.tolist(), "drive_gains_true": truth.drive_gains.tolist()}
    attempts = [("sdp", "full"), ("sdp", "semi"), ("ols", None)] if method == "sdp" else [(method, None)]
    for m, consistency in attempts:
        try:
            kw = {} if consistency is None else {"consistency": consistency}
            model, fit = identify(nominal, [runs["unloaded"]], method=m, drive_gains=dg.gains,
                                  friction_sign_velocity=truth.sign_velocity, base=base,
                                  processing=ID_PROCESSING, **kw)
            info["method"] = m if consistency is None else f"{m} ({consistency})"
            break
        except FitError as exc:  # reported in the results, never hidden
            info.setdefault("failed", []).append(f"{m} {consistency}: {exc}")
    else:
        raise FitError("identification failed: " + "; ".join(info["failed"]))
    vr = sim.VirtualRobot(nominal, truth)  # default sensors: all noise on
    return Scenario(nominal, truth, model, model.robot(), vr, info)


def free_run(sc: Scenario, kind: str, seed: int, duration: float, **kw) -> Log:
    traj = sc.vr.preset(kind, duration, np.random.default_rng([seed, 1]), **kw)
    return sc.measured(sc.vr.run(traj, duration, rate=RATE, seed=seed).log)


def fit_logs(sc: Scenario) -> list[Log]:
    return [free_run(sc, k, s, d, **kw) for k, s, d, kw in FIT_RUNS]


def held_out_free(sc: Scenario, seconds: float, seed0: int = HELD_OUT_SEED0, chunk: float = 30.0):
    """Collision-free test runs (alternating ptp and excite, new seeds) totalling ``seconds``;
    yields Logs one by one so that 30 minutes never sit in memory together."""
    k = 0
    left = seconds
    while left > 1e-9:
        d = min(chunk, left)
        kind = ("ptp", "excite", "ptp")[k % 3]
        kw = [{}, {"speed": 0.6, "accel": 2.0}, {"speed": 0.7, "accel": 1.5}][k % 3]
        yield free_run(sc, kind, seed0 + k, d, **kw)
        left -= d
        k += 1


# ----------------------------------------------------------------------------- collision set
@dataclass(frozen=True)
class Case:
    """One collision run: ``kind`` 'hard' or 'push', ``preset`` 'ptp' or 'hold', trajectory
    ``seed`` and ``speed`` (fraction of the velocity limits), collision at ``t`` s on ``link``
    (1-based), push ``force`` N rising over ``rise`` s."""

    kind: str
    preset: str
    seed: int
    t: float
    link: int
    speed: float = 0.5
    force: float = 0.0
    rise: float = 0.0
    impact_speed: float = 0.0   # m/s of the link's geom along the reference at t (hard; set by materialise)
    peak_force: float = 0.0     # N, largest true external force of the run (set by materialise)

    @property
    def label(self) -> str:
        if self.kind == "hard":
            return f"hard link {self.link} ptp(speed {self.speed}) seed {self.seed} t={self.t:g}"
        return f"push {self.force:g} N/{1e3 * self.rise:g} ms link {self.link} {self.preset} seed {self.seed}"


def _link_speed(sc: Scenario, traj, link: int, t: float) -> float:
    """m/s of the link's collision geom centre along the reference at t."""
    mj = sc.vr.mujoco
    m, d = sc.vr.model, sc.vr._scratch
    body = sc.vr.link_body(link)
    g = int(np.flatnonzero((m.geom_contype == 2) & (m.geom_bodyid == body))[0])

    def pos(tt):
        d.qpos[:] = traj(np.array([tt]))[0][0]
        mj.mj_kinematics(m, d)
        return d.geom_xpos[g].copy()

    return float(np.linalg.norm(pos(t + 1e-3) - pos(t - 1e-3)) / 2e-3)


def hard_cases(count: int = 12) -> list[Case]:
    """``count`` hard collisions: links 2-6 in turn, ptp trajectories of different seeds and
    speeds (0.3-0.8 of the limits); the instant is the first one after 3 s at which the link
    moves at >= 0.15 m/s (found by :func:`materialise`)."""
    speeds = (0.3, 0.5, 0.8, 0.4, 0.6, 0.7)
    links = (3, 4, 5, 6, 2, 3, 4, 5, 6, 3, 4, 6, 2, 5)
    return [Case("hard", "ptp", 500 + i, -1.0, links[i % len(links)], speed=speeds[i % len(speeds)])
            for i in range(count)]


def push_cases(count: int = 8) -> list[Case]:
    """``count`` pushes on links 3-6, 50-150 N rising over 100-300 ms, alternately while
    moving (ptp) and while holding still."""
    forces = (50.0, 150.0, 100.0, 75.0, 125.0, 60.0, 140.0, 90.0)
    rises = (0.1, 0.3, 0.2, 0.15, 0.25, 0.3, 0.1, 0.2)
    out = []
    for i in range(count):
        out.append(Case("push", "ptp" if i % 2 == 0 else "hold", 700 + i, 4.0 + 0.37 * (i % 4), 3 + i % 4,
                        speed=0.5, force=forces[i % 8], rise=rises[i % 8]))
    return out


def push_direction(sc: Scenario, q, link: int) -> np.ndarray:
    """World direction of a push: across the arm, the direction in which a force on the
    link's collision geom loads the joints most (largest singular vector of J_p^T)."""
    mj = sc.vr.mujoco
    m, d = sc.vr.model, sc.vr._scratch
    body = sc.vr.link_body(link)
    g = int(np.flatnonzero((m.geom_contype == 2) & (m.geom_bodyid == body))[0])
    d.qpos[:] = q
    mj.mj_kinematics(m, d)
    mj.mj_comPos(m, d)
    jacp = np.zeros((3, m.nv))
    mj.mj_jac(m, d, jacp, None, d.geom_xpos[g], body)
    _, _, vt = np.linalg.svd(jacp.T)
    u = vt[0]
    return u if u[2] <= 0 else -u  # push downwards-ish (a hand pressing on the arm)


def materialise(sc: Scenario, case: Case):
    """(Case with its time, SimResult) for a collision case at 1 kHz."""
    dur_after = 1.0
    if case.kind == "hard":
        T = 12.0
        traj = sc.vr.preset("ptp", T, np.random.default_rng([case.seed, 1]), speed=case.speed)
        for t in np.arange(3.0, T - dur_after, 0.05):
            if _link_speed(sc, traj, case.link, t) < 0.15:
                continue
            c = sim.HardCollision(t=float(t), link=case.link, half_size=HARD_BOX_HALF_SIZE)
            try:
                res = sc.vr.run(traj, float(t) + dur_after, rate=RATE, seed=case.seed, collisions=[c])
            except InputError:  # the box would be hit earlier by another link: next instant
                continue
            if res.log.collision.any():
                return dataclasses.replace(case, t=float(t), impact_speed=_link_speed(sc, traj, case.link, t),
                                           peak_force=float(np.linalg.norm(res.force, axis=1).max())), res
        raise RuntimeError(f"no instant for {case}")
    T = case.t + case.rise + 0.8
    traj = sc.vr.preset(case.preset, T, np.random.default_rng([case.seed, 1]),
                        **({"speed": case.speed} if case.preset == "ptp" else {}))
    q_on = traj(np.array([case.t]))[0][0]
    u = push_direction(sc, q_on, case.link)
    p = sim.Push(t=case.t, link=case.link, force=case.force, rise=case.rise, hold=0.3, release=0.2,
                 direction=tuple(u))
    res = sc.vr.run(traj, T, rate=RATE, seed=case.seed, collisions=[p])
    return dataclasses.replace(case, peak_force=float(np.linalg.norm(res.force, axis=1).max())), res


def collision_set(sc: Scenario, n_hard: int = 12, n_push: int = 8, hard=None, pushes=None):
    """[(Case, measured Log at 1 kHz)] for the hard collisions and pushes."""
    cases = (hard_cases(n_hard) if hard is None else hard) + (push_cases(n_push) if pushes is None else pushes)
    out = []
    for c in cases:
        c2, res = materialise(sc, c)
        out.append((c2, sc.measured(res.log)))
    return out


# ----------------------------------------------------------------------------- schemes
class Detector:
    """A scheme fitted on collision-free logs: ``run(log) -> DetectionResult``."""

    def __init__(self, sc: Scenario, scheme: str, fit: list[Log], *, margin: float | None = None,
                 min_duration: int | None = None):
        self.sc, self.scheme = sc, scheme
        self.type, self.obs_names = SCHEMES[scheme]
        margin = MARGIN if margin is None else margin
        min_duration = MIN_DURATION if min_duration is None else min_duration
        self.margin, self.min_duration = margin, min_duration
        self.dt = float(np.median(np.diff(fit[0].t)))
        # 5 time constants of each observer's tuning, s (DisturbanceObserver.settling_time)
        self.settling = {o: make_obs(o, sc.model_robot, self.dt).settling_time for o in self.obs_names}
        est = {o: [self._est(o, lg) for lg in fit] for o in self.obs_names}
        kw = dict(margin=margin, min_duration=min_duration)
        self.channels = []
        for o in self.obs_names:
            runs = [Run(e, lg.t, qd=lg.qd, qdd=causal_acceleration(lg.t, lg.qd)) for e, lg in zip(est[o], fit)]
            st = self.settling[o]
            if self.type in ("static", "multi"):
                self.channels.append((o, StaticThresholds.fit(runs, settling_time=st, **kw)))
            elif self.type == "bandpass":
                slow, fast = fit_two_channels(runs, f_low=BAND[0], f_high=BAND[1], settling_time=st, **kw)
                self.channels += [(o, slow), (o, fast)]
            elif self.type == "time_varying":
                self.channels.append((o, TimeVaryingThresholds.fit(runs, settling_time=st, **kw)))

    def _est(self, obs_name: str, log: Log) -> np.ndarray:
        return make_obs(obs_name, self.sc.model_robot, self.dt).run(log)

    def run(self, log: Log, est: dict | None = None):
        """Events over ``log`` (rearmed, so every excursion counts). ``est``: cached estimates."""
        est = {} if est is None else est
        for o in set(self.obs_names):
            if o not in est:
                est[o] = self._est(o, log)
        chans = [(thr, est[o]) for o, thr in self.channels]
        qd = log.qd
        qdd = causal_acceleration(log.t, log.qd)
        if len(chans) == 1:
            return chans[0][0].detect(chans[0][1], log.t, qd=qd, qdd=qdd, rearm=True)
        return detect_multi(chans, log.t, qd=qd, qdd=qdd, rearm=True)


def grace(detector: Detector) -> float:
    """s after a contact ends during which an event still belongs to it: the slowest observer
    of the scheme needs ~5 time constants to decay after a long, large contact (e.g. NDOB
    beta = 5: 1 s), and 0.3 s at least for a short impact."""
    return max(0.3, max(detector.settling.values()))


def evaluate(detector: Detector, logs, est_cache=None, truth=None) -> dict:
    """summarize() over logs, plus the per-run evaluations. ``truth``: the 1 kHz logs the
    (decimated) ``logs`` came from: onsets and delays are then measured against the true
    1 kHz contact flag, not against the first 100 Hz sample that happens to see it."""
    evs = []
    for i, lg in enumerate(logs):
        cache = None if est_cache is None else est_cache.setdefault(i, {})
        ref = lg if truth is None else truth[i]
        evs.append(evaluate_run(detector.run(lg, cache), ref.t, ref.collision, merge_gap=MERGE_GAP,
                                grace=grace(detector)))
    return {"summary": summarize(evs), "runs": evs}
