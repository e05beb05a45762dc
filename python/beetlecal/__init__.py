"""beetlecal: in-field calibration of inertial sensors (accelerometer, gyroscope, magnetometer) and
the characterisation of their noise, from static orientations, the magnitude of gravity and of the
Earth's field; the accelerometer after Sensors 2020, 20, 947, with the Beetle Antennae Search (BAS)
and Beetle Swarm Antenna Search (BSAS) optimizers. The numerical core is Rust (``beetlecal._core``)."""

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

# The errors of the core, one class per kind (made in _core, so every binding raises the same).
from ._core import BeetlecalError, InvalidArgumentError, NotConvergedError, OutOfMemoryError, WorkerError
from .calibrate import AccelCalibration, calibrate_accelerometer, calibrate_from_log, calibrate_many

# --- gyroscope (issue 15) ---
from .gyro import (
    GYRO_NAMES,
    GYRO_UNITS,
    GyroCalibration,
    GyroParams,
    calibrate_gyroscope,
    calibrate_gyroscope_ferraris,
    closure_errors,
)
from .imu import ImuCalibration, SimulatedImuLog, calibrate_imu, calibrate_imu_many, simulate_imu_log
from .imu_tk import load_imu_tk_calib, save_imu_tk_calib
from .logs import LogData, StaticIntervals, detect_static, load_log
from .logs.simulate import SimulatedLog, simulate_log
from .magnetometer import (
    MAG_MODELS,
    MAG_NAMES,
    MagCalibration,
    MagCoverage,
    MagSimulation,
    calibrate_magnetometer,
    magnetometer_cramer_rao,
    simulate_magnetometer,
    simulate_magnetometer_along,
)
from .model import (
    STANDARD_GRAVITY,
    Observability,
    cost,
    jacobian,
    observability,
    positions,
    residuals,
    simulate_static,
)
from .noise import AllanAccumulator, AllanDeviation, NoiseParameters, allan_deviation, noise_parameters, simulate_noise
from .optimize import Bas, Bsas, OptimizeResult, Status
from .paper.navigation import NavigationResult, static_navigation
from .params import INVARIANT_NAMES, PAPER_BSAS_SETTINGS, PAPER_TRUE_PARAMS, AccelParams
from .validation import ValidationReport, validate

try:
    #: The version of the installed package (from its metadata: the crate's, ``Cargo.toml``).
    #:
    #: Examples
    #: --------
    #: >>> import beetlecal as bc
    #: >>> major, minor, patch = bc.__version__.split(".")[:3]  # quote it beside a result
    __version__ = _version("beetlecal")
except _PackageNotFoundError:  # pragma: no cover - running from a source tree without metadata
    __version__ = "0.0.0"

__all__ = [
    "__version__",
    "Bas",
    "Bsas",
    "OptimizeResult",
    "AccelParams",
    "PAPER_TRUE_PARAMS",
    "PAPER_BSAS_SETTINGS",
    "INVARIANT_NAMES",
    "STANDARD_GRAVITY",
    "positions",
    "simulate_static",
    "residuals",
    "cost",
    "jacobian",
    "observability",
    "Observability",
    "calibrate_accelerometer",
    "calibrate_many",
    "AccelCalibration",
    "detect_static",
    "StaticIntervals",
    "load_log",
    "LogData",
    "calibrate_from_log",
    "static_navigation",
    "NavigationResult",
    # gyroscope (issue 15)
    "GyroParams",
    "GyroCalibration",
    "calibrate_gyroscope",
    "calibrate_gyroscope_ferraris",
    "closure_errors",
    "GYRO_NAMES",
    "GYRO_UNITS",
    "ImuCalibration",
    "calibrate_imu",
    "calibrate_imu_many",
    "simulate_imu_log",
    "SimulatedImuLog",
    "calibrate_magnetometer",
    "MagCalibration",
    "MagCoverage",
    "simulate_magnetometer",
    "simulate_magnetometer_along",
    "MagSimulation",
    "magnetometer_cramer_rao",
    "MAG_NAMES",
    "MAG_MODELS",
    "Status",
    "BeetlecalError",
    "InvalidArgumentError",
    "NotConvergedError",
    "OutOfMemoryError",
    "WorkerError",
    "allan_deviation",
    "AllanAccumulator",
    "AllanDeviation",
    "noise_parameters",
    "NoiseParameters",
    "simulate_noise",
    "simulate_log",
    "SimulatedLog",
    "validate",
    "ValidationReport",
    "load_imu_tk_calib",
    "save_imu_tk_calib",
]
