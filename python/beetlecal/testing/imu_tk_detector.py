"""imu_tk's static-interval detector, re-written in numpy as an oracle for the tests and benchmarks
(Tedaldi, Pretto, Menegatti, ICRA 2014; ``filters.cpp: staticIntervalsDetector`` and the threshold
sweep of ``calibration.cpp``). It shares no code with :func:`beetlecal.detect_static`, so it can
serve as the *independent* detector the accuracy comparisons judge residuals on, and its sweep as
the floor of what ours must find.

* :func:`imu_tk_intervals`: the runs where the norm of the per-axis variance of the window
  ``[i - h, i + h]`` (``win_size = 2 h + 1`` samples, at least 11, odd) is below a threshold;
  rows ``[start, stop)``.
* :func:`imu_tk_sweep`: the reference ``|var|`` of the still start and the intervals found at
  2..10 times it (imu_tk keeps the one whose calibration has the lowest cost).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["IMU_TK_MULTIPLIERS", "imu_tk_intervals", "imu_tk_static_means", "imu_tk_sweep", "interval_means"]

#: imu_tk's threshold multipliers of the still start's variance norm (calibration.cpp).
IMU_TK_MULTIPLIERS = tuple(range(2, 11))


def _window_norms(x: NDArray[np.float64], h: int, ddof: int = 0) -> NDArray[np.float64]:
    """|var| (per axis, over w - ddof) of x[i-h : i+h+1] for i = h .. n-h-1."""
    w = 2 * h + 1
    d = x - x.mean(axis=0)
    c1 = np.vstack([np.zeros((1, 3)), np.cumsum(d, axis=0)])
    c2 = np.vstack([np.zeros((1, 3)), np.cumsum(d * d, axis=0)])
    m = (c1[w:] - c1[:-w]) / w
    v = np.maximum((c2[w:] - c2[:-w]) / w - m * m, 0.0) * (w / (w - ddof))
    return np.sqrt((v * v).sum(axis=1))


def imu_tk_intervals(
    samples: NDArray[np.float64], threshold: float, win_size: int = 101, min_samples: int = 1, ddof: int = 0
) -> NDArray[np.int64]:
    """(k, 2) rows [start, stop) of the static runs imu_tk finds at ``threshold`` (on |var|),
    keeping runs of at least ``min_samples`` samples (imu_tk uses those of >= 100). ``ddof=1``
    is imu_tk's own variance (over w - 1, ``dataVariance``); the judges of the tests use 0."""
    x = np.asarray(samples, dtype=np.float64)
    win = max(int(win_size), 11)
    win += 1 - win % 2
    h = win // 2
    if win >= x.shape[0]:
        return np.zeros((0, 2), np.int64)
    still = np.concatenate([[False], _window_norms(x, h, ddof) < threshold, [False]])
    edges = np.flatnonzero(np.diff(still.view(np.int8)))
    rows = edges.reshape(-1, 2) + h  # centre indices i where the run starts / stops
    keep = rows[:, 1] - rows[:, 0] >= min_samples
    return rows[keep].astype(np.int64)


def imu_tk_sweep(
    samples: NDArray[np.float64], still_samples: int, win_size: int = 101, min_samples: int = 1
) -> tuple[float, dict[int, NDArray[np.int64]]]:
    """(reference |var| of the first ``still_samples`` samples, {multiplier: intervals}) for
    imu_tk's multipliers 2..10."""
    x = np.asarray(samples, dtype=np.float64)
    ref = float(np.linalg.norm(x[:still_samples].var(axis=0)))
    return ref, {k: imu_tk_intervals(x, k * ref, win_size, min_samples) for k in IMU_TK_MULTIPLIERS}


def interval_means(
    samples: NDArray[np.float64], rows: NDArray[np.int64], core: int | None = None
) -> NDArray[np.float64]:
    """(k, 3) mean of each interval; with ``core``, of its central ``core`` samples only (imu_tk's
    ``interval_n_samples``), intervals shorter than that dropped."""
    x = np.asarray(samples, dtype=np.float64)
    out = []
    for lo, hi in np.asarray(rows, dtype=np.int64):
        if core is not None:
            if hi - lo < core:
                continue
            lo = lo + (hi - lo - core) // 2
            hi = lo + core
        out.append(x[lo:hi].mean(axis=0))
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def imu_tk_static_means(
    samples: NDArray[np.float64], rate_hz: float, still_s: float, multiplier: float, win_size: int
) -> NDArray[np.float64]:
    """(k, 3) means of the static intervals of at least 1 s that imu_tk's detector finds at
    ``multiplier`` x the |var| of the first ``still_s`` seconds: the independent intervals the
    accuracy comparisons judge every calibration on."""
    x = np.asarray(samples, dtype=np.float64)
    ref = float(np.linalg.norm(x[: int(round(still_s * rate_hz))].var(axis=0)))
    rows = imu_tk_intervals(x, multiplier * ref, win_size, min_samples=int(round(rate_hz)))
    return interval_means(x, rows)
