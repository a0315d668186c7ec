"""The *true* dynamics of the virtual robot.

The virtual robot's truth is a :class:`TruthModel`: a :class:`mbcd.model.Robot` carrying
physically consistent standard parameters (paper eq. 3), drive gains K (eq. 9-10), and
optional effects the identification model lacks (Stribeck friction, a flange payload).

UR10e default truth: the paper's identified model
------------------------------------------------------
Mamedov S. and Mikhel S. (2020), *Practical Aspects of Model-Based Collision Detection*,
Front. Robot. AI 7:571574, Tables 1 and 2 (the published values, here at the precision the
authors released with them). Those rigid-body values are a standard vector reconstructed
from the 40 identified base parameters and are not physically consistent (link 1 has
``Ixx = Iyy = 16.02`` and ``Izz ~ 1e-6`` kg*m^2), so MuJoCo cannot use them as bodies.
:func:`consistent_truth` finds the physically consistent standard vector that gives the
*same torques for every motion* (same base parameters) as closely as the consistency
margins allow, by a small SDP (pseudo-inertia ``P_j >= eps*I`` per link, ``J >= 0``).
The published values are in the authors' URDF joint frames, which have the same
orientation as the bundled UR10e's and origins within 0.6 mm; they are used as given in
the bundled frames (the truth is *defined* by them). (``mbcd import-params`` maps them into
the bundled frames instead, :mod:`mbcd.model.frames`: joint origins differ by up to 0.42 mm,
the standard vector moves by at most 2.4e-3 (link 2's hx, kg*m), the torques on the real
50sec_12harm run by RMS <= 0.021 N*m per joint; tests/test_import_params.py.)

Friction model of the truth (per joint): ``F(qd) = fv*qd + fc*tanh(qd/v_s) + fo``
(eq. 1's F with the smooth sign the model's ``friction_sign_velocity`` uses), plus the
optional Stribeck term ``(fs - fc)*exp(-(qd/v_st)^2)*tanh(qd/v_s)``.
"""
from __future__ import annotations

import functools
from functools import cached_property
from dataclasses import dataclass, field

import numpy as np

from ..errors import FitError, ModelError
from ..model import Robot
from ..model.parameters import PARAMETERS_PER_JOINT, StandardParameters, pseudo_inertia, pseudo_inertia_basis
from ..model.states import random_states_within_limits

#: Paper Table 2: drive gains K, N*m/A.
UR10E_PAPER_DRIVE_GAINS = np.array([10.0000, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
#: Paper Table 2: reflected rotor inertia J, kg*m^2.
UR10E_PAPER_ROTOR_INERTIA = np.array([0.0000, 3.7434, 0.0000, 0.0708, 0.2342, 0.4365])
#: Paper Table 2: friction [fv (N*m*s/rad), fc (N*m), fo (N*m)] per joint.
UR10E_PAPER_FRICTION = np.array([
    [21.2560035178975, 12.5483919746119, 0.196127531079290],
    [20.2209078488147, 13.2656448586672, -0.753542068699768],
    [10.3777424977617, 4.99431320112810, 0.197915175643975],
    [3.57505079619634, 1.99785409182665, 0.0548203669462869],
    [2.49090134851989, 2.69046065664555, -0.00961090201631413],
    [3.02555317117942, 2.29785428883088, 0.0425285989157143],
])
#: Paper Table 1: [Ixx Ixy Ixz Iyy Iyz Izz (kg*m^2) hx hy hz (kg*m) m (kg)] per link, about
#: the joint frames (standard vector reconstructed from base parameters: not consistent).
UR10E_PAPER_RIGID_BODY = np.array([
    [16.0176611535738, -2.00482708189127e-24, -4.24485395869232e-22, 16.0176611535738,
     -4.24485395867403e-22, 9.43727306189725e-07, -6.53436127827057e-22, -6.53436127823637e-22,
     3.50505913361878e-15, 4.82735807687454],
    [3.93252112150267, 0.852872700795216, 0.151907227487544, 3.72055571331379,
     -0.594537596685827, 1.90315714825294, 0.0499515018125203, -0.275933516211432,
     3.26326766895734, 7.92588780427583],
    [2.22453155994020, -0.536563782355030, -0.176606571084730, 1.38898515931147,
     -0.216688686682940, 1.38868367868425, 0.0239478724955783, 0.242903204545637,
     0.893878743865011, 2.48085522792275],
    [1.02973744452979, 0.232810369975328, -0.0122592945631829, 0.0751257822869478,
     0.0743540253355278, 1.06527257146170, -0.000582815216240731, -0.253394468238071,
     0.191762550420584, 2.15599664972997],
    [0.0286148910140748, -0.0338326593926075, -0.0256613339921903, 0.108051336487696,
     -0.0138455726459147, 0.111089405220237, 0.00787524242077676, 0.0934251412682158,
     0.114658605760645, 2.15599365882885],
    [0.0283844456390803, -0.00207558738053028, -0.0139815283589113, 0.0353598234283524,
     -0.00400838436166993, 0.00814485837826589, 0.00266611685970840, -0.00108021254518030,
     -0.0158005587487420, 0.222170406447329],
])

#: Smooth-sign velocity v_s (rad/s) of the truth's Coulomb friction tanh(qd/v_s).
DEFAULT_SIGN_VELOCITY = 0.01


def ur10e_paper_parameters() -> np.ndarray:
    """The paper's published standard vector (Tables 1-2) as a 14*6 eq. 3 vector."""
    blocks = np.zeros((6, PARAMETERS_PER_JOINT))
    blocks[:, :10] = UR10E_PAPER_RIGID_BODY
    blocks[:, 10] = UR10E_PAPER_ROTOR_INERTIA
    blocks[:, 11:14] = UR10E_PAPER_FRICTION
    return blocks.reshape(-1)


@dataclass(frozen=True)
class Payload:
    """A rigid payload on the flange (last link): ``mass`` (kg), centre of mass ``com`` (m)
    and ``inertia`` about that centre (kg*m^2), both in the last joint's frame (the frame of
    the last link's block of eq. 3, as :mod:`mbcd.identification.payload`).

    ``inertia``: the six values ``(Ixx, Ixy, Ixz, Iyy, Iyz, Izz)`` (the inertia tensor's
    entries, I_xy = -sum m x y, as eq. 3 and URDF) or the 3x3 symmetric matrix; it is kept
    as the 3x3 matrix (tuples). Default zero: a point mass at ``com`` (existing runs, the
    drive-gain fits' known payload and the payload fit's pull all assume it; give a solid
    body's inertia to check an inertia estimate, e.g. a cylinder of radius r, length l along
    z: Ixx = Iyy = m (3 r^2 + l^2) / 12, Izz = m r^2 / 2).

    Refused (InputError) unless physically consistent: mass finite and >= 0, com finite,
    the matrix symmetric with principal moments >= 0 obeying the triangle inequalities
    (each <= the sum of the other two; a body's mass distribution gives no other), and no
    inertia without mass.
    """

    mass: float
    com: tuple = (0.0, 0.0, 0.0)
    inertia: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def __post_init__(self):
        object.__setattr__(self, "inertia", tuple(map(tuple, payload_inertia_matrix(self.inertia).tolist())))
        check_payload(self.mass, self.com, np.asarray(self.inertia, float))

    @property
    def inertia6(self) -> tuple:
        """(Ixx, Ixy, Ixz, Iyy, Iyz, Izz), kg*m^2 about the centre of mass."""
        I = np.asarray(self.inertia, float)
        return tuple(float(I[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))

    def block(self) -> np.ndarray:
        """The payload's 10 parameters of eq. 3 [Ixx..Izz (about the joint frame origin)
        hx hy hz m] in the last joint's frame, as it adds to the last link."""
        from ..model.parameters import rigid_body_block

        if not (self.mass >= 0 and np.isfinite(self.mass)):
            raise ModelError(f"payload mass is {self.mass!r} kg; expected a finite mass >= 0")
        return rigid_body_block(self.mass, self.com, np.asarray(self.inertia, float))

    def summary(self) -> dict:
        """JSON-able: mass (kg), com (m), inertia (6 values, kg*m^2, about the com), block
        (the 10 eq. 3 parameters about the last joint's frame origin), frame."""
        return {"mass": float(self.mass), "com": [float(v) for v in self.com],
                "inertia": list(self.inertia6), "block": self.block().tolist(),
                "frame": "last joint (last link's eq. 3 frame); inertia about the centre of mass"}


def payload_inertia_matrix(inertia) -> np.ndarray:
    """The 3x3 inertia matrix (kg*m^2) of six values (Ixx, Ixy, Ixz, Iyy, Iyz, Izz) or of a
    3x3 matrix; InputError for another shape, a non-finite or a non-symmetric matrix."""
    from ..errors import InputError

    try:
        a = np.asarray(inertia, float)
    except (TypeError, ValueError):
        raise InputError(f"payload inertia {inertia!r}: expected six numbers Ixx, Ixy, Ixz, Iyy, Iyz, Izz "
                         "(kg*m^2) or a 3x3 matrix") from None
    if a.shape == (6,):
        xx, xy, xz, yy, yz, zz = a
        a = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    elif a.shape != (3, 3):
        raise InputError(f"payload inertia has shape {a.shape}; expected six values Ixx, Ixy, Ixz, Iyy, "
                         "Iyz, Izz (kg*m^2) or a 3x3 matrix")
    if not np.all(np.isfinite(a)):
        raise InputError(f"payload inertia {a.tolist()} is not finite; expected kg*m^2 values")
    if np.abs(a - a.T).max() > 1e-12 * max(np.abs(a).max(), 1e-300):
        raise InputError(f"payload inertia matrix {a.tolist()} is not symmetric; expected I_ij = I_ji "
                         "(or give six values)")
    return 0.5 * (a + a.T)


def check_payload(mass, com, inertia: np.ndarray) -> None:
    """InputError unless (mass kg, com m, inertia 3x3 kg*m^2 about the com) is a physically
    consistent rigid body (:class:`Payload`)."""
    from ..errors import InputError

    if not (np.isfinite(mass) and mass >= 0):
        raise InputError(f"payload mass is {mass!r} kg; expected a finite mass >= 0")
    c = np.asarray(com, float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise InputError(f"payload centre of mass {com!r}; expected three finite values x, y, z (m)")
    if not inertia.any():
        return
    if mass == 0:
        raise InputError("payload inertia without mass (mass 0 kg); expected a mass > 0 for an inertia")
    lam = np.linalg.eigvalsh(inertia)
    tol = 1e-9 * max(lam.max(), 0.0)
    six = ", ".join(f"{v:g}" for v in (inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1],
                                       inertia[1, 2], inertia[2, 2]))
    if lam.min() < -tol:
        raise InputError(f"payload inertia ({six}) kg*m^2 is not positive semidefinite (principal moments "
                         f"{np.round(lam, 6).tolist()}); expected the inertia of a body about its centre of mass")
    a, b, cc = lam
    if cc > a + b + tol:
        raise InputError(f"payload inertia ({six}) kg*m^2 breaks the triangle inequality: principal moment "
                         f"{cc:.6g} > {a:.6g} + {b:.6g}, which no mass distribution gives; expected "
                         "each principal moment <= the sum of the other two")


@dataclass(frozen=True)
class Stribeck:
    """Stribeck friction the identification model lacks (eq. 1's F is linear in fc):
    ``(fs - fc) * exp(-(qd/v_st)^2) * tanh(qd/v_s)`` added per joint.
    ``fs`` (N*m, static friction, per joint), ``v_st`` (rad/s)."""

    fs: tuple
    v_st: float = 0.05


@dataclass
class TruthModel:
    """The virtual robot's true dynamics.

    ``robot``: a Robot with the true standard parameters (eq. 3, incl. J, fv, fc, fo and the
    payload merged into the last link), ``friction_sign_velocity`` set to ``sign_velocity``;
    its ``inverse_dynamics`` is the true motor torque for collision-free motion (with no
    Stribeck term). ``drive_gains`` K (N*m/A). ``info``: how the truth was made
    (e.g. the SDP's torque mismatch).
    """

    robot: Robot
    drive_gains: np.ndarray
    sign_velocity: float = DEFAULT_SIGN_VELOCITY
    stribeck: Stribeck | None = None
    payload: Payload | None = None
    info: dict = field(default_factory=dict)

    @cached_property
    def friction_model(self) -> Robot:
        """The truth's Robot set up for its friction: the core's one friction model
        (mbcd::friction) with the truth's sign velocity and Stribeck terms."""
        r = self.robot.copy()
        r.set_friction_sign("smooth", self.sign_velocity)  # v_s = 0: the exact sign
        if self.stribeck is not None:
            r.set_friction_stribeck(np.asarray(self.stribeck.fs, float), self.stribeck.v_st)
        return r

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """True friction torque F(qd), N*m for qd (n,) or (N, n) rad/s: eq. 1's F with
        tanh(qd / sign_velocity) plus the optional Stribeck term, evaluated by the C++ core."""
        return self.friction_model.friction(qd)

    def summary(self) -> dict:
        """JSON-able description for Log.meta['truth']."""
        return {
            "source": self.info.get("source", "given"),
            "parameters": self.robot.parameters.vector.tolist(),
            "drive_gains": self.drive_gains.tolist(),
            "sign_velocity": self.sign_velocity,
            "stribeck": None if self.stribeck is None else
            {"fs": list(map(float, self.stribeck.fs)), "v_st": self.stribeck.v_st},
            "payload": None if self.payload is None else
            {"mass": self.payload.mass, "com": list(self.payload.com),
             "inertia": np.asarray(self.payload.inertia, float).tolist()},
            **{k: v for k, v in self.info.items() if k != "source"},
        }


def consistent_truth(robot: Robot, target, *, n_states: int = 200, seed: int = 0,
                     eps: float = 1e-6, min_mass: float = 1e-3) -> tuple[np.ndarray, dict]:
    """A physically consistent standard vector (eq. 3) with the dynamics of ``target``.

    Solves the SDP ``min ||W_r (pi - pi_target)||^2`` (W_r: the stacked regressors, eq. 2
    and 5, of ``n_states`` random states, reduced by SVD to its rank = the number of base
    parameters) subject to ``P_j(pi) >= eps*I`` (4x4 pseudo-inertia, Wensing et al. 2017,
    i.e. a physically realisable body), ``m_j >= min_mass`` (kg) and ``J_j >= 0``
    (kg*m^2). Friction (fv, fc, fo) is kept at the target's. The margins ``eps`` and
    ``min_mass`` make the bodies valid for MuJoCo; the paper's own vector lies on the
    boundary of the consistent set (singular pseudo-inertias), so the optimum is not
    exactly zero: ``info['torque_mismatch_rms']`` and ``['torque_mismatch_max']`` (N*m,
    over the random states) report what is left (about 1e-5 N*m for the UR10e).
    (Minimising the distance to the nominal description as well was tried; it is badly
    conditioned against the equality and was dropped.)
    Returns ``(pi, info)``.
    """
    import cvxpy as cp

    n = robot.n
    P = PARAMETERS_PER_JOINT
    target = np.asarray(target.vector if isinstance(target, StandardParameters) else target, float)
    rng = np.random.default_rng(seed)
    q, qd, qdd = random_states_within_limits(robot, n_states, rng)
    W = robot.regressor(q, qd, qdd)
    cols = np.array([j * P + k for j in range(n) for k in range(11)])  # rigid body + J
    Wr = W[:, cols]
    _, S, Vt = np.linalg.svd(Wr, full_matrices=False)
    r = int(np.sum(S > S[0] * 1e-9))
    A = S[:r, None] * Vt[:r] / np.sqrt(Wr.shape[0])  # ||A x|| = rms(Wr x)
    x_t = target[cols]
    x = cp.Variable(cols.size)
    cons = []
    basis = pseudo_inertia_basis()
    for j in range(n):
        b = x[j * 11:(j + 1) * 11]
        Pm = sum(b[k] * basis[k] for k in range(10))
        cons += [0.5 * (Pm + Pm.T) - eps * np.eye(4) >> 0, b[9] >= min_mass, b[10] >= 0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(A @ (x - x_t))), cons)
    try:
        prob.solve(solver="CLARABEL")
    except cp.SolverError as exc:
        raise FitError(f"consistent_truth: the SDP solver failed ({exc})") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or x.value is None:
        raise FitError(f"consistent_truth: the SDP failed ({prob.status})")
    pi = target.copy()
    pi[cols] = x.value
    mism = Wr @ (x.value - x_t)
    info = {"source": "consistent_truth(SDP)", "n_states": n_states, "base_rank": r,
            "solver_status": prob.status,
            "torque_mismatch_rms": float(np.sqrt(np.mean(mism ** 2))),
            "torque_mismatch_max": float(np.max(np.abs(mism)))}
    for j in range(n):
        if np.linalg.eigvalsh(pseudo_inertia(pi[j * P:j * P + 10])).min() < 0:
            raise FitError(f"consistent_truth: link {j + 1} is not physically consistent")
    return pi, info


@functools.cache  # the bundled UR10e only: one SDP per process
def _ur10e_consistent() -> tuple[tuple, tuple]:
    from ..robots import ur10e

    pi, info = consistent_truth(ur10e(), ur10e_paper_parameters())
    return tuple(pi), tuple(sorted(info.items()))


def with_payload(pi: np.ndarray, payload: Payload | None) -> np.ndarray:
    """``pi`` with the payload's rigid-body block added to the last link (eq. 3)."""
    pi = np.array(pi, float)
    if payload is not None:
        pi[-PARAMETERS_PER_JOINT:-PARAMETERS_PER_JOINT + 10] += payload.block()
    return pi


def default_truth(robot: Robot, *, payload: Payload | None = None,
                  stribeck: Stribeck | None = None,
                  sign_velocity: float = DEFAULT_SIGN_VELOCITY) -> TruthModel:
    """The default truth of a robot.

    - ``ur10e`` (6 joints): the paper's identified model made consistent
      (:func:`consistent_truth`), drive gains of Table 2.
    - any other robot (e.g. the Panda): its nominal rigid-body parameters, rotor inertia
      J = 0.05 kg*m^2 (if the description has none) and friction fv = 0.5 N*m*s/rad,
      fc = 0.5 N*m, fo = 0.05 N*m per joint; drive gains K = 10 N*m/A.
    """
    if robot.name == "ur10e" and robot.n == 6:
        pi_t, info_t = _ur10e_consistent()
        pi = np.array(pi_t)
        info = dict(info_t)
        K = UR10E_PAPER_DRIVE_GAINS.copy()
        info["source"] = "paper Tables 1-2 (Mamedov & Mikhel 2020), made consistent"
    else:
        p = robot.parameters.copy()
        b = p.blocks
        b[:, 10] = np.where(b[:, 10] > 0, b[:, 10], 0.05)
        b[:, 11], b[:, 12], b[:, 13] = 0.5, 0.5, 0.05
        pi = p.vector
        K = np.full(robot.n, 10.0)
        info = {"source": "nominal description + friction (fv=0.5, fc=0.5, fo=0.05)"}
    pi = with_payload(pi, payload)
    r = robot.with_parameters(pi)
    r.friction_sign_velocity = sign_velocity
    return TruthModel(robot=r, drive_gains=K, sign_velocity=sign_velocity, stribeck=stribeck,
                      payload=payload, info=info)
