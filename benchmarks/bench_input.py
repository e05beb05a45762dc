"""The way of an (n, 3) array to the core: time and memory of ``_checks._as_rows`` (which every
rows argument takes) against the copy it replaced, ``np.array(x, dtype=float)`` plus a NaN check
over ``~np.isfinite(x)``, measured in the same run on the same arrays. Memory is tracemalloc's
peak (numpy's buffers) as a share of the input's size.

    python benchmarks/bench_input.py [rows]
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np

import beetlecal as bc
from beetlecal import _checks


def _copy_then_check(x: Any) -> np.ndarray:
    """The replaced path: a float64 copy, then a boolean temporary of the same shape."""
    array = np.array(x, dtype=np.float64)
    if (~np.isfinite(array)).any():
        raise ValueError("not finite")
    return array


def _measure(fun: Callable[[], Any], nbytes: int) -> tuple[float, float, float]:
    tracemalloc.start()
    wall, cpu = time.perf_counter(), time.process_time()
    fun()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return wall, cpu, 100.0 * peak / nbytes


def main(n: int) -> None:
    raw = np.tile(bc.PAPER_TRUE_PARAMS.forward(9.8 * bc.positions(45)), (n // 24 + 1, 1))[:n]
    inputs = {"float64": raw, "float32": raw.astype(np.float32), "Fortran": np.asfortranarray(raw)}
    print(f"{n} rows; wall and CPU seconds, peak memory in % of the input")
    for label, x in inputs.items():
        new = _measure(lambda x=x: _checks._as_rows(x, "N"), x.nbytes)
        old = _measure(lambda x=x: _copy_then_check(x), x.nbytes)
        print(
            f"{label:8s} _as_rows {new[0]:.3f} s ({new[1]:.3f} CPU), {new[2]:4.0f} %   "
            f"copy+check {old[0]:.3f} s ({old[1]:.3f} CPU), {old[2]:4.0f} %   "
            f"CPU ratio {new[1] / max(old[1], 1e-9):.2f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3_000_000)
