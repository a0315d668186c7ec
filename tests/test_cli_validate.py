"""`mbcd validate`: RMS per joint of a model on a run, and the --plot file (atomic, never
replaced without --overwrite)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from mbcd.cli.app import app
from mbcd.identification import compute_base_parameters
from mbcd.identification.excitation import FourierTrajectory
from mbcd.identification.model import IdentifiedModel
from mbcd.io import Log, write_log
from mbcd.robots import ur10e


def _cli(*args):
    r = CliRunner().invoke(app, [str(a) for a in args])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return r


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("validate")
    r = ur10e()
    b = compute_base_parameters(r)
    pi = r.parameters.vector
    IdentifiedModel("ur10e", None, pi, b.to_base(pi), b, method="nominal").to_json(d / "model.json")
    rng = np.random.default_rng(2)
    ft = FourierTrajectory(a=0.1 * rng.standard_normal((6, 4)), b=0.1 * rng.standard_normal((6, 4)),
                           period=8.0, q_start=[0, -1.5, 1.0, -1.0, 1.5, 0])
    t, q, qd, qdd = ft.sample(200.0)
    tau = r.inverse_dynamics(q, qd, qdd)
    write_log(Log(t=t, q=q, qd=qd, tau=tau), d / "run.csv")
    return d, tau


def test_validate_json_and_plot_refuses_to_overwrite(files):
    d, tau = files
    png = d / "val.png"
    r = _cli("validate", "--model", d / "model.json", "--data", d / "run.csv", "--json", "--plot", png)
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["samples"] > 1000 and len(out["rms"]) == 6
    # the model is the one that made the torque: what is left is the filtering/differentiation error
    assert np.all(np.array(out["rms"]) < 0.02 * np.sqrt((tau ** 2).mean(axis=0)))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    before = png.read_bytes()
    # through the real entry point: a one-line error, exit 2, the file untouched
    r = subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", "validate", "--model",
                        str(d / "model.json"), "--data", str(d / "run.csv"), "--plot", str(png)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "val.png" in r.stderr and "overwrite" in r.stderr
    assert png.read_bytes() == before
    r = _cli("validate", "--model", d / "model.json", "--data", d / "run.csv", "--plot", png, "--overwrite")
    assert r.exit_code == 0, r.stderr
