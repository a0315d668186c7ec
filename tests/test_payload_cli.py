"""`mbcd payload` and the payload in `detect`, `export`, `export-urdf`, `export-cpp` and
`excite --payload-only` (issue 14), through the real entry point.

Virtual UR10e (mbcd.sim): the arm model is the simulator's unloaded truth (with its drive gains
and Coulomb sign), so the payload fit sees noise only; a 4 kg payload at (0.03, -0.02, 0.08) m
(last joint frame; the simulator applies mass and centre of mass, its payload inertia is being
added, so a point mass is used). Two unloaded point-to-point runs fit static thresholds; the
loaded run repeats the first one's trajectory with the payload on. The real UR10e test skips
when ../shared is absent."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from test_cli_detect import mbcd

pytest.importorskip("mujoco")

MASS, COM = 4.0, (0.03, -0.02, 0.08)
RATE = 200.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from mbcd import sim
    from mbcd.identification import compute_base_parameters
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e

    d = tmp_path_factory.mktemp("payload_cli")
    r = ur10e()
    tr = sim.default_truth(r)
    b = compute_base_parameters(r)
    pi = tr.robot.parameters.vector
    IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, method="truth", drive_gains=tr.drive_gains,
                    friction_sign_velocity=tr.sign_velocity).to_json(d / "arm.json")
    # another arm: joint 3's link 5 % heavier (a different identified model of the same robot)
    pi2 = pi.copy().reshape(6, 14)
    pi2[2, :10] *= 1.05
    pi2 = pi2.reshape(-1)
    IdentifiedModel("ur10e", None, pi2, b.to_base(pi2), b, method="truth", drive_gains=tr.drive_gains,
                    friction_sign_velocity=tr.sign_velocity).to_json(d / "arm_other.json")
    pl = sim.Payload(mass=MASS, com=COM)
    for name, preset, seed, load in (("free1", "ptp", 1, None), ("free2", "ptp", 2, None),
                                     ("loaded_free", "ptp", 1, pl), ("loaded_excite", "excite", 4, pl)):
        log = sim.simulate(r, preset=preset, duration=20.0, rate=RATE, seed=seed, payload=load).log
        write_log(log, d / f"{name}.csv")
    p = mbcd("payload", "--model", d / "arm.json", "--data", d / "loaded_excite.csv", "--out", d / "loaded.json",
             "--json")
    mbcd("thresholds", "--model", d / "arm.json", "--data", d / "free1.csv", d / "free2.csv", "--scheme", "static",
         "--margin", 1.0, "--out", d / "thr.json")
    return d, json.loads(p.stdout)


def test_payload_fit_and_json_fields(files):
    d, fit = files
    assert {"mass", "com", "inertia", "std", "determined", "out"} <= fit.keys()
    assert fit["mass"] == pytest.approx(MASS, rel=0.01)
    assert np.abs(np.array(fit["com"]) - COM).max() < 0.003
    assert fit["inertia"] is None or len(fit["inertia"]) == 6
    assert fit["std"]["mass"] > 0 and len(fit["std"]["com"]) == 3
    assert "mass" in fit["determined"]
    # the loaded model: the arm's parameters unchanged, the payload added by robot()
    from mbcd.identification.model import IdentifiedModel

    arm, loaded = IdentifiedModel.from_json(d / "arm.json"), IdentifiedModel.from_json(d / "loaded.json")
    assert np.array_equal(loaded.standard, arm.standard)
    assert loaded.arm_parameters_hash() == arm.arm_parameters_hash() != loaded.loaded_parameters_hash()
    assert loaded.payload.mass == pytest.approx(fit["mass"])
    assert loaded.robot().parameters.mass[-1] == pytest.approx(arm.parameters.mass[-1] + fit["mass"])


def test_payload_text_output_and_options(files, tmp_path):
    d, _ = files
    p = mbcd("payload", "--model", d / "arm.json", "--data", d / "loaded_excite.csv", "--mass", MASS,
             "--out", tmp_path / "fixed.json")
    assert "mass" in p.stdout and "fixed" in p.stdout and "com_x" in p.stdout and "wrote" in p.stdout
    p = mbcd("payload", "--model", d / "arm.json", "--data", d / "loaded_excite.csv", "--out", tmp_path / "fixed.json",
             check=False)  # exists: refused without --overwrite
    assert p.returncode == 2 and p.err.count("error:") == 1
    p = mbcd("payload", "--model", d / "arm.json", "--data", d / "loaded_excite.csv", "--static", "--friction",
             "--out", tmp_path / "x.json", check=False)
    assert p.returncode == 2 and "--friction" in p.err


def test_payload_reference_run_is_a_tare(files, tmp_path):
    """--reference: an unloaded run of the loaded run's motion (the excite preset of seed 4
    replayed with other noise) removes an arm model's error (joint 3's link 5 % heavier) from
    the payload; the JSON names the reference and the paired covariance."""
    from mbcd import sim
    from mbcd.io import write_log
    from mbcd.robots import ur10e

    d, _ = files
    r = ur10e()
    traj = sim.excitation(r, np.random.default_rng([4, 1]), q_start=sim.default_start_pose(r), duration=20.0)
    write_log(sim.simulate(r, trajectory=traj, duration=20.0, rate=RATE, seed=9).log, tmp_path / "tare.csv")
    args = ["payload", "--model", d / "arm_other.json", "--data", d / "loaded_excite.csv", "--json"]
    plain = json.loads(mbcd(*args, "--out", tmp_path / "plain.json").stdout)
    tared = json.loads(mbcd(*args, "--reference", tmp_path / "tare.csv", "--out", tmp_path / "tared.json").stdout)
    err = lambda f: (abs(f["mass"] - MASS) / MASS, np.abs(np.array(f["com"]) - COM).max())  # noqa: E731
    assert err(tared)[0] < 0.01 and err(tared)[1] < 0.003
    assert err(tared)[0] < err(plain)[0]
    assert tared["info"]["covariance"]["tare"] == "paired" and "reference" in tared["info"]
    assert "reference" not in plain["info"]


def test_detect_accepts_the_loaded_model_and_is_quiet(files):
    d, _ = files
    arm = json.loads(mbcd("detect", "--thresholds", d / "thr.json", "--model", d / "arm.json",
                          "--data", d / "loaded_free.csv", "--json").stdout)
    assert arm["detected"]  # the unloaded model sees the payload as a collision
    loaded = json.loads(mbcd("detect", "--thresholds", d / "thr.json", "--model", d / "loaded.json",
                             "--data", d / "loaded_free.csv", "--json").stdout)
    assert not loaded["detected"], loaded["events"][:2]


def test_detect_refuses_another_arm(files):
    d, _ = files
    p = mbcd("detect", "--thresholds", d / "thr.json", "--model", d / "arm_other.json", "--data", d / "free1.csv",
             check=False)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "arm parameters" in p.err and "joint 3" in p.err and "arm.json" in p.err


def test_export_urdf_has_the_payload_link(files, tmp_path):
    d, fit = files
    out = tmp_path / "loaded.urdf"
    mbcd("export-urdf", "--model", d / "loaded.json", "--out", out)
    root = ET.parse(out).getroot()
    link = next(ln for ln in root.findall("link") if ln.get("name") == "mbcd_payload")
    assert float(link.find("inertial/mass").get("value")) == pytest.approx(fit["mass"], rel=1e-12)
    joint = next(j for j in root.findall("joint") if j.find("child").get("link") == "mbcd_payload")
    assert joint.get("type") == "fixed" and joint.find("parent").get("link") == "tool0"
    # the copy loads to the loaded model: arm + payload lumped into the last link
    from mbcd.identification.model import IdentifiedModel
    from mbcd.model import Robot

    im = IdentifiedModel.from_json(d / "loaded.json")
    back = Robot.from_urdf(out).parameters.blocks
    want = im.loaded_standard.reshape(6, 14)
    np.testing.assert_allclose(back[:, :10], want[:, :10], rtol=1e-9, atol=1e-12)


def test_urscript_payload_line(files, tmp_path):
    d, fit = files
    out = tmp_path / "payload.script"
    mbcd("export", "--model", d / "loaded.json", "--format", "urscript", "--out", out)
    line = next(ln.strip() for ln in out.read_text().splitlines() if "set_target_payload" in ln)
    m, cog, inertia = _parse_payload(line)
    assert m == pytest.approx(fit["mass"], abs=1e-6)
    # tool0 = the last joint frame moved by p = (0, 0.11655, 0) and turned by Rx(-pi/2): c_f = R^T (c - p)
    c = np.array(fit["com"]) - [0.0, 0.11655, 0.0]
    np.testing.assert_allclose(cog, [c[0], -c[2], c[1]], atol=2e-6)
    I = np.array(fit["inertia"] or [0.0] * 6)  # Ixx Ixy Ixz Iyy Iyz Izz about c, last joint frame
    # in tool0's axes: x' = x, y' = -z, z' = y -> [Ixx, Iyy', Izz', Ixy', Ixz', Iyz'] = [Ixx, Izz, Iyy, -Ixz, Ixy, -Iyz]
    np.testing.assert_allclose(inertia, [max(I[0], 0), max(I[5], 0), max(I[3], 0), -I[2], I[1], -I[4]], atol=2e-9)
    # with a trajectory: the line comes first in the program
    traj = tmp_path / "t.csv"
    t = np.arange(0, 1.0, 0.01)
    q0 = np.array([0.0, -1.57, 1.57, 0.0, 1.57, 0.0])
    rows = ["t," + ",".join(f"q{j}" for j in range(1, 7)) + "," + ",".join(f"qd{j}" for j in range(1, 7))]
    rows += [",".join(repr(float(x)) for x in (k, *q0, *np.zeros(6))) for k in t]
    traj.write_text("\n".join(rows) + "\n")
    prog = tmp_path / "prog.script"
    mbcd("export", "--trajectory", traj, "--model", d / "loaded.json", "--out", prog)
    lines = [ln.strip() for ln in prog.read_text().splitlines() if not ln.strip().startswith("#")]
    assert lines[1].startswith("set_target_payload(") and lines[0].startswith("def ")
    p = mbcd("export", "--trajectory", traj, "--model", d / "loaded.json", "--format", "csv", "--out",
             tmp_path / "x.csv", check=False)
    assert p.returncode == 2 and "urscript" in p.err


def _parse_payload(line: str):
    inner = line[line.index("(") + 1:line.rindex(")")]
    m, rest = inner.split(",", 1)
    cog, inertia = rest.split("]", 1)
    return (float(m), [float(x) for x in cog.strip(" [").split(",")],
            [float(x) for x in inertia.strip(" ,[]").split(",")])


def test_export_cpp_params_include_the_payload(files, tmp_path):
    d, fit = files
    thr = tmp_path / "thr_momentum.json"
    mbcd("thresholds", "--model", d / "arm.json", "--data", d / "free1.csv", "--scheme", "static",
         "--observer", "momentum", "--out", thr)
    out = tmp_path / "cfg"
    out.mkdir()
    mbcd("export-cpp", "--model", d / "loaded.json", "--thresholds", thr, "--out-dir", out)
    text = (out / "params.txt").read_text()
    assert "payload" in text
    rows = [ln.split() for ln in text.splitlines() if ln and not ln.startswith("#")]
    last = np.array(rows[-1], float)
    from mbcd.identification.model import IdentifiedModel

    arm = IdentifiedModel.from_json(d / "arm.json")
    assert last[9] == pytest.approx(arm.parameters.mass[-1] + fit["mass"], rel=1e-12)


def test_excite_payload_only_within_limits(tmp_path):
    from mbcd.identification.excitation import ExcitationLimits, FourierTrajectory
    from mbcd.robots import ur10e

    n = 6
    lim = ExcitationLimits(q_min=-np.pi * np.ones(n), q_max=np.pi * np.ones(n), qd_max=np.r_[1.0, 1, 1, 2, 2, 2],
                           qdd_max=np.r_[2.0, 2, 2, 4, 4, 4],
                           q_start=np.array([0, -np.pi / 2, np.pi / 2, 0, np.pi / 2, 0]))
    (tmp_path / "limits.json").write_text(json.dumps(lim.to_dict()))
    out = tmp_path / "payload_traj.json"
    p = mbcd("excite", "--payload-only", "--limits", tmp_path / "limits.json", "--time-limit", 4, "--out", out,
             "--json")
    res = json.loads(p.stdout)
    assert res["payload_only"] and res["limits_ok"] and res["seconds"] < 10.0
    ft = FourierTrajectory.from_json(out)
    assert ft.meta["payload_only"] and ft.harmonics == 4 and ft.period == pytest.approx(10.0)
    assert not ft.limit_violations(lim, robot=ur10e())


# ----------------------------------------------------------------------------- real UR10e
K = "10.0,10.6956,8.4566,9.0029,9.4800,10.1232"
#: the fit runs of benchmarks/detection_real.py (holds p1..p5, 30sec_12harm, 20sec_*harm) up to their program stop
FIT_RUNS = [("validation_data/ur-20_01_17-p1.csv", "1:918"), ("validation_data/ur-20_01_17-p2.csv", "1:768"),
            ("validation_data/ur-20_01_17-p3.csv", "1:841"), ("validation_data/ur-20_01_17-p4.csv", "1:896"),
            ("validation_data/ur-20_01_17-p5.csv", "1:875"),
            ("identification_data/ur-20_02_10-30sec_12harm.csv", "1:3470"),
            ("identification_data/ur-20_02_05-20sec_12harm.csv", "1:2644"),
            ("identification_data/ur-20_02_05-20sec_8harm.csv", "1:2287"),
            ("identification_data/ur-20_02_06-20sec_10harm.csv", "1:2719"),
            ("identification_data/ur-20_02_06-20sec_5harm.csv", "1:2411"),
            ("identification_data/ur-20_02_10-20sec_7harm.csv", "1:2447")]


@pytest.mark.slow
def test_real_ur10e_loaded_model_silences_the_load(ur10e_data, tmp_path):
    """Thresholds fitted with the arm model (30sec_12harm rows 635-3510, Table 2 gains) on the
    unloaded runs (default scheme) alarm on 14harm50secLoad rows 200-5040; with the payload
    fitted on that run (`mbcd payload`) they do not (README "Payload identification on the real
    UR10e")."""
    i = ur10e_data / "identification_data"
    mbcd("identify", "--data", f"{i / 'ur-20_02_10-30sec_12harm.csv'}@635:3510", "--format", "ur31",
         "--drive-gains", K, "--method", "sdp", "--out", tmp_path / "arm.json")
    mbcd("thresholds", "--model", tmp_path / "arm.json", "--format", "ur31", "--data",
         *[f"{ur10e_data / f}@{rows}" for f, rows in FIT_RUNS], "--out", tmp_path / "thr.json")
    run = f"{i / 'ur-20_02_19_14harm50secLoad.csv'}@200:5040"
    fit = json.loads(mbcd("payload", "--model", tmp_path / "arm.json", "--data", run, "--format", "ur31",
                          "--out", tmp_path / "loaded.json", "--json").stdout)
    assert 2.2 < fit["mass"] < 2.9  # Table 2's gains give ~13 % below 2.805 kg (README)
    det = {m: json.loads(mbcd("detect", "--thresholds", tmp_path / "thr.json", "--model", tmp_path / f"{m}.json",
                              "--data", run, "--format", "ur31", "--json").stdout)["detected"]
           for m in ("arm", "loaded")}
    assert det == {"arm": True, "loaded": False}
