"""Issue 13 item 2: more data must never break a fit.

The real UR10e's ten unloaded harmonic runs (``identification_data/ur-20_02_*harm*.csv``
without "Load"), each from the start of its motion to the sample before its program-end stop
(the largest one-sample jump of measured qd, as ``benchmarks/detection_real.py``
``program_stop``), with the drive gains of Table 2. Stacked, the SDP used to stop at Clarabel's
'optimal_inaccurate' (``mbcd identify --method sdp --data FILE@A:B`` x 10). The held-out run for
validation is ``ur-20_01_31-unload.csv`` (every joint moves; not a harmonic run).
Skipped with a message when ../shared is absent.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mbcd.identification import compute_base_parameters, identify, observation, process
from mbcd.identification.estimation import ols, sdp
from mbcd.identification.friction_sign import with_friction_sign
from mbcd.io import read_log
from mbcd.robots import ur10e

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "datasets" / "ur10e" / "identification_data"
K = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])  # Table 2, N*m/A

#: file -> (first row of motion, last row before the program-end stop), 1-based data rows
RUNS = {
    "ur-20_02_05-20sec_12harm.csv": (464, 2645),
    "ur-20_02_05-20sec_8harm.csv": (171, 2288),
    "ur-20_02_06-20sec_10harm.csv": (569, 2720),
    "ur-20_02_06-20sec_5harm.csv": (413, 2412),
    "ur-20_02_10-20sec_7harm.csv": (403, 2448),
    "ur-20_02_10-30sec_12harm.csv": (496, 3471),
    "ur-20_02_12-40sec_12harm.csv": (355, 4436),
    "ur-20_02_12-50sec_12harm.csv": (216, 5078),
    "ur-20_02_19_14harm50sec.csv": (45, 4974),
    "ur-20_02_19_15harm50sec.csv": (116, 5048),
}
HELD_OUT = ("ur-20_01_31-unload.csv", (199, 2472))

#: RMS_sdp on the held-out run, per joint: at most (1 + VALIDATION_RTOL) RMS_ols ...
VALIDATION_RTOL = 0.15
#: ... plus this much (N*m)
VALIDATION_ATOL = 0.05

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"real UR10e logs not found at {DATA} (../shared absent)")


def _log(name, rows):
    return read_log(DATA / name, format="ur31", rows=rows)


def test_sdp_on_all_ten_stacked_runs_is_optimal():
    """The CLI failure of issue 13 item 2, through the function `mbcd identify` calls:
    'SDP solver CLARABEL returned status 'optimal_inaccurate''."""
    logs = [_log(name, rows) for name, rows in RUNS.items()]
    model, fit = identify(ur10e(), logs, method="sdp", drive_gains=K)
    assert fit.status == "optimal", fit.status
    assert fit.info["lmi_min_eigenvalues"].min() >= 0
    _, f_ols = identify(ur10e(), logs, method="ols", drive_gains=K)
    assert (fit.residual_rms <= 1.05 * f_ols.residual_rms).all(), (fit.residual_rms, f_ols.residual_rms)


def build_observations() -> dict:
    """Per run (W_b, T) as :func:`identify` builds them, and the held-out run's W_b and raw K*i
    (also used by benchmarks/sdp_subsets.py, so the run set is built once)."""
    robot, _, _ = with_friction_sign(ur10e(), None, None)
    base = compute_base_parameters(robot)
    obs = []
    for name, rows in RUNS.items():
        log = _log(name, rows)
        pr = process(log.t, log.q, log.qd, log.current * K)
        obs.append(observation(robot, base, pr.q, pr.qd, pr.qdd, pr.tau))
    log = _log(*HELD_OUT)
    pr = process(log.t, log.q, log.qd, log.current * K)
    Wv, _ = observation(robot, base, pr.q, pr.qd, pr.qdd, pr.tau)
    return {"robot": robot, "base": base, "runs": obs, "held_out": (Wv, (log.current * K).reshape(-1))}


@pytest.fixture(scope="module")
def observations():
    return build_observations()


def _check_subsets(obs, subsets):
    robot, base = obs["robot"], obs["base"]
    Wv, Tv = obs["held_out"]
    n = robot.n_joints
    bad, worst = [], 0.0
    for sub in subsets:
        Wb = np.vstack([obs["runs"][k][0] for k in sub])
        T = np.concatenate([obs["runs"][k][1] for k in sub])
        # white covariance: the HAC sandwich of every subset would double the time, and only
        # the estimates are checked here
        f_sdp = sdp(Wb, T, n, base, robot.parameters, covariance="white")  # FitError if not optimal
        f_ols = ols(Wb, T, n, covariance="white")
        if f_sdp.status != "optimal" or "solver_retry" in f_sdp.info:
            bad.append((sub, f_sdp.status, f_sdp.info.get("solver_retry")))
        rms = {k: np.sqrt(np.mean((Tv - Wv @ f.pi_b).reshape(-1, n) ** 2, axis=0))
               for k, f in (("sdp", f_sdp), ("ols", f_ols))}
        # one-sided: the consistent model may generalise better than OLS (single short runs)
        excess = rms["sdp"] - (1 + VALIDATION_RTOL) * rms["ols"] - VALIDATION_ATOL
        worst = max(worst, float(np.max(rms["sdp"] / rms["ols"])))
        assert (excess <= 0).all(), (sub, rms)
        assert f_sdp.info["lmi_min_eigenvalues"].min() >= -1e-8, (sub, f_sdp.info["lmi_min_eigenvalues"])
    assert not bad, bad
    return worst


def test_sdp_optimal_on_a_few_subsets(observations):
    """Fast version: single runs, pairs, the nine without the 20 s 12-harmonic run, all ten."""
    k = len(RUNS)
    subsets = [(2,), (8,), (1, 9), (3, 6), (2, 3, 6, 8), tuple(range(1, k)), tuple(range(k))]
    _check_subsets(observations, subsets)


@pytest.mark.slow
def test_sdp_optimal_on_sampled_subsets_of_the_ten_runs(observations):
    """Every single run, every nine-run set, all ten, and 40 random subsets of 2-8 runs (fixed
    seed): status 'optimal' without a retry, and the held-out validation RMS at most
    (1 + VALIDATION_RTOL) RMS_ols + VALIDATION_ATOL per joint. All 2^10 - 1 = 1023 subsets are
    swept by ``benchmarks/sdp_subsets.py`` (about 10 min of CPU: too long for the suite)."""
    k = len(RUNS)
    rng = np.random.default_rng(13)
    subsets = [(i,) for i in range(k)] + [tuple(j for j in range(k) if j != i) for i in range(k)]
    subsets.append(tuple(range(k)))
    while len(subsets) < 2 * k + 1 + 40:
        m = int(rng.integers(2, 9))
        c = tuple(sorted(rng.choice(k, size=m, replace=False).tolist()))
        if c not in subsets:
            subsets.append(c)
    worst = _check_subsets(observations, subsets)
    print(f"{len(subsets)} subsets optimal; largest held-out RMS_sdp / RMS_ols = {worst:.3f}")
