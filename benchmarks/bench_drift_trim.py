"""What detect_static's end trim (``trim_drift``) does to calibrations, against the truth of the
log simulator: for each class, ``calibrate_from_log`` (model 9) with and without it, on the same
logs. Printed per class: the geometric mean over seeds of the RMS error of the nine invariants
(scale, bias, symmetric misalignment) against the truth over the holds, the share of those
errors within one reported standard error, the worst in standard errors, the share of samples
the trim cut, and the worst interval's distance from a static force (in standard errors of its
mean, as tests/test_logs_detection_classes.py judges it: a hand's wobble is a motion there, and
so is a turn about the vertical that leaves the force all but unchanged).

    python benchmarks/bench_drift_trim.py            # 24 seeds per class
    python benchmarks/bench_drift_trim.py --quick    # 6 seeds

Never fails on a number: it exits 0 unless something crashes.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import beetlecal as bc
from beetlecal.testing.judges import motion_se as _motion_se

CLASSES = {
    "100Hz-holds1.5-3.5s-noise0.04": dict(
        rate_hz=100.0, holds=25, hold_s=(1.5, 3.5), turn_s=(1.0, 2.5), still_s=5.0, noise=0.04
    ),
    "10Hz-holds5-30s-noise0.1": dict(
        rate_hz=10.0, holds=25, hold_s=(5.0, 30.0), turn_s=(1.0, 3.0), still_s=30.0, noise=0.1
    ),
    "1kHz-offset-binary-counts": dict(
        rate_hz=1000.0, holds=25, hold_s=(1.0, 4.0), unit="counts", offset_binary=True, noise=0.02
    ),
    "200Hz-g-wobble-walk": dict(rate_hz=200.0, holds=30, unit="g", wobble=0.02, bias_walk=1e-3, noise=0.01),
    "100Hz-mostly-moving-gyro": dict(
        rate_hz=100.0, holds=30, hold_s=(1.0, 3.0), turn_s=(3.0, 8.0), still_s=5.0, noise=0.05, gyro=True
    ),
}


def _one(sim: bc.SimulatedLog, trim: bool) -> tuple[float, float, float, int, float]:
    log = bc.load_log(sim.to_dataframe())
    cal = bc.calibrate_from_log(log, g=sim.g, model=9, detect={"trim_drift": trim}, seed=0)
    truth = sim.truth_over_holds.invariants()[:9]
    err = np.asarray(cal.invariants)[:9] - truth
    std = np.asarray(cal.std_invariants)[:9]
    iv = cal.intervals
    used = int(np.sum(iv.stop - iv.start))
    worst = max(_motion_se(sim.force, s, e, sim.noise) for s, e in zip(iv.start, iv.stop, strict=True))
    return (
        float(np.sqrt(np.mean(err**2))),
        float(np.mean(np.abs(err) <= std)),
        float(np.max(np.abs(err) / std)),
        used,
        worst,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="6 seeds per class instead of 24")
    seeds = range(1, 7 if parser.parse_args().quick else 25)
    warnings.simplefilter("ignore")  # the calibrations' advice, the same with and without the trim
    for name, kw in CLASSES.items():
        rows = np.array([[_one(bc.simulate_log(seed=seed, **kw), trim) for trim in (False, True)] for seed in seeds])
        rms = np.exp(np.mean(np.log(rows[:, :, 0]), axis=0))
        cut = 1.0 - rows[:, 1, 3].sum() / rows[:, 0, 3].sum()
        print(
            f"{name} ({len(seeds)} seeds): error RMS {rms[0]:.3e} -> {rms[1]:.3e} ({rms[1] / rms[0]:.2f}x); "
            f"within 1 sigma {rows[:, 0, 1].mean():.0%} -> {rows[:, 1, 1].mean():.0%}; "
            f"worst {rows[:, 0, 2].max():.1f} -> {rows[:, 1, 2].max():.1f} sigma; "
            f"worst interval {rows[:, 0, 4].max():.1f} -> {rows[:, 1, 4].max():.1f} SE from static; "
            f"{cut:.1%} of the samples cut"
        )


if __name__ == "__main__":
    main()
