"""Run the code blocks of the documentation, as printed or as their marked short variant.

Every fenced ``python`` and ``bash`` block of ``README.md``, ``CONTRIBUTING.md`` and the
site's pages (``docs/*.md``) is one of:

- run as printed (the default): a ``python`` block in a fresh interpreter, a ``bash``
  block with ``bash -euo pipefail``;
- run as its short variant, a marker comment on the line above the fence::

      <!-- docs-test: run coordpf train ppo --scenario paper --timesteps 2048 --out runs/paper -->

  (the variant is what CI runs: the printed block's command with a smaller budget);
- not run, with the reason: ``<!-- docs-test: skip needs a Ray cluster -->``.

``slow`` first in the marker (``<!-- docs-test: slow -->``, ``<!-- docs-test: slow; run
... -->``) puts a block in the slow tier, which ``.ci/run``'s docs block runs; the others
are the fast tier, which the test suite runs (``tests/test_docs_blocks.py``). Each block
runs in a new empty directory, with the repository's ``agents/`` linked in (the shipped
configs and recipes are read from there) and the repository first on ``PYTHONPATH``.

    python tools/docs_blocks.py --list                 # every block, its tier and status
    python tools/docs_blocks.py --tier slow -j 1       # run the slow tier
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the Markdown files whose blocks are tested
SOURCES = ("README.md", "CONTRIBUTING.md", "docs/*.md")
LANGUAGES = ("python", "bash")
MARKER = re.compile(r"^<!--\s*docs-test:\s*(?P<body>.*?)\s*-->\s*$")
FENCE = re.compile(r"^(?P<indent> {0,3})(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`]*)$")
#: seconds one block may run
TIMEOUT = {"fast": 300, "slow": 1200}


@dataclasses.dataclass(frozen=True)
class Block:
    """One fenced code block and what its marker says about it."""

    file: str
    line: int  # 1-based line of the opening fence
    language: str
    code: str
    variant: str | None = None  # the short variant run instead of ``code``
    skip: str | None = None  # why it is not run
    slow: bool = False

    @property
    def tier(self) -> str:
        return "skip" if self.skip is not None else ("slow" if self.slow else "fast")

    @property
    def id(self) -> str:
        return f"{self.file}:{self.line}"

    @property
    def script(self) -> str:
        """What runs: the variant, else the block as printed."""
        return self.variant if self.variant is not None else self.code


def parse_marker(body: str, where: str) -> tuple[str | None, str | None, bool]:
    """(variant, skip reason, slow) of a ``docs-test:`` marker: ``skip REASON``, or
    ``run COMMAND``, either after an optional ``slow;`` (the reason or the command is the
    rest of the marker, semicolons included)."""
    slow = False
    rest = body.strip()
    if rest == "slow" or rest.startswith("slow;"):
        slow, rest = True, rest[len("slow"):].lstrip(";").strip()
    word, _, tail = rest.partition(" ")
    tail = tail.strip()
    if word == "skip" and tail and not slow:
        return None, tail, False
    if word == "run" and tail:
        return tail, None, slow
    if not rest and slow:
        return None, None, True
    raise ValueError(f"{where}: docs-test marker {body!r} is none of 'skip REASON', "
                     "'[slow; ]run COMMAND', 'slow'")


def blocks_of(path: Path, root: Path = ROOT) -> Iterator[Block]:
    """The ``python`` and ``bash`` blocks of one Markdown file, with their markers."""
    rel = path.relative_to(root).as_posix()
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, info = m["fence"], m["info"].strip()
        start = i
        body: list[str] = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i][len(m["indent"]):])
            i += 1
        i += 1
        language = info.split()[0] if info else ""
        if language not in LANGUAGES:
            continue
        variant, skip, slow = None, None, False
        if start > 0 and (mk := MARKER.match(lines[start - 1].strip())):
            variant, skip, slow = parse_marker(mk["body"], f"{rel}:{start + 1}")
        yield Block(rel, start + 1, language, "\n".join(body) + "\n", variant, skip, slow)


def all_blocks(root: Path = ROOT) -> list[Block]:
    """Every tested block of :data:`SOURCES`, in file order."""
    files: list[Path] = []
    for pattern in SOURCES:
        files += sorted(root.glob(pattern))
    return [b for f in files if f.is_file() for b in blocks_of(f, root)]


def environment(root: Path = ROOT) -> dict[str, str]:
    """The environment a block runs in: the repository first on the path, this interpreter's
    scripts (``python``, ``coordpf``) first on ``PATH``, headless."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    scripts = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join([scripts, *filter(None, [env.get("PATH")])])
    env.update(MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy", OMP_NUM_THREADS="1",
               MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    return env


def run_block(block: Block, root: Path = ROOT, timeout: float | None = None
              ) -> subprocess.CompletedProcess[str]:
    """Run one block in a new directory; returns the finished process (output captured)."""
    if block.skip is not None:
        raise ValueError(f"{block.id} is marked skip: {block.skip}")
    with tempfile.TemporaryDirectory(prefix="coordpf-docs-") as tmp:
        (Path(tmp) / "agents").symlink_to(root / "agents")
        if block.language == "python" and block.variant is None:
            cmd = [sys.executable, "-c", block.code]
        else:
            cmd = ["bash", "-euo", "pipefail", "-c", block.script]
        return subprocess.run(cmd, cwd=tmp, env=environment(root), capture_output=True,
                              text=True, timeout=timeout or TIMEOUT[block.tier])


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: list the blocks or run a tier; exit status 1 if any block failed."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tier", choices=("fast", "slow", "all"), default="all")
    ap.add_argument("--list", action="store_true", help="list the blocks, run nothing")
    ap.add_argument("--only", default="", help="run the blocks whose id contains this text")
    args = ap.parse_args(argv)
    blocks = all_blocks()
    if args.list:
        for b in blocks:
            note = f"skip: {b.skip}" if b.skip else ("short variant" if b.variant else "as printed")
            print(f"{b.tier:5} {b.id:28} {b.language:6} {note}")
        counts = {t: sum(b.tier == t for b in blocks) for t in ("fast", "slow", "skip")}
        print(f"{len(blocks)} blocks: {counts['fast']} fast, {counts['slow']} slow, "
              f"{counts['skip']} skipped")
        return 0
    chosen = [b for b in blocks if b.tier != "skip" and args.tier in ("all", b.tier)
              and args.only in b.id]
    failed = 0
    for b in chosen:
        t0 = time.perf_counter()
        res = run_block(b)
        wall = time.perf_counter() - t0
        ok = res.returncode == 0
        failed += not ok
        print(f"{'ok  ' if ok else 'FAIL'} {b.tier:4} {b.id:28} {wall:6.1f} s", flush=True)
        if not ok:
            print(res.stdout[-3000:] + res.stderr[-3000:], flush=True)
    skipped = sum(b.tier == "skip" for b in blocks)
    print(f"docs: {len(chosen) - failed} passed, {failed} failed, {skipped} skipped")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
