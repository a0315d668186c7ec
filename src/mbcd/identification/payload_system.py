"""The payload's parameters and its regression system (issue 14; :mod:`mbcd.identification.payload`
fits them): :class:`PayloadParameters` (mass kg, centre of mass m and inertia about it kg*m^2,
in the last joint's frame; the 10-parameter eq. 3 block), and :func:`payload_system`, the
payload columns Y_6 of the regressor and the residual ``K i - tau_arm`` of eq. 2 with the arm
model fixed, on the zero-phase filtered signals of :func:`mbcd.identification.process`."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError
from ..model.parameters import INDEX, PARAMETERS_PER_JOINT, rigid_body_block
from .processing import process
from .validation import measured_torque

#: the 10 payload parameters (eq. 3 order, last joint frame, inertia about its origin)
PARAMETER_NAMES = ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz", "hx", "hy", "hz", "m")
#: columns that a static hold excites (gravity torque: h and m)
STATIC_COLUMNS = (6, 7, 8, 9)
KIND = "mbcd.payload"


def _sym(v) -> np.ndarray:
    Ixx, Ixy, Ixz, Iyy, Iyz, Izz = v
    return np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])


def block_to_physical(block) -> tuple[float, np.ndarray, np.ndarray]:
    """(m kg, c (3,) m, I_c (3, 3) kg*m^2 about c) from the 10 parameters of eq. 3 (inertia
    about the frame origin, h = m c); c = 0 and I_c = I_o when m = 0."""
    b = np.asarray(block, float)
    m = float(b[9])
    c = b[6:9] / m if m > 0 else np.zeros(3)
    Io = _sym(b[:6])
    return m, c, Io - m * (c @ c * np.eye(3) - np.outer(c, c))


def _physical_vector(block) -> np.ndarray:
    m, c, Ic = block_to_physical(block)
    return np.r_[m, c, Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]]


@dataclass
class PayloadParameters:
    """A payload on the last link: ``block`` (10,) ``[Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m]`` in
    the last joint's frame, inertia about its origin (eq. 3; added to the last link's
    parameters by :meth:`mbcd.identification.IdentifiedModel.robot`), ``inertia_known``
    (False: only m and c were identified, the block holds a point mass at c), ``meta``
    (how it was identified) and the optional ``friction`` (n, 3): per-joint changes
    [dfv dfc dfo] (N*m*s/rad, N*m, N*m) of the friction with the load on (added too)."""

    block: np.ndarray
    inertia_known: bool = True
    meta: dict = field(default_factory=dict)
    friction: np.ndarray | None = None

    def __post_init__(self):
        self.block = np.asarray(self.block, float).reshape(-1)
        if self.friction is not None:
            self.friction = np.asarray(self.friction, float).reshape(-1, 3)
        if self.block.shape != (10,) or not np.all(np.isfinite(self.block)):
            raise InputError(f"payload block has shape {self.block.shape}; expected 10 finite numbers "
                             "[Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m]")
        if not self.block[9] >= 0:
            raise InputError(f"payload mass is {self.block[9]!r} kg; expected >= 0")

    @classmethod
    def from_physical(cls, mass: float, com, inertia=None, **kw) -> "PayloadParameters":
        """From m (kg), c (3,) m and the inertia about c (3x3 or the 6 entries
        [Ixx Ixy Ixz Iyy Iyz Izz], kg*m^2; None: a point mass, ``inertia_known=False``)."""
        known = inertia is not None
        Ic = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, float)
        if Ic.shape == (6,):
            Ic = _sym(Ic)
        kw.setdefault("inertia_known", known)
        return cls(block=rigid_body_block(float(mass), com, Ic), **kw)

    @property
    def mass(self) -> float:
        return float(self.block[9])

    @property
    def com(self) -> np.ndarray:
        """(3,) m, last joint frame."""
        return block_to_physical(self.block)[1]

    @property
    def inertia(self) -> np.ndarray:
        """(3, 3) kg*m^2 about the centre of mass, last joint frame."""
        return block_to_physical(self.block)[2]

    def apply(self, standard) -> np.ndarray:
        """A copy of the standard vector (14n,) with this block added to the last link."""
        pi = np.asarray(standard, float).copy()
        o = pi.size - PARAMETERS_PER_JOINT
        pi[o:o + 10] += self.block
        if self.friction is not None:
            b = pi.reshape(-1, PARAMETERS_PER_JOINT)
            if self.friction.shape[0] != b.shape[0]:
                raise InputError(f"payload friction changes for {self.friction.shape[0]} joints; the model "
                                 f"has {b.shape[0]}")
            for k, name in enumerate(("fv", "fc", "fo")):
                b[:, INDEX[name]] += self.friction[:, k]
        return pi

    def to_dict(self) -> dict:
        Ic = self.inertia
        return {"kind": KIND, "block": [float(x) for x in self.block], "mass": self.mass,
                "com": [float(x) for x in self.com],
                "inertia": [float(Ic[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
                if self.inertia_known else None,
                "inertia_known": bool(self.inertia_known),
                "friction": None if self.friction is None else self.friction.tolist(), "meta": self.meta}

    @classmethod
    def from_dict(cls, d: dict) -> "PayloadParameters":
        if "block" in d:
            return cls(block=d["block"], inertia_known=bool(d.get("inertia_known", True)), meta=d.get("meta", {}),
                       friction=d.get("friction"))
        return cls.from_physical(d["mass"], d["com"], d.get("inertia"), meta=d.get("meta", {}),
                                 friction=d.get("friction"))


@dataclass
class PayloadSystem:
    """The linear system of the payload fit: ``Y`` (rows, 10) payload columns and ``y`` (rows,)
    measured minus arm torque (N*m), sample-major over ``joints`` (rows k*nj..k*nj+nj-1 are
    sample k), ``segments`` (samples per log), ``tau_arm`` / ``tau_meas`` (rows,) the arm
    model's (its friction at the measured torque) and the measured torque, ``sign`` (rows,) the
    model's Coulomb sign s(qd), ``velocity`` (rows,) qd of the row's joint (rad/s), ``sources`` (per-log provenance) and
    ``keep`` (rows,) bool: the rows the fit uses (the others get weight 0; None: all)."""

    Y: np.ndarray
    y: np.ndarray
    joints: np.ndarray
    segments: list
    tau_arm: np.ndarray
    tau_meas: np.ndarray
    sign: np.ndarray
    velocity: np.ndarray
    sources: list
    keep: np.ndarray | None = None


def _logs_and_rows(logs, rows):
    logs = [logs] if not isinstance(logs, (list, tuple)) else list(logs)
    if not logs:
        raise InputError("no logs given; expected at least one run with the payload")
    if rows is None:
        per = [None] * len(logs)
    elif len(rows) == 2 and all(np.isscalar(v) for v in rows):
        per = [tuple(rows)] * len(logs)
    else:
        per = list(rows)
        if len(per) != len(logs):
            raise InputError(f"{len(per)} row ranges for {len(logs)} logs; expected one per log")
    return [lg if rr is None else lg.slice_rows(*rr) for lg, rr in zip(logs, per)]


#: rad/s: by default the payload fit leaves out the rows of joint j where its filtered |qd_j| is
#: below this, i.e. the samples around the joint's velocity reversals. There the Coulomb friction
#: switches within milliseconds, the true acceleration jumps, and the zero-phase filter's qdd is
#: wrong; the payload's inertia torque is small enough that this bias dominates it. On the
#: virtual UR10e's payload-only runs (30 s, 500 Hz, 40 Hz filter, 6 trials with a tare) the
#: determined inertia entries' worst error falls from 21-84 % to <= 6 %, mass within 1 %, com
#: within 0.7 mm; thresholds scaled by each joint's peak speed or acceleration did not help
#: (benchmarks/payload_sim.py). On the real 2.805 kg runs the two masses stay 1.1 % apart.
REVERSAL_SPEED = 0.1


def payload_system(model, logs, *, static: bool = False, rows=None, joints=None,
                   processing: dict | None = None, robot=None, min_speed=None) -> PayloadSystem:
    """The payload's regressor and torque residual of ``logs`` for the arm ``model`` (an
    :class:`IdentifiedModel`; a payload it already carries is ignored): see the module
    docstring. ``rows``: (A, B) for every log or one per log (1-based samples of the log,
    :meth:`mbcd.io.Log.slice_rows`); ``joints``: 0-based joints whose rows are used (default
    all); ``static``: qd = qdd = 0 (holds); ``min_speed`` (rad/s, scalar or per joint; None: all
    rows; :func:`identify_payload` passes :data:`REVERSAL_SPEED` by default): the rows of joint j
    where its filtered |qd_j| is below it are left out (``keep``), the samples around its
    velocity reversals (see :data:`REVERSAL_SPEED`)."""
    arm = model.robot(robot) if getattr(model, "payload", None) is None else replace(model, payload=None).robot(robot)
    n = arm.n_joints
    joints = np.arange(n) if joints is None else np.asarray(joints, int)
    o = PARAMETERS_PER_JOINT * (n - 1)
    Ys, ys, ta, tm, sg, vel, seg, src = [], [], [], [], [], [], [], []
    for log in _logs_and_rows(logs, rows):
        s = log.meta.get("source")
        pr = process(log.t, log.q, log.qd, measured_torque(model, log), file=s, **(processing or {}))
        qd, qdd = (np.zeros_like(pr.q), np.zeros_like(pr.q)) if static else (pr.qd, pr.qdd)
        N = pr.q.shape[0]
        Yf = arm.regressor(pr.q, qd, qdd).reshape(N, n, -1)
        Y = Yf[:, :, o:o + 10][:, joints]
        fc = INDEX["fc"] + PARAMETERS_PER_JOINT * np.arange(n)  # row j, column fc_j: s(qd_j)
        sign = Yf[:, np.arange(n), fc]
        # the arm's torque with the whole friction at the measured torque, as the observers evaluate
        # it (the load-dependent term, if any): the payload then adds to the rest x of eq. 1, and the
        # loaded model's inverse dynamics (x + Y_6 phi) / (1 - mu s sign) reproduces the fit
        tau_arm = arm.rigid_body_torque(pr.q, qd, qdd) + arm.friction_at_torque(qd, pr.tau)
        Ys.append(Y.reshape(-1, 10))
        ta.append(tau_arm[:, joints].reshape(-1))
        tm.append(pr.tau[:, joints].reshape(-1))
        sg.append(sign[:, joints].reshape(-1))
        vel.append(pr.qd[:, joints].reshape(-1))
        seg.append(N)
        src.append({"source": s, "rows": log.meta.get("rows"), "samples": N, "processing": pr.settings})
    tau_arm, tau_meas = np.concatenate(ta), np.concatenate(tm)
    velocity = np.concatenate(vel)
    keep = None
    if min_speed is not None and not static:
        nj = joints.size
        vmin = np.broadcast_to(np.asarray(min_speed, float), (nj,))
        if not np.all(np.isfinite(vmin) & (vmin >= 0)):
            raise InputError(f"min_speed {np.asarray(min_speed).tolist()} rad/s; expected finite values >= 0")
        keep = (np.abs(velocity).reshape(-1, nj) >= vmin).reshape(-1)
        if not keep.any():
            raise InputError(f"no sample moves faster than min_speed {vmin.tolist()} rad/s; expected a moving "
                             "run (or min_speed=None)")
    return PayloadSystem(Y=np.vstack(Ys), y=tau_meas - tau_arm, joints=joints, segments=seg, tau_arm=tau_arm,
                         tau_meas=tau_meas, sign=np.concatenate(sg), velocity=velocity, sources=src, keep=keep)
