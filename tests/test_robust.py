"""Robust losses for the accelerometer (issue 14): the core's Levenberg-Marquardt on rows rescaled as
scipy.optimize.least_squares does, cross-checked against scipy on the independent model; corrupted
intervals down-weighted and flagged; no change without outliers; bad input named; the CLI flag."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import least_squares

import beetlecal as bc
from beetlecal import _core
from beetlecal.testing import reference

TRUTH = bc.PAPER_TRUE_PARAMS
LOSSES = ["huber", "soft_l1", "cauchy"]


def _static(seed=0, noise=10e-6, corrupt=()):
    """Static means of the paper's sensor at 45-degree positions, rows ``corrupt`` held in a wrong
    orientation (their output 1 % too large)."""
    raw = bc.simulate_static(TRUTH, bc.positions(45), noise=noise, seed=seed)
    raw[list(corrupt)] *= 1.01
    return raw


def _z(cal, truth=TRUTH, errors=None):
    """The rotation invariants' errors in units of the standard errors of ``errors`` (default: its own)."""
    std = (errors or cal).std_invariants
    free = np.isfinite(std) & (std > 0)
    return (cal.invariants[free] - truth.invariants()[free]) / std[free]


def _psi(loss, e, c):
    """scipy's rho'(z) and the curvature rho' + 2 rho'' z at z = (e / c)^2, written from its docs."""
    z = (e / c) ** 2
    if loss == "huber":
        d1, d2 = np.where(z <= 1, 1.0, z**-0.5), np.where(z <= 1, 0.0, -0.5 * z**-1.5)
    elif loss == "soft_l1":
        d1, d2 = (1 + z) ** -0.5, -0.5 * (1 + z) ** -1.5
    else:
        d1, d2 = 1 / (1 + z), -1 / (1 + z) ** 2
    return d1, np.maximum(d1 + 2 * d2 * z, np.finfo(float).eps)


# -- (a) the same optimum, cost and covariance as scipy on the independent model ------------------------------------


@pytest.mark.parametrize("loss", LOSSES)
def test_matches_scipy_least_squares(loss):
    raw = _static(seed=3, corrupt=(4, 19))
    scale = 2e-4  # m/s^2, about 2 sigma of the residuals: the outliers are far beyond it
    cal = bc.calibrate_accelerometer(raw, preset=TRUTH, robust=loss, robust_scale=scale, seed=0)
    assert cal.robust == loss and cal.robust_scale == scale
    basis = np.asarray(_core.gauge_basis("preset", []))
    theta0 = cal.preset.to_array()

    def fun(z):
        return reference.residuals(theta0 + basis @ z, raw, cal.g)

    start = np.linalg.lstsq(basis, TRUTH.to_array() - theta0, rcond=None)[0]
    ref = least_squares(
        fun, start, loss=loss, f_scale=scale, jac="3-point", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    x_scipy = theta0 + basis @ ref.x
    free = cal.free
    assert np.all(np.abs(cal.x[free] - x_scipy[free]) < 1e-4 * cal.std[free] + 1e-12 * np.abs(x_scipy[free]))
    assert cal.cost == pytest.approx(ref.cost, rel=1e-9)  # scipy's cost: 1/2 sum C^2 rho
    # The covariance: (J~^T J~)^+ of scipy's rescaled Jacobian times the loss's scatter sigma_psi^2.
    e = fun(ref.x)
    d1, curvature = _psi(loss, e, scale)
    n, p = len(e), basis.shape[1]
    sigma2 = n * np.sum((d1 * e) ** 2) / ((n - p) * np.sum(curvature))
    cov = sigma2 * basis @ np.linalg.pinv(ref.jac.T @ ref.jac) @ basis.T
    block = np.ix_(free, free)
    assert np.allclose(cal.covariance[block], cov[block], rtol=1e-4, atol=1e-6 * np.max(np.abs(cov)))
    assert cal.noise == pytest.approx(np.sqrt(sigma2) / cal.g, rel=1e-6)


def test_squares_are_unchanged_by_the_row_scaling():
    """For L2 the reported scatter is scipy's residual variance over n - p, as before."""
    raw = _static(seed=5)
    cal = bc.calibrate_accelerometer(raw, preset=TRUTH, seed=0)
    n, p = len(cal.residuals), cal.free_coordinates
    assert cal.robust is None and cal.robust_scale is None and cal.flagged == []
    assert cal.noise * cal.g == pytest.approx(np.sqrt(np.sum(cal.residuals**2) / (n - p)), rel=1e-12)


# -- (b) corrupted intervals: L2 dragged, robust recovers the truth and flags them ----------------------------------


@pytest.mark.parametrize("loss", LOSSES)
def test_static_outliers_are_flagged_and_down_weighted(loss):
    corrupt = (2, 11, 20)
    raw = _static(seed=1, corrupt=corrupt)
    l2 = bc.calibrate_accelerometer(raw, preset=TRUTH, seed=0)
    robust = bc.calibrate_accelerometer(raw, preset=TRUTH, robust=loss, seed=0)
    assert np.max(np.abs(_z(l2, errors=robust))) > 20  # dragged far beyond the robust fit's error bars
    assert np.all(np.abs(_z(robust)) < 4)
    assert robust.flagged == list(corrupt)
    # the default threshold: k times the residuals' robust scatter, which the outliers barely widen
    # (a monotone loss keeps some of their pull on 24 positions for 12 parameters), unlike L2's
    sigma = robust.robust_scale / _core.EFFICIENT_THRESHOLDS[loss]
    assert 0.5 < sigma / (10e-6 * robust.g) < 5
    assert sigma < 0.05 * l2.noise * l2.g
    assert robust.noise < 0.05 * l2.noise  # the loss's scatter sigma_psi, which sets the errors


def _corrupted_log(seed, bumps):
    """A simulated log whose holds ``bumps`` carry a constant offset (a knock that shifted the sensor
    in its mount, or a wrong orientation mean), and the intervals they fall in."""
    sim = bc.simulate_log(seed=seed, holds=30, noise=0.02)
    samples = sim.samples.copy()
    for hold in bumps:
        lo, hi = sim.holds[hold]
        up = samples[lo:hi].mean(axis=0)
        samples[lo:hi] += 0.08 * up / np.linalg.norm(up)  # m/s^2 along gravity: ~50 errors of a mean
    return sim, samples


def test_corrupted_log_intervals_are_flagged_by_index():
    bumps = (4, 13, 22)
    sim, samples = _corrupted_log(7, bumps)
    l2 = bc.calibrate_from_log(samples, sim.rate_hz, model=9, seed=0)
    robust = bc.calibrate_from_log(samples, sim.rate_hz, model=9, robust="huber", seed=0)
    iv = robust.intervals
    hit = sorted(
        {
            int(i)
            for hold in bumps
            for i in np.flatnonzero((iv.start < sim.holds[hold][1]) & (iv.stop > sim.holds[hold][0]))
        }
    )
    assert len(hit) == len(bumps)
    assert np.max(np.abs(_z(l2, sim.truth, errors=robust)[:9])) > 4
    assert np.all(np.abs(_z(robust, sim.truth)[:9]) < 4)
    assert robust.flagged == hit
    assert robust.robust == "huber" and "huber" in repr(robust)
    saved = bc.AccelCalibration.from_json(robust.to_json())
    assert saved == robust and saved.robust == "huber" and saved.robust_scale == robust.robust_scale


# -- (c) without outliers robust and L2 agree --------------------------------------------------------------------


@pytest.mark.parametrize("loss", LOSSES)
def test_without_outliers_robust_agrees_with_l2(loss):
    raw = _static(seed=11)
    l2 = bc.calibrate_accelerometer(raw, preset=TRUTH, seed=0)
    robust = bc.calibrate_accelerometer(raw, preset=TRUTH, robust=loss, seed=0)
    free = np.isfinite(l2.std_invariants)
    diff = (robust.invariants[free] - l2.invariants[free]) / l2.std_invariants[free]
    assert np.max(np.abs(diff)) < 0.5
    assert robust.std_invariants[free] == pytest.approx(l2.std_invariants[free], rel=0.5)
    assert robust.flagged == []


# -- (d) bad input names the argument ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"robust": "tukey"}, "robust"),
        ({"robust": "l2"}, "robust"),
        ({"robust": 1}, "robust"),
        ({"robust": "huber", "robust_scale": 0.0}, "robust_scale"),
        ({"robust": "huber", "robust_scale": -1e-3}, "robust_scale"),
        ({"robust": "huber", "robust_scale": float("nan")}, "robust_scale"),
        ({"robust": "huber", "robust_scale": float("inf")}, "robust_scale"),
        ({"robust_scale": 1e-3}, "robust_scale"),
        ({"robust": "huber", "loss": "l1"}, "robust"),
        ({"robust": "huber", "polish": False}, "robust"),
    ],
)
def test_bad_input_names_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: got "):
        bc.calibrate_accelerometer(_static(), preset=TRUTH, **kwargs)


def test_nan_data_and_the_core_refuse_too():
    raw = _static()
    raw[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"^raw: "):
        bc.calibrate_accelerometer(raw, preset=TRUTH, robust="huber")
    args = dict(
        g=9.80665, preset=None, loss="l2", procedure="joint", gauge="preset", fix=[], method="bsas", rounds=None
    )
    settings = bc.Bsas(max_iter=5)._settings
    for bad, name in [({"robust": "tukey"}, "robust"), ({"robust": "huber", "robust_scale": -1.0}, "robust_scale")]:
        with pytest.raises(ValueError, match=rf"^{name}: got "):
            _core.calibrate(_static(), {**args, "polish": True, **bad}, settings, 0, None)
    sim = bc.simulate_log(seed=2, holds=12)
    with pytest.raises(ValueError, match=r"^robust: got "):
        bc.calibrate_from_log(sim.samples, sim.rate_hz, model=6, robust="tukey")


# -- (e) the command line ----------------------------------------------------------------------------------------


def test_cli_robust_flag(tmp_path):
    sim, samples = _corrupted_log(7, (4, 13, 22))
    log = tmp_path / "log.csv"
    np.savetxt(log, np.column_stack([sim.time, samples]), delimiter=",", header="t,ax,ay,az", comments="")
    out_json = tmp_path / "cal.json"
    out = subprocess.run(
        [sys.executable, "-m", "beetlecal", "calibrate", str(log), "--model", "9", "--robust", "huber"]
        + ["--out", str(out_json)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "robust='huber'" in out.stdout and "disagree with the fit" in out.stdout
    saved = json.loads(out_json.read_text())
    assert saved["robust"] == "huber" and len(saved["flagged"]) == 3 and saved["robust_scale"] > 0
    bad = subprocess.run(
        [sys.executable, "-m", "beetlecal", "calibrate", str(log), "--robust", "tukey"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode != 0 and "--robust" in bad.stderr


def test_old_files_without_the_loss_still_load():
    cal = bc.calibrate_accelerometer(_static(), preset=TRUTH, seed=0)
    d = json.loads(cal.to_json())
    del d["robust"], d["robust_scale"]
    assert bc.AccelCalibration.from_json(json.dumps(d)) == cal
    d["robust"] = "tukey"
    with pytest.raises(ValueError, match=r"^robust: "):
        bc.AccelCalibration.from_json(json.dumps(d))
