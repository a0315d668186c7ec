"""Payload identification for users (issue 14): ``mbcd payload`` (the payload on the flange
from runs with it, the arm model and its drive gains held fixed) and ``mbcd excite
--payload-only`` (a short wrist motion that excites the payload's 10 parameters).

The estimation is :func:`mbcd.identification.identify_payload`; the loaded model it writes is
the arm model with :attr:`IdentifiedModel.payload` set: its ``standard`` and
:meth:`IdentifiedModel.arm_parameters_hash` stay the arm's, so thresholds fitted with the arm
model accept it (:func:`mbcd.workflow.detect.check_observer`), and ``robot()`` adds the payload.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..errors import InputError

#: fit weights the CLI offers: 'joint' (rows of joint j by 1/sigma_j, the default) or 'none'
WEIGHTS = ("joint", "none")


@dataclass
class PayloadOutcome:
    """The loaded ``model`` (written to ``out``), the :class:`PayloadFit` and the runs used."""

    model: object
    fit: object
    out: Path
    runs: list

    def summary(self) -> dict:
        """:meth:`PayloadFit.to_dict` (mass kg, com m, inertia kg*m^2 about the com or None, std,
        determined, ...) plus the written ``out``."""
        return {**self.fit.to_dict(), "out": str(self.out)}


def identify_payload_runs(model: Path, data: Sequence[str], *, out: Path, format: Optional[str] = None,
                          rows: Optional[str] = None, topic: Optional[str] = None, mass: Optional[float] = None,
                          static: bool = False, friction: bool = False, weights: str = "joint",
                          reference: Optional[Sequence[str]] = None, overwrite: bool = False,
                          min_speed: Optional[float] = None) -> PayloadOutcome:
    """Read the runs with the payload (FILE or FILE@A:B; torque from the arm model's drive gains
    when the logs carry currents), fit the payload with the arm ``model`` fixed
    (:func:`mbcd.identification.identify_payload`: ``mass`` kg fixed when given, ``static`` for
    holds, ``friction`` for per-joint friction changes, ``weights`` 'joint' or 'none',
    ``reference`` unloaded runs of the same motion as a tare, FILE or FILE@A:B, ``rows`` applying
    to them too, ``min_speed`` rad/s: rows of slower joints left out, default
    :data:`mbcd.identification.payload.REVERSAL_SPEED`, 0: every row) and write the loaded model
    to ``out`` (checked before the fit)."""
    from ..identification import identify_payload
    from ..identification.model import IdentifiedModel
    from ..identification.payload import REVERSAL_SPEED
    from ..io.atomic import check_writable
    from .channels import read_runs

    if weights not in WEIGHTS:
        raise InputError(f"--weights {weights!r}; expected one of {', '.join(WEIGHTS)}")
    if min_speed is not None and not (np.isfinite(min_speed) and min_speed >= 0):
        raise InputError(f"--min-speed {min_speed!r} rad/s; expected a finite speed >= 0 (0: every row)")
    min_speed = REVERSAL_SPEED if min_speed is None else float(min_speed)  # 0: every row is kept
    if static and friction:
        raise InputError("--friction with --static: static holds do not excite the friction; expected one of them")
    check_writable(out, overwrite)  # fail before the fit, not after it
    arm = IdentifiedModel.from_json(model)
    if arm.drive_gains is None:
        raise InputError("the model has no drive gains; expected the arm model identified with --drive-gains "
                         "(the payload is fitted with the arm's gains held fixed)", file=model)
    if arm.payload is not None:  # replaced by the fit; say so rather than stack payloads
        arm = arm.with_payload(None)
    runs = read_runs(list(data), format, rows, arm, topic)
    refs = read_runs(list(reference), format, rows, arm, topic) if reference else None
    loaded, fit = identify_payload(arm, [log for _, log in runs], mass=mass, static=static, friction=friction,
                                   weights=None if weights == "none" else weights,
                                   reference=None if refs is None else [log for _, log in refs], min_speed=min_speed,
                                   meta={"arm_model": str(Path(model).resolve()), "runs": [p for p, _ in runs],
                                         **({"reference_runs": [p for p, _ in refs]} if refs else {})})
    loaded.to_json(out, overwrite=overwrite)
    return PayloadOutcome(loaded, fit, out, [p for p, _ in runs])


def payload_of(im, file=None) -> tuple:
    """(m kg, c (3,) m, I_c (3, 3) kg*m^2 about c) of the model's payload, last joint frame;
    InputError unless the model carries one."""
    if im.payload is None:
        raise InputError("the model carries no payload; expected a loaded model written by `mbcd payload`", file=file)
    pl = im.payload
    return pl.mass, pl.com, pl.inertia


def design_payload_excitation(robot, limits: Path, *, out: Path, harmonics: int = 4, period: float = 10.0,
                              csv: Optional[Path] = None, rate: float = 100.0, overwrite: bool = False,
                              progress=None, **search):
    """A payload-only exciting trajectory
    (:func:`mbcd.identification.excitation.payload.optimize_payload_excitation`: cond of the
    10 payload columns, the joints before the wrist held to a fraction of their limits; ``search``:
    time_limit (default 8 s), seed, target, max_starts, criterion), written like ``mbcd excite``."""
    from ..identification.excitation import ExcitationLimits
    from ..identification.excitation.payload import optimize_payload_excitation
    from ..io.atomic import check_writable

    for path in (out, csv):
        if path is not None:
            check_writable(path, overwrite)
    search = {k: v for k, v in search.items() if v is not None}
    res = optimize_payload_excitation(robot, ExcitationLimits.from_json(limits), harmonics, period,
                                      progress=progress, **search)
    res.trajectory.to_json(out, overwrite=overwrite)
    if csv is not None:
        res.trajectory.to_csv(csv, rate=rate, overwrite=overwrite)
    return res
