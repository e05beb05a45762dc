"""Every public name has an example that runs (issue 18).

The reference page of a class, function or exception shows its numpydoc docstring, whose Examples
section CI runs as a doctest (``pytest --doctest-modules --pyargs beetlecal``). A constant cannot
carry a docstring: its page shows the ``#:`` comment where it is defined (as docs/_ext reads it),
so its Examples section is in that comment, and this file runs it. A name added to
``beetlecal.__all__`` (or to the modules with their own API page) without an example fails here.
"""

from __future__ import annotations

import ast
import doctest
import importlib
import inspect
import re
import sys
import types
from pathlib import Path

import pytest

import beetlecal

#: The modules with an API page of their own (docs/conf.py's API_MODULES) beside the top level.
API_MODULES = ("beetlecal", "beetlecal.experiments", "beetlecal.plot")
EXAMPLES = re.compile(r"^\s*Examples\n\s*-{8,}\n(?P<body>.*)", re.MULTILINE | re.DOTALL)
FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS  # CI's doctest_optionflags


def _public() -> list[tuple[str, str]]:
    """(module, name) of each public name with a page: the top level's, then each module page's
    own (those that are not the very objects of the top level, which have their page there)."""
    names = [("beetlecal", n) for n in beetlecal.__all__]
    for module_name in API_MODULES[1:]:
        module = importlib.import_module(module_name)
        names += [
            (module_name, n)
            for n in module.__all__
            if not (n in beetlecal.__all__ and getattr(module, n) is getattr(beetlecal, n))
        ]
    return names


def _is_constant(obj: object) -> bool:
    return not (callable(obj) or inspect.ismodule(obj))


def _assignments(tree: ast.Module) -> list[ast.stmt]:
    """Module-level assignments, also inside ``try``/``if`` blocks (where Sphinx looks too)."""
    found, todo = [], list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Assign | ast.AnnAssign):
            found.append(node)
        elif isinstance(node, ast.Try | ast.If):
            todo += node.body + node.orelse + [s for h in getattr(node, "handlers", []) for s in h.body]
    return found


def _comment_above(module: types.ModuleType, name: str) -> str | None:
    """The ``#:`` comment lines just above the assignment of ``name`` in the module's source."""
    try:
        path = inspect.getsourcefile(module)
    except TypeError:  # a module made at run time
        return None
    if path is None:  # the compiled core
        return None
    source = Path(path).read_text(encoding="utf-8")
    lines = source.splitlines()
    for node in _assignments(ast.parse(source)):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target]
        if not any(isinstance(t, ast.Name) and t.id == name for t in targets):
            continue
        k, comment = node.lineno - 2, []
        while k >= 0 and lines[k].lstrip().startswith("#:"):
            comment.insert(0, re.sub(r"^#: ?", "", lines[k].lstrip()))
            k -= 1
        if comment:
            return "\n".join(comment)
    return None


def constant_comment(module_name: str, name: str) -> str | None:
    """The comment a constant's page shows: where the package defines that very object."""
    obj = getattr(importlib.import_module(module_name), name)
    for home in sorted(m for m in sys.modules if m == "beetlecal" or m.startswith("beetlecal.")):
        if getattr(sys.modules[home], name, None) is obj:
            comment = _comment_above(sys.modules[home], name)
            if comment is not None:
                return comment
    return None


def _shown_doc(module_name: str, name: str) -> str:
    obj = getattr(importlib.import_module(module_name), name)
    if _is_constant(obj):
        return constant_comment(module_name, name) or ""
    return inspect.getdoc(obj) or ""


def has_example(doc: str) -> bool:
    """A numpydoc Examples section with at least one ``>>>`` line."""
    found = EXAMPLES.search(doc)
    return bool(found) and ">>>" in found["body"]


PUBLIC = _public()


@pytest.mark.parametrize(("module_name", "name"), PUBLIC, ids=[f"{m}.{n}" for m, n in PUBLIC])
def test_every_public_name_shows_an_example(module_name: str, name: str) -> None:
    doc = _shown_doc(module_name, name)
    where = "its #: comment" if _is_constant(getattr(importlib.import_module(module_name), name)) else "its docstring"
    assert has_example(doc), f"{module_name}.{name}: {where} has no Examples section with a >>> line"


CONSTANTS = [(m, n) for m, n in PUBLIC if _is_constant(getattr(importlib.import_module(m), n))]


@pytest.mark.parametrize(("module_name", "name"), CONSTANTS, ids=[f"{m}.{n}" for m, n in CONSTANTS])
def test_the_examples_of_the_constants_run(module_name: str, name: str) -> None:
    """The doctest step does not see comments: their examples run here, as CI runs docstrings."""
    comment = constant_comment(module_name, name)
    assert comment is not None, f"{module_name}.{name} has no #: comment"
    test = doctest.DocTestParser().get_doctest(comment, {}, f"{module_name}.{name}", None, 0)
    assert test.examples, f"{module_name}.{name}: no examples in its comment"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    output: list[str] = []
    runner.run(test, out=output.append)
    assert runner.failures == 0, "".join(output)


def test_the_walk_sees_every_kind_of_public_name() -> None:
    """The two tests above cover classes, functions, exceptions and constants alike."""
    objects = [getattr(importlib.import_module(m), n) for m, n in PUBLIC]
    assert any(inspect.isclass(o) and issubclass(o, Exception) for o in objects)
    assert any(inspect.isfunction(o) for o in objects) and any(inspect.isclass(o) for o in objects)
    assert len(CONSTANTS) >= 10 and ("beetlecal", "__version__") in CONSTANTS


def test_a_name_without_an_example_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The checks refuse what a new name would slip in with: no section, a section without a
    doctest, a constant without a comment; and they read a comment where Sphinx does."""
    assert not has_example("The base of every error.\n\nParameters\n----------\nx : int")
    assert not has_example("Summary.\n\nExamples\n--------\nSee the how-to guide.")
    assert has_example("Summary.\n\n    Examples\n    --------\n    >>> 1 + 1\n    2")
    (tmp_path / "probe_consts.py").write_text(
        "try:\n    #: A value.\n    #:\n    #: Examples\n    #: --------\n    #: >>> 1\n    #: 1\n    A = 1\n"
        "except ImportError:\n    pass\nB = 2  # not a #: comment\n",
        encoding="utf-8",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    probe = importlib.import_module("probe_consts")
    assert has_example(_comment_above(probe, "A") or "")
    assert _comment_above(probe, "B") is None


ROOT = Path(__file__).resolve().parents[1]
_MD_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_the_readme_and_project_urls_point_to_the_site_pages() -> None:
    """Until the site is hosted its pages are files of the repository: the README's links and
    ``project.urls`` must name files that exist, and name the site's main pages."""
    tomllib = pytest.importorskip("tomllib", reason="tomllib is Python 3.11+")
    if not (ROOT / "pyproject.toml").is_file() or not (ROOT / "docs" / "index.md").is_file():
        pytest.skip(f"no repository beside the tests ({ROOT}): an installed copy of the tests")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = {link for link in _MD_LINK.findall(readme) if "://" not in link}
    assert not [link for link in links if not (ROOT / link).exists()], "README links to missing files"
    for page in ("getting-started.md", "concepts/index.md", "howto/index.md", "paper.md", "troubleshooting.md",
                 "errors.md", "references.md"):  # fmt: skip
        assert f"docs/{page}" in links, f"the README does not link docs/{page}"
    urls = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["urls"]
    assert not [u for u in urls.values() if "://" not in u and not (ROOT / u).exists()], urls
    assert "://" in urls["Documentation"] or urls["Documentation"] == "docs/index.md"
