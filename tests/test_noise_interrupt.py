"""Ctrl-C stops a long allan_deviation promptly (a real SIGINT to a child process)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="sends POSIX signals")

CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from beetlecal.noise import allan_deviation
    x = np.random.default_rng(0).normal(size=(200_000, 2))
    print("started", flush=True)
    try:
        allan_deviation(x, 100.0, taus="all", kind={kind!r})  # ~10^10 terms: endless
        print("finished", flush=True)
    except KeyboardInterrupt:
        print(f"caught {{time.monotonic() - float(sys.stdin.readline()):.4f}}", flush=True)
""")


@pytest.mark.parametrize("kind", ["overlapping", "modified"])
def test_sigint_stops_a_long_deviation_within_half_a_second(kind: str) -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD.format(kind=kind)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None and child.stdin is not None
        assert child.stdout.readline().strip() == "started"
        time.sleep(0.5)
        child.send_signal(signal.SIGINT)
        child.stdin.write(f"{time.monotonic()}\n")
        child.stdin.flush()
        line = child.stdout.readline().split()
        assert line[0] == "caught", line
        assert float(line[1]) < 0.5
        assert child.wait(timeout=10) == 0
    finally:
        child.kill()
