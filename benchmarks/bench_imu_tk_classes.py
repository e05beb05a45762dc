"""beetlecal against the real imu_tk on simulated logs of every class of issue 14 (the classes of
tests/test_imu_tk_classes.py: rates 10 Hz-2 kHz, holds 1-60 s, noise 1e-4..1e-1 m/s^2, a still
start or none, mostly moving, counts with and without an offset, g, m/s^2). Each log is written as
imu_tk's ASCII files (``t x y z``; the gyroscope file all zeros: only the accelerometer is
compared) and calibrated by imu_tk's driver with what a user would pass (the still start's length
or 5 s, a window of about 1 s, 32768 as the starting bias of offset-binary counts).

Printed per class and seed: the residual RMS of | |a| - g | (m/s^2, or the data's unit per m/s^2
for counts and g) on the intervals of the independent detector at 3 x the first hold's |var|, for
beetlecal (``calibrate_from_log`` defaults), imu_tk and the truth, on the recording itself and on
another recording of the same sensor, the ratios ours / imu_tk, the numpy clone's RMS (it should
equal imu_tk's), and times (beetlecal wall and CPU; imu_tk's own timer of calibrateAccGyro and the
process's wall time). Never fails on a number.

    python benchmarks/bench_imu_tk_classes.py [--seeds 1 2] [--imu-tk PATH_TO_imu_tk_calib]

imu_tk: ``sh ../shared/peers/imu_tk/build.sh OUT`` (Debian: g++ libeigen3-dev libceres-dev libboost-dev).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import beetlecal as bc
from beetlecal.imu_tk import load_imu_tk_calib

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
from test_imu_tk_classes import (  # noqa: E402  (the classes, settings and judge live with the test)
    CLASSES,
    _rms,
    another_recording,
    imu_tk_settings,
    judge_means,
)

from beetlecal.testing.imu_tk_calibration import imu_tk_calibrate  # noqa: E402


def run_imu_tk(exe: str, sim: bc.SimulatedLog, settings: dict) -> tuple[bc.AccelParams | None, float, float]:
    """(imu_tk's calibration or None when it fails, its own time of calibrateAccGyro, process wall)."""
    with tempfile.TemporaryDirectory() as tmp:
        acc, gyro = os.path.join(tmp, "acc.txt"), os.path.join(tmp, "gyro.txt")
        t = np.asarray(sim.time) * {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[sim.time_unit]
        np.savetxt(acc, np.column_stack([t, sim.samples]), fmt="%.10g", delimiter="\t")
        np.savetxt(gyro, np.column_stack([t, np.zeros_like(sim.samples)]), fmt="%.10g", delimiter="\t")
        calib = os.path.join(tmp, "a.calib")
        args = [str(sim.g), repr(settings["init_still_s"]), "1", calib, os.path.join(tmp, "g.calib")]
        start = time.perf_counter()
        out = subprocess.run(
            [exe, acc, gyro, *args, repr(settings["bias0"]), str(settings["win_size"])],
            check=False,
            capture_output=True,
            text=True,
            timeout=600,
        )
        wall = time.perf_counter() - start
        found = re.search(r"TIME calibrateAccGyro_s=([0-9.eE+-]+)", out.stdout)
        own = float(found.group(1)) if found else float("nan")
        failed = out.returncode != 0 or "CALIBRATION FAILED" in out.stdout
        return (None if failed else load_imu_tk_calib(calib)), own, wall


def _fmt(v: float | None) -> str:
    return "       -" if v is None else f"{v:8.2e}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--imu-tk", default=os.environ.get("IMU_TK_CALIB") or shutil.which("imu_tk_calib") or "imu_tk_calib"
    )
    args = parser.parse_args()
    if not (os.path.isfile(args.imu_tk) and os.access(args.imu_tk, os.X_OK)):
        print(f"imu_tk: skipped ({args.imu_tk} is not built; see the module docstring)")
        return
    warnings.simplefilter("ignore")  # under-determined models fall back with a warning; the table says it
    print(f"machine load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(
        f"{'class':28s} {'seed':>4s} | {'same recording: ours':>20s} {'imu_tk':>8s} {'truth':>8s} {'ratio':>6s} | "
        f"{'another: ours':>13s} {'imu_tk':>8s} {'truth':>8s} {'ratio':>6s} | {'clone':>8s} | "
        f"{'ours ms':>7s} {'cpu ms':>7s} {'imu_tk ms':>9s} {'proc ms':>7s}"
    )
    for name, kw in CLASSES:
        for seed in args.seeds:
            sim = bc.simulate_log(seed=seed, **kw)
            wall, cpu = time.perf_counter(), time.process_time()
            try:
                ours = bc.calibrate_from_log(sim.samples, sim.rate_hz, g=sim.g, seed=0).params
            except ValueError:
                ours = None
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            settings = imu_tk_settings(sim, kw)
            theirs, own, proc = run_imu_tk(args.imu_tk, sim, settings)
            clone = imu_tk_calibrate(sim.time, sim.samples, sim.g, **settings)
            same = judge_means(sim, 3)
            other = judge_means(another_recording(kw, sim, seed), 3)
            rms = {
                (who, where): None if p is None else _rms(p, m, sim.g)
                for who, p in (("ours", ours), ("imu_tk", theirs), ("truth", sim.truth))
                for where, m in (("same", same), ("other", other))
            }
            ratio = {
                w: f"{rms[('ours', w)] / rms[('imu_tk', w)]:6.3f}" if ours and theirs else "     -"
                for w in ("same", "other")
            }
            print(
                f"{name:28s} {seed:4d} | {_fmt(rms[('ours', 'same')]):>20s} {_fmt(rms[('imu_tk', 'same')])} "
                f"{_fmt(rms[('truth', 'same')])} {ratio['same']} | {_fmt(rms[('ours', 'other')]):>13s} "
                f"{_fmt(rms[('imu_tk', 'other')])} {_fmt(rms[('truth', 'other')])} {ratio['other']} | "
                f"{_fmt(_rms(clone.params, same, sim.g) if clone.ok else None)} | {1e3 * wall:7.1f} {1e3 * cpu:7.1f} "
                f"{1e3 * own:9.1f} {1e3 * proc:7.1f}",
                flush=True,
            )
    print("ours: calibrate_from_log defaults (model 15, falling back when not determined); '-': refused or failed")


if __name__ == "__main__":
    main()
