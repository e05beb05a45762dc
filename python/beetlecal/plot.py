"""Figures of the paper's Sec. 4-5 and of a calibration (matplotlib, imported only when a function
is called: ``pip install beetlecal[plot]``).

Every function draws into the given ``ax``/``axes`` (or a new figure) and returns the Figure.

* :func:`convergence` -- Fig. 3-4: best L1 cost per iteration of each stage (or the history of one
  calibration, under its own loss).
* :func:`final_costs` -- Fig. 5-6: the final L1 cost of each run.
* :func:`run_errors` -- Fig. 7: estimate minus truth of chosen parameters, run by run.
* :func:`table3` -- Table 3 as a figure: RMSE (or bias +- SD) of each quantity in units of its
  Cramer-Rao bound, the paper's published RMSE beside it.
* :func:`position_errors` -- Fig. 9 / Table 5: | |A_i| - g | per position.
* :func:`navigation` -- Fig. 10-11: latitude/longitude error and position error of static navigation.
* :func:`residuals` -- the residuals |A_i| - g of one calibration against its noise band.
* :func:`magnetometer` -- a magnetometer calibration: the raw ellipsoid, the calibrated sphere, the coverage.
* :func:`allan` -- Allan deviations with confidence bands and the fitted IEEE 952 terms, one panel per sensor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import _core
from ._checks import _check_choice
from ._imports import held_import
from .paper.experiments import MICRO_G

__all__ = [
    "convergence",
    "final_costs",
    "run_errors",
    "table3",
    "position_errors",
    "navigation",
    "residuals",
    "magnetometer",
    "allan",
]

_GROUP_TITLES = {
    "scale": "(a) scale factors K",
    "bias": "(b) biases b0",
    "misalignment": "(c) installation angles S",
    "nonlinear": "(d) second-order K2",
}
#: Sec. 3.4's order of the stages (the core's ``_core.STAGES``).
_STAGE_ORDER: tuple[str, ...] = _core.STAGES


def _plt() -> Any:
    return held_import("matplotlib.pyplot", "beetlecal.plot needs matplotlib (pip install beetlecal[plot])")


def _axes(ax: Any, n: int = 1, ncols: int | None = None, size: tuple[float, float] = (5.0, 3.6)) -> tuple[Any, list]:
    plt = _plt()
    if ax is None:
        ncols = ncols or n
        nrows = int(np.ceil(n / ncols))
        fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False)
        return fig, list(axes.ravel()[:n])
    axes = list(np.atleast_1d(ax).ravel())
    if len(axes) < n:
        raise ValueError(f"ax: got {len(axes)} axes, expected {n}")
    return axes[0].figure, axes[:n]


def _histories(result: Any) -> tuple[dict[str, dict[str, Any]], str, float | None]:
    """{label: {stage name: best cost per iteration}}, the cost's name and the noise floor, from a
    :func:`beetlecal.experiments.convergence` result or from one AccelCalibration (its ``history``)."""
    if isinstance(result, Mapping):
        return dict(result["histories"]), "L1", result.get("cost_at_truth")
    if hasattr(result, "history") and hasattr(result, "loss"):
        return {"calibration": {name: h for name, h in result.history}}, str(result.loss).upper(), None
    raise TypeError(f"result: got {type(result).__name__}, expected a convergence result or an AccelCalibration")


def _panels(histories: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The stage groups to draw: the staged procedure's four when they occur, else each stage
    name in the order met ("joint")."""
    names = [name.split("/")[0] for stages in histories.values() for name in stages]
    if any(name in _STAGE_ORDER for name in names):
        return list(_STAGE_ORDER)
    return list(dict.fromkeys(names)) or ["joint"]


def convergence(
    result: Any, *, ax: Any = None, logy: bool = True, paper: Mapping[str, Sequence[float]] | None = None
) -> Any:
    """Fig. 3-4: one panel per parameter class, the best cost after each iteration for every
    optimizer of a :func:`beetlecal.experiments.convergence` result (the L1 cost of Eq. 13, m/s^2;
    rounds of the same class are drawn one after the other), or of one AccelCalibration (its
    ``history`` under its own loss: one panel for the joint procedure, four for the staged one).
    ``paper``: {label: four final costs} drawn as dotted horizontal lines (e.g. Fig. 3's 8.365e-7,
    ... for m = 10). The dashed grey line is the L1 cost of the true parameters on the same data
    (the noise floor), when the result knows it.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex, plot as bplot
    >>> fig = bplot.convergence(ex.convergence(optimizers={"BSAS": bc.Bsas(max_iter=20)}, seed=0))
    >>> len(fig.axes)                             # one panel per parameter class
    4
    """
    histories, cost_name, floor = _histories(result)
    groups = _panels(histories)
    fig, axes = _axes(ax, len(groups), ncols=min(2, len(groups)))
    colors = _colors(len(histories))
    for (label, stages), color in zip(histories.items(), colors, strict=False):
        for k, group in enumerate(groups):
            parts = [np.asarray(h) for name, h in stages.items() if name.split("/")[0] == group]
            if not parts:
                continue
            y = np.concatenate(parts)
            axes[k].plot(np.arange(y.size), y, color=color, label=label, lw=1.4)
        if paper and label in paper:
            for k, v in enumerate(paper[label]):
                axes[k].axhline(v, color=color, ls=":", lw=1.0)
    for k, group in enumerate(groups):
        a = axes[k]
        if floor is not None:
            a.axhline(floor, color="0.5", ls="--", lw=0.8, label="L1 cost of the truth")
        a.set_title(_GROUP_TITLES.get(group, group))
        a.set_xlabel("iteration")
        a.set_ylabel(f"best {cost_name} cost ({'m/s$^2$' if cost_name == 'L1' else '(m/s$^2$)$^2$'})")
        if logy:
            a.set_yscale("log")
        a.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def final_costs(
    costs: Mapping[str, Any],
    *,
    ax: Any = None,
    logy: bool = True,
    paper: Mapping[str, tuple[float, float]] | None = None,
    floor: float | None = None,
) -> Any:
    """Fig. 5-6: the final L1 cost of each run, one series per label ({label: (runs,) array}).
    ``paper``: {label: (low, high)} the range the paper reports, drawn as a band; ``floor``: the
    L1 cost of the truth (a horizontal line).

    Examples
    --------
    >>> import numpy as np
    >>> from beetlecal import plot as bplot
    >>> fig = bplot.final_costs({"BSAS": np.array([2.1e-3, 2.0e-3]), "BAS": np.array([4e-3, 5e-3])})
    >>> type(fig).__name__
    'Figure'
    """
    fig, (a,) = _axes(ax, 1, size=(6.5, 3.8))
    colors = _colors(len(costs))
    for (label, c), color in zip(costs.items(), colors, strict=False):
        c = np.asarray(c, dtype=float)
        a.plot(np.arange(1, c.size + 1), c, "o", ms=4, color=color, label=f"{label} (median {np.nanmedian(c):.3g})")
        if paper and label in paper:
            lo, hi = paper[label]
            a.axhspan(lo, hi, color=color, alpha=0.15, label=f"{label}, paper: {lo:.2g}-{hi:.2g}")
    if floor is not None:
        a.axhline(floor, color="0.4", ls="--", lw=0.8, label="L1 cost of the truth")
    a.set_xlabel("run")
    a.set_ylabel("final L1 cost (m/s$^2$)")
    if logy:
        a.set_yscale("log")
    a.grid(True, alpha=0.3)
    a.legend(fontsize=8)
    fig.tight_layout()
    return fig


def run_errors(
    result: Mapping[str, Any],
    names: Sequence[str] = ("K_ax", "K_ay", "K_az"),
    *,
    methods: Sequence[str] | None = None,
    ax: Any = None,
) -> Any:
    """Fig. 7: estimate minus truth of ``names`` for each run of a Monte Carlo result, one panel
    per name, one series per method; the shaded band is +- the Cramer-Rao bound.

    Examples
    --------
    >>> from beetlecal import experiments as ex, plot as bplot
    >>> fig = bplot.run_errors(ex.monte_carlo(3, methods={"beetlecal": {}}, seed=0), ("K_ax", "b_x0"))
    >>> type(fig).__name__
    'Figure'
    """
    from .params import AccelParams

    methods = list(methods) if methods is not None else list(result["estimates"])
    fig, axes = _axes(ax, len(names), ncols=len(names), size=(4.2, 3.4))
    colors = _colors(len(methods))
    truth = result["truth"].to_array()
    for a, name in zip(axes, names, strict=False):
        j = AccelParams.NAMES.index(name)
        crlb = result["crlb"]["parameters"][name]
        if np.isfinite(crlb):
            a.axhspan(-crlb, crlb, color="0.85", label="+- CRLB")
        for m, color in zip(methods, colors, strict=False):
            e = result["estimates"][m][:, j] - truth[j]
            a.plot(np.arange(1, e.size + 1), e, ".-", color=color, lw=0.7, ms=4, label=m)
        a.set_title(f"{name} error")
        a.set_xlabel("run")
        a.grid(True, alpha=0.3)
    axes[0].set_ylabel("estimate - truth")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def table3(
    result: Mapping[str, Any],
    kind: str = "invariants",
    *,
    style: str = "rmse",
    methods: Sequence[str] | None = None,
    paper: Mapping[str, Mapping[str, float]] | None = None,
    ax: Any = None,
) -> Any:
    """Table 3 as a figure, every quantity in units of its Cramer-Rao bound (1 = the best any
    unbiased estimator can do with these positions and this noise).

    style="rmse": RMSE / CRLB on a log axis, one marker per method; ``paper`` = {label: {name:
    published RMSE}} adds hollow markers (e.g. Table 3's BSAS RMSE). style="errorbar": bias / CRLB
    with +- SD / CRLB bars, linear axis. Quantities whose CRLB is not finite (the individual S
    terms) are left out.

    Examples
    --------
    >>> from beetlecal import experiments as ex, plot as bplot
    >>> fig = bplot.table3(ex.monte_carlo(3, methods={"beetlecal": {}}, seed=0), "invariants")
    >>> type(fig).__name__
    'Figure'
    """
    _check_choice("style", style, ("rmse", "errorbar"))
    rows = [r for r in result["table"][kind] if np.isfinite(r["crlb"]) and r["crlb"] > 0]
    methods = list(methods) if methods is not None else list(result["estimates"])
    fig, (a,) = _axes(ax, 1, size=(max(6.0, 0.55 * len(rows) + 2), 4.0))
    x = np.arange(len(rows))
    series = len(methods) + (len(paper) if paper else 0)
    width = 0.8 / max(series, 1)
    colors = _colors(series)
    for k, (m, color) in enumerate(zip(methods, colors, strict=False)):
        off = (k - (series - 1) / 2) * width
        if style == "rmse":
            y = [r["rmse"][m] / r["crlb"] for r in rows]
            a.plot(x + off, y, "o", color=color, label=m)
        else:
            y = [r["bias"][m] / r["crlb"] for r in rows]
            s = [r["sd"][m] / r["crlb"] for r in rows]
            a.errorbar(x + off, y, yerr=s, fmt="o", color=color, capsize=2, label=f"{m}: bias +- SD")
    if paper:
        for k, (label, values) in enumerate(paper.items(), start=len(methods)):
            off = (k - (series - 1) / 2) * width
            xs = [xi + off for xi, r in zip(x, rows, strict=False) if r["name"] in values]
            ys = [values[r["name"]] / r["crlb"] for r in rows if r["name"] in values]
            if style == "rmse":
                a.plot(xs, ys, "o", mfc="none", color=colors[k], label=label)
            else:
                a.plot(xs, ys, "s", mfc="none", color=colors[k], label=label)
    if style == "rmse":
        a.axhline(1.0, color="k", lw=0.8, ls="--", label="Cramer-Rao bound")
        a.set_yscale("log")
        a.set_ylabel("RMSE / CRLB")
    else:
        a.axhspan(-1, 1, color="0.9", label="+- CRLB")
        a.axhline(0.0, color="k", lw=0.6)
        a.set_ylabel("bias / CRLB (bars: SD / CRLB)")
    a.set_xticks(x)
    a.set_xticklabels([r["name"] for r in rows], rotation=45, ha="right")
    a.set_title(f"{kind}: {result['runs']} runs, design {result['design']!r}, noise {result['noise'] * 1e6:g} micro-g")
    a.grid(True, axis="y", alpha=0.3)
    a.legend(fontsize=8)
    fig.tight_layout()
    return fig


def position_errors(results: Any, *, ax: Any = None, paper: Mapping[str, tuple[float, float]] | None = None) -> Any:
    """Fig. 9: | |A_i| - g | (micro-g) at each position, bars grouped by rotation axis, one series
    per label ({label: PositionError} or one PositionError); the legend gives mean and SD
    (Table 5). ``paper``: {label: (mean, SD)} from Table 5, shown in the legend too.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex, plot as bplot
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> fig = bplot.position_errors(ex.thirty_six_position_check(truth, {"truth": truth}))
    >>> type(fig).__name__
    'Figure'
    """
    if not isinstance(results, Mapping):
        results = {"calibration": results}
    fig, (a,) = _axes(ax, 1, size=(9.0, 3.8))
    colors = _colors(len(results))
    width = 0.8 / max(len(results), 1)
    n = None
    for k, ((label, pe), color) in enumerate(zip(results.items(), colors, strict=False)):
        e = np.asarray(pe.errors_ug)
        n = e.size
        off = (k - (len(results) - 1) / 2) * width
        text = f"{label}: mean {pe.mean_ug:.2f}, SD {pe.sd_ug:.2f} micro-g"
        if paper and label in paper:
            text += f" (paper {paper[label][0]:g}, {paper[label][1]:g})"
        a.bar(np.arange(1, n + 1) + off, e, width=width, color=color, label=text)
    if n is not None and n % 3 == 0:
        for b in (n // 3, 2 * n // 3):
            a.axvline(b + 0.5, color="0.5", lw=0.8)
        for g, axis in enumerate("xyz"):
            a.text((g + 0.5) * n / 3 + 0.5, a.get_ylim()[1] * 0.95, f"about {axis}", ha="center", va="top", fontsize=8)
    a.set_xlabel("position")
    a.set_ylabel("| |A| - g | (micro-g)")
    a.grid(True, axis="y", alpha=0.3)
    a.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0, -0.18))
    fig.tight_layout()
    return fig


def navigation(
    results: Any,
    *,
    ax: Any = None,
    panels: Sequence[str] = ("latlon", "position"),
    paper: Mapping[str, tuple[float, float]] | None = None,
) -> Any:
    """Fig. 10-11 of static navigation ({label: NavigationResult} or one result):
    "latlon" -- latitude and longitude error (degrees) against time; "position" -- position error
    of Eq. 23 (nautical miles). ``paper``: {label: (max, mean)} from Table 6, shown in the legend.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import plot as bplot
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> nav = bc.static_navigation(truth, truth, hours=1, gyro_bias=[1e-8, 1e-8, 1e-8], dt=10.0)
    >>> len(bplot.navigation(nav).axes)           # latitude/longitude, and position error
    2
    """
    if not isinstance(results, Mapping):
        results = {"estimate": results}
    for p in panels:
        _check_choice("panels", p, ("latlon", "position"))
    fig, axes = _axes(ax, len(panels), ncols=len(panels), size=(5.5, 3.8))
    colors = _colors(len(results))
    for a, p in zip(axes, panels, strict=False):
        for (label, r), color in zip(results.items(), colors, strict=False):
            h = np.asarray(r.time_s) / 3600.0
            if p == "latlon":
                a.plot(h, np.degrees(r.lat_error_rad), color=color, label=f"{label}: latitude")
                a.plot(h, np.degrees(r.lon_error_rad), color=color, ls="--", label=f"{label}: longitude")
                a.set_ylabel("error (deg)")
            else:
                text = f"{label}: max {r.max_error_nmi:.3f}, mean {r.mean_error_nmi:.3f} nmi"
                if paper and label in paper:
                    text += f" (paper {paper[label][0]:g}, {paper[label][1]:g})"
                a.plot(h, np.asarray(r.position_error_nmi), color=color, label=text)
                a.set_ylabel("position error (nmi)")
        a.set_xlabel("time (h)")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    return fig


def residuals(calibration: Any, *, ax: Any = None, unit: str = "micro-g") -> Any:
    """The residuals e_i = |A_i| - g of an AccelCalibration at each of its positions, with the
    band +- noise * g (its given or estimated noise), in micro-g or m/s^2, and a histogram.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import plot as bplot
    >>> raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6, seed=0)
    >>> cal = bc.calibrate_accelerometer(raw, preset=bc.PAPER_TRUE_PARAMS, seed=0)
    >>> fig = bplot.residuals(cal)
    >>> type(fig).__name__
    'Figure'
    """
    _check_choice("unit", unit, ("micro-g", "m/s^2"))
    e = np.asarray(calibration.residuals, dtype=float)
    scale = 1.0 / MICRO_G if unit == "micro-g" else 1.0
    band = calibration.noise * calibration.g * scale
    fig, axes = _axes(ax, 2, ncols=2, size=(5.0, 3.5))
    a, b = axes
    y = e * scale
    a.axhspan(-band, band, color="0.9", label=f"+- noise ({'estimated' if calibration.noise_estimated else 'given'})")
    a.plot(np.arange(1, e.size + 1), y, "o", ms=4, label="residual")
    a.axhline(0, color="k", lw=0.6)
    a.set_xlabel("position")
    a.set_ylabel(f"|A| - g ({unit})")
    a.set_title(f"{calibration.loss} {calibration.procedure}, gauge {calibration.gauge}")
    a.legend(fontsize=8)
    a.grid(True, alpha=0.3)
    b.hist(y, bins=max(5, min(30, e.size // 2)), color="C0", alpha=0.7)
    b.set_xlabel(f"|A| - g ({unit})")
    b.set_ylabel("positions")
    b.set_title(f"RMS {np.sqrt(np.mean(y**2)):.3g} {unit}")
    fig.tight_layout()
    return fig


def magnetometer(calibration: Any, mag: Any, *, ax: Any = None, max_points: int = 5000) -> Any:
    """A :class:`beetlecal.MagCalibration` on its samples ``mag`` (n, 3): (1) the raw samples'
    x-y projection ("raw") with the fitted ellipsoid's section h_z = 0 ("fitted ellipsoid");
    (2) the calibrated samples ("calibrated") with the circle |h| = F ("sphere"); (3) the
    samples per coverage cell (bands of z, sectors of longitude about the start's centre).
    At most ``max_points`` samples are drawn (evenly spaced).

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import plot
    >>> sim = bc.simulate_magnetometer(500, seed=0)
    >>> fig = plot.magnetometer(bc.calibrate_magnetometer(sim.mag, field=50.0), sim.mag)
    """
    raw = np.asarray(mag, dtype=float)
    step = max(1, raw.shape[0] // max_points)
    shown = raw[::step]
    h = calibration.apply(shown)
    fig, (a, b, c) = _axes(ax, 3, ncols=3, size=(4.4, 4.0))
    angle = np.linspace(0, 2 * np.pi, 181)
    circle = calibration.field * np.column_stack([np.cos(angle), np.sin(angle), 0 * angle])
    section = np.linalg.solve(calibration.soft_iron, circle.T).T + calibration.hard_iron
    a.plot(shown[:, 0], shown[:, 1], ".", ms=1.5, alpha=0.4, label="raw")
    a.plot(section[:, 0], section[:, 1], "k-", lw=1.0, label="fitted ellipsoid")
    a.set_title(f"raw, model {calibration.model!r}")
    b.plot(circle[:, 0], circle[:, 1], "k-", lw=1.0, label="sphere")
    b.plot(h[:, 0], h[:, 1], ".", ms=1.5, alpha=0.4, color="C1", label="calibrated")
    b.set_title(f"calibrated, |h| = {calibration.field:.4g}")
    for axis in (a, b):
        axis.set_aspect("equal", adjustable="datalim")
        axis.set_xlabel("x")
        axis.set_ylabel("y")
        axis.legend(fontsize=8, loc="upper right")
        axis.grid(True, alpha=0.3)
    counts = np.asarray(calibration.coverage.counts, dtype=float)
    image = c.imshow(counts, origin="lower", aspect="auto", extent=(-180, 180, -1, 1), cmap="viridis")
    fig.colorbar(image, ax=c, label="samples")
    c.set_xlabel("longitude (deg)")
    c.set_ylabel("z of the direction")
    c.set_title(f"coverage: {100 * calibration.coverage.fraction:.0f} % of cells visited")
    fig.tight_layout()
    return fig


def _colors(n: int) -> list[str]:
    return [f"C{k % 10}" for k in range(n)]


def allan(
    adev: Any,
    params: Any = None,
    *,
    sensors: Mapping[str, Sequence[int]] | None = None,
    names: Sequence[str] | None = None,
    unit: str = "",
    ax: Any = None,
) -> Any:
    """Allan deviations of an :class:`beetlecal.noise.AllanDeviation`, one panel per sensor.

    Each column is drawn with its confidence band; with ``params`` (its
    :class:`beetlecal.noise.NoiseParameters`) the fitted model (dashed) and each fitted term's line
    (dotted, labelled on the line with its symbol and slope, e.g. ``N -1/2``) in the column's colour.
    ``sensors`` maps a panel title to its columns (default: six columns are an accelerometer 0-2 and
    a gyroscope 3-5, otherwise one panel of all); ``names`` labels the columns (default x, y, z).

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import plot
    >>> ad = bc.allan_deviation(bc.simulate_noise(20000, 100.0, white=0.01, seed=0), 100.0)
    >>> fig = plot.allan(ad, bc.noise_parameters(ad))
    """
    from .noise import NOISE_TERMS

    columns = adev.columns
    if sensors is None:
        sensors = (
            {"accelerometer": (0, 1, 2), "gyroscope": (3, 4, 5)}
            if columns == 6
            else {"deviation": tuple(range(columns))}
        )
    names = list(names) if names is not None else [("x", "y", "z")[c % 3] for c in range(columns)]
    fig, axes = _axes(ax, len(sensors), ncols=len(sensors), size=(5.5, 4.2))
    slopes = {-1.0: "-1", -0.5: "-1/2", 0.0: "0", 0.5: "+1/2", 1.0: "+1"}
    for a, (title, cols) in zip(axes, sensors.items(), strict=False):
        for k, c in enumerate(cols):
            color = f"C{k % 10}"
            a.fill_between(adev.taus, adev.ci_low[:, c], adev.ci_high[:, c], color=color, alpha=0.2, lw=0)
            a.loglog(adev.taus, adev.adev[:, c], "o-", ms=3, color=color, label=names[c])
            if params is None:
                continue
            a.loglog(adev.taus, params.model_adev()[:, c], "--", color=color, lw=1)
            lines = np.sqrt(params.term_avar()[:, c, :])
            for j, (_, symbol, slope) in enumerate(NOISE_TERMS):
                if not params.values[c, j] > 0:
                    continue
                a.loglog(adev.taus, lines[:, j], ":", color=color, lw=1)
                i = int(np.argmin(np.abs(lines[:, j] - adev.adev[:, c]) / adev.adev[:, c]))
                a.text(
                    adev.taus[i],
                    lines[i, j],
                    f"{symbol} {slopes.get(slope, slope)}",
                    color=color,
                    fontsize=7,
                    ha="left",
                    va="bottom",
                )
        a.set_ylim(0.5 * float(np.min(adev.ci_low[:, list(cols)])), 2 * float(np.max(adev.ci_high[:, list(cols)])))
        a.set_xlabel("tau (s)")
        a.set_ylabel(f"{adev.kind} deviation{f' ({unit})' if unit else ''}")
        a.set_title(title)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8, title="band: CI, dashed: fit" if params is not None else "band: CI")
    fig.tight_layout()
    return fig
