"""The gyroscope calibration on real recordings in ../shared/data (skipped when absent): fitted on each
ros-imu session and judged on the other two by the closure RMS of their motions, against imu_tk's
calibration of the fitting session (its test_imu_gyro.calib) and against a bias-only correction.
Every row judges on the tested session's own motions, gravity directions and still-start bias.

Measured (`pytest tests/test_gyro_real.py -s -k cross` prints the table), closure RMS in degrees:

    fitted -> tested   ours (Huber)   imu_tk   bias only   ours, least squares
    data2  -> data3       0.202        0.256     0.298        0.225
    data2  -> data4       0.350        0.396     0.341        0.389
    data3  -> data2       0.476        0.485     0.569        0.488
    data3  -> data4       0.356        0.361     0.341        0.346
    data4  -> data2       0.546        0.590     0.569        0.538
    data4  -> data3       0.263        0.298     0.298        0.257

Least squares loses one pair (data3 -> data2, by 0.6 %; two, by 2.2 % and 0.5 %, while motion 22 of
data2 was wrongly dropped as clipped because quantisation revisits an extreme): one motion of data2
closes at 1.5 degrees against 0.1-0.5 for the others and carries a large share of that fit's cost.
Huber's loss (the default) bounds it. The closest pairs are within the sampling scatter of the
closure RMS (a paired bootstrap over the tested motions, before that fix, gave ours / imu_tk 0.985
[0.955, 1.070] for data3 -> data4, 0.982 [0.961, 1.004] for data3 -> data2): "no worse in every
pair" holds here, but is not a margin to lean on."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import beetlecal as bc

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
ROS = DATA / "ros-imu-sessions"
SESSIONS = ("data2", "data3", "data4")
G_ROS = 9.81744  # the g imu_tk used for these sessions (README of the data)

pytestmark = pytest.mark.skipif(
    not (ROS / "data2" / "gyro_data.txt").is_file(),
    reason="../shared/data/ros-imu-sessions (real recordings with gyro) is not beside the repo",
)


@pytest.fixture(scope="module")
def sessions():
    out = {}
    for s in SESSIONS:
        acc, gyro = bc.load_log(ROS / s / "acc_data.txt"), bc.load_log(ROS / s / "gyro_data.txt")
        cal = bc.calibrate_imu(acc, gyro, g=G_ROS, accel_model=9, gyro_model=12)
        out[s] = (
            acc,
            gyro,
            cal,
            bc.calibrate_gyroscope(
                gyro.sensor("gyro"),
                t=gyro.time,
                intervals=cal.accel.intervals,
                accel=cal.accel,
                acc_t=acc.time,
                loss="linear",
            ),
        )
    return out


def _closure_rms(params: bc.GyroParams, tested) -> float:
    """Closure RMS (deg) of params on a session's motions, with that session's own still-start bias."""
    acc, gyro, cal, _ = tested
    judged = bc.GyroParams(params.misalignment, params.scale, cal.gyro.params.bias)
    errors = bc.closure_errors(
        judged, gyro.sensor("gyro"), t=gyro.time, intervals=cal.accel.intervals, accel=cal.accel, acc_t=acc.time
    )
    return float(np.sqrt(np.mean(errors**2)))


@pytest.mark.parametrize(("fitted", "tested"), list(itertools.permutations(SESSIONS, 2)))
def test_cross_session_closure_no_worse_than_imu_tk(sessions, fitted, tested):
    ours = sessions[fitted][2].gyro.params
    imu_tk = bc.GyroParams.from_imu_tk(ROS / fitted / "test_imu_gyro.calib")
    row = {
        name: _closure_rms(p, sessions[tested])
        for name, p in (
            ("ours", ours),
            ("imu_tk", imu_tk),
            ("bias only", bc.GyroParams()),
            ("ours, least squares", sessions[fitted][3].params),
        )
    }
    print(f"fitted {fitted} tested {tested}: " + ", ".join(f"{k} {v:.3f} deg" for k, v in row.items()))
    assert row["ours"] <= row["imu_tk"]


def test_cross_session_closure_lower_than_imu_tk_on_average(sessions):
    pairs = list(itertools.permutations(SESSIONS, 2))
    ours = [_closure_rms(sessions[a][2].gyro.params, sessions[b]) for a, b in pairs]
    theirs = [_closure_rms(bc.GyroParams.from_imu_tk(ROS / a / "test_imu_gyro.calib"), sessions[b]) for a, b in pairs]
    assert np.mean(ours) < 0.95 * np.mean(theirs)  # measured: 0.92


def test_each_session_gets_error_bars_and_a_clean_fit(sessions):
    for s in SESSIONS:
        gyro = sessions[s][2].gyro
        assert np.all(np.isfinite(gyro.std[:9]))
        assert gyro.closure_rms_deg <= np.sqrt(np.mean(gyro.closure_start_deg**2))
        assert np.all(np.abs(gyro.params.scale - 1) < 0.05), gyro.params.scale  # a rad/s gyro


IMUCAL = DATA / "imucal-six-faces"


@pytest.mark.skipif(not IMUCAL.is_dir(), reason="../shared/data/imucal-six-faces is not beside the repo")
def test_ferraris_turns_match_imucal():
    """x_rot, y_rot, z_rot are 360 degree turns about each axis: M = T K from them against imucal's
    inv(R_g) inv(K_g), rows compared up to the sign of the turn (imucal's R_g has a -1 diagonal)."""
    import json

    import pandas as pd

    data = pd.read_csv(IMUCAL / "annotated_session.csv")
    gyro = {p: g[["gyr_x", "gyr_y", "gyr_z"]].to_numpy(float) for p, g in data.groupby("part")}
    static = np.concatenate([gyro[p] for p in ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")])
    params = bc.calibrate_gyroscope_ferraris(
        {a: gyro[f"{a}_rot"] for a in "xyz"}, rate_hz=204.8, bias=static.mean(axis=0)
    )
    reference = json.loads((IMUCAL / "ferraris_reference.json").read_text())
    theirs = np.radians(np.linalg.inv(np.array(reference["R_g"])) @ np.linalg.inv(np.array(reference["K_g"])))
    theirs *= np.sign(np.diag(theirs))[:, None]
    print("Ferraris M = T K (rad/s per count), ours:\n", params.M, "\nimucal:\n", theirs)
    np.testing.assert_allclose(params.M, theirs, atol=1e-3 * np.abs(theirs).max())  # measured: 1.4e-4 of it
