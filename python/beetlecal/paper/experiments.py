"""The paper's simulations and experiments (Sensors 2020, 20, 947, Sec. 4-5), reproducible.

* :func:`monte_carlo` -- Table 3: many calibrations of the paper's simulated sensor by several
  methods (the paper's staged BAS, its staged BSAS, beetlecal's default), with mean, RMSE and SD
  per parameter beside the Cramer-Rao bound, and the same on the 12 rotation invariants and the 3
  observable symmetric misalignment sums (the only fair comparison, see below).
* :func:`convergence` -- Fig. 3-4: the cost history of each of the four stages of one run.
* :func:`final_costs` -- Fig. 5-6: the final L1 cost (Eq. 13) of many runs.
* :func:`position_error`, :func:`thirty_six_position_check` -- Sec. 5.1, Eq. (22), Table 5:
  | |A_i| - g | in micro-g at 36 positions.
* :func:`static_navigation` -- Sec. 5.2, Eq. (23), Table 6 (that of
  :mod:`beetlecal.paper.navigation`, also taking an AccelCalibration; see its docstring).
* :func:`aged_preset` -- the "manufacturer's table" every simulated calibration starts from.

Every calibration runs in the native core; besides it only numpy is needed. pandas is imported
(lazily) by ``MonteCarloResult.to_dataframe`` only; tqdm (optional) draws a progress bar when a
person watches.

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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import _as_rows, _brief, _check_choice, _integer, _seed
from .._imports import held_import
from ..calibrate import AccelCalibration, _calibrate_batch, calibrate_accelerometer
from ..model import STANDARD_GRAVITY, _theta, observability, positions, residuals, simulate_static
from ..model import cost as _cost
from ..optimize import Bas, Bsas, _AttrDict
from ..params import INVARIANT_NAMES, PAPER_TRUE_PARAMS, SYMMETRIC_NAMES, AccelParams
from .navigation import NavigationResult
from .navigation import static_navigation as _static_navigation

__all__ = [
    "AGED_PRESET_DRIFT",
    "aged_preset",
    "paper_methods",
    "PAPER_METHOD_NAMES",
    "MICRO_G",
    "monte_carlo",
    "MonteCarloResult",
    "SYMMETRIC_NAMES",
    "convergence",
    "ConvergenceResult",
    "final_costs",
    "position_error",
    "PositionError",
    "thirty_six_position_check",
    "static_navigation",
    "NavigationResult",
]

#: One micro-g in m/s^2 (1e-6 standard gravity, by definition of the unit).
#:
#: Examples
#: --------
#: >>> from beetlecal import experiments as ex
#: >>> round(10 * ex.MICRO_G, 12)  # the paper's 10 micro-g noise, in m/s^2
#: 9.80665e-05
MICRO_G = 1e-6 * STANDARD_GRAVITY

ParamsLike = AccelParams | AccelCalibration | ArrayLike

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
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> from beetlecal import experiments as ex
#: >>> ex.AGED_PRESET_DRIFT["scale_ppm"]
#: (80.0, -80.0, 80.0)
#: >>> preset = ex.aged_preset()  # the truth drifted by these amounts
#: >>> round(float(preset.scale[0] / bc.PAPER_TRUE_PARAMS.scale[0] - 1) * 1e6, 3)
#: 80.0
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
    ... are considered as the preset values").

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> preset = ex.aged_preset()                 # the manufacturer's table one year on
    >>> preset.isclose(bc.PAPER_TRUE_PARAMS), preset.isclose(bc.PAPER_TRUE_PARAMS, rtol=1.0)
    (False, True)
    """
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
#:
#: Examples
#: --------
#: >>> from beetlecal import experiments as ex
#: >>> ex.PAPER_METHOD_NAMES == tuple(ex.paper_methods())
#: True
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

    Examples
    --------
    >>> from beetlecal import experiments as ex
    >>> sorted(ex.paper_methods())
    ['beetlecal', 'paper BAS', 'paper BSAS']
    >>> ex.paper_methods()["paper BSAS"]["loss"]
    'l1'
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


def _show_progress(progress: bool | None) -> bool:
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
    calibrations : {name: list of AccelCalibration (None for a failed fit)}, only with
        ``keep_results=True`` (each holds its cost history: about 300 kB a run).
    crlb : {"parameters": {15 names: std}, "invariants": {...}, "symmetric": {...}}: Cramer-Rao
        standard deviations at the truth for this design and noise (preset gauge). The six
        individual S terms are NaN (not observable).
    truth_values : {"parameters": (15,), "invariants": (12,), "symmetric": (3,)}.
    table : {"parameters" | "invariants" | "symmetric": list of rows}, a row being
        ``{"name", "truth", "crlb", "mean": {method: ..}, "bias": {..}, "rmse": {..}, "sd": {..}}``.

    Statistics (over the runs that succeeded): mean; bias = mean - truth; SD with ddof=0 (the
    population SD of the runs); RMSE = sqrt(mean((estimate - truth)^2)). With ddof=0 the
    identity RMSE^2 = bias^2 + SD^2 holds exactly.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> mc = ex.monte_carlo(3, methods={"beetlecal": {}}, seed=0)
    >>> mc.estimates["beetlecal"].shape, mc["runs"]
    ((3, 15), 3)
    >>> row = mc.table["invariants"][0]           # MMt_xx: truth, bound and the statistics of the runs
    >>> row["name"], sorted(row)
    ('MMt_xx', ['bias', 'crlb', 'mean', 'name', 'rmse', 'sd', 'truth'])
    """

    @property
    def method_names(self) -> list[str]:
        return list(self["estimates"].keys())

    def to_dataframe(self, kind: str = "parameters", stats: Sequence[str] = ("mean", "bias", "rmse", "sd")) -> Any:
        """The table as a pandas DataFrame: index = quantity name, columns = a MultiIndex
        (method, statistic) after ("truth", "") and ("CRLB", ""). Needs pandas."""
        pd = held_import(
            "pandas",
            "MonteCarloResult.to_dataframe needs pandas (pip install pandas); the same numbers are in result.table",
        )
        rows = self._rows(kind)
        columns = [("truth", ""), ("CRLB", "")] + [(m, s) for m in self.method_names for s in stats]
        data = [[r["truth"], r["crlb"]] + [r[s][m] for m in self.method_names for s in stats] for r in rows]
        return pd.DataFrame(
            data,
            index=pd.Index([r["name"] for r in rows], name=kind),
            columns=pd.MultiIndex.from_tuples(columns, names=["method", "statistic"]),
        )

    def _rows(self, kind: str) -> list[dict[str, Any]]:
        return self["table"][_check_choice("kind", kind, tuple(self["table"]))]

    def format_table(
        self,
        kind: str = "parameters",
        stats: Sequence[str] = ("mean", "rmse", "sd"),
        methods: Sequence[str] | None = None,
    ) -> str:
        """A plain-text Table 3 (no pandas needed)."""
        methods = list(methods) if methods is not None else self.method_names
        rows = self._rows(kind)
        head = ["name", "truth", "CRLB"] + [f"{m} {s}" for m in methods for s in stats]
        body = [
            [r["name"], _fmt(r["truth"]), _fmt(r["crlb"])] + [_fmt(r[s][m]) for m in methods for s in stats]
            for r in rows
        ]
        widths = [max(len(str(x)) for x in col) for col in zip(head, *body, strict=False)]
        lines = ["  ".join(str(x).rjust(w) for x, w in zip(line, widths, strict=False)) for line in [head] + body]
        return "\n".join(lines)

    def __repr__(self) -> str:
        lines = [
            f"MonteCarloResult({self['runs']} runs, design={self['design']!r}, noise={self['noise']:g} g, "
            f"{len(self['directions'])} positions, seed={self['seed']})"
        ]
        for m in self.method_names:
            c = self["cost_l1"][m]
            lines.append(
                f"  {m}: median L1 cost {np.nanmedian(c):.4g}, {len(self['failures'][m])} failures, "
                f"{self['elapsed'][m]:.2f} s"
            )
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
    return _check_choice("design", design, ("fresh", "fixed"))


def _check_runs(runs: Any) -> int:
    return _integer(runs, "runs", 1, "an integer >= 1")


def _seeds(seed: int, runs: int) -> tuple[NDArray[Any], NDArray[Any]]:
    data_ss, opt_ss = np.random.SeedSequence(seed).spawn(2)
    return data_ss.generate_state(runs, np.uint64), opt_ss.generate_state(runs, np.uint64)


def _calibrate_chunk(
    batch: NDArray[np.float64], seeds: list[int], kwargs: dict[str, Any], workers: int | None
) -> Sequence[AccelCalibration | Exception]:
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
    directions: ArrayLike | None = None,
    noise: float = 10e-6,
    preset: ParamsLike | None = None,
    methods: Mapping[str, Mapping[str, Any]] | None = None,
    design: str = "fresh",
    seed: int = 0,
    g: float = STANDARD_GRAVITY,
    samples: int = 1,
    progress: bool | None = None,
    workers: int | None = None,
    keep_results: bool = False,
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
    keep_results : also keep every AccelCalibration (``calibrations``), each with its cost
        history: about 300 kB a run. By default only the summaries (estimates, costs, ...) are kept.

    Returns
    -------
    MonteCarloResult (see its docstring), with ``.to_dataframe(kind)`` and ``.format_table(kind)``
    for kind in "parameters", "invariants", "symmetric".

    Examples
    --------
    Three data sets (the paper runs 50), two methods, the same data for both:

    >>> import numpy as np
    >>> from beetlecal import experiments as ex
    >>> mc = ex.monte_carlo(3, methods={"beetlecal": {}, "L1 optimum": {"loss": "l1"}}, seed=0)
    >>> sorted(mc.estimates), mc.data.shape
    (['L1 optimum', 'beetlecal'], (3, 24, 3))
    >>> rmse = np.array([row["rmse"]["beetlecal"] for row in mc.table["invariants"]])
    >>> crlb = np.array([row["crlb"] for row in mc.table["invariants"]])
    >>> bool(np.all(rmse < 5 * crlb))             # near the bound (50 runs give RMSE/CRLB ~ 1)
    True
    """
    runs = _check_runs(runs)
    design = _check_design(design)
    seed = _seed(seed)
    truth_p = AccelParams.from_array(_theta(truth, "truth"))
    dirs = positions(45.0) if directions is None else _as_rows(directions, "directions")
    preset_p = aged_preset(truth_p) if preset is None else AccelParams.from_array(_theta(preset, "preset"))
    methods = _check_methods(methods)
    if workers is not None:
        workers = _integer(workers, "workers", 1, "None or an integer >= 1")
    if not isinstance(keep_results, (bool, np.bool_)):
        raise TypeError(f"keep_results: got {_brief(keep_results)}, expected True or False")
    data_seeds, opt_seeds = _seeds(seed, runs)
    data, data_seeds = _simulate_runs(truth_p, dirs, design, data_seeds, runs, g, noise, samples)
    bar = _bar(_show_progress(progress), runs * len(methods), "monte_carlo")
    try:
        per_method = {
            name: _run_method(name, kw, data, opt_seeds, preset_p, g, workers, bar, bool(keep_results))
            for name, kw in methods.items()
        }
    finally:
        bar.close()
    out = {key: {name: fits[key] for name, fits in per_method.items()} for key in _PER_METHOD_KEYS}
    if keep_results:
        out["calibrations"] = {name: fits["calibrations"] for name, fits in per_method.items()}
    crlb = _crlb(truth_p, dirs, g, noise)
    truth_values = {
        "parameters": truth_p.to_array(),
        "invariants": truth_p.invariants(),
        "symmetric": truth_p.symmetric_misalignment,
    }
    described = {name: {k: v for k, v in kw.items() if k != "preset"} for name, kw in methods.items()}
    return MonteCarloResult(
        runs=runs,
        design=design,
        noise=float(noise),
        g=float(g),
        seed=int(seed),
        samples=int(samples),
        truth=truth_p,
        preset=preset_p,
        directions=np.array(dirs),  # a copy: _as_rows borrows the caller's array
        data=data,
        data_seeds=data_seeds,
        optimizer_seeds=opt_seeds,
        methods=described,
        **out,
        crlb=crlb,
        truth_values=truth_values,
        table=_tables(list(methods), out, truth_values, crlb),
    )


#: What :func:`monte_carlo` keeps of every method's runs, whatever ``keep_results`` says.
_PER_METHOD_KEYS = ("estimates", "invariants", "symmetric", "cost", "cost_l1", "nfev", "elapsed", "failures")


def _check_methods(methods: Mapping[str, Mapping[str, Any]] | None) -> dict[str, dict[str, Any]]:
    """{name: keywords}, a fresh copy; the keywords that monte_carlo sets itself are refused."""
    if methods is not None and not isinstance(methods, Mapping):
        raise TypeError(f"methods: got {_brief(methods)}, expected None or a mapping of names to keyword dicts")
    methods = paper_methods() if methods is None else {str(k): dict(v) for k, v in methods.items()}
    if not methods:
        raise ValueError("methods: got an empty mapping, expected at least one method")
    for name, kw in methods.items():
        bad = {"seed", "callback", "seeds"} & set(kw)
        if bad:
            raise ValueError(f"methods[{name!r}]: got {sorted(bad)}, expected none of them (monte_carlo sets them)")
    return methods


def _simulate_runs(
    truth: AccelParams,
    dirs: NDArray[np.float64],
    design: str,
    data_seeds: NDArray[Any],
    runs: int,
    g: float,
    noise: float,
    samples: int,
) -> tuple[NDArray[np.float64], NDArray[Any]]:
    """(runs, n, 3) raw data and the data seeds used: one draw per run ("fresh"), or one draw
    repeated ("fixed", one seed)."""
    if design == "fresh":
        data = np.stack(
            [simulate_static(truth, dirs, g=g, noise=noise, samples=samples, seed=int(s)) for s in data_seeds]
        )
        return data, data_seeds
    one = simulate_static(truth, dirs, g=g, noise=noise, samples=samples, seed=int(data_seeds[0]))
    return np.repeat(one[None], runs, axis=0), data_seeds[:1]


def _run_method(
    name: str,
    kw: Mapping[str, Any],
    data: NDArray[np.float64],
    opt_seeds: NDArray[Any],
    preset: AccelParams,
    g: float,
    workers: int | None,
    bar: Any,
    keep: bool,
) -> dict[str, Any]:
    """One method's calibrations of every run, in chunks of a few per worker, as summaries
    (NaN rows for a failed run) and, with ``keep``, the calibrations themselves."""
    runs = data.shape[0]
    kwargs = dict(kw)
    kwargs.setdefault("preset", preset)
    kwargs.setdefault("g", g)
    fit_g = float(kwargs["g"])
    fits: dict[str, Any] = {
        "estimates": np.full((runs, 15), np.nan),
        "invariants": np.full((runs, 12), np.nan),
        "symmetric": np.full((runs, 3), np.nan),
        "cost": np.full(runs, np.nan),
        "cost_l1": np.full(runs, np.nan),
        "nfev": np.zeros(runs, dtype=np.int64),
        "failures": [],
        "calibrations": [None] * runs if keep else None,
    }
    bar.set_postfix_str(name)
    start = time.perf_counter()
    chunk = 2 * _worker_count(workers)
    for lo in range(0, runs, chunk):
        hi = min(lo + chunk, runs)
        results = _calibrate_chunk(data[lo:hi], [int(s) for s in opt_seeds[lo:hi]], kwargs, workers)
        for i, r in zip(range(lo, hi), results, strict=False):
            if isinstance(r, Exception):
                fits["failures"].append((i, f"{type(r).__name__}: {r}"))
                continue
            _summarise(fits, i, r, data[i], fit_g)
            if keep:
                fits["calibrations"][i] = r
        bar.update(hi - lo)
    fits["elapsed"] = time.perf_counter() - start
    return fits


def _worker_count(workers: int | None) -> int:
    if workers is not None:
        return max(int(workers), 1)
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _summarise(fits: dict[str, Any], i: int, cal: AccelCalibration, raw: NDArray[np.float64], g: float) -> None:
    """Run i's row of every summary: estimate, invariants, sums, its own cost, L1 cost, nfev."""
    fits["estimates"][i] = cal.x
    fits["invariants"][i] = cal.invariants
    fits["symmetric"][i] = cal.params.symmetric_misalignment
    fits["cost"][i] = cal.cost
    fits["cost_l1"][i] = _cost(cal.params, raw, g, loss="l1")
    fits["nfev"][i] = cal.nfev


def _tables(
    methods: list[str],
    out: Mapping[str, Mapping[str, Any]],
    truth_values: Mapping[str, NDArray[np.float64]],
    crlb: Mapping[str, Mapping[str, float]],
) -> dict[str, list[dict[str, Any]]]:
    """Table 3's rows for parameters, invariants and symmetric sums: truth, CRLB and each method's
    mean, bias, RMSE and SD."""
    names = {"parameters": AccelParams.NAMES, "invariants": INVARIANT_NAMES, "symmetric": SYMMETRIC_NAMES}
    source = {"parameters": out["estimates"], "invariants": out["invariants"], "symmetric": out["symmetric"]}
    table: dict[str, list[dict[str, Any]]] = {}
    for kind in ("parameters", "invariants", "symmetric"):
        per_method = {m: _stats(source[kind][m], truth_values[kind]) for m in methods}
        table[kind] = [
            {
                "name": name,
                "truth": float(truth_values[kind][j]),
                "crlb": float(crlb[kind][name]),
                **{s: {m: float(per_method[m][s][j]) for m in methods} for s in ("mean", "bias", "rmse", "sd")},
            }
            for j, name in enumerate(names[kind])
        ]
    return table


# --------------------------------------------------------------------------------------------
# Convergence (Fig. 3-4) and final costs (Fig. 5-6)
# --------------------------------------------------------------------------------------------


def _default_optimizers() -> dict[str, Bas | Bsas]:
    return {"BAS": Bas(), "BSAS": Bsas()}


class ConvergenceResult(_AttrDict):
    """The result of :func:`convergence`: a dict with attribute access.

    Keys: ``raw`` (n, 3) the data set; ``preset``, ``truth`` (AccelParams); ``histories``
    {label: {stage name ("scale/1", "bias/1", "misalignment/1", "nonlinear/1", ...): best L1 cost
    after each iteration, f(x0) first}}; ``final_cost`` {label: L1 cost at the end};
    ``calibrations`` {label: AccelCalibration}; ``cost_at_truth``: the L1 cost of the truth on
    this data set (the noise floor a search can go just below, never far below).

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> result = ex.convergence(optimizers={"BSAS": bc.Bsas(max_iter=20)}, seed=0)
    >>> list(result.histories["BSAS"])            # the four stages of Sec. 3.4
    ['scale/1', 'bias/1', 'misalignment/1', 'nonlinear/1']
    >>> bool(result.final_cost["BSAS"] <= result.histories["BSAS"]["scale/1"][0])
    True
    """


def convergence(
    truth: ParamsLike = PAPER_TRUE_PARAMS,
    *,
    optimizers: Mapping[str, Bas | Bsas] | None = None,
    directions: ArrayLike | None = None,
    noise: float = 10e-6,
    preset: ParamsLike | None = None,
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

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> result = ex.convergence(optimizers={"BAS": bc.Bas(max_iter=30), "BSAS": bc.Bsas(max_iter=30)}, seed=0)
    >>> sorted(result.final_cost)
    ['BAS', 'BSAS']
    >>> history = result.histories["BSAS"]["bias/1"]
    >>> len(history), bool(np.all(np.diff(history) <= 0))    # f(x0) first, never increasing
    (31, True)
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
            cal: Any = calibrate_accelerometer(
                raw,
                g=g,
                preset=preset_p,
                loss="l1",
                procedure="staged",
                gauge=gauge,
                optimizer=opt,
                rounds=rounds,
                polish=False,
                seed=int(opt_seeds[0]),
            )
            histories[label] = {stage: np.asarray(h) for stage, h in cal.history}
            final[label] = float(cal.cost)
            cals[label] = cal
    return ConvergenceResult(
        raw=raw,
        truth=truth_p,
        preset=preset_p,
        histories=histories,
        final_cost=final,
        calibrations=cals,
        cost_at_truth=float(_cost(truth_p, raw, g, loss="l1")),
        rounds=rounds,
        gauge=gauge,
        noise=float(noise),
        seed=int(seed),
    )


def final_costs(
    runs: int = 50,
    *,
    truth: ParamsLike = PAPER_TRUE_PARAMS,
    optimizers: Mapping[str, Bas | Bsas] | None = None,
    directions: ArrayLike | None = None,
    noise: float = 10e-6,
    preset: ParamsLike | None = None,
    design: str = "fixed",
    rounds: int | None = None,
    gauge: str = "free",
    seed: int = 0,
    g: float = STANDARD_GRAVITY,
    progress: bool | None = None,
    workers: int | None = None,
) -> dict[str, NDArray[np.float64]]:
    """The final L1 cost (Eq. 13) of ``runs`` runs of the paper's staged procedure per optimizer
    (Fig. 5-6): {label: (runs,) array}. ``design="fixed"`` by default: one data set, the search's
    seed varied -- the spread of the search alone, which is what "stability" means in Sec. 4.2.
    A thin wrapper of :func:`monte_carlo`; a result of that already holds ``cost_l1``.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> costs = ex.final_costs(3, optimizers={"BSAS": bc.Bsas(max_iter=20)}, rounds=1, seed=0)
    >>> costs["BSAS"].shape
    (3,)
    """
    optimizers = _default_optimizers() if optimizers is None else dict(optimizers)
    methods = {
        label: dict(procedure="staged", loss="l1", gauge=gauge, polish=False, rounds=rounds, optimizer=opt)
        for label, opt in optimizers.items()
    }
    mc = monte_carlo(
        runs,
        truth=truth,
        directions=directions,
        noise=noise,
        preset=preset,
        methods=methods,
        design=design,
        seed=seed,
        g=g,
        progress=progress,
        workers=workers,
    )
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

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(30), noise=10e-6, seed=1)
    >>> check = ex.position_error(bc.PAPER_TRUE_PARAMS, raw)
    >>> check.errors_ug.shape, sorted(set(check.groups.tolist()))
    ((36,), [0, 1, 2])
    """

    errors_ug: NDArray[np.float64]
    residuals: NDArray[np.float64] = field(repr=False)
    mean_ug: float
    sd_ug: float
    max_ug: float
    groups: NDArray[np.int64] = field(repr=False)
    g: float

    def __repr__(self) -> str:
        return (
            f"PositionError({self.errors_ug.size} positions: mean {self.mean_ug:.3f} ug, "
            f"SD {self.sd_ug:.3f} ug, max {self.max_ug:.3f} ug)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "errors_ug": self.errors_ug.tolist(),
            "mean_ug": self.mean_ug,
            "sd_ug": self.sd_ug,
            "max_ug": self.max_ug,
            "g": self.g,
        }


def position_error(params: ParamsLike, raw: ArrayLike, g: float = STANDARD_GRAVITY) -> PositionError:
    """Eq. (22): the specific force A_i = inverse(params, N_i) (exact inverse of Eq. 10) at each
    static position and its error | |A_i| - g |, in micro-g, with mean and SD (Table 5).

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(30), noise=10e-6, seed=1)
    >>> check = ex.position_error(bc.PAPER_TRUE_PARAMS, raw)      # the truth: the data's own noise
    >>> bool(2 < check.mean_ug < 15)                               # mean |N(0, 10 ug)| = 8 ug
    True
    """
    theta = _theta(params)
    e = np.asarray(residuals(theta, raw, g), dtype=float)
    ug = np.abs(e) / MICRO_G
    n = ug.size
    groups = np.repeat(np.arange(3), n // 3) if n % 3 == 0 else np.zeros(n, dtype=np.int64)
    for a in (ug, e, groups):
        a.setflags(write=False)
    return PositionError(
        errors_ug=ug,
        residuals=e,
        mean_ug=float(ug.mean()),
        sd_ug=float(ug.std(ddof=0)),
        max_ug=float(ug.max()),
        groups=groups.astype(np.int64),
        g=float(g),
    )


def thirty_six_position_check(
    truth: ParamsLike,
    calibration_or_params: ParamsLike | Mapping[str, ParamsLike],
    *,
    directions: ArrayLike | None = None,
    noise: float = 10e-6,
    samples: int = 1,
    seed: int = 1,
    g: float = STANDARD_GRAVITY,
) -> PositionError | dict[str, PositionError]:
    """Sec. 5.1 in simulation: a separate data set of the ``truth`` sensor at 36 positions
    (``positions(30)``: 30 degree steps about each axis), ``noise`` per axis (units of g) on each
    position's value, then :func:`position_error` of the calibration(s) on it. A mapping
    {label: calibration} is checked on one and the same data set and gives {label: PositionError}.
    Note the floor: even the true parameters show the noise of the check data itself,
    mean |N(0, noise)| = 0.80 * noise for a single sample per position.

    Examples
    --------
    >>> import beetlecal as bc
    >>> from beetlecal import experiments as ex
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> checks = ex.thirty_six_position_check(truth, {"truth": truth, "aged table": ex.aged_preset(truth)})
    >>> bool(checks["truth"].mean_ug < checks["aged table"].mean_ug)
    True
    """
    truth_p = AccelParams.from_array(_theta(truth, "truth"))
    dirs = positions(30.0) if directions is None else _as_rows(directions, "directions")
    raw = simulate_static(truth_p, dirs, g=g, noise=noise, samples=samples, seed=seed)
    if isinstance(calibration_or_params, Mapping):
        return {str(k): position_error(v, raw, g) for k, v in calibration_or_params.items()}
    return position_error(calibration_or_params, raw, g)  # type: ignore[arg-type]


# Sec. 5.2 (Eq. 23, Table 6), so that the whole of Sec. 4-5 is in one place. The same function as
# beetlecal.paper.navigation.static_navigation, except that an AccelCalibration is accepted for truth
# or estimate (its parameters are used).
def static_navigation(truth: Any, estimate: Any, **kwargs: Any) -> NavigationResult:
    return _static_navigation(_plain(truth), _plain(estimate), **kwargs)


def _plain(value: Any) -> Any:
    if isinstance(value, AccelCalibration):
        cal: Any = value
        return cal.params
    return value


static_navigation.__doc__ = _static_navigation.__doc__
