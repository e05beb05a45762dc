"""The native core of beetlecal (Rust, via PyO3). Private: use the functions and classes of
``beetlecal`` itself, which validate, document and wrap these."""

from typing import Any, Callable, Optional, TypedDict, Union

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "forward", "inverse", "residuals", "cost", "jacobian", "positions", "simulate_static",
    "check_optimizer", "gauge_basis", "SYMMETRIC_PAIRS", "minimize", "calibrate", "calibrate_many",
    "allan_deviation", "fit_noise", "slope_line", "noise_term_basis", "simulate_noise", "chi2_ppf",
    "ONE_SIGMA_CI", "DEVIATION_KINDS", "NOISE_TERMS",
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
    lower: Optional[list[float]],
    upper: Optional[list[float]],
    scale: Optional[list[float]],
    vectorized: bool,
    callback: Optional[Callable[[dict[str, Any]], Any]],
    target: Optional[float],
    seed: int,
) -> dict[str, Any]:
    """Runs BAS or BSAS on a Python objective; returns x, fun, nit, nfev, success, status, message, history."""

def calibrate(
    raw: NDArray[np.float64],
    args: dict[str, Any],
    settings: dict[str, Any],
    seed: int,
    callback: Optional[Callable[[dict[str, Any]], Any]],
) -> dict[str, Any]:
    """One calibration (GIL released unless a callback is given)."""

def calibrate_many(
    raw_batch: NDArray[np.float64],
    args: dict[str, Any],
    settings: dict[str, Any],
    seeds: list[int],
    workers: Optional[int],
    keep_going: bool,
) -> list[Union[dict[str, Any], ValueError]]:
    """Calibrations of a (b, n, 3) batch in parallel (rayon), the GIL released; with
    ``keep_going`` a data set that fails gives its ValueError in the list instead of raising."""

# --- noise ---

class _DeviationDict(TypedDict):
    factors: NDArray[np.uint64]
    taus: NDArray[np.float64]
    dev: NDArray[np.float64]
    ci_low: NDArray[np.float64]
    ci_high: NDArray[np.float64]
    edf: NDArray[np.float64]
    terms: NDArray[np.uint64]
    phase_samples: int

class _NoiseFitDict(TypedDict):
    value: NDArray[np.float64]
    std: NDArray[np.float64]
    chi2: NDArray[np.float64]
    dof: NDArray[np.uint64]

ONE_SIGMA_CI: float
DEVIATION_KINDS: list[str]
NOISE_TERMS: list[tuple[str, str, float]]

def allan_deviation(
    x: NDArray[Any], rate_hz: float, taus: Union[str, NDArray[np.float64]], kind: str, data: str, alpha: int,
    edf: str, ci: float,
) -> _DeviationDict:
    """Deviations of the columns of a 2-D real array (read in place, C or Fortran order), GIL released."""

def fit_noise(
    taus: NDArray[np.float64], factors: list[int], avar: NDArray[np.float64], phase_samples: int
) -> _NoiseFitDict:
    """Weighted NNLS fit of the IEEE 952 terms to each column of avar (n_taus, k): value, std (k, 5)."""

def slope_line(
    taus: NDArray[np.float64], adev: NDArray[np.float64], ci_low: NDArray[np.float64], ci_high: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """IEEE 952 slope-line estimates (value, std), each flat (k * 5)."""

def noise_term_basis(taus: NDArray[np.float64]) -> NDArray[np.float64]:
    """Allan variance of each term per unit squared coefficient, (n_taus, 5)."""

def simulate_noise(
    n: int, columns: int, rate_hz: float, quantization: float, white: float, bias_instability: float,
    random_walk: float, ramp: float, seed: int,
) -> NDArray[np.float64]:
    """(n, columns) simulated rate samples with the IEEE 952 terms."""

def chi2_ppf(p: float, dof: float) -> float:
    """scipy.stats.chi2.ppf(p, dof)."""
