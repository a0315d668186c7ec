"""Dynamics terms of the C++ core against Pinocchio's own Python functions.

Independent reference: pinocchio.rnea / crba / computeCoriolisMatrix /
computeGeneralizedGravity on a pinocchio model parsed from the same URDF, with
the same parameters (armature = J, friction added analytically).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mbcd.model import PARAMETERS_PER_JOINT, Robot, StandardParameters, rigid_body_block
from mbcd.robots import panda, ur10e

N_STATES = 100


def _with_rotor_and_friction(robot: Robot, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = robot.parameters
    n = robot.n_joints
    p["J"][:] = rng.uniform(0.05, 2.0, n)
    p["fv"][:] = rng.uniform(0.5, 10.0, n)
    p["fc"][:] = rng.uniform(0.5, 10.0, n)
    p["fo"][:] = rng.uniform(-1.0, 1.0, n)
    robot.set_parameters(p)
    return p.vector


def _pinocchio_twin(robot: Robot, pi: np.ndarray):
    pm = pin.buildModelFromUrdf(robot.source) if robot.name == "ur10e" else None
    if pm is None:
        full = pin.buildModelFromUrdf(robot.source)
        locked = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
        pm = pin.buildReducedModel(full, locked, pin.neutral(full))
    pm.armature[:] = pi[10::PARAMETERS_PER_JOINT]
    return pm, pm.createData()


def _sym(M):
    return np.triu(M) + np.triu(M, 1).T


@pytest.fixture(params=["ur10e", "panda"])
def case(request):
    robot = ur10e() if request.param == "ur10e" else panda()
    pi = _with_rotor_and_friction(robot, seed=1)
    pm, pd = _pinocchio_twin(robot, pi)
    rng = np.random.default_rng(2)
    n = robot.n_joints
    lo = np.maximum(robot.position_lower, -np.pi)
    hi = np.minimum(robot.position_upper, np.pi)
    q = rng.uniform(lo, hi, (N_STATES, n))
    qd = rng.uniform(-2.0, 2.0, (N_STATES, n))
    qdd = rng.uniform(-5.0, 5.0, (N_STATES, n))
    return robot, pi, pm, pd, q, qd, qdd


def test_parameters_round_trip_through_pinocchio_inertias(case):
    robot, pi, pm, *_ = case
    # Pinocchio's own dynamic parameters for each body, reordered to eq. 3.
    for j in range(robot.n_joints):
        d = pm.inertias[j + 1].toDynamicParameters()  # [m, h, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
        ours = pi[14 * j:14 * j + 10]
        np.testing.assert_allclose(ours, [d[4], d[5], d[7], d[6], d[8], d[9], d[1], d[2], d[3], d[0]],
                                   rtol=0, atol=1e-12)


def test_mass_matrix_gravity_and_coriolis_match_pinocchio(case):
    robot, pi, pm, pd, q, qd, qdd = case
    M = robot.mass_matrix(q)
    g = robot.gravity(q)
    ctq = robot.coriolis_transpose_qd(q, qd)
    cq = robot.coriolis(q, qd)
    for k in range(N_STATES):
        np.testing.assert_allclose(M[k], _sym(pin.crba(pm, pd, q[k])), rtol=0, atol=1e-9)
        np.testing.assert_allclose(g[k], pin.computeGeneralizedGravity(pm, pd, q[k]), rtol=0, atol=1e-9)
        C = pin.computeCoriolisMatrix(pm, pd, q[k], qd[k])
        np.testing.assert_allclose(ctq[k], C.T @ qd[k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(cq[k], C @ qd[k], rtol=0, atol=1e-9)
    # single-sample path gives the same as the batch path
    np.testing.assert_array_equal(robot.mass_matrix(q[3]), M[3])


def test_coriolis_finite_difference_variant_of_eq37(case):
    robot, pi, pm, pd, q, qd, qdd = case
    fd = robot.coriolis_transpose_qd(q, qd, method="finite_difference")
    for k in range(N_STATES):
        C = pin.computeCoriolisMatrix(pm, pd, q[k], qd[k])
        np.testing.assert_allclose(fd[k], C.T @ qd[k], rtol=0, atol=1e-5)


def test_inverse_dynamics_and_regressor_match_pinocchio(case):
    robot, pi, pm, pd, q, qd, qdd = case
    p = StandardParameters(pi)
    tau = robot.inverse_dynamics(q, qd, qdd)
    W = robot.regressor(q, qd, qdd)
    n = robot.n_joints
    assert W.shape == (N_STATES * n, 14 * n)
    for k in range(N_STATES):
        friction = p["fv"] * qd[k] + p["fc"] * np.sign(qd[k]) + p["fo"]
        ref = pin.rnea(pm, pd, q[k], qd[k], qdd[k]) + friction
        np.testing.assert_allclose(tau[k], ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(W[k * n:(k + 1) * n] @ pi, ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(robot.regressor(q[k], qd[k], qdd[k]), W[k * n:(k + 1) * n], atol=0)
    # momentum p = M qd
    np.testing.assert_allclose(robot.momentum(q, qd), np.einsum("kij,kj->ki", robot.mass_matrix(q), qd),
                               atol=1e-12)


def test_mdot_minus_2c_is_skew_symmetric(case):
    robot, pi, pm, pd, q, qd, qdd = case
    h = 1e-6
    for k in range(10):
        # M_dot along the motion, by central differences of our own M(q)
        Mdot = (robot.mass_matrix(q[k] + h * qd[k]) - robot.mass_matrix(q[k] - h * qd[k])) / (2 * h)
        C = pin.computeCoriolisMatrix(pm, pd, q[k], qd[k])
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-6)
        # and the identity behind the analytic C^T qd: C^T qd = M_dot qd - C qd
        np.testing.assert_allclose(robot.coriolis_transpose_qd(q[k], qd[k]),
                                   Mdot @ qd[k] - robot.coriolis(q[k], qd[k]), atol=1e-6)


def test_analytic_single_pendulum():
    """A point mass on a massless rod about y: M = m l^2 + J, g = m g0 l sin(q)."""
    m, l, J, g0 = 2.0, 0.5, 0.1, 9.81
    urdf = f"""<robot name="pendulum">
      <link name="base"/>
      <link name="rod"><inertial><origin xyz="0 0 {-l}"/><mass value="{m}"/>
        <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
      <joint name="hinge" type="revolute"><parent link="base"/><child link="rod"/>
        <axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
    </robot>"""
    r = Robot.from_urdf_string(urdf)
    p = r.parameters
    p["J"][:] = J
    p["fv"][:] = 0.3
    p["fc"][:] = 0.2
    r.set_parameters(p)
    for q, qd, qdd in [(0.3, 1.0, -2.0), (-1.2, -0.5, 0.7)]:
        tau = r.inverse_dynamics([q], [qd], [qdd])[0]
        expected = (m * l * l + J) * qdd + m * g0 * l * np.sin(q) + 0.3 * qd + 0.2 * np.sign(qd)
        assert tau == pytest.approx(expected, abs=1e-12)
        assert r.mass_matrix([q])[0, 0] == pytest.approx(m * l * l + J, abs=1e-12)
        assert r.coriolis_transpose_qd([q], [qd])[0] == pytest.approx(0.0, abs=1e-12)
    assert r.velocity_limit[0] == 2 and r.effort_limit[0] == 10 and r.position_upper[0] == 3


def test_smooth_friction_sign_is_used_by_dynamics_and_regressor():
    r = ur10e()
    p = r.parameters
    p["fc"][:] = 5.0
    r.set_parameters(p)
    r.friction_sign_velocity = 0.01
    qd = np.array([0.0, 0.005, -0.005, 0.02, -1.0, 1e-9])
    np.testing.assert_allclose(r.friction(qd), 5.0 * np.tanh(qd / 0.01), atol=1e-12)
    q = np.zeros(6)
    np.testing.assert_allclose(r.regressor(q, qd, q) @ r.parameters.vector, r.inverse_dynamics(q, qd, q),
                               atol=1e-10)


def test_rigid_body_block_parallel_axis():
    b = rigid_body_block(2.0, [0.1, 0.0, 0.0], np.diag([0.01, 0.02, 0.03]))
    # Iyy about origin = Iyy_c + m x^2
    assert b[3] == pytest.approx(0.02 + 2.0 * 0.01)
    assert b[6] == pytest.approx(0.2) and b[9] == 2.0


def test_bad_inputs_are_refused():
    r = ur10e()
    with pytest.raises(ValueError, match="expected 6"):
        r.gravity(np.zeros(5))
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        r.mass_matrix(np.zeros((3, 7)))
    with pytest.raises(ValueError, match="84"):
        r.set_parameters(np.zeros(10))
    bad = r.parameters
    bad["m"][2] = 0.0
    bad.first_moment[2] = [0.1, 0, 0]
    with pytest.raises(Exception, match="zero mass"):
        r.set_parameters(bad)


def test_pinocchio_inertia_conversion_round_trip():
    import pinocchio as pin

    from mbcd.model import from_pinocchio_inertia, to_pinocchio_inertia

    r = ur10e()
    blocks = r.parameters.blocks
    for j in range(6):
        I = to_pinocchio_inertia(blocks[j])
        np.testing.assert_allclose(from_pinocchio_inertia(I), blocks[j, :10], atol=1e-12)
        assert I.mass == pytest.approx(blocks[j, 9])
    rnd = pin.Inertia.Random()
    np.testing.assert_allclose(to_pinocchio_inertia(from_pinocchio_inertia(rnd)).matrix(), rnd.matrix(), atol=1e-12)


def test_acceleration_limit_attribute_is_read():
    urdf = """<robot name="p"><link name="a"/><link name="b"><inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" velocity="2" effort="3" acceleration="4.5"/></joint></robot>"""
    r = Robot.from_urdf_string(urdf)
    assert r.acceleration_limit[0] == 4.5
    assert np.isinf(ur10e().acceleration_limit).all()
