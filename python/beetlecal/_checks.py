"""The argument checks shared by every module of the package: one wording for every message
(``name: got X, expected Y``), so a user reads the same sentence whichever function refused.
Private; the public functions call these before they hand arrays to ``_core``."""

from __future__ import annotations

import math
import secrets
from typing import Any, Optional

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
    """float(value), or a TypeError naming the argument when it is not a number."""
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}") from exc


def _integer(value: Any, name: str, least: int, expected: str) -> int:
    """``int(value)`` for an integer (not a bool) >= ``least``: otherwise TypeError (not an
    integer) or ValueError (too small), both saying ``expected``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: got {_brief(value)}, expected {expected}")
    if value < least:
        raise ValueError(f"{name}: got {int(value)}, expected {expected}")
    return int(value)


def _seed(seed: Optional[int]) -> int:
    if seed is None:
        return secrets.randbits(64)
    if isinstance(seed, (bool, float)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed: got {seed!r}, expected None or an integer")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed: got {seed}, expected an integer in [0, 2**64)")
    return int(seed)


def _g(g: float) -> float:
    """g as a float, checked by the core's one range (0, ``_core.MAX_GRAVITY``] and wording."""
    g = _real(g, "g", "a local gravity (a real number, m/s^2 or the unit of the data)")
    _core.check_g(g)
    return g


def _float_vector(value: ArrayLike, name: str, size: Optional[int] = None) -> NDArray[np.float64]:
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
    """An (n, 3) float64 copy of ``value``; a single row (3,) is accepted as (1, 3)."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {type(value).__name__}, expected an (n, 3) array of numbers") from exc
    if array.ndim == 1 and array.shape[0] == 3:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name}: got an array of shape {array.shape}, expected shape (n, 3)")
    if array.shape[0] == 0:
        raise ValueError(f"{name}: got an empty array, expected at least one row")
    bad = ~np.isfinite(array)
    if bad.any():
        i = int(np.argwhere(bad)[0][0])
        raise ValueError(f"{name}: row {i} is {array[i].tolist()}, expected finite values")
    return array


def _frozen_array(a: Any, dtype: Any) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def _check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {value!r}") from None
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        want = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ValueError(f"{name}: expected {want}, got {value!r}")
    return v


