"""calibrate_accelerometer and calibrate_many against the independent scipy reference
(``beetlecal.reference.fit_least_squares``) and against the Cramer-Rao bound.

Fits are compared only on the twelve rotation invariants (``AccelParams.invariants()``), in units
of the Cramer-Rao standard deviation of the invariants at the truth (``reference.crlb``): the six S
terms one by one and the signs of K are not observable from |A|.
"""

from __future__ import annotations

import json
import pickle
import warnings
from typing import Any

import numpy as np
import pytest

import beetlecal as bc
from beetlecal import reference as ref
from beetlecal.testing.sensors import drifted, invariant_errors, random_sensor

from conftest import D24, D36, NOISE, G
from conftest import THETA as PAPER

K2_NAMES = ["K2_ax", "K2_ay", "K2_az"]


def crlb_std(theta: np.ndarray, directions: np.ndarray, noise: float = NOISE) -> np.ndarray:
    """Cramer-Rao std of the 12 invariants at the truth (gauge-independent to first order)."""
    return np.asarray(ref.crlb(theta, directions, G, noise)["std_invariants"])


def sigmas(a: np.ndarray, b: np.ndarray, std: np.ndarray) -> np.ndarray:
    return np.abs(np.asarray(a) - np.asarray(b)) / std


SENSORS = {"paper": PAPER, **{f"random{s}": random_sensor(np.random.default_rng(2000 + s)) for s in range(6)}}


# ------------------------------------------------------------------------------------------
# agreement with scipy (reference.fit_least_squares)
# ------------------------------------------------------------------------------------------

AGREEMENT = [(name, design, noise) for name in SENSORS for design, noise in (("24", NOISE), ("36", 5 * NOISE))]


@pytest.mark.parametrize("name, design, noise", AGREEMENT, ids=[f"{n}-{d}" for n, d, _ in AGREEMENT])
@pytest.mark.parametrize("gauge", ["preset", "triangular"])
def test_l2_agrees_with_scipy(name: str, design: str, noise: float, gauge: str) -> None:
    """With loss="l2" the package and scipy's least_squares find the same optimum: invariants
    within 0.05 Cramer-Rao std, from the same preset (crude and drifted) under the same gauge."""
    theta = SENSORS[name]
    d = D24 if design == "24" else D36
    std = crlb_std(theta, d, noise)
    rng = np.random.default_rng([list(SENSORS).index(name), int(design)])
    for k in range(2):
        raw = bc.simulate_static(theta, d, noise=noise, seed=int(rng.integers(2**62)))
        for preset in (None, drifted(theta, rng)):
            fit = bc.calibrate_accelerometer(raw, loss="l2", gauge=gauge, preset=preset, seed=k)
            expected = ref.fit_least_squares(raw, G, preset=preset, gauge=gauge, loss="l2")
            assert expected["status"] > 0, expected["message"]
            z = sigmas(fit.invariants, expected["invariants"], std)
            assert z.max() <= 0.05, (z.round(4), preset is None)
            # same optimum, the same cost as scipy reports it (least_squares' .cost, 1/2 sum e^2):
            # not above scipy's (to round-off)
            assert fit.cost <= expected["cost"] * (1 + 1e-8)
            assert fit.cost == pytest.approx(expected["cost"], rel=1e-6)
            assert fit.cost == pytest.approx(bc.cost(fit.params, raw, G, loss="l2"), rel=1e-12)


L1_CASES = [
    ("paper", 0),
    ("paper", 1),
    ("random0", 0),
    ("random1", 0),
    ("random2", 1),
    ("random3", 0),
    ("random4", 1),
    ("random5", 0),
]


@pytest.fixture(scope="module")
def l1_fits() -> dict[tuple[str, int], dict[str, Any]]:
    """For each case: the data, the package's L1 calibration and scipy's L2 and L1 answers."""
    out = {}
    for name, k in L1_CASES:
        theta = SENSORS[name]
        raw = bc.simulate_static(theta, D24, noise=NOISE, seed=300 + k)
        out[(name, k)] = dict(
            raw=raw,
            fit=bc.calibrate_accelerometer(raw, loss="l1", seed=k),
            l2=ref.fit_least_squares(raw, G, loss="l2"),
            l1=ref.fit_least_squares(raw, G, loss="l1"),
        )
    return out


@pytest.mark.parametrize("case", L1_CASES, ids=[f"{n}-{k}" for n, k in L1_CASES])
def test_l1_cost_not_above_scipy_l2_answer(case: tuple[str, int], l1_fits: dict) -> None:
    f = l1_fits[case]
    mine = bc.cost(f["fit"].params, f["raw"], G, loss="l1")
    assert mine == pytest.approx(f["fit"].cost, rel=1e-12)
    assert mine <= bc.cost(f["l2"]["x"], f["raw"], G, loss="l1")


@pytest.mark.parametrize("case", L1_CASES, ids=[f"{n}-{k}" for n, k in L1_CASES])
def test_l1_cost_not_above_scipy_l1_answer(case: tuple[str, int], l1_fits: dict) -> None:
    """The L1 optimum (Eq. 13) interpolates as many residuals as free parameters; the
    reference reaches it by a sequential linear programme. The package must do at least as well
    (up to round-off, 1e-9 relative)."""
    f = l1_fits[case]
    mine = bc.cost(f["fit"].params, f["raw"], G, loss="l1")
    theirs = bc.cost(f["l1"]["x"], f["raw"], G, loss="l1")
    std = crlb_std(SENSORS[case[0]], D24)
    gap = sigmas(f["fit"].invariants, f["l1"]["invariants"], std).max()
    assert mine <= theirs * (1 + 1e-9), f"L1 {mine:.10e}, scipy {theirs:.10e}; invariants {gap:.3f} CRLB std apart"


# ------------------------------------------------------------------------------------------
# accuracy
# ------------------------------------------------------------------------------------------


def antisymmetric_from(preset: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``preset`` with the antisymmetric misalignment differences of ``theta`` (symmetric sums kept)."""
    out = preset.copy()
    for i, j in ((6, 8), (7, 10), (9, 11)):
        mean, half = (preset[i] + preset[j]) / 2, (theta[i] - theta[j]) / 2
        out[i], out[j] = mean + half, mean - half
    return out


@pytest.mark.parametrize("name", list(SENSORS))
@pytest.mark.parametrize("gauge", ["preset", "triangular"])
def test_noise_free_data_recovers_the_invariants_without_k2(name: str, gauge: str) -> None:
    """Without noise and with K2 = 0 (a rotation of the frame is then exactly unobservable, so any
    gauge is as good as any other) the invariants come back within 0.01 Cramer-Rao std (at 10
    micro-g), from the crude preset and from a drifted one."""
    theta = SENSORS[name].copy()
    theta[12:15] = 0.0
    raw = bc.simulate_static(theta, D24, noise=0.0, seed=1)
    std = crlb_std(theta, D24)
    truth = ref.invariants(theta)
    for preset in (None, drifted(theta, np.random.default_rng(7))):
        fit = bc.calibrate_accelerometer(raw, gauge=gauge, preset=preset, seed=3)
        z = sigmas(fit.invariants, truth, std)
        assert z.max() <= 0.01, z


@pytest.mark.parametrize("name", list(SENSORS))
def test_noise_free_data_recovers_the_invariants(name: str) -> None:
    """Without noise the invariants come back within 0.01 Cramer-Rao std (at 10 micro-g), under
    the preset gauge from a drifted preset that holds the true antisymmetric differences.

    (K2 breaks the rotation symmetry: with |K2| ~ 1e-4 |K| and misalignments ~ 1e-2, a preset whose
    antisymmetric differences are off by ~1e-2 biases the invariants by a few tenths of a std
    even without noise -- a property of the model, scipy finds the same; for the paper's sensor the
    bias is ~2e-3 std, see test_noise_free_paper_sensor_from_the_crude_preset.)"""
    theta = SENSORS[name]
    raw = bc.simulate_static(theta, D24, noise=0.0, seed=1)
    std = crlb_std(theta, D24)
    preset = antisymmetric_from(drifted(theta, np.random.default_rng(7)), theta)
    fit = bc.calibrate_accelerometer(raw, preset=preset, seed=3)
    z = sigmas(fit.invariants, ref.invariants(theta), std)
    assert z.max() <= 0.01, z


def test_noise_free_data_free_gauge_recovers_the_invariants_of_the_paper_sensor() -> None:
    """gauge="free": the search moves all six S terms (the paper's way), the polish then refines
    only what the data can see and keeps the search's rotation. That rotation enters the
    invariants only through K2, which is small for the paper's sensor: without noise the
    invariants come back within 0.01 Cramer-Rao std from the crude and from a drifted preset."""
    raw = bc.simulate_static(PAPER, D24, noise=0.0, seed=1)
    std = crlb_std(PAPER, D24)
    for preset in (None, drifted(PAPER, np.random.default_rng(7))):
        with pytest.warns(UserWarning):
            fit = bc.calibrate_accelerometer(raw, gauge="free", preset=preset, seed=3)
        z = sigmas(fit.invariants, ref.invariants(PAPER), std)
        assert z.max() <= 0.01, z


@pytest.mark.parametrize("gauge", ["preset", "triangular"])
def test_noise_free_paper_sensor_from_the_crude_preset(gauge: str) -> None:
    """The paper's sensor (small K2): from the crude preset (no misalignment) and a drifted one,
    invariants within 0.01 Cramer-Rao std."""
    raw = bc.simulate_static(PAPER, D24, noise=0.0, seed=1)
    std = crlb_std(PAPER, D24)
    for preset in (None, drifted(PAPER, np.random.default_rng(3))):
        fit = bc.calibrate_accelerometer(raw, gauge=gauge, preset=preset, seed=3)
        z = sigmas(fit.invariants, ref.invariants(PAPER), std)
        assert z.max() <= 0.01, z


def test_monte_carlo_rmse_reaches_the_cramer_rao_bound() -> None:
    """200 noisy data sets of 40 random sensors (5 each) unlike the paper's, each sensor calibrated
    from a drifted preset by the default call: the pooled RMSE of the twelve invariants, in units
    of their Cramer-Rao std, is <= 1.1 (the bound is reached: the default is efficient)."""
    z = invariant_errors(bc.simulate_static, bc.calibrate_many, D24, g=G, noise=NOISE, n_sensors=40, per_sensor=5)
    assert z.shape == (200, 12)
    ratios = np.sqrt(np.mean(z**2, axis=0))
    pooled = float(np.sqrt(np.mean(z**2)))
    # The figures per invariant: python benchmarks/accuracy.py
    assert pooled <= 1.1
    # with 200 data sets a ratio has a sampling error of ~5 %: 1.3 is far out
    assert ratios.max() <= 1.3, dict(zip(bc.INVARIANT_NAMES, ratios.round(3), strict=True))


# ------------------------------------------------------------------------------------------
# the paper's protocol (Sec. 3.4)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["crude", "drifted"])
def test_paper_protocol_runs_and_lowers_the_cost(preset: str) -> None:
    raw = bc.simulate_static(PAPER, D24, noise=NOISE, seed=11)
    start = ref.crude_preset(raw, G) if preset == "crude" else drifted(PAPER, np.random.default_rng(5))
    fit = bc.calibrate_accelerometer(
        raw,
        procedure="staged",
        loss="l1",
        optimizer=bc.Bsas(),
        rounds=2,
        seed=4,
        preset=None if preset == "crude" else start,
    )
    start_cost = bc.cost(start, raw, G, loss="l1")
    names = [name for name, _ in fit.history]
    assert names == [f"{g}/{r}" for r in (1, 2) for g in ("scale", "bias", "misalignment", "nonlinear")]
    assert fit.history[0][1][0] == pytest.approx(start_cost, rel=1e-12)
    assert fit.cost < start_cost
    assert fit.cost == pytest.approx(bc.cost(fit.params, raw, G, loss="l1"), rel=1e-12)
    assert fit.loss == "l1" and fit.procedure == "staged"
    previous = fit.history[0][1][0]
    for name, h in fit.history:
        assert h[0] == pytest.approx(previous, rel=1e-12), name  # each stage starts where the last ended
        assert np.all(np.diff(h) <= 0), name  # the best cost never goes up
        previous = h[-1]
    assert fit.nit == sum(len(h) - 1 for _, h in fit.history)


def test_staged_without_polish_ends_at_the_search() -> None:
    raw = bc.simulate_static(PAPER, D24, noise=NOISE, seed=12)
    fit = bc.calibrate_accelerometer(raw, procedure="staged", loss="l1", rounds=1, polish=False, seed=1)
    assert [n for n, _ in fit.history] == ["scale/1", "bias/1", "misalignment/1", "nonlinear/1"]
    assert fit.cost == pytest.approx(fit.history[-1][1][-1], rel=1e-12)


# ------------------------------------------------------------------------------------------
# the result object
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_raw() -> np.ndarray:
    return bc.simulate_static(PAPER, D24, noise=NOISE, seed=21)


@pytest.fixture(scope="module")
def paper_fit(paper_raw: np.ndarray) -> bc.AccelCalibration:
    return bc.calibrate_accelerometer(paper_raw, seed=5)


ARRAYS = ("x", "residuals", "free", "std", "covariance", "std_symmetric", "invariants", "std_invariants")
SCALARS = ("cost", "loss", "procedure", "gauge", "noise", "noise_estimated", "nfev", "nit", "success", "message", "g")


def assert_same_result(a: bc.AccelCalibration, b: bc.AccelCalibration, *, elapsed: bool = True) -> None:
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in SCALARS + (("elapsed",) if elapsed else ()):
        assert getattr(a, name) == getattr(b, name), name
    assert a.params == b.params
    np.testing.assert_array_equal(a.params.to_array(), b.params.to_array())
    assert [n for n, _ in a.history] == [n for n, _ in b.history]
    for (_, ha), (_, hb) in zip(a.history, b.history, strict=True):
        np.testing.assert_array_equal(ha, hb)


def test_result_fields(paper_fit: bc.AccelCalibration, paper_raw: np.ndarray) -> None:
    f = paper_fit
    assert isinstance(f.params, bc.AccelParams)
    np.testing.assert_array_equal(f.x, f.params.to_array())
    assert f.loss == "l2" and f.procedure == "joint" and f.gauge == "preset" and f.g == G
    assert f.success
    assert f.residuals.shape == (24,)
    np.testing.assert_allclose(f.residuals, bc.residuals(f.params, paper_raw, G), rtol=0, atol=1e-14)
    assert f.cost == pytest.approx(0.5 * np.sum(f.residuals**2), rel=1e-12)  # least_squares' cost
    assert f.free.dtype == bool and f.free.all()
    assert f.covariance.shape == (15, 15)
    assert np.all(np.isfinite(f.std)) and np.all(f.std > 0)
    np.testing.assert_allclose(f.invariants, f.params.invariants(), rtol=1e-15)
    assert f.noise_estimated
    # the estimated noise is the residual RMS with n - p degrees of freedom
    assert f.noise == pytest.approx(np.sqrt(np.sum(f.residuals**2) / (24 - 12)) / G, rel=1e-12)
    assert f.nfev > 0 and f.nit > 0 and f.elapsed >= 0


def test_given_noise_gives_the_cramer_rao_errors(paper_raw: np.ndarray) -> None:
    """With the true noise given, the reported errors are the Cramer-Rao ones (evaluated at the
    estimate instead of the truth: within a few per cent)."""
    fit = bc.calibrate_accelerometer(paper_raw, noise=NOISE, seed=5)
    assert not fit.noise_estimated and fit.noise == NOISE
    expected = ref.crlb(PAPER, D24, G, NOISE)
    np.testing.assert_allclose(fit.std_invariants, expected["std_invariants"], rtol=0.05)
    np.testing.assert_allclose(fit.std_symmetric, expected["std_sym"], rtol=0.05)
    np.testing.assert_allclose(
        fit.std[[0, 1, 2, 3, 4, 5, 12, 13, 14]], expected["std_theta"][[0, 1, 2, 3, 4, 5, 12, 13, 14]], rtol=0.05
    )


@pytest.mark.parametrize(
    "gauge, fix",
    [("preset", []), ("triangular", []), ("free", []), ("preset", K2_NAMES), ("preset", ["b_y0", "S_ayx"])],
)
def test_core_covariance_is_the_oracles(monkeypatch: pytest.MonkeyPatch, gauge: str, fix: list[str]) -> None:
    """The core computes B (B^T J^T J B)^+ B^T with each calibration (in the worker threads of a
    batch); on noise-free data at the truth it must be the independent oracle's B F^-1 B^T for
    unit noise, for every gauge (the free gauge's errors are those of its observable part, the
    preset gauge's) and with parameters held; and the reported covariance is it times sigma_e^2."""
    import beetlecal.calibrate as calibrate_module

    outs = []
    core_calibrate = calibrate_module._core.calibrate

    def recording(*args: Any) -> dict:
        outs.append(core_calibrate(*args))
        return outs[-1]

    monkeypatch.setattr(calibrate_module._core, "calibrate", recording)
    truth = PAPER.copy()
    if gauge == "triangular":  # a sensor in that gauge, so that the fit stays at it
        truth[[6, 7, 9]] = 0.0
    raw = bc.AccelParams.from_array(truth).forward(G * D24)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fit = bc.calibrate_accelerometer(raw, gauge=gauge, fix=fix, preset=truth, noise=1.0 / G, seed=3)
    expected = ref.crlb(truth, D24, G, noise=1.0 / G, gauge="preset" if gauge == "free" else gauge, fix=fix)
    scale = np.abs(expected["cov_theta"]).max()
    np.testing.assert_allclose(outs[-1]["unit_covariance"], expected["cov_theta"], rtol=0, atol=1e-7 * scale)
    # fit.noise is sigma_e / g: (sigma_e / g) g is sigma_e only to the last bit or two.
    np.testing.assert_allclose(fit.covariance, (fit.noise * G) ** 2 * outs[-1]["unit_covariance"], rtol=1e-14)


def test_fixed_parameters_stay_at_the_preset_with_nan_std(paper_raw: np.ndarray) -> None:
    preset = drifted(PAPER, np.random.default_rng(8))
    fit = bc.calibrate_accelerometer(paper_raw, preset=preset, fix=K2_NAMES, seed=1)
    np.testing.assert_array_equal(fit.x[12:15], preset[12:15])
    assert np.all(np.isnan(fit.std[12:15]))
    assert np.all(np.isfinite(fit.std[:12]))
    np.testing.assert_array_equal(fit.free, np.arange(15) < 12)
    fit = bc.calibrate_accelerometer(paper_raw, preset=preset, fix=["b_y0"], seed=1)
    assert fit.x[4] == preset[4] and np.isnan(fit.std[4])
    assert not fit.free[4] and fit.free.sum() == 14
    assert "(held)" in repr(fit)


def test_preset_gauge_keeps_the_antisymmetric_differences(paper_raw: np.ndarray) -> None:
    preset = drifted(PAPER, np.random.default_rng(9))
    fit = bc.calibrate_accelerometer(paper_raw, preset=preset, seed=1)
    for i, j in ((6, 8), (7, 10), (9, 11)):
        assert fit.x[i] - fit.x[j] == pytest.approx(preset[i] - preset[j], abs=1e-15)


def test_triangular_gauge(paper_raw: np.ndarray) -> None:
    fit = bc.calibrate_accelerometer(paper_raw, gauge="triangular", preset=PAPER, seed=1)
    for name in ("S_axz", "S_axy", "S_ayx"):
        i = bc.AccelParams.NAMES.index(name)
        assert fit.x[i] == 0.0 and np.isnan(fit.std[i]) and not fit.free[i]
    assert fit.free.sum() == 12


def test_free_gauge_warns(paper_raw: np.ndarray) -> None:
    with pytest.warns(UserWarning, match="free"):
        fit = bc.calibrate_accelerometer(paper_raw, gauge="free", seed=1)
    assert fit.gauge == "free" and fit.free.all()
    with pytest.warns(UserWarning, match="free"):
        bc.calibrate_many(paper_raw[None], gauge="free", seed=1)


@pytest.mark.parametrize("name", ["paper", "random0", "random1"])
def test_free_gauge_is_the_observable_optimum_at_the_searched_rotation(name: str) -> None:
    """gauge="free" with loss="l2" ends where the preset gauge ends when started from the free fit
    itself: the least-squares optimum of everything observable, at the rotation the search chose
    (its antisymmetric S carry no information and their errors are NaN)."""
    theta = SENSORS[name]
    raw = bc.simulate_static(theta, D24, noise=NOISE, seed=1)
    with pytest.warns(UserWarning):
        fit = bc.calibrate_accelerometer(raw, gauge="free", seed=1)
    again = ref.fit_least_squares(raw, G, preset=fit.x, gauge="preset")
    std = crlb_std(theta, D24)
    z = sigmas(fit.invariants, again["invariants"], std)
    assert fit.cost <= again["cost"] * (1 + 1e-9)
    assert z.max() <= 0.05
    assert np.isnan(fit.std[6:12]).all() and np.isfinite(fit.std_symmetric).all()


def test_no_warning_for_the_other_gauges(paper_raw: np.ndarray) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bc.calibrate_accelerometer(paper_raw, gauge="preset", seed=1)
        bc.calibrate_accelerometer(paper_raw, gauge="triangular", seed=1)


def test_apply_gives_gravity(paper_fit: bc.AccelCalibration, paper_raw: np.ndarray) -> None:
    a = paper_fit.apply(paper_raw)
    assert a.shape == (24, 3)
    norms = np.linalg.norm(a, axis=1)
    np.testing.assert_allclose(norms - G, paper_fit.residuals, rtol=0, atol=1e-12)
    assert np.abs(norms - G).max() <= 5 * NOISE * G
    # started from the truth, the directions are the positions (to the noise, 1e-5)
    fit = bc.calibrate_accelerometer(paper_raw, preset=PAPER, seed=5)
    a = fit.apply(paper_raw)
    assert np.abs(a / np.linalg.norm(a, axis=1, keepdims=True) - D24).max() <= 1e-4


def test_json_round_trip(paper_raw: np.ndarray, tmp_path: Any) -> None:
    for fit in (
        bc.calibrate_accelerometer(paper_raw, seed=5, fix=K2_NAMES),
        bc.calibrate_accelerometer(paper_raw, seed=5, loss="l1", procedure="staged", rounds=1),
    ):
        text = fit.to_json()
        assert json.loads(text)["params"] == fit.params.to_dict()
        back = bc.AccelCalibration.from_json(text)
        assert back == fit
        assert_same_result(back, fit)
        path = tmp_path / "cal.json"
        assert fit.to_json(str(path)) == text
        from_file = bc.AccelCalibration.from_json(str(path))
        assert from_file == fit
        assert_same_result(from_file, fit)
    with pytest.raises(ValueError, match="format"):
        bc.AccelCalibration.from_json(json.dumps({"format": "something else"}))


def test_pickle_round_trip(paper_fit: bc.AccelCalibration) -> None:
    back = pickle.loads(pickle.dumps(paper_fit))
    assert back == paper_fit
    assert_same_result(back, paper_fit)


def test_repr_shows_every_parameter_with_error(paper_fit: bc.AccelCalibration) -> None:
    """Every observable parameter has its error; a misalignment term alone (a gauge's choice) has
    the gauge's meaning instead, and the observable sums carry the errors."""
    lines = repr(paper_fit).splitlines()
    for i, name in enumerate(bc.AccelParams.NAMES):
        line = next(line for line in lines if line.strip().startswith(name + " "))
        assert ("+-" in line) == (i not in range(6, 12)), line
    for name in ("S_axz+S_ayz", "S_axy+S_azy", "S_ayx+S_azx"):
        assert "+-" in next(line for line in lines if line.strip().startswith(name))


def test_seed_determinism(paper_raw: np.ndarray) -> None:
    for kwargs in ({}, dict(procedure="staged", loss="l1", rounds=1)):
        a = bc.calibrate_accelerometer(paper_raw, seed=42, **kwargs)
        b = bc.calibrate_accelerometer(paper_raw, seed=42, **kwargs)
        assert_same_result(a, b, elapsed=False)
        c = bc.calibrate_accelerometer(paper_raw, seed=43, **kwargs)
        assert any(not np.array_equal(hc, ha) for (_, hc), (_, ha) in zip(c.history, a.history, strict=True))
    # the optimizer's own seed is used when no seed is given
    a = bc.calibrate_accelerometer(paper_raw, optimizer=bc.Bsas(seed=3))
    b = bc.calibrate_accelerometer(paper_raw, optimizer=bc.Bsas(seed=3))
    assert_same_result(a, b, elapsed=False)


@pytest.mark.parametrize("workers", [1, 2])
def test_calibrate_many_equals_one_by_one(workers: int) -> None:
    rng = np.random.default_rng(31)
    theta = random_sensor(rng)
    batch = np.stack([bc.simulate_static(theta, D24, noise=NOISE, seed=s) for s in range(4)])
    seeds = [5, 6, 7, 8]
    for kwargs in ({}, dict(loss="l1", procedure="staged", rounds=1, preset=drifted(theta, rng))):
        many = bc.calibrate_many(batch, seeds=seeds, workers=workers, **kwargs)
        assert len(many) == 4
        for raw, seed, got in zip(batch, seeds, many, strict=True):
            assert_same_result(got, bc.calibrate_accelerometer(raw, seed=seed, **kwargs), elapsed=False)


def test_a_failing_data_set_is_kept_as_its_error_with_keep_going() -> None:
    """The core's keep_going mode (what monte_carlo uses): the data set that cannot be
    calibrated (all positions in one plane) gives its ValueError in place, the others equal
    their fits alone; without it the same batch raises, naming the data set."""
    from beetlecal.calibrate import _calibrate_batch

    rng = np.random.default_rng(32)
    theta = random_sensor(rng)
    good = bc.simulate_static(theta, D24, noise=NOISE, seed=1)
    planar = good.copy()
    planar[:, 2] = planar[0, 2]
    batch = np.stack([good, planar, good])
    out = _calibrate_batch(batch, [5, 6, 7], None, None, {}, keep_going=True)
    assert isinstance(out[1], ValueError) and str(out[1]).startswith("data set 1:")
    for i in (0, 2):
        assert_same_result(out[i], bc.calibrate_accelerometer(batch[i], seed=[5, 6, 7][i]), elapsed=False)
    with pytest.raises(ValueError, match="^data set 1:"):
        bc.calibrate_many(batch, seeds=[5, 6, 7])


def test_calibrate_many_seed_gives_the_same_results_for_any_workers() -> None:
    batch = np.stack([bc.simulate_static(PAPER, D24, noise=NOISE, seed=s) for s in range(3)])
    one = bc.calibrate_many(batch, seed=9, workers=1)
    two = bc.calibrate_many(batch, seed=9, workers=2)
    for a, b in zip(one, two, strict=True):
        assert_same_result(a, b, elapsed=False)


def test_callback_sees_stages_and_can_stop(paper_raw: np.ndarray) -> None:
    seen: list[dict] = []

    def record(progress: Any) -> None:
        seen.append(dict(progress))

    fit = bc.calibrate_accelerometer(paper_raw, procedure="staged", rounds=1, seed=1, callback=record)
    stages = [p["stage"] for p in seen]
    assert list(dict.fromkeys(stages)) == ["scale/1", "bias/1", "misalignment/1", "nonlinear/1"]
    assert len(seen) == fit.nit
    assert {"x", "fun", "nit", "nfev", "step", "antenna", "stage"} <= set(seen[0])
    calls = []

    def stop(progress: Any) -> None:
        calls.append(progress["stage"])
        if len(calls) == 5:
            raise StopIteration

    stopped = bc.calibrate_accelerometer(paper_raw, seed=1, callback=stop)
    assert len(calls) == 5 and calls[0] == "joint"
    assert stopped.nit == 5
    assert "StopIteration" in stopped.message or "stopped" in stopped.message
    # a stopped run is not polished: it ends at the search's best
    assert stopped.cost == pytest.approx(stopped.history[-1][1][-1], rel=1e-12)


def test_callback_errors_propagate(paper_raw: np.ndarray) -> None:
    def boom(progress: Any) -> None:
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        bc.calibrate_accelerometer(paper_raw, seed=1, callback=boom)


# ------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------


def test_bad_raw(paper_raw: np.ndarray) -> None:
    bad = paper_raw.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="raw"):
        bc.calibrate_accelerometer(bad)
    bad[3, 1] = np.inf
    with pytest.raises(ValueError, match="raw"):
        bc.calibrate_accelerometer(bad)
    with pytest.raises(ValueError, match="raw"):
        bc.calibrate_accelerometer(paper_raw[:, :2])
    with pytest.raises(ValueError, match="raw"):
        bc.calibrate_accelerometer(paper_raw.reshape(-1))
    with pytest.raises(ValueError, match="raw_batch"):
        bc.calibrate_many(paper_raw)
    with pytest.raises(ValueError, match="raw_batch"):
        bc.calibrate_many(np.where(np.ones((2, 24, 3)) * (np.arange(3) == 2), np.nan, paper_raw))


def test_unknown_fix_name(paper_raw: np.ndarray) -> None:
    with pytest.raises(ValueError, match="fix.*K2_aw"):
        bc.calibrate_accelerometer(paper_raw, fix=["K2_aw"])


@pytest.mark.parametrize("j", [0, 1, 2])
def test_preset_with_zero_scale(paper_raw: np.ndarray, j: int) -> None:
    preset = PAPER.copy()
    preset[j] = 0.0
    with pytest.raises(ValueError, match=f"preset.*{bc.AccelParams.NAMES[j]}"):
        bc.calibrate_accelerometer(paper_raw, preset=preset)


def test_preset_bad_values(paper_raw: np.ndarray) -> None:
    with pytest.raises(ValueError, match="preset"):
        bc.calibrate_accelerometer(paper_raw, preset=np.r_[PAPER[:4], np.nan, PAPER[5:]])
    with pytest.raises(ValueError, match="preset"):
        bc.calibrate_accelerometer(paper_raw, preset=PAPER[:14])


def icosahedron() -> np.ndarray:
    """The 12 vertices of an icosahedron: a 12-position design as well conditioned as the 24 of
    Sec. 3.3 (smallest relative singular value ~0.16 either way, bc.observability)."""
    phi = (1 + 5**0.5) / 2
    v = [[0, a, b * phi] for a in (1, -1) for b in (1, -1)] + [[a, b * phi, 0] for a in (1, -1) for b in (1, -1)]
    v += [[b * phi, 0, a] for a in (1, -1) for b in (1, -1)]
    out = np.array(v, dtype=float)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


@pytest.mark.parametrize("fix, needed", [(None, 12), (K2_NAMES, 9), (K2_NAMES + ["b_x0"], 8)])
def test_too_few_positions(fix: Any, needed: int) -> None:
    raw = bc.simulate_static(PAPER, icosahedron()[: needed - 1], noise=NOISE, seed=1)
    with pytest.raises(ValueError, match=f"raw.*at least {needed}"):
        bc.calibrate_accelerometer(raw, preset=PAPER, fix=fix)


def test_twelve_well_placed_positions_are_enough() -> None:
    d = icosahedron()
    assert bc.observability(PAPER, d).rank == 12
    raw = bc.simulate_static(PAPER, d, noise=NOISE, seed=1)
    fit = bc.calibrate_accelerometer(raw, seed=1)
    std = crlb_std(PAPER, d)
    assert sigmas(fit.invariants, ref.fit_least_squares(raw, G)["invariants"], std).max() <= 0.05


@pytest.mark.parametrize("preset", ["truth", "crude"])
@pytest.mark.parametrize("design", ["plane-z", "plane-x"])
def test_positions_in_one_plane_are_refused(preset: str, design: str) -> None:
    """All positions in one plane (the group about one axis only): the axis perpendicular to the
    plane never sees gravity, its scale, bias and K2 are not observable (the Fisher matrix is
    singular: bc.observability reports rank < 12)."""
    d15 = bc.positions(15)
    d = d15[48:] if design == "plane-z" else d15[:24]
    raw = bc.simulate_static(PAPER, d, noise=NOISE, seed=2)
    assert bc.observability(PAPER, d).rank < 12
    with pytest.raises(ValueError, match="raw"):
        bc.calibrate_accelerometer(raw, preset=PAPER if preset == "truth" else None, seed=1)


@pytest.mark.parametrize("g", [0.0, -9.8, float("nan"), float("inf")])
def test_bad_g(paper_raw: np.ndarray, g: float) -> None:
    with pytest.raises(ValueError, match="^g: got"):
        bc.calibrate_accelerometer(paper_raw, g=g)


@pytest.mark.parametrize(
    "argument, value",
    [("loss", "l3"), ("loss", "L1"), ("procedure", "stages"), ("gauge", "rotation"), ("rounds", 0), ("noise", -1.0)],
)
def test_bad_choices(paper_raw: np.ndarray, argument: str, value: Any) -> None:
    with pytest.raises(ValueError, match=argument):
        bc.calibrate_accelerometer(paper_raw, **{argument: value})
    with pytest.raises(ValueError, match=argument):
        bc.calibrate_many(paper_raw[None], **{argument: value})


def test_a_fit_through_every_position_estimates_no_noise():
    """Six positions, six free parameters: the residuals are rounding (sqrt(sum e^2 / max(n - p, 1))
    gave ~1e-16, and error bars of 1e-16 with it). With nothing to estimate the noise from, it is NaN
    and so are the errors, as scipy's curve_fit reports an infinite covariance; a noise given sets them."""
    from beetlecal.calibrate import MODELS

    truth = bc.AccelParams(scale=[1.002, 0.998, 1.001], bias=[0.05, -0.03, 0.02])
    force = 9.80665 * np.vstack([np.eye(3), -np.eye(3)])
    raw = truth.forward(force + np.random.default_rng(0).normal(scale=0.002, size=force.shape))
    six = list(MODELS[6]["fix"])
    cal = bc.calibrate_accelerometer(raw, fix=six, seed=0)
    assert cal.success and np.isnan(cal.noise) and np.all(np.isnan(cal.std[:6]))
    assert "(no noise: give noise=)" in repr(cal)
    given = bc.calibrate_accelerometer(raw, fix=six, seed=0, noise=2e-4)
    assert given.noise == 2e-4 and np.all(np.isfinite(given.std[:6]) & (given.std[:6] > 0))
    back = bc.AccelCalibration.from_json(cal.to_json())  # NaN noise written as null, read back
    assert '"noise": null' in cal.to_json() and back == cal and np.isnan(back.noise)
