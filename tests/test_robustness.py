# mypy: disable-error-code="arg-type,return-value"
# (the cases below pass wrong types on purpose)
"""Robustness of the whole Python surface: every bad input is answered by a ValueError (or a
TypeError for a wrong type) whose message names the argument, what it got and what it expected;
every array layout and dtype is accepted and gives the float64 C-order result; the caller's
arrays are never modified; exceptions raised by user code reach the caller unchanged; a Rust
panic (``pyo3_runtime.PanicException``, a BaseException) never escapes; property tests
(hypothesis) over shapes, values and settings; results are bit-identical for a seed.

``python tests/test_robustness.py --table`` prints the table of bad inputs as markdown, with the
message each one gets today; ``--table --write`` puts it into docs/errors.md, which a test checks.
"""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
import tempfile
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import beetlecal as bc

from conftest import D24 as D
from conftest import THETA, G, P

N = bc.simulate_static(P, D, seed=1)  # the paper's 24 positions with 10 micro-g noise
BATCH = np.stack([N, bc.simulate_static(P, D, seed=2)])
# Degenerate designs, with the paper's noise (noise-free, the rank test sees them trivially):
# 24 positions all in the x-y plane, and the six faces (+-x, +-y, +-z) each repeated 4 times.
PLANE = np.array([[math.cos(t), math.sin(t), 0.0] for t in np.linspace(0.0, 2 * math.pi, 24, endpoint=False)])
FACES = np.repeat(np.vstack([np.eye(3), -np.eye(3)]), 4, axis=0)
N_PLANE = bc.simulate_static(P, PLANE, seed=3)
N_FACES = bc.simulate_static(P, FACES, seed=4)


def _static_log(rate: float = 100.0, seconds: float = 2.0, seed: int = 0) -> np.ndarray:
    """Six orientations held still for ``seconds`` each, in m/s^2 with 1e-3 noise."""
    rng = np.random.default_rng(seed)
    still = np.repeat(bc.positions(45.0)[::4] * G, int(rate * seconds), axis=0)
    return still + 1e-3 * rng.standard_normal(still.shape)


LOG = _static_log()


def sphere(x: np.ndarray) -> float:
    return float(np.dot(x, x))


def fast() -> bc.Bsas:
    return bc.Bsas(max_iter=5)


def cal(raw: Any, **kwargs: Any) -> bc.AccelCalibration:
    kwargs.setdefault("optimizer", fast())
    kwargs.setdefault("seed", 1)
    return bc.calibrate_accelerometer(raw, **kwargs)


def many(batch: Any, **kwargs: Any) -> list:
    kwargs.setdefault("optimizer", fast())
    if "seeds" not in kwargs:
        kwargs.setdefault("seed", 1)
    return bc.calibrate_many(batch, **kwargs)


def mini(fun: Any = sphere, x0: Any = (1.0, 2.0), opt: Any | None = None, **kwargs: Any) -> bc.OptimizeResult:
    return (opt if opt is not None else bc.Bsas(max_iter=5, seed=1)).minimize(fun, x0, **kwargs)


def nav(truth: Any = P, estimate: Any = None, **kwargs: Any) -> Any:
    kwargs.setdefault("hours", 0.05)
    return bc.static_navigation(truth, THETA * (1 + 1e-4) if estimate is None else estimate, **kwargs)


def with_value(a: np.ndarray, index: tuple, value: float) -> np.ndarray:
    b = np.array(a, dtype=float)
    b[index] = value
    return b


def theta_with(**values: float) -> np.ndarray:
    t = THETA.copy()
    for name, v in values.items():
        t[bc.AccelParams.NAMES.index(name)] = v
    return t


SINGULAR = np.r_[700.0, 700.0, 700.0, 0.0, 0.0, 0.0, [1.0] * 6, 0.0, 0.0, 0.0]  # Ta of ones

_LOG_DIR = tempfile.TemporaryDirectory(prefix="beetlecal-robustness-")
_GOOD_LOG_TEXT = "t,acc_x,acc_y,acc_z\n" + "".join(f"{0.01 * i:.2f},0.1,0.2,9.8\n" for i in range(50))


def log_file(name: str, text: str = _GOOD_LOG_TEXT) -> str:
    path = Path(_LOG_DIR.name) / name
    path.write_text(text)
    return str(path)


def frame(data: np.ndarray, columns: list[str]) -> Any:
    return pd.DataFrame(data, columns=columns)


_ISOLATED = """
import json, sys, warnings
warnings.simplefilter("ignore")
import numpy as np
import beetlecal as bc
N = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=1)
try:
    {call}
except BaseException as exc:
    print(json.dumps([type(exc).__name__, str(exc)]))
else:
    print("null")
"""


class Hung(Exception):
    """The call did not return: it hangs."""


def isolated(call: str, timeout: float = 20.0) -> None:
    """Runs ``call`` (Python source, with bc, np, sys and N defined) in a child process, so a
    call that hangs cannot hang the test run; re-raises what it raised (same type name and
    message), or Hung when it has not returned after ``timeout`` seconds."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", _ISOLATED.format(call=call)], capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        raise Hung(f"no answer within {timeout:g} s: the call hangs") from None
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise RuntimeError(f"the child failed (exit {done.returncode}): {done.stderr[-2000:]}")
    answer = json.loads(lines[-1])
    if answer is None:
        return
    name, message = answer
    known = {"ValueError": ValueError, "TypeError": TypeError, "InvalidArgumentError": bc.InvalidArgumentError}
    raise known.get(name, type(name, (Exception,), {}))(message)


class _Unconvertible:
    """An object numpy turns into an object array and float() refuses."""

    def __repr__(self) -> str:
        return "<unconvertible>"


# ------------------------------------------------------------------------------------------
# The table of bad inputs
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    function: str  # the public function, as a user writes it
    bad: str  # the bad input, in plain words
    call: Callable[[], Any]
    exc: type  # what it must raise
    match: str  # a regex (case-insensitive, re.search) the message must match

    @property
    def id(self) -> str:
        slug = re.sub(r"[^0-9A-Za-z]+", "-", f"{self.function} {self.bad}").strip("-")
        return slug[:90]


V, T = ValueError, TypeError
INF, NAN = math.inf, math.nan

CASES: list[Case] = [
    # --- optimizers: settings out of range or of the wrong type ----------------------------
    Case("bc.Bas", "step=nan", lambda: bc.Bas(step=NAN), V, r"^step: got nan, expected a finite number > 0"),
    Case("bc.Bas", "step=inf", lambda: bc.Bas(step=INF), V, r"^step: got inf, expected a finite number > 0"),
    Case("bc.Bas", "step=0", lambda: bc.Bas(step=0.0), V, r"^step: got 0, expected a finite number > 0"),
    Case("bc.Bas", "step=-1", lambda: bc.Bas(step=-1.0), V, r"^step: got -1, expected a finite number > 0"),
    Case("bc.Bas", "step='big' (a string)", lambda: bc.Bas(step="big"), T, r"^step: got 'big', expected a real number"),
    Case("bc.Bas", "antenna=0", lambda: bc.Bas(antenna=0.0), V, r"^antenna: got 0, expected a finite number > 0"),
    Case(
        "bc.Bas",
        "step_decay=1 (no decay)",
        lambda: bc.Bas(step_decay=1.0),
        V,
        r"^step_decay: got 1, expected a number in the open interval \(0, 1\)",
    ),
    Case("bc.Bas", "step_decay=0", lambda: bc.Bas(step_decay=0.0), V, r"^step_decay: got 0, expected .*\(0, 1\)"),
    Case(
        "bc.Bas",
        "antenna_decay=nan",
        lambda: bc.Bas(antenna_decay=NAN),
        V,
        r"^antenna_decay: got nan, expected .*\(0, 1\)",
    ),
    Case(
        "bc.Bas",
        "min_step=-1e-3",
        lambda: bc.Bas(min_step=-1e-3),
        V,
        r"^min_step: got -0.001, expected a finite number >= 0",
    ),
    Case(
        "bc.Bas",
        "min_antenna=inf",
        lambda: bc.Bas(min_antenna=INF),
        V,
        r"^min_antenna: got inf, expected a finite number >= 0",
    ),
    Case("bc.Bas", "max_iter=-1", lambda: bc.Bas(max_iter=-1), V, r"^max_iter: got -1, expected an integer >= 0"),
    Case(
        "bc.Bas", "max_iter=2.5 (a float)", lambda: bc.Bas(max_iter=2.5), T, r"^max_iter: got 2.5, expected an integer"
    ),
    Case(
        "bc.Bas",
        "max_iter=2**64 (does not fit 64 bits)",
        lambda: bc.Bas(max_iter=2**64),
        V,
        r"^max_iter: got 18446744073709551616, expected an integer",
    ),
    Case("bc.Bas", "seed=-1", lambda: bc.Bas(seed=-1), V, r"^seed: got -1, expected an integer in \[0, 2\*\*64\)"),
    Case(
        "bc.Bas",
        "seed=2**64",
        lambda: bc.Bas(seed=2**64),
        V,
        r"^seed: got 18446744073709551616, expected an integer in \[0, 2\*\*64\)",
    ),
    Case("bc.Bas", "seed=1.5", lambda: bc.Bas(seed=1.5), T, r"^seed: got 1.5, expected None or an integer"),
    Case("bc.Bsas", "beetles=0", lambda: bc.Bsas(beetles=0), V, r"^beetles: got 0, expected an integer >= 1"),
    Case(
        "bc.Bsas", "beetles=2.0 (a float)", lambda: bc.Bsas(beetles=2.0), T, r"^beetles: got 2.0, expected an integer"
    ),
    Case(
        "bc.Bsas",
        "beetles=2**62 (a swarm that cannot be allocated)",
        lambda: bc.Bsas(beetles=2**62, max_iter=1, seed=1).minimize(sphere, [1.0]),
        V,
        r"^beetles: got 4611686018427387904, expected an integer",
    ),
    Case("bc.Bsas", "p_pos=1.5", lambda: bc.Bsas(p_pos=1.5), V, r"^p_pos: got 1.5, expected a probability in \[0, 1\]"),
    Case("bc.Bsas", "p_pos=nan", lambda: bc.Bsas(p_pos=NAN), V, r"^p_pos: got nan, expected a probability in \[0, 1\]"),
    Case("bc.Bsas", "p_st=-0.1", lambda: bc.Bsas(p_st=-0.1), V, r"^p_st: got -0.1, expected a probability in \[0, 1\]"),
    Case("bc.Bsas", "n_st=-1", lambda: bc.Bsas(n_st=-1), V, r"^n_st: got -1, expected an integer >= 0"),
    Case(
        "bc.Bsas", "n_st=2**64", lambda: bc.Bsas(n_st=2**64), V, r"^n_st: got 18446744073709551616, expected an integer"
    ),
    # --- minimize ---------------------------------------------------------------------------
    Case(".minimize", "fun not callable", lambda: mini(fun=3), T, r"^fun: got int, expected a callable"),
    Case(
        ".minimize",
        "callback not callable",
        lambda: mini(callback=3),
        T,
        r"^callback: got int, expected a callable or None",
    ),
    Case(".minimize", "x0 empty", lambda: mini(x0=[]), V, r"^x0: got an empty array, expected at least one coordinate"),
    Case(".minimize", "x0 with NaN", lambda: mini(x0=[NAN, 1.0]), V, r"^x0\[0\]: got nan, expected a finite number"),
    Case(".minimize", "x0 with inf", lambda: mini(x0=[1.0, INF]), V, r"^x0\[1\]: got inf, expected a finite number"),
    Case(
        ".minimize",
        "x0 of shape (1, 2)",
        lambda: mini(x0=[[1.0, 2.0]]),
        V,
        r"^x0: got an array of shape \(1, 2\), expected a 1-D array",
    ),
    Case(".minimize", "x0 a scalar", lambda: mini(x0=1.0), V, r"^x0: got an array of shape \(\), expected a 1-D array"),
    Case(".minimize", "x0 a string", lambda: mini(x0="ab"), T, r"^x0: got str, expected a 1-D array of real numbers"),
    Case(
        ".minimize",
        "x0 huge, fun(x0) overflows to inf",
        lambda: mini(x0=[1e300]),
        V,
        r"^fun\(x0\): got inf, expected a finite value at the start point x0",
    ),
    Case(
        ".minimize",
        "fun returns NaN at x0",
        lambda: mini(fun=lambda x: NAN),
        V,
        r"^fun\(x0\): got nan, expected a finite value at the start point x0",
    ),
    Case(
        ".minimize",
        "fun returns a string",
        lambda: mini(fun=lambda x: "low"),
        V,
        r"^fun: returned 'low', expected a real number",
    ),
    Case(
        ".minimize",
        "fun returns None",
        lambda: mini(fun=lambda x: None),
        V,
        r"^fun: returned None, expected a real number",
    ),
    Case(
        ".minimize",
        "fun returns an array (not vectorized)",
        lambda: mini(fun=lambda x: x),
        V,
        r"^fun: returned array\(.*\), expected a real number",
    ),
    Case(
        ".minimize",
        "vectorized fun returns too many values",
        lambda: mini(fun=lambda X: np.zeros(X.shape[0] + 2), vectorized=True),
        V,
        r"^fun: with vectorized=True it returned 3 values for 1 points, expected shape \(1,\)",
    ),
    Case(
        ".minimize",
        "vectorized fun returns a scalar",
        lambda: mini(fun=lambda X: 1.0, vectorized=True),
        V,
        r"^fun: with vectorized=True it returned 1.0, expected an array of 1 values",
    ),
    Case(
        ".minimize",
        "vectorized fun returns shape (k, 1)",
        lambda: mini(fun=lambda X: np.zeros((X.shape[0], 1)), vectorized=True),
        V,
        r"^fun: with vectorized=True it returned .*, expected an array of 1 values",
    ),
    Case(
        ".minimize", "bounds=5 (not a pair)", lambda: mini(bounds=5), T, r"^bounds: got int, expected \(lower, upper\)"
    ),
    Case(
        ".minimize",
        "bounds with one item",
        lambda: mini(bounds=([0.0, 0.0],)),
        V,
        r"^bounds: got 1 items, expected \(lower, upper\)",
    ),
    Case(
        ".minimize",
        "bounds lower > upper",
        lambda: mini(bounds=([1.0, 0.0], [0.0, 1.0])),
        V,
        r"^bounds\[0\]: got lower 1 > upper 0, expected lower <= upper",
    ),
    Case(
        ".minimize",
        "bounds with NaN",
        lambda: mini(bounds=([NAN, 0.0], [1.0, 1.0])),
        V,
        r"^bounds\[0\]: got nan, expected numbers",
    ),
    Case(
        ".minimize",
        "bounds of the wrong size",
        lambda: mini(bounds=([0.0] * 3, [1.0] * 3)),
        V,
        r"^bounds lower: got 3 values, expected 2 \(one per coordinate of x0\)",
    ),
    Case(
        ".minimize", "scale 0", lambda: mini(scale=[0.0, 1.0]), V, r"^scale\[0\]: got 0, expected a finite number > 0"
    ),
    Case(
        ".minimize",
        "scale negative",
        lambda: mini(scale=[1.0, -1.0]),
        V,
        r"^scale\[1\]: got -1, expected a finite number > 0",
    ),
    Case(
        ".minimize",
        "scale NaN",
        lambda: mini(scale=[NAN, 1.0]),
        V,
        r"^scale\[0\]: got nan, expected a finite number > 0",
    ),
    Case(
        ".minimize",
        "scale of the wrong size",
        lambda: mini(scale=[1.0] * 3),
        V,
        r"^scale: got 3 values, expected 2 \(one per coordinate of x0\)",
    ),
    Case(".minimize", "target=nan", lambda: mini(target=NAN), V, r"^target: got nan, expected .*number"),
    Case(
        ".minimize",
        "target='low' (a string)",
        lambda: mini(target="low"),
        T,
        r"^target: got 'low', expected None or a real number",
    ),
    # --- AccelParams ------------------------------------------------------------------------
    Case(
        "bc.AccelParams",
        "scale with NaN",
        lambda: bc.AccelParams([NAN, 1, 1], [0, 0, 0]),
        V,
        r"^scale: got \[nan, 1.0, 1.0\], expected finite values",
    ),
    Case(
        "bc.AccelParams",
        "scale of 2 values",
        lambda: bc.AccelParams([1, 1], [0, 0, 0]),
        V,
        r"^scale: got 2 values, expected 3",
    ),
    Case(
        "bc.AccelParams",
        "scale a string",
        lambda: bc.AccelParams("abc", [0, 0, 0]),
        T,
        r"^scale: got 'abc', expected 3 real numbers",
    ),
    Case(
        "bc.AccelParams",
        "bias with inf",
        lambda: bc.AccelParams([1, 1, 1], [INF, 0, 0]),
        V,
        r"^bias: got \[inf, 0.0, 0.0\], expected finite values",
    ),
    Case(
        "bc.AccelParams",
        "misalignment of 5 values",
        lambda: bc.AccelParams([1, 1, 1], [0, 0, 0], [0] * 5),
        V,
        r"^misalignment: got 5 values, expected 6",
    ),
    Case(
        "bc.AccelParams",
        "nonlinear with 1e400 (inf)",
        lambda: bc.AccelParams([1, 1, 1], [0, 0, 0], nonlinear=[1e400, 0, 0]),
        V,
        r"^nonlinear: got \[inf, 0.0, 0.0\], expected finite values",
    ),
    Case(
        "bc.AccelParams",
        "a zero scale factor",
        lambda: bc.AccelParams([0, 700, 700], [0, 0, 0]),
        V,
        r"^scale: .*K_ax.*\b0\b.*expected non-zero",
    ),
    Case(
        "bc.AccelParams",
        "a singular Ta (all S = 1)",
        lambda: bc.AccelParams([700] * 3, [0] * 3, [1] * 6),
        V,
        r"^misalignment: got a matrix Ta with determinant .*expected an invertible Ta",
    ),
    Case(
        "AccelParams.from_array",
        "14 values",
        lambda: bc.AccelParams.from_array(np.zeros(14)),
        V,
        r"^theta: got 14 values, expected 15 in the order K_ax",
    ),
    Case(
        "AccelParams.from_array",
        "all NaN",
        lambda: bc.AccelParams.from_array(np.full(15, NAN)),
        V,
        r"^theta: scale: got \[nan.*expected finite values",
    ),
    Case(
        "AccelParams.from_array", "a string", lambda: bc.AccelParams.from_array("abc"), T, r"^theta: got .*expected 15"
    ),
    Case(
        "AccelParams.from_dict",
        "names missing",
        lambda: bc.AccelParams.from_dict({"K_ax": 1.0}),
        V,
        r"^params: missing \['K_ay'.*expected exactly the names",
    ),
    Case(
        "AccelParams.from_dict",
        "a list, not a mapping",
        lambda: bc.AccelParams.from_dict([1, 2]),
        T,
        r"^params: got list, expected a mapping",
    ),
    Case(
        "AccelParams.from_dict",
        "a value that is a string",
        lambda: bc.AccelParams.from_dict({**P.to_dict(), "K_ax": "big"}),
        T,
        r"K_ax: got 'big', expected a real number",
    ),
    Case(
        "AccelParams.forward",
        "A with NaN",
        lambda: P.forward([[NAN, 0, 0]]),
        V,
        r"^A: row 0 is \[nan, 0.0, 0.0\], expected finite values",
    ),
    Case(
        "AccelParams.forward",
        "A empty",
        lambda: P.forward(np.zeros((0, 3))),
        V,
        r"^A: got an empty array, expected at least one row",
    ),
    Case(
        "AccelParams.forward",
        "A of shape (4, 2)",
        lambda: P.forward(np.zeros((4, 2))),
        V,
        r"^A: got an array of shape \(4, 2\), expected shape \(n, 3\)",
    ),
    Case(
        "AccelParams.forward",
        "A of shape (1, 4, 3)",
        lambda: P.forward(np.zeros((1, 4, 3))),
        V,
        r"^A: got an array of shape \(1, 4, 3\), expected shape \(n, 3\)",
    ),
    Case(
        "AccelParams.forward",
        "A a string",
        lambda: P.forward("abc"),
        T,
        r"^A: got str, expected an \(n, 3\) array of numbers",
    ),
    Case(
        "AccelParams.forward",
        "A huge (1e200: the output overflows)",
        lambda: P.forward([[1e200, 0, 0]]),
        V,
        r"^A\b.*row 0.*expected",
    ),
    Case(
        "AccelParams.inverse",
        "N with NaN",
        lambda: P.inverse([[0, NAN, 0]]),
        V,
        r"^N: row 0 is \[0.0, nan, 0.0\], expected finite values",
    ),
    Case(
        "AccelParams.inverse",
        "N empty",
        lambda: P.inverse(np.zeros((0, 3))),
        V,
        r"^N: got an empty array, expected at least one row",
    ),
    Case(
        "AccelParams.inverse",
        "N huge (1e300: no specific force gives it)",
        lambda: P.inverse([[1e300] * 3]),
        V,
        r"^N\b.*row 0.*expected",
    ),
    Case(
        "AccelParams.isclose",
        "other not an AccelParams",
        lambda: P.isclose(3),
        T,
        r"^other: got int, expected an AccelParams",
    ),
    # --- positions ----------------------------------------------------------------------------
    Case(
        "bc.positions",
        "step_deg=0",
        lambda: bc.positions(0),
        V,
        r"^step_deg: got 0, expected a step in .*180\] degrees that divides 360",
    ),
    Case(
        "bc.positions",
        "step_deg=7 (does not divide 360)",
        lambda: bc.positions(7),
        V,
        r"^step_deg: got 7, expected .*divides 360",
    ),
    Case("bc.positions", "step_deg=nan", lambda: bc.positions(NAN), V, r"^step_deg: got nan, expected"),
    Case("bc.positions", "step_deg=-45", lambda: bc.positions(-45), V, r"^step_deg: got -45, expected"),
    Case(
        "bc.positions",
        "step_deg=1e-300 (an absurd number of positions)",
        lambda: bc.positions(1e-300),
        V,
        r"^step_deg: got 1e-300, expected",
    ),
    Case(
        "bc.positions",
        "step_deg='fine' (a string)",
        lambda: bc.positions("fine"),
        T,
        r"^step_deg: got 'fine', expected",
    ),
    # --- simulate_static ----------------------------------------------------------------------
    Case(
        "bc.simulate_static",
        "params of 14 values",
        lambda: bc.simulate_static(np.zeros(14), D),
        V,
        r"^params: got 14 values, expected an AccelParams or 15 values in Table 1 order",
    ),
    Case(
        "bc.simulate_static",
        "params with NaN",
        lambda: bc.simulate_static(theta_with(K_ax=NAN), D),
        V,
        r"^params: scale: got \[nan, .*\], expected finite values",
    ),
    Case(
        "bc.simulate_static",
        "params with a zero scale factor",
        lambda: bc.simulate_static(theta_with(K_ay=0.0), D),
        V,
        r"^params: scale: got K_ay = 0, expected non-zero scale factors",
    ),
    Case(
        "bc.simulate_static",
        "params with a singular Ta",
        lambda: bc.simulate_static(SINGULAR, D),
        V,
        r"^params: misalignment: got a matrix Ta with determinant .*expected an invertible Ta",
    ),
    Case(
        "bc.simulate_static",
        "params a string",
        lambda: bc.simulate_static("abc", D),
        T,
        r"^params: got .*expected an AccelParams or 15 values",
    ),
    Case(
        "bc.simulate_static",
        "directions with NaN",
        lambda: bc.simulate_static(P, [[NAN, 0, 1]]),
        V,
        r"^directions: row 0 is \[nan, 0.0, 1.0\], expected finite values",
    ),
    Case(
        "bc.simulate_static",
        "a zero direction",
        lambda: bc.simulate_static(P, [[0, 0, 1], [0, 0, 0]]),
        V,
        r"^directions\[1\]: got a zero vector, expected a direction",
    ),
    Case(
        "bc.simulate_static",
        "directions empty",
        lambda: bc.simulate_static(P, np.zeros((0, 3))),
        V,
        r"^directions: got an empty array, expected at least one row",
    ),
    Case(
        "bc.simulate_static",
        "directions of shape (5, 2)",
        lambda: bc.simulate_static(P, np.ones((5, 2))),
        V,
        r"^directions: got an array of shape \(5, 2\), expected shape \(n, 3\)",
    ),
    Case(
        "bc.simulate_static",
        "g=0",
        lambda: bc.simulate_static(P, D, g=0.0),
        V,
        r"^g: got 0(\.0)?, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.simulate_static",
        "g=-9.8",
        lambda: bc.simulate_static(P, D, g=-9.8),
        V,
        r"^g: got -9.8, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.simulate_static",
        "g=nan",
        lambda: bc.simulate_static(P, D, g=NAN),
        V,
        r"^g: got (nan|NaN), expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.simulate_static",
        "g=inf",
        lambda: bc.simulate_static(P, D, g=INF),
        V,
        r"^g: got inf, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.simulate_static",
        "g=1e300 (the output overflows)",
        lambda: bc.simulate_static(P, D, g=1e300),
        V,
        r"^g: got 1e\+?300, expected",
    ),
    Case(
        "bc.simulate_static", "g='a' (a string)", lambda: bc.simulate_static(P, D, g="a"), T, r"^g: got 'a', expected"
    ),
    Case(
        "bc.simulate_static",
        "noise=-1",
        lambda: bc.simulate_static(P, D, noise=-1.0),
        V,
        r"^noise: got -1, expected a finite noise >= 0",
    ),
    Case(
        "bc.simulate_static",
        "noise=nan",
        lambda: bc.simulate_static(P, D, noise=NAN),
        V,
        r"^noise: got nan, expected a finite noise >= 0",
    ),
    Case(
        "bc.simulate_static",
        "noise=1e300 (the output overflows)",
        lambda: bc.simulate_static(P, D, noise=1e300, seed=1),
        V,
        r"^(noise: got 1e\+?300, expected|g: got .*expected .*noise)",
    ),
    Case(
        "bc.simulate_static",
        "noise='a' (a string)",
        lambda: bc.simulate_static(P, D, noise="a"),
        T,
        r"^noise: got 'a', expected",
    ),
    Case(
        "bc.simulate_static",
        "samples=0",
        lambda: bc.simulate_static(P, D, samples=0),
        V,
        r"^samples: got 0, expected an integer >= 1",
    ),
    Case(
        "bc.simulate_static",
        "samples=1.5 (a float)",
        lambda: bc.simulate_static(P, D, samples=1.5),
        T,
        r"^samples: got 1.5, expected an integer",
    ),
    Case(
        "bc.simulate_static",
        "samples=2**70",
        lambda: bc.simulate_static(P, D, samples=2**70),
        V,
        r"^samples: got 1180591620717411303424, expected an integer",
    ),
    Case(
        "bc.simulate_static",
        "seed=-1",
        lambda: bc.simulate_static(P, D, seed=-1),
        V,
        r"^seed: got -1, expected an integer in \[0, 2\*\*64\)",
    ),
    # --- residuals, cost, jacobian ------------------------------------------------------------
    Case(
        "bc.residuals",
        "params a string",
        lambda: bc.residuals("abc", N),
        T,
        r"^params: got .*expected an AccelParams or 15 values",
    ),
    Case(
        "bc.residuals",
        "N all NaN",
        lambda: bc.residuals(P, np.full((3, 3), NAN)),
        V,
        r"^N: row 0 is \[nan, nan, nan\], expected finite values",
    ),
    Case(
        "bc.residuals",
        "N empty",
        lambda: bc.residuals(P, np.zeros((0, 3))),
        V,
        r"^N: got an empty array, expected at least one row",
    ),
    Case(
        "bc.residuals",
        "g=0",
        lambda: bc.residuals(P, N, 0.0),
        V,
        r"^g: got 0(\.0)?, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.residuals",
        "N huge (1e300: cannot be inverted)",
        lambda: bc.residuals(P, N * 1e300),
        V,
        r"^(N|raw)\b.*\b0\b.*expected",
    ),
    Case("bc.cost", "params of 14 values", lambda: bc.cost(np.zeros(14), N), V, r"^params: got 14 values, expected"),
    Case("bc.cost", "loss='l3'", lambda: bc.cost(P, N, loss="l3"), V, r"^loss: got 'l3', expected one of 'l1', 'l2'"),
    Case(
        "bc.cost", "g=-1", lambda: bc.cost(P, N, -1.0), V, r"^g: got -1(\.0)?, expected a local gravity in \(0, 1e6\]"
    ),
    Case(
        "bc.cost",
        "N with inf",
        lambda: bc.cost(P, with_value(N, (5, 2), INF)),
        V,
        r"^N: row 5 is \[.*inf\], expected finite values",
    ),
    Case(
        "bc.jacobian",
        "N of shape (2, 4)",
        lambda: bc.jacobian(P, np.ones((2, 4))),
        V,
        r"^N: got an array of shape \(2, 4\), expected shape \(n, 3\)",
    ),
    Case(
        "bc.jacobian",
        "g=nan",
        lambda: bc.jacobian(P, N, NAN),
        V,
        r"^g: got (nan|NaN), expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.jacobian",
        "a row of zero specific force",
        lambda: bc.jacobian(P, P.forward([[0.0, 0.0, 0.0]])),
        V,
        r"^(N|raw)\[0\]: got a row whose specific force is zero, expected rows measured under gravity",
    ),
    Case(
        "bc.jacobian",
        "N huge (1e300: cannot be inverted)",
        lambda: bc.jacobian(P, N * 1e300),
        V,
        r"^(N|raw)\b.*\b0\b.*expected",
    ),
    # --- observability ------------------------------------------------------------------------
    Case(
        "bc.observability",
        "kind='x'",
        lambda: bc.observability(P, D, kind="x"),
        V,
        r"^kind: got 'x', expected one of 'auto', 'directions', 'raw'",
    ),
    Case(
        "bc.observability",
        "noise=0",
        lambda: bc.observability(P, D, noise=0.0),
        V,
        r"^noise: got 0(\.0)?, expected a finite noise > 0",
    ),
    Case(
        "bc.observability",
        "noise=nan",
        lambda: bc.observability(P, D, noise=NAN),
        V,
        r"^noise: got nan, expected a finite noise > 0",
    ),
    Case(
        "bc.observability",
        "g=0",
        lambda: bc.observability(P, D, g=0.0),
        V,
        r"^g: got 0(\.0)?, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.observability",
        "g=1e300 (g times the directions overflows the model)",
        lambda: bc.observability(P, D, g=1e300),
        V,
        r"^g: got 1e\+?300, expected",
    ),
    Case(
        "bc.observability",
        "params of 14 values",
        lambda: bc.observability(np.zeros(14), D),
        V,
        r"^params: got 14 values, expected",
    ),
    Case(
        "bc.observability",
        "directions with NaN",
        lambda: bc.observability(P, with_value(D, (3, 0), NAN)),
        V,
        r"^directions_or_N: row 3 is \[nan, .*\], expected finite values",
    ),
    # --- calibrate_accelerometer --------------------------------------------------------------
    Case(
        "bc.calibrate_accelerometer",
        "raw with NaN",
        lambda: cal(with_value(N, (1, 2), NAN)),
        V,
        r"^raw: row 1 is \[.*nan\], expected finite values",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw with inf",
        lambda: cal(with_value(N, (0, 0), -INF)),
        V,
        r"^raw: row 0 is \[-inf, .*\], expected finite values",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw empty",
        lambda: cal(np.zeros((0, 3))),
        V,
        r"^raw: got an empty array, expected at least one row",
    ),
    Case("bc.calibrate_accelerometer", "raw of one row", lambda: cal(N[:1]), V, r"^raw: got .*expected"),
    Case(
        "bc.calibrate_accelerometer",
        "raw of one row, with a preset",
        lambda: cal(N[:1], preset=P),
        V,
        r"^raw: got 1 positions, expected at least 12 positions",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "11 positions (12 free parameters)",
        lambda: cal(N[:11]),
        V,
        r"^raw: got 11 positions, expected at least 12 positions for this model \(12 free parameters\)",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "loss l1 on 2 400 positions (the L1 polish's linear program holds 2 n^2 values)",
        lambda: cal(np.tile(N, (100, 1)), loss="l1"),
        V,
        r'^raw: got 2400 positions with loss "l1", expected at most 2048 positions for the L1 polish',
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw of shape (24, 2)",
        lambda: cal(N[:, :2]),
        V,
        r"^raw: got an array of shape \(24, 2\), expected shape \(n, 3\)",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw of shape (1, 24, 3)",
        lambda: cal(N[None]),
        V,
        r"^raw: got an array of shape \(1, 24, 3\), expected shape \(n, 3\)",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw a string",
        lambda: cal("abc"),
        T,
        r"^raw: got str, expected an \(n, 3\) array of numbers",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw a list of objects",
        lambda: cal([[_Unconvertible()] * 3] * 24),
        T,
        r"^raw: got list, expected",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "a DataFrame with two columns",
        lambda: cal(frame(N[:, :2], ["x", "y"])),
        V,
        r"^raw: got an array of shape \(24, 2\), expected shape \(n, 3\)",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "a DataFrame with a text column",
        lambda: cal(frame(N, ["x", "y", "z"]).assign(label="up")),
        T,
        r"^raw: got DataFrame, expected an \(n, 3\) array of numbers",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw all zeros",
        lambda: cal(np.zeros((24, 3))),
        V,
        r"^raw: got axis 0 constant over all positions, expected",
    ),
    Case(
        "bc.calibrate_accelerometer", "raw huge (1e300)", lambda: cal(N * 1e300), V, r"^raw(\[\d+\])?: got .*expected"
    ),
    Case(
        "bc.calibrate_accelerometer",
        "raw huge (1e300), with a preset",
        lambda: cal(N * 1e300, preset=P),
        V,
        r"^raw(\[\d+\])?: got .*expected",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "24 positions in one plane (noisy), with a preset",
        lambda: cal(N_PLANE, preset=P),
        V,
        r"^raw: got positions that leave .* unobservable, expected positions spread over the sphere",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "24 positions in one plane (noisy)",
        lambda: cal(N_PLANE),
        V,
        r"^raw: got .*expected",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "6 faces repeated 4 times (noisy), with a preset",
        lambda: cal(N_FACES, preset=P),
        V,
        r"^raw: got positions that leave .* unobservable, expected positions spread over the sphere",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "one position repeated 24 times",
        lambda: cal(np.repeat(N[:1], 24, axis=0)),
        V,
        r"^raw: got .*expected",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "one position repeated 24 times, with a preset",
        lambda: cal(np.repeat(N[:1], 24, axis=0), preset=P),
        V,
        r"^raw: got positions that leave .* unobservable",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "g=0",
        lambda: cal(N, g=0.0),
        V,
        r"^g: got 0(\.0)?, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "g=-9.8",
        lambda: cal(N, g=-9.8),
        V,
        r"^g: got -9.8, expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "g=nan",
        lambda: cal(N, g=NAN),
        V,
        r"^g: got (nan|NaN), expected a local gravity in \(0, 1e6\]",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "g=inf",
        lambda: cal(N, g=INF),
        V,
        r"^g: got inf, expected a local gravity in \(0, 1e6\]",
    ),
    Case("bc.calibrate_accelerometer", "g=1e300", lambda: cal(N, g=1e300), V, r"^(g|raw)\b.*got .*expected"),
    Case(
        "bc.calibrate_accelerometer",
        "g=1.8e308 (the largest float), with a preset",
        lambda: isolated(
            "bc.calibrate_accelerometer(N, g=sys.float_info.max, preset=bc.PAPER_TRUE_PARAMS, "
            "optimizer=bc.Bsas(max_iter=5), seed=1)"
        ),
        V,
        r"^g: got .*expected",
    ),
    Case("bc.calibrate_accelerometer", "g='a' (a string)", lambda: cal(N, g="a"), T, r"^g: got 'a', expected"),
    Case(
        "bc.calibrate_accelerometer",
        "preset with a zero scale factor",
        lambda: cal(N, preset=theta_with(K_ax=0.0)),
        V,
        r"^preset: .*K_ax.*\b0\b.*expected non-zero",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "preset all NaN",
        lambda: cal(N, preset=np.full(15, NAN)),
        V,
        r"^preset: scale: got \[nan.*expected finite values",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "preset of 14 values",
        lambda: cal(N, preset=np.zeros(14)),
        V,
        r"^preset: got 14 values, expected an AccelParams or 15 values",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "preset a string",
        lambda: cal(N, preset="abc"),
        T,
        r"^preset: got .*expected an AccelParams or 15 values",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "preset with a singular Ta",
        lambda: cal(N, preset=SINGULAR),
        V,
        r"^preset: misalignment: .*determinant.*expected an invertible Ta",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "loss='l3'",
        lambda: cal(N, loss="l3"),
        V,
        r"^loss: got 'l3', expected one of 'l1', 'l2'",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "procedure='fast'",
        lambda: cal(N, procedure="fast"),
        V,
        r"^procedure: got 'fast', expected one of 'joint', 'staged'",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "gauge='none'",
        lambda: cal(N, gauge="none"),
        V,
        r"^gauge: got 'none', expected one of 'preset', 'triangular', 'free'",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "fix=['K_q'] (unknown name)",
        lambda: cal(N, fix=["K_q"]),
        V,
        r"^fix: got unknown name 'K_q', expected names among K_ax",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "fix every parameter",
        lambda: cal(N, fix=list(bc.AccelParams.NAMES)),
        V,
        r"^fix: got every parameter held, expected at least one free parameter",
    ),
    Case("bc.calibrate_accelerometer", "fix=3 (not names)", lambda: cal(N, fix=3), T, r"^fix: got int, expected"),
    Case(
        "bc.calibrate_accelerometer",
        "optimizer='bsas' (a string)",
        lambda: cal(N, optimizer="bsas"),
        T,
        r"^optimizer: got str, expected a Bas or Bsas instance",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "rounds=0",
        lambda: cal(N, rounds=0),
        V,
        r"^rounds: got 0, expected None or an integer >= 1",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "rounds=1.5 (a float)",
        lambda: cal(N, rounds=1.5),
        T,
        r"^rounds: got 1.5, expected None or an integer",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "robust='tukey' (unknown loss)",
        lambda: cal(N, robust="tukey"),
        V,
        r"^robust: got 'tukey', expected one of 'huber', 'soft_l1', 'cauchy'",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "robust_scale=0",
        lambda: cal(N, robust="huber", robust_scale=0.0),
        V,
        r"^robust_scale: got 0.0, expected None or a finite scale > 0",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "robust_scale=nan",
        lambda: cal(N, robust="huber", robust_scale=NAN),
        V,
        r"^robust_scale: got nan, expected None or a finite scale > 0",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "robust='huber' with loss='l1'",
        lambda: cal(N, robust="huber", loss="l1"),
        V,
        r"^robust: got \"huber\" with loss=\"l1\" or polish=False, expected None, or a robust loss with",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "noise=0",
        lambda: cal(N, noise=0.0),
        V,
        r"^noise: got 0(\.0)?, expected None or a finite noise > 0",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "noise=-1",
        lambda: cal(N, noise=-1.0),
        V,
        r"^noise: got -1(\.0)?, expected None or a finite noise > 0",
    ),
    Case(
        "bc.calibrate_accelerometer", "noise='a' (a string)", lambda: cal(N, noise="a"), T, r"^noise: got 'a', expected"
    ),
    Case(
        "bc.calibrate_accelerometer",
        "seed=-1",
        lambda: cal(N, seed=-1),
        V,
        r"^seed: got -1, expected an integer in \[0, 2\*\*64\)",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "seed=1.5",
        lambda: cal(N, seed=1.5),
        T,
        r"^seed: got 1.5, expected None or an integer",
    ),
    Case(
        "bc.calibrate_accelerometer",
        "callback not callable",
        lambda: cal(N, callback=3),
        T,
        r"^callback: got int, expected a callable or None",
    ),
    # --- calibrate_many -----------------------------------------------------------------------
    Case(
        "bc.calibrate_many",
        "raw_batch of shape (24, 3)",
        lambda: many(N),
        V,
        r"^raw_batch: got shape \(24, 3\), expected \(b, n, 3\)",
    ),
    Case(
        "bc.calibrate_many",
        "raw_batch with no rows",
        lambda: many(np.zeros((2, 0, 3))),
        V,
        r"^raw_batch: got shape \(2, 0, 3\), expected \(b, n, 3\) with n >= 1",
    ),
    Case(
        "bc.calibrate_many",
        "raw_batch with NaN",
        lambda: many(with_value(BATCH, (1, 3, 0), NAN)),
        V,
        r"^raw_batch: data set 1, row 3 is \[nan, .*\], expected finite values",
    ),
    Case(
        "bc.calibrate_many",
        "raw_batch a string",
        lambda: many("abc"),
        T,
        r"^raw_batch: got str, expected a \(b, n, 3\) array",
    ),
    Case(
        "bc.calibrate_many",
        "seeds of the wrong length",
        lambda: many(BATCH, seeds=[1]),
        V,
        r"^seeds: got 1 seeds, expected one per data set \(2\)",
    ),
    Case(
        "bc.calibrate_many",
        "a negative seed in seeds",
        lambda: many(BATCH, seeds=[1, -1]),
        V,
        r"^seeds?(\[1\])?: got -1, expected",
    ),
    Case(
        "bc.calibrate_many",
        "workers=0",
        lambda: many(BATCH, workers=0),
        V,
        r"^workers: got 0, expected None or an integer >= 1",
    ),
    Case(
        "bc.calibrate_many",
        "workers=1.5 (a float)",
        lambda: many(BATCH, workers=1.5),
        T,
        r"^workers: got 1.5, expected None or an integer",
    ),
    Case("bc.calibrate_many", "callback given", lambda: many(BATCH, callback=print), T, r"callback is not supported"),
    Case(
        "bc.calibrate_many",
        "an unknown keyword",
        lambda: many(BATCH, tolerance=1),
        T,
        r"unexpected keyword\(s\) \['tolerance'\]",
    ),
    Case(
        "bc.calibrate_many",
        "one data set with a constant axis",
        lambda: many(np.stack([N, N[:, [0, 0, 0]] * [1, 1, 0]])),
        V,
        r"^data set 1: raw: got .*expected",
    ),
    Case(
        "bc.calibrate_many",
        "g=0",
        lambda: many(BATCH, g=0.0),
        V,
        r"^g: got 0(\.0)?, expected a local gravity in \(0, 1e6\]",
    ),
    # --- detect_static ------------------------------------------------------------------------
    Case(
        "bc.detect_static",
        "rate_hz missing",
        lambda: bc.detect_static(LOG),
        V,
        r"^rate_hz: expected the sampling rate in Hz \(> 0\), got None",
    ),
    Case(
        "bc.detect_static",
        "rate_hz=0",
        lambda: bc.detect_static(LOG, 0),
        V,
        r"^rate_hz: got 0, expected a finite number > 0",
    ),
    Case(
        "bc.detect_static",
        "rate_hz=nan",
        lambda: bc.detect_static(LOG, NAN),
        V,
        r"^rate_hz: got nan, expected a finite number > 0",
    ),
    Case(
        "bc.detect_static",
        "rate_hz='fast' (a string)",
        lambda: bc.detect_static(LOG, "fast"),
        T,
        r"^rate_hz: got 'fast', expected a finite number > 0",
    ),
    Case(
        "bc.detect_static",
        "samples with NaN",
        lambda: bc.detect_static(with_value(LOG, (7, 1), NAN), 100),
        V,
        r"^samples: expected finite values, got 1 row\(s\) with NaN or inf \(first at index 7\)",
    ),
    Case(
        "bc.detect_static",
        "samples empty",
        lambda: bc.detect_static(np.zeros((0, 3)), 100),
        V,
        r"^samples: expected at least one window of 100 samples .*got 0",
    ),
    Case(
        "bc.detect_static",
        "samples of one row",
        lambda: bc.detect_static(LOG[:1], 100),
        V,
        r"^samples: expected at least one window .*got 1",
    ),
    Case(
        "bc.detect_static",
        "samples of shape (n, 2)",
        lambda: bc.detect_static(LOG[:, :2], 100),
        V,
        r"^samples: expected shape \(n, 3\), got shape \(1200, 2\)",
    ),
    Case(
        "bc.detect_static",
        "samples axis-major (3, n)",
        lambda: bc.detect_static(LOG.T, 100),
        V,
        r"^samples: expected shape \(n, 3\), got shape \(3, 1200\); it looks axis-major",
    ),
    Case(
        "bc.detect_static",
        "samples strings",
        lambda: bc.detect_static([["a", "b", "c"]] * 200, 100),
        T,
        r"^samples: expected an \(n, 3\) array of numbers, got",
    ),
    Case(
        "bc.detect_static",
        "samples huge (1e300)",
        lambda: bc.detect_static(LOG * 1e300, 100),
        V,
        r"^samples: expected .*got",
    ),
    Case(
        "bc.detect_static",
        "window_s=0",
        lambda: bc.detect_static(LOG, 100, window_s=0),
        V,
        r"^window_s: got 0, expected a finite number > 0",
    ),
    Case(
        "bc.detect_static",
        "threshold=-1",
        lambda: bc.detect_static(LOG, 100, threshold=-1),
        V,
        r"^threshold: got -1, expected a finite number > 0",
    ),
    Case(
        "bc.detect_static",
        "threshold=nan",
        lambda: bc.detect_static(LOG, 100, threshold=NAN),
        V,
        r"^threshold: got nan, expected a finite number > 0",
    ),
    Case(
        "bc.detect_static",
        "min_duration_s=-1",
        lambda: bc.detect_static(LOG, 100, min_duration_s=-1),
        V,
        r"^min_duration_s: got -1, expected a finite number >= 0",
    ),
    Case(
        "bc.detect_static",
        "init_s longer than the log",
        lambda: bc.detect_static(LOG, 100, init_s=1e6),
        V,
        r"^init_s: expected a still period of 2\.\.1200 samples .*got 1000000.0 s",
    ),
    Case(
        "bc.detect_static",
        "multiples empty",
        lambda: bc.detect_static(LOG, 100, multiples=[]),
        V,
        r"^multiples: got \[\], expected a non-empty sequence of finite numbers > 0",
    ),
    Case(
        "bc.detect_static",
        "multiples negative",
        lambda: bc.detect_static(LOG, 100, multiples=[-1]),
        V,
        r"^multiples: got \[-1\.0\], expected a non-empty sequence",
    ),
    Case(
        "bc.detect_static",
        "score not callable",
        lambda: bc.detect_static(LOG, 100, score=3),
        T,
        r"^score: .*callable.*got|^score: got int, expected a callable",
    ),
    Case(
        "bc.detect_static",
        "score returns a string",
        lambda: bc.detect_static(LOG, 100, score=lambda iv: "good"),
        V,
        r"^score: .*'good'.*(expected|real number)",
    ),
    Case(
        "bc.detect_static",
        "a DataFrame with only two acceleration columns",
        lambda: bc.detect_static(frame(LOG[:, :2], ["acc_x", "acc_y"]), 100),
        V,
        r"^samples: a DataFrame needs acc_x/acc_y/acc_z .*got columns \['acc_x', 'acc_y'\]",
    ),
    Case(
        "bc.detect_static",
        "a DataFrame with a text column",
        lambda: bc.detect_static(frame(LOG, ["acc_x", "acc_y", "acc_z"]).assign(acc_z="x"), 100),
        V,
        r"^samples: DataFrame columns \['acc_x', 'acc_y', 'acc_z'\] cannot be read as float64",
    ),
    Case(
        "bc.detect_static",
        "a DataFrame with NaN",
        lambda: bc.detect_static(frame(with_value(LOG, (3, 2), NAN), ["ax", "ay", "az"]), 100),
        V,
        r"^samples: expected finite values, got 1 row",
    ),
    # --- load_log -----------------------------------------------------------------------------
    Case(
        "bc.load_log",
        "a file that does not exist",
        lambda: bc.load_log(Path(_LOG_DIR.name) / "missing.csv"),
        FileNotFoundError,
        r"accelerometer log not found",
    ),
    Case("bc.load_log", "path=3 (not a path)", lambda: bc.load_log(3), T, r"^path: (got|expected).*(got|expected)"),
    Case(
        "bc.load_log",
        "an empty file",
        lambda: bc.load_log(log_file("empty.csv", "")),
        V,
        r"^path: .* holds no data lines",
    ),
    Case(
        "bc.load_log",
        "a header and no data",
        lambda: bc.load_log(log_file("header.csv", "t,acc_x,acc_y,acc_z\n")),
        V,
        r"^path: .* has a header line but no data lines",
    ),
    Case(
        "bc.load_log",
        "a NaN in an acceleration column",
        lambda: bc.load_log(log_file("nan.csv", "t,acc_x,acc_y,acc_z\n0,1,2,nan\n0.01,1,2,3\n")),
        V,
        r"^path: 1 row\(s\) of the acceleration columns .* are empty or not finite",
    ),
    Case(
        "bc.load_log",
        "only two acceleration columns",
        lambda: bc.load_log(log_file("two.csv", "t,acc_x,acc_y\n0,1,2\n0.01,1,2\n")),
        V,
        r"^columns: could not find three acceleration columns",
    ),
    Case(
        "bc.load_log",
        "columns naming missing columns",
        lambda: bc.load_log(log_file("good.csv"), columns=["a", "b", "c"]),
        V,
        r"^columns: no column named 'a'; the file has columns",
    ),
    Case(
        "bc.load_log",
        "columns of two names",
        lambda: bc.load_log(log_file("good.csv"), columns=["acc_x", "acc_y"]),
        V,
        r"^columns: expected three column names or indices, got",
    ),
    Case(
        "bc.load_log",
        "a column index out of range",
        lambda: bc.load_log(log_file("good.csv"), columns=[1, 2, 9]),
        V,
        r"^columns: column index 9 out of range",
    ),
    Case(
        "bc.load_log",
        "rate_hz=0",
        lambda: bc.load_log(log_file("good.csv"), rate_hz=0),
        V,
        r"^rate_hz: got 0, expected a finite number > 0",
    ),
    Case(
        "bc.load_log",
        "delimiter=',,'",
        lambda: bc.load_log(log_file("good.csv"), delimiter=",,"),
        V,
        r"^delimiter: expected a single character or None, got ',,'",
    ),
    Case(
        "bc.load_log",
        "time_column naming a missing column",
        lambda: bc.load_log(log_file("good.csv"), time_column="zz"),
        V,
        r"^time_column: no column named 'zz'",
    ),
    Case(
        "bc.load_log",
        "no time column and no rate",
        lambda: bc.load_log(log_file("norate.csv", "acc_x,acc_y,acc_z\n1,2,3\n1,2,3\n")),
        V,
        r"^rate_hz: .* has no time column .* must be given",
    ),
    Case(
        "bc.load_log",
        "a constant time column",
        lambda: bc.load_log(log_file("const.csv", "t,acc_x,acc_y,acc_z\n0,1,2,3\n0,1,2,3\n")),
        V,
        r"^time_column: column 't' gives no positive time step",
    ),
    # --- static_navigation ----------------------------------------------------------------------
    Case(
        "bc.static_navigation",
        "truth of 14 values",
        lambda: nav(truth=np.zeros(14)),
        V,
        r"^truth: got 14 values, expected .*15 values",
    ),
    Case(
        "bc.static_navigation",
        "truth all NaN",
        lambda: nav(truth=np.full(15, NAN)),
        V,
        r"^truth: scale: got \[nan, nan, nan\], expected finite values",
    ),
    Case("bc.static_navigation", "truth a string", lambda: nav(truth="abc"), T, r"^truth: got 'abc', expected"),
    Case(
        "bc.static_navigation",
        "truth with a zero scale factor",
        lambda: nav(truth=theta_with(K_ax=0.0)),
        V,
        r"^truth: scale: got K_ax = 0, expected non-zero scale factors",
    ),
    Case(
        "bc.static_navigation",
        "estimate with a zero scale factor",
        lambda: nav(estimate=theta_with(K_az=0.0)),
        V,
        r"^estimate: scale: got K_az = 0, expected non-zero scale factors",
    ),
    Case(
        "bc.static_navigation",
        "estimate huge (1e300 times Table 1)",
        lambda: nav(estimate=THETA * 1e300),
        V,
        r"^estimate\b.*got",
    ),
    Case(
        "bc.static_navigation",
        "hours=0",
        lambda: nav(hours=0),
        V,
        r"^hours: got 0, expected a finite number of hours > 0",
    ),
    Case(
        "bc.static_navigation",
        "hours=nan",
        lambda: nav(hours=NAN),
        V,
        r"^hours: got nan, expected a finite number of hours > 0",
    ),
    Case(
        "bc.static_navigation",
        "hours=1e300",
        lambda: nav(hours=1e300),
        V,
        r"^hours: got 1e\+300 \(hours / dt = 3\.6e\+303 steps at dt=1\.0\), expected at most",
    ),
    Case(
        "bc.static_navigation", "hours='long' (a string)", lambda: nav(hours="long"), T, r"^hours: got 'long', expected"
    ),
    Case(
        "bc.static_navigation",
        "dt=0",
        lambda: nav(dt=0),
        V,
        r"^dt: got 0, expected a finite step in seconds with 0 < dt < 60",
    ),
    Case(
        "bc.static_navigation",
        "latitude=90",
        lambda: nav(latitude=90),
        V,
        r"^latitude: got 90, expected a latitude in degrees in \(-90, 90\)",
    ),
    Case(
        "bc.static_navigation",
        "attitude of 2 values",
        lambda: nav(attitude=(0, 0)),
        V,
        r"^attitude: got \(0, 0\), expected 3 finite numbers",
    ),
    Case(
        "bc.static_navigation",
        "gyro_bias with NaN",
        lambda: nav(gyro_bias=(NAN, 0, 0)),
        V,
        r"^gyro_bias: got \(nan, 0, 0\), expected 3 finite numbers",
    ),
    Case(
        "bc.static_navigation",
        "g=0",
        lambda: nav(g=0),
        V,
        r"^g: got 0, expected a finite gravity magnitude > 0 in m/s\^2",
    ),
    Case(
        "bc.static_navigation",
        "g=-9.8",
        lambda: nav(g=-9.8),
        V,
        r"^g: got -9.8, expected a finite gravity magnitude > 0 in m/s\^2",
    ),
    Case(
        "bc.static_navigation",
        "aligned='x'",
        lambda: nav(aligned="x"),
        V,
        r"^aligned: got 'x', expected False/'none', True/'level' or 'gyrocompass'",
    ),
]


def _run(case: Case) -> BaseException | None:
    """Calls the case, returns what it raised (None when it was accepted)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with np.errstate(all="ignore"):
            try:
                case.call()
            except pytest.skip.Exception:
                raise
            except BaseException as exc:  # PanicException derives from BaseException
                if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                    raise
                return exc
    return None


def _is_panic(exc: BaseException) -> bool:
    return type(exc).__name__ == "PanicException"


def _verdict(case: Case, exc: BaseException | None) -> str | None:
    """None when the case behaves; otherwise what is wrong."""
    if exc is None:
        return "accepted the bad input without an error"
    if _is_panic(exc):
        return f"a Rust panic escaped (pyo3_runtime.PanicException: {exc})"
    if not isinstance(exc, case.exc):
        return f"raised {type(exc).__name__} ({exc}), expected {case.exc.__name__}"
    if not re.search(case.match, str(exc), re.IGNORECASE | re.DOTALL):
        return f"message {str(exc)!r} does not match /{case.match}/"
    return None


def test_case_ids_are_unique() -> None:
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids)), sorted(i for i in ids if ids.count(i) > 1)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_answered_clearly(case: Case) -> None:
    problem = _verdict(case, _run(case))
    assert problem is None, f"{case.function} with {case.bad}: {problem}"


# ------------------------------------------------------------------------------------------
# Every layout and dtype is accepted and gives the float64 C-order result; inputs untouched
# ------------------------------------------------------------------------------------------


def _strided(x: np.ndarray) -> np.ndarray:
    """A non-contiguous view with the values of x (every other element of the last axis)."""
    big = np.zeros(x.shape[:-1] + (2 * x.shape[-1],))
    big[..., ::2] = x
    return big[..., ::2]


def _reversed(x: np.ndarray) -> np.ndarray:
    """A view with negative strides holding the values of x."""
    index = tuple(slice(None, None, -1) for _ in range(x.ndim))
    return np.ascontiguousarray(x[index])[index]


def _readonly(x: np.ndarray) -> np.ndarray:
    y = x.copy()
    y.setflags(write=False)
    return y


# layout name -> (converted input, the float64 C-order array with the same values)
LAYOUTS: dict[str, Callable[[np.ndarray], tuple[Any, np.ndarray]]] = {
    "int64": lambda x: (np.round(x).astype(np.int64), np.round(x)),
    "int32": lambda x: (np.round(x).astype(np.int32), np.round(x)),
    "float32": lambda x: (x.astype(np.float32), x.astype(np.float32).astype(np.float64)),
    "big-endian": lambda x: (x.astype(">f8"), x),
    "fortran": lambda x: (np.asfortranarray(x), x),
    "strided": lambda x: (_strided(x), x),
    "negative-strides": lambda x: (_reversed(x), x),
    "read-only": lambda x: (_readonly(x), x),
    "list": lambda x: (x.tolist(), x),
    "dataframe": lambda x: (pd.DataFrame(x), x),
}


def _cal_summary(c: bc.AccelCalibration) -> tuple:
    return (c.x, c.cost, c.residuals, c.nfev, c.std)


# target name -> (base float64 array, call(array) -> comparable summary)
TARGETS: dict[str, tuple[np.ndarray, Callable[[Any], Any]]] = {
    "AccelParams.forward(A)": (G * D * 1.5, lambda a: P.forward(a)),
    "AccelParams.inverse(N)": (N, lambda n: P.inverse(n)),
    "AccelParams.from_array(theta)": (THETA * 10, lambda t: bc.AccelParams.from_array(t).to_array()),
    "residuals(params, N)": (N, lambda n: bc.residuals(P, n)),
    "residuals(params=theta, N)": (THETA, lambda t: bc.residuals(t, N)),
    "cost(params, N, l1)": (N, lambda n: bc.cost(P, n, loss="l1")),
    "cost(params, N, l2)": (N, lambda n: bc.cost(P, n, loss="l2")),
    "jacobian(params, N)": (N, lambda n: bc.jacobian(P, n)),
    "simulate_static(params, directions)": (D * 2, lambda d: bc.simulate_static(P, d, seed=7)),
    "simulate_static(params=theta, ...)": (THETA, lambda t: bc.simulate_static(t, D, seed=7)),
    "observability(params, N)": (
        N,
        lambda n: (lambda o: (o.jacobian, o.singular_values, o.rank))(bc.observability(P, n, kind="raw")),
    ),
    "calibrate_accelerometer(raw)": (N, lambda r: _cal_summary(cal(r))),
    "calibrate_accelerometer(preset=theta)": (THETA, lambda t: _cal_summary(cal(N, preset=t))),
    "calibrate_many(raw_batch)": (BATCH, lambda b: [_cal_summary(c) for c in many(b, seeds=[3, 4])]),
    "Bsas.minimize(x0)": (np.array([1.6, -2.2, 0.4]), lambda x: (lambda r: (r.x, r.fun, r.history))(mini(x0=x))),
    "Bsas.minimize(scale)": (
        np.array([1.6, 1.0, 2.2]),
        lambda s: (lambda r: (r.x, r.history))(mini(x0=[1.0, 1.0, 1.0], scale=s)),
    ),
    "Bsas.minimize(bounds)": (
        np.array([-0.6, 0.3, -2.2]),
        lambda lo: (lambda r: (r.x, r.history))(mini(x0=[1.0, 1.0, 1.0], bounds=(lo, [3.0, 3.0, 3.0]))),
    ),
    "detect_static(samples)": (
        LOG * 1000,
        lambda s: (lambda iv: (iv.start, iv.stop, iv.means, iv.threshold))(bc.detect_static(s, 100.0)),
    ),
    "static_navigation(truth)": (THETA, lambda t: nav(truth=t).position_error_m),
}


def _outcome(call: Callable[[], Any]) -> tuple:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return ("value", call())
        except (ValueError, TypeError) as exc:
            return ("error", type(exc), str(exc))


def _same(a: Any, b: Any) -> bool:
    """Exact equality through tuples, lists and arrays (NaN equal to NaN)."""
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


@pytest.mark.parametrize(
    ("target", "layout"),
    [
        (target, layout)
        for target, (base, _) in TARGETS.items()
        for layout in LAYOUTS
        if layout != "dataframe" or base.ndim == 2  # a DataFrame is two-dimensional
    ],
)
def test_every_layout_and_dtype_gives_the_float64_result(target: str, layout: str) -> None:
    base, call = TARGETS[target]
    given, reference = LAYOUTS[layout](base)
    before = copy.deepcopy(given)
    writeable = getattr(getattr(given, "flags", None), "writeable", None)
    expected = _outcome(lambda: call(np.ascontiguousarray(reference, dtype=np.float64)))
    got = _outcome(lambda: call(given))
    assert expected[0] == "value", f"the float64 C-order call itself failed: {expected}"
    assert got[0] == "value", f"{layout} input refused: {got[1].__name__}: {got[2]}"
    assert _same(got[1], expected[1]), f"{layout} input gave a different result from float64 C-order"
    # The caller's array is never modified.
    if isinstance(given, pd.DataFrame):
        assert given.equals(before)
    elif isinstance(given, np.ndarray):
        assert given.dtype == before.dtype and np.array_equal(given, before)
        assert given.flags.writeable == writeable
    else:
        assert given == before


def test_outputs_do_not_alias_inputs() -> None:
    scale = np.array([700.0, 710.0, 720.0])
    params = bc.AccelParams(scale, [0, 0, 0])
    scale[0] = -1.0
    assert params.scale[0] == 700.0
    x0 = np.array([1.0, 2.0])
    result = mini(x0=x0, opt=bc.Bsas(max_iter=0, seed=1))
    result.x[0] = 99.0
    assert x0[0] == 1.0
    theta = params.to_array()
    theta[0] = 5.0
    assert params.to_array()[0] == 700.0


@pytest.mark.parametrize("vectorized", [False, True])
def test_an_objective_that_scribbles_on_its_argument_changes_nothing(vectorized: bool) -> None:
    """The arrays handed to fun and callback are the optimizer's copies: overwriting them
    neither corrupts the search nor the caller's x0."""

    def clean(x: np.ndarray) -> Any:
        return np.sum(x**2, axis=-1) if vectorized else float(np.sum(x**2))

    def scribbler(x: np.ndarray) -> Any:
        value = clean(x)
        x[...] = 1e6
        return value

    def callback(progress: Any) -> None:
        progress.x[...] = -1e6

    x0 = np.array([1.0, -2.0, 0.5])
    kept = x0.copy()
    want = mini(fun=clean, x0=x0, vectorized=vectorized, opt=bc.Bsas(max_iter=20, seed=5))
    got = mini(fun=scribbler, x0=x0, vectorized=vectorized, callback=callback, opt=bc.Bsas(max_iter=20, seed=5))
    assert np.array_equal(x0, kept)
    assert np.array_equal(got.x, want.x) and np.array_equal(got.history, want.history)


# ------------------------------------------------------------------------------------------
# Exceptions raised by user code reach the caller unchanged
# ------------------------------------------------------------------------------------------


class Raised(Exception):
    """An exception of the user's own."""


class RaisedBase(BaseException):
    """A BaseException of the user's own (as KeyboardInterrupt or GeneratorExit are)."""


def _frames(exc: BaseException) -> list[str]:
    return [frame.name for frame in traceback.extract_tb(exc.__traceback__)]


@pytest.mark.parametrize("kind", [Raised, RaisedBase, KeyboardInterrupt])
@pytest.mark.parametrize("vectorized", [False, True])
@pytest.mark.parametrize("at_call", [1, 40])
def test_objective_exception_reaches_the_caller_unchanged(kind: type, vectorized: bool, at_call: int) -> None:
    raised: list[BaseException] = []
    calls = 0

    def user_objective(x: np.ndarray) -> Any:
        nonlocal calls
        calls += 1
        if calls == at_call:
            try:
                raise LookupError("the cause")
            except LookupError as cause:
                exc = kind("from the objective")
                raised.append(exc)
                raise exc from cause
        return np.sum(x**2, axis=-1) if vectorized else float(np.sum(x**2))

    with pytest.raises(kind) as info:
        mini(fun=user_objective, x0=[1.0, 2.0], vectorized=vectorized, opt=bc.Bsas(beetles=2, max_iter=1000, seed=1))
    assert info.value is raised[0]
    assert isinstance(info.value.__cause__, LookupError)
    assert "user_objective" in _frames(info.value)


def test_callback_exception_reaches_the_caller_unchanged() -> None:
    raised: list[BaseException] = []

    def user_callback(progress: Any) -> None:
        if progress.nit == 3:
            raised.append(Raised("from the callback"))
            raise raised[0]

    with pytest.raises(Raised) as info:
        mini(callback=user_callback, opt=bc.Bas(max_iter=100, seed=1))
    assert info.value is raised[0]
    assert "user_callback" in _frames(info.value)


@pytest.mark.parametrize("procedure", ["joint", "staged"])
def test_calibration_callback_exception_reaches_the_caller_unchanged(procedure: str) -> None:
    raised: list[BaseException] = []

    def user_callback(progress: Any) -> None:
        if progress.nit == 2:
            raised.append(Raised(f"stop at {progress.stage}"))
            raise raised[0]

    with pytest.raises(Raised) as info:
        cal(N, procedure=procedure, rounds=1, optimizer=bc.Bsas(max_iter=50), callback=user_callback)
    assert info.value is raised[0]
    assert "user_callback" in _frames(info.value)


def test_stop_iteration_from_a_callback_ends_the_run_as_a_success() -> None:
    def stop(progress: Any) -> None:
        if progress.nit == 4:
            raise StopIteration

    result = mini(callback=stop, opt=bc.Bas(max_iter=100, seed=1))
    assert (result.nit, result.status, result.success) == (4, 4, True)


def test_score_exception_reaches_the_caller_unchanged() -> None:
    raised: list[BaseException] = []

    def user_score(intervals: Any) -> float:
        raised.append(Raised("from the score"))
        raise raised[0]

    with pytest.raises(Raised) as info:
        bc.detect_static(LOG, 100.0, score=user_score)
    assert info.value is raised[0]
    assert "user_score" in _frames(info.value)


# ------------------------------------------------------------------------------------------
# Degenerate designs are reported by observability (it is a diagnostic: it does not refuse)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, rows",
    [
        ("one plane", PLANE),
        ("six faces", FACES),
        ("one position", np.repeat(D[:1], 24, axis=0)),
        ("one row", D[:1]),
    ],
)
def test_observability_reports_degenerate_designs(name: str, rows: np.ndarray) -> None:
    o = bc.observability(P, rows)
    assert o.rank < 12
    assert any("further combination" in u for u in o.unobservable), o.unobservable


def test_observability_of_the_papers_design_is_the_rotation_only() -> None:
    o = bc.observability(P, D)
    assert o.rank == 12
    assert not any("further combination" in u for u in o.unobservable)


# ------------------------------------------------------------------------------------------
# Property tests (hypothesis)
# ------------------------------------------------------------------------------------------


def quick(examples: int) -> Any:
    """Quick, repeatable property runs (derandomized, no example database)."""
    return settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    )


def answered(call: Callable[[], Any], passthrough: tuple[type[BaseException], ...] = ()) -> Any:
    """Runs call(); returns its value or the ValueError/TypeError it raised; re-raises the
    ``passthrough`` types. Fails the test on a Rust panic or on any other exception type."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with np.errstate(all="ignore"):
            try:
                return call()
            except passthrough:
                raise
            except (ValueError, TypeError) as exc:
                return exc
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:
                if _is_panic(exc):
                    pytest.fail(f"a Rust panic escaped: pyo3_runtime.PanicException: {exc}")
                pytest.fail(f"{type(exc).__module__}.{type(exc).__name__} instead of ValueError/TypeError: {exc}")


wild = st.one_of(
    st.floats(-1e4, 1e4),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e300, NAN, INF, -INF, G, 7000.0, -735.0]),
)
wild_arrays = hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=30), elements=wild)
garbage = st.sampled_from(
    [
        None,
        "abc",
        b"xyz",
        [1, "a", 2],
        [[1.0, 2.0, 3.0], [4.0]],
        {},
        {"a": 1},
        _Unconvertible(),
        1 + 2j,
        [[1 + 1j, 0, 0]],
        True,
    ]
)
plausible_raw = st.builds(
    lambda s, noise, k: bc.simulate_static(P, D[:k], noise=noise, seed=s),
    st.integers(0, 2**32),
    st.sampled_from([0.0, 1e-5, 1e-2]),
    st.integers(1, 24),
)
anything = st.one_of(wild_arrays, garbage, plausible_raw)

SURFACE: dict[str, Callable[[Any], Any]] = {
    "forward": lambda x: P.forward(x),
    "inverse": lambda x: P.inverse(x),
    "residuals": lambda x: bc.residuals(P, x),
    "residuals(params=x)": lambda x: bc.residuals(x, N),
    "cost l1": lambda x: bc.cost(P, x),
    "cost l2": lambda x: bc.cost(P, x, loss="l2"),
    "jacobian": lambda x: bc.jacobian(P, x),
    "observability": lambda x: bc.observability(P, x),
    "observability(params=x)": lambda x: bc.observability(x, D),
    "simulate_static": lambda x: bc.simulate_static(P, x, seed=1),
    "simulate_static(params=x)": lambda x: bc.simulate_static(x, D, seed=1),
    "AccelParams.from_array": lambda x: bc.AccelParams.from_array(x),
    "AccelParams(scale=x)": lambda x: bc.AccelParams(x, [0, 0, 0]),
    "calibrate_accelerometer": lambda x: cal(x, optimizer=bc.Bsas(max_iter=3)),
    "calibrate_accelerometer(preset=x)": lambda x: cal(N, preset=x, optimizer=bc.Bsas(max_iter=3)),
    "calibrate_accelerometer staged l1": lambda x: cal(
        x, procedure="staged", loss="l1", rounds=1, optimizer=bc.Bas(max_iter=3)
    ),
    "calibrate_many": lambda x: many(x, optimizer=bc.Bsas(max_iter=3)),
    "minimize(x0=x)": lambda x: mini(x0=x),
    "minimize(bounds=(x, x+1))": lambda x: mini(x0=np.zeros(np.size(x)), bounds=(x, np.asarray(x) + 1)),
    "minimize(scale=x)": lambda x: mini(x0=np.ones(np.size(x)), scale=x),
    "detect_static": lambda x: bc.detect_static(x, 100.0),
    "static_navigation(truth=x)": lambda x: nav(truth=x, hours=0.01),
    "static_navigation(estimate=x)": lambda x: nav(estimate=x, hours=0.01),
}


@quick(200)  # 23 entry points: ~9 examples each, ~1 s in all
@given(name=st.sampled_from(sorted(SURFACE)), value=anything)
def test_random_input_is_answered_never_a_panic(name: str, value: Any) -> None:
    answered(lambda: SURFACE[name](value))


# Mostly valid values (repeated branches weigh them), so that a bad one is often the only one.
int_settings = st.one_of(
    st.integers(0, 12), st.integers(0, 12), st.integers(-3, -1), st.sampled_from([2**64, 2**62]), st.floats(0, 5)
)
real_settings = st.one_of(
    st.floats(0.01, 0.99), st.floats(0.01, 0.99), st.floats(0.01, 0.99), wild, st.sampled_from(["x", None])
)


@quick(200)
@given(
    swarm=st.booleans(),
    values=st.fixed_dictionaries(
        {},
        optional={
            "step": real_settings,
            "antenna": real_settings,
            "step_decay": real_settings,
            "antenna_decay": real_settings,
            "min_step": st.one_of(st.floats(0, 1e-3), st.floats(0, 1e-3), wild),
            "min_antenna": st.one_of(st.floats(0, 1e-3), st.floats(0, 1e-3), wild),
            "seed": st.one_of(st.none(), st.integers(-2, 2**64 + 2)),
        },
    ),
    integers=st.fixed_dictionaries(
        {"max_iter": st.one_of(st.integers(0, 25), int_settings)},
        optional={
            "beetles": st.one_of(st.integers(1, 6), int_settings),
            "n_st": int_settings,
            "p_pos": st.one_of(st.floats(0, 1), st.floats(0, 1), wild),
            "p_st": st.one_of(st.floats(0, 1), st.floats(0, 1), wild),
        },
    ),
    x0=st.one_of(hnp.arrays(np.float64, st.integers(1, 5), elements=st.floats(-10, 10)), wild_arrays),
    box=st.one_of(st.none(), st.tuples(st.floats(-20, 20), st.floats(0, 20)), st.tuples(wild, wild)),
    scale=st.one_of(st.none(), st.floats(1e-3, 10), wild),
    vectorized=st.booleans(),
)
def test_random_optimizer_settings_are_answered(
    swarm: bool, values: dict, integers: dict, x0: np.ndarray, box: Any, scale: Any, vectorized: bool
) -> None:
    kwargs = {**values, **integers}
    if not swarm:
        for key in ("beetles", "n_st", "p_pos", "p_st"):
            kwargs.pop(key, None)
    if kwargs.get("max_iter") in (2**62, 2**64) or kwargs.get("beetles") in (2**62, 2**64):
        kwargs["max_iter"] = 3  # keep the run short; a huge swarm is in the table
    opt = answered(lambda: (bc.Bsas if swarm else bc.Bas)(**kwargs))
    if isinstance(opt, Exception):
        return
    if kwargs.get("seed") is None:
        opt = (bc.Bsas if swarm else bc.Bas)(**{**kwargs, "seed": 0})
    n = int(np.size(x0))
    bounds = None if box is None else (np.full(n, box[0]), np.full(n, box[0]) + box[1])
    scale_arr = None if scale is None else np.full(n, scale)
    fun = (lambda X: np.sum(X**2, axis=1)) if vectorized else (lambda x: float(np.sum(x**2)))
    result = answered(lambda: opt.minimize(fun, x0, bounds=bounds, scale=scale_arr, vectorized=vectorized))
    if isinstance(result, Exception):
        return
    m = getattr(opt, "beetles", 1)
    assert len(result.history) == result.nit + 1
    assert result.nfev == 1 + 3 * m * result.nit
    assert np.all(np.diff(result.history) <= 0)
    assert result.fun == result.history[-1] == float(np.sum(result.x**2))
    # scipy's convention: only the iteration budget (status 1) is not a success.
    assert result.status in (1, 2, 3) and result.success == (result.status != 1)
    if bounds is not None:
        assert np.all((bounds[0] <= result.x) & (result.x <= bounds[1]))


@quick(60)
@given(
    behaviour=st.sampled_from(["nan", "inf", "raise", "str", "none", "array", "nan-vector", "short-vector"]),
    every=st.integers(2, 9),
    vectorized=st.booleans(),
    seed=st.integers(0, 2**63),
    text=st.one_of(
        st.text(),
        st.text(min_size=70, max_size=300),
        st.just("\u20ac" * 100),
        st.text(alphabet=st.characters(min_codepoint=0x80), min_size=20, max_size=200),
    ),
)
def test_misbehaving_objectives_are_answered(
    behaviour: str, every: int, vectorized: bool, seed: int, text: str
) -> None:
    """After x0, NaN and inf count as worse than any finite value; a raise reaches the caller
    unchanged; a wrong type or shape is a ValueError naming fun, whatever the repr of what came
    back (any unicode, long: the message cuts it on a character boundary, never panics)."""
    calls = 0
    marker = Raised("misbehaving")

    def fun(x: np.ndarray) -> Any:
        nonlocal calls
        calls += 1
        good = np.sum(x**2, axis=-1) if vectorized else float(np.sum(x**2))
        if calls == 1 or calls % every:
            return good
        nan_some = np.where(np.arange(np.size(good)) % 2 == 0, NAN, good) if vectorized else NAN
        bad: dict[str, Any] = {
            "nan": good * NAN,
            "inf": good * INF,
            "str": text,
            "none": None,
            "array": np.zeros((2, 2)),
            "nan-vector": nan_some,
            "short-vector": np.atleast_1d(good)[:-1],
        }
        if behaviour == "raise":
            raise marker
        return bad[behaviour]

    opt = bc.Bsas(beetles=3, max_iter=30, seed=seed)
    try:
        result = answered(lambda: opt.minimize(fun, [1.0, -1.0], vectorized=vectorized), passthrough=(Raised,))
    except Raised as exc:
        assert behaviour == "raise" and exc is marker
        return
    assert behaviour != "raise"
    if isinstance(result, Exception):
        assert behaviour not in ("nan", "inf", "nan-vector")
        assert isinstance(result, bc.InvalidArgumentError) and result.field == "fun", repr(result)
        assert str(result).startswith("fun:"), result
    else:
        assert np.isfinite(result.fun) and result.fun <= 2.0


plausible_theta = st.builds(
    lambda k, sign, b, s, k2: np.concatenate([k * sign, b, s, k2 * k]),
    hnp.arrays(np.float64, 3, elements=st.floats(50, 5000)),
    hnp.arrays(np.float64, 3, elements=st.sampled_from([-1.0, 1.0])),
    hnp.arrays(np.float64, 3, elements=st.floats(-1, 1)),
    hnp.arrays(np.float64, 6, elements=st.floats(-0.02, 0.02)),
    hnp.arrays(np.float64, 3, elements=st.floats(-1e-5, 1e-5)),
)


@quick(100)
@given(
    theta=plausible_theta,
    a=hnp.arrays(np.float64, st.tuples(st.integers(1, 20), st.just(3)), elements=st.floats(-60 * G, 60 * G)),
)
def test_inverse_undoes_forward(theta: np.ndarray, a: np.ndarray) -> None:
    """|K| in [50, 5000] either sign, |b| <= 1 m/s^2, |S| <= 0.02, |K2| <= 1e-5 |K| (Table 1 has
    |K2/K| ~ 5e-6), A within +-60 g: inverse(forward(A)) == A to 1e-10 of max(|A|, g)."""
    params = bc.AccelParams.from_array(theta)
    back = params.inverse(params.forward(a))
    error = np.linalg.norm(back - a, axis=1)
    assert np.all(error <= 1e-10 * np.maximum(np.linalg.norm(a, axis=1), G)), error.max()


def _drift(theta: np.ndarray, rng: np.random.Generator, size: float) -> np.ndarray:
    out = theta.copy()
    out[0:3] *= 1 + size * 1e-2 * rng.normal(size=3)
    out[3:6] += size * 0.05 * rng.normal(size=3)
    out[6:12] += size * 1e-3 * rng.normal(size=6)
    out[12:15] *= 1 + size * rng.normal(size=3)
    return out


@quick(60)
@given(
    seed=st.integers(0, 2**32),
    drift=st.sampled_from([0.0, 0.1, 1.0, 3.0]),
    loss=st.sampled_from(["l1", "l2"]),
    procedure=st.sampled_from(["joint", "staged"]),
    gauge=st.sampled_from(["preset", "triangular", "free"]),
    polish=st.booleans(),
    swarm=st.booleans(),
    max_iter=st.integers(0, 30),
    noise=st.sampled_from([0.0, 1e-5, 1e-3]),
    step=st.sampled_from([45.0, 30.0]),
    crude=st.booleans(),
)
def test_calibration_cost_never_above_the_presets(
    seed: int,
    drift: float,
    loss: str,
    procedure: str,
    gauge: str,
    polish: bool,
    swarm: bool,
    max_iter: int,
    noise: float,
    step: float,
    crude: bool,
) -> None:
    rng = np.random.default_rng(seed)
    raw = bc.simulate_static(P, bc.positions(step), noise=noise, seed=seed)
    preset = None if crude else _drift(THETA, rng, drift)
    optimizer = bc.Bsas(beetles=4, max_iter=max_iter) if swarm else bc.Bas(max_iter=max_iter)
    c = answered(
        lambda: cal(
            raw,
            preset=preset,
            loss=loss,
            procedure=procedure,
            gauge=gauge,
            polish=polish,
            optimizer=optimizer,
            rounds=1,
            seed=seed,
        )
    )
    assert not isinstance(c, Exception), c
    # the preset actually used: the crude estimate when none is given, S_axz = S_axy = S_ayx = 0
    # under the triangular gauge
    start = c.preset.to_array()
    if preset is not None:
        expected = preset.copy()
        if gauge == "triangular":
            expected[[6, 7, 9]] = 0.0
        assert np.array_equal(start, expected)
    assert c.cost <= bc.cost(start, raw, loss=loss)


calibrate_kwargs = st.fixed_dictionaries(
    {},
    optional={
        "g": st.one_of(st.just(G), wild, st.just("g")),
        "preset": st.one_of(st.none(), plausible_theta, st.just(THETA), wild_arrays),
        "loss": st.sampled_from(["l1", "l2", "L1", None, 1]),
        "procedure": st.sampled_from(["joint", "staged", "both"]),
        "gauge": st.sampled_from(["preset", "triangular", "free", "fixed"]),
        "fix": st.one_of(
            st.none(),
            st.lists(st.sampled_from(list(bc.AccelParams.NAMES) + ["K_q"]), max_size=15),
            st.sampled_from(["K2_ax", 3]),
        ),
        "rounds": st.one_of(st.none(), st.integers(-1, 2), st.just(1.5)),
        "polish": st.booleans(),
        "noise": st.one_of(st.none(), wild, st.just("n")),
    },
)


@quick(100)
@given(
    kwargs=calibrate_kwargs,
    raw=st.one_of(plausible_raw, st.just(N), wild_arrays),
    swarm=st.booleans(),
    max_iter=st.integers(0, 10),
    seed=st.integers(0, 2**64 - 1),
)
def test_random_calibration_arguments_are_answered(
    kwargs: dict, raw: Any, swarm: bool, max_iter: int, seed: int
) -> None:
    optimizer = bc.Bsas(beetles=3, max_iter=max_iter) if swarm else bc.Bas(max_iter=max_iter)
    if kwargs.get("rounds") is None:
        kwargs["rounds"] = 1  # rounds=None runs up to 20 rounds: slow, and the same code
    c = answered(lambda: cal(raw, optimizer=optimizer, seed=seed, **kwargs))
    if isinstance(c, Exception):
        return
    assert np.all(np.isfinite(c.x)) and np.isfinite(c.cost)
    assert c.residuals.shape == (np.asarray(raw).shape[0],)


def _same_calibration(a: bc.AccelCalibration, b: bc.AccelCalibration) -> bool:
    return (
        a.x.tobytes() == b.x.tobytes()
        and a.cost == b.cost
        and a.residuals.tobytes() == b.residuals.tobytes()
        and a.nfev == b.nfev
        and a.nit == b.nit
        and a.message == b.message
        and [(n, h.tobytes()) for n, h in a.history] == [(n, h.tobytes()) for n, h in b.history]
    )


@quick(20)
@given(
    seed=st.integers(0, 2**64 - 1),
    procedure=st.sampled_from(["joint", "staged"]),
    loss=st.sampled_from(["l1", "l2"]),
    gauge=st.sampled_from(["preset", "triangular"]),
    swarm=st.booleans(),
    polish=st.booleans(),
)
def test_results_are_bit_identical_for_a_seed(
    seed: int, procedure: str, loss: str, gauge: str, swarm: bool, polish: bool
) -> None:
    """Across runs, across workers=1/2 of calibrate_many, and between calibrate_many and
    calibrating each data set alone with its seed."""
    batch = np.stack([bc.simulate_static(P, D, seed=seed % 2**32 + i) for i in range(3)])
    kwargs: dict[str, Any] = dict(
        procedure=procedure,
        loss=loss,
        gauge=gauge,
        polish=polish,
        rounds=1,
        preset=P,
        optimizer=bc.Bsas(beetles=4, max_iter=15) if swarm else bc.Bas(max_iter=40),
    )
    first = cal(batch[0], seed=seed, **kwargs)
    again = cal(batch[0], seed=seed, **kwargs)
    assert _same_calibration(first, again)
    seeds = [seed, (seed * 7 + 1) % 2**64, 12345]
    one = bc.calibrate_many(batch, seeds=seeds, workers=1, **kwargs)
    two = bc.calibrate_many(batch, seeds=seeds, workers=2, **kwargs)
    alone = [cal(raw, seed=s, **kwargs) for raw, s in zip(batch, seeds, strict=True)]
    assert _same_calibration(one[0], first)
    for a, b, c in zip(one, two, alone, strict=True):
        assert _same_calibration(a, b) and _same_calibration(a, c)
    by_seed = [bc.calibrate_many(batch, seed=seed, workers=w, **kwargs) for w in (1, 2)]
    assert all(_same_calibration(a, b) for a, b in zip(*by_seed, strict=True))


@quick(30)
@given(
    seed=st.integers(0, 2**64 - 1),
    swarm=st.booleans(),
    x0=hnp.arrays(np.float64, st.integers(1, 6), elements=st.floats(-5, 5)),
)
def test_minimize_is_bit_identical_for_a_seed_vectorized_or_not(seed: int, swarm: bool, x0: np.ndarray) -> None:
    opt = bc.Bsas(beetles=3, max_iter=25, seed=seed) if swarm else bc.Bas(max_iter=60, seed=seed)
    runs = [
        opt.minimize(lambda x: float(np.sum(np.cos(3 * x) + x**2)), x0),
        opt.minimize(lambda x: float(np.sum(np.cos(3 * x) + x**2)), x0),
        opt.minimize(lambda X: np.sum(np.cos(3 * X) + X**2, axis=1), x0, vectorized=True),
    ]
    for r in runs[1:]:
        assert r.x.tobytes() == runs[0].x.tobytes() and r.history.tobytes() == runs[0].history.tobytes()
        assert r.nfev == runs[0].nfev


# ------------------------------------------------------------------------------------------
# The table as markdown: python tests/test_robustness.py --table [--write] (docs/errors.md)
# ------------------------------------------------------------------------------------------


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table() -> str:
    lines = [
        "| Function | Bad input | Raises | Message |",
        "|---|---|---|---|",
    ]
    failing = 0
    for case in CASES:
        try:
            exc = _run(case)
        except pytest.skip.Exception as skipped:
            lines.append(
                f"| `{case.function}` | {_cell(case.bad)} | {case.exc.__name__} | (skipped: {_cell(str(skipped))}) |"
            )
            continue
        problem = _verdict(case, exc)
        if problem is None:
            message = str(exc).replace(_LOG_DIR.name, "<dir>")
            if len(message) > 150:
                message = message[:147] + "..."
            shown = f"`{_cell(message)}`"
        else:
            failing += 1
            shown = f"**to fix** -- today: {_cell(problem.replace(_LOG_DIR.name, '<dir>'))[:200]}"
        lines.append(f"| `{case.function}` | {_cell(case.bad)} | {case.exc.__name__} | {shown} |")
    lines.append("")
    lines.append(f"{len(CASES)} cases, {failing} not yet answered as they should be.")
    return "\n".join(lines)


ERRORS_DOC = Path(__file__).resolve().parents[1] / "docs" / "errors.md"
_TABLE_START = "| Function | Bad input | Raises | Message |"
_TABLE_END = "not yet answered as they should be."


def _doc_table_span(doc: str) -> tuple[int, int]:
    start = doc.index(_TABLE_START)
    return start, doc.index(_TABLE_END, start) + len(_TABLE_END)


def test_errors_doc_table_is_the_generated_one() -> None:
    """docs/errors.md's bad-input table is this file's table, as ``--table`` prints it."""
    if not ERRORS_DOC.is_file():
        pytest.skip(f"no docs/errors.md beside the tests ({ERRORS_DOC}): an installed copy of the tests")
    doc = ERRORS_DOC.read_text(encoding="utf-8")
    start, end = _doc_table_span(doc)
    assert doc[start:end] == markdown_table(), "regenerate it: python tests/test_robustness.py --table --write"


def write_errors_doc() -> None:
    """Replaces the table in docs/errors.md by the generated one (the prose around it stays)."""
    doc = ERRORS_DOC.read_text(encoding="utf-8")
    start, end = _doc_table_span(doc)
    ERRORS_DOC.write_text(doc[:start] + markdown_table() + doc[end:], encoding="utf-8")


if __name__ == "__main__":
    if "--table" in sys.argv[1:]:
        if "--write" in sys.argv[1:]:
            write_errors_doc()
        else:
            print(markdown_table())
    else:
        sys.exit(pytest.main([__file__, *sys.argv[1:]]))
