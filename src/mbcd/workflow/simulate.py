"""The virtual robot as a source of Logs (``mbcd simulate``): a reference from a preset, a
log or an eq. 4 JSON, the MuJoCo run with sensors and collisions, the log written."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from ..errors import InputError


def trajectory_from_file(vr, path: Path, duration: float):
    """The reference of ``vr`` from a log (t, q), the JSON of ``mbcd excite`` or an eq. 4 JSON
    with wf, a, b, c."""
    from ..io import read_log
    from ..sim import excitation, from_samples

    if path.suffix.lower() == ".json":
        try:
            coeffs = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"cannot read eq. 4 coefficients ({exc}); expected the JSON of `mbcd excite` "
                             "or one with wf, a, b, c", file=path) from None
        if coeffs.get("kind") == "mbcd.excitation":  # written by `mbcd excite --out`
            from ..identification.excitation import FourierTrajectory
            from ..sim import from_excitation

            traj = FourierTrajectory.from_json(path)
            if traj.n_joints != vr.n:
                raise InputError(f"the trajectory has {traj.n_joints} joints; the robot has {vr.n}", file=path)
            return from_excitation(traj, duration)
        missing = {"wf", "a", "b", "c"} - set(coeffs)
        if missing:
            raise InputError(f"missing keys {sorted(missing)}; expected wf, a (n x N), b (n x N), "
                             "c (n x 6) of paper eq. 4", file=path)
        return excitation(vr.nominal, None, coeffs=coeffs, duration=duration)
    log = read_log(path)
    log.check_joints(vr.n, file=path)
    return from_samples(log.t, log.q)


@dataclass
class SimulationOutcome:
    """The written log's ``path``, the sim result and its summary numbers."""

    path: Path
    result: object
    rate: float

    @property
    def protective_stop(self) -> Optional[dict]:
        return self.result.log.meta["sim"].get("protective_stop")

    def summary(self) -> dict:
        import numpy as np

        log, stop = self.result.log, self.protective_stop
        return {"out": str(self.path), "samples": log.n_samples, "rate_hz": self.rate,
                "collision_samples": int(log.collision.sum()),
                "max_tracking_error_rad": float(np.abs(self.result.q - self.result.q_ref).max()),
                "saturated_samples": log.meta["sim"]["saturated_samples"],
                "protective_stop_time": None if stop is None else stop["time"]}


def simulate_run(nominal, out: Path, *, trajectory: Optional[Path] = None, preset: str = "ptp",
                 duration: float = 10.0, rate: float = 500.0, collisions: Sequence[str] = (), noise: bool = True,
                 payload: Optional[float] = None, payload_com=(0.0, 0.0, 0.0), payload_inertia=None,
                 seed: int = 0, overwrite: bool = False, progress=None) -> SimulationOutcome:
    """Run the virtual robot on ``nominal`` (a Robot; the truth adds ``payload`` kg at
    ``payload_com`` m with ``payload_inertia`` (Ixx, Ixy, Ixz, Iyy, Iyz, Izz) kg*m^2 about it, None:
    a point mass) along ``trajectory`` or a ``preset`` and write the log to ``out``.
    ``collisions``: texts of :func:`mbcd.sim.parse_collision`."""
    from ..io import write_log

    _, vr, traj, colls = virtual_run(nominal, trajectory=trajectory, preset=preset, duration=duration,
                                     collisions=collisions, noise=noise, payload=payload, payload_com=payload_com,
                                     payload_inertia=payload_inertia, seed=seed)
    res = vr.run(traj, duration, rate=rate, collisions=colls, seed=seed, progress=progress)
    return SimulationOutcome(write_log(res.log, out, overwrite=overwrite), res, rate)


def virtual_run(nominal, *, trajectory: Optional[Path] = None, preset: str = "ptp", duration: float = 10.0,
                collisions: Sequence[str] = (), noise: bool = True, payload: Optional[float] = None,
                payload_com=(0.0, 0.0, 0.0), payload_inertia=None, seed: int = 0):
    """(truth, VirtualRobot, reference trajectory, parsed collisions) of one ``mbcd simulate`` /
    ``mbcd serve`` request (arguments and units as :func:`simulate_run`)."""
    import numpy as np

    from ..sim import Payload, SensorConfig, VirtualRobot, default_truth, parse_collision

    load = None if payload is None else Payload(mass=payload, com=tuple(payload_com),
                                                **({} if payload_inertia is None else {"inertia": payload_inertia}))
    truth = default_truth(nominal, payload=load)
    vr = VirtualRobot(nominal, truth, sensors=SensorConfig() if noise else SensorConfig.off())
    if trajectory is not None:
        traj = trajectory_from_file(vr, trajectory, duration)
    else:
        traj = vr.preset(preset, duration, np.random.default_rng([seed, 1]))
    return truth, vr, traj, [parse_collision(c) for c in collisions]
