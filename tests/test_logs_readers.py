"""load_log over the classes of logs: every reformatting of one recording reads the same, named
columns are used, time units are settled or refused, hostile files get a named error."""

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

import beetlecal as bc
from beetlecal.logs.text import MAX_COLUMNS

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
BAG = DATA / "ros2-bag" / "rosbag2_2023_08_19-15_38_14"
TEXT4 = DATA / "ros-imu-sessions" / "data4" / "acc_data.txt"


@pytest.fixture(scope="module")
def sim():
    return bc.simulate_log(seed=11, holds=6, hold_s=(1.5, 3.0), still_s=2.0, gyro=True)


def _lines(sim, names=("t", "ax", "ay", "az"), delim=","):
    _, data = sim.table(["t", "ax", "ay", "az"])
    return [delim.join(names)] + [delim.join(repr(float(v)) for v in row) for row in data]


FORMATS = {
    "csv": {"delimiter": ",", "header": "plain"},
    "tsv": {"delimiter": "\t", "header": "plain"},
    "space-noheader": {"delimiter": " ", "header": "none"},
    "comment-header": {"delimiter": ",", "header": "comment"},
    "semicolon-decimal-comma": {"delimiter": ";", "header": "plain", "decimal": ","},
    "tab-decimal-comma": {"delimiter": "\t", "header": "plain", "decimal": ","},
    "reordered": {"delimiter": ",", "header": "plain", "order": ["az", "t", "ay", "ax"]},
    "with-gyro": {"delimiter": ",", "header": "plain", "order": ["t", "gx", "gy", "gz", "ax", "ay", "az"]},
}


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_every_reformatting_reads_the_same_samples(tmp_path, sim, fmt):
    p = tmp_path / "log.txt"
    sim.to_text(p, **{"order": ["t", "ax", "ay", "az"], **FORMATS[fmt]})
    log = bc.load_log(p)
    np.testing.assert_array_equal(log.samples, sim.samples)
    np.testing.assert_allclose(log.time, sim.time, rtol=1e-15)
    assert log.unit == "m/s^2" and log.time_unit == "s"
    assert (log.gyro is not None) == (fmt == "with-gyro")


def test_bom_units_row_and_excel_sep_line(tmp_path, sim):
    base = _lines(sim)
    variants = {
        "bom": "\ufeff" + "\n".join(base),
        "units": "\n".join([base[0], "s,m/s^2,m/s^2,m/s^2", *base[1:]]),
        "sep": "\n".join(["sep=;", *(line.replace(",", ";") for line in base)]),
    }
    for name, text in variants.items():
        p = tmp_path / f"{name}.csv"
        p.write_text(text + "\n", encoding="utf-8")
        log = bc.load_log(p)
        assert [c.split(" ")[0] for c in log.columns] == ["ax", "ay", "az"], name
        assert log.unit == "m/s^2"
        np.testing.assert_array_equal(log.samples, sim.samples)


def test_dataframe_reads_like_the_file(tmp_path, sim):
    df = sim.to_dataframe(["t", "gx", "gy", "gz", "az", "ay", "ax"])
    log = bc.load_log(df)
    np.testing.assert_array_equal(log.samples, sim.samples)
    np.testing.assert_array_equal(log.gyro, sim.gyro)


def test_utf16_is_refused_naming_the_encoding(tmp_path, sim):
    p = tmp_path / "u16.csv"
    p.write_text("\n".join(_lines(sim)), encoding="utf-16")
    with pytest.raises(ValueError, match="UTF-16"):
        bc.load_log(p)


# ---- named columns --------------------------------------------------------------------------------


def test_temperature_and_gyro_are_never_the_accelerometer(tmp_path, sim):
    _, d = sim.table(["t", "gx", "gy", "gz", "ax", "ay", "az"])
    p = tmp_path / "a.csv"
    d = d.tolist()
    rows = [f"{r[0]!r},25.5,{r[1]!r},{r[2]!r},{r[3]!r},{r[4]!r},{r[5]!r},{r[6]!r}" for r in d]
    p.write_text("timestamp,temperature,gyro x,gyro y,gyro z,accel x,accel y,accel z\n" + "\n".join(rows))
    log = bc.load_log(p)
    assert log.columns == ("accel x", "accel y", "accel z")
    np.testing.assert_array_equal(log.samples, sim.samples)
    p2 = tmp_path / "b.csv"
    rows = [f"{r[0]!r},25.5,{r[4]!r},{r[5]!r},{r[6]!r}" for r in d]
    p2.write_text("timestamp,temperature,ax (counts),ay (counts),az (counts)\n" + "\n".join(rows))
    log2 = bc.load_log(p2)
    assert log2.columns[0] == "ax (counts)" and log2.unit == "counts"


def test_a_bad_cell_is_reported_by_line_and_column(tmp_path, sim):
    lines = _lines(sim)
    lines[0] = "t,acc_x,acc_y,acc_z,temperature"
    lines[1:] = [ln + ",25.0" for ln in lines[1:]]
    parts = lines[40].split(",")
    parts[1] = "-51.04.7"
    lines[40] = ",".join(parts)
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"column 'acc_x' has a bad cell '-51.04.7' at line 41"):
        bc.load_log(p)


def test_guessed_columns_are_named_in_a_warning(tmp_path, sim):
    p = tmp_path / "g.csv"
    sim.to_text(p, order=["t", "ax", "ay", "az"])
    text = p.read_text().replace("ax,ay,az", "u,v,w", 1)
    p.write_text(text)
    with pytest.warns(UserWarning, match=r"guessed \['u', 'v', 'w'\]"):
        bc.load_log(p)


def test_phone_logger_exports(tmp_path, sim):
    _, arr = sim.table(["t", "ax", "ay", "az"])
    d = arr.tolist()
    phyphox = tmp_path / "Raw Data.csv"
    phyphox.write_text(
        '"Time (s)","Acceleration x (m/s^2)","Acceleration y (m/s^2)","Acceleration z (m/s^2)"\n'
        + "\n".join(",".join(repr(float(v)) for v in r) for r in d)
    )
    log = bc.load_log(phyphox)
    np.testing.assert_array_equal(log.samples, sim.samples)
    assert log.unit == "m/s^2" and "column names" in log.unit_source
    # Sensor Logger: epoch nanoseconds, seconds_elapsed, axes in z, y, x order (with gravity: the
    # TotalAcceleration file; its Accelerometer.csv has gravity removed)
    sl = tmp_path / "TotalAcceleration.csv"
    ns = np.round((1.7e9 + arr[:, 0]) * 1e9).astype(np.int64)
    sl.write_text(
        "time,seconds_elapsed,z,y,x\n"
        + "\n".join(f"{n},{r[0]!r},{r[3]!r},{r[2]!r},{r[1]!r}" for n, r in zip(ns, d, strict=False))
    )
    log = bc.load_log(sl)
    np.testing.assert_array_equal(log.samples, sim.samples)
    assert log.time_unit == "ns" and log.rate_hz == pytest.approx(sim.rate_hz, rel=1e-6)
    assert log.unit == "m/s^2" and "Sensor Logger" in log.unit_source


def test_a_log_without_gravity_is_refused_not_calibrated_on_noise(tmp_path):
    """Acceleration with gravity removed (Sensor Logger's Accelerometer.csv, a phone's linear
    acceleration): its static means scatter by the noise about one point, and a fit would still
    converge on them. Refused, named by file as a warning when read, by the data when calibrated."""
    sim = bc.simulate_log(seed=5, rate_hz=100.0, holds=24)
    linear = sim.samples - sim.force + np.random.default_rng(0).normal(0.0, 0.02, sim.samples.shape)
    with pytest.warns(UserWarning, match="gravity removed"):
        log = bc.load_log(_sensor_logger_file(tmp_path / "Accelerometer.csv", linear, sim.rate_hz))
    assert log.unit == "m/s^2"
    with pytest.raises(ValueError, match="holds no gravity to calibrate against"):
        bc.calibrate_from_log(log)
    plain = tmp_path / "linear.csv"  # no file name to go by: the data say it
    t = np.arange(len(linear)) / sim.rate_hz
    np.savetxt(plain, np.column_stack([t, linear]), delimiter=",", header="t,ax,ay,az", comments="", fmt="%.17g")
    with pytest.raises(ValueError, match=r"^samples: got static intervals whose means lie within"):
        bc.calibrate_from_log(bc.load_log(plain))
    with pytest.warns(UserWarning, match="fused estimate of gravity"):
        bc.load_log(_sensor_logger_file(tmp_path / "Gravity.csv", sim.force, sim.rate_hz))
    assert bc.calibrate_from_log(sim.samples, sim.rate_hz).success  # the same recording with its gravity


def _sensor_logger_file(path, values, rate=100.0):
    """A Sensor Logger one-sensor export: epoch ns, seconds_elapsed, then z, y, x."""
    t = np.arange(len(values)) / rate
    ns = int(1.7e18) + np.round(t * 1e9).astype(np.int64)
    rows = [f"{n},{s!r},{v[2]!r},{v[1]!r},{v[0]!r}" for n, s, v in zip(ns, t.tolist(), values.tolist(), strict=True)]
    path.write_text("time,seconds_elapsed,z,y,x\n" + "\n".join(rows) + "\n")
    return path


def test_sensor_logger_one_sensor_files_are_that_sensor(tmp_path):
    """Sensor Logger exports each sensor to its own file with bare x y z: Magnetometer.csv holds the
    magnetometer (in uT, the app's unit), Gyroscope.csv the gyroscope, and neither an accelerometer."""
    sim = bc.simulate_magnetometer(600, seed=1)
    mag = np.asarray(sim.mag)
    log = bc.load_log(_sensor_logger_file(tmp_path / "Magnetometer.csv", mag))
    assert log.samples is None and log.gyro is None
    np.testing.assert_array_equal(log.mag, mag)
    assert log.mag_unit == "uT" and "Sensor Logger" in " ".join(log.notes)
    assert bc.load_log(tmp_path / "Magnetometer.csv", mag_unit="nT").mag_unit == "nT"  # a given unit wins
    assert bc.calibrate_magnetometer(log).unit == "uT"
    with pytest.raises(ValueError, match="accelerometer"):
        log.sensor("acc")
    rates = np.random.default_rng(2).normal(0.0, 0.01, (600, 3))
    gyro = bc.load_log(_sensor_logger_file(tmp_path / "GyroscopeUncalibrated.csv", rates))
    assert gyro.samples is None and gyro.mag is None
    np.testing.assert_array_equal(gyro.gyro, rates)
    # Another logger's magnetometer file: the magnetometer still, its unit not known.
    other = tmp_path / "magnetometer.txt"
    body = "\n".join(f"{k / 100!r} {v[0]!r} {v[1]!r} {v[2]!r}" for k, v in enumerate(mag.tolist()))
    other.write_text("t x y z\n" + body)
    assert bc.load_log(other).mag_unit == "counts"
    # Any other name: bare x y z are the accelerometer's, as before.
    acc = bc.load_log(_sensor_logger_file(tmp_path / "Session.csv", mag))
    assert acc.mag is None
    np.testing.assert_array_equal(acc.samples, mag)


def test_imu_tk_ascii(tmp_path, sim):
    p = tmp_path / "acc.txt"
    sim.to_text(p, delimiter=" ", header="none", order=["t", "ax", "ay", "az"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # t x y z is a known layout: nothing is guessed
        log = bc.load_log(p)
    np.testing.assert_array_equal(log.samples, sim.samples)


# ---- time -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("time_unit", ["s", "ms", "us", "ns"])
@pytest.mark.parametrize("rate", [10.0, 100.0, 1000.0, 2000.0])
@pytest.mark.parametrize("named", [True, False])
def test_time_unit_from_name_or_data(tmp_path, time_unit, rate, named):
    sim = bc.simulate_log(
        seed=2,
        holds=1,
        hold_s=(1.0, 1.0),
        still_s=0.5,
        rate_hz=rate,
        time_unit=time_unit,
    )
    p = tmp_path / "t.csv"
    sim.to_text(p, time_name=f"t_{time_unit}" if named else "t")
    log = bc.load_log(p)
    assert log.time_unit == time_unit
    assert log.rate_hz == pytest.approx(rate, rel=1e-9)


def test_one_khz_microseconds_is_one_khz(tmp_path):
    """The old boundary used > where >= was meant: a median step of exactly 1000 was seconds."""
    sim = bc.simulate_log(seed=3, holds=1, still_s=1.0, rate_hz=1000.0, time_unit="us")
    p = tmp_path / "us.csv"
    sim.to_text(p, time_name="timestamp")
    assert bc.load_log(p).rate_hz == pytest.approx(1000.0)


def test_an_undecidable_time_unit_is_refused_with_the_choices(tmp_path):
    sim = bc.simulate_log(seed=3, holds=1, still_s=1.0, rate_hz=5.0, hold_s=(5.0, 5.0), turn_s=(1.0, 1.0))
    p = tmp_path / "slow.csv"
    sim.to_text(p)
    with pytest.raises(ValueError, match=r"time_unit: .*'s' \(5 Hz\), 'ms' \(5000 Hz\)"):
        bc.load_log(p)
    assert bc.load_log(p, time_unit="s").rate_hz == pytest.approx(5.0)


def test_epoch_nanoseconds(tmp_path):
    sim = bc.simulate_log(seed=3, holds=1, still_s=1.0, rate_hz=200.0, time_unit="ns", epoch_s=1.7e9)
    p = tmp_path / "epoch.csv"
    sim.to_text(p)
    log = bc.load_log(p)
    # float64 holds epoch nanoseconds to 256 ns: the rate to about 1e-5
    assert log.time_unit == "ns" and log.rate_hz == pytest.approx(200.0, rel=1e-4)


def test_swapped_repeated_stamps_and_drops_are_reported(tmp_path):
    sim = bc.simulate_log(seed=4, holds=3, still_s=2.0, drop=0.02)
    _, d = sim.table(["t", "ax", "ay", "az"])
    d = d.copy()
    d[[50, 51], 0] = d[[51, 50], 0]
    d[80, 0] = d[79, 0]
    p = tmp_path / "noheader.txt"
    p.write_text("\n".join(" ".join(repr(float(v)) for v in r) for r in d))
    with pytest.warns(UserWarning, match=r"repeated stamp.*backward step.*gap\(s\)"):
        log = bc.load_log(p)
    assert log.time is not None and log.columns == ("col1", "col2", "col3")
    assert len(log.gaps) > 0


def test_no_static_interval_spans_a_gap(tmp_path):
    sim = bc.simulate_log(seed=5, holds=4, hold_s=(4.0, 5.0), noise=0.01)
    _, d = sim.table(["t", "ax", "ay", "az"])
    lo, hi = sim.holds[2]
    cut = (lo + hi) // 2
    d = np.delete(d, np.arange(cut, cut + 30), axis=0)  # 0.3 s lost inside a hold
    p = tmp_path / "gap.csv"
    p.write_text("t,ax,ay,az\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in d))
    with pytest.warns(UserWarning, match="gap"):
        log = bc.load_log(p)
    iv = bc.detect_static(log, min_duration_s=0.5)
    assert not np.any((iv.start < cut) & (iv.stop > cut))


# ---- hostile files --------------------------------------------------------------------------------


def test_rows_with_another_field_count_are_named(tmp_path, sim):
    lines = _lines(sim)
    glued = "".join(lines[10:20])  # ten rows that lost their newlines
    p = tmp_path / "glued.csv"
    p.write_text("\n".join([*lines[:10], glued, *lines[20:]]))
    with pytest.raises(ValueError, match=r"1 row\(s\) .* line 11 \(31 fields\).*bad_rows='skip'"):
        bc.load_log(p)
    with pytest.warns(UserWarning, match="line 11"):
        log = bc.load_log(p, bad_rows="skip")
    assert len(log) == len(lines) - 1 - 10


def test_dropped_samples_logged_as_empty_or_nan_cells_are_skipped_as_a_gap(tmp_path, sim):
    """A logger writes a dropped sample as an empty or NaN field: refused by default, with the remedy;
    under bad_rows='skip' the row goes (not only rows of another field count), and the time column
    reports the gap, which no static interval then spans."""
    lines = _lines(sim)
    header, rows = lines[0], lines[1:]
    for k, how in ((400, "empty"), (900, "nan")):
        fields = rows[k].split(",")
        fields[2] = "" if how == "empty" else "nan"
        rows[k] = ",".join(fields)
    p = tmp_path / "dropped.csv"
    p.write_text("\n".join([header, *rows]))
    with pytest.raises(
        ValueError, match=r"2 row\(s\) .* not finite \(first at data row 400, line 402\).*bad_rows='skip'"
    ):
        bc.load_log(p)
    with pytest.warns(UserWarning, match=r"skipped 2 row\(s\) .* line 402\)"):
        log = bc.load_log(p, bad_rows="skip")
    assert len(log) == len(rows) - 2 and np.all(np.isfinite(log.samples)) and len(log.gaps) == 2
    frame = sim.to_dataframe(["t", "ax", "ay", "az"])  # a DataFrame's NaN rows the same way
    frame.iloc[[400, 900], 2] = np.nan
    with pytest.raises(ValueError, match="bad_rows='skip'"):
        bc.load_log(frame)
    with pytest.warns(UserWarning, match=r"skipped 2 row\(s\)"):
        assert len(bc.load_log(frame, bad_rows="skip").gaps) == 2
    with pytest.raises(ValueError, match=r"^bad_rows: got 'drop', expected 'raise' or 'skip'"):
        bc.load_log(frame, bad_rows="drop")
    iv = bc.detect_static(log, min_duration_s=0.5)
    for t_gap in log.gaps:
        at = int(np.searchsorted(log.time, t_gap))
        assert not np.any((iv.start < at) & (iv.stop > at))


def test_a_huge_line_is_refused_quickly(tmp_path, sim):
    lines = _lines(sim)
    lines[5] = ",".join(["1.0"] * 2_000_000)
    p = tmp_path / "huge.csv"
    p.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"line 6 \(2000000 fields\)"):
        bc.load_log(p)
    p.write_text("\n".join([",".join(["1.0"] * (MAX_COLUMNS + 1))] * 3))
    with pytest.raises(ValueError, match=f"expected at most {MAX_COLUMNS}"):
        bc.load_log(p)


def test_directory_and_missing_paths(tmp_path):
    with pytest.raises(ValueError, match="is a directory"):
        bc.load_log(tmp_path)
    with pytest.raises(FileNotFoundError):
        bc.load_log(tmp_path / "nope.csv")


# ---- bags -----------------------------------------------------------------------------------------


def test_ros2_bag_reads_like_its_text_export():
    pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")
    if not BAG.is_dir() or not TEXT4.is_file():
        pytest.skip(f"real data not present: {BAG} (it lives in ../shared/data beside the repository)")
    bag, text = bc.load_log(BAG), bc.load_log(TEXT4)
    assert bag.gyro is not None and bag.unit == text.unit == "m/s^2"
    np.testing.assert_allclose(bag.samples[: len(text)], text.samples, atol=5e-7)
    np.testing.assert_allclose(bag.time[: len(text)] - bag.time[0], text.time, atol=1e-6)
    # the same detection (the text export has no gyro) gives the same calibration
    a = bc.calibrate_from_log(bag, model=9, seed=0, detect={"gyro": None})
    b = bc.calibrate_from_log(text, model=9, seed=0)
    assert np.allclose(a.invariants[:9], b.invariants[:9], rtol=1e-4, atol=1e-5)
    # with its gyroscope the bag's intervals shrink to the stillest part, and still calibrate alike
    c = bc.calibrate_from_log(bag, model=9, seed=0)
    assert np.all(
        np.abs(c.invariants[:9] - b.invariants[:9]) < 3 * np.hypot(c.std_invariants[:9], b.std_invariants[:9])
    )


def _write_imu_bag(path, acc, gyro, stamps):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    Imu, Header, Time = types["sensor_msgs/msg/Imu"], types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    Quaternion, Vector3 = types["geometry_msgs/msg/Quaternion"], types["geometry_msgs/msg/Vector3"]
    with Writer(path, version=8) as writer:
        conn = writer.add_connection("/imu/data", Imu.__msgtype__, typestore=store)
        for t, a, w in zip(stamps, acc, gyro, strict=True):
            sec, nsec = int(t), round((t - int(t)) * 1e9)
            msg = Imu(
                Header(Time(sec, nsec), "imu"),
                Quaternion(0.0, 0.0, 0.0, 1.0),
                np.zeros(9),
                Vector3(*w),
                np.zeros(9),
                Vector3(*a),
                np.zeros(9),
            )
            writer.write(conn, sec * 10**9 + nsec, store.serialize_cdr(msg, Imu.__msgtype__))


def test_a_bag_with_dropped_readings_is_refused_or_skipped_as_a_text_log_is(tmp_path):
    """A driver that publishes NaN for a dropped reading: the bag is refused with the advice to
    pass bad_rows='skip', and with it the messages are dropped as a gap (the advice once did
    nothing for bags)."""
    pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")
    sim = bc.simulate_log(seed=3, holds=8, gyro=True)
    acc = sim.samples.copy()
    acc[[300, 301, 950]] = np.nan
    _write_imu_bag(tmp_path / "bag", acc, sim.gyro, 50.0 + sim.time)
    with pytest.raises(ValueError, match=r"3 row\(s\) of the acceleration columns .* pass bad_rows='skip'"):
        bc.load_log(tmp_path / "bag")
    with pytest.warns(UserWarning, match=r"skipped 3 row\(s\)"):
        log = bc.load_log(tmp_path / "bag", bad_rows="skip")
    assert len(log.samples) == len(acc) - 3 and np.all(np.isfinite(log.samples))
    assert len(log.gaps) == 2 and log.gyro is not None and len(log.gyro) == len(log.samples)
    assert log.gyro_unit == "rad/s"  # sensor_msgs/Imu's angular velocity (REP 103)


# ---- detection with a gyroscope -------------------------------------------------------------------


def _moving_fraction(iv, sim):
    still = np.zeros(len(sim.time), bool)
    for lo, hi in sim.holds:
        still[lo:hi] = True
    inside = np.concatenate([still[a:b] for a, b in zip(iv.start, iv.stop, strict=False)])
    return 1.0 - inside.mean()


def test_the_gyroscope_sees_slow_turns_the_accelerometer_misses():
    """A noisy accelerometer and slow turns: its moving variance lets intervals run into the
    turns; the gyroscope (read from the log's gyro columns) keeps them to the holds."""
    sim = bc.simulate_log(
        seed=1, holds=20, hold_s=(2.0, 3.0), turn_s=(6.0, 10.0), noise=0.15, gyro=True, gyro_noise=0.002
    )
    log = bc.load_log(sim.to_dataframe())
    assert log.gyro is not None
    blind, seeing = bc.detect_static(log, gyro=None), bc.detect_static(log)
    # (a minimum-jerk turn starts and ends so slowly that its first and last tenths look still to both)
    assert _moving_fraction(seeing, sim) < 0.25
    assert _moving_fraction(blind, sim) > 0.4
    assert seeing.orientations >= 15


def test_imu_tk_sweep_on_the_still_start_is_the_floor():
    """With a still start, imu_tk's candidates (2..10 x the still start's variance norm, on its own
    statistic) are scored with ours: the choice is never worse than imu_tk's best beyond the tie band."""
    from beetlecal.logs import static

    sim = bc.simulate_log(seed=9, holds=20, still_s=8.0, noise=0.03, wobble=0.02)
    iv = bc.detect_static(sim.samples, sim.rate_hz, imu_tk_sweep=True)
    assert "imu_tk's sweep" in iv.threshold_source and "imu_tk x2" in iv.threshold_source
    import re

    table = iv.threshold_source.split("per candidate [")[-1]
    scores = {k: float(v) for k, v in re.findall(r"(imu_tk x\d+|x[\d.]+): ([\d.e+-]+|inf)", table)}
    best_imu = min(v for k, v in scores.items() if k.startswith("imu_tk"))
    ours = static._builtin_score_stats(iv)[0]
    assert ours <= best_imu * (1 + 0.5)
    assert iv.orientations >= 18


@pytest.mark.parametrize(
    "kw",
    [
        dict(rate_hz=10.0, holds=25, hold_s=(5.0, 60.0), still_s=30.0, noise=0.1),
        dict(rate_hz=50.0, holds=30, hold_s=(3.0, 10.0), noise=0.1),
        dict(rate_hz=100.0, noise=0.05, wobble=0.05, bias_walk=1e-3),
        dict(rate_hz=2000.0, holds=20, hold_s=(1.0, 4.0), noise=1e-4),
        dict(unit="counts", offset_binary=True, resolution=1.0),
        dict(unit="g", time_unit="ms"),
    ],
    ids=["10Hz-noise0.1", "50Hz-noise0.1", "100Hz-wobble-walk", "2kHz", "counts-offset", "g-ms"],
)
def test_the_gravity_check_leaves_a_margin_on_every_class_and_refuses_them_without_gravity(kw):
    """Logs that saw gravity: the means' spread over the samples' noise is 55 or more (the noisiest
    classes), at least 3x GRAVITY_SPREAD; the same logs with gravity taken out are refused."""
    from beetlecal.calibrate import GRAVITY_SPREAD, _check_gravity_seen

    for seed in (1, 2):
        sim = bc.simulate_log(seed=seed, **kw)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            iv = bc.detect_static(sim.samples, sim.rate_hz)
        means = np.asarray(iv.means)
        spread = np.sqrt(np.median(np.sum((means - np.median(means, axis=0)) ** 2, axis=1)))
        noise = np.median(np.sqrt(np.sum(np.asarray(iv.std) ** 2, axis=1)))
        assert spread > 3 * GRAVITY_SPREAD * noise
        _check_gravity_seen(iv, "m/s^2")
        # The same intervals with their means drawn in to a third of the noise about their centre.
        centre = np.median(means, axis=0)
        flat = dataclasses.replace(iv, means=centre + (means - centre) * (0.3 * noise / spread))
        with pytest.raises(ValueError, match="holds no gravity"):
            _check_gravity_seen(flat, "m/s^2")


def test_unnamed_columns_belong_to_the_sensor_the_file_name_says(tmp_path):
    """imu_tk's ASCII files, t x y z without a header: gyro_data.txt holds the gyroscope, read as the
    accelerometer's samples "in counts" before (so `noise` reported a gyroscope as an accelerometer).
    acc_data.txt, and a name that says no sensor or two, keep the accelerometer."""
    rates = np.random.default_rng(3).normal(0.0, 0.01, (500, 3))
    body = "\n".join(f"{k / 100!r}\t{v[0]!r}\t{v[1]!r}\t{v[2]!r}" for k, v in enumerate(rates.tolist()))
    for name, kind in (
        ("gyro_data.txt", "gyro"),
        ("xsens_mag.txt", "mag"),
        ("acc_data.txt", "acc"),
        ("log.txt", "acc"),
        ("acc_gyro.txt", "acc"),
    ):
        (tmp_path / name).write_text(body)
        log = bc.load_log(tmp_path / name)
        np.testing.assert_array_equal(log.sensor(kind), rates)
        assert (log.samples is None) == (kind != "acc"), name


def test_a_bare_gyro_file_takes_its_unit_from_gyro_unit(tmp_path):
    """imu_tk's gyro_data.txt (t x y z, no header) states no unit: gyro_unit= declares it, given
    wins over names, and an unknown unit is refused naming the choices."""
    sim = bc.simulate_log(seed=2, holds=4, gyro=True)
    path = tmp_path / "gyro_data.txt"
    np.savetxt(path, np.column_stack([sim.time, np.degrees(sim.gyro)]))
    assert bc.load_log(path).gyro_unit is None
    log = bc.load_log(path, gyro_unit="deg/s")
    assert log.gyro_unit == "deg/s" and "in deg/s (given)" in " ".join(log.notes)
    with pytest.raises(ValueError, match=r"^gyro_unit: got 'rpm', expected one of 'rad/s', 'deg/s', 'counts' or None"):
        bc.load_log(path, gyro_unit="rpm")
