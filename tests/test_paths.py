"""Paths that are not files (issue 19): whatever kind of thing a path names (nothing, a folder,
a FIFO, a loop of symbolic links, a link to nothing, a chain of links ending in any of these),
load_log and AccelCalibration.from_json (whose open() of a FIFO waited for a writer forever)
answer with a ValueError naming ``path`` and the kind, or FileNotFoundError only where nothing
is there at all; never "not found" for a loop."""

from __future__ import annotations

import os
import pathlib
import sys
import tempfile

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import beetlecal as bc

pytestmark = pytest.mark.skipif(sys.platform.startswith("win"), reason="FIFOs and symbolic links")

_KINDS = ["missing", "folder", "fifo", "loop", "dangling"]
_EXPECTED = {
    "missing": (FileNotFoundError, "not found"),
    "folder": (ValueError, "is a directory"),
    "fifo": (ValueError, "is not a regular file"),
    "loop": (ValueError, "is a loop of symbolic links"),
    "dangling": (ValueError, "which does not exist"),
}


def _make(root: pathlib.Path, kind: str, links: int) -> pathlib.Path:
    target = root / "target"
    if kind == "folder":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "loop":
        target.symlink_to(target)
    elif kind == "dangling":
        target.symlink_to(root / "nowhere")
    for k in range(links):  # a chain of links in front: the kind is the chain's end
        link = root / f"link{k}"
        link.symlink_to(target)
        target = link
    return target


@settings(max_examples=40, deadline=None)
@given(kind=st.sampled_from(_KINDS), links=st.integers(0, 3), reader=st.sampled_from(["load_log", "from_json"]))
def test_every_kind_of_non_file_is_named(kind: str, links: int, reader: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = _make(pathlib.Path(folder), kind, links if kind != "missing" else 0)
        error, words = _EXPECTED[kind]
        if kind == "dangling" and links:
            words = "symbolic link"
        with pytest.raises(error) as info:
            if reader == "load_log":
                bc.load_log(path, rate_hz=100.0)
            else:
                bc.AccelCalibration.from_json(path)
        message = str(info.value)
        assert words in message, message
        if error is ValueError:
            assert message.startswith("path: "), message
