"""The paper's calibration (Sensors 2020, 20, 947: staged BSAS on the L1 cost) in plain numpy,
written as a user would write it: the cost is vectorised over the positions, the search is a
Python loop over iterations and beetles. It is the peer of
``bc.calibrate_accelerometer(raw, procedure="staged", loss="l1", rounds=1, polish=False)`` in
benchmarks/bench.py: the same algorithm, the same settings (Table 2), the same number of cost
evaluations (1 + 3 m k_max per stage), independent code.

Run alone: ``python benchmarks/numpy_bsas.py`` calibrates one simulated data set and prints the
time, the evaluations and the cost next to beetlecal's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import beetlecal as bc

G = bc.STANDARD_GRAVITY

#: Table 2 (and Sec. 4.1 for the resolutions): the settings are the same as beetlecal's by
#: definition (they are the benchmark's input, written once in the core); the code is independent.
TABLE2: dict[str, Any] = dict(bc.PAPER_BSAS_SETTINGS)


def cost(theta: np.ndarray, raw: np.ndarray, g: float = G) -> float:
    """Eq. (13): sum_i | |A_i| - g | with A_i the exact inverse of N_i = K (Ta A + b0) + K2 A^2
    (Eq. 10), by fixed-point sweeps A <- M^-1 (N - K b0 - K2 A^2), M = diag(K) Ta, over all
    positions at once. +inf for parameters that are not a sensor (call it under
    ``np.errstate(all="ignore")`` to silence the overflow warnings of such parameters)."""
    k, b0, s, k2 = theta[0:3], theta[3:6], theta[6:12], theta[12:15]
    ta = np.array([[1.0, s[0], s[1]], [s[2], 1.0, s[3]], [s[4], s[5], 1.0]])
    try:
        m_inv_t = np.linalg.inv(k[:, None] * ta).T
    except np.linalg.LinAlgError:
        return np.inf
    linear = raw - k * b0
    a = linear @ m_inv_t
    for _ in range(100):
        new = (linear - k2 * a * a) @ m_inv_t
        change = np.max(np.abs(new - a))
        a = new
        if not np.isfinite(change):
            return np.inf
        if change <= 1e-14 * np.max(np.abs(a)):
            break
    else:
        return np.inf
    return float(np.sum(np.abs(np.sqrt(np.sum(a * a, axis=1)) - g)))


def bsas(
    fun: Callable[[np.ndarray], float],
    x0: np.ndarray,
    rng: np.random.Generator,
    *,
    beetles: int = TABLE2["beetles"],
    p_pos: float = TABLE2["p_pos"],
    p_st: float = TABLE2["p_st"],
    n_st: int = TABLE2["n_st"],
    step: float = TABLE2["step"],
    step_decay: float = TABLE2["step_decay"],
    antenna: float = TABLE2["antenna"],
    antenna_decay: float = TABLE2["antenna_decay"],
    min_step: float = TABLE2["min_step"],
    min_antenna: float = TABLE2["min_antenna"],
    max_iter: int = TABLE2["max_iter"],
) -> tuple[np.ndarray, float, int]:
    """Algorithm 2 (BSAS), with beetlecal's reading of it: every beetle starts from the best
    point; each smells at x +- d dir and steps s dir towards the better antenna; among the
    beetles that improved, the best is taken with probability p_pos, else a random one; after a
    failed search step and antenna shrink with probability p_st, or for certain after n_st
    failures in a row. Returns (x_best, f_best, nfev)."""
    best_x = np.array(x0, dtype=float)
    best_f = fun(best_x)
    nfev = 1
    n = best_x.size
    s, d, failures = step, antenna, 0
    s_floor, d_floor = min_step / (1 - step_decay), min_antenna / (1 - antenna_decay)
    for _ in range(max_iter):
        xs, fs = [], []
        for _ in range(beetles):
            direction = rng.standard_normal(n)
            direction /= np.linalg.norm(direction)
            f_right = fun(best_x + d * direction)
            f_left = fun(best_x - d * direction)
            sign = 1.0 if f_right < f_left else -1.0 if f_left < f_right else 0.0
            x = best_x + s * sign * direction
            xs.append(x)
            fs.append(fun(x))
            nfev += 3
        fs_arr = np.where(np.isfinite(fs), fs, np.inf)
        improving = np.flatnonzero(fs_arr < best_f)
        if improving.size:
            i = improving[np.argmin(fs_arr[improving])] if rng.random() < p_pos else rng.choice(improving)
            best_x, best_f, failures = xs[i], fs_arr[i], 0
        else:
            failures += 1
            if rng.random() < p_st or failures > n_st:
                s = step_decay * s + min_step
                d = antenna_decay * d + min_antenna
                failures = 0
        if s <= 2 * s_floor and d <= 2 * d_floor:
            break
    return best_x, float(best_f), nfev


#: The free coordinates of the staged procedure (Sec. 3.4) under beetlecal's "preset" gauge:
#: (stage, [(parameter index, coefficient), ...]) per coordinate. The misalignment stage moves
#: the three observable symmetric sums (S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx), half on each.
STAGES = [
    ("scale", [[(0, 1.0)], [(1, 1.0)], [(2, 1.0)]]),
    ("bias", [[(3, 1.0)], [(4, 1.0)], [(5, 1.0)]]),
    ("misalignment", [[(6, 0.5), (8, 0.5)], [(7, 0.5), (10, 0.5)], [(9, 0.5), (11, 0.5)]]),
    ("nonlinear", [[(12, 1.0)], [(13, 1.0)], [(14, 1.0)]]),
]


def calibrate_staged(
    raw: np.ndarray, preset: np.ndarray, *, g: float = G, seed: int | None = None, **settings: float
) -> tuple[np.ndarray, float, int]:
    """One round of the staged procedure from ``preset``: each class of parameters searched by
    BSAS in turn, the others held. Returns (theta, L1 cost, evaluations)."""
    rng = np.random.default_rng(seed)
    opts = {**TABLE2, **settings}
    theta = np.array(preset, dtype=float)
    total = 0
    with np.errstate(all="ignore"):
        for _, columns in STAGES:
            theta, nfev = _stage(raw, theta, columns, g, rng, opts)
            total += nfev
        return theta, cost(theta, raw, g), total


def _stage(
    raw: np.ndarray, theta: np.ndarray, columns: list, g: float, rng: np.random.Generator, opts: dict
) -> tuple[np.ndarray, int]:
    """One stage: BSAS over the stage's coordinates z, theta = base + B z."""
    base = theta.copy()
    basis = np.zeros((15, len(columns)))
    for c, entries in enumerate(columns):
        for i, coef in entries:
            basis[i, c] = coef
    z, _, nfev = bsas(lambda z: cost(base + basis @ z, raw, g), np.zeros(len(columns)), rng, **opts)
    return base + basis @ z, nfev


def main() -> None:
    raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), seed=7)
    preset = bc.PAPER_TRUE_PARAMS.to_array()
    theta = bc.PAPER_TRUE_PARAMS.to_array()
    print(f"cost at Table 1: numpy {cost(theta, raw):.12e}, beetlecal {bc.cost(theta, raw, G):.12e}")
    start = time.perf_counter()
    _, l1, nfev = calibrate_staged(raw, preset, seed=1)
    numpy_s = time.perf_counter() - start

    def run_ours() -> Any:
        return bc.calibrate_accelerometer(
            raw, procedure="staged", loss="l1", rounds=1, polish=False, preset=preset, seed=1
        )

    run_ours()  # warm-up: the first call's setup is not the algorithm's time
    start = time.perf_counter()
    ours = run_ours()
    ours_s = time.perf_counter() - start
    print(f"numpy:     {numpy_s:8.3f} s, {nfev} evaluations, L1 cost {l1:.3e}")
    print(f"beetlecal: {ours_s:8.3f} s, {ours.nfev} evaluations, L1 cost {ours.cost:.3e}  -> {numpy_s / ours_s:.0f}x")


if __name__ == "__main__":
    main()
