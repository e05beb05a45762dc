"""The paper's simulations and experiments (Sensors 2020, 20, 947, Sec. 4-5), reproducible.

* :func:`monte_carlo` -- Table 3: many calibrations of the paper's simulated sensor by several
  methods (the paper's staged BAS, its staged BSAS, beetlecal's default), with mean, RMSE and SD
  per parameter beside the Cramer-Rao bound, and the same on the 12 rotation invariants and the 3
  observable symmetric misalignment sums (the only fair comparison, see below).
* :func:`convergence` -- Fig. 3-4: the cost history of each of the four stages of one run.
* :func:`final_costs` -- Fig. 5-6: the final L1 cost (Eq. 13) of many runs.
* :func:`position_error`, :func:`thirty_six_position_check` -- Sec. 5.1, Eq. (22), Table 5:
  | |A_i| - g | in micro-g at 36 positions.
* :func:`static_navigation` -- Sec. 5.2, Eq. (23), Table 6 (re-exported from
  ``beetlecal._navigation``; see its docstring).
* :func:`aged_preset` -- the "manufacturer's table" every simulated calibration starts from.

Only numpy is needed. pandas is imported (lazily) by ``MonteCarloResult.to_dataframe`` only;
tqdm (optional) draws a progress bar when a person watches.

What can and cannot be compared
-------------------------------
A cost built on |A| cannot see a rotation of the sensor frame (Ta -> Ta R): of the six
misalignment terms only the three symmetric sums S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx are
observable. A method that "estimates" all six (the paper's, ``gauge="free"``) leaves the three
antisymmetric differences wherever its search happened to put them, and a method that holds them
(``gauge="preset"``) leaves them at the preset's. Either way the per-term S rows of a Table 3 say
nothing about calibration accuracy; their Cramer-Rao bound is reported as NaN. Compare the
invariants (``AccelParams.invariants()``) and the symmetric sums.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..calibrate import AccelCalibration, _calibrate_batch, calibrate_accelerometer
from ..model import STANDARD_GRAVITY, _theta, observability, positions, residuals, simulate_static
from ..model import cost as _cost
from .navigation import NavigationResult
from .navigation import static_navigation as _static_navigation
from ..optimize import Bas, Bsas, _AttrDict
from ..params import INVARIANT_NAMES, PAPER_TRUE_PARAMS, SYMMETRIC_NAMES, AccelParams
from .._checks import _as_rows, _integer, _seed

__all__ = [
    "AGED_PRESET_DRIFT", "aged_preset", "paper_methods", "PAPER_METHOD_NAMES",
    "monte_carlo", "MonteCarloResult", "SYMMETRIC_NAMES",
    "convergence", "ConvergenceResult", "final_costs",
    "position_error", "PositionError", "thirty_six_position_check",
    "static_navigation", "NavigationResult",
]

#: Names of the three observable misalignment sums, in ``AccelParams.symmetric_misalignment`` order.

#: One micro-g in m/s^2 (1e-6 standard gravity, by definition of the unit).
MICRO_G = 1e-6 * STANDARD_GRAVITY

ParamsLike = Union[AccelParams, AccelCalibration, ArrayLike]

# --------------------------------------------------------------------------------------------
# The manufacturer's table that aged
# --------------------------------------------------------------------------------------------

#: How :func:`aged_preset` drifts the truth: a turntable calibration of a navigation-grade
#: accelerometer (the paper's Table 4: 10 micro-g bias class) one year on. The magnitudes are
#: the one-year repeatability class of such sensors (quartz-flexure, e.g. 40 micro-g bias,
#: 80 ppm scale factor, 25 micro-rad axis alignment), with alternating signs so that no axis is
#: special; they were written down before any experiment was run and are not tuned to any result.
#:
#: * ``scale_ppm``: K_j * (1 + ppm_j * 1e-6), ppm = (+80, -80, +80).
#: * ``bias``: b_j0 + (+4e-4, -4e-4, +4e-4) m/s^2 (about 41 micro-g each).
#: * ``misalignment``: S + 2.5e-5 * (+1, -1, +1, +1, -1, -1) (S_axz, S_axy, S_ayz, S_ayx, S_azy,
#:   S_azx). Per observable pair (S_axz, S_ayz), (S_axy, S_azy), (S_ayx, S_azx) that is a change of
#:   the sums by (+5e-5, -5e-5, 0) -- a real non-orthogonality change -- and of the differences by
#:   (0, 0, +5e-5) -- a rotation of the frame, which no gravity-only method can undo.
#: * ``nonlinear_factor``: K2 * 1.2 (the second-order coefficient 20 % off; about 10 micro-g at 1 g).
AGED_PRESET_DRIFT: dict[str, tuple[float, ...]] = {
    "scale_ppm": (80.0, -80.0, 80.0),
    "bias": (4e-4, -4e-4, 4e-4),
    "misalignment": (2.5e-5, -2.5e-5, 2.5e-5, 2.5e-5, -2.5e-5, -2.5e-5),
    "nonlinear_factor": (1.2, 1.2, 1.2),
}


def aged_preset(truth: ParamsLike = PAPER_TRUE_PARAMS) -> AccelParams:
    """The truth drifted deterministically by :data:`AGED_PRESET_DRIFT`: the manufacturer's
    (turntable) table of the sensor, aged -- the preset every simulated field calibration starts
    from (the paper, end of Sec. 4.1: "the calibration parameters provided by the manufacturer
    ... are considered as the preset values")."""
    theta = _theta(truth, "truth")
    d = AGED_PRESET_DRIFT
    out = theta.copy()
    out[0:3] *= 1.0 + 1e-6 * np.asarray(d["scale_ppm"])
    out[3:6] += np.asarray(d["bias"])
    out[6:12] += np.asarray(d["misalignment"])
    out[12:15] *= np.asarray(d["nonlinear_factor"])
    return AccelParams.from_array(out)


# --------------------------------------------------------------------------------------------
# Methods
# --------------------------------------------------------------------------------------------

#: The default method names of :func:`monte_carlo`.
PAPER_METHOD_NAMES = ("paper BAS", "paper BSAS", "beetlecal")


def paper_methods() -> dict[str, dict[str, Any]]:
    """The default methods of :func:`monte_carlo` (a fresh dict each call).

    * ``"paper BAS"`` / ``"paper BSAS"``: the paper's protocol, Sec. 3.4: the staged procedure
      (scale factors, biases, installation angles, K2 in turn, each searched for 300 iterations in
      the paper's own units), the L1 cost of Eq. 13, basic BAS (Algorithm 1) or BSAS (Algorithm 2,
      Table 2 settings), ``gauge="free"`` -- all six misalignment terms searched, as the paper
      does -- and ``polish=False``: the answer is what the beetle search found, nothing more
      (beetlecal's least-squares polish would carry both to the same optimum and hide the
      difference the paper is about). ``rounds=None``: the four stages are repeated until a round
      no longer lowers the cost (at most 20 rounds), the paper's "the above steps can be repeated
      until the requirements are met". A BSAS run then costs about 0.7 M cost evaluations
      (~1 s on one core).
    * ``"beetlecal"``: ``dict()``, i.e. ``calibrate_accelerometer``'s defaults: joint search of
      the free parameters by BSAS in scaled coordinates, L2 cost (the Gaussian maximum
      likelihood), ``gauge="preset"`` (the unobservable rotation held at the preset), then a
      local least-squares polish.
    """
    staged = dict(procedure="staged", loss="l1", gauge="free", polish=False, rounds=None)
    return {
        "paper BAS": dict(staged, optimizer=Bas()),
        "paper BSAS": dict(staged, optimizer=Bsas()),
        "beetlecal": dict(),
    }


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------

def _in_jupyter() -> bool:
    ipython = sys.modules.get("IPython")
    if ipython is None:
        return False
    try:
        shell = ipython.get_ipython()  # type: ignore[attr-defined]
    except Exception:  # pragma: no cover - exotic IPython
        return False
    return shell is not None and "ZMQ" in type(shell).__name__


def _show_progress(progress: Optional[bool]) -> bool:
    if progress is not None:
        return bool(progress)
    try:
        if sys.stderr is not None and sys.stderr.isatty():
            return True
    except (AttributeError, ValueError):
        pass
    return _in_jupyter()


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, s: str) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(show: bool, total: int, desc: str) -> Any:
    if not show:
        return _NoBar()
    try:
        from tqdm import tqdm  # the plain text bar: tqdm.auto would need ipywidgets in Jupyter
    except ImportError:
        return _NoBar()
    return tqdm(total=total, desc=desc, unit="fit", file=sys.stderr, leave=True, dynamic_ncols=True)


# --------------------------------------------------------------------------------------------
# Monte Carlo (Table 3)
# --------------------------------------------------------------------------------------------

class MonteCarloResult(_AttrDict):
    """The result of :func:`monte_carlo`: a dict with attribute access.

    Keys
    ----
    runs, design, noise, g, seed, samples : the settings.
    truth, preset : AccelParams.
    directions : (n, 3) the design's unit directions.
    data : (runs, n, 3) the raw data of each run (for ``design="fixed"`` the same set each time).
    data_seeds, optimizer_seeds : (runs,) the seeds used (one data seed only for "fixed").
    methods : {name: the calibrate_accelerometer keywords used (preset and seed excluded)}.
    estimates : {name: (runs, 15)} parameter estimates, Table 1 order (NaN rows for failed fits).
    invariants : {name: (runs, 12)} rotation invariants (INVARIANT_NAMES).
    symmetric : {name: (runs, 3)} observable sums (SYMMETRIC_NAMES).
    cost : {name: (runs,)} each fit's final cost under its own loss.
    cost_l1 : {name: (runs,)} the L1 cost of Eq. 13 at each estimate (comparable across methods).
    nfev : {name: (runs,)}; elapsed : {name: seconds of wall time for all runs}.
    failures : {name: [(run, message), ...]}.
    calibrations : {name: list of AccelCalibration (None for a failed fit)}.
    crlb : {"parameters": {15 names: std}, "invariants": {...}, "symmetric": {...}}: Cramer-Rao
        standard deviations at the truth for this design and noise (preset gauge). The six
        individual S terms are NaN (not observable).
    truth_values : {"parameters": (15,), "invariants": (12,), "symmetric": (3,)}.
    table : {"parameters" | "invariants" | "symmetric": list of rows}, a row being
        ``{"name", "truth", "crlb", "mean": {method: ..}, "bias": {..}, "rmse": {..}, "sd": {..}}``.

    Statistics (over the runs that succeeded): mean; bias = mean - truth; SD with ddof=0 (the
    population SD of the runs); RMSE = sqrt(mean((estimate - truth)^2)). With ddof=0 the
    identity RMSE^2 = bias^2 + SD^2 holds exactly.
    """

    @property
    def method_names(self) -> list[str]:
        return list(self["estimates"].keys())

    def to_dataframe(self, kind: str = "parameters", stats: Sequence[str] = ("mean", "bias", "rmse", "sd")) -> Any:
        """The table as a pandas DataFrame: index = quantity name, columns = a MultiIndex
        (method, statistic) after ("truth", "") and ("CRLB", ""). Needs pandas."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("MonteCarloResult.to_dataframe needs pandas (pip install pandas); "
                              "the same numbers are in result.table") from exc
        rows = self._rows(kind)
        columns = [("truth", ""), ("CRLB", "")] + [(m, s) for m in self.method_names for s in stats]
        data = [[r["truth"], r["crlb"]] + [r[s][m] for m in self.method_names for s in stats] for r in rows]
        return pd.DataFrame(data, index=pd.Index([r["name"] for r in rows], name=kind),
                            columns=pd.MultiIndex.from_tuples(columns, names=["method", "statistic"]))

    def _rows(self, kind: str) -> list[dict[str, Any]]:
        if kind not in self["table"]:
            raise ValueError(f"kind: got {kind!r}, expected one of {', '.join(map(repr, self['table']))}")
        return self["table"][kind]

    def format_table(self, kind: str = "parameters", stats: Sequence[str] = ("mean", "rmse", "sd"),
                     methods: Optional[Sequence[str]] = None) -> str:
        """A plain-text Table 3 (no pandas needed)."""
        methods = list(methods) if methods is not None else self.method_names
        rows = self._rows(kind)
        head = ["name", "truth", "CRLB"] + [f"{m} {s}" for m in methods for s in stats]
        body = [[r["name"], _fmt(r["truth"]), _fmt(r["crlb"])] + [_fmt(r[s][m]) for m in methods for s in stats]
                for r in rows]
        widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
        lines = ["  ".join(str(x).rjust(w) for x, w in zip(line, widths)) for line in [head] + body]
        return "\n".join(lines)

    def __repr__(self) -> str:
        lines = [f"MonteCarloResult({self['runs']} runs, design={self['design']!r}, noise={self['noise']:g} g, "
                 f"{len(self['directions'])} positions, seed={self['seed']})"]
        for m in self.method_names:
            c = self["cost_l1"][m]
            lines.append(f"  {m}: median L1 cost {np.nanmedian(c):.4g}, {len(self['failures'][m])} failures, "
                         f"{self['elapsed'][m]:.2f} s")
        return "\n".join(lines)

    __str__ = __repr__


def _fmt(v: float) -> str:
    if v is None or not np.isfinite(v):
        return "-"
    return f"{v:.6g}" if abs(v) >= 1e-2 or v == 0 else f"{v:.4e}"


def _stats(values: NDArray[np.float64], truth: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    ok = np.all(np.isfinite(values), axis=1)
    v = values[ok]
    if v.shape[0] == 0:
        nan = np.full(truth.shape, np.nan)
        return {"mean": nan, "bias": nan, "rmse": nan, "sd": nan}
    mean = v.mean(axis=0)
    return {
        "mean": mean,
        "bias": mean - truth,
        "rmse": np.sqrt(np.mean((v - truth) ** 2, axis=0)),
        "sd": v.std(axis=0, ddof=0),
    }


def _check_design(design: str) -> str:
    if design not in ("fresh", "fixed"):
        raise ValueError(f"design: got {design!r}, expected 'fresh' (a new noise draw per run) or "
                         "'fixed' (one data set, the optimizer's seed varied)")
    return design


def _check_runs(runs: Any) -> int:
    return _integer(runs, "runs", 1, "an integer >= 1")


def _seeds(seed: int, runs: int) -> tuple[NDArray[Any], NDArray[Any]]:
    data_ss, opt_ss = np.random.SeedSequence(seed).spawn(2)
    return data_ss.generate_state(runs, np.uint64), opt_ss.generate_state(runs, np.uint64)


def _calibrate_chunk(batch: NDArray[np.float64], seeds: list[int], kwargs: dict[str, Any],
                     workers: Optional[int]) -> list[Union[AccelCalibration, Exception]]:
    """The runs of one chunk: a run that cannot be calibrated is its error (a failure of
    that run, the others kept); bad arguments raise."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="gauge='free'", category=UserWarning)
        return _calibrate_batch(batch, seeds, None, workers, kwargs, keep_going=True)


def _crlb(truth: AccelParams, directions: NDArray[np.float64], g: float, noise: float) -> dict[str, dict[str, float]]:
    ob = observability(truth, directions, g=g, noise=noise, kind="directions")
    params = {name: float(ob.crlb.get(name, np.nan)) for name in AccelParams.NAMES}
    return {
        "parameters": params,
        "invariants": {k: float(v) for k, v in ob.crlb_invariants.items()},
        "symmetric": {name: float(ob.crlb[name]) for name in SYMMETRIC_NAMES},
    }


def monte_carlo(
    runs: int = 50,
    *,
    truth: ParamsLike = PAPER_TRUE_PARAMS,
    directions: Optional[ArrayLike] = None,
    noise: float = 10e-6,
    preset: Optional[ParamsLike] = None,
    methods: Optional[Mapping[str, Mapping[str, Any]]] = None,
    design: str = "fresh",
    seed: int = 0,
    g: float = STANDARD_GRAVITY,
    samples: int = 1,
    progress: Optional[bool] = None,
    workers: Optional[int] = None,
) -> MonteCarloResult:
    """The paper's Table 3: ``runs`` simulated calibrations of ``truth`` by each method.

    Parameters
    ----------
    runs : number of calibrations per method (the paper: 50).
    truth : the simulated sensor (default: Table 1).
    directions : (n, 3) unit "up" directions; default ``positions(45)``, the 24 of Sec. 3.3.
    noise : white noise per axis and position, in units of g (the paper: 10 micro-g).
    preset : the start parameters ("manufacturer's table") of every method that does not set its
        own; default :func:`aged_preset` (truth drifted by :data:`AGED_PRESET_DRIFT`).
    methods : {name: keywords of :func:`beetlecal.calibrate_accelerometer`} (no ``seed``,
        ``callback``); default :func:`paper_methods`. Every method sees the same data sets.
    design : "fresh" -- a new noise draw per run (what an estimator's accuracy means), or
        "fixed" -- one data set, only the optimizer's seed varied (the paper's "stability" reading:
        the spread of the search alone).
    seed : one seed for everything (data and optimizer seeds are drawn from it).
    g : gravity of the simulation and the fits (m/s^2).
    samples : samples averaged per position (1: the noise is the noise of the position's mean).
    progress : a tqdm bar; None = on when stderr is a terminal or inside Jupyter.
    workers : threads for :func:`beetlecal.calibrate_many` (None: every core).

    Returns
    -------
    MonteCarloResult (see its docstring), with ``.to_dataframe(kind)`` and ``.format_table(kind)``
    for kind in "parameters", "invariants", "symmetric".
    """
    runs = _check_runs(runs)
    design = _check_design(design)
    seed = _seed(seed)
    truth_p = AccelParams.from_array(_theta(truth, "truth"))
    dirs = positions(45.0) if directions is None else _as_rows(directions, "directions")
    preset_p = aged_preset(truth_p) if preset is None else AccelParams.from_array(_theta(preset, "preset"))
    methods = paper_methods() if methods is None else {str(k): dict(v) for k, v in methods.items()}
    if not methods:
        raise ValueError("methods: got an empty mapping, expected at least one method")
    for name, kw in methods.items():
        bad = {"seed", "callback", "seeds"} & set(kw)
        if bad:
            raise ValueError(f"methods[{name!r}]: {sorted(bad)} are set by monte_carlo, remove them")

    data_seeds, opt_seeds = _seeds(seed, runs)
    if design == "fresh":
        data = np.stack([simulate_static(truth_p, dirs, g=g, noise=noise, samples=samples, seed=int(s))
                         for s in data_seeds])
    else:
        data_seeds = data_seeds[:1]
        one = simulate_static(truth_p, dirs, g=g, noise=noise, samples=samples, seed=int(data_seeds[0]))
        data = np.repeat(one[None], runs, axis=0)

    n_workers = workers if workers is not None else (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                                                     else (os.cpu_count() or 1))
    chunk = max(2 * int(n_workers), 1)
    bar = _bar(_show_progress(progress), runs * len(methods), "monte_carlo")

    out: dict[str, dict[str, Any]] = {k: {} for k in
                                      ("estimates", "invariants", "symmetric", "cost", "cost_l1", "nfev",
                                       "elapsed", "failures", "calibrations")}
    try:
        for name, kw in methods.items():
            kwargs = dict(kw)
            kwargs.setdefault("preset", preset_p)
            kwargs.setdefault("g", g)
            fit_g = float(kwargs["g"])
            est = np.full((runs, 15), np.nan)
            inv = np.full((runs, 12), np.nan)
            sym = np.full((runs, 3), np.nan)
            cst = np.full(runs, np.nan)
            cl1 = np.full(runs, np.nan)
            nfev = np.zeros(runs, dtype=np.int64)
            fails: list[tuple[int, str]] = []
            cals: list[Optional[AccelCalibration]] = [None] * runs
            bar.set_postfix_str(name)
            start = time.perf_counter()
            for lo in range(0, runs, chunk):
                hi = min(lo + chunk, runs)
                results = _calibrate_chunk(data[lo:hi], [int(s) for s in opt_seeds[lo:hi]], kwargs, workers)
                for i, r_ in zip(range(lo, hi), results):
                    r: Any = r_
                    if isinstance(r, Exception):
                        fails.append((i, f"{type(r).__name__}: {r}"))
                        continue
                    cals[i] = r
                    est[i] = r.x
                    inv[i] = r.invariants
                    sym[i] = r.params.symmetric_misalignment
                    cst[i] = r.cost
                    cl1[i] = _cost(r.params, data[i], fit_g, loss="l1")
                    nfev[i] = r.nfev
                bar.update(hi - lo)
            out["elapsed"][name] = time.perf_counter() - start
            out["estimates"][name] = est
            out["invariants"][name] = inv
            out["symmetric"][name] = sym
            out["cost"][name] = cst
            out["cost_l1"][name] = cl1
            out["nfev"][name] = nfev
            out["failures"][name] = fails
            out["calibrations"][name] = cals
    finally:
        bar.close()

    crlb = _crlb(truth_p, dirs, g, noise)
    truth_values = {
        "parameters": truth_p.to_array(),
        "invariants": truth_p.invariants(),
        "symmetric": truth_p.symmetric_misalignment,
    }
    names = {"parameters": AccelParams.NAMES, "invariants": INVARIANT_NAMES, "symmetric": SYMMETRIC_NAMES}
    source = {"parameters": out["estimates"], "invariants": out["invariants"], "symmetric": out["symmetric"]}
    table: dict[str, list[dict[str, Any]]] = {}
    for kind in ("parameters", "invariants", "symmetric"):
        per_method = {m: _stats(source[kind][m], truth_values[kind]) for m in methods}
        rows = []
        for j, name in enumerate(names[kind]):
            rows.append({
                "name": name, "truth": float(truth_values[kind][j]), "crlb": float(crlb[kind][name]),
                **{s: {m: float(per_method[m][s][j]) for m in methods} for s in ("mean", "bias", "rmse", "sd")},
            })
        table[kind] = rows

    described = {}
    for name, kw in methods.items():
        d = {k: v for k, v in kw.items() if k != "preset"}
        described[name] = d
    return MonteCarloResult(
        runs=runs, design=design, noise=float(noise), g=float(g), seed=int(seed), samples=int(samples),
        truth=truth_p, preset=preset_p, directions=dirs, data=data,
        data_seeds=data_seeds, optimizer_seeds=opt_seeds, methods=described,
        estimates=out["estimates"], invariants=out["invariants"], symmetric=out["symmetric"],
        cost=out["cost"], cost_l1=out["cost_l1"], nfev=out["nfev"], elapsed=out["elapsed"],
        failures=out["failures"], calibrations=out["calibrations"], crlb=crlb, truth_values=truth_values,
        table=table,
    )


# --------------------------------------------------------------------------------------------
# Convergence (Fig. 3-4) and final costs (Fig. 5-6)
# --------------------------------------------------------------------------------------------

def _default_optimizers() -> dict[str, Union[Bas, Bsas]]:
    return {"BAS": Bas(), "BSAS": Bsas()}


class ConvergenceResult(_AttrDict):
    """The result of :func:`convergence`: a dict with attribute access.

    Keys: ``raw`` (n, 3) the data set; ``preset``, ``truth`` (AccelParams); ``histories``
    {label: {stage name ("scale/1", "bias/1", "misalignment/1", "nonlinear/1", ...): best L1 cost
    after each iteration, f(x0) first}}; ``final_cost`` {label: L1 cost at the end};
    ``calibrations`` {label: AccelCalibration}; ``cost_at_truth``: the L1 cost of the truth on
    this data set (the noise floor a search can go just below, never far below).
    """


def convergence(
    truth: ParamsLike = PAPER_TRUE_PARAMS,
    *,
    optimizers: Optional[Mapping[str, Union[Bas, Bsas]]] = None,
    directions: Optional[ArrayLike] = None,
    noise: float = 10e-6,
    preset: Optional[ParamsLike] = None,
    seed: int = 0,
    rounds: int = 1,
    gauge: Literal["preset", "triangular", "free"] = "free",
    g: float = STANDARD_GRAVITY,
) -> ConvergenceResult:
    """The cost history of each stage of the paper's staged procedure (Fig. 3-4), one data set.

    Each optimizer (default ``{"BAS": Bas(), "BSAS": Bsas()}``; for Fig. 3, BSAS with several
    settings, e.g. ``{"m=2": Bsas(beetles=2), "m=6": Bsas(beetles=6), "m=10": Bsas()}``) runs the
    staged L1 procedure of Sec. 3.4 without polish, ``rounds`` rounds (1: the four panels of
    Fig. 4, 300 iterations each), on the same simulated data set and with the same seed.
    """
    seed = _seed(seed)
    truth_p = AccelParams.from_array(_theta(truth, "truth"))
    dirs = positions(45.0) if directions is None else _as_rows(directions, "directions")
    preset_p = aged_preset(truth_p) if preset is None else AccelParams.from_array(_theta(preset, "preset"))
    optimizers = _default_optimizers() if optimizers is None else dict(optimizers)
    data_seeds, opt_seeds = _seeds(seed, 1)
    raw = simulate_static(truth_p, dirs, g=g, noise=noise, seed=int(data_seeds[0]))
    histories: dict[str, dict[str, NDArray[np.float64]]] = {}
    final: dict[str, float] = {}
    cals: dict[str, Any] = {}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="gauge='free'", category=UserWarning)
        for label, opt in optimizers.items():
            cal: Any = calibrate_accelerometer(raw, g=g, preset=preset_p, loss="l1", procedure="staged", gauge=gauge,
                                          optimizer=opt, rounds=rounds, polish=False, seed=int(opt_seeds[0]))
            histories[label] = {stage: np.asarray(h) for stage, h in cal.history}
            final[label] = float(cal.cost)
            cals[label] = cal
    return ConvergenceResult(raw=raw, truth=truth_p, preset=preset_p, histories=histories, final_cost=final,
                             calibrations=cals, cost_at_truth=float(_cost(truth_p, raw, g, loss="l1")),
                             rounds=rounds, gauge=gauge, noise=float(noise), seed=int(seed))


def final_costs(
    runs: int = 50,
    *,
    truth: ParamsLike = PAPER_TRUE_PARAMS,
    optimizers: Optional[Mapping[str, Union[Bas, Bsas]]] = None,
    directions: Optional[ArrayLike] = None,
    noise: float = 10e-6,
    preset: Optional[ParamsLike] = None,
    design: str = "fixed",
    rounds: Optional[int] = None,
    gauge: str = "free",
    seed: int = 0,
    g: float = STANDARD_GRAVITY,
    progress: Optional[bool] = None,
    workers: Optional[int] = None,
) -> dict[str, NDArray[np.float64]]:
    """The final L1 cost (Eq. 13) of ``runs`` runs of the paper's staged procedure per optimizer
    (Fig. 5-6): {label: (runs,) array}. ``design="fixed"`` by default: one data set, the search's
    seed varied -- the spread of the search alone, which is what "stability" means in Sec. 4.2.
    A thin wrapper of :func:`monte_carlo`; a result of that already holds ``cost_l1``."""
    optimizers = _default_optimizers() if optimizers is None else dict(optimizers)
    methods = {label: dict(procedure="staged", loss="l1", gauge=gauge, polish=False, rounds=rounds, optimizer=opt)
               for label, opt in optimizers.items()}
    mc = monte_carlo(runs, truth=truth, directions=directions, noise=noise, preset=preset, methods=methods,
                     design=design, seed=seed, g=g, progress=progress, workers=workers)
    return {label: mc["cost_l1"][label] for label in optimizers}


# --------------------------------------------------------------------------------------------
# The 36-position check (Sec. 5.1, Eq. 22, Table 5)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PositionError:
    """The 36-position check of Sec. 5.1: Eq. (22) per position.

    Attributes
    ----------
    errors_ug : (n,) | |A_i| - g | in micro-g (1 micro-g = 1e-6 * 9.80665 m/s^2).
    residuals : (n,) the signed |A_i| - g in m/s^2.
    mean_ug, sd_ug, max_ug : mean, SD (ddof=0, as in :func:`monte_carlo`) and maximum of errors_ug
        (Table 5's two columns and Fig. 9's range).
    groups : (n,) int, the rotation-axis group of each position (0, 1, 2 for x, y, z) when n is a
        multiple of 3 and the positions follow :func:`beetlecal.positions`; else all 0.
    g : the gravity used.
    """

    errors_ug: NDArray[np.float64]
    residuals: NDArray[np.float64] = field(repr=False)
    mean_ug: float
    sd_ug: float
    max_ug: float
    groups: NDArray[np.int64] = field(repr=False)
    g: float

    def __repr__(self) -> str:
        return (f"PositionError({self.errors_ug.size} positions: mean {self.mean_ug:.3f} ug, "
                f"SD {self.sd_ug:.3f} ug, max {self.max_ug:.3f} ug)")

    def to_dict(self) -> dict[str, Any]:
        return {"errors_ug": self.errors_ug.tolist(), "mean_ug": self.mean_ug, "sd_ug": self.sd_ug,
                "max_ug": self.max_ug, "g": self.g}


def position_error(params: ParamsLike, raw: ArrayLike, g: float = STANDARD_GRAVITY) -> PositionError:
    """Eq. (22): the specific force A_i = inverse(params, N_i) (exact inverse of Eq. 10) at each
    static position and its error | |A_i| - g |, in micro-g, with mean and SD (Table 5)."""
    theta = _theta(params)
    e = np.asarray(residuals(theta, raw, g), dtype=float)
    ug = np.abs(e) / MICRO_G
    n = ug.size
    groups = np.repeat(np.arange(3), n // 3) if n % 3 == 0 else np.zeros(n, dtype=np.int64)
    for a in (ug, e, groups):
        a.setflags(write=False)
    return PositionError(errors_ug=ug, residuals=e, mean_ug=float(ug.mean()), sd_ug=float(ug.std(ddof=0)),
                         max_ug=float(ug.max()), groups=groups.astype(np.int64), g=float(g))


def thirty_six_position_check(
    truth: ParamsLike,
    calibration_or_params: Union[ParamsLike, Mapping[str, ParamsLike]],
    *,
    directions: Optional[ArrayLike] = None,
    noise: float = 10e-6,
    samples: int = 1,
    seed: int = 1,
    g: float = STANDARD_GRAVITY,
) -> Union[PositionError, dict[str, PositionError]]:
    """Sec. 5.1 in simulation: a separate data set of the ``truth`` sensor at 36 positions
    (``positions(30)``: 30 degree steps about each axis), ``noise`` per axis (units of g) on each
    position's value, then :func:`position_error` of the calibration(s) on it. A mapping
    {label: calibration} is checked on one and the same data set and gives {label: PositionError}.
    Note the floor: even the true parameters show the noise of the check data itself,
    mean |N(0, noise)| = 0.80 * noise for a single sample per position."""
    truth_p = AccelParams.from_array(_theta(truth, "truth"))
    dirs = positions(30.0) if directions is None else _as_rows(directions, "directions")
    raw = simulate_static(truth_p, dirs, g=g, noise=noise, samples=samples, seed=seed)
    if isinstance(calibration_or_params, Mapping):
        return {str(k): position_error(v, raw, g) for k, v in calibration_or_params.items()}
    return position_error(calibration_or_params, raw, g)  # type: ignore[arg-type]


# Sec. 5.2 (Eq. 23, Table 6), so that the whole of Sec. 4-5 is in one place. The same function as
# beetlecal._navigation.static_navigation, except that an AccelCalibration is accepted for truth
# or estimate (its parameters are used).
def static_navigation(truth: Any, estimate: Any, **kwargs: Any) -> NavigationResult:
    return _static_navigation(_plain(truth), _plain(estimate), **kwargs)


def _plain(value: Any) -> Any:
    if isinstance(value, AccelCalibration):
        cal: Any = value
        return cal.params
    return value


static_navigation.__doc__ = _static_navigation.__doc__

