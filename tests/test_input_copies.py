"""Arrays on their way to the core (issue 19): a C-ordered float64 array is borrowed, never
copied; any other real dtype, byte order or layout gives the same float64 values as
``np.array(x, dtype=float)`` did, C-ordered, converted once; a NaN or an infinity is named by its
row whatever the block it falls in; and the check allocates nothing the size of the input."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import beetlecal as bc
from beetlecal import _checks

_DTYPES = st.sampled_from(["<f8", ">f8", "<f4", "<f2", "<i4", ">i8", "<u2", "|i1", "|b1"])


@st.composite
def _rows(draw: st.DrawFn) -> np.ndarray:
    n = draw(st.integers(1, 40))
    array = draw(hnp.arrays(draw(_DTYPES), (n, 3), elements={"allow_nan": False, "allow_infinity": False}))
    layout = draw(st.sampled_from(["c", "f", "reversed", "strided"]))
    if layout == "f":
        return np.asfortranarray(array)
    if layout == "reversed":
        return array[::-1]
    if layout == "strided":
        return np.repeat(array, 2, axis=0)[::2]
    return array


@settings(max_examples=150, deadline=None)
@given(array=_rows())
def test_any_real_layout_gives_the_values_of_a_float64_copy(array: np.ndarray) -> None:
    rows = _checks._as_rows(array, "N")
    assert rows.dtype == np.float64 and rows.flags.c_contiguous
    np.testing.assert_array_equal(rows, np.array(array, dtype=np.float64))
    if array.dtype == np.float64 and array.dtype.isnative and array.flags.c_contiguous:
        assert np.shares_memory(rows, array), "a C-ordered float64 array was copied"


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 3 * _checks._BLOCK_ROWS),
    row=st.integers(0, 3 * _checks._BLOCK_ROWS),
    axis=st.integers(0, 2),
    bad=st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_a_non_finite_value_is_named_by_its_row_in_any_block(n: int, row: int, axis: int, bad: float) -> None:
    array = np.ones((n, 3))
    array[row % n, axis] = bad
    with pytest.raises(ValueError, match=rf"^N: row {row % n} is \[.*\], expected finite values$"):
        _checks._as_rows(array, "N")


def test_finite_values_whose_sum_overflows_are_accepted() -> None:
    big = np.full((5, 3), 1e308)
    assert _checks._as_rows(big, "N") is big


def test_the_public_inverse_borrows_its_input() -> None:
    """tracemalloc counts numpy's buffers (not the core's output): P.inverse on a C-ordered
    float64 array allocates nothing the size of its input (the copy of ``np.array(x, dtype=float)``
    and the NaN check's temporaries were 113 % of it). The input is large (48 MB) so that what other
    threads of the test session allocate meanwhile (a few hundred kB seen) stays below the bound."""
    n = 2_000_000
    raw = np.tile(bc.PAPER_TRUE_PARAMS.forward(9.8 * bc.positions(45)), (n // 24 + 1, 1))[:n]
    bc.PAPER_TRUE_PARAMS.inverse(raw[:10])
    tracemalloc.start()
    try:
        out = bc.PAPER_TRUE_PARAMS.inverse(raw)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert out.shape == (n, 3)
    assert peak < 0.05 * raw.nbytes, (peak, raw.nbytes)
