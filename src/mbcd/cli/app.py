"""The ``mbcd`` typer application.

One sub-module per command group. Every command is a module-level function taking the shared
options of :mod:`mbcd.cli.options`; the module's ``register(app)`` only adds its commands.
Errors are mapped to one line here, in :func:`run`, and nowhere else.
"""
from __future__ import annotations

import importlib
import sys

import typer

from ..errors import MbcdError

app = typer.Typer(
    name="mbcd",
    help="Model-based collision detection for robot arms: identify the dynamic model, estimate "
    "disturbance torques, detect collisions (Mamedov and Mikhel 2020).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Command groups, in roadmap order. A group whose module is missing is skipped so that
# a partial checkout still gives a working CLI.
_GROUPS = ("logs", "sim", "identify", "payload", "sweep", "observe", "detect", "serve", "monitor", "demo", "export")
_GROUPS += ("report",)  # mbcd report (issue 16)
_GROUPS += ("import_params",)  # mbcd import-params (issue 16)

for _name in _GROUPS:
    try:
        _mod = importlib.import_module(f"{__package__}.{_name}")
    except ModuleNotFoundError as exc:  # only the group module itself may be absent
        if exc.name != f"{__package__}.{_name}":
            raise
        continue
    _mod.register(app)


def run(args=None) -> None:
    """Entry point (``args``: the command line, default ``sys.argv[1:]``). mbcd's own errors
    (:class:`mbcd.errors.MbcdError`) and the ValueErrors the library raises on bad input become
    one line ``error: ...`` on stderr and exit code 2; click's usage errors stay one line with
    their own code (2)."""
    try:
        rc = app(args=args, standalone_mode=False)
        # Without standalone mode click returns the code of a typer.Exit instead of exiting.
        if isinstance(rc, int) and rc != 0:
            sys.exit(rc)
    except (MbcdError, ValueError) as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("aborted", err=True)
        sys.exit(130)
    except SystemExit:
        raise
    except _USAGE_ERRORS as exc:  # click usage errors carry their own message and exit code
        exc.show()
        sys.exit(exc.exit_code)


def _usage_error_types() -> tuple:
    """ClickException of click and of the copy that newer typer vendors (typer._click): a usage
    error raised by either must be one line, not a traceback."""
    types = []
    for name in ("click.exceptions", "typer._click.exceptions"):
        try:
            types.append(importlib.import_module(name).ClickException)
        except (ImportError, AttributeError):
            pass
    return tuple(types)


_USAGE_ERRORS = _usage_error_types()
