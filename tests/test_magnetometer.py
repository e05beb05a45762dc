"""Magnetometer calibration: against an independent scipy reference, its error bars against the
Cramer-Rao bound and the truth, the coverage balance, and its refusals."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from beetlecal import (
    MagCalibration,
    calibrate_magnetometer,
    magnetometer_cramer_rao,
    simulate_magnetometer,
)
from beetlecal.testing import magnetometer_reference as reference

F = 50.0
CASES = [("hard", F), ("hard", None), ("diagonal", F), ("diagonal", None), ("ellipsoid", F), ("ellipsoid", None)]


def _sim(model: str, **kw):
    soft = np.array([[1.08, 0.04, -0.03], [0.04, 0.93, 0.02], [-0.03, 0.02, 1.01]])
    if model == "hard":
        soft = np.eye(3)
    elif model == "diagonal":
        soft = np.diag(np.diag(soft))
    return simulate_magnetometer(soft_iron=soft, **kw)


def _truth(sim, field):
    theta = sim.theta.copy()
    if field is None:  # unit sphere: W scaled by 1/F
        theta[3:12] /= F
    return theta


@pytest.mark.parametrize("model,field", CASES)
def test_same_answer_as_the_scipy_reference(model, field):
    sim = _sim(model, n=3000, seed=1)
    cal = calibrate_magnetometer(sim.mag, model=model, field=field)
    ref = reference.calibrate(sim.mag, model=model, field=field)
    free = np.isfinite(cal.std)
    assert np.array_equal(free, np.isfinite(ref["std"]))
    assert np.all(np.abs(cal.x - ref["theta"])[free] <= 0.05 * cal.std[free])
    np.testing.assert_allclose(cal.std[free], ref["std"][free], rtol=1e-3)
    assert cal.sigma == pytest.approx(ref["sigma"], rel=1e-6)


def test_the_tie_matches_the_reference_and_sees_the_rotation():
    rot = np.array([[1, -0.05, 0.03], [0.05, 1, -0.04], [-0.03, 0.04, 1]])  # ~3 degrees
    soft = rot @ np.array([[1.08, 0.04, -0.03], [0.04, 0.93, 0.02], [-0.03, 0.02, 1.01]])
    sim = simulate_magnetometer(n=3000, soft_iron=soft, seed=2)
    cal = calibrate_magnetometer(sim.mag, model="full", field=F, accel=sim.accel, acc=sim.acc)
    assert cal.gauge == "frame tied to the accelerometer through the dip angle"
    assert cal.tied and cal.dip_deg == pytest.approx(60.0, abs=0.1)
    assert np.all(np.abs(cal.x - sim.theta) <= 4 * cal.std)
    up = sim.acc / np.linalg.norm(sim.acc, axis=1, keepdims=True)
    ref = reference.calibrate(sim.mag, model="full", field=F, up=up)
    assert np.all(np.abs(cal.x - ref["theta"]) <= 0.05 * cal.std)
    sym = calibrate_magnetometer(sim.mag, model="ellipsoid", field=F)
    assert sym.gauge == "symmetric soft iron: frame rotation unobservable"
    assert sym.soft_iron[0, 1] == sym.soft_iron[1, 0]


def _monte_carlo(model, field, runs=200, n=2000):
    errors, stds, bounds = [], [], []
    for seed in range(runs):
        sim = _sim(model, n=n, noise=0.2, motion="uniform", seed=1000 + seed)
        cal = calibrate_magnetometer(sim.mag, model=model, field=field)
        truth = _truth(sim, field)
        errors.append(cal.x - truth)
        stds.append(cal.std)
        if seed < 20:
            bounds.append(np.diag(magnetometer_cramer_rao(sim.mag, truth, model=model, field=field, noise=0.2)))
    free = np.isfinite(stds[0])
    return np.array(errors)[:, free], np.array(stds)[:, free], np.mean(bounds, axis=0)[free]


@pytest.mark.parametrize("model,field", [("hard", F), ("diagonal", F), ("ellipsoid", F), ("ellipsoid", None)])
def test_monte_carlo_rmse_is_at_the_cramer_rao_bound_and_the_error_bars_cover(model, field):
    errors, stds, bound = _monte_carlo(model, field)
    ratio = np.sqrt(np.mean(errors**2, axis=0) / bound)
    overall = float(np.sqrt(np.mean(ratio**2)))
    assert 0.9 <= overall <= 1.1, ratio
    assert np.all(ratio <= 1.25), ratio
    inside = np.mean(np.abs(errors) <= 1.96 * stds)
    assert 0.93 <= inside <= 0.97, inside


def test_a_five_times_oversampled_orientation_leaves_the_balanced_answer_unbiased():
    errors, piled_weight = [], []
    for seed in range(60):
        sim = _sim("ellipsoid", n=3000, motion="uniform", seed=500 + seed)
        d = sim.up  # pile up the samples whose "up" is within 40 degrees of +z: 5 copies' worth
        cap = np.flatnonzero(d[:, 2] > np.cos(np.radians(40)))
        extra = simulate_magnetometer(n=4 * cap.size, motion="uniform", seed=9000 + seed)
        keep = extra.up[:, 2] > np.cos(np.radians(40))
        mag = np.vstack([sim.mag, extra.mag[keep]])
        cal = calibrate_magnetometer(mag, model="ellipsoid", field=F, balance=True)
        errors.append(cal.x[:12] - sim.theta[:12])
        piled_weight.append(cal.weights[-keep.sum() :].sum() / cal.weights.sum())
    errors = np.array(errors)
    se = errors.std(axis=0, ddof=1) / np.sqrt(len(errors))
    ok = se > 0
    assert np.all(np.abs(errors.mean(axis=0))[ok] <= 3.5 * se[ok])
    # The pile-up (about 5/9 of the samples) weighs no more than the cells it occupies.
    assert np.mean(piled_weight) < 0.35


def test_a_robust_loss_flags_a_disturbed_segment_and_is_not_dragged():
    sim = _sim("ellipsoid", n=4000, seed=3)
    mag = sim.mag.copy()
    mag[1500:1700] += [12.0, -6.0, 0.0]  # a local disturbance while passing a steel desk
    l2 = calibrate_magnetometer(mag, field=F)
    cauchy = calibrate_magnetometer(mag, field=F, loss="cauchy")
    huber = calibrate_magnetometer(mag, field=F, loss="huber")
    err = lambda c: np.linalg.norm(c.hard_iron - sim.theta[:3])
    assert err(cauchy) < err(l2) / 5 and err(huber) < err(l2) / 2
    inside = np.zeros(4000, bool)
    inside[1500:1700] = True
    # Where the offset is across the field |h| hardly changes: most, not all, of the run is flagged.
    assert cauchy.flagged[inside].mean() > 0.5 and cauchy.flagged[~inside].mean() < 0.005
    longest = max(cauchy.segments, key=lambda s: s[1] - s[0])
    assert 1500 <= longest[0] < longest[1] <= 1700
    assert l2.flagged.sum() > 0  # flagged even when the loss is l2: never silently
    i = np.arange(4000)
    excluded = calibrate_magnetometer(mag, field=F, exclude=(i >= 1500) & (i < 1700))
    assert err(excluded) < err(l2) / 5


def test_apply_serialisation_and_printout(tmp_path):
    sim = _sim("ellipsoid", n=2000, seed=4)
    cal = calibrate_magnetometer(sim.mag, field=F)
    h = cal.apply(sim.mag)
    assert np.sqrt(np.mean((np.linalg.norm(h, axis=1) - F) ** 2)) < 0.3
    again = MagCalibration.from_json(cal.to_json())
    assert again == cal and pickle.loads(pickle.dumps(cal)) == cal
    cal.to_json(tmp_path / "mag.json")
    assert MagCalibration.from_json(tmp_path / "mag.json") == cal  # a pathlib.Path reads back
    np.testing.assert_array_equal(again.apply(sim.mag), h)
    with pytest.raises(AttributeError):
        cal.model = "hard"  # type: ignore[misc]
    with pytest.raises(ValueError):
        cal.x[0] = 1.0
    text = str(cal)
    assert "gauge: symmetric soft iron" in text and "W_xy" in text and "cos_dip" not in text
    assert '"format": "beetlecal.MagCalibration/1"' in cal.to_json()


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"motion": "planar"}, r"^mag: got motion within a plane"),
        ({"motion": "single"}, r"^mag: got samples of a single orientation"),
        ({"n": 60}, r"^mag: got 60 samples, expected at least 90"),
    ],
)
def test_degenerate_motion_is_refused_naming_what_to_record(kwargs, match):
    sim = _sim("ellipsoid", seed=5, **kwargs)
    with pytest.raises(ValueError, match=match):
        calibrate_magnetometer(sim.mag)


def test_saturated_axes_and_an_implausible_field_are_refused():
    sim = _sim("ellipsoid", n=2000, seed=6)
    clipped = sim.mag.copy()
    clipped[:, 2] = np.minimum(clipped[:, 2], 40.0)
    with pytest.raises(ValueError, match=r"^mag\[:, 2\]: got .* pinned at 40"):
        calibrate_magnetometer(clipped)
    with pytest.raises(ValueError, match=r"^field: got 50000"):
        calibrate_magnetometer(sim.mag, model="hard", field=50_000.0)
    with pytest.raises(ValueError, match=r"^field: got -1"):
        calibrate_magnetometer(sim.mag, field=-1.0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"model": "sphere"}, r"^model: got 'sphere'"),
        ({"loss": "l1"}, r"^loss: got 'l1'"),
        ({"model": "full"}, r"^model: got \"full\" without the accelerometer"),
        ({"accel": np.r_[np.ones(3), np.zeros(12)]}, r"^accel: got an accelerometer calibration and no acc"),
        ({"exclude": np.zeros(5, bool)}, r"^exclude: got an array of shape \(5,\)"),
    ],
)
def test_bad_arguments_name_themselves(kwargs, match):
    sim = _sim("ellipsoid", n=500, seed=7)
    with pytest.raises(ValueError, match=match):
        calibrate_magnetometer(sim.mag, **kwargs)


def test_non_finite_samples_are_named():
    sim = _sim("ellipsoid", n=500, seed=8)
    mag = sim.mag.copy()
    mag[17, 1] = np.nan
    with pytest.raises(ValueError, match=r"^mag"):
        calibrate_magnetometer(mag)


def test_plot_draws_the_raw_ellipsoid_the_calibrated_sphere_and_the_coverage():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from beetlecal import plot

    sim = _sim("ellipsoid", n=1500, seed=9)
    cal = calibrate_magnetometer(sim.mag, field=F)
    fig = plot.magnetometer(cal, sim.mag)
    raw_ax, cal_ax, cov_ax = fig.axes[:3]
    drawn = {line.get_label(): np.asarray(line.get_xydata()) for line in raw_ax.lines + cal_ax.lines}
    np.testing.assert_allclose(drawn["raw"], sim.mag[:, :2])
    np.testing.assert_allclose(drawn["calibrated"], cal.apply(sim.mag)[:, :2])
    # The circle |h| = F, and the raw points the fit maps onto it: the ellipsoid's section.
    assert np.allclose(np.hypot(*drawn["sphere"].T), F)
    circle = np.column_stack([drawn["sphere"], np.zeros(len(drawn["sphere"]))])
    section = np.linalg.solve(cal.soft_iron, circle.T).T + cal.hard_iron
    np.testing.assert_allclose(drawn["fitted ellipsoid"], section[:, :2])
    assert cov_ax.images[0].get_array().shape == cal.coverage.counts.shape
    assert "visited" in cov_ax.get_title()


def _cap(soft, degrees, n, seed):
    """Samples whose field direction lies within ``degrees`` of +x (a narrow motion)."""
    sim = simulate_magnetometer(12 * n, motion="uniform", soft_iron=soft, seed=seed)
    h = (sim.mag - sim.theta[:3]) @ np.asarray(soft).T
    keep = h[:, 0] / np.linalg.norm(h, axis=1) > np.cos(np.radians(degrees))
    return sim, sim.mag[keep][:n]


def test_narrow_motion_is_reduced_with_a_warning_or_refused():
    sim, mag = _cap(np.eye(3), 40, 2000, 10)
    cal = calibrate_magnetometer(mag, field=F)
    assert (cal.requested_model, cal.model) == ("ellipsoid", "hard")
    assert "W_xy, W_xz, W_yz held at 0" in cal.warnings[0] and "warning: model" in str(cal)
    assert np.all(np.abs(cal.hard_iron - sim.theta[:3]) <= 4 * cal.std[:3])
    soft = np.array([[1.08, 0.04, -0.03], [0.04, 0.93, 0.02], [-0.03, 0.02, 1.01]])
    _, mag = _cap(soft, 40, 2000, 11)
    with pytest.raises(ValueError, match=r"^mag: got motion too narrow .* so what it held matters"):
        calibrate_magnetometer(mag, field=F)


def test_the_memory_layout_of_the_samples_does_not_matter():
    sim = _sim("ellipsoid", n=2000, seed=12)
    c_order = calibrate_magnetometer(np.ascontiguousarray(sim.mag), field=F)
    fortran = calibrate_magnetometer(np.asfortranarray(sim.mag), field=F)
    strided = calibrate_magnetometer(np.repeat(sim.mag, 2, axis=1)[:, ::2], field=F)
    np.testing.assert_array_equal(c_order.x, fortran.x)
    np.testing.assert_array_equal(c_order.x, strided.x)


ROTATED = np.array([[1, -0.05, 0.03], [0.05, 1, -0.04], [-0.03, 0.04, 1]]) @ np.array(
    [[1.08, 0.04, -0.03], [0.04, 0.93, 0.02], [-0.03, 0.02, 1.01]]
)


def test_monte_carlo_of_the_tied_full_model_is_at_its_cramer_rao_bound_and_covers():
    errors, stds, bounds = [], [], []
    for seed in range(200):
        sim = simulate_magnetometer(n=2000, soft_iron=ROTATED, motion="uniform", seed=3000 + seed)
        cal = calibrate_magnetometer(sim.mag, model="full", field=F, accel=sim.accel, acc=sim.acc)
        errors.append(cal.x - sim.theta)
        stds.append(cal.std)
        if seed < 20:
            # The dip residual's information: the accelerometer's 0.02 m/s^2 per axis over g.
            crlb = magnetometer_cramer_rao(
                sim.mag, sim.theta, model="full", field=F, noise=0.2, up=sim.up, up_noise=0.02 / 9.80665
            )
            bounds.append(np.diag(crlb))
    errors, stds = np.array(errors), np.array(stds)
    ratio = np.sqrt(np.mean(errors**2, axis=0) / np.mean(bounds, axis=0))
    overall = float(np.sqrt(np.mean(ratio**2)))
    assert 0.9 <= overall <= 1.1, ratio
    assert np.all(ratio <= 1.25), ratio
    inside = np.mean(np.abs(errors) <= 1.96 * stds)
    assert 0.93 <= inside <= 0.97, inside
    # Without the dip residuals the bound is far weaker: the tie is what the estimate stands on.
    untied = magnetometer_cramer_rao(sim.mag, sim.theta, model="ellipsoid", field=F, noise=0.2)
    assert np.mean(bounds, axis=0)[12] > 0 and untied[12, 12] == 0


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_robust_error_bars_cover_the_truth_among_outliers(loss):
    errors, stds = [], []
    for seed in range(200):
        sim = _sim("ellipsoid", n=2000, motion="uniform", seed=4000 + seed)
        rng = np.random.default_rng(seed)
        mag = sim.mag.copy()
        bad = rng.random(len(mag)) < 0.05  # 5 % of the samples kicked by ~15 noise sigmas
        mag[bad] += rng.normal(0.0, 3.0, (int(bad.sum()), 3))
        cal = calibrate_magnetometer(mag, field=F, loss=loss)
        errors.append((cal.x - sim.theta)[:12])
        stds.append(cal.std[:12])
    errors, stds = np.array(errors), np.array(stds)
    inside = np.mean(np.abs(errors) <= 1.96 * stds)
    assert 0.93 <= inside <= 0.97, inside
    # The sandwich's standard errors are the spread of the estimates, parameter by parameter.
    spread = np.sqrt(np.mean(errors**2, axis=0)) / np.mean(stds, axis=0)
    assert np.all((0.8 <= spread) & (spread <= 1.2)), spread
