"""`mbcd observe` through the typer app (issue #5, CLI).

Reference: a virtual-robot run (mbcd.sim, sensors off, 500 Hz) with a 60 N push, the model
JSON holding the sim's true parameters (exact model), so the written tau_d must follow the
sim's logged external torque tau_ext; the --json summary must equal the written CSV's."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("mujoco")

RATE = 500.0
ONSET = 1.0


def mbcd(*args, check=True):
    """In process through the entry point's ``run`` (which maps errors to one line, exit 2)."""
    import contextlib
    import io

    from mbcd.cli.app import run

    out, err, code = io.StringIO(), io.StringIO(), 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            run([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code or 0
    p = SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue(),
                        err=" ".join(err.getvalue().split()))
    if check and p.returncode != 0:
        raise AssertionError(f"mbcd {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}")
    return p


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from mbcd.identification.model import IdentifiedModel
    from mbcd.io import write_log
    from mbcd.robots import ur10e
    from mbcd.sim import Push, SensorConfig, VirtualRobot

    d = tmp_path_factory.mktemp("cli_observe")
    vr = VirtualRobot(ur10e(), sensors=SensorConfig.off())
    truth = vr.truth
    IdentifiedModel.from_standard(ur10e(), truth.robot.parameters.vector, method="truth", drive_gains=truth.drive_gains,
                                  friction_sign_velocity=truth.sign_velocity).to_json(d / "model.json")
    traj = vr.preset("hold", 2.5, np.random.default_rng(0))
    res = vr.run(traj, 2.5, rate=RATE, collisions=[Push(t=ONSET, link=4, force=60.0, rise=0.05, hold=1.0)])
    write_log(res.log, d / "run.csv")
    return d, res.log


def _read(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.parametrize("observer,opts", [("momentum", ["--gain", 30]), ("kalman", ["--time-constant", 0.04]),
                                           ("ndob", ["--beta", 30]), ("fdyn", ["--cutoff", 30]),
                                           ("smo", ["--time-constant", 0.04])])
def test_observe_writes_estimate_that_tracks_the_push(files, tmp_path, observer, opts):
    d, log = files
    out = tmp_path / f"{observer}.csv"
    p = mbcd("observe", "--model", d / "model.json", "--observer", observer, *opts, "--data", d / "run.csv",
             "--out", out, "--json")
    summary = json.loads(p.stdout)
    header, a = _read(out)
    assert header == ["t"] + [f"tau_d{j}" for j in range(1, 7)]
    assert a.shape == (log.n_samples, 7)
    np.testing.assert_allclose(a[:, 0], log.t, atol=1e-12)
    est = a[:, 1:]
    np.testing.assert_allclose(summary["max"], np.abs(est).max(axis=0), rtol=1e-9)
    np.testing.assert_allclose(summary["rms"], np.sqrt((est**2).mean(axis=0)), rtol=1e-9)
    assert summary["samples"] == log.n_samples and summary["observer"] == observer
    # exact model: after 5 time constants (<= 0.2 s) the estimate is the sim's external torque
    ext = log.tau_ext
    held = (log.t > ONSET + 0.05 + 0.2) & (log.t < ONSET + 1.0)
    assert np.abs(ext[held]).max() > 10.0
    err = np.abs(est[held] - ext[held]).max()
    assert err < 0.01 * np.abs(ext[held]).max(), f"{observer}: {err} N*m"
    assert np.abs(est[(log.t > 0.3) & (log.t < ONSET)]).max() < 0.05


def test_observe_rows_and_text_output(files, tmp_path):
    d, log = files
    out = tmp_path / "r.csv"
    p = mbcd("observe", "--model", d / "model.json", "--gain", 30, "--data", d / "run.csv", "--rows", "101:600",
             "--out", out)
    assert "joint 6: max |tau_d|" in p.stdout and f"wrote {out}" in p.stdout
    _, a = _read(out)
    assert a.shape == (500, 7)
    np.testing.assert_allclose(a[:, 0], log.t[100:600], atol=1e-12)


def test_observe_refuses_overwrite_and_bad_input(files, tmp_path):
    d, log = files
    out = tmp_path / "o.csv"
    out.write_text("keep me\n")
    p = mbcd("observe", "--model", d / "model.json", "--data", d / "run.csv", "--out", out, check=False)
    assert p.returncode == 2 and "o.csv" in p.err and out.read_text() == "keep me\n"
    mbcd("observe", "--model", d / "model.json", "--data", d / "run.csv", "--out", out, "--overwrite")
    assert out.read_text().startswith("t,tau_d1")
    # a NaN in the run: the error names the row and column; nothing is written
    lines = (d / "run.csv").read_text().splitlines()
    h = next(i for i, line in enumerate(lines) if line.startswith("t,"))  # after the '# mbcd-log' line
    col = lines[h].split(",").index("qd2")
    row = lines[h + 11].split(",")  # data row 11
    row[col] = "nan"
    lines[h + 11] = ",".join(row)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    out2 = tmp_path / "o2.csv"
    p = mbcd("observe", "--model", d / "model.json", "--data", bad, "--out", out2, check=False)
    assert p.returncode == 2 and "row 11" in p.err and "qd2" in p.err, p.err
    assert not out2.exists()
    p = mbcd("observe", "--model", d / "model.json", "--observer", "nope", "--data", d / "run.csv",
             "--out", out2, check=False)
    assert p.returncode == 2 and "nope" in p.err and not out2.exists()
