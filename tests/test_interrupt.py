"""Ctrl-C: a real SIGINT stops every long native run promptly with KeyboardInterrupt and leaves
nothing running.

Each run happens in a child process (``sys.executable -c ...``) that prints "started" just
before the call; the parent waits, sends SIGINT and then writes the time it sent it (the
system-wide monotonic clock) to the child's stdin. The child measures the latency from that
time to the moment its ``except KeyboardInterrupt`` runs, checks that no thread is left and no
CPU is burnt afterwards, checks that the package still works, prints all that and re-raises, so
the process ends with a KeyboardInterrupt traceback. The latency bound (0.5 s) is loose on
purpose (a loaded 2-core machine); the native loops look for signals every iteration or every
20 ms, so the figures printed (``pytest -s``) are normally a few milliseconds.

Every run is made endless on purpose: a huge ``max_iter`` with step and antenna decays of
1 - 1e-9, so that the search never reaches its resolution and stops early on its own.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self and sends POSIX signals")

LATENCY_BOUND_S = 0.5  # loose for a loaded 2-core machine; typical figures are milliseconds
ENDLESS = "max_iter=10**9, step_decay=1 - 1e-9, antenna_decay=1 - 1e-9"

CHILD = """
import os, sys, time, warnings
import numpy as np
import beetlecal as bc
warnings.simplefilter("ignore")

def threads():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("Threads:"):
                return int(line.split()[1])

P = bc.PAPER_TRUE_PARAMS
RAW = bc.simulate_static(P, bc.positions(45), seed=1)
BATCH = np.stack([bc.simulate_static(P, bc.positions(45), seed=s) for s in range(16)])
{setup}
baseline = threads()
print("started", flush=True)
try:
{body}
except KeyboardInterrupt:
    caught = time.monotonic()
    sent = float(sys.stdin.readline())
    print(f"latency {{caught - sent:.6f}}", flush=True)
    cpu0 = sum(os.times()[:2])
    time.sleep(0.5)
    print(f"cpu_after {{sum(os.times()[:2]) - cpu0:.6f}}", flush=True)
    deadline = time.monotonic() + 3.0
    while threads() > baseline and time.monotonic() < deadline:
        time.sleep(0.01)
    print(f"threads {{threads()}} baseline {{baseline}}", flush=True)
{after}
    print("recovered", flush=True)
    raise
print("finished", flush=True)
"""


def _readline(proc: subprocess.Popen, timeout: float) -> str:
    assert proc.stdout is not None
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout):
            return ""
    return proc.stdout.readline()


def interrupt(body: str, *, setup: str = "", after: str = "pass", wait_s: float = 0.5) -> dict[str, float]:
    """Runs ``body`` in a child, interrupts it with SIGINT ``wait_s`` after it started (longer to
    reach a later stage of the run), returns what the child measured."""
    code = CHILD.format(
        setup=textwrap.dedent(setup),
        body=textwrap.indent(textwrap.dedent(body), "    "),
        after=textwrap.indent(textwrap.dedent(after), "    "),
    )
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "RUST_BACKTRACE": "0"}
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        first = _readline(proc, timeout=120.0)
        if first.strip() != "started":
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"the child did not start: {first!r}{out}\n{err}")
        time.sleep(wait_s)  # let the run get deep into its native loop
        assert proc.poll() is None, "the run ended before the signal"
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        assert proc.stdin is not None
        proc.stdin.write(f"{sent!r}\n")
        proc.stdin.flush()
        out, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert "finished" not in out, "the run was not interrupted"
    assert "KeyboardInterrupt" in err and "Traceback" in err, f"no KeyboardInterrupt traceback:\n{out}\n{err}"
    assert "PanicException" not in err, err
    assert proc.returncode in (-signal.SIGINT, 128 + signal.SIGINT, 1), (proc.returncode, err)
    figures: dict[str, float] = {}
    for line in out.splitlines():
        key, _, rest = line.partition(" ")
        if key in ("latency", "cpu_after"):
            figures[key] = float(rest)
        elif key == "threads":
            now, _, base = rest.partition(" baseline ")
            figures["threads"], figures["baseline"] = float(now), float(base)
    assert "recovered" in out, f"the package did not work after the interrupt:\n{out}\n{err}"
    assert {"latency", "cpu_after", "threads"} <= figures.keys(), out
    assert figures["latency"] < LATENCY_BOUND_S, figures
    assert figures["threads"] <= figures["baseline"], "threads were left running"
    assert figures["cpu_after"] < 0.25, "something kept computing after the interrupt"
    return figures


def test_minimize_with_a_slow_python_objective() -> None:
    interrupt(
        setup="""
        def slow(x):
            time.sleep(0.002)
            return float(x @ x)
        """,
        body=f"bc.Bsas({ENDLESS}, seed=1).minimize(slow, np.ones(4))",
        after="assert bc.Bsas(max_iter=5, seed=1).minimize(lambda x: float(x @ x), np.ones(4)).nit == 5",
    )


@pytest.mark.parametrize("vectorized", [False, True])
def test_minimize_with_a_huge_max_iter(vectorized: bool) -> None:
    fun = "lambda X: np.sum(X * X, axis=1)" if vectorized else "lambda x: float(x @ x)"
    interrupt(
        body=f"bc.Bsas({ENDLESS}, seed=1).minimize({fun}, np.ones(4), vectorized={vectorized})",
        after="assert bc.Bsas(max_iter=5, seed=1).minimize(lambda x: float(x @ x), np.ones(4)).nit == 5",
    )


@pytest.mark.parametrize("procedure", ["staged", "joint"])
def test_calibrate_accelerometer_with_a_huge_max_iter(procedure: str) -> None:
    interrupt(
        body=f"bc.calibrate_accelerometer(RAW, procedure={procedure!r}, loss='l1', optimizer=bc.Bsas({ENDLESS}), "
        "seed=1)",
        after="assert bc.calibrate_accelerometer(RAW, optimizer=bc.Bsas(max_iter=5), seed=1).success",
    )


@pytest.mark.parametrize("procedure", ["staged", "joint"])
def test_calibrate_many_with_a_huge_max_iter(procedure: str) -> None:
    interrupt(
        body=f"bc.calibrate_many(BATCH, procedure={procedure!r}, optimizer=bc.Bsas({ENDLESS}), seed=1)",
        after="assert len(bc.calibrate_many(BATCH[:3], optimizer=bc.Bsas(max_iter=5), seed=1)) == 3",
    )


def test_monte_carlo_with_a_huge_max_iter() -> None:
    interrupt(
        setup="from beetlecal import experiments",
        body=f"""
        experiments.monte_carlo(
            runs=64, progress=False,
            methods={{"endless": dict(procedure="staged", loss="l1", rounds=1, optimizer=bc.Bsas({ENDLESS}))}})
        """,
        after="assert experiments.monte_carlo(runs=2, progress=False, "
        "methods={'quick': dict(optimizer=bc.Bsas(max_iter=5))}).runs == 2",
    )
