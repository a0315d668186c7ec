"""Exciting trajectories (eq. 4): boundary conditions, the authors' coefficient layout,
limits at 1 kHz, export, optimiser and the parallel / Dask sweep."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mbcd.errors import InputError
from mbcd.identification.excitation import (ExcitationLimits, ExcitationProblem, FlangeHeight, FourierTrajectory,
                                            criteria, observation_matrix, optimize_excitation, sweep)
from mbcd.identification.base_parameters import compute_base_parameters
from mbcd.robots import ur10e

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "ur10e"
LIM = dict(q_min=[-3.14, -3.14, -1.57, -3.14, -1.57, -1.57], q_max=[3.14, 0, 1.57, 0, 1.57, 1.57],
           qd_max=[1.57, 1.57, 1.57, 3.14, 3.14, 3.14], qdd_max=[2.5, 1, 1, 1, 1, 2.5],
           q_start=[0, -1.5708, 0, -1.5708, 0, 0])


def test_boundary_conditions_and_derivatives():
    rng = np.random.default_rng(0)
    tr = FourierTrajectory(a=rng.normal(size=(3, 4)), b=rng.normal(size=(3, 4)), period=7.0, q_start=[0.1, -0.2, 0.3])
    q, qd, qdd = tr.evaluate(np.array([0.0, 7.0]))
    np.testing.assert_allclose(q, [tr.q_start, tr.q_start], atol=1e-9)
    np.testing.assert_allclose(qd, 0, atol=1e-9)
    np.testing.assert_allclose(qdd, 0, atol=1e-9)
    t = np.linspace(0.5, 6.5, 50)
    h = 1e-6
    qp, qdp, _ = tr.evaluate(t + h)
    qm, qdm, _ = tr.evaluate(t - h)
    _, qd0, qdd0 = tr.evaluate(t)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd0, atol=1e-6)
    np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd0, atol=1e-5)


@pytest.mark.skipif(not (SHARED / "ptrnSrch_N12T30QR.mat").is_file(), reason=f"{SHARED} not found")
def test_authors_solution_layout_and_its_violations():
    import scipy.io

    m = scipy.io.loadmat(str(SHARED / "ptrnSrch_N12T30QR.mat"))
    tr = FourierTrajectory.from_mat(SHARED / "ptrnSrch_N12T30QR.mat")
    np.testing.assert_allclose(tr.c_pol, m["c_pol"], atol=1e-9)  # our polynomial = theirs
    lim = ExcitationLimits.from_json(SHARED / "excitation_limits.json")
    v = " ".join(tr.limit_violations(lim))
    # the README: at 1 kHz it exceeds qdd of joints 2 and 4 (1.04, 1.10) and reaches -181 deg on joint 2
    assert "joint 2: |qdd| 1.03" in v and "joint 4: |qdd| 1.09" in v and "joint 2: q -3.16" in v


def test_infeasible_limits_are_named(tmp_path):
    bad = dict(LIM, q_start=[0, 0.5, 0, -1.5708, 0, 0])
    with pytest.raises(InputError, match="joint 2 q_start"):
        ExcitationLimits(**bad)
    with pytest.raises(InputError, match="joint 3 qdd_max"):
        ExcitationLimits(**dict(LIM, qdd_max=[2.5, 1, 0, 1, 1, 2.5]))
    with pytest.raises(InputError, match="joint 4 qd_max"):
        ExcitationLimits(**dict(LIM, qd_max=[1.57, 1.57, 1.57, -3.14, 3.14, 3.14]))
    with pytest.raises(InputError, match="joint 5 q_min .* >= q_max"):
        ExcitationLimits(**dict(LIM, q_min=[-3.14, -3.14, -1.57, -3.14, 2.0, -1.57]))
    # from a file: the message names the file and the limit
    import json

    f = tmp_path / "lim.json"
    f.write_text(json.dumps(dict(LIM, qdd_max=[2.5, 1, 1, 1, 1, 0])))
    with pytest.raises(InputError, match=r"lim\.json: infeasible limit: joint 6 qdd_max"):
        ExcitationLimits.from_json(f)
    f.write_text(json.dumps({k: v for k, v in LIM.items() if k != "qd_max"}))
    with pytest.raises(InputError, match="missing keys qd_max"):
        ExcitationLimits.from_json(f)
    f.write_text(json.dumps(dict(LIM, floor_hieght=0.2)))  # a misspelt optional key is not ignored
    with pytest.raises(InputError, match="unknown keys floor_hieght"):
        ExcitationLimits.from_json(f)
    f.write_text(json.dumps(dict(LIM, floor_height=0.2)))
    lim = ExcitationLimits.from_json(f)
    assert lim.floor_height == 0.2 and ExcitationLimits(**lim.to_dict()).floor_height == 0.2
    # a floor above the flange at the start pose (tool0 at z = 1.485 m) is infeasible, named as such
    r = ur10e()
    with pytest.raises(InputError, match="infeasible limit: floor_height 1.6 m .* z = 1.48"):
        optimize_excitation(r, ExcitationLimits(**LIM, floor_height=1.6), 2, 6.0, time_limit=2.0)
    with pytest.raises(InputError, match="flange_frame 'nope'"):
        FlangeHeight(r, "nope")


def _ur10e_dh_z(q):
    """z (m) of the UR10e flange from the manufacturer's DH table (independent of the URDF)."""
    d = [0.1807, 0, 0, 0.17415, 0.11985, 0.11655]
    a = [0, -0.6127, -0.57155, 0, 0, 0]
    alpha = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    T = np.eye(4)
    for i in range(6):
        ct, st, ca, sa = np.cos(q[i]), np.sin(q[i]), np.cos(alpha[i]), np.sin(alpha[i])
        T = T @ np.array([[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st],
                          [0, sa, ca, d[i]], [0, 0, 0, 1]])
    return T[2, 3]


def test_flange_height_matches_dh_and_its_gradient():
    f = FlangeHeight(ur10e())
    q = np.random.default_rng(5).uniform(-3, 3, (20, 6))
    z, J = f.z_and_gradient(q)
    np.testing.assert_allclose(z, [_ur10e_dh_z(qk) for qk in q], atol=1e-12)
    np.testing.assert_allclose(f.z(q), z, atol=1e-14)
    h = 1e-6
    fd = np.array([(f.z(q + h * e) - f.z(q - h * e)) / (2 * h) for e in np.eye(6)]).T
    np.testing.assert_allclose(J, fd, atol=1e-8)


def test_floor_constraint_holds_at_1khz_and_binds():
    """With floor_height the flange (tool0) stays above it at every 1 kHz sample (checked with
    the DH kinematics), and the constraint is active: unconstrained, the same start goes lower."""
    r = ur10e()
    base = compute_base_parameters(r)
    kw = dict(time_limit=6.0, base=base, max_starts=1, seed=1, stages=((4.0, 16.0, 80), (None, 256.0, 60)))
    free = optimize_excitation(r, ExcitationLimits(**LIM), 3, 8.0, **kw)
    z_free = min(_ur10e_dh_z(q) for q in free.trajectory.sample(1000.0)[1])
    floor = 1.0
    assert z_free < floor - 0.1  # the floor would be violated without the constraint
    lim = ExcitationLimits(**LIM, floor_height=floor)
    res = optimize_excitation(r, lim, 3, 8.0, **kw)
    assert res.limits_ok and res.trajectory.limit_violations(lim, robot=r) == []
    z = np.array([_ur10e_dh_z(q) for q in res.trajectory.sample(1000.0)[1]])
    assert z.min() >= floor - 1e-9 and z.min() < floor + 0.02  # holds, and binds
    assert res.trajectory.limit_violations(ExcitationLimits(**LIM, floor_height=z.min() + 0.01), robot=r)[0].startswith(
        "flange tool0: z")
    with pytest.raises(ValueError, match="pass robot="):
        res.trajectory.limit_violations(lim)


@pytest.mark.parametrize("criterion,v_s,difference", [("cond", 0.0, "central"), ("cond", 0.05, "forward"),
                                                      ("logdet", 0.0, "forward")])
def test_gradient_matches_finite_differences(criterion, v_s, difference):
    """Exact gradient of log cond / -log det (SVD + batched state derivatives, central or
    forward state differences) against central differences of the SVD-based value in
    every coefficient."""
    r = ur10e()
    r.friction_sign_velocity = v_s
    base = compute_base_parameters(r)
    p = ExcitationProblem(r, base, ExcitationLimits(**LIM), 2, 6.0, dt=0.2, criterion=criterion,
                          difference=difference)
    x = np.random.default_rng(3).standard_normal(6 * 4) * 0.3
    f, g = p.objective(x)
    assert f == pytest.approx(p.value(x), rel=1e-8)
    h = 1e-6
    fd = np.array([(p.value(x + h * e) - p.value(x - h * e)) / (2 * h) for e in np.eye(x.size)])
    assert np.abs(fd - g).max() <= 1e-4 * np.abs(g).max()
    # the smooth bound: >= log cond, and its gradient too
    if criterion == "cond":
        p.smooth = 4.0
        fs, gs = p.objective(x)
        assert fs >= f
        h2 = 1e-4  # the bound is evaluated from eig(W^T W): larger step against its rounding
        fd = np.array([(p.objective(x + h2 * e)[0] - p.objective(x - h2 * e)[0]) / (2 * h2) for e in np.eye(x.size)])
        assert np.abs(fd - gs).max() <= 1e-3 * np.abs(gs).max()
    # penalty gradient (linear constraints) on an infeasible point
    P, gP = p.penalty(20 * x)
    assert P > 0
    fd = np.array([(p.penalty(20 * x + h * e)[0] - p.penalty(20 * x - h * e)[0]) / (2 * h) for e in np.eye(x.size)])
    np.testing.assert_allclose(gP, fd, rtol=1e-4, atol=1e-6 * np.abs(gP).max())


def test_scaled_objective_is_feasible_invariant_and_its_gradient_exact():
    """f(x / R(x)): x / R meets every linear limit on the constraint grid, F is invariant to the
    scale of x, and its gradient matches central differences."""
    r = ur10e()
    r.friction_sign_velocity = 0.05
    base = compute_base_parameters(r)
    p = ExcitationProblem(r, base, ExcitationLimits(**LIM), 3, 8.0, dt=0.4)
    x = np.random.default_rng(3).standard_normal(6 * 6) * 0.3
    X = p.X(x)
    for e in (8.0, 64.0):
        R, _ = p.soft_ratio(X, e)
        assert 1.0 <= p.max_scale(X) * R <= 1.0 + 6.0 / e  # R >= max use: x / R is feasible, and near the limits
        assert p.max_scale(X / R) >= 1.0
    p.smooth = 4.0
    f, g = p.scaled_objective(x, 16.0)
    assert p.scaled_objective(3.7 * x, 16.0)[0] == pytest.approx(f, rel=1e-7)  # eigh of W^T W: ~cond^2 eps
    h = 1e-6
    fd = np.array([(p.scaled_objective(x + h * e, 16.0)[0] - p.scaled_objective(x - h * e, 16.0)[0]) / (2 * h)
                   for e in np.eye(x.size)])
    assert np.abs(fd - g).max() <= 2e-3 * np.abs(g).max()


@pytest.mark.parametrize("method,stages", [("scaled", ((4.0, 16.0, 150), (None, 256.0, 100))),
                                           ("penalty", ((4.0, 1e2, 150), (None, 1e4, 100)))])
def test_optimiser_improves_cond_and_meets_limits_at_1khz(method, stages):
    r = ur10e()
    base = compute_base_parameters(r)
    lim = ExcitationLimits(**LIM)
    res = optimize_excitation(r, lim, 3, 8.0, time_limit=6.0, base=base, max_starts=1, seed=1,
                              stages=stages, method=method)
    assert res.limits_ok and res.trajectory.limit_violations(lim, rate=1000.0) == []
    assert np.isfinite(res.initial_cond) and res.cond < 0.2 * res.initial_cond
    # the reported value is the module's criterion on its grid, with the robot's own (exact) sgn
    assert r.friction_sign_velocity == 0.0
    assert res.cond == pytest.approx(criteria(observation_matrix(r, base, res.trajectory))["cond"], rel=1e-12)
    # it uses the limits: some limit is active at 1 kHz (scaled to touch it), within 1e-6
    _, q, qd, qdd = res.trajectory.sample(1000.0)
    slack = np.concatenate([(lim.q_max - q.max(0)) / (lim.q_max - lim.q_min), (q.min(0) - lim.q_min) /
                            (lim.q_max - lim.q_min), 1 - np.abs(qd).max(0) / lim.qd_max,
                            1 - np.abs(qdd).max(0) / lim.qdd_max])
    assert slack.min() >= -1e-9 and slack.min() < 1e-3


def test_target_stops_early_with_the_best_feasible_iterate():
    r = ur10e()
    base = compute_base_parameters(r)
    lim = ExcitationLimits(**LIM)
    res = optimize_excitation(r, lim, 3, 8.0, time_limit=6.0, base=base, max_starts=1, seed=1,
                              stages=((4.0, 16.0, 150), (None, 256.0, 100)), target=1000.0, check_every=5)
    assert res.target_reached and res.cond <= 1000.0 and res.limits_ok
    h = res.history  # improvements only, in order; the last one is the result
    assert [e["cond"] for e in h] == sorted((e["cond"] for e in h), reverse=True)
    assert h[-1]["cond"] == pytest.approx(res.cond, rel=1e-12) and h[0]["cond"] > 1000.0
    assert res.cond == pytest.approx(criteria(observation_matrix(r, base, res.trajectory))["cond"], rel=1e-12)
    assert h[-1]["seconds"] <= res.seconds < 6.0


def test_optimiser_meets_limits_and_exports(tmp_path):
    r = ur10e()
    base = compute_base_parameters(r)
    lim = ExcitationLimits(**LIM)
    res = optimize_excitation(r, lim, 3, 10.0, time_limit=4.0, base=base)
    assert res.limits_ok and res.trajectory.limit_violations(lim) == []
    assert np.isfinite(res.cond) and res.cond == pytest.approx(criteria(observation_matrix(r, base, res.trajectory))["cond"])
    res.trajectory.to_json(tmp_path / "t.json")
    tr2 = FourierTrajectory.from_json(tmp_path / "t.json")
    np.testing.assert_array_equal(tr2.a, res.trajectory.a)
    res.trajectory.to_csv(tmp_path / "t.csv", rate=100)
    head = (tmp_path / "t.csv").read_text().splitlines()
    assert head[0] == "t," + ",".join(f"q{j}" for j in range(1, 7)) + "," + ",".join(
        f"qd{j}" for j in range(1, 7)) + "," + ",".join(f"qdd{j}" for j in range(1, 7))
    assert len(head) == 1 + 1001


def test_sweep_on_dask_local_cluster():
    distributed = pytest.importorskip("distributed")
    lim = ExcitationLimits(**LIM)
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        seen = []
        out = sweep("ur10e", lim, periods=(10,), harmonics=(2, 3), time_limit=1.5, scheduler=client,
                    progress=lambda k, n: seen.append((k, n)))
    assert [(d["period"], d["harmonics"]) for d in out] == [(10.0, 2), (10.0, 3)]
    assert all(d["limits_ok"] for d in out) and seen[-1] == (2, 2)


@pytest.mark.slow
def test_ur10e_n12_t30_beats_the_authors_solution_by_30_percent(ur10e_data):
    """The issue's target without a clock: N = 12, T = 30 s under the paper's limits, a fixed
    iteration budget (one start, two stages, ~10 s here) gives cond(W_b) <= 0.7 x that of the
    authors' ptrnSrch_N12T30QR.mat on the same base set and grid, meeting every limit at 1 kHz
    (theirs does not)."""
    r = ur10e()
    base = compute_base_parameters(r)
    lim = ExcitationLimits.from_json(ur10e_data / "excitation_limits.json")
    theirs = FourierTrajectory.from_mat(ur10e_data / "ptrnSrch_N12T30QR.mat")
    c_theirs = criteria(observation_matrix(r, base, theirs))["cond"]
    assert c_theirs == pytest.approx(138.06, abs=0.01) and theirs.limit_violations(lim)
    res = optimize_excitation(r, lim, 12, 30.0, base=base, seed=3, time_limit=600.0, max_starts=1,
                              stages=((4.0, 16.0, 150), (16.0, 64.0, 100)))
    assert res.limits_ok and res.trajectory.limit_violations(lim, rate=4000.0) == []
    assert res.cond <= 0.7 * c_theirs
    assert res.cond == pytest.approx(criteria(observation_matrix(r, base, res.trajectory))["cond"], rel=1e-12)


def test_the_search_leaves_the_robots_own_friction_sign_alone():
    """The search smooths sgn(qd) (tanh, search_sign_velocity) and reports cond with the
    robot's own sign; afterwards the robot has its own sign again, dead-band or per joint."""
    for kind, v in (("dead_band", 2e-3), ("smooth", [0.01] * 5 + [0.05])):
        r = ur10e()
        r.set_friction_sign(kind, v)
        res = optimize_excitation(r, ExcitationLimits(**LIM), 2, 6.0, time_limit=1.0, max_starts=1)
        assert r.friction_sign == kind
        np.testing.assert_array_equal(r.friction_sign_velocities, np.broadcast_to(v, (6,)))
        assert res.limits_ok
