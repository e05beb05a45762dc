"""Reading logs: :func:`load_log` reads a CSV / tab / whitespace text log with or without a
header line and returns a :class:`LogData` (samples in file units, sampling rate, time, label
column). Pure numpy (pandas is used only when a :class:`pandas.DataFrame` is passed in).
"""

from __future__ import annotations

import csv
import errno
import math
import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import _check_positive, _frozen_array

__all__ = ["LogData", "load_log"]

#: Samples larger in magnitude are refused: the moving variance sums their squares.
MAX_ABS_SAMPLE: float = 1e150


@dataclass(frozen=True, eq=False, repr=False)
class LogData:
    """An accelerometer log read by :func:`load_log`.

    Attributes
    ----------
    samples : (n, 3) float64
        The three acceleration columns, in the file's units (read-only).
    rate_hz : float
        Sampling rate: given, or from the median time step of the time column.
    time : (n,) float64 or None
        The time column converted to seconds (nanosecond / microsecond stamps are
        scaled), or None when the log has no time column.
    columns : tuple of str
        Names of the three acceleration columns used (``"col<i>"``, 0-based, when the
        file has no header).
    path : str
        The file read.
    labels : (n,) object array or None
        A text column of the log (e.g. imucal's ``part``: which face is up), or None.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> path = os.path.join(tempfile.mkdtemp(), "acc.txt")
    >>> np.savetxt(path, np.column_stack([np.arange(200) / 50.0, np.ones((200, 3))]), delimiter="\t")
    >>> log = bc.load_log(path)
    >>> round(log.rate_hz, 6), round(log.duration_s, 6), log.time is not None
    (50.0, 4.0, True)
    """

    samples: np.ndarray
    rate_hz: float
    time: np.ndarray | None
    columns: tuple[str, ...]
    path: str
    labels: np.ndarray | None = None

    def __post_init__(self) -> None:
        s = _frozen_array(self.samples, np.float64)
        object.__setattr__(self, "samples", s)
        if self.time is not None:
            object.__setattr__(self, "time", _frozen_array(self.time, np.float64).reshape(-1))
        if self.labels is not None:
            object.__setattr__(self, "labels", _frozen_array(self.labels, object).reshape(-1))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "columns", tuple(str(c) for c in self.columns))
        object.__setattr__(self, "path", str(self.path))

    def __len__(self) -> int:
        return int(self.samples.shape[0])

    @property
    def duration_s(self) -> float:
        """Length of the log in seconds (``len / rate_hz``)."""
        return len(self) / self.rate_hz

    def __repr__(self) -> str:
        t = "no time column" if self.time is None else "with time"
        lab = "" if self.labels is None else f", labels ({len(set(self.labels.tolist()))} distinct)"
        return (
            f"LogData({os.path.basename(self.path)!r}, {len(self)} samples at {self.rate_hz:.6g} Hz "
            f"({self.duration_s:.4g} s), columns={self.columns}, {t}{lab})"
        )


# --------------------------------------------------------------------------------------
# input handling shared by detect_static and load_log
# --------------------------------------------------------------------------------------

_AXIS_PREFIXES = ("acc_", "acc", "accel_", "accel", "acceleration_", "a_", "a", "")
_TIME_UNIT_RE = re.compile(r"^(t|time|timestamp|times|stamp)[\s_\-\[\(]*(ns|us|µs|ms|s|sec|secs)?[\]\)]*$")
_COUNTER_NAMES = ("sample", "samples", "index", "idx", "counter", "count", "seq", "n")
_LABEL_NAMES = ("label", "labels", "part", "annotation", "class", "position", "face", "state")


def _norm_name(name: Any) -> str:
    # '%time' (rostopic echo -p), '# t' and quoted names normalise to the bare name
    return str(name).strip().strip('"').strip("'").strip().lstrip("%#").strip().lower()


def _find_acc_columns(names: Sequence[Any]) -> list[int] | None:
    """Indices of acc_x/acc_y/acc_z-like columns (case-insensitive), or None."""
    norm = [_norm_name(n) for n in names]
    for prefix in _AXIS_PREFIXES:
        idx = []
        for axis in "xyz":
            want = prefix + axis
            hits = [i for i, n in enumerate(norm) if n == want]
            if len(hits) != 1:
                break
            idx.append(hits[0])
        else:
            return idx
    # suffixes such as rostopic's field.linear_acceleration.x or imu.acc_x
    for suffix in ("acceleration.", "acceleration_", "accel.", "accel_", "acc.", "acc_"):
        idx = []
        for axis in "xyz":
            hits = [i for i, n in enumerate(norm) if n.endswith(suffix + axis)]
            if len(hits) != 1:
                break
            idx.append(hits[0])
        else:
            return idx
    return None


def _is_counter(name: Any, col: np.ndarray | None = None) -> bool:
    """A sample counter: named like one (last dotted / underscored part), or integers
    stepping by exactly one."""
    last = re.split(r"[._\s]", _norm_name(name))[-1]
    if last in _COUNTER_NAMES:
        return True
    if col is not None and col.dtype != object and col.size > 1:
        d = np.diff(col)
        return bool(np.all(d == 1.0) and np.all(col == np.round(col)))
    return False


def _is_time_name(name: Any) -> bool:
    return bool(_TIME_UNIT_RE.match(_norm_name(name)))


def _time_unit_from_name(name: Any) -> str | None:
    m = _TIME_UNIT_RE.match(_norm_name(name))
    if not m or not m.group(2):
        return None
    u = m.group(2)
    return {"µs": "us", "sec": "s", "secs": "s"}.get(u, u)


def _samples_from_dataframe(df: Any) -> np.ndarray:
    import pandas as pd  # only reached with a DataFrame, so pandas is there

    names = list(df.columns)
    idx = _find_acc_columns(names)
    if idx is None:
        numeric = [
            i
            for i, c in enumerate(names)
            if pd.api.types.is_numeric_dtype(df.iloc[:, i]) and not pd.api.types.is_bool_dtype(df.iloc[:, i])
        ]
        if len(numeric) < 3:
            raise ValueError(
                "samples: a DataFrame needs acc_x/acc_y/acc_z (or ax/ay/az, x/y/z) columns or at "
                f"least three numeric columns; got columns {[str(c) for c in names]} of which "
                f"{len(numeric)} numeric ({[str(names[i]) for i in numeric]})"
            )
        skip = [i for i in numeric if _is_time_name(names[i]) or _is_counter(names[i])]
        rest = [i for i in numeric if i not in skip]
        idx = (rest if len(rest) >= 3 else numeric)[:3]
    try:
        return df.iloc[:, idx].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"samples: DataFrame columns {[str(names[i]) for i in idx]} cannot be read as float64 ({exc})"
        ) from None


def _as_samples(samples: Any) -> np.ndarray:
    """(n, 3) float64 array from an array-like, LogData or DataFrame, validated."""
    if isinstance(samples, LogData):
        arr = samples.samples
    elif hasattr(samples, "columns") and hasattr(samples, "iloc"):
        arr = _samples_from_dataframe(samples)
    else:
        try:
            arr = np.asarray(samples)
        except Exception as exc:  # ragged lists and the like
            raise ValueError(
                f"samples: expected an (n, 3) array of numbers, got {type(samples).__name__} ({exc})") from None
        if arr.dtype == object:  # e.g. Decimal or Fraction values: numbers if float() takes them
            try:
                arr = arr.astype(np.float64)
            except (TypeError, ValueError):
                raise TypeError(
                    f"samples: expected an (n, 3) array of numbers, got an array of dtype {arr.dtype}"
                ) from None
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            # strings, bytes, dates...: not numbers, whatever float() would make of them
            raise TypeError(f"samples: expected an (n, 3) array of numbers, got an array of dtype {arr.dtype}")
        if np.iscomplexobj(arr):
            raise ValueError("samples: expected real numbers, got a complex array")
    if arr.ndim != 2 or arr.shape[1] != 3:
        hint = ""
        if arr.ndim == 2 and arr.shape[0] == 3:
            hint = "; it looks axis-major, pass samples.T"
        raise ValueError(f"samples: expected shape (n, 3), got shape {arr.shape}{hint}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"samples: expected finite values, got {int(bad.sum())} row(s) with NaN or inf "
            f"(first at index {first}); drop or interpolate them first"
        )
    # One conversion for every layout (Fortran order, DataFrames, strides, other dtypes), so
    # each gives bit-identical results to C-order float64: the sums below run in memory order.
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    big = np.abs(arr) > MAX_ABS_SAMPLE
    if big.any():
        i, j = (int(v) for v in np.argwhere(big)[0])
        raise ValueError(
            f"samples: expected values of magnitude <= {MAX_ABS_SAMPLE:g} (their squares must stay "
            f"finite), got {arr[i, j]:.6g} at row {i}, axis {j}"
        )
    return arr


# --------------------------------------------------------------------------------------
# load_log
# --------------------------------------------------------------------------------------


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _split(line: str, delim: str | None) -> list[str]:
    if delim is None:
        return line.split()
    return [t.strip() for t in next(csv.reader([line], delimiter=delim))]


def _sniff_delimiter(line: str) -> str | None:
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None


def _parse_numeric_column(tokens: np.ndarray) -> np.ndarray | None:
    """float64 column if every non-empty token is a number (empties -> NaN), else None."""
    try:
        return tokens.astype(np.float64)
    except ValueError:
        pass
    out = np.empty(tokens.shape[0])
    for i, t in enumerate(tokens):
        t = t.strip()
        if not t:
            out[i] = np.nan
            continue
        try:
            out[i] = float(t)
        except ValueError:
            return None
    return out


def _read_table(path: str, delimiter: str | None) -> tuple[list[str] | None, list[np.ndarray]]:
    """(header names or None, list of columns: float64 arrays or object arrays of text)."""
    with open(path, encoding="utf-8", errors="replace", newline="") as fh:
        lines = fh.read().splitlines()
    i = 0
    last_comment: str | None = None
    while i < len(lines) and (not lines[i].strip() or lines[i].lstrip().startswith("#")):
        if lines[i].strip():
            last_comment = lines[i].lstrip()[1:]
        i += 1
    if i == len(lines):
        raise ValueError(f"path: {path!r} holds no data lines")
    first = lines[i].strip()
    delim = delimiter if delimiter is not None else _sniff_delimiter(first)
    if delim is not None and delim.isspace() and delim != "\t":
        delim = None
    toks = _split(first, delim)
    header: list[str] | None = None
    if any(t and not _is_number(t) for t in toks):
        header = [t.strip().strip('"').strip("'") for t in toks]
        i += 1
        if delimiter is None and i < len(lines):
            # the header may use another separator than the data ("t ax ay az" over tabs)
            nxt = next((ln for ln in lines[i:] if ln.strip() and not ln.lstrip().startswith("#")), "")
            d2 = _sniff_delimiter(nxt.strip())
            if d2 != delim and len(_split(nxt.strip(), d2)) == len(header):
                delim = d2
    elif last_comment is not None:
        ctoks = _split(last_comment.strip(), delim)
        if len(ctoks) == len(toks) and any(t and not _is_number(t) for t in ctoks):
            header = [t.strip().strip('"').strip("'") for t in ctoks]
    body = [ln for ln in lines[i:] if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise ValueError(f"path: {path!r} has a header line but no data lines")

    # fast path: all numeric
    try:
        data = np.loadtxt(body, delimiter=delim, ndmin=2, dtype=np.float64, comments=None)
        return header, [data[:, j] for j in range(data.shape[1])]
    except ValueError:
        pass
    # slow path: text columns, empty fields, ragged rows
    rows = [_split(ln.strip(), delim) for ln in body]
    ncol = max(len(r) for r in rows)
    if header is not None:
        ncol = max(ncol, len(header))
    grid = np.full((len(rows), ncol), "", dtype=object)
    for r, row in enumerate(rows):
        grid[r, : len(row)] = row
    cols: list[np.ndarray] = []
    for j in range(ncol):
        tok = grid[:, j].astype(str)
        num = _parse_numeric_column(tok)
        if num is not None:
            cols.append(num)
        else:
            cols.append(np.array([t.strip().strip('"').strip("'") for t in tok], dtype=object))
    return header, cols


def _resolve_column(spec: Any, names: list[str], arg: str) -> int:
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        j = int(spec)
        if not -len(names) <= j < len(names):
            raise ValueError(f"{arg}: column index {j} out of range, the file has {len(names)} columns {names}")
        return j % len(names)
    if isinstance(spec, str):
        norm = [_norm_name(n) for n in names]
        hits = [k for k, n in enumerate(norm) if n == _norm_name(spec)]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise ValueError(f"{arg}: column name {spec!r} is ambiguous in columns {names}")
        raise ValueError(f"{arg}: no column named {spec!r}; the file has columns {names}")
    raise ValueError(f"{arg}: expected a column name or 0-based index, got {spec!r}")


def _time_to_seconds(t: np.ndarray, unit: str | None) -> tuple[np.ndarray, str]:
    if unit is None:
        dt = np.diff(t)
        med = float(np.median(dt)) if dt.size else 0.0
        if med > 1e5:
            unit = "ns"
        elif med > 1e3:
            unit = "us"
        else:
            unit = "s"
    factor = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[unit]
    return t * factor, unit


def load_log(
    path: str | os.PathLike[str],
    *,
    columns: Sequence[str | int] | None = None,
    delimiter: str | None = None,
    time_column: str | int | None = "auto",
    rate_hz: float | None = None,
) -> LogData:
    """Read an accelerometer log from a CSV / tab / whitespace separated text file.

    Parameters
    ----------
    path : str or PathLike
        The file. Leading blank lines and ``#`` comment lines are skipped (a last comment
        line that looks like a header is used as one).
    columns : three names or 0-based indices, optional
        The acceleration columns. Default: acc_x/acc_y/acc_z (or ax/ay/az, x/y/z, ...;
        case-insensitive) when the header has them, else the three numeric columns after
        the time column (after time/counter columns when there is none).
    delimiter : str, optional
        Field separator. Default: sniffed from the first line (comma, semicolon, tab,
        else any whitespace).
    time_column : "auto", name, index or None
        "auto": with a header, a column named t/time/timestamp (case-insensitive, unit
        suffix like ``time_ns`` allowed); without a header and with 4+ columns, the first
        column when it is non-decreasing. None: no time column. Time stamps whose median
        step exceeds 1e3 are taken as microseconds (up to 1e5) or nanoseconds (above)
        unless the name says the unit; ``LogData.time`` is in seconds.
    rate_hz : float, optional
        Sampling rate in Hz. Default: 1 / median time step. Required when the log has no
        time column. When given it wins over the time column (a warning is issued if they
        disagree by more than 1 %).

    Returns
    -------
    LogData

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ValueError
        Unreadable layout, columns not found, no rate, non-finite acceleration values.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> path = os.path.join(tempfile.mkdtemp(), "acc.csv")
    >>> t = np.arange(500) / 100.0
    >>> np.savetxt(path, np.column_stack([t, np.zeros(500), np.zeros(500), np.full(500, 9.81)]),
    ...            delimiter=",", header="time,acc_x,acc_y,acc_z", comments="")
    >>> log = bc.load_log(path)
    >>> log.samples.shape, round(log.rate_hz, 6), log.columns
    ((500, 3), 100.0, ('acc_x', 'acc_y', 'acc_z'))
    """
    try:
        p = os.fspath(path)
    except TypeError:
        raise TypeError(f"path: got {type(path).__name__}, expected a str or os.PathLike") from None
    if not os.path.isfile(p):
        raise FileNotFoundError(errno.ENOENT, "accelerometer log not found", p)
    if rate_hz is not None:
        rate_given: float | None = _check_positive("rate_hz", rate_hz)
    else:
        rate_given = None
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise ValueError(f"delimiter: expected a single character or None, got {delimiter!r}")

    header, cols = _read_table(p, delimiter)
    ncol = len(cols)
    names = list(header) if header is not None else [f"col{j}" for j in range(ncol)]
    if len(names) < ncol:
        names += [f"col{j}" for j in range(len(names), ncol)]
    names = names[:ncol] if len(names) > ncol else names
    # drop columns that are entirely empty (trailing separators)
    numeric = [j for j in range(ncol) if cols[j].dtype != object and not np.isnan(cols[j]).all()]
    text = [j for j in range(ncol) if cols[j].dtype == object]

    user_cols: list[int] | None = None
    if columns is not None:
        if isinstance(columns, (str, bytes)) or len(columns) != 3:
            raise ValueError(f"columns: expected three column names or indices, got {columns!r}")
        user_cols = [_resolve_column(c, names, "columns") for c in columns]
        for j in user_cols:
            if cols[j].dtype == object:
                raise ValueError(f"columns: column {names[j]!r} is not numeric (e.g. {cols[j][0]!r})")

    # ---- time column --------------------------------------------------------------------
    t_idx: int | None = None
    if time_column is None:
        pass
    elif isinstance(time_column, str) and time_column == "auto":
        if header is not None:
            hits = [j for j in numeric if _is_time_name(names[j])]
            if hits:
                t_idx = hits[0]
        elif ncol >= 4 and 0 in numeric:
            t0 = cols[0]
            d = np.diff(t0)
            if d.size and np.all(np.isfinite(t0)) and np.all(d >= 0) and np.median(d) > 0:
                t_idx = 0
        if t_idx is not None and user_cols is not None and t_idx in user_cols:
            t_idx = None
    else:
        t_idx = _resolve_column(time_column, names, "time_column")
        if cols[t_idx].dtype == object:
            raise ValueError(f"time_column: column {names[t_idx]!r} is not numeric")

    # ---- acceleration columns --------------------------------------------------------
    if user_cols is not None:
        acc = user_cols
    else:
        found = _find_acc_columns(names) if header is not None else None
        if found is not None and all(cols[j].dtype != object for j in found):
            acc = found
        else:
            pool = [
                j
                for j in numeric
                if j != t_idx
                and not (header is not None and _is_time_name(names[j]))
                and not _is_counter(names[j] if header is not None else "", cols[j])
            ]
            after = [j for j in pool if t_idx is None or j > t_idx]
            acc = (after if len(after) >= 3 else pool)[:3]
            if len(acc) < 3:
                raise ValueError(
                    f"columns: could not find three acceleration columns in {p!r}; columns are "
                    f"{names} ({len(numeric)} numeric); pass columns=[...]"
                )

    samples = np.column_stack([cols[j] for j in acc]).astype(np.float64)
    bad = ~np.isfinite(samples).all(axis=1)
    if bad.any():
        raise ValueError(
            f"path: {int(bad.sum())} row(s) of the acceleration columns {[names[j] for j in acc]} in "
            f"{p!r} are empty or not finite (first at data row {int(np.flatnonzero(bad)[0])}); "
            "clean the file first"
        )

    # ---- time and rate ---------------------------------------------------------------
    time: np.ndarray | None = None
    rate_from_time: float | None = None
    t_name = names[t_idx] if t_idx is not None else None
    if t_idx is not None:
        unit = _time_unit_from_name(names[t_idx]) if header is not None else None
        time, unit = _time_to_seconds(cols[t_idx].astype(np.float64), unit)
        dt = np.diff(time)
        dt = dt[np.isfinite(dt)]
        med = float(np.median(dt)) if dt.size else math.nan
        if not med > 0:
            if rate_given is None:
                raise ValueError(
                    f"time_column: column {names[t_idx]!r} gives no positive time step (median {med}); "
                    "pass rate_hz"
                )
        else:
            rate_from_time = 1.0 / med
    if rate_given is not None:
        rate = rate_given
        if rate_from_time is not None and abs(rate_from_time - rate) > 0.01 * rate:
            warnings.warn(
                f"rate_hz={rate} given, but the time column {t_name!r} says {rate_from_time:.6g} Hz; "
                "using the given rate",
                stacklevel=2,
            )
    elif rate_from_time is not None:
        rate = rate_from_time
    else:
        raise ValueError(
            f"rate_hz: {p!r} has no time column (columns {names}), so the sampling rate must be "
            "given: load_log(..., rate_hz=...)"
        )

    # ---- labels ------------------------------------------------------------------------
    labels = None
    if text:
        named = [j for j in text if _norm_name(names[j]) in _LABEL_NAMES]
        labels = cols[(named or text)[0]]

    return LogData(
        samples=samples,
        rate_hz=rate,
        time=time,
        columns=tuple(names[j] for j in acc),
        path=p,
        labels=labels,
    )
