"""Random sensors and drifted presets for tests and benchmarks, in numpy alone (no core), and the
efficiency harness that measures a calibration function against the Cramer-Rao bound of
:mod:`beetlecal.testing.reference`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .reference import crlb, invariants

__all__ = ["random_sensor", "drifted", "invariant_errors"]


def random_sensor(rng: np.random.Generator) -> NDArray[np.float64]:
    """A sensor unlike the paper's, in Table 1 order: |K| log-uniform in [0.5, 5000] with random
    signs, |b| <= 0.5 m/s^2, |S| <= 1e-2, |K2| <= 1e-4 |K|."""
    k = rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(np.log10(0.5), np.log10(5000.0), 3)
    b = rng.uniform(-0.5, 0.5, 3)
    s = rng.uniform(-1e-2, 1e-2, 6)
    k2 = k * rng.uniform(-1e-4, 1e-4, 3)
    return np.concatenate([k, b, s, k2])


def drifted(theta: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    """A manufacturer's table that has drifted: K by ~0.5 %, b by ~0.01 m/s^2, S by ~1e-3, K2 by ~50 %."""
    out = np.array(theta, dtype=float)
    out[0:3] *= 1 + 0.005 * rng.normal(size=3)
    out[3:6] += 0.01 * rng.normal(size=3)
    out[6:12] += 1e-3 * rng.normal(size=6)
    out[12:15] *= 1 + 0.5 * rng.normal(size=3)
    return out


def invariant_errors(
    simulate: Callable[..., Any],
    calibrate_many: Callable[..., Any],
    directions: NDArray[np.float64],
    *,
    g: float,
    noise: float,
    n_sensors: int = 40,
    per_sensor: int = 5,
    seed: int = 2024,
) -> NDArray[np.float64]:
    """(n_sensors * per_sensor, 12) errors of the twelve rotation invariants, each in units of its
    Cramer-Rao standard deviation at the truth: ``per_sensor`` noisy data sets of each of
    ``n_sensors`` random sensors, calibrated as one batch from a drifted preset.

    ``simulate(theta, directions, noise=, seed=)`` and ``calibrate_many(batch, preset=, seed=)``
    are the package's (passed in, so that this module imports nothing of the core)."""
    rng = np.random.default_rng(seed)
    z: list[NDArray[np.float64]] = []
    for _ in range(n_sensors):
        theta = random_sensor(rng)
        std = np.asarray(crlb(theta, directions, g, noise)["std_invariants"])
        truth = invariants(theta)
        batch = np.stack(
            [simulate(theta, directions, noise=noise, seed=int(rng.integers(2**62))) for _ in range(per_sensor)]
        )
        fits = calibrate_many(batch, preset=drifted(theta, rng), seed=int(rng.integers(2**62)))
        z.extend((f.invariants - truth) / std for f in fits)
    return np.array(z)
