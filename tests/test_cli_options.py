"""Issue 12/13/16: every shared option is defined once (mbcd.cli.options) and reads the same in
every command; one registration style; errors are one line with exit 2 from any command;
`identify --data A B` like `thresholds --data A B`; `info --data FILE`."""
from __future__ import annotations

import ast
import contextlib
import io
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import typer

from mbcd.cli import options
from mbcd.cli.app import app, run

CLI = pathlib.Path(options.__file__).parent


def mbcd(*args):
    """(exit code, stdout, stderr) of the entry point's run, in process."""
    out, err, code = io.StringIO(), io.StringIO(), 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            run([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code or 0
    return code, out.getvalue(), err.getvalue()


def _commands() -> dict:
    return typer.main.get_command(app).commands


def _option(cmd, flag: str):
    return next((p for p in cmd.params if flag in getattr(p, "opts", ())), None)


def test_format_help_is_the_same_in_every_command_and_lists_the_io_formats():
    from mbcd.io import log_formats
    from mbcd.io.export import EXPORT_FORMATS

    helps = {name: _option(cmd, "--format").help for name, cmd in _commands().items() if _option(cmd, "--format")}
    log_readers = {n: h for n, h in helps.items() if n not in ("export", "import-params")}
    assert set(log_readers) == {"info", "convert", "drive-gains", "identify", "payload", "validate", "observe",
                                "thresholds", "detect", "report"}
    assert set(log_readers.values()) == {options.FORMAT_HELP}
    assert all(f in options.FORMAT_HELP for f in log_formats())
    # `export --format` is the output format of a trajectory, not a log format
    assert all(f in helps["export"] for f in EXPORT_FORMATS)
    # `import-params --format` is a parameter table's
    from mbcd.io.params_table import TABLE_FORMATS

    assert all(f in helps["import-params"] for f in TABLE_FORMATS)


def test_json_is_one_parameter_name_and_one_help_everywhere():
    found = {name: _option(cmd, "--json") for name, cmd in _commands().items()}
    assert all(p is not None for p in found.values()), [n for n, p in found.items() if p is None]
    assert {p.name for p in found.values()} == {"as_json"}
    assert len({p.help for p in found.values()}) == 1


def _declared_flags(path) -> set:
    """The option names given to typer.Option(...) calls in a module."""
    flags = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and ast.unparse(node.func) == "typer.Option":
            flags |= {a.value for a in node.args if isinstance(a, ast.Constant) and str(a.value).startswith("--")}
    return flags


SHARED = ("--robot", "--data", "--rows", "--format", "--topic", "--model", "--out", "--overwrite", "--json",
          "--drive-gains", "--observer", "--gain", "--beta", "--cutoff", "--time-constant", "--band-pass",
          "--two-channel", "--friction-sign", "--sign-velocity", "--plot")


def test_shared_options_are_declared_in_the_options_module_only():
    assert set(SHARED) <= _declared_flags(CLI / "options.py")
    for path in CLI.glob("*.py"):
        if path.name != "options.py":
            assert not _declared_flags(path) & set(SHARED), (path.name, _declared_flags(path) & set(SHARED))


def test_rows_help_says_1_based_inclusive():
    for name, cmd in _commands().items():
        for flag in ("--rows", "--data", "--rows-loaded", "--rows-unloaded"):
            p = _option(cmd, flag)
            if p is not None:
                assert "1-based, inclusive" in p.help, (name, flag)


def test_observer_help_lists_the_observer_kinds():
    from mbcd.observers import KINDS

    for name in ("thresholds", "observe", "detect"):
        h = _option(_commands()[name], "--observer").help
        assert all(k in h for k in KINDS), name


def test_friction_sign_help_names_the_library_defaults():
    from mbcd.identification.friction import DEAD_BAND_VELOCITY
    from mbcd.identification.friction_sign import DEFAULT_SIGN_VELOCITY

    assert f"v = {DEFAULT_SIGN_VELOCITY:g} rad/s" in _option(_commands()["identify"], "--friction-sign").help
    h = _option(_commands()["identify"], "--sign-velocity").help
    assert f"smooth default {DEFAULT_SIGN_VELOCITY:g}" in h and f"dead-band default {DEAD_BAND_VELOCITY:g}" in h


def test_one_registration_style():
    """Commands are module-level functions of their group's module (no closures in register)."""
    for name, cmd in _commands().items():
        fn = cmd.callback
        assert "<locals>" not in fn.__qualname__ and fn.__module__.startswith("mbcd.cli."), name


def test_no_cli_module_imports_another_ones_private_names_or_catches_mbcd_errors():
    for path in CLI.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level >= 1:
                assert not [a.name for a in node.names if a.name.startswith("_")], path.name
            if isinstance(node, ast.ExceptHandler) and path.name != "app.py":
                assert "MbcdError" not in ast.unparse(node.type or ast.Name("x")), path.name


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two short exciting runs of the nominal UR10e (t, q, qd, tau)."""
    from mbcd.identification.excitation import FourierTrajectory
    from mbcd.io import Log, write_log
    from mbcd.robots import ur10e

    d = tmp_path_factory.mktemp("cli_options")
    r = ur10e()
    rng = np.random.default_rng(3)
    for k in (1, 2):
        ft = FourierTrajectory(a=0.1 * rng.standard_normal((6, 4)), b=0.1 * rng.standard_normal((6, 4)),
                               period=8.0, q_start=[0, -1.5, 1.0, -1.0, 1.5, 0])
        t, q, qd, qdd = ft.sample(100.0)
        write_log(Log(t=t, q=q, qd=qd, tau=r.inverse_dynamics(q, qd, qdd)), d / f"run{k}.csv")
    return d


def test_identify_takes_several_runs_after_one_data(runs, tmp_path):
    a, b = runs / "run1.csv", f"{runs / 'run2.csv'}@1:600"
    code, out, err = mbcd("identify", "--data", a, b, "--method", "ols", "--out", tmp_path / "one.json", "--json")
    assert code == 0, err
    code, _, err = mbcd("identify", "--data", a, "--data", b, "--method", "ols", "--out", tmp_path / "two.json")
    assert code == 0, err
    assert (tmp_path / "one.json").read_text() == (tmp_path / "two.json").read_text()
    assert json.loads(out)["method"] == "ols"


def test_identify_fits_the_stribeck_term_by_default_and_names_its_conflict_with_a_dead_band(runs, tmp_path):
    """`mbcd identify` runs identify(stribeck=True) unless told --no-stribeck; the data here (the
    nominal model's torque, no Stribeck term, 0.05 N*m sensor noise) give no joint the 5 % gain,
    so the model is the linear one either way, and the --json summary says so. A dead-band sign
    turns it off by default; asking for both is refused naming both options."""
    import dataclasses

    from mbcd.io import read_log, write_log

    log = read_log(runs / "run1.csv")
    a = tmp_path / "noisy.csv"
    write_log(dataclasses.replace(log, tau=log.tau + np.random.default_rng(4).normal(0, 0.05, log.tau.shape)), a)
    code, out, err = mbcd("identify", "--data", a, "--method", "ols", "--out", tmp_path / "on.json", "--json")
    assert code == 0, err
    st = json.loads(out)["stribeck"]
    assert st["joints"] == [1, 2, 3, 4, 5, 6] and st["kept"] == [] and st["min_gain"] == 0.05
    code, out, err = mbcd("identify", "--data", a, "--method", "ols", "--no-stribeck", "--out", tmp_path / "off.json",
                          "--json")
    assert code == 0 and json.loads(out)["stribeck"] is None, err
    on, off = json.loads((tmp_path / "on.json").read_text()), json.loads((tmp_path / "off.json").read_text())
    assert on["standard"] == off["standard"] and on["nonlinear_friction"] is None
    code, out, err = mbcd("identify", "--data", a, "--method", "ols", "--friction-sign", "dead_band",
                          "--out", tmp_path / "db.json", "--json")
    assert code == 0 and json.loads(out)["stribeck"] is None, err
    code, _, err = mbcd("identify", "--data", a, "--method", "ols", "--friction-sign", "dead_band", "--stribeck",
                        "--out", tmp_path / "db2.json")
    assert code == 2 and "dead_band" in err and "--friction-sign" in err and "Traceback" not in err
    assert not (tmp_path / "db2.json").exists()


def test_info_takes_data_like_the_other_commands(runs):
    f = runs / "run1.csv"
    code, positional, err = mbcd("info", f, "--json")
    assert code == 0, err
    code, by_option, err = mbcd("info", "--data", f, "--json")
    assert code == 0, err
    assert json.loads(by_option) == json.loads(positional) and json.loads(by_option)["n_samples"] == 801
    code, rows, _ = mbcd("info", "--data", f"{f}@11:110", "--json")
    assert code == 0 and json.loads(rows)["n_samples"] == 100
    for args in (["info"], ["info", "ur10e", "--data", f]):  # one of them, not none or both
        code, _, err = mbcd(*args)
        assert code == 2 and "--data" in err and "Traceback" not in err


@pytest.mark.parametrize("args", [
    ["info", "--data", "{d}/missing.csv"],
    ["convert", "{d}/missing.csv", "{d}/x.csv"],
    ["identify", "--data", "{d}/missing.csv", "--out", "{d}/m.json"],
    ["validate", "--model", "{d}/missing.json", "--data", "{d}/run1.csv"],
    ["drive-gains", "--unloaded", "{d}/missing.csv", "--loaded", "{d}/run1.csv", "--load-mass", "1"],
    ["observe", "--model", "{d}/missing.json", "--data", "{d}/run1.csv", "--out", "{d}/o.csv"],
    ["thresholds", "--model", "{d}/missing.json", "--data", "{d}/run1.csv", "--out", "{d}/t.json"],
    ["detect", "--thresholds", "{d}/missing.json", "--data", "{d}/run1.csv"],
    ["excite", "--limits", "{d}/missing.json", "--out", "{d}/e.json"],
    ["excite-sweep", "--limits", "{d}/missing.json", "--out", "{d}/s.json"],
    ["simulate", "--noise", "maybe", "--out", "{d}/s.csv"],
    ["export", "--trajectory", "{d}/missing.json", "--out", "{d}/x.script"],
    ["export-urdf", "--model", "{d}/missing.json", "--out", "{d}/x.urdf"],
    ["export-cpp", "--model", "{d}/missing.json", "--thresholds", "{d}/missing.json", "--out-dir", "{d}/cfg"],
    ["identify", "--data", "{d}/run1.csv", "--drive-gains", "1,2", "--out", "{d}/m.json"],
    ["observe", "--model", "{d}/missing.json", "--observer", "nope", "--data", "{d}/run1.csv", "--out", "{d}/o.csv"],
])
def test_an_error_from_any_command_is_one_line_with_exit_2(runs, args):
    code, out, err = mbcd(*[a.format(d=runs) for a in args])
    assert code == 2, (args, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), (args, err)


def test_the_entry_point_maps_a_library_value_error_to_one_line(runs, tmp_path):
    """A ValueError of the library on bad input (an unknown observer kind) through the real
    entry point: one line, exit 2, no traceback."""
    from mbcd.identification import compute_base_parameters
    from mbcd.identification.model import IdentifiedModel
    from mbcd.robots import ur10e

    r = ur10e()
    b = compute_base_parameters(r)
    pi = r.parameters.vector
    IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, method="nominal").to_json(tmp_path / "model.json")
    p = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "observe", "--model",
                        str(tmp_path / "model.json"), "--observer", "nope", "--data", str(runs / "run1.csv"),
                        "--out", str(tmp_path / "o.csv")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "nope" in p.stderr


def test_split_gaps_option_on_identify_and_validate(tmp_path):
    """A log with a one-hour gap: refused by identify naming the row, identified with
    --split-gaps (issue 13); validate takes the same option; the printed RMS says what it is
    measured against (issue 16)."""
    import numpy as np

    from mbcd.io import Log, write_log
    from mbcd.robots import ur10e
    from test_cli_detect import mbcd

    r = ur10e()
    t = np.arange(3000) * 0.01
    t[1500:] += 3600.0
    q = 0.3 * np.sin(np.outer(t, [1, 2, 1.5, 3, 2.5, 4]) * 0.5)
    qd = np.gradient(q, t, axis=0)
    write_log(Log(t=t, q=q, qd=qd, tau=r.inverse_dynamics(q, qd, np.zeros_like(q))), tmp_path / "gap.csv")
    p = mbcd("identify", "--data", tmp_path / "gap.csv", "--method", "ols", "--out", tmp_path / "m.json", check=False)
    assert p.returncode == 2 and "row 1501" in p.err and "--split-gaps" in p.err
    p = mbcd("identify", "--data", tmp_path / "gap.csv", "--method", "ols", "--split-gaps", "--out", tmp_path / "m.json")
    assert "fit RMS against the filtered torque" in p.stdout
    p = mbcd("validate", "--model", tmp_path / "m.json", "--data", tmp_path / "gap.csv", "--split-gaps")
    assert "RMS against the measured torque (raw)" in p.stdout
