"""Checks on real recordings in ../shared/data (skipped when absent): the ros-imu sessions against the
imu_tk calibrations shipped beside them, and the imucal six-face recording against imucal's Ferraris fit."""

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from beetlecal.calibrate import calibrate_from_log
from beetlecal.logs import load_log

from conftest import DATA

ROS = DATA / "ros-imu-sessions"
IMUCAL = DATA / "imucal-six-faces"
SESSIONS = ("data2", "data3", "data4")
# The g that imu_tk used for these sessions (README of the data).
G_ROS = 9.81744

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data (real recordings) is not beside the repo")


def imu_tk_apply(path: Path, raw: np.ndarray) -> np.ndarray:
    """imu_tk's model a = T K (raw - b), file layout: 3 lines T, 3 lines K, 3 lines b."""
    rows = [list(map(float, line.split())) for line in path.read_text().splitlines() if line.strip()]
    t, k, b = np.array(rows[0:3]), np.array(rows[3:6]), np.array(rows[6:9]).ravel()
    return (t @ k @ (raw - b).T).T


def rms_norm_error(force: np.ndarray, g: float) -> float:
    return float(np.sqrt(np.mean((np.linalg.norm(force, axis=1) - g) ** 2)))


@pytest.fixture(scope="module")
def ros():
    fits = {}
    for s in SESSIONS:
        log = load_log(ROS / s / "acc_data.txt")
        fits[s] = calibrate_from_log(log, log.rate_hz, g=G_ROS, model=9, seed=0)
    return fits


@pytest.mark.parametrize("session", SESSIONS)
def test_own_session_no_worse_than_imu_tk(ros, session):
    cal = ros[session]
    means = cal.intervals.means
    ours = rms_norm_error(cal.apply(means), G_ROS)
    theirs = rms_norm_error(imu_tk_apply(ROS / session / "test_imu_acc.calib", means), G_ROS)
    assert ours <= theirs, f"{session}: residual RMS ours {ours:.5f} m/s^2, imu_tk {theirs:.5f} m/s^2"


@pytest.mark.parametrize(("fitted", "tested"), list(itertools.permutations(SESSIONS, 2)))
def test_cross_session_no_worse_than_imu_tk(ros, fitted, tested):
    means = ros[tested].intervals.means
    ours = rms_norm_error(ros[fitted].apply(means), G_ROS)
    theirs = rms_norm_error(imu_tk_apply(ROS / fitted / "test_imu_acc.calib", means), G_ROS)
    assert ours <= theirs, f"fitted on {fitted}, tested on {tested}: ours {ours:.5f}, imu_tk {theirs:.5f} m/s^2"


@pytest.fixture(scope="module")
def six_faces():
    log = load_log(IMUCAL / "annotated_session.csv", rate_hz=204.8)
    return calibrate_from_log(log, 204.8, model=6, seed=0)


def test_six_faces_scale_matches_ferraris(six_faces):
    reference = json.loads((IMUCAL / "ferraris_reference.json").read_text())
    k_ref = np.diag(np.array(reference["K_a"]))
    relative = np.abs(np.abs(six_faces.x[:3]) - k_ref) / k_ref
    assert six_faces.intervals.orientations >= 6
    assert np.all(relative < 5e-3), f"scale factors {six_faces.x[:3]}, imucal {k_ref}, relative difference {relative}"
    # Six means for six parameters: no scatter to measure, the white noise within sets the errors.
    assert np.all(six_faces.std[:6] > 0) and six_faces.verdict.startswith("unchecked")


def test_six_faces_norms_are_g(six_faces):
    norms = np.linalg.norm(six_faces.apply(six_faces.intervals.means), axis=1)
    assert np.all(np.abs(norms - 9.80665) < 0.01)


def test_too_few_orientations_for_model_15():
    log = load_log(IMUCAL / "annotated_session.csv", rate_hz=204.8)
    # six faces determine scale and bias only: model 6 is fitted, the rest held, and a warning says so
    with pytest.warns(UserWarning, match=r"model=15 is not determined.*fitted model 6.*record \d+ or more"):
        cal = calibrate_from_log(log, 204.8, model=15)
    assert cal.model == 6 and "S_axz" in cal.held and np.isnan(cal.std[6:]).all()


def test_json_records_model_gauge_g_units_and_names(ros, tmp_path):
    import beetlecal as bc

    cal = ros["data2"]
    path = tmp_path / "cal.json"
    cal.to_json(str(path))
    record = json.loads(path.read_text())
    assert record["model"] == 9 and record["free_coordinates"] == 9
    assert record["gauge"] == "triangular" and record["g"] == G_ROS
    assert record["parameter_names"] == list(bc.AccelParams.NAMES)
    assert record["units"]["K_ax"] == "(m/s^2)/(m/s^2)" and record["input_unit"] == "m/s^2"
    back = bc.AccelCalibration.from_json(str(path))
    assert back == cal and np.array_equal(back.x, cal.x) and back.model == 9
