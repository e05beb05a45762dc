"""Optional modules are imported with Ctrl-C held (beetlecal._imports): an import cut by a
KeyboardInterrupt leaves the module half initialised, and pandas' C parser then crashed the
interpreter at the next read_csv."""

from __future__ import annotations

import ast
import importlib
import pathlib
import signal
import sys
import threading
import uuid

import pytest

from beetlecal._imports import held_import, optional_import

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "python" / "beetlecal"
OPTIONAL = {"pandas", "matplotlib", "scipy", "rosbags"}

#: A module whose import is interrupted half way: the signal arrives before DONE is set.
INTERRUPTED = """
import os, signal
os.kill(os.getpid(), signal.SIGINT)
for _ in range(1000):  # bytecodes, at which Python looks for the signal
    pass
DONE = True
"""

main_thread_only = pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(), reason="signals reach the main thread only"
)


@pytest.fixture
def interrupted_module(tmp_path, monkeypatch):
    name = f"beetlecal_interrupted_{uuid.uuid4().hex}"
    (tmp_path / f"{name}.py").write_text(INTERRUPTED)
    monkeypatch.syspath_prepend(str(tmp_path))
    handler = signal.getsignal(signal.SIGINT)
    yield name
    signal.signal(signal.SIGINT, handler)
    sys.modules.pop(name, None)


@main_thread_only
def test_a_plain_import_is_cut_by_the_ctrl_c(interrupted_module):
    """The control: without the hold the import stops half way and the module is gone."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt):
        importlib.import_module(interrupted_module)
    assert interrupted_module not in sys.modules


@main_thread_only
def test_a_held_import_finishes_then_raises_the_ctrl_c(interrupted_module):
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt):
        held_import(interrupted_module)
    assert sys.modules[interrupted_module].DONE is True
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_missing_module_says_what_needs_it():
    with pytest.raises(ImportError, match="beetlecal.plot needs it"):
        held_import("beetlecal_no_such_module", "beetlecal.plot needs it")
    with pytest.raises(ImportError):
        held_import("beetlecal_no_such_module")
    assert optional_import("beetlecal_no_such_module") is None
    assert optional_import("json") is importlib.import_module("json")


def _optional_imports(path: pathlib.Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        found += [f"{path.name}:{node.lineno} {n}" for n in names if n.split(".")[0] in OPTIONAL]
    return found


def test_the_package_imports_optional_modules_only_through_the_hold():
    """Every module of the package but the test oracles (beetlecal.testing, which scipy serves)."""
    files = [p for p in PACKAGE.rglob("*.py") if "testing" not in p.parts and p.name != "_imports.py"]
    assert len(files) > 20
    offending = [hit for p in files for hit in _optional_imports(p)]
    assert not offending, offending
