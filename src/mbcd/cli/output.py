"""Everything the CLI prints goes through here: rich consoles (stdout, stderr), ``--json``
output and one-line warnings. Errors are printed once, by :func:`mbcd.cli.app.run`."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import typer
from rich.console import Console

# soft_wrap: a long message stays one line when the output is piped or logged (no 80-column wrap)
console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)


def print_json(obj) -> None:
    """Machine-readable output on stdout (``--json``): strict JSON, a non-finite number (an
    unbounded value, e.g. a joint without a rest band, or NaN: none) written as null."""

    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, np.ndarray):
            return clean(o.tolist())
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            o = o.item()
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, Path):
            return str(o)
        return o

    typer.echo(json.dumps(clean(obj), allow_nan=False))


def warn(message: str) -> None:
    """One stderr line ``warning: ...``."""
    from rich.markup import escape

    err_console.print(f"[yellow]warning:[/yellow] {escape(message)}", highlight=False)


def numbers(values, fmt: str = ".3f") -> str:
    """'[1.000, 2.000]': a per-joint vector on one line."""
    return "[" + ", ".join(format(float(x), fmt) for x in values) + "]"
