"""The standard parameter vector of paper eq. 3 and named access to it.

Per joint j the 14 parameters are::

    [Ixx Ixy Ixz Iyy Iyz Izz  hx hy hz  m  J  fv fc fo]

- ``I**`` (kg*m^2): inertia tensor of link j about the origin of its joint frame
  (the URDF link frame, Pinocchio's joint frame), not about the centre of mass;
- ``h = m*c`` (kg*m): first moment of mass, c the centre of mass in that frame;
- ``m`` (kg): link mass;
- ``J`` (kg*m^2): reflected rotor inertia, added to M(q)[j, j];
- ``fv`` (N*m*s/rad), ``fc`` (N*m), ``fo`` (N*m): viscous, Coulomb and offset friction,
  ``F(qd) = fv*qd + fc*sgn(qd) + fo``.
"""
from __future__ import annotations

import numpy as np

PARAMETER_NAMES: tuple[str, ...] = (
    "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz", "hx", "hy", "hz", "m", "J", "fv", "fc", "fo",
)
PARAMETERS_PER_JOINT = len(PARAMETER_NAMES)
INDEX = {name: k for k, name in enumerate(PARAMETER_NAMES)}
RIGID_BODY = slice(0, 10)  # the 10 inertial parameters inside a joint's block


def parameter_labels(n_joints: int) -> list[str]:
    """Labels ``'Ixx_1', ..., 'fo_n'`` (1-based joint numbers) for a 14n vector."""
    return [f"{name}_{j + 1}" for j in range(n_joints) for name in PARAMETER_NAMES]


class StandardParameters:
    """A 14n standard parameter vector (eq. 3) with named, per-joint views.

    The views share memory with :attr:`vector`, so ``p.mass[2] = 4.0`` edits it.
    """

    def __init__(self, vector):
        v = np.array(vector, dtype=float).reshape(-1)
        if v.size % PARAMETERS_PER_JOINT:
            raise ValueError(
                f"standard parameter vector has {v.size} entries; expected a multiple of "
                f"{PARAMETERS_PER_JOINT} (eq. 3: {' '.join(PARAMETER_NAMES)})"
            )
        self.vector = v

    @property
    def n_joints(self) -> int:
        return self.vector.size // PARAMETERS_PER_JOINT

    @property
    def blocks(self) -> np.ndarray:
        """(n, 14) view: one row per joint."""
        return self.vector.reshape(self.n_joints, PARAMETERS_PER_JOINT)

    def __getitem__(self, name: str) -> np.ndarray:
        """Per-joint column by name, e.g. ``p['fc']`` -> (n,) view."""
        return self.blocks[:, INDEX[name]]

    mass = property(lambda self: self["m"], doc="(n,) link masses, kg")
    rotor_inertia = property(lambda self: self["J"], doc="(n,) reflected rotor inertias, kg*m^2")
    viscous = property(lambda self: self["fv"], doc="(n,) viscous friction, N*m*s/rad")
    coulomb = property(lambda self: self["fc"], doc="(n,) Coulomb friction, N*m")
    offset = property(lambda self: self["fo"], doc="(n,) friction offsets, N*m")

    @property
    def first_moment(self) -> np.ndarray:
        """(n, 3) view of h = m*c, kg*m."""
        return self.blocks[:, 6:9]

    @property
    def center_of_mass(self) -> np.ndarray:
        """(n, 3) centres of mass c = h/m in the joint frames, m (nan for massless links)."""
        m = self.mass[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(m != 0, self.first_moment / m, np.nan)

    @property
    def inertia_about_origin(self) -> np.ndarray:
        """(n, 3, 3) inertia tensors about the joint frame origins, kg*m^2 (a copy)."""
        b = self.blocks
        xx, xy, xz, yy, yz, zz = (b[:, k] for k in range(6))
        return np.stack(
            [np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2
        )

    def copy(self) -> "StandardParameters":
        return StandardParameters(self.vector.copy())

    def __repr__(self) -> str:
        return f"StandardParameters(n_joints={self.n_joints})"


def rigid_body_block(mass: float, com, inertia_com) -> np.ndarray:
    """The 10 inertial parameters of eq. 3 from a mass (kg), centre of mass (m) and
    inertia about the centre of mass (3x3, kg*m^2), by the parallel-axis theorem."""
    c = np.asarray(com, dtype=float).reshape(3)
    Ic = np.asarray(inertia_com, dtype=float).reshape(3, 3)
    Io = Ic + mass * (c @ c * np.eye(3) - np.outer(c, c))
    h = mass * c
    return np.array([Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2], *h, mass])


def pseudo_inertia(block) -> np.ndarray:
    """4x4 pseudo-inertia matrix of one link from its first 10 parameters (Wensing et al.
    2017); physically consistent (full consistency, eq. 8) iff it is positive semidefinite."""
    b = np.asarray(block, dtype=float)
    Ixx, Ixy, Ixz, Iyy, Iyz, Izz, hx, hy, hz, m = b[:10]
    I = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    S = 0.5 * np.trace(I) * np.eye(3) - I
    h = np.array([hx, hy, hz])
    P = np.zeros((4, 4))
    P[:3, :3] = S
    P[:3, 3] = h
    P[3, :3] = h
    P[3, 3] = m
    return P


def pseudo_inertia_basis() -> np.ndarray:
    """(10, 4, 4) basis of the linear map block -> :func:`pseudo_inertia`: P = sum_k b_k B_k,
    so the pseudo-inertia of an optimisation variable (e.g. cvxpy) is a linear expression."""
    return np.stack([pseudo_inertia(e) for e in np.eye(10)])


def to_pinocchio_inertia(block):
    """pinocchio.Inertia of one link from its first 10 parameters (eq. 3 order)."""
    import pinocchio as pin

    b = np.asarray(block, dtype=float)
    Ixx, Ixy, Ixz, Iyy, Iyz, Izz, hx, hy, hz, m = b[:10]
    return pin.Inertia.FromDynamicParameters(np.array([m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]))


def from_pinocchio_inertia(inertia) -> np.ndarray:
    """The 10 inertial parameters of eq. 3 (about the frame origin) from a pinocchio.Inertia."""
    d = np.asarray(inertia.toDynamicParameters(), dtype=float)  # [m, h, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
    return np.array([d[4], d[5], d[7], d[6], d[8], d[9], d[1], d[2], d[3], d[0]])
