"""`mbcd thresholds` -> `mbcd detect` through the real entry point (issue #6, CLI and bad input).

Simulated logs (mbcd.sim): collision-free runs for the fit, a run with a 100 N push rising
over 0.2 s for detection; the model JSON is written by the library. Also the real UR10e
31-column logs (`--format ur31`, ur10e_data fixture)."""
from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("mujoco")

ONSET = 6.0  # s, push start in the simulated run
RATE = 500.0


def mbcd(*args, check=True, subprocess_=False):
    """Run the mbcd CLI: in-process through the entry point's ``run`` (fast), or through the installed
    entry point in a subprocess (``subprocess_=True``). Returns an object with ``returncode``,
    ``stdout``, ``stderr`` and ``err`` (stderr with whitespace collapsed: the error console
    wraps long lines)."""
    args = [str(a) for a in args]
    if subprocess_:
        p = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", *args],
                           capture_output=True, text=True)
    else:  # in process through the entry point's run (which maps errors to one line, exit 2)
        import contextlib
        import io

        from mbcd.cli.app import run

        out, err, code = io.StringIO(), io.StringIO(), 0
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                run(args)
            except SystemExit as exc:
                code = exc.code or 0
        p = SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())
    p.err = " ".join(p.stderr.split())
    if check and p.returncode != 0:
        raise AssertionError(f"mbcd {' '.join(args)} failed ({p.returncode}):\n{p.stderr}")
    return p


def one_line_error(p, *needles):
    """``p`` (an mbcd() result) failed with exit 2 and exactly one ``error: ...`` line on stderr
    that contains every needle."""
    assert p.returncode == 2, p.stdout
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    for s in needles:
        assert s in lines[0], lines[0]


@pytest.fixture(scope="module")
def sim_files(tmp_path_factory):
    """model.json (nominal UR10e parameters, written by IdentifiedModel), two collision-free
    runs and one run with a push on link 4 (same trajectory as free1: task-specific bounds)."""
    from mbcd.identification import compute_base_parameters
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e
    from mbcd.sim import Push, simulate

    d = tmp_path_factory.mktemp("cli_detect")
    r = ur10e()
    b = compute_base_parameters(r)
    pi = r.parameters.vector
    IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, method="nominal").to_json(d / "model.json")
    # the same robot with 10 % heavier links: another identified model of the same robot
    pi2 = pi.copy().reshape(6, 14)
    pi2[:, :10] *= 1.1
    pi2 = pi2.reshape(-1)
    IdentifiedModel("ur10e", None, pi2, b.to_base(pi2), b, method="nominal").to_json(d / "model_heavy.json")
    for name, seed, coll in (("free1", 1, []), ("free2", 2, []),
                             ("hit", 1, [Push(t=ONSET, link=4, force=100.0, rise=0.2)])):
        log = simulate(r, preset="ptp", duration=10.0, rate=RATE, seed=seed, collisions=coll).log
        write_log(log, d / f"{name}.csv")
    return d


@pytest.fixture(scope="module")
def thr_json(sim_files):
    d = sim_files
    p = mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "momentum", "--gain", 30,
             "--data", d / "free1.csv", f"{d / 'free2.csv'}@1:4000", "--margin", 0.1,
             "--out", d / "thr.json", "--json", subprocess_=True)
    s = json.loads(p.stdout)
    assert s["runs"] == 2 and s["settling_time"] == pytest.approx(5 / 30.0)
    assert np.all(np.asarray(s["lower"]) < np.asarray(s["upper"]))
    return d / "thr.json"


def test_thresholds_file_records_observer_model_and_rows(sim_files, thr_json):
    d = json.loads(thr_json.read_text())
    assert d["observer"] == {"kind": "momentum", "tuning": {"gain": 30.0}}
    assert d["model"]["robot"] == "ur10e" and d["margin"] == 0.1
    runs = d["fit"]["runs"]
    assert len(runs) == 2 and runs[1]["samples"] == 4000 and runs[0]["samples"] > 4000
    assert runs[0]["source"].endswith("free1.csv")
    # the observed band widened by 10 % of its half-width on each side (margin rule)
    lo, hi = np.array(d["fit"]["observed_min"]), np.array(d["fit"]["observed_max"])
    np.testing.assert_allclose(d["lower"], lo - 0.1 * (hi - lo) / 2, rtol=1e-12)
    np.testing.assert_allclose(d["upper"], hi + 0.1 * (hi - lo) / 2, rtol=1e-12)


def test_detect_json_and_plot_on_push(sim_files, thr_json):
    from mbcd.io import read_log

    d = sim_files
    p = mbcd("detect", "--thresholds", thr_json, "--data", d / "hit.csv", "--json", "--plot", d / "fig.png",
             subprocess_=True)
    out = json.loads(p.stdout)
    assert set(out) == {"detected", "first_time", "joints", "events"}
    assert out["detected"] is True
    assert set(out["joints"]) == {str(j) for j in range(1, 7)}
    log = read_log(d / "hit.csv")
    onset = float(log.t[np.flatnonzero(log.collision)[0]])
    # after the true onset, and within the push's 0.2 s rise plus 5 observer time constants
    assert onset < out["first_time"] <= onset + 0.2 + 5 / 30.0
    ev = out["events"][0]
    assert ev["time"] == out["first_time"] and ev["first_joint"] in ev["joints"]
    for j in ev["joints"]:
        assert out["joints"][str(j)] == out["first_time"]
        # the magnitude is beyond the bound it crossed, on the side the sign says
        assert ev["sign"][str(j)] * (ev["magnitude"][str(j)] - ev["bound"][str(j)]) > 0
    png = (d / "fig.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    # the collision-free fit run: nothing detected
    free = json.loads(mbcd("detect", "--thresholds", thr_json, "--data", d / "free1.csv", "--json").stdout)
    assert free == {"detected": False, "first_time": None, "joints": {str(j): None for j in range(1, 7)},
                    "events": []}
    # an existing plot is not replaced unless asked
    p = mbcd("detect", "--thresholds", thr_json, "--data", d / "hit.csv", "--plot", d / "fig.png", check=False)
    assert p.returncode == 2 and "exists" in p.err and (d / "fig.png").read_bytes() == png


def test_time_varying_scheme_round_trip(sim_files):
    d = sim_files
    mbcd("thresholds", "--model", d / "model.json", "--observer", "momentum", "--gain", 30,
         "--data", d / "free1.csv", "--scheme", "time-varying", "--out", d / "thr_tv.json")
    assert json.loads((d / "thr_tv.json").read_text())["type"] == "time_varying"
    out = json.loads(mbcd("detect", "--thresholds", d / "thr_tv.json", "--data", d / "hit.csv", "--json",
                          "--plot", d / "fig_tv.png").stdout)
    assert out["detected"] and ONSET < out["first_time"] <= ONSET + 0.2 + 5 / 30.0
    assert (d / "fig_tv.png").stat().st_size > 10_000


def test_refuses_thresholds_of_another_model_or_observer(sim_files, thr_json):
    d = sim_files
    p = mbcd("detect", "--thresholds", thr_json, "--model", d / "model_heavy.json", "--data", d / "hit.csv",
             check=False)
    assert p.returncode == 2
    assert "different identified model" in p.err and "thr.json" in p.err
    p = mbcd("detect", "--thresholds", thr_json, "--observer", "ndob", "--beta", 30, "--data", d / "hit.csv",
             check=False)
    assert p.returncode == 2 and "'momentum' observer, not 'ndob'" in p.err
    p = mbcd("detect", "--thresholds", thr_json, "--observer", "momentum", "--gain", 10, "--data",
             d / "hit.csv", check=False)
    assert p.returncode == 2 and "tuning" in p.err
    # another robot: the thresholds say ur10e, the model panda
    t = json.loads(thr_json.read_text())
    t["model"]["robot"] = "panda"
    (d / "thr_panda.json").write_text(json.dumps(t))
    p = mbcd("detect", "--thresholds", d / "thr_panda.json", "--data", d / "hit.csv", check=False)
    assert p.returncode == 2 and "fitted for robot 'panda', not 'ur10e'" in p.err


def test_refuses_run_shorter_than_settling_time(sim_files):
    d = sim_files
    # gain 2/s: settling 2.5 s; rows 1-500 at 500 Hz last 1 s
    p = mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "momentum", "--gain", 2,
             "--data", f"{d / 'free1.csv'}@1:500", "--out", d / "short.json", check=False)
    assert p.returncode == 2
    assert "settling time 2.5 s" in p.err and "free1.csv" in p.err
    assert not (d / "short.json").exists()
    # NDOB: the settling time comes from beta (no time_constant attribute)
    p = mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "ndob", "--beta", 2,
             "--data", f"{d / 'free1.csv'}@1:500", "--out", d / "short.json", check=False)
    assert p.returncode == 2 and "settling time 2.5 s" in p.err


def test_refuses_to_overwrite_thresholds(sim_files, thr_json):
    d = sim_files
    target = d / "thr_copy.json"
    target.write_bytes(thr_json.read_bytes())
    before = target.read_bytes()
    args = ("thresholds", "--scheme", "static", "--model", d / "model.json", "--gain", 20, "--data", d / "free2.csv", "--out", target)
    p = mbcd(*args, check=False)
    assert p.returncode == 2 and "exists" in p.err and "--overwrite" in p.err and "thr_copy.json" in p.err
    assert target.read_bytes() == before
    mbcd(*args, "--overwrite")
    assert json.loads(target.read_text())["observer"]["tuning"] == {"gain": 20.0}


def test_ur31_real_logs(ur10e_data, tmp_path):
    """Real UR10e logs: model identified by the library, thresholds on holds and moving runs
    (the program-end stops left out), a held-out run checked with --format ur31."""
    from mbcd.identification import identify
    from mbcd.io import read_ur31
    from mbcd.robots import ur10e

    K = [10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232]
    I = ur10e_data / "identification_data"
    log = read_ur31(I / "ur-20_02_10-30sec_12harm.csv", rows="635:3510", drive_gains=K)
    model, _ = identify(ur10e(), log, method="sdp", drive_gains=K)
    model.to_json(tmp_path / "model.json")
    data = [*(ur10e_data / "validation_data" / f"ur-20_01_17-p{k}.csv" for k in range(1, 6)),
            f"{I / 'ur-20_02_10-30sec_12harm.csv'}@1:3470", f"{I / 'ur-20_02_05-20sec_8harm.csv'}@1:2287",
            f"{I / 'ur-20_02_06-20sec_10harm.csv'}@1:2719", f"{I / 'ur-20_02_05-20sec_12harm.csv'}@1:2644"]
    # margin 0.65: what benchmarks/detection_real.py's leave-one-run-out rule gives for this observer
    mbcd("thresholds", "--scheme", "static", "--model", tmp_path / "model.json", "--observer", "momentum", "--gain", 20,
         "--format", "ur31", "--data", *data, "--margin", 0.65, "--out", tmp_path / "thr.json")
    out = json.loads(mbcd("detect", "--thresholds", tmp_path / "thr.json", "--format", "ur31", "--data",
                          f"{I / 'ur-20_02_12-50sec_12harm.csv'}@1:5077", "--json", "--rearm").stdout)
    assert set(out) == {"detected", "first_time", "joints", "events"}
    assert out["detected"] is False, out["events"][:3]
    # the friction-aware scheme (moving band + the model's Coulomb fc at rest) with the paper's 10 %
    mbcd("thresholds", "--model", tmp_path / "model.json", "--observer", "momentum", "--gain", 20,
         "--format", "ur31", "--data", *data, "--scheme", "friction-aware", "--out", tmp_path / "thr_fa.json")
    d = json.loads((tmp_path / "thr_fa.json").read_text())
    assert d["type"] == "time_varying" and d["margin"] == 0.1
    np.testing.assert_allclose(d["upper_coef"]["reversal"], model.friction["fc"])
    out = json.loads(mbcd("detect", "--thresholds", tmp_path / "thr_fa.json", "--format", "ur31", "--data",
                          f"{I / 'ur-20_02_12-50sec_12harm.csv'}@1:5077", "--json", "--rearm").stdout)
    assert out["detected"] is False, out["events"][:3]
    # bounds from the holds alone do not cover motion: detection, reported in the robot's own
    # clock (the log's time column, which does not start at 0), at a time that is a sample of the run
    mbcd("thresholds", "--scheme", "static", "--model", tmp_path / "model.json", "--observer", "momentum", "--gain", 20,
         "--format", "ur31", "--data", *data[:5], "--out", tmp_path / "thr_holds.json")
    out = json.loads(mbcd("detect", "--thresholds", tmp_path / "thr_holds.json", "--format", "ur31", "--data",
                          f"{I / 'ur-20_02_12-50sec_12harm.csv'}@1:5077", "--json").stdout)
    t = read_ur31(I / "ur-20_02_12-50sec_12harm.csv", rows="1:5077").t
    assert out["detected"] is True and t[0] > 100.0
    assert out["first_time"] in t.tolist() and t[0] < out["first_time"] < t[-1]


def test_kalman_thresholds_are_tuned_for_the_runs_sampling_time(sim_files, tmp_path):
    """The Kalman tuning is designed for the runs' dt (here 2 ms, not the 1 ms default) and
    their first pose; detect reuses both from THR.json, and a user repeating only
    --time-constant is accepted."""
    d = sim_files
    out = tmp_path / "thr_kalman.json"
    mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "kalman", "--time-constant", 0.03,
         "--data", d / "free1.csv", d / "free2.csv", "--out", out)
    tuning = json.loads(out.read_text())["observer"]["tuning"]
    assert tuning["dt"] == pytest.approx(1.0 / RATE, rel=1e-6)
    assert len(tuning["q_ref"]) == 6
    p = mbcd("detect", "--thresholds", out, "--data", d / "hit.csv", "--observer", "kalman",
             "--time-constant", 0.03, "--json")
    res = json.loads(p.stdout)
    assert res["detected"] and ONSET < res["first_time"] < ONSET + 0.2 + 5 * 0.03
    bad = mbcd("detect", "--thresholds", out, "--data", d / "hit.csv", "--observer", "kalman",
               "--time-constant", 0.05, check=False)
    assert bad.returncode == 2 and "tuning" in bad.err


def test_a_ros2_bag_and_an_rtde_csv_go_through_thresholds_and_detect(sim_files, thr_json, tmp_path):
    """The issue-7 path for a user's own recordings: the simulated runs written as a ROS 2 bag
    (effort = joint torque, joints in another order than the model's) and as a ur_rtde CSV
    (currents only, tau = K i with the model's drive gains) give the same detection as the
    project CSV."""
    pytest.importorskip("rosbags", reason="rosbags is not installed (pip install rosbags)")
    from test_io_realrobot import UR_JOINTS, write_bag, write_rtde

    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import read_log

    d = sim_files
    # the model with the virtual robot's drive gains, so that K i of the RTDE file is the torque
    im = IdentifiedModel.from_json(d / "model.json")
    logs = {n: read_log(d / f"{n}.csv") for n in ("free1", "free2", "hit")}
    im.drive_gains = np.asarray(logs["hit"].meta["drive_gains"], float)
    im.to_json(tmp_path / "model_k.json")
    order = [3, 0, 5, 1, 4, 2]
    for n, log in logs.items():
        stamps = 1_700_000_000 * 10**9 + np.round(log.t * 1e9).astype(np.int64)
        write_bag(tmp_path / f"{n}_bag", stamps, [UR_JOINTS[k] for k in order],
                  log.q[:, order], log.qd[:, order], log.tau[:, order])
        cols = {"timestamp": 50.0 + log.t}
        for g, arr in (("actual_q", log.q), ("actual_qd", log.qd), ("actual_current", log.tau / im.drive_gains)):
            cols.update({f"{g}_{k}": arr[:, k] for k in range(6)})
        write_rtde(tmp_path / f"{n}_rtde.csv", cols)
    ref = json.loads(mbcd("detect", "--thresholds", thr_json, "--data", d / "hit.csv", "--json").stdout)
    for kind, suffix in (("bag", "_bag"), ("rtde", "_rtde.csv")):
        thr = tmp_path / f"thr_{kind}.json"
        mbcd("thresholds", "--scheme", "static", "--model", tmp_path / "model_k.json", "--observer", "momentum", "--gain", 30,
             "--data", tmp_path / f"free1{suffix}", f"{tmp_path / f'free2{suffix}'}@1:4000", "--out", thr)
        out = json.loads(mbcd("detect", "--thresholds", thr, "--data", tmp_path / f"hit{suffix}", "--json").stdout)
        t0 = 50.0 if kind == "rtde" else 0.0  # detection times are in the log's own time base
        assert out["detected"], kind
        assert out["first_time"] - t0 == pytest.approx(ref["first_time"], abs=2.5 / RATE), kind
        assert out["joints"].keys() == ref["joints"].keys()
