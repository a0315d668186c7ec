"""Live monitoring benchmark (issue 15): `mbcd serve` runs the virtual UR10e over RTDE at 500 Hz
on its own loopback address with a push, `mbcd monitor --rtde` reads it through ur_rtde; the
monitor's drops, p50/p99 latency (sample read -> detector decision), detection delay after the
push onset, and the CPU use of both processes are reported.

    python benchmarks/monitor.py [--minutes 10] [--json FILE] [--rt-priority N] [--catch-up-gap G]

Drop causes (`mbcd serve --timing` and `mbcd monitor --timing`, joined on the shared monotonic
clock by mbcd.io.rtde_stream.drop_causes): a dropped sample the server sent (nearly) back to back
with the next one (server_burst), one that fell in a stall of the monitor's poll loop
(client_stall), and one ur_rtde's receive thread folded into the next package (receiver); plus
the server's late sends and the GC pauses of both processes. --rt-priority N (default 10; 0: the
normal scheduler) runs both processes under SCHED_FIFO (`--rt-priority`: the server at N, the
monitor one above, so that the virtual robot's step never holds up the reader), which needs root
or an rtprio limit. --cpu C (default: the last CPU; -1: no pinning) pins both processes to CPU C:
a stall of the CPU the monitor runs on (this machine is a VM whose vCPUs stop for a few ms at
times, under any priority) then stops the virtual robot too, so no sample falls due unseen; a
real robot is another machine and keeps sending. The 1-minute load average is sampled every 5 s
during the run.

Thresholds: fitted with `mbcd thresholds` on two simulated 8 s collision-free holds (no tau
columns: tau = K i as live) with a model holding the virtual robot's truth.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mbcd.io.rtde_stream import drop_causes, read_timing

CLI = [sys.executable, "-c", "from mbcd.cli import main; main()"]
HOST = "127.0.0.91"


def _setup(d: Path) -> Path:
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e
    from mbcd.sim import default_truth, simulate

    r = ur10e()
    truth = default_truth(r)
    IdentifiedModel.from_standard(r, truth.robot.parameters.vector, method="truth", drive_gains=truth.drive_gains,
                                  friction_sign_velocity=truth.sign_velocity).to_json(d / "model.json")
    for seed in (5, 6):
        log = simulate(r, preset="hold", duration=8.0, rate=500.0, seed=seed).log
        write_log(dataclasses.replace(log, tau=None, tau_target=None, tau_ext=None, collision=None),
                  d / f"hold{seed}.csv")
    subprocess.run([*CLI, "thresholds", "--model", str(d / "model.json"), "--data", str(d / "hold5.csv"),
                    str(d / "hold6.csv"), "--out", str(d / "thr.json")], check=True, capture_output=True)
    return d / "thr.json"


def _cpu(pid_times) -> float:
    return pid_times.ru_utime + pid_times.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--push", type=float, default=8.0, help="push onset, s")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--rt-priority", type=int, default=10, help="SCHED_FIFO priority of the server (the monitor: "
                    "one above; 0: the normal scheduler)")
    ap.add_argument("--cpu", type=int, default=(os.cpu_count() or 1) - 1,
                    help="pin both processes to this CPU (default: the last one; -1: no pinning)")
    ap.add_argument("--catch-up-gap", type=float, default=0.25, help="mbcd serve --catch-up-gap (periods)")
    ap.add_argument("--no-gc-freeze", action="store_true", help="run both processes without gc.freeze")
    a = ap.parse_args()
    rt = [] if a.rt_priority <= 0 else ["--rt-priority", str(a.rt_priority)]
    rt_mon = [] if a.rt_priority <= 0 else ["--rt-priority", str(a.rt_priority + 1)]
    cpu = None if a.cpu < 0 else a.cpu
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    gcf = ["--no-gc-freeze"] if a.no_gc_freeze else []
    dur = 60.0 * a.minutes
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        thr = _setup(d)
        load0 = os.getloadavg()
        srv = subprocess.Popen([*CLI, "serve", "--preset", "hold", "--duration", f"{dur:g}", "--rate", "500",
                                "--collision", f"push:t={a.push:g},link=forearm_link,force=80", "--host", HOST,
                                "--json", "--timing", str(d / "served.npz"), "--catch-up-gap", f"{a.catch_up_gap:g}",
                                *rt, *gcf], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=pin)
        t0 = time.monotonic()
        mon = subprocess.Popen([*CLI, "monitor", "--thresholds", str(thr), "--rtde", HOST, "--duration",
                                f"{dur - 0.1:g}", "--reconnect", "2", "--json", "--timing", str(d / "monitor.npz"),
                                *rt_mon, *gcf], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=pin)
        loads = []
        while True:  # the machine's load while both run
            loads.append(os.getloadavg()[0])
            try:
                mon.wait(timeout=5.0)
                break
            except subprocess.TimeoutExpired:
                pass
        m_out, m_err = mon.communicate()
        s_out, s_err = srv.communicate(timeout=120)
        wall = time.monotonic() - t0
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        if mon.returncode or srv.returncode:
            sys.exit(f"monitor exit {mon.returncode}: {m_err[-2000:]}\nserve exit {srv.returncode}: {s_err[-2000:]}")
        st, ct = read_timing(d / "served.npz"), read_timing(d / "monitor.npz")
    lines = [json.loads(x) for x in m_out.splitlines() if x.startswith("{")]
    events, summary = lines[:-1], lines[-1]
    served = json.loads(s_out)
    causes = drop_causes(st, ct, 500.0)
    stall = 1e3 * (ct["stall_to"] - ct["stall_from"])
    first = next((e for e in events if e["time"] >= a.push), None)
    res = {"minutes": a.minutes, "rate_hz": 500.0,
           "rt_priority": None if a.rt_priority <= 0 else {"serve": a.rt_priority, "monitor": a.rt_priority + 1},
           "cpu": cpu,
           "catch_up_gap_periods": a.catch_up_gap, "gc_freeze": not a.no_gc_freeze, "monitor": summary,
           "served": served, "drop_causes": causes,
           "monitor_poll_stalls": {"over_1ms": int(np.sum(stall > 1.0)), "over_2ms": int(np.sum(stall > 2.0)),
                                   "max_ms": float(stall.max()) if stall.size else 0.0},
           "monitor_gc": {"collections": int(ct["gc_duration"].size), "gen2": int(np.sum(ct["gc_generation"] == 2)),
                          "max_ms": 1e3 * float(ct["gc_duration"].max()) if ct["gc_duration"].size else 0.0},
           "detection_delay_ms": None if first is None else 1e3 * (first["time"] - a.push),
           "events": len(events), "false_alarms_before_push": sum(e["time"] < a.push for e in events),
           "cpu_s_both_processes_incl_setup": _cpu(ru), "wall_s": wall,
           "cpu_percent_of_one_core": 100.0 * _cpu(ru) / wall,
           "load_average_before": load0, "load_average_after": os.getloadavg(),
           "load_1min_during": {"mean": float(np.mean(loads)) if loads else None,
                                "max": float(np.max(loads)) if loads else None},
           "machine": f"{platform.machine()} {platform.system()}, {os.cpu_count()} cores"}
    c, sv, ld = causes, served, res["load_1min_during"]
    rows = [("samples read / served", f"{summary['samples']} / {sv['samples']}"),
            ("dropped (server burst / client stall / ur_rtde receiver)",
             f"{summary['dropped']} ({c['server_burst']} / {c['client_stall']} / {c['receiver']})"),
            ("server late sends, max lateness", f"{sv['late_samples']}, {sv['max_lateness_ms']:.1f} ms"),
            ("monitor poll stalls > 1 ms, max", f"{res['monitor_poll_stalls']['over_1ms']}, "
                                                f"{res['monitor_poll_stalls']['max_ms']:.1f} ms"),
            ("GC pauses > 1 ms: server / monitor", f"{sv['gc']['over_1ms']} / {int(np.sum(ct['gc_duration'] > 1e-3))}"),
            ("latency p50 / p99", f"{summary['latency_ms_p50']:.3f} / {summary['latency_ms_p99']:.3f} ms"),
            ("detection delay after the push", "none" if first is None else f"{res['detection_delay_ms']:.1f} ms"),
            ("CPU (both, % of one core)", f"{res['cpu_percent_of_one_core']:.0f}"),
            ("load 1 min during (mean / max)", f"{ld['mean']:.2f} / {ld['max']:.2f}")]
    w = max(len(r[0]) for r in rows)
    print(f"live monitoring, {a.minutes:g} min at 500 Hz, rt priority {res['rt_priority']}, cpu {cpu}",
          file=sys.stderr)
    for k, v in rows:
        print(f"  {k:<{w}}  {v}", file=sys.stderr)
    print(json.dumps(res, indent=2))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
