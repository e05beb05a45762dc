"""A simulator of hand-held calibration recordings with a known truth: :func:`simulate_log`.

A session is an optional still start, then holds of random length joined by smooth hand-like
turns (minimum-jerk slerps with a little translation). The sensor sees the specific force
through a known :class:`~beetlecal.AccelParams`, plus white noise, a bias random walk and hand
wobble (a slow tremor, so interval means scatter more than their white noise says), then
quantisation, offset-binary counts and the chosen unit; the time column gets the chosen unit,
jitter and dropped samples. Everything is seeded and vectorised (a 1-hour 1 kHz log in a few
seconds, most of it in ``AccelParams.forward``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core
from .._checks import _check_positive, _frozen_array, _seed
from .._imports import held_import
from ..model import STANDARD_GRAVITY
from ..params import AccelParams

__all__ = ["TIME_UNIT_SECONDS", "UNIT_PER_MS2", "SimulatedLog", "simulate_log"]

#: Output units of a simulated sensor per m/s^2 of specific force ("counts" uses ``counts_per_g``):
#: |a| at rest in each of the core's data units (``_core.DATA_UNITS``) over standard gravity.
UNIT_PER_MS2: dict[str, float] = {
    unit: at_rest / STANDARD_GRAVITY for unit, at_rest in _core.DATA_UNITS if at_rest is not None
}
#: Seconds per time unit.
TIME_UNIT_SECONDS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: Offset of unsigned 16-bit offset-binary counts (zero specific force reads this).
OFFSET_BINARY: float = 32768.0


@dataclass(frozen=True, eq=False)
class SimulatedLog:
    """A recording made by :func:`simulate_log` and the truth behind it.

    Attributes
    ----------
    time : (n,) float64, in ``time_unit`` (epoch added when asked).
    samples : (n, 3) float64, accelerometer output in ``unit``.
    gyro : (n, 3) float64 rad/s or None.
    truth : AccelParams mapping specific force (m/s^2) to ``unit`` (offset included in the bias).
    force : (n, 3) true specific force, m/s^2.
    holds : (k, 2) int64 rows [start, stop) of the true still holds (the still start first if any).
    unit, time_unit : str; rate_hz : nominal rate; g : gravity used (m/s^2);
    noise : white noise per axis and sample, m/s^2.
    drift_mean : (3,) mean of the bias random walk over the hold samples, m/s^2.

    Examples
    --------
    >>> import beetlecal as bc
    >>> log = bc.simulate_log(seed=0, holds=12)
    >>> len(log.time) == len(log.samples)
    True
    """

    time: NDArray[np.float64]
    samples: NDArray[np.float64]
    gyro: NDArray[np.float64] | None
    truth: AccelParams
    force: NDArray[np.float64]
    holds: NDArray[np.int64]
    unit: str
    time_unit: str
    rate_hz: float
    g: float
    noise: float
    drift_mean: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    @property
    def truth_over_holds(self) -> AccelParams:
        """The truth with the bias the holds saw on average (the bias random walk's mean over the
        hold samples added): what a constant-bias calibration can estimate."""
        t = self.truth
        return AccelParams(t.scale, t.bias + self.drift_mean, t.misalignment, t.nonlinear)

    def table(self, order: Sequence[str] | None = None) -> tuple[list[str], NDArray[np.float64]]:
        """(column names, (n, m) table) with ``t ax ay az [gx gy gz]`` in ``order`` (names)."""
        cols = {"t": self.time, "ax": self.samples[:, 0], "ay": self.samples[:, 1], "az": self.samples[:, 2]}
        if self.gyro is not None:
            cols.update(gx=self.gyro[:, 0], gy=self.gyro[:, 1], gz=self.gyro[:, 2])
        names = list(order) if order is not None else list(cols)
        return names, np.column_stack([cols[n] for n in names])

    def to_text(
        self,
        path: Any,
        *,
        delimiter: str = ",",
        header: str = "plain",
        decimal: str = ".",
        order: Sequence[str] | None = None,
        time_name: str | None = None,
    ) -> None:
        """Write the log as text: ``header`` "plain", "comment" (``# t ax ...``) or "none";
        ``decimal=","`` writes decimal commas (use with ``delimiter=";"``); ``time_name`` renames t.
        Values are written with 17 significant digits, so a reader gets the same float64."""
        names, data = self.table(order)
        shown = [time_name if (n == "t" and time_name) else n for n in names]
        lines = []
        if header == "plain":
            lines.append(delimiter.join(shown))
        elif header == "comment":
            lines.append("# " + delimiter.join(shown))
        for row in data:
            text = delimiter.join(repr(float(v)) for v in row)
            lines.append(text.replace(".", decimal) if decimal != "." else text)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")

    def to_dataframe(self, order: Sequence[str] | None = None) -> Any:
        """The table as a pandas DataFrame (pandas needed)."""
        pd = held_import("pandas", "SimulatedLog.to_dataframe needs pandas (pip install pandas)")
        names, data = self.table(order)
        return pd.DataFrame(data, columns=names)


# ----------------------------------------------------------------------------------------------
# quaternions (w, x, y, z), body -> world, vectorised
# ----------------------------------------------------------------------------------------------


def _qmul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def _qexp(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternion of rotation vectors v (..., 3)."""
    ang = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * ang
    sinc = np.where(ang > 1e-12, np.sin(half) / np.where(ang > 1e-12, ang, 1.0), 0.5)
    return np.concatenate([np.cos(half), sinc * v], -1)


def _qlog(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector of unit quaternions (shortest way)."""
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 2.0) * q[..., 1:]


def _to_body(q: NDArray[np.float64], v_world: NDArray[np.float64]) -> NDArray[np.float64]:
    """R(q)^T v: a world vector in the body frame."""
    w, u = q[..., :1], -q[..., 1:]
    t = 2.0 * np.cross(u, v_world)
    return v_world + w * t + np.cross(u, t)


def _up_to_quaternion(up: NDArray[np.float64], yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body->world quaternions whose body-frame "up" (world z) is ``up``, turned by ``yaw`` about z."""
    u = up / np.linalg.norm(up, axis=1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s = np.linalg.norm(axis, axis=1, keepdims=True)
    ang = np.arctan2(s[:, 0], u @ z)
    flip = s[:, 0] < 1e-12
    axis = np.where(flip[:, None], np.array([1.0, 0.0, 0.0]), axis / np.where(s > 0, s, 1.0))
    q_tilt = _qexp(axis * ang[:, None])  # rotates u onto z
    return _qmul(_qexp(np.outer(yaw, z)), q_tilt)


# ----------------------------------------------------------------------------------------------
# the session: still start, holds and turns
# ----------------------------------------------------------------------------------------------


def _lowpass_noise(rng: np.random.Generator, n: int, rate: float, tau_s: float, rms: float) -> NDArray[np.float64]:
    """(n, 3) slow noise of RMS ``rms``: white noise averaged over ``tau_s`` (a moving box, by
    cumulative sums), so its correlation time is about ``tau_s``."""
    if rms == 0.0 or n == 0:
        return np.zeros((n, 3))
    m = max(1, round(tau_s * rate))
    c = np.concatenate([np.zeros((1, 3)), np.cumsum(rng.normal(0.0, 1.0, (n + m, 3)), axis=0)])
    return (c[m : m + n] - c[:n]) * (rms / math.sqrt(m))


def _segments(
    rng: np.random.Generator,
    n_holds: int,
    hold_s: tuple[float, float],
    turn_s: tuple[float, float],
    still_s: float,
    rate: float,
) -> tuple[list[tuple[str, int]], NDArray[np.int64]]:
    """[(kind, length in samples)] of the session and the [start, stop) rows of its holds."""
    segs: list[tuple[str, int]] = []
    if still_s > 0:
        segs.append(("hold", max(2, round(still_s * rate))))
    for _ in range(n_holds):
        if segs:
            segs.append(("turn", max(2, round(rng.uniform(*turn_s) * rate))))
        segs.append(("hold", max(2, round(rng.uniform(*hold_s) * rate))))
    segs.append(("turn", max(2, round(rng.uniform(*turn_s) * rate))))  # the hand puts it down
    bounds, pos = [], 0
    for kind, n in segs:
        if kind == "hold":
            bounds.append((pos, pos + n))
        pos += n
    return segs, np.array(bounds, dtype=np.int64).reshape(-1, 2)


def _motion(
    rng: np.random.Generator, segs: list[tuple[str, int]], quats: NDArray[np.float64], rate: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per sample: orientation (n, 4), body angular rate (n, 3) rad/s, linear acceleration in
    the world frame (n, 3) m/s^2, from holds at ``quats`` joined by minimum-jerk slerps."""
    n = sum(length for _, length in segs)
    q = np.empty((n, 4))
    w = np.zeros((n, 3))
    lin = np.zeros((n, 3))
    pos, h = 0, 0
    for kind, length in segs:
        sl = slice(pos, pos + length)
        if kind == "hold":
            q[sl] = quats[h]
            h += 1
        else:
            qa = quats[max(h - 1, 0)]
            qb = quats[min(h, len(quats) - 1)]
            rel = _qlog(_qmul(qa * np.array([1, -1, -1, -1]), qb))  # body-frame rotation vector a -> b
            tau = (np.arange(length) + 0.5) / length
            s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
            ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) * rate / length
            q[sl] = _qmul(np.broadcast_to(qa, (length, 4)), _qexp(s[:, None] * rel))
            w[sl] = ds[:, None] * rel
            # the hand lifts and sets the sensor down: a smooth displacement bump, second derivative
            amp = rng.normal(0.0, 0.05, 3)  # metres
            dur = length / rate
            lin[sl] = amp * (2 * np.pi / dur) ** 2 * np.cos(2 * np.pi * tau)[:, None] * 0.5
        pos += length
    return q, w, lin


def _default_truth(unit: str, counts_per_g: float, offset: float, rng: np.random.Generator) -> AccelParams:
    """A plausible sensor: scale within 2 %, misalignment up to 3 mrad, bias up to 0.2 m/s^2
    (plus the offset-binary offset in counts), no K2."""
    per = counts_per_g / STANDARD_GRAVITY if unit == "counts" else UNIT_PER_MS2[unit]
    k = per * rng.uniform(0.98, 1.02, 3)
    b = rng.uniform(-0.2, 0.2, 3) + (offset / k if unit == "counts" else 0.0)
    return AccelParams(k, b, rng.uniform(-3e-3, 3e-3, 6))


def _check_range(name: str, value: Any, low: float, high: float) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: got {value!r}, expected a (low, high) pair of seconds") from None
    if not (low <= lo <= hi <= high):
        raise ValueError(f"{name}: got {value!r}, expected {low:g} <= low <= high <= {high:g}")
    return lo, hi


def _choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(f"{name}: got {value!r}, expected one of {', '.join(map(repr, choices))}")
    return str(value)


def simulate_log(
    *,
    seed: int | None = 0,
    rate_hz: float = 100.0,
    holds: int = 30,
    hold_s: tuple[float, float] = (2.0, 5.0),
    turn_s: tuple[float, float] = (1.0, 2.5),
    still_s: float = 5.0,
    directions: Any = None,
    unit: str = "m/s^2",
    counts_per_g: float = 4096.0,
    offset_binary: bool = False,
    resolution: float | None = None,
    noise: float = 0.02,
    bias_walk: float = 0.0,
    wobble: float = 0.0,
    truth: AccelParams | None = None,
    g: float = STANDARD_GRAVITY,
    time_unit: str = "s",
    epoch_s: float = 0.0,
    jitter: float = 0.0,
    drop: float = 0.0,
    gyro: bool = False,
    gyro_noise: float = 0.005,
) -> SimulatedLog:
    """Simulate a hand-held calibration recording with a known truth.

    Parameters
    ----------
    seed : random seed (repeatable).
    rate_hz : nominal sampling rate, 10 Hz - 2 kHz (wider is accepted).
    holds : number of holds after the still start (>= 0).
    hold_s, turn_s : (low, high) duration ranges in seconds, drawn uniformly per hold / turn.
    still_s : length of the still start, s (0: none).
    directions : (holds, 3) "up" directions in the sensor frame, or None for uniform random ones
        (the still start, if any, uses the first hold's direction turned a little).
    unit : "m/s^2", "g", "mg" or "counts" (``counts_per_g`` counts per g, rounded to integers).
    offset_binary : counts as unsigned 16-bit around 32768 (``unit="counts"`` only).
    resolution : quantisation step in ``unit`` (counts always round to 1).
    noise : white noise per axis and sample, m/s^2 (specific-force domain).
    bias_walk : bias random walk, m/s^2 per sqrt(s), per axis.
    wobble : hand tremor during holds, RMS linear acceleration in m/s^2 with a 0.7 s correlation
        time (plus a rotation of ``wobble / g`` rad RMS): scatter of the interval means.
    truth : the sensor (specific force m/s^2 -> ``unit``); None draws a plausible one.
    g : gravity, m/s^2.
    time_unit : "s", "ms", "us" or "ns"; ``epoch_s`` is added (seconds) before the conversion.
    jitter : time-stamp jitter, standard deviation as a fraction of the sampling interval.
    drop : fraction of samples dropped at random (0 <= drop < 0.5).
    gyro : also simulate gyroscope columns (rad/s, white noise ``gyro_noise``).

    Examples
    --------
    >>> import beetlecal as bc
    >>> log = bc.simulate_log(seed=0)
    >>> log.samples.shape[1], log.unit
    (3, 'm/s^2')
    """
    rng = np.random.default_rng(_seed(seed))
    rate = _check_positive("rate_hz", rate_hz)
    unit = _choice("unit", unit, tuple(name for name, _ in _core.DATA_UNITS))
    time_unit = _choice("time_unit", time_unit, tuple(TIME_UNIT_SECONDS))
    if offset_binary and unit != "counts":
        raise ValueError(f"offset_binary: got True with unit={unit!r}, expected unit='counts'")
    if not 0.0 <= float(drop) < 0.5:
        raise ValueError(f"drop: got {drop!r}, expected a fraction in [0, 0.5)")
    hold_range = _check_range("hold_s", hold_s, 0.0, 1e5)
    turn_range = _check_range("turn_s", turn_s, 1e-3, 1e5)
    ups = rng.normal(size=(holds, 3)) if directions is None else np.array(directions, dtype=np.float64).reshape(-1, 3)
    if ups.shape[0] != holds:
        raise ValueError(f"directions: got {ups.shape[0]} rows, expected holds={holds}")
    if still_s > 0:
        ups = np.vstack([ups[:1] if holds else [[0.0, 0.0, 1.0]], ups])
    quats = _up_to_quaternion(ups, np.asarray(rng.uniform(0, 2 * np.pi, ups.shape[0])))
    segs, hold_rows = _segments(rng, holds, hold_range, turn_range, float(still_s), rate)
    q, omega, lin = _motion(rng, segs, quats, rate)
    n = q.shape[0]
    in_hold = np.zeros(n, bool)
    for lo, hi in hold_rows:
        in_hold[lo:hi] = True
    trem = _lowpass_noise(rng, n, rate, 0.7, wobble) * in_hold[:, None]
    q = _qmul(q, _qexp(trem / g))  # the tremor's small rotation
    force = _to_body(q, np.array([0.0, 0.0, g]) + lin + trem)
    params = (
        truth if truth is not None else _default_truth(unit, counts_per_g, OFFSET_BINARY if offset_binary else 0.0, rng)
    )
    drift = np.cumsum(rng.normal(0.0, bias_walk / math.sqrt(rate), (n, 3)), axis=0) if bias_walk > 0 else 0.0
    samples = params.forward(force + rng.normal(0.0, noise, (n, 3)) + drift)
    drift_mean = np.mean(np.broadcast_to(drift, (n, 3))[in_hold], axis=0) if in_hold.any() else np.zeros(3)
    step = 1.0 if unit == "counts" else resolution
    if step:
        samples = np.round(samples / step) * step
    if offset_binary:
        samples = np.clip(samples, 0.0, 65535.0)
    t = (np.arange(n) + jitter * rng.normal(0.0, 1.0, n)) / rate
    w = omega + rng.normal(0.0, gyro_noise, (n, 3)) if gyro else None
    keep = np.asarray(rng.random(n) >= drop)
    keep[0] = True
    new_index = np.cumsum(keep) - 1
    rows = np.column_stack([new_index[hold_rows[:, 0]], new_index[np.maximum(hold_rows[:, 1] - 1, 0)] + 1])
    time = (t[keep] + epoch_s) / TIME_UNIT_SECONDS[time_unit]
    return SimulatedLog(
        time=_frozen_array(time, np.float64),
        samples=_frozen_array(samples[keep], np.float64),
        gyro=None if w is None else _frozen_array(w[keep], np.float64),
        truth=params,
        force=_frozen_array(force[keep], np.float64),
        holds=_frozen_array(rows, np.int64),
        unit=unit,
        time_unit=time_unit,
        rate_hz=rate,
        g=float(g),
        noise=float(noise),
        drift_mean=drift_mean,
    )
