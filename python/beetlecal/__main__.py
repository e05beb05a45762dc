"""Command line: ``python -m beetlecal demo | calibrate LOG [--gyro GYROLOG] | imu LOG --gyro GYROLOG |
apply CAL LOG [--gyro GYROLOG] | noise LOG | validate CAL [LOG] | magnetometer LOG``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import (
    PAPER_TRUE_PARAMS,
    STANDARD_GRAVITY,
    AccelCalibration,
    AccelParams,
    Bsas,
    Observability,
    _core,
    calibrate_accelerometer,
    observability,
    positions,
    simulate_static,
)
from .logs.io import DATA_UNITS, RATE_UNITS
from .logs.text import BAD_ROWS
from .paper.experiments import aged_preset
from .params import INVARIANT_NAMES, SYMMETRIC_NAMES

#: The demo's two fits: the package's default, and the paper's procedure (Sec. 3.4, Table 2) rerun here
#: on the same data (not the paper's published numbers, which came from other noise draws).
_DEMO_RUNS: dict[str, dict[str, Any]] = {
    "default (joint BSAS + least squares, L2)": dict(),
    "paper's procedure rerun (staged BSAS, L1, Table 2)": dict(
        procedure="staged", loss="l1", optimizer=Bsas(), polish=False
    ),
}
_RERUN = "paper rerun"


def _demo(args: argparse.Namespace) -> None:
    truth = PAPER_TRUE_PARAMS
    directions = positions(45.0)
    raw = simulate_static(truth, directions, noise=args.noise, seed=args.seed)
    print(
        f"beetlecal demo: the paper's sensor (Table 1), 24 positions (Sec. 3.3), noise {args.noise:g} g per axis, "
        f"seed {args.seed}"
    )
    print("preset: the truth drifted as an aged manufacturer's table (beetlecal.experiments.aged_preset)")
    print(f"'{_RERUN}': the paper's procedure run again here on the same data, not its published numbers\n")
    fits = {}
    for label, kwargs in _DEMO_RUNS.items():
        start = time.perf_counter()
        fits[label] = calibrate_accelerometer(
            raw, preset=aged_preset(truth), seed=args.seed, noise=args.noise, **kwargs
        )
        print(
            f"{label}: {time.perf_counter() - start:.3f} s, cost {fits[label].cost:.4g} ({fits[label].loss}), "
            f"{fits[label].nfev} evaluations"
        )
    default, rerun = fits.values()
    _print_parameters(truth, default, rerun)
    _print_invariants(truth, default, rerun, observability(truth, directions, noise=args.noise))


def _print_parameters(truth: AccelParams, default: AccelCalibration, rerun: AccelCalibration) -> None:
    """Truth, both estimates and the default's error: the misalignment terms one by one carry no
    error (their antisymmetric parts are the gauge's, held at the preset); their sums do."""
    print("\nParameters (gauge 'preset': the antisymmetric misalignment parts are held at the preset, so a term")
    print("alone is not an estimate of the truth's term; the observable sums below are):")
    print(f"  {'name':<11} {'truth':>14} {'default':>14} {'+- std':>9} {_RERUN:>14}")
    for i, name in enumerate(AccelParams.NAMES):
        std = "(gauge)" if i in range(6, 12) else f"{default.std[i]:.2e}"
        print(f"  {name:<11} {truth.to_array()[i]:>14.8g} {default.x[i]:>14.8g} {std:>9} {rerun.x[i]:>14.8g}")
    sums = zip(
        SYMMETRIC_NAMES,
        truth.symmetric_misalignment,
        default.params.symmetric_misalignment,
        default.std_symmetric,
        rerun.params.symmetric_misalignment,
        strict=False,
    )
    for name, t, d, s, r in sums:
        print(f"  {name:<11} {t:>14.8g} {d:>14.8g} {s:>9.2e} {r:>14.8g}")


def _print_invariants(
    truth: AccelParams, default: AccelCalibration, rerun: AccelCalibration, crlb: Observability
) -> None:
    print("\nWhat the data can see: the 12 rotation invariants, error / Cramer-Rao std:")
    true_inv = truth.invariants()
    bound = np.array([crlb.crlb_invariants[n] for n in INVARIANT_NAMES])
    print(f"  {'invariant':<8} {'default':>9} {_RERUN:>12}")
    for k, name in enumerate(INVARIANT_NAMES):
        print(
            f"  {name:<8} {(default.invariants[k] - true_inv[k]) / bound[k]:>9.2f} "
            f"{(rerun.invariants[k] - true_inv[k]) / bound[k]:>12.2f}"
        )


def _columns(text: str | None) -> list | None:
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
    return load_log(
        path,
        columns=_columns(args.columns),
        delimiter=args.delimiter,
        time_column=time_column,
        time_unit=args.time_unit,
        rate_hz=args.rate,
        unit=args.unit,
        bad_rows=args.bad_rows,
    )


def _squared(unit: str) -> str:
    """The square of a unit as written: g^2, counts^2, (m/s^2)^2."""
    return f"({unit})^2" if any(c in unit for c in "/^ ") else f"{unit}^2"


def _detect_options(args: argparse.Namespace) -> dict:
    options = {
        "window_s": args.window,
        "threshold": args.threshold,
        "min_duration_s": args.min_duration,
        "init_s": args.init,
        "trim_drift": False if args.no_drift_trim else None,
    }
    return {k: v for k, v in options.items() if v is not None}


def _calibrate(args: argparse.Namespace) -> None:
    from .calibrate import calibrate_from_log

    if args.gyro:
        if args.robust is not None:
            raise ValueError(
                f"--robust: got {args.robust!r} with --gyro, expected it without --gyro (accelerometer only)"
            )
        _imu(args)
        return
    log = _load(args, args.log)
    robust = {} if args.robust is None else {"robust": args.robust, "robust_scale": args.robust_scale}
    cal = calibrate_from_log(
        log, log.rate_hz, g=args.g, model=args.model, seed=args.seed, detect=_detect_options(args), **robust
    )
    if args.out:  # first: a reader that goes away (| head) must not lose the calibration
        cal.to_json(args.out)
    iv = cal.intervals
    assert iv is not None  # a calibration from a log has them
    print(f"{args.log}: {len(log)} samples at {log.rate_hz:.4g} Hz, data in {log.unit}")
    for note in log.notes:
        print(f"  {note}")
    print(
        f"static intervals: {len(iv)} ({iv.orientations} distinct orientations, {iv.dropped} too short dropped); "
        f"threshold {iv.threshold:.4g} {_squared(log.unit)} "
        f"({iv.threshold_source.splitlines()[0] if iv.threshold_source else ''})"
    )
    print(cal)
    rms = float(np.sqrt(np.mean(cal.residuals**2)))
    print(f"residual RMS of |a| - g on the static intervals: {rms:.5g} m/s^2 (data in {cal.input_unit})")
    if args.out:
        print(f"wrote {args.out}")


def _imu(args: argparse.Namespace) -> None:
    """Both sensors: the accelerometer from the static intervals of LOG, the gyroscope of GYROLOG on
    the turns between them."""
    from .imu import calibrate_imu
    from .logs import load_log

    acc, gyro = load_log(args.log, rate_hz=args.rate), load_log(args.gyro, rate_hz=args.rate, gyro_unit=args.gyro_unit)
    cal = calibrate_imu(
        acc, gyro, g=args.g, accel_model=args.model, gyro_model=args.gyro_model, bias=args.bias, seed=args.seed
    )
    iv = cal.accel.intervals
    assert iv is not None  # a calibration from a log has them
    print(f"{args.log}: {len(acc)} accelerometer samples, {args.gyro}: {len(gyro)} gyro samples")
    print(f"static intervals: {len(iv)} ({iv.orientations} distinct orientations)")
    print(cal.accel)
    print(cal.gyro)
    if args.out:
        cal.to_json(args.out)
        print(f"wrote {args.out}")
    if args.imu_tk_out:
        cal.gyro.to_imu_tk(args.imu_tk_out)
        print(f"wrote {args.imu_tk_out} (imu_tk's gyroscope .calib)")


def _apply(args: argparse.Namespace) -> None:
    if args.gyro:
        _apply_imu(args)
        return
    cal = AccelCalibration.from_json(args.calibration)
    log = _load(args, args.log)
    _write_calibrated(args.out, log, [cal.apply(log)], ["ax", "ay", "az"], "m/s^2")


def _write_calibrated(out: str | None, log: Any, blocks: list[np.ndarray], names: list[str], units: str) -> None:
    """CSV of calibrated columns, after the log's time column written back in its own unit."""
    from .logs.timebase import SECONDS_PER

    table = np.column_stack(blocks)
    fmt = ["%.9g"] * table.shape[1]
    if log.time is not None:
        unit = log.time_unit or "s"
        stamps = log.time / SECONDS_PER[unit]  # back in the input's time unit
        names, table, fmt = [f"t_{unit}", *names], np.column_stack([stamps, table]), ["%.17g", *fmt]
    target = out or "-"
    np.savetxt(
        sys.stdout if target == "-" else target, table, delimiter=",", header=",".join(names), comments="", fmt=fmt
    )
    if target != "-":
        print(f"wrote {target}: {table.shape[0]} calibrated samples ({units})")


def _apply_imu(args: argparse.Namespace) -> None:
    """Both sensors of an ImuCalibration JSON on an accelerometer and a gyro log sampled together."""
    from .imu import ImuCalibration
    from .logs import load_log

    cal = ImuCalibration.from_json(args.calibration)
    acc, gyro = _load(args, args.log), load_log(args.gyro, rate_hz=args.rate, gyro_unit=args.gyro_unit)
    if len(acc) != len(gyro):
        raise ValueError(
            f"gyro: got {len(gyro)} samples for {len(acc)} accelerometer samples, expected a log "
            "sampled with the accelerometer's"
        )
    force, omega = cal.apply(acc, gyro)
    _write_calibrated(args.out, acc, [force, omega], ["ax", "ay", "az", "wx", "wy", "wz"], "m/s^2, rad/s")


def _imu_arguments(parser: argparse.ArgumentParser, gyro_required: bool) -> None:
    parser.add_argument(
        "--gyro",
        required=gyro_required,
        default=None,
        help="the gyroscope log of the same recording (t wx wy wz): calibrate both sensors",
    )
    parser.add_argument("--gyro-model", type=int, default=12, choices=(12, 21))
    parser.add_argument(
        "--bias",
        default="still",
        choices=("still", "intervals", "fit"),
        help="gyro bias: mean of the still start, of every static interval, or fitted",
    )
    parser.add_argument("--imu-tk-out", default=None, help="also write the gyro calibration as imu_tk's .calib")
    _gyro_unit_option(parser)


def _gyro_unit_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gyro-unit",
        default=None,
        choices=tuple(RATE_UNITS),
        help="unit of the raw gyro data (default: the column names', else counts if whole numbers, else rad/s)",
    )


def _calibration_for_noise(path: str | None) -> tuple[AccelCalibration | None, Any]:
    """(accelerometer calibration, ImuCalibration or None) from an AccelCalibration or ImuCalibration JSON."""
    if path is None:
        return None, None
    from ._calibration_schema import read_source
    from .imu import _FORMAT as IMU_FORMAT
    from .imu import ImuCalibration

    text = read_source(path)  # read once: the format field says which class it is
    if json.loads(text).get("format") == IMU_FORMAT:
        imu = ImuCalibration.from_json(text)
        return imu.accel, imu
    return AccelCalibration.from_json(text), None


def _accel_in_si(log: Any, cal: AccelCalibration | None) -> tuple[np.ndarray, str]:
    """The accelerometer samples in m/s^2 and what was done to them: a calibration applied, a unit
    scaled, or (counts without a calibration) the samples as they are, which the caller must not
    express in datasheet units."""
    if cal is not None:
        return cal.apply(log), f"calibrated by the given calibration (input unit {cal.input_unit})"
    samples, gravity = log.sensor("acc"), DATA_UNITS.get(log.unit)
    if gravity is None:
        return samples, f"in {log.unit} ({log.unit_source})"
    return samples * (STANDARD_GRAVITY / gravity), f"in {log.unit} ({log.unit_source}), as m/s^2"


def _gyro_series(args: argparse.Namespace, acc: Any, imu: Any) -> tuple[np.ndarray, float, Any, str, bool, Any] | None:
    """(rates, rate, time, what was done, whether in rad/s, the log) of --gyro GYROLOG, else of the log's own
    gyro columns; whole-numbered raw data with no --gyro-unit are taken as counts."""
    from ._checks import _is_whole
    from .logs import load_log

    gyro_log = load_log(args.gyro, rate_hz=args.rate, gyro_unit=args.gyro_unit) if args.gyro else None
    raw = acc.gyro if gyro_log is None else (gyro_log.samples if gyro_log.gyro is None else gyro_log.gyro)
    if raw is None:
        return None
    src = gyro_log if gyro_log is not None else acc
    if imu is not None:
        if gyro_log is not None and len(gyro_log) != len(acc):
            raise ValueError(
                f"gyro: got {len(gyro_log)} samples for {len(acc)} accelerometer samples, expected a log "
                "sampled with the accelerometer's (the calibration's g-sensitivity needs both)"
            )
        return imu.apply(acc, raw)[1], src.rate_hz, src.time, "calibrated by the given calibration", True, src
    raw = np.asarray(raw, dtype=np.float64)
    unit, how = args.gyro_unit, "given"
    if unit is None and src.gyro_unit is not None:
        unit, how = src.gyro_unit, "from the column names"
    if unit is None:
        unit, how = ("counts", "whole numbers") if _is_whole(raw) else ("rad/s", "assumed")
    scale = RATE_UNITS[unit]
    if scale is None:
        return raw, src.rate_hz, src.time, f"in counts ({how})", False, src
    return raw * scale, src.rate_hz, src.time, f"in {unit} ({how}), as rad/s", True, src


def _noise(args: argparse.Namespace) -> None:
    from .noise import allan_deviation, noise_parameters

    acc_cal, imu = _calibration_for_noise(args.calibration)
    acc = _load(args, args.log)
    series = {}
    if acc.samples is not None or acc.gyro is None or acc_cal is not None:  # else a gyroscope-only log
        force, acc_how = _accel_in_si(acc, acc_cal)
        physical = acc_cal is not None or DATA_UNITS.get(acc.unit) is not None
        series["accelerometer"] = (force, acc.rate_hz, acc.time, acc_how, physical, acc)
    gyro = _gyro_series(args, acc, imu)
    if gyro is not None:
        series["gyroscope"] = gyro
    if args.yaml and "accelerometer" not in series:
        raise ValueError(
            f"--yaml: Kalibr's imu.yaml holds the accelerometer's and the gyroscope's noise, got {args.log!r} "
            "with the gyroscope only; expected the accelerometer's log, with the gyroscope's in it or as --gyro GYROLOG"
        )
    _refuse_counts_in_yaml(args.yaml, series)
    params = {}
    for sensor, (data, rate, t, how, si, log) in series.items():
        _warn_if_moving(sensor, data, rate)
        dev = allan_deviation(data, rate, t=t, resample=True)
        params[sensor] = noise_parameters(dev)
        print(
            f"{sensor} {log.path}: {len(data)} samples at {rate:.6g} Hz ({len(data) / rate:.4g} s), {how}, "
            f"{len(dev.taus)} octave taus"
        )
        print(params[sensor])
        if si:
            for key, values in params[sensor].datasheet(sensor).items():
                print(f"  {key}: " + ", ".join(f"{v:.4g}" for v in values))
        else:
            print("  (no datasheet units for counts: pass --calibration CAL.json, or the data's unit)")
        if args.plot:
            # the accelerometer's column names; a gyroscope's axes are labelled x, y, z
            _plot_noise(
                args.plot, dev, params[sensor], sensor, len(series), log.columns if sensor == "accelerometer" else None
            )
    if args.yaml:
        gyro_params = params.get("gyroscope")
        params["accelerometer"].to_kalibr_yaml(
            gyroscope=None if gyro_params is None else (0, 1, 2), gyroscope_params=gyro_params, path=args.yaml
        )
        print(f"wrote {args.yaml}")


#: A 1 s window of a still log varies about as much as any other (its variance, about a
#: hundred samples' worth, spreads by tens of per cent); this many times the median is motion.
STILL_WINDOW_RATIO = 10.0
#: The share of such windows above which a log is called moving (a bump or two passes).
STILL_MOVING_SHARE = 0.01


def _warn_if_moving(sensor: str, data: np.ndarray, rate: float) -> None:
    """Warn when the log is not still: its noise terms would be the motion's, not the sensor's."""
    from ._checks import _is_whole
    from .logs.static import QUANTUM_VARIANCE, moving_variance

    if data.shape[0] < 2 * max(2, round(rate)):  # under two windows there is no median to compare with
        return
    mvar = moving_variance(data[:, :3], rate, window_s=1.0)
    floor = 3.0 * QUANTUM_VARIANCE if _is_whole(data) else 0.0  # one count's quantisation per axis
    typical = max(float(np.median(mvar)), floor)
    share = float(np.mean(mvar > STILL_WINDOW_RATIO * typical)) if typical > 0 else 0.0
    if share > STILL_MOVING_SHARE:
        warnings.warn(
            f"{sensor}: {share:.0%} of the log's 1 s windows vary more than {STILL_WINDOW_RATIO:g} times the "
            "median window: the log is not still (a motion, bumps, a hand on it), and its noise terms include "
            "that; record the sensor resting untouched, for hours to see its bias instability",
            UserWarning,
            stacklevel=2,
        )


def _refuse_counts_in_yaml(yaml: str | None, series: dict[str, tuple]) -> None:
    """Kalibr's densities are in SI units: a sensor still in counts cannot be written there."""
    for sensor, (_, _, _, how, si, _) in series.items():
        if yaml and not si:
            raise ValueError(
                f"--yaml: the {sensor} data are {how}, expected SI units for Kalibr's imu.yaml; pass "
                "--calibration CAL.json (a beetlecal calibration of this sensor), or the data's unit "
                "(--unit, --gyro-unit)"
            )


def _plot_noise(path: str, dev: Any, params: Any, sensor: str, sensors: int, names: Any) -> None:
    from . import plot

    stem, dot, ext = path.rpartition(".")
    out = path if sensors == 1 else (f"{stem}_{sensor}.{ext}" if dot else f"{path}_{sensor}")
    plot.allan(dev, params, sensors={sensor: (0, 1, 2)}, names=names).savefig(out, dpi=120)
    print(f"wrote {out}")


def _validate(args: argparse.Namespace) -> None:
    from .validation import validate

    cal = AccelCalibration.from_json(args.calibration)
    report = validate(cal, _load(args, args.log), loo=args.loo, detect=_detect_options(args))
    print(report)


def _read_mag_log(args: argparse.Namespace, columns: list | None):  # -> LogData
    from .logs import load_log

    def read(rate: float | None):  # noqa: ANN202
        return load_log(
            args.log,
            columns=columns,
            delimiter=args.delimiter,
            rate_hz=rate,
            bad_rows=args.bad_rows,
            mag_unit=args.mag_unit,
        )

    try:
        return read(args.rate)
    except ValueError as exc:
        if args.rate is not None or not str(exc).startswith("rate_hz:"):
            raise
        return read(1.0)  # no time column: the magnetometer's fit needs no sample rate


def _mag_samples(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray | None, str | None, list[str]]:
    """(magnetometer samples, the accelerometer's of the same rows or None, their unit, what was
    read): from --columns, else the columns the log's header names for the magnetometer (a log
    without them is refused in one line naming the columns it has)."""
    from .logs.io import mag_unit

    if args.columns is not None:
        log = _read_mag_log(args, _columns(args.columns))
        unit, how = mag_unit(list(log.columns), args.mag_unit)
        return log.sensor("acc"), None, unit, [f"magnetometer {list(log.columns)} in {unit} ({how})"]
    log = _read_mag_log(args, None)
    notes = [n for n in log.notes if not n.startswith("acceleration")] if args.accel is None else list(log.notes)
    return log.sensor("mag"), log.samples, log.mag_unit, notes


def _magnetometer(args: argparse.Namespace) -> None:
    """Hard and soft iron of the magnetometer columns of LOG (tied to the accelerometer's frame with
    --accel and accelerometer columns in the same rows)."""
    from .magnetometer import calibrate_magnetometer

    mag, acc, unit, notes = _mag_samples(args)
    tie: dict[str, Any] = {}
    if args.accel is not None:
        if acc is None:
            raise ValueError(
                f"accel: got a calibration but {args.log!r} has no accelerometer columns (it has "
                f"{'; '.join(notes)}), expected acc_x/acc_y/acc_z columns in the same rows"
            )
        tie = {"accel": AccelCalibration.from_json(args.accel), "acc": acc}
    cal = calibrate_magnetometer(
        mag, field=args.field, model=args.model, loss=args.loss, balance=args.balance, unit=unit, **tie
    )
    if args.json:  # first: a reader that goes away (| head) must not lose the calibration
        cal.to_json(args.json)
    print(f"{args.log}: {len(mag)} magnetometer samples in {unit}, fitted in {cal.elapsed:.3g} s")
    for note in notes:
        print(f"  {note}")
    print(cal)
    if args.json:
        print(f"wrote {args.json}")


def _log_options(p: argparse.ArgumentParser) -> None:
    _read_options(p)
    p.add_argument("--window", type=float, default=None, help="static detection: moving window, s")
    p.add_argument("--threshold", type=float, default=None, help="static detection: moving-variance threshold")
    p.add_argument("--min-duration", type=float, default=None, help="static detection: shortest interval, s")
    p.add_argument("--init", type=float, default=None, help="static detection: length of the still start, s")
    p.add_argument(
        "--no-drift-trim",
        action="store_true",
        help="static detection: keep the ends of intervals whose mean drifts (the slow start of a turn)",
    )


def _read_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rate", type=float, default=None, help="sample rate in Hz (default: from the time column)")
    p.add_argument("--columns", default=None, help="the three acceleration columns, names or 0-based indices: ax,ay,az")
    p.add_argument("--time-column", default=None, help="time column name or index, or 'none' (default: by name)")
    p.add_argument(
        "--time-unit",
        default=None,
        choices=("s", "ms", "us", "ns"),
        help="unit of the time column (default: from its name, else from the data)",
    )
    p.add_argument(
        "--unit",
        default=None,
        choices=tuple(DATA_UNITS),
        help="unit of the acceleration data (default: from the names, else its magnitude)",
    )
    p.add_argument("--delimiter", default=None, help="field separator (default: sniffed)")
    p.add_argument(
        "--bad-rows",
        default="raise",
        choices=BAD_ROWS,
        help="rows with another field count: refuse (default) or skip with a warning",
    )


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="python -m beetlecal", description=__doc__)
    parser.add_argument("--version", action="version", version=f"beetlecal {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="calibrate the paper's simulated sensor with the default and the paper's procedure (rerun)"
    )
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
    cal.add_argument(
        "--robust",
        default=None,
        choices=_core.ROBUST_LOSSES,
        help="a robust loss that down-weights intervals far from the fit (they are flagged)",
    )
    cal.add_argument(
        "--robust-scale", type=float, default=None, help="its threshold in m/s^2 (default: 1.4826 MAD of the residuals)"
    )
    _imu_arguments(cal, gyro_required=False)
    cal.set_defaults(run=_calibrate)
    imu = sub.add_parser("imu", help="calibrate accelerometer and gyroscope: LOG and --gyro GYROLOG of one recording")
    imu.add_argument("log")
    imu.add_argument("--rate", type=float, default=None, help="sample rate in Hz (default: from the time column)")
    imu.add_argument("--g", type=float, default=STANDARD_GRAVITY, help="local gravity, m/s^2")
    imu.add_argument("--model", type=int, default=9, choices=(6, 9, 15), help="accelerometer model (default 9)")
    imu.add_argument("--out", default=None, help="write the ImuCalibration JSON here")
    imu.add_argument("--seed", type=int, default=0)
    _imu_arguments(imu, gyro_required=True)
    imu.set_defaults(run=_imu)
    app = sub.add_parser("apply", help="apply a calibration JSON to a raw log (time kept in its unit)")
    app.add_argument("calibration")
    app.add_argument("log")
    _log_options(app)
    app.add_argument("--out", default=None, help="CSV to write (default: standard output)")
    app.add_argument("--gyro", default=None, help="a gyro log sampled with LOG: apply an ImuCalibration to both")
    _gyro_unit_option(app)
    app.set_defaults(run=_apply)
    noise = sub.add_parser("noise", help="Allan deviation and IEEE 952 noise terms of a still log")
    noise.add_argument("log", help="a still log, read with load_log (its gyro columns too, when it has them)")
    _read_options(noise)
    noise.add_argument("--gyro", default=None, help="a gyroscope log of the same session, three columns")
    _gyro_unit_option(noise)
    noise.add_argument(
        "--calibration",
        default=None,
        help="an AccelCalibration or ImuCalibration JSON: characterise the calibrated data (counts logs need it)",
    )
    noise.add_argument("--yaml", default=None, help="write Kalibr's imu.yaml noise block here")
    noise.add_argument("--plot", default=None, help="write the Allan deviation figure here (e.g. adev.png)")
    noise.set_defaults(run=_noise)
    val = sub.add_parser("validate", help="residuals of a calibration on a second log, or leave-one-interval-out")
    val.add_argument("calibration")
    val.add_argument("log", help="a second recording, or with --loo the recording it was fitted on")
    val.add_argument("--loo", action="store_true", help="leave-one-interval-out on the log's intervals")
    _log_options(val)
    val.set_defaults(run=_validate)
    _magnetometer_parser(sub)
    return parser


def _magnetometer_parser(sub: Any) -> None:
    from .logs.io import MAG_UNITS
    from .magnetometer import MAG_MODELS

    mag = sub.add_parser("magnetometer", help="hard and soft iron from a log of the sensor waved around")
    mag.add_argument(
        "log",
        help="a log whose header names the magnetometer columns (mag_x (uT), mx, Magnetic field x (µT)...; "
        "accelerometer columns only with --accel), or --columns",
    )
    mag.add_argument("--field", type=float, default=None, help="local field magnitude (default: the unit sphere)")
    mag.add_argument("--model", default="ellipsoid", choices=MAG_MODELS)
    mag.add_argument("--loss", default="l2", choices=("l2", "huber", "cauchy"))
    mag.add_argument("--balance", action="store_true", help="weigh each coverage cell alike (pile-ups count once)")
    mag.add_argument("--accel", default=None, help="an accelerometer calibration JSON: tie the frames (dip angle)")
    mag.add_argument("--json", default=None, help="write the MagCalibration JSON here")
    mag.add_argument("--columns", default=None, help="the three magnetometer columns, names or 0-based indices")
    mag.add_argument("--rate", type=float, default=None, help="sample rate in Hz (not needed by the fit)")
    mag.add_argument("--delimiter", default=None, help="field separator (default: sniffed)")
    mag.add_argument("--bad-rows", default="raise", choices=BAD_ROWS)
    mag.add_argument(
        "--mag-unit",
        default=None,
        choices=tuple(MAG_UNITS),
        help="unit of the magnetometer data (default: from the column names, e.g. mag_x (uT), else counts)",
    )
    mag.set_defaults(run=_magnetometer)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    print(f"beetlecal: warning: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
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
