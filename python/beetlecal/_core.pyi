"""The native core of beetlecal (Rust, via PyO3). Private: use the functions and classes of
``beetlecal`` itself, which validate, document and wrap these.

Every error of the core is raised as one class, whichever function raised it: bad input as
``InvalidArgumentError`` (a ``BeetlecalError`` and a ``ValueError``, with ``.field``), a failed
iteration as ``NotConvergedError``, failed worker threads as ``WorkerError``, a buffer too large
as ``OutOfMemoryError`` (a ``MemoryError``), Ctrl-C as ``KeyboardInterrupt``; an exception of a
user's objective or callback comes back unchanged."""

from collections.abc import Callable
from typing import Any, Literal, TypedDict, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "forward",
    "inverse",
    "residuals",
    "cost",
    "jacobian",
    "positions",
    "simulate_static",
    "check_optimizer",
    "check_g",
    "gauge_basis",
    "SYMMETRIC_PAIRS",
    "minimize",
    "calibrate",
    "calibrate_many",
    "PARAMETER_NAMES",
    "PAPER_TABLE_1",
    "BAS_DEFAULTS",
    "BSAS_DEFAULTS",
    "MAX_BEETLES",
    "MAX_SWARM_VALUES",
    "MAX_SAMPLES",
    "MAX_GRAVITY",
    "STANDARD_GRAVITY",
    "MAX_ROUNDS",
    "ROBUST_LOSSES",
    "EFFICIENT_THRESHOLDS",
    "MAD_TO_SIGMA",
    "JOINT_SEARCH_ITERATIONS",
    "LOSSES",
    "PROCEDURES",
    "GAUGES",
    "STAGES",
    "MAX_LM_STEPS",
    "MAX_L1_STEPS",
    "OUTPUT_UNIT",
    "DEFAULT_INPUT_UNIT",
    "PARAMETER_UNITS",
    "INPUT_UNITS",
    "DATA_UNITS",
    "DATA_UNIT_WORDS",
    "COUNT_WORDS",
    "STATUSES",
    "BeetlecalError",
    "InvalidArgumentError",
    "NotConvergedError",
    "WorkerError",
    "OutOfMemoryError",
    "gyro_calibrate",
    "gyro_calibrate_many",
    "gyro_closure",
    "gyro_rates",
    "GYRO_NAMES",
    "GYRO_UNITS",
    "GYRO_MODELS",
    "GYRO_T_CELLS",
    "GYRO_HUBER_C",
    "EARTH_RATE",
    "calibrate_magnetometer",
    "mag_apply",
    "mag_cramer_rao",
    "MAG_NAMES",
    "MAG_MODELS",
    "MAG_COVERAGE_GRID",
    "MAG_FLAG_SIGMAS",
    "MAG_UNITS",
    "MAG_UNIT_WORDS",
    "RATE_UNITS",
    "RATE_UNIT_WORDS",
    "allan_deviation",
    "fit_noise",
    "slope_line",
    "noise_term_basis",
    "simulate_noise",
    "chi2_ppf",
    "ONE_SIGMA_CI",
    "DEVIATION_KINDS",
    "NOISE_TERMS",
    "moving_statistic",
    "runs_below",
    "interval_statistics",
    "cluster_directions",
    "WINDOW_STATISTICS",
    "AllanAccumulator",
    "PHASE_OFFSET_ROWS",
    "FIT_TAU_RATIO",
]

# --- errors ---

class BeetlecalError(Exception):
    """The base of every error beetlecal raises for a reason of its own."""

    field: str | None

class InvalidArgumentError(BeetlecalError, ValueError):
    """An argument out of its domain; ``field`` names it (``field: got X, expected Y``)."""

class NotConvergedError(BeetlecalError, RuntimeError):
    """An iteration of the core (a search's set-up, a refinement) did not converge."""

class WorkerError(BeetlecalError, RuntimeError):
    """The worker threads of a native run could not be started, or one of them failed."""

class OutOfMemoryError(BeetlecalError, MemoryError):
    """A buffer of the size the arguments ask for could not be allocated."""

# --- constants: one source of truth, the core ---

PARAMETER_NAMES: tuple[str, ...]
"""The 15 parameter names in Table 1 order."""
PAPER_TABLE_1: list[float]
"""The true parameters of the paper's simulations (Table 1), in that order."""

class _BasSettings(TypedDict):
    """The settings of BAS (the keywords of ``beetlecal.Bas``), as the core checks them."""

    step: float
    step_decay: float
    antenna: float
    antenna_decay: float
    min_step: float
    min_antenna: float
    max_iter: int

class _BsasSettings(_BasSettings):
    """The settings of BSAS (the keywords of ``beetlecal.Bsas``)."""

    beetles: int
    p_pos: float
    p_st: float
    n_st: int

BAS_DEFAULTS: _BasSettings
"""Table 2's settings shared by BAS and BSAS (s_0 = d_0 from Sec. 4.1)."""
BSAS_DEFAULTS: _BsasSettings
"""Table 2's BSAS settings."""
MAX_BEETLES: int
"""The largest swarm accepted."""
MAX_SWARM_VALUES: int
"""The most beetles * len(x0) accepted (the antennae are held in memory at once)."""
MAX_SAMPLES: int
"""The most samples per position simulate_static averages."""
MAX_GRAVITY: float
"""The largest g accepted: g is in (0, MAX_GRAVITY]."""
STANDARD_GRAVITY: float
"""Standard gravity (m/s^2), the default g."""
MAX_ROUNDS: int
"""Most rounds of the staged procedure when no count is given."""
ROBUST_LOSSES: tuple[str, ...]
"""The robust losses by name (scipy's ``loss=`` names): huber, soft_l1, cauchy."""
EFFICIENT_THRESHOLDS: dict[str, float]
"""Each robust loss's threshold in standard deviations of the residuals at 95 % Gaussian efficiency."""
MAD_TO_SIGMA: float
"""1.4826: times the median absolute deviation, the standard deviation of Gaussian residuals."""
LOSSES: tuple[str, ...]
"""The names of the losses ("l1", "l2")."""
PROCEDURES: tuple[str, ...]
"""The names of the calibration procedures ("joint", "staged")."""
GAUGES: tuple[str, ...]
"""The names of the gauges ("preset", "triangular", "free")."""
STAGES: tuple[str, ...]
"""The parameter classes of the staged procedure in Sec. 3.4's order."""
JOINT_SEARCH_ITERATIONS: int
"""max_iter of the joint procedure's default BSAS (Table 2's otherwise)."""
MAX_LM_STEPS: int
"""Accepted Levenberg-Marquardt steps after which a polish is not converged (success False)."""
MAX_L1_STEPS: int
"""Linear programs after which the L1 polish is not converged (success False)."""
OUTPUT_UNIT: str
"""The unit of calibrated specific force ("m/s^2")."""
DEFAULT_INPUT_UNIT: str
"""The raw unit of Table 1 ("pulses"), a calibration's input unit when none was given."""
PARAMETER_UNITS: tuple[str, ...]
"""Table 1's parameter units with raw data in DEFAULT_INPUT_UNIT, Table 1 order."""
INPUT_UNITS: tuple[str, ...]
"""The input units a saved calibration may name."""
DATA_UNITS: list[tuple[str, float | None]]
"""(unit, |a| at rest in it) of each unit a log's accelerometer data can be in (None: counts)."""
DATA_UNIT_WORDS: list[tuple[str, str]]
"""(word, unit) of the words a column header may use for a physical data unit."""
COUNT_WORDS: list[str]
"""The words any sensor's column header may use for raw counts (lower case)."""
STATUSES: list[tuple[str, int, bool, str]]
"""(name, status code, success, message) of every way a minimisation ends."""
SYMMETRIC_PAIRS: list[tuple[int, int]]
"""Indices (Table 1 order) of the misalignment pairs whose sums are observable."""

# --- model ---

def forward(theta: NDArray[np.float64], specific_force: NDArray[np.float64]) -> NDArray[np.float64]:
    """Raw output N (n, 3) of the model (Eq. 10) for specific force A (n, 3); theta in Table 1 order."""

def inverse(theta: NDArray[np.float64], raw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Specific force A (n, 3) with forward(A) = N, solved exactly; InvalidArgumentError naming a row
    that no specific force produces."""

def residuals(theta: NDArray[np.float64], raw: NDArray[np.float64], g: float) -> NDArray[np.float64]:
    """e_i = |A_i| - g (Eq. 12), shape (n,)."""

def cost(theta: NDArray[np.float64], raw: NDArray[np.float64], g: float, loss: str) -> float:
    """Sum of |e_i| (loss "l1", Eq. 13) or 1/2 sum e_i^2 ("l2", as scipy's least_squares reports
    ``cost``); +inf where the model cannot be inverted."""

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

def check_g(g: float) -> None:
    """InvalidArgumentError unless g is in (0, MAX_GRAVITY]: the one range of g."""

def gauge_basis(gauge: str, fix: list[str]) -> NDArray[np.float64]:
    """B (15, p): theta = theta0 + B z for a gauge ("preset", "triangular", "free") with the
    parameters named in ``fix`` held."""

# --- optimizers ---

class _Progress(TypedDict, total=False):
    """What a callback is given after each iteration (``stage`` only in a calibration)."""

    x: NDArray[np.float64]
    fun: float
    nit: int
    nfev: int
    step: float
    antenna: float
    stage: str

class _MinimizeResult(TypedDict):
    """The answer of ``minimize``: scipy's names; ``success`` False when max_iter ended the run."""

    x: NDArray[np.float64]
    fun: float
    nit: int
    nfev: int
    success: bool
    status: int
    message: str
    history: NDArray[np.float64]

def check_optimizer(method: Literal["bas", "bsas"], settings: _BasSettings | _BsasSettings) -> None:
    """Validates BAS ("bas") or BSAS ("bsas") settings; InvalidArgumentError naming the bad field."""

def minimize(
    method: Literal["bas", "bsas"],
    settings: _BasSettings | _BsasSettings,
    fun: Callable[[NDArray[np.float64]], object],
    x0: list[float],
    lower: list[float] | None,
    upper: list[float] | None,
    scale: list[float] | None,
    vectorized: bool,
    callback: Callable[[_Progress], object] | None,
    target: float | None,
    seed: int,
) -> _MinimizeResult:
    """Runs BAS or BSAS on a Python objective, on a worker thread that Ctrl-C cancels."""

# --- calibration ---

class _CalibrateArgs(TypedDict):
    """The arguments of a calibration, as the Python layer passes them."""

    g: float
    preset: list[float] | None
    loss: Literal["l1", "l2"]
    procedure: Literal["joint", "staged"]
    gauge: Literal["preset", "triangular", "free"]
    fix: list[str]
    method: Literal["bas", "bsas"]
    rounds: int | None
    polish: bool
    robust: Literal["huber", "soft_l1", "cauchy"] | None  # optional for the core (default None)
    robust_scale: float | None

class _Calibration(TypedDict):
    """One calibration: the estimate theta (15,), the preset used, the cost (as ``cost``), the
    residuals (n,), the basis B (15, p) of the observable coordinates, B (B^T J^T J B)^+ B^T
    (15, 15) (under a robust loss with J's rows rescaled by sqrt(psi')), the robust loss and its
    threshold (None for none), the residuals' scatter under the loss (sigma_e, by which the unit
    covariance is multiplied), the optimizer runs' histories by stage, counts, success and message
    (scipy's meaning: success False when the callback stopped the run, the polish ended on its step
    cap, or, without a polish, a search ended on max_iter or the estimate is implausible), and
    whether the callback stopped it."""

    theta: NDArray[np.float64]
    preset: NDArray[np.float64]
    cost: float
    residuals: NDArray[np.float64]
    basis: NDArray[np.float64]
    unit_covariance: NDArray[np.float64]
    robust: Literal["huber", "soft_l1", "cauchy"] | None
    robust_scale: float | None
    scatter: float
    stages: list[tuple[str, NDArray[np.float64]]]
    nit: int
    nfev: int
    success: bool
    message: str
    stopped: bool

def calibrate(
    raw: NDArray[np.float64],
    args: _CalibrateArgs,
    settings: _BasSettings | _BsasSettings,
    seed: int,
    callback: Callable[[_Progress], object] | None,
) -> _Calibration:
    """One calibration, on a worker thread with the GIL released (Ctrl-C cancels it)."""

def calibrate_many(
    raw_batch: NDArray[np.float64],
    args: _CalibrateArgs,
    settings: _BasSettings | _BsasSettings,
    seeds: list[int],
    workers: int | None,
    keep_going: bool,
) -> list[_Calibration | BeetlecalError]:
    """Calibrations of a (b, n, 3) batch in parallel (rayon, at most one thread per data set),
    the GIL released; with ``keep_going`` a data set that fails gives its error in the list."""

# --- gyro ---
GYRO_NAMES: list[str]
"""The 21 gyroscope parameters: T_g's six (imu_tk's layout), K_g, b_g, G row by row."""
GYRO_UNITS: list[str]
GYRO_MODELS: list[int]
"""12 (T_g, K_g, b_g) or 21 (and G)."""
GYRO_T_CELLS: list[tuple[int, int, float]]
"""(row, column, sign) of each misalignment term in T_g."""
GYRO_HUBER_C: float
"""Huber's constant of the robust gyro fit, in robust standard deviations of the closure angles."""
EARTH_RATE: float
"""The Earth's rotation rate (rad/s, WGS-84)."""

class _GyroArgs(TypedDict):
    model: int
    fit_bias: bool
    preset: list[float] | None
    bias: list[float]
    robust: bool
    global_stage: str
    seed: int

class _GyroFitDict(TypedDict):
    theta: NDArray[np.float64]
    start: NDArray[np.float64]
    searched_scale: float | None
    search_nfev: int
    free: list[int]
    residuals: NDArray[np.float64]
    weights: NDArray[np.float64]
    angles_start: NDArray[np.float64]
    angles: NDArray[np.float64]
    unit_covariance: NDArray[np.float64]
    cost: float
    nfev: int
    nit: int
    rounds: int
    success: bool
    """False when the polish ended on its cap of Levenberg-Marquardt steps (``message`` says so)."""
    message: str

def gyro_calibrate(
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    force: NDArray[np.float64] | None,
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    noise: NDArray[np.float64],
    args: _GyroArgs,
) -> _GyroFitDict:
    """Calibrates a gyroscope on the motions (sample ranges, gravity directions before and after,
    (m, 2) noise variances) between static intervals; the GIL released, Ctrl-C polled."""

def gyro_calibrate_many(
    jobs: list[
        tuple[
            NDArray[np.float64],
            NDArray[np.float64],
            NDArray[np.float64] | None,
            NDArray[np.int64],
            NDArray[np.float64],
            NDArray[np.float64],
            NDArray[np.float64],
            _GyroArgs,
        ]
    ],
    workers: int | None,
    keep_going: bool,
) -> list[_GyroFitDict | Exception]:
    """gyro_calibrate on each job (its arguments as a tuple) in parallel, the GIL released, Ctrl-C
    polled; with ``keep_going`` a job that fails gives its error in the list."""

def gyro_closure(
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    force: NDArray[np.float64] | None,
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    theta: list[float],
) -> NDArray[np.float64]:
    """The closure angle (rad) of each motion under the 21 parameters theta."""

def gyro_rates(theta: list[float], raw: NDArray[np.float64], force: NDArray[np.float64] | None) -> NDArray[np.float64]:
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
    success: bool
    """False when a Levenberg-Marquardt run of the fitted model ended on its step cap."""
    message: str

def calibrate_magnetometer(
    mag: NDArray[np.float64],
    model: str,
    field: float | None,
    loss: str,
    balance: bool,
    exclude: list[bool] | None,
    accel: list[float] | None,
    acc: NDArray[np.float64] | None,
) -> _MagCalibrationDict:
    """One magnetometer calibration (GIL released, Ctrl-C polled)."""

def mag_apply(theta_values: NDArray[np.float64], mag: NDArray[np.float64]) -> NDArray[np.float64]:
    """h = W (m - b) for each row of mag; theta in MAG_NAMES order."""

def mag_cramer_rao(
    mag: NDArray[np.float64],
    theta_values: NDArray[np.float64],
    model: str,
    field: float | None,
    noise: float,
    up: NDArray[np.float64] | None = None,
    up_noise: float | None = None,
) -> NDArray[np.float64]:
    """The Cramer-Rao bound (13, 13) for isotropic raw noise; with up and up_noise, the tied bound."""

MAG_NAMES: list[str]
MAG_MODELS: list[str]
MAG_COVERAGE_GRID: tuple[int, int]
MAG_FLAG_SIGMAS: float
MAG_UNITS: list[tuple[str, float | None]]
"""(unit, microtesla per unit) of each unit a log's magnetometer data can be in (None: counts)."""
MAG_UNIT_WORDS: list[tuple[str, str]]
"""(word, unit): the words a magnetometer column's name uses for its physical unit (lower case)."""
RATE_UNITS: list[tuple[str, float | None]]
"""(unit, rad/s per unit) of each unit a log's gyroscope data can be in (None: counts)."""
RATE_UNIT_WORDS: list[tuple[str, str]]
"""(word, unit): the words a gyroscope column's name uses for its physical unit (lower case)."""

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
    used: NDArray[np.uint64]

ONE_SIGMA_CI: float
PHASE_OFFSET_ROWS: int
FIT_TAU_RATIO: float
DEVIATION_KINDS: list[str]
NOISE_TERMS: list[tuple[str, str, float]]

def allan_deviation(
    x: NDArray[Any],
    rate_hz: float,
    taus: str | NDArray[np.float64],
    kind: str,
    data: str,
    alpha: int,
    edf: str,
    ci: float,
) -> _DeviationDict:
    """Deviations of the columns of a 2-D real array (read in place, C or Fortran order), GIL released."""

def fit_noise(
    taus: NDArray[np.float64], factors: list[int], avar: NDArray[np.float64], phase_samples: int
) -> _NoiseFitDict:
    """Generalised NNLS fit of the IEEE 952 terms to each column of avar (n_taus, k): value, std (k, 5),
    the taus used."""

@final
class AllanAccumulator:
    """A recording fed in chunks of rows: every column's phase so far."""

    def __new__(cls, rate_hz: float, data: str, columns: int) -> AllanAccumulator: ...
    def add(self, x: NDArray[Any]) -> None:
        """Appends a (rows, columns) chunk of any real numeric dtype."""
    @property
    def rows(self) -> int: ...
    def deviation(self, taus: str | NDArray[np.float64], kind: str, alpha: int, edf: str, ci: float) -> _DeviationDict:
        """The deviation of the rows so far."""

def slope_line(
    taus: NDArray[np.float64], adev: NDArray[np.float64], ci_low: NDArray[np.float64], ci_high: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """IEEE 952 slope-line estimates (value, std), each flat (k * 5)."""

def noise_term_basis(taus: NDArray[np.float64]) -> NDArray[np.float64]:
    """Allan variance of each term per unit squared coefficient, (n_taus, 5)."""

def simulate_noise(
    n: int,
    columns: int,
    rate_hz: float,
    quantization: float,
    white: float,
    bias_instability: float,
    random_walk: float,
    ramp: float,
    seed: int,
) -> NDArray[np.float64]:
    """(n, columns) simulated rate samples with the IEEE 952 terms."""

def chi2_ppf(p: float, dof: float) -> float:
    """scipy.stats.chi2.ppf(p, dof)."""

# --- static detection (sliding-window statistics of a log) ---
WINDOW_STATISTICS: list[str]

def moving_statistic(x: NDArray[np.float64], w: int, statistic: str) -> NDArray[np.float64]:
    """(n,) the statistic (one of WINDOW_STATISTICS) of the centred window of w samples of each
    sample of a C-contiguous (n, 3) array, clipped at the ends."""

def runs_below(
    statistic: NDArray[np.float64], threshold: float, min_len: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """(start, stop, dropped): the runs of statistic < threshold of at least min_len samples."""

def interval_statistics(
    x: NDArray[np.float64], start: NDArray[np.int64], stop: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(means, population variances), each (k, 3), of the intervals x[start[j]:stop[j]]."""

def cluster_directions(u: NDArray[np.float64], cos_tol: float) -> NDArray[np.int64]:
    """(k,) labels of leader clustering of the unit rows of a C-contiguous (k, 3) array: each row
    joins the nearest earlier leader with a cosine >= cos_tol, else leads a new cluster."""
