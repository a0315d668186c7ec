"""Model validation (paper section 2.1, last step): per-joint RMS and relative error of the
predicted torque against the measured one on a run not used for identification."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .processing import process


def measured_torque(model, log) -> np.ndarray:
    """(N, n) N*m measured joint torque of ``log`` for ``model``: ``K * current`` with the
    model's drive gains K (N*m/A, eqs. 9-10) when both exist, else the log's own ``tau``.
    Raises :class:`InputError` naming the log when it has neither."""
    if model.drive_gains is not None and log.current is not None:
        return log.current * model.drive_gains
    if log.tau is not None:
        return log.tau
    raise InputError("the log has neither current (i1..in) nor torque (tau1..taun)",
                     file=log.meta.get("source"), column="i1")


@dataclass
class ValidationResult:
    """``rms`` (n,) N*m, ``relative_error`` (n,) = RMS(error) / RMS(measured), ``samples``;
    ``t`` (N,) s, ``measured`` and ``predicted`` (N, n) N*m for plots."""

    rms: np.ndarray
    relative_error: np.ndarray
    samples: int
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray

    def summary(self) -> dict:
        return {"rms": self.rms.tolist(), "relative_error": self.relative_error.tolist(),
                "samples": int(self.samples)}


def torque_errors(measured, predicted):
    """(rms (n,), relative (n,)) of predicted - measured (N, n) torques, N*m."""
    e = np.asarray(predicted) - np.asarray(measured)
    rms = np.sqrt(np.mean(e ** 2, axis=0))
    ref = np.sqrt(np.mean(np.asarray(measured) ** 2, axis=0))
    return rms, np.where(ref > 0, rms / np.where(ref > 0, ref, 1), np.inf)


def validate(model, log, *, current: str = "raw", robot=None, **processing) -> ValidationResult:
    """Compare ``model`` (an :class:`IdentifiedModel`) with a run.

    The measured torque is ``K * current`` with the model's drive gains (or the log's
    ``tau`` when the model has none or the log has no current), raw (``current='raw'``,
    default) or zero-phase filtered (``'filtered'``). The predicted torque is the model's
    inverse dynamics (eq. 1) on filtered q, qd and the qdd of :func:`process`."""
    if current not in ("raw", "filtered"):
        raise ValueError(f"current is {current!r}; expected 'raw' or 'filtered'")
    src = log.meta.get("source")
    pr = process(log.t, log.q, log.qd, measured_torque(model, log), file=src, **processing)
    meas = pr.tau_raw if current == "raw" else pr.tau
    r = model.robot(robot)
    pred = r.inverse_dynamics(pr.q, pr.qd, pr.qdd)
    rms, rel = torque_errors(meas, pred)
    return ValidationResult(rms=rms, relative_error=rel, samples=int(pr.t.size), t=pr.t,
                            measured=meas, predicted=pred)
