"""In-field calibration from static positions (Sensors 2020, 20, 947, Sec. 3.2-3.4), thin over the core:
:func:`calibrate_accelerometer` (one set of static means), :func:`calibrate_many` (a batch, in
parallel), :func:`calibrate_from_log` (static intervals found in a raw log first) and their immutable
result :class:`AccelCalibration`. A refusal that advises other positions is replaced by the real
cause when the data show one (a saturated axis, too much noise)."""

from __future__ import annotations

import inspect
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._calibration_schema import FORMAT, parse, read_source, units_for, validate, write_text
from ._checks import (
    _as_rows,
    _brief,
    _check_choice,
    _check_finite_rows,
    _g,
    _has_non_finite,
    _integer,
    _num,
    _positive,
    _seed,
)
from .logs import LogData, StaticIntervals, detect_static
from .model import STANDARD_GRAVITY, _sym_std, _theta
from .noise import NoiseParameters
from .optimize import Bas, Bsas, OptimizeResult, _wrap_callback
from .params import (
    INVARIANT_NAMES,
    SYMMETRIC_NAMES,
    SYMMETRIC_PAIRS,
    AccelParams,
    _invariant_jacobian,
    invariants_of,
)

__all__ = ["calibrate_accelerometer", "calibrate_many", "calibrate_from_log", "AccelCalibration", "MODELS"]

Optimizer = Bas | Bsas
_GAUGES: tuple[str, ...] = _core.GAUGES
_FORMAT = FORMAT
#: Iterations of the default optimizer of ``procedure="joint"`` (Table 2's BSAS otherwise), the core's.
JOINT_SEARCH_ITERATIONS: int = _core.JOINT_SEARCH_ITERATIONS


def _read_only(values: Any) -> NDArray[np.float64]:
    array = np.array(values, dtype=np.float64, copy=True)
    array.setflags(write=False)
    return array


class AccelCalibration:
    """The result of :func:`calibrate_accelerometer`: immutable (attributes cannot be set and
    every array is read-only, so ``x``, ``params``, :meth:`~beetlecal.AccelCalibration.apply` and
    :meth:`~beetlecal.AccelCalibration.to_json` always agree).

    Attributes
    ----------
    params : AccelParams
        The estimate. Under ``gauge="preset"`` the antisymmetric misalignment differences are the
        preset's (not estimated); under ``"triangular"`` S_axz = S_axy = S_ayx = 0.
    x : (15,) the same, Table 1 order.
    preset : AccelParams, the start actually used: the given preset or the crude estimate, with
        the triangular gauge's held terms set to zero.
    cost : float, the final cost under ``loss``: sum |e_i| for "l1" (Eq. 13), 1/2 sum e_i^2 for
        "l2" (as ``scipy.optimize.least_squares`` reports ``cost``); the history has the same scale.
        Under a robust loss scipy's robust cost, 1/2 sum C^2 rho((e_i / C)^2).
    robust : str or None, the robust loss that refined the fit ("huber", "soft_l1", "cauchy");
        robust_scale : float or None, its threshold C (m/s^2, scipy's ``f_scale``).
    residuals : (n,) e_i = |A_i| - g at the estimate (m/s^2).
    loss, procedure, gauge : str, as requested.
    free : (15,) bool, the parameters the fit moved.
    std : (15,) standard errors (NaN for held parameters; under the preset gauge each S term of a
        symmetric pair gets half its sum's error, conditional on the gauge).
    covariance : (15, 15).
    std_symmetric : (3,) standard errors of the observable sums S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx.
    invariants, std_invariants : (12,) the rotation invariants (INVARIANT_NAMES) and their errors.
    noise : float, the per-axis noise (units of g) used for the errors: given, or estimated from
        the residuals as sqrt(sum e^2 / (n - p)) / g (by :func:`calibrate_from_log`: the larger of
        ``noise_between`` and ``noise_within``). NaN, and every error with it, when n = p: a fit
        through every position shows no scatter to estimate (scipy's ``curve_fit`` reports an
        infinite covariance); give ``noise``.
    noise_estimated : bool, False only when the caller gave ``noise``.
    noise_within, noise_between, chi2_dof, verdict, flagged : from :func:`calibrate_from_log` only
        (NaN, "" and [] otherwise): the white noise of an interval mean from the samples' spread
        inside the intervals, the scatter of the interval means about the fit (units of g), the
        ratio of their squares, a sentence on what it means, and the intervals whose residual
        exceeds 3.5 robust standard deviations.
    intervals : StaticIntervals or None; held : list of str; input_unit, output_unit : str;
        requested_model : int or None (from :func:`calibrate_from_log`).
    nfev, nit : ints; history : list of (stage name, best cost after each iteration).
    success : bool
        scipy's meaning (``least_squares``, ``differential_evolution``): False when the estimate
        is not a converged optimum, and ``message`` says why: the callback stopped the run
        (StopIteration: no polish), the polish ended on its cap (500 Levenberg-Marquardt steps,
        or 30 L1 linear programs) before converging, or, with ``polish=False``, a search ended
        on its ``max_iter`` or the estimate is implausible (K2 over 1 % of the output at 1 g,
        which a polished fit is refused for). True otherwise.
    message : str; elapsed : seconds.
    g : float.
    model : 6, 9 or 15 when the fit came from :func:`calibrate_from_log` (its ``model``); None
        otherwise.
    free_coordinates : int, how many independent quantities were estimated (12 for the full
        model under the preset gauge, 9 for imu_tk's model, 6 for scale and bias).

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6, seed=0)
    >>> cal = bc.calibrate_accelerometer(raw, preset=bc.PAPER_TRUE_PARAMS, seed=0)
    >>> cal.gauge, cal.loss, cal.free_coordinates
    ('preset', 'l2', 12)
    >>> A = cal.apply(raw)                        # calibrated specific force (m/s^2)
    >>> bool(np.allclose(np.linalg.norm(A, axis=1), cal.g, atol=1e-3))
    True
    >>> bc.AccelCalibration.from_json(cal.to_json()) == cal
    True
    """

    params: AccelParams
    preset: AccelParams
    x: NDArray[np.float64]
    cost: float
    residuals: NDArray[np.float64]
    loss: str
    procedure: str
    gauge: str
    free: NDArray[np.bool_]
    std: NDArray[np.float64]
    covariance: NDArray[np.float64]
    std_symmetric: NDArray[np.float64]
    invariants: NDArray[np.float64]
    std_invariants: NDArray[np.float64]
    noise: float
    noise_estimated: bool
    nfev: int
    nit: int
    history: list[tuple[str, NDArray[np.float64]]]
    success: bool
    message: str
    elapsed: float
    g: float
    model: int | None
    free_coordinates: int
    # What a calibration from a log adds (defaults for calibrate_accelerometer's results).
    input_unit: str = _core.DEFAULT_INPUT_UNIT
    output_unit: str = _core.OUTPUT_UNIT
    requested_model: int | None = None
    held: list[str] = []
    flagged: list[int] = []
    robust: str | None = None
    robust_scale: float | None = None
    noise_within: float = math.nan
    noise_between: float = math.nan
    chi2_dof: float = math.nan
    verdict: str = ""
    intervals: StaticIntervals | None = None

    def __init__(self, **fields: Any) -> None:
        # Results are immutable: every array is a read-only copy of its own (two results of one
        # batch share nothing), and attributes cannot be rebound (see __setattr__).
        self._amend(**fields)

    def _amend(self, **fields: Any) -> None:
        """Sets fields while the result is being made, before anyone holds it (the package's
        own calibrate_from_log adds the log's facts this way); arrays become read-only copies."""
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                value = np.array(value, copy=True)
                value.setflags(write=False)
            elif name == "history":
                value = [(stage, _read_only(h)) for stage, h in value]
            self.__dict__[name] = value

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"AccelCalibration is immutable: cannot set {name!r} (calibrate again instead)")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"AccelCalibration is immutable: cannot delete {name!r}")

    # -- use --------------------------------------------------------------------------------
    def apply(self, raw: Any, *, check: bool = True) -> NDArray[np.float64]:
        """Specific force (m/s^2) from raw samples, by the exact model inverse.

        ``raw``: an (n, 3) array; an (n, 4) array with time first (returned (n, 4), the time
        column untouched); a :class:`LogData` or a DataFrame (their acceleration columns, (n, 3)).
        With ``check`` the data must fit the calibration's input unit: a LogData in another unit,
        or a calibrated median |a| outside [g/2, 2 g], is refused with a ValueError saying so."""
        from .logs.io import _as_samples

        time_column, unit = None, None
        if isinstance(raw, LogData) or (hasattr(raw, "columns") and hasattr(raw, "iloc")):
            unit = raw.unit if isinstance(raw, LogData) else None
            data = _as_samples(raw)
        else:
            data = _as_rows(raw, "raw") if np.ndim(raw) != 2 or np.shape(raw)[1] != 4 else _as_rows_with_time(raw)
            if data.shape[1] == 4:
                time_column, data = data[:, 0], np.ascontiguousarray(data[:, 1:])
        known = (self.input_unit, unit)
        if check and unit is not None and _core.DEFAULT_INPUT_UNIT not in known and unit != self.input_unit:
            raise ValueError(f"raw: the log is in {unit}, expected {self.input_unit} (the calibration's input unit)")
        force = self.params.inverse(data)
        if check:
            self._check_magnitude(force)
        return force if time_column is None else np.column_stack([time_column, force])

    def _check_magnitude(self, force: NDArray[np.float64]) -> None:
        median = float(np.median(np.linalg.norm(force, axis=1)))
        if not 0.5 * self.g <= median <= 2.0 * self.g:
            raise ValueError(
                f"raw: calibrated |a| has a median of {median:.4g} m/s^2, expected about g = "
                f"{self.g:.6g} for data in {self.input_unit} (the calibration's input unit); is the "
                "data in another unit? (apply(..., check=False) skips this check)"
            )

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        def plain(v: Any) -> Any:
            if isinstance(v, np.ndarray):
                return [plain(x) for x in v.tolist()] if v.ndim else v.item()
            if isinstance(v, float) and not np.isfinite(v):
                return None
            if isinstance(v, list):
                return [plain(x) for x in v]
            if isinstance(v, tuple):
                return [plain(x) for x in v]
            return v

        iv = self.intervals
        return {
            "format": _FORMAT,
            "parameter_names": list(AccelParams.NAMES),
            "units": units_for(self.input_unit),
            "input_unit": self.input_unit,
            "output_unit": self.output_unit,
            "requested_model": self.requested_model,
            "held": list(self.held),
            "flagged": list(self.flagged),
            "robust": self.robust,
            "robust_scale": self.robust_scale,
            "noise_within": plain(self.noise_within),
            "noise_between": plain(self.noise_between),
            "chi2_dof": plain(self.chi2_dof),
            "verdict": self.verdict,
            "intervals": None
            if iv is None
            else {"start": iv.start.tolist(), "stop": iv.stop.tolist(), "counts": iv.counts.tolist()},
            "params": self.params.to_dict(),
            "preset": self.preset.to_dict(),
            "std": {
                n: (None if not np.isfinite(s) else float(s)) for n, s in zip(AccelParams.NAMES, self.std, strict=False)
            },
            "covariance": [[None if not np.isfinite(c) else float(c) for c in row] for row in self.covariance],
            "std_symmetric": plain(self.std_symmetric),
            "invariant_names": list(INVARIANT_NAMES),
            "invariants": plain(self.invariants),
            "std_invariants": plain(self.std_invariants),
            "model": self.model,
            "free_coordinates": self.free_coordinates,
            "free": [n for n, f in zip(AccelParams.NAMES, self.free, strict=False) if f],
            "g": self.g,
            "loss": self.loss,
            "procedure": self.procedure,
            "gauge": self.gauge,
            "cost": self.cost,
            "residuals": plain(self.residuals),
            "noise": plain(self.noise),
            "noise_estimated": self.noise_estimated,
            "nfev": self.nfev,
            "nit": self.nit,
            "history": [[name, plain(h)] for name, h in self.history],
            "success": self.success,
            "message": self.message,
            "elapsed": self.elapsed,
        }

    def to_json(self, path: str | os.PathLike[str] | None = None, **dumps: Any) -> str:
        """The calibration as JSON (written to ``path`` too when given): parameters with names and
        units, the input unit (the data's) and output unit (m/s^2), errors, covariance, gauge,
        model, g, loss, residuals, the intervals used and the fit's diagnostics, with a format
        version. Round-trips exactly."""
        return write_text(json.dumps(self.to_dict(), indent=dumps.pop("indent", 1), **dumps), path)

    @classmethod
    def from_json(cls, source: str | bytes | os.PathLike[str]) -> AccelCalibration:
        """Reads what :meth:`to_json` wrote: JSON text (a str starting with ``{``, or bytes) or a
        path (any other str, or a PathLike). The whole schema is checked first (types, ranges,
        the units block against the input unit, the format version; size and nesting capped):
        a ValueError names the first bad key."""
        d = validate(parse(read_source(source)))
        nan = lambda v: np.nan if v is None else v  # noqa: E731
        free = np.array([n in d["free"] for n in AccelParams.NAMES])
        iv = d.get("intervals")
        fields: dict[str, Any] = dict(
            params=AccelParams.from_dict(d["params"]),
            preset=AccelParams.from_dict(d["preset"]),
            x=AccelParams.from_dict(d["params"]).to_array(),
            std=np.array([nan(d["std"][n]) for n in AccelParams.NAMES], dtype=float),
            covariance=np.array([[nan(c) for c in row] for row in d["covariance"]], dtype=float),
            std_symmetric=np.array([nan(v) for v in d["std_symmetric"]], dtype=float),
            invariants=np.array(d["invariants"], dtype=float),
            std_invariants=np.array([nan(v) for v in d["std_invariants"]], dtype=float),
            free=free,
            model=d["model"],
            free_coordinates=d["free_coordinates"],
            g=float(d["g"]),
            loss=d["loss"],
            procedure=d["procedure"],
            gauge=d["gauge"],
            cost=d["cost"],
            residuals=np.array(d["residuals"], dtype=float),
            noise=nan(d["noise"]),
            noise_estimated=d["noise_estimated"],
            nfev=d["nfev"],
            nit=d["nit"],
            history=[(name, np.array([nan(v) for v in h], dtype=float)) for name, h in d["history"]],
            success=d["success"],
            message=d["message"],
            elapsed=d["elapsed"],
        )
        for key in (
            "input_unit",
            "output_unit",
            "requested_model",
            "held",
            "flagged",
            "verdict",
            "robust",
            "robust_scale",
        ):
            if key in d:
                fields[key] = d[key]
        for key in ("noise_within", "noise_between", "chi2_dof"):
            if key in d:
                fields[key] = nan(d[key])
        if iv is not None:
            fields["intervals"] = _SavedIntervals(iv["start"], iv["stop"], iv["counts"])
        return cls(**fields)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AccelCalibration):
            return NotImplemented
        # Everything but the wall-clock time.
        mine, theirs = self.to_dict(), other.to_dict()
        mine.pop("elapsed")
        theirs.pop("elapsed")
        return mine == theirs

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple:
        return (AccelCalibration.from_json, (self.to_json(),))

    def __repr__(self) -> str:
        rms = float(np.sqrt(np.mean(self.residuals**2)))
        head = (
            f"AccelCalibration(loss={self.loss!r}"
            + (f", robust={self.robust!r} (C = {self.robust_scale:.3g} m/s^2)" if self.robust else "")
            + f", procedure={self.procedure!r}, gauge={self.gauge!r}, "
            f"cost={self.cost:.6g}, residual RMS={rms:.3g} m/s^2, noise={self.noise:.3g} g"
            f"{' (estimated)' if self.noise_estimated else ''}, nfev={self.nfev}, success={self.success})"
        )
        lines = [
            head,
            f"  input unit {self.input_unit}, output unit {self.output_unit}"
            + (f", model {self.model}" if self.model is not None else "")
            + (f" (asked for {self.requested_model})" if self.requested_model not in (None, self.model) else ""),
        ]
        if self.verdict:
            between = (
                "not measurable between intervals"
                if math.isnan(self.noise_between)
                else f"{self.noise_between:.3g} g between intervals"
            )
            lines.append(f"  noise of an interval mean: {self.noise_within:.3g} g within, {between}; {self.verdict}")
        return "\n".join([*lines, *self._parameter_lines(), *self._sum_lines(), _GAUGE_MEANING[self.gauge]])

    __str__ = __repr__

    def _parameter_lines(self) -> list[str]:
        """One line per parameter: value +- error, or why it has none. A misalignment term alone
        depends on the gauge (a rotation of the frame moves it), so it shows the gauge's meaning,
        never an error bar that would read as its distance from the truth."""
        lines = []
        units = units_for(self.input_unit).values()
        for i, (name, v, s, f, unit) in enumerate(
            zip(AccelParams.NAMES, self.x, self.std, self.free, units, strict=False)
        ):
            if not f:
                note = "(held)"
            elif i in _MISALIGNMENT:
                note = _S_TERM_MEANING[self.gauge]
            else:
                note = f"+- {s:.2e}" if np.isfinite(s) else self._no_error()
            lines.append(f"  {name:<6} = {f'{v: .9g}':<16} {note:<11} {unit}".rstrip())
        return lines

    def _no_error(self) -> str:
        """Why a free parameter has no error bar: no noise to scale one by (a fit through every
        point, noise not given), or a direction the design does not determine."""
        return "(no noise: give noise=)" if math.isnan(self.noise) else "(unobservable)"

    def _sum_lines(self) -> list[str]:
        """The three observable misalignment sums with their errors; a sum both of whose terms
        are held is reported as held, not as an observed 0 +- 0."""
        lines = ["  observable misalignment sums:"]
        for (i, j), name, v, s in zip(
            SYMMETRIC_PAIRS, SYMMETRIC_NAMES, self.params.symmetric_misalignment, self.std_symmetric, strict=False
        ):
            held = not (self.free[i] or self.free[j])
            note = "(held)" if held else (f"+- {s:.2e}" if np.isfinite(s) else self._no_error())
            lines.append(f"  {name:<11} = {v: .6e} {note}")
        return lines


#: Indices of the six misalignment terms S in Table 1 order.
_MISALIGNMENT = range(6, 12)
#: What one misalignment term's value means under each gauge (printed instead of an error bar).
_S_TERM_MEANING = {
    "preset": "(gauge)",
    "triangular": "(gauge)",
    "free": "(arbitrary)",
}
_GAUGE_MEANING = {
    "preset": (
        "  gauge 'preset': each S term is half its observable sum plus the preset's half difference "
        "(the rotation of the frame is not observable and is held at the preset); compare sums, not terms"
    ),
    "triangular": (
        "  gauge 'triangular': S_axz = S_axy = S_ayx = 0 (the frame fixed to the sensor axes), so "
        "S_ayz, S_azy, S_azx carry the observable sums; compare sums, not terms"
    ),
    "free": (
        "  gauge 'free': three combinations of S are not observable; the terms' values are arbitrary "
        "(the search's), only the sums mean something"
    ),
}


class _SavedIntervals:
    """The static intervals a saved calibration used (start, stop, counts), read back by from_json."""

    def __init__(self, start: Any, stop: Any, counts: Any) -> None:
        self.start, self.stop = np.asarray(start, np.int64), np.asarray(stop, np.int64)
        self.counts = np.asarray(counts, np.int64)

    def __len__(self) -> int:
        return int(self.start.shape[0])


def _as_rows_with_time(raw: Any) -> NDArray[np.float64]:
    """An (n, 4) float64 array (borrowed when it is one): time, then the three raw axes."""
    try:
        array = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"raw: got {type(raw).__name__}, expected an (n, 3) or (n, 4) array of numbers") from exc
    _check_finite_rows(array, "raw")
    return array


def _preset_theta(preset: Any) -> list[float] | None:
    if preset is None:
        return None
    return _theta(preset, "preset").tolist()  # the parameters' own checks, the preset named in front


def _fix_names(fix: Any) -> list[str]:
    """``fix`` as a list of parameter names: one name (a string) is one name, not its letters."""
    if isinstance(fix, str):
        fix = [fix]
    try:
        fix_list = [] if fix is None else list(fix)
    except TypeError:  # not iterable
        raise TypeError(f"fix: got {type(fix).__name__}, expected a sequence of parameter names") from None
    for name in fix_list:
        if not isinstance(name, str) or name not in AccelParams.NAMES:
            raise ValueError(
                f"fix: got unknown name {_brief(name)}, expected names among {', '.join(AccelParams.NAMES)}"
            )
    return fix_list


def _arguments(
    g: float,
    preset: Any,
    loss: str,
    procedure: str,
    gauge: str,
    fix: Sequence[str] | None,
    optimizer: Optimizer | None,
    rounds: int | None,
    polish: bool,
    robust: str | None = None,
    robust_scale: float | None = None,
) -> tuple[dict, dict, Optimizer]:
    if optimizer is None:
        # The joint search only has to land in the optimum's basin, the polish does the rest:
        # 100 iterations serve. The staged procedure is the paper's, with Table 2's 300.
        optimizer = Bsas(max_iter=JOINT_SEARCH_ITERATIONS) if procedure == "joint" else Bsas()
    if not isinstance(optimizer, (Bas, Bsas)):
        raise TypeError(f"optimizer: got {type(optimizer).__name__}, expected a Bas or Bsas instance")
    fix_list = _fix_names(fix)
    robust, robust_scale = _robust_arguments(robust, robust_scale)
    if rounds is not None:
        rounds = _integer(rounds, "rounds", 1, "None or an integer >= 1")
        if rounds >= 2**64:  # the core counts in 64 bits
            raise ValueError(f"rounds: got {rounds}, expected None or an integer in [1, 2**64)")
    args = dict(
        g=_g(g),
        preset=_preset_theta(preset),
        loss=_check_choice("loss", loss, _core.LOSSES),
        procedure=_check_choice("procedure", procedure, _core.PROCEDURES),
        gauge=_check_choice("gauge", gauge, _GAUGES),
        fix=fix_list,
        method=optimizer._method,
        rounds=None if rounds is None else int(rounds),
        polish=bool(polish),
        robust=robust,
        robust_scale=robust_scale,
    )
    return args, optimizer._settings, optimizer


def _robust_arguments(robust: Any, robust_scale: Any) -> tuple[str | None, float | None]:
    """``robust`` (None or one of the core's ROBUST_LOSSES) and its threshold (None, or > 0 with a loss)."""
    if robust is None and robust_scale is not None:
        raise ValueError(
            f"robust_scale: got {_num(robust_scale)} with robust=None, expected None without a robust loss"
        )
    robust = None if robust is None else _check_choice("robust", robust, _core.ROBUST_LOSSES)
    if robust_scale is not None:
        robust_scale = _positive(robust_scale, "robust_scale", "None or a finite scale > 0 (m/s^2)")
    return robust, robust_scale


def _noise_of(noise: Any, data: NDArray[np.float64], g: float) -> Any:
    """A NoiseParameters' white noise per sample (RMS of its first three columns, N sqrt(rate)) in units
    of g, the output unit per m/s^2 taken from the data's mean norm; anything else unchanged."""
    if not isinstance(noise, NoiseParameters):
        return noise
    output_per_unit = float(np.mean(np.linalg.norm(data, axis=1))) / g
    return noise.sample_noise() / output_per_unit / g


def _noise(noise: float | None) -> float | None:
    if noise is None:
        return None
    return _positive(noise, "noise", "None or a finite noise > 0 (units of g)")


def _results(
    raws: NDArray[np.float64], outs: Sequence[Any], args: dict, noise: float | None, elapsed: float
) -> list[AccelCalibration]:
    """The calibrations of the core's answers ``outs`` for data sets ``raws`` (b, n, 3), with their
    standard errors: what is left of the linear algebra runs once on the whole stack."""
    theta = np.array([o["theta"] for o in outs]).reshape(len(outs), 15)
    basis = np.asarray(outs[0]["basis"]) if outs else np.zeros((15, 0))
    res = np.array([o["residuals"] for o in outs]).reshape(len(outs), raws.shape[1])
    p = basis.shape[1]
    if noise is None:
        # The core's scatter of the residuals under the fit's loss: sqrt(sum e^2 / (n - p)) for L2.
        sigma_e = np.array([o["scatter"] for o in outs], dtype=np.float64)
        noise_used, estimated = sigma_e / args["g"], True
    else:
        sigma_e, noise_used, estimated = np.full(len(outs), noise * args["g"]), np.full(len(outs), noise), False
    # The core's B (B^T J^T J B)^+ B^T at each estimate (computed in the worker threads).
    unit = np.array([o["unit_covariance"] for o in outs]).reshape(len(outs), 15, 15)
    cov = np.asarray(sigma_e)[:, None, None] ** 2 * unit
    free = np.any(basis != 0, axis=1)
    std = np.where(free, np.sqrt(np.clip(np.diagonal(cov, axis1=-2, axis2=-1), 0, None)), np.nan)
    if args["gauge"] == "free":
        # The rotation part is unobservable: its pseudo-inverse error is not an error bar.
        std[:, 6:12] = np.nan
    dinv = _invariant_jacobian(theta)
    inv_var = np.diagonal(dinv @ cov @ np.swapaxes(dinv, -1, -2), axis1=-2, axis2=-1)
    invariants, std_sym = invariants_of(theta), _sym_std(cov)
    return [
        AccelCalibration(
            params=AccelParams._from_core(theta[k]),
            preset=AccelParams._from_core(out["preset"]),
            x=theta[k],
            cost=float(out["cost"]),
            residuals=res[k],
            loss=args["loss"],
            procedure=args["procedure"],
            gauge=args["gauge"],
            free=free.copy(),
            std=std[k],
            covariance=cov[k],
            std_symmetric=std_sym[k],
            invariants=invariants[k],
            std_invariants=np.sqrt(np.clip(inv_var[k], 0, None)),
            noise=float(noise_used[k]),
            noise_estimated=estimated,
            nfev=int(out["nfev"]),
            nit=int(out["nit"]),
            history=[(name, np.asarray(h)) for name, h in out["stages"]],
            success=bool(out["success"]),
            message=str(out["message"]),
            elapsed=elapsed,
            g=args["g"],
            model=None,
            free_coordinates=p,
            **_robust_fields(out, res[k]),
        )
        for k, out in enumerate(outs)
    ]


def _robust_sigma(loss: str, threshold: float) -> float:
    """The residuals' standard deviation a robust loss's threshold C stands for: C over the loss's
    95 %-efficient multiple (the core's table), the scale the flags use too."""
    return threshold / _core.EFFICIENT_THRESHOLDS[loss]


def _robust_fields(out: Any, residuals: NDArray[np.float64]) -> dict[str, Any]:
    """The robust loss the core used, its threshold C and the rows whose residual exceeds
    FLAG_SIGMAS standard deviations of the scatter that C stands for; nothing for L2."""
    if out["robust"] is None:
        return {}
    loss, scale = str(out["robust"]), float(out["robust_scale"])
    flagged = [int(i) for i in np.flatnonzero(np.abs(residuals) > FLAG_SIGMAS * _robust_sigma(loss, scale))]
    return dict(robust=loss, robust_scale=scale, flagged=flagged)


def _warn_free(gauge: str) -> None:
    if gauge == "free":
        warnings.warn(
            "gauge='free' estimates all six misalignment terms as the paper does, but only their three "
            "symmetric sums are observable from |A|: the antisymmetric parts are arbitrary (not reported with errors)",
            UserWarning,
            stacklevel=3,
        )


def calibrate_accelerometer(
    raw: ArrayLike,
    *,
    g: float = STANDARD_GRAVITY,
    preset: AccelParams | ArrayLike | None = None,
    loss: Literal["l1", "l2"] = "l2",
    procedure: Literal["joint", "staged"] = "joint",
    gauge: Literal["preset", "triangular", "free"] = "preset",
    fix: Sequence[str] | None = None,
    optimizer: Optimizer | None = None,
    rounds: int | None = None,
    polish: bool = True,
    robust: Literal["huber", "soft_l1", "cauchy"] | None = None,
    robust_scale: float | None = None,
    noise: float | None = None,
    seed: int | None = None,
    callback: Callable[[OptimizeResult], Any] | None = None,
) -> AccelCalibration:
    """Calibrate a triaxial accelerometer from static positions, with gravity's magnitude as the
    only reference (Sensors 2020, 20, 947, Sec. 3.2-3.4).

    Parameters
    ----------
    raw : (n, 3)
        Raw outputs (pulses) at n static positions: the means of each static interval.
    g : float
        Local gravity (m/s^2).
    preset : AccelParams or 15 values, optional
        Start parameters (in the field: the manufacturer's table). None: a crude estimate from the
        data, an axis-aligned ellipsoid (K_j = (max N_j - min N_j)/(2g), b_j from the midpoint,
        no misalignment or K2), with positive K: the sign of a scale factor is not observable, so a
        sensor with negative K is found as its mirror (K_j, b_j and the S terms of row and column
        j flipped), which gives the same norms and the same invariants.
    loss : "l2" (default, maximum likelihood under Gaussian noise, as scipy's least squares) or
        "l1" (Eq. 13, the paper's sum of |e_i|).
    procedure : "joint" (all free parameters at once, in coordinates scaled by the Cramer-Rao
        scale at the preset times the RMS residual there) or "staged" (Sec. 3.4: scale factors,
        biases, installation angles, K2 in turn, in the paper's units, for ``rounds`` rounds or,
        with ``rounds=None``, until a round lowers the cost by less than 0.1 % (at most 20)). The paper's protocol is
        ``procedure="staged", loss="l1", optimizer=Bsas()`` (Table 2's settings).
    gauge : "preset" holds the unobservable rotation part of the misalignment (the antisymmetric
        differences) at the preset and estimates the three symmetric sums; "triangular" sets
        S_axz = S_axy = S_ayx = 0 (imu_tk's convention); "free" searches all six as the paper
        does, with a warning: the polish then refines only the observable part and keeps the
        search's rotation, whose values carry no information (their errors are NaN).
    fix : names of parameters held at the preset (e.g. the three K2 for a 12-parameter model).
    optimizer : Bsas or Bas. Default: Table 2's BSAS, with ``max_iter=100`` for the joint
        procedure (its search need only reach the optimum's basin; the polish finishes) and
        Table 2's 300 for the staged one.
    polish : after the beetle search, a local least-squares refinement in Rust on the same cost
        (Levenberg-Marquardt for L2; for L1, Levenberg-Marquardt and then successive linear
        programs, each an exact L1 regression of the linearised residuals), so the answer is the
        optimum.
    robust : None, "huber", "soft_l1" or "cauchy": after the L2 polish, Levenberg-Marquardt on
        the robust cost sum C^2 rho((e_i / C)^2) of ``scipy.optimize.least_squares(loss=...,
        f_scale=C)`` (the same rho, the same rescaled rows, the same ``cost``), which down-weights
        positions far from the fit. Needs ``loss="l2"`` and ``polish=True``. The result's
        ``flagged`` lists the positions whose |e_i| exceeds ``FLAG_SIGMAS`` (3.5) standard
        deviations of the scatter that C stands for, C / k (Huber's loss weighs them below
        k / 3.5 = 0.38). Its errors use the M-estimator's sandwich in Huber's
        homoscedastic form: (J^T W J)^+ with W = psi'(e_i) (scipy's rescaled Jacobian), times
        sigma_psi^2 = n sum psi_i^2 / ((n - p) sum psi'_i), psi = rho' e; for squares this is the
        usual residual variance over n - p.
    robust_scale : C in m/s^2 (finite, > 0). None: k sigma, with k the loss's 95 %-efficient
        multiple (``_core.EFFICIENT_THRESHOLDS``: 1.345 Huber, 1.287 soft-L1, 2.385 Cauchy) and
        sigma the residuals' robust scatter, 1.4826 times their median |e_i| (the median absolute
        deviation) times sqrt(n / (n - p)) (over n - p, as the L2 scatter), from the L2 fit and
        then re-estimated at each robust fit until it settles (to 0.1 %, at most 20 rounds): the
        L2 fit's own residuals are spread by the outliers.
    noise : measurement noise per axis in units of g, if known; otherwise estimated from the residuals.
        A :class:`beetlecal.noise.NoiseParameters` of the same sensor at the same rate gives it as its white
        noise per sample (N sqrt(rate_hz), RMS over its first three columns), converted to units of g with
        the output per m/s^2 taken from the data's mean norm (rows of ``raw`` taken as single samples).
    seed : int, optional; the same seed gives the same result.
    callback : ``callback(progress)`` after every optimizer iteration (with ``stage``); raising
        StopIteration ends the search (no polish).

    Returns
    -------
    AccelCalibration

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> raw = bc.simulate_static(truth, bc.positions(45), noise=10e-6, seed=0)
    >>> cal = bc.calibrate_accelerometer(raw, preset=truth, seed=0)
    >>> cal.success, cal.x.shape, cal.std.shape
    (True, (15,), (15,))
    >>> err = (cal.invariants - truth.invariants()) / cal.std_invariants
    >>> bool(np.all(np.abs(err) < 4))             # within a few standard errors of the truth
    True

    The paper's protocol (Sec. 3.4): staged BSAS on the L1 cost of Eq. 13.

    >>> paper = bc.calibrate_accelerometer(raw, preset=truth, procedure="staged", loss="l1",
    ...                                    optimizer=bc.Bsas(max_iter=50), rounds=1, seed=0)
    >>> paper.procedure, paper.loss
    ('staged', 'l1')

    Bad input names the argument:

    >>> bc.calibrate_accelerometer(raw[:5], preset=truth)
    Traceback (most recent call last):
        ...
    beetlecal.InvalidArgumentError: raw: got 5 positions, expected at least ...

    A position held in a wrong orientation, down-weighted by Huber's loss and flagged:

    >>> bad = raw.copy()
    >>> bad[7] *= 1.01
    >>> huber = bc.calibrate_accelerometer(bad, preset=truth, robust="huber", seed=0)
    >>> huber.robust, huber.flagged
    ('huber', [7])
    """
    data = _as_rows(raw, "raw")
    args, settings, _ = _arguments(
        g, preset, loss, procedure, gauge, fix, optimizer, rounds, polish, robust, robust_scale
    )
    noise = _noise(_noise_of(noise, data, args["g"]))
    wrapped = _wrap_callback(callback)
    _warn_free(gauge)
    start = time.perf_counter()
    seed = _seed(seed if seed is not None else (optimizer.seed if optimizer else None))
    try:
        out = _core.calibrate(data, cast(Any, args), cast(Any, settings), seed, wrapped)
    except ValueError as exc:
        raise _diagnosis(data, args, exc) from exc
    return _results(data[None], [out], args, noise, time.perf_counter() - start)[0]


# --------------------------------------------------------------------------------------
# what a refusal says when the data, not the positions, are at fault
# --------------------------------------------------------------------------------------

#: The core's advice for a design that cannot determine the model; given for any implausible
#: optimum, it is replaced when the data show a cause that new positions would not cure.
_POSITIONS_ADVICE = "positions spread over the sphere"
#: The scatter of |A| about g (units of g) above which static means are too noisy to calibrate
#: from: a hundred times a MEMS sensor's noise over a one-second mean.
MAX_SCATTER_G = 0.01


def _saturated_axis(raw: NDArray[np.float64]) -> tuple[int, float, int] | None:
    """(axis, value, positions) of an axis whose largest or smallest value is shared exactly by
    two or more distinct positions (rows that differ on another axis): means clipped at the
    range limit (the means of different orientations never agree to the last bit otherwise)."""
    for j in range(3):
        for value in (raw[:, j].max(), raw[:, j].min()):
            at_limit = raw[raw[:, j] == value]
            if np.unique(at_limit, axis=0).shape[0] >= 2:
                return j, float(value), at_limit.shape[0]
    return None


def _scatter_g(raw: NDArray[np.float64], args: dict) -> float:
    """RMS of |A| - g in units of g after a scale-and-bias fit (NaN if even that fails)."""
    six = dict(args, fix=list(MODELS[6]["fix"]), loss="l2", procedure="joint", gauge="preset", polish=True, robust=None)
    try:
        out = _core.calibrate(raw, cast(Any, six), cast(Any, Bsas(max_iter=JOINT_SEARCH_ITERATIONS)._settings), 0, None)
    except _core.BeetlecalError:
        return float("nan")
    return float(np.sqrt(np.mean(np.square(out["residuals"])))) / args["g"]


def _diagnosis(raw: NDArray[np.float64], args: dict, exc: ValueError) -> ValueError:
    """The core's refusal ``exc``, or, when it advises other positions but the data are
    saturated or too noisy, a ValueError that says so instead."""
    if _POSITIONS_ADVICE not in str(exc):
        return exc
    saturated = _saturated_axis(raw)
    if saturated is not None:
        j, value, count = saturated
        return ValueError(
            f"raw: got axis {'xyz'[j]} at the same extreme value {_num(value)} in {count} positions (saturated), "
            "expected outputs inside the sensor's range: drop those positions or record with a larger range"
        )
    scatter = _scatter_g(raw, args)
    if scatter > MAX_SCATTER_G:
        return ValueError(
            f"raw: got static means whose |A| scatters by {scatter:.3g} g RMS about g, expected a scatter below "
            f"{MAX_SCATTER_G:g} g: the data are too noisy (or the sensor moved), not badly placed; average "
            "longer still intervals"
        )
    return exc


def _batch_defaults() -> dict[str, Any]:
    """The keyword arguments :func:`calibrate_many` passes on, with the defaults of
    :func:`calibrate_accelerometer` (read off its signature, so they live in one place)."""
    skip = {"seed", "callback"}
    return {
        name: p.default
        for name, p in inspect.signature(calibrate_accelerometer).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in skip
    }


def calibrate_many(
    raw_batch: ArrayLike,
    *,
    seeds: Sequence[int] | None = None,
    seed: int | None = None,
    workers: int | None = None,
    **kwargs: Any,
) -> list[AccelCalibration]:
    """Calibrate a batch of data sets, shape (b, n, 3), in parallel on every core (Rust threads,
    the GIL released). Keyword arguments are those of :func:`calibrate_accelerometer` (no
    callback). Data set i uses ``seeds[i]``; by default the seeds are drawn from ``seed``, so a
    seed gives the same results whatever ``workers`` is, and each result equals
    ``calibrate_accelerometer(raw_batch[i], seed=seeds[i], **kwargs)``.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> batch = np.stack([bc.simulate_static(truth, bc.positions(45), noise=10e-6, seed=s) for s in range(4)])
    >>> cals = bc.calibrate_many(batch, seeds=[0, 1, 2, 3], preset=truth)
    >>> len(cals), cals[2] == bc.calibrate_accelerometer(batch[2], seed=2, preset=truth)
    (4, True)
    """
    # Without keep_going a failure raises: every entry is a calibration.
    return cast(list[AccelCalibration], _calibrate_batch(raw_batch, seeds, seed, workers, kwargs, keep_going=False))


def _batch_seeds(seeds: Any, seed: int | None, count: int) -> list[int]:
    """One seed per data set: ``seeds`` checked (a sequence of ``count`` seeds), or drawn from ``seed``."""
    if seeds is None:
        rng = np.random.default_rng(_seed(seed))
        return [int(s) for s in rng.integers(0, 2**63, size=count)]
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__len__"):
        raise TypeError(f"seeds: got {_brief(seeds)}, expected None or a sequence of {count} seeds (one per data set)")
    if len(seeds) != count:
        raise ValueError(f"seeds: got {len(seeds)} seeds, expected one per data set ({count})")
    return [_seed(s, f"seeds[{i}]") for i, s in enumerate(seeds)]


def _calibrate_batch(
    raw_batch: ArrayLike,
    seeds: Sequence[int] | None,
    seed: int | None,
    workers: int | None,
    kwargs: dict[str, Any],
    keep_going: bool,
) -> list[AccelCalibration | _core.BeetlecalError]:
    """:func:`calibrate_many`; with ``keep_going`` a data set that cannot be calibrated gives its
    error (a :class:`BeetlecalError`, an ``InvalidArgumentError`` for bad data) in the list (the
    others kept) instead of raising. Bad arguments always raise."""
    if "callback" in kwargs:
        raise TypeError("calibrate_many: callback is not supported (the fits run in parallel threads)")
    defaults = _batch_defaults()
    unknown = set(kwargs) - set(defaults)
    if unknown:
        raise TypeError(f"calibrate_many: unexpected keyword(s) {sorted(unknown)}")
    try:
        batch = np.asarray(raw_batch, dtype=np.float64)  # borrowed: the core only reads it
    except (TypeError, ValueError) as exc:
        raise TypeError(f"raw_batch: got {type(raw_batch).__name__}, expected a (b, n, 3) array") from exc
    if batch.ndim != 3 or batch.shape[2] != 3 or batch.shape[1] == 0:
        raise ValueError(f"raw_batch: got shape {batch.shape}, expected (b, n, 3) with n >= 1")
    bad = ~np.isfinite(batch) if _has_non_finite(batch) else np.zeros(0, dtype=bool)
    if bad.any():
        b, i, _ = np.argwhere(bad)[0]
        raise ValueError(f"raw_batch: data set {b}, row {i} is {batch[b, i].tolist()}, expected finite values")
    seeds = _batch_seeds(seeds, seed, batch.shape[0])
    if workers is not None:
        workers = _integer(workers, "workers", 1, "None or an integer >= 1")
        if workers >= 2**64:  # the core counts in 64 bits; the pool never exceeds the data sets
            raise ValueError(f"workers: got {workers}, expected None or an integer in [1, 2**64)")
    given = {**defaults, **kwargs}
    noise = _noise(given.pop("noise"))
    args, settings, _ = _arguments(**given)
    _warn_free(args["gauge"])
    start = time.perf_counter()
    outs = _core.calibrate_many(batch, cast(Any, args), cast(Any, settings), seeds, workers, keep_going)
    elapsed = (time.perf_counter() - start) / max(len(outs), 1)
    done = [i for i, o in enumerate(outs) if not isinstance(o, _core.BeetlecalError)]
    fits = iter(_results(batch[done], [outs[i] for i in done], args, noise, elapsed))
    return [o if isinstance(o, _core.BeetlecalError) else next(fits) for o in outs]


# --------------------------------------------------------------------------------------
# from a raw log: static-interval detection, then the calibration of the interval means
# --------------------------------------------------------------------------------------

_S = AccelParams.NAMES[6:12]
_K2 = AccelParams.NAMES[12:15]

#: The reduced models: held parameters and the number of observable free parameters.
MODELS: dict[int, dict[str, Any]] = {
    6: {"fix": _S + _K2, "free": 6, "what": "scale and bias (Ferraris' six-position model)"},
    9: {"fix": _K2, "free": 9, "what": "scale, bias and the observable misalignment (imu_tk's model)"},
    15: {"fix": (), "free": 12, "what": "the paper's full model: scale, bias, misalignment, K2"},
}


#: The spread of a quantised sample about the value it stands for, in quantisation steps: a uniform
#: error over one step has a standard deviation of 1/sqrt(12). A log of integer counts whose
#: intervals show less (often exactly zero) is below its resolution, not noise-free.
QUANTISATION_STD = 1.0 / np.sqrt(12.0)


def _mean_noise(intervals: StaticIntervals, g: float, sample_noise: float) -> float:
    """The noise of one interval mean, per axis, in units of g (the sensor's output unit per g
    estimated from the mean norm) for a white noise ``sample_noise`` per sample (a
    NoiseParameters'): the median over intervals of sample_noise / sqrt(count)."""
    per_mean = sample_noise / np.sqrt(intervals.counts)
    output_per_g = float(np.mean(np.linalg.norm(intervals.means, axis=1))) / g
    return float(np.median(per_mean)) / output_per_g / g


def _model(model: Any) -> int:
    """The reduced model's number, an int among MODELS' keys (not 9.0, not True)."""
    if isinstance(model, (bool, np.bool_)) or not isinstance(model, (int, np.integer)) or int(model) not in MODELS:
        raise ValueError(f"model: got {_brief(model)}, expected one of {', '.join(map(str, MODELS))}")
    return int(model)


def _log_keywords(calibrate_kwargs: dict[str, Any]) -> list[str]:
    """The keywords of :func:`calibrate_accelerometer` that :func:`calibrate_from_log` passes on,
    its ``fix`` as a list of names; a TypeError naming calibrate_from_log for any other."""
    allowed = set(_batch_defaults()) | {"seed", "callback"}
    unknown = sorted(set(calibrate_kwargs) - allowed)
    if unknown:
        raise TypeError(f"calibrate_from_log() got an unexpected keyword argument {unknown[0]!r}")
    return _fix_names(calibrate_kwargs.pop("fix", None))


#: Steps down from a model the recording does not determine: the next model tried.
_SIMPLER = {15: 9, 9: 6}
#: A fit whose Jacobian (unit-norm columns, in the gauge's free coordinates) has a relative
#: singular value below this does not determine its parameters.
DETERMINED_RTOL = 1e-6
#: Intervals whose residual exceeds this many robust standard deviations of the scatter (under a
#: robust loss: of the scatter its threshold stands for, C / k) are flagged.
FLAG_SIGMAS = 3.5
#: Scatter between intervals this much above the white noise (ratio of standard deviations)
#: is called out in the verdict.
EXCESS_SCATTER = 1.5
#: The least spread of the interval means about their centre, in units of the samples' own noise
#: (3-axis standard deviation within an interval), of a log that saw gravity: its means lie on an
#: ellipsoid of radius ~g, hundreds of times a usable sensor's noise (55 at 0.1 m/s^2 per axis),
#: while those of a log without gravity (a phone's linear acceleration) or of one orientation
#: scatter by about that noise.
GRAVITY_SPREAD = 10.0
#: The misalignment a fit that holds it (model 6) is assumed to be off by: a standard deviation of
#: each observable sum S_ij + S_ji, rad. Held at the preset, a misalignment the sensor has biases the
#: fitted scale and bias by an amount its residuals cannot show (with 8 orientations at random,
#: 42 % of the errors fell within one reported sigma against 68 %, the worst 12.7 sigma, for the
#: simulator's sensors of up to 3 mrad per term; with this, 80 % and 2.4). The real ros-imu
#: sensor's sums are 0.1-1.6 mrad (the upper triangles of its three imu_tk .calib files).
HELD_MISALIGNMENT_STD = 3e-3


def _check_gravity_seen(intervals: StaticIntervals, unit: str) -> None:
    """Refuses a log whose static means do not spread over the sphere of gravity but scatter by
    about the samples' noise: there is nothing to calibrate against, and a fit would still
    "converge" on noise."""
    means = np.asarray(intervals.means)
    spread = float(np.sqrt(np.median(np.sum((means - np.median(means, axis=0)) ** 2, axis=1))))
    noise = float(np.median(np.sqrt(np.sum(np.asarray(intervals.std) ** 2, axis=1))))
    if not noise > 0 or spread >= GRAVITY_SPREAD * noise:
        return
    raise ValueError(
        f"samples: got static intervals whose means lie within {spread:.3g} {unit} of their centre, "
        f"{spread / noise:.2g} times the samples' own noise ({noise:.3g} {unit}): the log holds no "
        "gravity to calibrate against (acceleration with gravity removed, as a phone's linear "
        "acceleration or Sensor Logger's Accelerometer.csv, or a sensor that never turned), expected "
        "the raw accelerometer's output in several orientations (Sensor Logger: "
        "AccelerometerUncalibrated.csv or TotalAcceleration.csv)"
    )


def _within_noise(intervals: StaticIntervals, theta: NDArray[np.float64], g: float, step: float) -> float:
    """The white noise of one interval mean, per axis, in units of g: the median over intervals
    of the per-axis spread (at least the quantisation floor step/sqrt(12)) over sqrt(count),
    divided by the fitted scale |K_j| (output units per m/s^2) and by g."""
    std = np.maximum(intervals.std, step * QUANTISATION_STD)
    per_axis = std / np.abs(theta[0:3]) / np.sqrt(intervals.counts)[:, None]
    return float(np.median(np.sqrt(np.mean(per_axis**2, axis=1)))) / g


def _quantum(samples: Any) -> float:
    """The quantisation step of integer-valued samples (1), else 0."""
    x = samples.sensor("acc") if isinstance(samples, LogData) else np.asarray(getattr(samples, "values", samples))
    try:
        head = np.asarray(x[:10_000], dtype=np.float64)
    except (TypeError, ValueError):
        return 0.0
    return 1.0 if head.size and np.all(head == np.round(head)) else 0.0


def _determined(cal: AccelCalibration, means: NDArray[np.float64], fix: list[str]) -> bool:
    """Whether the fit's Jacobian at its estimate has full rank in the gauge's free coordinates."""
    from .model import jacobian

    basis = np.asarray(_core.gauge_basis(cal.gauge, fix))
    jac = jacobian(cal.x, means, cal.g) @ basis
    norms = np.linalg.norm(jac, axis=0)
    if np.any(norms == 0):
        return False
    sv = np.linalg.svd(jac / norms, compute_uv=False)
    return bool(sv[-1] > DETERMINED_RTOL * sv[0])


def _fit_model(
    means: NDArray[np.float64], model: int, g: float, kwargs: dict[str, Any], extra_fix: list[str]
) -> tuple[AccelCalibration, list[str]]:
    """Calibrate ``model`` on the interval means with the residual scatter as the noise; a
    ValueError when the design does not determine it."""
    spec = MODELS[model]
    fix = list(spec["fix"]) + [f for f in extra_fix if f not in spec["fix"]]
    kw = dict(kwargs)
    kw.setdefault("gauge", "triangular" if model == 9 else "preset")
    kw.setdefault("noise", None)
    cal = calibrate_accelerometer(means, g=g, fix=fix, **kw)
    if not _determined(cal, means, fix):
        raise ValueError(f"model {model}: the fit's Jacobian is rank deficient at the estimate")
    return cal, fix


def _coverage_advice(intervals: StaticIntervals, model: int = 6) -> str:
    k = intervals.orientations
    need = {6: 6, 9: 9, 15: 12}[model]
    return (
        f"{len(intervals)} static intervals in {k} distinct orientations (directions about the data's centre); "
        f"scale and bias (model 6) need at least 6 orientations with each axis pointing up and down, imu_tk's "
        f"model 9 at least 9 and the full model 15 at least 12 spread over the sphere: record "
        f"{max(need - k, 1)} or more further orientations, holding each still for a few seconds"
    )


def _honest_errors(cal: AccelCalibration, within: float, given: float | None) -> None:
    """Scale the errors to the larger of the between-interval scatter (the residuals over n - p)
    and the within-interval white noise of a mean, record both, chi2/dof and a verdict, and flag
    intervals far outside the scatter. In place. A given noise is used as it is. Under a robust
    loss the scatter is the loss's (the core's sigma_psi, which a few outliers do not inflate) and
    the flags use its threshold C, so that the flagged intervals are those the loss down-weights."""
    if _residual_dof(cal) == 0:  # no scatter to measure: not a scatter of zero
        between = math.nan
    elif cal.noise_estimated:  # the core's scatter under the fit's loss: sqrt(sum e^2 / (n - p)) for L2
        between = cal.noise
    else:
        between = float(np.sqrt(np.sum(cal.residuals**2) / _residual_dof(cal))) / cal.g
    used = given if given is not None else (within if math.isnan(between) else max(between, within))
    ratio = used / cal.noise if cal.noise > 0 else 1.0
    cal._amend(
        covariance=cal.covariance * ratio**2,
        **{name: getattr(cal, name) * ratio for name in ("std", "std_symmetric", "std_invariants")},
    )
    cal._amend(
        noise=used,
        noise_estimated=given is None,
        noise_within=within,
        noise_between=between,
        chi2_dof=(between / within) ** 2 if within > 0 else math.inf,  # NaN without residual dof
    )
    e = cal.residuals
    if cal.robust is not None and cal.robust_scale is not None:
        robust = _robust_sigma(cal.robust, cal.robust_scale)
    else:
        robust = _core.MAD_TO_SIGMA * float(np.median(np.abs(e - np.median(e))))
    scale = max(robust, within * cal.g)
    cal._amend(flagged=[int(i) for i in np.flatnonzero(np.abs(e) > FLAG_SIGMAS * scale)])
    cal._amend(verdict=_verdict(cal))


def _held_misalignment_presets(preset: AccelParams) -> list[AccelParams]:
    """The preset with each observable misalignment sum raised by HELD_MISALIGNMENT_STD (half on
    each of its two terms): the fits held there show what one sigma of it does to the estimate."""
    shifted = []
    for i, j in SYMMETRIC_PAIRS:
        theta = preset.to_array().copy()
        theta[[i, j]] += HELD_MISALIGNMENT_STD / 2.0
        shifted.append(AccelParams.from_array(theta))
    return shifted


def _add_held_misalignment(cal: AccelCalibration, shifted: list[AccelCalibration]) -> None:
    """Widen the errors by the held misalignment's effect: each fit in ``shifted`` (held one sigma
    off along one observable sum) moves the estimate by one sigma's worth, added in quadrature;
    the held parameters keep no standard error. In place."""
    free = np.asarray(cal.free, dtype=bool)
    moves = np.array([np.where(free, c.x - cal.x, 0.0) for c in shifted])
    inv_moves = np.array([np.asarray(c.invariants) - np.asarray(cal.invariants) for c in shifted])
    std = np.where(free, np.sqrt(cal.std**2 + np.sum(moves**2, axis=0)), cal.std)
    cal._amend(
        covariance=cal.covariance + moves.T @ moves,
        std=std,
        std_invariants=np.sqrt(np.nan_to_num(cal.std_invariants) ** 2 + np.sum(inv_moves**2, axis=0)),
    )
    cal._amend(
        verdict=cal.verdict + f"; the error bars include the held misalignment (each observable sum "
        f"+- {HELD_MISALIGNMENT_STD * 1e3:g} mrad, HELD_MISALIGNMENT_STD)"
    )


def _residual_dof(cal: AccelCalibration) -> int:
    """Interval means beyond the free coordinates: what the scatter about the fit is measured on."""
    return max(len(cal.residuals) - cal.free_coordinates, 0)


def _verdict(cal: AccelCalibration) -> str:
    ratio = math.sqrt(cal.chi2_dof) if math.isfinite(cal.chi2_dof) else math.inf
    flags = f"; intervals {cal.flagged} disagree with the fit (> {FLAG_SIGMAS:g} sigma)" if cal.flagged else ""
    if _residual_dof(cal) == 0:
        return (
            f"unchecked: {len(cal.residuals)} intervals for {cal.free_coordinates} free parameters leave no "
            "scatter between intervals to check the fit against; the error bars use the white noise within "
            "them alone (record more orientations to check it)"
        )
    if ratio <= EXCESS_SCATTER:
        return f"good: the scatter between intervals matches their white noise (chi2/dof {cal.chi2_dof:.2g}){flags}"
    return (
        f"the scatter between intervals is {ratio:.2g}x their white noise (chi2/dof {cal.chi2_dof:.2g}): bias "
        f"drift, hand wobble or effects the model lacks; the error bars use the scatter{flags}"
    )


def calibrate_from_log(
    samples: Any,
    rate_hz: float | None = None,
    *,
    g: float = STANDARD_GRAVITY,
    model: int = 15,
    detect: dict[str, Any] | None = None,
    unit: str | None = None,
    **calibrate_kwargs: Any,
) -> AccelCalibration:
    """Calibrate from a continuous log: :func:`detect_static`, then
    :func:`calibrate_accelerometer` on the interval means.

    Parameters
    ----------
    samples : (n, 3) array, DataFrame or LogData (then ``rate_hz`` may be omitted).
    rate_hz : sample rate (Hz).
    g : local gravity (m/s^2).
    model : 6 (scale and bias), 9 (also the observable misalignment; default gauge
        "triangular", as imu_tk), 15 (the paper's full model). When the recording does not
        determine it (the core refuses, or the Jacobian at the estimate is rank deficient), the
        next simpler model (15 -> 9 -> 6) is fitted, the rest held at the preset, and a warning
        names what was held; held parameters have no standard error.
    detect : keyword arguments of :func:`detect_static`.
    unit : the data's unit ("m/s^2", "g", "mg", "counts"); default the LogData's, else from the
        data's magnitude. Recorded as the calibration's ``input_unit``.
    calibrate_kwargs : keyword arguments of :func:`calibrate_accelerometer` (``fix`` adds to the
        model's held parameters; ``noise`` given is used as it is; ``robust="huber"``,
        ``"soft_l1"`` or ``"cauchy"`` with ``robust_scale`` down-weights intervals far from the
        fit, whose indices ``flagged`` lists). ``noise`` may be a
        :class:`beetlecal.noise.NoiseParameters` of the sensor: the noise of each interval mean is then its
        white noise per sample (N sqrt(rate_hz), RMS over the first three columns) over sqrt(count), in place
        of the intervals' own scatter (white noise only: bias instability adds scatter between intervals that
        this leaves out).

    Returns
    -------
    AccelCalibration
        Its standard errors use the larger of the scatter between the interval means (the
        residuals over n - p, scipy's convention) and their white noise from inside the
        intervals (at least the quantisation floor); ``noise_between``, ``noise_within``,
        ``chi2_dof`` and ``verdict`` report both (as many intervals as free parameters leave no
        scatter to measure: ``noise_between`` and ``chi2_dof`` NaN, the white noise alone, a verdict
        "unchecked"); ``flagged`` lists the intervals whose residual
        exceeds 3.5 robust standard deviations (MAD; under ``robust=``, the scatter its threshold
        stands for, C / k),
        at least 3.5 times the white noise of a mean; ``intervals`` the :class:`StaticIntervals` used;
        ``held`` the parameters held; ``input_unit`` the data's unit. A fit that holds the
        misalignment (model 6) also carries its effect: the errors grow by the moves of the estimate
        when each observable sum S_ij + S_ji is held ``HELD_MISALIGNMENT_STD`` (3 mrad) off the
        preset, and ``verdict`` says so.

    Raises
    ------
    ValueError
        When not even scale and bias are determined: the message says how many orientations
        were found and what to record.

    Examples
    --------
    A simulated recording: 100 Hz, the 24 positions held 3 s each, 0.02 m/s^2 of noise per sample.

    >>> import numpy as np
    >>> import beetlecal as bc
    >>> rng = np.random.default_rng(0)
    >>> truth = bc.AccelParams(scale=[1.002, 0.998, 1.001], bias=[0.05, -0.03, 0.02])
    >>> force = np.repeat(9.80665 * bc.positions(45), 300, axis=0)
    >>> samples = truth.forward(force + rng.normal(scale=0.02, size=force.shape))
    >>> cal = bc.calibrate_from_log(samples, 100.0, model=6, seed=0)
    >>> cal.model, len(cal.intervals) > 0
    (6, True)
    >>> bool(np.all(np.abs(cal.params.scale - truth.scale) < 4 * cal.std[:3]))
    True
    """
    from .logs.io import _as_samples, data_unit

    model = _model(model)
    g = _g(g)
    extra_fix = _log_keywords(calibrate_kwargs)
    # A bad robust loss is the caller's mistake, not a design that a simpler model would cure.
    _robust_arguments(calibrate_kwargs.get("robust"), calibrate_kwargs.get("robust_scale"))
    if detect is not None and not isinstance(detect, dict):
        raise TypeError(f"detect: got {_brief(detect)}, expected None or a dict of detect_static keywords")
    if rate_hz is None and isinstance(samples, LogData):
        rate_hz = samples.rate_hz
    intervals = detect_static(samples, rate_hz, **(detect or {}))
    if len(intervals) == 0:
        raise ValueError("samples: no static intervals found; " + _coverage_advice(intervals))
    noise = calibrate_kwargs.pop("noise", None)
    if isinstance(noise, NoiseParameters):
        noise = _mean_noise(intervals, g, noise.sample_noise())
    given_noise = _noise(noise)
    if unit is None and isinstance(samples, LogData):
        unit = samples.unit
    input_unit = data_unit(_as_samples(samples), unit)[0]
    _check_gravity_seen(intervals, input_unit)
    tried, fitted, current = [], None, model
    while fitted is None:
        try:
            fitted = _fit_model(intervals.means, current, g, calibrate_kwargs, extra_fix)
        except (ValueError, _core.BeetlecalError) as exc:  # refused or not converged: a simpler model
            if current not in _SIMPLER:
                raise ValueError(
                    f"samples: this recording determines no calibration ({exc}); " + _coverage_advice(intervals)
                ) from None
            tried.append(f"model {current}: {exc}")
            current = _SIMPLER[current]
    calibration, fix = fitted
    if current != model:
        held = [n for n in fix if n not in MODELS[model]["fix"]]
        warnings.warn(
            f"model={model} is not determined by this recording ({'; '.join(tried)}); fitted model "
            f"{current} ({MODELS[current]['what']}) and held {', '.join(held)} at the preset. "
            + _coverage_advice(intervals, model),
            UserWarning,
            stacklevel=2,
        )
    within = _within_noise(intervals, calibration.x, g, _quantum(samples))
    if given_noise is None and _residual_dof(calibration) == 0 and within > 0:
        # As many means as free coordinates: the fit passes through them, its scatter is zero, and
        # error bars scaled from it were zero too. The white noise within the intervals sets them.
        calibration = _fit_model(intervals.means, current, g, dict(calibrate_kwargs, noise=within), extra_fix)[0]
    _honest_errors(calibration, within, given_noise)
    if all(name in fix for name in _S):
        shifted = [
            _fit_model(intervals.means, current, g, dict(calibrate_kwargs, preset=p), extra_fix)[0]
            for p in _held_misalignment_presets(calibration.preset)
        ]
        _add_held_misalignment(calibration, shifted)
    calibration._amend(
        model=int(current),
        requested_model=int(model),
        intervals=intervals,
        input_unit=input_unit,
        held=[n for n, f in zip(AccelParams.NAMES, calibration.free, strict=False) if not f],
    )
    return calibration
