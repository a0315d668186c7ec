"""The one search for bad samples that every layer's input check uses (io.Log.validate,
the observers' inputs, the thresholds' estimates); each caller words its own message, since
what a row and a column mean differs (a file row, a sample, a joint's estimate)."""
from __future__ import annotations

from typing import Iterable, Optional, Tuple

import numpy as np


def first_non_finite(arrays: Iterable[Tuple[str, np.ndarray]]) -> Optional[Tuple[int, str, int, float]]:
    """The earliest non-finite value over ``arrays`` ((name, (N,) or (N, m)) pairs, all N rows):
    ``(row index, name, column index, value)`` of the lowest row, ties broken by the order of
    ``arrays`` and then by column; None when every value is finite."""
    best = None
    for order, (name, a) in enumerate(arrays):
        a = np.asarray(a, float)
        a2 = a[:, None] if a.ndim == 1 else a
        rows = np.flatnonzero(~np.isfinite(a2).all(axis=1))
        if rows.size:
            i = int(rows[0])
            j = int(np.flatnonzero(~np.isfinite(a2[i]))[0])
            if best is None or (i, order) < best[0]:
                best = ((i, order), (i, name, j, float(a2[i, j])))
    return None if best is None else best[1]


def first_non_increasing(t) -> Optional[int]:
    """Index k of the first sample whose time is not after sample k-1's (``t[k] <= t[k-1]``),
    or None when ``t`` (s) increases strictly."""
    d = np.diff(np.asarray(t, float))
    bad = np.flatnonzero(~(d > 0))
    return None if not bad.size else int(bad[0]) + 1
