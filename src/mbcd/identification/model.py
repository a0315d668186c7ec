"""IdentifiedModel: the result of identification (paper section 2.1), saved as JSON.

It holds the base parameters (eq. 5) and a standard vector (eq. 3, consistent when the
SDP was used) with its friction, the drive gains K (N*m/A, eqs. 9-10), the sign function of
the Coulomb term (exact, smooth or dead-band, with its velocity), the optional nonlinear
(Stribeck) friction, the robot it belongs to and metadata. Floats are written
with ``repr`` precision (Python's json), so ``from_json(to_json())`` is exact.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _json
from ..errors import InputError
from ..model.parameters import StandardParameters
from .base_parameters import BaseParameters

KIND = "mbcd.identified_model"
VERSION = 1


@dataclass
class IdentifiedModel:
    """Identified dynamics of one robot.

    - ``robot_name``, ``robot_source``: the description (bundled name or URDF/MJCF path);
    - ``standard`` (14n,): eq. 3 vector used by :meth:`robot` (observers use that Robot);
    - ``base`` (r,): base parameters; ``base_set``: the :class:`BaseParameters` they refer to;
    - ``drive_gains`` (n,) N*m/A or None;
    - ``friction_sign`` ('exact', 'smooth', 'dead_band'; default 'smooth' when
      ``friction_sign_velocity`` > 0, else 'exact') and ``friction_sign_velocity`` rad/s
      (v_s of tanh(qd / v_s) or the dead-band v_db);
    - ``std``, ``relative_std`` (r,) of the base parameters (or None);
    - ``method`` ('ols', 'wls', 'sdp'), ``meta`` (free-form JSON: data, settings...);
    - ``nonlinear_friction``: optional per-joint Stribeck model
      (:class:`mbcd.identification.friction.StribeckFriction`) fitted after the linear fit;
      :meth:`robot` applies it on the joints it fits (so inverse dynamics and every observer use
      it) and :meth:`friction_torque` evaluates that Robot's friction;
    - ``load_friction``: optional (n,) load-dependent Coulomb coefficients mu (dimensionless;
      friction gains mu |tau| s(qd), tau the joint torque; :func:`mbcd.identification.friction.
      fit_load_friction`), applied by :meth:`robot` and part of :meth:`arm_parameters_hash`;
    - ``payload``: optional :class:`mbcd.identification.payload.PayloadParameters` (issue 14)
      on the last link: :meth:`robot` adds its block to the last link's parameters
      (:attr:`loaded_standard`), while ``standard`` and :meth:`arm_parameters_hash` stay the
      arm's (thresholds fitted with the arm model still match); without it, nothing changes."""

    robot_name: str
    robot_source: str | None
    standard: np.ndarray
    base: np.ndarray
    base_set: BaseParameters
    drive_gains: np.ndarray | None = None
    friction_sign_velocity: float = 0.0
    std: np.ndarray | None = None
    relative_std: np.ndarray | None = None
    method: str = ""
    meta: dict = field(default_factory=dict)
    nonlinear_friction: object = None
    friction_sign: str | None = None
    payload: object = None
    load_friction: np.ndarray | None = None

    def __post_init__(self):
        self.standard = np.asarray(self.standard, float).reshape(-1)
        if self.load_friction is not None:
            mu = np.asarray(self.load_friction, float).reshape(-1)
            if mu.size != self.standard.size // 14 or not np.all(np.isfinite(mu)) or np.any(mu < 0) or np.any(mu >= 1):
                raise InputError(f"load_friction is {mu.tolist()}; expected {self.standard.size // 14} "
                                 "coefficients, each 0 <= mu < 1")
            self.load_friction = mu
        self.base = np.asarray(self.base, float).reshape(-1)
        for k in ("drive_gains", "std", "relative_std"):
            v = getattr(self, k)
            if v is not None:
                setattr(self, k, np.asarray(v, float).reshape(-1))
        self.friction_sign_velocity = float(self.friction_sign_velocity)
        if self.friction_sign is None:
            self.friction_sign = "smooth" if self.friction_sign_velocity > 0 else "exact"
        from ..model.robot import FRICTION_SIGNS

        if self.friction_sign not in FRICTION_SIGNS:
            raise InputError(f"friction_sign is {self.friction_sign!r}; expected one of {', '.join(FRICTION_SIGNS)}")

    @classmethod
    def from_standard(cls, robot, standard, *, method: str, base_set: BaseParameters | None = None,
                      **fields) -> "IdentifiedModel":
        """A model holding a given eq. 3 vector ``standard`` (14n,) of ``robot`` (a Robot): a
        published set, the virtual robot's truth. Its base parameters are computed on
        ``base_set`` (default :func:`compute_base_parameters` of the robot); ``fields``: the
        other dataclass fields (drive_gains, friction_sign, friction_sign_velocity, meta...)."""
        from .base_parameters import compute_base_parameters

        b = compute_base_parameters(robot) if base_set is None else base_set
        pi = np.asarray(standard, float).reshape(-1)
        return cls(robot.name, robot.source, pi, b.to_base(pi), b, method=method, **fields)

    @property
    def parameters(self) -> StandardParameters:
        return StandardParameters(self.standard.copy())

    @property
    def n_joints(self) -> int:
        return self.parameters.n_joints

    @property
    def friction(self) -> dict:
        """{'fv', 'fc', 'fo'}: (n,) viscous (N*m*s/rad), Coulomb and offset (N*m) friction."""
        p = self.parameters
        return {"fv": p.viscous.copy(), "fc": p.coulomb.copy(), "fo": p.offset.copy()}

    def friction_torque(self, qd, robot=None) -> np.ndarray:
        """F(qd) (N*m) for qd (n,) or (N, n) rad/s of :meth:`robot` (evaluated by the core):
        the nonlinear model on the joints it fits, else eq. 1's fv qd + fc s(qd) + fo with
        this model's sign."""
        return self.robot(robot).friction(qd)

    def robot(self, robot=None):
        """A :class:`mbcd.model.Robot` with the identified standard parameters, the friction
        sign and, when present, the nonlinear friction (:meth:`StribeckFriction.apply`: its
        fv, fc, fo, vs, fs, vst replace the linear ones on the joints it fits). ``robot``: the
        description to use (default: load ``robot_source`` or the bundled ``robot_name``)."""
        if robot is None:
            from ..robots import BUNDLED, load_robot

            spec = self.robot_name if self.robot_name in BUNDLED else (self.robot_source or self.robot_name)
            robot = load_robot(spec)
        r = robot.with_parameters(self.loaded_standard)
        r.clear_friction_stribeck()
        r.set_friction_sign(self.friction_sign, self.friction_sign_velocity)
        if self.nonlinear_friction is not None:
            self.nonlinear_friction.apply(r)
        if self.load_friction is not None:
            r.set_load_friction(self.load_friction)
        else:
            r.clear_load_friction()
        return r

    # ------------------------------------------------------------------ payload
    @property
    def loaded_standard(self) -> np.ndarray:
        """(14n,) the standard vector :meth:`robot` uses: ``standard`` with the payload's block
        added to the last link (a copy of ``standard`` without a payload)."""
        return self.standard.copy() if self.payload is None else self.payload.apply(self.standard)

    def with_payload(self, payload) -> "IdentifiedModel":
        """A copy with ``payload`` (a PayloadParameters, or None to remove it)."""
        import dataclasses

        return dataclasses.replace(self, payload=payload, meta=dict(self.meta))

    def arm_parameters_hash(self) -> str:
        """:func:`mbcd.detection.parameters_hash` of the arm's ``standard`` vector, without the
        payload: the identity thresholds fitted with the unloaded model carry. The load-dependent
        friction mu and the nonlinear (Stribeck) friction, when present, are part of it (they
        change the estimates in motion)."""
        from ..detection.thresholds import parameters_hash

        return parameters_hash(self._with_mu(self.standard))

    def _with_mu(self, v) -> np.ndarray:
        """``v`` with mu and the fitted joints' Stribeck rows appended (nothing for a model
        without them, so older models keep their hash)."""
        if self.load_friction is not None:
            v = np.r_[v, self.load_friction]
        nf = self.nonlinear_friction
        if nf is not None:
            from .friction import FIELDS

            fit = nf.fitted
            v = np.r_[v, np.concatenate([np.where(fit, getattr(nf, k), 0.0) for k in FIELDS])]
        return v

    def loaded_parameters_hash(self) -> str:
        """The same hash of :attr:`loaded_standard` (equal to the arm's without a payload)."""
        from ..detection.thresholds import parameters_hash

        return parameters_hash(self._with_mu(self.loaded_standard))

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        def arr(v):
            return None if v is None else [float(x) for x in v]

        def fin(v):  # inf relative std (a zero parameter) is not JSON
            return None if v is None else [float(x) if np.isfinite(x) else None for x in v]

        return {"kind": KIND, "version": VERSION, "robot_name": self.robot_name,
                "robot_source": self.robot_source, "method": self.method,
                "friction_sign": self.friction_sign, "friction_sign_velocity": self.friction_sign_velocity,
                "drive_gains": arr(self.drive_gains), "standard": arr(self.standard),
                "base": arr(self.base), "std": arr(self.std), "relative_std": fin(self.relative_std),
                "base_set": self.base_set.to_dict(), "meta": self.meta,
                "nonlinear_friction": None if self.nonlinear_friction is None
                else self.nonlinear_friction.to_dict(),
                **({} if self.load_friction is None else {"load_friction": arr(self.load_friction)}),
                **({} if self.payload is None else {"payload": self.payload.to_dict()})}

    @classmethod
    def from_dict(cls, d: dict, file=None) -> "IdentifiedModel":
        _json.check_kind(d, KIND, "an identified model", file)
        rs = d.get("relative_std")
        nf = d.get("nonlinear_friction")
        if nf is not None:
            from .friction import StribeckFriction

            nf = StribeckFriction.from_dict(nf)
        pl = d.get("payload")
        if pl is not None:
            from .payload import PayloadParameters

            pl = PayloadParameters.from_dict(pl)
        return cls(robot_name=d["robot_name"], robot_source=d.get("robot_source"),
                   standard=d["standard"], base=d["base"], base_set=BaseParameters.from_dict(d["base_set"]),
                   drive_gains=d.get("drive_gains"), friction_sign_velocity=d.get("friction_sign_velocity", 0.0),
                   std=d.get("std"),
                   relative_std=None if rs is None else [np.inf if x is None else x for x in rs],
                   method=d.get("method", ""), meta=d.get("meta", {}), nonlinear_friction=nf,
                   friction_sign=d.get("friction_sign"), payload=pl, load_friction=d.get("load_friction"))

    def to_json(self, path=None, overwrite: bool = False) -> str:
        """JSON text; also written atomically to ``path`` when given (:func:`mbcd._json.save`)."""
        return _json.save(self.to_dict(), path, overwrite)

    @classmethod
    def from_json(cls, text_or_path) -> "IdentifiedModel":
        """From JSON text or a file (:func:`mbcd._json.load`; InputError naming the file)."""
        d, file = _json.load(text_or_path, what="an identified model", missing="model file not found")
        return cls.from_dict(d, file=file)
