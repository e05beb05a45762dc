"""The robust loss (``robust=`` of calibrate_accelerometer) through the batch and log entry points:
calibrate_many gives each data set the answer calibrate_accelerometer gives it alone, and
calibrate_from_log the answer of a fit to its interval means, with the outlying interval flagged and
down-weighted (the robust estimate stays near the one without the outlier; L2 is pulled away)."""

from __future__ import annotations

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.calibrate import MODELS

TRUTH = bc.AccelParams(scale=[1.002, 0.998, 1.001], bias=[0.05, -0.03, 0.02])
FIX6 = list(MODELS[6]["fix"])


def _means_with_an_outlier(seed: int, row: int) -> tuple[np.ndarray, np.ndarray]:
    """(clean, contaminated) means of the 24 positions at 1e-4 g noise; one mean moved by 0.2 m/s^2 (~200 noise SE)."""
    clean = bc.simulate_static(TRUTH, bc.positions(45), noise=1e-4, seed=seed)
    bad = clean.copy()
    bad[row] += 0.2 * np.array([0.6, -0.8, 0.0])
    return clean, bad


@pytest.mark.parametrize("robust", ["huber", "soft_l1"])
def test_calibrate_many_gives_each_set_its_robust_one_by_one_answer(robust):
    sets = [_means_with_an_outlier(seed, row) for seed, row in ((1, 3), (2, 10), (3, 17))]
    batch = np.stack([bad for _, bad in sets])
    cals = bc.calibrate_many(batch, seeds=[0, 1, 2], fix=FIX6, robust=robust)
    for i, ((clean, bad), cal) in enumerate(zip(sets, cals, strict=True)):
        alone = bc.calibrate_accelerometer(bad, seed=i, fix=FIX6, robust=robust)
        assert cal == alone
        assert cal.robust == robust and cal.flagged == alone.flagged
        assert (3, 10, 17)[i] in cal.flagged
        plain = bc.calibrate_accelerometer(bad, seed=i, fix=FIX6)
        reference = bc.calibrate_accelerometer(clean, seed=i, fix=FIX6)
        off_robust = np.abs(cal.params.bias - reference.params.bias).max()
        off_plain = np.abs(plain.params.bias - reference.params.bias).max()
        assert off_robust < 0.3 * off_plain


def test_calibrate_from_log_fits_its_interval_means_robustly_and_flags_the_outlier():
    rng = np.random.default_rng(0)
    force = np.repeat(9.80665 * bc.positions(45), 300, axis=0)
    force[7 * 300 + 50 : 8 * 300 - 50] += 0.05 * np.array([0.6, -0.8, 0.0])  # a knock inside hold 7
    samples = TRUTH.forward(force + rng.normal(scale=0.01, size=force.shape))
    cal = bc.calibrate_from_log(samples, 100.0, model=6, seed=0, robust="huber")
    plain = bc.calibrate_from_log(samples, 100.0, model=6, seed=0)
    iv = cal.intervals
    hit = [i for i in range(len(iv)) if iv.start[i] < 8 * 300 - 50 and iv.stop[i] > 7 * 300 + 50]
    assert len(hit) == 1 and hit[0] in cal.flagged and cal.robust == "huber"
    alone = bc.calibrate_accelerometer(iv.means, seed=0, fix=FIX6, robust="huber")
    np.testing.assert_allclose(cal.x, alone.x, rtol=0, atol=1e-12)
    assert cal.flagged == alone.flagged
    off_robust = np.abs(cal.params.bias - TRUTH.bias).max()
    off_plain = np.abs(plain.params.bias - TRUTH.bias).max()
    assert off_robust < off_plain
