"""Importing a published parameter set as a model (``mbcd import-params``, issue 16).

A table (:mod:`mbcd.io.params_table`) becomes an :class:`mbcd.identification.IdentifiedModel`
of the robot's own description that ``validate``, ``report``, ``thresholds`` and ``detect``
take: its standard vector (eq. 3) in the robot's joint frames, the base parameters (eq. 5)
of that vector, the drive gains (eqs. 9-10) and the Coulomb sign the set was identified with.

- ``paper-ur10e``: the paper's ``UR10E_parameters.txt``, in the joint frames of the authors'
  URDF (default: ``ur10e.urdf`` next to the table, or ``frames``). Each link's parameters are
  moved into the robot's joint frames by :func:`mbcd.model.frames.joint_frame_map`. The
  authors identified with the exact sign: their friction regressor is
  ``[qd, sign(qd), 1]`` (eq. 1), and that sign reproduces the paper's validation RMS
  (tests/test_import_params.py).
- ``csv``: already in the robot's frames; the sign is exact unless the caller names one.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from ..errors import InputError, ModelError

#: the Coulomb sign each format's parameters were identified with (kind, velocity rad/s)
TABLE_FRICTION_SIGN = {"paper-ur10e": ("exact", 0.0), "csv": ("exact", 0.0)}
#: the paper's URDF, looked for next to the table when ``frames`` is not given
PAPER_FRAMES_NAME = "ur10e.urdf"


@dataclass
class ImportOutcome:
    """The ``model`` written to ``out``; the ``table`` as read; ``frame_map``
    (:class:`mbcd.model.frames.FrameMap`, None for csv) and the ``frames`` file it came from."""

    model: object
    out: Path
    table: object
    frame_map: object = None
    frames: Optional[Path] = None

    @property
    def max_origin_offset(self) -> Optional[float]:
        """Largest distance between a source and a target joint frame origin, m (None: csv)."""
        return None if self.frame_map is None else float(self.frame_map.origin_offsets.max())

    def summary(self) -> dict:
        m = self.model
        return {"out": str(self.out), "robot": m.robot_name, "format": self.table.format, "table": self.table.file,
                "frames": None if self.frames is None else str(self.frames),
                "base_parameters": int(m.base.size), "drive_gains": None if m.drive_gains is None
                else m.drive_gains.tolist(), "friction_sign": m.friction_sign,
                "friction_sign_velocity": m.friction_sign_velocity,
                "max_origin_offset": self.max_origin_offset,
                "frame_map": None if self.frame_map is None else self.frame_map.summary()}


def paper_frames_path(table, frames=None) -> Path:
    """The URDF a paper-ur10e table is expressed in: ``frames`` if given, else
    ``ur10e.urdf`` next to ``table``. InputError naming what is missing."""
    if frames is not None:
        p = Path(frames)
        if not p.is_file():
            raise InputError("frames URDF (--frames) not found; expected the URDF whose joint frames the "
                             "parameter table is expressed in", file=p)
        return p
    p = Path(table).parent / PAPER_FRAMES_NAME
    if not p.is_file():
        raise InputError(f"the paper-ur10e table is expressed in the joint frames of the authors' URDF, and "
                         f"neither --frames names it nor is there a {PAPER_FRAMES_NAME} next to the table "
                         f"(looked for {p}); expected --frames URDF", file=table)
    return p


def import_parameters(robot, table, format: str, *, out, frames=None, friction_sign: Optional[tuple] = None,
                      overwrite: bool = False) -> ImportOutcome:
    """Read the parameter table ``table`` in ``format`` ('paper-ur10e' | 'csv'), express it in
    ``robot``'s joint frames (paper-ur10e: from the URDF ``frames`` / next to the table), and
    write the model JSON ``out`` (atomically; refused if it exists unless ``overwrite``).
    ``friction_sign``: (kind, velocity) of the Coulomb sign, default the format's
    (:data:`TABLE_FRICTION_SIGN`). The model's ``method`` is 'imported' and its ``meta``
    records the table, its format, the frames file and the frame map."""
    from ..identification import IdentifiedModel
    from ..io.atomic import check_writable
    from ..io.params_table import TABLE_FORMATS, read_parameter_table
    from ..model.frames import joint_frame_map

    fmt = str(format).lower()
    if fmt not in TABLE_FORMATS:
        raise InputError(f"unknown parameter table format {format!r}; expected one of {', '.join(TABLE_FORMATS)}",
                         file=table)
    check_writable(out, overwrite)  # fail before the work, not after it
    pub = read_parameter_table(table, fmt, robot.n)  # a missing table is named before its frames
    frames_path = paper_frames_path(table, frames) if fmt == "paper-ur10e" else None
    if pub.n_joints != robot.n:
        raise InputError(f"the table has parameters of {pub.n_joints} joints; robot '{robot.name}' has {robot.n}",
                         file=table)
    pi = pub.standard
    fmap = None
    if frames_path is not None:
        from ..robots import load_robot

        try:
            fmap = joint_frame_map(load_robot(frames_path), robot)
        except ModelError as exc:  # the user's frames file and robot do not describe the same joints
            raise InputError(str(exc), file=frames_path) from None
        pi = fmap.apply(pi)
    kind, v = TABLE_FRICTION_SIGN[fmt] if friction_sign is None else friction_sign
    meta = {"source": {"table": str(Path(table).resolve()), "format": fmt,
                       "frames": None if frames_path is None else str(frames_path.resolve())},
            "friction_sign": {"kind": kind, "velocity": v}}
    if fmap is not None:
        meta["frame_map"] = fmap.summary()
    model = IdentifiedModel.from_standard(robot, pi, method="imported", drive_gains=pub.drive_gains,
                                          friction_sign=kind, friction_sign_velocity=v, meta=meta)
    model.to_json(out, overwrite=overwrite)
    return ImportOutcome(model=model, out=Path(out), table=pub, frame_map=fmap, frames=frames_path)
