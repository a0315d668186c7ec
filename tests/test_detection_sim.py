"""End to end on the virtual UR10e (issue 6): a 100 N push on link 4 rising over 0.2 s,
momentum observer (gain 30 1/s), static thresholds fitted on the collision-free run of the
same trajectory, detection within 60 ms of the true onset and no alarm before it."""
import numpy as np
import pytest

pytest.importorskip("mujoco")


def test_push_detected_within_60ms():
    from mbcd.detection import StaticThresholds, evaluate_run
    from mbcd.observers import make_observer
    from mbcd.robots import ur10e
    from mbcd.sim import Push, simulate

    robot = ur10e()
    free = simulate(robot, preset="ptp", duration=8.0, rate=500, seed=1).log
    hit = simulate(robot, preset="ptp", duration=8.0, rate=500, seed=1,
                   collisions=[Push(t=5.0, link=3, force=100.0, rise=0.2)]).log
    assert not free.collision.any() and hit.collision.any()
    obs = make_observer("momentum", robot, gain=30.0)
    thr = StaticThresholds.fit(obs.run(free), free.t, margin=0.1, settling_time=5 / 30.0)
    res = thr.detect(make_observer("momentum", robot, gain=30.0).run(hit), hit.t, rearm=True)
    ev = evaluate_run(res, hit.t, hit.collision)
    assert ev["detected"] == 1 and ev["missed"] == 0 and ev["false_alarms"] == 0, ev
    onset = hit.t[np.flatnonzero(hit.collision)[0]]
    assert 0.0 <= ev["collisions"][0]["delay"] <= 0.060, ev["collisions"][0]
    assert res.events[0].time >= onset
