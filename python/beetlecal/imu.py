"""Both halves of an IMU from one recording: the accelerometer from its static intervals, then the
gyroscope from the turns between them (:func:`calibrate_imu`), and a simulator of such recordings
with a known truth (:func:`simulate_imu_log`)."""

from __future__ import annotations

import inspect
import json
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import gyro as _gyro
from ._calibration_schema import read_source, write_text
from ._checks import _brief
from ._core import BeetlecalError
from .calibrate import AccelCalibration, calibrate_from_log
from .gyro import GyroCalibration, GyroParams, _with_input_unit, calibrate_gyroscope
from .logs import LogData
from .magnetometer import MagCalibration, calibrate_magnetometer
from .model import STANDARD_GRAVITY
from .noise import NoiseParameters
from .params import AccelParams

__all__ = ["ImuCalibration", "SimulatedImuLog", "calibrate_imu", "simulate_imu_log"]

_FORMAT = "beetlecal.ImuCalibration/1"


@dataclass(frozen=True, eq=False)
class ImuCalibration:
    """An accelerometer, a gyroscope and optionally a magnetometer calibration of one IMU
    (:func:`calibrate_imu`). ``mag`` is None without a magnetometer; tied to the accelerometer
    (``mag.gauge``), its h is in the accelerometer's frame.

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> cal = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g)
    >>> type(cal.accel).__name__, type(cal.gyro).__name__
    ('AccelCalibration', 'GyroCalibration')
    """

    accel: AccelCalibration
    gyro: GyroCalibration
    mag: MagCalibration | None = None

    @overload
    def apply(
        self, acc: ArrayLike | LogData, gyro: ArrayLike | LogData
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    @overload
    def apply(
        self, acc: ArrayLike | LogData, gyro: ArrayLike | LogData, mag: ArrayLike | LogData
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
    def apply(
        self, acc: ArrayLike | LogData, gyro: ArrayLike | LogData, mag: ArrayLike | LogData | None = None
    ) -> tuple[NDArray[np.float64], ...]:
        """(specific force in m/s^2, rates in rad/s) of raw samples, and with ``mag`` the calibrated
        field h (units of the calibration's field); for a g-sensitive gyro the two must be sampled
        together (the calibrated specific force of each row is used)."""
        a = acc.sensor("acc") if isinstance(acc, LogData) else acc
        w = self._gyro_rows_checked(gyro) if isinstance(gyro, LogData) else gyro
        force = self.accel.apply(a)
        omega = self.gyro.apply(w, force if self.gyro.model == 21 else None)
        if mag is None:
            return force, omega
        if self.mag is None:
            raise ValueError("mag: got magnetometer samples, expected none (this calibration has no magnetometer)")
        return force, omega, self.mag.apply(_mag_rows(mag))

    def _gyro_rows_checked(self, log: LogData) -> NDArray[np.float64]:
        """A gyro log's rows, refused when its columns state a unit other than the calibration's
        raw data's (K took that unit in: deg/s read by a rad/s calibration is 57x off)."""
        recorded = self.gyro.input_unit
        if log.gyro_unit is not None and recorded is not None and log.gyro_unit != recorded:
            raise ValueError(
                f"gyro: the log's gyroscope columns are in {log.gyro_unit}, expected {recorded} as the raw data "
                "this calibration was made from (its scale maps that unit to rad/s); convert the log, or "
                "calibrate from a log in this unit"
            )
        return _gyro_rows(log)

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """The calibrations as one JSON document (format version, units inside each)."""
        d = {"format": _FORMAT, "accel": self.accel.to_dict(), "gyro": self.gyro.to_dict()}
        if self.mag is not None:
            d["mag"] = self.mag.to_dict()
        return write_text(json.dumps(d, indent=1), path)

    @classmethod
    def from_json(cls, text_or_path: str | bytes | os.PathLike[str]) -> ImuCalibration:
        d = json.loads(read_source(text_or_path))
        if d.get("format") != _FORMAT:
            raise ValueError(f"from_json: got format {d.get('format')!r}, expected {_FORMAT!r}")
        mag = None if d.get("mag") is None else MagCalibration.from_json(json.dumps(d["mag"]))
        return cls(AccelCalibration.from_json(json.dumps(d["accel"])), GyroCalibration.from_dict(d["gyro"]), mag)

    def __repr__(self) -> str:
        mag = "" if self.mag is None else f",\nmag={self.mag!r}"
        return f"ImuCalibration(\naccel={self.accel!r},\ngyro={self.gyro!r}{mag})"


def _mag_rows(mag: ArrayLike | LogData) -> NDArray[np.float64]:
    """Magnetometer samples: a LogData's magnetometer columns (its samples if it names none)."""
    if isinstance(mag, LogData):
        return mag.sensor("mag") if mag.mag is not None or mag.samples is None else mag.samples
    return np.asarray(mag, dtype=np.float64)


def _gyro_rows(log: LogData) -> NDArray[np.float64]:
    """A gyroscope log's samples: its named gyroscope columns, else its three unnamed ones (imu_tk's
    files); a log with neither is refused in one line."""
    return log.gyro if log.gyro is not None else log.sensor("acc")


def _calibrate_mag(
    mag: ArrayLike | LogData, accel: AccelCalibration, acc: NDArray[np.float64], options: dict[str, Any]
) -> MagCalibration:
    """The magnetometer; with one sample per accelerometer row, its frame tied to the
    accelerometer's through the dip angle (model "full" unless ``options`` names one)."""
    samples = _mag_rows(mag)
    if len(samples) != len(acc):
        warnings.warn(
            f"mag: {len(samples)} samples for {len(acc)} accelerometer rows, so the frames are not tied "
            "(the soft iron is held symmetric); record both sensors on the same rows to tie them",
            UserWarning,
            stacklevel=3,
        )
        return calibrate_magnetometer(samples, **{"model": "ellipsoid", **options})
    return calibrate_magnetometer(samples, **{"model": "full", **options, "accel": accel, "acc": acc})


def _samples_and_times(
    data: ArrayLike | LogData, t: ArrayLike | None, rate_hz: float | None, name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    stamps: ArrayLike | None
    rate: float | None
    if isinstance(data, LogData):
        samples, stamps, rate = _gyro_rows(data) if name == "gyro" else data.sensor("acc"), data.time, data.rate_hz
    else:
        samples, stamps, rate = np.asarray(data, dtype=np.float64), t, rate_hz
    if stamps is None:
        if rate is None:
            raise ValueError(f"rate_hz: got None, expected the sample rate of {name} (or time stamps t)")
        stamps = np.arange(len(samples)) / rate
    times = np.asarray(stamps, dtype=np.float64)
    if rate is None:
        rate = 1.0 / float(np.median(np.diff(times)))
    return samples, times, float(rate)


def calibrate_imu(
    acc: ArrayLike | LogData,
    gyro: ArrayLike | LogData,
    *,
    t: ArrayLike | None = None,
    rate_hz: float | None = None,
    gyro_t: ArrayLike | None = None,
    g: float = STANDARD_GRAVITY,
    accel_model: int = 9,
    gyro_model: int = 12,
    detect: dict[str, Any] | None = None,
    seed: int | None = 0,
    noise: NoiseParameters | None = None,
    mag: ArrayLike | LogData | None = None,
    mag_options: dict[str, Any] | None = None,
    **gyro_kwargs: Any,
) -> ImuCalibration:
    """Calibrate the accelerometer (:func:`calibrate_from_log`: static intervals, ``accel_model``), then
    the gyroscope on the turns between those intervals (:func:`calibrate_gyroscope`), no preset needed;
    and with ``mag``, the magnetometer (:func:`calibrate_magnetometer`) on all its samples.

    Parameters
    ----------
    acc, gyro : (n, 3) raw samples, or LogData (from :func:`load_log`, their time columns used).
    t : time stamps (s) of ``acc`` (and of ``gyro`` unless ``gyro_t`` is given), or ``rate_hz``.
    gyro_t : the gyroscope's own time stamps when it is sampled apart, on the same clock.
    g : local gravity (m/s^2).
    accel_model : 6, 9 or 15 (see ``beetlecal.calibrate.MODELS``); gyro_model : 12 or 21.
    detect : keyword arguments of :func:`detect_static`.
    noise : a :class:`beetlecal.noise.NoiseParameters` of the still IMU, 6 columns in the raw units: the
        accelerometer's three (``noise=`` of :func:`calibrate_from_log`) then the gyroscope's
        (``noise=`` of :func:`calibrate_gyroscope`); the standard errors of both then use it.
    mag : (n, 3) magnetometer samples, or LogData (its magnetometer columns, as :func:`load_log` reads
        them). One per accelerometer row: the frame is tied to the accelerometer's through the dip
        angle (model "full"); otherwise not (a warning; model "ellipsoid").
    mag_options : keyword arguments of :func:`calibrate_magnetometer` (``field``, ``model``, ``loss``, ...).
    gyro_kwargs : keyword arguments of :func:`calibrate_gyroscope` (``bias``, ``preset``, ...).

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> cal = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g)
    >>> cal.gyro.params.bias.round(0)
    array([12., -7.,  3.])
    """
    acc_samples, acc_times, acc_rate = _samples_and_times(acc, t, rate_hz, "acc")
    if isinstance(gyro, LogData) or gyro_t is not None:
        gyro_samples, gyro_times, _ = _samples_and_times(gyro, gyro_t, None, "gyro")
    else:
        gyro_samples, gyro_times = np.asarray(gyro, dtype=np.float64), acc_times
    if noise is not None and (not isinstance(noise, NoiseParameters) or len(noise.white_noise) != 6):
        raise ValueError(f"noise: got {_brief(noise)}, expected None or a NoiseParameters of 6 columns (acc, gyro)")
    accel = calibrate_from_log(acc_samples, acc_rate, g=g, model=accel_model, detect=detect, seed=seed, noise=noise)
    intervals = accel.intervals  # set by calibrate_from_log
    assert intervals is not None  # calibrate_from_log always gives them
    gyro_cal = calibrate_gyroscope(
        gyro_samples,
        t=gyro_times,
        intervals=intervals,
        acc_t=acc_times,
        accel=accel,
        acc=acc_samples,
        model=gyro_model,
        noise=noise,
        **gyro_kwargs,
    )
    if isinstance(gyro, LogData):
        gyro_cal = _with_input_unit(gyro_cal, gyro.gyro_unit)
    mag_cal = None if mag is None else _calibrate_mag(mag, accel, acc_samples, dict(mag_options or {}))
    return ImuCalibration(accel, gyro_cal, mag_cal)


@dataclass(frozen=True, eq=False)
class SimulatedImuLog:
    """A simulated recording (:func:`simulate_imu_log`) and its truth.

    t : (n,) time stamps (s); acc, gyro : (n, 3) raw samples; rate_hz : nominal rate;
    accel_params, gyro_params : the truth; g : gravity; omega : (n, 3) true rates (rad/s);
    force : (n, 3) true specific force (m/s^2); static_s : (k, 2) true hold spans (s); directions :
    (k, 3) true gravity direction of each hold.

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> len(log.static_s) == len(log.directions)  # the holds and the true direction of gravity in each
    True
    """

    t: NDArray[np.float64]
    acc: NDArray[np.float64]
    gyro: NDArray[np.float64]
    rate_hz: float
    accel_params: AccelParams
    gyro_params: GyroParams
    g: float
    omega: NDArray[np.float64]
    force: NDArray[np.float64]
    static_s: NDArray[np.float64]
    directions: NDArray[np.float64]


def _rotate(axis: NDArray[np.float64], angles: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues: R(axis, angle) v for each angle, (L, 3)."""
    s, c = np.sin(angles)[:, None], np.cos(angles)[:, None]
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1 - c)


def _turn(
    rng: np.random.Generator, dts: NDArray[np.float64], g_body: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One hand turn about a random body axis with a minimum-jerk profile over the steps ``dts``:
    rates (L, 3) and gravity directions (L, 3). The angle is the trapezoid integral of the sampled
    rate, so that rates linear between samples (the integrator's assumption) are the exact truth."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.radians(rng.uniform(40, 120)) * rng.choice([-1.0, 1.0])
    tau = np.cumsum(dts) / dts.sum()
    speed = angle / dts.sum() * 30 * tau**2 * (1 - tau) ** 2
    theta = np.cumsum(0.5 * dts * (speed + np.concatenate([[0.0], speed[:-1]])))
    return speed[:, None] * axis, _rotate(axis, -theta, g_body)


def simulate_imu_log(
    accel_params: AccelParams,
    gyro_params: GyroParams,
    *,
    rate_hz: float = 100.0,
    holds: int = 40,
    motions: int = 2,
    noise: tuple[float, float] = (0.02, 0.003),
    bias_walk: float = 0.0,
    seed: int = 0,
    still_s: float = 8.0,
    hold_s: float = 4.0,
    turn_s: tuple[float, float] = (0.8, 1.6),
    jitter: float = 0.0,
    g: float = STANDARD_GRAVITY,
) -> SimulatedImuLog:
    """A recording as a person makes one: a still start, then ``holds`` times a hand motion (``motions``
    turns about random axes, each 40-120 degrees with a minimum-jerk profile of ``turn_s`` seconds)
    and a hold of about ``hold_s`` seconds (+-20 %).

    noise : (accelerometer m/s^2, gyroscope rad/s) white noise per sample and axis.
    bias_walk : gyro bias random walk (rad/s per sqrt(s)).
    jitter : relative jitter of the sample steps (irregular time stamps).

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> log = bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    >>> log.acc.shape == log.gyro.shape == (len(log.t), 3)
    True
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    g_body = np.array([0.0, 0.0, 1.0])
    omegas: list[NDArray[np.float64]] = []
    dirs: list[NDArray[np.float64]] = []
    steps: list[NDArray[np.float64]] = []
    directions: list[NDArray[np.float64]] = []
    spans: list[tuple[int, int]] = []

    def hold(seconds: float, g_body: NDArray[np.float64]) -> None:
        count = max(2, int(round(seconds * rate_hz)))  # noqa: RUF046 (numpy floats round to floats)
        start = sum(len(d) for d in dirs)
        omegas.append(np.zeros((count, 3)))
        dirs.append(np.repeat(g_body[None], count, 0))
        steps.append(dt * (1 + jitter * rng.uniform(-1, 1, count)))
        spans.append((start, start + count - 1))
        directions.append(g_body.copy())

    hold(still_s, g_body)
    for _ in range(holds):
        for _ in range(motions):
            count = round(rng.uniform(*turn_s) * rate_hz)
            dts = dt * (1 + jitter * rng.uniform(-1, 1, count))
            w, d = _turn(rng, dts, g_body)
            omegas.append(w)
            dirs.append(d)
            steps.append(dts)
            g_body = d[-1]
        hold(hold_s * rng.uniform(0.8, 1.2), g_body)
    # steps[i] is the step before sample i, as the turns integrate it.
    all_steps = np.concatenate(steps)
    t = np.cumsum(all_steps) - all_steps[0]
    omega, force = np.concatenate(omegas), g * np.concatenate(dirs)
    walk = np.cumsum(rng.normal(scale=bias_walk * np.sqrt(dt), size=omega.shape), axis=0)
    gyro = gyro_params.raw_of(
        omega + walk + rng.normal(scale=noise[1], size=omega.shape), force if gyro_params.model == 21 else None
    )
    acc = accel_params.forward(force + rng.normal(scale=noise[0], size=force.shape))
    idx = np.array(spans)
    return SimulatedImuLog(
        t=t,
        acc=acc,
        gyro=gyro,
        rate_hz=rate_hz,
        accel_params=accel_params,
        gyro_params=gyro_params,
        g=g,
        omega=omega,
        force=force,
        static_s=t[idx],
        directions=np.array(directions),
    )


def calibrate_imu_many(
    logs: Sequence[tuple[ArrayLike | LogData, ArrayLike | LogData]],
    *,
    rate_hz: float | None = None,
    g: float = STANDARD_GRAVITY,
    accel_model: int = 9,
    gyro_model: int = 12,
    detect: dict[str, Any] | None = None,
    seed: int | None = 0,
    workers: int | None = None,
    keep_going: bool = False,
    **gyro_kwargs: Any,
) -> list[ImuCalibration | Exception]:
    """:func:`calibrate_imu` on each ``(acc, gyro)`` log of a batch (an IMU's sessions, a fleet's
    sensors): the accelerometers one after the other, then every gyroscope fit in parallel in the
    core (``workers`` threads, default all cores; the GIL released, Ctrl-C stops them). The
    accelerometer halves stay serial because :func:`detect_static` (Python, with its own fits) is
    about 93 % of each: the core's parallel ``calibrate_many`` could take only the final fit. Each result
    is what ``calibrate_imu`` gives that log alone. With ``latitude_deg`` the second polish (after
    the Earth rate is taken out of the bias) runs one log at a time.

    Parameters
    ----------
    logs : (acc, gyro) pairs, LogData (their time columns used) or (n, 3) arrays at ``rate_hz``.
    keep_going : a log that cannot be calibrated gives its exception in the list instead of
        raising it (its message names the log).
    rate_hz, g, accel_model, gyro_model, detect, seed, gyro_kwargs : as for :func:`calibrate_imu`.

    Examples
    --------
    >>> import beetlecal as bc
    >>> acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    >>> gyro = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    >>> logs = [bc.simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=s) for s in (1, 2)]
    >>> cals = bc.calibrate_imu_many([(log.acc, log.gyro) for log in logs], rate_hz=100.0, g=logs[0].g)
    >>> [c.gyro.params.bias.round(0).tolist() for c in cals]
    [[12.0, -7.0, 3.0], [12.0, -7.0, 3.0]]
    """
    prepared: list[tuple[AccelCalibration, Any] | Exception] = []
    for i, (acc, gyro) in enumerate(logs):
        try:
            prepared.append(_prepare_log(acc, gyro, rate_hz, (g, accel_model, gyro_model, detect, seed), gyro_kwargs))
        except (ValueError, TypeError, BeetlecalError) as exc:
            if not keep_going:
                raise
            exc.args = (f"log {i}: {exc.args[0] if exc.args else exc}", *exc.args[1:])  # as the core names it
            prepared.append(exc)
    ready = [p for p in prepared if not isinstance(p, Exception)]
    outs = iter(_core.gyro_calibrate_many([(*job.arrays, job.args) for _, job in ready], workers, keep_going))
    results: list[ImuCalibration | Exception] = []
    for p in prepared:
        out = p if isinstance(p, Exception) else next(outs)
        if isinstance(out, Exception):
            results.append(out)
        else:
            accel, job = p  # type: ignore[misc]  # not an Exception here
            results.append(ImuCalibration(accel, _gyro._finish(job, out)))
    return results


def _prepare_log(
    acc: ArrayLike | LogData, gyro: ArrayLike | LogData, rate_hz: float | None, how: tuple, gyro_kwargs: dict[str, Any]
) -> tuple[AccelCalibration, Any]:
    """The accelerometer calibration of one log of a batch and its gyroscope job for the core."""
    g, accel_model, gyro_model, detect, seed = how
    acc_samples, acc_times, acc_rate = _samples_and_times(acc, None, rate_hz, "acc")
    if isinstance(gyro, LogData):
        gyro_samples, gyro_times, _ = _samples_and_times(gyro, None, None, "gyro")
    else:
        gyro_samples, gyro_times = np.asarray(gyro, dtype=np.float64), acc_times
    accel = calibrate_from_log(acc_samples, acc_rate, g=g, model=accel_model, detect=detect, seed=seed)
    kw = {**_GYRO_DEFAULTS, **gyro_kwargs, "model": gyro_model, "t": gyro_times, "acc_t": acc_times}
    kw.update(intervals=accel.intervals, accel=accel, acc=acc_samples)
    return accel, _gyro._prepare(gyro_samples, kw)


#: calibrate_gyroscope's keyword defaults, for the batch (read from its signature: one place).
_GYRO_DEFAULTS: dict[str, Any] = {
    name: p.default
    for name, p in inspect.signature(calibrate_gyroscope).parameters.items()
    if p.default is not inspect.Parameter.empty
}

__all__ += ["calibrate_imu_many"]
