"""Throughput of the batched fleet core against a naive per-vehicle Python loop.

Measures agent-steps per second (worlds x vehicles x control steps per second of
wall time) of :meth:`coordpf_env.core.FleetCore.step` (normalised actions in) for sizes
from 1 x 2 to 4096 x 4, side by side in one run with a plain Python loop over every vehicle that
does the same maths with scalar ``math`` functions: S1 unicycle, S2 target law,
S3 offset geometry, the same RK4 with the command held, the same clipping. The loop
is checked against the core before timing (same start, same commands).

Both use a counter-clockwise circle of radius 50 m (the ``paper`` path, whose scalar
geometry the loop writes out), random starts and uniformly random actions (physical
commands within the limits), drawn before timing.

A second table times each vehicle model (SPEC S9: kinematic, dynamic_unicycle,
auv3dof) on the same scenario, interleaved, with the ratio to the kinematic model.

Usage::

    python benchmarks/core_throughput.py          # full run (about 45 s)
    python benchmarks/core_throughput.py --quick  # smoke run (a few seconds)
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from dataclasses import replace

import numpy as np

from coordpf_env.core import FleetCore, FleetState
from coordpf_env.paths import Circle
from coordpf_env.scenario import SCENARIOS, RandomStart, Scenario
from coordpf_env.vehicles import VEHICLE_NAMES, as_vehicle

SIZES = ((1, 2), (16, 2), (256, 2), (1024, 4), (4096, 4))
OFFSETS = {2: (0.0, 7.0), 4: (0.0, 7.0, -7.0, 14.0)}
RESTART_EVERY = 100  # steps; random commands would otherwise wander far off the paths
#: sizes of the per-model table (S9)
MODEL_SIZES = ((1, 2), (256, 2), (4096, 4))


def bench_scenario(n_vehicles: int) -> Scenario:
    """The paper's circle with ``n_vehicles`` (2 or 4) and seeded random starts."""
    return replace(SCENARIOS["paper"], name=f"bench{n_vehicles}", offsets=OFFSETS[n_vehicles],
                   along_offsets=None, start=RandomStart(sigma0=(0.0, 300.0)))


class LoopFleet:
    """The same vector field and RK4 as :class:`FleetCore`, one vehicle at a time."""

    def __init__(self, scenario: Scenario) -> None:
        path = scenario.path
        if not isinstance(path, Circle):
            raise ValueError(f"the loop baseline writes out a Circle only, got {path!r}")
        self.cx, self.cy = path.center
        self.radius, self.start_angle, self.dirn = path.radius, path.start_angle, path.direction
        self.offsets = scenario.offsets
        self.k1, self.dt, self.substeps = scenario.k1, scenario.dt, scenario.substeps
        lim = scenario.limits
        self.a_max, self.r_max, self.v_max = lim.a_max, lim.r_max, lim.v_max

    def derivative(self, q: list[float], a: float, r: float, d: float) -> list[float]:
        x, y, psi, v, sigma = q
        phi = self.start_angle + self.dirn * sigma / self.radius  # S3 baseline point
        cp, sp = math.cos(phi), math.sin(phi)
        ct, st = -self.dirn * sp, self.dirn * cp
        stretch = 1.0 - d * self.dirn / self.radius
        px = self.cx + self.radius * cp - d * st  # offset path p + d n
        py = self.cy + self.radius * sp + d * ct
        cpsi, spsi = math.cos(psi), math.sin(psi)
        s_e = (x - px) * ct + (y - py) * st  # S2
        s_dot = self.k1 * s_e + v * (cpsi * ct + spsi * st)
        blocked = (v <= 0.0 and a < 0.0) or (v >= self.v_max and a > 0.0)
        return [v * cpsi, v * spsi, r, 0.0 if blocked else a, s_dot / stretch]

    def step(self, q: list[list[list[float]]], accel: np.ndarray, yaw: np.ndarray) -> None:
        """Advance every (world, vehicle) state list in place by one control period."""
        h = self.dt / self.substeps
        for w, world in enumerate(q):
            for i, s in enumerate(world):
                a = min(max(float(accel[w, i]), -self.a_max), self.a_max)
                r = min(max(float(yaw[w, i]), -self.r_max), self.r_max)
                d = self.offsets[i]
                for _ in range(self.substeps):
                    k1 = self.derivative(s, a, r, d)
                    k2 = self.derivative([s[j] + 0.5 * h * k1[j] for j in range(5)], a, r, d)
                    k3 = self.derivative([s[j] + 0.5 * h * k2[j] for j in range(5)], a, r, d)
                    k4 = self.derivative([s[j] + h * k3[j] for j in range(5)], a, r, d)
                    s = [s[j] + h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
                         for j in range(5)]
                    s[3] = min(max(s[3], 0.0), self.v_max)
                world[i] = s


def to_lists(state: FleetState) -> list[list[list[float]]]:
    q = state.q  # (5, W, N)
    return [[list(map(float, q[:, w, i])) for i in range(q.shape[2])] for w in range(q.shape[1])]


def commands(core: FleetCore, rng: np.random.Generator, steps: int) -> np.ndarray:
    """Uniform random normalised actions (steps, W, N, 2): commands within the model's
    bounds (S1: a, r; S9: F, N)."""
    return rng.uniform(-1.0, 1.0, (steps, core.num_worlds, core.n, 2))


def physical(core: FleetCore, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The physical commands of normalised actions (..., 2) (the loop's inputs)."""
    return action[..., 0] * core.input_max[0], action[..., 1] * core.input_max[1]


def model_table(budget: float, rounds: int) -> list[tuple[str, str, float, float]]:
    """(size, model, median agent-steps/s, ratio to kinematic) of FleetCore.step per
    vehicle model (S9), the models interleaved in each of ``rounds`` rounds so that the
    machine's drift hits them alike."""
    rng = np.random.default_rng(0)
    out = []
    for worlds, n in MODEL_SIZES:
        cores = {m: FleetCore(replace(bench_scenario(n), vehicle=as_vehicle(m)), worlds)
                 for m in VEHICLE_NAMES}
        rates: dict[str, list[float]] = {m: [] for m in VEHICLE_NAMES}
        for _ in range(rounds):
            for m, core in cores.items():
                rates[m].append(time_batched(core, rng, budget))
        base = float(np.median(rates["kinematic"]))
        for m in VEHICLE_NAMES:
            med = float(np.median(rates[m]))
            out.append((f"{worlds} x {n}", m, med, med / base))
    return out


def check_agreement(scenario: Scenario, steps: int = 20) -> float:
    """Max |loop - core| over the state after ``steps`` identical steps."""
    core = FleetCore(scenario, 3)
    rng = np.random.default_rng(1)
    state = core.initial_state(rng)
    action = commands(core, rng, steps)
    loop, q = LoopFleet(scenario), to_lists(state)
    for k in range(steps):
        state, _ = core.step(state, action[k])
        loop.step(q, *physical(core, action[k]))
    return float(np.max(np.abs(np.moveaxis(np.array(q), -1, 0) - state.q)))


def time_batched(core: FleetCore, rng: np.random.Generator, budget: float) -> float:
    """Agent-steps per second of FleetCore.step."""
    start = core.initial_state(rng)
    action = commands(core, rng, RESTART_EVERY)
    core.step(start, action[0])  # warm-up
    steps, state = 0, start
    t0 = time.perf_counter()
    while True:
        k = steps % RESTART_EVERY
        state, _ = core.step(start if k == 0 else state, action[k])
        steps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= budget and steps >= 3:
            return steps * core.num_worlds * core.n / elapsed


def time_loop(core: FleetCore, rng: np.random.Generator, budget: float) -> float:
    """Agent-steps per second of the per-vehicle loop (at least one step)."""
    loop = LoopFleet(core.scenario)
    start = core.initial_state(rng)
    acc, yaw = physical(core, commands(core, rng, RESTART_EVERY))
    steps, q = 0, to_lists(start)
    t0 = time.perf_counter()
    while True:
        k = steps % RESTART_EVERY
        if k == 0:
            q = to_lists(start)
        loop.step(q, acc[k], yaw[k])
        steps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= budget:
            return steps * core.num_worlds * core.n / elapsed


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> str:
    return (f"{platform.platform()}; CPU {cpu_model()} ({os.cpu_count()} logical cores); "
            f"Python {platform.python_version()}; numpy {np.__version__}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short timing budgets (smoke run)")
    args = parser.parse_args(argv)
    budget = 0.05 if args.quick else 1.0
    err = check_agreement(bench_scenario(4))
    if err > 1e-9:
        print(f"loop and core disagree by {err:.3g}: the comparison would be unfair",
              file=sys.stderr)
        return 1
    rng = np.random.default_rng(0)
    rows = []
    for worlds, n in SIZES:
        core = FleetCore(bench_scenario(n), worlds)
        batched = time_batched(core, rng, budget)
        loop = time_loop(core, rng, budget)
        rows.append((f"{worlds} x {n}", worlds * n, batched, loop, batched / loop))
        print(f"  {worlds:5d} x {n}: batched {batched:12.4g}, loop {loop:10.4g} agent-steps/s",
              file=sys.stderr, flush=True)
    sc = bench_scenario(2)
    print(f"FleetCore.step throughput (dt = {sc.dt} s, RK4 x {sc.substeps} sub-step, "
          f"random commands; loop and core agree to {err:.1e}; timing budget {budget} s "
          "per cell)\n")
    print("| worlds x vehicles | agents | batched agent-steps/s | loop agent-steps/s | speed-up |")
    print("|---|---:|---:|---:|---:|")
    for size, agents, batched, loop, ratio in rows:
        print(f"| {size} | {agents} | {batched:,.0f} | {loop:,.0f} | {ratio:,.1f}x |")
    models = model_table(budget / 2, 1 if args.quick else 5)
    print("\nPer vehicle model (S9; random commands within each model's bounds; median of "
          f"{1 if args.quick else 5} interleaved rounds of {budget / 2} s per cell):\n")
    print("| worlds x vehicles | model | agent-steps/s | vs kinematic |")
    print("|---|---|---:|---:|")
    for size, model, med, ratio in models:
        print(f"| {size} | {model} | {med:,.0f} | {ratio:.2f}x |")
    print(f"\nMachine: {machine()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
