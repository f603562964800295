"""The documentation's code blocks: the fast tier runs here, every block is accounted for.

The slow tier (trainings, benchmarks) runs in the docs block of ``.ci/run``
(``python tools/docs_blocks.py --tier slow``).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from tests.sources import REPO

if REPO is None:
    pytest.skip("needs the repository checkout's docs/ and tools/docs_blocks.py (the tests run "
                "from a copy beside an installed wheel)", allow_module_level=True)
#: the README's install: the documentation's blocks train, load and plot
MISSING = [m for m in ("torch", "stable_baselines3", "matplotlib")
           if importlib.util.find_spec(m) is None]
ROOT = Path(__file__).resolve().parents[1]


def _load_tool():
    spec = importlib.util.spec_from_file_location("docs_blocks", ROOT / "tools" / "docs_blocks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["docs_blocks"] = module
    spec.loader.exec_module(module)
    return module


db = _load_tool()
BLOCKS = db.all_blocks()
FAST = [b for b in BLOCKS if b.tier == "fast"]
#: what each distinct script returned (the same command printed on two pages runs once)
_RUNS: dict[tuple[str, str], object] = {}


@pytest.mark.skipif(bool(MISSING), reason="the documentation's blocks assume the README's "
                    f"install ([rl] and [plot] extras); this interpreter lacks {MISSING}")
@pytest.mark.parametrize("block", FAST, ids=[b.id for b in FAST])
def test_fast_block_runs(block):
    key = (block.language, block.script)
    if key not in _RUNS:
        _RUNS[key] = db.run_block(block)
    res = _RUNS[key]
    assert res.returncode == 0, (f"{block.id} ({block.language}) failed:\n{block.script}\n"
                                 f"--- stdout\n{res.stdout[-4000:]}\n"
                                 f"--- stderr\n{res.stderr[-4000:]}")


def test_every_block_is_accounted_for():
    """Each python/bash block runs (fast or slow tier) or says why not; the counts."""
    counts = {t: sum(b.tier == t for b in BLOCKS) for t in ("fast", "slow", "skip")}
    print(f"{len(BLOCKS)} blocks: {counts}")
    assert counts["fast"] >= 10 and counts["slow"] >= 10
    for b in BLOCKS:
        if b.tier == "skip":
            assert len(b.skip) > 10, f"{b.id}: a skipped block needs a reason"
        assert b.script.strip(), f"{b.id}: empty block"
    # the pages the site is built from, the README and CONTRIBUTING all have blocks
    files = {b.file for b in BLOCKS}
    assert {"README.md", "CONTRIBUTING.md", "docs/quickstart.md", "docs/training.md"} <= files


def test_parser_reads_fences_markers_and_nested_fences(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "# t\n\n"
        "<!-- docs-test: skip needs a GPU; and more -->\n```bash\nnvidia-smi\n```\n\n"
        "<!-- docs-test: slow; run coordpf train ppo --timesteps 2048 --out r; ls r -->\n"
        "```bash\ncoordpf train ppo --timesteps 2000000 --out r\n```\n\n"
        "````markdown\n```python\nraise SystemExit(1)\n```\n````\n\n"
        "```python\nprint(1)\n```\n\n```json\n{}\n```\n")
    blocks = list(db.blocks_of(page, tmp_path))
    assert [(b.line, b.language, b.tier) for b in blocks] == [
        (4, "bash", "skip"), (9, "bash", "slow"), (19, "python", "fast")]
    assert blocks[0].skip == "needs a GPU; and more"
    assert blocks[1].script == "coordpf train ppo --timesteps 2048 --out r; ls r"
    assert blocks[2].script == "print(1)\n"


@pytest.mark.parametrize("body", ["skp x", "slow; skip reason", "run", "slow; walk x", ""])
def test_bad_markers_are_refused(body):
    with pytest.raises(ValueError, match="docs-test marker"):
        db.parse_marker(body, "page.md:3")


def test_a_failing_block_fails(tmp_path):
    """The runner reports a failure (it does not swallow exit codes or exceptions)."""
    bash = db.Block("x.md", 1, "bash", "true\nfalse\ntrue\n")
    py = db.Block("x.md", 5, "python", "import coordpf_env\nraise ValueError('boom')\n")
    variant = db.Block("x.md", 9, "bash", "true\n", variant="exit 3")
    assert db.run_block(bash, ROOT).returncode != 0   # -e: the middle command stops it
    res = db.run_block(py, ROOT)
    assert res.returncode != 0 and "boom" in res.stderr
    assert db.run_block(variant, ROOT).returncode == 3
    with pytest.raises(ValueError, match="marked skip"):
        db.run_block(db.Block("x.md", 1, "bash", "true\n", skip="a reason"), ROOT)
