"""Noise characterisation of an inertial sensor: Allan-type deviations and the IEEE Std 952 noise terms.

* :func:`allan_deviation` computes the overlapping, modified, overlapping Hadamard or total deviation
  of every column of a recording at once, exactly as ``allantools`` defines them (NIST SP 1065),
  with the equivalent degrees of freedom and chi-square confidence intervals per tau.
* :func:`noise_parameters` reads the five noise terms off an overlapping Allan deviation, both by
  the slope-line method of IEEE Std 952 and by a weighted non-negative least-squares fit of the
  model

      sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2,

  Q quantization, N white noise (angle / velocity random walk, unit/sqrt(Hz)), B bias
  instability, K rate random walk (unit sqrt(Hz)), R rate ramp (unit/s).
* :func:`simulate_noise` generates rate samples with given terms (for tests and examples).

All the numerical work is in the Rust core (``beetlecal._core``); this module validates and wraps.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._calibration_schema import read_source, write_text
from ._checks import _brief, _num

__all__ = [
    "AllanAccumulator",
    "AllanDeviation",
    "NoiseParameters",
    "allan_deviation",
    "noise_parameters",
    "simulate_noise",
    "ONE_SIGMA_CI",
    "DEVIATION_KINDS",
    "NOISE_TERMS",
    "TIME_STEP_TOLERANCE",
    "PHASE_OFFSET_ROWS",
    "FIT_TAU_RATIO",
]

#: Confidence of a one-sigma interval, erf(1/sqrt 2) (allantools' default).
ONE_SIGMA_CI: float = _core.ONE_SIGMA_CI
#: The deviations :func:`allan_deviation` computes.
DEVIATION_KINDS: tuple[str, ...] = tuple(_core.DEVIATION_KINDS)
#: (name, IEEE 952 symbol, slope of its line in the log-log Allan deviation) of each term, in the
#: order of every per-term array.
NOISE_TERMS: tuple[tuple[str, str, float], ...] = tuple(tuple(t) for t in _core.NOISE_TERMS)  # type: ignore[misc]
#: A rate's first samples whose mean is taken off before it is integrated to phase.
PHASE_OFFSET_ROWS: int = _core.PHASE_OFFSET_ROWS
#: The noise fit keeps a tau only this far above the last one it kept (closer ones add nothing).
FIT_TAU_RATIO: float = _core.FIT_TAU_RATIO
#: Time stamps whose steps differ from 1/rate_hz by more than this fraction are non-uniform.
TIME_STEP_TOLERANCE: float = 1e-3

_TERM_NAMES = tuple(t[0] for t in NOISE_TERMS)
_DEV_FORMAT = "beetlecal.AllanDeviation/1"
_PARAM_FORMAT = "beetlecal.NoiseParameters/1"
_DEG = 180.0 / math.pi
_STANDARD_GRAVITY = _core.STANDARD_GRAVITY  # the core's, as model.STANDARD_GRAVITY


def _frozen(a: Any, dtype: Any = float) -> NDArray[Any]:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class AllanDeviation:
    """A deviation of every column of a recording at each tau (the result of :func:`allan_deviation`).

    Attributes
    ----------
    taus : (k,) averaging times tau = m / rate_hz in seconds.
    factors : (k,) the averaging factors m.
    adev : (k, c) the deviation of each of the c input columns, in the data's unit (per second for
        phase data: the deviation is always of the rate).
    ci_low, ci_high : (k, c) the confidence interval at confidence ``ci`` (chi-square with ``edf``
        degrees of freedom, NIST SP 1065 eq. 45).
    edf : (k,) equivalent degrees of freedom (Greenhall & Riley, or SP 1065 table 5/7), assuming
        the noise exponent ``alpha``.
    n_terms : (k,) the number of terms of each sum (allantools' ``ns``).
    rate_hz, kind, data, alpha, edf_method, ci : what was asked.
    phase_samples : int, n + 1 for n rate samples, n for phase samples.

    Examples
    --------
    >>> import beetlecal as bc
    >>> ad = bc.allan_deviation(bc.simulate_noise(20000, 100.0, white=0.01, seed=0), 100.0)
    >>> ad.adev.shape == (len(ad.taus), 1)
    True
    """

    taus: NDArray[np.float64]
    factors: NDArray[np.int64]
    adev: NDArray[np.float64]
    ci_low: NDArray[np.float64]
    ci_high: NDArray[np.float64]
    edf: NDArray[np.float64]
    n_terms: NDArray[np.int64]
    rate_hz: float
    kind: str
    data: str
    alpha: int
    edf_method: str
    ci: float
    phase_samples: int

    @property
    def columns(self) -> int:
        """The number of input columns."""
        return int(self.adev.shape[1])

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (format version and units included)."""
        d: dict[str, Any] = {"format": _DEV_FORMAT, "units": {"taus": "s", "adev": "data unit (of the rate)"}}
        for name in ("taus", "factors", "adev", "ci_low", "ci_high", "edf", "n_terms"):
            d[name] = np.asarray(getattr(self, name)).tolist()
        for name in ("rate_hz", "kind", "data", "alpha", "edf_method", "ci", "phase_samples"):
            d[name] = getattr(self, name)
        return d

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """The deviation as JSON (written to ``path`` too when given); round-trips exactly."""
        return _dump_json(self.to_dict(), path)

    @classmethod
    def from_json(cls, text_or_path: str | bytes | os.PathLike[str]) -> AllanDeviation:
        """Reads what :meth:`to_json` wrote (a JSON string or a file path)."""
        d = _load_json(text_or_path, _DEV_FORMAT)
        ints = {"factors", "n_terms"}
        arrays: dict[str, Any] = {
            n: _frozen(d[n], np.int64 if n in ints else float)
            for n in ("taus", "factors", "adev", "ci_low", "ci_high", "edf", "n_terms")
        }
        names = ("rate_hz", "kind", "data", "alpha", "edf_method", "ci", "phase_samples")
        scalars: dict[str, Any] = {n: d[n] for n in names}
        return cls(**arrays, **scalars)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AllanDeviation):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        head = (
            f"AllanDeviation(kind={self.kind!r}, data={self.data!r}, rate_hz={_num(self.rate_hz)}, "
            f"{len(self.taus)} taus {self.taus[0]:.3g}..{self.taus[-1]:.3g} s, {self.columns} columns, "
            f"edf={self.edf_method} alpha={self.alpha}, ci={self.ci:.4g})"
        )
        rows = [head]
        for i in range(len(self.taus)):
            devs = " ".join(f"{v:.4e}" for v in self.adev[i])
            rows.append(f"  tau {self.taus[i]:<10.4g} edf {self.edf[i]:<10.4g} {devs}")
        return "\n".join(rows)


def _dump_json(d: dict[str, Any], path: str | os.PathLike[str] | None) -> str:
    return write_text(json.dumps(d), path)


def _load_json(text_or_path: str | bytes | os.PathLike[str], fmt: str) -> dict[str, Any]:
    d = json.loads(read_source(text_or_path))
    if d.get("format") != fmt:
        raise ValueError(f"from_json: got format {d.get('format')!r}, expected {fmt!r}")
    return d


def _uniform(x: NDArray[Any], t: Any, rate_hz: float, resample: bool) -> NDArray[Any]:
    """x (n, c) itself when the time stamps ``t`` step by 1/rate_hz; linearly interpolated onto
    such steps with a warning when ``resample``; otherwise ValueError."""
    t = np.asarray(t, dtype=float)
    if t.shape != (x.shape[0],):
        raise ValueError(f"t: got shape {t.shape}, expected ({x.shape[0]},), one time stamp per sample")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"t[{int(np.argmin(np.isfinite(t)))}]: got a non-finite time stamp, expected finite seconds")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(
            f"t[{i + 1}]: got {_num(float(t[i + 1]))} after {_num(float(t[i]))}, "
            "expected strictly increasing time stamps"
        )
    tau0 = 1.0 / rate_hz
    worst = float(np.max(np.abs(steps - tau0)) / tau0) if len(steps) else 0.0
    if worst <= TIME_STEP_TOLERANCE:
        return x
    gap = float(np.max(steps))
    if not resample:
        raise ValueError(
            f"t: got time steps from {_num(float(steps.min()))} to {_num(gap)} s (up to "
            f"{100 * worst:.3g} % off 1/rate_hz = {_num(tau0)} s), expected uniform sampling; "
            "pass resample=True to interpolate onto a uniform grid"
        )
    grid = t[0] + tau0 * np.arange(int(math.floor((t[-1] - t[0]) / tau0)) + 1)
    out = np.column_stack([np.interp(grid, t, x[:, c].astype(float)) for c in range(x.shape[1])])
    warnings.warn(
        f"allan_deviation: resampled {x.shape[0]} samples onto {len(grid)} at {_num(rate_hz)} Hz by linear "
        f"interpolation: time steps were up to {100 * worst:.3g} % off 1/rate_hz, the longest gap "
        f"{_num(gap)} s (interpolation smooths the noise above the gaps' frequency)",
        RuntimeWarning,
        stacklevel=3,
    )
    return out


def _as_table(x: ArrayLike, axis: int) -> NDArray[Any]:
    """x as (n, c) with the time axis first, without a copy when its memory allows."""
    a = x if isinstance(x, np.ndarray) else np.asarray(x)
    if a.dtype.kind not in "fiu":
        raise ValueError(f"x: got an array of dtype {a.dtype}, expected real numbers (float or integer)")
    if a.ndim not in (1, 2):
        raise ValueError(f"x: got an array of shape {a.shape}, expected (n,) or 2-D samples")
    if a.ndim == 1:
        a = a[:, None]
    if axis not in (0, 1, -1, -2):
        raise ValueError(f"axis: got {_brief(axis)}, expected 0 or 1 (the time axis)")
    if axis in (1, -1):
        a = a.T
    if not a.dtype.isnative:
        a = a.astype(a.dtype.newbyteorder("="))
    if not (a.flags.c_contiguous or a.flags.f_contiguous):
        a = np.ascontiguousarray(a)  # a strided view: the only case that is copied
    return a


def allan_deviation(
    x: ArrayLike,
    rate_hz: float,
    *,
    taus: str | ArrayLike = "octave",
    kind: str = "overlapping",
    data: str = "rate",
    axis: int = 0,
    t: ArrayLike | None = None,
    resample: bool = False,
    alpha: int = 0,
    edf: str = "greenhall",
    ci: float = ONE_SIGMA_CI,
) -> AllanDeviation:
    """The deviation of every column of ``x`` at each tau, with EDF and confidence intervals.

    Parameters
    ----------
    x : (n, c) samples (or (n,) for one column; ``axis=1`` for (c, n)). Any real dtype: float64,
        float32 and integer arrays (and numpy memmaps) in C or Fortran order are read in place,
        converted sample by sample into one column's phase at a time (n + 1 doubles, the only
        buffer); only a strided view is copied first.
    rate_hz : the sample rate (Hz); tau0 = 1 / rate_hz.
    taus : "octave" (m = 1, 2, 4, ...), "decade" (1, 2, 4, 10, 20, 40, ...), "all" (1 .. n-1) as
        ``allantools`` generates them from the phase length, or taus in seconds (each rounded to the
        nearest m; one the data cannot reach is an error). Factors leaving fewer than two terms are
        dropped, as allantools does.
    kind : "overlapping" (allantools ``oadev``), "modified" (``mdev``), "hadamard" (``ohdev``) or
        "total" (``totdev``).
    data : "rate" (allantools "freq": integrated to phase after removing the mean of its first
        ``PHASE_OFFSET_ROWS`` samples, which the deviations do not depend on) or "phase".
    t : optional time stamps (s), one per sample, checked against 1/rate_hz (tolerance
        ``beetlecal.noise.TIME_STEP_TOLERANCE``): non-uniform steps or gaps are a ValueError, unless ``resample``
        interpolates linearly onto a uniform grid (with a RuntimeWarning saying how much).
    alpha : the noise exponent (S_y(f) ~ f^alpha) assumed by the EDF: 2 white phase, 1 flicker
        phase, 0 white rate (default; an IMU's white noise), -1 flicker rate, -2 rate random walk.
    edf : "greenhall" (allantools ``edf_greenhall``; the total deviation uses SP 1065 table 7 as
        ``edf_totdev``) or "simple" (``edf_simple``, SP 1065 table 5).
    ci : the confidence of the interval (default one sigma, 0.6827).

    Returns
    -------
    AllanDeviation

    Raises
    ------
    ValueError naming the argument: a single sample, a NaN or infinite sample, a constant column,
    a tau the data cannot reach, non-uniform time stamps, unknown names.

    Examples
    --------
    >>> import beetlecal as bc
    >>> x = bc.simulate_noise(20000, 100.0, white=0.01, seed=0)
    >>> ad = bc.allan_deviation(x, 100.0)
    >>> float(ad.adev[0, 0] * ad.taus[0] ** 0.5).__round__(3)  # white noise: sigma(tau) = N / sqrt(tau)
    0.01
    """
    table = _as_table(x, axis)
    rate = float(rate_hz) if isinstance(rate_hz, (int, float, np.integer, np.floating)) else math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate_hz: got {_brief(rate_hz)}, expected a finite sample rate > 0 (Hz)")
    if t is not None:
        table = _uniform(table, t, rate, resample)
    spec = _tau_spec(taus, alpha)
    out = _core.allan_deviation(table, rate, spec, kind, data, int(alpha), edf, float(ci))
    return _deviation(out, rate, kind, data, int(alpha), edf, float(ci))


def _tau_spec(taus: str | ArrayLike, alpha: Any) -> Any:
    """``taus`` as the core takes it, after the checks it leaves to Python (and ``alpha``'s)."""
    spec: Any = taus if isinstance(taus, str) else np.asarray(taus, dtype=float).ravel()
    if not isinstance(spec, str) and not np.all(np.isfinite(spec) & (spec > 0)):
        raise ValueError(f"taus: got {_brief(taus)}, expected taus > 0 in seconds")
    if not isinstance(alpha, (int, np.integer)) or isinstance(alpha, bool):
        raise ValueError(f"alpha: got {_brief(alpha)}, expected an integer noise exponent in -4..2")
    return spec


def _deviation(out: Any, rate: float, kind: str, data: str, alpha: int, edf: str, ci: float) -> AllanDeviation:
    return AllanDeviation(
        taus=_frozen(out["taus"]),
        factors=_frozen(out["factors"], np.int64),
        adev=_frozen(out["dev"]),
        ci_low=_frozen(out["ci_low"]),
        ci_high=_frozen(out["ci_high"]),
        edf=_frozen(out["edf"]),
        n_terms=_frozen(out["terms"], np.int64),
        rate_hz=rate,
        kind=kind,
        data=data,
        alpha=alpha,
        edf_method=edf,
        ci=ci,
        phase_samples=int(out["phase_samples"]),
    )


class AllanAccumulator:
    """A recording fed in chunks of rows, for one longer than is convenient to hold whole.

    Each :meth:`add` extends every column's phase in the core (n + 1 doubles a column: the
    samples themselves are not kept), and :meth:`deviation` gives exactly, bit for bit, what
    :func:`allan_deviation` gives for all the rows read at once. A rate's offset is the mean of its
    first ``beetlecal.noise.PHASE_OFFSET_ROWS`` samples (the deviations do not depend on it; it only
    keeps the integral small), so no chunk needs to see ahead.

    Parameters
    ----------
    rate_hz : the sample rate (Hz).
    columns : the number of columns of every chunk.
    data : "rate" or "phase", as :func:`allan_deviation`.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> x = bc.simulate_noise(30000, 100.0, white=0.01, columns=3, seed=0)
    >>> acc = bc.AllanAccumulator(100.0, columns=3)
    >>> for chunk in np.array_split(x, 7):
    ...     acc.add(chunk)
    >>> acc.rows, acc.deviation() == bc.allan_deviation(x, 100.0)
    (30000, True)
    """

    def __init__(self, rate_hz: float, *, columns: int, data: str = "rate") -> None:
        if not isinstance(columns, (int, np.integer)) or isinstance(columns, bool) or columns < 1:
            raise ValueError(f"columns: got {_brief(columns)}, expected an integer >= 1")
        rate = float(rate_hz) if isinstance(rate_hz, (int, float, np.integer, np.floating)) else math.nan
        self._core = _core.AllanAccumulator(rate, data, int(columns))
        self._rate, self._data, self._columns = rate, data, int(columns)

    @property
    def rows(self) -> int:
        """Rows taken in so far."""
        return int(self._core.rows)

    def add(self, chunk: ArrayLike) -> None:
        """Appends ``chunk``, (rows, columns) (or (rows,) for one column), any real dtype, read in place.
        A chunk with a NaN or infinite sample is refused whole (ValueError naming its row in the recording)."""
        table = _as_table(chunk, 0)
        if table.shape[1] != self._columns:
            raise ValueError(f"chunk: got {table.shape[1]} columns, expected {self._columns}")
        self._core.add(table)

    def deviation(
        self,
        *,
        taus: str | ArrayLike = "octave",
        kind: str = "overlapping",
        alpha: int = 0,
        edf: str = "greenhall",
        ci: float = ONE_SIGMA_CI,
    ) -> AllanDeviation:
        """The deviation of the rows so far; the arguments are :func:`allan_deviation`'s."""
        spec = _tau_spec(taus, alpha)
        out = self._core.deviation(spec, kind, int(alpha), edf, float(ci))
        return _deviation(out, self._rate, kind, self._data, int(alpha), edf, float(ci))

    def __repr__(self) -> str:
        return (
            f"AllanAccumulator(rate_hz={_num(self._rate)}, columns={self._columns}, data={self._data!r}, "
            f"rows={self.rows})"
        )


@dataclass(frozen=True, eq=False)
class NoiseParameters:
    """The IEEE 952 noise terms of each column (the result of :func:`noise_parameters`).

    The primary estimates are the generalised NNLS fit of all five terms; ``slope_line`` holds the
    standard's slope-line estimates. Units follow the data's unit u (u = rad/s for a gyroscope,
    m/s^2 for an accelerometer): Q in u s, N in u/sqrt(Hz), B in u, K in u sqrt(Hz), R in u/s.

    Attributes
    ----------
    quantization, white_noise, bias_instability, random_walk, ramp : (c,) the fitted terms
        (0 where the fit finds none).
    std : dict term name -> (c,) standard uncertainty (first order, from the covariance of the taus'
        variances, their correlation included). For a term fitted at zero, the largest value within
        one sigma of the data (a one-sided bound: the square root of its squared term's sigma with the
        term freed); NaN where the data cannot tell it from the other terms.
    slope_line, slope_line_std : dict term name -> (c,) the slope-line estimates and uncertainties
        (NaN where no tau shows the term's slope within 0.25).
    chi2, dof : (c,) the fit's generalised residual sum of squares r^T C^-1 r and degrees of freedom.
    taus : (k,) the taus fitted (the deviation's, thinned to ``FIT_TAU_RATIO`` apart); rate_hz : float.

    Examples
    --------
    >>> import beetlecal as bc
    >>> ad = bc.allan_deviation(bc.simulate_noise(20000, 100.0, white=0.01, seed=0), 100.0)
    >>> p = bc.noise_parameters(ad)
    >>> bool(p.white_noise[0] > 3 * p.std["white_noise"][0])
    True
    """

    quantization: NDArray[np.float64]
    white_noise: NDArray[np.float64]
    bias_instability: NDArray[np.float64]
    random_walk: NDArray[np.float64]
    ramp: NDArray[np.float64]
    std: dict[str, NDArray[np.float64]]
    slope_line: dict[str, NDArray[np.float64]]
    slope_line_std: dict[str, NDArray[np.float64]]
    chi2: NDArray[np.float64]
    dof: NDArray[np.int64]
    taus: NDArray[np.float64]
    rate_hz: float
    _values: NDArray[np.float64] = field(repr=False)

    @property
    def values(self) -> NDArray[np.float64]:
        """(c, 5) the fitted terms in ``beetlecal.noise.NOISE_TERMS`` order."""
        return self._values

    def model_adev(self, taus: ArrayLike | None = None) -> NDArray[np.float64]:
        """(k, c) the fitted model's Allan deviation at ``taus`` (default: the fitted taus)."""
        return np.sqrt(self.term_avar(taus).sum(axis=2))

    def term_avar(self, taus: ArrayLike | None = None) -> NDArray[np.float64]:
        """(k, c, 5) each term's Allan variance at ``taus``: its line, for plotting."""
        tau = self.taus if taus is None else np.asarray(taus, dtype=float).ravel()
        basis = _core.noise_term_basis(np.ascontiguousarray(tau))
        return basis[:, None, :] * (self._values**2)[None, :, :]

    def sample_noise(self, columns: Sequence[int] = (0, 1, 2)) -> float:
        """The standard deviation of one sample's white noise, N sqrt(rate_hz), RMS over ``columns``
        (the data's unit): what a calibration's ``noise=`` stands for (see :func:`calibrate_accelerometer`)."""
        cols = list(columns)
        if not cols or min(cols) < 0 or max(cols) >= len(self.white_noise):
            raise ValueError(f"columns: got {cols}, expected indices below {len(self.white_noise)}")
        return float(np.sqrt(np.mean(self.white_noise[cols] ** 2) * self.rate_hz))

    def datasheet(self, sensor: str) -> dict[str, NDArray[np.float64]]:
        """The terms in datasheet units. ``sensor="gyroscope"`` (data in rad/s): white noise in
        deg/sqrt(h), bias instability in deg/h, random walk in deg/h/sqrt(h). ``"accelerometer"``
        (data in m/s^2): white noise in micro-g/sqrt(Hz), bias instability in micro-g, random walk in
        micro-g sqrt(Hz) (g = 9.80665 m/s^2)."""
        if sensor == "gyroscope":
            return {
                "white_noise_deg_per_sqrt_h": self.white_noise * _DEG * 60.0,
                "bias_instability_deg_per_h": self.bias_instability * _DEG * 3600.0,
                "random_walk_deg_per_h_sqrt_h": self.random_walk * _DEG * 3600.0 * 60.0,
            }
        if sensor == "accelerometer":
            micro_g = 1e6 / _STANDARD_GRAVITY
            return {
                "white_noise_ug_per_sqrt_hz": self.white_noise * micro_g,
                "bias_instability_ug": self.bias_instability * micro_g,
                "random_walk_ug_sqrt_hz": self.random_walk * micro_g,
            }
        raise ValueError(f"sensor: got {_brief(sensor)}, expected 'gyroscope' or 'accelerometer'")

    def to_kalibr_yaml(
        self,
        accelerometer: Sequence[int] | None = (0, 1, 2),
        gyroscope: Sequence[int] | None = (3, 4, 5),
        *,
        gyroscope_params: NoiseParameters | None = None,
        path: str | None = None,
    ) -> str:
        """Kalibr's ``imu.yaml`` noise block.

        Convention: Kalibr takes continuous-time densities and discretises them itself
        (sigma_d = sigma_c / sqrt(dt) for the white noise, sigma_c sqrt(dt) for the walk), so
        ``*_noise_density`` is N (m/s^2/sqrt(Hz), rad/s/sqrt(Hz): the Allan deviation's -1/2 line at
        tau = 1 s) and ``*_random_walk`` is K (m/s^3/sqrt(Hz), rad/s^2/sqrt(Hz): the +1/2 line at
        tau = 3 s), the largest over the sensor's columns (data in m/s^2 and rad/s). The values are not
        inflated; Kalibr's authors advise inflating them for real-world motion. The gyroscope's columns
        are taken from ``gyroscope_params`` when given (a separate recording); ``None`` leaves a sensor out.
        """
        lines = []
        for sensor, cols, source in (
            ("accelerometer", accelerometer, self),
            ("gyroscope", gyroscope, gyroscope_params or self),
        ):
            if cols is None:
                continue
            cols = list(cols)
            if not cols or min(cols) < 0 or max(cols) >= len(source.white_noise):
                raise ValueError(f"{sensor}: got columns {cols}, expected indices below {len(source.white_noise)}")
            for key, term in (("noise_density", source.white_noise), ("random_walk", source.random_walk)):
                value = float(np.max(term[cols]))
                if not (math.isfinite(value) and value > 0):
                    # A filter given zero noise trusts the sensor blindly: refuse rather than write it.
                    raise ValueError(
                        f"{sensor}_{key}: got {_num(value)} (the fit finds no such term in columns "
                        f"{cols}), expected a density > 0; is the recording still and long enough?"
                    )
                lines.append(f"{sensor}_{key}: {value:.6e}")
        lines.append(f"update_rate: {self.rate_hz:.6g}")
        text = "\n".join(lines) + "\n"
        if path is not None:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
        return text

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (format version and units included; NaN as null)."""

        def plain(a: Any) -> Any:
            return [None if not math.isfinite(v) else v for v in np.asarray(a, dtype=float).tolist()]

        return {
            "format": _PARAM_FORMAT,
            "units": {
                "quantization": "u s",
                "white_noise": "u/sqrt(Hz)",
                "bias_instability": "u",
                "random_walk": "u sqrt(Hz)",
                "ramp": "u/s",
                "taus": "s",
            },
            "terms": {n: plain(getattr(self, n)) for n in _TERM_NAMES},
            "std": {n: plain(v) for n, v in self.std.items()},
            "slope_line": {n: plain(v) for n, v in self.slope_line.items()},
            "slope_line_std": {n: plain(v) for n, v in self.slope_line_std.items()},
            "chi2": plain(self.chi2),
            "dof": np.asarray(self.dof).tolist(),
            "taus": plain(self.taus),
            "rate_hz": self.rate_hz,
        }

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """The terms as JSON (written to ``path`` too when given); round-trips exactly."""
        return _dump_json(self.to_dict(), path)

    @classmethod
    def from_json(cls, text_or_path: str | bytes | os.PathLike[str]) -> NoiseParameters:
        """Reads what :meth:`to_json` wrote (a JSON string or a file path)."""
        d = _load_json(text_or_path, _PARAM_FORMAT)
        arr = lambda v: _frozen([math.nan if x is None else x for x in v])  # noqa: E731
        values = np.column_stack([arr(d["terms"][n]) for n in _TERM_NAMES])
        return _parameters(
            values,
            {n: arr(v) for n, v in d["std"].items()},
            {n: arr(v) for n, v in d["slope_line"].items()},
            {n: arr(v) for n, v in d["slope_line_std"].items()},
            arr(d["chi2"]),
            _frozen(d["dof"], np.int64),
            arr(d["taus"]),
            d["rate_hz"],
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NoiseParameters):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        rows = [
            f"NoiseParameters({len(self.white_noise)} columns, {len(self.taus)} taus, rate_hz={_num(self.rate_hz)};"
            " weighted NNLS fit, +- one sigma; [slope-line])"
        ]
        for c in range(len(self.white_noise)):
            parts = []
            for (name, symbol, _), v in zip(NOISE_TERMS, self._values[c], strict=False):
                parts.append(f"{symbol}={v:.3e}+-{self.std[name][c]:.1e} [{self.slope_line[name][c]:.3e}]")
            rows.append(f"  column {c}: " + ", ".join(parts))
        return "\n".join(rows)


def _parameters(
    values: NDArray[np.float64],
    std: dict[str, NDArray[np.float64]],
    slope: dict[str, NDArray[np.float64]],
    slope_std: dict[str, NDArray[np.float64]],
    chi2: NDArray[np.float64],
    dof: NDArray[np.int64],
    taus: NDArray[np.float64],
    rate_hz: float,
) -> NoiseParameters:
    values = _frozen(values)
    per_term = {n: _frozen(values[:, j]) for j, n in enumerate(_TERM_NAMES)}
    return NoiseParameters(
        **per_term,
        std=std,
        slope_line=slope,
        slope_line_std=slope_std,
        chi2=_frozen(chi2),
        dof=_frozen(dof, np.int64),
        taus=_frozen(taus),
        rate_hz=float(rate_hz),
        _values=values,
    )


def noise_parameters(adev: AllanDeviation) -> NoiseParameters:
    """The IEEE 952 noise terms of each column of an overlapping Allan deviation of rate data.

    The fit minimises sum_i (sigma_i^2 - model(tau_i))^2 / s_i^2 over the five squared terms, all >= 0
    (Lawson-Hanson NNLS), s_i^2 = 2 model_i^2 / edf_i the variance of a chi-square variance estimate
    (edf_i Greenhall's for the noise of the term that dominates the model at tau_i: Q alpha=2, N 0,
    B -1, K and R -2), iterated from the observed variance; taus closer than ``FIT_TAU_RATIO`` are
    thinned out. The estimates at different taus share samples and are correlated (neighbouring
    octaves of white noise by ~0.5): C_ij = rho_ij s_i s_j, rho computed under the fitted model's
    spectrum. The uncertainties are this fit's sandwich covariance with C,
    (A^T W A)^-1 A^T W C W A (A^T W A)^-1, scaled up by chi2 over its expectation under C when above 1
    (weighting by C^-1 itself would bias the terms low: Peelle's puzzle). The slope-line
    estimates read each term off the line of its slope through the tau whose local slope is nearest
    (B at the minimum of the deviation: sigma_min / sqrt(2 ln 2 / pi)); their uncertainty is half the
    deviation's confidence interval there, relative.

    Examples
    --------
    >>> import beetlecal as bc
    >>> ad = bc.allan_deviation(bc.simulate_noise(20000, 100.0, white=0.01, seed=0), 100.0)
    >>> bc.noise_parameters(ad).white_noise.round(3)
    array([0.01])
    """
    if not isinstance(adev, AllanDeviation):
        raise ValueError(f"adev: got {_brief(adev)}, expected an AllanDeviation")
    if adev.kind != "overlapping":
        raise ValueError(
            f"adev.kind: got {adev.kind!r}, expected 'overlapping' (the IEEE 952 terms are those of the Allan variance)"
        )
    fit = _core.fit_noise(
        np.ascontiguousarray(adev.taus),
        [int(m) for m in adev.factors],
        np.ascontiguousarray(adev.adev**2),
        adev.phase_samples,
    )
    value, std = _core.slope_line(
        np.ascontiguousarray(adev.taus),
        np.ascontiguousarray(adev.adev),
        np.ascontiguousarray(adev.ci_low),
        np.ascontiguousarray(adev.ci_high),
    )
    value, std = value.reshape(-1, 5), std.reshape(-1, 5)
    names = _TERM_NAMES
    return _parameters(
        fit["value"],
        {n: _frozen(fit["std"][:, j]) for j, n in enumerate(names)},
        {n: _frozen(value[:, j]) for j, n in enumerate(names)},
        {n: _frozen(std[:, j]) for j, n in enumerate(names)},
        fit["chi2"],
        np.asarray(fit["dof"], dtype=np.int64),
        adev.taus[np.asarray(fit["used"], dtype=np.int64)],
        adev.rate_hz,
    )


def simulate_noise(
    n: int,
    rate_hz: float,
    *,
    white: float = 0.0,
    bias_instability: float = 0.0,
    random_walk: float = 0.0,
    ramp: float = 0.0,
    quantization: float = 0.0,
    columns: int = 1,
    seed: int = 0,
) -> NDArray[np.float64]:
    """(n, columns) rate samples at ``rate_hz`` with the given IEEE 952 terms (units as
    :class:`NoiseParameters`), each column independent (Xoshiro256PlusPlus, its own stream).

    y_k = (e_{k+1} - e_k) rate_hz + white sqrt(rate_hz) w_k + flicker_k + b_k + ramp k / rate_hz:
    e white with standard deviation ``quantization``; w standard normal; flicker a sum of first-order
    Gauss-Markov processes, three per decade of correlation time from 1/rate_hz to ten times the
    record, whose two-sided spectrum is B^2 / (2 pi f) between them (IEEE 952's two-sided convention;
    the Allan deviation's plateau is B sqrt(2 ln 2 / pi) away from the ends); b a random walk with steps
    ``random_walk / sqrt(rate_hz)``.

    Examples
    --------
    >>> import beetlecal as bc
    >>> x = bc.simulate_noise(10000, 100.0, white=0.01, columns=3, seed=0)
    >>> x.shape, round(float(x.std()), 2)  # per sample: the white density N times sqrt(rate_hz)
    ((10000, 3), 0.1)
    """
    return _core.simulate_noise(
        int(n),
        int(columns),
        float(rate_hz),
        float(quantization),
        float(white),
        float(bias_instability),
        float(random_walk),
        float(ramp),
        int(seed),
    )
