"""``mbcd demo``: the whole roadmap on the virtual UR10e (what ``make demo`` runs)."""
from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command()
    def demo(
        out: Path = typer.Option(Path("demo_out"), "--out", help="Output directory (report.html, summary.json)"),
        budget: float = typer.Option(20.0, "--excitation-budget", help="Seconds for the trajectory optimisation"),
        seed: int = typer.Option(7, "--seed"),
        json_out: bool = typer.Option(False, "--json", help="Print summary.json on stdout"),
    ):
        """Design excitation, simulate, identify, validate, observe, detect; write an HTML report."""
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
        from rich.table import Table

        from ..demo import STAGES, DemoConfig, run_demo, write_report
        from .common import print_json

        console = Console(stderr=json_out)
        cfg = DemoConfig(out=out, excitation_budget=budget, seed=seed)
        with Progress(TextColumn("{task.description:<16}"), BarColumn(), TimeElapsedColumn(),
                      console=console) as prog:
            tasks = {s: prog.add_task(s, total=1.0) for s in STAGES}

            def progress(stage, frac):
                prog.update(tasks[stage], completed=min(1.0, frac))

            result = run_demo(cfg, progress=progress)
            path = write_report(result, out)
            prog.update(tasks["report"], completed=1.0)
        s = result["summary"]
        if json_out:
            print_json(s)
            return
        t = Table(title="mbcd demo summary (virtual UR10e)")
        t.add_column("item")
        t.add_column("value")
        t.add_row("cond(W_b) of the exciting trajectory", f"{s['excitation']['cond']:.1f}")
        t.add_row("drive gains, max relative error", f"{max(s['drive_gains']['relative_error']):.3f}")
        noise = s["validation"]["injected_torque_noise"]
        for m in ("ols", "sdp"):
            if m not in s["validation"]:
                t.add_row(f"{m.upper()}", s["identification"][m]["status"])
                continue
            t.add_row(f"validation RMS {m.upper()}, N·m", " ".join(f"{x:.2f}" for x in s["validation"][m]["rms"]))
        t.add_row("injected torque noise σ, N·m", " ".join(f"{x:.2f}" for x in noise))
        for k, d in s.get("observers", {}).items():
            t.add_row(f"observer {k}: µs per sample", f"{d['us_per_sample']:.2f}")
        for k, d in s.get("detection", {}).get("collisions", {}).items():
            t.add_row(f"{k}: true onset / detected (s)", f"{d['true_onset']:.3f} / {d.get('first_time')}")
        t.add_row("total time, s", f"{sum(s['timings_s'].values()):.1f}")
        console.print(t)
        console.print(f"report: {path}")
