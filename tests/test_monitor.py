"""Live monitoring (issue 15): one path live and offline. The Monitor fed a recording sample by
sample raises the events of `mbcd detect --rearm` at the same samples (standstill, static and
multi-channel thresholds); `mbcd monitor --stdin` on CSV lines; gaps are counted as dropped;
and a short served session: `mbcd serve` (the virtual UR10e over RTDE on its own loopback
address) read by `mbcd monitor --rtde` through the real ur_rtde client, a push at 2 s
detected within 100 ms, and offline `mbcd detect` on the --record file agreeing within 2
samples.

Thresholds are fitted with `mbcd thresholds` on simulated collision-free holds (without tau
columns, so tau = K i as live) and a model holding the virtual robot's truth."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from test_cli_detect import mbcd

pytest.importorskip("mujoco")
RATE = 500.0


def _strip(log):
    return dataclasses.replace(log, tau=None, tau_target=None, tau_ext=None, collision=None)


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e
    from mbcd.sim import Push, default_truth, simulate

    d = tmp_path_factory.mktemp("monitor")
    r = ur10e()
    truth = default_truth(r)
    IdentifiedModel.from_standard(r, truth.robot.parameters.vector, method="truth", drive_gains=truth.drive_gains,
                                  friction_sign_velocity=truth.sign_velocity).to_json(d / "model.json")
    for name, seed, coll in (("hold5", 5, []), ("hold6", 6, []),
                             ("hit", 7, [Push(t=2.0, link="forearm_link", force=80.0)])):
        write_log(_strip(simulate(r, preset="hold", duration=8.0 if name != "hit" else 4.0, rate=RATE, seed=seed,
                                  collisions=coll).log), d / f"{name}.csv")
    free = ("--data", d / "hold5.csv", d / "hold6.csv")
    mbcd("thresholds", "--model", d / "model.json", *free, "--out", d / "thr.json")
    mbcd("thresholds", "--model", d / "model.json", "--scheme", "static", "--observer", "momentum:gain=30",
         "--observer", "ndob:beta=20", *free, "--out", d / "multi.json")
    # a standstill-aware channel and a static one in one fused detector
    from mbcd.detection import load_thresholds
    from mbcd.detection.multi import MultiThresholds

    from mbcd.detection.multi import channels_of

    multi = load_thresholds(d / "multi.json")
    default = load_thresholds(d / "thr.json")  # the standstill channel and its low-pass channel
    assert [c.type for c in channels_of(default)] == ["standstill", "standstill"]
    assert channels_of(default)[1].filter["kind"] == "low_pass"
    MultiThresholds([*channels_of(default), multi.channels[1]], ["standstill", "standstill, low-pass",
                                                                 multi.names[1]]).to_json(d / "mixed.json")
    return d


def _offline(d, thr):
    from mbcd.detection import load_thresholds
    from mbcd.workflow.channels import read_runs
    from mbcd.workflow.detect import model_of
    from mbcd.workflow.schemes import detect_log

    t = load_thresholds(d / thr)
    im = model_of(t, None, d / thr)
    (path, log), = read_runs([str(d / "hit.csv")], None, None, im)
    return t, im, log, detect_log(t, im, log, path, rearm=True).result


@pytest.mark.parametrize("thr", ["thr.json", "multi.json", "mixed.json"])
def test_monitor_on_a_recording_gives_the_offline_events(d, thr):
    from mbcd.io import read_log
    from mbcd.workflow.monitor import monitor_log

    t, im, log, res = _offline(d, thr)
    m = monitor_log(t, im, read_log(d / "hit.csv"))
    assert res.detected and m.events
    # one fused detector live and offline: every event of --rearm, at the same sample, from the
    # same channel (one event per excursion however many channels see it)
    assert [(e.sample, e.time, e.channel, e.joints) for e in m.events] == [
        (e.sample, e.time, e.channel, [j + 1 for j in e.joints]) for e in res.events]
    first = m.events[0]
    assert (first.sample, first.time) == (res.events[0].sample, res.events[0].time)
    assert 2.0 <= first.time <= 2.1
    assert m.summary()["dropped"] == 0


def test_monitor_stdin_records_what_it_read(d, tmp_path):
    rec = tmp_path / "rec.csv"
    text = (d / "hit.csv").read_text()
    p = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "monitor", "--thresholds",
                        str(d / "thr.json"), "--stdin", "--record", str(rec), "--json"],
                       input=text, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    lines = [json.loads(x) for x in p.stdout.splitlines()]
    events, summary = lines[:-1], lines[-1]
    assert set(summary) == {"samples", "dropped", "events", "latency_ms_p50", "latency_ms_p99"}
    assert summary["samples"] == 2000 and summary["dropped"] == 0 and summary["events"] == len(events) >= 1
    offline = json.loads(mbcd("detect", "--thresholds", d / "thr.json", "--data", rec, "--json", "--rearm").stdout)
    assert [(e["sample"], e["time"]) for e in events] == [(e["sample"], e["time"]) for e in offline["events"]]


def test_a_gap_is_counted_and_not_differentiated_across(d):
    from mbcd.detection import load_thresholds
    from mbcd.io import read_log
    from mbcd.workflow.monitor import Monitor, monitor_log

    log = read_log(d / "hold5.csv")
    keep = np.r_[0:1000, 1003:log.n_samples]  # 3 samples lost
    t = load_thresholds(d / "thr.json")
    from mbcd.workflow.detect import model_of

    im = model_of(t, None, d / "thr.json")
    m = monitor_log(t, im, type(log)(t=log.t[keep], q=log.q[keep], qd=log.qd[keep], current=log.current[keep],
                                     i_target=log.i_target[keep]), rate=RATE)
    s = m.summary()
    assert s["dropped"] == 3 and s["gaps"] == 1 and s["restarts"] == 0 and s["events"] == 0
    assert isinstance(m, Monitor)


def served_session(thr, host: str, rec, served, serve_args=(), monitor_args=()):
    """`mbcd serve` 4 s of a hold with an 80 N forearm push at 2 s on ``host`` (``--log served``),
    read live by `mbcd monitor --rtde` (``--record rec``); both must exit 0. Returns the monitor's
    completed process, its events, its --json summary and the server's --json summary."""
    cli = [sys.executable, "-c", "from mbcd.cli import main; main()"]
    srv = subprocess.Popen([*cli, "serve", "--preset", "hold", "--duration", "4", "--rate", "500", "--seed", "7",
                            "--collision", "push:t=2,link=forearm_link,force=80", "--host", host, "--log", str(served),
                            *map(str, serve_args), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        p = subprocess.run([*cli, "monitor", "--thresholds", str(thr), "--rtde", host, "--duration", "3.9",
                            "--record", str(rec), *map(str, monitor_args), "--reconnect", "2", "--json"],
                           capture_output=True, text=True, timeout=180)
        out, err = srv.communicate(timeout=60)
    finally:
        if srv.poll() is None:
            srv.kill()
    assert p.returncode == 0, p.stderr
    assert srv.returncode == 0, err
    lines = [json.loads(x) for x in p.stdout.splitlines()]
    return p, lines[:-1], lines[-1], json.loads(out)


@pytest.mark.skipif(pytest.importorskip("rtde_receive", reason="ur_rtde not installed") is None, reason="")
def test_served_session_is_detected_live_and_agrees_offline(d, tmp_path):
    """serve 4 s with a push at 2 s on 127.0.0.77, monitor it with ur_rtde, detect offline."""
    host, rec, served = "127.0.0.77", tmp_path / "rec.csv", tmp_path / "served.csv"
    p, events, summary, _ = served_session(d / "thr.json", host, rec, served)
    assert summary["samples"] > 0 and events, (summary, p.stderr)
    first = events[0]
    assert 2.0 <= first["time"] <= 2.1, first  # within 100 ms of the onset (robot clock)
    offline = json.loads(mbcd("detect", "--thresholds", d / "thr.json", "--data", rec, "--json").stdout)
    assert offline["detected"] and abs(offline["first_time"] - first["time"]) <= 2 / RATE + 1e-9
    # the recording is what the server sent: its t is the RTDE timestamp of a served sample
    from mbcd.io import read_log

    r, s = read_log(rec), read_log(served)
    idx = np.searchsorted(s.t, r.t)
    np.testing.assert_array_equal(s.t[idx], r.t)
    np.testing.assert_array_equal(s.q[idx], r.q)
    np.testing.assert_array_equal(s.current[idx], r.current)
