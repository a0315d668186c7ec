"""Frame kinematics of the C++ core (Robot.frame_position / frame_position_jacobian) against
the Python ``pinocchio`` module's framesForwardKinematics and frame Jacobian as independent
references, batch against single-sample calls, the default flange frame and frame errors."""
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from mbcd.errors import ModelError
from mbcd.robots import panda, ur10e


def _reference_model(robot, locked=()):
    """The description parsed by the Python pinocchio module (locked joints made fixed, as
    Robot.from_urdf does)."""
    root = ET.parse(robot.source).getroot()
    for j in root.iter("joint"):
        if j.get("name") in locked:
            j.set("type", "fixed")
    m = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    assert m.nv == robot.n_joints
    return m, m.createData()


@pytest.mark.parametrize("make,locked,frames", [
    (ur10e, (), ["tool0", "wrist_3_link", "forearm_link", "elbow_joint", "base_link"]),
    (panda, ("panda_finger_joint1", "panda_finger_joint2"), ["panda_hand_tcp", "panda_leftfinger", "panda_link4"]),
])
def test_frame_position_and_jacobian_match_pinocchio(make, locked, frames):
    r = make()
    m, d = _reference_model(r, locked)
    lo = np.where(np.isfinite(r.position_lower), r.position_lower, -3.0)
    hi = np.where(np.isfinite(r.position_upper), r.position_upper, 3.0)
    q = np.random.default_rng(7).uniform(lo, hi, (25, r.n_joints))
    for name in frames:
        fid = m.getFrameId(name)
        p = r.frame_position(q, name)
        J = r.frame_position_jacobian(q, name)
        assert p.shape == (25, 3) and J.shape == (25, 3, r.n_joints)
        for k in range(len(q)):
            pin.framesForwardKinematics(m, d, q[k])
            np.testing.assert_allclose(p[k], d.oMf[fid].translation, atol=1e-12, err_msg=name)
            Jref = pin.computeFrameJacobian(m, d, q[k], fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            np.testing.assert_allclose(J[k], Jref, atol=1e-12, err_msg=name)


def test_batch_equals_single_and_default_flange():
    r = ur10e()
    q = np.random.default_rng(2).uniform(-3, 3, (40, 6))
    P, J = r.frame_position(q), r.frame_position_jacobian(q)
    for k in range(len(q)):
        np.testing.assert_array_equal(P[k], r.frame_position(q[k]))
        np.testing.assert_array_equal(J[k], r.frame_position_jacobian(q[k]))
    # the default frame is the last link on the last joint: tool0 (UR10e), panda_hand_tcp (Panda)
    assert r.flange_frame == "tool0" and panda().flange_frame == "panda_hand_tcp"
    np.testing.assert_array_equal(P, r.frame_position(q, "tool0"))
    assert r.frame_names[r.frame_id("tool0")] == "tool0" and r.frame_id() == r.frame_id("tool0")
    # tool0 sits 0.11655 m along wrist_3's axis from the wrist_3 origin (UR10e DH d6)
    w3 = r.frame_position(q, "wrist_3_link")
    np.testing.assert_allclose(np.linalg.norm(P - w3, axis=1), 0.11655, atol=1e-12)
    # a frame before the last joint does not move with it (zero column), and an empty batch works
    assert np.all(r.frame_position_jacobian(q, "forearm_link")[:, :, 2:] == 0.0)
    assert r.frame_position(np.zeros((0, 6))).shape == (0, 3)
    assert r.frame_position_jacobian(np.zeros((0, 6))).shape == (0, 3, 6)


def test_frame_errors():
    r = ur10e()
    with pytest.raises(ModelError, match=r"ur10e\.urdf: frame 'nope' is not a frame of the model; frames are .*tool0"):
        r.frame_position(np.zeros(6), "nope")
    with pytest.raises(ValueError, match="q has 5 entries"):
        r.frame_position(np.zeros(5))
    with pytest.raises(ValueError, match=r"expected \(N, 6\)"):
        r.frame_position_jacobian(np.zeros((3, 5)))
    from mbcd import _core

    with pytest.raises(IndexError, match="frame id 999 is out of range"):
        _core.frame_position(r.core, _core.Data(r.core), np.zeros(6), 999)
