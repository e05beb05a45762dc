"""A measured noise model feeds the calibration's error bars: noise=NoiseParameters is its white noise per sample
(accelerometer), or its white noise density weighing each motion and fixing the covariance (gyroscope)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from beetlecal import (
    PAPER_TRUE_PARAMS,
    STANDARD_GRAVITY,
    AccelParams,
    GyroParams,
    NoiseParameters,
    allan_deviation,
    calibrate_accelerometer,
    calibrate_from_log,
    calibrate_gyroscope,
    calibrate_imu,
    load_log,
    noise_parameters,
    positions,
    simulate_imu_log,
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


# -- the gyroscope ----------------------------------------------------------------------------------
GYRO_SIGMA = 0.003  # rad/s per sample, simulate_imu_log's default


def _gyro_noise(gyro: GyroParams, rate: float) -> NoiseParameters:
    """The noise model of the raw gyroscope, measured on a still recording of it."""
    still = simulate_noise(200_000, rate, white=GYRO_SIGMA / np.sqrt(rate), columns=3, seed=21)
    return noise_parameters(allan_deviation(gyro.raw_of(still), rate))


def test_calibrate_gyroscope_errors_follow_the_given_noise_model_and_cover_the_truth() -> None:
    acc = AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    gyro = GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    params = _gyro_noise(gyro, 100.0)
    z = []
    for seed in range(12):
        log = simulate_imu_log(acc, gyro, holds=12, hold_s=2.0, seed=seed)
        kw = dict(t=log.t, intervals=log.static_s, accel=log.directions, bias="fit")
        own = calibrate_gyroscope(log.gyro, weights="auto", **kw)
        given = calibrate_gyroscope(log.gyro, noise=params, **kw)
        assert given.noise_source.startswith("noise model") and own.noise_source.startswith("residuals")
        # The same weights (the measured N equals the static scatter to ~1 %), so the same estimate; the
        # errors are the model's, (J^T W J)^-1, instead of that times the residual scale sigma^2.
        np.testing.assert_allclose(given.x, own.x, rtol=1e-6, atol=1e-9)
        free = given.free
        np.testing.assert_allclose(given.std[free] * own.sigma, own.std[free], rtol=0.05)
        z.append((given.x[free] - log.gyro_params.to_array()[free]) / given.std[free])
    z = np.concatenate(z)
    # 12 seeds x the free parameters (correlated within a seed: ~12-36 independent draws). A
    # one-sigma error bar covers 68.3 % of them: the band below is the binomial 99 % band for 24.
    assert 0.42 <= np.mean(np.abs(z) <= 1) <= 0.92, np.mean(np.abs(z) <= 1)
    assert 0.5 <= np.mean(z**2) <= 1.8
    with pytest.raises(ValueError, match="^weights: got 'equal' with noise"):
        calibrate_gyroscope(log.gyro, noise=params, weights="equal", **kw)
    with pytest.raises(ValueError, match="^noise: got"):
        calibrate_gyroscope(log.gyro, noise=0.1, **kw)  # type: ignore[arg-type]


def test_calibrate_imu_passes_a_six_column_noise_model_to_both_sensors() -> None:
    acc = AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    gyro = GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
    log = simulate_imu_log(acc, gyro, holds=10, hold_s=2.0, seed=1)
    still = np.column_stack([acc.forward(simulate_noise(100_000, 100.0, white=0.002, columns=3, seed=3)), _raw(gyro)])
    params = noise_parameters(allan_deviation(still, 100.0))
    cal = calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, noise=params)
    assert not cal.accel.noise_estimated and cal.gyro.noise_source.startswith("noise model")
    with pytest.raises(ValueError, match="^noise: got"):
        calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, noise=_gyro_noise(gyro, 100.0))


def _raw(gyro: GyroParams) -> np.ndarray:
    return gyro.raw_of(simulate_noise(100_000, 100.0, white=GYRO_SIGMA / 10.0, columns=3, seed=4))
