"""beetlecal's accuracy figures, the reports the tests used to print (the tests only assert):

- the Cramer-Rao standard deviations of the paper's 24-position design at 10 micro-g;
- RMSE / CRLB of the twelve rotation invariants over noisy data sets of random sensors, each
  calibrated from a drifted preset by the default call (1 = the bound is reached; the test holds
  the pooled value <= 1.1 on the same 200 data sets);
- the 5 h static navigation of Sec. 5.2 with calibration errors of Cramer-Rao size, with and
  without a gyro drift of the paper's class, against Table 6 (max 3.03, mean 1.76 nmi).

    python benchmarks/accuracy.py            # 200 data sets
    python benchmarks/accuracy.py --quick    # 20 data sets, the navigation in 1 h (seconds)

The script never fails on a number: it exits 0 unless something crashes.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import beetlecal as bc
from beetlecal.testing.sensors import invariant_errors

NOISE = 10e-6  # the paper's noise, 10 micro-g per axis
D24 = bc.positions(45.0)


def crlb_report() -> None:
    print("== Cramer-Rao bounds, Table 1's sensor, 24 positions, 10 micro-g")
    print(bc.observability(bc.PAPER_TRUE_PARAMS, D24, noise=NOISE))


def efficiency_report(n_sensors: int, per_sensor: int, seed: int = 2024) -> None:
    """RMSE / CRLB of the invariants (the test holds the pooled value <= 1.1)."""
    errors = invariant_errors(
        bc.simulate_static,
        bc.calibrate_many,
        D24,
        g=bc.STANDARD_GRAVITY,
        noise=NOISE,
        n_sensors=n_sensors,
        per_sensor=per_sensor,
        seed=seed,
    )
    print(f"== RMSE / CRLB of the invariants, {len(errors)} data sets of {n_sensors} random sensors")
    ratios = np.sqrt(np.mean(errors**2, axis=0))
    means = errors.mean(axis=0)
    for name, ratio, mean in zip(bc.INVARIANT_NAMES, ratios, means, strict=True):
        print(f"  {name:10} RMSE/CRLB {ratio:6.3f}   mean error/CRLB {mean:+6.3f}")
    sampling = 1 / math.sqrt(2 * len(errors))  # relative standard error of an RMS over len(errors) values
    print(f"  pooled     RMSE/CRLB {np.sqrt(np.mean(errors**2)):6.3f}   (sampling error ~{sampling:.0%})")


def navigation_report(hours: float) -> None:
    """Static navigation with Cramer-Rao-sized calibration errors (the test holds the windows)."""
    truth = bc.PAPER_TRUE_PARAMS.to_array()
    est = truth.copy()
    est[0:3] += 3e-3  # K
    est[3:6] += 1.1e-4  # b0
    est[12:15] += 1e-3  # K2
    gyro = np.full(3, 0.01 * math.radians(1.0) / 3600.0)  # 0.01 deg/h in rad/s
    print(f"== static navigation, {hours:g} h at 45.75 deg (paper Table 6, 5 h: max 3.03, mean 1.76 nmi)")
    for att in [(0.0, 0.0, 0.0), (30.0, 20.0, 45.0)]:
        for aligned in (False, "gyrocompass"):
            for label, gb in (("calibration only", None), ("+ gyro 0.01 deg/h", gyro)):
                r = bc.static_navigation(truth, est, hours=hours, attitude=att, aligned=aligned, gyro_bias=gb)
                print(
                    f"  attitude={att!s:18} aligned={aligned!s:11} {label:18}: "
                    f"max {r.max_error_nmi:7.4f} nmi  mean {r.mean_error_nmi:7.4f} nmi"
                )
    g_only = bc.static_navigation(truth, truth, hours=hours, gyro_bias=gyro)
    print(
        f"  gyro 0.01 deg/h only (level, unaligned): max {g_only.max_error_nmi:.4f} nmi, "
        f"mean {g_only.mean_error_nmi:.4f} nmi"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small run (seconds)")
    args = parser.parse_args()
    crlb_report()
    efficiency_report(*((4, 5) if args.quick else (40, 5)))
    navigation_report(1.0 if args.quick else 5.0)


if __name__ == "__main__":
    main()
