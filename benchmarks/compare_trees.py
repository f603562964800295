"""Throughput of two checkouts side by side, in one run: the ratio of their medians per cell.

Runs throughput benchmarks (each a ``python -m`` module that prints markdown tables)
in each checkout with that checkout's own sources (``PYTHONPATH`` set to it, so each
tree measures its own API), alternating the trees round by round so that a machine
whose speed drifts affects both alike. Every numeric cell of every table row is read
back (``table title / row / column``); the report gives, per cell, the median of each
tree and the ratio ``other / base``.

Usage::

    python -m benchmarks.compare_trees --base ../main --other . --rounds 3
        [--bench "benchmarks.peers --no-vmas --no-mpe --rounds 1"] ...

The default benchmarks are ``benchmarks.peers`` (coordpf's cells only),
``benchmarks.env_throughput`` and ``benchmarks.core_throughput``.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import time

import numpy as np

DEFAULT_BENCHES = (
    "benchmarks.peers --no-vmas --no-mpe --rounds 1 --seconds 1.0",
    "benchmarks.env_throughput --rounds 1 --seconds 1.0",
    "benchmarks.core_throughput",
)
_NUMBER = re.compile(r"^-?[\d,]+(\.\d+)?")


def cells(text: str) -> dict[str, float]:
    """Every numeric cell of the markdown tables in ``text``: 'title / row / column' -> value.

    A table's title is the last non-table line before it; a cell's number is the
    leading number of its text (``12,345 (1.02x)`` reads 12345).
    """
    out: dict[str, float] = {}
    title, header = "", None
    for line in text.splitlines():
        s = line.strip()
        if not s.startswith("|"):
            header = None
            if s:
                title = s[:60]
            continue
        parts = [p.strip() for p in s.strip("|").split("|")]
        if header is None:
            header = parts
            continue
        if all(set(p) <= set("-: ") for p in parts):
            continue
        for col, value in zip(header[1:], parts[1:], strict=False):
            m = _NUMBER.match(value.replace(" ", ""))
            if m and any(ch.isdigit() for ch in m.group(0)):
                out[f"{title} / {parts[0]} / {col}"] = float(m.group(0).replace(",", ""))
    return out


def run(tree: str, bench: str) -> dict[str, float]:
    """The cells of one benchmark run in ``tree``."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(tree), "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    args = [sys.executable, "-m", *shlex.split(bench)]
    done = subprocess.run(args, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{bench} failed in {tree}:\n{done.stderr[-3000:]}")
    return cells(done.stdout)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the checkout measured first (before)")
    parser.add_argument("--other", required=True, help="the checkout compared with it (after)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds")
    parser.add_argument("--bench", action="append",
                        help="a benchmark module and its arguments (repeatable)")
    args = parser.parse_args(argv)
    benches = args.bench or list(DEFAULT_BENCHES)
    trees = {"base": args.base, "other": args.other}
    got: dict[str, dict[str, list[float]]] = {"base": {}, "other": {}}
    started = time.perf_counter()
    for r in range(args.rounds):
        order = ("base", "other") if r % 2 == 0 else ("other", "base")
        for bench in benches:
            for who in order:
                for key, value in run(trees[who], bench).items():
                    got[who].setdefault(f"{bench.split()[0]}: {key}", []).append(value)
        print(f"round {r + 1}/{args.rounds} ({time.perf_counter() - started:.0f} s)",
              file=sys.stderr, flush=True)
    print(f"Medians of {args.rounds} alternating rounds; base = {args.base}, "
          f"other = {args.other}\n")
    print("| cell | base | other | other / base |")
    print("|---|---:|---:|---:|")
    for key in got["base"]:
        if key not in got["other"]:
            continue
        b, o = float(np.median(got["base"][key])), float(np.median(got["other"][key]))
        ratio = f"{o / b:.3f}" if b else "-"
        print(f"| {key} | {b:,.4g} | {o:,.4g} | {ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
