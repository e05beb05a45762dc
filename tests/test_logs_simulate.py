"""The log simulator: its truth is what the samples say, in every unit and time unit."""

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.logs.simulate import OFFSET_BINARY, TIME_UNIT_SECONDS


def test_holds_are_still_and_on_the_gravity_sphere():
    sim = bc.simulate_log(seed=3, holds=8, noise=0.0, gyro=True)
    for lo, hi in sim.holds:
        f = sim.force[lo:hi]
        assert np.allclose(np.linalg.norm(f, axis=1), sim.g, rtol=1e-12)
        assert np.ptp(f, axis=0).max() < 1e-9
        assert np.abs(sim.gyro[lo:hi]).max() < 0.05  # only the gyro's white noise
    a = sim.truth.inverse(sim.samples)
    assert np.allclose(a, sim.force, atol=1e-9)
    # turns really move: the gyro sees rotation between holds
    between = np.ones(len(sim.time), bool)
    for lo, hi in sim.holds:
        between[lo:hi] = False
    assert np.abs(sim.gyro[between]).max() > 0.5


@pytest.mark.parametrize("unit, per_g", [("m/s^2", 9.80665), ("g", 1.0), ("mg", 1000.0), ("counts", 4096.0)])
def test_units_scale_the_output(unit, per_g):
    sim = bc.simulate_log(seed=1, holds=3, unit=unit, noise=0.0)
    lo, hi = sim.holds[1]
    norm = np.linalg.norm(sim.samples[lo:hi].mean(axis=0) - sim.truth.forward(np.zeros((1, 3)))[0])
    assert norm == pytest.approx(per_g, rel=0.05)


def test_offset_binary_counts_are_unsigned_integers_around_32768():
    sim = bc.simulate_log(seed=2, holds=4, unit="counts", offset_binary=True)
    assert np.all(sim.samples == np.round(sim.samples))
    assert np.all((sim.samples >= 0) & (sim.samples <= 65535))
    assert np.allclose(sim.truth.forward(np.zeros((1, 3))), OFFSET_BINARY, rtol=0.01)


@pytest.mark.parametrize("time_unit", list(TIME_UNIT_SECONDS))
def test_time_units_jitter_and_drops(time_unit):
    sim = bc.simulate_log(seed=4, holds=3, rate_hz=1000.0, time_unit=time_unit, jitter=0.01, drop=0.05)
    dt = np.diff(sim.time) * TIME_UNIT_SECONDS[time_unit]
    assert np.median(dt) == pytest.approx(1e-3, rel=0.02)
    assert (dt > 1.5e-3).mean() == pytest.approx(0.05, abs=0.02)  # the drops
    assert np.all(sim.holds[:, 1] <= len(sim.time))


def test_same_seed_same_log_and_disturbances_widen_the_scatter():
    a, b = bc.simulate_log(seed=5, holds=5), bc.simulate_log(seed=5, holds=5)
    assert np.array_equal(a.samples, b.samples)
    quiet = bc.simulate_log(seed=5, holds=5, noise=0.0)
    shaky = bc.simulate_log(seed=5, holds=5, noise=0.0, wobble=0.05, bias_walk=0.01)
    spread = [
        np.ptp([np.linalg.norm(s.truth.inverse(s.samples[lo:hi]).mean(axis=0)) for lo, hi in s.holds])
        for s in (quiet, shaky)
    ]
    assert spread[0] < 1e-9 < spread[1]


def test_argument_errors_name_the_argument():
    with pytest.raises(ValueError, match="unit: got 'furlongs'"):
        bc.simulate_log(unit="furlongs")
    with pytest.raises(ValueError, match="offset_binary"):
        bc.simulate_log(unit="g", offset_binary=True)
    with pytest.raises(ValueError, match="drop: got 0.7"):
        bc.simulate_log(drop=0.7)
