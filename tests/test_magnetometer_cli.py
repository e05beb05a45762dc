"""``python -m beetlecal magnetometer LOG``: the columns found by name (or given), the printout, the
JSON, and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import beetlecal as bc

F = 50.0


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "beetlecal", "magnetometer", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def _log(path, header, columns):
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=header, comments="", fmt="%.9g")
    return path


@pytest.fixture(scope="module")
def sim():
    return bc.simulate_magnetometer(3000, seed=21)


def test_a_log_with_named_columns_is_calibrated_printed_and_written(tmp_path, sim):
    t = np.arange(len(sim.mag)) / 100.0
    log = _log(tmp_path / "imu.csv", "t,ax,ay,az,mag_x,mag_y,mag_z", [t, sim.acc, sim.mag])
    out = run(str(log), "--field", str(F), "--json", str(tmp_path / "mag.json"))
    assert out.returncode == 0, out.stderr
    assert "3000 magnetometer samples" in out.stdout and "['mag_x', 'mag_y', 'mag_z']" in out.stdout
    assert "gauge: symmetric soft iron" in out.stdout and "wrote" in out.stdout
    cal = bc.MagCalibration.from_json(str(tmp_path / "mag.json"))
    same = bc.calibrate_magnetometer(sim.mag, field=F)
    np.testing.assert_allclose(cal.x, same.x, rtol=0, atol=1e-6 * np.abs(same.x).max())
    assert np.all(np.abs(cal.hard_iron - sim.theta[:3]) <= 4 * cal.std[:3])


def test_a_magnetometer_only_log_and_given_columns_without_time(tmp_path, sim):
    only = _log(tmp_path / "mag.csv", "mx,my,mz", [sim.mag])
    out = run(str(only), "--model", "diagonal", "--loss", "huber")
    assert out.returncode == 0, out.stderr
    assert "model='diagonal'" in out.stdout and "loss='huber'" in out.stdout and "(unit sphere)" in out.stdout
    bare = tmp_path / "bare.txt"
    np.savetxt(bare, np.column_stack([sim.mag[:, ::-1], sim.mag]), fmt="%.9g")  # mag in columns 3-5
    out = run(str(bare), "--columns", "3,4,5", "--field", str(F), "--json", str(tmp_path / "b.json"))
    assert out.returncode == 0, out.stderr
    cal = bc.MagCalibration.from_json(str(tmp_path / "b.json"))
    assert np.all(np.abs(cal.hard_iron - sim.theta[:3]) <= 4 * cal.std[:3])


def test_the_accelerometer_tie_from_a_calibration_json(tmp_path, sim):
    t = np.arange(len(sim.mag)) / 100.0
    log = _log(tmp_path / "imu.csv", "t,ax,ay,az,mag_x,mag_y,mag_z", [t, sim.acc, sim.mag])
    ideal = bc.simulate_imu_log(bc.AccelParams([1.0] * 3, [0.0] * 3, [0.0] * 6), bc.GyroParams(), holds=12, seed=3)
    accel = bc.calibrate_from_log(ideal.acc, ideal.rate_hz, g=ideal.g, model=9)
    accel.to_json(str(tmp_path / "accel.json"))
    out = run(str(log), "--field", str(F), "--model", "full", "--accel", str(tmp_path / "accel.json"))
    assert out.returncode == 0, out.stderr
    assert "frame tied to the accelerometer" in out.stdout and "dip     = " in out.stdout


@pytest.mark.parametrize(
    "header, motion, extra, message",
    [
        ("ax,ay,az", "waved", [], "columns: got accelerometer columns in"),
        ("mx,my,mz", "planar", [], "mag: got motion within a plane"),
        ("mx,my,mz", "waved", ["--field", "-3"], "field: got -3"),
        ("mx,my,mz", "waved", ["--accel", "none.json"], "accel: got a calibration but"),
    ],
)
def test_errors_are_one_line(tmp_path, header, motion, extra, message):
    sim = bc.simulate_magnetometer(2000, motion=motion, seed=22)
    log = _log(tmp_path / "log.csv", header, [sim.mag])
    out = run(str(log), *extra)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert f"beetlecal magnetometer: error: {message}" in out.stderr, out.stderr
