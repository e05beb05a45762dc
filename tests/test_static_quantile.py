"""detect_static's quantiles, taken in blocks so that Ctrl-C is seen between them, are np.quantile's
values exactly: on random, tied, heavy-tailed, constant and gap-marked (infinite) data, at every q."""

from __future__ import annotations

import numpy as np
import pytest

from beetlecal.logs.static import _quantile


def _values(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "uniform":
        return rng.random(n)
    if kind == "ties":
        return rng.integers(0, 5, n).astype(float)
    if kind == "heavy":
        return rng.exponential(size=n) ** 4
    if kind == "constant":
        return np.full(n, 3.0)
    v = rng.random(n)
    v[rng.integers(0, n, 50)] = np.inf  # the moving variance at gaps
    return v


@pytest.mark.parametrize("kind", ["uniform", "ties", "heavy", "constant", "gaps"])
def test_the_blocked_quantile_is_numpys(kind: str) -> None:
    rng = np.random.default_rng(len(kind))
    for _ in range(12):
        v = _values(kind, int(rng.integers(65_537, 250_000)), rng)
        for q in (0.0, 0.05, float(rng.random()), 1.0):
            with np.errstate(invalid="ignore"):  # inf - inf in numpy's interpolation, on both sides
                ours, numpy = _quantile(v, q), float(np.quantile(v, q))
            assert ours == numpy or (np.isnan(ours) and np.isnan(numpy)), (kind, q, ours, numpy)
