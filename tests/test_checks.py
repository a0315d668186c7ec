"""The shared bad-sample search (mbcd._checks) that the Log, observer and threshold checks use."""
import numpy as np

from mbcd._checks import first_non_finite, first_non_increasing


def test_first_non_finite_is_the_lowest_row_then_array_order_then_column():
    a = np.zeros((5, 3)); b = np.zeros((5, 2)); t = np.arange(5.0)
    assert first_non_finite([("t", t), ("a", a), ("b", b)]) is None
    a[3, 2] = np.nan
    b[3, 0] = np.inf
    b[1, 1] = -np.inf
    assert first_non_finite([("t", t), ("a", a), ("b", b)]) == (1, "b", 1, -np.inf)
    b[1, 1] = 0.0
    assert first_non_finite([("t", t), ("a", a), ("b", b)])[:3] == (3, "a", 2)  # same row: array order
    t[3] = np.nan
    assert first_non_finite([("t", t), ("a", a), ("b", b)])[:3] == (3, "t", 0)


def test_first_non_increasing_names_the_repeated_or_earlier_sample():
    assert first_non_increasing([0.0, 0.1, 0.2]) is None
    assert first_non_increasing([0.0]) is None
    assert first_non_increasing([0.0, 0.1, 0.1, 0.3]) == 2
    assert first_non_increasing([0.0, 0.2, 0.1]) == 2
