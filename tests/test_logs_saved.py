"""Saved calibrations: the JSON's whole schema is checked (a ValueError naming the key), units
round-trip, and apply refuses data of another unit."""

import json
import pathlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import beetlecal as bc


@pytest.fixture(scope="module")
def fitted():
    sim = bc.simulate_log(seed=21, unit="counts", offset_binary=True, holds=14)
    return sim, bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6)


def test_round_trip_keeps_units_intervals_and_diagnostics(tmp_path, fitted):
    _, cal = fitted
    d = json.loads(cal.to_json())
    assert d["format"] == "beetlecal.AccelCalibration/2"
    assert d["input_unit"] == "counts" and d["output_unit"] == "m/s^2"
    assert d["units"]["K_ax"] == "counts/(m/s^2)" and d["model"] == 6 and d["gauge"] == "preset"
    assert len(d["intervals"]["start"]) == len(cal.intervals) and d["verdict"] == cal.verdict
    path = tmp_path / "cal.json"
    cal.to_json(path)  # a pathlib.Path both ways
    back = bc.AccelCalibration.from_json(path)
    assert back == cal and back.input_unit == "counts"
    assert bc.AccelCalibration.from_json(str(path)) == cal
    assert bc.AccelCalibration.from_json(path.read_bytes()) == cal
    assert "counts/(m/s^2)" in repr(back)


def _with(cal, **changes):
    d = json.loads(cal.to_json())
    d.update(changes)
    return json.dumps(d)


@pytest.mark.parametrize(
    "change, key",
    [
        (dict(g="abc"), "g"),
        (dict(g=-5), "g"),
        (dict(model=4), "model"),
        (dict(model=9.0), "model"),
        (dict(gauge="bogus"), "gauge"),
        (dict(loss=None), "loss"),
        (dict(input_unit="furlongs"), "input_unit"),
        (dict(units={"K_ax": "m/s^2"}), "units"),
        (dict(nfev=True), "nfev"),
        (dict(flagged=[-1]), "flagged"),
        (dict(covariance=[[0.0] * 15] * 14), "covariance"),
        (dict(params={"K_ax": 1.0}), "params"),
        (dict(format="beetlecal.AccelCalibration/9"), "format"),
    ],
)
def test_a_bad_key_is_a_value_error_naming_it(fitted, change, key):
    _, cal = fitted
    with pytest.raises(ValueError, match=rf"^{key}"):
        bc.AccelCalibration.from_json(_with(cal, **change))


def test_a_units_block_claiming_another_unit_is_refused(fitted):
    _, cal = fitted
    d = json.loads(cal.to_json())
    d["units"] = {k: v.replace("counts", "pulses") for k, v in d["units"].items()}
    with pytest.raises(ValueError, match="^units: .*counts data"):
        bc.AccelCalibration.from_json(json.dumps(d))


def test_hostile_texts(fitted, tmp_path):
    _, cal = fitted
    cases = {
        "[1, 2, 3]": r"^source: got a JSON list",
        "{}": r"^format",
        "[" * 100_000 + "]" * 100_000: r"^source: got JSON nested 100000 levels",
        _with(cal, g=int("9" * 400)): r"^g: got ",
        _with(cal, params=None): r"^params",
        '{"format": "beetlecal.AccelCalibration/2"}': r"^params: missing",
        "{not json": r"^source: not valid JSON",
    }
    for text, match in cases.items():
        with pytest.raises(ValueError, match=match):
            bc.AccelCalibration.from_json(text)
    with pytest.raises(FileNotFoundError):
        bc.AccelCalibration.from_json(str(tmp_path / "no-such.json"))
    with pytest.raises(ValueError, match="is a directory"):
        bc.AccelCalibration.from_json(pathlib.Path(tmp_path))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    key=st.sampled_from(
        [
            "g",
            "model",
            "gauge",
            "loss",
            "noise",
            "nfev",
            "params",
            "std",
            "free",
            "history",
            "input_unit",
            "intervals",
            "residuals",
            "invariants",
        ]
    ),
    value=st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**30), 10**30),
        st.floats(allow_nan=True),
        st.text(max_size=5),
        st.lists(st.integers(), max_size=3),
        st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    ),
)
def test_any_value_is_read_or_refused_naming_its_key(fitted, key, value):
    _, cal = fitted
    text = _with(cal, **{key: value})
    try:
        back = bc.AccelCalibration.from_json(text)
    except ValueError as exc:
        assert str(exc).startswith(key), str(exc)
    else:
        assert isinstance(back, bc.AccelCalibration)


# ---- apply ----------------------------------------------------------------------------------------


def test_apply_takes_logdata_dataframes_and_time_columns(fitted):
    sim, cal = fitted
    force = cal.apply(sim.samples)
    lo, hi = sim.holds[1]
    assert np.allclose(np.linalg.norm(force[lo:hi].mean(axis=0)), sim.g, rtol=5e-3)  # model 6: no misalignment
    _, table = sim.table(["t", "ax", "ay", "az"])
    with_time = cal.apply(table)
    assert with_time.shape == (len(table), 4) and np.array_equal(with_time[:, 0], table[:, 0])
    np.testing.assert_array_equal(with_time[:, 1:], force)
    np.testing.assert_array_equal(cal.apply(sim.to_dataframe(["t", "az", "ay", "ax"])), force)
    log = bc.load_log(sim.to_dataframe(["t", "ax", "ay", "az"]))
    np.testing.assert_array_equal(cal.apply(log), force)


def test_apply_refuses_data_in_another_unit(fitted):
    """A counts calibration applied to m/s^2 data used to give |a| of a few m/s^2, silently."""
    _, cal = fitted
    other = bc.simulate_log(seed=22, holds=3, unit="m/s^2")
    with pytest.raises(ValueError, match=r"the log is in m/s\^2, expected counts"):
        cal.apply(bc.load_log(other.to_dataframe(["t", "ax", "ay", "az"])))
    with pytest.raises(ValueError, match=r"calibrated \|a\| has a median of .* for data in counts"):
        cal.apply(other.samples)
    assert cal.apply(other.samples, check=False).shape == other.samples.shape


def test_validate_leave_one_out_and_second_recording(fitted):
    sim, cal = fitted
    loo = bc.validate(cal, loo=True)
    assert loo.method == "leave-one-interval-out" and len(loo.residuals) == len(cal.intervals)
    assert loo.rms >= loo.fit_rms  # a prediction is never better than the fit on the same data
    second = bc.simulate_log(seed=23, holds=10, unit="counts", offset_binary=True, truth=sim.truth)
    report = bc.validate(cal, second.samples, rate_hz=second.rate_hz)
    assert report.method == "second recording" and report.rms < 5 * report.fit_rms
    assert "flagged" in str(report) and len(report.table().splitlines()) == len(report.residuals) + 1


def test_a_fit_through_every_interval_is_no_yardstick_and_cannot_leave_one_out():
    """Six faces for six parameters: the fit's own residual is 0, so "Nx the fit's own" printed infx,
    and leaving one interval out left five positions for six parameters (an internal "raw: got 5
    positions" error)."""
    sim = bc.simulate_log(seed=1, holds=6, directions=np.vstack([np.eye(3), -np.eye(3)]), still_s=0.0)
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6, seed=0)
    report = bc.validate(cal, sim.samples, rate_hz=sim.rate_hz)
    assert "passes through every interval" in str(report) and "inf" not in str(report).split("\n")[0]
    with pytest.raises(ValueError, match=r"^log: got 6 static intervals for 6 free parameters, expected more"):
        bc.validate(cal, loo=True)
