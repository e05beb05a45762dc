"""Magnetometer calibration (hard and soft iron) from the accelerometer's principle: in a steady
field a calibrated triaxial sensor reads a constant magnitude, |h_i| = F with h = W (m - b).

The fit runs in the Rust core (``beetlecal._core``): an algebraic quadric start, then
Levenberg-Marquardt on r_i = |h_i| - F over all samples, with squares or a robust loss, the
coverage checked and the unobservable rotation of the frame held (or, with the accelerometer's
samples, seen through the dip angle).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._calibration_schema import read_source, write_text
from ._checks import _as_rows, _brief, _integer, _num, _real
from ._imports import held_import
from .logs.io import MAG_UNITS, LogData
from .logs.simulate import TIME_UNIT_SECONDS
from .model import STANDARD_GRAVITY, _theta
from .params import AccelParams

__all__ = [
    "MAG_MODELS",
    "MAG_NAMES",
    "MagCalibration",
    "MagCoverage",
    "MagSimulation",
    "calibrate_magnetometer",
    "magnetometer_cramer_rao",
    "simulate_magnetometer",
    "simulate_magnetometer_along",
]

#: Names of the 13 parameters: hard iron b, soft iron W (row-major), cos_dip = up . h / norm(h).
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> len(bc.MAG_NAMES), bc.MAG_NAMES[:4], bc.MAG_NAMES[-1]
#: (13, ('b_x', 'b_y', 'b_z', 'W_xx'), 'cos_dip')
MAG_NAMES: tuple[str, ...] = tuple(_core.MAG_NAMES)
#: The models, simplest first.
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> bc.MAG_MODELS  # model= of calibrate_magnetometer; "full" needs the accelerometer
#: ('hard', 'diagonal', 'ellipsoid', 'full')
MAG_MODELS: tuple[str, ...] = tuple(_core.MAG_MODELS)
_FORMAT = "beetlecal.MagCalibration/1"
#: Counts per microtesla of a simulated magnetometer in "counts" (:meth:`MagSimulation.in_unit`):
#: 0.15 uT per count, a common 16-bit part's resolution.
COUNTS_PER_UT: float = 1 / 0.15
_LOSSES = ("l2", "huber", "cauchy")


def _frozen(a: Any, dtype: Any = np.float64) -> NDArray[Any]:
    array = np.array(a, dtype=dtype)
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class MagCoverage:
    """How much of the sphere the motion covered, about the start's centre.

    Attributes
    ----------
    counts : (bands, sectors) samples per equal-area cell (bands of equal height in z).
    fraction : fraction of the cells holding a sample.
    scatter : (3,) eigenvalues of the mean u u^T of the unit raw directions u, ascending
        (1/3 each for an even cover; the smallest near 0 for a planar motion).
    thinnest, widest : (3,) the eigenvectors of the smallest and largest.

    Examples
    --------
    >>> import beetlecal as bc
    >>> cal = bc.calibrate_magnetometer(bc.simulate_magnetometer(500, seed=0).mag, field=50.0)
    >>> bool(0.5 < cal.coverage.fraction <= 1.0)
    True
    """

    counts: NDArray[np.float64]
    fraction: float
    scatter: NDArray[np.float64]
    thinnest: NDArray[np.float64]
    widest: NDArray[np.float64]

    @classmethod
    def _from(cls, d: dict[str, Any]) -> MagCoverage:
        return cls(
            counts=_frozen(d["counts"]),
            fraction=float(d["fraction"]),
            scatter=_frozen(d["scatter"]),
            thinnest=_frozen(d["thinnest"]),
            widest=_frozen(d["widest"]),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "counts": self.counts.tolist(),
            "fraction": self.fraction,
            "scatter": self.scatter.tolist(),
            "thinnest": self.thinnest.tolist(),
            "widest": self.widest.tolist(),
        }


def _segments(flagged: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs [start, stop) of consecutive flagged samples."""
    edges = np.diff(np.concatenate([[0], flagged.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=False))


class MagCalibration:
    """The result of :func:`calibrate_magnetometer` (immutable).

    Attributes
    ----------
    x : (13,) the estimate in MAG_NAMES order: b (3, units of mag), W (9, row-major), cos_dip.
    hard_iron : (3,) b. soft_iron : (3, 3) W. Calibrated h = W (m - b).
    std : (13,) standard errors (NaN for held parameters); covariance : (13, 13), from the
        residual scatter (sigma^2 = sum r^2 / (n - p), scipy's convention) times the sandwich
        A^+ (J^T W^2 J) A^+ (A = J^T W J; A^+ for squares without balance).
    sigma : float, the residual noise estimate (units of h). field : F used (1: unit sphere).
    field_known : bool. model : str fitted; requested_model : str asked for.
    gauge : str, how the frame's rotation is held. loss : str. balance : bool.
    dip_deg : float or None, asin(-cos_dip) in degrees with the tie.
    coverage : MagCoverage. singular_values : (p,) of the Jacobian with unit columns, descending (their
        squares sum to p).
    residuals : (n,) r_i = |h_i| - F. dip_residuals : (n,) or empty.
    flagged : (n,) bool, |r_i| > 5 robust standard deviations (or excluded); segments : runs
        [start, stop) of flagged samples. weights : (n,) or empty (all 1).
    warnings : tuple of str (a reduced model names what it held). cost, nfev, elapsed.
    success : bool, scipy's meaning: False when a Levenberg-Marquardt run of the fitted model
        ended on its step cap before converging; ``message`` : str says which.
    accel_covariance : (13, 13), the accelerometer calibration's share of ``covariance`` when the
        frame is tied to it (``accel=`` an AccelCalibration, which carries its covariance): first
        order, G C_a G^T with G the tied estimate's response to the accelerometer's parameters.
        Zero otherwise (bare AccelParams are taken as exact).
    unit : str or None, the raw samples' unit ("uT", "nT", "mG", "gauss", "counts": a log's
        ``mag_unit``, or ``unit=``); b is in it. None: not said.

    Examples
    --------
    >>> import beetlecal as bc
    >>> cal = bc.calibrate_magnetometer(bc.simulate_magnetometer(500, seed=0).mag, field=50.0)
    >>> bc.MagCalibration.from_json(cal.to_json()).model
    'ellipsoid'
    """

    _FIELDS = (
        "x",
        "std",
        "covariance",
        "sigma",
        "field",
        "field_known",
        "model",
        "requested_model",
        "gauge",
        "loss",
        "balance",
        "tied",
        "coverage",
        "singular_values",
        "residuals",
        "dip_residuals",
        "flagged",
        "weights",
        "warnings",
        "cost",
        "nfev",
        "elapsed",
        "success",
        "message",
        "unit",
        "accel_covariance",
    )

    def __init__(self, **fields: Any) -> None:
        fields.setdefault("unit", None)  # files and callers from before the unit was recorded
        fields.setdefault("accel_covariance", _frozen(np.zeros((13, 13))))
        for name in self._FIELDS:
            object.__setattr__(self, name, fields[name])

    x: NDArray[np.float64]
    std: NDArray[np.float64]
    covariance: NDArray[np.float64]
    sigma: float
    field: float
    field_known: bool
    model: str
    requested_model: str
    gauge: str
    loss: str
    balance: bool
    tied: bool
    coverage: MagCoverage
    singular_values: NDArray[np.float64]
    residuals: NDArray[np.float64]
    dip_residuals: NDArray[np.float64]
    flagged: NDArray[np.bool_]
    weights: NDArray[np.float64]
    warnings: tuple[str, ...]
    cost: float
    nfev: int
    elapsed: float
    success: bool
    message: str
    unit: str | None
    accel_covariance: NDArray[np.float64]

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"MagCalibration is immutable: cannot set {name!r}")

    @property
    def hard_iron(self) -> NDArray[np.float64]:
        return self.x[:3]

    @property
    def soft_iron(self) -> NDArray[np.float64]:
        return self.x[3:12].reshape(3, 3)

    @property
    def dip_deg(self) -> float | None:
        return float(np.degrees(np.arcsin(-self.x[12]))) if self.tied else None

    @property
    def segments(self) -> list[tuple[int, int]]:
        return _segments(self.flagged)

    def apply(self, mag: ArrayLike) -> NDArray[np.float64]:
        """Calibrated field h = W (m - b), shape (n, 3), in units of F (of the local field when
        F was not given)."""
        return _core.mag_apply(self.x, _as_rows(mag, "mag"))

    def cramer_rao(self, mag: ArrayLike, noise: float) -> NDArray[np.float64]:
        """The Cramer-Rao bound (13, 13) at this estimate for samples ``mag`` with raw noise
        ``noise`` per axis (see :func:`magnetometer_cramer_rao`)."""
        return magnetometer_cramer_rao(
            mag, self.x, model=self.model, field=self.field if self.field_known else None, noise=noise
        )

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        nan = lambda v: None if not np.isfinite(v) else float(v)
        return {
            "format": _FORMAT,
            "parameter_names": list(MAG_NAMES),
            "units": {
                "b": self.unit or "units of mag",
                "W": f"units of h per {self.unit or 'unit of mag'}",
                "cos_dip": "1",
                "h": "units of field" if self.field_known else "local field magnitude (unit sphere)",
            },
            "x": self.x.tolist(),
            "std": [nan(s) for s in self.std],
            "covariance": [[nan(c) for c in row] for row in self.covariance],
            "sigma": self.sigma,
            "field": self.field,
            "field_known": self.field_known,
            "model": self.model,
            "requested_model": self.requested_model,
            "gauge": self.gauge,
            "loss": self.loss,
            "balance": self.balance,
            "tied": self.tied,
            "coverage": self.coverage.to_dict(),
            "singular_values": self.singular_values.tolist(),
            "residuals": self.residuals.tolist(),
            "dip_residuals": self.dip_residuals.tolist(),
            "flagged": self.flagged.tolist(),
            "weights": self.weights.tolist(),
            "warnings": list(self.warnings),
            "cost": self.cost,
            "nfev": self.nfev,
            "elapsed": self.elapsed,
            "success": self.success,
            "message": self.message,
            "unit": self.unit,
            "accel_covariance": self.accel_covariance.tolist(),
        }

    def to_json(self, path: str | os.PathLike[str] | None = None, **dumps: Any) -> str:
        """The calibration as JSON (written to ``path`` too when given); round-trips exactly."""
        return write_text(json.dumps(self.to_dict(), indent=dumps.pop("indent", 1), **dumps), path)

    @classmethod
    def from_json(cls, text_or_path: str | bytes | os.PathLike[str]) -> MagCalibration:
        """Reads what :meth:`to_json` wrote (a JSON string or bytes, or a file path or PathLike)."""
        d = json.loads(read_source(text_or_path))
        if d.get("format") != _FORMAT:
            raise ValueError(f"from_json: got format {d.get('format')!r}, expected {_FORMAT!r}")
        nan = lambda v: np.nan if v is None else v
        arrays = {k: _frozen(d[k]) for k in ("x", "singular_values", "residuals", "dip_residuals", "weights")}
        if "accel_covariance" in d:
            arrays["accel_covariance"] = _frozen(d["accel_covariance"])
        # Files written before success existed carry neither key; their fits claimed nothing.
        return cls(
            **{
                "success": True,
                "message": "",
                **d,
                **arrays,
                "std": _frozen([nan(s) for s in d["std"]]),
                "covariance": _frozen([[nan(c) for c in row] for row in d["covariance"]]),
                "flagged": _frozen(d["flagged"], bool),
                "coverage": MagCoverage._from(d["coverage"]),
                "warnings": tuple(d["warnings"]),
            }
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MagCalibration):
            return NotImplemented
        mine, theirs = self.to_dict(), other.to_dict()
        mine.pop("elapsed")
        theirs.pop("elapsed")
        return mine == theirs

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple:
        return (MagCalibration.from_json, (self.to_json(),))

    def __repr__(self) -> str:
        rms = float(np.sqrt(np.mean(self.residuals**2)))
        unit = "" if self.field_known else " (unit sphere)"
        head = (
            f"MagCalibration(model={self.model!r}, loss={self.loss!r}, balance={self.balance}, "
            f"data in {self.unit or 'units of mag'}, "
            f"F={self.field:.6g}{unit}, residual RMS={rms:.3g}, sigma={self.sigma:.3g}, "
            f"coverage={100 * self.coverage.fraction:.0f} %, flagged={int(self.flagged.sum())}, nfev={self.nfev}, "
            f"success={self.success})"
        )
        lines = [head] if self.success else [head, f"  {self.message}"]
        free = np.isfinite(self.std)
        for name, v, s, f in zip(MAG_NAMES, self.x, self.std, free, strict=False):
            if name == "cos_dip" and not self.tied:
                continue
            err = f"+- {s:.2e}" if f else "(held)"
            lines.append(f"  {name:<7} = {v: .9g} {err}")
        if self.tied:
            lines.append(f"  dip     = {self.dip_deg:.4f} deg")
            shared = "include" if np.any(self.accel_covariance) else "exclude (accel given without a covariance)"
            lines.append(f"  error bars {shared} the accelerometer calibration's uncertainty")
        lines.append(f"  gauge: {self.gauge}")
        lines.append(
            "  coverage: direction scatter eigenvalues " + ", ".join(f"{e:.3f}" for e in self.coverage.scatter)
        )
        lines.extend(f"  warning: {w}" for w in self.warnings)
        return "\n".join(lines)

    __str__ = __repr__


def _field(field: float | None) -> float | None:
    if field is None:
        return None
    f = _real(field, "field", "None or a finite field magnitude > 0")
    if not (np.isfinite(f) and f > 0):
        raise ValueError(f"field: got {_num(f)}, expected None or a finite field magnitude > 0")
    return f


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name}: got {_brief(value)}, expected one of {', '.join(map(repr, choices))}")
    return value


def _exclude(exclude: ArrayLike | None, n: int) -> list[bool] | None:
    if exclude is None:
        return None
    mask = np.asarray(exclude)
    if mask.dtype != bool or mask.shape != (n,):
        raise ValueError(
            f"exclude: got an array of shape {mask.shape} and dtype {mask.dtype}, "
            f"expected a boolean mask of shape ({n},)"
        )
    return mask.tolist()


def calibrate_magnetometer(
    mag: ArrayLike,
    *,
    field: float | None = None,
    model: Literal["hard", "diagonal", "ellipsoid", "full"] = "ellipsoid",
    accel: AccelParams | ArrayLike | Any | None = None,
    acc: ArrayLike | None = None,
    loss: Literal["l2", "huber", "cauchy"] = "l2",
    balance: bool = False,
    exclude: ArrayLike | None = None,
    unit: str | None = None,
) -> MagCalibration:
    """Calibrate a magnetometer waved around in a steady field.

    Parameters
    ----------
    mag : (n, 3) or LogData
        Raw samples, continuous (the sensor turned through many orientations); 10 per free
        parameter at least. A :class:`~beetlecal.LogData` gives its magnetometer columns and
        their unit (``mag_unit``); one without them is refused in one line.
    field : float, optional
        The local field magnitude F (e.g. from a geomagnetic model) in the units wanted for h.
        None: the unit sphere (h in units of the local field).
    model : "hard" (b; W = I with the field known, else an isotropic scale), "diagonal" (b and
        three scales), "ellipsoid" (b and a symmetric W, 9 parameters: the frame rotation that
        |h| cannot see is held by the symmetry), "full" (b and a general W, 12: only with the
        accelerometer, whose dip angle sees the rotation).
    accel, acc : the accelerometer's calibration (AccelCalibration, AccelParams or 15 values)
        and its raw samples simultaneous with ``mag`` (slow motion: specific force ~ -gravity).
        Adds the residual up_i . h_i/|h_i| - cos_dip, the dip angle being constant, which ties
        the magnetometer's frame to the accelerometer's. An AccelCalibration's own uncertainty is
        carried into the error bars (first order: ``accel_covariance``; 2 refits per free
        accelerometer parameter on at most ``ACCEL_SENSITIVITY_SAMPLES`` samples); it is not
        negligible (the error bars of b and cos_dip were 20-50 % too small without it at 2 10^4
        samples and 30 holds). AccelParams or values are taken as exact.
    loss : "l2" (least squares), "huber" or "cauchy" (robust: the core's Levenberg-Marquardt on rows
        rescaled as ``scipy.optimize.least_squares`` does, the one the accelerometer's ``robust=`` uses;
        thresholds 1.345 and 2.385 robust standard deviations of the residuals).
    balance : weight the samples so that each occupied coverage cell (equal-area cells of the
        raw directions about the start's centre) carries the same total weight: a pile-up in
        one orientation then counts once. False: every sample weighs 1.
    exclude : (n,) bool, samples to leave out (known local disturbances).
    unit : str, optional
        The samples' unit, recorded in the result (``beetlecal.logs.io.MAG_UNITS``); default:
        a LogData's ``mag_unit``, else not said. The fit is the same in any unit: rescaling the
        samples by k rescales b by k and W by 1/k (with F in the units wanted for h).

    Returns
    -------
    MagCalibration

    Raises
    ------
    ValueError
        Naming the argument: too few samples, saturated axes, a single orientation, planar or
        narrow motion (with the motion to record), an implausible field, a bad option.

    Examples
    --------
    >>> import beetlecal as bc
    >>> sim = bc.simulate_magnetometer(500, seed=0)
    >>> cal = bc.calibrate_magnetometer(sim.mag, field=50.0)
    >>> cal.hard_iron.round(1)  # the simulation's hard iron is (12, -30, 7.5)
    array([ 11.9, -30. ,   7.5])
    """
    data, unit = _mag_and_unit(mag, unit)
    if isinstance(acc, LogData):
        acc = acc.sensor("acc")
    f = _field(field)
    model = _choice("model", model, MAG_MODELS)  # type: ignore[assignment]
    loss = _choice("loss", loss, _LOSSES)  # type: ignore[assignment]
    if (accel is None) != (acc is None):
        raise ValueError(
            f"accel: got {'no' if accel is None else 'an'} accelerometer calibration and "
            f"{'no' if acc is None else ''} acc samples, expected both or neither"
        )
    accel_theta = None if accel is None else _theta(accel, "accel").tolist()
    acc_rows = None if acc is None else _as_rows(acc, "acc")
    start = time.perf_counter()
    mask = _exclude(exclude, len(data))
    out = _core.calibrate_magnetometer(data, model, f, loss, bool(balance), mask, accel_theta, acc_rows)
    accel_share, accel_cov = None, _accel_covariance(accel)
    if acc_rows is not None and accel_theta is not None and accel_cov is not None:
        fit = lambda theta, rows: _core.calibrate_magnetometer(  # noqa: E731
            data[rows], str(out["model"]), f, loss, bool(balance), _subset(mask, rows), theta, acc_rows[rows]
        )["theta"]
        accel_share = _accel_share(fit, np.asarray(accel_theta), accel_cov, len(data))
    elapsed = time.perf_counter() - start
    return _result(out, model, loss, bool(balance), f is not None, accel is not None, elapsed, unit, accel_share)


#: The samples (every k-th) on which the tied fit's response to the accelerometer's parameters is
#: measured: a systematic change of "up" moves the estimate by an average over the samples, which
#: a subset of this size gives to a few per cent, at a fraction of a full fit's cost.
ACCEL_SENSITIVITY_SAMPLES: int = 5_000


def _accel_covariance(accel: Any) -> NDArray[np.float64] | None:
    """The accelerometer calibration's (15, 15) covariance (NaN, for held parameters, as 0), or
    None when ``accel`` is bare parameters or the covariance is all zero."""
    cov = getattr(accel, "covariance", None)
    if cov is None:
        return None
    cov = np.nan_to_num(np.asarray(cov, dtype=np.float64).reshape(15, 15), nan=0.0)
    return cov if np.any(cov) else None


def _subset(mask: list[bool] | None, rows: slice) -> list[bool] | None:
    return None if mask is None else list(np.asarray(mask)[rows])


def _accel_share(fit: Any, theta: NDArray[np.float64], cov: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """G C_a G^T, the first-order share of the accelerometer's covariance C_a in the tied estimate:
    G's columns along each principal direction v_k of C_a (standard deviation s_k) are central
    differences of refits, (x(theta + s_k v_k) - x(theta - s_k v_k)) / 2 (one standard deviation:
    well inside the linear range), on every k-th sample (``ACCEL_SENSITIVITY_SAMPLES``)."""
    rows = slice(None, None, max(1, n // ACCEL_SENSITIVITY_SAMPLES))
    values, vectors = np.linalg.eigh((cov + cov.T) / 2)
    share = np.zeros((13, 13))
    for s2, v in zip(values, vectors.T, strict=True):
        if s2 <= 1e-12 * values.max():
            continue
        step = np.sqrt(s2) * v
        column = (np.asarray(fit((theta + step).tolist(), rows)) - np.asarray(fit((theta - step).tolist(), rows))) / 2
        share += np.outer(column, column)
    return share


def _mag_and_unit(mag: Any, unit: str | None) -> tuple[NDArray[np.float64], str | None]:
    """(samples, unit): a LogData's magnetometer columns and unit, or an array and ``unit``."""
    if unit is not None and unit not in MAG_UNITS:
        raise ValueError(f"unit: got {_brief(unit)}, expected None or one of {', '.join(map(repr, MAG_UNITS))}")
    if isinstance(mag, LogData):
        return _as_rows(mag.sensor("mag"), "mag"), unit if unit is not None else mag.mag_unit
    return _as_rows(mag, "mag"), unit


def _result(
    out: Mapping[str, Any],
    requested: str,
    loss: str,
    balance: bool,
    field_known: bool,
    tied: bool,
    elapsed: float,
    unit: str | None = None,
    accel_share: NDArray[np.float64] | None = None,
) -> MagCalibration:
    unit_covariance = np.asarray(out["unit_covariance"])
    sigma = float(out["sigma"])
    free = np.asarray(out["free"], dtype=bool)
    share = np.zeros((13, 13)) if accel_share is None else np.where(np.outer(free, free), accel_share, 0.0)
    cov = sigma**2 * unit_covariance + share
    std = np.where(free, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)
    return MagCalibration(
        x=_frozen(out["theta"]),
        std=_frozen(std),
        covariance=_frozen(cov),
        sigma=sigma,
        field=float(out["field"]),
        field_known=field_known,
        model=str(out["model"]),
        requested_model=requested,
        gauge=str(out["gauge"]),
        loss=loss,
        balance=balance,
        tied=tied,
        coverage=MagCoverage._from(out["coverage"]),
        singular_values=_frozen(out["singular_values"]),
        residuals=_frozen(out["residuals"]),
        dip_residuals=_frozen(out["dip_residuals"]),
        flagged=_frozen(out["flagged"], bool),
        weights=_frozen(out["weights"]),
        warnings=tuple(out["warnings"]),
        cost=float(out["cost"]),
        nfev=int(out["nfev"]),
        success=bool(out["success"]),
        message=str(out["message"]),
        elapsed=elapsed,
        unit=unit,
        accel_covariance=_frozen(share),
    )


def magnetometer_cramer_rao(
    mag: ArrayLike,
    theta: ArrayLike,
    *,
    model: str = "ellipsoid",
    field: float | None = None,
    noise: float,
    up: ArrayLike | None = None,
    up_noise: float | None = None,
) -> NDArray[np.float64]:
    """The Cramer-Rao bound (13, 13) on the parameters of ``model`` for samples ``mag`` of a
    sensor with parameters ``theta`` (13 values, MAG_NAMES order) and isotropic raw noise
    ``noise`` per axis: (sum_i J_i^T C_i^-1 J_i)^+. Without the tie, J_i = d r_i / d theta and
    C_i = noise^2 norm(W^T u_i)^2, the variance of r_i to first order. With ``up`` ((n, 3), the
    true unit "up" of each sample) and ``up_noise`` (the noise of its direction, radians per
    axis: the specific force's noise over g), the tied bound: J_i adds the dip residual's row and
    C_i is the 2 x 2 covariance of (r_i, s_i), which share the magnetometer's noise; the
    accelerometer's calibration is taken as known. Held parameters have zero rows.

    Examples
    --------
    >>> import beetlecal as bc
    >>> sim = bc.simulate_magnetometer(500, seed=0)
    >>> bc.magnetometer_cramer_rao(sim.mag, sim.theta, noise=0.2).shape
    (13, 13)
    >>> tied = bc.magnetometer_cramer_rao(sim.mag, sim.theta, model="full", field=50.0, noise=0.2,
    ...                                   up=sim.up, up_noise=0.02 / 9.81)
    >>> bool(tied[12, 12] > 0)  # cos_dip is estimated with the tie
    True
    """
    t = np.asarray(theta, dtype=np.float64).reshape(-1)
    noise = _real(noise, "noise", "a finite noise > 0 (units of mag)")
    if (up is None) != (up_noise is None):
        raise ValueError("up: got only one of up and up_noise, expected both or neither")
    up_rows = None if up is None else _as_rows(up, "up")
    spread = None if up_noise is None else _real(up_noise, "up_noise", "a finite noise >= 0 (radians)")
    return _core.mag_cramer_rao(
        _as_rows(mag, "mag"), t, _choice("model", model, MAG_MODELS), _field(field), noise, up_rows, spread
    )


class MagSimulation(NamedTuple):
    """What :func:`simulate_magnetometer` returns.

    Examples
    --------
    >>> import beetlecal as bc
    >>> sim = bc.simulate_magnetometer(200, seed=0)
    >>> sim.theta.shape  # the true parameters, in the order of MAG_NAMES
    (13,)
    """

    mag: NDArray[np.float64]
    """(n, 3) raw magnetometer samples."""
    acc: NDArray[np.float64]
    """(n, 3) raw accelerometer samples (ideal accelerometer: ``accel``)."""
    theta: NDArray[np.float64]
    """(13,) the true parameters (MAG_NAMES order; cos_dip = -sin(dip))."""
    accel: NDArray[np.float64]
    """(15,) the accelerometer's parameters (K = 1, no bias: raw = specific force)."""
    up: NDArray[np.float64]
    """(n, 3) the true unit "up" in the accelerometer's frame."""

    def in_unit(self, unit: str, *, counts_per_ut: float = COUNTS_PER_UT, offset: float = 0.0) -> MagSimulation:
        """The same recording with the magnetometer in ``unit`` (``beetlecal.logs.io.MAG_UNITS``;
        the simulation's is uT): m' = k m + ``offset``, k the unit's per-microtesla (``counts_per_ut``
        for "counts"), and the truth with it: b' = k b + offset, W' = W / k (h still in uT).

        Examples
        --------
        >>> import beetlecal as bc
        >>> sim = bc.simulate_magnetometer(200, seed=0)
        >>> float(sim.in_unit("nT").theta[0])  # the hard iron's x, 12 uT
        12000.0
        """
        per_ut = MAG_UNITS.get(unit, 0.0) if unit != "counts" else 1.0 / _real(counts_per_ut, "counts_per_ut", "> 0")
        if unit not in MAG_UNITS or not per_ut or per_ut <= 0:
            raise ValueError(f"unit: got {_brief(unit)}, expected one of {', '.join(map(repr, MAG_UNITS))}")
        k, o = 1.0 / per_ut, _real(offset, "offset", "a finite offset")
        theta = np.concatenate([k * self.theta[:3] + o, self.theta[3:12] / k, self.theta[12:]])
        return self._replace(mag=k * self.mag + o, theta=theta)

    def table(
        self,
        unit: str = "uT",
        *,
        rate_hz: float = 100.0,
        time_unit: str = "s",
        style: Literal["plain", "phone"] = "plain",
        acc: bool = False,
    ) -> tuple[list[str], NDArray[np.float64]]:
        """(column names, (n, m) table) of a log of the recording: time at ``rate_hz`` in
        ``time_unit``, the magnetometer (already in ``unit``: see :meth:`in_unit`), and with
        ``acc`` the accelerometer (m/s^2). ``style`` "plain" names ``t[s]``, ``mag_x[uT]`` (no spaces:
        any delimiter);
        "phone" as phyphox exports: ``Time (s)``, ``Magnetic field x (µT)``, ``Absolute field``.

        Examples
        --------
        >>> import beetlecal as bc
        >>> names, data = bc.simulate_magnetometer(100, seed=0).table(rate_hz=50.0, time_unit="ms")
        >>> names, data.shape, float(data[1, 0])
        (['t[ms]', 'mag_x[uT]', 'mag_y[uT]', 'mag_z[uT]'], (100, 4), 20.0)
        """
        t = np.arange(len(self.mag)) / _real(rate_hz, "rate_hz", "> 0") / TIME_UNIT_SECONDS[time_unit]
        shown = "µT" if unit == "uT" and style == "phone" else unit
        if style == "phone":
            names = [f"Time ({time_unit})", *(f"Magnetic field {a} ({shown})" for a in "xyz")]
            cols = [t, *self.mag.T]
            names.append(f"Absolute field ({shown})")
            cols.append(np.linalg.norm(self.mag, axis=1))
        else:
            names, cols = [f"t[{time_unit}]", *(f"mag_{a}[{shown}]" for a in "xyz")], [t, *self.mag.T]
        if acc:
            names += [f"acc_{a}[m/s^2]" for a in "xyz"]
            cols += list(self.acc.T)
        return names, np.column_stack(cols)

    def to_text(
        self, path: Any, unit: str = "uT", *, delimiter: str = ",", header: str = "plain", **table: Any
    ) -> None:
        """Write :meth:`table` as text (``header`` "plain" or "comment": ``# t[s] ...``), 17
        significant digits, so a reader gets the same float64.

        Examples
        --------
        >>> import os, tempfile
        >>> import numpy as np
        >>> import beetlecal as bc
        >>> sim = bc.simulate_magnetometer(100, seed=0)
        >>> path = os.path.join(tempfile.mkdtemp(), "mag.txt")
        >>> sim.to_text(path, delimiter=" ", header="comment")
        >>> bool(np.array_equal(bc.load_log(path).mag, sim.mag))
        True
        """
        names, data = self.table(unit, **table)
        head = delimiter.join(names)
        lines = [head if header == "plain" else f"# {head}"]
        lines += [delimiter.join(repr(float(v)) for v in row) for row in data]
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")

    def to_dataframe(self, unit: str = "uT", **table: Any) -> Any:
        """:meth:`table` as a pandas DataFrame (pandas needed).

        Examples
        --------
        >>> import beetlecal as bc
        >>> bc.load_log(bc.simulate_magnetometer(100, seed=0).to_dataframe(style="phone")).mag_unit
        'uT'
        """
        pd = held_import("pandas", "MagSimulation.to_dataframe needs pandas (pip install pandas)")
        names, data = self.table(unit, **table)
        return pd.DataFrame(data, columns=names)


def _rotations(n: int, motion: str, rng: np.random.Generator) -> NDArray[np.float64]:
    """(n, 3, 3) body-from-world rotations: "waved" (smooth random Euler angles, continuous),
    "uniform" (independent, uniform), "planar" (yaw only), "single" (one orientation)."""
    if motion == "uniform":
        q = rng.standard_normal((n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        w, x, y, z = q.T
        r = np.stack(
            [
                1 - 2 * (y * y + z * z),
                2 * (x * y - z * w),
                2 * (x * z + y * w),
                2 * (x * y + z * w),
                1 - 2 * (x * x + z * z),
                2 * (y * z - x * w),
                2 * (x * z - y * w),
                2 * (y * z + x * w),
                1 - 2 * (x * x + y * y),
            ],
            axis=1,
        )
        return r.reshape(n, 3, 3)
    t = np.linspace(0.0, 1.0, n)
    angles = np.zeros((3, n))
    if motion in ("waved", "planar"):
        for k in range(1 if motion == "planar" else 3):
            freq = rng.uniform(2.0, 6.0, size=3)
            phase = rng.uniform(0, 2 * np.pi, size=3)
            angles[k] = np.pi * np.sum(np.sin(2 * np.pi * freq[:, None] * t + phase[:, None]), axis=0) / 1.5
    c, s = np.cos(angles), np.sin(angles)
    rz = np.array([[c[0], -s[0], 0 * c[0]], [s[0], c[0], 0 * c[0]], [0 * c[0], 0 * c[0], 1 + 0 * c[0]]])
    ry = np.array([[c[1], 0 * c[1], s[1]], [0 * c[1], 1 + 0 * c[1], 0 * c[1]], [-s[1], 0 * c[1], c[1]]])
    rx = np.array([[1 + 0 * c[2], 0 * c[2], 0 * c[2]], [0 * c[2], c[2], -s[2]], [0 * c[2], s[2], c[2]]])
    world_from_body = np.einsum("ijn,jkn,kln->nil", rz, ry, rx)
    return np.swapaxes(world_from_body, 1, 2)


#: The simulations' default hard iron b and soft iron W (h = W (m - b)).
_HARD_IRON = (12.0, -30.0, 7.5)
_SOFT_IRON = ((1.08, 0.04, -0.03), (0.04, 0.93, 0.02), (-0.03, 0.02, 1.01))


def _raw(
    h_body: NDArray[np.float64], soft_iron: ArrayLike, hard_iron: ArrayLike, noise: float, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Raw samples m = W^-1 h + b + noise of the field h (n, 3) in the sensor's frame, and W, b."""
    w = np.array(soft_iron, dtype=np.float64).reshape(3, 3)
    b = np.array(hard_iron, dtype=np.float64).reshape(3)
    return np.linalg.solve(w, h_body.T).T + b + noise * rng.standard_normal(h_body.shape), w, b


def simulate_magnetometer(
    n: int = 2000,
    *,
    hard_iron: ArrayLike = _HARD_IRON,
    soft_iron: ArrayLike = _SOFT_IRON,
    field: float = 50.0,
    dip_deg: float = 60.0,
    noise: float = 0.2,
    accel_noise: float = 0.02,
    motion: Literal["waved", "uniform", "planar", "single"] = "waved",
    seed: int | None = None,
) -> MagSimulation:
    """Samples of a magnetometer (and an ideal accelerometer) moved through orientations in a
    steady field of magnitude ``field`` and dip ``dip_deg``: m = W^-1 h + b + noise, with h the
    field in the accelerometer's frame, W = ``soft_iron`` (the calibration's h = W (m - b)) and
    b = ``hard_iron``; acc = g up + noise (slow motion). ``noise`` and ``accel_noise`` are
    standard deviations per axis (units of mag; m/s^2).

    Examples
    --------
    >>> import beetlecal as bc
    >>> sim = bc.simulate_magnetometer(500, seed=0)
    >>> sim.mag.shape, sim.acc.shape
    ((500, 3), (500, 3))
    """
    n = _integer(n, "n", 1, "an integer >= 1")
    rng = np.random.default_rng(seed)
    rot = _rotations(n, _choice("motion", motion, ("waved", "uniform", "planar", "single")), rng)
    dip = np.radians(_real(dip_deg, "dip_deg", "an angle in degrees"))
    h_world = field * np.array([np.cos(dip), 0.0, -np.sin(dip)])
    up = rot @ np.array([0.0, 0.0, 1.0])
    mag, w, b = _raw(rot @ h_world, soft_iron, hard_iron, noise, rng)
    acc = STANDARD_GRAVITY * up + accel_noise * rng.standard_normal((n, 3))
    theta = np.concatenate([b, w.reshape(-1), [-np.sin(dip)]])
    accel = AccelParams.from_array(np.r_[np.ones(3), np.zeros(12)]).to_array()
    return MagSimulation(mag=mag, acc=acc, theta=theta, accel=accel, up=up)


def _turned(omega: NDArray[np.float64], t: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 3) a fixed world vector ``v`` (given in the first sample's frame) in the body frame of
    each sample of a motion of turns about fixed body axes with rates ``omega`` (rad/s) at times
    ``t``: each step turns it by -(trapezoid of the rate) about the rate's axis, the rule by which
    :func:`simulate_imu_log` turns gravity (a turn's first step counts from rest)."""
    out = np.empty((len(t), 3))
    out[0] = v
    speed = np.linalg.norm(omega, axis=1)
    for k in range(1, len(t)):
        if speed[k] == 0.0:
            out[k] = out[k - 1]
            continue
        axis = omega[k] / speed[k]
        same_turn = omega[k - 1] @ axis > (1 - 1e-9) * speed[k - 1] > 0.0
        angle = -0.5 * (t[k] - t[k - 1]) * (speed[k] + (speed[k - 1] if same_turn else 0.0))
        x, s, c = out[k - 1], np.sin(angle), np.cos(angle)
        out[k] = x * c + np.cross(axis, x) * s + axis * (axis @ x) * (1 - c)
    return out


def simulate_magnetometer_along(
    log: Any,
    *,
    hard_iron: ArrayLike = _HARD_IRON,
    soft_iron: ArrayLike = _SOFT_IRON,
    field: float = 50.0,
    dip_deg: float = 60.0,
    noise: float = 0.2,
    seed: int | None = None,
) -> MagSimulation:
    """Magnetometer samples of the motion of a :func:`simulate_imu_log` recording, one per row of
    its accelerometer, in the accelerometer's frame: the field (magnitude ``field``, dip ``dip_deg``,
    north along the first sample's x) turned as the log turns gravity, then m = W^-1 h + b + noise.

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1.0] * 3, [0.0] * 3, [0.0] * 6)
    >>> log = bc.simulate_imu_log(acc, bc.GyroParams(), holds=10, seed=1)
    >>> sim = bc.simulate_magnetometer_along(log, seed=2)
    >>> sim.mag.shape == log.acc.shape
    True
    """
    dip = np.radians(_real(dip_deg, "dip_deg", "an angle in degrees"))
    h_body = _turned(log.omega, log.t, field * np.array([np.cos(dip), 0.0, -np.sin(dip)]))
    mag, w, b = _raw(h_body, soft_iron, hard_iron, noise, np.random.default_rng(seed))
    up = log.force / np.linalg.norm(log.force, axis=1, keepdims=True)
    theta = np.concatenate([b, w.reshape(-1), [-np.sin(dip)]])
    return MagSimulation(mag=mag, acc=log.acc, theta=theta, accel=log.accel_params.to_array(), up=up)
