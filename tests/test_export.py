"""Trajectory export (URScript, CSV, ROS JointTrajectory YAML) and URDF write-back."""
from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mbcd.errors import InputError
from mbcd.io.export import (SampledTrajectory, check_limits, export_trajectory,
                            read_trajectory_csv, to_ros_yaml, to_urscript)
from mbcd.io.urdf_export import urdf_with_parameters, write_urdf
from mbcd.model import Robot
from mbcd.model.parameters import rigid_body_block
from mbcd.robots import ur10e


@pytest.fixture(scope="module")
def robot():
    return ur10e()


def sine_trajectory(rate=125.0, duration=2.0, amp=(0.5, 0.4, 0.8, 0.6, 0.7, 0.9), w=1.7,
                    q0=(0.0, -1.57, 1.2, -1.0, 1.57, 0.3)):
    t = np.arange(int(round(duration * rate)) + 1) / rate
    A = np.asarray(amp)
    q = np.asarray(q0) + A * np.sin(w * t)[:, None]
    qd = A * w * np.cos(w * t)[:, None]
    qdd = -A * w * w * np.sin(w * t)[:, None]
    return SampledTrajectory(t=t, q=q, qd=qd, qdd=qdd)


def parse_urscript(text: str):
    """Minimal structural parse: block balance, assignments of waypoint lists, calls."""
    depth, max_depth = 0, 0
    for line in text.splitlines():
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        if re.match(r"^(def|while|if|for|thread)\b.*:$", s):
            depth += 1
            max_depth = max(max_depth, depth)
        elif s == "end":
            depth -= 1
            assert depth >= 0, "'end' without an open block"
    assert depth == 0, "unbalanced def/while ... end"
    wp = {}
    for m in re.finditer(r"^\s*(q_wp|qd_wp)\[(\d+)\] = \[([^\]]*)\]$", text, re.M):
        wp.setdefault(m.group(1), []).append((int(m.group(2)), [float(x) for x in m.group(3).split(",")]))
    return wp, max_depth


def test_urscript_speedj_structure_and_waypoints(robot):
    traj = sine_trajectory()
    text = to_urscript(traj, robot, mode="speedj", precision=6)
    wp, depth = parse_urscript(text)
    assert depth == 2  # def + while
    assert re.search(r"^def mbcd_excitation\(\):$", text, re.M)
    assert text.rstrip().endswith("mbcd_excitation()")
    assert list(wp) == ["qd_wp"]
    idx = [k for k, _ in wp["qd_wp"]]
    assert idx == list(range(traj.n_samples))  # one waypoint per sample, in order
    vals = np.array([v for _, v in wp["qd_wp"]])
    assert vals.shape == traj.qd.shape
    np.testing.assert_allclose(vals, traj.qd, rtol=0, atol=5e-7 + 1e-12)
    assert f"make_list({traj.n_samples}, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])" in text
    assert f"n_wp = {traj.n_samples}" in text
    m = re.search(r"^  dt = (\S+)$", text, re.M)
    assert float(m.group(1)) == pytest.approx(1 / 125.0, rel=1e-12)
    m = re.search(r"^  q_start = \[([^\]]*)\]$", text, re.M)
    np.testing.assert_allclose([float(x) for x in m.group(1).split(",")], traj.q[0], atol=5e-7)
    # movej to the start, then the loop plays speedj once per sample period
    assert text.index("movej(q_start") < text.index("while k < n_wp:")
    m = re.search(r"speedj\(qd_wp\[k\], (\S+), dt\)", text)
    a = float(m.group(1))
    assert a >= np.abs(traj.qdd).max()  # enough acceleration to follow the velocity profile
    assert "# samples: 251" in text and "125 Hz" in text
    assert text.count("joint limits checked") == 1
    assert all(f"{j + 1} {name}:" in text for j, name in enumerate(robot.joint_names))


def test_urscript_servoj(robot):
    traj = sine_trajectory(rate=500.0, duration=0.5)
    text = to_urscript(traj, robot, mode="servoj", precision=8, lookahead_time=0.05, gain=500)
    wp, _ = parse_urscript(text)
    vals = np.array([v for _, v in wp["q_wp"]])
    np.testing.assert_allclose(vals, traj.q, rtol=0, atol=5e-9 + 1e-12)
    assert "servoj(q_wp[k], t=dt, lookahead_time=0.05, gain=500)" in text
    with pytest.raises(InputError, match="lookahead_time"):
        to_urscript(traj, robot, mode="servoj", lookahead_time=0.5)
    fast = sine_trajectory(rate=1000.0, duration=0.1)
    with pytest.raises(InputError, match="controller period"):
        to_urscript(fast, robot)
    uneven = SampledTrajectory(t=np.r_[traj.t[:10], traj.t[10:] + 1e-4], q=traj.q, qd=traj.qd)
    with pytest.raises(InputError, match="not uniformly spaced") as exc:
        to_urscript(uneven, robot)
    assert exc.value.row == 11


def test_limits_are_refused_naming_joint_and_time(robot):
    traj = sine_trajectory()
    check_limits(traj, robot)
    fast = sine_trajectory(amp=(0.5, 0.4, 0.8, 0.6, 0.7, 2.0))  # wrist_3: 2.0*1.7 = 3.4 > 3.142 rad/s
    with pytest.raises(InputError) as exc:
        export_trajectory(fast, robot, "urscript", "/nonexistent/never.script")
    msg = str(exc.value)
    assert "joint 6 ('wrist_3_joint')" in msg and "velocity" in msg and "t = 0 s" in msg
    assert exc.value.column == "qd6" and exc.value.row == 1
    far = sine_trajectory(q0=(0.0, -1.57, 1.2, -1.0, 1.57, 5.9))  # wrist_3 q > 2 pi
    k = int(np.argmax(far.q[:, 5] > robot.position_upper[5]))
    with pytest.raises(InputError) as exc:
        export_trajectory(far, robot, "ros-yaml", "/nonexistent/never.yaml")
    assert exc.value.row == k + 1 and exc.value.column == "q6"
    assert f"t = {far.t[k]:.6g} s" in str(exc.value) and "upper limit" in str(exc.value)


def test_ros_yaml_parses_and_matches(robot, tmp_path):
    yaml = pytest.importorskip("yaml", reason="PyYAML not installed: cannot parse the YAML")
    traj = sine_trajectory(rate=100.0, duration=1.0)
    traj.t = traj.t + 3.25  # a trajectory that does not start at 0
    out = export_trajectory(traj, robot, "ros-yaml", tmp_path / "traj.yaml")
    d = yaml.safe_load(out.read_text())
    assert d["joint_names"] == robot.joint_names
    assert len(d["points"]) == traj.n_samples
    for k in (0, 1, 37, traj.n_samples - 1):
        p = d["points"][k]
        assert p["positions"] == traj.q[k].tolist()
        assert p["velocities"] == traj.qd[k].tolist()
        assert p["accelerations"] == traj.qdd[k].tolist()
        tfs = p["time_from_start"]
        assert 0 <= tfs["nanosec"] < 10**9
        assert tfs["sec"] + tfs["nanosec"] * 1e-9 == pytest.approx(traj.t[k] - traj.t[0], abs=1e-9)
    assert d["points"][100]["time_from_start"] == {"sec": 1, "nanosec": 0}
    with pytest.raises(InputError, match="joint names"):
        to_ros_yaml(traj, robot.joint_names[:5])


def test_csv_export_round_trip_and_reads_excitation_csv(robot, tmp_path):
    traj = sine_trajectory()
    out = export_trajectory(traj, robot, "csv", tmp_path / "traj.csv")
    back = read_trajectory_csv(out)
    for k in ("t", "q", "qd", "qdd"):
        np.testing.assert_array_equal(getattr(back, k), getattr(traj, k))
    with pytest.raises(FileExistsError):
        export_trajectory(traj, robot, "csv", out)
    # the identification engineer's sampled CSV (FourierTrajectory.to_csv) is read too
    from mbcd.identification.excitation import FourierTrajectory

    rng = np.random.default_rng(3)
    ft = FourierTrajectory(a=0.05 * rng.standard_normal((6, 3)), b=0.05 * rng.standard_normal((6, 3)),
                           period=4.0, q_start=[0, -1.5, 1.0, -1.0, 1.5, 0])
    p = ft.to_csv(tmp_path / "ft.csv", rate=125.0)
    tr = read_trajectory_csv(p)
    t, q, qd, qdd = ft.sample(125.0)
    np.testing.assert_allclose(tr.q, q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.qdd, qdd, rtol=0, atol=1e-15)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,q2,qd2,qd1\n0,0,0,0,0\n1,0,0,0,0\n")
    with pytest.raises(InputError, match="column 4 is 'qd2'"):
        read_trajectory_csv(bad)


# ------------------------------------------------------------------------------ URDF
def modified_parameters(robot):
    """Physical, clearly different rigid-body parameters, plus friction and rotor inertia."""
    v = robot.parameters.vector.copy().reshape(robot.n_joints, 14)
    for j in range(robot.n_joints):
        m = v[j, 9] * (1.1 + 0.05 * j)
        c = v[j, 6:9] / v[j, 9] + np.array([0.01, -0.02, 0.015])
        R = Rotation.random(random_state=j).as_matrix()
        d = np.array([0.02, 0.03, 0.04]) * (j + 1)  # satisfies the triangle inequality
        v[j, :10] = rigid_body_block(m, c, R @ np.diag(d) @ R.T)
        v[j, 10:] = [0.1 * (j + 1), 5.0 + j, 8.0 - j, 0.2 * j]
    return v.reshape(-1)


def test_urdf_write_back_round_trips_rigid_body_parameters(robot, tmp_path):
    pi = modified_parameters(robot)
    out = write_urdf(robot, pi, tmp_path / "ur10e_identified.urdf")
    r2 = Robot.from_urdf(out)
    assert r2.joint_names == robot.joint_names
    got = r2.parameters.blocks[:, :10]
    np.testing.assert_allclose(got, pi.reshape(6, 14)[:, :10], rtol=0, atol=1e-9)
    assert not np.allclose(robot.parameters.blocks[:, :10], got, atol=1e-3)  # really changed
    text = out.read_text()
    assert 'damping="5.0" friction="8.0"' in text  # fv, fc of joint 1
    assert "rotor inertia J = 0.1 kg*m^2" in text
    with pytest.raises(FileExistsError):
        write_urdf(robot, pi, out)


def test_urdf_write_back_with_fixed_child_link(robot, tmp_path):
    """A link fixed to wrist_3_link (a flange with mass) is lumped by Pinocchio: the written
    URDF must put the whole identified body on wrist_3_link and remove the child's inertial."""
    src = robot.source
    text = open(src).read()
    flange = ('<link name="flange_mass"><inertial><origin xyz="0 0 0.05" rpy="0.3 0 0"/>'
              '<mass value="1.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
              '</inertial></link><joint name="flange_fixed" type="fixed"><parent link="wrist_3_link"/>'
              '<child link="flange_mass"/><origin xyz="0 0.1 0" rpy="0 0 0"/></joint></robot>')
    with_flange = text.replace("</robot>", flange)
    r_flange = Robot.from_urdf_string(with_flange)
    lumped = r_flange.parameters.blocks[5, 9]
    assert lumped == pytest.approx(robot.parameters.blocks[5, 9] + 1.5)  # pinocchio merged it
    pi = modified_parameters(robot)
    written = urdf_with_parameters(with_flange, r_flange.joint_names, pi)
    back = Robot.from_urdf_string(written)
    np.testing.assert_allclose(back.parameters.blocks[:, :10], pi.reshape(6, 14)[:, :10],
                               rtol=0, atol=1e-9)
    assert "inertial removed: this link is fixed (or locked) to 'wrist_3_link'" in written


def test_urdf_write_back_refuses_non_physical(robot, tmp_path):
    pi = modified_parameters(robot).reshape(6, 14)
    bad = pi.copy()
    bad[2, 9] = 0.0
    bad[2, 6:9] = 0.0
    with pytest.raises(InputError, match=r"joint 'elbow_joint': link mass m = 0.0 kg; expected m > 0"):
        write_urdf(robot, bad.reshape(-1), tmp_path / "x.urdf")
    bad = pi.copy()
    bad[4, :10] = rigid_body_block(2.0, [0, 0, 0.1], np.diag([0.01, 0.01, 0.05]))  # 0.01+0.01 < 0.05
    with pytest.raises(InputError, match="wrist_2_joint.*triangle inequality"):
        write_urdf(robot, bad.reshape(-1), tmp_path / "x.urdf")
    assert not (tmp_path / "x.urdf").exists()


# ------------------------------------------------------------------------------ CLI
def mbcd(*args):
    p = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", *args],
                       capture_output=True, text=True, timeout=120)
    return p


def test_cli_export_and_export_urdf(robot, tmp_path):
    from mbcd.identification.base_parameters import compute_base_parameters
    from mbcd.identification.excitation import FourierTrajectory
    from mbcd.identification.model import IdentifiedModel

    rng = np.random.default_rng(4)
    ft = FourierTrajectory(a=0.05 * rng.standard_normal((6, 3)), b=0.05 * rng.standard_normal((6, 3)),
                           period=2.0, q_start=[0, -1.5, 1.0, -1.0, 1.5, 0])
    traj_json = tmp_path / "traj.json"
    ft.to_json(traj_json)
    pi = modified_parameters(robot)
    base = compute_base_parameters(robot, n_samples=100)
    model_json = tmp_path / "model.json"
    IdentifiedModel(robot_name="ur10e", robot_source=None, standard=pi,
                    base=np.zeros(base.n_base), base_set=base).to_json(model_json)

    script = tmp_path / "exc.script"
    p = mbcd("export", "--trajectory", str(traj_json), "--robot", "ur10e", "--format", "urscript",
             "--rate", "125", "--out", str(script), "--json")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["samples"] == 251
    wp, _ = parse_urscript(script.read_text())
    _, _, qd, _ = ft.sample(125.0)
    np.testing.assert_allclose([v for _, v in wp["qd_wp"]], qd, atol=5e-7 + 1e-12)

    p = mbcd("export", "--trajectory", str(traj_json), "--format", "urscript", "--out", str(script))
    assert p.returncode == 2 and "file exists" in p.stderr

    urdf = tmp_path / "id.urdf"
    p = mbcd("export-urdf", "--model", str(model_json), "--out", str(urdf))
    assert p.returncode == 0, p.stderr
    np.testing.assert_allclose(Robot.from_urdf(urdf).parameters.blocks[:, :10],
                               pi.reshape(6, 14)[:, :10], rtol=0, atol=1e-9)


def test_urdf_write_back_panda_with_locked_fingers(tmp_path):
    """The Panda (example-robot-data) has fixed link8/hand and locked finger joints: all are
    lumped into link 7 by Pinocchio, so the written copy must reproduce the parameters."""
    from mbcd.robots import panda

    try:
        r = panda()
    except Exception as exc:  # example-robot-data missing
        pytest.skip(f"Panda description not available: {exc}")
    pi = modified_parameters(r)
    out = write_urdf(r, pi, tmp_path / "panda_identified.urdf")
    back = Robot.from_urdf(out, fixed_joints=("panda_finger_joint1", "panda_finger_joint2"))
    np.testing.assert_allclose(back.parameters.blocks[:, :10], pi.reshape(7, 14)[:, :10],
                               rtol=0, atol=1e-9)
    text = out.read_text()
    assert text.count("inertial removed") >= 3  # hand and both fingers (link8 has no inertial)
