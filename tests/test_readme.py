"""Every ```python block of the README runs (as pydantic-core tests its documentation).

The blocks run in order in one namespace, as a reader pastes them one after the other, in a fresh
temporary directory (they write ``cal.json`` and a simulated log). A block preceded by the HTML
comment ``<!-- readme-test: skip REASON -->`` is not run, and the test says why.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
MAX_README_BYTES = 10_000

_BLOCK = re.compile(
    r"(?:<!-- readme-test: skip (?P<skip>[^>]*?) -->\s*\n)?^```python\n(?P<code>.*?)^```", re.MULTILINE | re.DOTALL
)


@dataclass(frozen=True)
class Block:
    line: int  # the line of the opening fence, 1-based
    code: str
    skip: str | None  # the reason not to run it, or None


def readme_text() -> str:
    if not README.is_file():
        pytest.fail(f"no README.md beside the tests ({README}): run the tests from the source tree")
    return README.read_text(encoding="utf-8")


def python_blocks(text: str) -> list[Block]:
    blocks = []
    for match in _BLOCK.finditer(text):
        line = text.count("\n", 0, match.start("code"))
        blocks.append(Block(line, match.group("code"), match.group("skip")))
    return blocks


def test_readme_is_at_most_10_kB() -> None:
    size = len(readme_text().encode("utf-8"))
    assert size <= MAX_README_BYTES, f"README.md is {size} bytes, expected at most {MAX_README_BYTES}"


def test_readme_has_python_blocks() -> None:
    """The extraction finds the examples (a changed fence would silently test nothing)."""
    text = readme_text()
    assert len(python_blocks(text)) == text.count("```python")
    assert len(python_blocks(text)) >= 5


def test_readme_python_blocks_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__readme__"}
    skipped = []
    for block in python_blocks(readme_text()):
        if block.skip is not None:
            skipped.append(f"README.md:{block.line}: {block.skip}")
            continue
        # Padded with blank lines so that a traceback names the README's own line numbers.
        exec(compile("\n" * block.line + block.code, str(README), "exec"), namespace)
    with capsys.disabled():
        for reason in skipped:
            print(f"\nskipped a README block, {reason}")
