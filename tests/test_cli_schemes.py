"""Every detection scheme of the Python API from the CLI (issue 11, item 4): several observer
channels fused by OR, band-pass and two-channel, standstill-aware bounds, bounds for a target
false-alarm rate, and `export-cpp` of each scheme the C++ example runs.

Simulated 500 Hz logs (mbcd.sim) with the model JSON holding the virtual robot's true
parameters, so that tau_d is the external torque plus noise: two 10 s point-to-point runs
(one with a 100 N push at 6 s on the same trajectory as the first), two 8 s holds and a hold
with a 40 N push at 4 s."""
from __future__ import annotations

import json

import numpy as np
import pytest

from test_cli_detect import mbcd
from test_cli_detect import one_line_error as _one_line_error

pytest.importorskip("mujoco")

RATE = 500.0
ONSET, HOLD_ONSET = 6.0, 4.0


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e
    from mbcd.sim import Push, default_truth, simulate

    d = tmp_path_factory.mktemp("cli_schemes")
    r = ur10e()
    truth = default_truth(r)
    IdentifiedModel.from_standard(r, truth.robot.parameters.vector, method="truth", drive_gains=truth.drive_gains,
                                  friction_sign_velocity=truth.sign_velocity).to_json(d / "model.json")
    runs = (("free1", "ptp", 1, 10.0, []), ("free2", "ptp", 2, 10.0, []),
            ("hit", "ptp", 1, 10.0, [Push(t=ONSET, link=4, force=100.0, rise=0.2)]),
            ("hold1", "hold", 5, 8.0, []), ("hold2", "hold", 6, 8.0, []),
            ("holdhit", "hold", 4, 8.0, [Push(t=HOLD_ONSET, link=4, force=40.0, rise=0.2)]))
    for name, preset, seed, duration, coll in runs:
        log = simulate(r, preset=preset, duration=duration, rate=RATE, seed=seed, collisions=coll).log
        write_log(log, d / f"{name}.csv")
    return d


def _detect(thr, run, *extra):
    return json.loads(mbcd("detect", "--thresholds", thr, "--data", run, "--json", *extra).stdout)


def test_several_observers_fit_one_file_and_detect_by_or(d):
    from mbcd.detection import load_thresholds
    from mbcd.detection.multi import MultiThresholds

    data = ("--data", d / "free1.csv", d / "free2.csv")
    p = mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "ndob:beta=5", "--observer", "ndob:beta=30",
             *data, "--out", d / "multi.json", "--json")
    s = json.loads(p.stdout)
    assert [c["name"] for c in s["channels"]] == ["ndob:beta=5", "ndob:beta=30"]
    assert [c["settling_time"] for c in s["channels"]] == pytest.approx([1.0, 5 / 30])
    f = json.loads((d / "multi.json").read_text())
    assert f["type"] == "multi" and f["fusion"] == "or" and len(f["channels"]) == 2
    assert [c["observer"] for c in f["channels"]] == [{"kind": "ndob", "tuning": {"beta": 5.0}},
                                                      {"kind": "ndob", "tuning": {"beta": 30.0}}]
    thr = load_thresholds(d / "multi.json")
    assert isinstance(thr, MultiThresholds) and thr.names == ["ndob:beta=5", "ndob:beta=30"]
    # each channel's bounds are exactly the one-observer fit (the bare --observer/--beta form)
    singles = []
    for beta, ch in zip((5, 30), f["channels"]):
        out = d / f"ndob{beta}.json"
        mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--observer", "ndob", "--beta", beta, *data, "--out", out)
        one = json.loads(out.read_text())
        assert ch["lower"] == one["lower"] and ch["upper"] == one["upper"]
        singles.append(_detect(out, d / "hit.csv")["first_time"])

    res = _detect(d / "multi.json", d / "hit.csv")
    assert res["detected"]
    assert [c["first_time"] for c in res["channels"]] == pytest.approx(singles, abs=1e-9)
    k = int(np.argmin(singles))
    assert res["first_time"] == pytest.approx(min(singles), abs=1e-9)
    assert res["channel"] == f["channels"][k]["name"] and res["events"][0]["channel"] == k
    assert ONSET < res["first_time"] <= ONSET + 0.2 + 5 / 30
    text = mbcd("detect", "--thresholds", d / "multi.json", "--data", d / "hit.csv").stdout
    assert f"(channel {res['channel']})" in text and "ndob:beta=5: t = " in text
    assert _detect(d / "multi.json", d / "free1.csv")["detected"] is False


def test_band_pass_and_two_channel_round_trip(d):
    from mbcd.detection import Run, apply_filter, fit_two_channels
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import read_log
    from mbcd.observers import make_observer

    mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--gain", 30, "--band-pass", "1:20", "--two-channel",
         "--data", d / "free1.csv", d / "free2.csv", "--out", d / "two.json")
    f = json.loads((d / "two.json").read_text())
    assert [c["name"] for c in f["channels"]] == ["momentum:gain=30", "momentum:gain=30,band=1:20"]
    assert f["channels"][0]["filter"] is None
    assert f["channels"][1]["filter"] == {"kind": "band_pass", "f_low": 1.0, "f_high": 20.0}
    # the same numbers as the library's two-channel fit on the same estimates
    im = IdentifiedModel.from_json(d / "model.json")
    obs = make_observer("momentum", im.robot(), gain=30.0)
    logs = [read_log(d / n) for n in ("free1.csv", "free2.csv")]
    slow, fast = fit_two_channels([Run(obs.run(g), g.t) for g in logs], f_low=1.0, f_high=20.0, margin=0.1)
    np.testing.assert_array_equal(f["channels"][0]["lower"], slow.lower)
    np.testing.assert_array_equal(f["channels"][1]["upper"], fast.upper)
    res = _detect(d / "two.json", d / "hit.csv")
    assert res["detected"] and ONSET < res["first_time"] <= ONSET + 0.2 + 5 / 30
    assert res["channel"] in ("momentum:gain=30", "momentum:gain=30,band=1:20")
    assert _detect(d / "two.json", d / "free2.csv")["detected"] is False
    # --band-pass alone: one band-passed channel; observe writes that channel's filtered estimate
    mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--gain", 30, "--band-pass", "1:20", "--data", d / "free1.csv",
         "--out", d / "band.json")
    b = json.loads((d / "band.json").read_text())
    assert b["type"] == "static" and b["filter"] == f["channels"][1]["filter"]
    mbcd("observe", "--model", d / "model.json", "--gain", 30, "--band-pass", "1:20", "--data", d / "hit.csv",
         "--out", d / "band.csv")
    hit = read_log(d / "hit.csv")
    a = np.loadtxt(d / "band.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(a[:, 1:], apply_filter(obs.run(hit), hit.t, b["filter"]), rtol=0, atol=1e-9)


def test_observe_writes_every_channel(d):
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import read_log
    from mbcd.observers import make_observer

    p = mbcd("observe", "--model", d / "model.json", "--observer", "ndob:beta=5", "--observer",
             "momentum:gain=30", "--data", d / "hit.csv", "--out", d / "two_obs.csv", "--json")
    s = json.loads(p.stdout)
    assert [c["name"] for c in s["channels"]] == ["ndob:beta=5", "momentum:gain=30"]
    lines = (d / "two_obs.csv").read_text().splitlines()
    assert lines[0] == "# channels: 1=ndob:beta=5 2=momentum:gain=30"
    assert lines[1].split(",")[:3] == ["t", "ch1_tau_d1", "ch1_tau_d2"] and lines[1].endswith("ch2_tau_d6")
    a = np.loadtxt(d / "two_obs.csv", delimiter=",", skiprows=2)
    im = IdentifiedModel.from_json(d / "model.json")
    log = read_log(d / "hit.csv")
    np.testing.assert_allclose(a[:, 1:7], make_observer("ndob", im.robot(), beta=5.0).run(log), atol=1e-9)
    np.testing.assert_allclose(a[:, 7:], make_observer("momentum", im.robot(), gain=30.0).run(log), atol=1e-9)
    np.testing.assert_allclose(s["channels"][1]["max"], np.abs(a[:, 7:]).max(axis=0), rtol=1e-9)


def test_standstill_round_trip_finds_a_push_on_a_held_arm_sooner(d):
    args = ("--model", d / "model.json", "--gain", 30, "--data", d / "free1.csv", d / "hold1.csv", d / "hold2.csv",
            "--margin", 0.5)
    s = json.loads(mbcd("thresholds", *args, "--scheme", "standstill", "--rest-velocity", 0.01, "--settle-time", 0.5,
                        "--out", d / "ss.json", "--json").stdout)
    # by default two channels: the raw estimate and its 20 Hz low-pass (the low-pass channel)
    multi = json.loads((d / "ss.json").read_text())
    assert multi["type"] == "multi" and [c["name"] for c in multi["channels"]] == ["momentum:gain=30",
                                                                                    "momentum:gain=30,low_pass=20"]
    f, lp = multi["channels"]
    assert f["type"] == "standstill" and f["rest_velocity"] == 0.01 and f["settle_time"] == 0.5 and not f["filter"]
    assert lp["type"] == "standstill" and lp["filter"] == {"kind": "low_pass", "f_cut": 20.0, "q": pytest.approx(0.7071, abs=1e-4)}
    # the low-pass channel waits for its filter's transient (5 Q / (pi f_cut) = 56 ms) as well
    assert lp["startup_time"] == pytest.approx(f["startup_time"] + 5 * 0.7071067811865476 / (np.pi * 20.0))
    assert f["command"] == "target_current" and len(f["command_tolerance"]) == 6
    assert s["channels"][0]["rest_bound"] == f["rest_bound"] and s["channels"][0]["lower"] == f["motion"]["lower0"]
    # the low-pass channel keeps a rest band where it halves the raw one (null: none; strict JSON)
    assert s["channels"][1]["rest_bound"] == lp["rest_bound"] and None in lp["rest_bound"]
    kept = [j for j, v in enumerate(lp["rest_bound"]) if v is not None]
    assert kept and all(lp["rest_bound"][j] <= 0.5 * f["rest_bound"][j] for j in kept)
    assert all(r > 0.5 for j, r in enumerate(lp["fit"]["low_pass_band_ratio"]) if j not in kept)
    # at rest the rest band is far tighter than the motion bounds there (widened by the Coulomb fc)
    mo = f["motion"]
    at_rest = (np.asarray(mo["upper0"]) + mo["upper_coef"]["reversal"]) - (np.asarray(mo["lower0"]) -
                                                                           mo["lower_coef"]["reversal"])
    assert np.all(2 * np.asarray(f["rest_bound"]) < 0.5 * at_rest)
    # the friction-aware scheme (the standstill motion bounds alone) is blind at rest within +-fc:
    # the rest band gives back the sensitivity it loses there
    mbcd("thresholds", *args, "--scheme", "friction-aware", "--out", d / "fa_hold.json")
    ss = _detect(d / "ss.json", d / "holdhit.csv")
    fa = _detect(d / "fa_hold.json", d / "holdhit.csv")
    assert ss["detected"] and HOLD_ONSET < ss["first_time"] < HOLD_ONSET + 0.2
    assert not fa["detected"] or fa["first_time"] > ss["first_time"] + 0.02  # measured 4.052 s vs 4.086 s
    for run in ("hold1.csv", "free1.csv"):
        assert _detect(d / "ss.json", d / run)["detected"] is False


def test_standstill_tunings_from_the_cli(d, tmp_path):
    """`thresholds --creep-factor/--settle-gate/--gate-floor/--low-pass-channel` reach the fit
    (issue 11, CLI parity): 0 turns each rule off, a value is stored; with another scheme they
    are refused in one line."""
    args = ("thresholds", "--model", d / "model.json", "--gain", 30, "--data", d / "free1.csv", d / "hold1.csv",
            d / "hold2.csv")
    mbcd(*args, "--creep-factor", 0, "--settle-gate", 0, "--low-pass-channel", 0, "--out", tmp_path / "off.json")
    off = json.loads((tmp_path / "off.json").read_text())
    assert off["type"] == "standstill" and "creep_velocity" not in off and "settle_gate" not in off
    mbcd(*args, "--settle-gate", 0.4, "--gate-floor", 5, "--low-pass-channel", 0, "--out", tmp_path / "f.json")
    f = json.loads((tmp_path / "f.json").read_text())
    assert f["settle_gate"] == 0.4 and f["creep_velocity"]
    sigma = np.asarray(f["fit"]["rest_noise_sigma"])
    np.testing.assert_allclose([np.inf if v is None else v for v in f["settle_gate_floor"]], 5 * sigma, rtol=1e-12)
    # a gate at a quarter of the band with no noise floor: white noise never lets the arm settle;
    # the one-line error says so (not that the tunings need another scheme)
    p = mbcd(*args, "--settle-gate", 0.25, "--gate-floor", 0, "--out", tmp_path / "g.json", check=False)
    _one_line_error(p, "hold still for", "3 s")
    p = mbcd(*args, "--scheme", "static", "--settle-gate", 0.5, "--out", tmp_path / "x.json", check=False)
    _one_line_error(p, "--settle-gate", "--scheme standstill")


def test_false_alarm_rate_writes_bounds_and_prints_the_predicted_rate(d):
    p = mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--gain", 30, "--false-alarm-rate", 1,
             "--data", d / "free1.csv", d / "free2.csv", "--out", d / "far.json", "--json")
    s = json.loads(p.stdout)
    fit = json.loads((d / "far.json").read_text())["fit"]
    assert fit["method"] == "pot_gpd" and fit["false_alarm_rate"] == 1.0
    (r,) = s["false_alarm"]
    assert r["asked_per_hour"] == 1.0 and r["predicted_per_hour"] == pytest.approx(fit["predicted_rate"])
    assert r["ci"] == fit["predicted_rate_ci"] and r["ci"][0] <= r["predicted_per_hour"] <= r["ci"][1]
    assert s["lower"] == json.loads((d / "far.json").read_text())["lower"]
    # 20 s of data cannot check one alarm an hour: the fit's warning is on stderr
    assert fit["warnings"] and "warning: " in p.stderr and "extrapolation" in p.err
    text = mbcd("thresholds", "--scheme", "static", "--model", d / "model.json", "--gain", 30, "--false-alarm-rate", 1,
                "--data", d / "free1.csv", d / "free2.csv", "--out", d / "far2.json").stdout
    assert "predicted false-alarm rate 1 per hour (95 % interval" in text
    assert _detect(d / "far.json", d / "hit.csv")["detected"]


def test_export_cpp_writes_a_standstill_config_equal_to_the_json(d, tmp_path):
    from mbcd.io.control_files import read_keyed_file

    # one channel (no low-pass channel): version 2 (test_cpp_example runs the raw + low-pass pair)
    mbcd("thresholds", "--model", d / "model.json", "--gain", 30, "--scheme", "standstill", "--margin", 0.5,
         "--min-duration", 3, "--low-pass-channel", 0, "--data", d / "free1.csv", d / "hold1.csv", d / "hold2.csv",
         "--out", tmp_path / "ss.json")
    f = json.loads((tmp_path / "ss.json").read_text())
    p = mbcd("export-cpp", "--model", d / "model.json", "--thresholds", tmp_path / "ss.json", "--out-dir", tmp_path,
             "--json")
    assert json.loads(p.stdout)["scheme"] == "standstill"
    k = read_keyed_file(tmp_path / "thresholds.txt")
    assert k["version"] == [2.0] and k["standstill"] == [] and k["momentum_gain"] == [30.0]
    m = f["motion"]
    for key in ("lower0", "upper0"):
        assert k[key] == m[key]
    for side in ("upper", "lower"):
        for term in ("qd", "qdd", "reversal"):
            assert k[f"{side}_{term}"] == m[f"{side}_coef"][term]
    assert k["reversal_velocity"] == [m["reversal_velocity"]]
    for key in ("rest_bound", "command_tolerance"):
        assert k[key] == f[key]
    for key in ("rest_velocity", "settle_time", "startup_time", "baseline_time", "drift_time", "drift_gate",
                "min_duration"):
        assert k[key] == [f[key]], key
    assert k["min_duration"] == [3.0]
    assert k["command_drive_gains"] == f["fit"]["command_signal"]["drive_gains"]
    assert "" not in k  # the parameters are in params.txt


def test_refusals_are_one_line_with_exit_2(d, tmp_path):
    m = ("--model", d / "model.json")
    free = ("--data", d / "free1.csv")
    out = tmp_path / "x.json"
    cases = [
        (("thresholds", *m, "--observer", "ndob", "--gain", 30, *free, "--out", out), ("--gain", "momentum", "ndob")),
        (("thresholds", *m, "--observer", "ndob:beta", *free, "--out", out), ("'beta' is not key=value",)),
        (("thresholds", *m, "--observer", "ndob:gain=3", *free, "--out", out), ("ndob observer takes no tuning 'gain'",)),
        # the default scheme (auto) with a standstill tuning on runs that never hold still: the reason
        (("thresholds", *m, "--rest-velocity", 0.02, *free, "--out", out), ("hold still for", "3 s")),
        (("thresholds", *m, "--scheme", "friction-aware", "--rest-velocity", 0.02, *free, "--out", out),
         ("--rest-velocity", "--scheme standstill")),
        (("thresholds", *m, "--two-channel", *free, "--out", out), ("--two-channel needs --band-pass",)),
        (("thresholds", *m, "--band-pass", "20:1", *free, "--out", out), ("F_LOW < F_HIGH",)),
        (("thresholds", *m, "--margin", 0.1, "--false-alarm-rate", 1, *free, "--out", out), ("one of them",)),
        (("thresholds", *m, "--scheme", "time-varying", "--false-alarm-rate", 1, *free, "--out", out),
         ("not available for --scheme time-varying",)),
        (("thresholds", *m, "--scheme", "standstill", *free, "--out", out), ("hold still for", "3 s")),
        (("thresholds", *m, "--scheme", "nope", *free, "--out", out), ("standstill",)),
        (("thresholds", *m, "--scheme", "static", "--low-pass-channel", 20, *free, "--out", out),
         ("--low-pass-channel", "--scheme standstill")),
        (("thresholds", *m, "--low-pass-channel", -1, *free, "--out", out), ("--low-pass-channel", ">= 0 Hz")),
        (("thresholds", *m, "--observer", "momentum:band=1:20,low_pass=20", *free, "--out", out),
         ("at most one of band=, low_pass=",)),
        (("thresholds", *m, "--scheme", "standstill", "--low-pass-channel", 300, "--data", d / "hold1.csv",
          d / "hold2.csv", "--out", out), ("--low-pass-channel 300", "sampled at 500 Hz", "hold1.csv")),
    ]
    for args, needles in cases:
        _one_line_error(mbcd(*args, check=False), *needles)
    assert not out.exists()
    # export-cpp: what the C++ example cannot run, named in one line; nothing written
    mbcd("thresholds", "--scheme", "static", *m, "--observer", "momentum:gain=30", "--observer", "ndob:beta=20", *free,
         "--out", tmp_path / "multi.json")
    for thr, needle in (("multi.json", "channel 'ndob:beta=20': thresholds were fitted on the 'ndob' observer"),):
        p = mbcd("export-cpp", *m, "--thresholds", tmp_path / thr, "--out-dir", tmp_path, check=False)
        _one_line_error(p, needle, thr)
    assert not (tmp_path / "thresholds.txt").exists() and not (tmp_path / "params.txt").exists()
    p = mbcd("detect", "--thresholds", tmp_path / "multi.json", "--observer", "momentum", "--data", d / "hit.csv",
             check=False)
    _one_line_error(p, "2 channels")


def test_default_scheme_is_standstill_with_holds_and_friction_aware_without(d):
    """`mbcd thresholds` with no scheme option (issue 11, item 3): standstill when the runs carry
    the target currents and hold still, else friction-aware with a one-line note saying why."""
    m = ("--model", d / "model.json", "--gain", 30)
    p = mbcd("thresholds", *m, "--data", d / "free1.csv", d / "hold1.csv", d / "hold2.csv", "--out",
             d / "auto.json", "--json")
    s = json.loads(p.stdout)
    f = json.loads((d / "auto.json").read_text())
    assert s["scheme"] == "standstill" and f["type"] == "multi" and len(f["channels"]) == 2
    # the low-pass channel's motion bounds take twice the margin, its rest band the margin itself
    assert [(c["type"], c["margin"], c["fit"]["rest_margin"]) for c in f["channels"]] == \
        [("standstill", 0.5, 0.5), ("standstill", 1.0, 0.5)]
    hit = _detect(d / "auto.json", d / "holdhit.csv")
    assert hit["detected"] and HOLD_ONSET < hit["first_time"] < HOLD_ONSET + 0.2
    p = mbcd("thresholds", *m, "--data", d / "free1.csv", d / "free2.csv", "--out", d / "auto2.json", "--json")
    assert json.loads(p.stdout)["scheme"] == "friction-aware"
    assert json.loads((d / "auto2.json").read_text())["fit"]["scheme"] == "friction_aware"
    assert "scheme auto: friction-aware, not standstill" in p.err and "hold still" in p.err


def test_detection_friction_sign_is_stored_with_the_thresholds_and_applied_by_detect(d):
    """A detection-time Coulomb sign (FitOptions.friction_sign, issue 11) is written into the
    thresholds' observer tuning, and `detect` (Python and CLI) runs the observer with it: the
    estimate equals an observer built on the model with that sign set, not the model's own."""
    from mbcd.detection import load_thresholds
    from mbcd.identification.model import IdentifiedModel
    from mbcd.observers import make_observer
    from mbcd.workflow import build_channels, channel_specs, read_runs
    from mbcd.workflow.schemes import FitOptions, detect_log, fit_channels

    im = IdentifiedModel.from_json(d / "model.json")
    assert im.friction_sign == "smooth" and im.friction_sign_velocity == pytest.approx(0.01)
    logs = read_runs([str(d / f) for f in ("free1.csv", "hold1.csv", "hold2.csv")], None, None, im)
    chans = build_channels(channel_specs(["momentum"], {"gain": 30.0}), im.robot(), logs)
    opts = FitOptions(scheme="standstill", margin=0.5, friction_sign="smooth", friction_sign_velocity=0.05)
    res = fit_channels(chans, logs, im, d / "model.json", opts)
    res.thresholds.to_json(d / "ss_friction.json")
    f = json.loads((d / "ss_friction.json").read_text())
    for c in f["channels"]:  # the raw channel and its low-pass channel run the same observer
        assert c["observer"] == {"kind": "momentum", "tuning": {"friction_sign": "smooth",
                                                                "friction_sign_velocity": [0.05], "gain": 30.0}}
    thr = load_thresholds(d / "ss_friction.json")
    ((path, log),) = read_runs([str(d / "holdhit.csv")], None, None, im)
    out = detect_log(thr, im, log, path)
    robot = im.robot()
    robot.set_friction_sign("smooth", 0.05)
    np.testing.assert_allclose(out.estimates[0], make_observer("momentum", robot, gain=30.0).run(log), rtol=0,
                               atol=1e-9)
    own = make_observer("momentum", im.robot(), gain=30.0).run(log)
    assert np.abs(out.estimates[0] - own)[:, :3].max() > 0.1  # fc (tanh(qd/0.01) - tanh(qd/0.05)) of the noise
    assert out.result.detected and HOLD_ONSET < out.result.first_time < HOLD_ONSET + 0.2
    cli = _detect(d / "ss_friction.json", d / "holdhit.csv")
    assert cli["first_time"] == pytest.approx(out.result.first_time, abs=1e-9)
    # repeating the observer on the command line keeps the stored sign (a derived key)
    again = _detect(d / "ss_friction.json", d / "holdhit.csv", "--observer", "momentum", "--gain", 30)
    assert again["first_time"] == pytest.approx(out.result.first_time, abs=1e-9)
    with pytest.raises(Exception, match="friction sign"):
        FitOptions(scheme="standstill", friction_sign="stribeck").check()


def test_export_cpp_carries_the_detection_friction_sign(d, tmp_path):
    """export-cpp writes the Coulomb sign the thresholds' observers were fitted with (the stored
    friction_sign tuning) into params.txt, not the model's own, so the C++ loop evaluates the
    same friction as `mbcd detect`; a per-joint velocity the file cannot hold is refused."""
    from mbcd.io.control_files import SIGN_KEYS


    def sign_line(params):
        (ln,) = [ln for ln in params.read_text().splitlines() if ln.startswith(SIGN_KEYS["smooth"] + " ")]
        return float(ln.split()[1])

    mbcd("thresholds", "--model", d / "model.json", "--gain", 30, "--scheme", "standstill", "--data", d / "free1.csv",
         d / "hold1.csv", d / "hold2.csv", "--detection-friction-sign", "smooth:0.05", "--out", tmp_path / "sf.json")
    mbcd("export-cpp", "--model", d / "model.json", "--thresholds", tmp_path / "sf.json", "--out-dir", tmp_path)
    own = tmp_path / "own"
    own.mkdir()
    mbcd("thresholds", "--model", d / "model.json", "--gain", 30, "--scheme", "standstill", "--data", d / "free1.csv",
         d / "hold1.csv", d / "hold2.csv", "--out", own / "thr.json")
    mbcd("export-cpp", "--model", d / "model.json", "--thresholds", own / "thr.json", "--out-dir", own)
    assert sign_line(tmp_path / "params.txt") == 0.05 and sign_line(own / "params.txt") == pytest.approx(0.01)
    f = json.loads((tmp_path / "sf.json").read_text())
    f["channels"][0]["observer"]["tuning"]["friction_sign_velocity"] = [0.05, 0.05, 0.02, 0.05, 0.05, 0.05]
    (tmp_path / "per_joint.json").write_text(json.dumps(f))
    (tmp_path / "x").mkdir()
    p = mbcd("export-cpp", "--model", d / "model.json", "--thresholds", tmp_path / "per_joint.json", "--out-dir",
             tmp_path / "x", check=False)
    _one_line_error(p, "per-joint friction sign velocities")


def test_detection_friction_sign_from_the_cli(d, tmp_path):
    """`thresholds --detection-friction-sign smooth:0.05` stores the sign as the Python option does;
    an unknown kind is one line, exit 2."""
    mbcd("thresholds", "--model", d / "model.json", "--gain", 30, "--scheme", "standstill", "--data", d / "free1.csv",
         d / "hold1.csv", d / "hold2.csv", "--detection-friction-sign", "smooth:0.05", "--out", tmp_path / "t.json")
    tuning = json.loads((tmp_path / "t.json").read_text())["channels"][1]["observer"]["tuning"]
    assert tuning["friction_sign"] == "smooth" and np.allclose(tuning["friction_sign_velocity"], 0.05)
    p = mbcd("thresholds", "--model", d / "model.json", "--gain", 30, "--data", d / "free1.csv",
             "--detection-friction-sign", "stribeck", "--out", tmp_path / "u.json", check=False)
    _one_line_error(p, "detection friction sign 'stribeck'")


def test_export_cpp_creates_a_missing_out_dir(d, tmp_path):
    mbcd("thresholds", "--model", d / "model.json", "--gain", 30, "--scheme", "static", "--data", d / "free1.csv",
         "--out", tmp_path / "s.json")
    out = tmp_path / "new" / "cfg"
    mbcd("export-cpp", "--model", d / "model.json", "--thresholds", tmp_path / "s.json", "--out-dir", out)
    assert (out / "params.txt").is_file() and (out / "thresholds.txt").is_file()
    (tmp_path / "afile").write_text("x")
    p = mbcd("export-cpp", "--model", d / "model.json", "--thresholds", tmp_path / "s.json", "--out-dir",
             tmp_path / "afile", check=False)
    _one_line_error(p, "expected a directory")
