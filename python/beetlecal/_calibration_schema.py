"""The saved calibration's JSON schema, checked whole before anything is built from it: every
key's type and range, with a ``ValueError`` naming the key (``g: got 'abc', expected ...``).
The text's size and nesting depth are capped before it is parsed. Private to
:meth:`AccelCalibration.from_json`."""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

import numpy as np

from . import _core
from ._checks import _brief, _missing_file
from .params import AccelParams

__all__ = ["FORMAT", "FORMATS", "MAX_DEPTH", "MAX_JSON_BYTES", "parse", "read_source", "units_for", "validate"]

#: The format written; the formats read (version 1 lacks the units and the log's diagnostics).
FORMAT = "beetlecal.AccelCalibration/2"
FORMATS = ("beetlecal.AccelCalibration/1", FORMAT)
#: Larger texts are refused before they are parsed.
MAX_JSON_BYTES: int = 64 * 2**20
#: Deeper nesting is refused before it is parsed (a calibration needs 3 levels).
MAX_DEPTH: int = 32
#: The units a calibration's input can be in ("pulses": calibrate_accelerometer's raw outputs),
#: the core's ``_core.INPUT_UNITS``.
INPUT_UNITS: tuple[str, ...] = tuple(_core.INPUT_UNITS)
_MODELS = (6, 9, 15)
_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"')


def units_for(input_unit: str) -> dict[str, str]:
    """The parameters' units when the raw data is in ``input_unit`` (Table 1 with "pulses" renamed)."""
    shown = f"({input_unit})" if "/" in input_unit else input_unit
    return {
        n: u.replace(_core.DEFAULT_INPUT_UNIT, shown)
        for n, u in zip(AccelParams.NAMES, AccelParams.UNITS, strict=False)
    }


def write_text(text: str, path: str | os.PathLike[str] | None) -> str:
    """``text``, written (UTF-8) to ``path`` too when given: what every ``to_json`` returns."""
    if path is not None:
        with open(os.fspath(path), "w", encoding="utf-8") as f:
            f.write(text)
    return text


def read_source(source: Any) -> str:
    """The JSON text of ``source``: a str that starts with ``{`` (after blanks) is JSON text; any
    other str, or an os.PathLike, is a path; bytes are UTF-8 JSON text."""
    if isinstance(source, (bytes, bytearray)):
        text = bytes(source).decode("utf-8", errors="replace")
    elif isinstance(source, str) and source.lstrip().startswith(("{", "[")):
        text = source
    elif isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        if os.path.isdir(path):
            raise ValueError(f"path: {path!r} is a directory, expected a calibration JSON file")
        if not os.path.exists(path):
            raise _missing_file(path, "calibration file")
        if not os.path.isfile(path):  # a FIFO's open() would wait for a writer forever
            raise ValueError(f"path: {path!r} is not a regular file (a FIFO or device?), expected a calibration JSON")
        if os.path.getsize(path) > MAX_JSON_BYTES:
            raise ValueError(f"path: {path!r} is larger than {MAX_JSON_BYTES} bytes, expected a calibration JSON")
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read(MAX_JSON_BYTES + 1)
    else:
        raise TypeError(f"source: got {type(source).__name__}, expected JSON text, a path or os.PathLike")
    if len(text) > MAX_JSON_BYTES:
        raise ValueError(f"source: got {len(text)} characters, expected at most {MAX_JSON_BYTES}")
    return text


def _depth(text: str) -> int:
    codes = np.frombuffer(_STRINGS.sub('""', text).encode("utf-8", errors="replace"), dtype=np.uint8)
    step = np.isin(codes, (ord("["), ord("{"))).astype(np.int64) - np.isin(codes, (ord("]"), ord("}")))
    return int(np.cumsum(step).max()) if step.size else 0


def _number(text: str) -> float:
    return float(text)  # 400 digits become inf, and the key's check names it


def parse(text: str) -> Any:
    """json.loads with the nesting capped and every integer over 18 digits read as a float."""
    depth = _depth(text)
    if depth > MAX_DEPTH:
        raise ValueError(f"source: got JSON nested {depth} levels deep, expected at most {MAX_DEPTH}")
    try:
        return json.loads(text, parse_int=lambda s: int(s) if len(s) <= 18 else _number(s))
    except json.JSONDecodeError as exc:
        raise ValueError(f"source: not valid JSON ({exc})") from None


def _fail(key: str, value: Any, expected: str) -> ValueError:
    return ValueError(f"{key}: got {_brief(value)}, expected {expected}")


def _real(d: dict, key: str, *, positive: bool = False, optional: bool = False) -> None:
    v = d.get(key)
    if v is None and optional:
        return
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and (not positive or v > 0)
    if not ok:
        raise _fail(
            key, v, ("None or " if optional else "") + ("a finite number > 0" if positive else "a finite number")
        )


def _reals(d: dict, key: str, size: int | None, *, nullable: bool = False) -> None:
    v = d.get(key)
    if not isinstance(v, list) or (size is not None and len(v) != size):
        raise _fail(key, v, f"a list of {size if size is not None else 'any number of'} numbers")
    for i, x in enumerate(v):
        if x is None and nullable:
            continue
        if not (isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)):
            raise _fail(f"{key}[{i}]", x, "a finite number" + (" or null" if nullable else ""))


def _choice(d: dict, key: str, choices: tuple) -> None:
    v = d.get(key)
    if isinstance(v, bool) or v not in choices or type(v) not in (type(c) for c in choices):
        raise _fail(key, v, f"one of {', '.join(map(repr, choices))}")


def _names(d: dict, key: str) -> None:
    v = d.get(key)
    if not isinstance(v, list) or any(n not in AccelParams.NAMES for n in v):
        raise _fail(key, v, "a list of parameter names")


def _params(d: dict, key: str) -> None:
    v = d.get(key)
    if not isinstance(v, dict):
        raise _fail(key, v, "an object of the 15 parameters")
    try:
        AccelParams.from_dict(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{key}: {exc}") from None


def _types(d: dict, spec: dict[str, type]) -> None:
    for key, kind in spec.items():
        v = d.get(key)
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise _fail(key, v, f"a {kind.__name__}")


def _core_keys(d: dict) -> None:
    _params(d, "params")
    _params(d, "preset")
    _real(d, "g", positive=True)
    _choice(d, "model", (None, *_MODELS))
    _choice(d, "loss", _core.LOSSES)
    _choice(d, "procedure", _core.PROCEDURES)
    _choice(d, "gauge", _core.GAUGES)
    std = d.get("std")
    if not isinstance(std, dict) or set(std) != set(AccelParams.NAMES):
        raise _fail("std", std, "an object with the 15 parameter names")
    for n in AccelParams.NAMES:
        _real(std, n, optional=True)
    cov = d.get("covariance")
    if not isinstance(cov, list) or len(cov) != 15:
        raise _fail("covariance", cov, "15 rows of 15 numbers")
    for i, row in enumerate(cov):
        _reals({f"covariance[{i}]": row}, f"covariance[{i}]", 15, nullable=True)
    _reals(d, "std_symmetric", 3, nullable=True)
    _reals(d, "invariants", 12)
    _reals(d, "std_invariants", 12, nullable=True)
    _reals(d, "residuals", None)
    _names(d, "free")
    _types(
        d,
        {
            "free_coordinates": int,
            "nfev": int,
            "nit": int,
            "noise_estimated": bool,
            "success": bool,
            "message": str,
            "history": list,
        },
    )
    for key in ("cost", "elapsed"):
        _real(d, key)
    _real(d, "noise", positive=True, optional=True)  # null: a fit through every position estimates none
    for i, h in enumerate(d["history"]):
        if not (isinstance(h, list) and len(h) == 2 and isinstance(h[0], str)):
            raise _fail(f"history[{i}]", h, "a [stage name, list of costs] pair")
        _reals({f"history[{i}]": h[1]}, f"history[{i}]", None, nullable=True)


def _log_keys(d: dict) -> None:
    _choice(d, "input_unit", INPUT_UNITS)
    if d.get("output_unit") != _core.OUTPUT_UNIT:
        raise _fail("output_unit", d.get("output_unit"), repr(_core.OUTPUT_UNIT))
    _choice(d, "requested_model", (None, *_MODELS))
    _names(d, "held")
    flagged = d.get("flagged")
    if not isinstance(flagged, list) or any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in flagged):
        raise _fail("flagged", flagged, "a list of interval indices")
    for key in ("noise_within", "noise_between", "chi2_dof"):
        _real(d, key, optional=True)
    _types(d, {"verdict": str})
    iv = d.get("intervals")
    if iv is not None:
        if not isinstance(iv, dict) or set(iv) != {"start", "stop", "counts"}:
            raise _fail("intervals", iv, "None or an object with start, stop and counts")
        for key in ("start", "stop", "counts"):
            _reals(iv, key, len(iv["start"]) if isinstance(iv["start"], list) else None)


def _robust_keys(d: dict) -> None:
    """The robust loss and its threshold: optional keys (files written before them have none)."""
    _choice(d, "robust", (None, *_core.ROBUST_LOSSES))
    _real(d, "robust_scale", positive=True, optional=True)
    if (d.get("robust") is None) != (d.get("robust_scale") is None):
        raise _fail("robust_scale", d.get("robust_scale"), "a threshold exactly when robust names a loss")


def validate(d: Any) -> dict[str, Any]:
    """The whole schema of a saved calibration, or a ValueError naming the first bad key."""
    if not isinstance(d, dict):
        # a ValueError like every other bad content of the text (issue 19 asks for one)
        raise ValueError(f"source: got a JSON {type(d).__name__}, expected a JSON object (a saved calibration)")  # noqa: TRY004
    if d.get("format") not in FORMATS:
        raise _fail("format", d.get("format"), f"one of {', '.join(map(repr, FORMATS))}")
    version2 = d["format"] == FORMAT
    required = [
        "params",
        "preset",
        "std",
        "covariance",
        "std_symmetric",
        "invariants",
        "std_invariants",
        "model",
        "free_coordinates",
        "free",
        "g",
        "loss",
        "procedure",
        "gauge",
        "cost",
        "residuals",
        "noise",
        "noise_estimated",
        "nfev",
        "nit",
        "history",
        "success",
        "message",
        "elapsed",
        "units",
    ]
    if version2:
        required += [
            "input_unit",
            "output_unit",
            "requested_model",
            "held",
            "flagged",
            "noise_within",
            "noise_between",
            "chi2_dof",
            "verdict",
            "intervals",
        ]
    missing = [k for k in required if k not in d]
    if missing:
        raise ValueError(f"{missing[0]}: missing, expected the keys {required} ({len(missing)} missing: {missing})")
    _core_keys(d)
    _robust_keys(d)
    if version2:
        _log_keys(d)
    unit = d.get("input_unit", _core.DEFAULT_INPUT_UNIT)
    if d["units"] != units_for(unit):
        raise _fail("units", d["units"], f"the units of a calibration of {unit} data: {units_for(unit)}")
    return d
