"""Sphinx configuration of the coordpf documentation site.

Build: ``pip install -e ".[docs]"`` then
``sphinx-build -W --keep-going -b html docs docs/_build/html``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path[:0] = [str(ROOT), str(DOCS / "_ext")]
os.environ.setdefault("MPLBACKEND", "Agg")

import coordpf_env  # noqa: E402  (after the path set-up above)

project = "coordpf"
author = "The coordpf developers"
copyright = "the coordpf developers, MIT license"
release = coordpf_env.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "coordpf_tables",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "task_v1/**",  # the ladder's result files (tables are copied into task_v1.md)
    # outputs of `python -m benchmarks.learners` and `coordpf bench`: their tables are
    # rendered from the JSON beside them (the coordpf-table directive), not read as pages
    "learners*/*.md",
    "results/*/*.md",
    "baselines/*/*.md",
    "graphs/*/*.md",
]

# MyST: $...$ / $$...$$ maths (docs/maths.md), anchors for the in-page links (#s1-vehicle)
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3
myst_dmath_double_inline = True
myst_fence_as_directive = ["math"]  # ```math blocks, as GitHub renders them too
# links from docs/maths.md to repository files outside the site (../CHANGELOG.md) stay text
nitpick_ignore_regex = [("myst", r".*/(CHANGELOG|CONTRIBUTING|README)")]

# autodoc + napoleon: the Google-style docstrings of the public modules
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["ray"]
autodoc_inherit_docstrings = False  # a method without a docstring is not given its base's
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # "Attributes:" as fields, not a second description of each field

html_theme = "furo"
html_title = f"coordpf {release}"
html_static_path: list[str] = []
