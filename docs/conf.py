"""Sphinx configuration of the nbo_casadi documentation site.

Build from the repository root (as ``.ci/run`` does)::

    pip install -e ".[docs]" && sphinx-build -W --keep-going -b html docs docs/_build/html

The checkout being built is documented, whatever copy of the package is installed: its root
goes first on ``sys.path``, for autodoc and for the gallery's examples (run in this process).
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from pathlib import Path

from sphinx.util import logging

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path[:0] = [str(ROOT), str(DOCS)]  # the package, and _gallery for sphinx-gallery's hooks

# the gallery runs uncompiled (no gcc in a docs build), one solver thread per solve
os.environ["NBO_COMPILE"] = "0"
os.environ.setdefault("OMP_NUM_THREADS", "1")

import nbo_casadi  # noqa: E402
from nbo_casadi.scenario import keys_markdown  # noqa: E402

project = "nbo_casadi"
author = "the nbo_casadi authors"
copyright = "the nbo_casadi authors, MIT licence"
release = version = nbo_casadi.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "data", "Thumbs.db", ".DS_Store"]  # data: study results of record
templates_path: list[str] = []

html_theme = "furo"
html_title = f"nbo_casadi {release}"
html_static_path: list[str] = []

# ----- Markdown pages (myst-parser) ------------------------------------------------------------
myst_enable_extensions = ["colon_fence"]

# ----- the API reference (autodoc, napoleon) ---------------------------------------------------
autodoc_member_order = "bysource"
autodoc_typehints = "description"  # the signature stays short; types join each parameter
autodoc_typehints_description_target = "documented"
autodoc_preserve_defaults = True
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = True  # a Returns type is the return type (not added twice)
add_module_names = False  # each section names its module
toc_object_entries_show_parents = "hide"

# Nitpicky (-n): every cross-reference into nbo_casadi must resolve. The site is built
# without network, so there is no intersphinx for the Python, NumPy and CasADi manuals: the
# names of other projects that the type hints bring in are ignored, and only those.
_EXTERNAL = (
    r"(bool|int|float|str|bytes|dict|list|tuple|set|type|object|None|Any|Callable|"
    r"Sequence|Mapping|Iterable|Iterator|Path|pathlib\..*|collections\.abc\..*|typing\..*|"
    r"np\..*|numpy\..*|ca\..*|casadi\..*|optional)"
)
nitpicky = True  # as -n: the plain build command checks them too (CI)
nitpick_ignore_regex = [(r"py:(class|obj|data)", _EXTERNAL)]

# ----- the gallery (sphinx-gallery over examples/) ---------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r".*\.py",  # run every example
    "reset_argv": "_gallery.reset_argv",  # few steps, output under docs/_build
    "reset_modules": ("matplotlib", "_gallery.give_file"),
    "reset_modules_order": "both",
    "image_scrapers": ("matplotlib", "_gallery.saved_pngs"),
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "notebook_extensions": set(),  # no notebooks: the examples are scripts of a checkout
    "remove_config_comments": True,
    "min_reported_time": 1,
    "write_computation_times": False,
}

# ----- generated pages -------------------------------------------------------------------------
logger = logging.getLogger(__name__)


def _current_key_reference(app, docname: str, source: list[str]) -> None:
    """The scenario key reference is built from the declarations in nbo_casadi/scenario.py,
    so the page cannot go stale; a checked-in docs/scenario_keys.md that differs is a
    warning (an error under -W)."""
    if docname != "scenario_keys":
        return
    fresh = keys_markdown()
    if source[0] != fresh:
        logger.warning(
            "docs/scenario_keys.md is not current: regenerate it with "
            "`python -m nbo_casadi.scenario > docs/scenario_keys.md` (the page is built "
            "from the declarations)",
            location=docname,
        )
    source[0] = fresh


def _every_figure_shown(app, docname: str, source: list[str]) -> None:
    """Every PNG in docs/figures is on the figures page: a new figure is a warning until it
    is placed there."""
    if docname != "figures":
        return
    for png in sorted((DOCS / "figures").glob("*.png")):
        if f"figures/{png.name}" not in source[0]:
            logger.warning(f"docs/figures/{png.name} is not on the figures page", location=docname)


# ----- cross-references by binding ------------------------------------------------------------
def _bound_object(dotted: str):
    """The object that ``dotted`` names in Python (a module and attributes of it), or None."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for name in parts[cut:]:
                obj = getattr(obj, name)
        except AttributeError:
            return None
        return obj
    return None


def _defined_name(obj) -> str | None:
    """Where ``obj`` is defined (``module.qualname``): the name it is documented under."""
    obj = getattr(obj, "fget", obj)  # a property: its getter
    if inspect.ismodule(obj):
        return obj.__name__
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if module and qualname and module.startswith("nbo_casadi"):
        return f"{module}.{qualname}"
    return None


def _resolve_by_binding(app, env, node, contnode):
    """A docstring names things as its module's code does: ``Scenario`` in nbo_casadi.api
    is the class imported there, ``nbo_casadi.make_scenario`` is nbo_casadi.api's, and
    ``NBOProblem.solve`` in nbo_casadi.inspection is nbo_casadi.nbo's. Where the Python
    domain finds no object under the name written, the reference goes to the object that
    name is bound to in the referring module (or at top level), documented where it is
    defined; names bound to nothing documented stay unresolved (nitpicky warns)."""
    if node.get("refdomain") != "py" or not node.get("reftarget"):
        return None
    target = node["reftarget"].lstrip("~.")
    scopes = [node.get("py:module"), None]
    if node.get("py:module") and node.get("py:class"):
        scopes.insert(0, f"{node['py:module']}.{node['py:class']}")
    for scope in scopes:
        defined = _defined_name(_bound_object(f"{scope}.{target}" if scope else target))
        if defined is None or defined == target:
            continue
        domain = env.domains["py"]
        found = domain.resolve_xref(
            env, node["refdoc"], app.builder, node["reftype"], defined, node, contnode
        )
        if found is not None:
            return found
    return None


def setup(app):
    app.connect("source-read", _current_key_reference)
    app.connect("source-read", _every_figure_shown)
    app.connect("missing-reference", _resolve_by_binding)
