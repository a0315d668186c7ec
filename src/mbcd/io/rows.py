"""Row ranges: ``"A:B"`` (1-based, inclusive, as the user sees rows in the file).

The command line takes a data file and an optional range as one argument,
``--data FILE@A:B`` (:func:`split_data_spec`).
"""
from __future__ import annotations

import re
from pathlib import Path

from mbcd.errors import InputError

_RANGE_RE = re.compile(r"^\s*(\d+)\s*:\s*(\d+)\s*$")
# what follows the last '@' is taken as a row range when it only has these characters
_RANGE_LIKE = re.compile(r"^[\s\d:,\-]+$")


def _check(a: int, b: int, text, file=None) -> tuple[int, int]:
    if a < 1:
        raise InputError(f"rows {text!r}: row numbers start at 1; expected 'A:B' with 1 <= A <= B",
                         file=file)
    if a > b:
        raise InputError(f"rows {text!r}: first row {a} is after last row {b}; expected 'A:B' "
                         "with A <= B", file=file)
    return a, b


def parse_rows(spec, file=None) -> tuple[int, int]:
    """``"A:B"`` (or a pair ``(A, B)``) -> ``(A, B)``: 1-based inclusive, ``1 <= A <= B``.

    Whether B is within the file is checked by the reader. ``file`` only names the file
    in error messages.
    """
    if isinstance(spec, str):
        m = _RANGE_RE.match(spec)
        if m is None:
            raise InputError(f"rows {spec!r}: expected 'A:B' with 1-based integer rows, "
                             "for example '635:3510'", file=file)
        return _check(int(m.group(1)), int(m.group(2)), spec, file)
    try:
        a, b = spec
    except (TypeError, ValueError):
        raise InputError(f"rows {spec!r}: expected 'A:B' or a pair (A, B)", file=file) from None
    ints = []
    for v in (a, b):
        try:
            iv = int(v)
        except (TypeError, ValueError):
            iv = None
        if iv is None or isinstance(v, bool) or iv != v:
            raise InputError(f"rows {spec!r}: expected integer row numbers", file=file)
        ints.append(iv)
    return _check(ints[0], ints[1], f"{ints[0]}:{ints[1]}", file)


def split_data_spec(spec) -> tuple[Path, tuple[int, int] | None]:
    """``"FILE@A:B"`` -> ``(Path(FILE), (A, B))``; ``"FILE"`` -> ``(Path(FILE), None)``.

    Only the text after the last ``@`` is read as a range, and only when it looks like one
    (digits, ``:``), so file names containing ``@`` still work.
    """
    text = str(spec)
    if "@" in text:
        path, suffix = text.rsplit("@", 1)
        if _RANGE_LIKE.match(suffix) and path:
            return Path(path), parse_rows(suffix)
    if not text:
        raise InputError("empty data argument; expected FILE or FILE@A:B")
    return Path(text), None


def resolve_rows(rows, n_rows: int, file=None, what: str = "rows") -> tuple[int, int]:
    """The range to read from a file with ``n_rows`` data rows: ``rows`` (any form
    :func:`parse_rows` takes) checked against the file, or ``(1, n_rows)`` when None."""
    if n_rows < 1:
        raise InputError(f"the file has no data {what}; expected at least 2", file=file)
    if rows is None:
        return 1, n_rows
    a, b = parse_rows(rows, file=file)
    if b > n_rows:
        raise InputError(f"{what} {a}:{b} requested but the file has {n_rows} {what}; expected "
                         f"A <= B <= {n_rows}", file=file)
    return a, b
