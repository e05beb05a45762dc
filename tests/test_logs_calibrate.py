"""calibrate_from_log over the classes of logs: offsets, units, designs that determine only part
of the model, error bars that cover the truth under interval-level disturbances."""

import warnings

import numpy as np
import pytest

import beetlecal as bc


def _z(cal, truth, k=9):
    return (cal.invariants[:k] - truth.invariants()[:k]) / cal.std_invariants[:k]


def test_offset_binary_counts_calibrate():
    """Every raw mean lies within a few degrees of every other around a 32768 offset: the 5-degree
    clustering of raw directions found 2 orientations and refused the log."""
    sim = bc.simulate_log(seed=1, unit="counts", offset_binary=True, holds=30)
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=9)
    assert cal.intervals.orientations >= 25
    assert cal.input_unit == "counts"
    assert np.all(np.abs(_z(cal, sim.truth)) < 5)


@pytest.mark.parametrize("unit", ["g", "mg", "m/s^2"])
def test_the_data_unit_is_recorded(unit):
    sim = bc.simulate_log(seed=2, unit=unit, holds=12)
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6)
    assert cal.input_unit == unit
    assert unit in repr(cal) and f"{unit}" in cal.to_json()


def test_an_under_determined_design_fits_what_it_determines():
    ups = np.vstack([np.eye(3), -np.eye(3), [[1.0, 1.0, 1.0]]])
    sim = bc.simulate_log(seed=3, holds=7, directions=ups)
    with pytest.warns(UserWarning, match=r"model=15 is not determined.*fitted model 6.*held S_axz.*K2_az"):
        cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=15)
    assert cal.model == 6 and cal.requested_model == 15
    assert "K2_ax" in cal.held and "S_axz" in cal.held
    held = np.isin(bc.AccelParams.NAMES, cal.held)
    assert np.all(np.isnan(cal.std[held])) and np.all(np.isfinite(cal.std[~held]))
    z = (cal.x[:6] - sim.truth.to_array()[:6]) / cal.std[:6]
    assert np.all(np.abs(z) < 6)


def test_nothing_determined_is_refused_saying_what_to_record():
    sim = bc.simulate_log(seed=4, holds=3, directions=np.eye(3))
    with pytest.raises(ValueError, match=r"determines no calibration.*record \d+ or more further orientations"):
        bc.calibrate_from_log(sim.samples, sim.rate_hz, model=9)


def test_quantised_log_below_one_count_has_the_quantisation_floor():
    sim = bc.simulate_log(seed=5, unit="counts", counts_per_g=256.0, noise=0.002, holds=20)
    assert np.all(sim.samples == np.round(sim.samples))
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6)
    floor = (1 / np.sqrt(12)) / np.abs(cal.x[:3]).max() / cal.g / np.sqrt(cal.intervals.counts.max())
    assert cal.noise_within >= floor * 0.999
    assert np.all(np.isfinite(cal.std[:6]))


def test_a_disturbed_interval_is_flagged_by_index():
    sim = bc.simulate_log(seed=6, holds=25, noise=0.01)
    x = sim.samples.copy()
    lo, hi = sim.holds[10]
    x[lo:hi] += 1.0 * sim.truth.scale  # the hand pressed on the sensor (1 m/s^2) during one hold
    cal = bc.calibrate_from_log(x, sim.rate_hz, model=9)
    hit = [i for i in cal.flagged if cal.intervals.start[i] < hi and cal.intervals.stop[i] > lo]
    assert hit, (cal.flagged, cal.verdict)
    assert "disagree" in cal.verdict


def test_error_bars_cover_the_truth_under_interval_level_disturbances():
    """Bias random walk and hand wobble: the white noise inside the intervals understates the
    scatter of their means several times; the reported errors must cover at ~68 %."""
    inside, honest = [], []
    for seed in range(20):
        sim = bc.simulate_log(
            seed=100 + seed, holds=30, rate_hz=50.0, hold_s=(2.0, 4.0), still_s=3.0, wobble=0.03, bias_walk=0.002
        )
        cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=9)
        z = _z(cal, sim.truth_over_holds)
        honest.append(np.abs(z) < 1)
        inside.append(np.abs(z * cal.noise / cal.noise_within) < 1)  # errors from the white noise alone
        assert cal.chi2_dof > 2 and "scatter between intervals" in cal.verdict
    coverage = float(np.mean(honest))
    assert 0.55 <= coverage <= 0.80, coverage
    assert np.mean(inside) < 0.4  # what the old error bars gave


def test_clean_logs_say_good():
    sim = bc.simulate_log(seed=7, holds=25)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=9)
    assert cal.verdict.startswith("good") and 0.4 < cal.chi2_dof < 2.5


# ---- every reformatting of one recording gives the same calibration ------------------------------


def _physical(cal, per_unit=1.0, offset=0.0):
    """The calibration in m/s^2 terms: K over the unit's scale, the offset taken out of b."""
    x = cal.x.copy()
    x[:3] /= per_unit
    x[3:6] -= offset / cal.x[:3]
    return x[:12]


def test_every_reformatting_gives_the_same_calibration(tmp_path):
    sim = bc.simulate_log(seed=8, holds=14)
    names, table = sim.table(["t", "ax", "ay", "az"])
    reference = bc.calibrate_from_log(bc.load_log(sim.to_dataframe(names)), model=9, seed=0)
    variants = {}
    for label, kw in {
        "csv": {},
        "tsv": {"delimiter": "\t"},
        "space": {"delimiter": " ", "header": "none"},
        "comment": {"header": "comment"},
        "semicolon": {"delimiter": ";", "decimal": ","},
        "reordered": {"order": ["az", "ax", "t", "ay"]},
    }.items():
        path = tmp_path / f"{label}.txt"
        sim.to_text(path, **{"order": names, **kw})
        variants[label] = (bc.load_log(path), 1.0, 0.0)
    for unit, scale in (("ms", 1e3), ("us", 1e6), ("ns", 1e9)):
        path = tmp_path / f"t_{unit}.csv"
        rows = np.column_stack([np.round(table[:, 0] * scale), table[:, 1:]])
        path.write_text(f"t_{unit},ax,ay,az\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows))
        variants[unit] = (bc.load_log(path), 1.0, 0.0)
    for unit, per, offset in (("g", 1 / 9.80665, 0.0), ("counts", 1000.0, 32768.0)):
        frame = sim.to_dataframe(names)
        frame[["ax", "ay", "az"]] = frame[["ax", "ay", "az"]] * per + offset
        variants[unit] = (bc.load_log(frame, unit=unit), per, offset)
    want = _physical(reference)
    for label, (log, per, offset) in variants.items():
        cal = bc.calibrate_from_log(log, model=9, seed=0)
        np.testing.assert_array_equal(cal.intervals.start, reference.intervals.start, err_msg=label)
        got = _physical(cal, per, offset)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max(), err_msg=label)


def test_arguments_issue_19_found():
    sim = bc.simulate_log(seed=9, holds=12)
    with pytest.raises(ValueError, match=r"^g: got 0(\.0)?,"):
        bc.calibrate_from_log(sim.samples, sim.rate_hz, g=0)
    with pytest.raises(ValueError, match=r"^model: got 9.0"):
        bc.calibrate_from_log(sim.samples, sim.rate_hz, model=9.0)
    with pytest.raises(ValueError, match=r"^min_duration_s: got 1e\+307"):  # named, not an overflow
        bc.calibrate_from_log(sim.samples, sim.rate_hz, detect={"min_duration_s": 1e307})
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=9, fix="K_ax")  # one name, not its letters
    assert "K_ax" in cal.held and "K_ay" not in cal.held


def test_error_bars_include_the_held_misalignment():
    """Model 6 holds the misalignment at the preset (zero); the sensor's own (the simulator's, up to
    3 mrad a term) biases scale and bias by more than the residuals show. Without its effect in the
    errors, 42 % of these fell within one sigma, the worst 12.7 sigma (now 80 %, 2.4)."""
    z = []
    for seed in range(1, 21):
        sim = bc.simulate_log(seed=seed, holds=8, noise=0.02)
        cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6, seed=0)
        assert "held misalignment" in cal.verdict
        truth = sim.truth_over_holds
        z.append(np.r_[(cal.x[:3] - truth.scale) / cal.std[:3], (cal.x[3:6] - truth.bias) / cal.std[3:6]])
    z = np.abs(np.concatenate(z))
    assert np.mean(z < 1) >= 0.68 and z.max() < 4, (np.mean(z < 1), z.max())


def test_the_held_misalignment_costs_little_at_the_six_faces():
    """At the axis-aligned faces a misalignment moves |a| only at second order: its errors barely grow."""
    import beetlecal.calibrate as calibrate

    sim = bc.simulate_log(seed=3, holds=6, directions=np.vstack([np.eye(3), -np.eye(3)]))
    cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6, seed=0)
    shifted = calibrate._held_misalignment_presets(cal.preset)
    assert len(shifted) == 3
    for p in shifted:
        assert p.symmetric_misalignment.sum() - cal.preset.symmetric_misalignment.sum() == pytest.approx(
            calibrate.HELD_MISALIGNMENT_STD
        )
    bare = bc.calibrate_accelerometer(cal.intervals.means, fix=list(calibrate.MODELS[6]["fix"]), seed=0)
    ratio = cal.std[:6] / (bare.std[:6] * cal.noise / bare.noise)
    assert np.all(ratio < 1.02) and np.all(ratio >= 1.0), ratio


def test_as_many_intervals_as_parameters_get_the_white_noise_not_zero():
    """Six faces, six parameters: the fit passes through the six means, so their scatter is not
    measurable (it was taken as zero, and every error bar with it: imucal's six-faces log reported
    K +- 0). The white noise within the intervals sets the errors, and the verdict says the fit is
    unchecked."""
    z = []
    for seed in range(1, 21):
        sim = bc.simulate_log(seed=seed, holds=6, directions=np.vstack([np.eye(3), -np.eye(3)]), still_s=0.0)
        cal = bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6, seed=0)
        assert len(cal.intervals) == 6 and cal.verdict.startswith("unchecked")
        assert np.isnan(cal.chi2_dof) and np.isnan(cal.noise_between) and cal.noise == cal.noise_within
        assert "not measurable between intervals" in repr(cal)
        truth = sim.truth_over_holds
        z.append(np.r_[(cal.x[:3] - truth.scale) / cal.std[:3], (cal.x[3:6] - truth.bias) / cal.std[3:6]])
    z = np.abs(np.concatenate(z))
    assert 0.5 <= np.mean(z < 1) <= 0.85 and z.max() < 4.5, (np.mean(z < 1), z.max())
