"""The C++ core is usable from C++ alone: build examples/cpp against the installed
CMake package (find_package(mbcd)) and run it on a log whose torque is exact."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbcd.io import Log, write_log
from mbcd.robots import ur10e

REPO = Path(__file__).resolve().parents[1]


HAVE_CMAKE = shutil.which("cmake") is not None or (Path(sys.executable).parent / "cmake").exists()
needs_cmake = pytest.mark.skipif(not HAVE_CMAKE, reason="cmake not installed")


@pytest.fixture(scope="module")
def examples(tmp_path_factory):
    """Build examples/cpp against the installed CMake package; the build directory."""
    from mbcd.cmake_prefix import cmake_prefix

    cmeel = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], capture_output=True, text=True,
                           check=True).stdout.strip()
    cmake = shutil.which("cmake") or str(Path(sys.executable).parent / "cmake")
    build = tmp_path_factory.mktemp("examples") / "build"
    subprocess.run([cmake, "-S", str(REPO / "examples" / "cpp"), "-B", str(build),
                    f"-DCMAKE_PREFIX_PATH={cmake_prefix()};{cmeel}"], check=True, capture_output=True)
    subprocess.run([cmake, "--build", str(build), "-j2"], check=True, capture_output=True)
    return build


@needs_cmake
def test_cpp_example_builds_and_reproduces_inverse_dynamics(examples, tmp_path):
    exe = examples / "torque_residual"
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


def _events(stdout: str):
    ev = []
    for line in stdout.splitlines():
        if line.startswith("event "):
            kv = dict(item.split("=", 1) for item in line.split()[1:])
            ev.append((float(kv["t"]), int(kv["first_joint"])))
    summary = [line for line in stdout.splitlines() if line.startswith("summary ")]
    assert len(summary) == 1, stdout[-2000:]
    n = int(dict(item.split("=", 1) for item in summary[0].split()[1:])["events"])
    assert n == len(ev)
    return ev


@needs_cmake
def test_cpp_collision_monitor_detects_a_push_and_nothing_on_a_free_run(examples, tmp_path):
    """collision_monitor (momentum observer + static thresholds, step() per sample in C++) on
    simulated 1 kHz logs: the push is detected after the simulator's true onset within 200 ms,
    at the same sample as the Python batch path, and a collision-free run gives no event."""
    from mbcd import sim
    from mbcd.detection import StaticThresholds
    from mbcd.io import read_log
    from mbcd.observers import make_observer

    exe = examples / "collision_monitor"
    assert exe.exists()
    nominal = ur10e()
    truth = sim.default_truth(nominal)
    model = truth.robot  # the "identified" model: the virtual robot's true parameters (eq. 3)
    vr = sim.VirtualRobot(nominal, truth)

    def run(seed, duration, collisions=()):
        traj = vr.preset("ptp", duration, np.random.default_rng([seed, 1]))
        log = vr.run(traj, duration, rate=1000.0, seed=seed, collisions=collisions).log
        path = tmp_path / f"run{seed}.csv"
        write_log(log, path)
        return log, read_log(path)  # what the C++ program reads (CSV round trip)

    # thresholds from two collision-free runs, with the observer the C++ program runs; the two
    # text files the program reads come from `mbcd export-cpp` (model JSON + thresholds JSON)
    from mbcd.detection import model_identity, observer_identity
    from mbcd.identification.model import IdentifiedModel

    im = IdentifiedModel.from_standard(model, model.parameters.vector, method="truth",
                                       friction_sign_velocity=model.friction_sign_velocity)
    im.to_json(tmp_path / "model.json")
    obs = make_observer("momentum", model, gain=30.0)
    fit = [run(s, 20.0)[1] for s in (301, 302)]
    thr = StaticThresholds.fit([(obs.run(f), f.t) for f in fit], margin=0.1, min_duration=5,
                               model=model_identity("ur10e", im.standard), observer=observer_identity("momentum", {"gain": 30.0}))
    thr.to_json(tmp_path / "thr.json")
    exp = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "export-cpp", "--model",
                          str(tmp_path / "model.json"), "--thresholds", str(tmp_path / "thr.json"), "--out-dir",
                          str(tmp_path), "--json"], capture_output=True, text=True, timeout=120)
    assert exp.returncode == 0, exp.stderr
    info = json.loads(exp.stdout)
    assert info["gain"] == 30.0 and "--gain 30" in info["command"]
    thr_file, params = Path(info["thresholds"]), Path(info["params"])
    assert "sign_velocity" in params.read_text() and "min_duration 5" in thr_file.read_text()

    def monitor(csv):
        p = subprocess.run([str(exe), str(nominal.source), str(thr_file), str(csv), "--params", str(params),
                            "--gain", "30"], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        return _events(p.stdout)

    push_log, push_read = run(303, 6.0, [sim.Push(t=3.0, link=3, force=80.0, rise=0.2)])
    onset = float(push_log.t[np.flatnonzero(push_log.collision)[0]])
    assert 3.0 <= onset <= 3.002
    ev = monitor(tmp_path / "run303.csv")
    assert ev, "the push was not detected"
    t_det, joint = ev[0]
    assert onset + 5e-3 - 1e-9 <= t_det <= onset + 0.2
    assert np.abs(push_log.tau_ext[:, joint - 1]).max() > 10.0  # the joint that fired feels the push
    # the Python batch path (same core, same CSV values) fires at the same sample
    py = thr.detect(obs.run(push_read), push_read.t, rearm=True)
    assert py.events and py.events[0].time == pytest.approx(t_det, abs=1e-6)
    assert len(py.events) == len(ev)

    run(304, 10.0)
    assert monitor(tmp_path / "run304.csv") == []

    # bad input: a parameter file of the wrong size names the file and the expected count
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n")
    p = subprocess.run([str(exe), str(nominal.source), str(thr_file), str(tmp_path / "run304.csv"), "--params",
                        str(bad)], capture_output=True, text=True)
    assert p.returncode == 2 and "bad.txt" in p.stderr and "84" in p.stderr
    # bad input: a NaN in the log names the line and column instead of reaching the observer
    rows = (tmp_path / "run304.csv").read_text().splitlines()
    k = next(i for i, r in enumerate(rows) if r.startswith("t,")) + 3
    cells = rows[k].split(",")
    cells[2] = "nan"
    rows[k] = ",".join(cells)
    nan_csv = tmp_path / "nan.csv"
    nan_csv.write_text("\n".join(rows) + "\n")
    p = subprocess.run([str(exe), str(nominal.source), str(thr_file), str(nan_csv), "--params", str(params)],
                       capture_output=True, text=True)
    assert p.returncode == 2 and f"nan.csv:{k + 1}" in p.stderr and "'q2'" in p.stderr, p.stderr


@needs_cmake
def test_cpp_collision_monitor_runs_standstill_bounds_like_python(examples, tmp_path):
    """The standstill-aware scheme in the C++ loop (issue 11): bounds fitted by `mbcd thresholds
    --scheme standstill` on collision-free runs with holds, exported by `mbcd export-cpp`; on a
    held arm pushed gently the C++ program fires at the same sample as the Python batch path,
    after the true onset, and a held-out hold gives no event."""
    from mbcd import sim
    from mbcd.detection import load_thresholds
    from mbcd.detection.detector import detect_multi
    from mbcd.detection.multi import channels_of
    from mbcd.detection.standstill import command_signal
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import read_log
    from mbcd.observers import make_observer
    from mbcd.workflow.channels import motion
    from test_cli_detect import mbcd

    nominal = ur10e()
    truth = sim.default_truth(nominal)
    IdentifiedModel.from_standard(nominal, truth.robot.parameters.vector, method="truth",
                                  drive_gains=truth.drive_gains,
                                  friction_sign_velocity=truth.sign_velocity).to_json(tmp_path / "model.json")
    runs = {"free": ("ptp", 11, 10.0, []), "hold1": ("hold", 12, 6.0, []), "hold2": ("hold", 13, 6.0, []),
            "hold3": ("hold", 14, 6.0, []),
            "hit": ("hold", 15, 6.0, [sim.Push(t=4.0, link=4, force=25.0, rise=0.3)])}
    logs = {}
    for name, (preset, seed, duration, coll) in runs.items():
        logs[name] = sim.simulate(nominal, preset=preset, duration=duration, rate=500.0, seed=seed,
                                  collisions=coll).log
        write_log(logs[name], tmp_path / f"{name}.csv")
    mbcd("thresholds", "--model", tmp_path / "model.json", "--gain", 30, "--scheme", "standstill", "--data",
         *(tmp_path / f"{n}.csv" for n in ("free", "hold1", "hold2")), "--out", tmp_path / "thr.json")
    info = json.loads(mbcd("export-cpp", "--model", tmp_path / "model.json", "--thresholds", tmp_path / "thr.json",
                           "--out-dir", tmp_path, "--json").stdout)
    text = Path(info["thresholds"]).read_text()
    assert "standstill" in text and "command_tolerance" in text

    def monitor(name):
        p = subprocess.run([str(examples / "collision_monitor"), str(nominal.source), info["thresholds"],
                            str(tmp_path / f"{name}.csv"), "--params", info["params"]],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        return _events(p.stdout)

    thr = load_thresholds(tmp_path / "thr.json")
    im = IdentifiedModel.from_json(tmp_path / "model.json")
    hit = read_log(tmp_path / "hit.csv")
    qd, qdd = motion(hit)
    # the scheme may add a low-pass channel of the same observer (a multi file): each channel
    # applies its own pre-filter in detect_multi, as the C++ program does with its row
    tau_d = make_observer("momentum", im.robot(), gain=30.0).run(hit)
    py = detect_multi([(c, tau_d) for c in channels_of(thr)], hit.t, qd=qd, qdd=qdd,
                      command=command_signal(hit, im.drive_gains), rearm=True)
    ev = monitor("hit")
    onset = float(logs["hit"].t[np.flatnonzero(logs["hit"].collision)[0]])
    assert ev and py.events, "the push on the held arm was not detected"
    assert onset < ev[0][0] < onset + 0.3
    assert ev[0][0] == pytest.approx(py.events[0].time, abs=1e-6) and len(ev) == len(py.events)
    assert monitor("hold3") == []


@needs_cmake
def test_cpp_collision_monitor_runs_a_multi_channel_file_like_python(examples, tmp_path):
    """Several channels in the C++ loop (format version 3): a standstill-aware channel on the
    momentum observer with gain 30 and a friction-aware (time-varying) channel on gain 5, composed into one multi
    thresholds file and exported by `mbcd export-cpp`. The C++ program (one observer per channel,
    one MultiDetector) gives exactly the events of the Python fused path with rearm (time and
    channel that fired first, one event per excursion) on a pushed held arm and on the fit's
    moving run pushed, after the true onsets, and none on a held-out hold."""
    from mbcd import sim
    from mbcd.detection import load_thresholds
    from mbcd.detection.multi import MultiThresholds, channels_of
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io.control_files import filter_spec, read_channel_file
    from mbcd.workflow.channels import read_runs
    from mbcd.workflow.schemes import detect_log
    from test_cli_detect import mbcd

    nominal = ur10e()
    truth = sim.default_truth(nominal)
    IdentifiedModel.from_standard(nominal, truth.robot.parameters.vector, method="truth",
                                  drive_gains=truth.drive_gains,
                                  friction_sign_velocity=truth.sign_velocity).to_json(tmp_path / "model.json")
    runs = {"free": ("ptp", 11, 10.0, []), "hold1": ("hold", 12, 6.0, []), "hold2": ("hold", 13, 6.0, []),
            "hold3": ("hold", 14, 6.0, []),
            "hit": ("hold", 15, 6.0, [sim.Push(t=4.0, link=4, force=25.0, rise=0.3)]),
            "movehit": ("ptp", 11, 10.0, [sim.Push(t=6.0, link=4, force=100.0, rise=0.2)])}  # free's motion
    logs = {}
    for name, (preset, seed, duration, coll) in runs.items():
        logs[name] = sim.simulate(nominal, preset=preset, duration=duration, rate=500.0, seed=seed,
                                  collisions=coll).log
        write_log(logs[name], tmp_path / f"{name}.csv")
    data = ("--data", *(tmp_path / f"{n}.csv" for n in ("free", "hold1", "hold2")))
    mbcd("thresholds", "--model", tmp_path / "model.json", "--gain", 30, "--scheme", "standstill", *data, "--out",
         tmp_path / "ss.json")
    mbcd("thresholds", "--model", tmp_path / "model.json", "--gain", 5, "--scheme", "friction-aware", *data, "--out",
         tmp_path / "fa.json")
    # the standstill fit may itself be two channels (raw + its low-pass): flattened here
    ss = channels_of(load_thresholds(tmp_path / "ss.json"))
    thr = MultiThresholds([*ss, load_thresholds(tmp_path / "fa.json")],
                          [f"momentum:gain=30 standstill {k}" for k in range(len(ss))] +
                          ["momentum:gain=5 friction-aware"])
    thr.to_json(tmp_path / "multi.json")
    info = json.loads(mbcd("export-cpp", "--model", tmp_path / "model.json", "--thresholds", tmp_path / "multi.json",
                           "--out-dir", tmp_path, "--json").stdout)
    assert info["scheme"] == "multi" and info["gain"] == [30.0] * len(ss) + [5.0] and "--gain" not in info["command"]
    head, blocks = read_channel_file(info["thresholds"])
    assert head["version"] == [3.0] and head["channels"] == [len(ss) + 1.0] and len(head["command_drive_gains"]) == 6
    assert [bl["momentum_gain"] for bl in blocks] == [[30.0]] * len(ss) + [[5.0]]
    assert "standstill" in blocks[0] and "time_varying" in blocks[-1] and "command_tolerance" in blocks[0]
    assert [filter_spec(bl) for bl in blocks] == [c.filter or None for c in ss] + [None]

    def monitor(name, *extra):
        p = subprocess.run([str(examples / "collision_monitor"), str(nominal.source), info["thresholds"],
                            str(tmp_path / f"{name}.csv"), "--params", info["params"], *extra],
                           capture_output=True, text=True, timeout=120)
        return p

    def channels_of_events(stdout):
        return [int(dict(item.split("=", 1) for item in line.split()[1:])["channel"])
                for line in stdout.splitlines() if line.startswith("event ")]

    loaded = load_thresholds(tmp_path / "multi.json")
    im = IdentifiedModel.from_json(tmp_path / "model.json")
    for name in ("hit", "movehit"):
        (path, log), = read_runs([str(tmp_path / f"{name}.csv")], None, None, im)
        py = detect_log(loaded, im, log, path, rearm=True).result
        p = monitor(name)
        assert p.returncode == 0, p.stderr
        ev = _events(p.stdout)
        onset = float(logs[name].t[np.flatnonzero(logs[name].collision)[0]])
        assert ev and py.events, f"the push of {name} was not detected"
        assert onset < ev[0][0] < onset + 0.3
        assert [t for t, _ in ev] == pytest.approx([e.time for e in py.events], abs=1e-6)
        assert channels_of_events(p.stdout) == [e.channel for e in py.events]
        assert [j for _, j in ev] == [e.first_joint + 1 for e in py.events]
    p = monitor("hold3")
    assert p.returncode == 0 and _events(p.stdout) == []
    # a version-3 file takes each channel's gain: --gain is refused with a message
    p = monitor("hold3", "--gain", "30")
    assert p.returncode == 2 and "version-3" in p.stderr


def _write_ptp_runs(nominal, tmp_path) -> None:
    """free.csv (collision-free point-to-point, 6 s at 500 Hz) and hit.csv (a 60 N push at 3 s)."""
    from mbcd import sim

    for name, seed, coll in (("free", 21, []), ("hit", 22, [sim.Push(t=3.0, link=3, force=60.0, rise=0.1)])):
        write_log(sim.simulate(nominal, preset="ptp", duration=6.0, rate=500.0, seed=seed, collisions=coll).log,
                  tmp_path / f"{name}.csv")


def _static_events_like_python(examples, nominal, tmp_path, name: str) -> tuple:
    """Static bounds (margin 0, momentum gain 30) of the model NAME.json fitted on free.csv,
    exported by `mbcd export-cpp`; the C++ program's events on hit.csv equal the Python path's
    at the same samples. Returns (the C++ events, params.txt's text)."""
    from mbcd.detection import load_thresholds
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import read_log
    from mbcd.observers import make_observer
    from test_cli_detect import mbcd

    d = tmp_path / name
    d.mkdir()
    mbcd("thresholds", "--model", tmp_path / f"{name}.json", "--gain", 30, "--scheme", "static", "--margin", 0.0,
         "--data", tmp_path / "free.csv", "--out", d / "thr.json")
    info = json.loads(mbcd("export-cpp", "--model", tmp_path / f"{name}.json", "--thresholds", d / "thr.json",
                           "--out-dir", d, "--json").stdout)
    p = subprocess.run([str(examples / "collision_monitor"), str(nominal.source), info["thresholds"],
                        str(tmp_path / "hit.csv"), "--params", info["params"], "--gain", "30"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    ev = _events(p.stdout)
    im = IdentifiedModel.from_json(tmp_path / f"{name}.json")
    hit = read_log(tmp_path / "hit.csv")
    py = load_thresholds(d / "thr.json").detect(make_observer("momentum", im.robot(), gain=30.0).run(hit), hit.t,
                                                rearm=True)
    assert ev and len(ev) == len(py.events), (name, ev, py.events)
    for (t, _), e in zip(ev, py.events):
        assert t == pytest.approx(e.time, abs=1e-6)
    return ev, Path(info["params"]).read_text()


@needs_cmake
def test_cpp_collision_monitor_carries_load_dependent_friction(examples, tmp_path):
    """A model with load-dependent friction (mu |tau| s on joints 2-3, issue 14): `mbcd export-cpp`
    writes its `load_friction` line, and the C++ program, whose observer evaluates the term at
    the measured torque, gives the events of the Python path at the same samples on a moving,
    pushed arm (static bounds: the term acts in motion only). The events differ from a model
    without the term, so the line is not ignored."""
    from mbcd import sim
    from mbcd.identification.model import IdentifiedModel

    nominal = ur10e()
    truth = sim.default_truth(nominal)
    mu = [0.0, 0.08, 0.06, 0.0, 0.0, 0.0]
    for name, m in (("mu", mu), ("plain", None)):
        IdentifiedModel.from_standard(nominal, truth.robot.parameters.vector, method="truth",
                                      drive_gains=truth.drive_gains, friction_sign_velocity=truth.sign_velocity,
                                      load_friction=m).to_json(tmp_path / f"{name}.json")
    _write_ptp_runs(nominal, tmp_path)
    events = {}
    for name in ("mu", "plain"):
        events[name], params = _static_events_like_python(examples, nominal, tmp_path, name)
        assert ("load_friction 0.0 0.08 0.06" in params) == (name == "mu")
    assert events["mu"] != events["plain"]


@needs_cmake
def test_cpp_collision_monitor_carries_the_stribeck_term(examples, tmp_path):
    """A model with the Stribeck term of identify(stribeck=True) (it shares the standard fv, fc,
    fo and the sign velocity; joints 1-3 here, fs = 1.3 fc, vst = 0.05 rad/s): `mbcd export-cpp`
    writes its stribeck_fs / stribeck_vst rows (nan: no term), and the C++ program gives the
    events of the Python path at the same samples on a moving, pushed arm; they differ from a
    model without the term, so the rows are not ignored. A Stribeck model with its own Coulomb
    term (fitted on jointwise runs) is refused naming it."""
    from mbcd import sim
    from mbcd.identification.friction import StribeckFriction
    from mbcd.identification.model import IdentifiedModel
    from test_cli_detect import mbcd

    nominal = ur10e()
    truth = sim.default_truth(nominal)
    pi = truth.robot.parameters.vector
    blk = pi.reshape(6, 14)
    v = truth.sign_velocity
    on = np.array([True, True, True, False, False, False])
    nf = StribeckFriction(fv=blk[:, 11], fc=blk[:, 12], fs=1.3 * blk[:, 12], vs=np.full(6, v), vst=np.full(6, 0.05),
                          fo=blk[:, 13], rms=np.where(on, 0.1, np.nan))
    own = StribeckFriction(fv=blk[:, 11], fc=1.1 * blk[:, 12], fs=1.3 * blk[:, 12], vs=np.full(6, v),
                           vst=np.full(6, 0.05), fo=blk[:, 13], rms=np.where(on, 0.1, np.nan))
    for name, f in (("stribeck", nf), ("plain", None), ("own", own)):
        m = IdentifiedModel.from_standard(nominal, pi, method="truth", drive_gains=truth.drive_gains,
                                          friction_sign_velocity=v)
        m.nonlinear_friction = f
        m.to_json(tmp_path / f"{name}.json")
    _write_ptp_runs(nominal, tmp_path)
    # a term with its own Coulomb coefficient: refused, naming it
    mbcd("thresholds", "--model", tmp_path / "own.json", "--gain", 30, "--scheme", "static", "--margin", 0.0,
         "--data", tmp_path / "free.csv", "--out", tmp_path / "own_thr.json")
    p = mbcd("export-cpp", "--model", tmp_path / "own.json", "--thresholds", tmp_path / "own_thr.json",
             "--out-dir", tmp_path / "own_out", check=False)
    assert p.returncode == 2 and "own fc" in p.err and "own.json" in p.err and "--stribeck" in p.err, p.err
    events = {}
    for name in ("stribeck", "plain"):
        events[name], text = _static_events_like_python(examples, nominal, tmp_path, name)
        assert ("stribeck_fs " in text) == (name == "stribeck")
        if name == "stribeck":
            row = next(r for r in text.splitlines() if r.startswith("stribeck_fs ")).split()[1:]
            assert [float(x) for x in row[:3]] == pytest.approx(1.3 * blk[:3, 12], rel=1e-15)
            assert row[3:] == ["nan"] * 3
    assert events["stribeck"] != events["plain"]


@needs_cmake
def test_cpp_collision_monitor_runs_a_low_pass_channel_like_python(examples, tmp_path):
    """A pre-filtered channel in the C++ loop: two standstill-aware channels on the same momentum
    observer (gain 30), one fitted on the raw estimate, one on its 20 Hz low-pass
    (filter=low_pass_spec(20.0)), exported by `mbcd export-cpp` (the `low_pass` row). The C++
    program (one BiquadFilter for the second channel, rate 1 / (t1 - t0)) gives exactly the events
    of Python's detect_multi with rearm (time, channel fired first, first joint): on a fast
    hard push the raw channel fires first, on a slow ramp push on a held arm the low-pass one
    (its band is tighter: less noise), and the event's tau_d is the filtered estimate. No event
    on a held-out hold; a rate that cannot carry the cut-off is refused naming the channel."""
    from mbcd import sim
    from mbcd.detection import Run, causal_acceleration, observer_identity
    from mbcd.detection.bandpass import apply_filter, low_pass_spec
    from mbcd.detection.detector import detect_multi
    from mbcd.detection.multi import MultiThresholds
    from mbcd.detection.standstill import StandstillThresholds, command_signal
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import read_log
    from mbcd.io.control_files import filter_spec, read_channel_file
    from mbcd.observers import make_observer
    from test_cli_detect import mbcd

    nominal = ur10e()
    truth = sim.default_truth(nominal)
    im = IdentifiedModel.from_standard(nominal, truth.robot.parameters.vector, method="truth",
                                       drive_gains=truth.drive_gains, friction_sign_velocity=truth.sign_velocity)
    im.to_json(tmp_path / "model.json")
    runs = {"free": ("ptp", 11, 10.0, []), "hold1": ("hold", 12, 6.0, []), "hold2": ("hold", 13, 6.0, []),
            "hold3": ("hold", 14, 6.0, []),
            "fast": ("hold", 17, 6.0, [sim.Push(t=4.0, link=4, force=60.0, rise=0.01)]),
            "ramp": ("hold", 16, 6.0, [sim.Push(t=3.0, link=4, force=15.0, rise=2.5)]),
            "moving": ("ptp", 18, 6.0, [sim.Push(t=3.0, link=4, force=30.0, rise=0.3)])}
    logs, onsets = {}, {}
    for name, (preset, seed, duration, coll) in runs.items():
        log = sim.simulate(nominal, preset=preset, duration=duration, rate=500.0, seed=seed, collisions=coll).log
        if coll:
            onsets[name] = float(log.t[np.flatnonzero(log.collision)[0]])
        write_log(log, tmp_path / f"{name}.csv")
        logs[name] = read_log(tmp_path / f"{name}.csv")  # the values the C++ program reads

    obs = make_observer("momentum", im.robot(), gain=30.0)
    spec = low_pass_spec(20.0)
    K = np.asarray(im.drive_gains, float)

    def signals(log):
        x = obs.run(log)
        return x, apply_filter(x, log.t, spec), causal_acceleration(log.t, log.qd)

    raw_runs, lp_runs, cmds = [], [], []
    for name in ("free", "hold1", "hold2"):
        x, y, qdd = signals(logs[name])
        raw_runs.append(Run(x, logs[name].t, logs[name].qd, qdd))
        lp_runs.append(Run(y, logs[name].t, logs[name].qd, qdd))
        cmds.append(command_signal(logs[name], K))
    ident = dict(model={"robot": im.robot_name, "parameters_hash": im.arm_parameters_hash()},
                 observer=observer_identity("momentum", {"gain": 30.0}))
    fc = im.friction["fc"]
    raw = StandstillThresholds.fit(raw_runs, fc, commands=cmds, settling_time=obs.settling_time, **ident)
    # the filter's start-up transient (5 Q / (pi f_cut)) comes on top of the observer's
    lp = StandstillThresholds.fit(lp_runs, fc, commands=cmds, filter=spec,
                                  settling_time=obs.settling_time + 5 * spec["q"] / (np.pi * 20.0), **ident)
    assert np.all(lp.rest_bound < raw.rest_bound)  # the low-pass removes noise: a tighter rest band
    MultiThresholds([raw, lp], ["momentum:gain=30", "momentum:gain=30 low-pass 20 Hz"]).to_json(tmp_path / "m.json")
    info = json.loads(mbcd("export-cpp", "--model", tmp_path / "model.json", "--thresholds", tmp_path / "m.json",
                           "--out-dir", tmp_path, "--json").stdout)
    head, blocks = read_channel_file(info["thresholds"])
    assert head["channels"] == [2.0] and [filter_spec(b) for b in blocks] == [None, spec]
    assert blocks[1]["low_pass"] == [20.0, 0.7071067811865476]

    def monitor(name, *extra):
        return subprocess.run([str(examples / "collision_monitor"), str(nominal.source), info["thresholds"],
                               str(tmp_path / f"{name}.csv"), "--params", info["params"], *extra],
                              capture_output=True, text=True, timeout=120)

    def parsed(stdout):
        out = []
        for line in stdout.splitlines():
            if line.startswith("event "):
                kv = dict(item.split("=", 1) for item in line.split()[1:])
                out.append((float(kv["t"]), int(kv["sample"]), int(kv["channel"]), int(kv["first_joint"]),
                            np.array(kv["tau_d"].split(","), float)))
        return out

    first_channel = {}
    for name in ("fast", "ramp"):
        log = logs[name]
        x, y, qdd = signals(log)
        py = detect_multi([(raw, x), (lp, x)], log.t, qd=log.qd, qdd=qdd, command=command_signal(log, K), rearm=True)
        p = monitor(name)
        assert p.returncode == 0, p.stderr
        ev = parsed(p.stdout)
        assert len(_events(p.stdout)) == len(ev)
        assert ev and py.events, f"the push of {name} was not detected"
        assert onsets[name] < ev[0][0] < onsets[name] + 1.0
        assert [e[0] for e in ev] == pytest.approx([e.time for e in py.events], abs=1e-6), (name, ev, py.events)
        assert [e[2] for e in ev] == [e.channel for e in py.events]
        assert [e[3] for e in ev] == [e.first_joint + 1 for e in py.events]
        for t_ev, k, c, _, tau_d in ev:  # what the firing channel's bounds saw, printed with 3 decimals
            assert log.t[k] == pytest.approx(t_ev, abs=1e-6)
            np.testing.assert_allclose(tau_d, (x, y)[c][k], atol=6e-4)
        first_channel[name] = ev[0][2]
        # the rate given on the command line (the log's own) changes nothing
        assert [e[:4] for e in parsed(monitor(name, "--rate", "500").stdout)] == [e[:4] for e in ev]
    assert first_channel == {"fast": 0, "ramp": 1}
    # the ramp's first event is the filtered channel's: its printed estimate is not the raw one
    x, y, _ = signals(logs["ramp"])
    k = parsed(monitor("ramp").stdout)[0][1]
    assert np.abs(x[k] - y[k]).max() > 5e-3
    p = monitor("hold3")
    assert p.returncode == 0 and _events(p.stdout) == []
    # a rate the 20 Hz cut-off does not fit under (Nyquist 15 Hz), and a non-positive one
    p = monitor("hold3", "--rate", "30")
    assert p.returncode == 2 and "channel 2" in p.stderr and "low_pass cut-off 20" in p.stderr, p.stderr
    p = monitor("hold3", "--rate", "0")
    assert p.returncode == 2 and "--rate" in p.stderr and "> 0 Hz" in p.stderr, p.stderr

    # per-joint rest-only (the standstill scheme's low-pass channel where it does not narrow the
    # motion band): a `rest_only` row of n flags, read by the C++ program, the same events
    lp.rest_only = np.array([False, True, False, True, True, True])
    MultiThresholds([raw, lp], ["momentum:gain=30", "momentum:gain=30 low-pass 20 Hz"]).to_json(tmp_path / "m2.json")
    out2 = tmp_path / "cpp2"
    info = json.loads(mbcd("export-cpp", "--model", tmp_path / "model.json", "--thresholds", tmp_path / "m2.json",
                           "--out-dir", out2, "--json").stdout)
    _, blocks = read_channel_file(info["thresholds"])
    assert blocks[1]["rest_only"] == [0.0, 1.0, 0.0, 1.0, 1.0, 1.0] and "rest_only" not in blocks[0]
    for name in ("moving", "ramp"):
        log = logs[name]
        x, y, qdd = signals(log)
        py = detect_multi([(raw, x), (lp, x)], log.t, qd=log.qd, qdd=qdd, command=command_signal(log, K), rearm=True)
        ev = parsed(monitor(name).stdout)
        assert ev and [e[0] for e in ev] == pytest.approx([e.time for e in py.events], abs=1e-6), (name, ev, py.events)
        assert [(e[2], e[3]) for e in ev] == [(e.channel, e.first_joint + 1) for e in py.events]
