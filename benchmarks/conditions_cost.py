"""What the operating conditions (SPEC S8) cost per step of :class:`~coordpf_env.task.FleetTask`.

Two measurements, each as ratios taken side by side in one run (the machine's speed
drifts up to 2x from minute to minute, so absolute rates from different minutes do not
compare):

1. **Each condition on** (this checkout): the step of the ``paper`` scenario (N = 2;
   ``--scenario``) with conditions off, with each condition of the ``paper_*`` presets
   on alone (constant current, sensing noise, actuator lag, the lossy sigma_1 link; the
   slowly varying Gauss-Markov current of ``paper_harsh`` as its own variant) and with
   all of them on (``paper_harsh``), for W = 1 and W = 1024 worlds. Within a repeat the
   variants are timed one after the other (the order rotated between repeats); each
   variant's ratio to "off" is taken within its repeat, and the table gives the median
   ratio over repeats and its range.
2. **Conditions off against another checkout** (``--compare TREE``, e.g. a worktree of
   the commit before S8): the "off" step timed in a subprocess with ``PYTHONPATH=TREE``
   and in one with this checkout, alternating A/B ``--rounds`` times; the ratio of each
   round (this / TREE) and their median and range.

The step is ``FleetTask.step`` (the env's step rules: conditions, integration, frame,
observation, reward) with fixed small random commands; every 500 steps the batch goes
back to its start state, so no world leaves its path's corridor and nothing re-draws.

Usage::

    python -m benchmarks.conditions_cost                         # both tables (~2 min)
    python -m benchmarks.conditions_cost --compare /work/wt/pre-s8
    python -m benchmarks.conditions_cost --quick                 # smoke run
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

# only what existed before S8 is imported at module level: the --worker mode runs this
# file against an older checkout
from benchmarks.env_throughput import machine
from coordpf_env.commandline import CommandParser
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.task import FleetTask

#: variant -> the preset whose conditions it takes (None: conditions off)
VARIANTS: dict[str, str | None] = {
    "off": None, "current": "paper_current", "current (Gauss-Markov)": "paper_harsh",
    "noisy": "paper_noisy", "lag": "paper_lag", "lossy": "paper_lossy",
    "all (harsh)": "paper_harsh",
}
WORLDS = (1, 1024)
RESTART_EVERY = 500
HERE = FsPath(__file__).resolve().parents[1]


def variant_scenario(base: Scenario, variant: str) -> Scenario:
    """``base`` under a variant's conditions (horizon long enough never to truncate)."""
    sc = dataclasses.replace(base, horizon=1000.0)
    preset = VARIANTS[variant]
    if preset is None:
        return sc
    from coordpf_env.conditions import Conditions  # S8: not in older checkouts

    cond = get_scenario(preset).conditions
    assert cond is not None
    if variant.startswith("current"):
        cond = Conditions(current=cond.current)
    return dataclasses.replace(sc, conditions=cond)


class Stepper:
    """Times ``FleetTask.step`` of one scenario and world count."""

    def __init__(self, scenario: Scenario, worlds: int) -> None:
        self.task = FleetTask(scenario, worlds)
        rng = np.random.default_rng(0)
        self.start = self.task.reset(rng)[0]
        self.action = rng.uniform(-0.2, 0.2, (worlds, scenario.n_vehicles, 2))
        self.state = self.start
        self.count = 0
        for _ in range(20):  # warm-up
            self.step()

    def step(self) -> None:
        self.count += 1
        res = self.task.step(self.state, self.action)
        self.state = self.start if self.count % RESTART_EVERY == 0 else res.state

    def seconds_per_step(self, budget: float) -> float:
        """Wall seconds per step over at least ``budget`` seconds."""
        n, t0 = 0, time.perf_counter()
        while True:
            for _ in range(10):
                self.step()
            n += 10
            elapsed = time.perf_counter() - t0
            if elapsed >= budget:
                return elapsed / n


def side_by_side(base: Scenario, variants: Sequence[str], worlds: int, budget: float,
                 repeats: int) -> dict[str, list[float]]:
    """Seconds per step of every variant in each repeat, the variants interleaved (their
    order rotated by one per repeat)."""
    steppers = {v: Stepper(variant_scenario(base, v), worlds) for v in variants}
    out: dict[str, list[float]] = {v: [] for v in variants}
    order = list(variants)
    for k in range(repeats):
        rot = order[k % len(order):] + order[: k % len(order)]
        for v in rot:
            out[v].append(steppers[v].seconds_per_step(budget))
    return out


def summary(ratios: Sequence[float]) -> str:
    """``median [min, max]`` of ratios."""
    return f"{statistics.median(ratios):.3f} [{min(ratios):.3f}, {max(ratios):.3f}]"


def cost_table(base: Scenario, budget: float, repeats: int) -> tuple[list[str], dict[str, Any]]:
    """Markdown rows of measurement 1 and its raw numbers."""
    variants = list(VARIANTS)
    raw: dict[str, Any] = {}
    cols = []
    for w in WORLDS:
        times = side_by_side(base, variants, w, budget, repeats)
        raw[str(w)] = times
        cols.append(times)
        print(f"  W = {w}: done", file=sys.stderr, flush=True)
    head = "| conditions | " + " | ".join(
        f"W = {w}: us/step (median) | W = {w}: / off, median [range]" for w in WORLDS) + " |"
    lines = [head, "|---|" + "---:|---:|" * len(WORLDS)]
    for v in variants:
        cells = []
        for times in cols:
            ratio = [t / o for t, o in zip(times[v], times["off"], strict=True)]
            cells += [f"{1e6 * statistics.median(times[v]):,.1f}", summary(ratio)]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return lines, raw


def worker(scenario: str, worlds: Sequence[int], budget: float, repeats: int) -> int:
    """``--worker``: the "off" step of this interpreter's coordpf_env, as JSON on stdout."""
    import coordpf_env

    base = get_scenario(scenario)
    times: dict[str, list[float]] = {}
    for w in worlds:
        st = Stepper(variant_scenario(base, "off"), w)
        times[str(w)] = [st.seconds_per_step(budget) for _ in range(repeats)]
    tree = str(FsPath(coordpf_env.__file__).resolve().parents[1])
    print(json.dumps({"tree": tree, "times": times}))
    return 0


def _run_worker(tree: FsPath, scenario: str, budget: float, repeats: int) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, str(FsPath(__file__).resolve()), "--worker", "--scenario", scenario,
           "--seconds", str(budget), "--repeats", str(repeats)]
    done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"worker in {tree} failed: {done.stderr.strip()[-500:]}")
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    if FsPath(doc["tree"]) != tree.resolve():
        raise RuntimeError(f"worker meant for {tree} imported coordpf_env from {doc['tree']}")
    return doc


def compare_table(other: FsPath, scenario: str, budget: float, repeats: int,
                  rounds: int) -> tuple[list[str], dict[str, Any]]:
    """Markdown rows of measurement 2 (this checkout / ``other``, conditions off)."""
    raw: dict[str, Any] = {"this": [], "other": []}
    for k in range(rounds):  # A/B, then B/A: neither side always runs first
        pair = (("other", other), ("this", HERE))
        for key, tree in pair if k % 2 == 0 else pair[::-1]:
            raw[key].append(_run_worker(tree, scenario, budget, repeats)["times"])
        print(f"  round {k + 1}/{rounds}: done", file=sys.stderr, flush=True)
    lines = ["| W | this checkout: us/step (median) | other: us/step (median) "
             "| this / other per round: median [range] |", "|---:|---:|---:|---:|"]
    for w in WORLDS:
        a = [statistics.median(r[str(w)]) for r in raw["this"]]
        b = [statistics.median(r[str(w)]) for r in raw["other"]]
        ratio = [x / y for x, y in zip(a, b, strict=True)]
        lines.append(f"| {w} | {1e6 * statistics.median(a):,.1f} | "
                     f"{1e6 * statistics.median(b):,.1f} | {summary(ratio)} |")
    return lines, raw


def main(argv: list[str] | None = None) -> int:
    p = CommandParser(prog="python -m benchmarks.conditions_cost",
                      description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper", help="scenario preset (default paper, N = 2)")
    p.add_argument("--seconds", type=float, default=0.4, help="wall time per timing [s]")
    p.add_argument("--repeats", type=int, default=7, help="repeats of the interleaved timings")
    p.add_argument("--compare", type=FsPath, default=None, metavar="TREE",
                   help="another checkout to time the conditions-off step against")
    p.add_argument("--rounds", type=int, default=6, help="A/B rounds of --compare")
    p.add_argument("--skip-variants", action="store_true", help="only the --compare table")
    p.add_argument("--json", type=FsPath, default=None, help="write the raw timings here")
    p.add_argument("--quick", action="store_true", help="smoke run (short timings)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.seconds <= 0 or a.repeats < 1 or a.rounds < 1:
        p.error(f"--seconds must be > 0 and --repeats, --rounds >= 1, got {a.seconds}, "
                f"{a.repeats}, {a.rounds}")
    if a.compare is not None and not (a.compare / "coordpf_env" / "task.py").is_file():
        p.error(f"--compare {str(a.compare)!r} is not a coordpf checkout (no coordpf_env/task.py)")
    if a.quick:
        a.seconds, a.repeats, a.rounds = 0.02, 2, 2
    if a.worker:
        return worker(a.scenario, WORLDS, a.seconds, a.repeats)
    base = get_scenario(a.scenario)
    raw: dict[str, Any] = {"scenario": a.scenario, "seconds": a.seconds, "repeats": a.repeats,
                           "machine": machine()}
    if not a.skip_variants:
        lines, raw["variants"] = cost_table(base, a.seconds, a.repeats)
        print(f"FleetTask.step of {a.scenario!r} (N = {base.n_vehicles}), each condition on "
              f"alone and all on; {a.repeats} interleaved repeats of {a.seconds} s per cell\n")
        print("\n".join(lines))
    if a.compare is not None:
        lines, raw["compare"] = compare_table(a.compare, a.scenario, a.seconds, a.repeats,
                                              a.rounds)
        print(f"\nConditions off: this checkout against {a.compare} ({a.rounds} alternating "
              f"rounds, each a subprocess timing {a.repeats} x {a.seconds} s per W)\n")
        print("\n".join(lines))
    print(f"\nmachine: {machine()}")
    if a.json is not None:
        a.json.write_text(json.dumps(raw, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
