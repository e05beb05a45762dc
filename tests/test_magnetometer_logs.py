"""Magnetometer logs: a log with magnetometer columns only is read (text with a header or a comment
header, a DataFrame, a phone logger's export, a ROS bag), its unit taken from the names, and the
calibration is the same in every unit, rate and time unit (the same refusal when it refuses);
commands that need accelerometer columns say, in one line, what the log has."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.logs.io import MAG_UNITS

F = 50.0  # uT
OFFSET = 2048.0  # counts read at zero field by the simulated counts-unit part


@pytest.fixture(scope="module")
def sim():
    return bc.simulate_magnetometer(3000, seed=31)


def _per_ut(unit):
    return bc.magnetometer.COUNTS_PER_UT if unit == "counts" else 1.0 / MAG_UNITS[unit]


def _in_ut(cal, unit, offset):
    """(b, W) of a calibration of samples m' = k m + offset back in uT (h in uT throughout)."""
    k = _per_ut(unit)
    return (cal.hard_iron - offset) / k, cal.soft_iron * k


def _write(sim, path, fmt, unit, **table):
    """The recording as ``fmt``: "csv" (header), "ws" (whitespace, ``#`` comment header), "phone"
    (phyphox's names), "df" (a DataFrame, returned instead of a path)."""
    if fmt == "df":
        return sim.to_dataframe(unit, **table)
    if fmt == "ws":
        sim.to_text(path, unit, delimiter=" ", header="comment", **table)
    else:
        sim.to_text(path, unit, style="phone" if fmt == "phone" else "plain", **table)
    return path


def test_a_magnetometer_only_log_is_read_and_calibrated(tmp_path, sim):
    path = _write(sim, tmp_path / "mag.csv", "csv", "uT")
    log = bc.load_log(path)
    assert log.samples is None and log.columns == () and log.mag_unit == "uT" and len(log) == len(sim.mag)
    assert "mag in uT" in repr(log) and any(n.startswith("magnetometer") for n in log.notes)
    np.testing.assert_array_equal(log.sensor("mag"), sim.mag)
    cal = bc.calibrate_magnetometer(log, field=F)
    assert cal.unit == "uT" and "data in uT" in repr(cal)
    assert bc.MagCalibration.from_json(cal.to_json()).unit == "uT"
    assert cal.to_dict()["units"]["b"] == "uT"


@pytest.mark.parametrize("call", ["detect_static", "calibrate_from_log", "sensor"])
def test_a_command_needing_the_accelerometer_says_what_the_log_has(tmp_path, sim, call):
    log = bc.load_log(_write(sim, tmp_path / "mag.csv", "csv", "nT"))
    with pytest.raises(ValueError) as err:
        {"detect_static": bc.detect_static, "calibrate_from_log": bc.calibrate_from_log}.get(
            call, lambda log: log.sensor("acc")
        )(log)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("columns: got magnetometer columns in") and "mag_x[nT]" in message
    assert "expected accelerometer columns" in message
    assert "acc_x" in message  # what it needs


@pytest.mark.parametrize(
    ("name", "unit"),
    [
        ("mag_x (uT)", "uT"),
        ("mx_nT", "nT"),
        ("Magnetic field x (µT)", "uT"),
        ("magX [mG]", "mG"),
        ("mag_x (gauss)", "gauss"),
        ("m_x (counts)", "counts"),
        ("mag_x", "counts"),
    ],
)
def test_the_unit_comes_from_the_names(tmp_path, sim, name, unit):
    names = [name.replace("x", a, 1) if "X" not in name else name.replace("X", a.upper()) for a in "xyz"]
    path = tmp_path / "m.csv"
    np.savetxt(
        path,
        np.column_stack([np.arange(len(sim.mag)) / 50.0, sim.mag]),
        delimiter=",",
        header=",".join(["t", *names]),
        comments="",
    )
    log = bc.load_log(path)
    assert log.mag_unit == unit
    assert bc.load_log(path, mag_unit="nT").mag_unit == "nT"  # a given unit wins
    # milligauss for a magnetometer, milli-g for an accelerometer
    assert bc.logs.columns.column_role("ax (mg)").unit == "mg"


def test_a_bad_unit_is_refused_naming_the_choices(tmp_path, sim):
    path = _write(sim, tmp_path / "m.csv", "csv", "uT")
    with pytest.raises(ValueError, match="mag_unit: got 'tesla', expected one of 'uT'"):
        bc.load_log(path, mag_unit="tesla")
    with pytest.raises(ValueError, match="unit: got 'T'"):
        bc.calibrate_magnetometer(sim.mag, unit="T")


def _calibrate(sim, tmp_path, fmt, unit, offset=0.0, **table):
    recording = sim.in_unit(unit, offset=offset)
    source = _write(recording, tmp_path / f"m_{fmt}_{unit}.txt", fmt, unit, **table)
    log = bc.load_log(source)
    assert log.mag_unit == unit
    return bc.calibrate_magnetometer(log, field=F)


REFORMATS = [
    ("csv", "uT", 0.0, {"rate_hz": 100.0, "time_unit": "s"}),
    ("ws", "nT", 0.0, {"rate_hz": 50.0, "time_unit": "ms"}),
    ("df", "gauss", 0.0, {"rate_hz": 1000.0, "time_unit": "us"}),
    ("phone", "uT", 0.0, {"rate_hz": 200.0, "time_unit": "s"}),
    ("csv", "mG", 0.0, {"rate_hz": 25.0, "time_unit": "ns"}),
    ("ws", "counts", OFFSET, {"rate_hz": 100.0, "time_unit": "ms"}),
]


@pytest.mark.parametrize(("fmt", "unit", "offset", "table"), REFORMATS[1:])
def test_every_reformatting_gives_the_same_calibration(tmp_path, sim, fmt, unit, offset, table):
    """Units, an offset, rates, time units and file formats change nothing but the units of b and W:
    converted back, the same estimate and error bars within 1e-9 (relative to each block's size)."""
    ref = _calibrate(sim, tmp_path, *REFORMATS[0][:3], **REFORMATS[0][3])
    cal = _calibrate(sim, tmp_path, fmt, unit, offset, **table)
    b_ref, w_ref = _in_ut(ref, "uT", 0.0)
    b, w = _in_ut(cal, unit, offset)
    np.testing.assert_allclose(b, b_ref, rtol=0, atol=1e-9 * np.abs(b_ref).max())
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-9 * np.abs(w_ref).max())
    k = _per_ut(unit)
    np.testing.assert_allclose(cal.std[:3] / k, ref.std[:3], rtol=1e-9)
    np.testing.assert_allclose(cal.std[3:12] * k, ref.std[3:12], rtol=1e-9)
    assert (cal.model, cal.gauge, cal.unit) == (ref.model, ref.gauge, unit)
    np.testing.assert_allclose(cal.residuals, ref.residuals, rtol=0, atol=1e-9 * F)


def test_offset_binary_counts_are_calibrated(sim):
    counts = sim.in_unit("counts", offset=32768.0)
    cal = bc.calibrate_magnetometer(counts.mag, field=F, unit="counts")
    assert np.all(np.abs(cal.hard_iron - counts.theta[:3]) < 5 * cal.std[:3])


def _cone(n, half_angle_deg, seed):
    """Raw samples (uT) of the simulations' sensor turned only within a cone about a random axis."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(np.cos(np.radians(half_angle_deg)), 1.0, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    s = np.sqrt(1 - z * z)
    u = np.column_stack([s * np.cos(phi), s * np.sin(phi), z]) @ np.linalg.qr(rng.standard_normal((3, 3)))[0]
    plain = bc.simulate_magnetometer(1, seed=0)
    w, b = plain.theta[3:12].reshape(3, 3), plain.theta[:3]
    return np.linalg.solve(w, F * u.T).T + b + 0.2 * rng.standard_normal((n, 3))


def _outcome(mag, **options):
    try:
        return bc.calibrate_magnetometer(mag, unit="counts", **options)
    except ValueError as err:
        return str(err)


OFFSETS = (0.0, 2048.0, 32768.0)


@pytest.mark.parametrize("model", ["ellipsoid", "hard"])
def test_an_offset_shifts_the_hard_iron_and_changes_nothing_else(sim, model):
    """Raw counts read about 0, 2048 or 32768 (offset-binary) at zero field: the same calibration,
    the hard iron shifted by the offset, all else within 1e-9 relative."""
    k = bc.magnetometer.COUNTS_PER_UT
    field = F if model == "ellipsoid" else None  # the hard model's field would be in counts
    ref, *others = [_outcome(k * sim.mag + o, field=field, model=model) for o in OFFSETS]
    for offset, cal in zip(OFFSETS[1:], others, strict=True):
        assert not isinstance(cal, str), cal
        scale = np.abs(ref.hard_iron).max() + offset
        np.testing.assert_allclose(cal.hard_iron - offset, ref.hard_iron, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(cal.soft_iron, ref.soft_iron, rtol=0, atol=1e-9 * np.abs(ref.soft_iron).max())
        np.testing.assert_allclose(cal.std, ref.std, rtol=1e-9)
        np.testing.assert_allclose(cal.residuals, ref.residuals, rtol=0, atol=1e-9 * (F if field else 1.0))
        assert (cal.model, cal.gauge, cal.warnings) == (ref.model, ref.gauge, ref.warnings)


@pytest.mark.parametrize(
    ("name", "prefix"),
    [
        ("single", "mag: got samples of a single orientation"),
        ("planar", "mag: got motion within a plane"),
        ("cone", "mag: got motion through small angles"),  # a 10 degree cap: thin as a plane, but no ring
    ],
)
@pytest.mark.parametrize("model", ["ellipsoid", "hard"])
def test_an_offset_gives_the_same_refusal_word_for_word(name, prefix, model):
    """The degenerate motions are refused alike about every offset (the message's figures included):
    the single-orientation check judges the samples' scatter about a fitted surface against their
    spread, never against |mean m|, which an offset inflates."""
    uT = _cone(3000, 10.0, 3) if name == "cone" else bc.simulate_magnetometer(3000, motion=name, seed=33).mag
    k = bc.magnetometer.COUNTS_PER_UT
    messages = {_outcome(k * uT + o, model=model) for o in OFFSETS}
    assert len(messages) == 1, messages
    (message,) = messages
    assert isinstance(message, str) and message.startswith(prefix), message


@pytest.mark.parametrize(("fmt", "unit", "offset", "table"), REFORMATS)
def test_every_reformatting_gives_the_same_refusal(tmp_path, fmt, unit, offset, table):
    planar = bc.simulate_magnetometer(3000, motion="planar", seed=32)
    with pytest.raises(ValueError) as err:
        _calibrate(planar, tmp_path, fmt, unit, offset, **table)
    assert str(err.value).startswith("mag: got motion within a plane")


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "beetlecal", *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_the_cli_calibrates_a_magnetometer_only_log_and_names_its_unit(tmp_path, sim):
    path = _write(sim.in_unit("nT"), tmp_path / "mag.csv", "csv", "nT")
    out = run_cli("magnetometer", str(path), "--field", str(F * 1000), "--json", str(tmp_path / "m.json"))
    assert out.returncode == 0, out.stderr
    assert "3000 magnetometer samples in nT" in out.stdout and "data in nT" in out.stdout
    assert bc.MagCalibration.from_json(str(tmp_path / "m.json")).unit == "nT"
    out = run_cli("magnetometer", str(path), "--mag-unit", "uT", "--field", str(F * 1000))
    assert out.returncode == 0 and "samples in uT" in out.stdout


def test_the_cli_refuses_in_one_line_what_a_magnetometer_log_lacks(tmp_path, sim):
    path = _write(sim, tmp_path / "mag.csv", "csv", "uT")
    acc_json = tmp_path / "acc.json"
    out = run_cli("calibrate", str(path))
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "got magnetometer columns" in out.stderr and "mag_x[uT]" in out.stderr
    acc_log = bc.simulate_log(seed=0, holds=12)
    bc.calibrate_from_log(acc_log.samples, acc_log.rate_hz, model=9, seed=0).to_json(str(acc_json))
    out = run_cli("magnetometer", str(path), "--accel", str(acc_json))
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "has no accelerometer columns" in out.stderr and "magnetometer" in out.stderr


def _write_mag_bag(path, mag_tesla, stamps):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    Field, Header, Time, Vector3 = (
        store.types["sensor_msgs/msg/MagneticField"],
        store.types["std_msgs/msg/Header"],
        store.types["builtin_interfaces/msg/Time"],
        store.types["geometry_msgs/msg/Vector3"],
    )
    with Writer(path, version=8) as writer:
        conn = writer.add_connection("/imu/mag", Field.__msgtype__, typestore=store)
        for t, (x, y, z) in zip(stamps, mag_tesla, strict=True):
            sec, nsec = int(t), round((t - int(t)) * 1e9)
            msg = Field(Header(Time(sec, nsec), "mag"), Vector3(x, y, z), np.zeros(9))
            writer.write(conn, sec * 10**9 + nsec, store.serialize_cdr(msg, Field.__msgtype__))


def test_a_ros2_bag_of_magnetic_field_messages(tmp_path, sim):
    pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")
    stamps = 100.0 + np.arange(len(sim.mag)) / 100.0
    _write_mag_bag(tmp_path / "bag", sim.mag * 1e-6, stamps)
    log = bc.load_log(tmp_path / "bag")
    assert log.samples is None and log.mag_unit == "uT" and abs(log.rate_hz - 100.0) < 1e-6
    np.testing.assert_allclose(log.mag, sim.mag, rtol=1e-12)
    a, b = bc.calibrate_magnetometer(log, field=F), bc.calibrate_magnetometer(sim.mag, field=F)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
    assert a.unit == "uT"
