"""Robot: a serial arm's description plus its dynamics, evaluated by the C++ core.

Every dynamics term takes one sample (arrays of shape (n,)) or a whole run
(arrays of shape (N, n)); the batch form loops in C++.
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import ModelError
from .parameters import PARAMETERS_PER_JOINT, StandardParameters

#: sign functions s(qd) of the friction model (:meth:`Robot.set_friction_sign`)
FRICTION_SIGNS = ("exact", "smooth", "dead_band")


def _as_rows(x, n: int, name: str) -> tuple[np.ndarray, bool]:
    a = np.ascontiguousarray(x, dtype=float)
    if a.ndim == 1:
        if a.shape[0] != n:
            raise ValueError(f"{name} has {a.shape[0]} entries; expected {n} (one per joint)")
        return a, False
    if a.ndim == 2:
        if a.shape[1] != n:
            raise ValueError(f"{name} has shape {a.shape}; expected (N, {n})")
        return a, True
    raise ValueError(f"{name} must be (n,) or (N, n); got shape {a.shape}")


class Robot:
    """A serial chain of revolute joints (URDF or MJCF) with its dynamic parameters.

    Parameters live in the C++ model; :attr:`parameters` returns the 14n standard
    vector of eq. 3 and :meth:`set_parameters` replaces it. One Robot owns one
    workspace, so a Robot is not meant to be shared between threads (use
    :meth:`copy`).
    """

    def __init__(self, core_model: "_core.Model", *, name: str, source: str | None = None,
                 acceleration_limit=None):
        self._model = core_model
        self._data = _core.Data(core_model)
        self.name = name
        self.source = source
        n = core_model.nv
        self.acceleration_limit = (
            np.full(n, np.inf) if acceleration_limit is None else np.asarray(acceleration_limit, float)
        )

    # ---------------------------------------------------------------- loading
    @classmethod
    def from_urdf(cls, path, *, fixed_joints=(), name: str | None = None) -> "Robot":
        """Load a URDF file. ``fixed_joints`` names joints to lock (e.g. gripper fingers),
        which are turned into fixed joints before parsing (at their zero position)."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: URDF file not found")
        text = path.read_text()
        return cls.from_urdf_string(text, source=str(path), fixed_joints=fixed_joints, name=name)

    @classmethod
    def from_urdf_string(cls, xml: str, *, source: str = "<string>", fixed_joints=(),
                         name: str | None = None) -> "Robot":
        try:
            root = ET.fromstring(xml)
        except ET.ParseError as exc:
            raise ModelError(f"{source}: not valid XML: {exc}") from exc
        if root.tag != "robot":
            raise ModelError(f"{source}: root element is <{root.tag}>; expected <robot> (URDF)")
        joints = {j.get("name"): j for j in root.iter("joint")}
        for jn in fixed_joints:
            if jn not in joints:
                raise ModelError(f"{source}: joint '{jn}' to lock does not exist; joints are {sorted(joints)}")
            joints[jn].set("type", "fixed")
        if fixed_joints:
            xml = ET.tostring(root, encoding="unicode")
        try:
            core = _core.Model.from_urdf_string(xml, source)
        except ValueError as exc:
            raise ModelError(str(exc)) from exc
        # URDF has no standard acceleration limit; honour a <limit acceleration="..."> attribute
        # (rad/s^2) where a description provides one, else +inf.
        acc = []
        for jn in core.joint_names:
            lim = joints[jn].find("limit") if jn in joints else None
            a = lim.get("acceleration") if lim is not None else None
            try:
                acc.append(float(a) if a is not None else np.inf)
            except ValueError as exc:
                raise ModelError(f"{source}: joint '{jn}': acceleration limit '{a}' is not a number") from exc
        return cls(core, name=name or root.get("name") or Path(source).stem, source=source,
                   acceleration_limit=acc)

    @classmethod
    def from_mjcf(cls, path, *, name: str | None = None) -> "Robot":
        """Load an MJCF (MuJoCo XML) file with Pinocchio's MJCF parser."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: MJCF file not found")
        try:
            core = _core.Model.from_mjcf_file(str(path))
        except ValueError as exc:
            raise ModelError(str(exc)) from exc
        m = re.search(r'<mujoco[^>]*model="([^"]+)"', path.read_text())
        return cls(core, name=name or (m.group(1) if m else path.stem), source=str(path))

    def copy(self) -> "Robot":
        """An independent Robot (own parameters and workspace)."""
        return Robot(self._model.copy(), name=self.name, source=self.source,
                     acceleration_limit=self.acceleration_limit.copy())

    # ---------------------------------------------------------------- description
    @property
    def core(self) -> "_core.Model":
        """The C++ model (shared by observers built on this robot)."""
        return self._model

    @property
    def n_joints(self) -> int:
        return self._model.nv

    n = n_joints

    @property
    def joint_names(self) -> list[str]:
        return list(self._model.joint_names)

    @property
    def link_names(self) -> list[str]:
        return list(self._model.link_names)

    @property
    def position_lower(self) -> np.ndarray:
        """Lower joint limits, rad (-inf where the description has none)."""
        return np.asarray(self._model.position_lower)

    @property
    def position_upper(self) -> np.ndarray:
        return np.asarray(self._model.position_upper)

    @property
    def velocity_limit(self) -> np.ndarray:
        """rad/s"""
        return np.asarray(self._model.velocity_limit)

    @property
    def effort_limit(self) -> np.ndarray:
        """N*m"""
        return np.asarray(self._model.effort_limit)

    @property
    def parameters(self) -> StandardParameters:
        """A copy of the 14n standard parameters (eq. 3)."""
        return StandardParameters(self._model.standard_parameters())

    def set_parameters(self, pi) -> None:
        """Replace the 14n standard parameters (eq. 3)."""
        v = pi.vector if isinstance(pi, StandardParameters) else np.asarray(pi, float)
        if v.shape != (PARAMETERS_PER_JOINT * self.n_joints,):
            raise ValueError(
                f"parameter vector has shape {v.shape}; expected ({PARAMETERS_PER_JOINT * self.n_joints},)"
                f" = 14 per joint for {self.n_joints} joints"
            )
        try:
            self._model.set_standard_parameters(np.ascontiguousarray(v))
        except ValueError as exc:
            raise ModelError(str(exc)) from exc

    def with_parameters(self, pi) -> "Robot":
        r = self.copy()
        r.set_parameters(pi)
        return r

    @property
    def total_mass(self) -> float:
        """Mass of the moving links, kg."""
        return float(self.parameters.mass.sum())

    @property
    def friction_sign_velocity(self) -> float:
        """v_s in rad/s of the smooth sign tanh(qd/v_s) shared by all joints (0: exact sign or a
        dead-band, see :attr:`friction_sign`; the largest v_j if joints differ). Setting it
        selects ``friction_sign = 'smooth'`` with that v_s for every joint ('exact' for 0)."""
        return self._model.friction_sign_velocity

    @friction_sign_velocity.setter
    def friction_sign_velocity(self, v_s: float) -> None:
        self._model.friction_sign_velocity = float(v_s)

    @property
    def friction_sign(self) -> str:
        """Sign function s(qd) of the friction model: 'exact' (sign), 'smooth' (tanh(qd / v_s))
        or 'dead_band' (0 for |qd| < v_db, else sign). Set with :meth:`set_friction_sign`."""
        return self._model.friction_sign.name

    @property
    def friction_sign_velocities(self) -> np.ndarray:
        """(n,) rad/s: v_s per joint for 'smooth', v_db for 'dead_band', 0 for 'exact'."""
        return np.asarray(self._model.friction_sign_velocities)

    def set_friction_sign(self, kind: str, v=0.0) -> None:
        """Select the sign s(qd) of every joint's friction: ``kind`` in :data:`FRICTION_SIGNS`,
        ``v`` rad/s (scalar or (n,), >= 0): v_s of tanh(qd / v_s) or the dead-band v_db.
        Raises ModelError for an unknown kind or a negative/non-finite v."""
        if kind not in FRICTION_SIGNS:
            raise ModelError(f"friction sign is {kind!r}; expected one of {', '.join(FRICTION_SIGNS)}")
        v = np.broadcast_to(np.asarray(v, float), (self.n_joints,)).copy()
        try:
            self._model.set_friction_sign(getattr(_core.FrictionSign, kind), v)
        except ValueError as exc:
            raise ModelError(str(exc)) from exc

    @property
    def friction_stribeck(self) -> dict | None:
        """{'fs': (n,) N*m static friction, 'vst': (n,) rad/s Stribeck velocity} with NaN for
        joints without a Stribeck term, or None if no joint has one. F gains
        (fs - fc) exp(-(qd / vst)^2) s(qd) (see :meth:`friction`)."""
        if not self._model.has_friction_stribeck:
            return None
        return {"fs": np.asarray(self._model.friction_stribeck_static),
                "vst": np.asarray(self._model.friction_stribeck_velocity)}

    def set_friction_stribeck(self, fs, vst) -> None:
        """Per-joint Stribeck terms: ``fs`` (n,) N*m (NaN: no term for that joint), ``vst`` (n,)
        rad/s, finite and > 0 where fs is given. Not part of the regressor (it is fitted after
        the linear fit, :func:`mbcd.identification.friction.fit_stribeck`). Raises ModelError."""
        fs = np.broadcast_to(np.asarray(fs, float), (self.n_joints,)).copy()
        vst = np.broadcast_to(np.asarray(vst, float), (self.n_joints,)).copy()
        try:
            self._model.set_friction_stribeck(fs, vst)
        except ValueError as exc:
            raise ModelError(str(exc)) from exc

    def clear_friction_stribeck(self) -> None:
        """Back to the linear friction of eq. 1."""
        self._model.clear_friction_stribeck()

    @property
    def load_friction(self) -> np.ndarray | None:
        """(n,) load-dependent Coulomb coefficients mu (dimensionless): F gains mu |tau| s(qd),
        tau the joint torque (N*m), or None when every mu is 0 (see :meth:`friction_at_torque`)."""
        if not self._model.has_load_friction:
            return None
        return np.asarray(self._model.load_friction)

    def set_load_friction(self, mu) -> None:
        """Per-joint ``mu`` (n,), each 0 <= mu < 1 (fitted after the linear fit,
        :func:`mbcd.identification.friction.fit_load_friction`). Raises ModelError."""
        mu = np.asarray(mu, float)
        mu = np.full(self.n_joints, float(mu)) if mu.ndim == 0 else mu.reshape(-1)
        try:
            self._model.set_load_friction(mu)
        except ValueError as exc:
            raise ModelError(str(exc)) from exc

    def clear_load_friction(self) -> None:
        """No load-dependent friction (mu = 0)."""
        self._model.clear_load_friction()

    @property
    def gravity_vector(self) -> np.ndarray:
        """m/s^2 in the base frame."""
        return np.asarray(self._model.gravity)

    @gravity_vector.setter
    def gravity_vector(self, g) -> None:
        self._model.gravity = np.asarray(g, float)

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """M(q) with rotor inertia, kg*m^2: (n, n), or (N, n, n) for q of shape (N, n)."""
        q, batch = _as_rows(q, self.n, "q")
        f = _core.mass_matrix_batch if batch else _core.mass_matrix
        return f(self._model, self._data, q)

    def gravity(self, q) -> np.ndarray:
        """g(q), N*m."""
        q, batch = _as_rows(q, self.n, "q")
        return (_core.gravity_batch if batch else _core.gravity)(self._model, self._data, q)

    def _qqd(self, fn, fb, q, qd):
        q, b1 = _as_rows(q, self.n, "q")
        qd, b2 = _as_rows(qd, self.n, "qd")
        if b1 != b2:
            raise ValueError("q and qd must both be (n,) or both (N, n)")
        return (fb if b1 else fn)(self._model, self._data, q, qd)

    def momentum(self, q, qd) -> np.ndarray:
        """Generalized momentum p = M(q) qd, N*m*s (eq. 22)."""
        return self._qqd(_core.momentum, _core.momentum_batch, q, qd)

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, qd) qd, N*m."""
        return self._qqd(_core.coriolis, _core.coriolis_batch, q, qd)

    def coriolis_transpose_qd(self, q, qd, method: str = "analytic", step: float = 1e-6) -> np.ndarray:
        """C(q, qd)^T qd, N*m (eq. 23). ``method='analytic'`` (O(n) kinetic-energy
        gradient) or ``'finite_difference'`` (eq. 37, central differences of ``step`` rad)."""
        if method == "analytic":
            return self._qqd(_core.coriolis_transpose_qd, _core.coriolis_transpose_qd_batch, q, qd)
        if method == "finite_difference":
            q, b1 = _as_rows(q, self.n, "q")
            qd, b2 = _as_rows(qd, self.n, "qd")
            if b1:
                return np.stack([_core.coriolis_transpose_qd(self._model, self._data, a, b, True, step)
                                 for a, b in zip(q, qd)])
            return _core.coriolis_transpose_qd(self._model, self._data, q, qd, True, step)
        raise ValueError(f"method is '{method}'; expected 'analytic' or 'finite_difference'")

    def friction(self, qd) -> np.ndarray:
        """F(qd) = fv qd + fc s(qd) + fo [+ (fs - fc) exp(-(qd / vst)^2) s(qd) on joints with a
        Stribeck term], N*m for qd rad/s (eq. 1; s: :attr:`friction_sign`). The C++ core's one
        friction model, the same that inverse dynamics and every observer use, without the
        load-dependent term mu |tau| s(qd) (:meth:`friction_at_torque`)."""
        qd, batch = _as_rows(qd, self.n, "qd")
        if batch:
            return _core.friction_batch(self._model, self._data, qd)
        return _core.friction(self._model, qd)

    def friction_at_torque(self, qd, tau) -> np.ndarray:
        """The whole friction F(qd) + mu |tau| s(qd), N*m, at the joint torque ``tau`` (N*m, e.g.
        the measured K i; qd rad/s): what the observers subtract. Equal to :meth:`friction` when
        the model has no load-dependent friction."""
        qd, batch = _as_rows(qd, self.n, "qd")
        tau, _ = _as_rows(tau, self.n, "tau")
        if batch:
            return _core.friction_at_torque_batch(self._model, self._data, qd, tau)
        return _core.friction_at_torque(self._model, qd, tau)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """tau = M qdd + C qd + F(qd) + g, N*m (eq. 1, tau_ext = 0); with load-dependent
        friction the tau that solves tau = x + mu |tau| s(qd) (see :meth:`friction_at_torque`)."""
        q, b = _as_rows(q, self.n, "q")
        qd, _ = _as_rows(qd, self.n, "qd")
        qdd, _ = _as_rows(qdd, self.n, "qdd")
        f = _core.inverse_dynamics_batch if b else _core.inverse_dynamics
        return f(self._model, self._data, q, qd, qdd)

    def rigid_body_torque(self, q, qd, qdd) -> np.ndarray:
        """M qdd + C qd + g with rotor inertia, without any friction, N*m: inverse dynamics tau
        minus the whole friction at that tau (exact with load-dependent friction too)."""
        tau = self.inverse_dynamics(q, qd, qdd)
        return tau - self.friction_at_torque(qd, tau)

    def regressor(self, q, qd, qdd) -> np.ndarray:
        """Y(q, qd, qdd) (n, 14n) with Y pi = inverse_dynamics (eq. 2); for (N, n) inputs the
        stacked observation matrix (N*n, 14n), rows k*n..k*n+n-1 belonging to sample k."""
        q, b = _as_rows(q, self.n, "q")
        qd, _ = _as_rows(qd, self.n, "qd")
        qdd, _ = _as_rows(qdd, self.n, "qdd")
        f = _core.regressor_batch if b else _core.regressor
        return f(self._model, self._data, q, qd, qdd)

    # ---------------------------------------------------------------- kinematics
    @property
    def frame_names(self) -> list[str]:
        """Names of the description's frames (URDF links and joints, fixed links such as
        tool0 included; MJCF bodies and sites), indexed by frame id."""
        return list(self._model.frame_names)

    @property
    def flange_frame(self) -> str:
        """The default frame of :meth:`frame_position`: the last link the description attaches
        to the last joint, in the parser's (depth-first, document) order, e.g. UR10e ``tool0``,
        Panda ``panda_hand_tcp``; the last moving link when nothing is fixed to it."""
        return self._model.frame_names[self._model.flange_frame_id]

    def frame_id(self, frame: str | None = None) -> int:
        """Index of ``frame`` (None: :attr:`flange_frame`). Raises ModelError naming the
        description and listing its frames when there is no such frame."""
        if frame is None:
            return self._model.flange_frame_id
        try:
            return self._model.frame_id(str(frame))
        except ValueError as exc:
            raise ModelError(f"{self.source or self.name}: {exc}") from exc

    def frame_position(self, q, frame: str | None = None) -> np.ndarray:
        """Position of a frame's origin in the base frame (the frame gravity is expressed in), m,
        for q in rad: (3,) for q (n,), (N, 3) for q (N, n). ``frame`` is a name of
        :attr:`frame_names`, default :attr:`flange_frame`. Forward kinematics in the C++ core."""
        q, batch = _as_rows(q, self.n, "q")
        f = _core.frame_position_batch if batch else _core.frame_position
        return f(self._model, self._data, q, self.frame_id(frame))

    def frame_position_jacobian(self, q, frame: str | None = None) -> np.ndarray:
        """Position Jacobian dp/dq of a frame's origin in the base frame, m/rad: (3, n) for
        q (n,), (N, 3, n) for q (N, n); columns of joints beyond the frame are zero. ``frame`` as
        in :meth:`frame_position`."""
        q, batch = _as_rows(q, self.n, "q")
        f = _core.frame_position_jacobian_batch if batch else _core.frame_position_jacobian
        return f(self._model, self._data, q, self.frame_id(frame))

    def joint_placement(self, q, joint: int) -> np.ndarray:
        """World placement of joint ``joint``'s frame (0-based) at q (n,) rad: the frame the
        joint's link parameters (eq. 3) are expressed in; 4 x 4 homogeneous (origin in m)."""
        q, _ = _as_rows(q, self.n, "q")
        return _core.joint_placement(self._model, self._data, q, int(joint))

    @property
    def joint_axes(self) -> np.ndarray:
        """(n, 3) unit axes of the revolute joints, each in its own joint frame (positive q)."""
        return np.array([_core.joint_axis(self._model, j) for j in range(self.n)])

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, n_joints={self.n_joints}, source={self.source!r})"
