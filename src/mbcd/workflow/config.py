"""The scenario numbers of the virtual-robot studies, in one place: the demo's
(:class:`DemoConfig` and the module constants under "demo") and the detection benchmark's
(:class:`DetectionStudyConfig`, one :class:`RobotStudy` per robot in :data:`ROBOTS`).

The stage functions (:mod:`mbcd.workflow.study`) take these as arguments; the drivers
(``mbcd.demo``, ``benchmarks/_detection_scenarios.py``) pick them. Durations s, rates Hz,
forces N, masses kg, lengths m, velocities rad/s.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# ============================================================================ demo
#: the demo's progress stages, in order (one progress bar each)
STAGES = ("excitation", "simulation", "identification", "validation", "observers", "detection", "report")

# Trajectory-design limits for the UR10e demo: the paper's (section 3.2) joint ranges,
# speeds and accelerations, rad, rad/s, rad/s^2.
UR10E_LIMITS = {
    "q_min": [-np.pi, -np.pi, -np.pi / 2, -np.pi, -np.pi / 2, -np.pi / 2],
    "q_max": [np.pi, 0.0, np.pi / 2, 0.0, np.pi / 2, np.pi / 2],
    "qd_max": [1.57, 1.57, 1.57, 3.14, 3.14, 3.14],
    "qdd_max": [2.5, 1.0, 1.0, 1.0, 1.0, 2.5],
    "q_start": [0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0],
}
PAYLOAD_KG = 5.0
# Where the payload sits, m in the last joint frame (wrist_3: y is the joint axis, the flange
# is 0.117 m along it). Off the axes on purpose: a mass on a joint's axis leaves that
# joint's drive gain unidentifiable by eq. 10.
PAYLOAD_COM = (0.1, 0.2, 0.1)
# Zero-phase filter cut-off for 200 Hz logs: 5 Hz smears the Coulomb step at each
# velocity reversal of the fast virtual trajectory.
PROCESSING = {"cutoff": 20.0}
PAYLOAD_INERTIA = ((0.004, 0.0, 0.0), (0.0, 0.003, 0.0), (0.0, 0.0, 0.004))
# Drive-gain estimator used for the identification (eq. 10): the structured TLS, which
# accounts for the current noise on both sides of eq. 10; OLS and the constrained variant are
# reported beside it.
DRIVE_GAIN_METHOD = "tls"
DRIVE_GAIN_METHODS = ("ols", "tls", "constrained")
#: identification methods of the demo and the (method, consistency) attempts of each
DEMO_IDENTIFICATIONS = {"ols": (("ols", None),), "sdp": (("sdp", "full"), ("sdp", "semi"))}
VALIDATION_DURATION = 20.0  # s, the point-to-point validation run

OBSERVERS = {  # name -> (kind, tuning): the paper's Table 3 observers; slow and fast NDOB (beta = 5, 30)
    "momentum L=30": ("momentum", {"gain": 30.0}),
    "ndob b=5": ("ndob", {"beta": 5.0}),
    "ndob b=30": ("ndob", {"beta": 30.0}),
    "smo": ("smo", {}),
    "kalman T=0.02": ("kalman", {"time_constant": 0.02}),
    "fdyn w=30": ("fdyn", {"cutoff": 30.0}),
}
# Table 3 of the paper: average time per estimate, ms (Core i3 2.30 GHz laptop).
PAPER_TABLE3_MS = {"momentum": 0.028, "ndob": 0.146, "smo": 0.032, "kalman": 0.294, "fdyn": 0.028}
# Section 3.4's conclusion: several observers with different convergence rates, OR-fused.
MULTI = ("ndob b=5", "ndob b=30")
MULTI_NAME = "ndob b=5|30"
PUSH_NAME = "soft push (forearm, 80 N)"
HARD_NAME = "hard collision (box, forearm)"
# a joint's crossing counts for Tables 4/5 if it happens before the first contact interval ends + this, s
JOINT_WINDOW = 0.3
# s: an event this soon after a contact ends is that contact (evaluate_run's grace), or 5 time
# constants of the observer when longer
GRACE_S = 0.3
#: the demo's collision runs (10 s point-to-point each): the soft push (requested at 6 s on
#: link 3, 80 N rising over 0.2 s) and the hard collision with a box on the forearm, tried at
#: these instants in turn until one can be placed on the forearm's path
DEMO_COLLISION_DURATION = 10.0
DEMO_PUSH = dict(t=6.0, link=3, force=80.0, rise=0.2)
DEMO_HARD_LINK = "forearm_link"
DEMO_HARD_TIMES = (5.0, 5.5, 6.5, 7.0, 4.0)
#: seed offsets from DemoConfig.seed: identification runs (unloaded +0, loaded +1, validation
#: +2), collision-free fit runs (+100 + k), held-out run (+200), push (+20) and hard (+21) runs
SEED_FIT, SEED_HELDOUT, SEED_PUSH, SEED_HARD = 100, 200, 20, 21


@dataclass
class DemoConfig:
    """Settings of the demo. The excitation search has a deterministic budget
    (``excitation_starts`` random starts, each through the optimiser's stages of at most
    ``excitation_iterations`` L-BFGS-B iterations each; None: the optimiser's own
    ``SCALED_STAGES``), so the same seed gives the same trajectory and the same numbers
    downstream; ``excitation_time_cap`` (s of wall time) is only a safety net, reported in the
    summary when it cuts the search short (the result then depends on the machine's load).

    Identification runs (unloaded, loaded, validation) record current with
    ``current_noise`` (A, Gaussian) and encoder quantisation, and velocity with
    ``identification_velocity_noise`` (rad/s). It is 0 by default because the virtual robot's
    PD controller feeds measured velocity through Kd (~1600 N*m*s/rad on joint 2): 1e-3 rad/s
    becomes ~1.6 N*m of real, white motor torque that no model of the filtered motion can
    predict; the demo measures that effect on the validation trajectory
    (``summary['validation']['velocity_noise_check']``)."""

    out: Path = Path("demo_out")
    harmonics: int = 5
    period: float = 20.0          # s
    excitation_starts: int = 1    # random starts of the excitation search (deterministic budget)
    excitation_iterations: tuple | None = None  # L-BFGS-B iterations per stage; None: SCALED_STAGES
    excitation_time_cap: float = 120.0  # s of wall time, safety net only (reported if hit)
    rate: float = 200.0           # Hz, logging rate of the identification runs
    current_noise: float = 0.02   # A, current sensor noise sigma of the identification runs
    identification_velocity_noise: float = 0.0  # rad/s (see the class docstring)
    check_velocity_noise: float = 1e-3  # rad/s, for the validation run that shows its effect (0: skip)
    detection_rate: float = 1000.0  # Hz, logging rate of the collision runs
    seed: int = 7
    overwrite: bool = True
    # stage 5: global static thresholds (section 3.4) from several collision-free runs
    free_runs: int = 8            # collision-free point-to-point runs for the fit
    free_duration: float = 30.0   # s each
    heldout_duration: float = 30.0  # s, a further collision-free run never used in the fit
    margin: float = 0.1           # widening of the observed band (section 3.4: 5-10 %)
    min_duration: int = 5         # samples beyond a bound before an event (5 ms at 1 kHz): no spikes
    max_delay_ms: float = 200.0   # a detection later than this after the onset counts as a failure


#: the demo's detection schemes (name -> (type, observers), as BENCH_SCHEMES): every observer
#: with static bounds, and the OR of the slow and fast NDOB
DEMO_SCHEMES = {**{name: ("static", [name]) for name in OBSERVERS}, MULTI_NAME: ("multi", list(MULTI))}


# ============================================================================ detection benchmark
_PAYLOAD = dict(mass=5.0, com=(0.1, 0.1, 0.1), inertia=((0.01, 0, 0), (0, 0.012, 0), (0, 0, 0.008)))


@dataclass(frozen=True)
class RobotStudy:
    """One robot of the detection benchmark: its loader in :mod:`mbcd.robots` (``make``), the
    truth seed (the draw of :func:`mbcd.workflow.study.drawn_truth`; no other test or benchmark
    uses these), controller rate (Hz; the Panda at the FCI's 1 kHz), the identification
    excitation (preset options, s, whether each joint is scaled to its own limits) and
    processing, the payload of the loaded run, the links of the hard collisions and of the
    pushes (1-based)."""

    make: str
    truth_seed: int
    control_rate: float
    id_duration: float
    id_excite: dict
    id_per_joint: bool
    id_processing: dict
    payload: dict
    hard_links: tuple
    push_links: tuple

    def robot(self):
        from .. import robots

        return getattr(robots, self.make)()


ROBOTS = {
    "ur10e": RobotStudy(make="ur10e", truth_seed=9101, control_rate=500.0, id_duration=30.0,
                        id_excite={"speed": 0.8, "accel": 3.0, "period": 15.0, "harmonics": 6}, id_per_joint=False,
                        id_processing={"cutoff": 20.0}, payload=_PAYLOAD,
                        hard_links=(3, 4, 5, 6, 2, 3, 4, 5, 6, 3, 4, 6, 2, 5), push_links=(3, 4, 5, 6)),
    "panda": RobotStudy(make="panda", truth_seed=9201, control_rate=1000.0, id_duration=60.0,
                        id_excite={"speed": 0.8, "accel": 3.0, "period": 10.0, "harmonics": 5, "margin": 0.1},
                        id_per_joint=True, id_processing={"cutoff": 40.0},
                        # off the flange axis, so that the loaded run determines joint 7's gain as well
                        payload=dict(mass=2.0, com=(0.06, 0.04, 0.08),
                                     inertia=((0.006, 0.001, 0), (0.001, 0.004, 0), (0, 0, 0.003))),
                        hard_links=(3, 4, 5, 6, 7, 4, 5, 6, 7, 3, 4, 6, 5, 7), push_links=(3, 4, 5, 7)),
}

# collision-free fitting runs (kind, seed, duration s, preset options); never used for testing.
# 300 s in all (<= 5 min, issue 11): point-to-point and excitation (3.5 min), and 1.5 min that
# end at rest: point-to-point with 3 s stops (rest after a motion), a hold at the start pose and
# two at random poses (kind "hold_random"). The share at rest (~1/3 of the time, ~70 s settled)
# is that of the held-out operation: with 30 s of rest (one 10 s hold and one stop run) the
# rest bands missed rare rest excursions and the Panda's standstill scheme raised 18 false
# alarms per hour in the robot's stops (README).
FIT_RUNS = (
    ("ptp", 101, 30.0, {}), ("ptp", 102, 30.0, {"speed": 0.8, "accel": 2.0}), ("ptp", 103, 30.0, {"speed": 0.3}),
    ("ptp", 104, 30.0, {"speed": 0.6, "accel": 1.5}),
    ("excite", 111, 30.0, {"speed": 0.5, "accel": 1.5}), ("excite", 112, 30.0, {"speed": 0.8, "accel": 2.5}),
    ("excite", 113, 30.0, {"speed": 0.6, "accel": 2.0}),
    ("ptp", 131, 30.0, {"speed": 0.5, "dwell": 3.0}), ("ptp", 132, 20.0, {"speed": 0.7, "dwell": 3.0}),
    ("hold", 121, 10.0, {}), ("hold_random", 122, 15.0, {}), ("hold_random", 123, 15.0, {}),
)
#: held-out collision-free kinds, in turn: (kind, preset options)
HELD_OUT_KINDS = (("ptp", {}), ("excite", {"speed": 0.6, "accel": 2.0}), ("ptp", {"speed": 0.5, "dwell": 2.5}),
                  ("hold_random", {}), ("ptp", {"speed": 0.7, "accel": 1.5}), ("ptp", {"speed": 0.4, "dwell": 4.0}))

# observers: name -> (kind, tuning); smo and kalman get the sample time dt when built
BENCH_OBSERVERS = {
    "momentum": ("momentum", {"gain": 30.0}),
    "ndob b=30": ("ndob", {"beta": 30.0}),
    "ndob b=5": ("ndob", {"beta": 5.0}),
    "smo": ("smo", {"s": 400.0, "time_constant": 1 / 30.0}),
    "kalman": ("kalman", {"time_constant": 1 / 30.0}),
    "fdyn": ("fdyn", {"cutoff": 30.0}),
}
TARGET_RATE = 0.1           # per hour: the "bounds for a target false-alarm rate" variants
# scheme name -> (type, observers[, false-alarm rate per hour])
BENCH_SCHEMES = {
    "momentum (static)": ("static", ["momentum"]),
    "ndob b=30 (static)": ("static", ["ndob b=30"]),
    "smo (static)": ("static", ["smo"]),
    "kalman (static)": ("static", ["kalman"]),
    "fdyn (static)": ("static", ["fdyn"]),
    "multi: ndob b=5 + b=30": ("multi", ["ndob b=5", "ndob b=30"]),
    "band-pass two-channel (momentum)": ("bandpass", ["momentum"]),
    "time-varying (momentum)": ("time_varying", ["momentum"]),
    "friction-aware (momentum)": ("friction_aware", ["momentum"]),
    "standstill (momentum)": ("standstill", ["momentum"]),
    f"static R={TARGET_RATE:g}/h (momentum)": ("static", ["momentum"], TARGET_RATE),
    f"friction-aware R={TARGET_RATE:g}/h (momentum)": ("friction_aware", ["momentum"], TARGET_RATE),
    f"standstill R={TARGET_RATE:g}/h (momentum)": ("standstill", ["momentum"], TARGET_RATE),
}


@dataclass(frozen=True)
class DetectionStudyConfig:
    """The detection benchmark's scenario (benchmarks/_detection_scenarios.py's docstring says
    why these numbers): logging ``rate`` of the detection runs and the ``decimate`` factor of
    the 100 Hz set, the threshold ``margin`` (0.5, not the paper's 5-10 %) and
    ``min_duration`` (samples), ``merge_gap`` (s: contact flags this close are one collision),
    the identification runs (``id_rate``, drive-gain method, sensor noise), the fit and
    held-out runs, the hard box's half size (m), the band-pass channel (Hz) and the collision
    sets (firm pushes: forces N and rise times s; gentle pushes, issue 11)."""

    rate: float = 1000.0
    decimate: int = 10
    margin: float = 0.50
    min_duration: int = 1
    merge_gap: float = 0.5
    id_rate: float = 200.0
    id_current_noise: float = 0.02
    #: identify the Stribeck term with the linear model (``identify(stribeck=True)``, the
    #: default of ``mbcd identify``): the drawn truths have one, fs / fc ~ 1.2
    id_stribeck: bool = True
    drive_gain_method: str = "tls"
    #: identification attempts ((method, consistency) in turn) when the SDP is asked for
    sdp_attempts: tuple = (("sdp", "full"), ("sdp", "semi"), ("ols", None))
    fit_runs: tuple = FIT_RUNS
    held_out_seed0: int = 1000
    held_out_kinds: tuple = HELD_OUT_KINDS
    held_out_chunk: float = 30.0
    observers: dict = field(default_factory=lambda: dict(BENCH_OBSERVERS))
    schemes: dict = field(default_factory=lambda: dict(BENCH_SCHEMES))
    hard_box_half_size: float = 0.06  # m: a 12 cm rigid plate (a 30 cm one is met by the neighbouring wrist links first)
    band: tuple = (1.0, 20.0)  # Hz, the fast channel (Ho and Song 2013; below 50 Hz Nyquist at 100 Hz)
    hard_speeds: tuple = (0.3, 0.5, 0.8, 0.4, 0.6, 0.7)
    hard_seed0: int = 500
    push_forces: tuple = (50.0, 150.0, 100.0, 75.0, 125.0, 60.0, 140.0, 90.0)
    push_rises: tuple = (0.1, 0.3, 0.2, 0.15, 0.25, 0.3, 0.1, 0.2)
    push_seed0: int = 700
    gentle_forces: tuple = (8.0, 20.0, 12.0, 16.0, 10.0, 18.0, 14.0, 9.0)
    gentle_rises: tuple = (0.6, 0.3, 0.45, 0.5, 0.35, 0.55, 0.4, 0.3)
    gentle_seed0: dict = field(default_factory=lambda: {"still": 800, "moving": 900})


DETECTION_STUDY = DetectionStudyConfig()
