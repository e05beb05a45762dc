"""The gyroscope estimators beyond plain least squares (issue 15): Huber's loss on the closure angles,
the Earth rate taken out of a static bias when a latitude is given, and the 21-parameter model with
a known g-sensitivity G recovered within its error bars."""

from __future__ import annotations

import math

import numpy as np
import pytest

import beetlecal as bc
from beetlecal import gyro as gyro_module
from beetlecal.testing import gyro_reference as ref

ACC_TRUTH = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0, 0.0, 0.002, 0.0, 0.0005, -0.001])
COUNTS = math.pi / 180 / 16.4  # rad/s per count of an MPU at +-2000 deg/s
GYRO_TRUTH = bc.GyroParams(
    [0.002, -0.003, 0.004, 0.001, -0.002, 0.003], [COUNTS * 1.01, COUNTS * 0.99, COUNTS * 1.003], [12.0, -7.0, 3.0]
)


def _fit(log, gyro=None, **kw):
    return bc.calibrate_gyroscope(
        log.gyro if gyro is None else gyro, t=log.t, intervals=log.static_s, accel=log.directions, **kw
    )


# -- Huber's loss ------------------------------------------------------------------------------


def test_a_spoilt_motion_loses_its_weight_under_huber_and_pulls_least_squares():
    log = bc.simulate_imu_log(ACC_TRUTH, GYRO_TRUTH, holds=20, noise=(0.02, 0.003), seed=11, hold_s=3.0)
    spans, raw = log.static_s, log.gyro.copy()
    bumped = 7
    inside = (log.t > spans[bumped, 1]) & (log.t < spans[bumped + 1, 0])
    # a knock during the motion: 3 degrees about x that the closure of that motion alone carries
    raw[inside, 0] += math.radians(3.0) / (inside.sum() * np.median(np.diff(log.t))) / GYRO_TRUTH.scale[0]
    truth = GYRO_TRUTH.to_array()
    huber, linear = _fit(log, raw), _fit(log, raw, loss="linear")
    free = np.flatnonzero(huber.free)
    z_huber = (huber.x[free] - truth[free]) / huber.std[free]
    z_linear = (linear.x[free] - truth[free]) / huber.std[free]
    assert np.max(np.abs(z_huber)) < 3, z_huber
    assert np.max(np.abs(z_linear)) > 2 * np.max(np.abs(z_huber)), (z_linear, z_huber)
    assert huber.weights[bumped] < 0.3 * np.median(huber.weights)
    assert huber.loss == "huber" and "Huber reweighting" in huber.message
    assert bc.GyroCalibration.from_json(huber.to_json()).loss == "huber"


def test_huber_changes_nothing_on_clean_motions_beyond_its_efficiency():
    """On Gaussian errors the Huber estimate stays within a fraction of a standard error of least
    squares (its efficiency is about 95 %: the gap is a few tenths of the error bar at most)."""
    log = bc.simulate_imu_log(ACC_TRUTH, GYRO_TRUTH, holds=20, noise=(0.02, 0.003), seed=12, hold_s=3.0)
    huber, linear = _fit(log), _fit(log, loss="linear")
    free = np.flatnonzero(huber.free)
    assert np.max(np.abs(huber.x[free] - linear.x[free]) / linear.std[free]) < 0.5
    assert np.all(linear.weights == 1.0) and np.all(huber.weights <= 1.0)


def test_bad_loss_and_latitude_name_themselves():
    log = bc.simulate_imu_log(ACC_TRUTH, GYRO_TRUTH, holds=10, seed=1, hold_s=2.0)
    with pytest.raises(ValueError, match=r"^loss: got 'l1', expected 'huber' or 'linear'"):
        _fit(log, loss="l1")
    with pytest.raises(ValueError, match=r"^latitude_deg: got 95"):
        _fit(log, latitude_deg=95)


# -- the Earth rate ------------------------------------------------------------------------------


def _earth_rate_in_body(log, latitude_deg: float) -> np.ndarray:
    """(n, 3) the Earth rate in the sensor frame at every sample: the attitude integrated from the true
    rates (each turn is about a fixed axis, so the trapezoid is exact), the sensor level at the start
    with its y axis north (east-north-up: Omega (0, cos lat, sin lat))."""
    from scipy.spatial.transform import Rotation

    steps = 0.5 * (log.omega[1:] + log.omega[:-1]) * np.diff(log.t)[:, None]
    attitude = [Rotation.identity()]
    for step in Rotation.from_rotvec(steps):
        attitude.append(attitude[-1] * step)
    body_of = Rotation.concatenate(attitude).inv()
    holds = np.searchsorted(log.t, log.static_s[:, 0])
    np.testing.assert_allclose(body_of[holds].apply([0.0, 0.0, 1.0]), log.directions, atol=1e-9)  # up, as simulated
    lat = math.radians(latitude_deg)
    return body_of.apply(bc.gyro.EARTH_RATE * np.array([0.0, math.cos(lat), math.sin(lat)]))


@pytest.mark.parametrize("bias", ["still", "intervals"])
def test_the_earth_rates_vertical_part_is_taken_out_of_the_bias_and_only_it(bias):
    latitude = 52.0
    log = bc.simulate_imu_log(ACC_TRUTH, GYRO_TRUTH, holds=20, noise=(0.002, 1e-5), seed=13, hold_s=3.0)
    earth = _earth_rate_in_body(log, latitude)
    gyro = log.gyro + np.linalg.solve(GYRO_TRUTH.M, earth.T).T  # a gyroscope that sees the Earth turn
    static = gyro_module._static_mask(log.t, log.static_s[:1] if bias == "still" else log.static_s)
    seen = earth[static].mean(axis=0)  # what the mean rate of the bias samples holds of the Earth rate
    up = log.force[static].mean(axis=0) / log.g  # at rest the specific force points up
    vertical = bc.gyro.EARTH_RATE * math.sin(math.radians(latitude)) * up
    err = {}
    for lat in (None, latitude):
        cal = _fit(log, gyro, bias=bias, latitude_deg=lat)
        err[lat] = GYRO_TRUTH.M @ (cal.params.bias - GYRO_TRUTH.bias)  # rad/s of bias error
    np.testing.assert_allclose(err[None], seen, atol=1e-6)  # all of it, without a latitude
    np.testing.assert_allclose(err[latitude], seen - vertical, atol=1e-6)  # the horizontal part stays
    assert np.linalg.norm(vertical) > 10e-6  # what is asserted is ten times the tolerance
    assert "horizontal part" in cal.bias_source


# -- the 21-parameter model --------------------------------------------------------------------


def test_g_sensitivity_recovered_at_the_cramer_rao_bound_with_covering_error_bars():
    """Monte Carlo: a gyro with a known G (rate per specific force, 2e-4 rad/s per m/s^2 as a MEMS
    part has), fitted with model=21 on 16 simulated logs; the pooled RMSE over the Cramer-Rao bound
    (Fisher information of the closure residuals at the truth, white rate noise) and the coverage of
    the reported standard errors, G's and all. G's isotropic part is not observable (G_zz held at 0):
    the truth is compared in that gauge, G - G_zz I."""
    g_truth = np.array([[2.0, -1.0, 0.5], [-0.5, 1.5, 1.0], [1.0, 0.5, -2.0]]) * 1e-4
    truth = bc.GyroParams(GYRO_TRUTH.misalignment, GYRO_TRUTH.scale, GYRO_TRUTH.bias, g_truth)
    in_gauge = truth.to_array()
    in_gauge[12:21] = (g_truth - g_truth[2, 2] * np.eye(3)).ravel()
    gyro_noise = 0.003
    z_crlb, z_std = [], []
    for seed in range(16):
        log = bc.simulate_imu_log(
            ACC_TRUTH, truth, holds=24, noise=(0.002, gyro_noise), seed=200 + seed, hold_s=3.0, still_s=6.0
        )
        imu = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, gyro_model=21, bias="fit", weights="auto")
        cal = imu.gyro
        free = np.flatnonzero(cal.free)
        spans = gyro_module._spans(imu.accel.intervals, log.t)
        used, ranges, _ = gyro_module._select_motions(log.t, spans, np.zeros(len(log.t), bool), 30.0)
        assert len(used) == len(cal.closure_deg)
        dirs = log.force[np.searchsorted(log.t, spans[:, 0])]
        used = np.asarray(used)
        duration = log.t[ranges[:, 1]] - log.t[ranges[:, 0]]
        weights = 1 / (gyro_noise * np.sqrt(np.median(np.diff(log.t)) * duration))
        args = (log.t, log.gyro, ranges, dirs[used], dirs[used + 1], weights)
        j = ref.closure_jacobian(truth.to_array(), free, *args, force=log.force)
        crlb = np.sqrt(np.diag(np.linalg.inv(j.T @ j)))
        assert not cal.free[20] and "isotropic part" in cal.gauge
        err = cal.x[free] - in_gauge[free]
        z_crlb.append(err / crlb)
        z_std.append(err / cal.std[free])
    z_crlb_a, z_std_a = np.array(z_crlb), np.array(z_std)
    ratio = float(np.sqrt(np.mean(z_crlb_a**2)))
    ratio_g = float(np.sqrt(np.mean(z_crlb_a[:, -8:] ** 2)))  # G's eight, the last of the free ones
    coverage = float(np.mean(np.abs(z_std_a) < 1.96))
    print(f"RMSE/CRB {ratio:.3f} (G: {ratio_g:.3f}), 95 % coverage {coverage:.3f}")
    assert 0.8 < ratio <= 1.1, ratio
    assert ratio_g <= 1.15, ratio_g
    assert 0.90 <= coverage <= 0.99, coverage


# -- the global stage ------------------------------------------------------------------------------


def test_the_default_scale_search_reaches_the_optimum_every_time_and_bsas_at_far_more_cost():
    """BSAS (Table 2's, over the three log K_g) and the default search (path length, grid, golden
    section) start the same polish. Measured on these three logs: the default reaches the optimum on
    each in 41 closure-cost evaluations; BSAS spends 9001 (its 300 iterations) and on the second
    log stops in an alias of the closure cost (K_g 0.006, 7.6 and 0.4 of the truth), which no polish
    recovers."""
    truth = bc.GyroParams(GYRO_TRUTH.misalignment, GYRO_TRUTH.scale, [0.0] * 3)  # MPU counts
    reached = 0
    for seed in range(3):
        log = bc.simulate_imu_log(ACC_TRUTH, truth, holds=12, noise=(0.02, 0.003), seed=30 + seed, hold_s=2.0)
        default = _fit(log)
        bsas = _fit(log, global_stage="bsas", seed=seed)
        np.testing.assert_allclose(default.params.scale, truth.scale, rtol=1e-2)
        assert default.closure_rms_deg <= bsas.closure_rms_deg * (1 + 1e-9)
        free = np.flatnonzero(default.free)
        reached += np.max(np.abs(bsas.x[free] - default.x[free]) / default.std[free]) < 1e-3
        assert default.search_nfev * 100 < bsas.search_nfev, (default.search_nfev, bsas.search_nfev)
    assert reached >= 1  # BSAS is available and does find it, sometimes


# -- batches -----------------------------------------------------------------------------------


def test_a_batch_of_imu_logs_gives_each_its_own_calibration_and_names_the_one_that_fails():
    logs = [
        bc.simulate_imu_log(ACC_TRUTH, GYRO_TRUTH, holds=12, noise=(0.02, 0.003), seed=40 + s, hold_s=2.0)
        for s in range(3)
    ]
    pairs = [(log.acc, log.gyro) for log in logs]
    cals = bc.calibrate_imu_many(pairs, rate_hz=100.0, g=logs[0].g, workers=2)
    for log, cal in zip(logs, cals, strict=True):
        alone = bc.calibrate_imu(log.acc, log.gyro, rate_hz=100.0, g=log.g)
        assert isinstance(cal, bc.ImuCalibration)
        assert np.array_equal(cal.gyro.x, alone.gyro.x) and cal.gyro.bias_source == alone.gyro.bias_source
    short = logs[0].gyro.copy()
    short[:, 2] = short[0, 2]  # no turn about z: K_gz and the terms it scales are not seen
    bad = [pairs[0], (logs[0].acc, short), pairs[2]]
    kw = {"rate_hz": 100.0, "g": logs[0].g, "saturation": 1e12}  # the held axis is not a clipped one
    with pytest.raises(ValueError, match=r"^log 1: motions: got motions that leave .* unobservable"):
        bc.calibrate_imu_many(bad, **kw)
    kept = bc.calibrate_imu_many(bad, keep_going=True, **kw)
    assert isinstance(kept[1], ValueError) and np.array_equal(kept[2].gyro.x, cals[2].gyro.x)
