"""beetlecal against imu_tk on simulated logs of every class of issue 14 (rates 10 Hz-2 kHz, holds
1-60 s, noise 1e-4..1e-1 m/s^2, a still start or none, mostly-moving, counts with and without an
offset, g, m/s^2): ``calibrate_from_log`` with its defaults must leave a residual RMS of
| |a| - g | no larger than imu_tk's, on the static intervals of an independent detector, or refuse
saying what to record. imu_tk is its numpy/scipy clone (beetlecal.testing.imu_tk_calibration),
checked here against imu_tk's own results on the real sessions; ``benchmarks/bench_imu_tk_classes.py``
runs the real binary on the same logs.

The judge is imu_tk's statistic (over a 1 s window, runs of >= 1 s) at 3, 6 and 10 x the |var| of
the first true hold (the still start, or the first hold when there is none): the truth's
intervals set only its reference, never its intervals. The truth's own residual on the same means
is the floor (the noise of the means).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_logs_detection_classes import CLASSES as DETECTION_CLASSES

import beetlecal as bc
from beetlecal.model import residuals
from beetlecal.testing.imu_tk_calibration import _residuals_and_jacobian, imu_tk_calibrate, imu_tk_matrices
from beetlecal.testing.imu_tk_detector import imu_tk_intervals, interval_means

ROS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ros-imu-sessions"
JUDGE_MULTIPLIERS = (3, 6, 10)
#: The classes of test_logs_detection_classes (rates, holds, noise, still starts, mostly moving),
#: the units, and a design that determines nothing (three orientations, 15 holds: beetlecal must
#: refuse it, imu_tk has its 12 intervals and answers).
CLASSES = [
    *DETECTION_CLASSES,
    ("100Hz-counts", dict(unit="counts")),
    ("100Hz-counts-offset-binary", dict(unit="counts", offset_binary=True)),
    ("100Hz-g", dict(unit="g")),
    ("100Hz-three-orientations", dict(holds=15, directions=np.tile(np.eye(3), (5, 1)))),
]
SEEDS = (1, 2)


def _odd_window(rate_hz: float) -> int:
    """About 1 s of samples, odd, at least 11 (imu_tk's 101 at its 100 Hz)."""
    w = max(int(round(rate_hz)), 11)
    return w + 1 - w % 2


def imu_tk_settings(sim: bc.SimulatedLog, kw: dict) -> dict:
    """What an imu_tk user would pass: the still start's length (5 s when there is none: imu_tk
    needs one), a window of about 1 s, and for offset-binary counts imu_tk's documented 32768."""
    return dict(
        init_still_s=float(kw.get("still_s", 5.0)) or 5.0,
        win_size=_odd_window(sim.rate_hz),
        bias0=32768.0 if kw.get("offset_binary") else 0.0,
    )


def judge_means(sim: bc.SimulatedLog, multiplier: float) -> np.ndarray:
    """Means of the independent detector's intervals at ``multiplier`` x the first true hold's |var|."""
    x = np.asarray(sim.samples)
    lo, hi = sim.holds[0]
    ref = float(np.linalg.norm(x[lo:hi].var(axis=0)))
    rows = imu_tk_intervals(x, multiplier * ref, _odd_window(sim.rate_hz), min_samples=int(round(sim.rate_hz)))
    return interval_means(x, rows)


def _rms(params: bc.AccelParams, means: np.ndarray, g: float) -> float:
    return float(np.sqrt(np.mean(residuals(params, means, g) ** 2)))


def run_case(name: str, kw: dict, seed: int) -> dict:
    """Both calibrations of one simulated log and their residual RMS at each judge multiplier
    ({"ours": [..] or None, "imu_tk": [..] or None, "truth": [..]}, the refusal, the fits)."""
    sim = bc.simulate_log(seed=seed, **kw)
    try:
        ours, refusal = bc.calibrate_from_log(sim.samples, sim.rate_hz, g=sim.g, seed=0), None
    except ValueError as err:
        ours, refusal = None, str(err)
    theirs = imu_tk_calibrate(sim.time, sim.samples, sim.g, **imu_tk_settings(sim, kw))
    judged = [judge_means(sim, k) for k in JUDGE_MULTIPLIERS]
    return {
        "sim": sim,
        "ours_fit": ours,
        "imu_tk_fit": theirs,
        "refusal": refusal,
        "counts": [len(m) for m in judged],
        "ours": None if ours is None else [_rms(ours.params, m, sim.g) for m in judged],
        "imu_tk": [_rms(theirs.params, m, sim.g) for m in judged] if theirs.ok else None,
        "truth": [_rms(sim.truth, m, sim.g) for m in judged],
    }


def another_recording(kw: dict, sim: bc.SimulatedLog, seed: int) -> bc.SimulatedLog:
    """A second recording of the same sensor in the same class (random orientations)."""
    other = {key: value for key, value in kw.items() if key != "directions"}
    return bc.simulate_log(seed=seed + 1000, truth=sim.truth, **other)


#: Measured exceptions, strict (they fail the day they pass). There was one: at 200 Hz with a 1 s
#: still start the built-in score picked the loosest multiple (x64) and two intervals ran into the slow
#: start of a turn (1.34e-3 m/s^2 against imu_tk's 6.8e-4, truth 5.4e-4); the score's misalignment
#: terms and its mean-by-mean fit (detect_static) fixed it. The set stays for the next one measured.
KNOWN: set[tuple[str, int]] = set()


def _cases():
    for name, kw in CLASSES:
        for seed in SEEDS if "directions" not in kw else SEEDS[:1]:  # a refused design is slow to refuse
            marks = [pytest.mark.xfail(strict=True, reason="see KNOWN")] if (name, seed) in KNOWN else []
            yield pytest.param(name, kw, seed, marks=marks, id=f"{name}-seed{seed}")


@pytest.mark.parametrize(("name", "kw", "seed"), list(_cases()))
def test_at_least_as_good_as_imu_tk_on_simulated_logs(name, kw, seed):
    """On the recording itself (the target), with beetlecal's defaults; then on another recording
    of the same sensor with model 9, imu_tk's parameter count (in-sample, the default model 15's
    six more parameters absorb noise: on another recording it loses to imu_tk on some classes,
    see the benchmark)."""
    out = run_case(name, kw, seed)
    sim, theirs = out["sim"], out["imu_tk_fit"]
    assert min(out["counts"]) >= 6, f"{name}: the judge found only {out['counts']} intervals"
    other = [judge_means(another_recording(kw, sim, seed), k) for k in JUDGE_MULTIPLIERS]
    if out["refusal"] is not None:
        assert "record" in out["refusal"] and "orientations" in out["refusal"], out["refusal"]
        if theirs.ok:  # imu_tk answered: its answer fails on another recording of the sensor
            bad, floor = _rms(theirs.params, other[0], sim.g), _rms(sim.truth, other[0], sim.g)
            assert bad > 10 * floor, f"{name}: imu_tk's answer holds on another recording ({bad:.2e})"
        return
    assert "directions" not in kw, "three orientations determine no calibration"
    if not theirs.ok:  # imu_tk finds fewer than 12 intervals of 100 samples: it fails, we answer
        return
    for k, a, b, t in zip(JUDGE_MULTIPLIERS, out["ours"], out["imu_tk"], out["truth"], strict=True):
        assert a <= b, f"{name} seed {seed} at x{k}: ours {a:.3e}, imu_tk {b:.3e} (truth {t:.3e})"
    nine = bc.calibrate_from_log(sim.samples, sim.rate_hz, g=sim.g, model=9, seed=0).params
    for k, means in zip(JUDGE_MULTIPLIERS, other, strict=True):
        a, b = _rms(nine, means, sim.g), _rms(theirs.params, means, sim.g)
        assert a <= b, f"{name} seed {seed}, another recording at x{k}: ours {a:.3e}, imu_tk {b:.3e}"


def test_the_clone_s_jacobian_is_its_residual_s_derivative():
    rng = np.random.default_rng(3)
    x = rng.normal(0, 6, (20, 3))
    theta = np.array([1e-3, -2e-3, 5e-4, 1.01, 0.99, 1.02, 0.1, -0.2, 0.05])
    _, jac = _residuals_and_jacobian(theta, x, 9.81)
    step = 1e-5 * np.maximum(np.abs(theta), 1.0)
    numeric = np.column_stack(
        [
            (
                _residuals_and_jacobian(theta + np.eye(9)[j] * step[j], x, 9.81)[0]
                - _residuals_and_jacobian(theta - np.eye(9)[j] * step[j], x, 9.81)[0]
            )
            / (2 * step[j])
            for j in range(9)
        ]
    )
    np.testing.assert_allclose(jac, numeric, rtol=1e-6, atol=1e-6)


#: imu_tk's chosen multiplier and runs used (its driver's report, 9.81744 5 1 ... 0 151).
IMU_TK_REPORT = {"data2": (2, 38), "data3": (2, 28), "data4": (2, 20)}


@pytest.mark.parametrize("session", sorted(IMU_TK_REPORT))
def test_the_clone_reproduces_imu_tk_on_the_real_sessions(session):
    """imu_tk's .calib of each session (printed to 6 digits) from the clone with the fork's
    settings (g 9.81744, a 5 s still start, window 151); ceres stops at a relative cost change of
    1e-6, so the misalignments agree to ~1e-8 rather than to the last digit."""
    if not (ROS / session / "acc_data.txt").is_file():
        pytest.skip(f"real data not present: {ROS} (it lives in ../shared/data beside the repository)")
    log = bc.load_log(ROS / session / "acc_data.txt")
    fit = imu_tk_calibrate(log.time, log.samples, 9.81744, init_still_s=5.0, win_size=151)
    assert (fit.multiplier, fit.used) == IMU_TK_REPORT[session]
    blocks = [b for b in (ROS / session / "test_imu_acc.calib").read_text().split("\n\n") if b.strip()]
    t, k, b = (np.array([[float(v) for v in line.split()] for line in blk.splitlines()]) for blk in blocks)
    mine = imu_tk_matrices(fit.theta)
    np.testing.assert_allclose(mine[0], t, atol=5e-8)
    np.testing.assert_allclose(np.diag(mine[1]), np.diag(k), rtol=5e-6)
    np.testing.assert_allclose(mine[2], b[:, 0], rtol=5e-5, atol=1e-7)
