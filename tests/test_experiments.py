"""Tests of beetlecal.experiments (the paper's Sec. 4-5) and beetlecal.plot. Small runs only."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys

import numpy as np
import pytest

import beetlecal as bc
from beetlecal import experiments as ex
from beetlecal.paper.experiments import MICRO_G

from conftest import CHEAP, D24
from conftest import P as TRUTH

# ------------------------------------------------------------------------------ monte_carlo


def test_monte_carlo_refuses_bad_arguments_instead_of_recording_failures() -> None:
    """A bad keyword or worker count is the caller's error, not a failed run of each data set."""
    with pytest.raises(ValueError, match="^loss: got 'l3'"):
        ex.monte_carlo(2, methods={"b": {"loss": "l3"}}, progress=False)
    with pytest.raises(ValueError, match="^workers: got 0"):
        ex.monte_carlo(2, methods={"b": {}}, workers=0, progress=False)
    with pytest.raises(TypeError, match="^runs: got '3', expected an integer >= 1"):
        ex.monte_carlo("3", methods={"b": {}}, progress=False)
    with pytest.raises(TypeError, match="^seed: got 1.7"):
        ex.monte_carlo(2, methods={"b": {}}, seed=1.7, progress=False)
    with pytest.raises(ValueError, match=r"^directions: got an array of shape \(1, 2\)"):
        ex.monte_carlo(2, methods={"b": {}}, directions=[[1.0, 2.0]], progress=False)


def test_monte_carlo_shapes_and_table(small_mc: ex.MonteCarloResult) -> None:
    mc = small_mc
    assert mc.method_names == list(CHEAP)
    assert mc.data.shape == (6, 24, 3)
    for m in CHEAP:
        assert mc.estimates[m].shape == (6, 15)
        assert mc.invariants[m].shape == (6, 12)
        assert mc.symmetric[m].shape == (6, 3)
        assert mc.cost_l1[m].shape == (6,)
        assert mc.failures[m] == []
        assert np.all(np.isfinite(mc.estimates[m]))
        # invariants and sums are those of the estimates
        for i in range(6):
            p = bc.AccelParams.from_array(mc.estimates[m][i])
            np.testing.assert_allclose(mc.invariants[m][i], p.invariants(), rtol=1e-12)
            np.testing.assert_allclose(mc.symmetric[m][i], p.symmetric_misalignment, rtol=1e-12, atol=1e-18)
            assert mc.cost_l1[m][i] == pytest.approx(bc.cost(p, mc.data[i], loss="l1"), rel=1e-12)
    assert [r["name"] for r in mc.table["parameters"]] == list(bc.AccelParams.NAMES)
    assert [r["name"] for r in mc.table["invariants"]] == list(bc.INVARIANT_NAMES)
    assert [r["name"] for r in mc.table["symmetric"]] == list(ex.SYMMETRIC_NAMES)
    # The individual S terms are not observable: no Cramer-Rao bound for them.
    crlb = mc.crlb["parameters"]
    assert all(math.isnan(crlb[n]) for n in bc.AccelParams.NAMES[6:12])
    assert all(np.isfinite(crlb[n]) and crlb[n] > 0 for n in bc.AccelParams.NAMES[:6] + bc.AccelParams.NAMES[12:])
    ob = bc.observability(TRUTH, D24, noise=10e-6)
    assert crlb["K_ax"] == ob.crlb["K_ax"]
    assert mc.crlb["symmetric"]["S_axz+S_ayz"] == ob.crlb["S_axz+S_ayz"]


def test_fresh_and_fixed_designs() -> None:
    fresh = ex.monte_carlo(3, methods={"beetlecal": {}}, design="fresh", seed=5, progress=False)
    fixed = ex.monte_carlo(3, methods={"beetlecal": {}}, design="fixed", seed=5, progress=False)
    assert not np.array_equal(fresh.data[0], fresh.data[1])
    assert np.array_equal(fixed.data[0], fixed.data[1]) and np.array_equal(fixed.data[0], fixed.data[2])
    # The same seed gives the same first data set in both designs.
    assert np.array_equal(fresh.data[0], fixed.data[0])
    with pytest.raises(ValueError, match="design"):
        ex.monte_carlo(2, methods={"beetlecal": {}}, design="other", progress=False)
    with pytest.raises(ValueError, match="seed"):
        ex.monte_carlo(2, methods={"x": {"seed": 1}}, progress=False)


def test_statistics_rmse_bias_sd(small_mc: ex.MonteCarloResult) -> None:
    mc = small_mc
    for kind, source in (("parameters", mc.estimates), ("invariants", mc.invariants), ("symmetric", mc.symmetric)):
        truth = mc.truth_values[kind]
        for j, row in enumerate(mc.table[kind]):
            for m in CHEAP:
                v = source[m][:, j]
                # recomputed from the runs directly
                assert row["mean"][m] == pytest.approx(np.mean(v), rel=1e-12, abs=1e-300)
                assert row["rmse"][m] == pytest.approx(np.sqrt(np.mean((v - truth[j]) ** 2)), rel=1e-12, abs=1e-300)
                # ddof=0 throughout, so RMSE^2 = bias^2 + SD^2 exactly (up to rounding)
                lhs = row["rmse"][m] ** 2
                rhs = row["bias"][m] ** 2 + row["sd"][m] ** 2
                assert lhs == pytest.approx(rhs, rel=1e-8, abs=1e-12 * (truth[j] ** 2 + 1e-300))


def test_reproducible_whatever_workers() -> None:
    a = ex.monte_carlo(3, methods=CHEAP, seed=11, progress=False, workers=1)
    b = ex.monte_carlo(3, methods=CHEAP, seed=11, progress=False, workers=2)
    for m in CHEAP:
        np.testing.assert_array_equal(a.estimates[m], b.estimates[m])


def test_paper_methods_are_the_paper_protocol() -> None:
    methods = ex.paper_methods()
    assert list(methods) == list(ex.PAPER_METHOD_NAMES)
    for name, cls in (("paper BAS", bc.Bas), ("paper BSAS", bc.Bsas)):
        kw = methods[name]
        assert isinstance(kw["optimizer"], cls)
        got = (kw["procedure"], kw["loss"], kw["gauge"], kw["polish"], kw["rounds"])
        assert got == ("staged", "l1", "free", False, None)
    assert methods["beetlecal"] == {}
    # The preset is the truth drifted as documented, not the truth.
    preset = ex.aged_preset(TRUTH)
    ratio = preset.scale / TRUTH.scale - 1
    np.testing.assert_allclose(ratio, 1e-6 * np.array(ex.AGED_PRESET_DRIFT["scale_ppm"]), rtol=1e-6)
    np.testing.assert_allclose(preset.bias - TRUTH.bias, ex.AGED_PRESET_DRIFT["bias"], rtol=1e-9)


def test_to_dataframe(small_mc: ex.MonteCarloResult) -> None:
    df = small_mc.to_dataframe("invariants")
    assert list(df.index) == list(bc.INVARIANT_NAMES)
    assert ("beetlecal", "rmse") in df.columns and ("CRLB", "") in df.columns
    assert df.loc["Kb_x", ("beetlecal", "rmse")] == small_mc.table["invariants"][6]["rmse"]["beetlecal"]
    text = small_mc.format_table("symmetric")
    assert "S_axz+S_ayz" in text and "beetlecal rmse" in text


def test_progress_bar_only_when_asked(capsys: pytest.CaptureFixture[str]) -> None:
    ex.monte_carlo(2, methods={"beetlecal": {}}, progress=False)
    assert "monte_carlo" not in capsys.readouterr().err
    ex.monte_carlo(2, methods={"beetlecal": {}}, progress=True)
    assert "monte_carlo" in capsys.readouterr().err


def test_no_heavy_imports_at_import_time() -> None:
    code = (
        "import sys, beetlecal.experiments, beetlecal.plot; "
        "print(any(m in sys.modules for m in ('pandas', 'matplotlib', 'tqdm')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------------------ BAS against BSAS


def test_paper_bsas_ends_below_bas() -> None:
    """Sec. 4.2: the staged BSAS ends below the staged BAS (final L1 cost, Fig. 5-6), here on 20
    fresh data sets of the paper's sensor, free gauge as in the paper, no polish.

    Checked honestly: with ONE round (rounds=1) this does NOT hold at the 90 % level -- BSAS ends
    lower in 16 of these 20 seeds (80 %), because after one round both are limited by the staging
    (each class searched with the others still at the aged preset), BSAS ends the bias stage higher
    than BAS in most seeds, and its gain comes from the installation-angle stage alone (see the next
    test). From the second round on the gain accumulates: 20 of 20 with rounds=2 (and with the
    default rounds=None). rounds=2 is therefore the smallest setting at which the paper's claim is
    testable; it was not tuned further."""
    fc = ex.final_costs(20, design="fresh", rounds=2, seed=0, progress=False)
    wins = int(np.sum(fc["BSAS"] < fc["BAS"]))
    assert wins >= 18, f"BSAS below BAS in {wins} of 20 runs"


def test_bas_cannot_move_the_installation_angles() -> None:
    """Fig. 4d: "the basic BAS algorithm can hardly optimize" the installation angles, BSAS can.
    BAS's step starts at 0.98 in the S terms' own units (they are ~1e-4) and shrinks every
    iteration, so it leaves the basin before its step is small enough to matter and keeps its
    start as the best point; BSAS only moves to better points."""
    bas_gain, bsas_gain = [], []
    for s in range(20):
        h = ex.convergence(seed=s).histories
        bas_gain.append(h["BAS"]["misalignment/1"][0] - h["BAS"]["misalignment/1"][-1])
        bsas_gain.append(h["BSAS"]["misalignment/1"][0] - h["BSAS"]["misalignment/1"][-1])
    assert sum(g == 0.0 for g in bas_gain) >= 18
    assert sum(g > 0.0 for g in bsas_gain) >= 18


def test_convergence_structure() -> None:
    c = ex.convergence(seed=2, optimizers={"m=2": bc.Bsas(beetles=2), "m=10": bc.Bsas()})
    assert list(c.histories) == ["m=2", "m=10"]
    for label, stages in c.histories.items():
        assert list(stages) == ["scale/1", "bias/1", "misalignment/1", "nonlinear/1"]
        for h in stages.values():
            assert h.shape == (301,)
            assert np.all(np.diff(h) <= 0)
        assert c.final_cost[label] == pytest.approx(stages["nonlinear/1"][-1], rel=1e-12)
        # each stage starts where the previous one ended
        hs = list(stages.values())
        for a, b in itertools.pairwise(hs):
            assert b[0] == pytest.approx(a[-1], rel=1e-12)
    assert c.cost_at_truth == pytest.approx(bc.cost(TRUTH, c.raw, loss="l1"))


# ------------------------------------------------------------------------------ 36 positions


def test_position_error_is_zero_for_the_truth_on_noise_free_data() -> None:
    raw = TRUTH.forward(bc.STANDARD_GRAVITY * bc.positions(30.0))
    pe = ex.position_error(TRUTH, raw)
    assert pe.errors_ug.shape == (36,)
    assert pe.max_ug < 1e-6 and pe.mean_ug < 1e-6
    assert list(np.bincount(pe.groups)) == [12, 12, 12]


def test_position_error_of_a_bias_error() -> None:
    """A bias error db on x shows as |db| (in micro-g) where x points up or down, 0 where x is
    horizontal."""
    db = 1e-4  # m/s^2
    est = TRUTH.to_array()
    est[3] += db
    dirs = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    raw = TRUTH.forward(bc.STANDARD_GRAVITY * dirs)
    pe = ex.position_error(est, raw)
    expect = db / MICRO_G
    np.testing.assert_allclose(pe.errors_ug[:2], expect, rtol=2e-3)
    assert np.all(pe.errors_ug[2:] < 1e-3 * expect)
    assert pe.mean_ug == pytest.approx(np.mean(pe.errors_ug))
    assert pe.sd_ug == pytest.approx(np.std(pe.errors_ug, ddof=0))


def test_thirty_six_position_check() -> None:
    cal = bc.calibrate_accelerometer(bc.simulate_static(TRUTH, D24, seed=4), preset=ex.aged_preset(), seed=4)
    out = ex.thirty_six_position_check(TRUTH, {"truth": TRUTH, "aged": ex.aged_preset(), "fit": cal}, seed=9)
    assert set(out) == {"truth", "aged", "fit"}
    assert all(pe.errors_ug.shape == (36,) for pe in out.values())
    # the truth shows only the check data's own noise: mean |N(0, 10 ug)| = 8 ug (wide margin for 36 draws)
    assert 4.0 < out["truth"].mean_ug < 12.0
    # the aged table is off by ~40-80 ug (AGED_PRESET_DRIFT); a field calibration brings it back
    assert out["aged"].mean_ug > 3 * out["fit"].mean_ug
    single = ex.thirty_six_position_check(TRUTH, cal, seed=9)
    np.testing.assert_array_equal(single.errors_ug, out["fit"].errors_ug)
    noiseless = ex.thirty_six_position_check(TRUTH, TRUTH, noise=0.0)
    assert noiseless.max_ug < 1e-6


# ------------------------------------------------------------------------------ static navigation


def test_static_navigation_perfect_calibration_has_no_error() -> None:
    r = ex.static_navigation(TRUTH, TRUTH, hours=2.0, dt=10.0)
    assert r.max_error_nmi == 0.0
    cal = bc.calibrate_accelerometer(bc.simulate_static(TRUTH, D24, seed=1), preset=ex.aged_preset(), seed=1)
    a = ex.static_navigation(TRUTH, cal, hours=1.0, dt=10.0)
    b = ex.static_navigation(TRUTH, cal.params, hours=1.0, dt=10.0)
    np.testing.assert_array_equal(a.position_error_m, b.position_error_m)


def test_static_navigation_schuler_period_for_a_bias_error() -> None:
    """A north accelerometer bias error db drives the Schuler loop: the north velocity error
    oscillates as (db / w_s) sin(w_s t), crossing zero every half Schuler period, with
    2 pi sqrt(R/g) ~ 84.4 min (the Foucault/Earth-rate coupling shifts it by < 0.1 %)."""
    est = TRUTH.to_array()
    est[3] += 1e-4  # x (north with attitude 0) bias error, m/s^2
    r = ex.static_navigation(TRUTH, est, hours=5.0, dt=5.0, latitude=45.75)
    t = np.asarray(r.time_s) / 60.0
    v = np.asarray(r.velocity_error)[:, 0]
    i = np.flatnonzero(np.sign(v[1:-1]) * np.sign(v[2:]) < 0) + 1
    crossings = t[i] - v[i] * (t[i + 1] - t[i]) / (v[i + 1] - v[i])
    assert len(crossings) >= 6
    period = 2.0 * np.diff(crossings)
    schuler = 2 * math.pi * math.sqrt(6_371_000.0 / r.gravity) / 60.0
    assert schuler == pytest.approx(84.4, abs=0.1)
    np.testing.assert_allclose(period, schuler, rtol=0.01)
    # the peak velocity error is db / w_s (the Schuler amplitude), to within the coupling
    assert np.max(np.abs(v)) == pytest.approx(1e-4 / math.sqrt(r.gravity / 6_371_000.0), rel=0.05)
