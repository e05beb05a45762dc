"""Command line: ``python -m beetlecal demo | calibrate LOG | apply CAL LOG | noise LOG``."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Optional, Sequence

import numpy as np

from . import (PAPER_TRUE_PARAMS, AccelCalibration, AccelParams, Bsas, calibrate_accelerometer, observability,
               STANDARD_GRAVITY, positions, simulate_static)
from ._params import INVARIANT_NAMES
from .experiments import aged_preset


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


def _calibrate(args: argparse.Namespace) -> None:
    from ._log import load_log
    from ._workflow import calibrate_from_log

    log = load_log(args.log, rate_hz=args.rate)
    cal = calibrate_from_log(log, log.rate_hz, g=args.g, model=args.model, seed=args.seed)
    iv = cal.intervals
    print(f"{args.log}: {log.samples.shape[0]} samples at {log.rate_hz:.4g} Hz")
    print(f"static intervals: {len(iv)} ({iv.orientations} distinct orientations, {iv.dropped} too short dropped); "
          f"threshold {iv.threshold:.4g} ({iv.threshold_source.splitlines()[0] if iv.threshold_source else ''})")
    print(cal)
    rms = float(np.sqrt(np.mean(cal.residuals**2)))
    print(f"residual RMS of |a| - g on the static intervals: {rms:.5g} m/s^2")
    if args.out:
        cal.to_json(args.out)
        print(f"wrote {args.out}")


def _apply(args: argparse.Namespace) -> None:
    from ._log import load_log

    cal = AccelCalibration.from_json(args.calibration)
    log = load_log(args.log, rate_hz=args.rate)
    force = cal.apply(log.samples)
    out = args.out or "-"
    header = "ax,ay,az" if log.time is None else "t,ax,ay,az"
    table = force if log.time is None else np.column_stack([log.time, force])
    target = sys.stdout if out == "-" else out
    np.savetxt(target, table, delimiter=",", header=header, comments="", fmt="%.9g")
    if out != "-":
        print(f"wrote {out}: {force.shape[0]} calibrated samples (m/s^2)")


def _noise(args: argparse.Namespace) -> None:
    from ._log import load_log
    from .noise import allan_deviation, noise_parameters

    logs = {"accelerometer": load_log(args.log, rate_hz=args.rate)}
    if args.gyro:
        logs["gyroscope"] = load_log(args.gyro, rate_hz=args.rate)
    params = {}
    for sensor, log in logs.items():
        dev = allan_deviation(log.samples, log.rate_hz, t=log.time, resample=True)
        params[sensor] = noise_parameters(dev)
        print(f"{sensor} {log.path}: {len(log)} samples at {log.rate_hz:.6g} Hz ({log.duration_s:.4g} s), "
              f"{len(dev.taus)} octave taus")
        print(params[sensor])
        for key, values in params[sensor].datasheet(sensor).items():
            print(f"  {key}: " + ", ".join(f"{v:.4g}" for v in values))
        if args.plot:
            from . import plot

            stem, dot, ext = args.plot.rpartition(".")
            out = args.plot if len(logs) == 1 else (f"{stem}_{sensor}.{ext}" if dot else f"{args.plot}_{sensor}")
            plot.allan(dev, params[sensor], sensors={sensor: (0, 1, 2)}, names=log.columns).savefig(out, dpi=120)
            print(f"wrote {out}")
    if args.yaml:
        gyro = params.get("gyroscope")
        params["accelerometer"].to_kalibr_yaml(gyroscope=None if gyro is None else (0, 1, 2), gyroscope_params=gyro,
                                               path=args.yaml)
        print(f"wrote {args.yaml}")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m beetlecal", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="calibrate the paper's simulated sensor with the default and the paper's protocol")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--noise", type=float, default=10e-6, help="white noise per axis, units of g (default 1e-5)")
    demo.set_defaults(run=_demo)
    cal = sub.add_parser("calibrate", help="calibrate from a raw log (static intervals found automatically)")
    cal.add_argument("log")
    cal.add_argument("--rate", type=float, default=None, help="sample rate in Hz (default: from the time column)")
    cal.add_argument("--g", type=float, default=STANDARD_GRAVITY, help="local gravity, m/s^2")
    cal.add_argument("--model", type=int, default=15, choices=(6, 9, 15))
    cal.add_argument("--out", default=None, help="write the calibration JSON here")
    cal.add_argument("--seed", type=int, default=0)
    cal.set_defaults(run=_calibrate)
    app = sub.add_parser("apply", help="apply a calibration JSON to a raw log")
    app.add_argument("calibration")
    app.add_argument("log")
    app.add_argument("--rate", type=float, default=None)
    app.add_argument("--out", default=None, help="CSV to write (default: standard output)")
    app.set_defaults(run=_apply)
    noise = sub.add_parser("noise", help="Allan deviation and IEEE 952 noise terms of a still log")
    noise.add_argument("log", help="accelerometer log (m/s^2), read with load_log")
    noise.add_argument("--gyro", default=None, help="gyroscope log (rad/s) of the same session, three columns")
    noise.add_argument("--rate", type=float, default=None, help="sample rate in Hz (default: from the time column)")
    noise.add_argument("--yaml", default=None, help="write Kalibr's imu.yaml noise block here")
    noise.add_argument("--plot", default=None, help="write the Allan deviation figure here (e.g. adev.png)")
    noise.set_defaults(run=_noise)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        args.run(args)
    except (ValueError, OSError, TypeError) as exc:
        print(f"beetlecal {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"beetlecal {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
