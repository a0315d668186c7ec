"""The demo (``mbcd demo``): the paper's roadmap end to end on the virtual UR10e.

A reduced configuration runs in the default suite: detections must come after the true
onsets (from the simulator's contact flag) with a bounded delay, no false alarm before
the onset nor on the held-out collision-free run, and the report's figures must be real
PNGs. Its identification is held to issue 4's virtual-robot criteria (drive gains within
2 %, validation RMS within 1.2 times the injected torque noise, SDP consistent) and a second
run with the same seed must give the same numbers (the excitation search has an evaluation
budget, not a wall-time one). The report is rendered in headless Chromium (skipped when
Chromium is absent). The full ``mbcd demo`` CLI runs in one slow test."""
from __future__ import annotations

import base64
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_not_blank

REPO = Path(__file__).resolve().parents[1]
TOP_KEYS = {"config", "excitation", "drive_gains", "identification", "validation", "observers", "detection",
            "timings_s"}
PAPER_KINDS = {"momentum", "ndob", "smo", "kalman", "fdyn"}  # the paper's Table 3 rows


def _reduced(out):
    from mbcd.demo import DemoConfig

    # reduced: short optimisation (60 L-BFGS-B iterations per stage), fewer and shorter
    # collision-free runs than the real demo
    return DemoConfig(out=out, excitation_iterations=(60, 60, 60), free_runs=4, free_duration=30.0,
                      heldout_duration=20.0)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    from mbcd.demo import run_demo, write_report

    out = tmp_path_factory.mktemp("demo")
    cfg = _reduced(out)
    stages = []
    result = run_demo(cfg, progress=lambda stage, frac: stages.append((stage, frac)))
    path = write_report(result, out)
    return cfg, result, path, stages


def test_demo_detects_after_true_onsets_without_false_alarms(demo):
    from mbcd.demo import HARD_NAME, MULTI_NAME, OBSERVERS, PUSH_NAME

    cfg, result, path, stages = demo
    s = result["summary"]
    assert TOP_KEYS <= set(s)
    d = s["detection"]
    assert d["fit"]["runs"] == 4 and d["fit"]["duration_s"] == pytest.approx(4 * 30.0, abs=0.01)
    # fit, held-out and collision runs are different trajectories (different seeds)
    assert d["heldout"]["seed"] not in d["fit"]["seeds"]
    assert set(d["collisions"]) == {PUSH_NAME, HARD_NAME}
    names = set(OBSERVERS) | {MULTI_NAME}
    push = d["collisions"][PUSH_NAME]
    # the push was requested at t = 6.0 s: the simulator's flag starts at the next 1 kHz sample
    assert 6.0 <= push["true_onset"] <= 6.0 + 2e-3
    for rname, c in d["collisions"].items():
        assert set(c["observers"]) == names
        for oname, r in c["observers"].items():
            assert r["detected"], (rname, oname)
            assert r["time"] >= c["true_onset"], (rname, oname)
            # >= min_duration samples after the onset, and well within the bound
            assert cfg.min_duration * 1e-3 - 1e-9 <= r["delay_ms"] * 1e-3 <= 0.2, (rname, oname, r["delay_ms"])
            assert r["false_alarms_before_onset"] == 0, (rname, oname)
            # any other event comes after the contact (the release of an arm held by the box)
            assert r["false_alarms"] == len(r["events_after_contact"]), (rname, oname)
            assert all(x > c["end"] for x in r["events_after_contact"]), (rname, oname)
            if rname == PUSH_NAME:
                assert r["false_alarms"] == 0, oname
            jd = {int(j): v for j, v in r["joint_delay_ms"].items() if v is not None}
            assert r["first_joint"] in jd and jd[r["first_joint"]] == pytest.approx(r["delay_ms"])
        # the joint that fired first really feels the contact: |tau_ext| of the sim is large there
        j = c["observers"]["momentum L=30"]["first_joint"] - 1
        assert c["max_abs_tau_ext"][j] > 10.0
    for oname in names:
        assert d["heldout"]["false_alarms"][oname]["false_alarms"] == 0, oname
    assert d["all_ok"] is True
    # a hard collision (stiff box) is detected much faster than a 0.2 s-rise push
    hard = d["collisions"][HARD_NAME]["observers"]["momentum L=30"]["delay_ms"]
    soft = push["observers"]["momentum L=30"]["delay_ms"]
    assert hard < soft
    # Table 3 on this machine: every paper observer timed
    kinds = {o["kind"] for o in s["observers"].values()}
    assert PAPER_KINDS <= kinds
    assert all(o["us_per_sample"] > 0 for o in s["observers"].values())
    # one progress bar per stage, each completed
    done = {st for st, f in stages if f >= 1.0}
    assert {"excitation", "simulation", "observers", "detection"} <= done


def test_demo_identification_meets_issue4_on_the_virtual_robot(demo):
    """Drive gains within 2 %, validation RMS within 1.2 sigma of the injected torque noise
    (and not below 0.9 sigma: nothing beats the noise it is measured against), the SDP
    consistent (eq. 8) where the OLS standard vector is not, both solvers optimal."""
    _, result, _, _ = demo
    s = result["summary"]
    assert not s.get("warnings"), s.get("warnings")
    assert s["excitation"]["limits_ok"] and not s["excitation"]["budget"]["time_cap_hit"]
    assert s["excitation"]["cond"] < 0.05 * s["excitation"]["initial_cond"]
    assert all(v == 0 for v in s["config"]["saturated_samples"].values())
    dg = s["drive_gains"]
    np.testing.assert_allclose(dg["estimated"], dg["true"], rtol=0.02)
    assert max(dg["methods"]["ols"]["relative_error"]) < 0.02  # OLS too, with the truth's friction sign
    v = s["validation"]
    noise = np.asarray(v["injected_torque_noise"])
    for m in ("ols", "sdp"):
        ident = s["identification"][m]
        assert ident["status"] == "ok" and ident["solver_status"] == "optimal", ident
        rms = np.asarray(v[m]["rms"])
        assert (rms <= 1.2 * noise).all() and (rms >= 0.9 * noise).all(), (m, rms / noise)
        # the floor: the truth's own model on the same data, which the identified one nearly reaches
        assert (rms <= 1.05 * np.asarray(v["truth_model_rms"])).all(), (m, rms, v["truth_model_rms"])
        bp = ident["base_parameters"]
        assert bp["n"] == s["excitation"]["n_base_parameters"] and bp["n_relative_std_below_1pct"] >= 15
    assert not s["identification"]["sdp"]["warnings"]
    assert min(s["identification"]["sdp"]["lmi_min_eigenvalue"]) >= -1e-8
    assert min(s["identification"]["ols"]["lmi_min_eigenvalue"]) < -1e-3  # nominal dependent part
    # with velocity noise the residual grows on the joints with a large Kd, and the truth's own
    # model has the same residual: it is the controller's noise torque, not a model error
    vc = v["velocity_noise_check"]
    j2 = int(np.argmax(vc["kd"]))
    assert vc["rms"][j2] > 3 * noise[j2]
    np.testing.assert_allclose(vc["rms"], vc["truth_model_rms"], rtol=0.02)
    assert vc["truth_model_rms"][j2] >= 0.9 * np.hypot(noise[j2], vc["controller_torque_noise"][j2])


def _numbers(result):
    """Everything the demo computes except wall times: cond, trajectory, gains, parameters,
    validation RMS, thresholds, detection times and per-joint delays."""
    s = result["summary"]
    obs = {k: {kk: vv for kk, vv in d.items() if kk != "us_per_sample"} for k, d in s["observers"].items()}
    exc = {k: v for k, v in s["excitation"].items() if k != "seconds"}
    return {"excitation": exc, "trajectory": result["figures"]["excitation"][1],
            "drive_gains": s["drive_gains"], "standard": {m: mo.standard for m, mo in result["models"].items()},
            "validation": s["validation"], "observers": obs, "detection": s["detection"]}


def test_demo_is_reproducible(demo, tmp_path):
    from mbcd.demo import run_demo

    cfg, first, _, _ = demo
    second = run_demo(_reduced(tmp_path))
    a, b = _numbers(first), _numbers(second)
    assert a["excitation"] == b["excitation"]
    np.testing.assert_array_equal(a["trajectory"], b["trajectory"])
    for m in a["standard"]:
        np.testing.assert_allclose(a["standard"][m], b["standard"][m], rtol=1e-9, atol=1e-12, err_msg=m)
    assert json.dumps(a["drive_gains"]) == json.dumps(b["drive_gains"])
    np.testing.assert_allclose(json.loads(json.dumps(a["validation"]))["sdp"]["rms"], b["validation"]["sdp"]["rms"],
                               rtol=1e-9)
    assert a["observers"] == b["observers"]
    # detection times, delays, first joints and false alarms: equal, not just close
    assert json.dumps(a["detection"], sort_keys=True) == json.dumps(b["detection"], sort_keys=True)


def test_excitation_time_cap_is_reported_when_hit():
    """The wall-time cap is only a safety net: when it stops the search, the summary and a
    warning say so (the result then depends on the machine), and the trajectory still meets
    every limit at 1 kHz."""
    from mbcd.demo import DemoConfig, design_excitation
    from mbcd.identification import compute_base_parameters
    from mbcd.robots import ur10e

    robot = ur10e()
    base = compute_base_parameters(robot)
    # the full stages take several seconds; 1 s of wall time cannot finish them
    exc, summ, warn = design_excitation(DemoConfig(excitation_time_cap=1.0), robot, base)
    assert summ["budget"]["time_cap_hit"] is True
    assert summ["budget"]["stages_completed"] < 3
    assert len(warn) == 1 and "safety net" in warn[0] and "1 s" in warn[0]
    assert summ["limits_ok"] and summ["cond"] < summ["initial_cond"]


def _pngs(html: str) -> list[bytes]:
    return [base64.b64decode(b) for b in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)]


def test_demo_report_files_and_figures(demo):
    from PIL import Image

    cfg, result, path, _ = demo
    assert path == cfg.out / "report.html" and path.exists()
    html = path.read_text()
    s = json.loads((cfg.out / "summary.json").read_text())
    assert s["detection"]["all_ok"] is True
    assert "Table 3" in html and "Tables 4 and 5" in html
    pngs = _pngs(html)
    # excitation, validation torques, observer estimates, one detection figure per collision run
    assert len(pngs) >= 5
    for png in pngs:
        assert png.startswith(b"\x89PNG")
        img = np.asarray(Image.open(io.BytesIO(png)).convert("L"), float)
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert img.std() > 5.0  # something drawn, not a blank canvas
    for m in ("ols", "sdp"):
        if s["identification"][m]["status"] == "ok":
            assert (cfg.out / f"model_{m}.json").exists()


def test_report_renders_in_headless_chromium(demo, tmp_path, screenshot):
    _, _, path, _ = demo
    assert_not_blank(screenshot(path, tmp_path / "report.png"))


@pytest.mark.slow
def test_mbcd_demo_cli(tmp_path):
    exe = Path(sys.executable).parent / "mbcd"
    out = tmp_path / "demo"
    proc = subprocess.run([str(exe), "demo", "--out", str(out)], capture_output=True, text=True, timeout=600,
                          env={"COLUMNS": "120", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "mbcd demo summary" in proc.stdout and "true onset" in proc.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["detection"]["all_ok"] is True
    assert s["detection"]["fit"]["runs"] == 8
    assert len(_pngs((out / "report.html").read_text())) >= 5
