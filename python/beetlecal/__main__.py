"""Command line: ``python -m beetlecal demo | calibrate LOG | apply CAL LOG | validate CAL [LOG]``."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
import time
from typing import Optional, Sequence

import numpy as np

from . import (PAPER_TRUE_PARAMS, AccelCalibration, AccelParams, Bsas, calibrate_accelerometer, observability,
               STANDARD_GRAVITY, positions, simulate_static)
from .params import INVARIANT_NAMES
from .paper.experiments import aged_preset


def _demo(args: argparse.Namespace) -> None:
    truth = PAPER_TRUE_PARAMS
    directions = positions(45.0)
    raw = simulate_static(truth, directions, noise=args.noise, seed=args.seed)
    preset = aged_preset(truth)
    crlb = observability(truth, directions, noise=args.noise)
    print(f"beetlecal demo: the paper's sensor (Table 1), 24 positions (Sec. 3.3), noise {args.noise:g} g per axis, "
          f"seed {args.seed}")
    print("preset: the truth drifted as an aged manufacturer's table (beetlecal.experiments.aged_preset)\n")
    runs = {
        "default (joint BSAS + least squares, L2)": dict(),
        "paper protocol (staged BSAS, L1, Table 2)": dict(procedure="staged", loss="l1", optimizer=Bsas(), polish=False),
    }
    fits = {}
    for label, kwargs in runs.items():
        start = time.perf_counter()
        fits[label] = calibrate_accelerometer(raw, preset=preset, seed=args.seed, noise=args.noise, **kwargs)
        print(f"{label}: {time.perf_counter() - start:.3f} s, cost {fits[label].cost:.4g} ({fits[label].loss}), "
              f"{fits[label].nfev} evaluations")
    default, paper = fits.values()
    print("\nParameters (gauge 'preset': the antisymmetric misalignment parts are held at the preset):")
    print(f"  {'name':<6} {'truth':>14} {'default':>14} {'+- std':>9} {'paper':>14}")
    for i, name in enumerate(AccelParams.NAMES):
        std = default.std[i]
        print(f"  {name:<6} {truth.to_array()[i]:>14.8g} {default.x[i]:>14.8g} {std:>9.2e} {paper.x[i]:>14.8g}")
    print("\nWhat the data can see: the 12 rotation invariants, error / Cramer-Rao std:")
    true_inv = truth.invariants()
    bound = np.array([crlb.crlb_invariants[n] for n in INVARIANT_NAMES])
    print(f"  {'invariant':<8} {'default':>9} {'paper':>9}")
    for k, name in enumerate(INVARIANT_NAMES):
        print(f"  {name:<8} {(default.invariants[k] - true_inv[k]) / bound[k]:>9.2f} "
              f"{(paper.invariants[k] - true_inv[k]) / bound[k]:>9.2f}")


def _columns(text: Optional[str]) -> Optional[list]:
    """--columns "ax,ay,az" or "1,2,3" (0-based indices)."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    return [int(p) if p.lstrip("-").isdigit() else p for p in parts]


def _load(args: argparse.Namespace, path: str):  # -> LogData
    from .logs import load_log

    time_column = args.time_column
    if time_column is not None and time_column.lstrip("-").isdigit():
        time_column = int(time_column)
    elif time_column == "none":
        time_column = None
    elif time_column is None:
        time_column = "auto"
    return load_log(path, columns=_columns(args.columns), delimiter=args.delimiter, time_column=time_column,
                    time_unit=args.time_unit, rate_hz=args.rate, unit=args.unit, bad_rows=args.bad_rows)


def _detect_options(args: argparse.Namespace) -> dict:
    options = {"window_s": args.window, "threshold": args.threshold, "min_duration_s": args.min_duration,
               "init_s": args.init}
    return {k: v for k, v in options.items() if v is not None}


def _calibrate(args: argparse.Namespace) -> None:
    from .calibrate import calibrate_from_log

    log = _load(args, args.log)
    cal = calibrate_from_log(log, log.rate_hz, g=args.g, model=args.model, seed=args.seed,
                             detect=_detect_options(args))
    if args.out:  # first: a reader that goes away (| head) must not lose the calibration
        cal.to_json(args.out)
    iv = cal.intervals
    print(f"{args.log}: {log.samples.shape[0]} samples at {log.rate_hz:.4g} Hz, data in {log.unit}")
    for note in log.notes:
        print(f"  {note}")
    print(f"static intervals: {len(iv)} ({iv.orientations} distinct orientations, {iv.dropped} too short dropped); "
          f"threshold {iv.threshold:.4g} {log.unit}^2 ({iv.threshold_source.splitlines()[0] if iv.threshold_source else ''})")
    print(cal)
    rms = float(np.sqrt(np.mean(cal.residuals**2)))
    print(f"residual RMS of |a| - g on the static intervals: {rms:.5g} m/s^2 (data in {cal.input_unit})")
    if args.out:
        print(f"wrote {args.out}")


def _apply(args: argparse.Namespace) -> None:
    from .logs.timebase import SECONDS_PER

    cal = AccelCalibration.from_json(args.calibration)
    log = _load(args, args.log)
    force = cal.apply(log)
    out = args.out or "-"
    if log.time is None:
        header, table, fmt = "ax,ay,az", force, "%.9g"
    else:
        unit = log.time_unit or "s"
        stamps = log.time / SECONDS_PER[unit]  # back in the input's time unit
        header, table = f"t_{unit},ax,ay,az", np.column_stack([stamps, force])
        fmt = ["%.17g", "%.9g", "%.9g", "%.9g"]
    target = sys.stdout if out == "-" else out
    np.savetxt(target, table, delimiter=",", header=header, comments="", fmt=fmt)
    if out != "-":
        print(f"wrote {out}: {force.shape[0]} calibrated samples (m/s^2)")


def _validate(args: argparse.Namespace) -> None:
    from .validation import validate

    cal = AccelCalibration.from_json(args.calibration)
    report = validate(cal, _load(args, args.log), loo=args.loo, detect=_detect_options(args))
    print(report)


def _log_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rate", type=float, default=None, help="sample rate in Hz (default: from the time column)")
    p.add_argument("--columns", default=None, help="the three acceleration columns, names or 0-based indices: ax,ay,az")
    p.add_argument("--time-column", default=None, help="time column name or index, or 'none' (default: by name)")
    p.add_argument("--time-unit", default=None, choices=("s", "ms", "us", "ns"),
                   help="unit of the time column (default: from its name, else from the data)")
    p.add_argument("--unit", default=None, choices=("m/s^2", "g", "mg", "counts"),
                   help="unit of the acceleration data (default: from the names, else its magnitude)")
    p.add_argument("--delimiter", default=None, help="field separator (default: sniffed)")
    p.add_argument("--bad-rows", default="raise", choices=("raise", "skip"),
                   help="rows with another field count: refuse (default) or skip with a warning")
    p.add_argument("--window", type=float, default=None, help="static detection: moving window, s")
    p.add_argument("--threshold", type=float, default=None, help="static detection: moving-variance threshold")
    p.add_argument("--min-duration", type=float, default=None, help="static detection: shortest interval, s")
    p.add_argument("--init", type=float, default=None, help="static detection: length of the still start, s")


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="python -m beetlecal", description=__doc__)
    parser.add_argument("--version", action="version", version=f"beetlecal {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="calibrate the paper's simulated sensor with the default and the paper's protocol")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--noise", type=float, default=10e-6, help="white noise per axis, units of g (default 1e-5)")
    demo.set_defaults(run=_demo)
    cal = sub.add_parser("calibrate", help="calibrate from a raw log (static intervals found automatically)")
    cal.add_argument("log")
    _log_options(cal)
    cal.add_argument("--g", type=float, default=STANDARD_GRAVITY, help="local gravity, m/s^2")
    cal.add_argument("--model", type=int, default=15, choices=(6, 9, 15))
    cal.add_argument("--out", default=None, help="write the calibration JSON here")
    cal.add_argument("--seed", type=int, default=0)
    cal.set_defaults(run=_calibrate)
    app = sub.add_parser("apply", help="apply a calibration JSON to a raw log (time kept in its unit)")
    app.add_argument("calibration")
    app.add_argument("log")
    _log_options(app)
    app.add_argument("--out", default=None, help="CSV to write (default: standard output)")
    app.set_defaults(run=_apply)
    val = sub.add_parser("validate", help="residuals of a calibration on a second log, or leave-one-interval-out")
    val.add_argument("calibration")
    val.add_argument("log", help="a second recording, or with --loo the recording it was fitted on")
    val.add_argument("--loo", action="store_true", help="leave-one-interval-out on the log's intervals")
    _log_options(val)
    val.set_defaults(run=_validate)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    print(f"beetlecal: warning: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = _one_line_warning
            args.run(args)
    except BrokenPipeError:
        # The reader went away (``| head``): end quietly with the shell's convention, 128 + SIGPIPE.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except (ValueError, OSError, TypeError, ImportError) as exc:
        print(f"beetlecal {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"beetlecal {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
