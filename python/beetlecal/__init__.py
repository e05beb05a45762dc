"""beetlecal: in-field calibration of triaxial accelerometers from static orientations and the
magnitude of gravity, with the Beetle Antennae Search (BAS) and Beetle Swarm Antenna Search (BSAS)
optimizers, after Sensors 2020, 20, 947. The numerical core is Rust (``beetlecal._core``)."""

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError, version as _version

from .calibrate import AccelCalibration, calibrate_accelerometer, calibrate_from_log, calibrate_many
from .logs import LogData, StaticIntervals, detect_static, load_log
from .logs.simulate import SimulatedLog, simulate_log
from .validation import ValidationReport, validate
from .imu_tk import load_imu_tk_calib, save_imu_tk_calib
from .model import (
    STANDARD_GRAVITY, Observability, cost, jacobian, observability, positions, residuals, simulate_static,
)
from .optimize import Bas, Bsas, OptimizeResult
from .paper.navigation import NavigationResult, static_navigation
from .params import INVARIANT_NAMES, PAPER_BSAS_SETTINGS, PAPER_TRUE_PARAMS, AccelParams

try:
    __version__ = _version("beetlecal")
except _PackageNotFoundError:  # pragma: no cover - running from a source tree without metadata
    __version__ = "0.0.0"

__all__ = [
    "__version__",
    "Bas", "Bsas", "OptimizeResult",
    "AccelParams", "PAPER_TRUE_PARAMS", "PAPER_BSAS_SETTINGS", "INVARIANT_NAMES", "STANDARD_GRAVITY",
    "positions", "simulate_static", "residuals", "cost", "jacobian", "observability", "Observability",
    "calibrate_accelerometer", "calibrate_many", "AccelCalibration",
    "detect_static", "StaticIntervals", "load_log", "LogData", "calibrate_from_log",
    "static_navigation", "NavigationResult",
    "simulate_log", "SimulatedLog", "validate", "ValidationReport",
    "load_imu_tk_calib", "save_imu_tk_calib",
]
