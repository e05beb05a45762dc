"""beetlecal.plot: each figure of the paper draws the data it is given (lines, bars, labels, titles),
checked on the matplotlib artists, not only that a figure exists."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import matplotlib as mpl
import numpy as np
import pytest

mpl.use("Agg", force=True)
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the non-interactive backend)

from beetlecal import experiments as ex  # noqa: E402
from beetlecal import plot  # noqa: E402
from beetlecal.paper.experiments import MICRO_G  # noqa: E402

from conftest import P  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    yield
    plt.close("all")


def lines_by_label(ax: Any) -> dict[str, Any]:
    return {line.get_label(): line for line in ax.get_lines()}


def legend_texts(ax: Any) -> list[str]:
    legend = ax.get_legend()
    assert legend is not None, f"no legend on the axes {ax.get_title()!r}"
    return [t.get_text() for t in legend.get_texts()]


def test_convergence_draws_each_optimizer_stage_by_stage() -> None:
    conv = ex.convergence(seed=1)
    assert "BSAS" in conv.histories
    paper = {"BSAS": [8.365e-7, 7.564e-7, 8.112e-7, 7.344e-7]}  # Fig. 3's final costs, m = 10
    fig = plot.convergence(conv, paper=paper)
    assert [a.get_title() for a in fig.axes] == [plot._GROUP_TITLES[g] for g in plot._STAGE_ORDER]
    for k, (a, group) in enumerate(zip(fig.axes, plot._STAGE_ORDER, strict=True)):
        drawn = lines_by_label(a)
        for label, stages in conv.histories.items():
            want = np.concatenate([h for name, h in stages.items() if name.split("/")[0] == group])
            np.testing.assert_array_equal(drawn[label].get_ydata(), want)
        assert np.all(np.asarray(drawn["L1 cost of the truth"].get_ydata()) == conv.cost_at_truth)
        dotted = [line for line in a.get_lines() if line.get_linestyle() == ":"]
        assert [np.asarray(line.get_ydata())[0] for line in dotted] == [paper["BSAS"][k]]
        assert a.get_yscale() == "log" and a.get_xlabel() == "iteration"


def test_final_costs_draws_every_run_the_band_and_the_floor(small_mc: Any) -> None:
    fig = plot.final_costs(small_mc.cost_l1, paper={"beetlecal": (1e-3, 2e-3)}, floor=1e-3)
    (a,) = fig.axes
    texts = legend_texts(a)
    for label, costs in small_mc.cost_l1.items():
        (line,) = [ln for ln in a.get_lines() if ln.get_label().startswith(f"{label} (median")]
        np.testing.assert_array_equal(line.get_ydata(), costs)
        assert f"median {np.nanmedian(costs):.3g}" in line.get_label()
    assert "beetlecal, paper: 0.001-0.002" in texts and "L1 cost of the truth" in texts
    assert np.all(np.asarray(lines_by_label(a)["L1 cost of the truth"].get_ydata()) == 1e-3)


def test_run_errors_draws_estimate_minus_truth(small_mc: Any) -> None:
    fig = plot.run_errors(small_mc)
    names = ("K_ax", "K_ay", "K_az")
    assert [a.get_title() for a in fig.axes] == [f"{n} error" for n in names]
    truth = P.to_array()
    for j, a in enumerate(fig.axes):
        drawn = lines_by_label(a)
        for method, estimates in small_mc.estimates.items():
            np.testing.assert_allclose(drawn[method].get_ydata(), estimates[:, j] - truth[j], rtol=0, atol=0)


def test_table3_draws_rmse_over_the_bound_per_quantity(small_mc: Any) -> None:
    fig = plot.table3(small_mc, "invariants")
    (a,) = fig.axes
    rows = [r for r in small_mc.table["invariants"] if np.isfinite(r["crlb"]) and r["crlb"] > 0]
    assert [t.get_text() for t in a.get_xticklabels()] == [r["name"] for r in rows]
    drawn = lines_by_label(a)
    for method in small_mc.estimates:
        np.testing.assert_allclose(drawn[method].get_ydata(), [r["rmse"][method] / r["crlb"] for r in rows])
    assert np.all(np.asarray(drawn["Cramer-Rao bound"].get_ydata()) == 1.0) and a.get_yscale() == "log"
    assert a.get_title().startswith(f"invariants: {small_mc.runs} runs")


def test_table3_errorbar_style_and_a_paper_overlay(small_mc: Any) -> None:
    fig = plot.table3(small_mc, "parameters", style="errorbar", paper={"paper": {"K_ax": 3.5e-5}})
    (a,) = fig.axes
    crlb = small_mc.crlb["parameters"]["K_ax"]
    (overlay,) = [ln for ln in a.get_lines() if ln.get_label() == "paper"]
    np.testing.assert_allclose(overlay.get_ydata(), [3.5e-5 / crlb])
    assert "S_axz" not in [t.get_text() for t in a.get_xticklabels()]  # no finite bound: left out
    assert a.get_ylabel().startswith("bias / CRLB")
    with pytest.raises(ValueError, match="style"):
        plot.table3(small_mc, style="bars")


def test_position_errors_draws_one_bar_per_position() -> None:
    pe = ex.thirty_six_position_check(P, {"truth": P, "aged": ex.aged_preset()})
    fig = plot.position_errors(pe, paper={"truth": (7.253, 4.786)})
    (a,) = fig.axes
    for label, result in pe.items():
        (bars,) = [c for c in a.containers if c.get_label().startswith(f"{label}: mean")]
        np.testing.assert_allclose([b.get_height() for b in bars], result.errors_ug)
    assert any(t.endswith("(paper 7.253, 4.786)") for t in legend_texts(a))


def test_navigation_draws_latitude_longitude_and_position_error() -> None:
    results = {"aged": ex.static_navigation(P, ex.aged_preset(), hours=1.0, dt=30.0)}
    fig = plot.navigation(results)
    latlon, position = fig.axes
    r = results["aged"]
    hours = np.asarray(r.time_s) / 3600.0
    lat = lines_by_label(latlon)["aged: latitude"]
    np.testing.assert_allclose(lat.get_xdata(), hours)
    np.testing.assert_allclose(lat.get_ydata(), np.degrees(r.lat_error_rad))
    np.testing.assert_allclose(lines_by_label(latlon)["aged: longitude"].get_ydata(), np.degrees(r.lon_error_rad))
    (pos,) = position.get_lines()
    np.testing.assert_allclose(pos.get_ydata(), r.position_error_nmi)
    assert pos.get_label() == f"aged: max {r.max_error_nmi:.3f}, mean {r.mean_error_nmi:.3f} nmi"


def test_residuals_draws_each_position_in_micro_g(small_mc: Any) -> None:
    cal = small_mc.calibrations["beetlecal"][0]
    fig = plot.residuals(cal)
    a, hist = fig.axes
    np.testing.assert_allclose(lines_by_label(a)["residual"].get_ydata(), np.asarray(cal.residuals) / MICRO_G)
    assert a.get_ylabel() == "|A| - g (micro-g)"
    assert sum(p.get_height() for p in hist.patches) == len(cal.residuals)


def test_a_given_axes_is_drawn_on_without_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig, ax = plt.subplots()
        assert plot.final_costs({"a": [1.0, 2.0]}, ax=ax) is fig
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), [1.0, 2.0])
