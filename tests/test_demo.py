"""The demo (``mbcd demo``): the paper's roadmap end to end on the virtual UR10e.

A reduced configuration runs in the default suite: detections must come after the true
onsets (from the simulator's contact flag) with a bounded delay, no false alarm before
the onset nor on the held-out collision-free run, and the report's figures must be real
PNGs. The report is rendered in headless Chromium (skipped when Chromium is absent). The
full ``mbcd demo`` CLI runs in one slow test."""
from __future__ import annotations

import base64
import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TOP_KEYS = {"config", "excitation", "drive_gains", "identification", "validation", "observers", "detection",
            "timings_s"}
PAPER_KINDS = {"momentum", "ndob", "smo", "kalman", "fdyn"}  # the paper's Table 3 rows


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    from mbcd.demo import DemoConfig, run_demo, write_report

    out = tmp_path_factory.mktemp("demo")
    # reduced: short optimisation, fewer and shorter collision-free runs than the real demo
    cfg = DemoConfig(out=out, excitation_budget=3.0, free_runs=4, free_duration=30.0, heldout_duration=20.0)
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


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


def test_report_renders_in_headless_chromium(demo, tmp_path):
    from PIL import Image

    exe = _chromium()
    if exe is None:
        pytest.skip("Chromium is not installed (apt-get install chromium): cannot render report.html")
    _, _, path, _ = demo
    shot = tmp_path / "report.png"
    proc = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
                           "--window-size=1200,2000", "--hide-scrollbars", path.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert shot.exists(), proc.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("L"), float)
    assert img.shape == (2000, 1200)
    assert img.std() > 20.0, "screenshot looks blank"
    # text, tables and at least one figure: a good share of the page is not white
    assert (img < 200).mean() > 0.02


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
