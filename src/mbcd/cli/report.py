"""``mbcd report`` (issue 16): an HTML report of an identified model on the user's own runs.
The computation is :func:`mbcd.workflow.report.compute_report`, the HTML
:func:`mbcd.report.user.write_user_report`."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from . import options as opt
from .options import AsJson, LogFormat, Model, Overwrite, Runs
from .output import console, numbers, print_json


def report(
    ctx: typer.Context,
    model: Model,
    data: Runs,
    out: opt.out("DIR to write report.html (figures embedded) and summary.json to (created if missing)"),
    format: LogFormat = None,
    thresholds: Optional[Path] = typer.Option(
        None, "--thresholds", help="THR.json (mbcd thresholds): also run mbcd detect on every run and draw the "
                                   "estimates against the bounds with the events"),
    compare: List[Path] = typer.Option(
        [], "--compare", metavar="OTHER.json", help="another model to validate on the same runs, side by side "
                                                    "(repeat --compare for several)"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Report a model on runs: torque fit (RMS and relative error against the raw current, as
    mbcd validate), parameters with standard deviations, eq. 8's LMI eigenvalues, friction
    curves, and with --thresholds the detection; --compare sets other models beside it."""
    from ..report.user import write_user_report
    from ..workflow.report import compute_report

    runs = opt.runs(ctx, data)
    for extra in ctx.args:  # `--compare A.json B.json`: B.json would arrive as a run
        if str(extra).lower().endswith(".json"):
            from ..errors import InputError

            raise InputError("a model file among the runs; expected --compare before each model to compare "
                             "(--compare A.json --compare B.json)", file=extra)
    res = compute_report(model, runs, format=format, thresholds=thresholds, compare=compare,
                         out=out, overwrite=overwrite)
    path = write_user_report(res, out, overwrite=overwrite)
    if as_json:
        print_json(res.summary())
        return
    for r in res.runs:
        console.print(f"{r.data}: RMS against the measured torque (raw) {numbers(r.validations[0].rms)} N*m",
                      highlight=False)
    for m in res.models:
        if not m.consistent:
            console.print(f"{m.label}: not physically consistent (eq. 8), smallest LMI eigenvalue "
                          f"{float(m.lmi.min()):.3g}", highlight=False)
    console.print(f"wrote {path} ({res.figures} figures) and {Path(out) / 'summary.json'}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``report`` to the mbcd app."""
    app.command("report", context_settings=opt.SEVERAL_RUNS)(report)
