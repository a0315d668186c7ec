"""Mapping link parameters (paper eq. 3) between two descriptions of the same arm.

A published parameter set is expressed in the joint frames of the description its authors
used (for the paper: their UR10e URDF); mbcd evaluates it in the joint frames of the
robot's own description. When both describe the same arm, joint i's two frames are fixed to
the same link, so between them there is one rigid transform, measured at q = 0:

    x_target = R_i x_source + p_i,   (R_i, p_i) = (oM_i^target)^-1 oM_i^source

(``oM_i``: world placement of joint i's frame at q = 0). Joint i's link parameters then
move by that transform (:func:`transform_inertial`): mass unchanged, first moment
h' = R h + m p, inertia about the new origin by the parallel-axis rule.

The transform is constant over every motion only if the two joint axes are the same line;
the same direction with an offset line is a (small) kinematic difference the parameters
cannot absorb, reported as ``axis_offsets``. A different axis direction (or a reversed one,
which reverses the sign of q) means the joint does not move the link the same way: that is
refused (ModelError) rather than mapped.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from .parameters import PARAMETERS_PER_JOINT, RIGID_BODY

#: largest |R_i a_source - a_target| accepted as the same joint axis (unit vectors)
AXIS_TOLERANCE = 1e-6


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def transform_inertial(block, rotation, translation) -> np.ndarray:
    """The 10 inertial parameters of eq. 3 ``[Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m]`` of a
    body given in frame S, expressed in frame T where ``x_T = R x_S + p`` (R: ``rotation``
    3x3, p: ``translation`` m). Inertia about T's origin (kg*m^2), h = m*c (kg*m):

        m' = m,   h' = R h + m p,
        I' = R I R^T - [p]x [R h]x - [R h]x [p]x - m [p]x [p]x

    (the parallel-axis rule written with the first moment, so it holds for the
    non-physical standard vectors of a base-parameter fit too; linear in the block).
    Pinocchio's ``Inertia.se3Action`` with SE3(R, p) gives the same."""
    b = np.asarray(block, float)
    R = np.asarray(rotation, float).reshape(3, 3)
    p = np.asarray(translation, float).reshape(3)
    Ixx, Ixy, Ixz, Iyy, Iyz, Izz, hx, hy, hz, m = b[:10]
    I = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    u = R @ np.array([hx, hy, hz])
    P, U = _skew(p), _skew(u)
    J = R @ I @ R.T - P @ U - U @ P - m * P @ P
    J = 0.5 * (J + J.T)
    h = u + m * p
    return np.array([J[0, 0], J[0, 1], J[0, 2], J[1, 1], J[1, 2], J[2, 2], *h, m])


@dataclass(frozen=True)
class FrameMap:
    """Joint i's source frame in its target frame: ``x_target = rotation[i] @ x_source +
    translation[i]`` (rotation (n, 3, 3), translation (n, 3) m), measured at q = 0.
    ``axis_offsets`` (n,) m: distance between the two joint axis lines at q = 0 (0 for the
    same line; a kinematic difference the mapping cannot remove). ``source``/``target``:
    names of the descriptions."""

    rotation: np.ndarray
    translation: np.ndarray
    axis_offsets: np.ndarray
    source: str = ""
    target: str = ""

    @property
    def n_joints(self) -> int:
        return int(self.translation.shape[0])

    @property
    def origin_offsets(self) -> np.ndarray:
        """(n,) |p_i|: distance between the two frames' origins, m."""
        return np.linalg.norm(self.translation, axis=1)

    @property
    def rotation_angles(self) -> np.ndarray:
        """(n,) angle of R_i, rad."""
        R = self.rotation
        c = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
        s = 0.5 * np.linalg.norm(np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0],
                                           R[:, 1, 0] - R[:, 0, 1]], -1), axis=1)
        return np.arctan2(s, c)  # accurate for small angles too (arccos(c) is not)

    def apply(self, pi) -> np.ndarray:
        """The 14n standard vector (eq. 3) ``pi`` given in the source's joint frames,
        expressed in the target's: each link's rigid-body block by :func:`transform_inertial`;
        rotor inertia J and friction (fv, fc, fo) are per joint and stay."""
        v = np.array(pi, float).reshape(-1)
        P = PARAMETERS_PER_JOINT
        if v.size != P * self.n_joints:
            raise ModelError(f"standard vector has {v.size} entries; expected {P * self.n_joints} "
                             f"({P} per joint, eq. 3) for the {self.n_joints} joints of the frame map")
        out = v.copy()
        for i in range(self.n_joints):
            blk = slice(i * P + RIGID_BODY.start, i * P + RIGID_BODY.stop)
            out[blk] = transform_inertial(v[blk], self.rotation[i], self.translation[i])
        return out

    def summary(self) -> dict:
        """JSON-able: per joint the origin offset (m), rotation angle (rad) and axis-line
        offset (m), the largest origin offset and its joint (1-based)."""
        off = self.origin_offsets
        k = int(np.argmax(off)) if off.size else 0
        return {"source": self.source, "target": self.target,
                "origin_offsets": off.tolist(), "rotation_angles": self.rotation_angles.tolist(),
                "axis_offsets": self.axis_offsets.tolist(),
                "translation": self.translation.tolist(), "rotation": self.rotation.tolist(),
                "max_origin_offset": float(off.max()) if off.size else 0.0, "max_origin_offset_joint": k + 1}


def joint_frame_map(source, target, *, axis_tolerance: float = AXIS_TOLERANCE) -> FrameMap:
    """The fixed transform from each joint frame of ``source`` (a :class:`mbcd.model.Robot`:
    the description a parameter set is expressed in) to the same joint's frame of ``target``
    (the robot the parameters are wanted for), at q = 0 (module docstring).

    ModelError, saying why, when the robots have different joint counts or a joint's axis
    points another way at q = 0 (``|R_i a_source - a_target| > axis_tolerance``; a reversed
    axis is refused too, since it reverses q)."""
    if source.n != target.n:
        raise ModelError(f"cannot map the joint frames of '{source.name}' ({source.n} joints) to "
                         f"'{target.name}' ({target.n} joints); expected the same arm")
    n = target.n
    q0 = np.zeros(n)
    a_s, a_t = source.joint_axes, target.joint_axes
    R = np.zeros((n, 3, 3))
    p = np.zeros((n, 3))
    line = np.zeros(n)
    for i in range(n):
        Ts, Tt = source.joint_placement(q0, i), target.joint_placement(q0, i)
        Rt, ot = Tt[:3, :3], Tt[:3, 3]
        R[i] = Rt.T @ Ts[:3, :3]
        p[i] = Rt.T @ (Ts[:3, 3] - ot)
        ws, wt = Ts[:3, :3] @ a_s[i], Rt @ a_t[i]  # axes in the world at q = 0
        if np.linalg.norm(R[i] @ a_s[i] - a_t[i]) > axis_tolerance:
            name = target.joint_names[i]
            raise ModelError(
                f"cannot map joint {i + 1} ('{name}') of '{source.name}' to '{target.name}': at q = 0 its axis "
                f"points along {np.round(ws, 6).tolist()} in the source's world and {np.round(wt, 6).tolist()} "
                f"in the target's; expected the same axis direction (a different axis moves the link another way, "
                f"a reversed one reverses q)")
        d = Ts[:3, 3] - ot  # distance between the axis lines (same direction wt)
        line[i] = np.linalg.norm(d - (d @ wt) * wt)
    return FrameMap(rotation=R, translation=p, axis_offsets=line, source=source.source or source.name,
                    target=target.source or target.name)
