"""Loading robots: URDF, MJCF, bundled names, and clear errors for unsupported joints."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mbcd.errors import ModelError
from mbcd.model import Robot
from mbcd.robots import load_robot, panda, ur10e

PRISMATIC = """<robot name="slider"><link name="a"/><link name="b"><inertial><mass value="1"/>
<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<joint name="slide" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
<limit lower="0" upper="1" velocity="1" effort="1"/></joint></robot>"""


def test_bundled_robots():
    r = ur10e()
    assert r.n_joints == 6 and r.total_mass == pytest.approx(29.104)
    np.testing.assert_allclose(r.velocity_limit, [2.094, 2.094, 3.142, 3.142, 3.142, 3.142])
    p = panda()
    assert p.n_joints == 7 and p.joint_names[0] == "panda_joint1"
    assert load_robot("ur10e").joint_names == r.joint_names


def test_prismatic_joint_gives_clear_error(tmp_path):
    f = tmp_path / "slider.urdf"
    f.write_text(PRISMATIC)
    with pytest.raises(ModelError, match=r"slider.urdf.*joint 'slide' is prismatic.*not supported"):
        Robot.from_urdf(f)
    with pytest.raises(ModelError, match="not found"):
        Robot.from_urdf(tmp_path / "nope.urdf")
    with pytest.raises(ModelError, match="neither a bundled robot"):
        load_robot(tmp_path / "nope.urdf")


def test_mjcf_loads_same_dynamics_as_urdf(tmp_path):
    """Export the bundled UR10e to MJCF with MuJoCo, load it through our MJCF path,
    and compare M(q) and g(q) with the URDF model."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(ur10e().source))
    xml = spec.to_xml()
    f = tmp_path / "ur10e.xml"
    f.write_text(xml)
    rm = load_robot(f)
    ru = ur10e()
    assert rm.n_joints == 6
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, (5, 6)):
        np.testing.assert_allclose(rm.mass_matrix(q), ru.mass_matrix(q), atol=1e-6)
        np.testing.assert_allclose(rm.gravity(q), ru.gravity(q), atol=1e-6)
