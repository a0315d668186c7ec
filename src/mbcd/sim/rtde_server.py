"""The virtual robot served live over UR's Real-Time Data Exchange (RTDE), protocol version 2.

A :class:`RtdeServer` listens on a loopback address (default port 30004, where
``rtde_receive.RTDEReceiveInterface(host)`` always connects) and speaks the controller's
side of RTDE v2. Every package is ``uint16 size`` (header included), ``uint8 type``, payload,
big-endian:

=====  ===============================  ==========================================================
type   request (client -> server)       answer (server -> client)
=====  ===============================  ==========================================================
``V``  uint16 protocol version          uint8 accepted (1 for version 2; 0 for any other)
``v``  (empty)                          uint32 major, minor, bugfix, build (URControl 5.11.0)
``O``  double frequency, names (csv)    uint8 recipe id, types (csv); ``NOT_FOUND`` per unknown
                                        name and recipe id 0 then; frequency outside (0, rate] Hz:
                                        recipe id 0 and an error text message
``I``  names (csv)                      uint8 recipe id, types; ``NOT_FOUND`` / ``IN_USE`` (an input
                                        another client holds) and recipe id 0 then
``S``  (empty)                          uint8 accepted (0 without a valid output recipe); the run
                                        starts at the first accepted start of any client
``P``  (empty)                          uint8 accepted; this client's data packages stop
``U``  uint8 input recipe id, values    (none); an unknown recipe id: an error text message
``M``  text message                     (none; shown on stderr)
=====  ===============================  ==========================================================

While started, each client gets one data package ``U`` (uint8 output recipe id, then every
variable of the recipe in its type: BOOL/UINT8 as 1 byte, INT32, UINT32, UINT64, DOUBLE,
VECTOR3D, VECTOR6D, VECTOR6INT32, VECTOR6UINT32) per output period: every sample of the run
at ``rate`` Hz, or every k-th for a recipe frequency rate/k. Text messages (``M``, v2:
uint8 length + message, uint8 length + source, uint8 warning level) report protocol errors
(an unknown package type, a package before the version was negotiated, a malformed
payload), each also one line on stderr. A client that disconnects ends its session only.

The run (:class:`ServedRun`) is the simulator's stepper paced in real time with a monotonic
clock: sample k is due at ``start + k / rate`` (the next sample is stepped while waiting).
``timestamp`` is the sample's time in the run (s from the start), so the ``t`` column of the
log written by :meth:`ServedRun.log` equals the RTDE timestamp. The run ends after its
duration; the server then closes every connection.

Catching up: after the serving thread was held up (the OS scheduled it out, a slow step), the
samples that fell due meanwhile are not sent back to back but at least ``min_gap`` periods
apart (default 0.25: 0.5 ms at 500 Hz) until the schedule is met again. A client that keeps
only the newest package (ur_rtde's RTDEReceiveInterface: it decodes the last of the packages
one read returned, "skipping package(1)") would otherwise lose all but the last of a burst.
Every sample's due and send time (``time.perf_counter``, CLOCK_MONOTONIC: comparable with a
client's on the same machine), its step time and this process's garbage-collector pauses are
kept for :meth:`RtdeServer.timing` (``mbcd serve --timing``), to tell a drop the server caused
from one the client did.

Variables (:data:`OUTPUTS`): ``timestamp``, ``actual_q``, ``actual_qd``, ``actual_current``
(A), ``target_current`` (the feed-forward current of the reference, A), ``target_moment``
(the whole command, N*m), ``target_q/qd/qdd`` (the reference), ``actual_current_as_torque``
(K * actual_current), ``actual_TCP_force`` (the true external force, N, world, and zero
moments), ``actual_TCP_pose`` (flange position from MuJoCo, rotation vector), ``robot_mode``
7 (running), ``safety_mode`` 1 (normal), ``runtime_state`` 2 (playing), ``joint_mode`` 253
(running), and the rest of what ur_rtde asks for by default with constant, plausible values
(48 V supplies, 30 degC joints, speed scaling 1, zero I/O and registers; input registers a
client writes are echoed in the matching outputs). The protocol's framing, variable table,
:class:`Frame` and :class:`Recipe` are in :mod:`mbcd.sim.rtde_protocol`; real-time scheduling
in :mod:`mbcd._realtime`.
"""
from __future__ import annotations

import gc
import math
import socket
import socketserver
import struct
import sys
import threading
import time
from array import array
from typing import Callable, Optional

import numpy as np

from .._realtime import DEFAULT_RT_PRIORITY, apply_realtime, set_realtime  # noqa: F401  (re-exported)
from .rtde_protocol import (CONTROLLER_VERSION, DATA_PACKAGE, DEFAULT_PORT, ERROR, EXCEPTION, FORMATS, Frame, INPUTS, LISTEN_POLL, OUTPUTS, PAUSE, PROTOCOL_VERSION, Recipe, SETUP_INPUTS, SETUP_OUTPUTS, START, TEXT_MESSAGE, V_GET_URCONTROL_VERSION, V_REQUEST_PROTOCOL_VERSION, package, text_message)  # noqa: F401  (re-exported)

def _names(p: bytes) -> list:
    """The comma-separated variable names of a setup request (ur_rtde ends the list with a
    comma: empty names are dropped, as the controller does)."""
    return [n for n in (s.strip() for s in p.decode(errors="replace").split(",")) if n]


def _log(msg: str) -> None:
    print(f"rtde-server: {msg}", file=sys.stderr, flush=True)


class Session(socketserver.BaseRequestHandler):
    """One client connection: the handshake, recipes, start/pause, incoming inputs."""

    server: "_TcpServer"

    def setup(self):
        self.sock = self.request
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(0.5)
        self.lock = threading.Lock()
        self.peer = "%s:%d" % self.client_address[:2]
        self.version = None
        self.recipes: list[Recipe] = []
        self.inputs: dict = {}  # recipe id -> (names, struct)
        self.started = False
        self.alive = True
        self.owner = self.server.owner
        self.owner.add_session(self)
        _log(f"client {self.peer} connected")

    def finish(self):
        self.alive = False
        self.owner.remove_session(self)
        _log(f"client {self.peer} disconnected")

    # -- sending ----------------------------------------------------------------------
    def send(self, data: bytes) -> bool:
        if not self.alive:
            return False
        try:
            with self.lock:
                self.sock.sendall(data)
            return True
        except OSError:
            self.alive = False
            return False

    def error(self, message: str, level: int = ERROR) -> None:
        _log(f"client {self.peer}: {message}")
        self.send(text_message(message, level))

    # -- receiving --------------------------------------------------------------------
    def _recv_exact(self, n: int) -> Optional[bytes]:
        buf = b""
        while len(buf) < n:
            if self.owner.closing.is_set():
                return None
            try:
                chunk = self.sock.recv(n - len(buf))
            except socket.timeout:
                continue
            except OSError:
                return None
            if not chunk:
                return None
            buf += chunk
        return buf

    def handle(self):
        while self.alive and not self.owner.closing.is_set():
            head = self._recv_exact(3)
            if head is None:
                return
            size, ptype = struct.unpack(">HB", head)
            if size < 3:
                self.error(f"malformed package: size {size} < 3 (the header); closing the connection", EXCEPTION)
                return
            payload = self._recv_exact(size - 3)
            if payload is None:
                return
            try:
                self.dispatch(ptype, payload)
            except struct.error as exc:
                self.error(f"malformed '{chr(ptype)}' package ({len(payload)} bytes payload: {exc})")

    def dispatch(self, ptype: int, p: bytes) -> None:
        if ptype == V_REQUEST_PROTOCOL_VERSION:
            (v,) = struct.unpack(">H", p[:2]) if len(p) == 2 else (None,)
            if v is None:
                raise struct.error("expected uint16 protocol version")
            ok = v == PROTOCOL_VERSION
            if ok:
                self.version = v
            else:
                _log(f"client {self.peer}: protocol version {v} refused; this server speaks version 2")
            self.send(package(ptype, bytes([int(ok)])))
        elif ptype == V_GET_URCONTROL_VERSION:
            self.send(package(ptype, struct.pack(">IIII", *CONTROLLER_VERSION)))
        elif self.version is None and ptype != TEXT_MESSAGE:
            self.error(f"package '{chr(ptype) if 32 <= ptype < 127 else ptype}' before the protocol version was "
                       "negotiated; expected 'V' (request protocol version 2) first")
        elif ptype == SETUP_OUTPUTS:
            self.setup_outputs(p)
        elif ptype == SETUP_INPUTS:
            self.setup_inputs(p)
        elif ptype == START:
            ok = bool(self.recipes) and self.owner.can_start()
            if ok:
                self.started = True
                self.owner.request_start()
            else:
                self.error("start refused: no valid output recipe (send 'O' setup outputs first)"
                           if not self.recipes else "start refused: the run is over")
            self.send(package(ptype, bytes([int(ok)])))
        elif ptype == PAUSE:
            self.started = False
            self.send(package(ptype, b"\x01"))
        elif ptype == DATA_PACKAGE:
            self.receive_inputs(p)
        elif ptype == TEXT_MESSAGE:
            _log(f"client {self.peer} says: {self._text(p)}")
        else:
            self.error(f"unknown package type {ptype} ('{chr(ptype) if 32 <= ptype < 127 else '?'}'); expected one "
                       "of V v O I S P U M")

    @staticmethod
    def _text(p: bytes) -> str:
        if p:
            n = p[0]
            return p[1:1 + n].decode(errors="replace")
        return ""

    def setup_outputs(self, p: bytes) -> None:
        if self.started:
            self.error("setup outputs while started; expected 'P' (pause) first")
            self.send(package(SETUP_OUTPUTS, b"\x00"))
            return
        (freq,) = struct.unpack(">d", p[:8])
        names = _names(p[8:])
        types = [OUTPUTS[n][0] if n in OUTPUTS else "NOT_FOUND" for n in names]
        missing = [n for n, t in zip(names, types) if t == "NOT_FOUND"]
        rate = self.owner.rate
        rid = 0
        if missing:
            _log(f"client {self.peer}: unknown output variable(s) {', '.join(missing)}: NOT_FOUND")
        elif not (0 < freq <= rate + 1e-9 and math.isfinite(freq)):
            self.error(f"output frequency {freq:g} Hz; expected 0 < frequency <= {rate:g} Hz")
        else:
            every = max(1, int(round(rate / freq)))
            if abs(rate / every - freq) > 1e-6 * freq:
                _log(f"client {self.peer}: output frequency {freq:g} Hz served as {rate / every:g} Hz "
                     f"(every {every} samples of {rate:g} Hz)")
            rid = len(self.recipes) + 1
            self.recipes.append(Recipe(rid, names, every))
        self.send(package(SETUP_OUTPUTS, bytes([rid]) + ",".join(types).encode()))

    def setup_inputs(self, p: bytes) -> None:
        names = _names(p)
        types = []
        for n in names:
            if n not in INPUTS:
                types.append("NOT_FOUND")
            elif self.owner.input_owner.get(n, self) is not self:
                types.append("IN_USE")
            else:
                types.append(INPUTS[n])
        bad = [f"{n} ({t})" for n, t in zip(names, types) if t in ("NOT_FOUND", "IN_USE")]
        rid = 0
        if bad:
            _log(f"client {self.peer}: input variable(s) refused: {', '.join(bad)}")
        else:
            rid = len(self.inputs) + 1
            self.inputs[rid] = (names, struct.Struct(">" + "".join(FORMATS[t] for t in types)), types)
            for n in names:
                self.owner.input_owner[n] = self
        self.send(package(SETUP_INPUTS, bytes([rid]) + ",".join(types).encode()))

    def receive_inputs(self, p: bytes) -> None:
        if not p or p[0] not in self.inputs:
            self.error(f"data package for input recipe {p[0] if p else None}, which was not set up; expected "
                       "an id returned by 'I' (setup inputs)")
            return
        names, st, types = self.inputs[p[0]]
        vals = list(st.unpack(p[1:]))
        for n, t in zip(names, types):
            k = 6 if t.startswith("VECTOR6") else 3 if t.startswith("VECTOR3") else 1
            v, vals = (vals[:k] if k > 1 else vals[0]), vals[k:]
            self.owner.registers[n] = v


class _TcpServer(socketserver.ThreadingTCPServer):
    allow_reuse_address = True
    daemon_threads = True

    def __init__(self, addr, owner):
        self.owner = owner
        super().__init__(addr, Session)


class ServedRun:
    """The stepper of a :class:`~mbcd.sim.VirtualRobot` run, sample by sample, as frames; keeps
    every sample served for :meth:`log` when ``keep``. ``stepper``: a reset SimStepper;
    ``payload_mass`` kg."""

    def __init__(self, stepper, payload_mass: float = 0.0, keep: bool = True):
        self.st = stepper
        self.payload_mass = float(payload_mass)
        self.K = np.asarray(stepper.sensors.drive_gains, float)
        self.rows: list[Frame] = []
        self.keep = keep
        self.served = 0
        self._flange = stepper.model.nbody - 1

    @property
    def done(self) -> bool:
        return self.st.done

    def next_frame(self, registers: dict) -> Frame:
        st = self.st
        s = st.step()
        k = s.index * st.steps_per_sample
        cur = s.current
        d = st.data
        pos = d.xpos[self._flange]
        f = Frame(t=float(s.t), q=s.q, qd=s.qd, current=cur, i_target=s.i_target, tau_target=s.tau_target.copy(),
                  q_ref=st.q_ref[k], qd_ref=st.qd_ref[k], qdd_ref=st.qdd_ref[k], current_torque=cur * self.K,
                  force=s.force.copy(), tau_ext=s.tau_ext.copy(), collision=s.collision,
                  payload_mass=self.payload_mass, registers=registers,
                  pose=(float(pos[0]), float(pos[1]), float(pos[2]), *_rotvec(d.xmat[self._flange])))
        self.served += 1
        if self.keep:
            self.rows.append(f)
        return f

    def log(self, meta: dict):
        """The served samples as a :class:`mbcd.io.Log`: t (the RTDE timestamp), q, qd, current,
        i_target, tau_target, and the truth tau_ext and collision (not served)."""
        from ..io import Log

        R = self.rows
        if not R:
            return None
        st = lambda a: np.array([getattr(r, a) for r in R], float)
        return Log(t=st("t"), q=st("q"), qd=st("qd"), current=st("current"), i_target=st("i_target"),
                   tau_target=st("tau_target"), tau_ext=st("tau_ext"),
                   collision=np.array([r.collision for r in R], bool), meta=meta)


def _rotvec(xmat) -> tuple:
    """Rotation vector (rad) of a row-major 3x3 rotation matrix (MuJoCo's xmat)."""
    R = np.asarray(xmat, float).reshape(3, 3)
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    a = math.acos(c)
    if a < 1e-9:
        return (0.0, 0.0, 0.0)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sin(a)
    if s < 1e-6:  # near pi: the axis from the diagonal
        axis = np.sqrt(np.maximum((np.diag(R) + 1.0) / 2.0, 0.0))
        return tuple(float(x) for x in axis * a)
    return tuple(float(x) for x in w * (a / (2.0 * s)))


class RtdeServer:
    """Serve ``run`` (a :class:`ServedRun`) over RTDE v2 on ``host:port`` (module docstring).

    :meth:`serve` blocks: it waits for a client's start (at most ``wait`` s, None: forever),
    paces the run in real time at ``rate`` Hz and returns a summary dict once the run is over
    (or ``stop()`` was called). ``on_sample(frame)`` is called after each sample was sent.
    ``min_gap``: the least spacing of two sends, in periods (catching up, module docstring);
    ``gc_freeze``: move every object that exists when the run starts to the collector's
    permanent generation (:func:`gc.freeze`), so that a full collection during the run does
    not traverse the loaded modules (numpy, MuJoCo, the bindings); ``rt_priority``: run the
    calling (serving) thread and the server's threads under SCHED_FIFO at this priority (1-99;
    None: the normal scheduler); call :meth:`serve` from the thread that made the server."""

    def __init__(self, run: ServedRun, rate: float, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 on_sample: Optional[Callable] = None, min_gap: float = 0.25, gc_freeze: bool = True,
                 rt_priority: Optional[int] = None):
        from ..io.rtde_stream import GcPauses

        if not 0.0 <= min_gap < 1.0:
            raise ValueError(f"min_gap {min_gap!r} periods; expected 0 <= min_gap < 1")
        self.run, self.rate = run, float(rate)
        self.host, self.port = host, port
        self.on_sample = on_sample
        self.min_gap, self.gc_freeze, self.rt_priority = float(min_gap), bool(gc_freeze), rt_priority
        self.sessions: list[Session] = []
        self.input_owner: dict = {}
        self.registers: dict = {}
        self.closing = threading.Event()
        self._start = threading.Event()
        self._lock = threading.Lock()
        self.late = 0
        self.catch_up = 0
        self.max_lateness = 0.0
        # per served sample: due and send time (perf_counter s), step time (s, the frame after it)
        self._t, self._due, self._sent, self._step = array("d"), array("d"), array("d"), array("d")
        self.gc = GcPauses()
        if rt_priority is not None:
            # this thread serves; the listener and session threads started from here inherit the
            # policy, so none of them can be preempted by other processes while holding the GIL
            set_realtime(rt_priority)
        self._tcp = _TcpServer((host, port), self)
        self.port = self._tcp.server_address[1]
        self._thread = threading.Thread(target=self._tcp.serve_forever, kwargs={"poll_interval": LISTEN_POLL},
                                        daemon=True)
        self._thread.start()

    # -- sessions ---------------------------------------------------------------------
    def add_session(self, s: Session) -> None:
        with self._lock:
            self.sessions.append(s)

    def remove_session(self, s: Session) -> None:
        with self._lock:
            if s in self.sessions:
                self.sessions.remove(s)
            for n in [n for n, o in self.input_owner.items() if o is s]:
                del self.input_owner[n]

    def can_start(self) -> bool:
        return not self.run.done and not self.closing.is_set()

    def request_start(self) -> None:
        self._start.set()

    def stop(self) -> None:
        self.closing.set()
        self._start.set()

    # -- the run ----------------------------------------------------------------------
    def serve(self, wait: Optional[float] = None) -> dict:
        try:
            if not self._start.wait(wait) or self.closing.is_set():
                return self._summary(0, 0.0)
            if self.gc_freeze:
                gc.freeze()
            self.gc.install()
            return self._serve()
        finally:
            self.gc.remove()
            if self.gc_freeze:  # back to the collector: shutdown then frees them (no leak reports)
                gc.unfreeze()
            self.close()

    def _serve(self) -> dict:
        period = 1.0 / self.rate
        gap = self.min_gap * period
        perf, sleep = time.perf_counter, time.sleep
        t_a, due_a, sent_a, step_a = self._t.append, self._due.append, self._sent.append, self._step.append
        a = perf()
        frame = self.run.next_frame(self.registers)
        t0 = perf()
        step_a(t0 - a)
        k = sent = 0
        last = -math.inf
        while not self.closing.is_set():
            due = t0 + k * period
            at = due
            if last + gap > due:  # behind schedule: catch up, but never back to back
                at = last + gap
                self.catch_up += 1
            now = perf()
            if at > now:
                sleep(at - now)
                now = perf()
            late = now - due
            if late > 0.5 * period:
                self.late += 1
            if late > self.max_lateness:
                self.max_lateness = late
            self._broadcast(frame, k)
            last = now
            t_a(frame.t)
            due_a(due)
            sent_a(now)
            sent += 1
            if self.on_sample is not None:
                self.on_sample(frame)
            if self.run.done:
                break
            a = perf()
            frame = self.run.next_frame(self.registers)
            step_a(perf() - a)
            k += 1
        return self._summary(sent, perf() - t0)

    def timing(self) -> dict:
        """The run's timing as numpy arrays: ``t`` (each served sample's timestamp, s), ``due``
        and ``sent`` (``time.perf_counter`` s), ``step`` (s to step the sample), and the garbage
        collector's pauses ``gc_start`` (perf_counter s), ``gc_duration`` s, ``gc_generation``."""
        n = len(self._sent)
        return {"t": np.array(self._t, float), "due": np.array(self._due, float), "sent": np.array(self._sent, float),
                "step": np.array(self._step, float)[:n],
                **self.gc.arrays()}

    def _broadcast(self, frame: Frame, k: int) -> None:
        with self._lock:
            sessions = list(self.sessions)
        for s in sessions:
            if not s.started:
                continue
            for r in s.recipes:
                if k % r.every == 0 and not s.send(r.pack(frame)):
                    break

    def _summary(self, sent: int, wall: float) -> dict:
        """The run's summary: samples sent, late ones (sent more than half a period after they were
        due), the largest lateness, catch-up sends (sent ``min_gap`` after the previous one rather
        than when due), the closest two sends, the steps slower than a period, and GC pauses."""
        d = np.diff(np.array(self._sent, float))
        step = np.array(self._step, float)
        period = 1.0 / self.rate
        return {"samples": sent, "rate_hz": self.rate, "wall_s": wall, "late_samples": self.late,
                "max_lateness_ms": 1e3 * self.max_lateness, "catch_up_sends": self.catch_up,
                "min_send_gap_ms": None if d.size == 0 else 1e3 * float(d.min()),
                "slow_steps": int(np.sum(step > period)), "max_step_ms": 1e3 * float(step.max()) if step.size else None,
                "gc": self.gc.summary(), "host": self.host, "port": self.port}

    def close(self) -> None:
        self.closing.set()
        with self._lock:
            sessions = list(self.sessions)
        for s in sessions:
            try:
                s.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._tcp.shutdown()
        self._tcp.server_close()
