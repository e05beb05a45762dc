"""Benchmark of the log path: a 1-hour 1 kHz text log (3.6 million rows, t ax ay az) loaded by
``load_log`` and segmented by ``detect_static``, against the peer measured in the same run:
pandas.read_csv of the same file (the parser under load_log) plus a plain numpy moving variance
and threshold (the least any detector does).

    python benchmarks/bench_logs.py            # 1 hour at 1 kHz (target: load + segment < 2 s)
    python benchmarks/bench_logs.py --quick    # 5 minutes at 1 kHz, for CI

Run it on a release build (``maturin develop --release``); the machine's load is printed because
another process on a 2-core machine changes every number. Exits 0 unless something crashes.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import beetlecal as bc

TARGET_S = 2.0


def _write_log(path: Path, minutes: float) -> int:
    """A hand-held session at 1 kHz: a 5-minute simulated block repeated, time continued."""
    block = bc.simulate_log(seed=0, rate_hz=1000.0, holds=60, hold_s=(1.0, 6.0), still_s=5.0)
    _, table = block.table(["t", "ax", "ay", "az"])
    span = len(table) / 1000.0
    repeats = max(1, int(np.ceil(minutes * 60.0 / span)))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t,ax,ay,az\n")
        for k in range(repeats):
            part = table.copy()
            part[:, 0] += k * span
            np.savetxt(fh, part, delimiter=",", fmt="%.9g")
    return repeats * len(table)


def _best(fn, runs: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(runs):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def _peer(path: Path) -> int:
    import pandas as pd

    x = pd.read_csv(path).to_numpy()[:, 1:]
    w = 1000
    c1 = np.cumsum(np.vstack([np.zeros((1, 3)), x - x.mean(0)]), axis=0)
    c2 = np.cumsum(np.vstack([np.zeros((1, 3)), (x - x.mean(0)) ** 2]), axis=0)
    var = ((c2[w:] - c2[:-w]) / w - ((c1[w:] - c1[:-w]) / w) ** 2).sum(axis=1)
    return int(np.sum(var < 8 * np.quantile(var, 0.05)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5 minutes instead of an hour")
    args = parser.parse_args()
    minutes = 5.0 if args.quick else 60.0
    runs = 1 if args.quick else 2
    import pandas  # noqa: F401  (its import, about a second once per process, is not the parser's cost)

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "session.csv"
        rows = _write_log(path, minutes)
        size = path.stat().st_size / 2**20
        t_load, log = _best(lambda: bc.load_log(path), runs)
        t_seg, iv = _best(lambda: bc.detect_static(log), runs)
        t_peer, _ = _best(lambda: _peer(path), runs)
    ours = t_load + t_seg
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; beetlecal {bc.__version__}")
    print(f"{rows} rows ({rows / 1000 / 60:.0f} min at 1 kHz), {size:.0f} MiB")
    print(f"{'what':<40} {'seconds':>9}")
    print(f"{'load_log':<40} {t_load:>9.3f}")
    print(f"{'detect_static':<40} {t_seg:>9.3f}  ({len(iv)} intervals)")
    print(
        f"{'load + segment (ours)':<40} {ours:>9.3f}  target < {TARGET_S:g} s for 1 hour"
        f"{'' if not args.quick else ' (quick: 5 min)'}"
    )
    print(f"{'pandas.read_csv + numpy threshold (peer)':<40} {t_peer:>9.3f}")
    print(f"ratio ours / peer: {ours / t_peer:.2f}")


if __name__ == "__main__":
    main()
