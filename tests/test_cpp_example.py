"""The C++ core is usable from C++ alone: build examples/cpp against the installed
CMake package (find_package(mbcd)) and run it on a log whose torque is exact."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbcd.io import Log, write_log
from mbcd.robots import ur10e

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("cmake") is None and not (Path(sys.executable).parent / "cmake").exists(),
                    reason="cmake not installed")
def test_cpp_example_builds_and_reproduces_inverse_dynamics(tmp_path):
    from mbcd.cmake_prefix import cmake_prefix

    cmeel = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], capture_output=True, text=True,
                           check=True).stdout.strip()
    cmake = shutil.which("cmake") or str(Path(sys.executable).parent / "cmake")
    build = tmp_path / "build"
    subprocess.run([cmake, "-S", str(REPO / "examples" / "cpp"), "-B", str(build),
                    f"-DCMAKE_PREFIX_PATH={cmake_prefix()};{cmeel}"], check=True, capture_output=True)
    subprocess.run([cmake, "--build", str(build), "-j2"], check=True, capture_output=True)
    exe = build / "torque_residual"
    assert exe.exists()

    # A log whose torque is the exact inverse dynamics with the backward-difference qdd
    # the example uses: its residual must be ~0.
    robot = ur10e()
    t = np.arange(200) * 0.002
    q = 0.3 * np.sin(np.outer(t, [1.0, 2.0, 1.5, 3.0, 2.5, 4.0]))
    qd = 0.3 * np.cos(np.outer(t, [1.0, 2.0, 1.5, 3.0, 2.5, 4.0])) * [1.0, 2.0, 1.5, 3.0, 2.5, 4.0]
    qdd = np.vstack([np.zeros(6), np.diff(qd, axis=0) / 0.002])
    tau = robot.inverse_dynamics(q, qd, qdd)
    f = tmp_path / "run.csv"
    write_log(Log(t=t, q=q, qd=qd, tau=tau), f)
    out = subprocess.run([str(exe), str(robot.source), str(f)], capture_output=True, text=True, check=True)
    res = np.loadtxt(out.stdout.splitlines(), delimiter=",")
    assert res.shape == (200, 7)
    np.testing.assert_allclose(res[:, 0], t, atol=1e-6)
    assert np.abs(res[:, 1:]).max() < 1e-4  # printed with 6 decimals
    # and a wrong robot file gives a clear error
    bad = subprocess.run([str(exe), str(tmp_path / "missing.urdf"), str(f)], capture_output=True, text=True)
    assert bad.returncode == 2 and "missing.urdf" in bad.stderr
