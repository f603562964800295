"""Cost of the G2 racetrack's clothoids in the simulator hot loop (SPEC S3).

Times :meth:`coordpf_env.core.FleetCore.step` (four ``path.pose`` calls per RK4 stage
set) on the ``racetrack`` preset with 1024 worlds, side by side in one run: the G2
stadium (clothoid transitions, the preset) against the same stadium as a G1 line/arc
chain (``transition=0``, the ``racetrack_g1`` stress case), and ``path.pose`` alone on
the (1024, 3) arc lengths the step evaluates. Rounds alternate between the two paths
and the fastest round's per-call time is reported (the least disturbed by other load
on a shared machine), so drift hits both alike.

Usage::

    python -m benchmarks.path_cost            # about 20 s
    python -m benchmarks.path_cost --quick    # a few seconds
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from coordpf_env.core import FleetCore
from coordpf_env.paths import racetrack
from coordpf_env.scenario import SCENARIOS

WORLDS = 1024


def _per_call(fn: Callable[[], object], calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds (smoke run)")
    parser.add_argument("--rounds", type=int, default=11, help="alternating rounds")
    parser.add_argument("--calls", type=int, default=40, help="calls per round")
    args = parser.parse_args()
    rounds, calls = (3, 10) if args.quick else (args.rounds, args.calls)
    base = SCENARIOS["racetrack"]
    variants = {"G2 (preset)": base,
                "G1 (transition=0)": dataclasses.replace(
                    base, path=racetrack(60.0, 25.0, transition=0.0))}
    jobs: dict[str, dict[str, Callable[[], object]]] = {}
    for name, sc in variants.items():
        core = FleetCore(sc, WORLDS)
        rng = np.random.default_rng(0)
        state = core.initial_state(rng)
        action = rng.uniform(-1.0, 1.0, (WORLDS, core.n, 2))
        sigma = state.q[4]
        jobs[name] = {"step": partial(core.step, state, action),
                      "pose": partial(sc.path.pose, sigma)}
    times: dict[tuple[str, str], list[float]] = {}
    for _ in range(rounds):
        for name, fns in jobs.items():
            for what, fn in fns.items():
                times.setdefault((name, what), []).append(_per_call(fn, calls))
    print(f"racetrack preset, {WORLDS} worlds x 3 vehicles, best of {rounds} rounds x "
          f"{calls} calls ({platform.processor() or platform.machine()}, numpy {np.__version__})")
    for what in ("step", "pose"):
        g2, g1 = (min(times[(n, what)]) for n in variants)
        print(f"  {what:5s} G2 {g2 * 1e3:8.3f} ms   G1 {g1 * 1e3:8.3f} ms   G2/G1 {g2 / g1:5.2f}")


if __name__ == "__main__":
    main()
