"""The pure-Python library's defects of issues 13 and 19: plots of a calibration, calibrate_from_log's
arguments and noise, notebooks that compute their claims, immutable results, diagnoses that name
the real cause, and the printed calibration."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest

import beetlecal as bc
from beetlecal import plot

G = bc.STANDARD_GRAVITY
NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def make_log(
    seed: int = 0, k: int = 30, rate: float = 100.0, noise: float = 0.003, scale: float = 100.0, counts: bool = False
) -> np.ndarray:
    """A hand-turned session: k random orientations held 2 s each (specific-force noise ``noise``
    m/s^2), joined by 1 s turns with 3 m/s^2 of shake, through a sensor of ``scale``
    outputs per m/s^2; rounded to integer counts with ``counts``."""
    rng = np.random.default_rng(seed)
    ups = rng.normal(size=(k, 3))
    ups /= np.linalg.norm(ups, axis=1, keepdims=True)
    hold, turn = int(2 * rate), int(rate)
    parts = []
    for i, u in enumerate(ups):
        if i:
            s = np.linspace(0, 1, turn)[:, None]
            path = (1 - s) * ups[i - 1] + s * u
            path /= np.linalg.norm(path, axis=1, keepdims=True)
            parts.append(G * path + rng.normal(scale=3.0, size=path.shape))
        parts.append(G * np.repeat(u[None], hold, axis=0) + rng.normal(scale=noise, size=(hold, 3)))
    truth = bc.AccelParams(
        scale=[scale, scale * 1.01, scale * 0.99], bias=[0.05, -0.03, 0.02], misalignment=[1e-3, 0, -1e-3, 0, 5e-4, 0]
    )
    raw = truth.forward(np.concatenate(parts))
    return np.round(raw) if counts else raw


@pytest.fixture(scope="module")
def log() -> np.ndarray:
    return make_log()


@pytest.fixture(scope="module")
def cal24() -> bc.AccelCalibration:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=3)
    return bc.calibrate_accelerometer(raw, seed=1)


# --- plots ------------------------------------------------------------------------------------


@pytest.mark.parametrize("procedure", ["joint", "staged"])
def test_convergence_draws_the_history_of_a_calibration(procedure: str) -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=3)
    opt = bc.Bsas(max_iter=20)
    cal = bc.calibrate_accelerometer(raw, procedure=procedure, optimizer=opt, rounds=1, seed=1)
    fig = plot.convergence(cal)
    drawn = [line for ax in fig.axes for line in ax.get_lines() if line.get_label() == "calibration"]
    histories = [np.asarray(h) for _, h in cal.history]
    assert len(drawn) == len(histories) == (1 if procedure == "joint" else 4)
    for line, h in zip(drawn, histories, strict=False):
        np.testing.assert_array_equal(line.get_ydata(), h)
    assert all("L2" in ax.get_ylabel() for ax in fig.axes)


def test_convergence_refuses_what_has_no_history() -> None:
    with pytest.raises(TypeError, match="^result: got int, expected a convergence result or an AccelCalibration"):
        plot.convergence(3)


def _band_label(fig) -> str:
    return next(p.get_label() for p in fig.axes[0].patches if p.get_label().startswith("+- noise"))


def test_residual_band_says_given_only_when_noise_was_given(log: np.ndarray) -> None:
    from_log = bc.calibrate_from_log(log, 100.0, model=9, seed=0)
    assert from_log.noise_estimated
    assert _band_label(plot.residuals(from_log)) == "+- noise (estimated)"
    given = bc.calibrate_from_log(log, 100.0, model=9, seed=0, noise=from_log.noise)
    assert not given.noise_estimated
    assert _band_label(plot.residuals(given)) == "+- noise (given)"


# --- calibrate_from_log's arguments -------------------------------------------------------------


def test_an_unknown_keyword_is_calibrate_from_logs_own(log: np.ndarray) -> None:
    with pytest.raises(TypeError, match=r"^calibrate_from_log\(\) got an unexpected keyword argument 'modle'"):
        bc.calibrate_from_log(log, 100.0, modle=9)


@pytest.mark.parametrize(
    "g, exc", [(0, ValueError), (-9.8, ValueError), (float("nan"), ValueError), ("9.8", TypeError)]
)
def test_from_log_refuses_a_bad_g_by_name(log: np.ndarray, g: object, exc: type) -> None:
    with pytest.raises(exc, match="^g: got "):
        bc.calibrate_from_log(log, 100.0, g=g)


@pytest.mark.parametrize("model", [9.0, True, "9", 7])
def test_from_log_model_is_one_of_the_three_integers(log: np.ndarray, model: object) -> None:
    with pytest.raises(ValueError, match="^model: got .*, expected one of 6, 9, 15"):
        bc.calibrate_from_log(log, 100.0, model=model)


def test_from_log_stores_the_model_as_an_int(log: np.ndarray) -> None:
    cal = bc.calibrate_from_log(log, 100.0, model=np.int64(9), seed=0)
    assert type(cal.model) is int and cal.model == 9


def test_from_log_takes_one_name_in_fix_as_a_name(log: np.ndarray) -> None:
    cal = bc.calibrate_from_log(log, 100.0, model=6, fix="b_x0", seed=0)
    assert not cal.free[3] and cal.free[4] and cal.free.sum() == 5
    with pytest.raises(ValueError, match="^fix: got unknown name 'K'"):
        bc.calibrate_from_log(log, 100.0, fix=["K"])


# --- quantised data ---------------------------------------------------------------------------


def test_noise_below_one_count_is_not_zero() -> None:
    """Integer counts whose intervals barely flicker: each sample's spread is at least one count
    / sqrt(12), so the noise of a mean is at least that over sqrt(samples) (in units of g)."""
    counts = make_log(noise=1e-4, counts=True)
    cal = bc.calibrate_from_log(counts, 100.0, model=9, seed=0)
    iv = cal.intervals
    output_per_g = np.mean(np.linalg.norm(iv.means, axis=1))
    floor = (1 / np.sqrt(12)) / np.sqrt(np.median(iv.counts)) / output_per_g
    assert cal.noise >= 0.99 * floor
    assert np.all(np.isfinite(cal.std[:6])) and np.all(cal.std[:6] > 0)


def test_the_floor_applies_only_to_integer_samples() -> None:
    """The same session, not rounded: its tiny spread is real, and taken as it is."""
    smooth = make_log(noise=1e-4)
    cal = bc.calibrate_from_log(smooth, 100.0, model=9, seed=0)
    output_per_g = np.mean(np.linalg.norm(cal.intervals.means, axis=1))
    floor = (1 / np.sqrt(12)) / np.sqrt(np.median(cal.intervals.counts)) / output_per_g
    assert cal.noise < 0.2 * floor


# --- diagnoses --------------------------------------------------------------------------------


def test_noisy_data_is_told_it_is_noisy_not_badly_placed() -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), noise=0.05, seed=1)
    with pytest.raises(ValueError, match=r"^raw: got static means whose \|A\| scatters by .* g RMS") as info:
        bc.calibrate_accelerometer(raw, seed=0)
    assert "sphere" not in str(info.value)


@pytest.mark.parametrize("side", ["max", "min"])
def test_a_saturated_axis_is_told_it_is_saturated(side: str) -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), noise=1e-5, seed=1)
    ordered = np.sort(raw[:, 0])
    raw[:, 0] = np.minimum(raw[:, 0], ordered[-4]) if side == "max" else np.maximum(raw[:, 0], ordered[3])
    with pytest.raises(ValueError, match=r"^raw: got axis x at the same extreme value .* in 4 positions \(saturated\)"):
        bc.calibrate_accelerometer(raw, seed=0)


# --- immutable results ------------------------------------------------------------------------


def test_a_calibration_cannot_be_changed(cal24: bc.AccelCalibration) -> None:
    for name in ("x", "std", "covariance", "residuals", "free", "invariants", "std_symmetric"):
        array = getattr(cal24, name)
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    with pytest.raises(ValueError, match="read-only"):
        cal24.history[0][1][0] = 0
    with pytest.raises(AttributeError, match="immutable"):
        cal24.x = np.zeros(15)
    with pytest.raises(AttributeError, match="immutable"):
        del cal24.params
    np.testing.assert_array_equal(cal24.x, cal24.params.to_array())


def test_results_of_one_batch_share_no_array() -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=3)
    a, b = bc.calibrate_many(np.stack([raw, raw]), seed=1)
    for name in ("free", "x", "std", "covariance"):
        assert not np.shares_memory(getattr(a, name), getattr(b, name))


def test_a_calibration_read_back_is_immutable_too(cal24: bc.AccelCalibration) -> None:
    back = bc.AccelCalibration.from_json(cal24.to_json())
    assert back == cal24
    with pytest.raises(ValueError, match="read-only"):
        back.x[0] = 0


# --- notebooks --------------------------------------------------------------------------------


def _cells(name: str) -> list[dict]:
    return json.loads((NOTEBOOKS / name).read_text())["cells"]


@pytest.mark.parametrize("name", sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")))
def test_notebooks_import_only_public_modules(name: str) -> None:
    for cell in _cells(name):
        if cell["cell_type"] != "code":
            continue
        code = "".join(cell["source"])
        code = "\n".join(line for line in code.splitlines() if not line.lstrip().startswith(("%", "!")))
        for node in ast.walk(ast.parse(code)):
            modules = []
            if isinstance(node, ast.ImportFrom) and node.module:
                modules = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            for module in modules:
                if module.split(".")[0] == "beetlecal":
                    private = [part for part in module.split(".") if part.startswith("_")]
                    assert not private, f"{name} imports the private {module}"


def test_notebook_03_states_no_k2_verdict_in_its_prose() -> None:
    """Whether K2 is resolved is read off the fit: the prose may not say it, the code prints it."""
    cells = _cells("03_calibrate_your_sensor.ipynb")
    prose = " ".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    assert not re.search(r"none is beyond|beyond about 2|do not resolve K2", prose)
    code = [("".join(c["source"])) for c in cells if c["cell_type"] == "code"]
    k2_cell = next(c for c in code if "standard errors from 0" in c)
    assert "beyond" in k2_cell and "print(" in k2_cell


# --- monte_carlo's memory ---------------------------------------------------------------------


def test_monte_carlo_keeps_summaries_unless_asked_for_results() -> None:
    from beetlecal import experiments as ex

    cheap = {"quick": {"optimizer": bc.Bsas(max_iter=10)}}
    lean = ex.monte_carlo(3, methods=cheap, seed=2, progress=False)
    assert "calibrations" not in lean and lean.estimates["quick"].shape == (3, 15)
    full = ex.monte_carlo(3, methods=cheap, seed=2, progress=False, keep_results=True)
    cals = full.calibrations["quick"]
    assert [type(c) for c in cals] == [bc.AccelCalibration] * 3
    np.testing.assert_array_equal(np.stack([c.x for c in cals]), lean.estimates["quick"])
    with pytest.raises(TypeError, match="^keep_results: got 'yes', expected True or False"):
        ex.monte_carlo(3, methods=cheap, progress=False, keep_results="yes")


def test_batch_seeds_are_checked_by_name() -> None:
    raw = np.stack([bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=3)] * 2)
    with pytest.raises(TypeError, match="^seeds: got 5, expected None or a sequence of 2 seeds"):
        bc.calibrate_many(raw, seeds=5)
    with pytest.raises(ValueError, match=r"^seeds: got 3 seeds, expected one per data set \(2\)"):
        bc.calibrate_many(raw, seeds=[1, 2, 3])


# --- the printed calibration ------------------------------------------------------------------


def _line(text: str, name: str) -> str:
    return next(line for line in text.splitlines() if line.strip().startswith(name + " "))


@pytest.mark.parametrize("gauge", ["preset", "triangular", "free"])
def test_a_misalignment_term_alone_prints_the_gauge_not_an_error_bar(gauge: str) -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=3)
    with pytest.warns(UserWarning) if gauge == "free" else _nothing():
        text = str(bc.calibrate_accelerometer(raw, gauge=gauge, seed=1))
    for name in bc.AccelParams.NAMES[6:12]:
        assert "+-" not in _line(text, name), _line(text, name)
    for name in ("S_axz+S_ayz", "S_axy+S_azy", "S_ayx+S_azx"):
        assert "+-" in _line(text, name) and "observable)" not in _line(text, name)
    assert f"gauge '{gauge}':" in text.splitlines()[-1]
    for name in ("K_ax", "b_z0", "K2_az"):
        assert "+-" in _line(text, name)


def _nothing():
    import contextlib

    return contextlib.nullcontext()


def test_a_held_sum_is_printed_as_held() -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45.0), seed=3)
    text = repr(bc.calibrate_accelerometer(raw, fix=["S_axy", "S_azy"], seed=1))
    assert _line(text, "S_axy+S_azy").endswith("(held)")
    assert "+-" in _line(text, "S_axz+S_ayz")
    assert "0 +- 0" not in text and "(observable)" not in text
