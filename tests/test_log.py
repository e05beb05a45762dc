"""Tests of beetlecal.logs: load_log, detect_static, StaticIntervals.

Synthetic logs hold the sensor still at known orientations with noise, joined by smooth
rotations; the real recordings in ../shared/data beside the repository are used when
present (skipped with a reason otherwise).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from beetlecal.logs import LogData, StaticIntervals, detect_static, load_log, moving_variance

from conftest import shared_data

G = 9.81  # the local gravity of the simulated logs (m/s^2)
SCALE = np.array([1.01, 0.99, 1.005])
BIAS = np.array([0.1, -0.05, 0.2])


# --------------------------------------------------------------------------------------
# synthetic logs
# --------------------------------------------------------------------------------------


def random_directions(rng: np.random.Generator, k: int, min_sep_deg: float = 20.0) -> np.ndarray:
    out: list[np.ndarray] = []
    while len(out) < k:
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        if all(np.degrees(np.arccos(np.clip(u @ v, -1, 1))) > min_sep_deg for v in out):
            out.append(u)
    return np.array(out)


def slerp(u0: np.ndarray, u1: np.ndarray, s: np.ndarray) -> np.ndarray:
    om = np.arccos(np.clip(u0 @ u1, -1.0, 1.0))
    if om < 1e-9:
        return np.repeat(u0[None], len(s), axis=0)
    return (np.sin((1 - s) * om)[:, None] * u0 + np.sin(s * om)[:, None] * u1) / np.sin(om)


def simulate(
    rng: np.random.Generator,
    dirs: np.ndarray,
    rate: float = 100.0,
    hold_s: tuple[float, float] = (2.5, 4.0),
    trans_s: tuple[float, float] = (1.0, 2.0),
    first_hold_s: float = 5.0,
    noise: float | np.ndarray = 0.03,
    shake: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Still at each direction of ``dirs`` in turn (gravity along it, scaled and biased),
    joined by smooth-step rotations with a hand-shake bump. Returns (samples, truth) with
    truth the (start, stop) sample ranges of the holds. ``noise`` may be one value per hold."""
    noise_per_hold = np.broadcast_to(np.asarray(noise, float), (len(dirs),))
    parts, sig, truth, n = [], [], [], 0
    for i, u in enumerate(dirs):
        if i:
            m = int(round(rng.uniform(*trans_s) * rate))
            s = np.linspace(0.0, 1.0, m + 2)[1:-1]
            ss = s * s * (3 - 2 * s)
            dyn = shake * G * np.sin(np.pi * s)[:, None] * rng.normal(size=3)
            parts.append(slerp(dirs[i - 1], u, ss) * G + dyn)
            sig.append(np.full(m, max(noise_per_hold[i - 1], noise_per_hold[i])))
            n += m
        m = int(round((first_hold_s if i == 0 else rng.uniform(*hold_s)) * rate))
        parts.append(np.repeat(u[None] * G, m, axis=0))
        sig.append(np.full(m, noise_per_hold[i]))
        truth.append((n, n + m))
        n += m
    x = np.vstack(parts) * SCALE + BIAS
    x = x + rng.normal(size=x.shape) * np.concatenate(sig)[:, None]
    return x, np.array(truth)


def match_truth(iv: StaticIntervals, truth: np.ndarray, tol: int) -> None:
    """Every true hold is found as exactly one interval, its ends within ``tol`` samples."""
    assert len(iv) == len(truth), (len(iv), len(truth))
    for (a, b), s, e in zip(truth, iv.start, iv.stop, strict=True):
        assert abs(s - a) <= tol and abs(e - b) <= tol, ((a, b), (s, e))
        # the centred window mostly shrinks a hold; it can creep a little into the slow
        # start/end of a smooth-step transition
        assert a - tol // 4 <= s < e <= b + tol // 4, ((a, b), (s, e))


@pytest.fixture(scope="module")
def log20() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    dirs = random_directions(rng, 20)
    x, truth = simulate(rng, dirs)
    return x, truth, dirs


# --------------------------------------------------------------------------------------
# detect_static on synthetic logs
# --------------------------------------------------------------------------------------


def test_moving_variance_matches_naive() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(257, 3)) * [1.0, 2.0, 0.5] + [9.8, -3.0, 1000.0]
    w = 10
    got = moving_variance(x, 10.0, window_s=1.0)
    # centred window [i - w//2, i - w//2 + w), clipped at both ends of the log
    want = np.array([x[max(0, i - w // 2) : i - w // 2 + w].var(axis=0).sum() for i in range(len(x))])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_intervals_match_truth_within_a_window(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dirs = random_directions(rng, 20)
    x, truth = simulate(rng, dirs)
    iv = detect_static(x, 100.0)
    match_truth(iv, truth, tol=100)  # window_s=1.0 at 100 Hz
    assert iv.orientations == 20
    np.testing.assert_array_equal(iv.orientation_labels, np.arange(20))
    # the means are the scaled, biased gravity of each hold
    want = dirs * G * SCALE + BIAS
    np.testing.assert_allclose(iv.means, want, atol=0.02)
    np.testing.assert_allclose(iv.std, 0.03, rtol=0.3)
    np.testing.assert_array_equal(iv.counts, iv.stop - iv.start)
    assert iv.threshold_source.startswith("auto:")


def test_shorter_window_tracks_the_truth_closer(log20) -> None:
    x, truth, _ = log20
    iv = detect_static(x, 100.0, window_s=0.5, min_duration_s=0.5)
    match_truth(iv, truth, tol=50)


def test_given_threshold_and_dropped_runs(log20) -> None:
    x, truth, _ = log20
    iv = detect_static(x, 100.0, threshold=0.03)
    assert iv.threshold == 0.03
    assert iv.threshold_source == "given: threshold=0.03"
    match_truth(iv, truth, tol=100)
    # holds last 2.5-4 s, so with min_duration_s above that the later ones are dropped
    # (only the 5 s first hold survives) and are counted
    iv2 = detect_static(x, 100.0, threshold=0.03, min_duration_s=4.5)
    assert len(iv2) == 1 and iv2.dropped >= 19
    # with a threshold under the noise almost nothing is static, and no run is long enough
    iv3 = detect_static(x, 100.0, threshold=1e-4)
    assert len(iv3) == 0 and iv3.orientations == 0


def test_auto_threshold_rejects_merging_through_a_slow_creep() -> None:
    """A slow 25 degree creep between two holds has a low moving variance: large multiples
    merge the two holds into one contaminated interval, which the built-in score sees."""
    rng = np.random.default_rng(7)
    dirs = random_directions(rng, 16, 30.0)
    x, truth = simulate(rng, dirs)
    u0 = dirs[-1]
    axis = np.cross(u0, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    u1 = np.cos(np.radians(25)) * u0 + np.sin(np.radians(25)) * axis
    creep = slerp(u0, u1, np.linspace(0, 1, 1200)) * G
    hold = np.repeat(u1[None] * G, 400, axis=0)
    extra = np.vstack([creep, hold]) * SCALE + BIAS + rng.normal(scale=0.03, size=(1600, 3))
    x2 = np.vstack([x, extra])

    assert len(detect_static(x2, 100.0)) == 17  # the default, imu_tk's sweep among the candidates
    iv = detect_static(x2, 100.0, imu_tk_sweep=False)  # our multiples alone
    assert len(iv) == 17 and iv.orientations == 17
    noise = float(iv.threshold_source.split("noise variance ")[1].split()[0])
    assert iv.threshold <= 4 * noise * 1.0001
    assert "x64" in iv.threshold_source  # every candidate is listed with its score
    merged = detect_static(x2, 100.0, threshold=16 * noise)
    assert len(merged) == 16


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_auto_threshold_keeps_short_holds(seed: int) -> None:
    """Holds of 1.7-2.3 s with a 1 s window: tight multiples shrink some runs under
    min_duration_s; the auto choice keeps every hold here (the score rewards coverage).
    Not a guarantee: over seeds 0-59 it keeps all 20 in 55, never fewer than 15, and never
    fewer than the tightest multiple, since looser thresholds also let the means creep
    into the transitions and the score weighs that."""
    rng = np.random.default_rng(seed)
    dirs = random_directions(rng, 20)
    x, truth = simulate(rng, dirs, hold_s=(1.7, 2.3), trans_s=(1.0, 1.5), shake=0.1)
    tight = detect_static(x, 100.0, multiples=(2.0,), imu_tk_sweep=False)
    assert len(tight) < 20 and tight.dropped > 0
    iv = detect_static(x, 100.0)
    assert iv.orientations >= tight.orientations
    match_truth(iv, truth, tol=100)
    assert iv.orientations == 20


def test_builtin_score_prefers_clean_holds_over_noisy_ones() -> None:
    """Half the holds are three times noisier: their means would degrade an unweighted fit
    more than their extra orientations help, and the built-in score says so; a score that
    only counts orientations takes them all."""
    rng = np.random.default_rng(11)
    dirs = random_directions(rng, 20)
    noise = np.where(np.arange(20) % 2 == 0, 0.02, 0.06)
    x, truth = simulate(rng, dirs, noise=noise)
    iv = detect_static(x, 100.0)
    assert iv.orientations == 10
    quiet = truth[::2]
    assert all(((iv.start >= a) & (iv.stop <= b)).any() for a, b in quiet)
    wide = detect_static(x, 100.0, score=lambda iv: -float(iv.orientations))
    match_truth(wide, truth, tol=100)


def test_injected_score_decides() -> None:
    rng = np.random.default_rng(3)
    dirs = random_directions(rng, 12)
    x, truth = simulate(rng, dirs)
    seen: list[StaticIntervals] = []

    def prefer_eight(iv: StaticIntervals) -> float:
        seen.append(iv)
        assert isinstance(iv, StaticIntervals) and len(iv) > 0
        return abs(np.log2(iv.threshold / noise) - 3.0)  # lowest at 8 x noise

    # the reference variance the detector reports (here the still start's: the first hold)
    plain = detect_static(x, 100.0, imu_tk_sweep=False)
    noise = float(plain.threshold_source.split("noise variance ")[1].split()[0])
    iv = detect_static(x, 100.0, score=prefer_eight, imu_tk_sweep=False)  # our 6 multiples alone
    assert len(seen) == 6
    np.testing.assert_allclose(iv.threshold, 8 * noise, rtol=1e-3)  # (the source prints 4 digits)
    assert "score=prefer_eight" in iv.threshold_source
    assert iv.threshold_source.startswith("auto: 8 x noise variance")

    # NaN or inf everywhere: fall back to the most orientations, then the smallest multiple
    iv2 = detect_static(x, 100.0, score=lambda iv: float("nan"))
    assert "no candidate had a finite score" in iv2.threshold_source
    assert iv2.orientations == 12


def test_init_period_estimates_the_noise() -> None:
    rng = np.random.default_rng(5)
    dirs = random_directions(rng, 10)
    x, truth = simulate(rng, dirs, noise=0.05)
    iv = detect_static(x, 100.0, init_s=4.0)
    assert "first init_s=4 s" in iv.threshold_source
    noise = float(iv.threshold_source.split("noise variance ")[1].split()[0])
    assert noise == pytest.approx(3 * 0.05**2, rel=0.2)
    match_truth(iv, truth, tol=100)
    # an init period shorter than a window: the plain variance of those samples
    iv2 = detect_static(x, 100.0, init_s=0.5)
    assert "variance of the first init_s=0.5 s" in iv2.threshold_source


def test_orientations_count_revisited_faces() -> None:
    faces = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [1, 0, 0], [0, 0, -1], [0, 0, 1]], float)
    rng = np.random.default_rng(2)
    # revisits are never exactly the same pose: tilt each by up to ~2 degrees
    dirs = faces + rng.normal(scale=0.02, size=faces.shape)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    x, truth = simulate(rng, dirs)
    iv = detect_static(x, 100.0, threshold=0.03)
    assert len(iv) == 8
    assert iv.orientations == 5
    np.testing.assert_array_equal(iv.orientation_labels, [0, 1, 2, 0, 3, 1, 4, 0])


def test_one_orientation_split_into_runs_is_one_orientation() -> None:
    rng = np.random.default_rng(4)
    x = np.tile([0.0, 0.0, G], (3000, 1)) + rng.normal(scale=0.02, size=(3000, 3))
    x[1000:1100] += rng.normal(scale=2.0, size=(100, 3))  # a knock on the table
    iv = detect_static(x, 100.0, threshold=0.02)
    assert len(iv) == 2 and iv.orientations == 1
    np.testing.assert_array_equal(iv.orientation_labels, [0, 0])


def test_one_hour_log_at_100_hz() -> None:
    """360000 samples; a few hundred holds revisiting 40 orientations. (The detector is
    O(n) with cumulative sums; this must run well under a second, no timing assert.)"""
    rng = np.random.default_rng(9)
    base = random_directions(rng, 40)
    dirs = base[np.arange(880) % 40]
    x, truth = simulate(rng, dirs, hold_s=(2.5, 3.5), trans_s=(1.0, 1.5))
    x = x[:360000]
    assert x.shape == (360000, 3)
    truth = truth[truth[:, 1] <= 360000]
    iv = detect_static(x, 100.0)
    assert abs(len(iv) - len(truth)) <= 1
    assert iv.orientations == 40


def test_static_intervals_object(log20) -> None:
    x, truth, _ = log20
    iv = detect_static(x, 100.0)
    assert len(iv) == 20
    r = repr(iv)
    assert r.startswith("StaticIntervals(20 intervals, 20 orientations") and "threshold=" in r
    with pytest.raises(dataclasses.FrozenInstanceError):
        iv.threshold = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        iv.means[0, 0] = 0.0  # read-only arrays
    assert iv.means.shape == (20, 3) and iv.std.shape == (20, 3)
    assert iv.start.dtype == np.int64 and iv.counts.dtype == np.int64
    np.testing.assert_allclose(iv.durations_s, iv.counts / 100.0)
    empty = detect_static(x, 100.0, threshold=1e-9)
    assert len(empty) == 0 and "0 intervals" in repr(empty)


# --------------------------------------------------------------------------------------
# input handling and validation
# --------------------------------------------------------------------------------------


def test_dataframe_columns_are_found(log20) -> None:
    x, truth, _ = log20
    ref = detect_static(x, 100.0, threshold=0.03)
    layouts = [
        {"t": np.arange(len(x)) / 100.0, "acc_z": x[:, 2], "acc_x": x[:, 0], "gyr_x": 0.0, "acc_y": x[:, 1]},
        {"AX": x[:, 0], "AY": x[:, 1], "AZ": x[:, 2], "temp": 25.0},
        {"X": x[:, 0], "Y": x[:, 1], "Z": x[:, 2]},
        {"part": "a", "time": np.arange(len(x)) / 100.0, "u": x[:, 0], "v": x[:, 1], "w": x[:, 2]},
    ]
    for cols in layouts:
        df = pd.DataFrame(cols)
        iv = detect_static(df, 100.0, threshold=0.03)
        np.testing.assert_allclose(iv.means, ref.means)


def test_dataframe_with_too_few_numeric_columns() -> None:
    df = pd.DataFrame({"part": ["a"] * 300, "u": 1.0, "v": 2.0})
    with pytest.raises(ValueError, match=r"samples: .*\['part', 'u', 'v'\].*2 numeric"):
        detect_static(df, 100.0)


def test_logdata_brings_its_rate(tmp_path: Path, log20) -> None:
    x, _, _ = log20
    p = tmp_path / "log.txt"
    np.savetxt(p, np.column_stack([np.arange(len(x)) / 50.0, x]), delimiter="\t")
    log = load_log(p)
    iv = detect_static(log, threshold=0.03)
    assert iv.rate_hz == pytest.approx(50.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rate_hz": 0.0}, r"rate_hz: got 0\.0, expected a finite number > 0"),
        ({"rate_hz": -100}, r"rate_hz: got -100, expected a finite number > 0"),
        ({"rate_hz": float("nan")}, r"rate_hz: got nan, expected a finite number > 0"),
        ({"rate_hz": None}, r"rate_hz: expected the sampling rate"),
        ({"window_s": 0.0}, r"window_s: got 0\.0, expected a finite number > 0"),
        ({"min_duration_s": -1.0}, r"min_duration_s: got -1\.0, expected a finite number >= 0"),
        ({"threshold": -0.1}, r"threshold: got -0\.1, expected a finite number > 0"),
        ({"threshold": float("inf")}, r"threshold: got inf, expected a finite number > 0"),
        ({"init_s": 0.0}, r"init_s: got 0\.0, expected a finite number > 0"),
        ({"init_s": 1e6}, r"init_s: expected a still period of 2\.\.1000 samples .* got 1000000\.0 s"),
        ({"multiples": ()}, r"multiples: got \[\], expected a non-empty sequence"),
        ({"multiples": (2.0, -1.0)}, r"multiples: got \[2\.0, -1\.0\], expected .* > 0"),
    ],
)
def test_argument_validation(kwargs: dict, match: str) -> None:
    x = np.tile([0.0, 0.0, G], (1000, 1)) + np.random.default_rng(0).normal(scale=0.01, size=(1000, 3))
    args = {"rate_hz": 100.0, **kwargs}
    rate = args.pop("rate_hz")
    with pytest.raises(ValueError, match=match):
        detect_static(x, rate, **args)


def test_a_setting_that_is_not_a_number_is_a_type_error() -> None:
    x = np.tile([0.0, 0.0, G], (1000, 1)) + np.random.default_rng(0).normal(scale=0.01, size=(1000, 3))
    with pytest.raises(TypeError, match=r"rate_hz: got 'fast', expected a finite number > 0"):
        detect_static(x, "fast")
    with pytest.raises(TypeError, match=r"window_s: got None, expected a finite number > 0"):
        detect_static(x, 100.0, window_s=None)


def test_samples_validation() -> None:
    x = np.tile([0.0, 0.0, G], (500, 1))
    with pytest.raises(ValueError, match=r"samples: expected shape \(n, 3\), got shape \(500, 2\)"):
        detect_static(x[:, :2], 100.0)
    with pytest.raises(ValueError, match=r"got shape \(3, 500\); it looks axis-major, pass samples\.T"):
        detect_static(x.T, 100.0)
    with pytest.raises(ValueError, match=r"samples: expected shape \(n, 3\), got shape \(1500,\)"):
        detect_static(x.ravel(), 100.0)
    bad = x.copy()
    bad[[17, 30, 31], 1] = np.nan
    bad[200, 0] = np.inf
    with pytest.raises(
        ValueError, match=r"samples: expected finite values, got 4 row\(s\) with NaN or inf \(first at index 17\)"
    ):
        detect_static(bad, 100.0)
    with pytest.raises(
        ValueError,
        match=r"samples: expected at least one window of 100 samples "
        r"\(window_s=1\.0 at 100\.0 Hz\), got 50",
    ):
        detect_static(x[:50], 100.0)
    with pytest.raises(TypeError, match=r"samples: expected an \(n, 3\) array of numbers"):
        detect_static([["a", "b", "c"]] * 200, 100.0)
    with pytest.raises(
        ValueError, match=r"samples: expected values of magnitude <= 1e\+150 .*got 1e\+200 at row 3, axis 2"
    ):
        detect_static(np.where(np.arange(500)[:, None] * [0, 0, 1] == 3, 1e200, x), 100.0)


def test_constant_log_is_all_static() -> None:
    x = np.tile([0.0, 0.0, 1000.0], (1000, 1))
    iv = detect_static(x, 100.0)
    assert len(iv) == 1 and iv.counts[0] == 1000
    assert "constant" in iv.threshold_source


# --------------------------------------------------------------------------------------
# load_log on temporary files
# --------------------------------------------------------------------------------------


def _synthetic_block(n: int = 600, rate: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(42)
    t = 12.5 + np.arange(n) / rate
    x = np.tile([0.3, -0.2, G], (n, 1)) + rng.normal(scale=0.03, size=(n, 3))
    return t, x


def _write(path: Path, rows: np.ndarray, delim: str, header: list[str] | None, fmt: str = "%.9g") -> None:
    lines = [] if header is None else [delim.join(header)]
    lines += [delim.join(fmt % v for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("delim", ["\t", ",", " "], ids=["tab", "comma", "space"])
@pytest.mark.parametrize("header", [True, False], ids=["header", "noheader"])
@pytest.mark.parametrize("with_time", [True, False], ids=["time", "notime"])
def test_load_layouts(tmp_path: Path, delim: str, header: bool, with_time: bool) -> None:
    t, x = _synthetic_block()
    p = tmp_path / "log.txt"
    rows = np.column_stack([t, x]) if with_time else x
    names = (["time", "acc_x", "acc_y", "acc_z"] if with_time else ["ax", "ay", "az"]) if header else None
    _write(p, rows, delim, names)
    if with_time:
        log = load_log(p)
        assert log.rate_hz == pytest.approx(100.0, rel=1e-6)
        assert log.time is not None
        np.testing.assert_allclose(log.time, t, rtol=1e-9)
    else:
        with pytest.raises(ValueError, match=r"rate_hz: .*no time column.*rate must be given"):
            load_log(p)
        log = load_log(p, rate_hz=100.0)
        assert log.time is None
    assert isinstance(log, LogData)
    np.testing.assert_allclose(log.samples, x, rtol=1e-8)
    assert log.samples.dtype == np.float64 and log.samples.shape == (600, 3)
    assert log.path == str(p) and log.labels is None
    if header:
        assert log.columns == (("acc_x", "acc_y", "acc_z") if with_time else ("ax", "ay", "az"))
    else:
        assert log.columns == (("col1", "col2", "col3") if with_time else ("col0", "col1", "col2"))
    assert "600 samples" in repr(log)


def test_load_time_header_over_tab_data(tmp_path: Path) -> None:
    """The ROS layout: t ax ay az, header with spaces over tab-separated data."""
    t, x = _synthetic_block()
    p = tmp_path / "acc_data.txt"
    p.write_text("t ax ay az\n" + "\n".join("\t".join(f"{v:.7e}" for v in r) for r in np.column_stack([t, x])))
    log = load_log(p)
    assert log.columns == ("ax", "ay", "az") and log.rate_hz == pytest.approx(100.0)


@pytest.mark.parametrize(
    ("scale", "name"),
    [(1e9, "timestamp"), (1e6, "timestamp"), (1e9, None), (1e3, "time_ms"), (1e9, "t_ns")],
)
def test_load_integer_time_units(tmp_path: Path, scale: float, name: str | None) -> None:
    t, x = _synthetic_block()
    stamps = np.round((1.7e9 + t) * scale).astype(np.int64) if scale > 1e3 else np.round(t * scale).astype(np.int64)
    p = tmp_path / "log.csv"
    lines = [] if name is None else [f"{name},ax,ay,az"]
    lines += [f"{s},{a:.6f},{b:.6f},{c:.6f}" for s, (a, b, c) in zip(stamps, x, strict=True)]
    p.write_text("\n".join(lines) + "\n")
    log = load_log(p)
    assert log.rate_hz == pytest.approx(100.0, rel=1e-6)
    assert log.time is not None
    assert np.median(np.diff(log.time)) == pytest.approx(0.01, rel=1e-6)


def test_load_extra_columns_and_selection(tmp_path: Path) -> None:
    t, x = _synthetic_block()
    gyro = np.zeros_like(x) + 0.01
    p = tmp_path / "imu.txt"
    _write(p, np.column_stack([t, x, gyro]), " ", None)
    log = load_log(p)  # time first, then the three columns after it
    np.testing.assert_allclose(log.samples, x, rtol=1e-8)
    assert log.columns == ("col1", "col2", "col3")
    log2 = load_log(p, columns=[4, 5, 6])
    np.testing.assert_allclose(log2.samples, gyro)
    log3 = load_log(p, columns=[1, 2, 3], time_column=None, rate_hz=100.0)
    assert log3.time is None
    with pytest.raises(ValueError, match=r"columns: column index 9 out of range, the file has 7 columns"):
        load_log(p, columns=[1, 2, 9])
    with pytest.raises(ValueError, match=r"columns: expected three column names or indices, got \[1, 2\]"):
        load_log(p, columns=[1, 2])

    ph = tmp_path / "imu.csv"
    _write(ph, np.column_stack([t, gyro, x]), ",", ["Timestamp", "gx", "gy", "gz", "AccX", "AccY", "AccZ"])
    logh = load_log(ph)
    np.testing.assert_allclose(logh.samples, x, rtol=1e-8)
    assert logh.columns == ("AccX", "AccY", "AccZ")
    logn = load_log(ph, columns=["accz", "accy", "accx"])
    np.testing.assert_allclose(logn.samples, x[:, ::-1], rtol=1e-8)
    with pytest.raises(ValueError, match=r"columns: no column named 'ax'; the file has columns \['Timestamp'"):
        load_log(ph, columns=["ax", "ay", "az"])
    with pytest.raises(ValueError, match=r"time_column: no column named 'clock'"):
        load_log(ph, time_column="clock")


def test_load_rostopic_csv_with_counter(tmp_path: Path) -> None:
    """rostopic echo -p layout: %time in ns, a seq counter, dotted acceleration names."""
    t, x = _synthetic_block(n=300)
    p = tmp_path / "imu.csv"
    head = (
        "%time,field.header.seq,field.orientation.w,"
        "field.linear_acceleration.x,field.linear_acceleration.y,field.linear_acceleration.z"
    )
    rows = [
        f"{int(round((1.7e9 + tt) * 1e9))},{i},1.0,{a:.6f},{b:.6f},{c:.6f}"
        for i, (tt, (a, b, c)) in enumerate(zip(t, x, strict=True))
    ]
    p.write_text(head + "\n" + "\n".join(rows) + "\n")
    log = load_log(p)
    assert log.columns == ("field.linear_acceleration.x", "field.linear_acceleration.y", "field.linear_acceleration.z")
    assert log.rate_hz == pytest.approx(100.0, rel=1e-6)
    # a counter column is never taken for an axis
    p2 = tmp_path / "counter.csv"
    _write(p2, np.column_stack([t * 1e9, np.arange(300), x]), ",", ["stamp", "seq", "u", "v", "w"], fmt="%.12g")
    log2 = load_log(p2)
    assert log2.columns == ("u", "v", "w")
    np.testing.assert_allclose(log2.samples, x, rtol=1e-8)


def test_load_labelled_csv_like_imucal(tmp_path: Path) -> None:
    t, x = _synthetic_block(n=400)
    p = tmp_path / "annotated.csv"
    parts = np.array(["x_p"] * 200 + ["x_a"] * 200)
    lines = ["part,samples,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"]
    lines += [
        f"{pt},{i + 1028},{a:.1f},{b:.1f},{c:.1f},1.0,0.0,-5.0"
        for i, (pt, (a, b, c)) in enumerate(zip(parts, x * 200, strict=True))
    ]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"rate_hz: .* has no time column .*'part', 'samples'"):
        load_log(p)
    log = load_log(p, rate_hz=204.8)
    assert log.columns == ("acc_x", "acc_y", "acc_z") and log.rate_hz == 204.8
    assert log.labels is not None and log.labels.dtype == object
    np.testing.assert_array_equal(log.labels, parts)
    np.testing.assert_allclose(log.samples, np.round(x * 200, 1))


def test_load_comment_header_quotes_and_blank_lines(tmp_path: Path) -> None:
    t, x = _synthetic_block(n=50)
    p = tmp_path / "c.csv"
    body = "\n".join(f'{a:.4f},"{b:.4f}",{c:.4f},{d:.4f}' for a, b, c, d in np.column_stack([t, x]))
    p.write_text("# recorded by a phone\n# t,ax,ay,az\n\n" + body + "\n\n")
    log = load_log(p)
    assert log.columns == ("ax", "ay", "az") and log.rate_hz == pytest.approx(100.0)
    np.testing.assert_allclose(log.samples, x, atol=1e-4)


def test_load_errors(tmp_path: Path) -> None:
    missing = tmp_path / "nope" / "acc.txt"
    with pytest.raises(FileNotFoundError, match="nope"):
        load_log(missing)
    t, x = _synthetic_block(n=20)
    p = tmp_path / "holes.csv"
    lines = ["t,ax,ay,az"] + [f"{a},{b},{c},{d}" for a, b, c, d in np.column_stack([t, x])]
    lines[6] = f"{t[5]},{x[5, 0]},,{x[5, 2]}"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        ValueError, match=r"1 row\(s\) of the acceleration columns .* not finite \(first at data row 5, line 7\)"
    ):
        load_log(p)
    e = tmp_path / "empty.txt"
    e.write_text("# nothing\n\n")
    with pytest.raises(ValueError, match="no data lines"):
        load_log(e)
    with pytest.raises(ValueError, match=r"rate_hz: got -1, expected a finite number > 0"):
        load_log(p, rate_hz=-1)
    _write(p, np.column_stack([t, x]), ",", ["t", "ax", "ay", "az"])
    with pytest.warns(UserWarning, match="says 100 Hz"):
        log = load_log(p, rate_hz=50.0)
    assert log.rate_hz == 50.0


# --------------------------------------------------------------------------------------
# real recordings
# --------------------------------------------------------------------------------------

#: Distinct orientations per session, as shared/data/README.md counts them ("roughly 39, 27 and
#: 23"); the detector must find them to within 30 %.
ROS_EXPECTED = {"data2": 39, "data3": 27, "data4": 23}


@pytest.mark.parametrize("session", sorted(ROS_EXPECTED))
def test_ros_sessions(session: str) -> None:
    log = load_log(shared_data("ros-imu-sessions", session, "acc_data.txt"))
    assert log.rate_hz == pytest.approx(100.0, rel=0.01)
    assert log.time is not None and log.samples.shape[1] == 3
    iv = detect_static(log)
    want = ROS_EXPECTED[session]
    assert 0.7 * want <= iv.orientations <= 1.3 * want, iv
    # the sensor is in m/s^2: the interval means have about the magnitude of g
    np.testing.assert_allclose(np.linalg.norm(iv.means, axis=1), 9.81, rtol=0.02)


def test_imucal_six_faces() -> None:
    path = shared_data("imucal-six-faces", "annotated_session.csv")
    with pytest.raises(ValueError, match="rate must be given"):
        load_log(path)
    log = load_log(path, rate_hz=204.8)
    assert log.columns == ("acc_x", "acc_y", "acc_z") and log.labels is not None
    iv = detect_static(log)
    assert iv.orientations >= 6, iv
    # every static face has an interval lying (mostly) inside it
    faces = ["x_p", "x_a", "y_p", "y_a", "z_p", "z_a"]
    found = set()
    for s, e in zip(iv.start, iv.stop, strict=True):
        lab, cnt = np.unique(log.labels[s:e], return_counts=True)
        major = lab[np.argmax(cnt)]
        if major in faces and cnt.max() >= 0.8 * (e - s):
            found.add(major)
    assert found == set(faces)
