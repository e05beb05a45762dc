"""Judges of static detection against the log simulator's truth (tests and benchmarks)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["motion_se"]


def motion_se(force: NDArray[np.float64], start: int, stop: int, sigma: float) -> float:
    """How far the true specific force over [start, stop) is from one static force, in standard
    errors of the interval's mean (white noise ``sigma`` per axis: sigma sqrt(3 / n)), in the two
    ways a motion shows: the mean differs from the median (a tail of a turn), or the first half's
    mean differs from the second's (two orientations). A turn about the vertical leaves the force
    unchanged, so an interval over it scores no motion; a hand's wobble scores as one."""
    f = force[start:stop]
    half = (stop - start) // 2
    se = sigma * np.sqrt(3.0 / (stop - start))
    tail = np.linalg.norm(f.mean(axis=0) - np.median(f, axis=0))
    split = np.linalg.norm(f[:half].mean(axis=0) - f[half:].mean(axis=0)) / 2.0
    return float(max(tail, split) / se)
