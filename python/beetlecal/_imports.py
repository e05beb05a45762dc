"""Optional modules imported on first use, with Ctrl-C held to the end of the import.

Why: an import cut by a KeyboardInterrupt leaves the module half initialised (for an extension
module, its C state), and a later use in the same interpreter, a notebook's kernel, can fail
strangely or crash it. After a Ctrl-C during the first ``load_log``'s import of pandas, the next
``read_csv`` died with a segmentation fault. So every optional import (pandas, matplotlib, scipy,
rosbags) goes through :func:`held_import` or :func:`optional_import`; a Ctrl-C pressed during one
is raised when the import has finished.
"""

from __future__ import annotations

import contextlib
import importlib
import signal
import threading
from collections.abc import Callable, Iterator
from types import ModuleType
from typing import Any


def held_import(name: str, needed: str | None = None) -> ModuleType:
    """The module ``name``, imported with Ctrl-C held to its end.

    ``needed``, when given, is the message of the ImportError raised when the module is not
    installed (what needs it and how to install it).
    """
    with _sigint_deferred():
        try:
            return importlib.import_module(name)
        except ImportError as exc:
            if needed is None:
                raise
            raise ImportError(needed) from exc


def optional_import(name: str) -> ModuleType | None:
    """The module ``name`` imported as :func:`held_import` does, or None when it is not installed."""
    try:
        return held_import(name)
    except ImportError:
        return None


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[Callable[[], None]]:
    """Holds SIGINT while the block runs and yields ``deliver``, which raises it (through the
    handler that was installed) at a point the caller chooses; a held one is raised on leaving.
    Outside the main thread (Python runs no handler there), or under a handler installed from C,
    nothing is held."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or previous is None:  # None: not set from Python
        yield lambda: None
        return
    held: list[tuple[int, Any]] = []
    signal.signal(signal.SIGINT, lambda signum, frame: held.append((signum, frame)))

    def deliver() -> None:
        if held:
            signal.signal(signal.SIGINT, previous)
            signum, frame = held.pop()
            if callable(previous):
                previous(signum, frame)
            elif previous != signal.SIG_IGN:
                raise KeyboardInterrupt

    try:
        yield deliver
    finally:  # a held Ctrl-C wins over an error in flight, as it would have without the hold
        signal.signal(signal.SIGINT, previous)
        deliver()
