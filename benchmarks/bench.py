"""beetlecal's benchmarks: every speed claim of the project, each measured side by side with its
peer in one run, printed as one table (what, ours, peer, ratio, target).

    python benchmarks/bench.py            # the full run (a few minutes on 2 cores)
    python benchmarks/bench.py --quick    # a small version for CI (a few seconds)

Rows:
- native cost (Rust, the criterion benchmark benches/cost): ns per evaluation of Eq. (12)-(13) on
  24 positions against the arithmetic limit (flops counted from the code / the machine's peak,
  measured in the same run); with --quick only with --native (CI never runs it);
- the paper's algorithm (staged BSAS, L1, Table 2, rounds=1) against the same algorithm written
  in plain numpy (benchmarks/numpy_bsas.py), same number of evaluations;
- the default calibration against scipy's least_squares (beetlecal.reference), and how well the
  two answers agree, in units of the Cramer-Rao bound;
- Bsas.minimize on a Python objective: the optimizer's own cost per evaluation beyond the
  Python call, and what vectorized=True gains on a numpy objective;
- calibrate_many: speed-up with 2 workers, identical results, memory growth with the batch;
- cost growth with the number of positions and with the iteration budget (log-log slopes).

The timings are the best of several runs (wall clock, with the CPU time of that run beside it:
CPU below wall means the process waited for a core); the machine's load is printed with the
table because another process on a 2-core machine changes every number. The script never fails
on a number: it exits 0 unless something crashes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import beetlecal as bc
from beetlecal import reference as ref

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
import numpy_bsas  # noqa: E402  (the numpy peer, beside this file)

G = bc.STANDARD_GRAVITY
NOISE = 10e-6


def manufacturer_preset() -> np.ndarray:
    """The "manufacturer's table" the field calibration starts from (Sec. 4.1 presets the
    parameters with a turntable calibration): Table 1 with the scale factors off by 5e-4 of
    themselves, the biases by 5e-3 m/s^2, the misalignment halved and no K2. The same preset as
    benches/cost/fixtures.rs."""
    p = bc.PAPER_TRUE_PARAMS.to_array().copy()
    signs = np.array([1.0, -1.0, 1.0])
    p[0:3] *= 1 + 5e-4 * signs
    p[3:6] += 5e-3 * signs
    p[6:12] *= 0.5
    p[12:15] = 0.0
    return p


@dataclass
class Row:
    what: str
    ours: str
    peer: str
    ratio: str
    target: str
    met: bool | None = None


ROWS: list[Row] = []
NOTES: list[str] = []


def row(what: str, ours: str, peer: str = "", ratio: str = "", target: str = "", met: bool | None = None) -> None:
    ROWS.append(Row(what, ours, peer, ratio, target, met))
    print(f"  {what}: ours {ours}  peer {peer}  ratio {ratio}  target {target}", flush=True)


def note(text: str) -> None:
    NOTES.append(text)
    print(f"  note: {text}", flush=True)


def best_of(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The smallest wall time of `repeats` calls, and the last result."""
    best, out = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def interleaved(fns: list[Callable[[], Any]], repeats: int) -> list[tuple[float, Any]]:
    """Best wall time of each function, the runs interleaved so that a change of load hits all
    of them alike (the CPU time of each best run is kept in CPU_OF_BEST, in the same order)."""
    best = [np.inf] * len(fns)
    cpu = [np.nan] * len(fns)
    outs: list[Any] = [None] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            start, start_cpu = time.perf_counter(), time.process_time()
            outs[i] = fn()
            wall = time.perf_counter() - start
            if wall < best[i]:
                best[i], cpu[i] = wall, time.process_time() - start_cpu
    CPU_OF_BEST[:] = cpu
    return list(zip(best, outs, strict=True))


#: The CPU time (time.process_time, all threads) of each best run of the last interleaved().
CPU_OF_BEST: list[float] = []


def cpu_note(what: str, names: list[str]) -> None:
    """A note with the CPU time of the best runs of the last interleaved(), named in order."""
    runs = ", ".join(f"{n} {fmt_time(c)}" for n, c in zip(names, CPU_OF_BEST, strict=True))
    note(f"{what}, CPU time of the best runs: {runs}")


def fmt_time(seconds: float) -> str:
    if seconds < 1e-6:
        return f"{seconds * 1e9:.0f} ns"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} us"
    if seconds < 1:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def slope(x: list[float], y: list[float]) -> float:
    """The log-log slope of y against x (least squares)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def affine(x: list[float], y: list[float]) -> tuple[float, float, float]:
    """t = a + b x by least squares: (a, b, the largest deviation of a point from the line, relative).
    A fixed overhead a pulls the log-log slope below 1; early BSAS iterations (long steps to
    implausible sensors) cost more than late ones, so the points sit a little off the line."""
    b, a = np.polyfit(x, y, 1)
    deviation = float(np.max(np.abs(np.polyval([b, a], x) - y) / np.asarray(y)))
    return float(a), float(b), deviation


def paper_data(seed: int = 7, n_repeat: int = 1) -> np.ndarray:
    directions = np.tile(bc.positions(45), (n_repeat, 1))
    return bc.simulate_static(bc.PAPER_TRUE_PARAMS, directions, noise=NOISE, seed=seed)


# ---------------------------------------------------------------------------------------------


def criterion_medians(home: Path) -> dict[str, float]:
    """Criterion's median time per iteration (ns) of every benchmark written under ``home``, by
    "group/id"."""
    medians = {}
    for path in home.glob("*/*/new/estimates.json"):
        group, bench = path.relative_to(home).parts[:2]
        medians[f"{group}/{bench}"] = float(json.loads(path.read_text())["median"]["point_estimate"])
    return medians


def run_criterion(quick: bool, clock: str) -> tuple[dict[str, float], dict[str, float], float, float] | str:
    """Builds and runs benches/cost (criterion) into a fresh CRITERION_HOME, timed by ``clock``
    ("wall", or "cpu": the thread's CPU time): (its WORK line, the medians, the run's wall and
    CPU seconds), or why it could not."""
    with tempfile.TemporaryDirectory() as home:
        env = dict(os.environ, CRITERION_HOME=home, BENCH_CLOCK=clock)
        bench = ["cargo", "bench", "--quiet", "--bench", "cost"]
        try:
            built = subprocess.run(
                [*bench, "--no-run"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=3600
            )
            if built.returncode != 0:
                return f"build failed: {' | '.join(built.stderr.strip().splitlines()[-3:])}"
            before, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
            args = ["--quick", "--warm-up-time", "0.5", "--measurement-time", "1"] if quick else []
            done = subprocess.run(
                [*bench, "--", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=3600
            )
            wall, after = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return str(exc)
        lines = [line for line in done.stdout.splitlines() if line.startswith("WORK ")]
        if done.returncode != 0 or not lines:
            return (
                f"failed (exit {done.returncode}): {' | '.join((done.stderr or done.stdout).strip().splitlines()[-3:])}"
            )
        print(
            textwrap.indent(
                "\n".join(line for line in done.stdout.splitlines() if not line.startswith("WORK ")), "    "
            )
        )
        for line in done.stdout.splitlines():
            if line.startswith("WARNING"):
                note("benches/cost: " + line)
        cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        return json.loads(lines[-1][5:]), criterion_medians(Path(home)), wall, cpu


def bench_native(quick: bool, mode: str) -> None:
    """The criterion benchmark: cost per evaluation against the arithmetic limit of the machine,
    both measured in the same run."""
    print("native cost (benches/cost, criterion)", flush=True)
    if mode == "skip":
        row("native cost", "skipped (--no-native)")
        return
    if quick and mode == "auto":
        row("native cost", "skipped in --quick (CI): `python benchmarks/bench.py --native --only native` runs it")
        return
    if shutil.which("cargo") is None:
        row("native cost", "skipped: cargo not found")
        return
    # Timed once by the wall clock and once by the thread's CPU time: on a loaded machine the
    # second leaves out the waits for a core, which hit the cost and the peaks unequally.
    for clock, label in (("wall", ""), ("cpu", " [thread CPU time]")):
        outcome = run_criterion(quick, clock)
        if isinstance(outcome, str):
            row(f"native cost{label}", f"skipped: {outcome}")
            continue
        work, medians, wall, cpu = outcome
        per_unit = {k: t / work[f"units:{k}"] for k, t in medians.items() if f"units:{k}" in work}
        native_rows(work, per_unit, label)
        note(
            f"the criterion run{label}: wall {wall:.1f} s, CPU {cpu:.1f} s "
            f"(CPU/wall {cpu / wall:.2f}: below 1, it waited for a core)"
        )


def native_rows(work: dict[str, float], ns: dict[str, float], label: str) -> None:
    """The rows of one criterion run: ``ns`` is ns per unit of work ("group/id"), ``label`` names
    the clock."""
    flops_per_ns, sqrt_per_ns = 1 / ns["machine/scalar_mul_add"], 1 / ns["machine/scalar_sqrt"]
    div_per_ns = 1 / ns["machine/scalar_div"]
    # The cost's own arithmetic at the rates of the code it runs: AVX2 lanes where the processor
    # has them, else scalar; Sensor::new and Fit::theta are scalar code.
    avx2 = bool(work["avx2"]) and "machine/avx2_mul_add" in ns
    cost_flops = 1 / ns["machine/avx2_mul_add"] if avx2 else flops_per_ns
    cost_sqrt = 1 / ns["machine/avx2_sqrt"] if avx2 else sqrt_per_ns
    limit_cost = work["flops_per_eval"] / cost_flops + work["sqrt_per_eval"] / cost_sqrt
    scalar_new = work["new_flops"] / flops_per_ns + work["new_divs"] / div_per_ns
    replay_limit = (
        work["replay_flops_per_eval"] / cost_flops
        + work["replay_sqrt_per_eval"] / cost_sqrt
        + work["theta_flops"] / flops_per_ns
        + scalar_new
    )
    packed = 1 / ns["machine/packed_mul_add"]
    note(
        f"machine peak{label}: scalar mul+add {flops_per_ns:.2f} Gflop/s (packed SSE2 {packed:.2f}), "
        f"sqrt {sqrt_per_ns:.3f}/ns, div {div_per_ns:.3f}/ns, dependent add {ns['machine/add_latency']:.3f} ns; "
        f"the cost's code ({'AVX2' if avx2 else 'scalar'}): {cost_flops:.2f} Gflop/s, sqrt {cost_sqrt:.3f}/ns"
    )
    note(
        f"work per evaluation at Table 1: {work['flops_per_eval']:.0f} flops + {work['sqrt_per_eval']:.0f} sqrt "
        f"({work['sweeps_per_position']:.2f} fixed-point sweeps per position); replayed staged mix: "
        f"{work['replay_flops_per_eval']:.0f} flops, {work['replay_newton_evals']:.0f} of {work['replay_evals']:.0f} "
        "evaluations needed Newton"
    )
    # The target (within 2x of the limit) is one evaluation of Eq. (12)-(13); the rows with
    # Sensor::new add the parameters' validation and M^-1, scalar code, and are context.
    for what, key, limit, target in [
        ("native cost only, prepared Sensor (ns/eval)", "cost/prepared", limit_cost, True),
        ("native Sensor::new + cost (ns/eval)", "cost/new_plus_cost", limit_cost + scalar_new, False),
        ("native Sensor::new + cost, staged-BSAS mix (ns/eval)", "replay/all", replay_limit, False),
    ]:
        what += label
        ours = ns[key]
        ratio = ours / limit
        met = ratio <= 2 if target else None
        row(what, f"{ours:.0f} ns", f"limit {limit:.0f} ns", f"{ratio:.2f}x", "<= 2x" if target else "(context)", met)
    per_eval = ns["calib/staged_bsas"]
    total_ms = per_eval * work["units:calib/staged_bsas"] / 1e6
    evals = f"{work['units:calib/staged_bsas']:.0f} evals"
    row(f"native staged BSAS calibration{label}", f"{total_ms:.2f} ms", evals, f"{per_eval:.0f} ns/eval", "")
    row(f"native BSAS own overhead per evaluation{label}", f"{ns['calib/bsas_overhead']:.1f} ns", "", "", "")


def bench_paper(quick: bool) -> None:
    """Staged BSAS (the paper's protocol) against the same algorithm in plain numpy."""
    print("paper's algorithm: staged BSAS, L1, Table 2, rounds=1", flush=True)
    raw = paper_data()
    preset = manufacturer_preset()
    settings = dict(bc.PAPER_BSAS_SETTINGS)
    if quick:
        settings["max_iter"] = 20
    optimizer = bc.Bsas(**settings)

    def ours() -> Any:
        return bc.calibrate_accelerometer(
            raw, procedure="staged", loss="l1", rounds=1, polish=False, preset=preset, optimizer=optimizer, seed=1
        )

    def peer() -> Any:
        return numpy_bsas.calibrate_staged(raw, preset, seed=1, max_iter=settings["max_iter"])

    ours()  # warm-up
    # The same number of interleaved runs for both, the best of each.
    (t_ours, r_ours), (t_peer, r_peer) = interleaved([ours, peer], 2 if quick else 3)
    cpu_note("staged BSAS calibration", ["ours", "numpy"])
    _, l1_peer, nfev_peer = r_peer
    ratio = t_peer / t_ours
    row(
        f"staged BSAS calibration, 24 positions ({r_ours.nfev} vs {nfev_peer} evals)",
        fmt_time(t_ours),
        f"numpy {fmt_time(t_peer)}",
        f"{ratio:.0f}x",
        ">= 200x",
        ratio >= 200,
    )
    per_ours, per_peer = t_ours / r_ours.nfev, t_peer / nfev_peer
    row("  per evaluation", fmt_time(per_ours), fmt_time(per_peer), f"{per_peer / per_ours:.0f}x", "")
    note(
        f"final L1 cost: ours {r_ours.cost:.3e}, numpy {l1_peer:.3e} (different random streams); "
        f"numpy and beetlecal cost at Table 1 differ by "
        f"{abs(numpy_bsas.cost(bc.PAPER_TRUE_PARAMS.to_array(), raw) - bc.cost(bc.PAPER_TRUE_PARAMS, raw, G)):.1e}"
    )


def bench_scipy(quick: bool) -> None:
    """The default calibration against scipy's least_squares on the same data and gauge."""
    print("default calibration vs scipy least_squares", flush=True)
    raw = paper_data(seed=11)

    def ours() -> Any:
        return bc.calibrate_accelerometer(raw, seed=3)

    def peer() -> Any:
        return ref.fit_least_squares(raw, G)

    ours(), peer()  # warm-up (imports, first calls)
    (t_ours, r_ours), (t_peer, r_peer) = interleaved([ours, peer], 3 if quick else 7)
    cpu_note("default calibration", ["ours", "scipy"])
    ratio = t_peer / t_ours
    row(
        "default calibrate_accelerometer (joint BSAS + LM polish)",
        fmt_time(t_ours),
        f"scipy {fmt_time(t_peer)}",
        f"{ratio:.1f}x",
        "faster (> 1x)",
        ratio > 1,
    )
    crlb = ref.crlb(r_ours.x, bc.positions(45), G, NOISE, gauge="preset")["std_invariants"]
    diff = np.abs(np.asarray(r_ours.invariants) - np.asarray(r_peer["invariants"])) / crlb
    worst = int(np.argmax(diff))
    row(
        "  answers: max |d invariant| / CRLB std",
        f"{diff.max():.1e}",
        f"({bc.INVARIANT_NAMES[worst]})",
        "",
        "< 0.01",
        bool(diff.max() < 0.01),
    )
    note(
        f"L2 cost: ours {np.sum(r_ours.residuals**2):.6e}, scipy {r_peer['cost_l2']:.6e}; "
        f"scipy nfev {r_peer['nfev']}, ours nfev {r_ours.nfev}"
    )


def bench_python_objective(quick: bool) -> None:
    """Bsas.minimize on Python objectives: the optimizer's own overhead per call, and
    vectorized=True."""
    print("Python objectives through Bsas.minimize", flush=True)
    dim = 10
    max_iter = 30 if quick else 300
    opt = bc.Bsas(max_iter=max_iter, seed=5)
    x0 = np.full(dim, 0.5)

    def trivial(x: np.ndarray) -> float:
        return 0.0

    nfev = opt.minimize(trivial, x0).nfev
    x = np.array(x0)

    def direct() -> None:
        for _ in range(nfev):
            trivial(x)

    def through() -> Any:
        return opt.minimize(trivial, x0)

    repeats = 5 if quick else 9
    (t_direct, _), (t_through, res) = interleaved([direct, through], repeats)
    overhead = (t_through - t_direct) / res.nfev
    row(
        f"minimize overhead per evaluation (trivial fun, {dim}-D, {res.nfev} evals)",
        fmt_time(max(overhead, 0.0)),
        f"call {fmt_time(t_direct / nfev)}",
        f"{t_through / t_direct:.1f}x the calls",
        "<= 1 us",
        overhead <= 1e-6,
    )

    def rastrigin(x: np.ndarray) -> Any:
        return 10.0 * x.shape[-1] + np.sum(x * x - 10.0 * np.cos(2 * np.pi * x), axis=-1)

    start = np.full(dim, 3.0)

    def plain() -> Any:
        return opt.minimize(rastrigin, start)

    def vectorized() -> Any:
        return opt.minimize(rastrigin, start, vectorized=True)

    (t_plain, r_plain), (t_vec, r_vec) = interleaved([plain, vectorized], repeats)
    same = bool(np.array_equal(r_plain.x, r_vec.x) and r_plain.fun == r_vec.fun)
    speedup = t_plain / t_vec
    row(
        f"vectorized=True, Rastrigin {dim}-D ({r_vec.nfev} evals)",
        fmt_time(t_vec),
        f"one call per point {fmt_time(t_plain)}",
        f"{speedup:.1f}x",
        "faster (> 1x), same result",
        speedup > 1 and same,
    )
    if not same:
        note("vectorized=True gave a different result from vectorized=False with the same seed")


_MEMORY_CHILD = """
import json, os, resource, sys, tracemalloc
import numpy as np
import beetlecal as bc

def resident_kib():
    # The current resident set (Linux); elsewhere the peak (ru_maxrss), a high-water mark that
    # freed memory can hide growth under (and that a forked child inherits from its parent).
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
    except (OSError, ValueError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

b = int(sys.argv[1])
raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6, seed=1)
rng = np.random.default_rng(2)
batch = raw[None, :, :] + rng.normal(0.0, 0.05, size=(b,) + raw.shape)
bc.calibrate_accelerometer(batch[0], seed=0)  # warm-up: first-call allocations
before = resident_kib()
tracemalloc.start()
results = bc.calibrate_many(batch, seed=0)
current, peak = tracemalloc.get_traced_memory()
tracemalloc.stop()
after = resident_kib()
print(json.dumps(dict(b=b, rss_kib=after - before, py_peak=peak, py_kept=current, n=len(results))))
"""


_BUSY_CHILD = """
import sys, time
start = time.perf_counter()
x = 0
for i in range(int(sys.argv[1])):
    x += i
print(time.perf_counter() - start)
"""


def parallel_capacity(loops: int) -> float:
    """How much more CPU-bound work the machine does with 2 processes than with 1 right now:
    2 t(1 alone) / t(2 together) (2.0 on 2 idle cores), from the loop times the children print
    (the interpreters' start-up left out). A busy or throttled machine shows here first, and
    bounds what any 2-worker speed-up can be."""

    def run(k: int) -> float:
        procs = [
            subprocess.Popen([sys.executable, "-c", _BUSY_CHILD, str(loops)], stdout=subprocess.PIPE, text=True)
            for _ in range(k)
        ]
        return max(float(proc.communicate()[0]) for proc in procs)

    one = min(run(1) for _ in range(2))
    two = min(run(2) for _ in range(2))
    return 2 * one / two


def bench_many(quick: bool) -> None:
    """calibrate_many: speed-up on 2 cores, identical results, memory growth."""
    print("calibrate_many", flush=True)
    cores = os.cpu_count() or 1
    # Long enough (some 0.25 s on one core) that waking the second core is not what is measured.
    b = 8 if quick else 256
    raw = paper_data(seed=5)
    rng = np.random.default_rng(9)
    batch = raw[None, :, :] + rng.normal(0.0, 0.05, size=(b,) + raw.shape)
    seeds = list(range(100, 100 + b))

    def run(workers: int | None) -> Callable[[], Any]:
        return lambda: bc.calibrate_many(batch, seeds=seeds, workers=workers)

    run(2)()  # warm-up
    capacity = parallel_capacity(2_000_000 if quick else 10_000_000)
    # Best of five, so that one hiccup of the machine does not decide.
    (t1, r1), (t2, r2), (td, rd) = interleaved([run(1), run(2), run(None)], 2 if quick else 5)
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    run(2)()
    busy = (time.process_time() - start_cpu) / (time.perf_counter() - start_wall)
    same = all(np.array_equal(a.x, c.x) and np.array_equal(a.x, d.x) for a, c, d in zip(r1, r2, rd, strict=True))
    alone = bc.calibrate_accelerometer(batch[0], seed=seeds[0])
    same = same and np.array_equal(alone.x, r1[0].x)
    speedup = t1 / t2
    row(
        f"calibrate_many b={b}: workers=2 vs workers=1",
        fmt_time(t2),
        f"workers=1 {fmt_time(t1)}",
        f"{speedup:.2f}x",
        ">= 1.7x on 2 cores" if cores >= 2 else "(1 core: none)",
        speedup >= 1.7 if cores >= 2 else None,
    )
    row("  workers=None (default) vs workers=1", fmt_time(td), "", f"{t1 / td:.2f}x", "")
    row(
        "  the machine now: 2 busy processes vs 1 (throughput)",
        f"{capacity:.2f}x",
        "",
        f"CPU/wall with workers=2: {busy:.2f}",
        "2x on an idle 2-core machine",
    )
    row("  results identical (workers 1, 2, default, and alone)", "yes" if same else "NO", "", "", "identical", same)

    sizes = [10, 20, 40] if quick else [100, 200, 400]
    rss, py_peak = [], []
    for size in sizes:
        done = subprocess.run(
            [sys.executable, "-c", _MEMORY_CHILD, str(size)], capture_output=True, text=True, timeout=1800
        )
        if done.returncode != 0:
            row("calibrate_many memory", f"failed: {done.stderr.strip().splitlines()[-1:]}")
            return
        out = json.loads(done.stdout.strip().splitlines()[-1])
        rss.append(max(out["rss_kib"], 1))
        py_peak.append(out["py_peak"])
    per_set = [p / s / 1024 for p, s in zip(py_peak, sizes, strict=True)]
    s_py = slope(sizes, py_peak)
    row(
        f"calibrate_many memory, Python side (tracemalloc peak), b={sizes}",
        " / ".join(f"{p / 2**20:.2f}" for p in py_peak) + " MiB",
        f"{np.mean(per_set):.1f} KiB per data set",
        f"slope {s_py:.2f}",
        "linear (slope ~1)",
        0.8 <= s_py <= 1.2,
    )
    s_rss = slope(sizes, rss)
    per_set_rss = np.polyfit(sizes, rss, 1)[0]
    resolved = max(rss) >= 4096  # below a few MiB, allocator retention (worker arenas) blurs it
    row(
        f"  process resident-set growth, b={sizes}",
        " / ".join(f"{r / 1024:.1f}" for r in rss) + " MiB",
        f"{per_set_rss:.1f} KiB per data set",
        f"slope {s_rss:.2f}" if resolved else "below resolution",
        "linear (slope ~1)",
        (0.8 <= s_rss <= 1.2) if resolved else None,
    )


def growth_row(what: str, unit: str, sizes: list[int], times: list[float]) -> None:
    """One growth row: the times, the fitted t = a + b size, the log-log slope."""
    s = slope(sizes, times)
    fixed, per_unit, dev = affine(sizes, times)
    row(
        what,
        " / ".join(fmt_time(t) for t in times),
        f"t = {fmt_time(max(fixed, 0.0))} + {fmt_time(per_unit)}/{unit}",
        f"log-log slope {s:.2f}; off the line by <= {100 * dev:.0f} %",
        "at most linear (slope <= 1.1)",
        s <= 1.1,
    )


def bench_growth(quick: bool) -> None:
    """Time per calibration against positions and against the iteration budget."""
    print("cost growth", flush=True)
    repeats = 2 if quick else 3
    datasets = [paper_data(seed=13, n_repeat=r) for r in ([1, 4, 16] if quick else [1, 10, 100])]
    times = [best_of(lambda raw=raw: bc.calibrate_accelerometer(raw, seed=2), repeats)[0] for raw in datasets]
    sizes = [raw.shape[0] for raw in datasets]
    growth_row(f"default calibration time vs positions n={sizes}", "position", sizes, times)
    raw = paper_data(seed=13)
    iters = [25, 50, 100] if quick else [100, 200, 400, 800]
    optimizers = [bc.Bsas(**{**bc.PAPER_BSAS_SETTINGS, "max_iter": k}) for k in iters]
    times = [
        best_of(lambda o=o: bc.calibrate_accelerometer(raw, optimizer=o, polish=False, seed=2), repeats)[0]
        for o in optimizers
    ]
    growth_row(f"joint BSAS search time vs max_iter={iters} (no polish)", "iteration", iters, times)


# ---------------------------------------------------------------------------------------------


def machine_line() -> str:
    cores = os.cpu_count()
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = cores
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        load = "load average unknown"
    return (
        f"machine: {cores} logical cores ({usable} usable), {model}; {load}; "
        f"Python {platform.python_version()}, numpy {np.__version__}, beetlecal {getattr(bc, '__version__', '?')}"
    )


def print_table() -> None:
    headers = ("what", "ours", "peer", "ratio", "target", "met")
    cells = [
        (r.what, r.ours, r.peer, r.ratio, r.target, "" if r.met is None else ("yes" if r.met else "NO")) for r in ROWS
    ]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(headers)]
    line = " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    print()
    print(line)
    print("-+-".join("-" * w for w in widths))
    for c in cells:
        print(" | ".join(v.ljust(w) for v, w in zip(c, widths, strict=True)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small version (a few seconds), for CI")
    native = parser.add_mutually_exclusive_group()
    native.add_argument(
        "--native",
        dest="native",
        action="store_const",
        const="run",
        default="auto",
        help="always run the criterion benchmark benches/cost (cargo bench; also with --quick)",
    )
    native.add_argument(
        "--no-native", dest="native", action="store_const", const="skip", help="skip the criterion benchmark"
    )
    parser.add_argument(
        "--only",
        nargs="*",
        default=None,
        choices=["native", "paper", "scipy", "python", "many", "growth"],
        help="run only these sections",
    )
    args = parser.parse_args(argv)
    header = machine_line()
    print(header, flush=True)
    sections = [
        ("native", lambda: bench_native(args.quick, args.native)),
        ("paper", lambda: bench_paper(args.quick)),
        ("scipy", lambda: bench_scipy(args.quick)),
        ("python", lambda: bench_python_objective(args.quick)),
        ("many", lambda: bench_many(args.quick)),
        ("growth", lambda: bench_growth(args.quick)),
    ]
    start = time.perf_counter()
    for name, fn in sections:
        if args.only is None or name in args.only:
            fn()
    print_table()
    print()
    print(header)
    for text in NOTES:
        print(f"- {text}")
    print(
        f"({'quick' if args.quick else 'full'} run, {time.perf_counter() - start:.1f} s; timings are the best "
        f"of several runs; 'met' is informative only: this script never fails on a number)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
