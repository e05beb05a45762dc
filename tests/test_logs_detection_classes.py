"""Static detection on the class of logs (issue 14), swept with the log simulator: holds of 1-60 s,
rates of 10 Hz-2 kHz, noise 1e-4..1e-1 m/s^2 per sample, mostly-moving sessions with short holds,
a still start of any length or none. The default detector must find at least as many true holds
as imu_tk's sweep (re-written in numpy: beetlecal.testing.imu_tk_detector; its choice among the
multipliers 2..10 by the lowest cost of a 9-parameter fit, as calibration.cpp does) and never put
an interval across a motion.

"Across a motion" is judged on the simulated truth: the true specific force over an interval must
be one static force to within 3 standard errors of the interval's mean (white noise sigma per
axis: sigma sqrt(3 / n)), in the two ways a motion shows: the mean differs from the median (a
tail of a turn), or the first half's mean differs from the second's (two orientations). A turn
about the vertical between two holds leaves the force unchanged, so an interval over it is no
error for an accelerometer calibration.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.calibrate import MODELS
from beetlecal.testing.imu_tk_detector import imu_tk_sweep, interval_means
from beetlecal.testing.judges import motion_se as _motion_se

MAX_SE = 3.0

#: (id, simulate_log arguments); rates, hold lengths, noise and still starts span the class.
CLASSES = [
    ("100Hz-still5s-noise0.02", dict(rate_hz=100.0, holds=30, hold_s=(2.0, 5.0), turn_s=(1.0, 2.5), still_s=5.0)),
    ("100Hz-no-still-start", dict(rate_hz=100.0, holds=30, hold_s=(2.0, 5.0), turn_s=(1.0, 2.5), still_s=0.0)),
    (
        "10Hz-holds5-60s-noise0.1",
        dict(rate_hz=10.0, holds=25, hold_s=(5.0, 60.0), turn_s=(1.0, 3.0), still_s=30.0, noise=0.1),
    ),
    (
        "2kHz-holds1-4s-noise1e-4",
        dict(rate_hz=2000.0, holds=20, hold_s=(1.0, 4.0), turn_s=(1.0, 2.0), still_s=2.0, noise=1e-4),
    ),
    (
        "1kHz-still60s-noise1e-3",
        dict(rate_hz=1000.0, holds=25, hold_s=(2.0, 6.0), turn_s=(1.0, 3.0), still_s=60.0, noise=1e-3),
    ),
    (
        "50Hz-holds3-10s-noise0.1",
        dict(rate_hz=50.0, holds=30, hold_s=(3.0, 10.0), turn_s=(1.0, 3.0), still_s=10.0, noise=0.1),
    ),
    (
        "100Hz-mostly-moving-gyro",  # short holds, slow turns: the gyroscope sees their tails
        dict(rate_hz=100.0, holds=30, hold_s=(1.0, 3.0), turn_s=(3.0, 8.0), still_s=5.0, noise=0.05, gyro=True),
    ),
    (
        "1kHz-holds1-6s-noise0.02",  # bench_logs' block: a 6-parameter score took x32-x64, 43-70 SE
        dict(rate_hz=1000.0, holds=60, hold_s=(1.0, 6.0), still_s=5.0),
    ),
    (
        "200Hz-still1s-noise0.01",
        dict(rate_hz=200.0, holds=30, hold_s=(1.5, 4.0), turn_s=(1.0, 3.0), still_s=1.0, noise=0.01),
    ),
]
#: Measured exceptions, strict (they fail the day they pass). In the mostly-moving class the last hold
#: runs into the simulator's final "put down": a translation of ~5 cm over 3-8 s without rotation
#: (peak 0.04-0.15 m/s^2 against a 0.05 m/s^2 noise), which neither the accelerometer's 1 s variance
#: nor the gyroscope sees, so the interval runs to the end of the log and its halves differ by 3-9
#: standard errors (in seed 3 also the still start, joined to the first hold across a turn about the
#: vertical with its own translation: 3.1). Undecidable from the data at an honest false-alarm rate:
#: a change-in-mean (CUSUM) statistic of those intervals is 38-195, while real holds of the ROS
#: sessions reach 31-99 (median 18-33) from their own slow noise. And harmless: a translation from
#: rest to rest has zero mean acceleration (the velocity change), so the interval's mean force is the
#: hold's to within noise (0.0-0.7 standard errors: test_the_known_intervals_have_the_mean_force_...).
KNOWN = {("100Hz-mostly-moving-gyro", seed) for seed in (1, 2, 3)}
#: The real ROS sessions' class (shared/data: 100 Hz, holds of about 2.3 s, loud noise), kept out of
#: CLASSES, which test_imu_tk_classes also sweeps: there, in seed 2, imu_tk's residual on the judge's
#: intervals (4.58e-3 at x6) is below the truth's own (4.66e-3), a comparison decided by noise.
SHORT_HOLD_CLASSES = [
    (
        "100Hz-holds1.5-3.5s-noise0.04",
        dict(rate_hz=100.0, holds=25, hold_s=(1.5, 3.5), turn_s=(1.0, 2.5), still_s=5.0, noise=0.04),
    ),
]
#: Seeds of SHORT_HOLD_CLASSES over which no interval may span a motion: before the ends of intervals
#: were trimmed where their mean drifts (detect_static's trim_drift), 3 of these 12 logs had an
#: interval running 0.1-0.3 s into the slow start of a turn, 4.7-8.1 standard errors off its hold.
SHORT_HOLD_SEEDS = tuple(range(1, 13))
#: Seeds swept per class.
SEEDS = (1, 2, 3)


def _holds_found(rows: np.ndarray, sim: bc.SimulatedLog, min_len: int) -> int:
    """True holds covered by at least ``min_len`` samples of one clean interval."""
    found = set()
    for s, e in rows:
        if _motion_se(sim.force, s, e, sim.noise) > MAX_SE:
            continue
        cover = np.minimum(e, sim.holds[:, 1]) - np.maximum(s, sim.holds[:, 0])
        found.update(np.flatnonzero(cover >= min_len).tolist())
    return len(found)


def _imu_tk_choice(sim: bc.SimulatedLog, still_s: float) -> np.ndarray:
    """imu_tk's intervals: the multiplier whose 9-parameter fit to the means of the intervals of
    >= 1 s has the lowest cost (at least 12 of them); a 5 s "still start" when there is none."""
    rate = sim.rate_hz
    core = int(round(rate))  # interval_n_samples, 1 s
    _, cands = imu_tk_sweep(sim.samples, int(round((still_s or 5.0) * rate)), max(core, 11), min_samples=core)
    best, chosen = np.inf, np.zeros((0, 2), np.int64)
    for rows in cands.values():
        means = interval_means(sim.samples, rows, core)
        if len(means) < 12:
            continue
        fit = bc.calibrate_accelerometer(means, g=sim.g, fix=list(MODELS[9]["fix"]), seed=0)
        cost = float(np.sum(np.asarray(fit.residuals) ** 2))
        if cost < best:
            best, chosen = cost, rows
    return chosen


def _cases():
    for name, kw in CLASSES + SHORT_HOLD_CLASSES:
        for seed in SEEDS:
            known = (name, seed) in KNOWN
            marks = pytest.mark.xfail(strict=True, reason="see KNOWN") if known else ()
            yield pytest.param(name, kw, seed, marks=marks, id=f"{name}-seed{seed}")


@pytest.mark.parametrize(("name", "kw", "seed"), list(_cases()))
def test_default_detection_finds_what_imu_tk_finds_and_never_spans_a_motion(name, kw, seed):
    sim = bc.simulate_log(seed=seed, **kw)
    iv = bc.detect_static(sim.samples, sim.rate_hz, gyro=sim.gyro)
    rows = np.column_stack([iv.start, iv.stop])
    worst = max((_motion_se(sim.force, s, e, sim.noise) for s, e in rows), default=0.0)
    assert worst <= MAX_SE, f"{name}: an interval is {worst:.1f} standard errors from a static force"
    min_len = int(round(sim.rate_hz))
    ours, theirs = _holds_found(rows, sim, min_len), _holds_found(_imu_tk_choice(sim, kw["still_s"]), sim, min_len)
    assert ours >= theirs, f"{name}: {ours} true holds found, imu_tk's sweep {theirs}"


@pytest.mark.parametrize("seed", SHORT_HOLD_SEEDS)
def test_short_holds_interval_ends_do_not_run_into_turns(seed):
    """The slow start of a hand's turn, which the 1 s moving variance misses, is trimmed off the
    intervals' ends; without the trim (trim_drift=False) the measured defect is back for seed 1."""
    name, kw = SHORT_HOLD_CLASSES[0]
    sim = bc.simulate_log(seed=seed, **kw)
    iv = bc.detect_static(sim.samples, sim.rate_hz)
    worst = max(_motion_se(sim.force, s, e, sim.noise) for s, e in zip(iv.start, iv.stop, strict=True))
    assert worst <= MAX_SE, f"{name} seed {seed}: an interval is {worst:.1f} standard errors from a static force"
    assert np.all(iv.stop - iv.start >= int(round(sim.rate_hz)))
    if seed == 1:
        raw = bc.detect_static(sim.samples, sim.rate_hz, trim_drift=False)
        assert max(_motion_se(sim.force, s, e, sim.noise) for s, e in zip(raw.start, raw.stop, strict=True)) > MAX_SE
        assert "ends trimmed where their mean drifts" in iv.threshold_source
        assert "ends trimmed" not in raw.threshold_source


def test_the_drift_trim_cuts_a_creeping_end_and_leaves_a_clean_interval():
    """A hold of 3 s at 100 Hz between two motions: left whole when it is clean; when a slow turn
    creeps x for its last second (0.4 t^2 m/s^2) before the motion, the untrimmed interval reaches
    0.4 s into the creep, the trimmed one ends between the creep's start and that, the creep's share of
    its mean less than half the untrimmed one's, and its head is untouched."""
    rng = np.random.default_rng(7)
    sigma, g = 0.02, np.array([0.0, 0.0, 9.81])
    motion = lambda: rng.normal(scale=3.0, size=(200, 3))  # noqa: E731
    for creeps in (False, True):
        drift = np.zeros(800)
        if creeps:
            drift[500:600] = 0.4 * (np.arange(100) / 100.0) ** 2
        padded = np.vstack([motion(), g + rng.normal(scale=sigma, size=(400, 3)), motion()])
        padded[:, 0] += drift
        whole = bc.detect_static(padded, 100.0, threshold=30 * sigma**2, trim_drift=False)
        iv = bc.detect_static(padded, 100.0, threshold=30 * sigma**2)
        assert len(iv) == len(whole) == 1 and iv.start[0] == whole.start[0]
        if not creeps:
            assert iv.stop[0] == whole.stop[0] and "ends trimmed" not in iv.threshold_source
            continue
        assert whole.stop[0] >= 200 + 340
        assert 200 + 300 <= iv.stop[0] < whole.stop[0]
        # the creep's share of each mean
        assert drift[iv.start[0] : iv.stop[0]].mean() < 0.5 * drift[whole.start[0] : whole.stop[0]].mean()


def test_the_drift_trim_leaves_intervals_too_short_to_test():
    """Holds of 2 s at 10 Hz: an outer quarter shorter than one segment (5 samples) is not
    tested, and the intervals come back as found (it once raised an IndexError)."""
    rng = np.random.default_rng(0)
    parts = []
    for _ in range(6):
        parts += [np.array([0.0, 0.0, 9.81]) + rng.normal(scale=0.02, size=(20, 3)), rng.normal(scale=3, size=(10, 3))]
    x = np.vstack(parts)
    settings = dict(threshold=0.01, window_s=0.5, min_duration_s=0.5)
    iv = bc.detect_static(x, 10.0, **settings)
    raw = bc.detect_static(x, 10.0, trim_drift=False, **settings)
    assert len(iv) == 6 and np.array_equal(iv.start, raw.start) and np.array_equal(iv.stop, raw.stop)


def test_the_drift_trim_on_noise_free_data():
    """Constant holds (no noise at all): no warning, nothing cut, and a step of 1e-3 in the last
    0.6 s of one hold cut off its interval to within a segment (0.1 s) of the step (the rounding of
    the mean is the only scale)."""
    rng = np.random.default_rng(0)
    parts = []
    for _ in range(6):
        parts += [np.full((200, 3), [0.0, 0.2, 9.81]), rng.normal(scale=3, size=(100, 3))]
    settings = dict(threshold=0.01, min_duration_s=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        clean = bc.detect_static(np.vstack(parts), 100.0, **settings)
        parts[2] = parts[2].copy()
        parts[2][-60:, 0] += 1e-3
        stepped = bc.detect_static(np.vstack(parts), 100.0, **settings)
    assert "ends trimmed" not in clean.threshold_source
    assert np.array_equal(clean.start, stepped.start)
    assert 300 + 140 - 10 <= stepped.stop[1] <= 300 + 140 and np.array_equal(
        np.delete(clean.stop, 1), np.delete(stepped.stop, 1)
    )


@pytest.mark.parametrize("seed", (1, 2, 3, 4))
def test_the_drift_trim_leaves_a_wobbling_hand_its_intervals(seed):
    """A hand's wobble (slow noise inside every hold) is not a turn: the trim measures a segment
    mean's variance from the interval's own core, so it cuts a few per cent of the samples (with
    white noise's variance alone, 55 % were cut and the calibration got worse)."""
    sim = bc.simulate_log(seed=seed, rate_hz=200.0, holds=30, unit="g", wobble=0.02, bias_walk=1e-3, noise=0.01)
    raw = bc.detect_static(sim.samples, sim.rate_hz, trim_drift=False)
    iv = bc.detect_static(sim.samples, sim.rate_hz)
    assert len(iv) == len(raw)
    assert np.sum(iv.stop - iv.start) >= 0.85 * np.sum(raw.stop - raw.start)


@pytest.mark.parametrize(("name", "seed"), sorted(KNOWN))
def test_the_known_intervals_have_the_mean_force_of_their_hold(name, seed):
    """What KNOWN says of its intervals: every one the motion check flags has the mean true force of
    the hold it covers most to within 3 standard errors (the calibration's input is unbiased)."""
    sim = bc.simulate_log(seed=seed, **dict(CLASSES)[name])
    iv = bc.detect_static(sim.samples, sim.rate_hz, gyro=sim.gyro)
    rows = zip(iv.start, iv.stop, strict=True)
    flagged = [(s, e) for s, e in rows if _motion_se(sim.force, s, e, sim.noise) > MAX_SE]
    assert flagged
    for s, e in flagged:
        cover = np.minimum(e, sim.holds[:, 1]) - np.maximum(s, sim.holds[:, 0])
        lo, hi = sim.holds[int(np.argmax(cover))]
        error = np.linalg.norm(sim.force[s:e].mean(axis=0) - sim.force[lo:hi].mean(axis=0))
        assert error <= MAX_SE * sim.noise * np.sqrt(3.0 / (e - s))


def test_a_measured_noise_model_gives_the_reference_variance():
    """noise= (a NoiseParameters of the sensor, or its white-noise figure) sets the reference
    variance: 3 sigma^2 for a figure, sum N^2 rate_hz for a model; with either the holds are found,
    and a noise model ten times too loud (a wrong sensor) loosens the thresholds so turns merge."""
    sim = bc.simulate_log(seed=4, holds=20, still_s=0.0, noise=0.02)
    still = bc.simulate_noise(60_000, 100.0, white=0.02 / np.sqrt(100.0), columns=3, seed=1)  # N = sigma / sqrt(rate)
    model = bc.noise_parameters(bc.allan_deviation(still, 100.0))
    for given, expected in ((0.02, 3 * 0.02**2), (model, float(np.sum(model.white_noise[:3] ** 2) * 100.0))):
        iv = bc.detect_static(sim.samples, sim.rate_hz, noise=given, imu_tk_sweep=False)
        reported = float(iv.threshold_source.split("noise variance ")[1].split()[0])
        assert reported == pytest.approx(expected, rel=1e-3)
        assert reported == pytest.approx(3 * 0.02**2, rel=0.1)
        assert _holds_found(np.column_stack([iv.start, iv.stop]), sim, 100) >= 19
    loud = bc.detect_static(sim.samples, sim.rate_hz, noise=0.2, multiples=(64.0,), imu_tk_sweep=False)
    assert len(loud) < 20
    with pytest.raises(ValueError, match=r"^noise: got a noise model and init_s"):
        bc.detect_static(sim.samples, sim.rate_hz, noise=0.02, init_s=2.0)
    with pytest.raises(ValueError, match=r"^noise: got"):
        bc.detect_static(sim.samples, sim.rate_hz, noise=-1.0)
