"""Text files for the C++ control loop (mbcd.io.control_files, `mbcd export-cpp`)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mbcd.detection import StaticThresholds, TimeVaryingThresholds, model_identity, observer_identity
from mbcd.errors import InputError
from mbcd.identification import compute_base_parameters
from mbcd.identification.model import IdentifiedModel
from mbcd.io.control_files import (ChannelRows, read_channel_file, read_keyed_file, standstill_rows, static_rows,
                                   write_channel_file, write_multi_file, write_parameter_file,
                                   write_standstill_file, write_threshold_file, write_time_varying_file)
from mbcd.robots import ur10e


def _numbers(path):
    rows = {}
    plain = []
    for line in path.read_text().splitlines():
        if not line or line.startswith("#"):
            continue
        head, *rest = line.split()
        try:
            plain.append([float(head), *map(float, rest)])
        except ValueError:
            rows[head] = [float(x) for x in rest]
    return rows, np.array(plain)


def test_parameter_and_threshold_files_round_trip_exactly(tmp_path):
    pi = ur10e().parameters.vector
    write_parameter_file(tmp_path / "p.txt", pi, friction_sign="dead_band", sign_velocity=2e-3)
    keyed, blocks = _numbers(tmp_path / "p.txt")
    assert keyed == {"dead_band": [2e-3]}
    np.testing.assert_array_equal(blocks.reshape(-1), pi)  # repr: every digit survives
    write_parameter_file(tmp_path / "e.txt", pi, friction_sign="exact", sign_velocity=0.01)
    assert _numbers(tmp_path / "e.txt")[0] == {"sign_velocity": [0.0]}
    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0) / 3
    write_threshold_file(tmp_path / "t.txt", lo, up, 5)
    keyed, _ = _numbers(tmp_path / "t.txt")
    assert keyed["lower"] == lo.tolist() and keyed["upper"] == up.tolist() and keyed["min_duration"] == [5]
    with pytest.raises(InputError, match="exists"):
        write_threshold_file(tmp_path / "t.txt", lo, up, 5)
    with pytest.raises(InputError, match="14 finite values per joint"):
        write_parameter_file(tmp_path / "bad.txt", pi[:-1])
    with pytest.raises(InputError, match="lower < upper"):
        write_threshold_file(tmp_path / "bad.txt", up, lo)


def _nominal_model_and_noise(path, seed: int):
    """The nominal UR10e written as a model JSON at ``path``; its standard parameters and one
    2 s collision-free run of N(0, 0.3) N*m estimates at 1 kHz, [(tau_d, t)]."""
    r = ur10e()
    pi = r.parameters.vector
    b = compute_base_parameters(r)
    IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, method="nominal").to_json(path)
    rng = np.random.default_rng(seed)
    t = np.arange(2000) * 1e-3
    return pi, [(rng.normal(0, 0.3, (2000, 6)), t)]


def test_export_cpp_refuses_what_the_example_cannot_run(tmp_path):
    pi, runs = _nominal_model_and_noise(tmp_path / "m.json", seed=0)
    t = runs[0][1]
    ident = dict(model=model_identity("ur10e", pi), observer=observer_identity("ndob", {"beta": 30.0}))
    StaticThresholds.fit(runs, **ident).to_json(tmp_path / "ndob.json")
    qd = np.tile(np.sin(t)[:, None], 6)
    tv = TimeVaryingThresholds.fit([dict(tau_d=runs[0][0], t=t, qd=qd, qdd=np.zeros_like(qd))],
                                   model=ident["model"], observer=observer_identity("momentum", {"gain": 30.0}))
    tv.to_json(tmp_path / "tv.json")

    def run(thr):
        return subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "export-cpp", "--model",
                               str(tmp_path / "m.json"), "--thresholds", str(tmp_path / thr), "--out-dir",
                               str(tmp_path)], capture_output=True, text=True)

    p = run("ndob.json")
    assert p.returncode == 2 and "'ndob' observer" in " ".join(p.stderr.split())
    assert len(p.stderr.strip().splitlines()) == 1 and p.stderr.startswith("error: ")
    assert not (tmp_path / "params.txt").exists() and not (tmp_path / "thresholds.txt").exists()
    # time-varying bounds: written in format version 2 (the extended example reads them)
    p = run("tv.json")
    assert p.returncode == 0, p.stderr
    k = read_keyed_file(tmp_path / "thresholds.txt")
    assert k["version"] == [2.0] and k["time_varying"] == [] and k["momentum_gain"] == [30.0]
    assert k["lower0"] == tv.lower0.tolist() and k["upper0"] == tv.upper0.tolist()
    for row, term in enumerate(("qd", "qdd", "reversal")):
        assert k[f"upper_{term}"] == tv.upper_coef[row].tolist() and k[f"lower_{term}"] == tv.lower_coef[row].tolist()
    assert k["reversal_velocity"] == [tv.reversal_velocity] and k["min_duration"] == [1.0]


def test_threshold_file_version_2_keeps_the_version_1_keys_and_checks_values(tmp_path):
    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0)
    write_threshold_file(tmp_path / "s.txt", lo, up, 2, gain=30.0)
    k = read_keyed_file(tmp_path / "s.txt")
    assert k == {"version": [2.0], "static": [], "momentum_gain": [30.0], "lower": lo.tolist(), "upper": up.tolist(),
                 "min_duration": [2.0]}
    coef = np.zeros((3, 6))
    kw = dict(reversal_velocity=0.05, rest_bound=np.full(6, np.inf), rest_velocity=0.01, settle_time=1.0,
              startup_time=-1.0, baseline_time=0.05, drift_time=np.inf, drift_gate=0.5)
    write_standstill_file(tmp_path / "ss.txt", lo, up, coef, coef, **kw)
    k = read_keyed_file(tmp_path / "ss.txt")
    assert k["rest_bound"] == [np.inf] * 6 and k["drift_time"] == [np.inf] and "command_tolerance" not in k
    with pytest.raises(InputError, match="drive gains"):
        write_standstill_file(tmp_path / "ss2.txt", lo, up, coef, coef, command_tolerance=np.ones(6), **kw)
    with pytest.raises(InputError, match="upper_qd of joint 2"):
        bad = coef.copy()
        bad[0, 1] = -1.0
        write_time_varying_file(tmp_path / "tv.txt", lo, up, bad, coef, reversal_velocity=0.05)
    with pytest.raises(InputError, match="lower0"):
        write_time_varying_file(tmp_path / "tv.txt", up, lo, coef, coef, reversal_velocity=0.05)
    assert not (tmp_path / "ss2.txt").exists() and not (tmp_path / "tv.txt").exists()


def test_threshold_file_version_3_holds_several_channels_and_one_command(tmp_path):
    """Several channels (format version 3): a header with the channel count and the command's
    drive gains, then one version-2 body per channel; read back block by block, exactly."""
    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0)
    coef = np.zeros((3, 6))
    kw = dict(reversal_velocity=0.05, rest_bound=np.full(6, 0.7), rest_velocity=0.01, settle_time=1.0,
              startup_time=-1.0, baseline_time=0.05, drift_time=np.inf, drift_gate=0.5)
    K = np.arange(1.0, 7.0) / 10
    ss = ChannelRows("standstill", standstill_rows(None, lo, up, coef, coef, command_tolerance=np.full(6, 0.3), **kw),
                     3, 30.0, "momentum:gain=30")
    st = ChannelRows("static", static_rows(None, 2 * lo, 2 * up), 1, 5.0, "momentum:gain=5")
    write_multi_file(tmp_path / "m.txt", [st, ss], command_drive_gains=K)
    head, blocks = read_channel_file(tmp_path / "m.txt")
    assert head == {"version": [3.0], "channels": [2.0], "command_drive_gains": K.tolist()}
    assert blocks[0] == {"static": [], "momentum_gain": [5.0], "lower": (2 * lo).tolist(), "upper": (2 * up).tolist(),
                         "min_duration": [1.0]}
    assert blocks[1]["standstill"] == [] and blocks[1]["momentum_gain"] == [30.0] and blocks[1]["min_duration"] == [3.0]
    assert blocks[1]["rest_bound"] == [0.7] * 6 and blocks[1]["command_tolerance"] == [0.3] * 6
    assert "command_drive_gains" not in blocks[1]
    assert "channel 2  # momentum:gain=30" in (tmp_path / "m.txt").read_text()
    # a version-2 file reads as one block without a header
    write_threshold_file(tmp_path / "s.txt", lo, up, 2, gain=30.0)
    assert read_channel_file(tmp_path / "s.txt") == ({}, [read_keyed_file(tmp_path / "s.txt")])
    # the command goes with its drive gains, and only then
    with pytest.raises(InputError, match="drive gains"):
        write_multi_file(tmp_path / "bad.txt", [st, ss])
    with pytest.raises(InputError, match="drive gains"):
        write_multi_file(tmp_path / "bad.txt", [st], command_drive_gains=K)
    assert not (tmp_path / "bad.txt").exists()


def test_standstill_creep_velocity_row_round_trips_and_is_absent_when_off(tmp_path):
    """The creep rule's creep_velocity (issue 11) in version 2 and 3 files: written exactly when
    present (inf = off for that joint), no row when the rule is off (the file reads as before),
    negative or NaN values refused."""
    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0)
    coef = np.zeros((3, 6))
    kw = dict(reversal_velocity=0.05, rest_bound=np.full(6, 0.7), rest_velocity=0.01, settle_time=1.0,
              startup_time=0.225, baseline_time=0.05, drift_time=1.0, drift_gate=0.8)
    v = np.array([3e-4, 3.6e-5, 4.5e-4, 4.5e-4, 0.0, np.inf])
    write_standstill_file(tmp_path / "c.txt", lo, up, coef, coef, creep_velocity=v, **kw)
    k = read_keyed_file(tmp_path / "c.txt")
    assert k["creep_velocity"] == v.tolist() and k["version"] == [2.0]
    write_standstill_file(tmp_path / "n.txt", lo, up, coef, coef, **kw)
    assert "creep_velocity" not in read_keyed_file(tmp_path / "n.txt")
    ss = ChannelRows("standstill", standstill_rows(None, lo, up, coef, coef, creep_velocity=v, **kw), 1, 40.0)
    write_multi_file(tmp_path / "m.txt", [ss, ChannelRows("static", static_rows(None, lo, up), 1, 5.0)])
    _, blocks = read_channel_file(tmp_path / "m.txt")
    assert blocks[0]["creep_velocity"] == v.tolist() and "creep_velocity" not in blocks[1]
    for bad, what in ((-1e-4, "-0.0001"), (np.nan, "nan")):
        w = v.copy()
        w[2] = bad
        with pytest.raises(InputError, match=f"creep_velocity of joint 3 is {what}"):
            write_standstill_file(tmp_path / "bad.txt", lo, up, coef, coef, creep_velocity=w, **kw)
    assert not (tmp_path / "bad.txt").exists()


def test_export_cpp_writes_the_fitted_creep_velocity(tmp_path):
    """export-cpp's channel rows of fitted standstill thresholds carry their creep velocity,
    and none for thresholds without it (an old JSON file)."""
    from mbcd.detection.standstill import StandstillThresholds
    from mbcd.workflow.controller import _channel_rows

    z = np.zeros((3, 2))
    motion = TimeVaryingThresholds([-5.0, -5.0], [5.0, 5.0], z, z)
    for creep in ([3e-4, 4.5e-4], None):
        thr = StandstillThresholds(motion, [0.7, 0.4], startup_time=0.225, creep_velocity=creep)
        rows = dict(_channel_rows(thr, 40.0, "momentum", tmp_path / "t.txt")[0].rows)
        if creep is None:
            assert "creep_velocity" not in rows
        else:
            assert rows["creep_velocity"].tolist() == creep


def test_standstill_settle_gate_row_round_trips_and_is_absent_when_off(tmp_path):
    """The settle gate (issue 11) in version 2 and 3 files: a row when on, none when off (0 or
    inf: the file reads as before), a negative or NaN gate refused; export-cpp's rows carry a
    fitted gate."""
    from mbcd.detection.standstill import StandstillThresholds
    from mbcd.workflow.controller import _channel_rows

    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0)
    coef = np.zeros((3, 6))
    kw = dict(reversal_velocity=0.05, rest_bound=np.full(6, 0.7), rest_velocity=0.01, settle_time=1.0,
              startup_time=0.225, baseline_time=0.05, drift_time=1.0, drift_gate=0.8)
    write_standstill_file(tmp_path / "g.txt", lo, up, coef, coef, settle_gate=0.5, **kw)
    k = read_keyed_file(tmp_path / "g.txt")
    assert k["settle_gate"] == [0.5] and k["version"] == [2.0]
    for off in (0.0, np.inf):
        write_standstill_file(tmp_path / "n.txt", lo, up, coef, coef, settle_gate=off, overwrite=True, **kw)
        assert "settle_gate" not in read_keyed_file(tmp_path / "n.txt")
    ss = ChannelRows("standstill", standstill_rows(None, lo, up, coef, coef, settle_gate=0.5, **kw), 1, 40.0)
    write_multi_file(tmp_path / "m.txt", [ss, ChannelRows("static", static_rows(None, lo, up), 1, 5.0)])
    _, blocks = read_channel_file(tmp_path / "m.txt")
    assert blocks[0]["settle_gate"] == [0.5] and "settle_gate" not in blocks[1]
    for bad in (-0.1, np.nan):
        with pytest.raises(InputError, match="settle_gate"):
            write_standstill_file(tmp_path / "bad.txt", lo, up, coef, coef, settle_gate=bad, **kw)
    assert not (tmp_path / "bad.txt").exists()
    z = np.zeros((3, 2))
    motion = TimeVaryingThresholds([-5.0, -5.0], [5.0, 5.0], z, z)
    for gate in (0.5, 0.0):
        thr = StandstillThresholds(motion, [0.7, 0.4], startup_time=0.225, settle_gate=gate)
        rows = dict(_channel_rows(thr, 40.0, "momentum", tmp_path / "t.txt")[0].rows)
        assert (rows.get("settle_gate") == 0.5) if gate else "settle_gate" not in rows


def test_standstill_settle_gate_floor_row_round_trips_and_is_absent_without_gate(tmp_path):
    """The settle gate's noise floor (issue 11): a row of n N*m values with the gate on, none
    without a floor or with the gate off (the file reads as before: no floor), a negative, NaN
    or wrong-length floor refused; export-cpp's rows carry a fitted floor."""
    from mbcd.detection.standstill import StandstillThresholds
    from mbcd.workflow.controller import _channel_rows

    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0)
    coef = np.zeros((3, 6))
    kw = dict(reversal_velocity=0.05, rest_bound=np.full(6, 0.7), rest_velocity=0.01, settle_time=1.0,
              startup_time=0.225, baseline_time=0.05, drift_time=1.0, drift_gate=0.8)
    floor = np.array([0.6, 0.5, 0.2, 0.1, 0.1, np.inf])
    write_standstill_file(tmp_path / "f.txt", lo, up, coef, coef, settle_gate=0.5, settle_gate_floor=floor, **kw)
    k = read_keyed_file(tmp_path / "f.txt")
    assert k["settle_gate"] == [0.5] and k["settle_gate_floor"] == floor.tolist()
    write_standstill_file(tmp_path / "n.txt", lo, up, coef, coef, settle_gate=0.5, **kw)
    assert "settle_gate_floor" not in read_keyed_file(tmp_path / "n.txt")
    write_standstill_file(tmp_path / "o.txt", lo, up, coef, coef, settle_gate=0.0, settle_gate_floor=floor, **kw)
    assert not {"settle_gate", "settle_gate_floor"} & set(read_keyed_file(tmp_path / "o.txt"))
    ss = ChannelRows("standstill", standstill_rows(None, lo, up, coef, coef, settle_gate=0.5,
                                                   settle_gate_floor=floor, **kw), 1, 40.0)
    write_multi_file(tmp_path / "m.txt", [ss, ChannelRows("static", static_rows(None, lo, up), 1, 5.0)])
    _, blocks = read_channel_file(tmp_path / "m.txt")
    assert blocks[0]["settle_gate_floor"] == floor.tolist() and "settle_gate_floor" not in blocks[1]
    for bad in (np.full(6, -0.1), np.full(6, np.nan), np.full(5, 0.1)):
        with pytest.raises(InputError, match="settle_gate_floor"):
            write_standstill_file(tmp_path / "bad.txt", lo, up, coef, coef, settle_gate=0.5, settle_gate_floor=bad,
                                  **kw)
    assert not (tmp_path / "bad.txt").exists()
    z = np.zeros((3, 2))
    motion = TimeVaryingThresholds([-5.0, -5.0], [5.0, 5.0], z, z)
    for fl in ([0.3, 0.2], None):
        thr = StandstillThresholds(motion, [0.7, 0.4], startup_time=0.225, settle_gate=0.5, settle_gate_floor=fl)
        rows = dict(_channel_rows(thr, 40.0, "momentum", tmp_path / "t.txt")[0].rows)
        assert (rows["settle_gate_floor"].tolist() == fl) if fl else "settle_gate_floor" not in rows


def test_channel_pre_filter_rows_round_trip_and_bad_rows_name_the_line(tmp_path):
    """A channel's optional pre-filter row (`low_pass F_CUT Q` / `band_pass F_LOW F_HIGH`, Hz) in
    version 2 and 3 files: written with every digit, read back as the thresholds' filter spec,
    absent for an unfiltered channel (the file reads as before); a row with the wrong count, two
    filter rows in one channel, bad values or a row in the version-3 header refused naming the
    file and the line."""
    from mbcd.detection.bandpass import band_pass_spec, low_pass_spec
    from mbcd.io.control_files import filter_row, filter_spec

    lo, up = -np.arange(1.0, 7.0), np.arange(1.0, 7.0)
    lp = filter_row(None, low_pass_spec(20.0))
    assert lp == ("low_pass", (20.0, 0.7071067811865476))
    bp = filter_row(None, band_pass_spec(1.5, 30.0))
    assert bp == ("band_pass", (1.5, 30.0)) and filter_row(None, None) is None
    # version 2: the row, then the same numbers back; the spec is the thresholds' own
    f = tmp_path / "v2.txt"
    write_channel_file(f, ChannelRows("static", static_rows(f, lo, up), 3, 30.0, filter=lp))
    head, (block,) = read_channel_file(f)
    assert head == {} and block["low_pass"] == [20.0, 0.7071067811865476] and "band_pass" not in block
    assert filter_spec(block) == low_pass_spec(20.0)
    assert block["lower"] == lo.tolist() and block["min_duration"] == [3.0]
    # without the row: as before, no filter
    write_threshold_file(tmp_path / "raw.txt", lo, up, 2, gain=30.0)
    _, (raw,) = read_channel_file(tmp_path / "raw.txt")
    assert filter_spec(raw) is None and not {"low_pass", "band_pass"} & set(raw)
    # version 3: per channel, each with its own (or none)
    chans = [ChannelRows("static", static_rows(None, lo, up), 1, 30.0, "raw"),
             ChannelRows("static", static_rows(None, 2 * lo, 2 * up), 1, 30.0, "lp20", lp),
             ChannelRows("static", static_rows(None, 3 * lo, 3 * up), 1, 5.0, "bp", bp)]
    write_multi_file(tmp_path / "m.txt", chans)
    head, blocks = read_channel_file(tmp_path / "m.txt")
    assert head == {"version": [3.0], "channels": [3.0]}
    assert [filter_spec(b) for b in blocks] == [None, low_pass_spec(20.0), band_pass_spec(1.5, 30.0)]
    assert blocks[2]["band_pass"] == [1.5, 30.0] and blocks[2]["upper"] == (3 * up).tolist()
    # writing a bad filter is refused before anything is written
    for spec, needle in ((low_pass_spec(-1.0), "low_pass -1.0"), (band_pass_spec(30.0, 2.0), "0 < F_LOW < F_HIGH"),
                         ({"kind": "high_pass", "f_cut": 5.0}, "'high_pass' filter")):
        with pytest.raises(InputError, match=needle):
            write_channel_file(tmp_path / "bad.txt", ChannelRows("static", static_rows(None, lo, up), 1, 30.0,
                                                                filter=filter_row(tmp_path / "bad.txt", spec)))
    assert not (tmp_path / "bad.txt").exists()
    # bad rows in a file: named by file and line
    text = (tmp_path / "m.txt").read_text().splitlines()
    k = next(i for i, r in enumerate(text) if r.startswith("low_pass"))
    cases = {"count": (k, "low_pass 20.0", r"row %d: 'low_pass' has 1 numbers; expected 2"),
             "bpcount": (k, "band_pass 1.0 2.0 3.0", r"row %d: 'band_pass' has 3 numbers; expected 2"),
             "both": (k + 1, "band_pass 1.0 30.0", r"row %d: a second filter row 'band_pass'"),
             "order": (k, "band_pass 30.0 1.0", r"row %d: 'band_pass 30.0 1.0'; expected band_pass F_LOW F_HIGH"),
             "header": (2, "low_pass 20.0 0.7", r"row %d: 'low_pass' before the first 'channel' line")}
    for name, (at, row, msg) in cases.items():
        lines = list(text)
        if name in ("both", "header"):
            lines.insert(at, row)
        else:
            lines[at] = row
        bad = tmp_path / f"{name}.txt"
        bad.write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=f"{name}.txt: " + msg % (at + 1)):
            read_channel_file(bad)


def test_export_cpp_writes_the_pre_filter_rows_and_refuses_other_filter_kinds(tmp_path):
    """export-cpp of thresholds fitted on a filtered estimate: a band-pass single channel and a
    raw + 20 Hz low-pass pair are written with their rows (the spec read back is the stored
    one, digit for digit); a filter kind the C++ biquads do not have is refused in one line
    naming the channel and the kind, and nothing is written."""
    from mbcd.detection.bandpass import band_pass_spec, low_pass_spec
    from mbcd.detection.multi import MultiThresholds
    from mbcd.io.control_files import filter_spec
    from mbcd.workflow.controller import export_controller

    pi, runs = _nominal_model_and_noise(tmp_path / "m.json", seed=1)
    ident = dict(model=model_identity("ur10e", pi), observer=observer_identity("momentum", {"gain": 30.0}))
    bp = band_pass_spec(2.0, 40.0)
    StaticThresholds.fit(runs, filter=bp, **ident).to_json(tmp_path / "bp.json")
    raw = StaticThresholds.fit(runs, **ident)
    lp = StaticThresholds.fit(runs, filter=low_pass_spec(20.0), **ident)
    MultiThresholds([raw, lp], ["raw", "lp"]).to_json(tmp_path / "two.json")
    out = export_controller(tmp_path / "m.json", tmp_path / "bp.json", tmp_path / "bp")
    k = read_keyed_file(out.thresholds)
    assert k["band_pass"] == [2.0, 40.0] and filter_spec(k) == bp and "low_pass" not in k
    assert "band-passed 2..40 Hz" in out.thresholds.read_text()
    out = export_controller(tmp_path / "m.json", tmp_path / "two.json", tmp_path / "two")
    _, blocks = read_channel_file(out.thresholds)
    assert [filter_spec(bl) for bl in blocks] == [None, low_pass_spec(20.0)]
    assert blocks[1]["upper"] == lp.upper.tolist() and blocks[0]["upper"] == raw.upper.tolist()
    hp = MultiThresholds([raw, StaticThresholds.fit(runs, filter={"kind": "high_pass", "f_cut": 5.0}, **ident)],
                         ["raw", "hp"])
    hp.to_json(tmp_path / "hp.json")
    with pytest.raises(InputError, match=r"hp.json: channel 'hp': the pre-filter .*'high_pass'.*expected a low_pass "
                                         r"or band_pass filter"):
        export_controller(tmp_path / "m.json", tmp_path / "hp.json", tmp_path / "hp")
    assert not (tmp_path / "hp").exists()
