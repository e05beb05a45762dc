"""beetlecal.noise against allantools (deviations, taus, EDF, confidence intervals), scipy (the chi-square
quantile), and simulated noise with known terms (recovery and coverage of the reported uncertainty)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from beetlecal import _core
from beetlecal.noise import (
    ONE_SIGMA_CI,
    AllanAccumulator,
    AllanDeviation,
    NoiseParameters,
    allan_deviation,
    noise_parameters,
    simulate_noise,
)

at = pytest.importorskip("allantools")
scipy_stats = pytest.importorskip("scipy.stats")

KINDS = {"overlapping": at.oadev, "modified": at.mdev, "hadamard": at.ohdev, "total": at.totdev}
RATE = 50.0


def _series(name: str, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    white = rng.normal(size=n)
    if name == "white":
        return white
    if name == "flicker":
        return at.noise.pink(n) + 0.0 * white
    if name == "random_walk":
        return np.cumsum(white) * 0.01
    if name == "ramp":
        return 3e-3 * np.arange(n) + 0.1 * white
    return white + np.cumsum(rng.normal(size=n)) * 0.01 + 1e-4 * np.arange(n) + at.noise.pink(n)


SERIES = ["white", "flicker", "random_walk", "ramp", "mixed"]


def _close(ours: np.ndarray, theirs: np.ndarray, rtol: float) -> bool:
    return bool(np.all(np.abs(ours - theirs) <= rtol * np.abs(theirs)))


@pytest.mark.parametrize("name", SERIES)
@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("data", ["rate", "phase"])
def test_deviations_equal_allantools_at_every_tau(name: str, kind: str, data: str) -> None:
    y = _series(name, 3001, seed=hash((name, kind)) % 1000)
    for taus in ("octave", "decade", np.array([0.02, 0.06, 1.0, 7.3])):
        theirs = KINDS[kind](y, rate=RATE, data_type="freq" if data == "rate" else "phase", taus=taus)
        ours = allan_deviation(y, RATE, taus=taus, kind=kind, data=data)
        np.testing.assert_array_equal(ours.taus, theirs[0])
        np.testing.assert_array_equal(ours.n_terms, theirs[3])
        assert _close(ours.adev[:, 0], theirs[1], 1e-10), ours.adev[:, 0] / theirs[1] - 1


def test_all_taus_and_many_columns_equal_allantools_column_by_column() -> None:
    x = np.column_stack([_series(s, 400, seed=i) for i, s in enumerate(SERIES)])
    for kind, fn in KINDS.items():
        ours = allan_deviation(x, RATE, taus="all", kind=kind)
        for c in range(x.shape[1]):
            theirs = fn(x[:, c], rate=RATE, data_type="freq", taus="all")
            np.testing.assert_array_equal(ours.taus, theirs[0])
            assert _close(ours.adev[:, c], theirs[1], 1e-10)


def _their_edf(kind: str, method: str, alpha: int, m: int, n: int) -> float:
    if method == "simple":
        return float(at.edf_simple(n, m, alpha))
    if kind == "total":
        return float(at.edf_totdev(n, m, alpha))
    d = 3 if kind == "hadamard" else 2
    return float(at.edf_greenhall(alpha=alpha, d=d, m=m, N=n, overlapping=True, modified=kind == "modified"))


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("alpha", [2, 1, 0, -1, -2])
@pytest.mark.parametrize("method", ["greenhall", "simple"])
def test_edf_and_confidence_intervals_equal_allantools(kind: str, alpha: int, method: str) -> None:
    y = _series("mixed", 20001, seed=4)
    ours = allan_deviation(y, RATE, kind=kind, alpha=alpha, edf=method)
    checked = 0
    for i, m in enumerate(ours.factors):
        try:
            edf = _their_edf(kind, method, alpha, int(m), ours.phase_samples)
        except NotImplementedError:  # allantools has no formula (alpha = 2, few terms): we give NaN
            assert np.isnan(ours.edf[i])
            continue
        if np.isnan(edf):  # SP 1065 table 5's flicker-phase formula past its range (a log < 0)
            assert np.isnan(ours.edf[i])
            continue
        assert abs(ours.edf[i] - edf) <= 1e-10 * abs(edf), (m, ours.edf[i], edf)
        if not edf > 0:  # a formula past its range (SP 1065 table 5 at m > N/2): no interval
            assert np.isnan(ours.ci_low[i, 0]) and np.isnan(ours.ci_high[i, 0])
            continue
        lo, hi = at.confidence_interval(ours.adev[i, 0], edf, ci=ONE_SIGMA_CI)
        assert abs(ours.ci_low[i, 0] - lo) <= 1e-6 * lo and abs(ours.ci_high[i, 0] - hi) <= 1e-6 * hi
        checked += 1
    assert checked >= len(ours.factors) - 3


def test_chi2_quantile_equals_scipy() -> None:
    for dof in [0.3, 1.0, 2.0, 3.7, 10.0, 55.5, 1e3, 4e4, 2e6, 1e8]:
        for p in [1e-8, 0.01, 0.158655, 0.5, 0.841345, 0.99, 1 - 1e-8]:
            if dof > 1e5 and p < 1e-3:
                # scipy's gammainc is off there (P(1e6, 994398.16) = 1.0000013266e-8 to 50 digits; it says
                # 0.99999999e-8), so its quantile is too.
                continue
            want = scipy_stats.chi2.ppf(p, dof)
            assert abs(_core.chi2_ppf(p, dof) - want) <= 1e-10 * want, (p, dof)


def test_dtypes_layouts_and_axis_give_the_same_deviation(tmp_path) -> None:
    rng = np.random.default_rng(1)
    counts = rng.integers(-3000, 3000, size=(5000, 3)).astype(np.int16)
    ref = allan_deviation(counts.astype(np.float64), 100.0)
    for x, axis in [
        (counts, 0),
        (counts.astype(np.float32), 0),
        (np.asfortranarray(counts), 0),
        (counts.T, 1),
        (counts.astype(np.int64)[::1], 0),
    ]:
        np.testing.assert_allclose(allan_deviation(x, 100.0, axis=axis).adev, ref.adev, rtol=1e-12)
    mm = np.memmap(tmp_path / "x.bin", dtype=np.float32, mode="w+", shape=(5000, 3))
    mm[:] = counts
    mm.flush()
    np.testing.assert_allclose(
        allan_deviation(np.memmap(tmp_path / "x.bin", dtype=np.float32, mode="r", shape=(5000, 3)), 100.0).adev,
        ref.adev,
        rtol=1e-12,
    )
    strided = allan_deviation(np.repeat(counts, 2, axis=0)[::2], 100.0)  # a copied, non-contiguous view
    np.testing.assert_allclose(strided.adev, ref.adev, rtol=1e-12)


def test_an_accumulator_fed_in_chunks_gives_exactly_one_call(tmp_path) -> None:
    rng = np.random.default_rng(8)
    counts = (rng.normal(size=(20_000, 3)) * 300 + [100, -50, 4000]).astype(np.int16)
    mm = np.memmap(tmp_path / "log.bin", dtype=np.int16, mode="w+", shape=counts.shape)
    mm[:] = counts
    mm.flush()
    log = np.memmap(tmp_path / "log.bin", dtype=np.int16, mode="r", shape=counts.shape)
    for kind in ("overlapping", "modified", "total"):
        acc = AllanAccumulator(200.0, columns=3)
        for start in range(0, len(log), 3001):  # blocks of a memmap, read in place
            acc.add(log[start : start + 3001])
        assert acc.rows == len(counts)
        assert acc.deviation(kind=kind) == allan_deviation(counts, 200.0, kind=kind)
    y = counts[:, 0].astype(np.float32)
    acc = AllanAccumulator(200.0, columns=1, data="phase")
    for part in np.array_split(y, 9):
        acc.add(part)
    assert acc.deviation(taus="all") == allan_deviation(y, 200.0, data="phase", taus="all")
    with pytest.raises(ValueError, match=r"^x\[20003, 0\]: got NaN"):
        acc.add(np.r_[np.ones(3), np.nan])
    with pytest.raises(ValueError, match="^chunk: got 3 columns, expected 1"):
        acc.add(counts[:10])
    assert "rows=20000" in repr(acc)


def test_results_are_immutable_and_round_trip_through_json(tmp_path) -> None:
    dev = allan_deviation(_series("mixed", 5000, 2), RATE)
    with pytest.raises(ValueError):
        dev.adev[0, 0] = 1.0
    with pytest.raises(AttributeError):
        dev.kind = "total"  # type: ignore[misc]
    assert AllanDeviation.from_json(dev.to_json()) == dev
    params = noise_parameters(dev)
    assert NoiseParameters.from_json(params.to_json()) == params
    (tmp_path / "noise.json").write_text(params.to_json())
    assert NoiseParameters.from_json(tmp_path / "noise.json") == params  # a pathlib.Path, as AccelCalibration's
    assert AllanDeviation.from_json(dev.to_json().encode()) == dev
    assert "NoiseParameters" in repr(params) and "AllanDeviation" in repr(dev)


@pytest.mark.parametrize(
    "bad, field",
    [
        (dict(x=np.ones(100)), "x[:, 0]"),  # constant signal
        (dict(x=np.ones(1)), "x"),  # a single sample
        (dict(x=np.r_[np.ones(5), np.nan, np.arange(50.0)]), "x[5, 0]"),
        (dict(x=np.r_[np.arange(50.0), np.inf]), "x[50, 0]"),
        (dict(taus=[1e3]), "taus"),  # longer than the data allow
        (dict(taus=[-1.0]), "taus"),
        (dict(taus="weekly"), "taus"),
        (dict(kind="allan"), "kind"),
        (dict(data="freq"), "data"),
        (dict(rate_hz=0.0), "rate_hz"),
        (dict(rate_hz=float("nan")), "rate_hz"),
        (dict(alpha=5), "alpha"),
        (dict(ci=1e-304), "ci"),  # inside (0, 1), but its upper tail 1 - ci / 2 rounds to 1
        (dict(ci=1.0 - 1e-16), "ci"),
        (dict(ci=0.0), "ci"),
        (dict(x=np.ones((10, 2), dtype=complex)), "x"),
        (dict(t=np.r_[np.arange(50) / RATE, 2.0 + np.arange(50) / RATE]), "t"),  # a gap
        (dict(t=np.cumsum(np.r_[0.0, np.full(99, 1 / RATE) * (1 + 0.01 * np.sin(np.arange(99)))])), "t"),
    ],
)
def test_bad_input_is_a_value_error_naming_the_argument(bad: dict, field: str) -> None:
    args = dict(x=np.random.default_rng(0).normal(size=100), rate_hz=RATE)
    args.update(bad)
    with pytest.raises(ValueError, match=rf"^{field.replace('[', '.').replace(']', '.')}: got "):
        allan_deviation(args.pop("x"), args.pop("rate_hz"), **args)


def test_uniform_time_stamps_pass_and_resampling_warns_how_much() -> None:
    y = np.random.default_rng(3).normal(size=200)
    t = np.arange(200) / RATE
    assert allan_deviation(y, RATE, t=t) == allan_deviation(y, RATE)
    jittered = t + np.r_[0.0, np.full(199, 0.2 / RATE)]
    with pytest.warns(RuntimeWarning, match=r"resampled 200 samples .* 20 % off 1/rate_hz"):
        allan_deviation(y, RATE, t=jittered, resample=True)


# -- recovery of simulated terms --------------------------------------------------------------------

# White noise crosses the bias-instability plateau at tau ~ 36 s and the plateau meets the random walk at
# ~ 3000 s: a 29-hour record at 5 Hz shows all three.
TRUTH = dict(white=1e-4, bias_instability=2.5e-5, random_walk=5e-7)
SIM_RATE, SIM_N, SEEDS = 5.0, 1 << 19, 16


@pytest.fixture(scope="module")
def fits() -> list[NoiseParameters]:
    return [
        noise_parameters(allan_deviation(simulate_noise(SIM_N, SIM_RATE, seed=s, **TRUTH), SIM_RATE))
        for s in range(SEEDS)
    ]


def _truth(name: str, truth: dict) -> float:
    return truth["white" if name == "white_noise" else name]


def _coverage(fits: list[NoiseParameters], name: str, truth: dict) -> float:
    z = np.array([(getattr(p, name)[0] - _truth(name, truth)) / p.std[name][0] for p in fits])
    return float(np.mean(np.abs(z) <= 1.0))


def test_white_noise_alone_is_recovered_within_2_percent_with_every_seed() -> None:
    for seed in range(10):
        y = simulate_noise(200_000, 100.0, white=3e-3, seed=seed)
        p = noise_parameters(allan_deviation(y, 100.0))
        assert abs(p.white_noise[0] / 3e-3 - 1) < 0.02
        assert abs(p.slope_line["white_noise"][0] / 3e-3 - 1) < 0.05


def test_mixed_terms_are_recovered_white_within_2_and_b_within_10_percent(fits: list[NoiseParameters]) -> None:
    for name, tol in (("white_noise", 0.02), ("bias_instability", 0.10), ("random_walk", 0.10)):
        est = np.array([getattr(p, name)[0] for p in fits]) / _truth(name, TRUTH)
        assert abs(np.median(est) - 1) < tol, (name, est)
    # Each seed: white noise within 2 %, bias instability within 10 % (their reported 1-sigma, ~0.2 % and
    # ~2 %, put 2 % and 10 % beyond 5 sigma). The random walk is seen over the last decade of taus only:
    # its reported 1-sigma is ~25 % here, so "within 10 %" cannot hold per seed for this record (see
    # test_random_walk_is_within_10_percent_per_seed_where_its_error_bar_allows); its median is held to it.
    assert all(abs(p.white_noise[0] / TRUTH["white"] - 1) < 0.02 for p in fits)
    assert all(abs(p.bias_instability[0] / TRUTH["bias_instability"] - 1) < 0.10 for p in fits)
    assert all(p.std["random_walk"][0] / TRUTH["random_walk"] > 0.1 for p in fits)
    # The slope-line method sees the plateau too (less exactly: the white noise still adds to it there).
    slope_b = np.median([p.slope_line["bias_instability"][0] for p in fits]) / TRUTH["bias_instability"]
    assert 0.95 < slope_b < 1.25


def test_reported_uncertainty_of_b_and_k_covers_the_truth_at_its_nominal_rate(fits: list[NoiseParameters]) -> None:
    # 16 draws at 68.3 %: the binomial 99 % band is about 0.38..0.98.
    for name in ("bias_instability", "random_walk"):
        assert 0.38 <= _coverage(fits, name, TRUTH) <= 0.98, name


# White noise and random walk simulated exactly as the model has them (the flicker bank above is an
# approximation that falls short of 1/f near the Nyquist frequency, which biases N by ~0.2 %, a model
# error N's statistical uncertainty, ~0.2 %, does not include).
EXACT = dict(white=1e-3, random_walk=1e-5)


@pytest.fixture(scope="module")
def exact_fits() -> list[NoiseParameters]:
    return [noise_parameters(allan_deviation(simulate_noise(1 << 17, 50.0, seed=s, **EXACT), 50.0)) for s in range(40)]


def test_reported_uncertainty_of_white_noise_covers_the_truth_when_the_model_is_exact(
    exact_fits: list[NoiseParameters],
) -> None:
    # The short taus that fix N share their samples (neighbouring octaves correlate by ~0.5): the error
    # bar holds only because the fit's covariance includes that correlation. 40 draws at 68.3 %: the
    # binomial 99 % band is about 0.49..0.87.
    assert 0.49 <= _coverage(exact_fits, "white_noise", EXACT) <= 0.87
    # No estimator beats the Cramer-Rao bound, N / sqrt(2 n) for white noise of n samples: an error bar
    # below it is wrong (the fit that took the taus as independent reported ~0.8 of it). Where the fit
    # also puts a small Q or K in (first order, they widen N's bar), the bar errs wide, never far.
    bound = EXACT["white"] / np.sqrt(2 * (1 << 17))
    reported = np.array([p.std["white_noise"][0] for p in exact_fits])
    scatter = np.std([p.white_noise[0] for p in exact_fits])
    assert np.all(reported > 0.95 * bound) and scatter > bound
    assert np.median(reported) < 2 * scatter


def test_random_walk_is_within_10_percent_per_seed_where_its_error_bar_allows() -> None:
    # "Within 10 %" per seed is a statement about the estimator's sampling distribution: it holds at a
    # 99 % rate where the reported 1-sigma (shown honest above) is below 10 % / 2.58 = 3.9 %. Such a
    # record: white noise meeting the random walk at tau = sqrt(3) N / K = 1.7 s, 5200 s long, so the walk
    # rules three decades of taus. 16 seeds at 99 %: at most one outside by chance (P(2+) ~ 1 %).
    truth = dict(white=1e-3, random_walk=1e-3)
    fits = [noise_parameters(allan_deviation(simulate_noise(1 << 18, 50.0, seed=s, **truth), 50.0)) for s in range(16)]
    reported = np.array([p.std["random_walk"][0] for p in fits]) / truth["random_walk"]
    scatter = np.std([p.random_walk[0] for p in fits]) / truth["random_walk"]
    assert np.median(reported) < 0.039 and scatter < 0.039, (reported, scatter)
    within = [abs(p.random_walk[0] / truth["random_walk"] - 1) < 0.10 for p in fits]
    assert sum(within) >= 15, [p.random_walk[0] for p in fits]
    assert 0.38 <= _coverage(fits, "random_walk", truth) <= 0.98


def test_kalibr_yaml_and_datasheet_units() -> None:
    y = simulate_noise(100_000, 100.0, white=1e-3, random_walk=1e-4, columns=6, seed=5)
    p = noise_parameters(allan_deviation(y, 100.0))
    text = p.to_kalibr_yaml()
    keys = [line.split(":")[0] for line in text.splitlines()]
    assert keys == [
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "update_rate",
    ]
    assert float(text.splitlines()[0].split(":")[1]) == pytest.approx(p.white_noise[:3].max(), rel=1e-6)
    gyro = p.datasheet("gyroscope")
    np.testing.assert_allclose(gyro["white_noise_deg_per_sqrt_h"], p.white_noise * 180 / np.pi * 60)
    acc = p.datasheet("accelerometer")
    np.testing.assert_allclose(acc["white_noise_ug_per_sqrt_hz"], p.white_noise / 9.80665 * 1e6)
    with pytest.raises(ValueError, match="^adev.kind: got"):
        noise_parameters(allan_deviation(y, 100.0, kind="total"))


def test_fitted_curve_is_the_sum_of_the_term_lines() -> None:
    y = simulate_noise(50_000, 100.0, white=1e-3, bias_instability=1e-4, seed=2)
    p = noise_parameters(allan_deviation(y, 100.0))
    terms = p.term_avar()
    np.testing.assert_allclose(p.model_adev() ** 2, terms.sum(axis=2))
    np.testing.assert_allclose(terms[:, 0, 1], p.white_noise[0] ** 2 / p.taus)


def test_a_warning_free_run() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        allan_deviation(np.random.default_rng(0).normal(size=1000), RATE)


def test_a_term_fitted_at_zero_gets_a_bound_not_nan() -> None:
    """A bias instability the record barely shows is often fitted at zero (here 3 of 16 seeds). Its
    uncertainty is then the largest value within one sigma of the data, sqrt of its squared term's
    sigma with the term freed (it was NaN, and the printout said B = 0 +- nan); the truth lies within
    it about as often as within a fitted term's."""
    truth = dict(white=0.01, bias_instability=1e-3)
    z, zeros = [], 0
    for seed in range(16):
        p = noise_parameters(allan_deviation(simulate_noise(1 << 18, 100.0, seed=seed, **truth), 100.0))
        b, sigma = p.bias_instability[0], p.std["bias_instability"][0]
        assert np.isfinite(sigma) and sigma > 0
        zeros += b == 0
        z.append(abs(b - truth["bias_instability"]) / sigma)
    assert zeros >= 2  # the case this test is about
    assert 0.38 <= np.mean(np.array(z) <= 1) <= 0.98 and max(z) < 3.5, z
