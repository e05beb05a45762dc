"""Shared constants, fixtures and rules of the test suite.

Constants used at collection time (in ``parametrize``) are imported by the test modules
(``from conftest import G, P, D24``); per-test data comes from the fixtures below.

A test that skips because an import failed is reported as a failure: the test extras
(``pip install ".[test]"``) are part of the suite, and a missing one must not pass silently.
Only the real recordings in ``../shared/data`` may be absent (see :func:`shared_data`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import beetlecal as bc

G = bc.STANDARD_GRAVITY  # the standard gravity g_0 (m/s^2) the paper's simulations use
P = bc.PAPER_TRUE_PARAMS  # Table 1's simulated sensor
THETA = P.to_array()  # Table 1, as the 15 values in the paper's order (read-only: shared by every test)
THETA.setflags(write=False)
NOISE = 10e-6  # the paper's noise, 10 micro-g per axis (in units of g)
D24 = bc.positions(45.0)  # the paper's 24-position design (Sec. 3.3)
D36 = bc.positions(30.0)  # the 36-position check design (Sec. 5.1)

# The real recordings live beside the repository (never copied into it); BEETLECAL_DATA overrides.
DATA = Path(os.environ.get("BEETLECAL_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def shared_data(*parts: str) -> Path:
    """The path of a real recording below :data:`DATA`, or a skip that says where it should be."""
    path = DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"real data not present: {path} (it lives in ../shared/data beside the repository)")
    return path


@pytest.fixture(scope="session")
def paper_raw_24() -> np.ndarray:
    """Table 1's sensor at the 24 positions with the paper's noise (seed 1)."""
    return bc.simulate_static(P, D24, noise=NOISE, seed=1)


# Cheap methods for structural tests: one round of the paper's staged BAS, and beetlecal's default.
CHEAP = {
    "staged BAS": dict(procedure="staged", loss="l1", gauge="free", polish=False, rounds=1, optimizer=bc.Bas()),
    "beetlecal": dict(),
}


@pytest.fixture(scope="session")
def small_mc() -> Any:
    """A Monte Carlo of Table 1's sensor, 6 runs of the CHEAP methods (seed 3)."""
    from beetlecal import experiments

    return experiments.monte_carlo(6, methods=CHEAP, seed=3, progress=False, keep_results=True)


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed, for tests that draw their own data."""
    return np.random.default_rng(20200947)


# ------------------------------------------------------------------------------------------------
# A skip because an import failed is a failure
# ------------------------------------------------------------------------------------------------

_IMPORT_SKIP = "could not import"  # how pytest.importorskip words its skip


def _import_skip_reason(longrepr: Any) -> str | None:
    reason = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return reason if _IMPORT_SKIP in reason else None


def _fail_import_skip(report: Any) -> None:
    if report.skipped:
        reason = _import_skip_reason(report.longrepr)
        if reason is not None:
            report.outcome = "failed"
            report.longrepr = f"a test extra is missing (install '.[test]'), not a reason to skip: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    outcome = yield
    _fail_import_skip(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Any:
    outcome = yield
    _fail_import_skip(outcome.get_result())
