"""Generate the bundled UR10e description ``src/mbcd/robots/ur10e.urdf``.

Sources
-------
All figures are Universal Robots' published UR10e data:

* Kinematics: UR's standard Denavit-Hartenberg table for the UR10e ("DH parameters
  for calculations of kinematics and dynamics", UR support article; the same numbers
  are in ``ur_description``'s ``config/ur10e/default_kinematics.yaml`` before
  calibration): d1 = 0.1807, a2 = -0.6127, a3 = -0.57155, d4 = 0.17415,
  d5 = 0.11985, d6 = 0.11655 m, alpha = [pi/2, 0, 0, pi/2, -pi/2, 0], all other
  a_i and d_i zero. Standard DH: A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
* Dynamics: link masses, centres of mass and inertia tensors about the centre of mass,
  all expressed in the DH frames (UR's published dynamics figures, also
  ``ur_description`` ``config/ur10e/physical_parameters.yaml``).
* Limits: joint ranges +-2 pi, velocity 2.094 rad/s (joints 1-2) and 3.142 rad/s
  (joints 3-6), effort 330, 330, 150, 56, 56, 56 N*m (UR10e data sheet /
  ``ur_description`` ``joint_limits.yaml``). UR publishes no per-joint acceleration
  limits, so none are written.

Frame convention
----------------
The joint (link) frames are those of the old ``ur_description`` (``ur_e_description``)
UR10e file that the seed paper's authors used (``../shared/datasets/ur10e/ur10e.urdf``),
so that the paper's identified parameters, which are expressed in those joint frames,
can be used with this model directly. Only the lengths differ: that file rounds them
(0.181, 0.613, 0.571, 0.135, 0.12, 0.117), here the exact DH lengths are used. The
lateral offsets 0.176 (shoulder) and 0.137 (elbow) of that file lie along joint axes,
so they move the joint frame origins along the axes but do not change the kinematics.
``base_link`` is the root; the fixed frame ``base`` (``base_link`` turned by pi about z)
is UR's controller base frame, i.e. DH frame 0; ``tool0`` coincides with DH frame 6
(the flange frame of the controller); ``ee_link`` is the old ROS end-effector frame.

Frame conversion of the dynamics
--------------------------------
DH frame i and URDF link frame i (the child frame of joint i) are rigidly attached to
the same body, link i. The constant transform X_i = (T_urdf_i(q))^-1 T_dh_i(q) between
them is computed numerically by forward kinematics of both chains at q = 0 and checked
to be the same at random configurations. With X_i = (R_i, p_i), the centre of mass
and the inertia about the centre of mass in the link frame are

    c_urdf = R_i c_dh + p_i,        I_urdf = R_i I_dh R_i^T,

written as ``<inertial>`` with ``origin xyz = c_urdf``, ``rpy = 0 0 0``. For this chain
every R_i is a signed permutation matrix, so the inertia entries are carried over
exactly; numbers are rounded to 12 decimals to remove floating-point noise.

Collision geometry is a modest set of primitive cylinders (no meshes, no visuals) for
contact with obstacles in the MuJoCo simulation; it is an approximation of the arm's
outer shape, not a CAD model.

Usage::

    python tools/make_ur10e_urdf.py            # (re)write src/mbcd/robots/ur10e.urdf
    python tools/make_ur10e_urdf.py --check    # exit 1 if the bundled file is stale
    python tools/make_ur10e_urdf.py --output PATH

The output is deterministic (no time stamps), only numpy is needed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = REPO_ROOT / "src" / "mbcd" / "robots" / "ur10e.urdf"

PI = math.pi

# ---------------------------------------------------------------------------------------
# UR10e published figures (SI units)
# ---------------------------------------------------------------------------------------
DH_D = [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655]  # m
DH_A = [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0]  # m
DH_ALPHA = [PI / 2, 0.0, 0.0, PI / 2, -PI / 2, 0.0]  # rad

MASSES = [7.369, 13.051, 3.989, 2.1, 1.98, 0.615]  # kg

COM_DH = [  # m, centre of mass of link i in DH frame i
    [0.021, -0.027, 0.0],
    [0.38, 0.0, 0.158],
    [0.24, 0.0, 0.068],
    [0.0, 0.007, 0.018],
    [0.0, 0.007, 0.018],
    [0.0, 0.0, -0.026],
]

_I_WRIST = [[0.00296, -0.00001, 0.0], [-0.00001, 0.00222, -0.00024], [0.0, -0.00024, 0.00258]]
INERTIA_DH = [  # kg m^2, about the centre of mass, axes of DH frame i
    [[0.03408, 0.00002, -0.00425], [0.00002, 0.03529, 0.00008], [-0.00425, 0.00008, 0.02156]],
    [[0.02814, 0.00005, -0.01561], [0.00005, 0.77068, 0.00002], [-0.01561, 0.00002, 0.76943]],
    [[0.01014, 0.00008, 0.00916], [0.00008, 0.30928, 0.0], [0.00916, 0.0, 0.30646]],
    _I_WRIST,
    _I_WRIST,
    [[0.0004, 0.0, 0.0], [0.0, 0.00041, 0.0], [0.0, 0.0, 0.00034]],
]

Q_LIMIT = 2 * PI  # rad, all six joints: [-2 pi, 2 pi]
VELOCITY_LIMITS = [2.094, 2.094, 3.142, 3.142, 3.142, 3.142]  # rad/s
EFFORT_LIMITS = [330.0, 330.0, 150.0, 56.0, 56.0, 56.0]  # N*m

# Base link inertial as in the authors' file (the base does not move).
BASE_MASS = 4.0
BASE_INERTIA_DIAG = [0.0061063308908, 0.0061063308908, 0.01125]

# Lateral offsets of the old ur_description UR10(e) file, along the joint 2 / joint 3 axes.
SHOULDER_OFFSET = 0.176
ELBOW_OFFSET = 0.137

JOINT_NAMES = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
LINK_NAMES = [
    "base_link",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
]


def _round(x: float) -> float:
    """Round a length to 12 decimals and turn -0.0 into 0.0."""
    return round(float(x), 12) + 0.0


# URDF joint origins (xyz, rpy) and axes in the parent link frame, old ur_description style.
JOINT_ORIGINS = [
    ((0.0, 0.0, DH_D[0]), (0.0, 0.0, 0.0)),
    ((0.0, SHOULDER_OFFSET, 0.0), (0.0, PI / 2, 0.0)),
    ((0.0, -ELBOW_OFFSET, -DH_A[1]), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, -DH_A[2]), (0.0, PI / 2, 0.0)),
    ((0.0, _round(DH_D[3] - SHOULDER_OFFSET + ELBOW_OFFSET), 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, DH_D[4]), (0.0, 0.0, 0.0)),
]
JOINT_AXES = [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 1, 0)]

# Fixed frames: (joint name, parent, child, xyz, rpy)
BASE_FRAME = ("base_link-base_fixed_joint", "base_link", "base", (0.0, 0.0, 0.0), (0.0, 0.0, -PI))
EE_FRAME = ("ee_fixed_joint", "wrist_3_link", "ee_link", (0.0, DH_D[5], 0.0), (0.0, 0.0, PI / 2))
TOOL0_FRAME = (
    "wrist_3_link-tool0_fixed_joint",
    "wrist_3_link",
    "tool0",
    (0.0, DH_D[5], 0.0),
    (-PI / 2, 0.0, 0.0),
)

# Collision cylinders in the URDF link frames: (radius, length, xyz of centre, axis).
# Axis "z": along the link's z axis, "y": along its y axis. Positions follow the centre of
# mass computed below (the tubes pass through it laterally) and the joint axes.
COLLISION = {
    "shoulder_link": (0.075, 0.17, (0.0, 0.015, 0.0), "y"),
    "upper_arm_link": (0.065, 0.6127, (0.0, -0.018, 0.30635), "z"),
    "forearm_link": (0.05, 0.57155, (0.0, 0.029, 0.285775), "z"),
    "wrist_1_link": (0.045, 0.12, (0.0, 0.12, 0.0), "y"),
    "wrist_2_link": (0.045, 0.12, (0.0, 0.0, 0.09), "z"),
    "wrist_3_link": (0.045, 0.047, (0.0, 0.093, 0.0), "y"),
}


# ---------------------------------------------------------------------------------------
# Kinematics of both chains (numpy only)
# ---------------------------------------------------------------------------------------
def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def axis_angle(axis, t: float) -> np.ndarray:
    return {(1, 0, 0): rot_x, (0, 1, 0): rot_y, (0, 0, 1): rot_z}[tuple(axis)](t)


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_frames(q) -> list[np.ndarray]:
    """Poses of DH frames 1..6 in base_link (DH frame 0 = ``base`` = Rz(-pi) in base_link)."""
    T = homogeneous(rpy_to_matrix(BASE_FRAME[4]), BASE_FRAME[3])
    out = []
    for i in range(6):
        T = T @ dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
        out.append(T.copy())
    return out


def urdf_frames(q) -> list[np.ndarray]:
    """Poses of the URDF joint (link) frames 1..6 in base_link."""
    T = np.eye(4)
    out = []
    for i in range(6):
        xyz, rpy = JOINT_ORIGINS[i]
        T = T @ homogeneous(rpy_to_matrix(rpy), xyz) @ homogeneous(axis_angle(JOINT_AXES[i], q[i]), 0)
        out.append(T.copy())
    return out


def dh_to_link_transforms(n_checks: int = 20, tol: float = 1e-12) -> list[np.ndarray]:
    """Constant X_i = T_urdf_i^-1 T_dh_i (pose of DH frame i in URDF link frame i).

    Computed at q = 0 and checked at ``n_checks`` seeded random configurations. The rotation
    is snapped to the exact signed permutation it is (checked to ``tol``).
    """
    zero = np.zeros(6)
    X = [np.linalg.inv(U) @ D for U, D in zip(urdf_frames(zero), dh_frames(zero))]
    rng = np.random.default_rng(20240601)
    for _ in range(n_checks):
        q = rng.uniform(-Q_LIMIT, Q_LIMIT, 6)
        for i, (U, D) in enumerate(zip(urdf_frames(q), dh_frames(q))):
            dev = np.abs(np.linalg.inv(U) @ D - X[i]).max()
            if dev > tol:
                raise RuntimeError(f"DH frame {i + 1} is not fixed in URDF link {i + 1}: {dev:g}")
    out = []
    for i, Xi in enumerate(X):
        R = np.round(Xi[:3, :3])
        if np.abs(Xi[:3, :3] - R).max() > tol or not np.allclose(R @ R.T, np.eye(3)):
            raise RuntimeError(f"rotation DH {i + 1} -> link {i + 1} is not a signed permutation")
        out.append(homogeneous(R + 0.0, [_round(v) for v in Xi[:3, 3]]))
    return out


def link_inertials(X: list[np.ndarray]):
    """Centre of mass (m) and inertia about it (kg m^2) of links 1..6 in the URDF link frames."""
    out = []
    for i in range(6):
        R, p = X[i][:3, :3], X[i][:3, 3]
        c = R @ np.asarray(COM_DH[i]) + p
        inertia = R @ np.asarray(INERTIA_DH[i]) @ R.T
        out.append(([_round(v) for v in c], [[_round(v) for v in row] for row in inertia]))
    return out


# ---------------------------------------------------------------------------------------
# URDF writer
# ---------------------------------------------------------------------------------------
def _angle(x: float) -> str:
    return repr(float(x) + 0.0)


def _len(x: float) -> str:
    return repr(_round(x))


def _vec(v, f=_len) -> str:
    return " ".join(f(x) for x in v)


def _matrix_str(M) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{int(x):d}" for x in row) + "]" for row in M) + "]"


def _inertial(mass, com, inertia, indent="    ") -> list[str]:
    I = inertia
    return [
        f"{indent}<inertial>",
        f'{indent}  <origin xyz="{_vec(com)}" rpy="0 0 0"/>',
        f'{indent}  <mass value="{mass!r}"/>',
        f'{indent}  <inertia ixx="{I[0][0]!r}" ixy="{I[0][1]!r}" ixz="{I[0][2]!r}"'
        f' iyy="{I[1][1]!r}" iyz="{I[1][2]!r}" izz="{I[2][2]!r}"/>',
        f"{indent}</inertial>",
    ]


def _collision(link: str) -> list[str]:
    radius, length, xyz, axis = COLLISION[link]
    rpy = (PI / 2, 0.0, 0.0) if axis == "y" else (0.0, 0.0, 0.0)
    return [
        "    <collision>",
        f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy, _angle)}"/>',
        f'      <geometry><cylinder radius="{radius!r}" length="{length!r}"/></geometry>',
        "    </collision>",
    ]


def _fixed_joint(name, parent, child, xyz, rpy) -> list[str]:
    return [
        f'  <joint name="{name}" type="fixed">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy, _angle)}"/>',
        "  </joint>",
    ]


def build_urdf() -> str:
    X = dh_to_link_transforms()
    inertials = link_inertials(X)
    lines = [
        '<?xml version="1.0"?>',
        "<!-- UR10e description for mbcd. GENERATED by tools/make_ur10e_urdf.py: do not edit,",
        "     change the script and re-run it.",
        "     Kinematics: UR's published DH table for the UR10e (exact lengths). Dynamics: UR's",
        "     published masses, centres of mass and inertias (about the CoM), converted from the",
        "     DH frames into these link frames. Joint frames as in the old ur_description file",
        "     the seed paper's authors used. Frame 'base' is UR's controller base (DH frame 0);",
        "     'tool0' is DH frame 6 (flange). Units: m, kg, kg m^2, rad, rad/s, N m.",
        "     No meshes; collision cylinders are coarse primitives for simulated contact. -->",
        '<robot name="ur10e">',
        '  <link name="base_link">',
        *_inertial(
            BASE_MASS,
            [0.0, 0.0, 0.0],
            [[BASE_INERTIA_DIAG[0], 0.0, 0.0], [0.0, BASE_INERTIA_DIAG[1], 0.0], [0.0, 0.0, BASE_INERTIA_DIAG[2]]],
        ),
        "  </link>",
    ]
    for i in range(6):
        xyz, rpy = JOINT_ORIGINS[i]
        parent, child = LINK_NAMES[i], LINK_NAMES[i + 1]
        R, p = X[i][:3, :3], X[i][:3, 3]
        com, inertia = inertials[i]
        lines += [
            f'  <joint name="{JOINT_NAMES[i]}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy, _angle)}"/>',
            f'    <axis xyz="{" ".join(str(k) for k in JOINT_AXES[i])}"/>',
            f'    <limit lower="{_angle(-Q_LIMIT)}" upper="{_angle(Q_LIMIT)}"'
            f' velocity="{VELOCITY_LIMITS[i]!r}" effort="{EFFORT_LIMITS[i]!r}"/>',
            "  </joint>",
            f'  <link name="{child}">',
            f"    <!-- DH frame {i + 1} in this frame: R = {_matrix_str(R)}, p = [{_vec(p)}].",
            f"         Published CoM in DH frame {i + 1}: [{_vec(COM_DH[i])}] -->",
            *_inertial(MASSES[i], com, inertia),
            *_collision(child),
            "  </link>",
        ]
    for frame in (BASE_FRAME, EE_FRAME, TOOL0_FRAME):
        lines += [f'  <link name="{frame[2]}"/>', *_fixed_joint(*frame)]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="URDF file to write")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 if it differs")
    args = parser.parse_args(argv)

    text = build_urdf()
    old = args.output.read_text(encoding="utf-8") if args.output.exists() else None
    if args.check:
        if old == text:
            print(f"{args.output} is up to date")
            return 0
        print(f"{args.output} is stale or missing: run python tools/make_ur10e_urdf.py",
              file=sys.stderr)
        return 1

    _atomic_write(args.output, text)
    state = "created" if old is None else ("unchanged" if old == text else "replaced")
    print(f"wrote {args.output} ({state}, {len(text)} bytes)")
    print(f"  total moving mass {sum(MASSES):.3f} kg; DH frame i in URDF link frame i:")
    X = dh_to_link_transforms()
    for i, (com, _) in enumerate(link_inertials(X)):
        print(
            f"  {LINK_NAMES[i + 1]:15s} R = {_matrix_str(X[i][:3, :3])}  p = [{_vec(X[i][:3, 3])}]"
            f"  CoM = [{_vec(com)}]"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
