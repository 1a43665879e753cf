"""Sphinx configuration of the sipfbm site (build: `bash scripts/docs.sh`)."""

import os

import sipfbm

project = "sipfbm"
author = "the sipfbm developers"
copyright = "2026, the sipfbm developers"
release = version = sipfbm.__version__

extensions = [
    "myst_nb",                  # Markdown pages, and tutorials executed at build time
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",      # numpydoc-style docstrings
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax copied into _static: the maths render without a network
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}  # .rst first: autosummary writes .rst
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "README.md"]
root_doc = "index"

# API reference from the docstrings.
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}  # re-exports: once, where defined
autodoc_typehints = "description"
autodoc_member_order = "bysource"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True  # "Attributes" sections as fields: a NamedTuple's fields are not described twice

# MyST: heading anchors for the pages' [text](#anchor) links; $...$ maths.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath", "colon_fence"]

# Tutorials run at every build (they cannot rot); an error in a cell fails the build.
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
os.environ.setdefault("MPLBACKEND", "Agg")

html_theme = "furo"
html_title = f"sipfbm {release}"

# A short name in a docstring's type ("plan : Plan") that two modules define is linked to one of them;
# Sphinx warns of the ambiguity, which is not a broken link: those warnings (and only those) are off.
suppress_warnings = ["ref.python"]

# External links cannot be reached from the build machine: the link check skips them (internal links are
# checked by the build itself: a cross-reference or page link that does not resolve is a warning, an error here).
linkcheck_ignore = [r"https?://.*"]
