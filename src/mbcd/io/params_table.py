"""Readers (and a writer) of published parameter sets: standard parameters of paper eq. 3
per joint, with drive gains K (eqs. 9-10) where the set gives them.

Two formats:

- ``paper-ur10e``: the file the paper's authors released with their identification code
  (``UR10E_parameters.txt``; Tables 1 and 2 at full precision). Its labels are in Russian;
  the numbers are MATLAB-style lines ``name = [ v1 v2 ... ]``:
  ``drvGains`` (6 drive gains, N*m/A), ``pi_drvs`` (6 reflected rotor inertias, kg*m^2),
  ``pi_frcn`` (18: ``[fv fc fo]`` per joint, N*m*s/rad, N*m, N*m) and ``pi_rgd`` (60:
  ``[Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m]`` per link, kg*m^2, kg*m, kg, about the joint
  frames of the authors' URDF, not the robot's own).
- ``csv``: a plain CSV with a header naming the 14 eq. 3 parameters
  (:data:`mbcd.model.parameters.PARAMETER_NAMES`: Ixx Ixy Ixz Iyy Iyz Izz hx hy hz m J fv
  fc fo, any column order) and optionally ``K`` (drive gain, N*m/A), then one row per joint
  in joint order, in the robot's own joint frames. :func:`write_parameter_csv` writes it.

The readers only read: mapping frames (:mod:`mbcd.model.frames`) and making a model are the
application layer's (:mod:`mbcd.workflow.import_params`). Every failure is an InputError
naming the file, the row or key, the column and what was expected.
"""
from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import InputError
from ..model.parameters import PARAMETER_NAMES, PARAMETERS_PER_JOINT

#: the formats :func:`read_parameter_table` reads
TABLE_FORMATS = ("paper-ur10e", "csv")
#: the drive-gain column of the CSV format
GAIN_COLUMN = "K"

#: paper-ur10e keys and their counts (6 joints)
PAPER_UR10E_KEYS = {"drvGains": 6, "pi_drvs": 6, "pi_frcn": 18, "pi_rgd": 60}
PAPER_UR10E_JOINTS = 6

# a value may span lines but not run into the next assignment (an unclosed '[' is reported as such)
_ASSIGN = re.compile(r"^[ \t]*([A-Za-z_]\w*)[ \t]*=[ \t]*\[([^\]=]*)\]", re.MULTILINE)
_OPEN = re.compile(r"^[ \t]*([A-Za-z_]\w*)[ \t]*=[ \t]*\[", re.MULTILINE)


@dataclass
class PublishedParameters:
    """A parameter set as read: ``standard`` (14n,) eq. 3 vector in the frames of the source
    (``frames``: 'source URDF' for paper-ur10e, 'robot' for csv), ``drive_gains`` (n,) N*m/A
    or None, the ``file`` and its ``format``."""

    standard: np.ndarray
    drive_gains: Optional[np.ndarray]
    file: str
    format: str
    frames: str

    @property
    def n_joints(self) -> int:
        return self.standard.size // PARAMETERS_PER_JOINT


def read_parameter_table(path, format: str, n_joints: Optional[int] = None) -> PublishedParameters:
    """Read ``path`` in ``format`` (:data:`TABLE_FORMATS`). ``n_joints``: the robot's joint
    count, checked by the csv reader (the paper's file is for the 6-joint UR10e)."""
    fmt = str(format).lower()
    if fmt == "paper-ur10e":
        return read_paper_ur10e(path)
    if fmt == "csv":
        return read_parameter_csv(path, n_joints)
    raise InputError(f"unknown parameter table format {format!r}; expected one of {', '.join(TABLE_FORMATS)}",
                     file=path)


def _read_text(path) -> str:
    p = Path(path)
    if not p.is_file():
        raise InputError("parameter table not found" if not p.exists() else "is not a file; expected a "
                         "parameter table", file=p)
    try:
        return p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason} at byte {exc.start}); expected a text parameter table",
                         file=p) from None


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def read_paper_ur10e(path) -> PublishedParameters:
    """The paper's ``UR10E_parameters.txt`` (module docstring) as a 14*6 eq. 3 vector in the
    authors' URDF joint frames, with the drive gains. InputError naming the file, the key (and
    its line) and the expected count for a missing or repeated key, a wrong count, a token that
    is not a number, or a value that is not finite."""
    text = _read_text(path)
    found: dict[str, tuple[str, int]] = {}
    for m in _ASSIGN.finditer(text):
        key = m.group(1)
        if key in PAPER_UR10E_KEYS:
            line = _line_of(text, m.start())
            if key in found:
                raise InputError(f"key '{key}' is given twice (lines {found[key][1]} and {line}); expected it once",
                                 file=path)
            found[key] = (m.group(2), line)
    values = {}
    for key, count in PAPER_UR10E_KEYS.items():
        if key not in found:
            opened = [m for m in _OPEN.finditer(text) if m.group(1) == key]
            if opened:
                line = _line_of(text, opened[0].start())
                raise InputError(f"line {line}: key '{key}': its '[' is never closed by ']'; expected "
                                 f"'{key} = [ {count} numbers ]'", file=path)
            raise InputError(f"key '{key}' is missing; expected a line '{key} = [ {count} numbers ]'", file=path)
        body, line = found[key]
        tokens = [t for t in re.split(r"[\s,;]+", body) if t]
        if len(tokens) != count:
            raise InputError(f"line {line}: key '{key}' has {len(tokens)} values; expected {count}", file=path)
        v = np.empty(count)
        for k, tok in enumerate(tokens):
            try:
                v[k] = float(tok)
            except ValueError:
                raise InputError(f"line {line}: key '{key}', value {k + 1}: '{tok}' is not a number; expected "
                                 f"{count} numbers", file=path) from None
            if not np.isfinite(v[k]):
                raise InputError(f"line {line}: key '{key}', value {k + 1}: '{tok}' is not finite; expected "
                                 f"{count} finite numbers", file=path)
        values[key] = v
    n = PAPER_UR10E_JOINTS
    blocks = np.zeros((n, PARAMETERS_PER_JOINT))
    blocks[:, :10] = values["pi_rgd"].reshape(n, 10)
    blocks[:, 10] = values["pi_drvs"]
    blocks[:, 11:14] = values["pi_frcn"].reshape(n, 3)
    return PublishedParameters(standard=blocks.reshape(-1), drive_gains=values["drvGains"], file=str(path),
                               format="paper-ur10e", frames="source URDF")


def read_parameter_csv(path, n_joints: Optional[int] = None) -> PublishedParameters:
    """A CSV of the 14 eq. 3 parameters per joint (module docstring), in the robot's own joint
    frames. ``n_joints``: the number of joint rows expected (None: any). Data rows are numbered
    from 1 (the header not counted). InputError naming the file, the row and the column for a
    missing, unknown or repeated column, a row with another number of fields, a value that is
    not a finite number, a drive gain that is not > 0, and missing or extra joint rows."""
    text = _read_text(path)
    lines = [ln for ln in csv.reader(io.StringIO(text))]
    rows = [(k, ln) for k, ln in enumerate(lines) if any(c.strip() for c in ln)]
    expected = ", ".join(PARAMETER_NAMES) + f" (and optionally {GAIN_COLUMN})"
    if not rows:
        raise InputError(f"empty file; expected a header {expected} and one row per joint", file=path)
    header = [c.strip() for c in rows[0][1]]
    allowed = {name.lower(): name for name in (*PARAMETER_NAMES, GAIN_COLUMN)}
    names = []
    for c, h in enumerate(header):
        name = allowed.get(h.lower())
        if name is None:
            raise InputError(f"header column {c + 1} is '{h}', not a parameter name; expected the columns "
                             f"{expected}", file=path, column=h)
        if name in names:
            raise InputError(f"header names '{name}' twice; expected each column once", file=path, column=h)
        names.append(name)
    missing = [p for p in PARAMETER_NAMES if p not in names]
    if missing:
        raise InputError(f"header lacks the column(s) {', '.join(missing)}; expected the columns {expected}",
                         file=path)
    data = rows[1:]
    if not data:
        raise InputError("header only, no joint rows; expected one row per joint", file=path)
    if n_joints is not None and len(data) != n_joints:
        what = "missing" if len(data) < n_joints else "extra"
        raise InputError(f"{len(data)} joint row(s) ({what} joints); expected {n_joints}, one per joint of the "
                         "robot in joint order", file=path, row=n_joints + 1 if len(data) > n_joints else None)
    values = np.empty((len(data), len(names)))
    for r, (_, ln) in enumerate(data, start=1):
        if len(ln) != len(names):
            raise InputError(f"{len(ln)} fields; expected {len(names)}, as the header ({', '.join(names)})",
                             file=path, row=r)
        for c, (name, cell) in enumerate(zip(names, ln)):
            s = cell.strip()
            try:
                x = float(s)
            except ValueError:
                raise InputError(f"'{s}' is not a number; expected the joint's {name}", file=path, row=r,
                                 column=name) from None
            if not np.isfinite(x):
                raise InputError(f"'{s}' is not finite; expected the joint's {name} as a finite number", file=path,
                                 row=r, column=name)
            if name == GAIN_COLUMN and not x > 0:
                raise InputError(f"drive gain {s}; expected K > 0 N*m/A", file=path, row=r, column=name)
            values[r - 1, c] = x
    blocks = np.column_stack([values[:, names.index(p)] for p in PARAMETER_NAMES])
    K = values[:, names.index(GAIN_COLUMN)].copy() if GAIN_COLUMN in names else None
    return PublishedParameters(standard=blocks.reshape(-1), drive_gains=K, file=str(path), format="csv",
                               frames="robot")


def write_parameter_csv(path, standard, drive_gains=None, overwrite: bool = False) -> Path:
    """Write a 14n eq. 3 vector (and drive gains K, N*m/A) as the CSV :func:`read_parameter_csv`
    reads, with ``repr`` precision (reading it back is exact); atomically, refusing to replace
    an existing file unless ``overwrite``."""
    from .atomic import write_text

    v = np.asarray(standard, float).reshape(-1)
    if v.size % PARAMETERS_PER_JOINT:
        raise InputError(f"standard vector has {v.size} entries; expected a multiple of {PARAMETERS_PER_JOINT}")
    blocks = v.reshape(-1, PARAMETERS_PER_JOINT)
    K = None if drive_gains is None else np.asarray(drive_gains, float).reshape(-1)
    if K is not None and K.size != blocks.shape[0]:
        raise InputError(f"{K.size} drive gains; expected {blocks.shape[0]} (one per joint)")
    head = [*PARAMETER_NAMES, *([GAIN_COLUMN] if K is not None else [])]
    out = [",".join(head)]
    for j, b in enumerate(blocks):
        out.append(",".join(repr(float(x)) for x in (*b, *([K[j]] if K is not None else []))))
    return write_text(path, "\n".join(out) + "\n", overwrite=overwrite)
