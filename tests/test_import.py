"""Importing coordpf_env changes no global state beyond its registrations and builds nothing
it does not need: presets are built on first use, numba's cache directory stays the
process's, the env's docstring is assembled when read."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_import_builds_no_preset_and_keeps_numbas_cache_dir() -> None:
    code = """
import numba
before = numba.config.CACHE_DIR
import coordpf_env
from coordpf_env import jit, step_kernel
from coordpf_env.scenario import SCENARIOS
assert numba.config.CACHE_DIR == before, (numba.config.CACHE_DIR, before)
assert SCENARIOS._built == {}, sorted(SCENARIOS._built)  # no preset built at import
assert len(SCENARIOS) == 21 and "paper" in SCENARIOS and "chain5_lossy" in SCENARIOS \
    and SCENARIOS._built == {}
paper = SCENARIOS["paper"]
assert SCENARIOS["paper"] is paper and sorted(SCENARIOS._built) == ["paper"]
if jit.CACHE_DIR is not None:  # our kernels are cached under our directory all the same
    path = step_kernel.integrate._cache._cache_path
    assert path.startswith(jit.CACHE_DIR), (path, jit.CACHE_DIR)
print("ok")
"""
    assert _run(code).strip().endswith("ok")


def test_a_numba_user_beside_us_keeps_its_cache_dir(tmp_path: Path) -> None:
    """Another package's cached function, declared after importing coordpf_env, is cached
    where numba puts it by default (beside its source), not in coordpf's directory."""
    (tmp_path / "theirs.py").write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef plus_one(x):\n    return x + 1\n")
    code = f"""
import sys
import coordpf_env
from coordpf_env import jit
sys.path.insert(0, {str(tmp_path)!r})
import theirs
path = theirs.plus_one._cache._cache_path
assert path.startswith({str(tmp_path)!r}), path
assert theirs.plus_one(1) == 2
print("ok")
"""
    assert _run(code).strip().endswith("ok")


def test_the_env_docstring_is_assembled_when_read() -> None:
    code = """
import coordpf_env
from coordpf_env.env import CoordPFParallelEnv, _class_doc
assert _class_doc.cache_info().currsize == 0  # not built at import
doc = CoordPFParallelEnv.__doc__
assert "## Observation Space" in doc and "| 0 | `s_e` |" in doc
import inspect
assert inspect.getdoc(CoordPFParallelEnv) == inspect.cleandoc(doc)
print("ok")
"""
    assert _run(code).strip().endswith("ok")
