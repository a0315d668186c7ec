"""The identified model and thresholds as the text files of the C++ control-loop example
(``examples/cpp/collision_monitor``; formats in :mod:`mbcd.io.control_files`).

The example runs one momentum observer (eq. 25, one gain for all joints) per detection
channel, with the linear friction of eq. 1, optionally passes that channel's estimate through
its pre-filter (the thresholds' ``filter``: a low-pass or band-pass biquad, the file's
``low_pass`` / ``band_pass`` row, run at the log's sample rate), and fuses the channels by OR
in one ``mbcd::MultiDetector`` (any mix of static, time-varying / friction-aware and
standstill-aware channels). One channel is written as a version-2 file, several as version 3.
:func:`controller_export` refuses anything else with one line naming what is unsupported:
another observer, another filter kind, per-joint gains, a Stribeck friction with its own linear terms
model.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import InputError


@dataclass
class ControllerExport:
    """What to write: the model and thresholds (checked), per channel (``names``) the
    momentum ``gains`` (1/s) and ``schemes`` (static | time_varying | standstill) and, when
    a standstill channel watches the command, the drive gains K of K * i_target (N*m/A).
    ``gain`` / ``scheme``: the one channel's (several channels: the list, and ``multi``)."""

    model: object
    thresholds: object
    gains: list
    schemes: list
    names: list
    command_drive_gains: Optional[np.ndarray]
    #: the Coulomb sign the observers evaluate the model's friction with at detection (the
    #: channels' stored ``friction_sign`` tuning, else the model's own; params.txt carries it)
    friction_sign: str = "smooth"
    sign_velocity: float = 0.0
    #: the model's Stribeck term, {'fs': (n,) N*m, 'vst': (n,) rad/s} with NaN for joints
    #: without one (params.txt rows stribeck_fs / stribeck_vst), or None
    stribeck: Optional[dict] = None

    @property
    def multi(self) -> bool:
        from ..detection.multi import MultiThresholds

        return isinstance(self.thresholds, MultiThresholds)

    @property
    def gain(self):
        return self.gains if self.multi else self.gains[0]

    @property
    def scheme(self) -> str:
        return "multi" if self.multi else self.schemes[0]


def _bare(e: InputError) -> str:
    """The message of ``e`` without its leading file name (to be re-raised with a prefix)."""
    msg = str(e)
    return msg[len(e.file) + 2:] if e.file and msg.startswith(e.file + ": ") else msg


def _channel_gain(im, thr, name: str, multi: bool, thresholds_file) -> float:
    """The momentum gain (1/s) of one channel, after the checks the C++ example needs."""
    where = f"channel '{name}': " if multi else ""
    try:
        thr.check_compatible(robot=im.robot_name, parameters_hash=im.arm_parameters_hash(),  # a payload may differ
                             n_joints=im.n_joints, observer_kind="momentum", file=thresholds_file)
    except InputError as e:
        if not multi:
            raise
        raise InputError(f"{where}{_bare(e)}", file=thresholds_file) from None
    if thr.filter:
        from ..io.control_files import FILTER_KEYS, filter_row

        # the example runs the biquads of filter.hpp: a low-pass or a band-pass, nothing else
        try:
            filter_row(thresholds_file, thr.filter)
        except InputError as e:
            raise InputError(f"{where}the pre-filter {thr.filter} of the estimate cannot be written for the C++ "
                             f"example ({_bare(e)}); expected a {' or '.join(FILTER_KEYS)} filter",
                             file=thresholds_file) from None
    gain = np.asarray((thr.observer or {}).get("tuning", {}).get("gain", 50.0), float).reshape(-1)
    if gain.size > 1 and not np.all(gain == gain[0]):
        raise InputError(f"{where}per-joint gains {gain.tolist()}; the C++ example takes one gain for all joints",
                         file=thresholds_file)
    return float(gain[0])


def controller_export(im, thr, *, model_file=None, thresholds_file=None) -> ControllerExport:
    from ..detection.multi import MultiThresholds, channels_of
    from .schemes import _standstill_gains

    multi = isinstance(thr, MultiThresholds)
    chans = channels_of(thr)
    names = list(thr.names) if multi else [(thr.observer or {}).get("kind", "tau_d")]
    gains = [_channel_gain(im, c, name, multi, thresholds_file) for name, c in zip(names, chans)]
    stribeck = None if im.nonlinear_friction is None else _exportable_stribeck(im, model_file)
    K = None
    if any(c.type == "standstill" and c.uses_command for c in chans):
        K = _standstill_gains(chans, im)  # the K the fit used (fit_info), else the model's
        if K is None:
            raise InputError("the standstill thresholds watch the command K * i_target, and neither they nor the "
                             "model record the drive gains K; expected a model identified with --drive-gains",
                             file=thresholds_file)
    sign, v = _detection_friction_sign(im, chans, names, thresholds_file)
    return ControllerExport(im, thr, gains, [c.type for c in chans], names, K, sign, v, stribeck)


def _exportable_stribeck(im, model_file) -> dict:
    """The Stribeck rows of params.txt for ``im``'s nonlinear friction: {'fs', 'vst'} (n,) with
    NaN where a joint has none. params.txt carries the standard fv, fc, fo and one sign velocity,
    so the term must share them (``identify(stribeck=True)``); a model whose nonlinear friction has
    its own (:func:`mbcd.identification.friction.fit_jointwise`) is refused."""
    r = im.robot()  # what the observers evaluate: the term applied to the model
    n = im.n_joints
    std = np.asarray(im.standard, float).reshape(n, 14)
    got = r.parameters.vector.reshape(n, 14)
    own = [k for k, col in (("fv", 11), ("fc", 12), ("fo", 13))
           if not np.allclose(got[:, col], std[:, col], rtol=1e-12, atol=1e-12)]
    v = 0.0 if im.friction_sign == "exact" else float(im.friction_sign_velocity)
    if im.friction_sign == "dead_band" or not np.allclose(r.friction_sign_velocities, v, rtol=1e-12, atol=0.0):
        own.append("vs")
    if own:
        raise InputError(f"the model's Stribeck friction has its own {', '.join(own)} (fitted apart from the linear "
                         "model, e.g. on jointwise runs), which the C++ example's params.txt cannot carry (it takes the "
                         "standard fv, fc, fo and one sign velocity); expected a model identified with --stribeck or "
                         "with the linear friction of eq. 1", file=model_file)
    return r.friction_stribeck  # {'fs', 'vst'}, NaN where a joint has none


def _detection_friction_sign(im, chans, names, thresholds_file) -> tuple:
    """(sign kind, velocity rad/s) the channels' observers use: the tuning keys
    ``friction_sign`` / ``friction_sign_velocity`` stored at the fit
    (:data:`mbcd.workflow.channels.FRICTION_KEYS`), else the model's. The example's params.txt
    takes one sign and one velocity for all joints and channels, so anything else is refused."""
    from .channels import FRICTION_KEYS

    signs = set()
    for name, c in zip(names, chans):
        tuning = (c.observer or {}).get("tuning", {})
        if FRICTION_KEYS[0] not in tuning:
            signs.add((im.friction_sign, float(im.friction_sign_velocity)))
            continue
        v = np.asarray(tuning.get(FRICTION_KEYS[1], 0.0), float).reshape(-1)
        if v.size > 1 and not np.all(v == v[0]):
            raise InputError(f"channel '{name}': per-joint friction sign velocities {v.tolist()} rad/s; the C++ "
                             "example's params.txt takes one velocity for all joints", file=thresholds_file)
        signs.add((str(tuning[FRICTION_KEYS[0]]), float(v[0])))
    if len(signs) > 1:
        raise InputError(f"the channels evaluate friction with different signs {sorted(signs)}; the C++ example "
                         "takes one sign for all channels", file=thresholds_file)
    return signs.pop()


def write_controller_files(ex: ControllerExport, params: Path, thresholds: Path, *, comments=(),
                           overwrite: bool = False) -> None:
    """Write thresholds.txt, then params.txt (:mod:`mbcd.io.control_files`) for ``ex`` (the
    thresholds first: their checks are the ones that can still refuse)."""
    from ..io.control_files import payload_comment, write_parameter_file

    _write_thresholds(ex, thresholds, comments, overwrite)
    im = ex.model
    note = [] if im.payload is None else [payload_comment(im.payload.mass, im.payload.com, im.n_joints)]
    write_parameter_file(params, im.loaded_standard, friction_sign=ex.friction_sign,
                         sign_velocity=ex.sign_velocity, comments=[*comments, *note], overwrite=overwrite,
                         load_friction=im.load_friction, stribeck=ex.stribeck)


def _channel_rows(thr, gain: float, name: str, path):
    """(ChannelRows, a comment naming the scheme and the pre-filter) of one channel."""
    from ..io.control_files import ChannelRows, filter_row, standstill_rows, static_rows, time_varying_rows

    if thr.type == "static":
        rows, kind = static_rows(path, thr.lower, thr.upper), "static bounds"
    else:
        m = thr.motion if thr.type == "standstill" else thr
        tv = (path, m.lower0, m.upper0, m.upper_coef, m.lower_coef)
        if thr.type == "time_varying":
            fa = (thr.fit_info or {}).get("scheme") == "friction_aware"
            kind = "friction-aware bounds (band of the moving samples + fc at rest)" if fa else \
                "time-varying bounds (LP fit)"
            rows = time_varying_rows(*tv, m.reversal_velocity, m.fitted_speed)
        else:
            ro = np.asarray(thr.rest_only, bool)
            if ro.all():
                kind = "standstill-aware, rest band only"
            elif ro.any():
                kind = (f"standstill-aware bounds (motion config + rest band; joints "
                        f"{(np.flatnonzero(ro) + 1).tolist()} rest band only)")
            else:
                kind = "standstill-aware bounds (motion config + rest band)"
            rows = standstill_rows(*tv, reversal_velocity=m.reversal_velocity, rest_bound=thr.rest_bound,
                                   rest_velocity=thr.rest_velocity, settle_time=thr.settle_time,
                                   startup_time=thr.startup_time, baseline_time=thr.baseline_time,
                                   drift_time=thr.drift_time, drift_gate=thr.drift_gate,
                                   command_tolerance=thr.command_tolerance, creep_velocity=thr.creep_velocity,
                                   settle_gate=thr.settle_gate, settle_gate_floor=thr.settle_gate_floor,
                                   rest_only=thr.rest_only, fitted_speed=m.fitted_speed)
    filt = filter_row(path, thr.filter)
    if filt is not None:
        key, (a, b) = filt
        kind += (f", on the estimate low-passed at {a:g} Hz (Q {b:g})" if key == "low_pass" else
                 f", on the estimate band-passed {a:g}..{b:g} Hz")
    return ChannelRows(thr.type, rows, thr.min_duration, gain, name, filt), kind


def _write_thresholds(ex: ControllerExport, thresholds: Path, comments, overwrite: bool) -> None:
    from ..detection.multi import channels_of
    from ..io.control_files import write_channel_file, write_multi_file

    built = [_channel_rows(c, g, name, thresholds)
             for c, g, name in zip(channels_of(ex.thresholds), ex.gains, ex.names)]
    K = ex.command_drive_gains
    if not ex.multi:
        (ch, kind), = built
        note = [*comments, f"momentum observer, gain {ch.gain:g} 1/s: run with --gain {ch.gain:g}", kind]
        write_channel_file(thresholds, ch, command_drive_gains=K, comments=note, overwrite=overwrite)
        return
    note = [*comments, f"{len(built)} channels fused by OR, one momentum observer each (its momentum_gain)"]
    note += [f"channel {k}: {ch.name}, gain {ch.gain:g} 1/s, {kind}" for k, (ch, kind) in enumerate(built, start=1)]
    write_multi_file(thresholds, [ch for ch, _ in built], command_drive_gains=K, comments=note, overwrite=overwrite)


@dataclass
class ControllerFiles:
    """The written ``params`` and ``thresholds`` text files of :func:`export_controller` and
    the command line that runs the C++ example on them."""

    params: Path
    thresholds: Path
    export: ControllerExport
    command: str

    def summary(self) -> dict:
        out = {"params": str(self.params), "thresholds": str(self.thresholds), "gain": self.export.gain,
               "scheme": self.export.scheme, "command": self.command}
        if self.export.multi:
            out["channels"] = [{"name": n, "gain": g, "scheme": s}
                               for n, g, s in zip(self.export.names, self.export.gains, self.export.schemes)]
        return out


def export_controller(model: Path, thresholds: Path, out_dir: Path, *, overwrite: bool = False) -> ControllerFiles:
    """The model JSON and thresholds JSON as ``out_dir``/params.txt and thresholds.txt
    (:func:`controller_export` checks them; both paths are checked before anything is written)."""
    from ..detection import load_thresholds
    from ..identification.model import IdentifiedModel
    from ..io.atomic import check_writable

    params, thr_txt = out_dir / "params.txt", out_dir / "thresholds.txt"
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--out-dir is a file; expected a directory (created if missing)", file=out_dir)
    if out_dir.is_dir():
        for path in (params, thr_txt):
            check_writable(path, overwrite)
    im = IdentifiedModel.from_json(model)
    ex = controller_export(im, load_thresholds(thresholds), model_file=model, thresholds_file=thresholds)
    out_dir.mkdir(parents=True, exist_ok=True)  # after every check: a refused export creates nothing
    write_controller_files(ex, params, thr_txt, comments=[f"from {model.name} and {thresholds.name} "
                                                          "(mbcd export-cpp)"], overwrite=overwrite)
    command = f"collision_monitor {im.robot_source or im.robot_name + '.urdf'} {thr_txt} RUN.csv --params {params}"
    if not ex.multi:  # several channels: each channel's momentum_gain in the file
        command += f" --gain {ex.gain:g}"
    return ControllerFiles(params, thr_txt, ex, command)
