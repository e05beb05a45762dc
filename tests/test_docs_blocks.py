"""Every ```python block of the documentation pages runs, as the README's do.

The blocks of one page run in order in one namespace, as a reader pastes them one after the other,
in a fresh temporary directory. Two HTML comments, invisible on the site, prepare a page:

- ``<!-- docs-test: files NAME=PATH ... -->`` links the shared recordings (``PATH`` under
  ``../shared/data`` beside the repository) into the directory as ``NAME``; the page skips, saying
  which, when they are absent;
- ``<!-- docs-test: setup`` ... ``-->`` is Python run first (it makes the files or the ``cal`` a
  page assumes the reader has, from the package's simulators).

A block preceded by ``<!-- docs-test: skip REASON -->`` is not run, and the test prints why.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

_BLOCK = re.compile(
    r"(?:<!-- docs-test: skip (?P<skip>[^>]*?) -->\s*\n)?^(?P<indent>[ \t]*)```python\n(?P<code>.*?)^(?P=indent)```",
    re.MULTILINE | re.DOTALL,
)
_FILES = re.compile(r"<!-- docs-test: files (?P<pairs>[^>]*?) -->")
_SETUP = re.compile(r"^<!-- docs-test: setup\n(?P<code>.*?)^-->", re.MULTILINE | re.DOTALL)


def pages_with_python() -> list[Path]:
    pages = [p for p in sorted(DOCS.rglob("*.md")) if "_build" not in p.parts]
    return [p for p in pages if "```python" in p.read_text(encoding="utf-8")]


def link_shared_files(text: str, into: Path) -> None:
    """Link the recordings a page names into ``into``; skip when they are not beside the repository."""
    for match in _FILES.finditer(text):
        for pair in match.group("pairs").split():
            name, _, relative = pair.partition("=")
            source = SHARED_DATA / relative
            if not source.exists():
                pytest.skip(f"the page reads the shared recording {relative}, absent here")
            (into / name).symlink_to(source)


def run(code: str, line: int, page: Path, namespace: dict[str, object]) -> None:
    # Padded with blank lines so that a traceback names the page's own line numbers.
    exec(compile("\n" * line + code, str(page), "exec"), namespace)


def test_the_docs_have_python_blocks() -> None:
    """The extraction finds the examples (a changed fence would silently test nothing)."""
    pages = pages_with_python()
    assert len(pages) >= 8, [p.name for p in pages]
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert len(_BLOCK.findall(text)) == text.count("```python"), page


@pytest.mark.parametrize("page", pages_with_python(), ids=lambda p: str(p.relative_to(DOCS)))
def test_docs_python_blocks_run(
    page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("matplotlib").use("Agg")
    text = page.read_text(encoding="utf-8")
    link_shared_files(text, tmp_path)
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__docs__"}
    for setup in _SETUP.finditer(text):
        run(setup.group("code"), text.count("\n", 0, setup.start("code")), page, namespace)
    for match in _BLOCK.finditer(text):
        line = text.count("\n", 0, match.start("code"))
        if match.group("skip") is not None:
            with capsys.disabled():
                print(f"\nskipped a block of {page.name}:{line}: {match.group('skip')}")
            continue
        run(textwrap.dedent(match.group("code")), line, page, namespace)  # a block in a list is indented
