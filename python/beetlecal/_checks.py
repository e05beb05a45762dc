"""The argument checks shared by every module of the package: one wording for every message
(``name: got X, expected Y``), so a user reads the same sentence whichever function refused.
Private; the public functions call these before they hand arrays to ``_core``."""

from __future__ import annotations

import errno
import math
import os
import secrets
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core


def _num(x: Any) -> str:
    """A number for an error message: as Python writes it, except that a float far from 1
    (1e300, 1e-300) is written as ``{:.6g}`` does rather than digit by digit."""
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isfinite(x) and x != 0.0 and not 1e-4 <= abs(x) < 1e16:
            return f"{x:.6g}"
        return repr(x)
    if isinstance(x, np.integer):
        return str(int(x))
    return repr(x)


def _brief(value: Any, limit: int = 60) -> str:
    """``repr(value)`` when it is short, otherwise the type's name: what a message shows of a
    value it could not use."""
    try:
        text = repr(value)
    except Exception:  # a broken __repr__ must not hide the real error
        text = ""
    return text if text and len(text) <= limit else type(value).__name__


def _real(value: Any, name: str, expected: str) -> float:
    """float(value), or a TypeError naming the argument when it is not a number (a string such
    as "9.8" is text and True a truth value, not numbers, though float() would take them)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}")
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}") from exc


#: The largest count the core takes (a signed 64-bit integer); beyond it a count overflows.
MAX_COUNT = 2**63 - 1


def _integer(value: Any, name: str, least: int, expected: str) -> int:
    """``int(value)`` for an integer (not a bool) in [``least``, MAX_COUNT]: otherwise TypeError
    (not an integer) or ValueError (out of range), both saying ``expected``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}")
    if value < least:
        raise ValueError(f"{name}: got {int(value)}, expected {expected}")
    if value > MAX_COUNT:
        digits = len(str(int(value)))
        shown = str(int(value)) if digits <= 30 else f"an integer of {digits} digits"
        raise ValueError(f"{name}: got {shown}, expected {expected} (at most 2**63 - 1)")
    return int(value)


def _seed(seed: int | None, name: str = "seed") -> int:
    """A 64-bit seed; None draws a fresh one from the OS."""
    if seed is None:
        return secrets.randbits(64)
    if isinstance(seed, (bool, np.bool_, float)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{name}: got {_brief(seed)}, expected None or an integer")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"{name}: got {_brief(int(seed))}, expected an integer in [0, 2**64)")
    return int(seed)


def _check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    """One of the strings ``choices`` (compared only as a string: an array or a number is not one)."""
    if not (isinstance(value, str) and value in choices):
        raise ValueError(f"{name}: got {_brief(value)}, expected one of {', '.join(map(repr, choices))}")
    return value


def _positive(value: Any, name: str, expected: str) -> float:
    """A finite real number > 0, the messages saying ``expected``."""
    v = _finite(value, name, expected)
    if not v > 0:
        raise ValueError(f"{name}: got {_num(value)}, expected {expected}")
    return v


def _g(g: float) -> float:
    """g as a float, checked by the core's one range (0, ``_core.MAX_GRAVITY``] and wording."""
    g = _real(g, "g", "a local gravity (a real number, m/s^2 or the unit of the data)")
    _core.check_g(g)
    return g


def _float_vector(value: ArrayLike, name: str, size: int | None = None) -> NDArray[np.float64]:
    try:
        array = np.array(value, dtype=np.float64)  # a copy: the caller's array is never touched
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {type(value).__name__}, expected a 1-D array of real numbers") from exc
    if array.ndim != 1:
        raise ValueError(f"{name}: got an array of shape {array.shape}, expected a 1-D array")
    if size is not None and array.shape[0] != size:
        raise ValueError(f"{name}: got {array.shape[0]} values, expected {size} (one per coordinate of x0)")
    return array


def _as_rows(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """``value`` as a C-ordered (n, 3) float64 array, for the core to read (never to write): such
    an array is borrowed, not copied; another dtype or order is converted once, in blocks of
    rows (between which Ctrl-C is seen); a list once. A single row (3,) is accepted as (1, 3)."""
    try:
        array = np.asarray(value) if isinstance(value, np.ndarray) else np.asarray(value, dtype=np.float64)
        if array.ndim == 1 and array.shape[0] == 3:
            array = array[None, :]
        if array.ndim != 2 or array.shape[1] != 3:
            raise ValueError(f"{name}: got an array of shape {array.shape}, expected shape (n, 3)")
        array = _c_float64(array)
    except TypeError as exc:
        raise TypeError(f"{name}: got {type(value).__name__}, expected an (n, 3) array of numbers") from exc
    except ValueError as exc:
        if str(exc).startswith(f"{name}: "):
            raise
        raise TypeError(f"{name}: got {type(value).__name__}, expected an (n, 3) array of numbers") from exc
    if array.shape[0] == 0:
        raise ValueError(f"{name}: got an empty array, expected at least one row")
    _check_finite_rows(array, name)
    return array


#: Rows converted or checked at once: a millisecond of work, so that Python sees a Ctrl-C
#: between two blocks of a 30-million-row array (one numpy call over all of it takes seconds).
_BLOCK_ROWS = 65_536


def _c_float64(array: np.ndarray) -> NDArray[np.float64]:
    """``array`` itself when it is C-ordered float64, else its C-ordered float64 copy made in
    blocks of rows (a ValueError or TypeError for what float64 cannot hold)."""
    if array.dtype == np.float64 and array.flags.c_contiguous:
        return array
    if array.dtype.kind not in "biuf":
        return np.ascontiguousarray(array, dtype=np.float64)  # strings, objects: numpy's refusal
    out = np.empty(array.shape, dtype=np.float64)
    for start in range(0, array.shape[0], _BLOCK_ROWS):
        out[start : start + _BLOCK_ROWS] = array[start : start + _BLOCK_ROWS]
    return out


def _has_non_finite(array: NDArray[np.float64]) -> bool:
    """Whether an array may hold a NaN or an infinity: a pass in blocks of rows with no
    temporary array (a block's sum is finite when every term is; True may also be an
    overflowing sum of finite terms, for an exact look to sort out)."""
    for start in range(0, array.shape[0], _BLOCK_ROWS):
        with np.errstate(over="ignore", invalid="ignore"):
            if not np.isfinite(np.add.reduce(array[start : start + _BLOCK_ROWS], axis=None)):
                return True
    return False


def _is_whole(array: NDArray[np.float64]) -> bool:
    """Whether every value is a whole number: a pass in blocks of rows (Ctrl-C is seen between
    two blocks, where ``np.all(x == np.round(x))`` over a log of 2e7 rows holds it for a second),
    ending at the first block with a fraction."""
    return all(
        np.array_equal(block, np.round(block))
        for block in (array[start : start + _BLOCK_ROWS] for start in range(0, array.shape[0], _BLOCK_ROWS))
    )


def _check_finite_rows(array: NDArray[np.float64], name: str) -> None:
    """Refuses a 2-D array with a NaN or an infinity, naming its first such row; the common
    case is :func:`_has_non_finite`'s pass with no temporary array."""
    if not _has_non_finite(array):
        return
    for start in range(0, array.shape[0], _BLOCK_ROWS):
        bad = ~np.isfinite(array[start : start + _BLOCK_ROWS])
        if bad.any():
            i = start + int(np.argwhere(bad)[0][0])
            raise ValueError(f"{name}: row {i} is {array[i].tolist()}, expected finite values")


def _frozen_array(a: Any, dtype: Any) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def _finite(value: Any, name: str, expected: str) -> float:
    """float(value) for a finite real number (not a bool): TypeError for what is not a number,
    ValueError for NaN and +-inf, both saying ``expected``."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}")
    v = _real(value, name, expected)
    if not math.isfinite(v):
        raise ValueError(f"{name}: got {_num(value)}, expected {expected}")
    return v


def _check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (>= 0 with ``allow_zero``)."""
    want = "a finite number >= 0" if allow_zero else "a finite number > 0"
    v = _finite(value, name, want)
    if not (v >= 0 if allow_zero else v > 0):
        raise ValueError(f"{name}: got {_num(value)}, expected {want}")
    return v


def _count_of(seconds: float, rate_hz: float, name: str, most: int) -> int:
    """round(seconds * rate_hz) samples, at most ``most`` (a duration so long that its count of
    samples overflows, or exceeds any log, is refused naming ``name``)."""
    count = seconds * rate_hz
    if not count <= most:
        raise ValueError(
            f"{name}: got {_num(seconds)} s ({_num(count)} samples at {_num(rate_hz)} Hz), "
            f"expected a duration of at most {most} samples"
        )
    return int(round(count))


def _positive_numbers(values: Any, name: str) -> list[float]:
    """A non-empty sequence of finite numbers > 0, as floats."""
    expected = "a non-empty sequence of finite numbers > 0"
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise TypeError(f"{name}: got {_brief(values)}, expected {expected}")
    numbers = [_finite(v, name, expected) for v in values]
    if not numbers or any(v <= 0 for v in numbers):
        raise ValueError(f"{name}: got {_brief(numbers)}, expected {expected}")
    return numbers


def _vector3(value: Any, name: str, expected: str) -> NDArray[np.float64]:
    """Three finite real numbers, as a float64 array."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}") from exc
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: got {_brief(value)}, expected {expected}")
    return array


def _missing_file(path: str, what: str) -> OSError | ValueError:
    """The error for a ``path`` that os.path.exists does not find: a ValueError naming a symbolic
    link loop or a link to nothing (which "not found" would hide), else FileNotFoundError."""
    if os.path.islink(path):
        try:
            os.stat(path)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                return ValueError(f"path: {path!r} is a loop of symbolic links, expected a path to the {what}")
            return ValueError(f"path: {path!r} is a symbolic link to {os.readlink(path)!r}, which does not exist")
    return FileNotFoundError(errno.ENOENT, f"{what} not found", path)
