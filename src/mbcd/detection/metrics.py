"""Detection metrics (paper section 3.4, Tables 4 and 5).

Detection time per joint and overall, delay from the true onset (``Log.collision``),
false alarms per run and per hour of motion, missed collisions, and the smallest force
per link that a set of bounds detects (linear map from a Cartesian force to joint
torques, tau = J^T F).
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError


def collision_intervals(t, collision, *, merge_gap: float = 0.0) -> list[tuple[float, float]]:
    """[(t_start, t_end), ...] s of the runs of True in the collision flag (N,) over t (N,) s.
    t_end is the time of the last flagged sample. Intervals whose gap (next start minus
    previous end) is <= ``merge_gap`` s are one contact: a rigid impact bounces, so its
    flag chatters on and off for a while, and each bounce is not a new collision."""
    t = np.asarray(t, float).reshape(-1)
    c = np.asarray(collision, bool).reshape(-1)
    if c.size != t.size:
        raise InputError(f"collision flag has {c.size} samples but t has {t.size}", column="collision")
    if not (merge_gap >= 0):
        raise InputError(f"merge_gap {merge_gap!r} s; expected >= 0")
    d = np.diff(np.concatenate([[0], c.astype(int), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    out: list[tuple[float, float]] = []
    for s, e in zip(starts, ends):
        if out and float(t[s]) - out[-1][1] <= merge_gap:
            out[-1] = (out[-1][0], float(t[e]))
        else:
            out.append((float(t[s]), float(t[e])))
    return out


def detection_times(result) -> dict:
    """Per joint (1-based keys) and overall detection time in s (like Tables 4 and 5):
    ``{"overall": s | None, "joints": {"1": s | None, ...}}`` for the first event."""
    d = result.to_dict()
    return {"overall": d["first_time"], "joints": d["joints"]}


def evaluate_run(result, t, collision=None, *, grace: float = 0.3, duration: float | None = None,
                 merge_gap: float = 0.0) -> dict:
    """Score one run's events against the true collision flag.

    ``result``: a :class:`DetectionResult` (run the detector with ``rearm=True`` to see every
    excursion). A collision interval [t_s, t_e] is *detected* by the first event with
    t_s <= time <= t_e + ``grace`` (s; observers lag a short impact); its ``delay`` is
    time - t_s (s) and ``joint_delays`` the per-joint crossing times minus t_s. Events
    outside every such window are *false alarms* (a second excursion inside a window is
    the same contact, not a false alarm). ``duration`` s of motion (default
    t[-1] - t[0]) gives ``false_alarms_per_hour``. ``merge_gap`` (s): flagged intervals this
    close are one contact (:func:`collision_intervals`), e.g. the bounces of a rigid impact.
    Each result also reports ``false_alarms_before_onset``: false alarms before the first
    onset (with no collision, all of them)."""
    t = np.asarray(t, float).reshape(-1)
    intervals = [] if collision is None else collision_intervals(t, collision, merge_gap=merge_gap)
    dur = float(t[-1] - t[0]) if duration is None else float(duration)
    used = set()
    collisions = []
    for ts, te in intervals:
        match = None
        for k, e in enumerate(result.events):
            if k not in used and ts <= e.time <= te + grace:
                match = k
                break
        if match is None:
            collisions.append({"onset": ts, "end": te, "detected": False, "delay": None, "joint_delays": None})
            continue
        used.add(match)
        e = result.events[match]
        jd = {str(j + 1): (None if np.isnan(v) else float(v - ts)) for j, v in enumerate(e.joint_time)}
        collisions.append({"onset": ts, "end": te, "detected": True, "delay": float(e.time - ts),
                           "time": float(e.time), "channel": int(e.channel), "first_joint": e.first_joint + 1,
                           "joint_delays": jd})
    # a later excursion during the same contact is not a false alarm
    in_window = [any(ts <= e.time <= te + grace for ts, te in intervals) for e in result.events]
    false = [e.time for k, e in enumerate(result.events) if k not in used and not in_window[k]]
    return {
        "n_collisions": len(intervals),
        "detected": sum(c["detected"] for c in collisions),
        "missed": sum(not c["detected"] for c in collisions),
        "collisions": collisions,
        "false_alarms": len(false),
        "false_alarms_before_onset": sum(1 for x in false if not intervals or x < intervals[0][0]),
        "false_alarm_times": false,
        "duration": dur,
        "false_alarms_per_hour": false_alarm_rate(len(false), dur),
    }


def false_alarm_rate(n_false: int, duration: float) -> float:
    """False alarms per hour of motion (duration in s)."""
    if not duration > 0:
        raise InputError(f"duration {duration!r} s; expected > 0 s of motion")
    return 3600.0 * n_false / duration


def summarize(evaluations) -> dict:
    """Aggregate :func:`evaluate_run` results: detection rate, median / worst delay (s),
    missed collisions, false alarms and false alarms per hour over all runs."""
    ev = list(evaluations)
    delays = [c["delay"] for e in ev for c in e["collisions"] if c["detected"]]
    n_col = sum(e["n_collisions"] for e in ev)
    n_det = sum(e["detected"] for e in ev)
    n_false = sum(e["false_alarms"] for e in ev)
    dur = sum(e["duration"] for e in ev)
    return {
        "runs": len(ev), "collisions": n_col, "detected": n_det, "missed": n_col - n_det,
        "detection_rate": (n_det / n_col) if n_col else None,
        "median_delay": float(np.median(delays)) if delays else None,
        "worst_delay": float(np.max(delays)) if delays else None,
        "false_alarms": n_false, "duration": dur,
        "false_alarms_per_hour": false_alarm_rate(n_false, dur) if dur > 0 else None,
    }


def fibonacci_directions(m: int = 200) -> np.ndarray:
    """(m, 3) unit vectors spread evenly over the sphere."""
    k = np.arange(m) + 0.5
    phi = np.arccos(1 - 2 * k / m)
    theta = np.pi * (1 + 5 ** 0.5) * k
    return np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])


def detectable_force(jacobian_t, lower, upper, directions=None) -> dict:
    """Smallest force (N) the bounds detect at a contact point, simple linear version.

    ``jacobian_t`` (n, 3): J_p(q)^T of the contact point (N*m per N), so a force F u (u unit,
    F in N) adds tau = F J^T u to the estimate (assumed otherwise 0). Along u the force is
    detected once F (J^T u)_i > upper_i or F (J^T u)_i < lower_i for some joint i, i.e. at
    F_min(u) = min_i bound_i / (J^T u)_i over joints with (J^T u)_i != 0 (bound: upper if
    positive, lower if negative). Returns ``{"directions" (m, 3), "force" (m,) N (inf: not
    detectable along u), "worst" N = max over directions (a force this large is detected
    whatever its direction among those tested), "best" N}``. Default directions: 200
    spread over the sphere."""
    JT = np.atleast_2d(np.asarray(jacobian_t, float))
    lower = np.asarray(lower, float).reshape(-1)
    upper = np.asarray(upper, float).reshape(-1)
    if JT.shape != (lower.size, 3):
        raise InputError(f"jacobian_t is {JT.shape}; expected ({lower.size}, 3) = J^T of the contact point")
    U = fibonacci_directions() if directions is None else np.atleast_2d(np.asarray(directions, float))
    U = U / np.linalg.norm(U, axis=1, keepdims=True)
    G = U @ JT.T  # (m, n): torque per newton along each direction
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(G > 0, upper / G, np.where(G < 0, lower / G, np.inf))
    need = np.where(need < 0, 0.0, need)  # a bound that excludes 0: any force fires
    F = need.min(axis=1)
    return {"directions": U, "force": F, "worst": float(F.max()), "best": float(F.min())}
