"""The boundary with the Rust core: one exception class per kind of core error, scipy's meaning
of ``success`` and of the L2 ``cost``, the constants that live only in the core, and the sizes
and counts that must be refused before anything is allocated (issues 13 and 19)."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import beetlecal as bc
from beetlecal import _core

G = bc.STANDARD_GRAVITY
P = bc.PAPER_TRUE_PARAMS
D24 = bc.positions(45)


@pytest.fixture(scope="module")
def raw() -> np.ndarray:
    return bc.simulate_static(P, D24, noise=1e-4, seed=1)


# --- one exception per kind of core error --------------------------------------------------


def test_the_exception_classes_are_exported_with_their_bases() -> None:
    assert issubclass(bc.InvalidArgumentError, bc.BeetlecalError)
    assert issubclass(bc.InvalidArgumentError, ValueError)
    assert issubclass(bc.NotConvergedError, bc.BeetlecalError) and issubclass(bc.NotConvergedError, RuntimeError)
    assert issubclass(bc.WorkerError, bc.BeetlecalError) and issubclass(bc.WorkerError, RuntimeError)
    assert issubclass(bc.OutOfMemoryError, bc.BeetlecalError) and issubclass(bc.OutOfMemoryError, MemoryError)
    for name in ("BeetlecalError", "InvalidArgumentError", "NotConvergedError", "OutOfMemoryError", "WorkerError"):
        assert name in bc.__all__ and getattr(bc, name).__module__ == "beetlecal"


def test_a_core_refusal_is_an_invalid_argument_error_naming_its_field(raw: np.ndarray) -> None:
    with pytest.raises(bc.InvalidArgumentError, match=r"^raw: got 5 positions") as info:
        bc.calibrate_accelerometer(raw[:5])
    assert info.value.field == "raw"
    with pytest.raises(bc.InvalidArgumentError) as info:
        _core.gauge_basis("bogus", [])
    assert info.value.field == "gauge"


def test_every_binding_raises_the_same_class_for_the_same_refusal(raw: np.ndarray) -> None:
    """calibrate and calibrate_many answered a bad data set with ValueError in one and
    RuntimeError in the other: now both raise InvalidArgumentError naming the field."""
    flat = np.tile(raw[:1], (24, 1))  # one orientation: every axis constant
    with pytest.raises(bc.InvalidArgumentError) as alone:
        bc.calibrate_accelerometer(flat, seed=1)
    with pytest.raises(bc.InvalidArgumentError, match=r"^data set 1: ") as batch:
        bc.calibrate_many(np.stack([raw, flat]), seed=1)
    assert alone.value.field == batch.value.field == "raw"
    from beetlecal.calibrate import _calibrate_batch

    kept = _calibrate_batch(np.stack([raw, flat]), [1, 2], None, None, {}, keep_going=True)
    assert isinstance(kept[0], bc.AccelCalibration)
    assert isinstance(kept[1], bc.InvalidArgumentError) and kept[1].field == "raw"


# --- success and status as scipy's ---------------------------------------------------------


def sphere(x: np.ndarray) -> float:
    return float(x @ x)


def test_the_iteration_budget_is_not_a_success() -> None:
    r = bc.Bsas(max_iter=5, seed=1).minimize(sphere, np.ones(3))
    assert (r.status, r.success) == (bc.Status.MAX_ITERATIONS, False)
    assert r.status == 1 and "max_iter" in r.message


def test_target_resolution_and_stop_iteration_are_successes() -> None:
    r = bc.Bsas(seed=1).minimize(sphere, np.ones(3), target=1e-2)
    assert (r.status, r.success) == (bc.Status.TARGET_REACHED, True)
    r = bc.Bas(max_iter=10**6, step_decay=0.5, antenna_decay=0.5, min_step=1e-3, min_antenna=1e-3, seed=1).minimize(
        sphere, np.ones(3)
    )
    assert (r.status, r.success) == (bc.Status.STEP_CONVERGED, True)

    def stop(progress: bc.OptimizeResult) -> None:
        raise StopIteration

    r = bc.Bsas(seed=1).minimize(sphere, np.ones(3), callback=stop)
    assert (r.status, r.success, r.nit) == (bc.Status.STOPPED, True, 1)


def test_the_status_codes_are_the_core_s() -> None:
    assert [(s.name, int(s)) for s in bc.Status] == [(name, code) for name, code, _, _ in _core.STATUSES]
    assert [success for _, _, success, _ in _core.STATUSES] == [s != bc.Status.MAX_ITERATIONS for s in bc.Status]


# --- a calibration's success as scipy's -----------------------------------------------------


def test_a_polished_calibration_is_a_success(raw: np.ndarray) -> None:
    for loss in ("l2", "l1"):
        cal = bc.calibrate_accelerometer(raw, loss=loss, seed=1)
        assert cal.success is True and "polished" in cal.message
    assert all(c.success for c in bc.calibrate_many(np.stack([raw, raw]), seeds=[1, 2]))


def test_a_search_that_only_used_its_budget_is_not_a_success(raw: np.ndarray) -> None:
    """success was True whatever happened: an unpolished search cut at max_iter=5 is not an optimum."""
    tiny = bc.Bsas(max_iter=5)
    cal = bc.calibrate_accelerometer(raw, polish=False, optimizer=tiny, seed=1)
    assert cal.success is False and "max_iter" in cal.message
    assert "success=False" in repr(cal)
    again = bc.AccelCalibration.from_json(cal.to_json())
    assert (again.success, again.message) == (False, cal.message)
    batch = bc.calibrate_many(np.stack([raw, raw]), seeds=[1, 2], polish=False, optimizer=tiny)
    assert [c.success for c in batch] == [False, False]


def test_a_callback_stop_before_the_polish_is_not_a_success(raw: np.ndarray) -> None:
    def stop(progress: object) -> None:
        raise StopIteration

    cal = bc.calibrate_accelerometer(raw, seed=1, callback=stop)
    assert cal.success is False and "StopIteration" in cal.message and cal.nit == 1


def test_gyro_and_magnetometer_results_say_whether_their_polish_converged() -> None:
    mag = bc.calibrate_magnetometer(bc.simulate_magnetometer(500, seed=0).mag, field=50.0)
    assert mag.success is True and mag.message == "converged"
    assert bc.MagCalibration.from_json(mag.to_json()).success is True
    acc = bc.AccelParams([1000.0, 1010.0, 990.0], [0.05, -0.03, 0.02], [0.0] * 6)
    log = bc.simulate_imu_log(acc, bc.GyroParams(scale=[1e-3] * 3, bias=[12.0, -7.0, 3.0]), holds=10, seed=1)
    gyro = bc.calibrate_gyroscope(log.gyro, t=log.t, intervals=log.static_s, accel=log.directions)
    assert gyro.success is True and gyro.message.startswith("converged in ")
    saved = gyro.to_dict()
    assert saved["success"] is True
    del saved["success"]  # a file written before the field existed
    assert bc.GyroCalibration.from_dict(saved).success is True


def test_the_step_caps_behind_success_are_the_core_s() -> None:
    doc = bc.AccelCalibration.__doc__ or ""
    assert f"{_core.MAX_LM_STEPS} Levenberg-Marquardt steps" in doc
    assert f"{_core.MAX_L1_STEPS} L1 linear programs" in doc


# --- the L2 cost as scipy reports it -------------------------------------------------------


def test_the_l2_cost_is_half_the_sum_of_squares_as_least_squares_reports(raw: np.ndarray) -> None:
    least_squares = pytest.importorskip("scipy.optimize").least_squares
    e = bc.residuals(P, raw, G)
    assert bc.cost(P, raw, G, loss="l2") == pytest.approx(0.5 * np.sum(e**2), rel=1e-14)
    assert bc.cost(P, raw, G, loss="l1") == pytest.approx(np.sum(np.abs(e)), rel=1e-14)
    fit = least_squares(lambda t: bc.residuals(t, raw, G), P.to_array(), method="lm", max_nfev=50)
    assert bc.cost(fit.x, raw, G, loss="l2") == pytest.approx(fit.cost, rel=1e-12)


def test_a_calibration_reports_the_cost_it_minimised(raw: np.ndarray) -> None:
    """The L2 cost of a calibration, its history and bc.cost share the 1/2 (the search starts at
    the preset: its history's first value is the cost there)."""
    for loss in ("l2", "l1"):
        cal = bc.calibrate_accelerometer(raw, loss=loss, seed=1)
        assert cal.cost == pytest.approx(bc.cost(cal.params, raw, G, loss=loss), rel=1e-12)
        first = cal.history[0][1][0]
        assert first == pytest.approx(bc.cost(cal.preset, raw, G, loss=loss), rel=1e-12)
    half = 0.5 * np.sum(bc.calibrate_accelerometer(raw, seed=1).residuals ** 2)
    assert bc.calibrate_accelerometer(raw, seed=1).cost == pytest.approx(half, rel=1e-12)


# --- one source of truth: the constants live in the core -----------------------------------


def test_table_1_and_the_names_come_from_the_core() -> None:
    assert P.to_array().tolist() == list(_core.PAPER_TABLE_1)
    assert bc.AccelParams.NAMES == _core.PARAMETER_NAMES
    assert bc.STANDARD_GRAVITY == _core.STANDARD_GRAVITY


def test_the_unit_tables_and_the_joint_budget_come_from_the_core() -> None:
    from beetlecal import calibrate, logs
    from beetlecal._calibration_schema import INPUT_UNITS, units_for

    assert calibrate.JOINT_SEARCH_ITERATIONS == _core.JOINT_SEARCH_ITERATIONS
    assert (_core.LOSSES, _core.PROCEDURES, _core.GAUGES) == (("l1", "l2"), ("joint", "staged"), calibrate._GAUGES)
    assert logs.io.DATA_UNITS == dict(_core.DATA_UNITS)
    counts = dict.fromkeys(_core.COUNT_WORDS, "counts")
    assert logs.columns.DATA_UNIT_WORDS == {**dict(_core.DATA_UNIT_WORDS), **counts}
    assert logs.columns.MAG_UNIT_WORDS == {**dict(_core.MAG_UNIT_WORDS), **counts}
    assert logs.columns.RATE_UNIT_WORDS == {**dict(_core.RATE_UNIT_WORDS), **counts}
    assert INPUT_UNITS == _core.INPUT_UNITS and bc.AccelParams.UNITS == _core.PARAMETER_UNITS
    assert set(logs.simulate.UNIT_PER_MS2) == {u for u, at_rest in _core.DATA_UNITS if at_rest is not None}
    assert units_for(_core.DEFAULT_INPUT_UNIT) == dict(zip(bc.AccelParams.NAMES, _core.PARAMETER_UNITS, strict=True))
    assert (bc.AccelCalibration.input_unit, bc.AccelCalibration.output_unit) == (
        _core.DEFAULT_INPUT_UNIT,
        _core.OUTPUT_UNIT,
    )


#: Literals that must not be retyped in the package: each is a table of the core.
_CORE_LITERALS = {
    "JOINT_SEARCH_ITERATIONS = 1": "calib::JOINT_SEARCH_ITERATIONS",
    '"mps2"': "model::DATA_UNIT_WORDS",
    '"lsb"': "model::COUNT_WORDS",
    '"mg": 1000': "model::DATA_UNITS",
    '"pulses/(m/s^2)"': "model::PARAMETER_UNITS",
    '("pulses", "counts"': "model::INPUT_UNITS",
    "GRAVITY = 9.80665": "model::STANDARD_GRAVITY",
    '("l1", "l2")': "model::Loss::ALL",
    '("joint", "staged")': "calib::Procedure::ALL",
    '("preset", "triangular", "free")': "calib::Gauge::ALL",
    '("scale", "bias", "misalignment", "nonlinear")': "calib::Group::STAGES",
}


def test_the_package_keeps_no_copy_of_the_core_s_tables() -> None:
    """grep: the unit tables, the joint budget and g live in the core only (the independent test
    oracle beetlecal.testing is exempt by design)."""
    from pathlib import Path

    package = Path(bc.__file__).parent
    copies = [
        f"{path.relative_to(package)}: {literal} (the core's {table})"
        for path in package.rglob("*.py")
        if "testing" not in path.parts
        for literal, table in _CORE_LITERALS.items()
        if literal in path.read_text(encoding="utf-8")
    ]
    assert copies == []


@pytest.mark.parametrize("cls, defaults", [(bc.Bas, _core.BAS_DEFAULTS), (bc.Bsas, _core.BSAS_DEFAULTS)])
def test_the_optimizers_literal_defaults_are_table_2_of_the_core(cls: type, defaults: dict) -> None:
    signature = inspect.signature(cls)
    assert {k: p.default for k, p in signature.parameters.items() if k != "seed"} == defaults
    assert cls().settings == defaults
    assert bc.PAPER_BSAS_SETTINGS == _core.BSAS_DEFAULTS


@pytest.mark.parametrize("g", [0.0, -1.0, 2e6, np.inf, np.nan, 1.000001e6])
def test_one_range_of_g_with_one_wording(raw: np.ndarray, g: float) -> None:
    """The Python check of g and the core's accept the same range and say it the same way."""
    with pytest.raises(ValueError) as python_side:
        bc.residuals(P, raw, g)
    with pytest.raises(ValueError) as core_side:
        _core.residuals(P.to_array(), raw, g)
    assert str(python_side.value).split(", expected ")[1] == str(core_side.value).split(", expected ")[1]
    assert bc.residuals(P, raw, _core.MAX_GRAVITY).shape == (24,)


def test_samples_are_limited_by_the_core_s_bound() -> None:
    with pytest.raises(ValueError, match=rf"^samples: .*{_core.MAX_SAMPLES}"):
        bc.simulate_static(P, D24, samples=_core.MAX_SAMPLES + 1)


# --- sizes and counts refused before allocating --------------------------------------------


def test_the_issue_s_swarm_is_refused_naming_beetles() -> None:
    """10^6 beetles x 10^5 coordinates asked for 800 GB and aborted the interpreter."""
    with pytest.raises(bc.InvalidArgumentError, match=r"^beetles: got 1000000 beetles x 100000") as info:
        bc.Bsas(beetles=10**6, max_iter=1).minimize(lambda x: 0.0, np.zeros(100_000))
    assert info.value.field == "beetles"


@settings(max_examples=40, deadline=None)
@given(beetles=st.integers(1, _core.MAX_BEETLES), dim=st.integers(1, 300_000))
def test_a_swarm_either_runs_or_is_refused_naming_beetles(beetles: int, dim: int) -> None:
    values = beetles * dim
    if 10_000 < values <= _core.MAX_SWARM_VALUES:
        return  # allowed, but too large to run in a test
    calls = []

    def fun(x: np.ndarray) -> float:
        calls.append(1)
        return 0.0

    opt = bc.Bsas(beetles=beetles, max_iter=1, seed=1)
    if values > _core.MAX_SWARM_VALUES:
        with pytest.raises(bc.InvalidArgumentError) as info:
            opt.minimize(fun, np.zeros(dim))
        assert info.value.field == "beetles" and not calls  # refused before the first evaluation
    else:
        assert opt.minimize(fun, np.zeros(dim)).nfev == 1 + 3 * beetles


@pytest.mark.parametrize("name", ["rounds", "workers"])
@pytest.mark.parametrize("value", [2**64, 2**64 + 1, 2**80])
def test_counts_beyond_64_bits_name_the_argument(raw: np.ndarray, name: str, value: int) -> None:
    with pytest.raises(ValueError, match=rf"^{name}: got {value}, expected"):
        if name == "rounds":
            bc.calibrate_accelerometer(raw, procedure="staged", rounds=value)
        else:
            bc.calibrate_many(raw[None], workers=value)


def test_the_results_of_a_batch_share_no_array(raw: np.ndarray) -> None:
    a, b = bc.calibrate_many(np.stack([raw, raw]), seed=1)
    assert not np.shares_memory(a.free, b.free)
    if a.free.flags.writeable:
        a.free[0] = not a.free[0]
        assert b.free[0] != a.free[0]


def test_a_huge_rayon_num_threads_is_capped_at_the_data_sets() -> None:
    """RAYON_NUM_THREADS=2000 made a 2-set batch start 2000 threads (9.6 s): the pool has at
    most one thread per data set. Counted from a thread sampling /proc while the batch runs."""
    if not sys.platform.startswith("linux"):
        pytest.skip("reads /proc/self/status")
    code = textwrap.dedent("""
        import threading, time
        import numpy as np
        import beetlecal as bc
        def threads():
            with open("/proc/self/status") as f:
                return next(int(l.split()[1]) for l in f if l.startswith("Threads:"))
        raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), seed=1)
        peak, done = [threads()], threading.Event()
        def sample():
            while not done.is_set():
                peak.append(threads())
                time.sleep(0.0005)
        t = threading.Thread(target=sample)
        t.start()
        base = threads()
        bc.calibrate_many(np.stack([raw, raw]), seed=1)
        done.set()
        t.join()
        print(max(peak) - base)
    """)
    env = {**os.environ, "RAYON_NUM_THREADS": "2000"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert out.returncode == 0, out.stderr
    # the batch's worker and its pool of at most 2 threads (and the sampler's slack)
    assert int(out.stdout.strip().splitlines()[-1]) <= 4, out.stdout
