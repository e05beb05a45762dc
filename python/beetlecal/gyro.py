"""Gyroscope calibration from the recording that calibrates the accelerometer: static orientations
with hand turns between them (Tedaldi, Pretto, Menegatti, ICRA 2014; imu_tk's ``calibrateAccGyro``).

Integrated between two static intervals, the calibrated rates must carry the gravity direction of
the first interval onto that of the second. The core (``beetlecal._core``) integrates with imu_tk's
quaternion RK4 on the real time stamps, carries the derivatives along, and runs Levenberg-Marquardt
on the closure residuals (two tangent components per motion).
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._calibration_schema import read_source, write_text
from ._checks import _brief
from .calibrate import AccelCalibration
from .logs import StaticIntervals
from .noise import NoiseParameters

__all__ = ["EARTH_RATE", "GYRO_NAMES", "GYRO_UNITS", "HUBER_C", "GyroCalibration", "GyroParams", "calibrate_gyroscope"]

#: Parameter names, in order: imu_tk's misalignment terms, K_g, b_g, then G row by row.
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> len(bc.GYRO_NAMES), bc.GYRO_NAMES[6:12]  # 12 without the g-sensitivity G, 21 with it
#: (21, ('K_gx', 'K_gy', 'K_gz', 'b_gx', 'b_gy', 'b_gz'))
GYRO_NAMES: tuple[str, ...] = tuple(_core.GYRO_NAMES)
#: The unit of each parameter ("raw": the gyroscope's output unit).
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> dict(zip(bc.GYRO_NAMES, bc.GYRO_UNITS))["K_gx"]
#: '(rad/s)/raw'
GYRO_UNITS: tuple[str, ...] = tuple(_core.GYRO_UNITS)
_T_CELLS: tuple[tuple[int, int, float], ...] = tuple((int(r), int(c), float(s)) for r, c, s in _core.GYRO_T_CELLS)
_FORMAT = "beetlecal.GyroCalibration/1"
_BIAS_MODES = ("still", "intervals", "fit")
_LOSSES = ("huber", "linear")
#: The Earth's rotation rate Omega (rad/s), which :func:`calibrate_gyroscope` subtracts in part
#: when given a latitude.
EARTH_RATE: float = float(_core.EARTH_RATE)
#: Huber's constant of ``loss="huber"``, in robust standard deviations of the closure angles.
HUBER_C: float = float(_core.GYRO_HUBER_C)
#: Motions longer than this (s) are dropped by default: a bias error grows into the closure.
MAX_MOTION_S = 30.0
#: Fewest gyro samples a motion needs to be integrated.
MIN_MOTION_SAMPLES = 3


def _vector(value: ArrayLike, name: str, size: int) -> NDArray[np.float64]:
    try:
        array = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {_brief(value)}, expected {size} real numbers") from exc
    if array.size != size:
        raise ValueError(f"{name}: got {array.size} values, expected {size}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: got {array.tolist()}, expected finite values")
    return array


class GyroParams:
    """The gyroscope model omega = T_g K_g (raw - b_g) - G a (rad/s), imu_tk's layout.

    T_g = [[1, -T_yz, T_zy], [T_xz, 1, -T_zx], [-T_xy, T_yx, 1]] (imu_tk's misYZ, misZY, misZX,
    misXZ, misXY, misYX), K_g = diag(K_gx, K_gy, K_gz).

    Parameters
    ----------
    misalignment : (6,) T_yz, T_zy, T_zx, T_xz, T_xy, T_yx, dimensionless.
    scale : (3,) K_gx, K_gy, K_gz, (rad/s) per raw unit (1 for a gyro already in rad/s).
    bias : (3,) b_gx, b_gy, b_gz, raw units.
    g_sensitivity : (3, 3) G, (rad/s) per m/s^2 of specific force a, or None (the 12-parameter model).

    Examples
    --------
    >>> import beetlecal as bc
    >>> p = bc.GyroParams(scale=[1e-3, 1e-3, 1e-3], bias=[12.0, -7.0, 3.0])
    >>> p.bias
    array([12., -7.,  3.])
    """

    NAMES = GYRO_NAMES
    UNITS = GYRO_UNITS

    def __init__(
        self,
        misalignment: ArrayLike = (0.0,) * 6,
        scale: ArrayLike = (1.0,) * 3,
        bias: ArrayLike = (0.0,) * 3,
        g_sensitivity: ArrayLike | None = None,
    ) -> None:
        g = np.zeros(9) if g_sensitivity is None else _vector(g_sensitivity, "g_sensitivity", 9)
        self._theta = np.concatenate(
            [_vector(misalignment, "misalignment", 6), _vector(scale, "scale", 3), _vector(bias, "bias", 3), g]
        )
        self._theta.setflags(write=False)
        self._has_g = g_sensitivity is not None
        zero = [GYRO_NAMES[6 + j] for j in range(3) if self._theta[6 + j] == 0.0]
        if zero:
            raise ValueError(f"scale: {', '.join(zero)} is 0, expected non-zero scale factors")

    @classmethod
    def from_array(cls, theta: ArrayLike) -> GyroParams:
        """From 12 or 21 values in :data:`GYRO_NAMES` order."""
        try:
            array = np.array(theta, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"theta: got {_brief(theta)}, expected 12 or 21 real numbers") from exc
        if array.size not in (12, 21):
            raise ValueError(f"theta: got {array.size} values, expected 12 or 21 in the order {', '.join(GYRO_NAMES)}")
        return cls(array[0:6], array[6:9], array[9:12], array[12:21] if array.size == 21 else None)

    def to_array(self) -> NDArray[np.float64]:
        """All 21 values (G zero for the 12-parameter model)."""
        return self._theta.copy()

    @property
    def model(self) -> int:
        """12 or 21."""
        return 21 if self._has_g else 12

    def to_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(GYRO_NAMES[: self.model], self._theta, strict=False)}

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> GyroParams:
        model = 21 if any(n in values for n in GYRO_NAMES[12:]) else 12
        missing = [n for n in GYRO_NAMES[:model] if n not in values]
        if missing:
            raise ValueError(f"params: missing {missing}, expected the names {list(GYRO_NAMES[:model])}")
        return cls.from_array([values[n] for n in GYRO_NAMES[:model]])

    @property
    def misalignment(self) -> NDArray[np.float64]:
        return self._theta[0:6].copy()

    @property
    def scale(self) -> NDArray[np.float64]:
        return self._theta[6:9].copy()

    @property
    def bias(self) -> NDArray[np.float64]:
        return self._theta[9:12].copy()

    @property
    def g_sensitivity(self) -> NDArray[np.float64]:
        return self._theta[12:21].reshape(3, 3).copy()

    @property
    def T(self) -> NDArray[np.float64]:
        """T_g, (3, 3)."""
        t = np.eye(3)
        for k, (r, c, sign) in enumerate(_T_CELLS):
            t[r, c] = sign * self._theta[k]
        return t

    @property
    def M(self) -> NDArray[np.float64]:
        """T_g K_g, (3, 3): omega = M (raw - b_g) - G a."""
        return self.T * self._theta[6:9][None, :]

    def apply(self, raw: ArrayLike, force: ArrayLike | None = None) -> NDArray[np.float64]:
        """Angular rates (rad/s), (n, 3), from raw samples; ``force`` (n, 3, m/s^2) for G."""
        data = np.ascontiguousarray(np.asarray(raw, dtype=np.float64).reshape(-1, 3))
        f = None if force is None else np.ascontiguousarray(np.asarray(force, dtype=np.float64).reshape(-1, 3))
        return _core.gyro_rates(self._theta.tolist(), data, f)

    def raw_of(self, omega: ArrayLike, force: ArrayLike | None = None) -> NDArray[np.float64]:
        """The raw samples that give the rates ``omega`` (the model's inverse, for simulations)."""
        w = np.asarray(omega, dtype=np.float64).reshape(-1, 3)
        if force is not None:
            w = w + np.asarray(force, dtype=np.float64).reshape(-1, 3) @ self.g_sensitivity.T
        return np.linalg.solve(self.M, w.T).T + self.bias

    # -- imu_tk's .calib files ----------------------------------------------------------------
    @classmethod
    def from_imu_tk(cls, path: str | os.PathLike[str]) -> GyroParams:
        """Reads an imu_tk ``.calib`` file: T (3 x 3), K (3 x 3 diagonal), b (3), whitespace separated."""
        with open(path, encoding="utf-8") as f:
            values = np.array(f.read().split(), dtype=np.float64)
        if values.size != 21:
            raise ValueError(f"path: {os.fspath(path)!r} has {values.size} numbers, expected 21 (T, K, b)")
        t, k, b = values[:9].reshape(3, 3), values[9:18].reshape(3, 3), values[18:21]
        if not np.allclose(np.diag(t), 1.0) or not np.allclose(k, np.diag(np.diag(k))):
            raise ValueError(f"path: {os.fspath(path)!r} does not hold imu_tk's T (unit diagonal) and diagonal K")
        mis = [sign * t[r, c] for r, c, sign in _T_CELLS]
        return cls(mis, np.diag(k), b)

    def to_imu_tk(self, path: str | os.PathLike[str] | None = None) -> str:
        """imu_tk's ``.calib`` text (T, K, b; written to ``path`` when given). G is not part of it."""
        if self._has_g and np.any(self._theta[12:] != 0):
            warnings.warn("to_imu_tk: imu_tk's format has no g-sensitivity; G is left out", UserWarning, stacklevel=2)
        rows = [" ".join(f"{v:.10g}" for v in row) for row in self.T]
        rows += [""] + [" ".join(f"{v:.10g}" for v in row) for row in np.diag(self.scale)]
        rows += [""] + [f"{v:.10g}" for v in self.bias] + [""]
        return write_text("\n".join(rows) + "\n", path)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GyroParams):
            return NotImplemented
        return self.model == other.model and bool(np.array_equal(self._theta, other._theta))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        lines = ["GyroParams("]
        for name, value, unit in zip(GYRO_NAMES[: self.model], self._theta, GYRO_UNITS, strict=False):
            lines.append(f"  {name:<5} = {value: .9g}{' ' + unit if unit else ''}")
        return "\n".join(lines) + "\n)"


def _plain(v: Any) -> Any:
    """JSON-ready: arrays to lists, non-finite floats to None."""
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()] if v.ndim else _plain(v.item())
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _unplain(v: Any) -> NDArray[np.float64]:
    return np.array(
        [np.nan if x is None else x for x in v]
        if v and not isinstance(v[0], list)
        else [[np.nan if x is None else x for x in row] for row in v],
        dtype=float,
    )


class GyroCalibration:
    """The result of :func:`calibrate_gyroscope` (immutable).

    Attributes
    ----------
    params : GyroParams, the estimate.
    x : (21,) the same, :data:`GYRO_NAMES` order (G zero for the 12-parameter model).
    std : (21,) standard errors (NaN for parameters not estimated: b_g unless ``bias="fit"``, G
        unless ``model=21``), from the residual scatter: sigma^2 = sum (w e)^2 / (n - p); or, with a
        noise model given, from it alone (``noise_source``).
    covariance : (21, 21).
    free : (21,) bool, the parameters the fit moved.
    model : 12 or 21.
    bias_mode : "still", "intervals" or "fit"; bias_source : str, how b_g was obtained.
    loss : "huber" or "linear" (see :func:`calibrate_gyroscope`).
    closure_deg : (m,) the closure angle of each motion used (degrees), between the carried and
        the observed gravity direction; closure_rms_deg : their RMS.
    closure_start_deg : (m,) the same before the polish (at the scale search's or preset's start).
    motions : (m, 2) start and end times (s) of the motions used.
    dropped : list of (motion index, reason) of motions left out, as warned.
    weights : (m,) the weight of each motion's residuals (1 / their predicted std, rad^-1, or 1 with
        ``weights="equal"``; times Huber's multiplier with ``loss="huber"``).
    sigma : float, the residual scale sqrt(sum (w e)^2 / (n - p)) (about 1 when the noise model fits).
    noise_source : str, what the standard errors assume: the residual scatter (``std`` scaled by
        ``sigma``), or the noise model given as ``noise=``.
    searched_scale : float or None, the common scale (rad/s per raw unit) the coarse search found
        (the mean of BSAS's three with ``global_stage="bsas"``); search_nfev : int, the closure-cost
        evaluations that search took.
    preset : GyroParams, where the polish started.
    input_unit : str or None, the raw data's unit when its log stated it ("rad/s", "deg/s" or
        "counts": the gyro LogData's ``gyro_unit``, recorded by :func:`calibrate_imu`), else None.
        K absorbs the raw unit, so :meth:`ImuCalibration.apply` refuses a log stating another.
    gauge : str, what fixes the frame.
    nfev, nit : ints; elapsed : seconds.
    success : bool, scipy's meaning: False when the polish ended on its cap of Levenberg-Marquardt
        steps before converging; ``message`` says which.
    message : str.

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> cal = bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions)
    >>> cal.params.bias.round(0)
    array([12., -7.,  3.])
    """

    GAUGE = (
        "gyroscope axes expressed in the calibrated accelerometer frame (the gravity directions' frame); "
        "all six misalignment terms are observable"
    )
    G_GAUGE = (
        "; G is known up to its isotropic part c I (a rate along the specific force turns gravity about "
        "itself, which the closures barely see): G_zz is held at 0, so G_xx and G_yy are G_xx - G_zz, "
        "G_yy - G_zz of the sensor's"
    )

    params: GyroParams
    x: NDArray[np.float64]
    std: NDArray[np.float64]
    covariance: NDArray[np.float64]
    free: NDArray[np.bool_]
    model: int
    bias_mode: str
    bias_source: str
    loss: str
    closure_deg: NDArray[np.float64]
    closure_rms_deg: float
    closure_start_deg: NDArray[np.float64]
    motions: NDArray[np.float64]
    dropped: list[tuple[int, str]]
    weights: NDArray[np.float64]
    sigma: float
    noise_source: str
    searched_scale: float | None
    search_nfev: int
    preset: GyroParams
    gauge: str
    nfev: int
    nit: int
    elapsed: float
    success: bool
    message: str

    def __init__(self, **fields: Any) -> None:
        for name in ("x", "std", "covariance", "free", "closure_deg", "closure_start_deg", "motions", "weights"):
            array = np.array(fields[name])
            array.setflags(write=False)
            fields[name] = array
        fields["dropped"] = [(int(i), str(r)) for i, r in fields["dropped"]]
        fields.setdefault("input_unit", None)
        object.__setattr__(self, "_fields", fields)

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["_fields"][name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"GyroCalibration is immutable: cannot set {name}")

    def apply(self, raw: ArrayLike, force: ArrayLike | None = None) -> NDArray[np.float64]:
        """Angular rates (rad/s), (n, 3), of raw samples (``force``: specific force for G)."""
        return self.params.apply(raw, force)

    def to_imu_tk(self, path: str | os.PathLike[str] | None = None) -> str:
        """imu_tk's ``.calib`` text of the estimate (see :meth:`GyroParams.to_imu_tk`)."""
        return self.params.to_imu_tk(path)

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        f = self._fields
        names = list(GYRO_NAMES)
        return {
            "format": _FORMAT,
            "parameter_names": names,
            "units": dict(zip(names, GYRO_UNITS, strict=False)),
            "params": f["params"].to_dict(),
            "preset": f["preset"].to_dict(),
            "input_unit": f["input_unit"],
            "std": dict(zip(names, _plain(f["std"]), strict=False)),
            "covariance": _plain(f["covariance"]),
            "free": [n for n, v in zip(names, f["free"], strict=False) if v],
            "model": f["model"],
            "bias_mode": f["bias_mode"],
            "bias_source": f["bias_source"],
            "loss": f["loss"],
            "closure_deg": _plain(f["closure_deg"]),
            "closure_rms_deg": f["closure_rms_deg"],
            "closure_start_deg": _plain(f["closure_start_deg"]),
            "motions_s": _plain(f["motions"]),
            "dropped": [list(d) for d in f["dropped"]],
            "weights": _plain(f["weights"]),
            "sigma": f["sigma"],
            "noise_source": f["noise_source"],
            "searched_scale": f["searched_scale"],
            "search_nfev": f["search_nfev"],
            "gauge": f["gauge"],
            "nfev": f["nfev"],
            "nit": f["nit"],
            "elapsed": f["elapsed"],
            "success": f["success"],
            "message": f["message"],
        }

    def to_json(self, path: str | os.PathLike[str] | None = None, **dumps: Any) -> str:
        """The calibration as JSON (written to ``path`` too when given), with names, units and the
        format version. Round-trips exactly."""
        return write_text(json.dumps(self.to_dict(), indent=dumps.pop("indent", 1), **dumps), path)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GyroCalibration:
        if d.get("format") != _FORMAT:
            raise ValueError(f"from_json: got format {d.get('format')!r}, expected {_FORMAT!r}")
        params = GyroParams.from_dict(d["params"])
        return cls(
            params=params,
            x=params.to_array(),
            std=_unplain([d["std"][n] for n in GYRO_NAMES]),
            covariance=_unplain(d["covariance"]),
            free=np.array([n in d["free"] for n in GYRO_NAMES]),
            model=d["model"],
            bias_mode=d["bias_mode"],
            bias_source=d["bias_source"],
            loss=d.get("loss", "linear"),  # files written before the robust fit was least squares
            closure_deg=_unplain(d["closure_deg"]),
            closure_rms_deg=d["closure_rms_deg"],
            closure_start_deg=_unplain(d["closure_start_deg"]),
            motions=np.array(d["motions_s"], dtype=float).reshape(-1, 2),
            dropped=[tuple(x) for x in d["dropped"]],
            weights=_unplain(d["weights"]),
            sigma=d["sigma"],
            noise_source=d.get("noise_source", _RESIDUAL_NOISE),
            searched_scale=d["searched_scale"],
            search_nfev=d.get("search_nfev", 0),
            preset=GyroParams.from_dict(d["preset"]),
            input_unit=d.get("input_unit"),  # files written before it was recorded: unknown
            gauge=d["gauge"],
            nfev=d["nfev"],
            nit=d["nit"],
            elapsed=d["elapsed"],
            # Files written before success existed claimed convergence in their message.
            success=d.get("success", True),
            message=d["message"],
        )

    @classmethod
    def from_json(cls, text_or_path: str | bytes | os.PathLike[str]) -> GyroCalibration:
        """Reads what :meth:`to_json` wrote (a JSON string or a file path)."""
        return cls.from_dict(json.loads(read_source(text_or_path)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GyroCalibration):
            return NotImplemented
        mine, theirs = self.to_dict(), other.to_dict()
        mine.pop("elapsed")
        theirs.pop("elapsed")
        return mine == theirs

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple:
        return (GyroCalibration.from_json, (self.to_json(),))

    def __repr__(self) -> str:
        f = self._fields
        head = (
            f"GyroCalibration(model={f['model']}, bias={f['bias_mode']!r}, loss={f['loss']!r}, "
            f"{len(f['closure_deg'])} motions, "
            f"closure RMS={f['closure_rms_deg']:.3g} deg (start {_rms(f['closure_start_deg']):.3g}), "
            f"sigma={f['sigma']:.3g}, nit={f['nit']}, nfev={f['nfev']}, success={f['success']})"
        )
        lines = [head] if f["success"] else [head, f"  {f['message']}"]
        for k, (name, unit) in enumerate(zip(GYRO_NAMES[: f["model"]], GYRO_UNITS, strict=False)):
            s = f["std"][k]
            err = f"+- {s:.2e}" if np.isfinite(s) else "(held)"
            lines.append(f"  {name:<5} = {f['x'][k]: .9g} {err:<11} {unit}")
        lines.append(f"  bias: {f['bias_source']}")
        lines.append(f"  gauge: {f['gauge']}")
        if f["dropped"]:
            lines.append(f"  dropped motions: {', '.join(f'{i} ({r})' for i, r in f['dropped'])}")
        return "\n".join(lines)

    __str__ = __repr__


def _rms(a: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else math.nan


def _rows(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        array = np.ascontiguousarray(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {_brief(value)}, expected an (n, 3) array") from exc
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] < 2:
        raise ValueError(f"{name}: got shape {array.shape}, expected (n, 3) with n >= 2")
    finite = np.isfinite(array)
    if not finite.all():  # over the whole array first: a reduction along rows of 3 is ten times slower
        row = int(np.flatnonzero(~finite.all(axis=1))[0])
        raise ValueError(f"{name}: row {row} is not finite, expected finite samples")
    return array


def _times(t: ArrayLike | None, rate_hz: float | None, n: int, name: str) -> NDArray[np.float64]:
    """Time stamps (s) of n samples: ``t``, or ``arange(n) / rate_hz``."""
    if t is not None:
        times = np.ascontiguousarray(np.asarray(t, dtype=np.float64).reshape(-1))
        if times.shape[0] != n:
            raise ValueError(f"{name}: got {times.shape[0]} time stamps, expected {n} (one per sample)")
        return times
    if rate_hz is None or not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: got {rate_hz!r}, expected the sample rate in Hz (> 0) when t is not given")
    return np.arange(n) / float(rate_hz)


def _spans(intervals: StaticIntervals | ArrayLike, acc_t: ArrayLike | None) -> NDArray[np.float64]:
    """(k, 2) first and last time (s) of each static interval."""
    if isinstance(intervals, StaticIntervals):
        if acc_t is None:
            times = np.arange(int(intervals.stop.max(initial=0))) / intervals.rate_hz
        else:
            times = np.asarray(acc_t, dtype=np.float64).reshape(-1)
            if times.shape[0] < int(intervals.stop.max(initial=0)):
                raise ValueError(
                    f"acc_t: got {times.shape[0]} time stamps, expected one per accelerometer sample "
                    f"(at least {int(intervals.stop.max())})"
                )
        return np.column_stack([times[intervals.start], times[intervals.stop - 1]])
    spans = np.asarray(intervals, dtype=np.float64)
    if spans.ndim != 2 or spans.shape[1] != 2 or not np.all(spans[:, 1] >= spans[:, 0]):
        raise ValueError(
            f"intervals: got an array of shape {spans.shape}, expected StaticIntervals or (k, 2) "
            "start and end times (s) with end >= start"
        )
    return spans


def _directions(accel: Any, intervals: Any, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit gravity directions of the k intervals and the variance (rad^2) of each one's tangent
    components, from an AccelCalibration and the intervals' means and spreads, or given."""
    if isinstance(accel, AccelCalibration):
        if not isinstance(intervals, StaticIntervals):
            raise TypeError(
                "accel: an AccelCalibration needs intervals=StaticIntervals (their means); "
                "pass the gravity directions as an (k, 3) array otherwise"
            )
        force = accel.apply(intervals.means)
        spread = np.mean(intervals.std**2, axis=1) / np.maximum(intervals.counts, 1)
        var = spread / np.sum(intervals.means**2, axis=1)
    else:
        force = _rows(accel, "accel") if np.ndim(accel) == 2 and len(accel) >= 2 else np.asarray(accel, float)
        var = np.zeros(len(force))
    if force.shape != (k, 3):
        raise ValueError(
            f"accel: got {force.shape[0] if force.ndim else 0} gravity directions, expected {k} "
            "(one per static interval)"
        )
    return force / np.linalg.norm(force, axis=1, keepdims=True), var


def _saturated(gyro: NDArray[np.float64], saturation: float | None) -> NDArray[np.bool_]:
    """Samples at the sensor's limit: |raw| >= saturation, or (None) an axis's extreme value held by
    three or more consecutive samples (a clipped output stays on its rail; a quantised one merely
    revisits its extreme now and then, which is not clipping)."""
    if saturation is not None:
        return np.any(np.abs(gyro) >= saturation, axis=1)
    flags = np.zeros(gyro.shape[0], dtype=bool)
    for axis in range(3):
        for rail in (gyro[:, axis].max(), gyro[:, axis].min()):
            at = gyro[:, axis] == rail
            if np.count_nonzero(at) >= RAIL_RUN_SAMPLES:  # else no run can be long enough
                flags |= _held_runs(at, RAIL_RUN_SAMPLES)
    return flags


RAIL_RUN_SAMPLES = 3  # consecutive samples on an axis's extreme that mark it as clipped


def _held_runs(at: NDArray[np.bool_], length: int) -> NDArray[np.bool_]:
    """The samples of ``at`` that lie in runs of at least ``length`` consecutive True values."""
    edges = np.diff(np.concatenate([[0], at.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    held = np.zeros(at.size, dtype=bool)
    for start, end in zip(starts, ends, strict=True):
        if end - start >= length:
            held[start:end] = True
    return held


def _select_motions(
    t: NDArray[np.float64], spans: NDArray[np.float64], clipped: NDArray[np.bool_], max_motion_s: float
) -> tuple[list[int], NDArray[np.int64], list[tuple[int, str]]]:
    """The motions between consecutive intervals that can be integrated: their indices, gyro sample
    ranges (last sample at or before the first interval's end, first at or after the next one's
    start) and the dropped ones with the reason, each warned about."""
    used, ranges, dropped = [], [], []
    for k in range(len(spans) - 1):
        t0, t1 = spans[k, 1], spans[k + 1, 0]
        i0 = int(np.searchsorted(t, t0, side="right")) - 1
        i1 = int(np.searchsorted(t, t1, side="left"))
        reason = None
        if i0 < 0 or i1 >= len(t):
            reason = f"outside the gyro log ({t[0]:.3f}-{t[-1]:.3f} s)"
        elif i1 - i0 + 1 < MIN_MOTION_SAMPLES:
            reason = f"too short to integrate ({i1 - i0 + 1} gyro samples, expected >= {MIN_MOTION_SAMPLES})"
        elif t1 - t0 > max_motion_s:
            reason = f"too long to integrate ({t1 - t0:.1f} s > max_motion_s={max_motion_s:g} s)"
        elif clipped[i0 : i1 + 1].any():
            reason = f"{int(clipped[i0 : i1 + 1].sum())} saturated gyro samples (clipped)"
        if reason is None:
            used.append(k)
            ranges.append((i0, i1))
        else:
            dropped.append((k, reason))
            warnings.warn(f"gyro: motion {k} ({t0:.2f}-{t1:.2f} s) dropped: {reason}", UserWarning, stacklevel=3)
    return used, np.array(ranges, dtype=np.int64).reshape(-1, 2), dropped


def _static_mask(t: NDArray[np.float64], spans: NDArray[np.float64]) -> NDArray[np.bool_]:
    inside = np.zeros(t.shape[0], dtype=bool)
    for a, b in spans:
        inside[np.searchsorted(t, a, "left") : np.searchsorted(t, b, "right")] = True
    return inside


def _bias(
    gyro: NDArray[np.float64], t: NDArray[np.float64], spans: NDArray[np.float64], mode: str, still_s: float | None
) -> tuple[NDArray[np.float64], str]:
    """b_g's value (held, or the start of the fit) and how it was obtained."""
    if mode == "still":
        if still_s is not None:
            pick = t < t[0] + still_s
            how = f"still: mean rate of the first {still_s:g} s"
        else:
            pick = _static_mask(t, spans[:1])
            how = f"still: mean rate of the still start ({spans[0, 0]:.2f}-{spans[0, 1]:.2f} s)"
    else:
        pick = _static_mask(t, spans)
        how = f"mean rate over all {len(spans)} static intervals"
        how = ("intervals: " + how) if mode == "intervals" else ("fit: free parameters, started at the " + how)
    if pick.sum() < 2:
        raise ValueError(
            f"bias: got {int(pick.sum())} gyro samples in the still period, expected at least 2 "
            "(do the gyro and accelerometer logs overlap in time?)"
        )
    return gyro[pick].mean(axis=0), f"{how}, {int(pick.sum())} samples"


def _earth_rate(
    t: NDArray[np.float64], spans: NDArray[np.float64], dirs: NDArray[np.float64], mode: str, latitude_deg: float
) -> tuple[NDArray[np.float64], str]:
    """c (rad/s, accelerometer frame): the Earth rate's vertical part Omega sin(latitude) u_k along the
    up direction u_k of each interval the bias mean is taken over, weighted by its gyro samples, and
    what was subtracted. The horizontal part needs the heading and is left (up to Omega cos(lat))."""
    lat = math.radians(latitude_deg)
    vertical, horizontal = EARTH_RATE * math.sin(lat), EARTH_RATE * math.cos(lat)
    if mode == "still":
        rate = vertical * dirs[0]
    else:
        counts = np.searchsorted(t, spans[:, 1], "right") - np.searchsorted(t, spans[:, 0], "left")
        rate = vertical * (counts @ dirs) / max(int(counts.sum()), 1)
    note = (
        f"; minus the Earth rate's vertical part Omega sin(lat) = {vertical:.4g} rad/s along each interval's "
        f"up direction ({np.linalg.norm(rate):.4g} rad/s on average); its horizontal part Omega cos(lat) = "
        f"{horizontal:.4g} rad/s needs the heading and stays in b_g (up to that much)"
    )
    return rate, note


def _check_overlap(t: NDArray[np.float64], spans: NDArray[np.float64]) -> None:
    inside = np.searchsorted(t, spans[:, 1], "right") - np.searchsorted(t, spans[:, 0], "left")  # as _static_mask
    if t[-1] < spans[0, 1] or t[0] > spans[-1, 0] or not np.any(inside > 0):
        raise ValueError(
            f"t: the gyro log ({t[0]:.3f}-{t[-1]:.3f} s) and the accelerometer's static intervals "
            f"({spans[0, 0]:.3f}-{spans[-1, 1]:.3f} s) do not overlap in time; expected the same clock"
        )


def _check_units(fit: _core._GyroFitDict, preset: GyroParams | None) -> None:
    """Warns when the data's scale is pi/180 (or 180/pi) of the preset's: rates in deg/s given with
    a preset in rad/s (or the reverse). Without a preset no unit is claimed."""
    if preset is None:
        return
    k = float(np.mean(np.abs(fit["theta"][6:9])))
    ratio = (fit["searched_scale"] or k) / float(np.mean(np.abs(preset.scale)))
    for factor, what in ((math.pi / 180, "deg/s given as rad/s"), (180 / math.pi, "rad/s given as deg/s")):
        if abs(ratio / factor - 1) < 0.05:
            warnings.warn(
                f"gyro: the data's scale is {ratio:.5g} x the preset's: the rates look like {what}; "
                f"K_g = {k:.5g} converts them to rad/s",
                UserWarning,
                stacklevel=3,
            )


#: The ``noise_source`` of standard errors scaled by the residual scatter.
_RESIDUAL_NOISE = "residuals: the covariance scaled by sigma^2"


def _noise_terms(
    gyro: NDArray[np.float64],
    t: NDArray[np.float64],
    spans: NDArray[np.float64],
    ranges: NDArray[np.int64],
    used: list[int],
    dir_var: NDArray[np.float64],
    density: float | None = None,
) -> NDArray[np.float64]:
    """(m, 2) per motion: the integrated raw-rate noise variance N^2 T (raw^2 s, the core scales it by
    K^2) and the variance of the two gravity directions (rad^2). N^2 is ``density`` (raw^2/Hz, a
    measured noise model) or the static samples' variance times dt."""
    if density is None:
        inside = _static_mask(t, spans)
        var_raw = float(np.mean(np.var(gyro[inside], axis=0))) if inside.sum() > 2 else 0.0
        density = var_raw * float(np.median(np.diff(t)))
    duration = t[ranges[:, 1]] - t[ranges[:, 0]]
    used_a = np.asarray(used, dtype=np.int64)
    return np.column_stack([density * duration, dir_var[used_a] + dir_var[used_a + 1]])


def _gyro_density(noise: NoiseParameters) -> float:
    """N^2 (raw^2/Hz) of a NoiseParameters of the raw gyroscope: the mean square white noise of its
    three columns (the last three of six: an IMU's accelerometer then gyroscope, as Kalibr's)."""
    if not isinstance(noise, NoiseParameters):
        raise ValueError(f"noise: got {_brief(noise)}, expected None or a NoiseParameters of the raw gyroscope")
    columns = len(noise.white_noise)
    if columns not in (3, 6):
        raise ValueError(f"noise: got a NoiseParameters of {columns} columns, expected 3 (gyroscope) or 6 (IMU)")
    white = noise.white_noise[columns - 3 :]
    if not np.all(np.isfinite(white) & (white > 0)):
        raise ValueError(f"noise.white_noise: got {white.tolist()} for the gyroscope, expected densities > 0")
    return float(np.mean(white**2))


def calibrate_gyroscope(
    gyro: ArrayLike,
    *,
    t: ArrayLike | None = None,
    rate_hz: float | None = None,
    intervals: StaticIntervals | ArrayLike,
    accel: AccelCalibration | ArrayLike,
    acc_t: ArrayLike | None = None,
    acc: ArrayLike | None = None,
    model: int = 12,
    preset: GyroParams | ArrayLike | None = None,
    bias: Literal["still", "intervals", "fit"] = "still",
    still_s: float | None = None,
    weights: Literal["auto", "equal"] | None = None,
    noise: NoiseParameters | None = None,
    loss: Literal["huber", "linear"] = "huber",
    latitude_deg: float | None = None,
    global_stage: Literal["search", "bsas"] = "search",
    seed: int = 0,
    saturation: float | None = None,
    max_motion_s: float = MAX_MOTION_S,
) -> GyroCalibration:
    """Calibrate a gyroscope from the motions between the static intervals of an accelerometer log.

    Parameters
    ----------
    gyro : (n, 3) raw gyroscope samples, any unit (counts, deg/s, rad/s).
    t : (n,) their time stamps (s), irregular allowed; or ``rate_hz`` for a regular log from t = 0.
    intervals : StaticIntervals of the accelerometer (``detect_static``; their sample indices are
        turned into times by ``acc_t``, default index / rate), or (k, 2) start and end times (s).
    accel : AccelCalibration (the directions are its calibrated interval means) or (k, 3) gravity
        directions of the intervals, in the accelerometer's frame.
    acc_t : (n_a,) time stamps of the accelerometer samples, on the gyroscope's clock.
    acc : (n_a, 3) raw accelerometer samples, for ``model=21`` (calibrated by ``accel`` and
        interpolated to the gyro's time stamps).
    model : 12 (T_g, K_g, b_g) or 21 (and the g-sensitivity G).
    preset : GyroParams or 12/21 values to start from (a datasheet's sensitivity or a previous
        calibration). None: the scale is found from the data (a path-length estimate, a coarse
        search over two decades either side on the closure cost, a golden-section polish). A preset
        whose scale is more than 1.5 times off the data's is replaced by the data's (and warned of
        when the ratio is pi/180: deg/s given as rad/s).
    bias : "still" (imu_tk's: the mean rate of the still start, the first static interval, or the
        first ``still_s`` seconds), "intervals" (the mean rate over every static interval) or "fit"
        (free parameters of the fit, started from the "intervals" mean).
    weights : "equal" (default without ``noise``, as imu_tk) or "auto" (default with it): each motion
        weighed by its predicted closure noise (the gyro's white noise integrated over its duration,
        and the two gravity directions' noise), the efficient choice when that noise is white
        (simulations reach the Cramer-Rao bound with it). On the real ros-imu sessions "equal" carried
        gravity better across sessions in 5 of 6 pairs: real closure errors are not dominated by white
        noise.
    noise : a :class:`beetlecal.noise.NoiseParameters` of the raw gyroscope (its unit, from a still
        recording: 3 columns, or 6 with the gyroscope last). Its white noise N (RMS of the three axes)
        replaces the static samples' scatter in the weights (N^2 T for a motion of T s), and the
        standard errors are then those of that noise model, (J^T W J)^-1, not rescaled by the residuals
        (``sigma`` still reports the residual scale: about 1 when the model holds). Needs ``weights``
        "auto".
    loss : "huber" (default): Huber's M-estimator on the motions' closure angles (c =
        ``beetlecal.gyro.HUBER_C``, 1.345 robust standard deviations, the scale 1.4826 x their
        median), by reweighting the motions until their weights settle; a motion spoilt by a bump or a
        misdetected hold pulls the fit no more than a bounded amount. It keeps about 95 % of least
        squares' efficiency on Gaussian errors (the Monte Carlo reaches the Cramer-Rao bound with
        it). "linear": plain least squares (imu_tk's).
    latitude_deg : the latitude (degrees), for a gyroscope good enough to see the Earth turn: with
        bias "still" or "intervals", b_g is the mean raw rate minus the Earth rate's vertical part,
        M^-1 Omega sin(latitude) u_k along each static interval's measured up direction u_k (the
        calibrated accelerometer's), averaged as the samples are. The horizontal part, Omega
        cos(latitude) towards north, is not subtracted: its direction in the sensor needs the
        heading, which a level-free recording does not give, so up to Omega cos(latitude) of it
        stays in b_g (``bias_source`` says how much). "fit" ignores it: the closures of motions
        of a few seconds cannot see the Earth rate.
    global_stage : how the scale is found without a preset: "search" (default: the path-length
        estimate, a grid over two decades either side, a golden section) or "bsas" (the
        accelerometer's global optimizer, Table 2's BSAS, over the three log K_g within the same
        two decades, seeded by ``seed``). Both end in the same Levenberg-Marquardt polish; the
        tests show they reach the same optimum and "search" in a fraction of BSAS's evaluations.
    saturation : |raw| at which the gyro clips; None: an axis's extreme value held by 3+ consecutive samples.
        Motions with clipped samples are dropped with a warning.
    max_motion_s : longer motions are dropped with a warning (a bias error grows with time).

    Returns
    -------
    GyroCalibration

    Raises
    ------
    ValueError
        Too few motions for the model, logs that do not overlap in time, motions that leave a
        combination of the parameters unobservable (named).

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> cal = bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions)
    >>> bool(abs(cal.params.scale - 1e-3).max() < 1e-5)
    True
    """
    return _finish(*_run(_prepare(gyro, locals())))


@dataclass(frozen=True)
class _Job:
    """One gyroscope calibration prepared for the core: the arguments of ``_core.gyro_calibrate``
    (``arrays`` and ``args``) and what its result needs (``how``: model, bias mode, loss; the rest as named)."""

    arrays: tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64] | None,
        NDArray[np.int64],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
    ]
    args: _core._GyroArgs
    how: tuple[int, str, str]
    latitude: float | None
    bias_source: str
    spans: NDArray[np.float64]
    dirs: NDArray[np.float64]
    used: NDArray[np.int64]
    dropped: list[tuple[int, str]]
    start: GyroParams | None
    started: float
    density: float | None  # N^2 of a given gyro noise model (raw^2/Hz), or None


def _prepare(gyro: ArrayLike, kw: dict[str, Any]) -> _Job:
    """Checks the arguments of :func:`calibrate_gyroscope` (``kw``, its keywords) and sets the job up."""
    start_time = time.perf_counter()
    raw = _rows(gyro, "gyro")
    times = _times(kw["t"], kw["rate_hz"], raw.shape[0], "t")
    model, bias, loss, latitude = kw["model"], kw["bias"], kw["loss"], kw["latitude_deg"]
    density = None if kw["noise"] is None else _gyro_density(kw["noise"])
    weights = kw["weights"] or ("equal" if density is None else "auto")
    _check_choices(model, bias, weights, loss, latitude)
    if density is not None and weights != "auto":
        raise ValueError(
            f"weights: got {weights!r} with noise=NoiseParameters, expected 'auto' (the noise model weighs "
            "each motion by its predicted closure noise)"
        )
    intervals, accel, acc_t, preset = kw["intervals"], kw["accel"], kw["acc_t"], kw["preset"]
    spans = _spans(intervals, acc_t)
    if len(spans) < 2:
        raise ValueError(
            f"intervals: got {len(spans)} static intervals, expected at least 2 (motions lie between them)"
        )
    _check_overlap(times, spans)
    dirs, dir_var = _directions(accel, intervals, len(spans))
    used, ranges, dropped = _select_motions(times, spans, _saturated(raw, kw["saturation"]), kw["max_motion_s"])
    b0, bias_source = _bias(raw, times, spans, bias, kw["still_s"])
    start = None if preset is None else (preset if isinstance(preset, GyroParams) else GyroParams.from_array(preset))
    force = _force(accel, kw["acc"], acc_t, intervals, times) if model == 21 else None
    auto = weights == "auto"
    noise = _noise_terms(raw, times, spans, ranges, used, dir_var, density) if auto else np.zeros((len(used), 2))
    used_a = np.asarray(used, dtype=np.int64)
    args: _core._GyroArgs = {
        "model": model,
        "fit_bias": bias == "fit",
        "preset": None if start is None else start.to_array().tolist(),
        "bias": [float(v) for v in b0],
        "robust": loss == "huber",
        "global_stage": kw["global_stage"],
        "seed": int(kw["seed"]),
    }
    return _Job(
        (times, raw, force, ranges, np.ascontiguousarray(dirs[used_a]), np.ascontiguousarray(dirs[used_a + 1]), noise),
        args,
        how=(model, bias, loss),
        latitude=latitude,
        bias_source=bias_source,
        spans=spans,
        dirs=dirs,
        used=used_a,
        dropped=dropped,
        start=start,
        started=start_time,
        density=density,
    )


def _check_choices(model: int, bias: str, weights: str, loss: str, latitude_deg: float | None) -> None:
    if model not in _core.GYRO_MODELS:
        raise ValueError(f"model: got {model!r}, expected 12 or 21")
    if bias not in _BIAS_MODES:
        raise ValueError(f"bias: got {bias!r}, expected one of 'still', 'intervals', 'fit'")
    if weights not in ("auto", "equal"):
        raise ValueError(f"weights: got {weights!r}, expected 'auto' or 'equal'")
    if loss not in _LOSSES:
        raise ValueError(f"loss: got {loss!r}, expected 'huber' or 'linear'")
    if latitude_deg is not None and not (np.isfinite(latitude_deg) and abs(latitude_deg) <= 90):
        raise ValueError(f"latitude_deg: got {latitude_deg!r}, expected a latitude in [-90, 90] degrees")


def _run(job: _Job) -> tuple[_Job, _core._GyroFitDict]:
    return job, _core.gyro_calibrate(*job.arrays, job.args)


def _finish(job: _Job, out: _core._GyroFitDict) -> GyroCalibration:
    """The result of the core's fit of a job; with a latitude, first the Earth rate out of the held
    bias and a second polish from the first (b_g = mean raw - M^-1 c needs M)."""
    model, bias, _ = job.how
    bias_source = job.bias_source
    if job.latitude is not None and bias != "fit":
        rate, note = _earth_rate(job.arrays[0], job.spans, job.dirs, bias, job.latitude)
        theta = np.asarray(out["theta"])
        b0 = np.asarray(job.args["bias"]) - np.linalg.solve(GyroParams.from_array(theta[:model]).M, rate)
        again: _core._GyroArgs = {**job.args, "preset": theta.tolist(), "bias": [float(v) for v in b0]}
        out = _core.gyro_calibrate(*job.arrays, again)
        bias_source += note
    elif job.latitude is not None:
        bias_source += "; latitude_deg not used (the closures do not see the Earth rate)"
    _check_units(out, job.start)
    elapsed = time.perf_counter() - job.started
    fit = _result(out, job.how, bias_source, job.spans, job.used, job.dropped, elapsed)
    return fit if job.density is None else _with_noise_model(fit, out, job.density)


def _with_input_unit(fit: GyroCalibration, unit: str | None) -> GyroCalibration:
    """``fit`` recording the unit its raw data's log stated (None: it stated none)."""
    return GyroCalibration(**{**fit.__dict__["_fields"], "input_unit": unit})


def _with_noise_model(fit: GyroCalibration, out: _core._GyroFitDict, density: float) -> GyroCalibration:
    """``fit`` with the covariance of the given noise model: the weights are 1 / the predicted
    residual standard deviation, so (J^T W J)^-1 is the covariance as it is, not times sigma^2."""
    fields = dict(fit.__dict__["_fields"])
    cov = np.asarray(out["unit_covariance"])
    fields["covariance"] = cov
    fields["std"] = np.where(fit.free, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)
    fields["noise_source"] = f"noise model: white noise N = {math.sqrt(density):.4g} raw/sqrt(Hz)"
    return GyroCalibration(**fields)


def _force(
    accel: Any, acc: ArrayLike | None, acc_t: ArrayLike | None, intervals: Any, times: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The calibrated specific force at the gyro's time stamps, for the g-sensitive model."""
    if acc is None or not isinstance(accel, AccelCalibration):
        raise ValueError(
            "acc: got None, expected the raw accelerometer samples and accel=AccelCalibration "
            "for model=21 (G needs the specific force at every gyro sample)"
        )
    samples = _rows(acc, "acc")
    at = (
        np.arange(samples.shape[0]) / intervals.rate_hz
        if acc_t is None
        else np.asarray(acc_t, dtype=np.float64).reshape(-1)
    )
    calibrated = accel.apply(samples)
    return np.ascontiguousarray(np.column_stack([np.interp(times, at, calibrated[:, j]) for j in range(3)]))


def _result(
    out: _core._GyroFitDict,
    how: tuple[int, str, str],
    bias_source: str,
    spans: NDArray[np.float64],
    used: NDArray[np.int64],
    dropped: list[tuple[int, str]],
    elapsed: float,
) -> GyroCalibration:
    model, bias, loss = how
    free = np.zeros(21, dtype=bool)
    free[np.asarray(out["free"], dtype=np.int64)] = True
    n, p = len(out["residuals"]), int(free.sum())
    sigma = math.sqrt(float(out["cost"]) / max(n - p, 1))
    cov = sigma**2 * np.asarray(out["unit_covariance"])
    std = np.where(free, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)
    theta = np.asarray(out["theta"])
    angles = np.degrees(np.asarray(out["angles"]))
    return GyroCalibration(
        params=GyroParams.from_array(theta[:model]),
        x=theta,
        std=std,
        covariance=cov,
        free=free,
        model=model,
        bias_mode=bias,
        bias_source=bias_source,
        loss=loss,
        closure_deg=angles,
        closure_rms_deg=_rms(angles),
        closure_start_deg=np.degrees(np.asarray(out["angles_start"])),
        motions=np.column_stack([spans[used, 1], spans[used + 1, 0]]),
        dropped=dropped,
        weights=np.asarray(out["weights"]),
        sigma=sigma,
        searched_scale=out["searched_scale"],
        search_nfev=int(out["search_nfev"]),
        noise_source=_RESIDUAL_NOISE,
        preset=GyroParams.from_array(np.asarray(out["start"])[:model]),
        gauge=GyroCalibration.GAUGE + (GyroCalibration.G_GAUGE if model == 21 else ""),
        nfev=int(out["nfev"]),
        nit=int(out["nit"]),
        elapsed=elapsed,
        success=bool(out["success"]),
        message=str(out["message"]),
    )


def closure_errors(
    params: GyroParams,
    gyro: ArrayLike,
    *,
    t: ArrayLike | None = None,
    rate_hz: float | None = None,
    intervals: StaticIntervals | ArrayLike,
    accel: AccelCalibration | ArrayLike,
    acc_t: ArrayLike | None = None,
    max_motion_s: float = MAX_MOTION_S,
) -> NDArray[np.float64]:
    """The closure angle (degrees) of each usable motion of a log under ``params``: how well a
    calibration carries gravity between the static intervals of data it was not fitted to.

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> err = bc.closure_errors(gyro, log.gyro, t=log.t, intervals=log.static_s, accel=log.directions)
    >>> err.shape  # one closure error per motion between holds
    (10,)
    """
    raw = _rows(gyro, "gyro")
    times = _times(t, rate_hz, raw.shape[0], "t")
    spans = _spans(intervals, acc_t)
    _check_overlap(times, spans)
    dirs, _ = _directions(accel, intervals, len(spans))
    used, ranges, _ = _select_motions(times, spans, np.zeros(raw.shape[0], dtype=bool), max_motion_s)
    used_a = np.asarray(used, dtype=np.int64)
    angles = _core.gyro_closure(
        times,
        raw,
        None,
        ranges,
        np.ascontiguousarray(dirs[used_a]),
        np.ascontiguousarray(dirs[used_a + 1]),
        params.to_array().tolist(),
    )
    return np.degrees(angles)


__all__ += ["closure_errors"]


def calibrate_gyroscope_ferraris(
    turns: dict[str, ArrayLike], *, rate_hz: float, bias: ArrayLike, angle_deg: float = 360.0
) -> GyroParams:
    """The Ferraris protocol (Ferraris et al., Sensors and Actuators A 1995; imucal's gyro half):
    turns of a known angle about each sensor axis in turn. About a fixed body axis a, the
    integral of omega is the angle times a, so M = T_g K_g solves M [U_x U_y U_z] = angle I with
    U_i the integral of raw - b over turn i (trapezoid). Each turn's direction (sign) is taken as
    the one that makes K_g positive. No g-sensitivity: the specific force is not integrated.

    Parameters
    ----------
    turns : {"x": (n, 3), "y": ..., "z": ...} raw samples of the turn about each axis.
    rate_hz : sample rate (Hz).
    bias : (3,) the gyro bias (raw units), e.g. the mean over the static parts.
    angle_deg : the angle of every turn.

    Returns
    -------
    GyroParams in rad/s per raw unit.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> rate_hz, n = 100.0, 400  # one 360 degree turn in 4 s about each axis, 1 mrad/s per count
    >>> counts = 2 * np.pi / (n / rate_hz) / 1e-3
    >>> turns = {a: np.tile(counts * np.eye(3)[i], (n, 1)) for i, a in enumerate("xyz")}
    >>> p = bc.calibrate_gyroscope_ferraris(turns, rate_hz=rate_hz, bias=[0.0, 0.0, 0.0])
    >>> p.scale.round(4)
    array([0.001, 0.001, 0.001])
    """
    if set(turns) != {"x", "y", "z"}:
        raise ValueError(f"turns: got keys {sorted(turns)}, expected 'x', 'y' and 'z'")
    b = _vector(bias, "bias", 3)
    integrals = np.column_stack(
        [np.trapezoid(_rows(turns[axis], f"turns[{axis!r}]") - b, dx=1.0 / rate_hz, axis=0) for axis in "xyz"]
    )
    m = math.radians(angle_deg) * np.linalg.inv(integrals)
    m *= np.sign(np.diag(m))[:, None]  # a turn by -angle flips the sign of its row of M
    scale = np.diag(m).copy()
    t = m / scale[None, :]
    mis = [sign * t[r, c] for r, c, sign in _T_CELLS]
    return GyroParams(mis, scale, b)


__all__ += ["calibrate_gyroscope_ferraris"]
