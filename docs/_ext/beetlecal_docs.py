"""Helpers of beetlecal's documentation build: what the API templates are given (read from the
package and the test suite, so that nothing is retyped) and two docstring hooks."""

from __future__ import annotations

import importlib
import inspect
import re
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

from sphinx.pycode import ModuleAnalyzer, PycodeError

import beetlecal


def _documented_at_top_level(*modules: str) -> dict[str, list[str]]:
    """For each module page, the names that are the very objects of ``beetlecal.__all__`` (they have
    their page there; listing them twice would describe one object twice)."""
    shared = {}
    for module_name in modules:
        module = importlib.import_module(module_name)
        shared[module_name] = [
            name
            for name in module.__all__
            if name in beetlecal.__all__ and getattr(module, name) is getattr(beetlecal, name)
        ]
    return shared


def _constants(module_name: str) -> dict[str, str]:
    """The data names of a module's ``__all__`` (not classes, functions or modules), each with the
    module whose source documents it with a ``#:`` comment (autodoc reads the comment there)."""
    module = importlib.import_module(module_name)
    names = [n for n in module.__all__ if not (callable(getattr(module, n)) or inspect.ismodule(getattr(module, n)))]
    documented: dict[str, str] = {}
    for sub in sorted(m for m in sys.modules if m == module_name or m.startswith(module_name + ".")):
        try:
            attr_docs = ModuleAnalyzer.for_module(sub).find_attr_docs()
        except PycodeError:  # a compiled or source-less module (beetlecal._core)
            continue
        for name in names:
            if ("", name) in attr_docs:
                documented.setdefault(name, sub)
    return {name: documented.get(name, module_name) for name in names}


def _constant_docs(constants: dict[str, dict[str, str]]) -> dict[str, str]:
    """``{package.name: its #: comment}``, read where the constant is defined, for the data pages."""
    docs = {}
    for package, homes in constants.items():
        for name, home in homes.items():
            lines = ModuleAnalyzer.for_module(home).find_attr_docs().get(("", name))
            if lines:
                docs[f"{package}.{name}"] = " ".join(line.strip() for line in lines if line.strip())
    docs.setdefault("beetlecal.__version__", "The version of the installed package (from its metadata).")
    return docs


def autosummary_context(modules: tuple[str, ...], errors_table: str) -> dict[str, Any]:
    """The variables of the autosummary templates in docs/_templates/autosummary."""
    constants = {name: _constants(name) for name in ("beetlecal", *modules)}
    return {
        "documented_at_top_level": _documented_at_top_level(*modules),
        "constants": constants,
        "constant_docs": _constant_docs(constants),
        "bad_inputs": _bad_inputs(errors_table),
    }


def errors_table(docs: Path) -> str:
    """The bad-input table: docs/errors.md when the tooling has generated it, else the table that
    ``python tests/test_robustness.py --table`` prints (the tests check it against the code)."""
    written = docs / "errors.md"
    if written.is_file():
        return written.read_text(encoding="utf-8")
    script = docs.parent / "tests" / "test_robustness.py"
    done = subprocess.run(
        [sys.executable, str(script), "--table"], capture_output=True, text=True, cwd=docs.parent, check=True
    )
    return done.stdout


_UNESCAPED_BAR = re.compile(r"(?<!\\)\|")


def _rst_text(markdown_cell: str) -> str:
    """A cell of the markdown error table as reStructuredText: a `message` as a literal, other
    text with the characters reStructuredText would read as markup escaped."""
    text = markdown_cell.strip().replace("\\|", "|")
    if len(text) > 1 and text.startswith("`") and text.endswith("`") and "``" not in text:
        return f"``{text[1:-1]}``"
    return re.sub(r"([\\*`_|])", r"\\\1", text)


def _bad_inputs(table: str) -> dict[str, list[dict[str, str]]]:
    """The rows of the error table by public name: ``bc.f`` and ``_module.f`` go to ``f``,
    ``Class.method`` to ``Class``, ``.method`` to every public class that has the method."""
    by_name: dict[str, list[dict[str, str]]] = {}
    public = beetlecal.__all__
    for line in table.splitlines():
        if not line.startswith("| `"):
            continue
        cells = [c.strip() for c in _UNESCAPED_BAR.split(line)[1:-1]]
        function, bad, raises, message = cells[:4]
        parts = function.strip("`").removeprefix("bc.").split(".")
        if parts[0] == "":
            targets = [
                n for n in public if inspect.isclass(getattr(beetlecal, n)) and hasattr(getattr(beetlecal, n), parts[1])
            ]
        elif parts[0] in public:
            targets = [parts[0]]
        else:
            targets = [parts[-1]] if parts[-1] in public else []
        row = {"function": function.strip("`"), "bad": _rst_text(bad), "raises": raises, "message": _rst_text(message)}
        for target in targets:
            by_name.setdefault(target, []).append(row)
    return by_name


def _table1() -> str:
    """Table 1 of the paper as the package holds it (names, units and values are the package's)."""
    kinds = {"K_": "scale factor", "b_": "bias", "S_": "installation error", "K2": "second-order coefficient"}
    rows = ["| # | name | what | unit | Table 1 value |", "|---|---|---|---|---|"]
    values = beetlecal.PAPER_TRUE_PARAMS.to_array()
    for k, (name, unit) in enumerate(zip(beetlecal.AccelParams.NAMES, beetlecal.AccelParams.UNITS, strict=False)):
        kind = kinds["K2" if name.startswith("K2") else name[:2]]
        rows.append(f"| {k} | `{name}` | {kind} | {unit or '(dimensionless)'} | {values[k]:.9g} |")
    return "\n".join(rows) + "\n"


def write_generated(docs: Path, errors: str) -> None:
    """The pages' generated includes, in docs/_generated (ignored by git)."""
    generated = docs / "_generated"
    generated.mkdir(exist_ok=True)
    (generated / "table1.md").write_text(_table1(), encoding="utf-8")
    (generated / "errors_table.md").write_text(errors, encoding="utf-8")
    changelog = docs.parent / "CHANGELOG.md"
    text = (
        changelog.read_text(encoding="utf-8")
        if changelog.is_file()
        else ("No `CHANGELOG.md` in this version of the repository yet; the history is in the git log.\n")
    )
    text = re.sub(r"\A\s*# [^\n]*\n", "", text)  # the page has its own title
    (generated / "changelog.md").write_text(text, encoding="utf-8")


_INLINE_LITERAL = re.compile(r"(``.*?``)")


def _escape_norm_bars(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """The docstrings write a norm as |A| (as the paper does), which reStructuredText reads as a
    substitution: escape the bars outside inline literals and doctest lines."""
    for k, line in enumerate(lines):
        stripped = line.lstrip()
        if "|" not in line or stripped.startswith((">>>", "...")):
            continue
        parts = _INLINE_LITERAL.split(line)
        lines[k] = "".join(p if p.startswith("``") else p.replace("|", "\\|") for p in parts)


def _drop_type_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """A constant without its own comment would show its type's docstring (str's, dict's,
    AccelParams'): the data pages give the constant's ``#:`` comment instead."""
    type_doc = type(obj).__doc__
    if what == "data" and type_doc and lines and lines[0].strip() == type_doc.strip().splitlines()[0]:
        lines.clear()


_ALIAS_REPR = re.compile(r"TypeAliasForwardRef\('([^']*)'\)")


def _plain_aliases(
    app: Any, what: str, name: str, obj: Any, options: Any, signature: str | None, return_annotation: str | None
) -> tuple[str | None, str | None]:
    """An alias of autodoc_type_aliases inside a union or tuple prints as TypeAliasForwardRef('X'):
    write it as X, as at the top level of an annotation."""

    def plain(text: str | None) -> str | None:
        return None if text is None else _ALIAS_REPR.sub(r"\1", text)

    return plain(signature), plain(return_annotation)


def _skip_int_methods(app: Any, what: str, name: str, obj: Any, skip: bool, options: Any) -> bool | None:
    """An IntEnum (Status) inherits int's methods, whose docstrings are not reStructuredText: its
    page lists its members, not int's."""
    if what == "class" and name in vars(int) and not isinstance(obj, property | types.FunctionType):
        return True
    return None


def setup(app: Any) -> dict[str, Any]:
    app.connect("autodoc-skip-member", _skip_int_methods)
    app.connect("autodoc-process-signature", _plain_aliases)
    app.connect("autodoc-process-docstring", _drop_type_docstring, priority=400)
    app.connect("autodoc-process-docstring", _escape_norm_bars, priority=600)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
