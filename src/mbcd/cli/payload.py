"""``mbcd payload``: identify the payload on the flange with the arm model fixed (issue 14).
The pipeline is :func:`mbcd.workflow.payload.identify_payload_runs`."""
from __future__ import annotations

from typing import List, Optional

import typer

from . import options as opt
from .options import AsJson, LogFormat, Model, Overwrite, Rows, Runs, Topic
from .output import console, print_json


def payload(
    ctx: typer.Context,
    model: Model,
    data: Runs,
    out: opt.out("LOADED.json to write: the arm model plus the payload"),
    format: LogFormat = None,
    rows: Rows = None,
    topic: Topic = None,
    mass: Optional[float] = typer.Option(None, "--mass", metavar="KG", help="known payload mass, kg (held fixed)"),
    static: bool = typer.Option(False, "--static", help="the runs are static holds: mass and centre of mass only"),
    friction: bool = typer.Option(False, "--friction", help="also fit per-joint friction changes [dfv dfc dfo] "
                                                            "with the load on (applied with the payload)"),
    weights: str = typer.Option("joint", "--weights", help="joint (rows of each joint by 1/its residual RMS) | "
                                                           "none"),
    reference: Optional[List[str]] = typer.Option(
        None, "--reference", metavar="RUN", help="tare: an unloaded run of the same motion (FILE or FILE@A:B; "
        "repeat for several); the arm model's error along the payload's columns is fitted on it and removed"),
    min_speed: Optional[float] = typer.Option(
        None, "--min-speed", metavar="RAD_S", help="leave out the rows of a joint slower than this (around its "
        "velocity reversals, where the filtered acceleration is wrong); default 0.1 (REVERSAL_SPEED), 0: every row"),
    overwrite: Overwrite = False,
    as_json: AsJson = False,
) -> None:
    """Estimate the payload (mass, centre of mass, inertia) with the arm's parameters and drive
    gains held fixed; write the arm model plus the payload."""
    from ..workflow.payload import identify_payload_runs

    res = identify_payload_runs(model, opt.runs(ctx, data), out=out, format=format, rows=rows, topic=topic,
                                mass=mass, static=static, friction=friction, weights=weights, reference=reference,
                                min_speed=min_speed, overwrite=overwrite)
    if as_json:
        print_json(res.summary())
        return
    _print_fit(res.fit)
    console.print(f"wrote {out}")


def _print_fit(fit) -> None:
    """Each reported quantity with its std and whether the data determine it."""
    std, det = fit.std, set(fit.determined)

    def val(name, v, s, unit, f):
        tag = "determined" if name in det else "NOT determined"
        sd = "fixed" if s is None else f"+- {s:{f}}"
        return f"  {name:6s} {v:{f}} {sd} {unit}  ({tag})"

    lines = ["payload (last joint frame; inertia about the centre of mass):",
             val("mass", fit.mass, std["mass"], "kg", ".4f")]
    lines += [val(f"com_{a}", c, s, "m", ".4f") for a, c, s in zip("xyz", fit.com, std["com"])]
    if fit.inertia is None:
        lines.append("  inertia not identified (static holds): a point mass is applied")
    else:
        I = fit.inertia
        for k, (name, (i, j)) in enumerate(zip(("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz"),
                                               ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))):
            lines.append(val(name, I[i, j], std["inertia"][k], "kg*m^2", ".5f"))
    lines.append(f"rank {fit.rank} of {fit.singular_values.size} fitted columns; residual RMS "
                 f"{', '.join(f'{v:.2f}' for v in fit.residual_rms)} N*m (arm alone "
                 f"{', '.join(f'{v:.2f}' for v in fit.residual_rms_arm)})")
    if "reference" in fit.info:
        kind = fit.info["covariance"].get("tare")
        lines.append(f"tare: the arm model's error along the payload's columns removed ({kind} covariance of the runs)")
    for c in fit.combinations:
        lines.append(f"  poorly excited: {c['combination']} (relative singular value "
                     f"{c['relative_singular_value']:.2g})")
    console.print("\n".join(lines), highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``payload`` to the mbcd app."""
    app.command("payload", context_settings=opt.SEVERAL_RUNS)(payload)
