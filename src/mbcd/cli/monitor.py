"""``mbcd monitor``: live collision detection sample by sample from a UR robot over RTDE
(ur_rtde) or from project-CSV lines on stdin (the loop is :mod:`mbcd.workflow.monitor`)."""
from __future__ import annotations

import gc
import sys
from pathlib import Path
from typing import Optional

import typer

from . import options as opt
from .options import AsJson, Overwrite, StoredModel
from .output import err_console, print_json


def monitor(
    thresholds: Path = typer.Option(..., "--thresholds", help="thresholds JSON (mbcd thresholds)"),
    rtde: Optional[str] = typer.Option(None, "--rtde", metavar="HOST", help="read the robot at HOST over RTDE (ur_rtde)"),
    port: int = typer.Option(opt.RTDE_PORT, "--port", help="RTDE port (ur_rtde connects to 30004 only)"),
    frequency: float = typer.Option(500.0, "--frequency", help="sample rate asked of the robot (and expected on "
                                    "stdin), Hz"),
    stdin: bool = typer.Option(False, "--stdin", help="read project-CSV lines (header first) from stdin"),
    model: StoredModel = None,
    duration: Optional[float] = typer.Option(None, "--duration", help="stop after this many s of robot time"),
    events: Optional[Path] = typer.Option(None, "--events", help="write each event as a JSON line to this file (flushed per event)"),
    record: Optional[Path] = typer.Option(None, "--record", help="write the stream as the project CSV"),
    on_event: Optional[str] = typer.Option(None, "--on-event", metavar="CMD", help="run CMD once per event (not "
                                           "waited for; the event JSON is in $MBCD_EVENT)"),
    reconnect: float = typer.Option(10.0, "--reconnect", help="s to keep reconnecting after a lost connection"),
    timing: Optional[Path] = typer.Option(None, "--timing", help="--rtde: write each sample's read time, the poll "
                                          "loop's stalls and the GC pauses (.npz; for drop diagnostics)"),
    gc_freeze: opt.GcFreeze = True,
    rt_priority: opt.RtPriority = None,
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Detect collisions live, sample by sample; each event is one JSON line on stdout."""
    from mbcd.io.rtde_stream import CsvLineSource, GcPauses, StreamRecorder, UrRtdeSource, write_timing
    from mbcd.workflow.monitor import EventCommand, load_monitor, run_monitor

    _check_options(rtde, stdin, port, timing, rt_priority, (events, record, timing), overwrite)
    m = load_monitor(thresholds, model, rate=frequency)
    status = lambda text: err_console.print(f"monitor: {text}", highlight=False)  # noqa: E731
    source = (UrRtdeSource(rtde, frequency=frequency, reconnect=reconnect, on_status=status) if rtde
              else CsvLineSource(sys.stdin))
    recorder = None if record is None else StreamRecorder(
        record, m.n, meta={"robot": m.im.robot_name, "rate_hz": frequency, "source": f"mbcd monitor ({rtde or 'stdin'})",
                           "drive_gains": None if m.K is None else m.K.tolist()}, overwrite=overwrite)
    events_file = None if events is None else open(events, "w")
    command = None if on_event is None else EventCommand(on_event)
    live = _LiveView(m) if sys.stdout.isatty() else None
    from mbcd._realtime import DEFAULT_RT_PRIORITY, apply_realtime

    # before ur_rtde starts its receive thread (it inherits the policy); --stdin: no clock to keep
    restore = apply_realtime(rt_priority if rtde else 0, DEFAULT_RT_PRIORITY["monitor"], status)
    if gc_freeze:  # a full collection during the run then skips the objects of the loaded modules
        gc.freeze()
    pauses = GcPauses().install()

    emit = _emitter(live, events_file, command)
    try:
        if live is not None:
            with live:
                run_monitor(m, source, duration=duration, recorder=recorder, on_event=emit, on_tick=live.update)
        else:
            run_monitor(m, source, duration=duration, recorder=recorder, on_event=emit,
                        on_tick=None if command is None else (lambda *_: command.reap()))
    except KeyboardInterrupt:
        status("stopped")
    finally:
        restore()
        pauses.remove()
        if gc_freeze:  # back to the collector: shutdown then frees them (no leak reports)
            gc.unfreeze()
        if events_file is not None:
            events_file.close()
        if command is not None:
            command.wait()
        if timing is not None:
            write_timing(timing, {**source.timing(), **pauses.arrays()}, overwrite=overwrite)
    s = m.summary()
    if as_json:
        print_json({k: s[k] for k in ("samples", "dropped", "events", "latency_ms_p50", "latency_ms_p99")})
    else:
        err_console.print(f"monitor: {s['samples']} samples, {s['dropped']} dropped, {s['events']} event(s), "
                          f"latency p50 {_ms(s['latency_ms_p50'])} / p99 {_ms(s['latency_ms_p99'])} ms", highlight=False)


def _check_options(rtde, stdin, port, timing, rt_priority, outputs, overwrite) -> None:
    """The source and output checks, before anything connects or is written."""
    from mbcd.errors import InputError
    from mbcd.io.atomic import check_writable

    if (rtde is None) == (not stdin):
        raise InputError("expected one source: --rtde HOST or --stdin")
    if port != opt.RTDE_PORT:
        raise InputError(f"--port {port}: ur_rtde's RTDEReceiveInterface connects to port {opt.RTDE_PORT} only; "
                         "give the robot (or `mbcd serve`) its own --host instead")
    if rtde is None and (timing is not None or rt_priority):
        raise InputError("--timing and --rt-priority are for --rtde HOST; expected them with --rtde")
    for p in outputs:
        if p is not None:
            check_writable(p, overwrite)


def _emitter(live, events_file, command):
    """The per-event action: the live view or a JSON line on stdout, the --events file (flushed
    per event) and the --on-event command."""
    def emit(e):
        line = e.to_json()
        if live is not None:
            live.event(e)
        else:
            typer.echo(line)
        if events_file is not None:
            events_file.write(line + "\n")
            events_file.flush()
        if command is not None:
            command(e)
    return emit


def _ms(v) -> str:
    return "-" if v is None else f"{v:.3f}"


class _LiveView:
    """The terminal view (rich): per joint the estimate against its bounds, the sample rate,
    dropped samples and the last events."""

    def __init__(self, m):
        from rich.console import Console
        from rich.live import Live

        self.m = m
        self.rate = 0.0
        self.last = []
        self._live = Live(console=Console(), auto_refresh=False, transient=False)

    def __enter__(self):
        self._live.__enter__()
        return self

    def __exit__(self, *exc):
        self.update(self.m, self.rate)
        return self._live.__exit__(*exc)

    def event(self, e) -> None:
        self.last = (self.last + [e])[-5:]

    def update(self, m, rate: float) -> None:
        from rich.console import Group
        from rich.table import Table
        from rich.text import Text

        self.rate = rate
        t = Table(title=f"{rate:.0f} samples/s, {m.stats.samples} samples, {m.stats.dropped} dropped, "
                        f"{m.stats.events} event(s)")
        t.add_column("channel")
        t.add_column("joint", justify="right")
        for c in ("lower", "tau_d", "upper"):
            t.add_column(f"{c} N*m", justify="right")
        t.add_column("")
        for name, x, lo, up in m.view():
            for j in range(x.size):
                span = max(up[j] - lo[j], 1e-9)
                pos = int(round(20 * min(max((x[j] - lo[j]) / span, 0.0), 1.0)))
                bar = "[" + " " * pos + "|" + " " * (20 - pos) + "]"
                style = "red" if x[j] > up[j] or x[j] < lo[j] else ""
                t.add_row(name, str(j + 1), f"{lo[j]:+.2f}", Text(f"{x[j]:+.2f}", style=style), f"{up[j]:+.2f}",
                          Text(bar, style=style))
        ev = "\n".join(f"t = {e.time:.3f} s  joints {e.joints}  {e.channel_name}" for e in self.last) or "no events"
        self._live.update(Group(t, Text("last events:\n" + ev)), refresh=True)


def register(app: typer.Typer) -> None:
    """Add ``monitor`` to the mbcd app."""
    app.command("monitor")(monitor)
