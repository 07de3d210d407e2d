"""Sphinx configuration of fiberdesign's documentation: ``make docs`` builds it into out/docs/ (nothing is
written into docs/; tests/integration/test_docs.py builds it and fails on any warning)."""

import sys
from pathlib import Path

import fiberdesign

sys.path.insert(0, str(Path(__file__).parent / "_ext"))  # the project's own directive (cli_help.py)

project = "fiberdesign"
author = "the fiberdesign developers"
copyright = "2026, the fiberdesign developers (GPL-2.0-or-later)"
release = version = fiberdesign.__version__

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax", "cli_help"]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_ext", "**/.ipynb_checkpoints"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# the tutorial is kept without outputs and executed at every build, in a temporary folder (so that it
# writes nothing here), failing the build on an error
nb_execution_mode = "force"
nb_execution_in_temp = True
nb_execution_raise_on_error = True
nb_execution_timeout = 900

autodoc_member_order = "bysource"
napoleon_numpy_docstring = True
napoleon_google_docstring = False

html_theme = "alabaster"
html_title = f"fiberdesign {release}"
