"""Reading logs: :func:`load_log` reads a text log (CSV / TSV / ``;`` with decimal commas /
whitespace, phone-logger exports, imu_tk's ``t x y z``), a pandas DataFrame or a ROS bag, and
returns a :class:`LogData`: accelerometer samples in the file's unit (and which unit that is),
gyroscope and magnetometer columns when present, time in seconds with its original unit and
what is irregular about it. Columns are taken by their names (:mod:`.columns`); whatever is
guessed is said in a warning.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .. import _core
from .._checks import _check_positive, _frozen_array, _missing_file
from .._imports import held_import
from .columns import axis_groups, bare_group, column_role, file_letters
from .timebase import SECONDS_PER, TimeBase, time_base

__all__ = ["DATA_UNITS", "MAG_UNITS", "RATE_UNITS", "LogData", "data_unit", "load_log", "mag_unit"]

#: Samples larger in magnitude are refused: the moving variance sums their squares.
MAX_ABS_SAMPLE: float = 1e150
#: The accelerometer units a log can be in, with the magnitude of gravity in each ("counts": any);
#: the core's table (``_core.DATA_UNITS``).
DATA_UNITS: dict[str, float | None] = dict(_core.DATA_UNITS)
#: A log whose median |a| is within this relative distance of gravity in a unit is in that unit.
UNIT_TOLERANCE: float = 0.1
#: The magnetometer units a log can be in, with microtesla per unit ("counts": the device's scale);
#: the core's table (``_core.MAG_UNITS``).
MAG_UNITS: dict[str, float | None] = dict(_core.MAG_UNITS)
#: The units a log's gyroscope data can be in, and rad/s per unit (None: counts; ``_core.RATE_UNITS``).
RATE_UNITS: dict[str, float | None] = dict(_core.RATE_UNITS)
#: What each sensor's samples are called in messages, and the column names that would show them.
_SENSOR_WORDS = {
    "acc": ("accelerometer", "acc_x/acc_y/acc_z (or ax/ay/az, or bare x/y/z)"),
    "gyro": ("gyroscope", "gyr_x/gyr_y/gyr_z (or gx/gy/gz)"),
    "mag": ("magnetometer", "mag_x/mag_y/mag_z (or mx/my/mz)"),
}
_ATTR = {"acc": "samples", "gyro": "gyro", "mag": "mag"}


def data_unit(samples: np.ndarray, declared: str | None = None) -> tuple[str, str]:
    """(unit, how it was settled) of accelerometer samples: ``declared`` (from the user or the
    header) when given, else from the median magnitude: about 9.8 is m/s^2, about 1 is g,
    about 1000 is mg; anything else is counts (raw, any offset)."""
    if declared is not None:
        if declared not in DATA_UNITS:
            raise ValueError(f"unit: got {declared!r}, expected one of {', '.join(map(repr, DATA_UNITS))}")
        return declared, "given"
    s = np.asarray(samples, dtype=np.float64)
    norm = float(np.sqrt(np.median(np.einsum("ij,ij->i", s, s), overwrite_input=True))) if len(s) else float("nan")
    for unit, g in DATA_UNITS.items():
        if g is not None and abs(norm - g) <= UNIT_TOLERANCE * g:
            return unit, f"median |a| = {norm:.4g}"
    return "counts", f"median |a| = {norm:.4g} is no physical unit's gravity"


@dataclass(frozen=True, eq=False, repr=False)
class LogData:
    """An accelerometer log read by :func:`load_log`.

    Attributes
    ----------
    samples : (n, 3) float64 or None
        The three acceleration columns, in the file's unit (read-only); None when the log names
        only other sensors' columns (a magnetometer-only log): :meth:`sensor` then says so.
    rate_hz : float
        Sampling rate: given, or 1 / the median positive time step.
    time : (n,) float64 or None
        The time column in seconds, or None when the log has none.
    columns : tuple of str
        Names of the three acceleration columns used (``"col<i>"``, 0-based, without a header);
        empty without an accelerometer.
    path : str
        The file read (or ``"<DataFrame>"``).
    labels : (n,) object array or None
        A text column of the log (e.g. imucal's ``part``), or None.
    gyro, mag : (n, 3) float64 or None
        Gyroscope (file unit, usually rad/s) and magnetometer columns when the log names them.
    gyro_unit : str or None
        The gyroscope's unit ("rad/s", "deg/s" or "counts", ``RATE_UNITS``): given
        (``load_log(gyro_unit=...)``), or as its column names state it (``gx (deg/s)``,
        ``gyr_x[rad/s]``, ``gyro_x_dps``; rad/s for a ROS bag's ``sensor_msgs/Imu``), else None.
    mag_unit : str or None
        The magnetometer's unit ("uT", "nT", "mG", "gauss" or "counts", ``MAG_UNITS``): given,
        or from the column names (``mag_x (uT)``, ``Magnetic field x (µT)``, ``mx_nT``); "counts"
        when they name none (the device's scale, any offset). None without magnetometer columns.
    names : tuple of str
        Every column of the log (what a refusal names).
    unit : str
        The accelerometer's unit ("m/s^2", "g", "mg" or "counts"); ``unit_source`` says how it
        was settled.
    time_unit : str or None
        The unit of the time column in the file (``apply`` writes time back in it).
    gaps : (k,) int64
        Indices i where the step from sample i-1 to i is a gap (dropped samples): no static
        interval spans one.
    notes : tuple of str
        What was decided about the log (columns, units, time irregularities), one line each.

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

    samples: np.ndarray | None
    rate_hz: float
    time: np.ndarray | None
    columns: tuple[str, ...]
    path: str
    labels: np.ndarray | None = None
    gyro: np.ndarray | None = None
    mag: np.ndarray | None = None
    unit: str = "counts"
    unit_source: str = "default"
    time_unit: str | None = None
    gaps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    notes: tuple[str, ...] = ()
    mag_unit: str | None = None
    names: tuple[str, ...] = ()
    gyro_unit: str | None = None

    def __post_init__(self) -> None:
        if self.samples is not None:
            object.__setattr__(self, "samples", _frozen_array(self.samples, np.float64))
        if self.samples is None and self.gyro is None and self.mag is None:
            raise ValueError("samples: got no sensor columns, expected accelerometer, gyroscope or magnetometer ones")
        if self.time is not None:
            object.__setattr__(self, "time", _frozen_array(self.time, np.float64).reshape(-1))
        if self.labels is not None:
            object.__setattr__(self, "labels", _frozen_array(self.labels, object).reshape(-1))
        for name in ("gyro", "mag"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _frozen_array(getattr(self, name), np.float64).reshape(-1, 3))
        object.__setattr__(self, "gaps", _frozen_array(self.gaps, np.int64).reshape(-1))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "columns", tuple(str(c) for c in self.columns))
        object.__setattr__(self, "notes", tuple(str(c) for c in self.notes))
        object.__setattr__(self, "names", tuple(str(c) for c in self.names))
        object.__setattr__(self, "path", str(self.path))

    def __len__(self) -> int:
        first = next(b for b in (self.samples, self.gyro, self.mag) if b is not None)
        return int(first.shape[0])

    def sensor(self, kind: str) -> np.ndarray:
        """The (n, 3) samples of one sensor: ``kind`` "acc" (``samples``), "gyro" or "mag".

        Raises
        ------
        ValueError
            In one line, when the log has no such columns: which columns it has, which it needs.

        Examples
        --------
        >>> import numpy as np
        >>> import pandas as pd
        >>> import beetlecal as bc
        >>> t = np.arange(100) / 50.0
        >>> df = pd.DataFrame({"t": t, "mag_x (uT)": 20 + t, "mag_y (uT)": -t, "mag_z (uT)": 40 - t})
        >>> log = bc.load_log(df)
        >>> log.sensor("mag").shape, log.mag_unit
        ((100, 3), 'uT')
        >>> log.sensor("acc")
        Traceback (most recent call last):
        ...
        ValueError: columns: got magnetometer columns in '<DataFrame>' (...), expected accelerometer columns: ...
        """
        if kind not in _SENSOR_WORDS:
            raise ValueError(f"kind: got {kind!r}, expected one of {', '.join(map(repr, _SENSOR_WORDS))}")
        block = {"acc": self.samples, "gyro": self.gyro, "mag": self.mag}[kind]
        if block is not None:
            return block
        word, wanted = _SENSOR_WORDS[kind]
        have = [_SENSOR_WORDS[k][0] for k in ("acc", "gyro", "mag") if getattr(self, _ATTR[k]) is not None]
        raise ValueError(
            f"columns: got {' and '.join(have)} columns in {self.path!r} ({list(self.names)}), "
            f"expected {word} columns: {wanted}, or columns=[...]"
        )

    @property
    def duration_s(self) -> float:
        """Length of the log in seconds (``len / rate_hz``)."""
        return len(self) / self.rate_hz

    def __repr__(self) -> str:
        t = "no time column" if self.time is None else f"time in {self.time_unit}"
        lab = "" if self.labels is None else f", labels ({len(set(self.labels.tolist()))} distinct)"
        extra = f", gyro{f' in {self.gyro_unit}' if self.gyro_unit else ''}" if self.gyro is not None else ""
        extra += f", mag in {self.mag_unit}" if self.mag is not None else ""
        gaps = f", {len(self.gaps)} gap(s)" if len(self.gaps) else ""
        acc_unit = self.unit if self.samples is not None else "-"
        return (
            f"LogData({os.path.basename(self.path)!r}, {len(self)} samples at {self.rate_hz:.6g} Hz "
            f"({self.duration_s:.4g} s), columns={self.columns}, unit {acc_unit}, "
            f"{t}{lab}{extra}{gaps})"
        )


# --------------------------------------------------------------------------------------
# arrays, DataFrames and LogData as samples (shared by detect_static and calibrate)
# --------------------------------------------------------------------------------------


def _samples_from_dataframe(df: Any) -> np.ndarray:
    pd = held_import("pandas")  # only reached with a DataFrame, so pandas is there
    names = list(df.columns)
    idx = axis_groups(names).get("acc")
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
        rest = [i for i in numeric if column_role(names[i]).kind in ("other", "bare")]
        idx = (rest if len(rest) >= 3 else numeric)[:3]
    try:
        return df.iloc[:, idx].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"samples: DataFrame columns {[str(names[i]) for i in idx]} cannot be read as float64 ({exc})"
        ) from None


def _all_plausible(block: np.ndarray) -> bool:
    """Every value finite and of magnitude <= MAX_ABS_SAMPLE (a NaN makes max and min NaN, which
    fails the comparisons); two reductions, no temporary array."""
    return bool(block.size == 0 or (block.max() <= MAX_ABS_SAMPLE and block.min() >= -MAX_ABS_SAMPLE))


def _as_samples(samples: Any) -> np.ndarray:
    """(n, 3) float64 array from an array-like, LogData or DataFrame, validated."""
    if isinstance(samples, LogData):
        arr = samples.sensor("acc")
    elif hasattr(samples, "columns") and hasattr(samples, "iloc"):
        arr = _samples_from_dataframe(samples)
    else:
        try:
            arr = np.asarray(samples)
        except Exception as exc:  # ragged lists and the like
            raise ValueError(
                f"samples: expected an (n, 3) array of numbers, got {type(samples).__name__} ({exc})"
            ) from None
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
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if _all_plausible(arr):  # one pass in the usual case; the checks below name what is wrong
        return arr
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
# load_log: choosing the columns of a table
# --------------------------------------------------------------------------------------


@dataclass
class _Table:
    """Columns of a log from any reader: ``names`` (None without a header), float64 or text
    ``columns``, ``bad_cells`` {column: [(line, text)]}, ``lines`` (file line of each row)."""

    names: list[str] | None
    columns: list[np.ndarray]
    path: str
    bad_cells: dict[int, list[tuple[int, str]]] = field(default_factory=dict)
    lines: np.ndarray | None = None
    #: ``bad_rows="skip"``: rows with an empty or non-finite value in a column used are dropped.
    skip_bad: bool = False

    @property
    def labels(self) -> list[str]:
        return list(self.names) if self.names is not None else [f"col{j}" for j in range(len(self.columns))]

    def numeric(self, j: int) -> bool:
        return self.columns[j].dtype != object and not bool(np.isnan(self.columns[j]).all())

    def where(self, row: int) -> str:
        return f"data row {row}" + (f", line {int(self.lines[row])}" if self.lines is not None else "")


def _resolve_column(spec: Any, names: list[str], arg: str) -> int:
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        j = int(spec)
        if not -len(names) <= j < len(names):
            raise ValueError(f"{arg}: column index {j} out of range, the file has {len(names)} columns {names}")
        return j % len(names)
    if isinstance(spec, str):
        norm = [column_role(n).base for n in names]
        hits = [k for k, n in enumerate(norm) if n == column_role(spec).base]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise ValueError(f"{arg}: column name {spec!r} is ambiguous in columns {names}")
        raise ValueError(f"{arg}: no column named {spec!r}; the file has columns {names}")
    raise ValueError(f"{arg}: expected a column name or 0-based index, got {spec!r}")


def _is_counter(col: np.ndarray) -> bool:
    """Integers stepping by exactly one (a sample counter, never an axis)."""
    if col.dtype == object or col.size < 2:
        return False
    d = np.diff(col)
    return bool(np.all(d == 1.0) and np.all(col == np.round(col)))


def _looks_like_time(col: np.ndarray) -> bool:
    """A headerless first column that is a clock: increasing nearly everywhere (a swapped or
    repeated stamp allowed) and over the whole log."""
    if col.dtype == object or col.size < 3 or not np.all(np.isfinite(col)):
        return False
    d = np.diff(col)
    return bool(np.mean(d > 0) >= 0.9 and col[-1] > col[0])


def _time_index(table: _Table, time_column: Any, exclude: list[int]) -> int | None:
    names = table.labels
    if time_column is None:
        return None
    if not (isinstance(time_column, str) and time_column == "auto"):
        j = _resolve_column(time_column, names, "time_column")
        if not table.numeric(j):
            raise ValueError(f"time_column: column {names[j]!r} is not numeric")
        return j
    cand = [j for j in range(len(names)) if j not in exclude and table.numeric(j)]
    if table.names is not None:
        hits = [j for j in cand if column_role(names[j]).kind == "time"]
        return hits[0] if hits else None
    if len(table.columns) >= 4 and 0 in cand and _looks_like_time(table.columns[0]):
        return 0
    return None


def _guess_acc(table: _Table, t_idx: int | None, taken: Sequence[int] = ()) -> tuple[list[int], str | None]:
    """(acceleration column indices, a warning naming the guess or None) when the names do not say;
    ``taken``: columns another sensor holds."""
    names = table.labels
    roles = [column_role(n) for n in names] if table.names is not None else None
    pool = [
        j
        for j in range(len(names))
        if j != t_idx
        and j not in taken
        and table.numeric(j)
        and not _is_counter(table.columns[j])
        and (roles is None or roles[j].kind in ("other", "bare"))
    ]
    after = [j for j in pool if t_idx is None or j > t_idx]
    acc = (after if len(after) >= 3 else pool)[:3]
    if len(acc) < 3:
        raise ValueError(
            f"columns: could not find three acceleration columns in {table.path!r}; columns are "
            f"{names}; pass columns=[...] (names or 0-based indices)"
        )
    plain = table.names is None and len(names) - (t_idx is not None) == 3
    note = (
        None
        if plain
        else (
            f"columns: guessed {[names[j] for j in acc]} as the accelerometer's x, y, z "
            f"(no acc_x/acc_y/acc_z names); pass columns=[...] to choose"
        )
    )
    return acc, note


def _acc_index(table: _Table, columns: Any, t_idx: int | None) -> tuple[list[int], str | None]:
    names = table.labels
    if columns is not None:
        if isinstance(columns, (str, bytes)) or len(columns) != 3:
            raise ValueError(f"columns: expected three column names or indices, got {columns!r}")
        acc = [_resolve_column(c, names, "columns") for c in columns]
        for j in acc:
            if table.columns[j].dtype == object:
                raise ValueError(f"columns: column {names[j]!r} is not numeric (e.g. {table.columns[j][0]!r})")
        return acc, None
    groups = _groups(table)
    found = groups.get("acc")
    if found is None and ("gyro" in groups or "mag" in groups):
        taken = [j for k in ("gyro", "mag") for j in groups.get(k, [])]
        try:  # other sensors named: a guess needs three more columns, else the log has no accelerometer
            return _guess_acc(table, t_idx, taken)
        except ValueError:
            return [], None
    if found is not None:
        for j in found:
            if table.columns[j].dtype == object:
                raise ValueError(
                    f"columns: column {names[j]!r} holds text (e.g. {table.columns[j][0]!r}), expected numbers"
                )
        return found, None
    return _guess_acc(table, t_idx)


def _check_cells(table: _Table, used: list[int], what: str) -> None:
    names = table.labels
    for j in used:
        if j in table.bad_cells:
            line, text = table.bad_cells[j][0]
            more = len(table.bad_cells[j]) - 1
            raise ValueError(
                f"path: {what} column {names[j]!r} has a bad cell {text!r} at line {line}"
                f"{f' (and {more} more)' if more else ''} of {table.path!r}, expected a number"
            )


def _without_bad_rows(table: _Table, used: list[int]) -> _Table:
    """The table without its rows that hold an empty, unreadable or non-finite value in a column
    used (a logger's dropped samples), with a warning naming how many and the first; the time
    column then shows the gap they leave."""
    bad = np.zeros(len(table.columns[0]), dtype=bool)
    for j in used:
        if table.columns[j].dtype != object:
            bad |= ~np.isfinite(table.columns[j])
    if not bad.any():
        return table
    warnings.warn(
        f"{table.path!r}: skipped {int(bad.sum())} row(s) with an empty or non-finite value in the columns used "
        f"(first at {table.where(int(np.flatnonzero(bad)[0]))}); the log has a gap there",
        UserWarning,
        stacklevel=4,
    )
    keep = ~bad
    return replace(
        table,
        columns=[c[keep] for c in table.columns],
        bad_cells={j: cells for j, cells in table.bad_cells.items() if j not in used},
        lines=None if table.lines is None else table.lines[keep],
    )


def _block(table: _Table, idx: list[int], what: str) -> np.ndarray:
    _check_cells(table, idx, what)
    block = np.column_stack([table.columns[j] for j in idx]).astype(np.float64, copy=False)
    if _all_plausible(block):
        return block
    bad = ~np.isfinite(block).all(axis=1)
    if bad.any():
        raise ValueError(
            f"path: {int(bad.sum())} row(s) of the {what} columns {[table.labels[j] for j in idx]} in "
            f"{table.path!r} are empty or not finite (first at {table.where(int(np.flatnonzero(bad)[0]))}); "
            "clean the file, or pass bad_rows='skip' (--bad-rows skip) to drop them as a gap"
        )
    big = np.abs(block) > MAX_ABS_SAMPLE
    if big.any():
        raise ValueError(
            f"path: {what} values of magnitude above {MAX_ABS_SAMPLE:g} in {table.path!r} "
            f"(first at {table.where(int(np.argwhere(big)[0][0]))})"
        )
    return block


def _time_and_rate(
    table: _Table, t_idx: int | None, time_unit: str | None, rate_given: float | None
) -> tuple[TimeBase | None, float]:
    names = table.labels
    tb = None
    if t_idx is not None:
        _check_cells(table, [t_idx], "time")
        unit, source = time_unit, "given"
        if unit is None and table.names is not None:
            unit = column_role(names[t_idx]).unit
            source = f"from the column name {names[t_idx]!r}"
        tb = time_base(table.columns[t_idx], names[t_idx], unit, source)
    if rate_given is not None:
        if tb is not None and abs(tb.rate_hz - rate_given) > 0.01 * rate_given:
            warnings.warn(
                f"rate_hz={rate_given} given, but the time column {names[t_idx]!r} says "  # type: ignore[index]
                f"{tb.rate_hz:.6g} Hz; using the given rate",
                stacklevel=3,
            )
        return tb, rate_given
    if tb is None:
        raise ValueError(
            f"rate_hz: {table.path!r} has no time column (columns {names}), so the sampling rate "
            "must be given: load_log(..., rate_hz=...)"
        )
    return tb, tb.rate_hz


def _labels(table: _Table) -> np.ndarray | None:
    text = [j for j in range(len(table.columns)) if table.columns[j].dtype == object]
    if not text:
        return None
    named = [j for j in text if column_role(table.labels[j]).kind == "label"]
    return table.columns[(named or text)[0]]


def mag_unit(names: Sequence[str], declared: str | None = None) -> tuple[str, str]:
    """(unit, how it was settled) of magnetometer columns ``names``: ``declared`` when given, else
    the unit their names state (``mag_x (uT)``, ``mx_nT``, ``Magnetic field x (µT)``: one for all
    three), else "counts" (the device's scale, any offset).

    Examples
    --------
    >>> from beetlecal.logs.io import mag_unit
    >>> mag_unit(["mag_x (uT)", "mag_y (uT)", "mag_z (uT)"])
    ('uT', 'from the column names')
    >>> mag_unit(["mx", "my", "mz"])[0], mag_unit(["mx", "my", "mz"], "gauss")
    ('counts', ('gauss', 'given'))
    """
    if declared is not None:
        if declared not in MAG_UNITS:
            raise ValueError(f"mag_unit: got {declared!r}, expected one of {', '.join(map(repr, MAG_UNITS))}")
        return declared, "given"
    stated = _unit_stated(names, "mag_unit: the magnetometer", " (or pass mag_unit=...)")
    if stated is not None:
        return stated, "from the column names"
    return "counts", f"no unit in the column names {list(names)} (one of {', '.join(MAG_UNITS)} would say)"


def _unit_stated(names: Sequence[str], what: str, remedy: str = "") -> str | None:
    """The one unit the names of a sensor's three columns state, None when they state none (or
    not all of them do); refuses names that state different units."""
    units = [column_role(n).unit for n in names]
    stated = {u for u in units if u is not None}
    if len(stated) > 1:
        raise ValueError(
            f"{what} columns {list(names)} name different units {sorted(stated)}, "
            f"expected one unit for the three axes{remedy}"
        )
    return stated.pop() if len(stated) == 1 and None not in units else None


def _acc_unit(table: _Table, acc: list[int], samples: np.ndarray, unit: str | None) -> tuple[str, str]:
    names = table.labels
    declared = (
        unit
        if unit is not None
        else next((column_role(names[j]).unit for j in acc if column_role(names[j]).unit), None)
    )
    if unit is None and declared is not None:
        return data_unit(samples, declared)[0], f"from the column names {[names[j] for j in acc]}"
    return data_unit(samples, declared)


def _groups(table: _Table) -> dict[str, list[int]]:
    """The sensors' columns by their names (and the file's name, for bare x y z)."""
    return axis_groups(table.labels, bare_group(table.path)) if table.names is not None else {}


#: The header word by which a Sensor Logger export is known.
_SENSOR_LOGGER_WORD = "seconds_elapsed"


def _sensor_logger_export(table: _Table, picked: list[str]) -> bool:
    """Whether ``picked`` are the bare x y z of a Sensor Logger export (its ``seconds_elapsed``)."""
    bare = all(column_role(n).kind == "bare" for n in picked)
    return bare and _SENSOR_LOGGER_WORD in [str(n).strip().lower() for n in table.labels]


def _export_mag_unit(table: _Table, picked: list[str]) -> tuple[str, str] | None:
    """Sensor Logger's Magnetometer.csv: bare x y z in uT (the app's unit), known by its file name
    and its ``seconds_elapsed`` column; None for any other file."""
    if not _sensor_logger_export(table, picked):
        return None
    return "uT", f"a Sensor Logger export, {os.path.basename(table.path)}: the app's unit"


#: Sensor Logger's accelerometer files in m/s^2 (its unit reference), by the file name's letters,
#: with what each holds when it is not the sensor's output. (AccelerometerUncalibrated.csv is in g
#: on iOS and m/s^2 on Android: its unit comes from the data.)
_SENSOR_LOGGER_ACCELERATION = {
    "totalacceleration": None,
    "accelerometer": "the acceleration with gravity removed (the app's linear acceleration), which holds no "
    "gravity to calibrate against",
    "gravity": "the phone's fused estimate of gravity, not the accelerometer's output: a calibration from it "
    "describes that filter, not the sensor",
}


def _export_acc_unit(table: _Table, picked: list[str]) -> tuple[str, str] | None:
    """Sensor Logger's TotalAcceleration.csv, Accelerometer.csv and Gravity.csv: m/s^2, with a
    warning for the two that are not the sensor's output; None for any other file."""
    stem = file_letters(table.path)
    if stem not in _SENSOR_LOGGER_ACCELERATION or not _sensor_logger_export(table, picked):
        return None
    name = os.path.basename(table.path)
    held = _SENSOR_LOGGER_ACCELERATION[stem]
    if held is not None:
        warnings.warn(
            f"{table.path!r}: Sensor Logger's {name} is {held}; calibrate from AccelerometerUncalibrated.csv "
            "or TotalAcceleration.csv",
            UserWarning,
            stacklevel=4,
        )
    return "m/s^2", f"a Sensor Logger export, {name}: the app's unit"


def _log_from_table(
    table: _Table,
    columns: Any,
    time_column: Any,
    time_unit: str | None,
    rate_hz: float | None,
    unit: str | None,
    mag_unit_given: str | None = None,
    gyro_unit_given: str | None = None,
) -> LogData:
    names = table.labels
    rate_given = _check_positive("rate_hz", rate_hz) if rate_hz is not None else None
    user = (
        [_resolve_column(c, names, "columns") for c in columns]
        if columns is not None and not isinstance(columns, (str, bytes)) and len(columns) == 3
        else []
    )
    t_idx = _time_index(table, time_column, user)
    acc, guess = _acc_index(table, columns, t_idx)
    if t_idx in acc:
        t_idx = None if time_column == "auto" else t_idx
    groups = _groups(table)
    named = bare_group(table.path)
    if table.names is None and columns is None and acc and named != "acc":
        # Unnamed columns of a file whose name says another sensor (imu_tk's gyro_data.txt: t x y z).
        groups[named], acc, guess = acc, [], None
    if table.skip_bad:
        table = _without_bad_rows(
            table, [*acc, *(j for g in groups.values() for j in g), *([t_idx] if t_idx is not None else [])]
        )
    samples = _block(table, acc, "acceleration") if acc else None
    extra = {k: _block(table, groups[k], k) if k in groups else None for k in ("gyro", "mag")}
    tb, rate = _time_and_rate(table, t_idx, time_unit, rate_given)
    notes = []
    unit_found, how = "counts", "no accelerometer columns"
    if samples is not None:
        exported = _export_acc_unit(table, [names[j] for j in acc]) if unit is None else None
        unit_found, how = exported or _acc_unit(table, acc, samples, unit)
        notes.append(f"acceleration {[names[j] for j in acc]} in {unit_found} ({how})")
    found_mag_unit = found_gyro_unit = None
    for kind, word in (("gyro", "gyroscope"), ("mag", "magnetometer")):
        if kind in groups:
            picked = [names[j] for j in groups[kind]]
            if kind == "mag":
                exported = _export_mag_unit(table, picked) if mag_unit_given is None else None
                found_mag_unit, mag_how = exported or mag_unit(picked, mag_unit_given)
                notes.append(f"{word} {picked} in {found_mag_unit} ({mag_how})")
            else:
                found_gyro_unit = gyro_unit_given or _unit_stated(picked, "the gyroscope", " (or pass gyro_unit=...)")
                how = "given" if gyro_unit_given else "from the column names"
                stated = f" in {found_gyro_unit} ({how})" if found_gyro_unit else ""
                notes.append(f"{word} {picked}{stated}")
    if guess:
        warnings.warn(guess, UserWarning, stacklevel=3)
        notes.append(guess)
    if tb is not None:
        notes.append(tb.report)
        if tb.repeated or tb.backward or len(tb.gaps):
            warnings.warn(f"{table.path!r}: {tb.report}", UserWarning, stacklevel=3)
    return LogData(
        samples=samples,
        rate_hz=rate,
        time=None if tb is None else tb.seconds,
        columns=tuple(names[j] for j in acc),
        path=table.path,
        labels=_labels(table),
        gyro=extra["gyro"],
        mag=extra["mag"],
        unit=unit_found,
        unit_source=how,
        time_unit=None if tb is None else tb.unit,
        gaps=np.zeros(0) if tb is None else tb.gaps,
        notes=tuple(notes),
        mag_unit=found_mag_unit,
        names=tuple(names),
        gyro_unit=found_gyro_unit,
    )


def _table_from_dataframe(df: Any) -> _Table:
    pd = held_import("pandas")  # only reached with a DataFrame
    cols = []
    for j in range(df.shape[1]):
        s = df.iloc[:, j]
        if pd.api.types.is_numeric_dtype(s) and not pd.api.types.is_bool_dtype(s):
            cols.append(s.to_numpy(dtype=np.float64, na_value=np.nan))
        else:
            cols.append(s.astype(str).to_numpy(dtype=object))
    return _Table([str(c) for c in df.columns], cols, "<DataFrame>")


def _table_from_file(path: str, delimiter: str | None, bad_rows: str) -> _Table:
    from .text import read_text_table

    t = read_text_table(path, delimiter, bad_rows)
    return _Table(t.names, t.columns, path, t.bad_cells, t.lines, skip_bad=bad_rows == "skip")


def load_log(
    path: Any,
    *,
    columns: Sequence[str | int] | None = None,
    delimiter: str | None = None,
    time_column: str | int | None = "auto",
    time_unit: str | None = None,
    rate_hz: float | None = None,
    unit: str | None = None,
    bad_rows: str = "raise",
    topic: str | None = None,
    mag_unit: str | None = None,
    gyro_unit: str | None = None,
) -> LogData:
    """Read a sensor log (accelerometer, gyroscope and magnetometer columns, any of them): a text
    file, a pandas DataFrame, or a ROS1/ROS2 bag. A log without accelerometer columns (a
    magnetometer-only one) is read; :meth:`LogData.sensor` refuses what it lacks, in one line.

    Parameters
    ----------
    path : str, PathLike or pandas.DataFrame
        A text log (CSV, TSV, ``;`` with decimal commas, whitespace; with a header, a ``#``
        comment header, a units row, an Excel ``sep=`` line, or none), a ``.bag`` / ``.db3`` /
        ``.mcap`` file or a ROS2 bag folder (needs the ``ros`` extra: ``rosbags``), or a DataFrame.
    columns : three names or 0-based indices, optional
        The acceleration columns. Default: the columns the header names as the accelerometer's
        x, y, z (``acc_x``, ``ax``, ``AccX``, ``accel x``, ``Acceleration x (m/s^2)``,
        ``linear_acceleration.x``, bare ``x y z``...), never a time, counter, temperature,
        gyroscope or magnetometer column; without such names, a guess that a warning names.
    delimiter : str, optional
        Field separator. Default: sniffed (tab, ``;``, ``|``, comma, else whitespace).
    time_column : "auto", name, index or None
        "auto": the column the header names as time (``t``, ``time``, ``timestamp``, ``%time``,
        ``seconds_elapsed``...); without a header and with 4+ columns, the first column when it
        increases. None: no time column.
    time_unit : "s", "ms", "us", "ns" or None
        None: from the column name (``t_ms``, ``timestamp_ns``, ``time[s]``), else from the data
        (the unit whose implied rate lies in 1 Hz-10 kHz; an epoch start or an 8 Hz-4 kHz rate
        decides between two); a ValueError lists the choices when nothing decides.
    rate_hz : float, optional
        Sampling rate in Hz; wins over the time column (a warning if they disagree by > 1 %).
        Required when the log has no time column.
    unit : "m/s^2", "g", "mg", "counts" or None
        The accelerometer's unit. None: from the column names, else from the data's magnitude.
    bad_rows : "raise" or "skip"
        Rows whose field count differs from the header's, or with an empty, unreadable or
        non-finite value in a column used (dropped samples): refused, or skipped with a warning
        (the time column then shows the gap); either way their line numbers are named.
    topic : str, optional
        A bag's ``sensor_msgs/Imu`` or ``sensor_msgs/MagneticField`` topic (default: the only
        one of each; a bag with both kinds is read on the same stamps only if they match).
    mag_unit : "uT", "nT", "mG", "gauss", "counts" or None
        The magnetometer's unit (``MAG_UNITS``). None: from the column names (``mag_x (uT)``,
        ``mx_nT``, ``Magnetic field x (µT)``; "mg" is milligauss there), else "counts".
    gyro_unit : "rad/s", "deg/s", "counts" or None
        The gyroscope's unit (``RATE_UNITS``), for columns whose names do not say (imu_tk's bare
        ``gyro_data.txt``). None: from the column names (``gx (deg/s)``, ``gyro_x_dps``), else
        unknown (``LogData.gyro_unit`` None).

    Returns
    -------
    LogData

    Raises
    ------
    FileNotFoundError, ValueError (naming the argument, the line and the column).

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
    kw = {"columns": columns, "time_column": time_column, "time_unit": time_unit, "rate_hz": rate_hz, "unit": unit}
    kw["mag_unit_given"] = mag_unit
    if gyro_unit is not None and gyro_unit not in RATE_UNITS:
        raise ValueError(f"gyro_unit: got {gyro_unit!r}, expected one of {', '.join(map(repr, RATE_UNITS))} or None")
    kw["gyro_unit_given"] = gyro_unit
    from .text import check_bad_rows

    skip_bad = check_bad_rows(bad_rows) == "skip"
    if hasattr(path, "columns") and hasattr(path, "iloc"):
        return _log_from_table(replace(_table_from_dataframe(path), skip_bad=skip_bad), **kw)  # type: ignore[arg-type]
    try:
        p = os.fspath(path)
    except TypeError:
        raise TypeError(f"path: got {type(path).__name__}, expected a str, os.PathLike or DataFrame") from None
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise ValueError(f"delimiter: expected a single character or None, got {delimiter!r}")
    if time_unit is not None and time_unit not in SECONDS_PER:
        raise ValueError(f"time_unit: got {time_unit!r}, expected one of {', '.join(map(repr, SECONDS_PER))} or None")
    from .bag import is_bag, read_bag

    if is_bag(p):
        return read_bag(
            p, topic=topic, rate_hz=rate_hz, unit=unit, mag_unit=mag_unit, bad_rows=bad_rows, gyro_unit=gyro_unit
        )
    if os.path.isdir(p):
        raise ValueError(f"path: {p!r} is a directory, expected a log file (or a ROS2 bag folder with metadata.yaml)")
    if not os.path.exists(p):
        raise _missing_file(p, "accelerometer log")
    if not os.path.isfile(p):
        raise ValueError(f"path: {p!r} is not a regular file (a FIFO or device?), expected a log file")
    if rate_hz is not None:
        _check_positive("rate_hz", rate_hz)
    return _log_from_table(_table_from_file(p, delimiter, bad_rows), **kw)  # type: ignore[arg-type]
