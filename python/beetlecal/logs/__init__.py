"""Reading logs and finding the static intervals in them: :func:`load_log` (``io``) and
:func:`detect_static` (``static``)."""

from .io import LogData, load_log
from .simulate import SimulatedLog, simulate_log
from .static import DEFAULT_MULTIPLES, ORIENTATION_TOLERANCE_DEG, StaticIntervals, detect_static, moving_variance

__all__ = [
    "LogData",
    "load_log",
    "StaticIntervals",
    "detect_static",
    "moving_variance",
    "DEFAULT_MULTIPLES",
    "ORIENTATION_TOLERANCE_DEG",
    "SimulatedLog",
    "simulate_log",
]
