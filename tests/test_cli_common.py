"""`mbcd info` and `mbcd convert` through the real entry point."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mbcd.io import Log, read_log, write_log


def mbcd(*args, check=True):
    p = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", *args],
                       capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"mbcd {' '.join(args)} failed ({p.returncode}):\n{p.stderr}")
    return p


def test_info_json_for_bundled_robot():
    d = json.loads(mbcd("info", "ur10e", "--json").stdout)
    assert d["n_joints"] == 6 and d["n_standard_parameters"] == 84
    assert d["total_mass"] == pytest.approx(29.104)
    assert d["velocity_limit"] == pytest.approx([2.094, 2.094, 3.142, 3.142, 3.142, 3.142])
    if "n_base_parameters" in d:  # present once identification is installed
        assert d["n_base_parameters"] == 58  # 40 rigid-body/rotor + 18 friction


def test_info_for_a_urdf_path_and_bad_robot(tmp_path):
    from mbcd.robots import UR10E_URDF

    d = json.loads(mbcd("info", str(UR10E_URDF), "--json").stdout)
    assert d["joints"][0] == "shoulder_pan_joint"
    p = mbcd("info", str(tmp_path / "nothing.urdf"), check=False)
    assert p.returncode == 2 and "neither a bundled robot" in p.stderr


def test_convert_csv_to_parquet_and_back(tmp_path):
    t = np.arange(50) * 0.01
    rng = np.random.default_rng(3)
    log = Log(t=t, q=rng.normal(size=(50, 6)), qd=rng.normal(size=(50, 6)), tau=rng.normal(size=(50, 6)))
    src = tmp_path / "a.csv"
    write_log(log, src)
    pq = tmp_path / "a.parquet"
    d = json.loads(mbcd("convert", str(src), str(pq), "--json").stdout)
    assert d["n_samples"] == 50
    back = tmp_path / "b.csv"
    mbcd("convert", str(pq), str(back))
    again = read_log(back)
    np.testing.assert_array_equal(again.q, log.q)
    np.testing.assert_array_equal(again.tau, log.tau)
    # never overwrite silently
    p = mbcd("convert", str(pq), str(back), check=False)
    assert p.returncode == 2 and "b.csv" in p.stderr


def test_convert_ur31_rows_with_drive_gains(ur10e_data, tmp_path):
    src = ur10e_data / "identification_data" / "ur-20_02_10-30sec_12harm.csv"
    out = tmp_path / "run.csv"
    mbcd("convert", str(src), str(out), "--format", "ur31", "--rows", "635:3510",
         "--drive-gains", "10.0,10.6956,8.4566,9.0029,9.4800,10.1232")
    log = read_log(out)
    assert log.n_samples == 3510 - 635 + 1
    np.testing.assert_allclose(log.tau[:, 1], 10.6956 * log.current[:, 1])


def test_ur31_without_format_flag_is_refused_clearly(ur10e_data, tmp_path):
    src = ur10e_data / "identification_data" / "ur-20_02_10-30sec_12harm.csv"
    p = mbcd("convert", str(src), str(tmp_path / "x.csv"), check=False)
    assert p.returncode == 2 and "--format ur31" in p.stderr


def test_info_summarises_a_ros2_bag(tmp_path):
    """`mbcd info BAG`: topics with message counts and each JointState topic read as a log
    (samples, joints in the robot's order, duration from the stamps)."""
    pytest.importorskip("rosbags", reason="rosbags is not installed (pip install rosbags)")
    from test_io_realrobot import UR_JOINTS, write_bag

    N = 40
    stamps = 1_700_000_000_000_000_000 + np.arange(N) * 2_000_000  # 500 Hz
    rng = np.random.default_rng(3)
    order = UR_JOINTS[::-1]  # the bag's own joint order differs from the robot's
    bag = write_bag(tmp_path / "bag", stamps, order, rng.normal(size=(N, 6)), rng.normal(size=(N, 6)),
                    rng.normal(size=(N, 6)), extra_topics=("/other_js",))
    d = json.loads(mbcd("info", str(bag), "--robot", "ur10e", "--json").stdout)
    assert d["topics"]["/joint_states"] == {"type": "sensor_msgs/msg/JointState", "messages": N}
    assert set(d["joint_states"]) == {"/joint_states", "/other_js"}
    s = d["joint_states"]["/joint_states"]
    assert s["n_samples"] == N and s["n_joints"] == 6
    assert s["duration"] == pytest.approx((N - 1) * 2e-3) and s["dt_median"] == pytest.approx(2e-3)
    assert s["joint_names"] == UR_JOINTS and s["bag_joint_names"] == order
    assert s["columns"] == ["q", "qd", "tau"] and s["time_source"] == "header.stamp"
    # a .db3 file inside the bag, one topic, human-readable output
    db3 = next(bag.glob("*.db3"))
    out = mbcd("info", str(db3), "--topic", "/joint_states").stdout
    assert "/joint_states" in out and f"{N} samples" in out and "shoulder_pan_joint" in out
    p = mbcd("info", str(bag), "--topic", "/nope", check=False)
    assert p.returncode == 2 and "/nope" in p.stderr


def test_convert_a_ros2_bag_into_the_robots_joint_order(tmp_path):
    """`mbcd convert BAG run.csv --robot ur10e --topic T`: the CSV has the robot's joint order
    whatever the bag's order, and the values are the bag's."""
    pytest.importorskip("rosbags", reason="rosbags is not installed (pip install rosbags)")
    from test_io_realrobot import UR_JOINTS, write_bag

    from mbcd.io import read_log

    N = 30
    stamps = 1_700_000_000_000_000_000 + np.arange(N) * 2_000_000
    rng = np.random.default_rng(4)
    order = [UR_JOINTS[k] for k in (3, 0, 5, 1, 4, 2)]
    pos, vel, eff = rng.normal(size=(N, 6)), rng.normal(size=(N, 6)), rng.normal(size=(N, 6))
    bag = write_bag(tmp_path / "bag", stamps, order, pos, vel, eff, extra_topics=("/other_js",))
    out = tmp_path / "run.csv"
    mbcd("convert", str(bag), str(out), "--robot", "ur10e", "--topic", "/joint_states")
    log = read_log(out)
    perm = [order.index(j) for j in UR_JOINTS]
    np.testing.assert_array_equal(log.q, pos[:, perm])
    np.testing.assert_array_equal(log.qd, vel[:, perm])
    np.testing.assert_array_equal(log.tau, eff[:, perm])
    p = mbcd("convert", str(bag), str(tmp_path / "x.csv"), check=False)  # two JointState topics
    assert p.returncode == 2 and "--topic" in p.stderr
