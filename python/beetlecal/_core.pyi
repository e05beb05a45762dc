"""The native core of beetlecal (Rust, via PyO3). Private: use the functions and classes of
``beetlecal`` itself, which validate, document and wrap these."""

from collections.abc import Callable
from typing import Any, Optional, TypedDict

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "forward", "inverse", "residuals", "cost", "jacobian", "positions", "simulate_static",
    "check_optimizer", "gauge_basis", "SYMMETRIC_PAIRS", "minimize", "calibrate", "calibrate_many",
    "gyro_calibrate", "gyro_closure", "gyro_rates", "GYRO_NAMES", "GYRO_UNITS", "GYRO_MODELS", "GYRO_T_CELLS",
    "calibrate_magnetometer", "mag_apply", "mag_cramer_rao", "MAG_NAMES", "MAG_MODELS", "MAG_COVERAGE_GRID",
    "MAG_FLAG_SIGMAS",
]

def forward(theta: NDArray[np.float64], specific_force: NDArray[np.float64]) -> NDArray[np.float64]:
    """Raw output N (n, 3) of the model (Eq. 10) for specific force A (n, 3); theta in Table 1 order."""

def inverse(theta: NDArray[np.float64], raw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Specific force A (n, 3) with forward(A) = N, solved exactly; ValueError if it does not converge."""

def residuals(theta: NDArray[np.float64], raw: NDArray[np.float64], g: float) -> NDArray[np.float64]:
    """e_i = |A_i| - g (Eq. 12), shape (n,)."""

def cost(theta: NDArray[np.float64], raw: NDArray[np.float64], g: float, loss: str) -> float:
    """Sum of |e_i| (loss "l1", Eq. 13) or of e_i^2 ("l2"); +inf where the model cannot be inverted."""

def jacobian(
    theta: NDArray[np.float64], raw: NDArray[np.float64], g: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(d e / d theta of shape (n, 15), e of shape (n,))."""

def positions(step_deg: float) -> NDArray[np.float64]:
    """Unit specific-force directions of the Sec. 3.3 design, shape (3 * 360 / step_deg, 3)."""

def simulate_static(
    theta: NDArray[np.float64],
    directions: NDArray[np.float64],
    g: float,
    noise: float,
    samples: int,
    seed: int,
) -> NDArray[np.float64]:
    """Raw means (n, 3) at static directions, noise per axis in units of g."""

SYMMETRIC_PAIRS: list[tuple[int, int]]
"""Indices (Table 1 order) of the misalignment pairs whose sums are observable."""

def gauge_basis(gauge: str, fix: list[str]) -> NDArray[np.float64]:
    """B (15, p): theta = theta0 + B z for a gauge ("preset", "triangular", "free") with the
    parameters named in ``fix`` held."""

def check_optimizer(method: str, settings: dict[str, Any]) -> None:
    """Validates BAS ("bas") or BSAS ("bsas") settings; ValueError naming the bad field."""

def minimize(
    method: str,
    settings: dict[str, Any],
    fun: Callable[..., Any],
    x0: list[float],
    lower: list[float] | None,
    upper: list[float] | None,
    scale: list[float] | None,
    vectorized: bool,
    callback: Callable[[dict[str, Any]], Any] | None,
    target: float | None,
    seed: int,
) -> dict[str, Any]:
    """Runs BAS or BSAS on a Python objective; returns x, fun, nit, nfev, success, status, message, history."""

def calibrate(
    raw: NDArray[np.float64],
    args: dict[str, Any],
    settings: dict[str, Any],
    seed: int,
    callback: Callable[[dict[str, Any]], Any] | None,
) -> dict[str, Any]:
    """One calibration (GIL released unless a callback is given)."""

def calibrate_many(
    raw_batch: NDArray[np.float64],
    args: dict[str, Any],
    settings: dict[str, Any],
    seeds: list[int],
    workers: int | None,
    keep_going: bool,
) -> list[dict[str, Any] | ValueError]:
    """Calibrations of a (b, n, 3) batch in parallel (rayon), the GIL released; with
    ``keep_going`` a data set that fails gives its ValueError in the list instead of raising."""


# --- gyro ---
GYRO_NAMES: list[str]
"""The 21 gyroscope parameters: T_g's six (imu_tk's layout), K_g, b_g, G row by row."""
GYRO_UNITS: list[str]
GYRO_MODELS: list[int]
"""12 (T_g, K_g, b_g) or 21 (and G)."""
GYRO_T_CELLS: list[tuple[int, int, float]]
"""(row, column, sign) of each misalignment term in T_g."""

class _GyroArgs(TypedDict):
    model: int
    fit_bias: bool
    preset: Optional[list[float]]
    bias: list[float]

class _GyroFitDict(TypedDict):
    theta: NDArray[np.float64]
    start: NDArray[np.float64]
    searched_scale: Optional[float]
    free: list[int]
    residuals: NDArray[np.float64]
    weights: NDArray[np.float64]
    angles_start: NDArray[np.float64]
    angles: NDArray[np.float64]
    unit_covariance: NDArray[np.float64]
    cost: float
    nfev: int
    nit: int

def gyro_calibrate(
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    force: Optional[NDArray[np.float64]],
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    noise: NDArray[np.float64],
    args: _GyroArgs,
) -> _GyroFitDict:
    """Calibrates a gyroscope on the motions (sample ranges, gravity directions before and after,
    (m, 2) noise variances) between static intervals; the GIL released, Ctrl-C polled."""

def gyro_closure(
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    force: Optional[NDArray[np.float64]],
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    theta: list[float],
) -> NDArray[np.float64]:
    """The closure angle (rad) of each motion under the 21 parameters theta."""

def gyro_rates(
    theta: list[float], raw: NDArray[np.float64], force: Optional[NDArray[np.float64]]
) -> NDArray[np.float64]:
    """omega = T_g K_g (raw - b_g) - G a (rad/s), (n, 3)."""
# --- magnetometer ---
class _MagCoverageDict(TypedDict):
    counts: NDArray[np.float64]
    fraction: float
    scatter: list[float]
    thinnest: list[float]
    widest: list[float]

class _MagCalibrationDict(TypedDict):
    theta: NDArray[np.float64]
    model: str
    free: list[bool]
    field: float
    gauge: str
    unit_covariance: NDArray[np.float64]
    sigma: float
    residuals: NDArray[np.float64]
    dip_residuals: NDArray[np.float64]
    flagged: NDArray[np.bool_]
    coverage: _MagCoverageDict
    singular_values: NDArray[np.float64]
    warnings: list[str]
    weights: NDArray[np.float64]
    cost: float
    nfev: int

def calibrate_magnetometer(
    mag: NDArray[np.float64],
    model: str,
    field: Optional[float],
    loss: str,
    balance: bool,
    exclude: Optional[list[bool]],
    accel: Optional[list[float]],
    acc: Optional[NDArray[np.float64]],
) -> _MagCalibrationDict:
    """One magnetometer calibration (GIL released, Ctrl-C polled)."""

def mag_apply(theta_values: NDArray[np.float64], mag: NDArray[np.float64]) -> NDArray[np.float64]:
    """h = W (m - b) for each row of mag; theta in MAG_NAMES order."""

def mag_cramer_rao(
    mag: NDArray[np.float64], theta_values: NDArray[np.float64], model: str, field: Optional[float], noise: float
) -> NDArray[np.float64]:
    """The Cramer-Rao bound (13, 13) for isotropic raw noise, without the tie."""

MAG_NAMES: list[str]
MAG_MODELS: list[str]
MAG_COVERAGE_GRID: tuple[int, int]
MAG_FLAG_SIGMAS: float
