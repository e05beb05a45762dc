"""The magnetometer calibration's speed, measured beside its scipy peer in the same run.

    python benchmarks/bench_magnetometer.py            # 10^6 samples (about a minute)
    python benchmarks/bench_magnetometer.py --quick    # 10^5 samples, for CI (seconds)

Rows: one ellipsoid fit (field known) on n samples against beetlecal.testing's scipy reference
(its own algebraic start, least_squares method="lm") on the same samples, with the answers'
difference in standard errors; and the time against n, with its log-log slope (1 = linear).
On one core unless --threads is given: RAYON_NUM_THREADS is set before the core loads. Times
are the best of several runs (wall clock); the load average is printed with them. Exits 0
unless something crashes.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import Any


def _parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="10^5 samples instead of 10^6")
    p.add_argument("--threads", type=int, default=1, help="rayon threads of the core (default 1)")
    return p.parse_args()


ARGS = _parse() if __name__ == "__main__" else argparse.Namespace(quick=True, threads=1)
os.environ["RAYON_NUM_THREADS"] = str(ARGS.threads)

import numpy as np

from beetlecal import calibrate_magnetometer, simulate_magnetometer
from beetlecal.testing import magnetometer_reference as reference

FIELD = 50.0


def best_of(f: Callable[[], Any], repeats: int) -> tuple[float, Any, float]:
    """Best wall time of ``repeats`` calls, the last answer, and the best CPU time of this
    process (what a loaded machine inflates least)."""
    best, cpu, out = float("inf"), float("inf"), None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        out = f()
        best = min(best, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    return best, out, cpu


def main() -> int:
    n = 10**5 if ARGS.quick else 10**6
    sim = simulate_magnetometer(n, motion="uniform", noise=0.2, seed=1)
    print(f"load average {os.getloadavg()[0]:.2f}, rayon threads {ARGS.threads}, n = {n}")
    ours, cal, ours_cpu = best_of(lambda: calibrate_magnetometer(sim.mag, field=FIELD), 5)
    peer, ref, peer_cpu = best_of(lambda: reference.calibrate(sim.mag, field=FIELD), 1 if not ARGS.quick else 2)
    free = np.isfinite(cal.std)
    agree = float(np.max(np.abs(cal.x - ref["theta"])[free] / cal.std[free]))
    print(f"{'what':<44} {'ours':>10} {'scipy':>10} {'ratio':>8}  target")
    print(
        f"{'ellipsoid fit, ' + format(n, ',') + ' samples (s)':<44} {ours:>10.4f} {peer:>10.3f} "
        f"{peer / ours:>7.1f}x  < 0.2 s at 10^6, >= 10x"
    )
    print(
        f"{'  the same, CPU time of this process (s)':<44} {ours_cpu:>10.4f} {peer_cpu:>10.3f} "
        f"{peer_cpu / ours_cpu:>7.1f}x"
    )
    print(f"{'largest difference (standard errors)':<44} {agree:>10.2e}")
    sizes = [10**4, 3 * 10**4, 10**5] + ([] if ARGS.quick else [3 * 10**5, 10**6])
    times = []
    for m in sizes:
        t, _, cpu = best_of(lambda m=m: calibrate_magnetometer(sim.mag[:m], field=FIELD), 5)
        times.append(cpu)
        print(f"{'  n = ' + format(m, ',') + ' (wall, cpu s)':<44} {t:>10.4f} {cpu:>10.4f}")
    slope = float(np.polyfit(np.log(sizes), np.log(times), 1)[0])
    print(f"{'slope of log CPU time against log n':<44} {slope:>10.2f}   (1 = linear)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
