"""plot.allan draws what it says; ``python -m beetlecal noise`` writes the report, the yaml and the figure."""

from __future__ import annotations

import os

import numpy as np
import pytest

from beetlecal.__main__ import main
from beetlecal.noise import NOISE_TERMS, allan_deviation, noise_parameters, simulate_noise

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "ros-imu-sessions", "data2")


def _six_axes() -> tuple:
    y = simulate_noise(40_000, 100.0, white=1e-3, bias_instability=1e-4, random_walk=1e-5, columns=6, seed=3)
    dev = allan_deviation(y, 100.0)
    return dev, noise_parameters(dev)


def test_allan_draws_one_panel_per_sensor_with_bands_fit_and_labelled_terms() -> None:
    from beetlecal import plot

    dev, params = _six_axes()
    fig = plot.allan(dev, params, unit="rad/s")
    axes = fig.axes
    assert [a.get_title() for a in axes] == ["accelerometer", "gyroscope"]
    for a, cols in zip(axes, [(0, 1, 2), (3, 4, 5)], strict=False):
        assert len(a.collections) == 3  # one confidence band per column
        band = a.collections[0].get_paths()[0].vertices
        assert np.isclose(band[:, 1].max(), dev.ci_high[:, cols[0]].max())
        lines = {ln.get_label(): ln for ln in a.get_lines()}
        np.testing.assert_allclose(lines["x"].get_ydata(), dev.adev[:, cols[0]])
        dashed = [ln for ln in a.get_lines() if ln.get_linestyle() == "--"]
        assert len(dashed) == 3
        np.testing.assert_allclose(dashed[0].get_ydata(), params.model_adev()[:, cols[0]])
        labels = {t.get_text() for t in a.texts}
        slopes = ["-1", "-1/2", "0", "+1/2", "+1"]
        terms = zip(NOISE_TERMS, slopes, params.values[cols[0]], strict=False)
        active = [f"{s} {lab}" for (_, s, _), lab, v in terms if v > 0]
        assert "N -1/2" in labels and set(active) <= labels
        assert a.get_xscale() == "log" and a.get_yscale() == "log"
    matplotlib.pyplot.close(fig)


def test_allan_without_parameters_draws_only_the_deviation() -> None:
    from beetlecal import plot

    dev = allan_deviation(np.random.default_rng(0).normal(size=(5000, 2)), 10.0)
    fig = plot.allan(dev)
    (a,) = fig.axes
    assert len(a.get_lines()) == 2 and not a.texts
    matplotlib.pyplot.close(fig)


def _still_log(path, white: float, walk: float, seed: int) -> str:
    rate, n = 100.0, 60_000
    y = simulate_noise(n, rate, white=white, random_walk=walk, columns=3, seed=seed)
    t = np.arange(n) / rate
    np.savetxt(path, np.column_stack([t, y]), delimiter=",", header="t,x,y,z", comments="", fmt="%.12g")
    return str(path)


def test_cli_noise_writes_the_report_yaml_and_figure(tmp_path, capsys) -> None:
    acc = _still_log(tmp_path / "acc.csv", white=2e-3, walk=1e-4, seed=1)
    gyro = _still_log(tmp_path / "gyro.csv", white=1e-4, walk=1e-6, seed=2)
    yaml, png = tmp_path / "imu.yaml", tmp_path / "adev.png"
    # The simulated accelerometer has no gravity in it, so its unit must be declared.
    code = main(["noise", acc, "--unit", "m/s^2", "--gyro", gyro, "--yaml", str(yaml), "--plot", str(png)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "white_noise_ug_per_sqrt_hz" in out and "white_noise_deg_per_sqrt_h" in out
    values = dict(line.split(": ") for line in yaml.read_text().splitlines())
    assert list(values) == [
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "update_rate",
    ]
    assert float(values["accelerometer_noise_density"]) == pytest.approx(2e-3, rel=0.05)
    assert float(values["gyroscope_noise_density"]) == pytest.approx(1e-4, rel=0.05)
    assert float(values["update_rate"]) == 100.0
    assert (tmp_path / "adev_accelerometer.png").stat().st_size > 0
    assert (tmp_path / "adev_gyroscope.png").stat().st_size > 0


@pytest.mark.skipif(not os.path.isdir(DATA), reason="the shared real logs (../shared/data) are not present")
def test_cli_noise_refuses_a_kalibr_yaml_without_a_white_noise(tmp_path, capsys) -> None:
    # data2 is turned by hand, not still: the gyroscope's motion hides its white noise entirely.
    code = main(
        [
            "noise",
            os.path.join(DATA, "acc_data.txt"),
            "--gyro",
            os.path.join(DATA, "gyro_data.txt"),
            "--yaml",
            str(tmp_path / "imu.yaml"),
        ]
    )
    assert code == 2
    assert "gyroscope_noise_density: got 0.0" in capsys.readouterr().err


def test_cli_noise_reports_a_bad_log_as_an_error(tmp_path, capsys) -> None:
    bad = tmp_path / "still.csv"
    bad.write_text("t,ax,ay,az\n" + "".join(f"{i / 100},0,0,9.8\n" for i in range(200)))
    assert main(["noise", str(bad)]) == 2
    assert "x[:, 0]: got a constant signal" in capsys.readouterr().err
