"""Baselines (paper section 2.2 and eq. 38): the direct estimate of eq. 13 with a causally
filtered numerical acceleration (C++: cpp/include/mbcd/observers/direct.hpp), and the
controller's current-based estimate of eq. 38."""
from __future__ import annotations

import numpy as np

from .. import _core
from .._checks import first_non_finite
from ..errors import InputError
from .base import DisturbanceObserver, per_joint


class DirectObserver(DisturbanceObserver):
    """tau_d = M qdd_f + C qd + F + g - tau (eq. 13), qdd_f the backward difference of qd
    through a first-order low-pass of ``cutoff`` rad/s (bilinear, prewarped)."""

    kind = "direct"

    def __init__(self, robot, cutoff=100.0, *, prewarp: bool = True):
        super().__init__(robot)
        c = _core.DirectConfig()
        c.cutoff = per_joint(cutoff, self.n, "cutoff", "rad/s")
        c.prewarp = bool(prewarp)
        self.config = c
        self._core = _core.DirectObserver(self.robot.core, c)

    @property
    def time_constant(self) -> np.ndarray:
        """1/cutoff per joint, s: the acceleration filter's lag."""
        return 1.0 / np.asarray(self.config.cutoff)


def current_estimate(i_target, current, drive_gains) -> np.ndarray:
    """Controller's estimate, eq. 38: tau_d = diag(K) (i_target - i), N*m.

    ``i_target``, ``current``: (N, n) or (n,) in A; ``drive_gains`` K: (n,) in N*m/A.
    Raises InputError naming the first non-finite row/column.
    """
    it = np.asarray(i_target, float)
    i = np.asarray(current, float)
    K = np.asarray(drive_gains, float)
    if it.shape != i.shape or it.shape[-1] != K.shape[-1] or K.ndim != 1:
        raise InputError(f"i_target {it.shape}, current {i.shape} and drive_gains {K.shape} do not match; "
                         "expected (N, n), (N, n) and (n,)")
    bad = first_non_finite([("i_target", np.atleast_2d(it)), ("i", np.atleast_2d(i))])
    if bad is not None:
        k, name, j, _ = bad
        raise InputError("value is not finite; expected a current in A", row=int(k) + 1, column=f"{name}{j + 1}")
    return (it - i) * K
