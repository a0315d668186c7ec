"""The virtual robot's RTDE server (issue 15): the v2 handshake, recipes, data packages in each
variable's type, the controller's answers to unknown variables and protocol errors, a client
that disconnects. A raw-socket client in the test process talks to a server thread on its own
loopback address (127.0.0.0/8 is all loopback). Catch-up after a stall is spaced; drop causes
are classified; a short served session read by ur_rtde accounts for every dropped sample."""
from __future__ import annotations

import socket
import struct
import threading

import numpy as np
import pytest

pytest.importorskip("mujoco")
from test_monitor import d, served_session  # noqa: E402,F401 - the thresholds fixture (fitted on simulated holds)

HOST = "127.0.0.61"


def _pkg(ptype, payload=b""):
    return struct.pack(">HB", len(payload) + 3, ord(ptype)) + payload


class Client:
    def __init__(self, port, host=HOST):
        self.s = socket.create_connection((host, port), timeout=5)

    def send(self, ptype, payload=b""):
        self.s.sendall(_pkg(ptype, payload))

    def recv(self):
        head = self._exact(3)
        size, ptype = struct.unpack(">HB", head)
        return chr(ptype), self._exact(size - 3)

    def recv_type(self, want):
        while True:
            t, p = self.recv()
            if t == want:
                return p

    def _exact(self, n):
        buf = b""
        while len(buf) < n:
            c = self.s.recv(n - len(buf))
            assert c, "server closed the connection"
            buf += c
        return buf

    def close(self):
        self.s.close()


@pytest.fixture(scope="module")
def server():
    from mbcd.robots import ur10e
    from mbcd.sim import VirtualRobot
    from mbcd.sim.rtde_server import RtdeServer, ServedRun

    vr = VirtualRobot(ur10e())
    traj = vr.preset("hold", 1.5, np.random.default_rng(0))
    run = ServedRun(vr.stepper().reset(traj, 1.5, rate=500.0, seed=0))
    srv = RtdeServer(run, 500.0, host=HOST, port=0)
    out = {}
    th = threading.Thread(target=lambda: out.update(srv.serve(wait=60)), daemon=True)
    th.start()
    yield srv, run, out, th
    srv.stop()
    th.join(10)


def test_handshake_recipes_and_data_packages(server):
    srv, run, out, th = server
    # a client that connects and vanishes mid-handshake does not hurt the server
    c0 = Client(srv.port)
    c0.send("V", struct.pack(">H", 2))
    c0.close()

    c = Client(srv.port)
    c.send("U", b"\x01")  # before the version: an error text message
    msg = c.recv_type("M")
    assert b"protocol version" in msg and msg[-1] == 1  # ERROR level
    c.send("V", struct.pack(">H", 3))
    assert c.recv_type("V") == b"\x00"  # only version 2
    c.send("V", struct.pack(">H", 2))
    assert c.recv_type("V") == b"\x01"
    c.send("v")
    major, minor, bugfix, build = struct.unpack(">IIII", c.recv_type("v"))
    assert major == 5
    # an unknown output variable: NOT_FOUND and recipe id 0 (as a controller answers)
    c.send("O", struct.pack(">d", 500.0) + b"timestamp,no_such_variable")
    p = c.recv_type("O")
    assert p[0] == 0 and p[1:].decode().split(",") == ["DOUBLE", "NOT_FOUND"]
    c.send("S")
    assert c.recv_type("S") == b"\x00"  # no valid recipe yet
    names = "timestamp,actual_q,actual_qd,actual_current,target_current,robot_mode,runtime_state,actual_digital_input_bits,"
    c.send("O", struct.pack(">d", 250.0) + names.encode())  # a trailing comma, as ur_rtde sends
    p = c.recv_type("O")
    assert p[0] == 1
    assert p[1:].decode().split(",") == ["DOUBLE", "VECTOR6D", "VECTOR6D", "VECTOR6D", "VECTOR6D", "INT32", "UINT32",
                                         "UINT64"]
    c.send("I", b"input_int_register_24,no_such_input")
    p = c.recv_type("I")
    assert p[0] == 0 and p[1:].decode().split(",") == ["INT32", "NOT_FOUND"]
    c.send("X")
    assert b"unknown package type" in c.recv_type("M")
    c.send("S")
    assert c.recv_type("S") == b"\x01"
    fmt = struct.Struct(">B d 6d 6d 6d 6d i I Q")
    rows = [fmt.unpack(c.recv_type("U")) for _ in range(20)]
    assert all(r[0] == 1 for r in rows)
    t = np.array([r[1] for r in rows])
    np.testing.assert_allclose(np.diff(t), 1 / 250.0, rtol=1e-9)  # 250 Hz: every 2nd sample of 500 Hz
    assert all(r[-3] == 7 and r[-2] == 2 for r in rows)  # running, playing
    c.send("P")
    assert c.recv_type("P") == b"\x01"
    c.close()
    th.join(10)
    assert not th.is_alive() and out["samples"] == run.st.n_samples
    # what was served: the first package is sample 0, t = the RTDE timestamp, values bit for bit
    log = run.log({})
    k = int(round(t[0] * 500))
    assert log.t[k] == t[0]
    np.testing.assert_array_equal(log.q[k], rows[0][2:8])
    np.testing.assert_array_equal(log.current[k], rows[0][14:20])
    np.testing.assert_array_equal(log.i_target[k], rows[0][20:26])


def test_every_default_ur_rtde_variable_is_served():
    from mbcd.sim.rtde_server import FORMATS, OUTPUTS

    ur_rtde_default = ("timestamp,target_q,target_qd,target_qdd,target_current,target_moment,actual_q,actual_qd,"
                       "actual_current,joint_control_output,actual_TCP_pose,actual_TCP_speed,actual_TCP_force,"
                       "target_TCP_pose,target_TCP_speed,actual_digital_input_bits,joint_temperatures,"
                       "actual_execution_time,robot_mode,joint_mode,safety_mode,actual_tool_accelerometer,"
                       "speed_scaling,target_speed_fraction,actual_momentum,actual_main_voltage,actual_robot_voltage,"
                       "actual_robot_current,actual_joint_voltage,actual_digital_output_bits,runtime_state,"
                       "standard_analog_input0,standard_analog_input1,standard_analog_output0,standard_analog_output1,"
                       "robot_status_bits,safety_status_bits,ft_raw_wrench,payload,payload_cog,payload_inertia,"
                       "output_int_register_2,output_int_register_12,output_double_register_19").split(",")
    for name in ur_rtde_default:
        assert name in OUTPUTS and OUTPUTS[name][0] in FORMATS, name


def test_serve_refuses_a_non_loopback_host():
    from mbcd.errors import InputError
    from mbcd.workflow.monitor import check_loopback

    assert check_loopback("127.0.0.23") == "127.0.0.23"
    with pytest.raises(InputError, match="loopback"):
        check_loopback("192.0.2.1")


def _served(duration, host, **kw):
    from mbcd.robots import ur10e
    from mbcd.sim import VirtualRobot
    from mbcd.sim.rtde_server import RtdeServer, ServedRun

    vr = VirtualRobot(ur10e())
    traj = vr.preset("hold", duration, np.random.default_rng(0))
    run = ServedRun(vr.stepper().reset(traj, duration, rate=500.0, seed=0), keep=False)
    return RtdeServer(run, 500.0, host=host, port=0, **kw)


@pytest.mark.parametrize("gap", [0.25, 0.0])
def test_catch_up_after_a_stall_is_spaced_so_a_latest_only_client_sees_every_sample(gap):
    """The serving thread is held up 20 ms after sample 50 (on_sample sleeps, as when the OS
    schedules it out): the 10 samples that fell due are sent min_gap periods apart (0.5 ms at
    500 Hz) until the schedule is met, not back to back as with min_gap 0; a raw client still
    receives every sample once, in order."""
    import time

    period, stall = 1 / 500.0, 0.020
    srv = _served(0.4, "127.0.0.63", min_gap=gap)
    srv.on_sample = lambda f: time.sleep(stall) if abs(f.t - 50 * period) < 1e-9 else None
    out = {}
    th = threading.Thread(target=lambda: out.update(srv.serve(wait=60)), daemon=True)
    th.start()
    c = Client(srv.port, srv.host)
    c.send("V", struct.pack(">H", 2))
    assert c.recv_type("V") == b"\x01"
    c.send("O", struct.pack(">d", 500.0) + b"timestamp")
    assert c.recv_type("O")[0] == 1
    c.send("S")
    assert c.recv_type("S") == b"\x01"
    ts = []
    while len(ts) < 200:
        ts.append(struct.unpack(">Bd", c.recv_type("U"))[1])
    c.close()
    th.join(10)
    np.testing.assert_allclose(np.diff(ts), period, rtol=1e-9)  # every sample, once, in order
    tm = srv.timing()
    assert tm["t"].size == out["samples"] == 200 and tm["sent"].size == tm["due"].size == 200
    np.testing.assert_allclose(tm["t"], np.arange(200) * period, atol=1e-12)
    d = np.diff(tm["sent"])
    behind = np.nonzero(tm["sent"] - tm["due"] > 0.5 * period)[0]
    assert set(range(51, 59)) <= set(behind.tolist())  # the samples that fell due during the stall
    assert d[50] >= stall  # the stall itself
    if gap > 0:
        assert d.min() >= gap * period - 1e-6  # never two sends closer than the gap
        # catching up gains (1 - gap) periods per send: (20 ms - 2 ms) / 1.5 ms = 12 sends
        assert out["catch_up_sends"] >= 10 and out["min_send_gap_ms"] >= 0.5 - 1e-3
        assert np.sum(d[51:63] < 0.9 * period) >= 8  # ... faster than the schedule until caught up
    else:
        assert np.sum(d[51:61] < 0.2 * period) >= 6  # the old behaviour: a burst


def test_drop_causes_on_synthetic_timing():
    """drop_causes classifies a client's missing samples from the two timings (perf_counter s):
    sample 3 was sent 0.05 ms before sample 4 (a burst), samples 6 and 7 fell in a 5 ms stall of
    the client's poll loop, sample 9 was spaced and polled (ur_rtde's thread folded it)."""
    from mbcd.io.rtde_stream import drop_causes

    p = 1 / 500.0
    sent = np.arange(12) * p + 100.0
    sent[3] = sent[4] - 5e-5
    server = {"t": np.arange(12) * p, "sent": sent, "due": np.arange(12) * p + 100.0,
              "gc_start": np.array([sent[3] - 3e-3]), "gc_duration": np.array([3.5e-3])}
    have = [0, 1, 2, 4, 5, 8, 10, 11]
    client = {"t": np.array(have) * p, "stall_from": np.array([sent[5] + 1e-4]),
              "stall_to": np.array([sent[8] + 1e-4]), "gc_start": np.array([]), "gc_duration": np.array([])}
    c = drop_causes(server, client, 500.0)
    assert c["dropped"] == 4 and c["server_burst"] == 1 and c["client_stall"] == 2 and c["receiver"] == 1
    assert c["client_stall_gc"] == 0
    assert c["server_late"] == 1 and c["server_late_gc"] == 1  # sample 3 was late, under the GC pause


@pytest.mark.skipif(pytest.importorskip("rtde_receive", reason="ur_rtde not installed") is None, reason="")
def test_served_push_is_detected_live_and_every_drop_is_a_gap_in_the_recording(d, tmp_path):
    """serve 4 s (push at 2 s) on 127.0.0.64, read it with `mbcd monitor --rtde` (ur_rtde):
    detected within 100 ms of the onset; the monitor's dropped count equals the timestamp gaps of
    its --record file, which equal the served samples (--log) missing from the recording; the
    drop causes (--timing of both) account for each. 0 drops is not asserted: the suite's
    machine load is not controlled."""
    from mbcd.io import read_log
    from mbcd.io.rtde_stream import drop_causes, read_timing

    host = "127.0.0.64"
    rec, served, st, ct = (tmp_path / n for n in ("rec.csv", "served.csv", "served.npz", "monitor.npz"))
    p, events, summary, served_summary = served_session(d / "thr.json", host, rec, served, ("--timing", st),
                                                        ("--timing", ct))
    assert events and 2.0 <= events[0]["time"] <= 2.1, (events, summary)
    r, s = read_log(rec), read_log(served)
    k = np.rint(r.t * 500.0).astype(int)
    gaps = int(np.sum(np.diff(k) - 1))
    ks = np.rint(s.t * 500.0).astype(int)
    missing = int(np.sum((ks >= k[0]) & (ks <= k[-1]) & ~np.isin(ks, k)))
    causes = drop_causes(read_timing(st), read_timing(ct), 500.0)
    print(f"served session: {summary['samples']} samples, {summary['dropped']} dropped, causes {causes}, "
          f"server {served_summary['late_samples']} late")
    assert summary["samples"] == r.n_samples
    assert summary["dropped"] == gaps == missing == causes["dropped"]
    assert causes["server_burst"] + causes["client_stall"] + causes["receiver"] == causes["dropped"]
    assert causes["server_burst"] == 0  # catch-up sends are spaced (min gap 0.5 ms)


def test_realtime_default_falls_back_with_a_note_and_restores(monkeypatch):
    """--rt-priority: None tries SCHED_FIFO and falls back with one note where not permitted; a
    given priority that is not permitted is an InputError; 0 changes nothing; the policy is
    restored after the run."""
    import os

    from mbcd.errors import InputError
    from mbcd import _realtime as rs

    calls, notes = [], []

    def denied(pid, policy, param):
        calls.append((policy, param.sched_priority))
        if policy == os.SCHED_FIFO:
            raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", denied)
    restore = rs.apply_realtime(None, 11, notes.append)
    restore()
    assert calls == [(os.SCHED_FIFO, 11)] and len(notes) == 1 and "normal scheduler" in notes[0]
    with pytest.raises(InputError, match="not permitted"):
        rs.apply_realtime(12, 11, notes.append)
    calls.clear()
    rs.apply_realtime(0, 11, notes.append)()
    assert calls == [] and len(notes) == 1

    monkeypatch.setattr(os, "sched_setscheduler", lambda pid, policy, param: calls.append((policy, param.sched_priority)))
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    restore = rs.apply_realtime(None, 11, notes.append)
    restore()
    assert calls == [(os.SCHED_FIFO, 11), before] and "SCHED_FIFO priority 11" in notes[-1]
