"""A log's time column: its unit (from the name, else from the data, never assumed), a robust
sampling rate, and what is irregular about it (repeated or backward stamps, dropped samples,
gaps, jitter)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["EPOCH_S", "IMU_RATE_HZ", "SECONDS_PER", "TYPICAL_RATE_HZ", "TimeBase", "time_base"]

#: Seconds per time unit.
SECONDS_PER: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: Rates an IMU log can have: a time unit implying a rate outside this is impossible.
IMU_RATE_HZ: tuple[float, float] = (1.0, 10_000.0)
#: Rates of the common IMU logs (10 Hz-2 kHz, with a margin; narrower than a factor 1000, so at most
#: one unit lands in it): preferred when two units both give a possible rate.
TYPICAL_RATE_HZ: tuple[float, float] = (8.0, 4_000.0)
#: Unix times (s) taken as an epoch start (2001-09 to 2096): a unit that puts t0 there is likely.
EPOCH_S: tuple[float, float] = (1e9, 4e9)
#: A step longer than this many median steps is a gap (no static interval spans one).
GAP_STEPS: float = 1.5


@dataclass(frozen=True)
class TimeBase:
    """The time column read: ``seconds`` (n,), its ``unit`` and how the unit was settled
    (``unit_source``), the robust ``rate_hz`` (1 / median positive step), ``gaps`` (indices i
    with a step from i-1 to i longer than 1.5 median steps), counts of ``repeated`` and
    ``backward`` stamps, the estimated ``dropped`` samples, ``jitter`` (MAD of the steps over
    the median step) and a one-line ``report``."""

    seconds: np.ndarray
    unit: str
    unit_source: str
    rate_hz: float
    gaps: np.ndarray
    repeated: int
    backward: int
    dropped: int
    jitter: float

    @property
    def report(self) -> str:
        parts = [f"time in {self.unit} ({self.unit_source}), {self.rate_hz:.6g} Hz"]
        if self.repeated:
            parts.append(f"{self.repeated} repeated stamp(s)")
        if self.backward:
            parts.append(f"{self.backward} backward step(s)")
        if len(self.gaps):
            parts.append(f"{len(self.gaps)} gap(s), about {self.dropped} sample(s) missing")
        if self.jitter > 0.05:
            parts.append(f"irregular sampling (jitter {self.jitter:.0%} of a step)")
        return "; ".join(parts)


def _median_step(t: np.ndarray, d: np.ndarray | None = None) -> float:
    """Median positive step of ``t`` (``d``: its steps, when already at hand)."""
    d = np.diff(t) if d is None else d
    d = d[np.isfinite(d) & (d > 0)]  # a copy, so the median may partition it in place
    return float(np.median(d, overwrite_input=True)) if d.size else math.nan


def _unit_from_data(t: np.ndarray, name: str, step: float) -> tuple[str, str]:
    """(unit, how) from the median step ``step`` of ``t`` and its first stamp, or a ValueError
    listing the units still possible."""
    if not step > 0:
        raise ValueError(f"time_column: column {name!r} gives no positive time step; pass rate_hz or time_column=None")
    rates = {u: 1.0 / (step * f) for u, f in SECONDS_PER.items()}
    possible = [u for u, r in rates.items() if IMU_RATE_HZ[0] <= r <= IMU_RATE_HZ[1]]
    t0 = float(t[np.isfinite(t)][0])
    epoch = [u for u in possible if EPOCH_S[0] <= abs(t0) * SECONDS_PER[u] <= EPOCH_S[1]]
    typical = [u for u in possible if TYPICAL_RATE_HZ[0] <= rates[u] <= TYPICAL_RATE_HZ[1]]
    for found, why in (
        (possible, "the only unit giving an IMU rate"),
        (epoch, "an epoch start"),
        (typical, "the only unit giving a typical IMU rate"),
    ):
        if len(found) == 1:
            return found[0], f"from the data: median step {step:.6g} -> {rates[found[0]]:.6g} Hz, {why}"
    choices = ", ".join(f"{u!r} ({rates[u]:.6g} Hz)" for u in (possible or list(rates)))
    raise ValueError(
        f"time_unit: column {name!r} steps by a median {step:.6g}, which does not settle its unit; "
        f"expected time_unit= one of {choices}"
    )


def time_base(raw: np.ndarray, name: str, unit: str | None = None, unit_source: str = "given") -> TimeBase:
    """Read a time column ``raw`` (in its own unit) named ``name``. ``unit`` from the name or the
    user; None settles it from the data (an implied rate must lie in 1 Hz-10 kHz; an epoch start
    or a typical 8 Hz-4 kHz rate decides between two), or refuses with the choices."""
    t = np.asarray(raw, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"time_column: column {name!r} has an empty or non-finite stamp at data row {bad}")
    raw_steps = raw_step = None
    if unit is None:
        raw_steps = np.diff(t)
        raw_step = _median_step(t, raw_steps)
        unit, unit_source = _unit_from_data(t, name, raw_step)
    if unit not in SECONDS_PER:
        raise ValueError(f"time_unit: got {unit!r}, expected one of {', '.join(map(repr, SECONDS_PER))}")
    sec = t * SECONDS_PER[unit]
    if raw_steps is not None and raw_step is not None and SECONDS_PER[unit] == 1.0:
        d, step = raw_steps, raw_step  # seconds already: the same steps, not computed twice
    else:
        d = np.diff(sec)
        step = _median_step(sec, d)
    if not step > 0:
        raise ValueError(f"time_column: column {name!r} gives no positive time step; pass rate_hz or time_column=None")
    gaps = np.flatnonzero(d > GAP_STEPS * step) + 1
    dropped = int(np.sum(np.round(d[gaps - 1] / step) - 1)) if gaps.size else 0
    pos = d[(d > 0) & (d <= GAP_STEPS * step)]
    jitter = float(np.median(np.abs(pos - step), overwrite_input=True) / step) if pos.size else 0.0
    return TimeBase(
        seconds=sec,
        unit=unit,
        unit_source=unit_source,
        rate_hz=1.0 / step,
        gaps=gaps,
        repeated=int(np.sum(d == 0)),
        backward=int(np.sum(d < 0)),
        dropped=dropped,
        jitter=jitter,
    )
