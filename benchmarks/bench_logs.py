"""Benchmark of the log path: a 1-hour 1 kHz text log (3.6 million rows, t ax ay az) loaded by
``load_log`` and segmented by ``detect_static``, against peers measured in the same run:
pandas.read_csv of the same file alone (the parser under load_log), and imu_tk's detector
(re-written in numpy, beetlecal.testing.imu_tk_detector: its cumulative-sum statistic and one
threshold). Wall and CPU time (``time.process_time``) are both printed: on a loaded machine the
wall time measures the neighbours.

Then the accuracy against imu_tk on the real ros-imu sessions (skipped when ../shared/data is
absent): residual RMS of | |a| - g | on the static intervals an independent detector (imu_tk's
statistic at 3, 6 and 10 x the still start's |var|) finds, for our calibration and imu_tk's, fitted
on each session and judged on each (the diagonal is within a session).

    python benchmarks/bench_logs.py            # 1 hour at 1 kHz (target: load + segment < 2 s)
    python benchmarks/bench_logs.py --quick    # 5 minutes at 1 kHz, for CI

Run it on a release build (``maturin develop --release``); the machine's load is printed because
another process on a 2-core machine changes every number. Exits 0 unless something crashes.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import beetlecal as bc

TARGET_S = 2.0


def _write_log(path: Path, minutes: float) -> int:
    """A hand-held session at 1 kHz: a 5-minute simulated block repeated, time continued."""
    block = bc.simulate_log(seed=0, rate_hz=1000.0, holds=60, hold_s=(1.0, 6.0), still_s=5.0)
    _, table = block.table(["t", "ax", "ay", "az"])
    span = len(table) / 1000.0
    repeats = max(1, int(np.ceil(minutes * 60.0 / span)))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t,ax,ay,az\n")
        for k in range(repeats):
            part = table.copy()
            part[:, 0] += k * span
            np.savetxt(fh, part, delimiter=",", fmt="%.9g")
    return repeats * len(table)


def _best(fn, runs: int) -> tuple[float, float, object]:
    """(best wall, best CPU seconds, result) over ``runs`` calls."""
    wall, cpu, out = float("inf"), float("inf"), None
    for _ in range(runs):
        start, start_cpu = time.perf_counter(), time.process_time()
        out = fn()
        wall = min(wall, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    return wall, cpu, out


def _read_csv(path: Path) -> np.ndarray:
    import pandas as pd

    return pd.read_csv(path).to_numpy()


def _imu_tk_detector(samples: np.ndarray) -> int:
    from beetlecal.testing.imu_tk_detector import imu_tk_intervals

    ref = float(np.linalg.norm(samples[:5000].var(axis=0)))
    return len(imu_tk_intervals(samples, 6 * ref, 1001, min_samples=1000))


def _accuracy_table() -> None:
    """Residual RMS (m/s^2) on the real ros-imu sessions, ours and imu_tk's, fitted x judged."""
    from beetlecal.imu_tk import load_imu_tk_calib
    from beetlecal.testing.imu_tk_detector import imu_tk_static_means

    ros = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ros-imu-sessions"
    sessions = ("data2", "data3", "data4")
    if not (ros / "data2" / "acc_data.txt").is_file():
        print(f"accuracy against imu_tk: skipped, {ros} is absent")
        return
    g = 9.81744  # the g imu_tk used for these sessions
    logs = {s: bc.load_log(ros / s / "acc_data.txt") for s in sessions}
    fits = {s: bc.calibrate_from_log(logs[s], model=9, g=g, seed=0).params for s in sessions}
    theirs = {s: load_imu_tk_calib(ros / s / "test_imu_acc.calib") for s in sessions}
    print("accuracy against imu_tk: residual RMS of | |a| - g | (m/s^2) on intervals of imu_tk's statistic")
    print(f"{'fitted':<7}{'judged':<7}{'x':>3} {'n':>4} {'beetlecal':>10} {'imu_tk':>10} {'ratio':>6}")
    for k in (3, 6, 10):
        for a in sessions:
            for b in sessions:
                m = imu_tk_static_means(logs[b].samples, logs[b].rate_hz, 5.0, k, 151)
                ours, their = (float(np.sqrt(np.mean(bc.residuals(p, m, g) ** 2))) for p in (fits[a], theirs[a]))
                print(f"{a:<7}{b:<7}{k:>3} {len(m):>4} {ours:>10.5f} {their:>10.5f} {ours / their:>6.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5 minutes instead of an hour")
    parser.add_argument("--log", type=Path, help="keep the written log here and reuse it when it exists")
    args = parser.parse_args()
    minutes = 5.0 if args.quick else 60.0
    runs = 1 if args.quick else 2
    import pandas  # noqa: F401  (its import, about a second once per process, is not the parser's cost)

    with tempfile.TemporaryDirectory() as tmp:
        path = args.log or Path(tmp) / "session.csv"
        rows = sum(1 for _ in open(path, "rb")) - 1 if path.is_file() else _write_log(path, minutes)
        size = path.stat().st_size / 2**20
        w_load, c_load, log = _best(lambda: bc.load_log(path), runs)
        w_seg, c_seg, iv = _best(lambda: bc.detect_static(log), runs)
        w_csv, c_csv, _ = _best(lambda: _read_csv(path), runs)
        w_tk, c_tk, _ = _best(lambda: _imu_tk_detector(log.samples), runs)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; beetlecal {bc.__version__}")
    print(f"{rows} rows ({rows / 1000 / 60:.0f} min at 1 kHz), {size:.0f} MiB")
    print(f"{'what':<44} {'wall s':>8} {'CPU s':>8}")
    for name, w, c in (
        ("load_log", w_load, c_load),
        (f"detect_static ({len(iv)} intervals)", w_seg, c_seg),
        ("load + segment (ours)", w_load + w_seg, c_load + c_seg),
        ("peer: pandas.read_csv alone", w_csv, c_csv),
        ("peer: imu_tk's detector, one threshold (numpy)", w_tk, c_tk),
    ):
        print(f"{name:<44} {w:>8.3f} {c:>8.3f}")
    print(
        f"target: load + segment < {TARGET_S:g} s for 1 hour{'' if not args.quick else ' (quick: 5 min)'}; "
        f"CPU ratios: load_log / read_csv {c_load / c_csv:.2f}, "
        f"detect_static (all candidates) / imu_tk one threshold {c_seg / c_tk:.2f}"
    )
    _accuracy_table()


if __name__ == "__main__":
    main()
