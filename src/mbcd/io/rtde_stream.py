"""Live streams of samples: a UR robot over RTDE (``ur_rtde``), project-CSV lines (stdin), and
a recorder writing the stream as the project CSV while it runs.

A source is an iterator of :class:`StreamSample` (robot clock ``t`` s, ``q`` rad, ``qd``
rad/s, ``current`` A, ``i_target`` A or None, ``tau`` N*m or None, and ``received``: the
``time.perf_counter()`` at which the sample was read, for latency). The same C++ observers
and detectors consume it as a file (architecture.md): :class:`mbcd.workflow.monitor.Monitor`.

- :class:`UrRtdeSource`: ``rtde_receive.RTDEReceiveInterface(host, frequency)`` (the real
  ur_rtde client; it connects to port 30004). ur_rtde keeps the latest package only, so the
  source polls it and yields each new ``timestamp`` once; the values of one sample are read
  between two equal timestamps (a package that arrived in between is read again). A sample
  the poll missed shows as a timestamp gap (counted by the monitor as dropped). A lost
  connection is reported through ``on_status`` and reconnected (``reconnect`` s at most).
- :class:`CsvLineSource`: the project CSV (``# ...`` comment lines, the header line, then one
  sample per line) from a text stream such as stdin.
- :class:`StreamRecorder`: writes samples as the project CSV (``t, q, qd, i, i_target``),
  flushed at least every ``flush_every`` s; what it wrote reads back bit for bit.
- :class:`GcPauses`: this process's garbage-collector pauses (for the timing of a live run).
- :func:`drop_causes`: which of a client's dropped samples the server sent too close to the
  next one, which the client's poll loop missed while stalled, and which ur_rtde's receive
  thread folded (from ``mbcd serve --timing`` and ``mbcd monitor --timing``).
"""
from __future__ import annotations

import gc
import time
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Optional, TextIO

import numpy as np

from mbcd.errors import InputError, MissingDependencyError

from .log import parse_header

DEFAULT_PORT = 30004


@dataclass
class StreamSample:
    """One sample of a live stream (module docstring)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    current: Optional[np.ndarray] = None
    i_target: Optional[np.ndarray] = None
    tau: Optional[np.ndarray] = None
    received: float = 0.0


class GcPauses:
    """The garbage collector's pauses in this process (:data:`gc.callbacks`): per collection the
    start (``time.perf_counter`` s), duration (s) and generation; ``install`` / ``remove``."""

    def __init__(self):
        self._start, self._dur, self._gen = array("d"), array("d"), array("b")
        self._t = 0.0
        self._on = False

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t = time.perf_counter()
        else:
            self._dur.append(time.perf_counter() - self._t)
            self._start.append(self._t)
            self._gen.append(int(info.get("generation", -1)))

    def install(self) -> "GcPauses":
        if not self._on:
            gc.callbacks.append(self)
            self._on = True
        return self

    def remove(self) -> None:
        if self._on:
            gc.callbacks.remove(self)
            self._on = False

    def arrays(self) -> dict:
        return {"gc_start": np.array(self._start, float), "gc_duration": np.array(self._dur, float),
                "gc_generation": np.array(self._gen, int)}

    def summary(self) -> dict:
        """{"collections", "gen2", "max_ms", "total_ms", "over_1ms"}."""
        d = np.array(self._dur, float)
        return {"collections": int(d.size), "gen2": int(sum(g == 2 for g in self._gen)),
                "max_ms": 1e3 * float(d.max()) if d.size else 0.0, "total_ms": 1e3 * float(d.sum()),
                "over_1ms": int(np.sum(d > 1e-3))}


class UrRtdeSource:
    """Samples from a UR controller (or ``mbcd serve``) through ur_rtde's RTDEReceiveInterface.

    ``host``: the robot's address; ``frequency`` Hz asked of the controller; ``poll`` s
    between polls of ur_rtde's latest package; ``reconnect``: s to keep trying after the
    connection is lost (then the stream ends); ``on_status(text)``: connection messages.

    Timing (:meth:`timing`): each sample's timestamp and ``time.perf_counter`` when it was
    read, and every stall of the poll loop longer than ``stall`` s (the consumer of a sample,
    or the OS, held the loop up; a package that was ur_rtde's newest only during a stall is
    never seen)."""

    VARIABLES = ["timestamp", "actual_q", "actual_qd", "actual_current", "target_current"]

    def __init__(self, host: str, *, frequency: float = 500.0, poll: float = 1e-4, reconnect: float = 10.0,
                 connect_timeout: float = 10.0, on_status: Optional[Callable[[str], None]] = None,
                 stall: float = 4e-4):
        try:
            import rtde_receive
        except ImportError as exc:
            raise MissingDependencyError("live RTDE needs ur_rtde: pip install --only-binary=:all: ur-rtde") from exc
        self._mod = rtde_receive
        self.host, self.frequency, self.poll = host, float(frequency), float(poll)
        self.reconnect, self.connect_timeout = float(reconnect), float(connect_timeout)
        self.on_status = on_status or (lambda s: None)
        self.stall = float(stall)
        self.reconnects = 0
        self._r = None
        self._stop = False
        self._t, self._got = array("d"), array("d")  # per sample: timestamp, perf_counter read
        self._stall_from, self._stall_to = array("d"), array("d")  # poll-loop stalls (perf_counter s)

    def timing(self) -> dict:
        """numpy arrays: ``t`` (each sample's timestamp, s), ``received`` (perf_counter s), and the
        poll loop's stalls ``stall_from`` / ``stall_to`` (perf_counter s of the polls around it)."""
        return {"t": np.array(self._t, float), "received": np.array(self._got, float),
                "stall_from": np.array(self._stall_from, float), "stall_to": np.array(self._stall_to, float)}

    def _connect(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        last = None
        while not self._stop:
            try:
                self._r = self._mod.RTDEReceiveInterface(self.host, self.frequency, self.VARIABLES)
                return True
            except RuntimeError as exc:
                last = exc
            if time.monotonic() >= end:
                break
            time.sleep(0.2)
        if last is not None:
            self.on_status(f"cannot connect to {self.host}:{DEFAULT_PORT} ({str(last).splitlines()[0]})")
        return False

    def stop(self) -> None:
        self._stop = True

    def close(self) -> None:
        if self._r is not None:
            try:
                self._r.disconnect()
            except RuntimeError:
                pass
            self._r = None

    def __iter__(self) -> Iterator[StreamSample]:
        if not self._connect(self.connect_timeout):
            raise InputError(f"cannot connect to a robot at {self.host}:{DEFAULT_PORT} over RTDE; expected a UR "
                             "controller or `mbcd serve --host HOST` there")
        self.on_status(f"connected to {self.host}:{DEFAULT_PORT} at {self.frequency:g} Hz")
        last_t = None
        perf, sleep, stall, poll = time.perf_counter, time.sleep, self.stall, self.poll
        t_a, got_a, sf_a, st_a = self._t.append, self._got.append, self._stall_from.append, self._stall_to.append
        last_poll = None
        try:
            while not self._stop:
                r = self._r
                if not r.isConnected():
                    self.on_status(f"connection to {self.host} lost; reconnecting")
                    self.close()
                    if not self._connect(self.reconnect):
                        self.on_status(f"connection to {self.host} not re-established within {self.reconnect:g} s")
                        return
                    self.reconnects += 1
                    self.on_status(f"reconnected to {self.host}")
                    last_poll = None
                    continue
                t = r.getTimestamp()
                got = perf()
                if last_poll is not None and got - last_poll > stall:
                    sf_a(last_poll)
                    st_a(got)
                last_poll = got
                if t == last_t or t == 0.0:
                    sleep(poll)
                    continue
                while True:  # one sample: every value read between two equal timestamps
                    q, qd = r.getActualQ(), r.getActualQd()
                    cur, it = r.getActualCurrent(), r.getTargetCurrent()
                    t2 = r.getTimestamp()
                    if t2 == t:
                        break
                    t = t2
                last_t = t
                t_a(t)
                got_a(got)
                # the next poll's gap includes the consumer's time for this sample (a stall too)
                yield StreamSample(t, np.array(q), np.array(qd), np.array(cur), np.array(it), None, got)
        finally:
            self.close()


def drop_causes(server: dict, client: dict, rate: float, *, burst: float = 0.2, lag: float = 3e-4) -> dict:
    """Why each sample a client dropped was lost, from the server's timing (``RtdeServer.timing``:
    ``t``, ``sent``; optional ``gc_start``/``gc_duration``) and the client's
    (``UrRtdeSource.timing``: ``t``, ``stall_from``/``stall_to``; optional GC pauses ``gc_*``),
    both ``time.perf_counter`` s on one machine. A served sample between the client's first and
    last one that the client does not have is dropped; with ``w`` the time until the server's
    next send, it is counted as

    - ``server_burst``: ``w`` < ``burst`` periods: sent (nearly) back to back with the next one,
      so a client keeping only the newest package cannot see it;
    - ``client_stall``: the client's poll loop stalled from before the sample could have arrived
      (its send + ``lag`` s) until the next send (``client_stall_gc``: of those, stalls that
      overlapped a GC pause of the client's of half a period or more);
    - ``receiver``: neither: the server spaced it and the client polled, so ur_rtde's receive
      thread read it together with the next package (its thread was held up) and kept the last.

    Also ``server_late``: server sends more than half a period after they were due, and
    ``server_late_gc``: those whose delay overlapped a server GC pause of half a period or more.
    Returns these counts and ``dropped`` (the sum of the three causes)."""
    period = 1.0 / rate
    ks = np.rint(np.asarray(server["t"], float) * rate).astype(np.int64)
    kc = np.rint(np.asarray(client["t"], float) * rate).astype(np.int64)
    sent = np.asarray(server["sent"], float)
    out = {"dropped": 0, "server_burst": 0, "client_stall": 0, "client_stall_gc": 0, "receiver": 0,
           "server_late": 0, "server_late_gc": 0}
    if "due" in server:
        due = np.asarray(server["due"], float)
        late = np.nonzero(sent - due > 0.5 * period)[0]
        out["server_late"] = int(late.size)
        out["server_late_gc"] = int(sum(_overlaps(server, due[i], sent[i], 0.5 * period) for i in late))
    if kc.size == 0:
        return out
    inside = (ks >= kc[0]) & (ks <= kc[-1])
    missing = np.nonzero(inside & ~np.isin(ks, kc))[0]
    a, b = np.asarray(client["stall_from"], float), np.asarray(client["stall_to"], float)
    for i in missing:
        if i + 1 >= sent.size:
            continue
        s0, s1 = sent[i], sent[i + 1]
        out["dropped"] += 1
        if s1 - s0 < burst * period:
            out["server_burst"] += 1
            continue
        j = np.nonzero((a <= s0 + lag) & (b >= s1))[0]
        if j.size:
            out["client_stall"] += 1
            out["client_stall_gc"] += int(_overlaps(client, a[j[0]], b[j[0]], 0.5 * period))
        else:
            out["receiver"] += 1
    return out


def write_timing(path, arrays: dict, *, overwrite: bool = False) -> None:
    """Write a live run's timing (``RtdeServer.timing`` / ``UrRtdeSource.timing`` arrays, and GC
    pauses) as a numpy ``.npz`` file, atomically."""
    from .atomic import atomic_write

    with atomic_write(path, overwrite=overwrite, mode="wb") as f:
        np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()})


def read_timing(path) -> dict:
    """The arrays of a timing file written by :func:`write_timing`."""
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _overlaps(timing: dict, t0: float, t1: float, longer: float) -> bool:
    """Whether a GC pause of ``timing`` (``gc_start``, ``gc_duration``) of at least ``longer`` s
    overlaps [t0, t1]."""
    st = np.asarray(timing.get("gc_start", ()), float)
    if st.size == 0:
        return False
    du = np.asarray(timing["gc_duration"], float)
    return bool(np.any((du >= longer) & (st <= t1) & (st + du >= t0)))


class CsvLineSource:
    """Samples from project-CSV text lines (``stream``: e.g. ``sys.stdin``)."""

    def __init__(self, stream: TextIO, name: str = "stdin"):
        self.stream, self.name = stream, name

    def __iter__(self) -> Iterator[StreamSample]:
        layout, row = None, 0
        perf = time.perf_counter
        for line_no, line in enumerate(self.stream, 1):
            line = line.strip()
            if not line or (layout is None and line.startswith("#")):
                continue
            if layout is None:
                layout = parse_header([c.strip() for c in line.split(",")], file=self.name)
                g = layout.groups
                cols = {a: np.asarray(g[a]) for a in ("q", "qd", "current", "i_target", "tau") if a in g}
                if "current" not in cols and "tau" not in cols:
                    raise InputError("the stream has neither currents (i1..in) nor torques (tau1..n); expected one",
                                     file=self.name, row=None, column="i1")
                ncols = len(layout.names)
                continue
            row += 1
            parts = line.split(",")
            if len(parts) != ncols:
                raise InputError(f"{len(parts)} fields; expected {ncols} as in the header", file=self.name, row=row)
            try:
                v = np.array([float(x) for x in parts])
            except ValueError:
                raise InputError("not a number in the line; expected numbers", file=self.name, row=row) from None
            got = perf()
            yield StreamSample(float(v[layout.t]), v[cols["q"]], v[cols["qd"]],
                               v[cols["current"]] if "current" in cols else None,
                               v[cols["i_target"]] if "i_target" in cols else None,
                               v[cols["tau"]] if "tau" in cols else None, got)
        if layout is None:
            raise InputError("the stream ended before a header line; expected t,q1..,qd1..,i1.. lines", file=self.name)


class StreamRecorder:
    """Write samples as the project CSV to ``path`` while they come (flushed every
    ``flush_every`` s and at :meth:`close`). Columns: t, q, qd, and i, i_target, tau when the
    first sample has them. Numbers are written as the shortest repr that round-trips."""

    def __init__(self, path, n_joints: int, *, meta: Optional[dict] = None, overwrite: bool = False,
                 flush_every: float = 0.5):
        from .atomic import check_writable
        from .csv import META_TAG, META_VERSION, meta_json

        self.path = Path(path)
        check_writable(self.path, overwrite)
        self.n, self.meta = n_joints, dict(meta or {})
        self._head = f"# {META_TAG} v{META_VERSION} {meta_json(self.meta)}\n"
        self._f = None
        self._groups = None
        self.flush_every = float(flush_every)
        self._last_flush = time.monotonic()
        self.rows = 0

    def _open(self, s: StreamSample) -> None:
        from .log import column_names

        self._groups = [g for g in ("tau", "current", "i_target") if getattr(s, g) is not None]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", newline="")
        self._f.write(self._head + ",".join(column_names(self.n, self._groups)) + "\n")

    def write(self, s: StreamSample) -> None:
        if self._f is None:
            self._open(s)
        parts = [repr(float(s.t))]
        for a in ("q", "qd", *self._groups):
            parts.extend(map(repr, np.asarray(getattr(s, a), float).tolist()))
        self._f.write(",".join(parts) + "\n")
        self.rows += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_every:
            self._f.flush()
            self._last_flush = now

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None
