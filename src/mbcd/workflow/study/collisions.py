"""Collision runs of a study: hard impacts on a rigid box, firm and gentle pushes
(:class:`Case` sets, placed and simulated by :func:`materialise`), and a box collision
placed at the first of several instants that the arm's path allows."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..config import DETECTION_STUDY, ROBOTS, DetectionStudyConfig
from .runs import Study, move_and_hold


@dataclass(frozen=True)
class Case:
    """One collision run: ``kind`` 'hard', 'push' (firm, issue 6) or 'gentle' (issue 11);
    ``preset`` 'ptp' or 'hold' (hard/push), 'still' (a move, then holding the pose) or
    'moving' (gentle); trajectory ``seed`` and ``speed`` (fraction of the velocity limits),
    collision at ``t`` s on ``link`` (1-based), push ``force`` N rising over ``rise`` s;
    ``settled`` s: how long the arm had been still at the onset (gentle 'still')."""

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
    settled: float = 0.0        # s at rest before the onset (gentle still; set by materialise)

    @property
    def label(self) -> str:
        if self.kind == "hard":
            return f"hard link {self.link} ptp(speed {self.speed}) seed {self.seed} t={self.t:g}"
        return (f"{self.kind} push {self.force:g} N/{1e3 * self.rise:g} ms link {self.link} {self.preset} "
                f"seed {self.seed} t={self.t:.3g}")


def hard_cases(count: int = 12, robot: str = "ur10e", config: DetectionStudyConfig = DETECTION_STUDY) -> list[Case]:
    """``count`` hard collisions: the robot's links in turn, ptp trajectories of different seeds and
    speeds (0.3-0.8 of the limits); the instant is the first one after 3 s at which the link
    moves at >= 0.15 m/s (found by :func:`materialise`)."""
    speeds = config.hard_speeds
    links = ROBOTS[robot].hard_links
    return [Case("hard", "ptp", config.hard_seed0 + i, -1.0, links[i % len(links)], speed=speeds[i % len(speeds)])
            for i in range(count)]


def push_cases(count: int = 8, robot: str = "ur10e", config: DetectionStudyConfig = DETECTION_STUDY) -> list[Case]:
    """``count`` firm pushes on four links, 50-150 N rising over 100-300 ms, alternately while
    moving (ptp) and while holding still."""
    forces, rises = config.push_forces, config.push_rises
    links = ROBOTS[robot].push_links
    return [Case("push", "ptp" if i % 2 == 0 else "hold", config.push_seed0 + i, 4.0 + 0.37 * (i % 4), links[i % 4],
                 speed=0.5, force=forces[i % 8], rise=rises[i % 8]) for i in range(count)]


def gentle_cases(count: int = 8, preset: str = "still", robot: str = "ur10e",
                 config: DetectionStudyConfig = DETECTION_STUDY) -> list[Case]:
    """``count`` gentle pushes (8-20 N rising over 0.3-0.6 s) on four links in turn.
    ``still``: the arm moves to a random pose (not a fit pose) and holds it; the push starts
    2-4 s after it stopped. ``moving``: during a point-to-point motion (even cases) or an
    excitation (odd), the push starts when the arm moves (found by :func:`materialise`)."""
    links = ROBOTS[robot].push_links
    seed0 = config.gentle_seed0[preset]
    out = []
    for i in range(count):
        j = (i + (0 if preset == "still" else 3)) % 8  # the two sets pair forces and links differently
        out.append(Case("gentle", preset, seed0 + i, 2.0 + 0.29 * (i % 8) if preset == "still" else -1.0,
                        links[i % 4], speed=(0.5, 0.3, 0.7, 0.4)[i % 4], force=config.gentle_forces[j],
                        rise=config.gentle_rises[j]))
    return out


def _geom(vr, link: int):
    m = vr.model
    body = vr.link_body(link)
    return body, int(np.flatnonzero((m.geom_contype == 2) & (m.geom_bodyid == body))[0])


def link_speed(vr, traj, link: int, t: float) -> float:
    """m/s of the link's collision geom centre along the reference at t."""
    mj, m, d = vr.mujoco, vr.model, vr._scratch
    _, g = _geom(vr, link)

    def pos(tt):
        d.qpos[:] = traj(np.array([tt]))[0][0]
        mj.mj_kinematics(m, d)
        return d.geom_xpos[g].copy()

    return float(np.linalg.norm(pos(t + 1e-3) - pos(t - 1e-3)) / 2e-3)


def push_direction(vr, q, link: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """World direction of a push: across the arm, the direction in which a force on the
    link's collision geom loads the joints most (largest singular vector of J_p^T), or with
    ``rng`` that direction tilted at random (a unit vector x 0.7 added: up to ~45 deg off)."""
    mj, m, d = vr.mujoco, vr.model, vr._scratch
    body, g = _geom(vr, link)
    d.qpos[:] = q
    mj.mj_kinematics(m, d)
    mj.mj_comPos(m, d)
    jacp = np.zeros((3, m.nv))
    mj.mj_jac(m, d, jacp, None, d.geom_xpos[g], body)
    _, _, vt = np.linalg.svd(jacp.T)
    u = vt[0]
    if rng is not None:
        w = rng.standard_normal(3)
        u = u + 0.7 * w / np.linalg.norm(w)
        u /= np.linalg.norm(u)
    return u if u[2] <= 0 else -u  # push downwards-ish (a hand pressing on the arm)


def moving_onset(traj, T: float, t0: float = 3.0) -> float:
    """First instant >= t0 at which every one of the next 0.3 s has the reference moving
    (max_i |qd*_i| >= 0.1 rad/s): the push begins while the arm moves."""
    tt = np.arange(t0, T - 1.5, 0.01)
    _, qd, _ = traj(tt)
    moving = np.abs(qd).max(axis=1) >= 0.1
    w = 30
    for k in range(len(tt) - w):
        if moving[k:k + w].all():
            return float(tt[k])
    raise RuntimeError("the reference never moves for 0.3 s")


def _materialise_hard(st: Study, case: Case, dur_after: float = 1.0):
    from ... import sim
    from ...errors import InputError

    T = 12.0
    # a slow link near the base (e.g. Panda link 3 at 0.3 of the limits) may never reach
    # 0.15 m/s on a trajectory, or meet the box with another link first: next seeds
    for seed in (case.seed, case.seed + 50, case.seed + 100, case.seed + 150):
        traj = st.vr.preset("ptp", T, np.random.default_rng([seed, 1]), speed=case.speed)
        for t in np.arange(3.0, T - dur_after, 0.05):
            if link_speed(st.vr, traj, case.link, t) < 0.15:
                continue
            c = sim.HardCollision(t=float(t), link=case.link, half_size=st.config.hard_box_half_size)
            try:
                res = st.vr.run(traj, float(t) + dur_after, rate=st.config.rate, seed=seed, collisions=[c])
            except InputError:  # the box would be hit earlier by another link: next instant
                continue
            if res.log.collision.any():
                return dataclasses.replace(case, seed=seed, t=float(t),
                                           impact_speed=link_speed(st.vr, traj, case.link, t),
                                           peak_force=float(np.linalg.norm(res.force, axis=1).max())), res
    raise PlacementError(f"no instant for {case}: on none of seeds {case.seed}, +50, +100, +150 does the link reach "
                         "0.15 m/s with a box the simulator can place in its way (another link meets it first)")


def materialise(st: Study, case: Case):
    """(Case with its time, SimResult) for a collision case at the study's rate (1 kHz)."""
    from ... import sim

    if case.kind == "hard":
        return _materialise_hard(st, case)
    rng = np.random.default_rng([case.seed, 1])
    settled = 0.0
    if case.kind == "gentle":
        if case.preset == "still":
            traj, t_stop = move_and_hold(st.vr, rng, 60.0, speed=case.speed)
            t_on = t_stop + case.t
            settled = case.t
        else:
            kind = ("ptp", "excite")[case.seed % 2]
            traj = st.vr.preset(kind, 12.0, rng, **({"speed": case.speed} if kind == "ptp" else
                                                     {"speed": case.speed, "accel": 2.0}))
            t_on = moving_onset(traj, 12.0)
        hold, release = 0.3, 0.3
    else:
        traj = st.vr.preset(case.preset, case.t + case.rise + 0.8, rng,
                            **({"speed": case.speed} if case.preset == "ptp" else {}))
        t_on, hold, release = case.t, 0.3, 0.2
    T = t_on + case.rise + hold + release + 0.5
    q_on = traj(np.array([t_on]))[0][0]
    u = push_direction(st.vr, q_on, case.link, rng if case.kind == "gentle" else None)
    p = sim.Push(t=t_on, link=case.link, force=case.force, rise=case.rise, hold=hold, release=release,
                 direction=tuple(u))
    res = st.vr.run(traj, T, rate=st.config.rate, seed=case.seed, collisions=[p])
    return dataclasses.replace(case, t=float(t_on), settled=settled,
                               peak_force=float(np.linalg.norm(res.force, axis=1).max())), res


class PlacementError(RuntimeError):
    """A collision case that cannot be placed on its link (:func:`materialise`)."""


def collision_set(st: Study, n_hard: int = 12, n_push: int = 8, hard=None, pushes=None, gentle=(),
                  refused: list | None = None):
    """[(Case, measured Log at 1 kHz)] for the hard collisions, firm pushes and ``gentle`` cases.
    A case that cannot be placed raises PlacementError, unless ``refused`` is a list: then it
    is left out and ``(case, reason)`` is appended there (the caller reports it)."""
    cases = ((hard_cases(n_hard, st.robot, st.config) if hard is None else hard)
             + (push_cases(n_push, st.robot, st.config) if pushes is None else pushes) + list(gentle))
    out = []
    for c in cases:
        try:
            c2, res = materialise(st, c)
        except PlacementError as exc:
            if refused is None:
                raise
            refused.append((c, str(exc)))
            continue
        out.append((c2, st.measured(res.log)))
    return out


def placed_box_run(vr, seed: int, duration: float, link, times, *, rate: float):
    """SimResult of a point-to-point run (seed ``seed``) hitting a box on ``link`` at the first
    of ``times`` (s) at which the box can be placed (the link may be at rest there, or the box
    in another link's way); InputError naming every attempt when none can."""
    from ... import sim
    from ...errors import InputError
    from .runs import preset_run

    tried = []
    for t_hit in times:
        try:
            return preset_run(vr, "ptp", seed, duration, rate=rate, collisions=[sim.HardCollision(t=t_hit, link=link)])
        except InputError as exc:
            tried.append(str(exc))
    where = str(link).removesuffix("_link")
    raise InputError(f"no hard collision could be placed on the {where}'s path: " + "; ".join(tried))
