"""`mbcd report` (issue 16): an HTML report of a model on the user's runs.

Simulated 250 Hz UR10e logs (mbcd.sim): two 6 s collision-free point-to-point runs and one with a
100 N push at 4 s. Models: the virtual robot's truth (model.json), the nominal URDF parameters
(nominal.json) and the truth with link 3's Ixx made negative (bad.json, violates eq. 8). The
report's numbers are checked against independent paths: `mbcd validate --json` and
`mbcd detect --json` on the same rows, eq. 8 from the pseudo-inertia, eq. 1's friction by hand.
A real-data test runs the report on the paper's UR10e logs (skipped without ../shared)."""
from __future__ import annotations

import base64
import io
import json
import re

import numpy as np
import pytest

from test_cli_detect import mbcd
from test_cli_detect import one_line_error as _one_line_error
from conftest import assert_not_blank

pytest.importorskip("mujoco")

RATE, DURATION, ONSET = 250.0, 6.0, 4.0
K_TABLE2 = "10.0,10.6956,8.4566,9.0029,9.4800,10.1232"
PAPER_RMS_50SEC = [2.78, 3.63, 1.40, 0.50, 0.59, 0.42]  # issue 16: the paper's parameters, rows 355-5074


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    from mbcd.identification import compute_base_parameters
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e
    from mbcd.sim import Push, default_truth, simulate

    d = tmp_path_factory.mktemp("report_cli")
    r = ur10e()
    truth = default_truth(r)
    b = compute_base_parameters(r)

    def save(name, pi, method):
        IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, drive_gains=truth.drive_gains,
                        friction_sign_velocity=truth.sign_velocity, method=method).to_json(d / name)

    pi = truth.robot.parameters.vector.copy()
    save("model.json", pi, "truth")
    save("nominal.json", r.parameters.vector.copy(), "nominal")
    bad = pi.copy()
    bad[2 * 14 + 0] = -1.0  # Ixx of link 3: its pseudo-inertia is no longer positive semidefinite
    save("bad.json", bad, "bad")
    for name, seed, coll in (("free1", 1, []), ("free2", 2, []),
                             ("hit", 1, [Push(t=ONSET, link=4, force=100.0, rise=0.2)])):
        log = simulate(r, preset="ptp", duration=DURATION, rate=RATE, seed=seed, collisions=coll).log
        write_log(log, d / f"{name}.csv")
    mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "momentum", "--gain", 30,
         "--data", d / "free1.csv", d / "free2.csv", "--out", d / "thr.json")
    return d


def _pngs(html: str) -> list[bytes]:
    return [base64.b64decode(b) for b in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)]


@pytest.fixture(scope="module")
def full(d):
    """The report with --compare and --thresholds on a row range of the push run and a whole run."""
    runs = (f"{d / 'hit.csv'}@51:1400", str(d / "free2.csv"))
    p = mbcd("report", "--model", d / "model.json", "--data", *runs, "--compare", d / "nominal.json",
             "--compare", d / "bad.json", "--thresholds", d / "thr.json", "--out", d / "rep", "--json")
    return runs, json.loads(p.stdout)


def test_rms_per_joint_is_what_validate_prints(d, full):
    runs, s = full
    assert [r["data"] for r in s["runs"]] == list(runs)
    assert json.loads((d / "rep" / "summary.json").read_text()) == s
    for r, spec in zip(s["runs"], runs):
        assert [m["model"] for m in r["models"]] == ["model", "nominal", "bad"]  # a row per model
        for m, name in zip(r["models"], ("model.json", "nominal.json", "bad.json")):
            v = json.loads(mbcd("validate", "--model", d / name, "--data", spec, "--json").stdout)
            np.testing.assert_allclose(m["rms"], v["rms"], rtol=1e-12, atol=0)
            np.testing.assert_allclose(m["relative_error"], v["relative_error"], rtol=1e-12, atol=0)
        assert r["rms"] == r["models"][0]["rms"] and r["current"] == "raw"
        # each compared model has its own RMS: the nominal URDF fits the virtual robot worse than its truth
        assert np.mean(r["models"][1]["rms"]) > 1.5 * np.mean(r["models"][0]["rms"])
    v = json.loads(mbcd("validate", "--model", d / "model.json", "--data", runs[0], "--json").stdout)
    assert s["runs"][0]["samples"] == v["samples"] == 1400 - 51 + 1


def test_lmi_eigenvalues_of_eq8(full, d):
    from mbcd.identification.model import IdentifiedModel
    from mbcd.model.parameters import pseudo_inertia

    _, s = full
    for m, name in zip(s["models"], ("model.json", "nominal.json", "bad.json")):
        pi = IdentifiedModel.from_json(d / name).standard.reshape(6, 14)
        ref = [np.linalg.eigvalsh(pseudo_inertia(row[:10])).min() for row in pi]
        np.testing.assert_allclose(m["lmi_min_eigenvalues"], ref, rtol=1e-9, atol=1e-12)
    assert s["models"][0]["physically_consistent"] is True
    assert s["models"][2]["physically_consistent"] is False and s["models"][2]["lmi_min_eigenvalues"][2] < 0
    html = (d / "rep" / "report.html").read_text()
    assert "bad: not physically consistent: negative eigenvalue on link(s) 3." in html
    assert "model: physically consistent" in html


def test_events_are_those_mbcd_detect_finds(d, full):
    runs, s = full
    for r, spec in zip(s["runs"], runs):
        ref = json.loads(mbcd("detect", "--thresholds", d / "thr.json", "--model", d / "model.json",
                              "--data", spec, "--json", ).stdout)
        assert r["detection"] == ref
    hit = s["runs"][0]["detection"]
    assert hit["detected"] and ONSET < hit["first_time"] <= ONSET + 0.3
    assert s["runs"][1]["detection"]["detected"] is False
    html = (d / "rep" / "report.html").read_text()
    assert f"collision detected at t = {hit['first_time']:.4f} s" in html and "no collision detected" in html
    ev = hit["events"][0]  # the event's row: its time and its 1-based joints, as mbcd detect prints them
    assert f"<td>1</td><td>{ev['time']:.4g}</td><td>{' '.join(map(str, ev['joints']))}</td>" in html


def test_html_embeds_every_figure(d, full):
    from PIL import Image

    _, s = full
    pngs = _pngs((d / "rep" / "report.html").read_text())
    # per run: torque, residual, detection; one friction figure
    assert len(pngs) == s["figures"] == 2 * 3 + 1
    for png in pngs:
        img = np.asarray(Image.open(io.BytesIO(png)).convert("L"), float)
        assert min(img.shape) > 200 and img.std() > 10.0  # drawn, not blank


def test_friction_curves_are_eq1_over_the_runs_velocities(d):
    from mbcd.io import read_log
    from mbcd.workflow.report import compute_report

    res = compute_report(d / "model.json", [str(d / "free1.csv"), str(d / "free2.csv")])
    qd = np.concatenate([read_log(d / f).qd for f in ("free1.csv", "free2.csv")])
    g = res.friction_qd
    np.testing.assert_array_equal(g.min(axis=0), qd.min(axis=0))
    np.testing.assert_array_equal(g.max(axis=0), qd.max(axis=0))
    f = res.models[0].friction_parameters()
    v = res.models[0].model.friction_sign_velocity
    ref = np.array(f["fv"]) * g + np.array(f["fc"]) * np.tanh(g / v) + np.array(f["fo"])  # eq. 1, smooth sign
    np.testing.assert_allclose(res.friction["model"], ref, rtol=1e-9, atol=1e-9)


def test_refuses_an_existing_report_without_overwrite(d):
    out = d / "again"
    args = ("report", "--model", d / "model.json", "--data", f"{d / 'free1.csv'}@1:500", "--out", out)
    mbcd(*args)
    before = (out / "report.html").read_bytes()
    _one_line_error(mbcd(*args, check=False), "report.html", "overwrite")
    assert (out / "report.html").read_bytes() == before
    text = mbcd(*args, "--overwrite").stdout
    assert "wrote" in text and "report.html" in text


def test_missing_files_are_one_line_errors(d, tmp_path):
    out = tmp_path / "r"
    base = ("report", "--out", out)
    _one_line_error(mbcd(*base, "--model", d / "model.json", "--data", tmp_path / "nothere.csv", check=False),
                    "nothere.csv")
    _one_line_error(mbcd(*base, "--model", tmp_path / "nomodel.json", "--data", d / "free1.csv", check=False),
                    "nomodel.json")
    _one_line_error(mbcd(*base, "--model", d / "model.json", "--data", d / "free1.csv", "--compare",
                         tmp_path / "other.json", check=False), "other.json")
    _one_line_error(mbcd(*base, "--model", d / "model.json", "--data", d / "free1.csv", "--thresholds",
                         tmp_path / "thr.json", check=False), "thr.json")
    # `--compare A B`: B is not taken for a run
    _one_line_error(mbcd(*base, "--model", d / "model.json", "--data", d / "free1.csv", "--compare",
                         d / "nominal.json", d / "bad.json", check=False), "bad.json", "--compare")
    assert not (out / "report.html").exists()


def test_report_renders_in_headless_chromium(d, full, tmp_path, screenshot):
    assert_not_blank(screenshot(d / "rep" / "report.html", tmp_path / "report.png"))


def test_report_on_the_real_ur10e(ur10e_data, tmp_path):
    """SDP model by `mbcd identify` on 30sec_12harm rows 635-3510 (Table 2's drive gains), the
    report on 50sec_12harm rows 355-5074: finite RMS, equal to `mbcd validate`'s, near the
    paper's own parameters' RMS on those rows (issue 16). About 9 s (identify included)."""
    I = ur10e_data / "identification_data"
    model = tmp_path / "model.json"
    mbcd("identify", "--format", "ur31", "--data", f"{I / 'ur-20_02_10-30sec_12harm.csv'}@635:3510",
         "--drive-gains", K_TABLE2, "--out", model)
    run = f"{I / 'ur-20_02_12-50sec_12harm.csv'}@355:5074"
    s = json.loads(mbcd("report", "--model", model, "--format", "ur31", "--data", run, "--out", tmp_path / "rep",
                        "--json").stdout)
    rms = np.array(s["runs"][0]["rms"])
    assert np.all(np.isfinite(rms)) and s["runs"][0]["samples"] == 5074 - 355 + 1
    v = json.loads(mbcd("validate", "--model", model, "--format", "ur31", "--data", run, "--json").stdout)
    np.testing.assert_allclose(rms, v["rms"], rtol=1e-12)
    assert np.all(rms < 1.25 * np.array(PAPER_RMS_50SEC)), rms
    assert s["models"][0]["physically_consistent"] is True  # SDP with full consistency (eq. 8)
    assert len(_pngs((tmp_path / "rep" / "report.html").read_text())) == 3
