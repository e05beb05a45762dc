"""Ctrl-C stops a magnetometer fit within 0.1 s (a real SIGINT to a child process), and the package
works afterwards."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="sends POSIX signals")

LATENCY_BOUND_S = 0.1

CHILD = textwrap.dedent("""
    import sys, time
    import beetlecal as bc
    sim = bc.simulate_magnetometer(300_000, motion="uniform", seed=0)
    fit = dict(field=50.0, model="full", accel=sim.accel, acc=sim.acc, loss={loss!r})
    print("started", flush=True)
    try:
        while True:  # each fit is a few passes over the samples; the signal lands inside one
            bc.calibrate_magnetometer(sim.mag, **fit)
    except KeyboardInterrupt:
        print(f"caught {{time.monotonic() - float(sys.stdin.readline()):.4f}}", flush=True)
    cal = bc.calibrate_magnetometer(sim.mag[:3000], field=50.0)
    print(f"recovered {{cal.model}}", flush=True)
""")


@pytest.mark.parametrize("loss", ["l2", "cauchy"])
def test_sigint_stops_a_magnetometer_fit_within_a_tenth_of_a_second(loss: str) -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD.format(loss=loss)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None and child.stdin is not None
        assert child.stdout.readline().strip() == "started"
        time.sleep(1.0)
        child.send_signal(signal.SIGINT)
        child.stdin.write(f"{time.monotonic()}\n")
        child.stdin.flush()
        caught = child.stdout.readline().split()
        assert caught[0] == "caught", caught
        assert float(caught[1]) < LATENCY_BOUND_S, caught
        assert child.stdout.readline().split() == ["recovered", "ellipsoid"]
        assert child.wait(timeout=30) == 0
    finally:
        child.kill()
