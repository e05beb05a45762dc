"""From a raw log to a calibration: static-interval detection, then the calibration of the interval means."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from ._calibrate import AccelCalibration, calibrate_accelerometer
from ._log import LogData, StaticIntervals, detect_static
from ._model import STANDARD_GRAVITY
from ._params import AccelParams
from .noise import NoiseParameters

__all__ = ["calibrate_from_log", "MODELS"]

_S = AccelParams.NAMES[6:12]
_K2 = AccelParams.NAMES[12:15]

#: The reduced models: held parameters and the number of observable free parameters.
MODELS: dict[int, dict[str, Any]] = {
    6: {"fix": _S + _K2, "free": 6, "what": "scale and bias (Ferraris' six-position model)"},
    9: {"fix": _K2, "free": 9, "what": "scale, bias and the observable misalignment (imu_tk's model)"},
    15: {"fix": (), "free": 12, "what": "the paper's full model: scale, bias, misalignment, K2"},
}


def _mean_noise(intervals: StaticIntervals, g: float, sample_noise: Optional[float] = None) -> float:
    """The noise of one interval mean, per axis, in units of g (the sensor's output unit per g
    estimated from the mean norm): the median over intervals of std / sqrt(count), std the
    intervals' own scatter or ``sample_noise`` (a NoiseParameters' white noise per sample)."""
    std = np.sqrt(np.mean(intervals.std**2, axis=1)) if sample_noise is None else sample_noise
    per_mean = std / np.sqrt(intervals.counts)
    output_per_g = float(np.mean(np.linalg.norm(intervals.means, axis=1))) / g
    return float(np.median(per_mean)) / output_per_g / g


def calibrate_from_log(samples: Any, rate_hz: Optional[float] = None, *, g: float = STANDARD_GRAVITY,
                       model: int = 15, detect: Optional[dict[str, Any]] = None,
                       **calibrate_kwargs: Any) -> AccelCalibration:
    """Calibrate from a continuous log: :func:`detect_static`, then
    :func:`calibrate_accelerometer` on the interval means, with the noise of each mean estimated
    from the intervals themselves.

    Parameters
    ----------
    samples : (n, 3) array, DataFrame or LogData (then ``rate_hz`` may be omitted).
    rate_hz : sample rate (Hz).
    g : local gravity (m/s^2).
    model : 6 (scale and bias), 9 (also the observable misalignment; default gauge
        "triangular", as imu_tk), 15 (the paper's full model).
    detect : keyword arguments of :func:`detect_static`.
    calibrate_kwargs : keyword arguments of :func:`calibrate_accelerometer` (``fix`` adds to the
        model's held parameters). ``noise`` may be a :class:`beetlecal.noise.NoiseParameters` of the
        sensor: the noise of each interval mean is then its white noise per sample (N sqrt(rate_hz),
        RMS over the first three columns) over sqrt(count), in place of the intervals' own scatter
        (white noise only: bias instability adds scatter between intervals that this leaves out).

    Returns
    -------
    AccelCalibration
        with the detected :class:`StaticIntervals` as its ``intervals`` attribute (not part of
        its JSON).

    Raises
    ------
    ValueError
        When the log holds too few distinct orientations for the model: the message says how
        many were found and how many are needed.
    """
    if model not in MODELS:
        raise ValueError(f"model: got {model!r}, expected one of 6, 9, 15")
    if rate_hz is None and isinstance(samples, LogData):
        rate_hz = samples.rate_hz
    intervals = detect_static(samples, rate_hz, **(detect or {}))
    spec = MODELS[model]
    if intervals.orientations < spec["free"]:
        raise ValueError(
            f"samples: found {intervals.orientations} distinct orientations in {len(intervals)} static intervals, "
            f"expected at least {spec['free']} for model={model} ({spec['what']})")
    fix = list(spec["fix"]) + [f for f in calibrate_kwargs.pop("fix", None) or [] if f not in spec["fix"]]
    calibrate_kwargs.setdefault("gauge", "triangular" if model == 9 else "preset")
    noise = calibrate_kwargs.get("noise")
    if isinstance(noise, NoiseParameters):
        calibrate_kwargs["noise"] = _mean_noise(intervals, g, noise.sample_noise())
    calibrate_kwargs.setdefault("noise", _mean_noise(intervals, g))
    calibration = calibrate_accelerometer(intervals.means, g=g, fix=fix, **calibrate_kwargs)
    calibration.model = model
    calibration.intervals = intervals
    return calibration
