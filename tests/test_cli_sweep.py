"""`mbcd excite-sweep`: every (T, N) pair optimised in parallel local processes or on a Dask
cluster (--scheduler), the best that meets every limit kept (issue #4, section 2)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mbcd.identification.excitation import ExcitationLimits, FourierTrajectory

LIM = dict(q_min=[-3.14, -3.14, -1.57, -3.14, -1.57, -1.57], q_max=[3.14, 0, 1.57, 0, 1.57, 1.57],
           qd_max=[1.0] * 6, qdd_max=[1.0] * 6, q_start=[0, -1.57, 0, -1.57, 0, 0])


def _run(*args):
    return subprocess.run([sys.executable, "-c", "from mbcd.cli import main; main()", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def _check(out, pairs):
    d = json.loads(out.read_text())
    got = [(r["period"], r["harmonics"]) for r in d["results"]]
    assert got == pairs
    ok = [r for r in d["results"] if r["limits_ok"]]
    assert ok, "no pair met the limits"
    best = min(ok, key=lambda r: r["cond"])
    assert (d["best"]["period"], d["best"]["harmonics"]) == (best["period"], best["harmonics"])
    tr = d["best"]["trajectory"]
    traj = FourierTrajectory(a=tr["a"], b=tr["b"], period=tr["period"], q_start=tr["q_start"])
    assert traj.limit_violations(ExcitationLimits(**LIM)) == []  # re-checked at 1 kHz here
    return d


def test_sweep_in_local_processes_keeps_the_best_pair(tmp_path):
    lim = tmp_path / "limits.json"
    lim.write_text(json.dumps(LIM))
    out = tmp_path / "sweep.json"
    p = _run("excite-sweep", "--limits", lim, "--periods", "10,15", "--harmonics", "2,3", "--time-limit", 1.5,
             "--out", out, "--json")
    assert p.returncode == 0, p.stderr
    d = _check(out, [(10.0, 2), (10.0, 3), (15.0, 2), (15.0, 3)])
    s = json.loads(p.stdout)
    assert len(s["pairs"]) == 4 and s["best"]["cond"] == pytest.approx(
        min(r["cond"] for r in d["results"] if r["limits_ok"]))
    again = _run("excite-sweep", "--limits", lim, "--periods", "10", "--harmonics", "2", "--out", out)
    assert again.returncode == 2 and "overwrite" in again.stderr
    bad = _run("excite-sweep", "--limits", lim, "--periods", "10,x", "--out", tmp_path / "x.json")
    assert bad.returncode == 2 and "--periods" in bad.stderr


@pytest.mark.slow
def test_sweep_on_a_dask_scheduler_address(tmp_path):
    distributed = pytest.importorskip("distributed")
    lim = tmp_path / "limits.json"
    lim.write_text(json.dumps(LIM))
    out = tmp_path / "sweep.json"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cl:
        p = _run("excite-sweep", "--limits", lim, "--periods", "10", "--harmonics", "2,3", "--time-limit", 1.5,
                 "--scheduler", cl.scheduler_address, "--out", out)
    assert p.returncode == 0, p.stderr
    _check(out, [(10.0, 2), (10.0, 3)])
    assert "best: T = 10 s" in p.stdout


def test_excite_json_keys_csv_and_target(tmp_path):
    """`mbcd excite` (the issue's contract): --json prints cond, logdet, seconds, limits_ok;
    --csv writes t,q1..n,qd1..n,qdd1..n sampled from the same eq. 4 as the JSON; --target
    stops the search once cond(W_b) is at or below it."""
    import numpy as np

    lim = tmp_path / "limits.json"
    lim.write_text(json.dumps(LIM))
    out, csv = tmp_path / "traj.json", tmp_path / "traj.csv"
    p = _run("excite", "--limits", lim, "--harmonics", 3, "--period", 10, "--time-limit", 20, "--target", 400,
             "--out", out, "--csv", csv, "--rate", 100, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert {"cond", "logdet", "seconds", "limits_ok"} <= set(s)
    assert s["limits_ok"] is True and s["cond"] <= 400 and s["seconds"] < 20
    traj = FourierTrajectory.from_json(out)
    assert traj.limit_violations(ExcitationLimits(**LIM)) == []
    header = csv.read_text().splitlines()[0].split(",")
    assert header == ["t"] + [f"{g}{j}" for g in ("q", "qd", "qdd") for j in range(1, 7)]
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    q, qd, qdd = traj.evaluate(data[:, 0])
    np.testing.assert_allclose(data[:, 1:7], q, atol=1e-9)
    np.testing.assert_allclose(data[:, 7:13], qd, atol=1e-9)
    np.testing.assert_allclose(data[:, 13:19], qdd, atol=1e-9)
    assert data[0, 0] == 0.0 and np.allclose(np.diff(data[:, 0]), 0.01)
    again = _run("excite", "--limits", lim, "--harmonics", 3, "--period", 10, "--out", out)
    assert again.returncode == 2 and "overwrite" in again.stderr
