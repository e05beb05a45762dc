"""What a log's column names mean: time, accelerometer / gyroscope / magnetometer axes,
temperature, counters, labels, and the unit written in the name (``ax (counts)``, ``time[s]``,
``t_ms``). One table of words, used by every reader (text, DataFrame, bag)."""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .. import _core

__all__ = [
    "COUNT_WORDS",
    "DATA_UNIT_WORDS",
    "MAG_UNIT_WORDS",
    "RATE_UNIT_WORDS",
    "TIME_UNIT_WORDS",
    "ColumnRole",
    "axis_groups",
    "column_role",
]

#: Words naming a time unit in a column name or its bracket, and the unit they mean.
TIME_UNIT_WORDS: dict[str, str] = {
    "s": "s",
    "sec": "s",
    "secs": "s",
    "second": "s",
    "seconds": "s",
    "ms": "ms",
    "msec": "ms",
    "millis": "ms",
    "millisecond": "ms",
    "milliseconds": "ms",
    "us": "us",
    "usec": "us",
    "µs": "us",
    "micros": "us",
    "microsecond": "us",
    "microseconds": "us",
    "ns": "ns",
    "nsec": "ns",
    "nanos": "ns",
    "nanosecond": "ns",
    "nanoseconds": "ns",
}
#: Words naming raw counts in any sensor's column (``_core.COUNT_WORDS``).
COUNT_WORDS: tuple[str, ...] = tuple(_core.COUNT_WORDS)


def _with_counts(words: list[tuple[str, str]]) -> dict[str, str]:
    """A sensor's unit words (the core's table of physical units) and the count words."""
    return {**dict(words), **dict.fromkeys(COUNT_WORDS, "counts")}


#: Words naming an accelerometer data unit, and the unit they mean (``_core.DATA_UNIT_WORDS``).
DATA_UNIT_WORDS: dict[str, str] = _with_counts(_core.DATA_UNIT_WORDS)
#: Words naming a magnetometer data unit, and the unit they mean (``_core.MAG_UNIT_WORDS``).
MAG_UNIT_WORDS: dict[str, str] = _with_counts(_core.MAG_UNIT_WORDS)
#: Words naming a gyroscope data unit, and the unit they mean (``_core.RATE_UNIT_WORDS``).
RATE_UNIT_WORDS: dict[str, str] = _with_counts(_core.RATE_UNIT_WORDS)
_TIME_WORDS = {"t", "time", "times", "timestamp", "timestamps", "stamp", "clock", "elapsed", "seconds_elapsed"}
_GROUP_WORDS = {
    "acc": {
        "a",
        "acc",
        "accel",
        "accelerometer",
        "acceleration",
        "accl",
        "lin_acc",
        "linear_acceleration",
        "totalacceleration",
        "total_acceleration",
    },
    "gyro": {
        "g",
        "gyr",
        "gyro",
        "gyroscope",
        "w",
        "omega",
        "angular_velocity",
        "angvel",
        "rot",
        "rotation_rate",
        "rotationrate",
        "gy",
        "rate",
    },
    "mag": {"m", "mag", "magn", "magnetometer", "magnetic", "magnetic_field"},
}
_UNIT_WORDS = {*DATA_UNIT_WORDS, *MAG_UNIT_WORDS, *RATE_UNIT_WORDS}
_TEMPERATURE_WORDS = {"temp", "temperature", "tmp", "celsius", "degc"}
_COUNTER_WORDS = {"sample", "samples", "index", "idx", "counter", "count", "seq", "n", "frame", "packet"}
#: Words of columns that are never a sensor axis although they end in x/y/z (quaternions, Euler angles).
_OTHER_WORDS = {"orientation", "quat", "quaternion", "q", "euler", "angle", "pos", "position", "covariance"}
_LABEL_WORDS = {"label", "labels", "part", "annotation", "class", "position", "face", "state"}
_BRACKET = re.compile(r"[\(\[\{]([^\)\]\}]*)[\)\]\}]")
_SPLIT = re.compile(r"[\s_.\-:/]+")


@dataclass(frozen=True)
class ColumnRole:
    """What one column name says: ``kind`` is "time", "acc", "gyro", "mag", "temperature",
    "counter", "label" or "other"; ``axis`` 0/1/2 for a sensor axis; ``unit`` the unit the
    name states (a time unit for time, a data unit for acc, a :data:`MAG_UNIT_WORDS` unit for
    mag, a :data:`RATE_UNIT_WORDS` unit for gyro), else None; ``base`` the bare name."""

    kind: str
    axis: int | None
    unit: str | None
    base: str


def _clean(name: Any) -> tuple[str, str | None]:
    """(bare lower-case name, text of a bracket such as ``(counts)``) of a column name; the
    markers of rostopic ``%time``, comment headers ``# t`` and quotes are dropped."""
    text = str(name).strip().strip('"').strip("'").strip().lstrip("%#").strip().lower()
    m = _BRACKET.search(text)
    bracket = m.group(1).strip() if m else None
    return _BRACKET.sub(" ", text).strip(), bracket


def _axis_of(words: list[str]) -> tuple[str, int] | None:
    """(the words before the axis, axis index) when the name ends in an axis: ``acc_x``,
    ``ax``, ``AccX``, ``linear_acceleration.x``, bare ``x``."""
    last = words[-1]
    if last in ("x", "y", "z"):
        return "_".join(words[:-1]), "xyz".index(last)
    if len(last) >= 2 and last[-1] in "xyz":
        return "_".join([*words[:-1], last[:-1]]), "xyz".index(last[-1])
    return None


def _group_of(prefix: str) -> str | None:
    if prefix == "":
        return ""
    parts = prefix.split("_")
    for group, words in _GROUP_WORDS.items():
        if prefix in words or parts[-1] in words or any(p in words and len(p) > 1 for p in parts):
            return group
    return None


def column_role(name: Any) -> ColumnRole:
    """The :class:`ColumnRole` of a column name."""
    base, bracket = _clean(name)
    words = [w for w in _SPLIT.split(base) if w]
    if not words:
        return ColumnRole("other", None, None, base)
    unit_word = bracket if bracket is not None else None
    if words[0] in _TIME_WORDS or base in _TIME_WORDS or words[-1] == "stamp":
        unit = TIME_UNIT_WORDS.get(unit_word or "") or next(
            (TIME_UNIT_WORDS[w] for w in words[1:] if w in TIME_UNIT_WORDS), None
        )
        if base == "seconds_elapsed":
            unit = "s"
        return ColumnRole("time", None, unit, base)
    if any(w in _TEMPERATURE_WORDS for w in words):
        return ColumnRole("temperature", None, None, base)
    if words[-1] in _COUNTER_WORDS:
        return ColumnRole("counter", None, None, base)
    if base in _LABEL_WORDS:
        return ColumnRole("label", None, None, base)
    if any(w in _OTHER_WORDS for w in words[:-1]):
        return ColumnRole("other", None, None, base)
    axis = _axis_of(words)
    if axis is None and len(words) >= 2 and unit_word is None and words[-1] in _UNIT_WORDS:
        # the unit as the name's last word: mx_nT, acc_x_g, gx_dps
        axis, unit_word, words = _axis_of(words[:-1]), words[-1], words[:-1]
        base = "_".join(words)
    if axis is not None:
        group = _group_of(axis[0])
        if group is not None:
            unit = _unit_of(group, unit_word)
            return ColumnRole(group or "bare", axis[1], unit, base)
    return ColumnRole("other", None, None, base)


def _unit_of(group: str, word: str | None) -> str | None:
    """The unit ``word`` names for a sensor ``group``'s column ("mg" is milli-g for the
    accelerometer, milligauss for the magnetometer)."""
    if group in ("acc", ""):
        return DATA_UNIT_WORDS.get(word or "")
    if group == "mag":
        return MAG_UNIT_WORDS.get(word or "")
    return RATE_UNIT_WORDS.get(word or "")


#: Phone loggers' one-sensor files (Sensor Logger exports Gyroscope.csv, Magnetometer.csv, ... with
#: bare ``x y z`` columns): the sensor their bare axes belong to, by the file name's letters.
SENSOR_FILES = {
    "gyroscope": "gyro",
    "gyroscopeuncalibrated": "gyro",
    "magnetometer": "mag",
    "magnetometeruncalibrated": "mag",
}


#: Words of a file's name that say which sensor its bare or unnamed columns hold: imu_tk's
#: ``acc_data.txt`` and ``gyro_data.txt``, ``xsens_gyro.mat``, ``imu-mag.csv``.
SENSOR_WORDS = {
    "acc": "acc",
    "accel": "acc",
    "accelerometer": "acc",
    "gyr": "gyro",
    "gyro": "gyro",
    "gyroscope": "gyro",
    "mag": "mag",
    "magnetometer": "mag",
    "compass": "mag",
}


def bare_group(path: str | None) -> str:
    """The sensor ("acc", "gyro" or "mag") that bare ``x y z`` (or unnamed) columns of the file
    ``path`` hold: the one its name is (:data:`SENSOR_FILES`), else the one the words of its name
    say (:data:`SENSOR_WORDS`; words of two sensors say nothing), else the accelerometer.

    Examples
    --------
    >>> from beetlecal.logs.columns import bare_group
    >>> bare_group("session/Magnetometer.csv"), bare_group("GyroscopeUncalibrated.csv"), bare_group("log.csv")
    ('mag', 'gyro', 'acc')
    >>> bare_group("data2/gyro_data.txt"), bare_group("xsens_acc.mat"), bare_group("acc_gyro.csv")
    ('gyro', 'acc', 'acc')
    """
    named = SENSOR_FILES.get(file_letters(path))
    if named is not None:
        return named
    stem = os.path.splitext(os.path.basename(path or ""))[0].lower()
    said = {SENSOR_WORDS[w] for w in re.split(r"[^a-z]+", stem) if w in SENSOR_WORDS}
    return said.pop() if len(said) == 1 else "acc"


def file_letters(path: str | None) -> str:
    """The letters of a file's name, lower case, without its suffix: how an export's file is known
    (``Gyroscope Uncalibrated.csv`` and ``gyroscope_uncalibrated.csv`` alike).

    Examples
    --------
    >>> from beetlecal.logs.columns import file_letters
    >>> file_letters("run 3/Gyroscope Uncalibrated.csv"), file_letters("gyroscope_uncalibrated.csv")
    ('gyroscopeuncalibrated', 'gyroscopeuncalibrated')
    """
    return re.sub(r"[^a-z]", "", os.path.splitext(os.path.basename(path or ""))[0].lower())


def axis_groups(names: Sequence[Any], bare: str = "acc") -> dict[str, list[int]]:
    """{"acc" | "gyro" | "mag": [index of x, y, z]} for every group whose three axes are named
    exactly once. Bare ``x y z`` count as the ``bare`` sensor's (the accelerometer's unless a
    file's name says otherwise: :func:`bare_group`) when no column is named for it; among several
    accelerometer groups the one not called "linear" (gravity removed, as phyphox names it) is
    preferred."""
    roles = [column_role(n) for n in names]
    found: dict[str, list[int]] = {}
    for group in ("acc", "gyro", "mag", "bare"):
        cand = {}
        for prefix in sorted({r.base.rsplit(r.base[-1], 1)[0] for r in roles if r.kind == group}):
            idx = [i for i, r in enumerate(roles) if r.kind == group and r.base.rsplit(r.base[-1], 1)[0] == prefix]
            axes = sorted(a for i in idx if (a := roles[i].axis) is not None)
            if axes == [0, 1, 2]:
                cand[prefix] = sorted(idx, key=lambda i: roles[i].axis or 0)
        if cand:
            plain = [p for p in cand if "linear" not in p] or list(cand)
            found[group] = cand[plain[0]]
    if bare not in found and "bare" in found:
        found[bare] = found["bare"]
    found.pop("bare", None)
    return found
