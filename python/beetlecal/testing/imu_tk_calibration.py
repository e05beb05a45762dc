"""imu_tk's accelerometer calibration re-written in numpy/scipy, as a peer the tests can run without
its C++ build (Tedaldi, Pretto, Menegatti, ICRA 2014; ``calibration.cpp:
MultiPosCalibration::calibrateAcc`` at commit 7780270 of ``Kyle-ak/imu_tk``). It shares no code
with beetlecal's detector or fit; what it does, step by step, is imu_tk's:

1. the reference ``|var|``: the norm of the per-axis sample variance (over n - 1) of the still
   start, rows ``0 .. i`` with ``t[i]`` the nearest stamp to ``t[0] + init_still_s``
   (``DataInterval::initialInterval``);
2. for each multiplier 2..10, the static runs of the moving ``|var|`` (window ``win_size``
   samples, odd, >= 11, over w - 1) below multiplier x reference (``staticIntervalsDetector``);
3. of each run of at least ``interval_samples`` (100) samples, its *first* 100 samples, every
   sample a residual ``g - |T K (x - b)|`` (``extractIntervalsSamples`` with
   ``acc_use_means = false``, the setting of imu_tk's own app);
4. with at least 12 such runs, a least-squares fit of imu_tk's 9 parameters (T upper triangular,
   unit diagonal; K diagonal; b) from T = I, K = I, b = ``bias0`` (ceres' DENSE_QR
   Levenberg-Marquardt there, scipy's MINPACK ``lm`` here, with ceres' default tolerances);
5. the multiplier with the lowest final cost, 1/2 sum r^2. That cost is a sum, not a mean, so it
   favours the multiplier that keeps the fewest runs (>= 12); imu_tk does exactly that.

``tests/test_imu_tk_classes.py`` checks it against imu_tk's own results on real sessions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from ..imu_tk import _params_from_imu_tk
from ..params import AccelParams
from .imu_tk_detector import IMU_TK_MULTIPLIERS, imu_tk_intervals

__all__ = ["IMU_TK_INTERVAL_SAMPLES", "IMU_TK_MIN_INTERVALS", "ImuTkFit", "imu_tk_calibrate", "imu_tk_matrices"]

#: ``interval_n_samples_``: samples taken from each static run (its first ones), runs shorter dropped.
IMU_TK_INTERVAL_SAMPLES = 100
#: ``min_num_intervals_``: fewer usable runs and a multiplier is skipped.
IMU_TK_MIN_INTERVALS = 12
#: ceres::Solver::Options' defaults (function, parameter and gradient tolerances; iterations).
_CERES_TOLERANCES = {"ftol": 1e-6, "xtol": 1e-8, "gtol": 1e-10}


@dataclass(frozen=True)
class ImuTkFit:
    """What imu_tk's ``calibrateAcc`` returns and reports.

    ok : False when no multiplier gave ``IMU_TK_MIN_INTERVALS`` runs (imu_tk prints "CALIBRATION
    FAILED" and saves its starting calibration). theta : imu_tk's 9 parameters (mis_yz, mis_zy,
    mis_zx, s_x, s_y, s_z, b_x, b_y, b_z). params : the same as an :class:`AccelParams` (force ->
    raw). base_threshold : the still start's |var|; multiplier : the one chosen (None if not ok);
    rows : (k, 2) [start, stop) of its static runs (all of them, as imu_tk keeps them); used :
    how many had enough samples; costs : {multiplier: final cost, or None when skipped}.
    """

    ok: bool
    theta: NDArray[np.float64]
    params: AccelParams
    base_threshold: float
    multiplier: int | None
    rows: NDArray[np.int64]
    used: int
    costs: dict[int, float | None] = field(default_factory=dict)


def imu_tk_matrices(theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """imu_tk's (T, K, b) from its 9 parameters (``CalibratedTriad_``'s constructor, the lower
    triangle of T zero: the accelerometer's frame)."""
    yz, zy, zx, sx, sy, sz, bx, by, bz = (float(v) for v in theta)
    t = np.array([[1.0, -yz, zy], [0.0, 1.0, -zx], [0.0, 0.0, 1.0]])
    return t, np.diag([sx, sy, sz]), np.array([bx, by, bz])


def _still_start_rows(t: NDArray[np.float64], duration: float) -> int:
    """Rows of imu_tk's initial interval: 0 .. the stamp nearest t[0] + duration (ties: the later)."""
    end_ts = t[0] + duration
    if end_ts >= t[-1]:
        return len(t)
    hi = max(int(np.searchsorted(t, end_ts, side="left")), 1)
    lo = hi - 1
    return (lo if end_ts - t[lo] < t[hi] - end_ts else hi) + 1


def _residuals_and_jacobian(
    theta: NDArray[np.float64], x: NDArray[np.float64], g: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """r_i = g - |T K (x_i - b)| and dr/dtheta (ceres' autodiff in imu_tk; written out here)."""
    t, k, b = imu_tk_matrices(theta)
    s = np.diag(k)
    u = x - b
    v = u * s
    a = v @ t.T
    n = np.linalg.norm(a, axis=1)
    r = g - n
    e = a / n[:, None]
    e_t = e @ t  # (a / n) . T[:, j]
    jac = np.empty((len(x), 9))
    jac[:, 0] = e[:, 0] * v[:, 1]
    jac[:, 1] = -e[:, 0] * v[:, 2]
    jac[:, 2] = e[:, 1] * v[:, 2]
    jac[:, 3:6] = -e_t * u
    jac[:, 6:9] = e_t * s
    return r, jac


def _fit(x: NDArray[np.float64], g: float, theta0: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """imu_tk's 9-parameter least squares on the samples x: (theta, final cost 1/2 sum r^2)."""
    out = least_squares(
        lambda p: _residuals_and_jacobian(p, x, g)[0],
        theta0,
        jac=lambda p: _residuals_and_jacobian(p, x, g)[1],
        method="lm",
        **_CERES_TOLERANCES,
    )
    return out.x, float(out.cost)


def _first_samples(x: NDArray[np.float64], rows: NDArray[np.int64], count: int) -> tuple[NDArray[np.float64], int]:
    """The first ``count`` samples of every run of at least ``count`` (stacked) and how many runs."""
    long = rows[rows[:, 1] - rows[:, 0] >= count]
    if len(long) == 0:
        return np.zeros((0, 3)), 0
    index = (long[:, :1] + np.arange(count)[None, :]).ravel()
    return x[index], len(long)


def imu_tk_calibrate(
    t: NDArray[np.float64],
    samples: NDArray[np.float64],
    g: float,
    init_still_s: float = 30.0,
    win_size: int = 101,
    bias0: float = 0.0,
    interval_samples: int = IMU_TK_INTERVAL_SAMPLES,
) -> ImuTkFit:
    """imu_tk's accelerometer calibration of ``samples`` ((n, 3), any unit) stamped ``t`` (s):
    the defaults are imu_tk's (its app sets a 50 s still start for its Xsens data; the fork of
    the ROS sessions 5 s and a window of 151). ``bias0`` is imu_tk's starting bias on every axis
    (its driver's ACC_BIAS0, 32768 for offset-binary counts)."""
    x = np.asarray(samples, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    base = float(np.linalg.norm(np.var(x[: _still_start_rows(t, init_still_s)], axis=0, ddof=1)))
    theta0 = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, bias0, bias0, bias0])
    best: tuple[float, int, NDArray[np.float64], NDArray[np.int64], int] | None = None
    costs: dict[int, float | None] = {}
    for mult in IMU_TK_MULTIPLIERS:
        rows = imu_tk_intervals(x, mult * base, win_size, ddof=1)
        static, used = _first_samples(x, rows, interval_samples)
        if used < IMU_TK_MIN_INTERVALS:
            costs[mult] = None
            continue
        theta, cost = _fit(static, g, theta0)
        costs[mult] = cost
        if best is None or cost < best[0]:
            best = (cost, mult, theta, rows, used)
    if best is None:
        start = _params_from_imu_tk(*imu_tk_matrices(theta0))  # what imu_tk saves when it fails
        return ImuTkFit(False, theta0, start, base, None, np.zeros((0, 2), np.int64), 0, costs)
    _, mult, theta, rows, used = best
    return ImuTkFit(True, theta, _params_from_imu_tk(*imu_tk_matrices(theta)), base, mult, rows, used, costs)
