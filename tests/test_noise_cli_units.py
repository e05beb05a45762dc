"""``python -m beetlecal noise`` reads a still log in any unit and time unit and reports the same noise
in m/s^2 (and rad/s), or refuses datasheet figures for counts it cannot scale."""

from __future__ import annotations

import re

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.__main__ import main
from beetlecal.noise import simulate_noise

RATE, N, G = 200.0, 40_000, bc.STANDARD_GRAVITY


def _still_force(seed: int = 4) -> np.ndarray:
    """A still accelerometer (gravity on z) with white noise and a bias random walk, m/s^2."""
    noise = simulate_noise(N, RATE, white=3e-3, random_walk=2e-4, columns=3, seed=seed)
    return noise + np.array([0.3, -0.2, G])


def _write(path, table: np.ndarray, header: str, delimiter: str = ",") -> str:
    np.savetxt(path, table, delimiter=delimiter, header=header, comments="", fmt="%.17g")
    return str(path)


def _white_noise(out: str, sensor: str = "accelerometer") -> np.ndarray:
    """The white-noise line printed after ``sensor``'s header, as numbers."""
    block = out[out.index(f"\n{sensor} ") if not out.startswith(f"{sensor} ") else 0 :]  # its header line
    line = next(line for line in block.splitlines() if line.strip().startswith("white_noise_"))
    return np.array([float(v) for v in re.split(r"[:,]", line)[1:]])


def _run(capsys, *args: str) -> str:
    code = main(["noise", *args])
    out = capsys.readouterr()
    assert code == 0, out.err
    return out.out


def test_the_same_still_log_in_m_s2_g_and_ms_gives_the_same_noise(tmp_path, capsys) -> None:
    force = _still_force()
    t = np.arange(N) / RATE
    si = _write(tmp_path / "si.csv", np.column_stack([t, force]), "t,ax,ay,az")
    in_g = _write(tmp_path / "g.csv", np.column_stack([t * 1e3, force / G]), "t_ms ax ay az", delimiter=" ")
    reference = _white_noise(_run(capsys, si))
    assert reference == pytest.approx(3e-3 * 1e6 / G, rel=0.1)  # micro-g/sqrt(Hz)
    out = _run(capsys, in_g)
    assert "in g" in out and "as m/s^2" in out
    np.testing.assert_allclose(_white_noise(out), reference, rtol=1e-9)


def test_counts_need_a_calibration_and_give_the_same_noise_with_it(tmp_path, capsys) -> None:
    sim = bc.simulate_log(seed=2, unit="counts", offset_binary=True, holds=24, noise=0.01)
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, unit="counts")
    force = _still_force()
    t = np.arange(N) / RATE
    counts = _write(tmp_path / "counts.csv", np.column_stack([t, cal.params.forward(force)]), "t,ax,ay,az")
    si = _write(tmp_path / "si.csv", np.column_stack([t, force]), "t,ax,ay,az")
    cal_path = tmp_path / "cal.json"
    cal.to_json(str(cal_path))

    out = _run(capsys, counts)
    assert "no datasheet units for counts" in out and "white_noise_ug" not in out
    assert main(["noise", counts, "--yaml", str(tmp_path / "imu.yaml")]) == 2
    err = capsys.readouterr().err
    assert "--yaml" in err and "counts" in err and "--calibration" in err
    assert not (tmp_path / "imu.yaml").exists()

    calibrated = _white_noise(_run(capsys, counts, "--calibration", str(cal_path)))
    np.testing.assert_allclose(calibrated, _white_noise(_run(capsys, si)), rtol=1e-6)


def test_the_logs_own_gyro_columns_are_characterised_in_rad_s(tmp_path, capsys) -> None:
    force = _still_force()
    rates = simulate_noise(N, RATE, white=2e-4, columns=3, seed=9)
    t = np.arange(N) / RATE
    rad = _write(tmp_path / "imu.csv", np.column_stack([t, force, rates]), "t,ax,ay,az,gx,gy,gz")
    deg = _write(tmp_path / "deg.csv", np.column_stack([t, force, np.degrees(rates)]), "t,ax,ay,az,gx,gy,gz")
    out = _run(capsys, rad)
    assert "gyroscope" in out and "in rad/s" in out
    reference = _white_noise(out, "gyroscope")
    assert reference == pytest.approx(np.degrees(2e-4) * 60.0, rel=0.1)  # deg/sqrt(h)
    np.testing.assert_allclose(
        _white_noise(_run(capsys, deg, "--gyro-unit", "deg/s"), "gyroscope"), reference, rtol=1e-9
    )


def test_whole_numbered_gyro_data_are_counts_and_kept_out_of_the_yaml(tmp_path, capsys) -> None:
    force = _still_force()
    counts = np.round(simulate_noise(N, RATE, white=0.3, columns=3, seed=5) * 30.0) + 12.0
    t = np.arange(N) / RATE
    log = _write(tmp_path / "imu.csv", np.column_stack([t, force, counts]), "t,ax,ay,az,gx,gy,gz")
    out = _run(capsys, log)
    assert "in counts (whole numbers)" in out
    assert "white_noise_deg_per_sqrt_h" not in out and "white_noise_ug_per_sqrt_hz" in out
    assert main(["noise", log, "--yaml", str(tmp_path / "imu.yaml")]) == 2
    assert "the gyroscope data are in counts" in capsys.readouterr().err
    assert "white_noise_deg_per_sqrt_h" in _run(capsys, log, "--gyro-unit", "deg/s")


def test_a_gyroscope_only_log_is_characterised_as_the_gyroscope(tmp_path, capsys) -> None:
    """Sensor Logger's Gyroscope.csv (bare z, y, x): the gyroscope's noise alone, the same as of the
    same rates beside an accelerometer; no Kalibr yaml without the accelerometer."""
    force = _still_force()
    rates = simulate_noise(N, RATE, white=2e-4, columns=3, seed=9)
    t = np.arange(N) / RATE
    both = _write(tmp_path / "imu.csv", np.column_stack([t, force, rates]), "t,ax,ay,az,gx,gy,gz")
    alone = _write(tmp_path / "Gyroscope.csv", np.column_stack([t, t, rates[:, ::-1]]), "time,seconds_elapsed,z,y,x")
    out = _run(capsys, alone)
    assert "gyroscope" in out and "accelerometer" not in out
    np.testing.assert_allclose(_white_noise(out, "gyroscope"), _white_noise(_run(capsys, both), "gyroscope"))
    assert main(["noise", alone, "--yaml", str(tmp_path / "imu.yaml")]) == 2
    assert "with the gyroscope only" in capsys.readouterr().err


def test_a_moving_log_is_called_out_and_a_still_one_is_not(tmp_path, capsys) -> None:
    """Noise terms of a calibration session (holds and turns) are the motion's: the command says the
    log is not still. The still logs above, white noise and a random walk, pass quietly."""
    sim = bc.simulate_log(seed=3, holds=12)
    moving = _write(tmp_path / "moving.csv", np.column_stack([sim.time, sim.samples]), "t,ax,ay,az")
    assert main(["noise", moving]) == 0
    err = capsys.readouterr().err
    assert re.search(r"accelerometer: \d+% of the log's 1 s windows vary more than 10 times", err), err
    assert "not still" in err
    t = np.arange(N) / RATE
    for seed in (1, 2, 3):
        still = _write(tmp_path / f"still{seed}.csv", np.column_stack([t, _still_force(seed)]), "t,ax,ay,az")
        assert main(["noise", still]) == 0
        assert "not still" not in capsys.readouterr().err


def test_a_log_shorter_than_the_still_check_is_characterised(tmp_path, capsys) -> None:
    """Half a second of samples: the check for motion (1 s windows) has nothing to compare and is
    skipped, instead of failing on a detection setting (window_s) that noise does not have."""
    force = _still_force()[:100]
    path = _write(tmp_path / "short.csv", np.column_stack([np.arange(100) / RATE, force]), "t,ax,ay,az")
    out = _run(capsys, path, "--unit", "m/s^2")
    assert "100 samples at 200 Hz" in out and "white_noise_" in out


@pytest.mark.parametrize(
    ("names", "unit"),
    [
        (["gx (deg/s)", "gy (deg/s)", "gz (deg/s)"], "deg/s"),
        (["gyro_x_dps", "gyro_y_dps", "gyro_z_dps"], "deg/s"),
        (["gyr_x[rad/s]", "gyr_y[rad/s]", "gyr_z[rad/s]"], "rad/s"),
        (["wx_rads", "wy_rads", "wz_rads"], "rad/s"),
        (["gx", "gy", "gz"], None),
    ],
)
def test_a_gyro_unit_in_the_column_names_is_read_and_used(tmp_path, capsys, names, unit) -> None:
    """The unit the gyroscope's column names state is the log's gyro_unit, and noise converts by
    it: deg/s columns give the noise of the same rates logged in rad/s (they were read as rad/s,
    57x too loud). Names that state no unit leave it None (noise then assumes rad/s, and says so)."""
    force, rates = _still_force(), simulate_noise(N, RATE, white=2e-4, columns=3, seed=9)
    logged = np.degrees(rates) if unit == "deg/s" else rates
    path = _write(
        tmp_path / "log.csv",
        np.column_stack([np.arange(N) / RATE, force, logged]),
        ",".join(["t", "ax", "ay", "az", *names]),
    )
    log = bc.load_log(path)
    assert log.gyro_unit == unit and log.gyro is not None
    out = _run(capsys, path)
    how = "(from the column names)" if unit else "(assumed)"
    assert f"in {unit or 'rad/s'} {how}, as rad/s" in out
    reference = _run(
        capsys,
        _write(tmp_path / "rad.csv", np.column_stack([np.arange(N) / RATE, force, rates]), "t,ax,ay,az,gx,gy,gz"),
    )
    np.testing.assert_allclose(_white_noise(out, "gyroscope"), _white_noise(reference, "gyroscope"), rtol=1e-9)


def test_gyro_columns_naming_different_units_are_refused(tmp_path) -> None:
    table = np.column_stack([np.arange(N) / RATE, _still_force(), np.zeros((N, 3))])
    path = _write(tmp_path / "log.csv", table, "t,ax,ay,az,gx (deg/s),gy (rad/s),gz (deg/s)")
    with pytest.raises(ValueError, match=r"the gyroscope columns .* name different units \['deg/s', 'rad/s'\]"):
        bc.load_log(path)
