"""The command line: demo, calibrate, apply, and one-line errors."""

import subprocess
import sys

import numpy as np
import pytest

import beetlecal as bc


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "beetlecal", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_demo_prints_truth_estimates_and_invariants():
    out = run("demo", "--seed", "3")
    assert out.returncode == 0, out.stderr
    for text in ("K_ax", "K2_az", "paper's procedure rerun", "default", "Cramer-Rao", "MMt_xy", "S_axy+S_azy"):
        assert text in out.stdout
    # The column is the procedure rerun here, not the paper's published numbers; and a misalignment
    # term alone carries no error bar (only the observable sums do).
    assert "paper rerun" in out.stdout and " paper\n" not in out.stdout
    s_lines = [line for line in out.stdout.splitlines() if line.strip().startswith(("S_axz ", "S_ayx "))]
    assert len(s_lines) == 2 and all("(gauge)" in line for line in s_lines)


def simulated_log(path, seed=0, rate=100.0):
    """A log of 24 holds of 3 s at the design's positions with 1 s turns between them, in m/s^2 units
    (a sensor with K near 1)."""
    rng = np.random.default_rng(seed)
    truth = bc.AccelParams([1.01, 0.99, 1.02], [0.05, -0.03, 0.02], [1e-3, 2e-3, -1e-3, 5e-4, 0, 1e-3], [0, 0, 0])
    dirs = bc.positions(45)
    rows = []
    for i, d in enumerate(dirs):
        hold = np.repeat(d[None, :] * 9.81, int(3 * rate), axis=0)
        nxt = dirs[(i + 1) % len(dirs)]
        t = np.linspace(0, 1, int(rate))[:, None]
        turn = (1 - t) * d + t * nxt
        turn = 9.81 * turn / np.linalg.norm(turn, axis=1, keepdims=True) + rng.normal(0, 0.5, turn.shape)
        rows += [hold + rng.normal(0, 0.01, hold.shape), turn]
    force = np.vstack(rows)
    raw = truth.forward(force)
    time = np.arange(raw.shape[0]) / rate
    np.savetxt(path, np.column_stack([time, raw]), delimiter="\t", fmt="%.9g")
    return truth


def test_calibrate_then_apply(tmp_path):
    log = tmp_path / "log.txt"
    truth = simulated_log(log)
    cal = tmp_path / "cal.json"
    out = run("calibrate", str(log), "--g", "9.81", "--model", "9", "--out", str(cal))
    assert out.returncode == 0, out.stderr
    assert "static intervals" in out.stdout and "residual RMS" in out.stdout
    fitted = bc.AccelCalibration.from_json(str(cal))
    assert np.allclose(fitted.invariants[6:9], truth.invariants()[6:9], atol=1e-3)
    csv = tmp_path / "calibrated.csv"
    out = run("apply", str(cal), str(log), "--out", str(csv))
    assert out.returncode == 0, out.stderr
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape[1] == 4
    still = np.linalg.norm(table[10:250, 1:], axis=1)
    assert np.allclose(still, 9.81, atol=0.05)


@pytest.mark.parametrize(
    "args, text",
    [
        (("calibrate", "no-such-file.txt", "--rate", "100"), "no-such-file.txt"),
        (("apply", "no-such-cal.json", "no-such-file.txt"), "no-such-cal.json"),
    ],
)
def test_errors_are_one_line_without_traceback(tmp_path, args, text):
    out = run(*args, cwd=tmp_path)
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and text in out.stderr


def test_no_static_intervals_is_one_line(tmp_path):
    log = tmp_path / "moving.txt"
    rng = np.random.default_rng(1)
    np.savetxt(log, np.column_stack([np.arange(3000) / 100.0, rng.normal(0, 5, (3000, 3))]), fmt="%.6g")
    out = run("calibrate", str(log), "--rate", "100")
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
