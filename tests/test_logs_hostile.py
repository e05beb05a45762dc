"""Hostile text files (hypothesis): load_log reads them or refuses them with a ValueError naming
the argument, never another exception, never a silent partial read."""

import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import beetlecal as bc

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # the warnings are the point, not the noise

_ROW = st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=4, max_size=4)


def _text(rows, delim):
    return "\n".join(delim.join(repr(float(v)) for v in r) for r in rows)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rows=st.lists(_ROW, min_size=5, max_size=40),
    delim=st.sampled_from([",", "\t", ";", " "]),
    cut=st.integers(0, 39),
    extra=st.text(string.printable, max_size=30),
    header=st.booleans(),
)
def test_damaged_tables_are_read_or_refused_by_name(tmp_path, rows, delim, cut, extra, header):
    lines = _text(rows, delim).split("\n")
    lines.insert(min(cut, len(lines)), extra)  # a stray line anywhere
    text = ("t,ax,ay,az\n".replace(",", delim) if header else "") + "\n".join(lines)
    path = tmp_path / "log.txt"
    path.write_text(text, encoding="utf-8")
    try:
        log = bc.load_log(path, rate_hz=100.0, bad_rows="skip")
    except ValueError as exc:
        assert str(exc).split(":")[0] in ("path", "columns", "time_column", "time_unit", "rate_hz"), str(exc)
    else:
        assert log.samples.shape[1] == 3 and np.isfinite(log.samples).all()
        assert len(log) <= len(rows) + 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=2000), bom=st.sampled_from([b"", b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff"]))
def test_arbitrary_bytes_never_crash(tmp_path, blob, bom):
    path = tmp_path / "blob.csv"
    path.write_bytes(bom + blob)
    try:
        bc.load_log(path, rate_hz=50.0)
    except ValueError as exc:
        assert ":" in str(exc)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(_ROW, min_size=10, max_size=30), glued=st.integers(2, 9), at=st.integers(1, 8))
def test_glued_rows_are_never_dropped_silently(tmp_path, rows, glued, at):
    lines = _text(rows, ",").split("\n")
    lines[at : at + glued] = ["".join(lines[at : at + glued])]
    path = tmp_path / "glued.csv"
    path.write_text("t,ax,ay,az\n" + "\n".join(lines))
    try:
        log = bc.load_log(path, rate_hz=100.0)
    except ValueError as exc:
        assert "fields" in str(exc) or str(exc).startswith(("columns", "path", "time")), str(exc)
    else:  # read whole only when every row kept its four fields
        assert len(log) == len(lines)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rows=st.lists(_ROW, min_size=5, max_size=30),
    width=st.integers(40, 60_000),
    at=st.integers(1, 29),
    delim=st.sampled_from([",", "\t", ";"]),
)
def test_a_wide_line_is_refused_by_name(tmp_path, rows, width, at, delim):
    """Rows that lost their newlines make one line of many fields: refused with a ValueError
    naming the argument, and the line where the reader got that far (pandas made every row as
    wide as the widest line: one line of 2 million fields took over 5 minutes and 1.1 GB)."""
    lines = _text(rows, delim).split("\n")
    line = min(at, len(lines) - 1)
    lines[line] = delim.join(["1.5"] * width)
    path = tmp_path / "wide.txt"
    path.write_text("t,ax,ay,az\n".replace(",", delim) + "\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ValueError) as info:
        bc.load_log(path, rate_hz=100.0)
    message = str(info.value)
    assert message.split(":")[0] in ("path", "columns"), message
    if message.startswith("path:"):
        assert f"line {line + 2} ({width} fields)" in message, message
