"""Several detection channels in one thresholds file, fused by OR (paper section 3.4's
conclusion: several observers at once; Haddadin et al. 2008's two channels).

A channel is one observer with one tuning (and an optional pre-filter of its estimate) and
the thresholds fitted on it: any of :class:`~mbcd.detection.thresholds.StaticThresholds`,
:class:`~mbcd.detection.thresholds.TimeVaryingThresholds` or
:class:`~mbcd.detection.standstill.StandstillThresholds`. The collision is declared at the
first sample where any channel fires.

JSON (``type`` ``multi``; loaded by :func:`mbcd.detection.load_thresholds`)::

    {"kind": "mbcd.thresholds", "version": 1, "type": "multi", "fusion": "or",
     "n_joints": 6, "model": {...},                 # the model every channel was fitted with
     "channels": [{"name": "ndob:beta=5", <a complete thresholds dict of one channel>},
                  {"name": "ndob:beta=30", ...}]}

Each channel entry is exactly what that channel's thresholds write on their own (kind,
version, type, observer, filter, bounds, fit) plus its ``name``; a channel can be cut out
and loaded by itself.

Fusion: the C++ ``MultiDetector`` (cpp/include/mbcd/detection/multi.hpp, through
:func:`mbcd.detection.detect_multi`) for every mix of channels. Each channel is a C++
``StandstillDetector``; a static or time-varying channel is one that is never at rest
(``StandstillConfig::from_time_varying``: exactly the time-varying detector's decisions).
The fused event fires at the first sample where any channel fires; ``channel`` is that
channel (ties: the lower index). With ``rearm`` the fused detector re-arms once no channel
has a joint beyond its bounds: one event per excursion, however many channels saw it. The
live monitor (:mod:`mbcd.workflow.monitor`) steps the same fused detector per sample.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .. import _json
from ..errors import InputError
from .thresholds import KIND, VERSION, load_thresholds_dict

TYPE = "multi"


@dataclass
class MultiThresholds:
    """Channels (thresholds objects) and their ``names``, OR-fused (module docstring)."""

    channels: list
    names: list
    source: str | None = None
    type = TYPE

    def __post_init__(self):
        if not self.channels:
            raise InputError("a multi-channel thresholds file needs at least one channel", file=self.source)
        if len(self.names) != len(self.channels):
            raise InputError(f"{len(self.names)} names for {len(self.channels)} channels", file=self.source)
        n = {c.n_joints for c in self.channels}
        if len(n) != 1:
            raise InputError(f"channels for {sorted(n)} joints; expected one joint count", file=self.source)

    @property
    def n_joints(self) -> int:
        return self.channels[0].n_joints

    @property
    def model(self) -> dict | None:
        return self.channels[0].model

    @property
    def observers(self) -> list:
        return [c.observer for c in self.channels]

    def to_dict(self) -> dict:
        return {"kind": KIND, "version": VERSION, "type": TYPE, "fusion": "or", "n_joints": self.n_joints,
                "model": dict(self.model) if self.model else None,
                "channels": [{"name": name, **c.to_dict()} for name, c in zip(self.names, self.channels)]}

    def to_json(self, path=None, overwrite: bool = False) -> str:
        """JSON text; with ``path`` also written atomically (refuses to overwrite unless asked)."""
        return _json.save(self.to_dict(), path, overwrite, indent=2, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict, file=None) -> "MultiThresholds":
        chans = d.get("channels")
        if not isinstance(chans, list) or not chans:
            raise InputError("'channels' is missing or empty; expected a list of per-channel thresholds",
                             file=file)
        objs, names = [], []
        for k, c in enumerate(chans):
            if not isinstance(c, dict):
                raise InputError(f"channel {k + 1} is {type(c).__name__}; expected a thresholds object", file=file)
            if c.get("type") == TYPE:
                raise InputError(f"channel {k + 1} is itself multi-channel; expected a single channel", file=file)
            objs.append(load_thresholds_dict(c, file=file))
            names.append(str(c.get("name") or f"channel {k + 1}"))
        return cls(objs, names, source=None if file is None else str(file))

    def check_compatible(self, **kw) -> None:
        """Every channel's :meth:`check_compatible` (robot, model, joint count; observer kind
        and tuning only when given, and then every channel must match)."""
        for c in self.channels:
            c.check_compatible(**kw)

    def detect(self, tau_ds: Sequence[np.ndarray], t, *, qd=None, qdd=None, command=None, rearm: bool = False,
               source=None):
        """OR-fused detection. ``tau_ds``: one (N, n) N*m estimate per channel, of the observer
        that set its bounds (each channel applies its own pre-filter); qd (N, n) rad/s, qdd
        (N, n) rad/s^2 (time-varying and standstill channels), command (N, n) N*m (standstill
        channels that watch it). Returns a DetectionResult whose events' ``channel`` is the
        index of the channel that fired first and ``channel_times`` (K,) s when each channel
        first fired (NaN: never); with ``rearm``, one event per excursion of the fused
        detector."""
        from .detector import detect_multi

        if len(tau_ds) != len(self.channels):
            raise InputError(f"{len(tau_ds)} estimates for {len(self.channels)} channels", file=source)
        return detect_multi(list(zip(self.channels, tau_ds)), t, qd=qd, qdd=qdd, command=command, rearm=rearm,
                            source=source)


def channels_of(thr) -> list:
    """The channels of any thresholds object: a multi file's channels, or ``[thr]``."""
    return list(thr.channels) if isinstance(thr, MultiThresholds) else [thr]
