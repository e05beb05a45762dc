"""The gyroscope calibration (issue 15) against an independent numpy/scipy oracle, the Cramer-Rao
bound of its closure residuals, and bad input."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

import beetlecal as bc
from beetlecal import gyro as gyro_module
from beetlecal.testing import gyro_reference as ref

# A lower-triangular Ta (S_axz = S_axy = S_ayx = 0): the accelerometer's triangular gauge then fixes
# the very frame of the truth, so the gyro's misalignment is comparable with it.
ACC_TRUTH = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0, 0.0, 0.002, 0.0, 0.0005, -0.001])
COUNTS = math.pi / 180 / 16.4  # rad/s per count of an MPU at +-2000 deg/s
GYRO_TRUTH = bc.GyroParams(
    [0.002, -0.003, 0.004, 0.001, -0.002, 0.003], [COUNTS * 1.01, COUNTS * 0.99, COUNTS * 1.003], [12.0, -7.0, 3.0]
)
GYRO_NOISE = 0.003  # rad/s per sample


def _log(seed: int, holds: int = 20, **kw):
    return bc.simulate_imu_log(
        ACC_TRUTH, GYRO_TRUTH, holds=holds, noise=(0.02, GYRO_NOISE), seed=seed, hold_s=kw.pop("hold_s", 3.0), **kw
    )


def _motions(times, spans, dirs):
    """The motions the package integrates (indices, sample ranges, directions before and after)."""
    used, ranges, _ = gyro_module._select_motions(times, spans, np.zeros(len(times), bool), gyro_module.MAX_MOTION_S)
    used = np.asarray(used)
    return ranges, dirs[used], dirs[used + 1]


@pytest.mark.parametrize("bias", ["still", "fit"])
def test_the_same_answer_as_the_scipy_reference_within_a_twentieth_of_a_standard_error(bias):
    log = _log(seed=3, jitter=0.2)  # irregular time stamps
    cal = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g, bias=bias)
    gyro = cal.gyro
    spans = gyro_module._spans(cal.accel.intervals, log.t)
    dirs, _ = gyro_module._directions(cal.accel, cal.accel.intervals, len(spans))
    ranges, from_dirs, to_dirs = _motions(log.t, spans, dirs)
    free = np.flatnonzero(gyro.free)
    out = ref.calibrate(
        log.t, log.gyro, ranges, from_dirs, to_dirs, np.asarray(gyro.weights), gyro.preset.to_array(), free
    )
    gap = (gyro.x[free] - out["theta"][free]) / gyro.std[free]
    assert np.max(np.abs(gap)) < 0.05, dict(zip(np.array(bc.GYRO_NAMES)[free], gap, strict=False))
    ref_std = np.sqrt(np.diag(out["covariance"]))[free]
    np.testing.assert_allclose(gyro.std[free], ref_std, rtol=0.02)
    # and the truth is where the error bars say (a loose check; the Monte Carlo below is the real one)
    assert np.max(np.abs((gyro.x[free] - GYRO_TRUTH.to_array()[free]) / gyro.std[free])) < 5


def test_monte_carlo_rmse_at_the_cramer_rao_bound_and_std_coverage():
    truth = GYRO_TRUTH.to_array()
    z_crlb, z_std = [], []
    for seed in range(20):
        log = _log(seed=100 + seed, holds=12)
        cal = bc.calibrate_gyroscope(
            log.gyro, t=log.t, intervals=log.static_s, accel=log.directions, bias="fit", weights="auto"
        )
        free = np.flatnonzero(cal.free)
        ranges, from_dirs, to_dirs = _motions(log.t, log.static_s, log.directions)
        duration = log.t[ranges[:, 1]] - log.t[ranges[:, 0]]
        # The true std of each motion's residuals: white rate noise integrated over the motion.
        weights = 1 / (GYRO_NOISE * np.sqrt(np.median(np.diff(log.t)) * duration))
        j = ref.closure_jacobian(truth, free, log.t, log.gyro, ranges, from_dirs, to_dirs, weights)
        crlb = np.sqrt(np.diag(np.linalg.inv(j.T @ j)))
        err = cal.x[free] - truth[free]
        z_crlb.append(err / crlb)
        z_std.append(err / cal.std[free])
    ratio = float(np.sqrt(np.mean(np.square(z_crlb))))
    coverage = float(np.mean(np.abs(np.concatenate(z_std)) < 1.96))
    assert 0.8 < ratio <= 1.1, ratio
    assert 0.90 <= coverage <= 0.99, coverage


def test_the_scale_is_found_without_a_preset_whatever_the_unit():
    for unit in (1.0, 16.4 * 180 / math.pi, 1 / 32768):  # rad/s, counts, a tiny unit
        truth = bc.GyroParams(
            GYRO_TRUTH.misalignment, GYRO_TRUTH.scale / GYRO_TRUTH.scale.mean() * unit, [0.0, 0.0, 0.0]
        )
        log = bc.simulate_imu_log(ACC_TRUTH, truth, holds=10, noise=(0.02, GYRO_NOISE), seed=7, hold_s=2.0)
        cal = bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions)
        np.testing.assert_allclose(cal.params.scale, truth.scale, rtol=1e-3)
        assert cal.closure_rms_deg < 0.5
        assert cal.nit <= 12


def test_results_round_trip_and_imu_tk_files(tmp_path):
    log = _log(seed=5, holds=10)
    cal = bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=log.g)
    again = bc.ImuCalibration.from_json(cal.to_json())
    assert again.gyro == cal.gyro and again.gyro.params == cal.gyro.params
    cal.to_json(tmp_path / "imu.json")  # a pathlib.Path reads back too (a str path always did)
    assert bc.ImuCalibration.from_json(tmp_path / "imu.json").gyro == cal.gyro
    assert bc.GyroCalibration.from_json(cal.gyro.to_json().encode()) == cal.gyro
    path = tmp_path / "gyro.calib"
    cal.gyro.to_imu_tk(path)
    read = bc.GyroParams.from_imu_tk(path)
    np.testing.assert_allclose(read.to_array(), cal.gyro.params.to_array(), rtol=1e-9)
    _force, omega = cal.apply(log.acc, log.gyro)
    np.testing.assert_allclose(omega, read.apply(log.gyro), rtol=1e-7, atol=1e-9)
    inside = np.abs(log.omega).max(axis=1) > 0.5
    assert np.sqrt(np.mean((omega[inside] - log.omega[inside]) ** 2)) < 3 * GYRO_NOISE
    assert "closure RMS" in str(cal.gyro) and "bias: still" in str(cal.gyro)
    with pytest.raises(AttributeError):
        cal.gyro.model = 21


def test_too_few_motions_is_refused_with_the_count():
    log = _log(seed=1, holds=5)
    with pytest.raises(ValueError, match=r"^motions: got 5, expected at least 8"):
        bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions, bias="fit")


def test_motions_too_short_or_too_long_are_dropped_with_a_warning():
    log = _log(seed=2, holds=12)
    spans = log.static_s.copy()
    spans[3, 0] = spans[2, 1] + 0.5 * (log.t[1] - log.t[0])  # motion 2: no sample between the intervals
    with pytest.warns(UserWarning, match=r"motion 2 .* too short to integrate"):
        cal = bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=spans, accel=log.directions)
    assert [d[0] for d in cal.dropped] == [2]
    with pytest.warns(UserWarning, match=r"motion 4 .* too long to integrate"):
        cal = bc.calibrate_gyroscope(
            log.gyro,
            t=log.t,
            intervals=log.static_s,
            accel=log.directions,
            max_motion_s=float(np.diff(log.static_s[4:6].ravel())[1]) - 0.01,
        )
    assert 4 in [d[0] for d in cal.dropped]


def test_a_saturated_motion_is_flagged_and_dropped():
    log = _log(seed=4, holds=12)
    raw, spans = log.gyro.copy(), log.static_s
    peaks = [np.abs(raw[(log.t > spans[k, 1]) & (log.t < spans[k + 1, 0]), 0] - 12.0).max() for k in range(12)]
    fastest = int(np.argmax(peaks))
    rail = 0.97 * peaks[fastest]
    raw[:, 0] = np.clip(raw[:, 0], 12.0 - rail, 12.0 + rail)  # the gyro clips the fastest turn
    with pytest.warns(UserWarning, match=rf"motion {fastest} .* saturated gyro samples"):
        cal = bc.calibrate_gyroscope(raw, t=log.t, intervals=spans, accel=log.directions)
    assert fastest in [d[0] for d in cal.dropped]
    assert all("saturated" in r for _, r in cal.dropped)
    assert cal.closure_rms_deg < 0.5


def test_an_extreme_value_revisited_by_quantisation_is_not_clipping():
    """A quantised gyro touches its extreme now and then (3 separate samples): no motion dropped."""
    log = _log(seed=4, holds=12)
    raw, spans = log.gyro.copy(), log.static_s
    top = int(np.argmax(raw[:, 0]))
    for i in (top - 6, top - 3, top):  # three separate samples share the extreme, none held
        raw[i, 0] = raw[top, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        cal = bc.calibrate_gyroscope(raw, t=log.t, intervals=spans, accel=log.directions)
    assert not cal.dropped


def test_gyro_and_accelerometer_logs_that_do_not_overlap_are_refused():
    log = _log(seed=1, holds=10)
    with pytest.raises(ValueError, match=r"^t: the gyro log .* do not overlap in time"):
        bc.calibrate_gyroscope(log.gyro, t=log.t + 1e4, intervals=log.static_s, accel=log.directions)


def test_deg_per_s_given_with_a_rad_per_s_preset_is_warned_of_and_handled():
    truth = bc.GyroParams(GYRO_TRUTH.misalignment, [math.pi / 180] * 3, [0.0, 0.0, 0.0])
    log = bc.simulate_imu_log(ACC_TRUTH, truth, holds=12, noise=(0.02, GYRO_NOISE), seed=9, hold_s=2.0)
    with pytest.warns(UserWarning, match=r"look like deg/s given as rad/s"):
        cal = bc.calibrate_gyroscope(
            log.gyro, t=log.t, intervals=log.static_s, accel=log.directions, preset=bc.GyroParams()
        )
    np.testing.assert_allclose(cal.params.scale, truth.scale, rtol=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no preset: no unit is claimed, nothing to warn of
        bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions)


def test_other_bad_arguments_name_themselves():
    log = _log(seed=1, holds=10)
    kw = {"t": log.t, "intervals": log.static_s, "accel": log.directions}
    with pytest.raises(ValueError, match=r"^bias: got 'mean'"):
        bc.calibrate_gyroscope(log.gyro, bias="mean", **kw)
    with pytest.raises(ValueError, match=r"^model: got 15"):
        bc.calibrate_gyroscope(log.gyro, model=15, **kw)
    with pytest.raises(ValueError, match=r"^acc: got None"):
        bc.calibrate_gyroscope(log.gyro, model=21, **kw)
    with pytest.raises(ValueError, match=r"^accel: got 3 gravity directions, expected 11"):
        bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions[:3])
    t = log.t.copy()
    t[50] = t[49]
    with pytest.raises(ValueError, match=r"^t\[50\]: got"):
        bc.calibrate_gyroscope(log.gyro, t=t, intervals=log.static_s, accel=log.directions)


def test_cli_imu_calibrates_both_sensors_and_applies_them(tmp_path, capsys):
    from beetlecal.__main__ import main

    log = _log(seed=6, holds=12)
    acc_path, gyro_path = tmp_path / "acc.txt", tmp_path / "gyro.txt"
    np.savetxt(acc_path, np.column_stack([log.t, log.acc]), delimiter="\t", fmt="%.10g")
    np.savetxt(gyro_path, np.column_stack([log.t, log.gyro]), delimiter="\t", fmt="%.10g")
    out, calib = tmp_path / "imu.json", tmp_path / "gyro.calib"
    assert (
        main(
            [
                "imu",
                str(acc_path),
                "--gyro",
                str(gyro_path),
                "--g",
                str(log.g),
                "--out",
                str(out),
                "--imu-tk-out",
                str(calib),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "GyroCalibration(model=12" in printed and "AccelCalibration(" in printed
    cal = bc.ImuCalibration.from_json(str(out))
    np.testing.assert_allclose(bc.GyroParams.from_imu_tk(calib).scale, cal.gyro.params.scale, rtol=1e-9)
    csv = tmp_path / "calibrated.csv"
    assert main(["apply", str(out), str(acc_path), "--gyro", str(gyro_path), "--out", str(csv)]) == 0
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 4:7], cal.gyro.apply(log.gyro), rtol=1e-6, atol=1e-8)
    assert csv.read_text().splitlines()[0] == "t_s,ax,ay,az,wx,wy,wz"
    np.testing.assert_allclose(table[:, 0], log.t, rtol=1e-9)  # the time column kept, in its unit
    assert main(["calibrate", str(acc_path), "--gyro", str(gyro_path), "--model", "9"]) == 0


def test_the_raw_gyro_unit_is_recorded_and_a_log_in_another_is_refused(tmp_path):
    """K takes the raw unit in (deg/s gives K ~ pi/180), so a calibration records the unit its gyro
    log's columns stated, keeps it through JSON, and refuses a log stating another (57x off
    otherwise). A file written before the unit was recorded reads as unknown and applies to any."""
    sim = bc.simulate_log(seed=9, holds=20, gyro=True, rate_hz=200.0)
    _, table = sim.table(["t", "ax", "ay", "az"])
    header = dict(delimiter=",", comments="")
    np.savetxt(tmp_path / "acc.csv", table, header="t,ax,ay,az", **header)
    for unit, rates in (("deg/s", np.degrees(sim.gyro)), ("rad/s", sim.gyro)):
        cols = ",".join(f"g{a} ({unit})" for a in "xyz")
        np.savetxt(
            tmp_path / f"gyro_{unit[:3]}.csv", np.column_stack([table[:, 0], rates]), header=f"t,{cols}", **header
        )
    acc, dps, rad = (bc.load_log(tmp_path / f) for f in ("acc.csv", "gyro_deg.csv", "gyro_rad.csv"))
    assert (dps.gyro_unit, rad.gyro_unit) == ("deg/s", "rad/s")
    cal = bc.calibrate_imu(acc, dps)
    assert cal.gyro.input_unit == "deg/s" and abs(cal.gyro.params.scale[0] - np.pi / 180) < 1e-4
    again = bc.ImuCalibration.from_json(cal.to_json())
    assert again.gyro.input_unit == "deg/s"
    np.testing.assert_allclose(again.apply(acc, dps)[1], cal.apply(acc, dps)[1])
    with pytest.raises(ValueError, match=r"^gyro: the log's gyroscope columns are in rad/s, expected deg/s"):
        again.apply(acc, rad)
    d = json.loads(cal.to_json())
    del d["gyro"]["input_unit"]
    old = bc.ImuCalibration.from_json(json.dumps(d))
    assert old.gyro.input_unit is None and old.apply(acc, rad)[1].shape == (len(rad), 3)
