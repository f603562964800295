"""What the compiled step costs before it runs: import time and the first use.

Each cell runs in a fresh interpreter (``python -c``), ``--repeats`` times (median):

- ``import coordpf_env`` (the registrations included), with the kernel cache warm
  and cold (the presets' paths call the compiled geometry while they are built);
- first use with a cold kernel cache: a new, empty ``NUMBA_CACHE_DIR``, then a
  ParallelEnv reset and one step of ``line`` (every kernel the ideal world needs is
  compiled and written to the cache), then the same for ``paper_harsh`` (the S8
  conditions' kernels) and ``paper_auv`` (S9: same kernels, nothing new);
- first use with a warm cache (the kernels loaded from disk);
- ``--compare DIR``: the import time of another checkout (e.g. the numpy core before
  the compiled step), in the same rounds.

Usage::

    python -m benchmarks.compile_cost [--repeats 3] [--compare ../coordpf-numpy]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

FIRST_USE = """
import time
t0 = time.perf_counter()
import numpy as np
from coordpf_env.env import CoordPFParallelEnv
t1 = time.perf_counter()
for name in {names!r}:
    env = CoordPFParallelEnv(name)
    env.reset(seed=0)
    env.step({{a: np.zeros(2, dtype=np.float32) for a in env.agents}})
print(t1 - t0, time.perf_counter() - t1)
"""


def run(code: str, root: str, env: dict[str, str] | None = None) -> list[float]:
    """Wall seconds printed by ``code`` run in a fresh interpreter in ``root``."""
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                         text=True, check=True,
                         env={**os.environ, "PYTHONPATH": root, **(env or {})})
    return [float(x) for x in out.stdout.split()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--compare", help="another checkout whose import time to measure too")
    args = parser.parse_args(argv)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    imp = "import time; t = time.perf_counter(); import coordpf_env; " \
          "print(time.perf_counter() - t)"
    cells: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        cells.setdefault("import coordpf_env [s]", []).append(run(imp, root)[0])
        if args.compare:
            cells.setdefault(f"import coordpf_env, {args.compare} [s]", []).append(
                run(imp, os.path.abspath(args.compare))[0])
        with tempfile.TemporaryDirectory() as cache:
            env = {"NUMBA_CACHE_DIR": cache}
            for label, names in (("line", ["line"]), ("+ paper_harsh (S8)", ["paper_harsh"]),
                                 ("+ paper_auv (S9)", ["paper_auv"])):
                imported, first = run(FIRST_USE.format(names=names), root, env)
                if label == "line":  # the presets' paths compile the geometry at import
                    cells.setdefault("import coordpf_env, cold cache [s]", []).append(imported)
                cells.setdefault(f"first step, cold cache, {label} [s]", []).append(first)
            _, warm = run(FIRST_USE.format(names=["line", "paper_harsh", "paper_auv"]), root, env)
            cells.setdefault("first steps of all three, warm cache [s]", []).append(warm)
    print(f"| cell | median of {args.repeats} | min | max |\n|---|---:|---:|---:|")
    for key, vals in cells.items():
        print(f"| {key} | {np.median(vals):.3f} | {min(vals):.3f} | {max(vals):.3f} |")
    from benchmarks.env_throughput import machine

    print(f"\nmachine: {machine()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
