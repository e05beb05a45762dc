"""Benchmark of the IMU calibration (issue 15): accelerometer plus gyroscope of an 8.5-minute 100 Hz
simulated log (51 000 samples, 40 holds), against the numpy/scipy reference (gyro stage, same start,
weights and motions) and against imu_tk (its calibrateAccGyro, timed by its own driver) when it is
built. Prints times and ratios measured in this run; never fails on a number.

    python benchmarks/bench_gyro.py [--quick] [--imu-tk PATH_TO_imu_tk_calib]

imu_tk: ``sh ../shared/peers/imu_tk/build.sh OUT`` (Debian: g++ libeigen3-dev libceres-dev libboost-dev).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import beetlecal as bc
from beetlecal import gyro as gyro_module
from beetlecal.testing import gyro_reference as ref

G = 9.80665
HERE = Path(__file__).resolve().parent
SESSIONS = HERE.parents[1] / "shared" / "data" / "ros-imu-sessions"


def simulated_log(seed: int = 1) -> bc.SimulatedImuLog:
    """8.5 minutes at 100 Hz: a still start, 40 holds of about 10 s, two turns before each; the
    accelerometer in m/s^2 and the gyroscope in rad/s with small errors (as imu_tk expects them)."""
    acc = bc.AccelParams([1.01, 0.99, 1.005], [0.05, -0.03, 0.02], [0.0, 0.0, 0.002, 0.0, 0.0005, -0.001])
    gyro = bc.GyroParams([0.002, -0.003, 0.004, 0.001, -0.002, 0.003], [1.01, 0.99, 1.003], [0.01, -0.005, 0.003])
    return bc.simulate_imu_log(acc, gyro, holds=40, hold_s=10.15, noise=(0.02, 0.003), seed=seed, still_s=8.0)


def best_of(repeats: int, run, clock=time.perf_counter):
    """The shortest of ``repeats`` runs on ``clock`` (wall time by default; process CPU time, which
    a machine shared with other jobs inflates far less, with ``time.process_time``)."""
    times, out = [], None
    for _ in range(repeats):
        start = clock()
        out = run()
        times.append(clock() - start)
    return min(times), out


def wall_and_cpu(repeats: int, run):
    """(best wall time, best CPU time of this process, the last result) of ``repeats`` runs. The CPU
    time counts every thread of the process (rayon's included): above the wall time when the work
    ran in parallel, close to it otherwise."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        out = run()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return min(walls), min(cpus), out


def imu_tk_time(exe: str, t, acc, gyro, g: float) -> float | None:
    """imu_tk's own timing of its calibrateAccGyro call on the log (written as its ASCII files)."""
    with tempfile.TemporaryDirectory() as tmp:
        a, w = os.path.join(tmp, "acc.txt"), os.path.join(tmp, "gyro.txt")
        np.savetxt(a, np.column_stack([t, acc]), fmt="%.9g", delimiter="\t")
        np.savetxt(w, np.column_stack([t, gyro]), fmt="%.9g", delimiter="\t")
        out = subprocess.run(
            [exe, a, w, str(g), "5", "1", os.path.join(tmp, "a.calib"), os.path.join(tmp, "g.calib"), "0", "151"],
            check=False,
            capture_output=True,
            text=True,
            timeout=600,
        ).stdout
    found = re.search(r"TIME calibrateAccGyro_s=([0-9.eE+-]+)", out)
    return float(found.group(1)) if found else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repetition, no real sessions")
    parser.add_argument(
        "--imu-tk", default=os.environ.get("IMU_TK_CALIB") or shutil.which("imu_tk_calib") or "imu_tk_calib"
    )
    args = parser.parse_args()
    repeats = 1 if args.quick else 5
    log = simulated_log()
    print(f"simulated log: {len(log.t)} samples, {log.t[-1] / 60:.2f} min at {log.rate_hz:g} Hz")
    whole, whole_cpu, cal = wall_and_cpu(repeats, lambda: bc.calibrate_imu(log.acc, log.gyro, t=log.t, g=G))
    accel_only, accel_cpu, _ = wall_and_cpu(
        repeats, lambda: bc.calibrate_from_log(log.acc, log.rate_hz, g=G, model=9, seed=0)
    )
    iv = cal.accel.intervals
    gyro_only, gyro_cpu, _ = wall_and_cpu(
        repeats, lambda: bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=iv, acc_t=log.t, accel=cal.accel)
    )
    print(
        f"  {len(iv)} static intervals, {len(cal.gyro.closure_deg)} motions, gyro closure RMS "
        f"{cal.gyro.closure_rms_deg:.4f} deg, {cal.gyro.message}"
    )
    print(f"machine load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"beetlecal accel + gyro (calibrate_imu): {1e3 * whole:8.1f} ms wall, {1e3 * whole_cpu:8.1f} ms CPU")
    print(f"  of which accelerometer (detect + fit):  {1e3 * accel_only:8.1f} ms wall, {1e3 * accel_cpu:8.1f} ms CPU")
    print(f"  of which gyroscope (Huber, default):    {1e3 * gyro_only:8.1f} ms wall, {1e3 * gyro_cpu:8.1f} ms CPU")
    spans = gyro_module._spans(iv, log.t)
    dirs, _ = gyro_module._directions(cal.accel, iv, len(spans))
    used, ranges, _ = gyro_module._select_motions(log.t, spans, np.zeros(len(log.t), bool), gyro_module.MAX_MOTION_S)
    used_a = np.asarray(used)
    free = np.flatnonzero(cal.gyro.free)
    linear, linear_cpu, lin = wall_and_cpu(
        repeats,
        lambda: bc.calibrate_gyroscope(
            log.gyro, t=log.t, intervals=iv, acc_t=log.t, accel=cal.accel, loss="linear", preset=cal.gyro.preset
        ),
    )
    scipy_time, scipy_cpu, out = wall_and_cpu(
        1,
        lambda: ref.calibrate(
            log.t, log.gyro, ranges, dirs[used_a], dirs[used_a + 1], np.ones(len(used_a)), lin.preset.to_array(), free
        ),
    )
    gap = np.max(np.abs((out["theta"][free] - lin.x[free]) / lin.std[free]))
    print(
        f"least-squares gyro stage from the same start: beetlecal {1e3 * linear:8.1f} ms wall, "
        f"{1e3 * linear_cpu:8.1f} ms CPU; scipy reference {1e3 * scipy_time:8.1f} ms wall, "
        f"{1e3 * scipy_cpu:8.1f} ms CPU"
    )
    print(
        f"  beetlecal {scipy_time / linear:.1f}x faster (wall), {scipy_cpu / linear_cpu:.1f}x (CPU); "
        f"answers within {gap:.3f} std. Whole accel + gyro vs the scipy gyro stage alone: "
        f"{scipy_time / whole:.1f}x (wall), {scipy_cpu / whole_cpu:.1f}x (CPU)"
    )
    if os.path.isfile(args.imu_tk) and os.access(args.imu_tk, os.X_OK):
        theirs = imu_tk_time(args.imu_tk, log.t, log.acc, log.gyro, G)
        if theirs is not None:
            print(
                f"imu_tk calibrateAccGyro (its own timer, wall): {1e3 * theirs:8.1f} ms "
                f"(beetlecal accel + gyro {theirs / whole:.1f}x faster, wall against wall)"
            )
        if not args.quick and SESSIONS.is_dir():
            for s in ("data2", "data3", "data4"):
                acc, gyro = bc.load_log(SESSIONS / s / "acc_data.txt"), bc.load_log(SESSIONS / s / "gyro_data.txt")
                ours, _ = best_of(3, lambda acc=acc, gyro=gyro: bc.calibrate_imu(acc, gyro, g=9.81744))
                theirs = imu_tk_time(args.imu_tk, acc.time, acc.samples, gyro.samples, 9.81744)
                if theirs is not None:
                    print(
                        f"  session {s}: beetlecal {1e3 * ours:7.1f} ms, imu_tk {1e3 * theirs:7.1f} ms "
                        f"({theirs / ours:.1f}x)"
                    )
    else:
        print(f"imu_tk: not timed ({args.imu_tk} is not built; see the module docstring)")


if __name__ == "__main__":
    main()
