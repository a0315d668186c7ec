"""Plain-text files for a C++ control loop (``examples/cpp/collision_monitor``): the identified
standard parameters of eq. 3 and static collision thresholds, one keyed line each, so that a
controller can load them without a JSON library. Written atomically; '#' lines are comments.

Parameter file: an optional friction-sign line (``sign_velocity V``: smooth tanh(qd / V), V = 0
the exact sign; or ``dead_band V``: 0 for |qd| < V, rad/s), then one line per joint of the 14
eq. 3 values ``Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo`` (kg m^2, kg m, kg, kg m^2,
N*m*s/rad, N*m, N*m; inertia about the joint frame origin).

Threshold file: ``lower l1 .. ln`` and ``upper u1 .. un`` (N*m) and ``min_duration K``
(consecutive samples beyond a bound before an event)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from mbcd.errors import InputError

from .atomic import write_text

SIGN_KEYS = {"smooth": "sign_velocity", "exact": "sign_velocity", "dead_band": "dead_band"}


def _row(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def write_parameter_file(path, standard, *, friction_sign: str = "smooth", sign_velocity: float = 0.0,
                         comments: Sequence[str] = (), overwrite: bool = False):
    """Write ``standard`` (14 n,) eq. 3 parameters and the friction sign to ``path``."""
    pi = np.asarray(standard, float).reshape(-1)
    if pi.size == 0 or pi.size % 14 or not np.all(np.isfinite(pi)):
        raise InputError(f"{pi.size} standard parameters (or a non-finite one); expected 14 finite values per joint "
                         "(eq. 3)", file=path)
    if friction_sign not in SIGN_KEYS:
        raise InputError(f"friction sign '{friction_sign}'; expected one of {', '.join(SIGN_KEYS)}", file=path)
    v = 0.0 if friction_sign == "exact" else float(sign_velocity)
    lines = [f"# {c}" for c in comments]
    lines += ["# Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv fc fo (eq. 3), one joint per line",
              f"{SIGN_KEYS[friction_sign]} {v!r}"]
    lines += [_row(b) for b in pi.reshape(-1, 14)]
    return write_text(path, "\n".join(lines) + "\n", overwrite=overwrite)


def write_threshold_file(path, lower, upper, min_duration: int = 1, *, comments: Sequence[str] = (),
                         overwrite: bool = False):
    """Write static bounds ``lower`` < ``upper`` ((n,) N*m) and ``min_duration`` to ``path``."""
    lo, up = np.asarray(lower, float).reshape(-1), np.asarray(upper, float).reshape(-1)
    if lo.shape != up.shape or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(up)) and np.all(lo < up)):
        raise InputError("expected finite per-joint bounds with lower < upper", file=path)
    if int(min_duration) < 1:
        raise InputError(f"min_duration {min_duration}; expected >= 1 sample", file=path)
    lines = [f"# {c}" for c in comments]
    lines += [f"lower {_row(lo)}", f"upper {_row(up)}", f"min_duration {int(min_duration)}"]
    return write_text(path, "\n".join(lines) + "\n", overwrite=overwrite)
