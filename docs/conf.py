"""Sphinx configuration of beetlecal's documentation site.

Build (from the repository root, with the ``docs`` extra installed)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The API reference is generated from the installed package: ``api/index.rst`` runs autosummary on
the ``beetlecal`` package with ``autosummary_ignore_module_all = False``, so every name in
``beetlecal.__all__`` gets a page and a name added there needs no edit here. The notebooks in
``notebooks/`` (linked as ``docs/notebooks``) are executed at build time by myst-nb.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import beetlecal

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
import beetlecal_docs  # noqa: E402 - docs/_ext, put on the path above: API context, includes, docstring hooks

project = "beetlecal"
author = "the beetlecal developers"
copyright = "the beetlecal developers, MIT licence"
release = beetlecal.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax served from _static: the site loads nothing from the network
    "numpydoc",
    "myst_nb",
    "sphinx_copybutton",
    "beetlecal_docs",
]

exclude_patterns = [
    "_build",
    "_templates",
    "README.md",
    "Thumbs.db",
    ".DS_Store",
    "**.ipynb_checkpoints",
    "_generated/*.md",
]
templates_path = ["_templates"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"

# -- API reference ------------------------------------------------------------------------------
autosummary_generate = True
autosummary_ignore_module_all = False  # a module's members are its __all__
autosummary_imported_members = True  # beetlecal re-exports its names from submodules
autodoc_default_options = {"members": True}
autodoc_typehints = "signature"
# Keep numpy's aliases as written (unexpanded, ArrayLike is a union of a dozen private types).
autodoc_type_aliases = {"ArrayLike": "ArrayLike", "NDArray": "NDArray", "ParamsLike": "ParamsLike"}
autodoc_member_order = "bysource"
autodoc_preserve_defaults = True  # show `g=STANDARD_GRAVITY`, not the float
numpydoc_show_class_members = False  # the class template lists the members
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
python_use_unqualified_type_names = True
add_module_names = False

# The pages of the modules beside the top level (each lists its __all__ less what the top level has).
API_MODULES = ("beetlecal.experiments", "beetlecal.plot")
ERRORS_TABLE = beetlecal_docs.errors_table(DOCS)
autosummary_context = beetlecal_docs.autosummary_context(API_MODULES, ERRORS_TABLE)

# -- Markdown and notebooks --------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "attrs_inline"]
myst_heading_anchors = 3
# "force" executes every notebook on every build, so the outputs shown are those of this version of
# the package (BEETLECAL_DOCS_EXECUTE=cache or off for a quick local rebuild while writing).
nb_execution_mode = os.environ.get("BEETLECAL_DOCS_EXECUTE", "force")
nb_execution_timeout = int(os.environ.get("BEETLECAL_DOCS_TIMEOUT", "900"))  # seconds per cell
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_execution_cache_path = str(DOCS / "_build" / ".jupyter_cache")
nb_merge_streams = True

# -- HTML --------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"beetlecal {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
html_theme_options = {"navigation_with_keys": True}

# Every cross-reference must resolve (a broken link to a page or a name fails the -W build), except
# to the libraries whose pages this site does not have (no intersphinx: the build stays offline).
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|pandas|matplotlib|collections|typing|os|pathlib)(\..*)?"),
    (r"py:class", r"ArrayLike|NDArray|ParamsLike"),  # numpy.typing's and the package's aliases
    # Named in docstrings by their defining module's name; documented under their public names.
    (r"py:mod", r"beetlecal\.(paper|testing)\..*"),
    (r"py:data", r"SYMMETRIC_NAMES|ORIENTATION_TOLERANCE_DEG|DEFAULT_MULTIPLES"),
    (r"py:func", r"_\w+"),  # a private helper a docstring names (its own sections are shown since)
]
suppress_warnings = ["mystnb.unknown_mime_type"]

beetlecal_docs.write_generated(DOCS)
