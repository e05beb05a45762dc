"""A measured noise model feeds the calibration's error bars: noise=NoiseParameters is its white noise per sample."""

from __future__ import annotations

import os

import numpy as np
import pytest

from beetlecal import (
    PAPER_TRUE_PARAMS,
    STANDARD_GRAVITY,
    allan_deviation,
    calibrate_accelerometer,
    calibrate_from_log,
    load_log,
    noise_parameters,
    positions,
    simulate_noise,
    simulate_static,
)

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "ros-imu-sessions", "data2")


def _still_noise(white: float, rate: float = 100.0):
    y = simulate_noise(100_000, rate, white=white, columns=3, seed=11)
    return noise_parameters(allan_deviation(y, rate))


def test_calibrate_accelerometer_takes_the_white_noise_per_sample_in_units_of_g() -> None:
    raw = simulate_static(PAPER_TRUE_PARAMS, positions(45.0), noise=1e-4, seed=2)
    params = _still_noise(white=2e-4)
    g = STANDARD_GRAVITY
    per_sample = float(np.sqrt(np.mean(params.white_noise[:3] ** 2) * params.rate_hz))
    output_per_unit = float(np.mean(np.linalg.norm(raw, axis=1))) / g
    as_float = per_sample / output_per_unit / g
    a = calibrate_accelerometer(raw, noise=params, seed=1)
    b = calibrate_accelerometer(raw, noise=as_float, seed=1)
    assert a.noise == pytest.approx(as_float, rel=1e-15) and not a.noise_estimated
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_allclose(a.std, b.std, rtol=1e-15)
    # The estimate does not depend on the noise given, only its error bars do (linearly).
    c = calibrate_accelerometer(raw, noise=2 * as_float, seed=1)
    np.testing.assert_array_equal(a.x, c.x)
    np.testing.assert_allclose(c.std, 2 * a.std, rtol=1e-12)


@pytest.mark.skipif(not os.path.isdir(DATA), reason="the shared real logs (../shared/data) are not present")
def test_calibrate_from_log_divides_the_sample_noise_by_each_interval_count() -> None:
    log = load_log(os.path.join(DATA, "acc_data.txt"))
    own = calibrate_from_log(log, model=9, seed=1)
    params = _still_noise(white=0.01, rate=log.rate_hz)
    measured = calibrate_from_log(log, model=9, noise=params, seed=1)
    iv = measured.intervals
    output_per_unit = float(np.mean(np.linalg.norm(iv.means, axis=1))) / STANDARD_GRAVITY
    want = float(np.median(params.sample_noise() / np.sqrt(iv.counts))) / output_per_unit / STANDARD_GRAVITY
    assert measured.noise == pytest.approx(want, rel=1e-12)
    # The same estimate: the noise changes only the error bars.
    np.testing.assert_array_equal(measured.x, own.x)
    np.testing.assert_allclose(measured.std[measured.free], own.std[own.free] * measured.noise / own.noise, rtol=1e-9)
