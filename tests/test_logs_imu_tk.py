"""imu_tk's .calib files: read, written, and compared with beetlecal on the real logs."""

from pathlib import Path

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.imu_tk import load_imu_tk_calib, save_imu_tk_calib
from beetlecal.model import residuals

ROS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ros-imu-sessions"
G_ROS = 9.81744  # what imu_tk used for these sessions (shared/data/README.md)


def test_the_file_means_what_imu_tk_computes(tmp_path):
    t = np.array([[1.0, 2e-3, -1e-3], [0.0, 1.0, 3e-3], [0.0, 0.0, 1.0]])
    k = np.diag([1.01, 0.98, 1.02])
    b = np.array([0.05, -0.1, 0.2])
    path = tmp_path / "acc.calib"
    rows = lambda a: "\n".join(" ".join(repr(float(v)) for v in r) for r in np.atleast_2d(a))
    path.write_text(rows(t) + "\n\n" + rows(k) + "\n\n" + rows(b[:, None]) + "\n")
    params = load_imu_tk_calib(path)
    raw = np.random.default_rng(0).normal(0, 10, (50, 3))
    np.testing.assert_allclose(params.inverse(raw), (t @ k @ (raw - b).T).T, rtol=1e-12, atol=1e-12)


def test_export_import_keeps_every_observable_quantity(tmp_path):
    truth = bc.AccelParams([1.01, 0.99, 1.02], [0.05, -0.03, 0.02], [1e-3, 2e-3, -1e-3, 5e-4, 3e-4, 1e-3])
    save_imu_tk_calib(truth, tmp_path / "x.calib")
    back = load_imu_tk_calib(tmp_path / "x.calib")
    np.testing.assert_allclose(back.invariants()[:9], truth.invariants()[:9], rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="K2"):
        save_imu_tk_calib(bc.PAPER_TRUE_PARAMS, tmp_path / "y.calib")
    (tmp_path / "bad.calib").write_text("1 0 0\n0 1 0\n\n1 0 0\n")
    with pytest.raises(ValueError, match="expected T"):
        load_imu_tk_calib(tmp_path / "bad.calib")


@pytest.mark.parametrize("session", ["data2", "data3", "data4"])
def test_at_least_as_good_as_imu_tk_on_the_real_logs(session):
    """Residual RMS of |a| - g on static intervals found by an independent detector (imu_tk's way:
    a fixed threshold of 10 x the still start's variance), same session and across sessions."""
    log_path, calib = ROS / session / "acc_data.txt", ROS / session / "test_imu_acc.calib"
    if not log_path.is_file():
        pytest.skip(f"real data not present: {log_path} (it lives in ../shared/data beside the repository)")
    log = bc.load_log(log_path)
    still = log.samples[: int(5 * log.rate_hz)].var(axis=0).sum()
    iv = bc.detect_static(log, threshold=10 * still, window_s=1.51, min_duration_s=1.0)
    ours = bc.calibrate_from_log(log, model=9, g=G_ROS, seed=0)
    theirs = load_imu_tk_calib(calib)
    rms = {
        name: float(np.sqrt(np.mean(residuals(p, iv.means, G_ROS) ** 2)))
        for name, p in (("beetlecal", ours.params), ("imu_tk", theirs))
    }
    print(session, rms)
    assert rms["beetlecal"] <= rms["imu_tk"]
