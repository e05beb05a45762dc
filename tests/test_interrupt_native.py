"""Ctrl-C in the core's long native loops (issue 19): the row loops of the model, the sample
loop of the simulator, a calibration on a million rows and a batch of 100 000 data sets all stop
soon after SIGINT, with KeyboardInterrupt and nothing left running. Each run happens in a child
process, interrupted by ``test_interrupt.interrupt`` (which prints the latency; the issue's
target is 0.1 s, the bound asserted there is looser for a loaded 2-core machine)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from test_interrupt import interrupt

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self and sends POSIX signals")


def test_simulate_static_with_ten_million_samples() -> None:
    interrupt(
        setup="D2400 = np.tile(bc.positions(45), (100, 1))",
        body="bc.simulate_static(P, D2400, samples=10**7, seed=1)",
        after="assert bc.simulate_static(P, bc.positions(45), samples=3, seed=1).shape == (24, 3)",
    )


def test_inverse_of_thirty_million_rows() -> None:
    """The core's row loop, called directly: AccelParams.inverse also copies and checks the rows
    in numpy first (``_checks._as_rows``), which no signal interrupts."""
    interrupt(
        setup="N = np.tile(P.forward(9.8 * bc.positions(45)), (1_250_000, 1)); THETA = P.to_array()",
        body="bc._core.inverse(THETA, N)",
        after="assert P.inverse(N[:24]).shape == (24, 3)",
    )


def test_calibrate_accelerometer_on_960_000_rows() -> None:
    interrupt(
        setup="BIG = np.tile(RAW, (40_000, 1)) + np.random.default_rng(1).normal(0, 1e-3, (960_000, 3))",
        body="bc.calibrate_accelerometer(BIG, seed=1)",
        after="assert bc.calibrate_accelerometer(RAW, seed=1).cost > 0",
    )


def test_the_polish_and_error_bars_of_960_000_rows() -> None:
    """A one-iteration search: the signal lands in the Levenberg-Marquardt polish, its Jacobians,
    normal equations and the error bars' copies of the 960 000 x 12 Jacobian, which poll the
    flag between blocks of rows (they did not: 34-561 ms)."""
    interrupt(
        setup="BIG = np.tile(RAW, (40_000, 1)) + np.random.default_rng(1).normal(0, 1e-3, (960_000, 3))",
        body="bc.calibrate_accelerometer(BIG, optimizer=bc.Bsas(max_iter=1), seed=1)",
        after="assert bc.calibrate_accelerometer(RAW, seed=1).cost > 0",
    )


@pytest.mark.parametrize("dtype", ["float64", "float32", "int32"])
def test_the_public_inverse_and_apply_of_thirty_million_rows(dtype: str) -> None:
    """Through the Python layer: a float64 array is borrowed, another dtype converted once (no
    full copy that no signal interrupts), the NaN check is a pass with no temporary."""
    interrupt(
        setup=f"N = np.tile(np.round(RAW), (1_250_000, 1)).astype({dtype!r}); CAL = bc.calibrate_accelerometer(RAW, "
        "seed=1)",
        body="for _ in range(100): CAL.apply(N)",
        after="assert CAL.apply(N[:24]).shape == (24, 3)",
    )


@pytest.mark.parametrize("function", ["residuals", "jacobian", "cost"])
def test_the_models_residuals_jacobian_and_cost_of_millions_of_rows(function: str) -> None:
    """The cost (one pass of about 0.26 s CPU on 3e7 rows) looks at the flag between blocks that
    keep its bits (whole batches of row groups)."""
    rows = 3_000_000 if function == "jacobian" else 30_000_000
    interrupt(
        setup=f"N = np.tile(RAW, ({rows // 24}, 1))",
        body=f"for _ in range(100): bc.{function}(P, N)",
        after=f"assert np.all(np.isfinite(bc.{function}(P, RAW)))",
    )


def test_calibrate_magnetometer_on_three_million_samples() -> None:
    interrupt(
        setup="MAG = np.tile(bc.simulate_magnetometer(2000, seed=1).mag, (1500, 1)); "
        "bc.calibrate_magnetometer(MAG[:70_000], field=50.0)",  # starts the thread pool before
        body="for _ in range(100): bc.calibrate_magnetometer(MAG, field=50.0)",
        after="assert bc.calibrate_magnetometer(MAG[:2000], field=50.0).hard_iron.shape == (3,)",
    )


def test_calibrate_many_on_100_000_data_sets() -> None:
    interrupt(
        setup="MANY = np.tile(RAW, (100_000, 1, 1)) + np.random.default_rng(1).normal(0, 1e-3, (100_000, 24, 3))",
        body="bc.calibrate_many(MANY, seed=1)",
        after="assert len(bc.calibrate_many(MANY[:2], seed=1)) == 2",
    )


def test_detect_static_on_twenty_million_samples() -> None:
    """The moving statistic's mean and output, the integer check and the still start's quantile
    and first motion were single passes over the whole log that no signal interrupted (1.0-1.1 s
    at load 12); they now look at the flag, or return to Python, between blocks."""
    interrupt(
        setup="L = bc.simulate_log(seed=3); X = np.tile(L.samples, (20_000_000 // len(L.samples), 1))",
        body="for _ in range(100): bc.detect_static(X, L.rate_hz)",
        after="assert len(bc.detect_static(L.samples, L.rate_hz)) > 0",
    )


def test_detect_static_without_a_still_start_on_twenty_million_samples() -> None:
    """No still start: the reference is the 5 % quantile of the whole log's moving variance, which
    np.quantile took in one uninterruptible call of about half a second; it is taken in blocks."""
    interrupt(
        setup="""
        L = bc.simulate_log(seed=3, still_s=0.0)
        X = np.tile(L.samples, (20_000_000 // len(L.samples), 1))
        X[:300] += 3 * np.sin(np.arange(300) / 5.0)[:, None]  # the log starts moving
        """,
        body="for _ in range(100): bc.detect_static(X, L.rate_hz)",
        after="assert 'quantile of the moving variance' in bc.detect_static(X[:50_000], L.rate_hz).threshold_source",
    )


def test_load_log_of_a_large_text_file(tmp_path) -> None:
    path = tmp_path / "big.csv"
    interrupt(
        setup=f"""
        import pandas  # imported before the signal: test_a_ctrl_c_in_the_import_of_pandas has that case
        L = bc.simulate_log(seed=3)
        X = np.tile(L.samples, (1_500_000 // len(L.samples), 1))
        np.savetxt({str(path)!r}, np.column_stack([np.arange(len(X)) / 100.0, X]), delimiter=",",
                   header="t,ax,ay,az", comments="", fmt="%.6f")
        """,
        body=f"for _ in range(100): bc.load_log({str(path)!r})",
        after=f"assert len(bc.load_log({str(path)!r})) > 0",
    )


IMPORT_CHILD = """
import signal
import subprocess
import sys
import time
import numpy as np
import beetlecal as bc
assert "pandas" not in sys.modules
print("started", flush=True)
try:
    try:
        bc.load_log({path!r})  # its first call imports pandas, which takes a good part of a second
        print("finished", flush=True)
    finally:  # a signal that comes after the call (a fast machine) must not end the child
        signal.signal(signal.SIGINT, signal.SIG_IGN)
except KeyboardInterrupt:
    print("interrupted", "pandas" in sys.modules, flush=True)
assert len(bc.load_log({path!r})) == 2000
print("recovered", flush=True)
"""


@pytest.mark.parametrize("delay_s", [0.1, 0.2, 0.3])
def test_a_ctrl_c_in_the_import_of_pandas_leaves_load_log_working(tmp_path, delay_s) -> None:
    """A KeyboardInterrupt that cut the import of pandas short left it half initialised, and the
    next read_csv crashed the interpreter (a segmentation fault; in a notebook, the kernel) at these
    delays, measured: the import is now made with Ctrl-C held until it ends, and then raised."""
    path = tmp_path / "small.csv"
    rows = np.column_stack([np.arange(2000) / 100.0, np.random.default_rng(0).normal(size=(2000, 3))])
    np.savetxt(path, rows, delimiter=",", header="t,ax,ay,az", comments="")
    proc = subprocess.Popen(
        [sys.executable, "-c", IMPORT_CHILD.format(path=str(path))],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "started"
        time.sleep(delay_s)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, (proc.returncode, out, err)
    assert "recovered" in out, (out, err)
