"""Where the tests find the project's files.

The tests run in two places: in the repository checkout (``python -m pytest``), and from
a copy of ``tests/`` beside an installed, non-editable wheel (``.ci/run``'s wheel
block), where imports resolve to the installed packages. Package data (configs,
recipes, shipped policies) is found through the installed packages; files that only
the repository holds (README.md, pyproject.toml, .ci/run, tools/) through
:func:`repo_file`, which skips the test, with the reason, outside a checkout.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

_PARENT = Path(__file__).resolve().parents[1]
#: the repository checkout holding these tests, or None (a copy beside a wheel)
REPO: Path | None = _PARENT if (_PARENT / "coordpf_env" / "__init__.py").is_file() else None


def repo_file(*parts: str) -> Path:
    """``REPO / parts``; skips the calling test when the tests run outside a checkout."""
    if REPO is None:
        pytest.skip(f"needs the repository checkout's {'/'.join(parts)} (the tests run from "
                    "a copy beside an installed wheel, which does not ship it)")
    return REPO.joinpath(*parts)


def package_dir(name: str) -> Path:
    """The folder of the imported package ``name`` (the checkout's or the installed one)."""
    module = importlib.import_module(name)
    assert module.__file__ is not None
    return Path(module.__file__).resolve().parent
