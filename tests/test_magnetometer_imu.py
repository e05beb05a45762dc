"""The magnetometer inside :func:`calibrate_imu`: tied to the accelerometer's frame through the dip
angle, applied with the other two sensors, and carried through the IMU calibration's JSON."""

from __future__ import annotations

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.magnetometer import _turned

F = 50.0
ACCEL = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
GYRO = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
# A soft iron and a 3 degree rotation between the magnetometer's and the accelerometer's axes.
ROTATION = np.array([[1, -0.05, 0.03], [0.05, 1, -0.04], [-0.03, 0.04, 1]])
SOFT = ROTATION @ np.array([[1.08, 0.04, -0.03], [0.04, 0.93, 0.02], [-0.03, 0.02, 1.01]])


@pytest.fixture(scope="module")
def recording():
    log = bc.simulate_imu_log(ACCEL, GYRO, holds=30, seed=4)
    return log, bc.simulate_magnetometer_along(log, soft_iron=SOFT, field=F, seed=5)


def test_the_simulated_field_turns_as_the_log_turns_gravity(recording):
    log, sim = recording
    up = _turned(log.omega, log.t, np.array([0.0, 0.0, 1.0]))
    assert np.max(np.abs(up - log.force / log.g)) < 1e-9
    h = (sim.mag - sim.theta[:3]) @ SOFT.T  # noise aside, |h| = F and up . h = F cos_dip
    assert np.allclose(np.linalg.norm(h, axis=1), F, atol=1.5)
    assert np.allclose(np.sum(sim.up * h, axis=1) / F, sim.theta[12], atol=0.03)


def test_calibrate_imu_ties_the_magnetometer_to_the_accelerometer(recording):
    log, sim = recording
    cal = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, mag=sim.mag, mag_options={"field": F})
    assert isinstance(cal.mag, bc.MagCalibration)
    assert cal.mag.model == "full" and cal.mag.tied
    assert cal.mag.gauge == "frame tied to the accelerometer through the dip angle"
    free = np.isfinite(cal.mag.std)
    assert np.all(np.abs(cal.mag.x - sim.theta)[free] <= 4.5 * cal.mag.std[free])
    force, omega, h = cal.apply(log.acc, log.gyro, sim.mag)
    assert force.shape == omega.shape == h.shape == sim.mag.shape
    # h is in the accelerometer's frame: its angle to the calibrated "up" is the dip's everywhere.
    cos_dip = np.sum(force * h, axis=1) / np.linalg.norm(force, axis=1) / np.linalg.norm(h, axis=1)
    assert abs(np.median(cos_dip) - sim.theta[12]) < 0.01
    assert cal.mag.dip_deg == pytest.approx(60.0, abs=0.3)


def test_the_imu_json_round_trips_with_and_without_the_magnetometer(recording):
    log, sim = recording
    cal = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, mag=sim.mag, mag_options={"field": F})
    again = bc.ImuCalibration.from_json(cal.to_json())
    assert again.mag == cal.mag and "mag=MagCalibration(model='full'" in repr(cal)
    np.testing.assert_array_equal(again.apply(log.acc, log.gyro, sim.mag)[2], cal.apply(log.acc, log.gyro, sim.mag)[2])
    plain = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g)
    assert plain.mag is None and '"mag"' not in plain.to_json()
    assert bc.ImuCalibration.from_json(plain.to_json()).mag is None
    assert len(plain.apply(log.acc, log.gyro)) == 2
    with pytest.raises(ValueError, match=r"^mag: got magnetometer samples, expected none"):
        plain.apply(log.acc, log.gyro, sim.mag)


def test_a_log_with_magnetometer_columns_and_a_magnetometer_sampled_apart(tmp_path, recording):
    log, sim = recording
    path = tmp_path / "imu.csv"
    table = np.column_stack([log.t, log.acc, sim.mag])
    np.savetxt(path, table, delimiter=",", header="t,ax,ay,az,mag_x,mag_y,mag_z", comments="", fmt="%.12g")
    data = bc.load_log(str(path))
    assert data.mag is not None
    cal = bc.calibrate_imu(data, log.gyro, g=log.g, mag=data, mag_options={"field": F})
    assert cal.mag is not None and cal.mag.tied and cal.mag.model == "full"
    with pytest.warns(UserWarning, match=r"^mag: \d+ samples for \d+ accelerometer rows, so the frames are not tied"):
        apart = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, mag=sim.mag[::2], mag_options={"field": F})
    assert apart.mag is not None and not apart.mag.tied and apart.mag.model == "ellipsoid"


def _tied_z_scores(seeds, holds):
    """Per seed, an accelerometer calibration refitted on its own log and the tied magnetometer fit:
    (estimate - truth) / std with the accelerometer's share, and without it."""
    import warnings

    with_share, without = [], []
    for s in range(seeds):
        log = bc.simulate_imu_log(ACCEL, GYRO, holds=holds, seed=100 + s)
        sim = bc.simulate_magnetometer_along(log, soft_iron=SOFT, field=F, seed=200 + s)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the short logs' notes on the accelerometer fit
            accel = bc.calibrate_from_log(log.acc, log.rate_hz, g=log.g, seed=0)
        cal = bc.calibrate_magnetometer(sim.mag, field=F, model="full", accel=accel, acc=log.acc)
        free = np.isfinite(cal.std)
        error = (cal.x - sim.theta)[free]
        with_share.append(error / cal.std[free])
        without.append(error / np.sqrt(np.diag(cal.covariance - cal.accel_covariance))[free])
    return np.array(with_share), np.array(without)


def test_tied_error_bars_carry_the_accelerometer_calibrations_uncertainty():
    """Coverage over seeds, the accelerometer refitted per seed: with its share the reported std
    covers the truth at the nominal rate; without it b and cos_dip came out overconfident (their
    z scores' RMS 1.2-1.5 in a 40-seed run), which is why the share is there."""
    z, bare = _tied_z_scores(seeds=40, holds=30)
    assert z.shape[1] == 13
    rms = np.sqrt(np.mean(z**2))
    assert 0.85 < rms < 1.15, rms
    assert np.mean(np.abs(z) < 1.96) > 0.9
    assert np.sqrt(np.mean(bare**2)) > rms  # the share is a real part of the error bars
