"""The command line on logs of other shapes: naming columns and units, time kept in its unit,
validation, --version, one-line errors and a quiet broken pipe."""

import re
import subprocess
import sys

import numpy as np
import pytest

import beetlecal as bc


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "beetlecal", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


@pytest.fixture(scope="module")
def ms_log(tmp_path_factory):
    """A log in g with millisecond stamps and the axes under unusual names."""
    tmp = tmp_path_factory.mktemp("cli")
    sim = bc.simulate_log(seed=31, holds=16, unit="g", time_unit="ms")
    path = tmp / "log.csv"
    sim.to_text(path, order=["t", "ax", "ay", "az"], time_name="stamp")
    text = path.read_text().replace("stamp,ax,ay,az", "stamp,u,v,w", 1)
    path.write_text(text)
    cal = tmp / "cal.json"
    out = run(
        "calibrate",
        str(path),
        "--columns",
        "u,v,w",
        "--time-unit",
        "ms",
        "--unit",
        "g",
        "--model",
        "9",
        "--out",
        str(cal),
    )
    assert out.returncode == 0, out.stderr
    return sim, path, cal, out


def test_calibrate_names_units_and_the_time_unit(ms_log):
    sim, _, cal, out = ms_log
    assert "data in g" in out.stdout and "time in ms (given)" in out.stdout
    assert re.search(r"threshold [0-9.e+-]+ g\^2 \(", out.stdout)
    fitted = bc.AccelCalibration.from_json(cal)
    assert fitted.input_unit == "g" and fitted.model == 9
    assert np.allclose(fitted.invariants[6:9], sim.truth.invariants()[6:9], atol=1e-3)


def test_apply_keeps_the_time_unit_and_a_broken_pipe_is_quiet(ms_log):
    sim, path, cal, _ = ms_log
    out = run("apply", str(cal), str(path), "--columns", "u,v,w")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "t_ms,ax,ay,az"
    stamps = np.array([float(line.split(",")[0]) for line in lines[1:]])
    np.testing.assert_allclose(stamps, sim.time, rtol=1e-15)
    piped = subprocess.run(
        f"{sys.executable} -m beetlecal apply {cal} {path} --columns u,v,w | head -1",
        shell=True,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert piped.stdout.strip() == "t_ms,ax,ay,az" and piped.stderr == ""


def test_validate_command_and_one_line_errors(ms_log, tmp_path):
    _, path, cal, _ = ms_log
    out = run("validate", str(cal), str(path), "--columns", "u,v,w")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("validation (second recording)")
    wrong = run("apply", str(cal), str(path), "--columns", "u,v,w", "--unit", "m/s^2")
    assert wrong.returncode == 2 and "expected g" in wrong.stderr
    assert len(wrong.stderr.strip().splitlines()) == 1 and "Traceback" not in wrong.stderr
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "beetlecal.AccelCalibration/2", "g": "abc"}')
    out = run("apply", str(bad), str(path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_version():
    out = run("--version")
    assert out.returncode == 0 and out.stdout.startswith("beetlecal ")


def test_no_drift_trim_keeps_the_ends_of_the_intervals(tmp_path):
    """--no-drift-trim reaches detect_static: the short-hold log whose first interval runs into a
    turn keeps that end, and the saved calibration records the longer interval."""
    sim = bc.simulate_log(seed=1, holds=25, hold_s=(1.5, 3.5), turn_s=(1.0, 2.5), still_s=5.0, noise=0.04)
    log = tmp_path / "log.csv"
    sim.to_text(log)
    spans = []
    for extra in ((), ("--no-drift-trim",)):
        cal = tmp_path / f"cal{len(extra)}.json"
        out = run("calibrate", str(log), "--out", str(cal), *extra)
        assert out.returncode == 0, out.stderr
        assert re.search(r"threshold [0-9.e+-]+ \(m/s\^2\)\^2 \(", out.stdout)  # the square of the unit
        used = bc.AccelCalibration.from_json(cal).intervals
        spans.append(np.asarray(used.stop) - np.asarray(used.start))
    trimmed, kept = spans
    assert trimmed.shape == kept.shape and np.all(trimmed <= kept) and np.sum(kept - trimmed) > 0


def test_gyro_unit_declared_on_the_command_line_is_recorded_and_checked(tmp_path):
    """--gyro-unit declares a bare gyro file's unit: imu records it in the JSON, and apply refuses
    a gyro log declared in another unit (the scale took the first in), in one line."""
    sim = bc.simulate_log(seed=9, holds=20, gyro=True, rate_hz=200.0)
    _, table = sim.table(["t", "ax", "ay", "az"])
    np.savetxt(tmp_path / "acc.csv", table, delimiter=",", header="t,ax,ay,az", comments="")
    np.savetxt(tmp_path / "gyro_data.txt", np.column_stack([table[:, 0], sim.gyro]))
    cal = tmp_path / "imu.json"
    out = run(
        "imu",
        str(tmp_path / "acc.csv"),
        "--gyro",
        str(tmp_path / "gyro_data.txt"),
        "--gyro-unit",
        "rad/s",
        "--out",
        str(cal),
    )
    assert out.returncode == 0, out.stderr
    assert bc.ImuCalibration.from_json(cal).gyro.input_unit == "rad/s"
    args = ("apply", str(cal), str(tmp_path / "acc.csv"), "--gyro", str(tmp_path / "gyro_data.txt"))
    assert run(*args, "--gyro-unit", "rad/s").returncode == 0
    refused = run(*args, "--gyro-unit", "deg/s")
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "gyroscope columns are in deg/s, expected rad/s" in refused.stderr
