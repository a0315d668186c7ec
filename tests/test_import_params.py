"""`mbcd import-params` (issue 16): published parameter sets as models.

- the frame mapping (mbcd.model.frames) on an analytic case: a UR10e whose joint frames are
  shifted along and rotated about their axes describes the same arm, so the mapped parameters
  give the same inverse dynamics (Pinocchio RNEA in the core) and the URDF's own inertials;
  the parallel-axis transform against Pinocchio's Inertia.se3Action; a different or a reversed
  axis is refused;
- the csv format: the truth's parameters written and imported back exactly; its errors;
- the paper-ur10e format: its errors on a file written from the paper's values; with
  ../shared: the real file, the frame offsets to the bundled UR10e and the paper's own RMS on
  the 50sec_12harm run through `mbcd validate`.
"""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mbcd.cli.app import app
from mbcd.errors import InputError, ModelError
from mbcd.identification import IdentifiedModel, compute_base_parameters
from mbcd.io.params_table import read_paper_ur10e, read_parameter_csv, write_parameter_csv
from mbcd.model import Robot
from mbcd.model.frames import joint_frame_map, transform_inertial
from mbcd.robots import UR10E_URDF, ur10e
from mbcd.sim.truth import (UR10E_PAPER_DRIVE_GAINS, UR10E_PAPER_FRICTION, UR10E_PAPER_RIGID_BODY,
                            UR10E_PAPER_ROTOR_INERTIA, ur10e_paper_parameters)

UR10E_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e"

#: the paper's RMS on 50sec_12harm rows 355-5074, raw current (issue 16), N*m
PAPER_RMS_50 = np.array([2.78, 3.63, 1.40, 0.50, 0.59, 0.42])


def _cli(*args):
    r = CliRunner().invoke(app, [str(a) for a in args])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return r


def _cli_error(*args) -> str:
    """The message of the mbcd error the command stops with (app.run prints it as one line)."""
    from mbcd.errors import MbcdError

    r = CliRunner().invoke(app, [str(a) for a in args])
    assert isinstance(r.exception, MbcdError), (r.exit_code, r.stdout, r.exception)
    return str(r.exception)


def _random_states(n, count, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-np.pi, np.pi, (count, n)), rng.uniform(-2, 2, (count, n)), rng.uniform(-5, 5, (count, n)))


# ---------------------------------------------------------------------------- the transform
def test_transform_inertial_matches_pinocchio_se3action():
    pin = pytest.importorskip("pinocchio")
    from mbcd.model import from_pinocchio_inertia, to_pinocchio_inertia

    rng = np.random.default_rng(1)
    for _ in range(5):
        A = rng.standard_normal((3, 3))
        block = np.array([*(A @ A.T)[np.triu_indices(3)], *rng.standard_normal(3), rng.uniform(0.5, 5)])
        M = pin.SE3.Random()
        ref = from_pinocchio_inertia(M.act(to_pinocchio_inertia(block)))
        np.testing.assert_allclose(transform_inertial(block, M.rotation, M.translation), ref, rtol=0, atol=1e-12)
    # a point mass m at c moved by p: h = m (c + p), I = m (|r|^2 - r r^T) with r = c + p
    c, p, m = np.array([0.1, -0.2, 0.3]), np.array([0.05, 0.02, -0.4]), 2.0
    r = c + p
    got = transform_inertial([*(m * (c @ c * np.eye(3) - np.outer(c, c)))[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]],
                              *(m * c), m], np.eye(3), p)
    Io = m * (r @ r * np.eye(3) - np.outer(r, r))
    np.testing.assert_allclose(got, [*Io[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]], *(m * r), m], atol=1e-15)


# ---------------------------------------------------------------------------- frame mapping
def _rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _origin(el):
    """4x4 of a URDF <origin> (rpy: R = Rz(y) Ry(p) Rx(r))."""
    o = el.find("origin")
    xyz = np.array([float(v) for v in o.get("xyz", "0 0 0").split()])
    r, p, y = (float(v) for v in o.get("rpy", "0 0 0").split())
    T = np.eye(4)
    T[:3, :3] = _rot([0, 0, 1], y) @ _rot([0, 1, 0], p) @ _rot([1, 0, 0], r)
    T[:3, 3] = xyz
    return T


def _set_origin(el, T):
    from scipy.spatial.transform import Rotation

    o = el.find("origin")
    o.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
    o.set("rpy", " ".join(repr(float(v)) for v in Rotation.from_matrix(T[:3, :3]).as_euler("xyz")))


def _shifted_urdf(shifts: dict) -> str:
    """The bundled UR10e with joint J's frame moved by S = (rotation `angle` about its axis,
    translation `d` m along it), {joint name: (d, angle)}: the joint's origin becomes T S, the
    origins of everything on its link (inertial, child joints) S^-1 T, so the arm is the same."""
    root = ET.parse(UR10E_URDF).getroot()
    links = {ln.get("name"): ln for ln in root.iter("link")}
    for name, (d, angle) in shifts.items():
        j = next(x for x in root.iter("joint") if x.get("name") == name)
        a = np.array([float(v) for v in j.find("axis").get("xyz").split()])
        S = np.eye(4)
        S[:3, :3], S[:3, 3] = _rot(a, angle), d * a
        _set_origin(j, _origin(j) @ S)
        child = j.find("child").get("link")
        Si = np.linalg.inv(S)
        inertial = links[child].find("inertial")
        _set_origin(inertial, Si @ _origin(inertial))
        for k in root.iter("joint"):
            if k.find("parent").get("link") == child:
                _set_origin(k, Si @ _origin(k))
    return ET.tostring(root, encoding="unicode")


SHIFTS = {"shoulder_lift_joint": (0.07, 0.9), "elbow_joint": (-0.05, -2.3), "wrist_2_joint": (0.03, 0.4),
          "wrist_3_joint": (0.02, 1.7)}


def test_frame_map_of_shifted_frames_gives_the_same_dynamics(tmp_path):
    src = Robot.from_urdf_string(_shifted_urdf(SHIFTS), source="shifted", name="shifted")
    tgt = ur10e()
    fm = joint_frame_map(src, tgt)
    names = tgt.joint_names
    for i, name in enumerate(names):
        d, angle = SHIFTS.get(name, (0.0, 0.0))
        assert fm.origin_offsets[i] == pytest.approx(abs(d), abs=1e-12)
        assert fm.rotation_angles[i] == pytest.approx(abs(angle), abs=1e-7)
        assert fm.axis_offsets[i] < 1e-12  # the same axis line
    # the URDF's own inertials (moved by S^-1 in the XML, parsed by Pinocchio) map onto the original's
    np.testing.assert_allclose(fm.apply(src.parameters.vector), tgt.parameters.vector, rtol=0, atol=1e-12)
    # any parameter vector, physical or not: the same torques (RNEA in the core) on random states
    rng = np.random.default_rng(3)
    pi_src = src.parameters.vector + 0.3 * rng.standard_normal(src.parameters.vector.size)
    pi_src[9::14] = np.abs(pi_src[9::14]) + 0.5  # masses > 0 (a massless link cannot carry h)
    q, qd, qdd = _random_states(6, 200, 4)
    tau_src = src.with_parameters(pi_src).inverse_dynamics(q, qd, qdd)
    tau_tgt = tgt.with_parameters(fm.apply(pi_src)).inverse_dynamics(q, qd, qdd)
    assert np.abs(tau_src).max() > 10
    np.testing.assert_allclose(tau_tgt, tau_src, rtol=0, atol=1e-9)
    # the base parameters agree too
    b = compute_base_parameters(tgt)
    Wt = tgt.regressor(q, qd, qdd)
    np.testing.assert_allclose(Wt @ fm.apply(pi_src), tau_src.reshape(-1), atol=1e-9)
    assert b.to_base(fm.apply(pi_src)).size == b.to_base(tgt.parameters.vector).size


def test_frame_map_refuses_a_different_or_reversed_axis(tmp_path):
    tgt = ur10e()
    for axis in ("0 0 1", "0 -1 0"):
        root = ET.parse(UR10E_URDF).getroot()
        next(j for j in root.iter("joint") if j.get("name") == "wrist_3_joint").find("axis").set("xyz", axis)
        src = Robot.from_urdf_string(ET.tostring(root, encoding="unicode"), source="bad", name="bad")
        with pytest.raises(ModelError, match=r"joint 6 \('wrist_3_joint'\).*expected the same axis direction"):
            joint_frame_map(src, tgt)
    # through the command: an InputError naming the frames file, nothing written
    path = tmp_path / "bad.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    table = _paper_like_table(tmp_path)
    msg = _cli_error("import-params", "--table", table, "--format", "paper-ur10e", "--frames", path,
                     "--out", tmp_path / "m.json")
    assert msg.startswith(str(path)) and "wrist_3_joint" in msg
    assert not (tmp_path / "m.json").exists()


# ---------------------------------------------------------------------------- csv
def test_csv_round_trip_is_exact(tmp_path):
    r = ur10e()
    pi, K = ur10e_paper_parameters(), UR10E_PAPER_DRIVE_GAINS
    table = write_parameter_csv(tmp_path / "truth.csv", pi, K)
    res = _cli("import-params", "--table", table, "--format", "csv", "--out", tmp_path / "m.json", "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["max_origin_offset"] is None and summary["friction_sign"] == "exact"
    m = IdentifiedModel.from_json(tmp_path / "m.json")
    assert np.array_equal(m.standard, pi) and np.array_equal(m.drive_gains, K)
    b = compute_base_parameters(r)
    assert np.array_equal(m.base, b.to_base(pi))
    assert m.method == "imported" and m.meta["source"]["format"] == "csv"
    assert (m.friction_sign, m.friction_sign_velocity) == ("exact", 0.0)
    # without K, any column order, a named sign
    cols = ["fo", "fc", "fv", "J", "m", "hz", "hy", "hx", "Izz", "Iyz", "Iyy", "Ixz", "Ixy", "Ixx"]
    blocks = pi.reshape(6, 14)
    order = [13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0]
    (tmp_path / "rev.csv").write_text(",".join(cols) + "\n" + "\n".join(
        ",".join(repr(float(x)) for x in row[order]) for row in blocks) + "\n")
    res = _cli("import-params", "--table", tmp_path / "rev.csv", "--format", "csv", "--out", tmp_path / "m2.json",
               "--friction-sign", "smooth", "--sign-velocity", "0.01")
    assert res.exit_code == 0, res.stderr
    m2 = IdentifiedModel.from_json(tmp_path / "m2.json")
    assert np.array_equal(m2.standard, pi) and m2.drive_gains is None
    assert (m2.friction_sign, m2.friction_sign_velocity) == ("smooth", 0.01)
    # the output is never replaced without --overwrite
    before = (tmp_path / "m.json").read_bytes()
    msg = _cli_error("import-params", "--table", table, "--format", "csv", "--out", tmp_path / "m.json")
    assert "m.json" in msg and "overwrite" in msg
    assert (tmp_path / "m.json").read_bytes() == before


def _csv(tmp_path, text, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_errors_name_file_row_and_column(tmp_path):
    pi = ur10e_paper_parameters().reshape(6, 14)
    head = "Ixx,Ixy,Ixz,Iyy,Iyz,Izz,hx,hy,hz,m,J,fv,fc,fo"
    rows = [",".join(repr(float(x)) for x in b) for b in pi]
    cases = [
        ("\n".join([head, *rows[:5]]), r"bad\.csv: 5 joint row\(s\) \(missing joints\); expected 6"),
        ("\n".join([head, *rows, rows[0]]), r"bad\.csv: row 7: 7 joint row\(s\) \(extra joints\); expected 6"),
        ("\n".join([head, rows[0], rows[1], rows[2] + ",1.0", *rows[3:]]), r"bad\.csv: row 3: 15 fields; expected 14"),
        ("\n".join([head, rows[0], rows[1].replace(rows[1].split(",")[12], "nan", 1), *rows[2:]]),
         r"bad\.csv: row 2, column 'fc': 'nan' is not finite"),
        ("\n".join([head, rows[0].replace(rows[0].split(",")[9], "heavy", 1), *rows[1:]]),
         r"bad\.csv: row 1, column 'm': 'heavy' is not a number"),
        ("\n".join([head.replace(",J,", ",Ia,"), *rows]), r"bad\.csv: column 'Ia': header column 11 is 'Ia'"),
        ("\n".join([head.replace(",fo", ""), *[r.rsplit(",", 1)[0] for r in rows]]),
         r"bad\.csv: header lacks the column\(s\) fo"),
        ("\n".join([head + ",K", *[r + ",0" for r in rows]]), r"bad\.csv: row 1, column 'K': drive gain 0"),
        ("", r"bad\.csv: empty file"),
    ]
    for text, pattern in cases:
        with pytest.raises(InputError, match=pattern):
            read_parameter_csv(_csv(tmp_path, text + "\n"), 6)
    with pytest.raises(InputError, match=r"nothere\.csv: parameter table not found"):
        read_parameter_csv(tmp_path / "nothere.csv", 6)
    # through the command: one line, exit 2
    msg = _cli_error("import-params", "--table", _csv(tmp_path, cases[3][0]), "--format", "csv",
                     "--out", tmp_path / "m.json")
    assert "bad.csv: row 2, column 'fc'" in msg


# ---------------------------------------------------------------------------- paper-ur10e
def _paper_like_table(tmp_path, edit=None) -> "Path":
    """A file in the layout of the paper's UR10E_parameters.txt, written from the paper's values
    (mbcd.sim.truth), with its Russian header; ``edit(text) -> text`` damages it."""
    def line(name, v):
        return f"{name} = [" + "\t".join(repr(float(x)) for x in np.ravel(v)) + "]"

    text = "\n".join([
        "drvGains - коэффициенты передачи двигателей",
        "pi_rgd - динамические параметры манипулятора", "", "",
        line("drvGains", UR10E_PAPER_DRIVE_GAINS), "", line("pi_drvs", UR10E_PAPER_ROTOR_INERTIA), "",
        line("pi_frcn", UR10E_PAPER_FRICTION), "", line("pi_rgd", UR10E_PAPER_RIGID_BODY), ""])
    if edit is not None:
        text = edit(text)
    p = tmp_path / "UR10E_parameters.txt"
    p.write_text(text, encoding="utf-8")
    return p


def test_paper_reader_and_its_errors(tmp_path):
    t = read_paper_ur10e(_paper_like_table(tmp_path))
    assert np.array_equal(t.standard, ur10e_paper_parameters())
    assert np.array_equal(t.drive_gains, UR10E_PAPER_DRIVE_GAINS)
    cases = [
        (lambda s: re.sub(r"pi_frcn = \[[^\]]*\]", "", s), r"UR10E_parameters\.txt: key 'pi_frcn' is missing; "
                                                          r"expected a line 'pi_frcn = \[ 18 numbers \]'"),
        (lambda s: s.replace("drvGains = [10.0\t", "drvGains = ["),
         r"UR10E_parameters\.txt: line 5: key 'drvGains' has 5 values; expected 6"),
        (lambda s: s.replace("pi_drvs = [0.0\t", "pi_drvs = [zero\t"),
         r"UR10E_parameters\.txt: line 7: key 'pi_drvs', value 1: 'zero' is not a number; expected 6 numbers"),
        (lambda s: s.replace("pi_drvs = [0.0\t", "pi_drvs = [NaN\t"), r"key 'pi_drvs', value 1: 'NaN' is not finite"),
        (lambda s: s + "\npi_drvs = [1 2 3 4 5 6]\n", r"key 'pi_drvs' is given twice \(lines 7 and 13\)"),
        (lambda s: s.replace("]", "", 1), r"line 5: key 'drvGains': its '\[' is never closed"),
    ]
    for edit, pattern in cases:
        with pytest.raises(InputError, match=pattern):
            read_paper_ur10e(_paper_like_table(tmp_path, edit))
    # the frames: neither --frames nor ur10e.urdf next to the table
    table = _paper_like_table(tmp_path)
    msg = _cli_error("import-params", "--table", table, "--format", "paper-ur10e", "--out", tmp_path / "m.json")
    assert msg.startswith(str(table)) and str(tmp_path / "ur10e.urdf") in msg and "--frames" in msg
    msg = _cli_error("import-params", "--table", table, "--format", "paper-ur10e", "--frames", tmp_path / "no.urdf",
                     "--out", tmp_path / "m.json")
    assert "no.urdf" in msg and "not found" in msg
    msg = _cli_error("import-params", "--table", tmp_path / "none.txt", "--format", "paper-ur10e",
                     "--out", tmp_path / "m.json")
    assert msg == f"{tmp_path / 'none.txt'}: parameter table not found"
    msg = _cli_error("import-params", "--table", table, "--format", "matlab", "--out", tmp_path / "m.json")
    assert "expected one of paper-ur10e, csv" in msg
    assert not (tmp_path / "m.json").exists()
    # into the bundled frames from the bundled URDF itself: nothing moves
    r = _cli("import-params", "--table", table, "--format", "paper-ur10e", "--frames", UR10E_URDF,
             "--out", tmp_path / "m.json", "--json")
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["max_origin_offset"] == 0.0
    assert np.allclose(IdentifiedModel.from_json(tmp_path / "m.json").standard, ur10e_paper_parameters(),
                       rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- the paper's own file
needs_shared = pytest.mark.skipif(not (UR10E_DATA / "UR10E_parameters.txt").is_file(),
                                  reason=f"{UR10E_DATA} not found: the paper's parameter file and logs are needed")


@needs_shared
def test_paper_file_frames_and_rms_on_50sec_12harm(tmp_path):
    """The paper's parameters, imported from its file into the bundled UR10e's frames, give the
    paper's own RMS on 50sec_12harm rows 355-5074, raw current, through `mbcd validate`."""
    table = UR10E_DATA / "UR10E_parameters.txt"
    t = read_paper_ur10e(table)
    assert np.array_equal(t.standard, ur10e_paper_parameters())  # the constants of sim.truth, as printed
    out = tmp_path / "paper.json"
    r = _cli("import-params", "--robot", "ur10e", "--table", table, "--format", "paper-ur10e", "--out", out, "--json")
    assert r.exit_code == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["frames"] == str(UR10E_DATA / "ur10e.urdf") and s["friction_sign"] == "exact"
    # the frame offsets: the distances between the two URDFs' joint origins at q = 0 (world
    # positions of the joint frames, a path independent of the map), same orientations
    src, tgt = Robot.from_urdf(UR10E_DATA / "ur10e.urdf"), ur10e()
    q0 = np.zeros(6)
    ref = [np.linalg.norm(src.frame_position(q0, n) - tgt.frame_position(q0, n)) for n in tgt.joint_names]
    fm = s["frame_map"]
    np.testing.assert_allclose(fm["origin_offsets"], ref, atol=1e-12)
    # the largest: the elbow's, 0.3 mm from the shoulder height (0.181 vs 0.1807 m) and 0.3 mm from
    # the upper arm (0.613 vs 0.6127 m), which is horizontal at q = 0
    assert s["max_origin_offset"] == pytest.approx(np.hypot(0.181 - 0.1807, 0.613 - 0.6127), abs=1e-9)
    assert fm["max_origin_offset_joint"] == 3 and max(fm["rotation_angles"]) < 1e-10  # the 1.57079632679 rpy
    data = UR10E_DATA / "identification_data" / "ur-20_02_12-50sec_12harm.csv"
    r = _cli("validate", "--model", out, "--data", data, "--format", "ur31", "--rows", "355:5074",
             "--current", "raw", "--json")
    assert r.exit_code == 0, r.stderr
    rms = np.array(json.loads(r.stdout)["rms"])
    print("RMS 50sec_12harm rows 355-5074", rms.round(3).tolist(), "paper", PAPER_RMS_50.tolist())
    np.testing.assert_allclose(rms, PAPER_RMS_50, rtol=0, atol=0.02)  # measured within 0.006
    # the sign: the paper's regressor uses sign(qd); tanh(qd / 0.002) (mbcd's fitting default) is
    # 0.07 N*m off on joint 2
    smooth = tmp_path / "smooth.json"
    _cli("import-params", "--table", table, "--format", "paper-ur10e", "--out", smooth, "--friction-sign", "smooth")
    r = _cli("validate", "--model", smooth, "--data", f"{data}@355:5074", "--format", "ur31", "--json")
    assert np.abs(np.array(json.loads(r.stdout)["rms"]) - PAPER_RMS_50).max() > 0.05
    # against the sim truth's constants used as given in the bundled frames: the mapped standard
    # vector moves by at most 2.4e-3 (link 2's hx, kg*m = 7.9 kg * 0.3 mm); on the run the torques
    # differ by RMS <= 0.021 N*m per joint (joint 2), far below the fit's RMS
    from mbcd.identification import process
    from mbcd.io import read_ur31

    m = IdentifiedModel.from_json(out)
    given = ur10e().with_parameters(ur10e_paper_parameters())
    given.set_friction_sign("exact")
    d = np.abs(m.standard - ur10e_paper_parameters())
    assert 1e-3 < d.max() < 3e-3
    log = read_ur31(data, rows="355:5074")
    pr = process(log.t, log.q, log.qd, log.current)
    diff = m.robot().inverse_dynamics(pr.q, pr.qd, pr.qdd) - given.inverse_dynamics(pr.q, pr.qd, pr.qdd)
    diff_rms = np.sqrt((diff ** 2).mean(axis=0))
    print("torque difference to the constants as given, RMS", diff_rms.round(4).tolist())
    assert 0.01 < diff_rms.max() < 0.03
