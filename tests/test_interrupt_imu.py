"""Ctrl-C in :func:`calibrate_imu_many`: a real SIGINT during its accelerometer halves (one log after
the other in Python) and during its gyroscope batch (every fit in parallel in the core, the GIL
released) ends it with KeyboardInterrupt soon after, nothing left running (``test_interrupt.interrupt``
measures and asserts that; ``pytest -s`` prints the figures)."""

from __future__ import annotations

import sys

import pytest
from test_interrupt import interrupt

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self and sends POSIX signals")

SIMULATED = """
A = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
W = bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0])
L = bc.simulate_imu_log(A, W, holds=10, hold_s=2.0, seed=1)
"""
RECOVERED = "assert len(bc.calibrate_imu_many([(L.acc, L.gyro)] * 2, rate_hz=L.rate_hz, g=L.g)) == 2"


def test_calibrate_imu_many_in_its_accelerometer_halves() -> None:
    interrupt(
        setup=SIMULATED,
        body="bc.calibrate_imu_many([(L.acc, L.gyro)] * 2000, rate_hz=L.rate_hz, g=L.g)",
        after=RECOVERED,
    )


def test_calibrate_imu_many_in_its_gyroscope_batch() -> None:
    """The gyroscope sampled 50 times as fast as the accelerometer (interpolated): in each call the
    core's batch of 16 fits takes most of the time, after the preparation in Python, so the signal
    (3 s into a run of many calls: one call alone can end before it on a quiet machine) lands in a
    batch most of the time. The core looks at the flag once per Levenberg-Marquardt iteration, here
    tens of milliseconds."""
    interrupt(
        setup=SIMULATED
        + """
FINE = np.linspace(L.t[0], L.t[-1], 50 * len(L.t))
GYRO = bc.LogData(np.column_stack([np.interp(FINE, L.t, L.gyro[:, j]) for j in range(3)]), 50 * L.rate_hz,
                  FINE, ("gx", "gy", "gz"), "")
ACC = bc.LogData(L.acc, L.rate_hz, L.t, ("ax", "ay", "az"), "")
""",
        body="for _ in range(100): bc.calibrate_imu_many([(ACC, GYRO)] * 16, g=L.g)",
        after=RECOVERED,
        wait_s=3.0,
    )
