"""Bundled robot descriptions and the ``--robot NAME|PATH`` resolver."""
from __future__ import annotations

from pathlib import Path

from ..errors import ModelError
from ..model import Robot

_HERE = Path(__file__).resolve().parent
UR10E_URDF = _HERE / "ur10e.urdf"

BUNDLED = ("ur10e", "panda")


def ur10e() -> Robot:
    """The UR10e written from Universal Robots' published DH and dynamics figures
    (see tools/make_ur10e_urdf.py); joint frames as the paper's URDF."""
    return Robot.from_urdf(UR10E_URDF, name="ur10e")


def _example_robot_data_dir() -> Path:
    import sysconfig

    # cmeel wheels (pin, example-robot-data) install their data under site-packages/cmeel.prefix.
    d = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
    if not d.is_dir():
        raise ModelError(
            "the Franka Panda description comes from the 'example-robot-data' package, which is not "
            f"installed (looked in {d}). Install it with: pip install example-robot-data"
        )
    return d


def panda() -> Robot:
    """Franka Emika Panda (7 DOF) from example-robot-data, fingers locked."""
    path = _example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    return Robot.from_urdf(path, fixed_joints=("panda_finger_joint1", "panda_finger_joint2"), name="panda")


def load_robot(spec: str | Path) -> Robot:
    """``--robot`` convention: a bundled name (ur10e, panda) or a URDF/MJCF path."""
    s = str(spec)
    if s.lower() in BUNDLED:
        return {"ur10e": ur10e, "panda": panda}[s.lower()]()
    p = Path(s)
    if not p.exists():
        raise ModelError(f"robot '{s}' is neither a bundled robot ({', '.join(BUNDLED)}) nor an existing file")
    head = p.read_text(errors="replace")[:4096]
    if "<mujoco" in head:
        return Robot.from_mjcf(p)
    if "<robot" in head:
        return Robot.from_urdf(p)
    raise ModelError(f"{p}: neither a URDF (<robot>) nor an MJCF (<mujoco>) file")
