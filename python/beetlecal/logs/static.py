"""Finding the static intervals in a log.

* :func:`detect_static` finds the intervals in which the sensor is held still, from the
  moving variance of the samples, and returns a :class:`StaticIntervals` (means, sample
  counts and spreads of the intervals, plus how many distinct orientations they cover).
  With ``threshold=None`` the variance threshold is chosen automatically: several
  multiples of an estimated noise variance are tried and the one with the best quality
  score wins (a quick gravity-sphere fit by default, or any callable you inject).
* :func:`moving_variance` is the detector's statistic on its own (for plots).

Units are whatever the log is in (m/s^2, g or raw counts); nothing here assumes a value
of g.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .. import _core
from .._checks import _BLOCK_ROWS, MAX_COUNT, _check_positive, _count_of, _frozen_array, _is_whole, _positive_numbers
from .io import LogData, _as_samples

__all__ = [
    "StaticIntervals",
    "detect_static",
    "moving_variance",
    "DEFAULT_MULTIPLES",
    "ORIENTATION_TOLERANCE_DEG",
]

#: Multiples of the estimated noise variance tried when ``threshold=None``.
DEFAULT_MULTIPLES: tuple[float, ...] = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
#: imu_tk's threshold multipliers of the still start's variance norm (calibration.cpp: 2..10).
IMU_TK_MULTIPLES: tuple[int, ...] = tuple(range(2, 11))
#: Two intervals belong to the same orientation if their mean directions are closer than this.
ORIENTATION_TOLERANCE_DEG: float = 5.0
#: Quantile of the moving variance taken as the noise variance when no still period is given.
NOISE_QUANTILE: float = 0.05
#: Scores within this relative distance of the best one count as a tie (see ``detect_static``;
#: the built-in score widens it to its own statistical uncertainty).
TIE_RTOL: float = 0.05
#: The built-in score penalises candidates covering fewer distinct orientations than this.
MIN_GOOD_ORIENTATIONS: int = 9
#: The built-in score fits the misalignment when the F statistic of its 3 parameters exceeds this. F's
#: 99 % point is 3.8 for white noise and equal holds; the slow ends of turns and unequal holds raise
#: it on clean logs of a sensor without misalignment (up to 7 over 30 simulated logs), while a few
#: mrad of misalignment give 70-800 at 0.01-0.02 m/s^2 of noise (6-40 at 0.1 m/s^2, where the noise
#: hides what it would mask): a clear margin, not a test at 1 %.
MISALIGNMENT_F: float = 10.0
#: Beetle-search iterations of the score's fit before its Levenberg-Marquardt polish. The means of
#: static holds lie on a near-sphere whose crude axis-aligned start is already in the optimum's basin;
#: the polish lands on the same optimum (the same residuals to ~1e-10 g) as the default 100.
SCORE_SEARCH: int = 1
#: The variance of one count's rounding (1/12): the least noise per axis of integer data.
QUANTUM_VARIANCE: float = 1.0 / 12.0
#: An end of an interval is trimmed where a segment of it departs from the interval's core (its
#: middle half) by more than this chi-square (3 axes). The 1 s moving variance misses the slow start
#: of a hand's turn: the gravity direction creeps for a few tenths of a second before the variance
#: rises, and an interval's mean then lies 6.7-8.1 standard errors off its hold's (3 of 12 simulated
#: logs of 1.5-3.5 s holds at 100 Hz, 0.04 m/s^2 of noise). A segment mean's variance is measured:
#: the scatter of the core's own segment means, never below white noise's (at least
#: QUANTUM_VARIANCE per sample for integer data). Taken as white noise's alone, a hand's wobble
#: (simulate_log(wobble=0.02)) had 55 % of the samples cut at a threshold of 50, and the
#: calibration's error grew by 16 %.
#: 25 is chi2_3's 1.6e-5 point.
DRIFT_CHI2: float = 25.0
#: Length of the segments an interval's ends are tested in, seconds (at least DRIFT_MIN_SEGMENT
#: samples).
DRIFT_SEGMENT_S: float = 0.1
DRIFT_MIN_SEGMENT: int = 5
#: Passes of the trim: each recomputes the core of what is left, so a drift that reached into the
#: first core is cut too.
DRIFT_PASSES: int = 6
#: From this many orientations the built-in score fits the misalignment too (imu_tk's 9-parameter
#: model; imu_tk asks for 12 intervals): 3 residual degrees of freedom per 9 parameters at least.
MIN_MISALIGNMENT_ORIENTATIONS: int = 12


@dataclass(frozen=True, eq=False, repr=False)
class StaticIntervals:
    """The static intervals found in a log by :func:`detect_static`.

    All arrays are read-only and have one entry (row) per interval, in time order.

    Attributes
    ----------
    start : (k,) int64
        Index of the first sample of each interval.
    stop : (k,) int64
        Index one past the last sample (exclusive), so ``samples[start[i]:stop[i]]`` is
        interval ``i``.
    means : (k, 3) float64
        Mean of the samples in each interval (the input to a calibration).
    counts : (k,) int64
        Number of samples in each interval (``stop - start``).
    std : (k, 3) float64
        Per-axis sample standard deviation (``ddof=1``) of the samples in each interval.
    threshold : float
        Moving-variance threshold used (sum over the axes of the per-axis variance, in
        squared sample units).
    threshold_source : str
        How the threshold was chosen (given, or which multiple of which noise estimate
        won the automatic choice, and why).
    dropped : int
        Number of candidate runs below the threshold that were dropped as shorter than
        ``min_duration_s``.
    orientations : int
        Number of distinct orientations: the directions of the means about their centre
        (the centre of the sphere through them, so an offset does not matter) are
        clustered, two intervals being the same orientation if their directions are within
        :data:`ORIENTATION_TOLERANCE_DEG` (5) degrees of the cluster's first interval.
    orientation_labels : (k,) int64
        Cluster label (0 .. orientations-1, in order of first appearance) of each interval.
    rate_hz : float
        Sampling rate of the log (to turn ``start``/``stop`` into seconds).

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> rng = np.random.default_rng(0)
    >>> force = np.repeat(9.80665 * bc.positions(45), 300, axis=0)
    >>> iv = bc.detect_static(force + rng.normal(scale=0.02, size=force.shape), 100.0)
    >>> bool(np.all(iv.counts == iv.stop - iv.start)), iv.durations_s.shape == (len(iv),)
    (True, True)
    """

    start: np.ndarray
    stop: np.ndarray
    means: np.ndarray
    counts: np.ndarray
    std: np.ndarray
    threshold: float
    threshold_source: str
    dropped: int = 0
    orientations: int = 0
    orientation_labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    rate_hz: float = math.nan

    def __post_init__(self) -> None:
        start = _frozen_array(self.start, np.int64).reshape(-1)
        k = start.shape[0]
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "stop", _frozen_array(self.stop, np.int64).reshape(k))
        object.__setattr__(self, "means", _frozen_array(self.means, np.float64).reshape(k, 3))
        object.__setattr__(self, "counts", _frozen_array(self.counts, np.int64).reshape(k))
        object.__setattr__(self, "std", _frozen_array(self.std, np.float64).reshape(k, 3))
        object.__setattr__(self, "orientation_labels", _frozen_array(self.orientation_labels, np.int64).reshape(k))
        object.__setattr__(self, "threshold", float(self.threshold))
        object.__setattr__(self, "dropped", int(self.dropped))
        object.__setattr__(self, "orientations", int(self.orientations))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))

    def __len__(self) -> int:
        return int(self.start.shape[0])

    @property
    def durations_s(self) -> np.ndarray:
        """Duration of each interval in seconds (``counts / rate_hz``)."""
        return self.counts / self.rate_hz

    def __repr__(self) -> str:
        k = len(self)
        if k:
            d = self.counts / self.rate_hz if math.isfinite(self.rate_hz) and self.rate_hz > 0 else None
            span = (
                f", durations {d.min():.3g}-{d.max():.3g} s"
                if d is not None
                else f", {int(self.counts.min())}-{int(self.counts.max())} samples"
            )
        else:
            span = ""
        src = self.threshold_source
        if len(src) > 90:
            src = src[:87] + "..."
        return (
            f"StaticIntervals({k} intervals, {self.orientations} orientations{span}, "
            f"dropped={self.dropped}, threshold={self.threshold:.4g} [{src}])"
        )


# --------------------------------------------------------------------------------------
# moving variance and runs
# --------------------------------------------------------------------------------------


def _moving(x: np.ndarray, w: int, statistic: str) -> np.ndarray:
    """The core's ``statistic`` (one of ``_core.WINDOW_STATISTICS``) of the centred window
    ``x[i - w//2 : i - w//2 + w]`` (clipped at the ends) of every sample ``i``: one native pass,
    the GIL released, Ctrl-C honoured."""
    return _core.moving_statistic(np.ascontiguousarray(x, dtype=np.float64), w, statistic)


#: Window and duration lengths are capped here (in samples) before they become integers: 1e307 s
#: would overflow, and no log is longer.
_MAX_SAMPLES = 2**62


def _window_samples(window_s: float, rate_hz: float) -> int:
    return max(2, _count_of(window_s, rate_hz, "window_s", MAX_COUNT))


def _moving_variance(x: np.ndarray, w: int) -> np.ndarray:
    return _moving(x, w, "variance_sum")


def moving_variance(samples: Any, rate_hz: float, window_s: float = 1.0) -> np.ndarray:
    """Moving variance of a log, the statistic :func:`detect_static` thresholds.

    For each sample ``i`` the window is ``samples[i - w//2 : i - w//2 + w]`` with
    ``w = round(window_s * rate_hz)`` (at least 2), clipped at the ends of the log; the
    value is the sum over the three axes of the per-axis population variance in that
    window. Computed natively in one O(n) pass (sliding sums about the log's mean).
    """
    x = _as_samples(samples)
    rate = _check_positive("rate_hz", rate_hz)
    win = _check_positive("window_s", window_s)
    w = _window_samples(win, rate)
    if x.shape[0] < w:
        raise ValueError(
            f"samples: expected at least one window of {w} samples (window_s={win} at {rate} Hz), got {x.shape[0]}"
        )
    return _moving_variance(x, w)


def _break_at_gaps(mvar: np.ndarray, gaps: np.ndarray) -> None:
    """No static run spans a gap of the time column: the samples on both sides of each gap
    (index i, the step from i-1 to i) are marked moving, in place."""
    g = np.asarray(gaps, dtype=np.int64)
    g = g[(g > 0) & (g < mvar.shape[0])]
    mvar[g] = np.inf
    mvar[g - 1] = np.inf


def _with_gyro(mvar: np.ndarray, rates: np.ndarray, w: int, noise: float) -> np.ndarray:
    """The accelerometer's moving variance raised where the gyroscope moves: the gyroscope's
    moving mean square of (omega - bias), in units of its own 5 % quantile, times ``noise``
    (so one multiple of the noise thresholds both)."""
    if rates.ndim != 2 or rates.shape != (mvar.shape[0], 3) or not np.all(np.isfinite(rates)):
        raise ValueError(f"gyro: expected finite values of shape ({mvar.shape[0]}, 3), got shape {rates.shape}")
    still = mvar <= _quantile(mvar, NOISE_QUANTILE)
    bias = np.median(rates[still], axis=0) if still.any() else np.median(rates, axis=0)
    square = _moving(rates - bias, w, "mean_square_sum")
    floor = _quantile(square, NOISE_QUANTILE)
    if not floor > 0:
        return mvar
    return np.maximum(mvar, square / floor * noise)


def _scored(
    iv: StaticIntervals,
    score: Callable[[StaticIntervals], float] | None,
    memo: dict[tuple[bytes, bytes], tuple[float, float]] | None = None,
    largest: int = 6,
) -> tuple[float, float]:
    """(score, tie band) of a candidate: inf without intervals or for NaN. The built-in score of
    intervals already scored (the same bounds, in ``memo``) is not fitted again; an injected one
    is called for every candidate (it may look at more than the intervals' bounds)."""
    key = (iv.start.tobytes(), iv.stop.tobytes())
    if score is None and memo is not None and key in memo:
        return memo[key]
    band = TIE_RTOL
    if len(iv) == 0:
        s = math.inf
    elif score is None:
        s, unc = _builtin_score_stats(iv, largest)
        band = max(TIE_RTOL, unc)
    else:
        s = _score_value(score(iv))
    out = (math.inf if math.isnan(s) else s), band
    if score is None and memo is not None:
        memo[key] = out
    return out


_QUANTILE_BUCKETS = 4096  # buckets of the counting pass of _quantile


def _quantile(values: np.ndarray, q: float) -> float:
    """``np.quantile(values, q)`` (1-D, no NaN; its linear method, the same value), from passes in
    blocks between which Ctrl-C is seen: np.quantile copies and partitions a log of 2e7 samples in
    one call of about half a second. A pass counts the values per bucket of [min, max] (infinities,
    the moving variance at a gap, in the last), and np.quantile's own interpolation is taken
    between the k-th and (k+1)-th smallest values gathered from the buckets that hold them."""
    n = values.shape[0]
    if n <= _BLOCK_ROWS:
        return float(np.quantile(values, q))
    blocks = [values[start : start + _BLOCK_ROWS] for start in range(0, n, _BLOCK_ROWS)]
    finite = [np.isfinite(b) for b in blocks]
    lo = min(float(np.min(b, initial=np.inf, where=f)) for b, f in zip(blocks, finite, strict=True))
    hi = max(float(np.max(b, initial=-np.inf, where=f)) for b, f in zip(blocks, finite, strict=True))
    scale = _QUANTILE_BUCKETS / (hi - lo) if math.isfinite(hi - lo) and hi > lo else 0.0

    def bucket(block: np.ndarray) -> np.ndarray:  # monotone in the value: buckets are ordered ranges
        f = np.nan_to_num((block - lo) * scale, nan=_QUANTILE_BUCKETS - 1, posinf=_QUANTILE_BUCKETS - 1)
        return np.clip(f, 0, _QUANTILE_BUCKETS - 1).astype(np.int64)

    counts = sum(np.bincount(bucket(b), minlength=_QUANTILE_BUCKETS) for b in blocks)
    cum = np.cumsum(counts)
    position = (n - 1) * q
    k = int(math.floor(position))
    first, last = np.searchsorted(cum, [k + 1, min(k + 2, n)])
    below = int(cum[first - 1]) if first > 0 else 0
    picked = np.sort(np.concatenate([b[(i >= first) & (i <= last)] for b in blocks for i in (bucket(b),)]))
    pair = picked[k - below : k + 2 - below] if k + 1 < n else picked[[k - below] * 2]
    # np.quantile of the pair at the same fraction: numpy's own interpolation of the two values
    return float(np.quantile(pair, position - k))


def _at_most_quantile(values: np.ndarray, q: float, level: float) -> bool:
    """Whether ``level <= np.quantile(values, q)`` (1-D, no NaN), from counts of the values below
    ``level`` taken in blocks, between which Ctrl-C is seen (np.quantile copies and partitions a
    log of 2e7 samples in one call); np.quantile decides when the counts are within two of its
    order statistic, where they cannot."""
    n = values.shape[0]
    k = int((n - 1) * q)  # the quantile lies between the k-th and (k+1)-th smallest values (0-based)
    below = at_or_below = 0
    for start in range(0, n, _BLOCK_ROWS):
        block = values[start : start + _BLOCK_ROWS]
        below += int(np.count_nonzero(block < level))
        at_or_below += int(np.count_nonzero(block <= level))
    if at_or_below <= k - 1:
        return True  # the k-th smallest and those after it are above level
    if below >= k + 3:
        return False  # the (k+2)-th smallest and those before it are below level
    return level <= _quantile(values, q)


def _still_start(mvar: np.ndarray, w: int) -> int:
    """Samples of a still start: the log's first run whose moving variance stays below 4 x that
    of its first window, when that first window is as quiet as the log's quietest (within 2 x
    the 5 % quantile); else 0."""
    first = float(mvar[min(w // 2, mvar.shape[0] - 1)])
    if not _at_most_quantile(mvar, NOISE_QUANTILE, first / 2.0):
        return 0
    return _first_at_least(mvar, 4.0 * max(first, 1e-300))


def _first_at_least(values: np.ndarray, level: float) -> int:
    """Index of the first value ``>= level`` (the length if none), block by block: Ctrl-C is seen
    between blocks, and the search ends at the first hit."""
    for start in range(0, values.shape[0], _BLOCK_ROWS):
        hit = np.flatnonzero(values[start : start + _BLOCK_ROWS] >= level)
        if hit.size:
            return start + int(hit[0])
    return int(values.shape[0])


def _given_noise(noise: Any, rate: float) -> tuple[float, str]:
    """(reference variance, how) of a measured noise model: a NoiseParameters' white noise N per
    axis at this log's rate (sigma^2 = N^2 rate_hz, summed over the first three columns), or a
    white-noise figure sigma per axis and sample (3 sigma^2)."""
    from ..noise import NoiseParameters

    if isinstance(noise, NoiseParameters):
        if len(noise.white_noise) < 3:
            raise ValueError(f"noise: got a noise model of {len(noise.white_noise)} columns, expected 3 (x, y, z)")
        var = float(np.sum(noise.white_noise[:3] ** 2) * rate)
        return var, f"white noise of the given noise model, sum N^2 x {rate:g} Hz"
    sigma = _check_positive("noise", noise)
    return 3.0 * sigma * sigma, f"given white noise {sigma:.4g} per axis and sample, 3 sigma^2"


def _reference_variance(
    x: np.ndarray, mvar: np.ndarray, w: int, rate: float, init_s: float | None, noise: Any
) -> tuple[float, str, int]:
    """(reference noise variance, how it was found, samples of the still start, 0 if none): a
    measured noise model when given; else the median moving variance of the still start
    (``init_s``, or the log's first quiet run when it holds a whole window); else the 5 %
    quantile of the moving variance over the whole log."""
    n = x.shape[0]
    if noise is not None and init_s is not None:
        raise ValueError(f"noise: got a noise model and init_s={init_s!r}, expected one of them (or neither)")
    if init_s is not None:
        ini = _check_positive("init_s", init_s)
        still = _count_of(ini, rate, "init_s", MAX_COUNT)
        if still < 2 or still > n:
            raise ValueError(
                f"init_s: expected a still period of 2..{n} samples ({2 / rate:.3g}..{n / rate:.6g} s "
                f"at {rate} Hz), got {ini} s = {still} samples"
            )
        if still < w:
            return float(x[:still].var(axis=0).sum()), f"variance of the first init_s={ini:g} s", still
        what = f"the first init_s={ini:g} s"
    else:
        still = _still_start(mvar, w)
        if noise is not None:
            return (*_given_noise(noise, rate), still)
        if still < w:
            how = f"{NOISE_QUANTILE:.0%} quantile of the moving variance over the whole log"
            return _quantile(mvar, NOISE_QUANTILE), how, still
        what = f"the {still / rate:.3g} s still start"
    centres = np.arange(w // 2, still - w + w // 2 + 1)  # windows entirely inside the still period
    return float(np.median(mvar[centres])), f"median moving variance over {what}", still


def _moving_variance_norm(x: np.ndarray, w: int) -> np.ndarray:
    """imu_tk's statistic: the Euclidean norm of the per-axis moving variance."""
    return _moving(x, w, "variance_norm")


def _centre(means: np.ndarray) -> np.ndarray:
    """Where the interval means are centred: the centre of the sphere through them (linear
    least squares, |m|^2 = 2 b.m + c) when they spread enough to fix one, else the origin.
    Directions are then judged about it, so an offset (offset-binary counts around 32768)
    does not squeeze every orientation into a few degrees."""
    k = means.shape[0]
    if k < 4:
        return np.zeros(3)
    scale = float(np.max(np.abs(means))) or 1.0
    m = means / scale
    a = np.hstack([2.0 * m, np.ones((k, 1))])
    sol, _, rank, sv = np.linalg.lstsq(a, (m * m).sum(axis=1), rcond=None)
    b = sol[:3]
    r2 = float(sol[3] + b @ b)
    if rank < 4 or not np.all(np.isfinite(sol)) or r2 <= 0 or sv[-1] < 1e-6 * sv[0]:
        return np.zeros(3)
    return b * scale


def _cluster_directions(means: np.ndarray, tol_deg: float = ORIENTATION_TOLERANCE_DEG) -> np.ndarray:
    """Leader clustering of mean directions about their centre (the core's): each interval joins
    the nearest existing cluster whose first interval is within ``tol_deg``, or starts a new
    cluster."""
    if means.shape[0] == 0:
        return np.zeros(0, np.int64)
    means = means - _centre(means)
    norms = np.linalg.norm(means, axis=1)
    u = np.ascontiguousarray(means / np.where(norms > 0, norms, 1.0)[:, None])
    return _core.cluster_directions(u, math.cos(math.radians(tol_deg)))


def _innermost_departing(
    x: np.ndarray,
    starts: np.ndarray,
    owner: np.ndarray,
    core_mean: np.ndarray,
    core_var: np.ndarray,
    segment: int,
    k: int,
) -> np.ndarray:
    """Per interval (of ``k``), the index into ``starts`` of the last of its segments (``owner``
    says whose; each interval's listed from its end inwards) whose mean departs from the core's,
    or -1."""
    if not starts.size:
        return np.full(k, -1, np.int64)
    means, _ = _core.interval_statistics(x, starts, starts + segment)
    d = means - core_mean[owner]
    chi2 = np.sum(d * d / core_var[owner], axis=1)
    last = np.full(k, -1, np.int64)
    bad = np.flatnonzero(chi2 > DRIFT_CHI2)
    np.maximum.at(last, owner[bad], bad)
    return last


def _segments(lo: np.ndarray, hi: np.ndarray, segment: int, inward: int) -> tuple[np.ndarray, np.ndarray]:
    """The starts of the ``segment``-long pieces of each interval's outer quarter [lo, hi), listed
    from the end inwards (``inward`` +1: from lo up; -1: from hi - segment down), and their owner."""
    count = np.maximum((hi - lo) // segment, 0)
    owner = np.repeat(np.arange(lo.size), count)
    step = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    starts = np.where(inward > 0, lo[owner] + step * segment, hi[owner] - (step + 1) * segment)
    return starts, owner


def _segment_mean_variance(
    x: np.ndarray, lo: np.ndarray, hi: np.ndarray, mean: np.ndarray, var: np.ndarray, segment: int
) -> np.ndarray:
    """Per core [lo, hi) (mean, per-axis sample variance ``var``), the variance of a segment's mean
    about the core's: the scatter of the core's own segment means, which slow noise (a hand's
    wobble, bias drift) raises above white noise's var / segment (never below that), times
    1 + 1/k for the core mean's own error (k segments)."""
    starts, owner = _segments(lo, hi, segment, 1)
    k = np.bincount(owner, minlength=lo.size).astype(np.float64)[:, None]
    white = var / segment
    if not starts.size:
        return white * 2.0
    means, _ = _core.interval_statistics(x, starts, starts + segment)
    d2 = np.zeros_like(mean)
    np.add.at(d2, owner, (means - mean[owner]) ** 2)
    scatter = np.where(k >= 2, d2 / np.maximum(k - 1.0, 1.0), white)
    return np.maximum(scatter, white) * (1.0 + 1.0 / np.maximum(k, 1.0))


def _trim_pass(
    x: np.ndarray, start: np.ndarray, stop: np.ndarray, segment: int, min_len: int, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """One pass of the trim over the intervals [start, stop): each end cut at the innermost
    segment of its outer quarter whose mean departs from the middle half's (chi-square over 3
    axes above DRIFT_CHI2), never below ``min_len`` samples."""
    n = stop - start
    quarter = n // 4
    core_lo, core_hi = start + quarter, stop - quarter
    mean, var = _core.interval_statistics(x, core_lo, core_hi)
    # Noise-free data (a constant core) still needs a scale: the rounding of its mean.
    least = np.maximum(floor, np.maximum((4.0 * np.finfo(np.float64).eps * mean) ** 2, np.finfo(np.float64).tiny))
    var = _segment_mean_variance(x, core_lo, core_hi, mean, np.maximum(var, least), segment)
    k = start.size
    tail = _innermost_cut(x, stop - quarter, stop, -1, mean, var, segment, k)
    new_stop = np.where((tail >= 0) & (tail - start >= min_len), tail, stop)
    head = _innermost_cut(x, start, start + quarter, 1, mean, var, segment, k)
    new_start = np.where((head >= 0) & (new_stop - head >= min_len), head, start)
    return new_start, new_stop


def _innermost_cut(
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    inward: int,
    core_mean: np.ndarray,
    core_var: np.ndarray,
    segment: int,
    k: int,
) -> np.ndarray:
    """Per interval, where its end's outer quarter [lo, hi) is cut: the inner edge of the innermost
    segment whose mean departs from the core's (``inward`` as in :func:`_segments`), or -1."""
    starts, owner = _segments(lo, hi, segment, inward)
    last = _innermost_departing(x, starts, owner, core_mean, core_var, segment, k)
    edge = starts[np.maximum(last, 0)] + (segment if inward > 0 else 0) if starts.size else np.zeros(k, np.int64)
    return np.where(last >= 0, edge, -1)


def _trim_drifting_ends(x: np.ndarray, iv: StaticIntervals, min_len: int, floor: float) -> StaticIntervals:
    """``iv`` with the ends of its intervals trimmed where the mean drifts off the interval's core
    (:data:`DRIFT_CHI2`), the statistics and orientations recomputed; the source says how much.
    ``floor``: the least per-axis variance of a sample (the quantisation of integer data)."""
    if not len(iv):
        return iv
    segment = max(DRIFT_MIN_SEGMENT, int(round(DRIFT_SEGMENT_S * iv.rate_hz)))
    start, stop = iv.start.copy(), iv.stop.copy()
    # An interval is tested when each outer quarter holds a segment (and the core two).
    active = np.flatnonzero(stop - start >= 4 * segment)
    for _ in range(DRIFT_PASSES):
        if not active.size:
            break
        s, e = _trim_pass(x, start[active], stop[active], segment, min_len, floor)
        moved = (s != start[active]) | (e != stop[active])
        start[active], stop[active] = s, e
        active = active[moved & (e - s >= 4 * segment)]
    cut = int(np.sum(iv.stop - iv.start) - np.sum(stop - start))
    if cut == 0:
        return iv
    trimmed = int(np.count_nonzero((start != iv.start) | (stop != iv.stop)))
    source = (
        f"{iv.threshold_source}; ends trimmed where their mean drifts (chi2_3 > {DRIFT_CHI2:g} in "
        f"{segment}-sample segments): {trimmed} intervals, {cut} samples"
    )
    return _measured(x, start, stop, iv.threshold, source, iv.dropped, iv.rate_hz)


def _measured(
    x: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    threshold: float,
    source: str,
    dropped: int,
    rate_hz: float,
) -> StaticIntervals:
    """The intervals [start, stop) of ``x`` with their statistics and orientations."""
    if start.size:
        means, var = _core.interval_statistics(x, start, stop)
        cnt = (stop - start).astype(np.float64)
        std = np.sqrt(var * (cnt / np.maximum(cnt - 1.0, 1.0))[:, None])
    else:
        cnt, means, std = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    labels = _cluster_directions(means)
    return StaticIntervals(
        start=start,
        stop=stop,
        means=means,
        counts=cnt.astype(np.int64),
        std=std,
        threshold=threshold,
        threshold_source=source,
        dropped=dropped,
        orientations=int(labels.max()) + 1 if labels.size else 0,
        orientation_labels=labels,
        rate_hz=rate_hz,
    )


def _intervals(
    x: np.ndarray,
    mvar: np.ndarray,
    threshold: float,
    min_len: int,
    rate_hz: float,
    source: str,
    seen: dict[bytes, StaticIntervals] | None = None,
) -> StaticIntervals:
    """The runs of ``mvar`` below ``threshold`` as a StaticIntervals. With ``seen`` (runs already
    measured in this detection, by their bounds), a candidate finding the same runs as another
    reuses its statistics and orientation labels: the multiples of a sweep often agree."""
    start, stop, dropped = _core.runs_below(np.ascontiguousarray(mvar, dtype=np.float64), threshold, min_len)
    key = start.tobytes() + b"|" + stop.tobytes()
    if seen is not None and key in seen:
        return replace(seen[key], threshold=threshold, threshold_source=source, dropped=dropped)
    iv = _measured(x, start, stop, threshold, source, dropped, rate_hz)
    if seen is not None:
        seen[key] = iv
    return iv


# --------------------------------------------------------------------------------------
# built-in quality score: quick gravity-sphere fit
# --------------------------------------------------------------------------------------


def _fit_residuals(m: np.ndarray, orientations: int, largest: int = 6) -> tuple[np.ndarray, int, str] | None:
    """Relative residuals |A| / g - 1 of a gravity fit to the means ``m`` (of that many distinct
    orientations, which decide the model, up to the ``largest`` of 6 and 9 parameters).

    Scale, bias and the observable misalignment (9 parameters, imu_tk's model) from
    :data:`MIN_MISALIGNMENT_ORIENTATIONS` orientations on; scale and bias per axis (6) from 7;
    both by the package's calibration (one Levenberg-Marquardt). A sphere (bias and one scale,
    4 parameters, its linear least-squares fit |m|^2 = 2 b.m + c) from 5; None below that.
    """
    from ..calibrate import MODELS, calibrate_accelerometer
    from ..optimize import Bsas

    n = m.shape[0]
    scale = float(np.median(np.linalg.norm(m, axis=1)))
    if not scale > 0:
        return None
    m = m / scale
    for model, least, what in (
        (9, MIN_MISALIGNMENT_ORIENTATIONS, "scale, bias and misalignment"),
        (6, 7, "scale and bias per axis"),
    ):
        if orientations < least or model > largest:
            continue
        try:
            fit = calibrate_accelerometer(
                m, g=1.0, fix=list(MODELS[model]["fix"]), seed=0, noise=1e-3, optimizer=Bsas(max_iter=SCORE_SEARCH)
            )
            return np.asarray(fit.residuals), model, what
        except (ValueError, _core.BeetlecalError):  # not determined, or not converged: a smaller model
            pass
    if orientations >= 5:
        design = np.hstack([2.0 * m, np.ones((n, 1))])
        sol, *_ = np.linalg.lstsq(design, (m * m).sum(axis=1), rcond=None)
        r2 = float(sol[3] + sol[:3] @ sol[:3])
        if not (r2 > 0 and np.all(np.isfinite(sol))):
            return None
        return np.linalg.norm(m - sol[:3], axis=1) / math.sqrt(r2) - 1.0, 4, "sphere"
    return None


def _builtin_score_stats(iv: StaticIntervals, largest: int = 6) -> tuple[float, float]:
    """(score, relative statistical uncertainty of the score). The score is the residual spread
    of a quick gravity fit to the interval means, turned into a parameter standard error: scale
    and bias from 7 orientations (and the misalignment from 12 with ``largest=9``; a sphere from 5)
    are fitted to the means; the score is the dof-corrected RMS of ``|K^-1 (m - b)| / g - 1`` times
    ``sqrt(p / orientations)`` (about the standard error of the p parameters), times
    ``(9 / orientations)^2`` when fewer than 9 orientations. Fewer than 5 orientations score inf.

    The means are fitted one by one, not averaged per orientation: two holds within the clustering
    tolerance (5 degrees) are still different directions, and their average is shorter than g by up
    to 1 - cos(2.5 deg) ~ 1e-3, which would hide a contamination as large."""
    if len(iv) == 0 or iv.orientations < 5:
        return math.inf, 0.0
    fit = _fit_residuals(iv.means, iv.orientations, largest)
    if fit is None:
        return math.inf, 0.0
    r, p, _ = fit
    dof = r.shape[0] - p
    if dof <= 0:
        return math.inf, 0.0
    rms = math.sqrt(float(r @ r) / dof)
    # residual spread -> typical standard error of the p fitted parameters (relative to g):
    # more orientations pin the fit down better, contaminated means raise the spread
    rms *= math.sqrt(p / iv.orientations)
    if iv.orientations < MIN_GOOD_ORIENTATIONS:
        rms *= (MIN_GOOD_ORIENTATIONS / iv.orientations) ** 2
    # an RMS estimated with `dof` degrees of freedom is uncertain by about 1/sqrt(2 dof)
    return rms, 1.0 / math.sqrt(2.0 * dof)


def _score_model(candidates: Sequence[StaticIntervals]) -> tuple[int, str]:
    """(largest model of the built-in score, why), decided once for all candidates so that their
    scores compare: 9 parameters when the misalignment shows, else 6. A sensor's misalignment (a
    few mrad, ~1e-3 g of residual) left out of the fit hides a contamination of the means below it,
    so a loose threshold running into turns scores as well as a clean one; fitted where the sensor
    has none, its 3 parameters only cost the score degrees of freedom (and with 20 orientations
    its residual from 11 is noisy enough to prefer fewer holds). It shows when, on the tightest
    candidate with :data:`MIN_MISALIGNMENT_ORIENTATIONS` orientations, the 9-parameter fit lowers
    the residual sum of squares clearly: F = (RSS6 - RSS9) / 3 / (RSS9 / (n - 9)) above
    ``MISALIGNMENT_F``."""
    ref = next((iv for iv in candidates if iv.orientations >= MIN_MISALIGNMENT_ORIENTATIONS), None)
    if ref is None:
        return 6, f"scale and bias (fewer than {MIN_MISALIGNMENT_ORIENTATIONS} orientations)"
    nine, six = (_fit_residuals(ref.means, ref.orientations, largest) for largest in (9, 6))
    if nine is None or six is None or nine[1] != 9 or six[1] != 6:
        return 6, "scale and bias (the 9-parameter fit failed)"
    rss9, rss6, dof = float(nine[0] @ nine[0]), float(six[0] @ six[0]), ref.means.shape[0] - 9
    f = (rss6 - rss9) / 3.0 / (rss9 / dof) if rss9 > 0 else math.inf
    level = MISALIGNMENT_F
    if f > level:
        return 9, f"scale, bias and misalignment (it shows: F = {f:.3g} > {level:.3g})"
    return 6, f"scale and bias (the misalignment does not show: F = {f:.3g} <= {level:.3g})"


# --------------------------------------------------------------------------------------
# detect_static
# --------------------------------------------------------------------------------------


def _score_value(value: Any) -> float:
    """What an injected score returned, as a float; a ValueError naming ``score`` when it is not
    a real number (a string, None, an array of more than one value...)."""
    ok = not isinstance(value, (str, bytes, np.ndarray)) or (isinstance(value, np.ndarray) and value.ndim == 0)
    if ok:
        try:
            return float(value)
        except (TypeError, ValueError):
            pass
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    raise ValueError(f"score: returned {text}, expected a real number")


def detect_static(
    samples: Any,
    rate_hz: float | None = None,
    *,
    window_s: float = 1.0,
    threshold: float | None = None,
    min_duration_s: float = 1.0,
    init_s: float | None = None,
    score: Callable[[StaticIntervals], float] | None = None,
    multiples: Sequence[float] = DEFAULT_MULTIPLES,
    gyro: Any = "auto",
    imu_tk_sweep: bool = True,
    noise: Any = None,
    trim_drift: bool = True,
) -> StaticIntervals:
    """Find the intervals in which the sensor is held still.

    Parameters
    ----------
    samples : (n, 3) array-like, pandas.DataFrame or LogData
        Accelerometer samples in any unit. A DataFrame contributes its acc_x/acc_y/acc_z
        (or ax/ay/az, x/y/z; case-insensitive) columns, else its first three numeric
        columns (skipping time- and counter-named ones). A :class:`LogData` brings its
        rate along, so ``rate_hz`` may then be omitted.
    rate_hz : float
        Sampling rate in Hz (> 0).
    window_s : float
        Length of the centred moving window, seconds (> 0; at least 2 samples).
    threshold : float or None
        Moving-variance threshold (sum of the per-axis variances, squared sample units).
        A sample is static where the moving variance is strictly below it. None chooses
        it automatically, see below.
    min_duration_s : float
        Static runs shorter than this are dropped (and counted in ``dropped``).
    init_s : float or None
        Length of a still period at the start of the log used to estimate the noise
        variance (the median moving variance inside it). None: the log's still start when it
        has one (its first run whose moving variance stays below 4 x that of its first window,
        when that window is as quiet as the log's quietest and the run holds a whole window),
        else the 5 % quantile of the moving variance over the whole log.
    score : callable or None
        ``score(intervals) -> float``, lower is better, used to rank the candidate
        thresholds (e.g. the residual of a calibration). Not called for candidates
        without intervals (they score inf); NaN counts as inf. None: the built-in score,
        the residual spread of a quick gravity fit to the interval means (scale and bias per
        axis by the package's calibration from 7 orientations, plus the misalignment from 12
        when it shows on the tightest such candidate, an F statistic above
        ``MISALIGNMENT_F``; a linear sphere fit from 5), dof-corrected,
        scaled by sqrt(parameters / orientations) to a parameter standard error, and
        multiplied by (9 / orientations)^2 below 9 orientations. Fewer than 5
        orientations score inf.
    multiples : sequence of float
        Multiples of the noise variance tried when ``threshold`` is None.
    gyro : (n, 3) array, "auto" or None
        Gyroscope samples ("auto": a LogData's ``gyro``, if any). With the automatic threshold
        a sample is static only if the gyroscope is quiet too: its moving mean square of
        (omega - bias) (bias: the median rate over the stillest 5 % of the accelerometer's
        windows) must also lie below the same multiple of its own 5 % quantile. It sees slow
        turns that barely move the accelerometer's variance.
    imu_tk_sweep : bool
        When the log has a still start (``init_s``, or the one found as above), also score
        imu_tk's candidates: its statistic (the norm of the per-axis moving variance)
        thresholded at 2..10 x that of the still start; the choice is then never worse than
        imu_tk's best beyond the tie band. Default True.
    noise : NoiseParameters, float or None
        A measured noise model the reference variance is taken from, instead of the still start
        or the quantile: a :class:`~beetlecal.NoiseParameters` of the same sensor (its white
        noise N per axis at this log's rate, ``sum N^2 rate_hz`` over the first three columns)
        or a white-noise figure sigma per axis and sample in the samples' unit (``3 sigma^2``).
        Not with ``init_s``.
    trim_drift : bool
        Trim each interval's ends where their mean drifts off the interval's core: the slow
        start of a hand's turn creeps the gravity direction before the moving variance rises.
        An end is cut at the innermost segment (``DRIFT_SEGMENT_S``) of its outer quarter whose
        mean departs from the middle half's by chi-square > ``DRIFT_CHI2`` (3 axes), repeated on
        what is left; never below ``min_duration_s``. ``threshold_source`` says how much was cut.
        Default True.

    Automatic threshold
    -------------------
    Every ``multiple * noise_variance`` is tried; the lowest score wins, except that
    candidates close to the lowest score count as tied and the tie goes to the most
    distinct orientations, then to the smaller multiple. "Close" is within 5 % for an
    injected score; for the built-in score it is the larger of 5 % and the statistical
    uncertainty of the best candidate's residual RMS, 1/sqrt(2 dof) (dof = orientations
    minus fitted parameters), since a residual from a few orientations is itself noisy. If no candidate gets a
    finite score the one with the most orientations (then the smaller multiple) is kept.
    ``threshold_source`` records the noise estimate, every candidate's score and why the
    winner won.

    Returns
    -------
    StaticIntervals

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> rng = np.random.default_rng(0)
    >>> force = np.repeat(9.80665 * bc.positions(45), 300, axis=0)     # 24 holds of 3 s at 100 Hz
    >>> samples = force + rng.normal(scale=0.02, size=force.shape)
    >>> intervals = bc.detect_static(samples, 100.0)
    >>> intervals.means.shape[1], intervals.orientations <= len(intervals)
    (3, True)
    """
    if score is not None and not callable(score):
        raise TypeError(f"score: got {type(score).__name__}, expected a callable or None")
    if isinstance(samples, LogData) and rate_hz is None:
        rate_hz = samples.rate_hz
    if rate_hz is None:
        raise ValueError("rate_hz: expected the sampling rate in Hz (> 0), got None")
    rate = _check_positive("rate_hz", rate_hz)
    win = _check_positive("window_s", window_s)
    mind = _check_positive("min_duration_s", min_duration_s, allow_zero=True)
    x = _as_samples(samples)
    n = x.shape[0]
    w = _window_samples(win, rate)
    if n < w:
        raise ValueError(f"samples: expected at least one window of {w} samples (window_s={win} at {rate} Hz), got {n}")
    min_len = max(1, _count_of(mind, rate, "min_duration_s", MAX_COUNT))
    x = np.ascontiguousarray(x, dtype=np.float64)
    mvar = _moving_variance(x, w)
    if isinstance(samples, LogData) and len(samples.gaps):
        _break_at_gaps(mvar, samples.gaps)

    whole = bool(_is_whole(x))

    def finish(found: StaticIntervals) -> StaticIntervals:
        return _trim_drifting_ends(x, found, min_len, QUANTUM_VARIANCE if whole else 0.0) if trim_drift else found

    if threshold is not None:
        thr = _check_positive("threshold", threshold)
        return finish(_intervals(x, mvar, thr, min_len, rate, f"given: threshold={thr:.6g}"))

    # ---- automatic choice -------------------------------------------------------------
    mults = sorted(set(_positive_numbers(multiples, "multiples")))
    noise_var, how, still = _reference_variance(x, mvar, w, rate, init_s, noise)
    noise = noise_var
    quantum_var = 3.0 * QUANTUM_VARIANCE  # the floor of integer data's noise, summed over the axes
    if noise < quantum_var and np.any(mvar > 0) and whole:
        noise = quantum_var
        how += " (raised to the quantisation floor of integer samples, 3 x 1/12)"
    if not noise > 0:
        pos = mvar[mvar > 0]
        if pos.size:
            noise = _quantile(pos, NOISE_QUANTILE)
            how += " (zero; taken over the non-zero values)"
        else:
            scale = float(np.abs(x).max()) or 1.0
            noise = (scale * 1e-12) ** 2
            how += " (the log is constant; a tiny floor)"

    rates = (
        samples.gyro
        if (isinstance(gyro, str) and gyro == "auto" and isinstance(samples, LogData))
        else (None if isinstance(gyro, str) or gyro is None else gyro)
    )
    if rates is not None:
        mvar = _with_gyro(mvar, np.asarray(rates, dtype=np.float64), w, noise)
        how += "; the gyroscope's moving mean square must be quiet too"
    score_name = "built-in gravity-fit score" if score is None else f"score={getattr(score, '__name__', repr(score))}"
    seen: dict[bytes, StaticIntervals] = {}  # candidates finding the same runs are measured and scored once
    memo: dict[tuple[bytes, bytes], tuple[float, float]] = {}
    built: list[tuple[float, StaticIntervals, str]] = []  # multiple, intervals, label
    for mlt in mults:
        built.append((mlt, _intervals(x, mvar, mlt * noise, min_len, rate, "candidate", seen), f"x{mlt:g}"))
    if imu_tk_sweep and still >= w:
        # imu_tk's own sweep (its statistic, the norm of the per-axis moving variance, at 2..10 x
        # that of the still start): the floor of what the choice must match
        ref = float(np.linalg.norm(x[:still].var(axis=0)))
        l2 = _moving_variance_norm(x, w)
        if isinstance(samples, LogData) and len(samples.gaps):
            _break_at_gaps(l2, samples.gaps)
        if rates is not None:  # the gyroscope vetoes imu_tk's candidates as it does ours
            l2 = _with_gyro(l2, np.asarray(rates, dtype=np.float64), w, ref)
        for k in IMU_TK_MULTIPLES:
            iv = _intervals(x, l2, k * ref, min_len, rate, "candidate", seen)
            built.append((k * ref / noise if noise > 0 else float(k), iv, f"imu_tk x{k}"))
        how += f"; plus imu_tk's sweep 2..10 x |var| of the {still / rate:.3g} s still start"
    largest, fitted = _score_model([iv for _, iv, _ in built]) if score is None else (6, "")
    if score is None:
        score_name += f" (fit: {fitted})"
    cands = [(mlt, iv, *_scored(iv, score, memo, largest), label) for mlt, iv, label in built]

    finite = [c for c in cands if math.isfinite(c[2])]
    if finite:
        best_c = min(finite, key=lambda c: (c[2], c[0]))
        best, band = best_c[2], best_c[3]
        tied = [c for c in finite if c[2] <= best + band * abs(best)]
        win_c = min(tied, key=lambda c: (-c[1].orientations, c[0]))
        same_or = [c for c in tied if c[1].orientations == win_c[1].orientations]
        then = ", then the smallest multiple" if len(same_or) > 1 else ""
        if len(tied) == 1:
            why = "lowest score"
        elif win_c is best_c:
            why = (
                f"lowest score; of the {len(tied)} candidates within {band:.0%} of it, the most "
                f"orientations ({win_c[1].orientations}){then}"
            )
        else:
            why = (
                f"of the {len(tied)} candidates within {band:.0%} of the lowest score "
                f"({best:.4g} at x{best_c[0]:g}), the most orientations ({win_c[1].orientations}){then}"
            )
    else:
        win_c = min(cands, key=lambda c: (-c[1].orientations, c[0]))
        why = (
            "no candidate had a finite score; kept the one with the most orientations "
            f"({win_c[1].orientations}), then the smallest multiple"
        )
    table = ", ".join(f"{c[4]}: {c[2]:.3g} ({len(c[1])} int, {c[1].orientations} or)" for c in cands)
    chosen = (
        f"{win_c[0]:g} x noise variance {noise:.4g}"
        if not win_c[4].startswith("imu_tk")
        else f"{win_c[4]}: threshold {win_c[1].threshold:.4g} on imu_tk's statistic, beside noise variance {noise:.4g}"
    )
    source = f"auto: {chosen} ({how}); {why}; {score_name} per candidate [{table}]"
    return finish(replace(win_c[1], threshold_source=source))
