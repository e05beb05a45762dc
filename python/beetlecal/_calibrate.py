"""In-field calibration from static positions (Sensors 2020, 20, 947, Sec. 3.2-3.4)."""

from __future__ import annotations

import inspect
import json
import time
import warnings
from typing import Any, Callable, Literal, Optional, Sequence, Union, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._model import STANDARD_GRAVITY, _g, _real, _sym_std, _theta
from ._optimize import Bas, Bsas, OptimizeResult, _seed, _wrap_callback
from ._params import (INVARIANT_NAMES, SYMMETRIC_NAMES, AccelParams, _as_rows, _integer, _invariant_jacobian, invariants_of,
                      _brief, _num)

__all__ = ["calibrate_accelerometer", "calibrate_many", "AccelCalibration"]

Optimizer = Union[Bas, Bsas]
_GAUGES = ("preset", "triangular", "free")
_FORMAT = "beetlecal.AccelCalibration/1"
#: Iterations of the default optimizer of ``procedure="joint"`` (Table 2's BSAS otherwise).
JOINT_SEARCH_ITERATIONS = 100


class AccelCalibration:
    """The result of :func:`calibrate_accelerometer`.

    Attributes
    ----------
    params : AccelParams
        The estimate. Under ``gauge="preset"`` the antisymmetric misalignment differences are the
        preset's (not estimated); under ``"triangular"`` S_axz = S_axy = S_ayx = 0.
    x : (15,) the same, Table 1 order.
    preset : AccelParams, the start actually used: the given preset or the crude estimate, with
        the triangular gauge's held terms set to zero.
    cost : float, the final cost under ``loss``.
    residuals : (n,) e_i = |A_i| - g at the estimate (m/s^2).
    loss, procedure, gauge : str, as requested.
    free : (15,) bool, the parameters the fit moved.
    std : (15,) standard errors (NaN for held parameters; under the preset gauge each S term of a
        symmetric pair gets half its sum's error, conditional on the gauge).
    covariance : (15, 15).
    std_symmetric : (3,) standard errors of the observable sums S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx.
    invariants, std_invariants : (12,) the rotation invariants (INVARIANT_NAMES) and their errors.
    noise : float, the per-axis noise (units of g) used for the errors: given, or estimated from
        the residuals as sqrt(sum e^2 / (n - p)) / g.
    noise_estimated : bool.
    nfev, nit : ints; history : list of (stage name, best cost after each iteration).
    success : bool; message : str; elapsed : seconds.
    g : float.
    model : 6, 9 or 15 when the fit came from :func:`calibrate_from_log` (its ``model``); None
        otherwise.
    free_coordinates : int, how many independent quantities were estimated (12 for the full
        model under the preset gauge, 9 for imu_tk's model, 6 for scale and bias).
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
    model: Optional[int]
    free_coordinates: int

    def __init__(self, **fields: Any) -> None:
        self.__dict__.update(fields)

    # -- use --------------------------------------------------------------------------------
    def apply(self, raw: ArrayLike) -> NDArray[np.float64]:
        """Specific force (m/s^2), shape (n, 3), from raw samples, by the exact model inverse."""
        return self.params.inverse(raw)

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
        return {
            "format": _FORMAT,
            "parameter_names": list(AccelParams.NAMES),
            "units": dict(zip(AccelParams.NAMES, AccelParams.UNITS)),
            "params": self.params.to_dict(),
            "preset": self.preset.to_dict(),
            "std": {n: (None if not np.isfinite(s) else float(s)) for n, s in zip(AccelParams.NAMES, self.std)},
            "covariance": [[None if not np.isfinite(c) else float(c) for c in row] for row in self.covariance],
            "std_symmetric": plain(self.std_symmetric),
            "invariant_names": list(INVARIANT_NAMES),
            "invariants": plain(self.invariants),
            "std_invariants": plain(self.std_invariants),
            "model": self.model,
            "free_coordinates": self.free_coordinates,
            "free": [n for n, f in zip(AccelParams.NAMES, self.free) if f],
            "g": self.g, "loss": self.loss, "procedure": self.procedure, "gauge": self.gauge,
            "cost": self.cost, "residuals": plain(self.residuals), "noise": self.noise,
            "noise_estimated": self.noise_estimated, "nfev": self.nfev, "nit": self.nit,
            "history": [[name, plain(h)] for name, h in self.history],
            "success": self.success, "message": self.message, "elapsed": self.elapsed,
        }

    def to_json(self, path: Optional[str] = None, **dumps: Any) -> str:
        """The calibration as JSON (written to ``path`` too when given): parameters with names and
        units, errors, covariance, gauge, loss, g, residuals and history. Round-trips exactly."""
        text = json.dumps(self.to_dict(), indent=dumps.pop("indent", 1), **dumps)
        if path is not None:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
        return text

    @classmethod
    def from_json(cls, text_or_path: str) -> "AccelCalibration":
        """Reads what :meth:`to_json` wrote (a JSON string or a file path)."""
        text = text_or_path
        if not text_or_path.lstrip().startswith("{"):
            with open(text_or_path, encoding="utf-8") as f:
                text = f.read()
        d = json.loads(text)
        if d.get("format") != _FORMAT:
            raise ValueError(f"from_json: got format {d.get('format')!r}, expected {_FORMAT!r}")
        nan = lambda v: np.nan if v is None else v  # noqa: E731
        free = np.array([n in d["free"] for n in AccelParams.NAMES])
        return cls(
            params=AccelParams.from_dict(d["params"]),
            preset=AccelParams.from_dict(d["preset"]),
            x=AccelParams.from_dict(d["params"]).to_array(),
            std=np.array([nan(d["std"][n]) for n in AccelParams.NAMES], dtype=float),
            covariance=np.array([[nan(c) for c in row] for row in d["covariance"]], dtype=float),
            std_symmetric=np.array(d["std_symmetric"], dtype=float),
            invariants=np.array(d["invariants"], dtype=float),
            std_invariants=np.array(d["std_invariants"], dtype=float),
            free=free, model=d["model"], free_coordinates=d["free_coordinates"],
            g=d["g"], loss=d["loss"], procedure=d["procedure"], gauge=d["gauge"],
            cost=d["cost"], residuals=np.array(d["residuals"], dtype=float), noise=d["noise"],
            noise_estimated=d["noise_estimated"], nfev=d["nfev"], nit=d["nit"],
            history=[(name, np.array(h, dtype=float)) for name, h in d["history"]],
            success=d["success"], message=d["message"], elapsed=d["elapsed"],
        )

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
        head = (f"AccelCalibration(loss={self.loss!r}, procedure={self.procedure!r}, gauge={self.gauge!r}, "
                f"cost={self.cost:.6g}, residual RMS={rms:.3g} m/s^2, noise={self.noise:.3g} g"
                f"{' (estimated)' if self.noise_estimated else ''}, nfev={self.nfev}, success={self.success})")
        lines = [head]
        for name, v, s, f, unit in zip(AccelParams.NAMES, self.x, self.std, self.free, AccelParams.UNITS):
            err = f"+- {s:.2e}" if np.isfinite(s) else ("(unobservable)" if f else "(held)")
            lines.append(f"  {name:<6} = {v: .9g} {err:<11} {unit}")
        for name, v, s in zip(SYMMETRIC_NAMES, self.params.symmetric_misalignment, self.std_symmetric):
            lines.append(f"  {name:<11} = {v: .6e} +- {s:.2e}  (observable)")
        if self.gauge == "preset":
            lines.append("  gauge 'preset': the antisymmetric differences of S are held at the preset")
        elif self.gauge == "triangular":
            lines.append("  gauge 'triangular': S_axz = S_axy = S_ayx = 0 (frame fixed to the sensor axes)")
        else:
            lines.append("  gauge 'free': three combinations of S are not observable; their values are arbitrary")
        return "\n".join(lines)


def _preset_theta(preset: Any) -> Optional[list[float]]:
    if preset is None:
        return None
    theta = _theta(preset, "preset")
    try:
        AccelParams.from_array(theta)  # the parameters' own checks, the preset named in front
    except ValueError as exc:
        raise ValueError(f"preset: {exc}") from None
    return theta.tolist()


def _check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(f"{name}: got {value!r}, expected one of {', '.join(map(repr, choices))}")
    return value


def _arguments(g: float, preset: Any, loss: str, procedure: str, gauge: str, fix: Optional[Sequence[str]],
               optimizer: Optional[Optimizer], rounds: Optional[int], polish: bool) -> tuple[dict, dict, Optimizer]:
    if optimizer is None:
        # The joint search only has to land in the optimum's basin, the polish does the rest:
        # 100 iterations serve. The staged procedure is the paper's, with Table 2's 300.
        optimizer = Bsas(max_iter=JOINT_SEARCH_ITERATIONS) if procedure == "joint" else Bsas()
    if not isinstance(optimizer, (Bas, Bsas)):
        raise TypeError(f"optimizer: got {type(optimizer).__name__}, expected a Bas or Bsas instance")
    if isinstance(fix, str):
        fix = [fix]
    try:
        fix_list = [] if fix is None else list(fix)
    except TypeError:  # not iterable
        raise TypeError(f"fix: got {type(fix).__name__}, expected a sequence of parameter names") from None
    for name in fix_list:
        if not isinstance(name, str) or name not in AccelParams.NAMES:
            raise ValueError(f"fix: got unknown name {_brief(name)}, expected names among {', '.join(AccelParams.NAMES)}")
    if rounds is not None:
        rounds = _integer(rounds, "rounds", 1, "None or an integer >= 1")
    args = dict(
        g=_g(g), preset=_preset_theta(preset), loss=_check_choice("loss", loss, ("l1", "l2")),
        procedure=_check_choice("procedure", procedure, ("joint", "staged")),
        gauge=_check_choice("gauge", gauge, _GAUGES), fix=fix_list, method=optimizer._method,
        rounds=None if rounds is None else int(rounds), polish=bool(polish),
    )
    return args, optimizer._settings, optimizer


def _noise_of(noise: Any, data: NDArray[np.float64], g: float) -> Any:
    """A NoiseParameters' white noise per sample (RMS of its first three columns, N sqrt(rate)) in units
    of g, the output unit per m/s^2 taken from the data's mean norm; anything else unchanged."""
    from .noise import NoiseParameters

    if not isinstance(noise, NoiseParameters):
        return noise
    output_per_unit = float(np.mean(np.linalg.norm(data, axis=1))) / g
    return noise.sample_noise() / output_per_unit / g


def _noise(noise: Optional[float]) -> Optional[float]:
    if noise is None:
        return None
    noise = _real(noise, "noise", "None or a finite noise > 0 (units of g)")
    if not (np.isfinite(noise) and noise > 0):
        raise ValueError(f"noise: got {_num(noise)}, expected None or a finite noise > 0 (units of g)")
    return noise


def _results(raws: NDArray[np.float64], outs: list[dict], args: dict, noise: Optional[float],
             elapsed: float) -> list[AccelCalibration]:
    """The calibrations of the core's answers ``outs`` for data sets ``raws`` (b, n, 3), with their
    standard errors: what is left of the linear algebra runs once on the whole stack."""
    theta = np.array([o["theta"] for o in outs]).reshape(len(outs), 15)
    basis = np.asarray(outs[0]["basis"]) if outs else np.zeros((15, 0))
    res = np.array([o["residuals"] for o in outs]).reshape(len(outs), raws.shape[1])
    n, p = raws.shape[1], basis.shape[1]
    if noise is None:
        sigma_e = np.sqrt(np.sum(res**2, axis=1) / max(n - p, 1))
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
    return [AccelCalibration(
        params=AccelParams._from_core(theta[k]), preset=AccelParams._from_core(out["preset"]), x=theta[k], cost=float(out["cost"]), residuals=res[k],
        loss=args["loss"], procedure=args["procedure"], gauge=args["gauge"], free=free, std=std[k],
        covariance=cov[k], std_symmetric=std_sym[k], invariants=invariants[k],
        std_invariants=np.sqrt(np.clip(inv_var[k], 0, None)), noise=float(noise_used[k]),
        noise_estimated=estimated, nfev=int(out["nfev"]), nit=int(out["nit"]),
        history=[(name, np.asarray(h)) for name, h in out["stages"]], success=True,
        message=str(out["message"]), elapsed=elapsed, g=args["g"], model=None, free_coordinates=p,
    ) for k, out in enumerate(outs)]


def _warn_free(gauge: str) -> None:
    if gauge == "free":
        warnings.warn(
            "gauge='free' estimates all six misalignment terms as the paper does, but only their three "
            "symmetric sums are observable from |A|: the antisymmetric parts are arbitrary (not reported with errors)",
            UserWarning, stacklevel=3)


def calibrate_accelerometer(
    raw: ArrayLike, *, g: float = STANDARD_GRAVITY, preset: Union[AccelParams, ArrayLike, None] = None,
    loss: Literal["l1", "l2"] = "l2", procedure: Literal["joint", "staged"] = "joint",
    gauge: Literal["preset", "triangular", "free"] = "preset", fix: Optional[Sequence[str]] = None,
    optimizer: Optional[Optimizer] = None, rounds: Optional[int] = None, polish: bool = True,
    noise: Optional[float] = None, seed: Optional[int] = None,
    callback: Optional[Callable[[OptimizeResult], Any]] = None,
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
        (Levenberg-Marquardt for L2; IRLS for L1), so the answer is the optimum.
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
    """
    data = _as_rows(raw, "raw")
    args, settings, _ = _arguments(g, preset, loss, procedure, gauge, fix, optimizer, rounds, polish)
    noise = _noise(_noise_of(noise, data, args["g"]))
    wrapped = _wrap_callback(callback)
    _warn_free(gauge)
    start = time.perf_counter()
    out = _core.calibrate(data, args, settings, _seed(seed if seed is not None else (optimizer.seed if optimizer else None)), wrapped)
    result = _results(data[None], [out], args, noise, time.perf_counter() - start)[0]
    if out["stopped"]:
        result.message = str(out["message"])
    return result


def _batch_defaults() -> dict[str, Any]:
    """The keyword arguments :func:`calibrate_many` passes on, with the defaults of
    :func:`calibrate_accelerometer` (read off its signature, so they live in one place)."""
    skip = {"seed", "callback"}
    return {name: p.default for name, p in inspect.signature(calibrate_accelerometer).parameters.items()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in skip}


def calibrate_many(raw_batch: ArrayLike, *, seeds: Optional[Sequence[int]] = None, seed: Optional[int] = None,
                   workers: Optional[int] = None, **kwargs: Any) -> list[AccelCalibration]:
    """Calibrate a batch of data sets, shape (b, n, 3), in parallel on every core (Rust threads,
    the GIL released). Keyword arguments are those of :func:`calibrate_accelerometer` (no
    callback). Data set i uses ``seeds[i]``; by default the seeds are drawn from ``seed``, so a
    seed gives the same results whatever ``workers`` is, and each result equals
    ``calibrate_accelerometer(raw_batch[i], seed=seeds[i], **kwargs)``.
    """
    # Without keep_going a failure raises: every entry is a calibration.
    return cast(list[AccelCalibration], _calibrate_batch(raw_batch, seeds, seed, workers, kwargs, keep_going=False))


def _calibrate_batch(raw_batch: ArrayLike, seeds: Optional[Sequence[int]], seed: Optional[int],
                     workers: Optional[int], kwargs: dict[str, Any],
                     keep_going: bool) -> list[Union[AccelCalibration, ValueError]]:
    """:func:`calibrate_many`; with ``keep_going`` a data set that cannot be calibrated gives its
    ValueError in the list (the others kept) instead of raising. Bad arguments always raise."""
    if "callback" in kwargs:
        raise TypeError("calibrate_many: callback is not supported (the fits run in parallel threads)")
    defaults = _batch_defaults()
    unknown = set(kwargs) - set(defaults)
    if unknown:
        raise TypeError(f"calibrate_many: unexpected keyword(s) {sorted(unknown)}")
    try:
        batch = np.array(raw_batch, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"raw_batch: got {type(raw_batch).__name__}, expected a (b, n, 3) array") from exc
    if batch.ndim != 3 or batch.shape[2] != 3 or batch.shape[1] == 0:
        raise ValueError(f"raw_batch: got shape {batch.shape}, expected (b, n, 3) with n >= 1")
    bad = ~np.isfinite(batch)
    if bad.any():
        b, i, _ = np.argwhere(bad)[0]
        raise ValueError(f"raw_batch: data set {b}, row {i} is {batch[b, i].tolist()}, expected finite values")
    if seeds is None:
        rng = np.random.default_rng(_seed(seed))
        seeds = [int(s) for s in rng.integers(0, 2**63, size=batch.shape[0])]
    seeds = [_seed(s) for s in seeds]
    if workers is not None:
        workers = _integer(workers, "workers", 1, "None or an integer >= 1")
    given = {**defaults, **kwargs}
    noise = _noise(given.pop("noise"))
    args, settings, _ = _arguments(**given)
    _warn_free(args["gauge"])
    start = time.perf_counter()
    outs = _core.calibrate_many(batch, args, settings, seeds, workers, keep_going)
    elapsed = (time.perf_counter() - start) / max(len(outs), 1)
    done = [i for i, o in enumerate(outs) if not isinstance(o, ValueError)]
    fits = iter(_results(batch[done], [outs[i] for i in done], args, noise, elapsed))
    return [o if isinstance(o, ValueError) else next(fits) for o in outs]
