"""Steps per second of the ParallelEnv beside the batched core it wraps, in one run.

For N in {2, 4, 8} vehicles (a preset with N formation offsets; default ``sine``):

- ParallelEnv, random actions (dict in/out, validation, infos, auto-reset);
- ParallelEnv, reference controller (the :func:`coordpf_env.rollout.rollout` loop body);
- ``FleetTask.step`` with one world (the env's step rules without the dict API);
- ``FleetCore.step`` with one world and with ``--worlds`` worlds (the integrator only).

Then the same cells (N = 2) for each vehicle model (SPEC S9: kinematic,
dynamic_unicycle, auv3dof), interleaved, with the ratio to the kinematic model, and
``FleetTask.step`` at task v1's period with reward v0 and with reward v1 (the cost of
reward v1, computed in numpy after the compiled step).
Prints markdown tables and the machine it ran on. Usage::

    python -m benchmarks.env_throughput [--preset sine] [--seconds 1.0] [--worlds 1024]
                                        [--rounds 3] [--no-models]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from collections.abc import Callable

import numpy as np

from baselines.lyapunov import lyapunov_policy
from coordpf_env.env import CoordPFParallelEnv
from coordpf_env.reward_v1 import task_v1
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.task import FleetTask
from coordpf_env.vehicles import VEHICLE_NAMES

#: formation offsets per fleet size (within the S3/S4 limits of the line and sine presets)
OFFSETS = {2: (0.0, 4.0), 4: (0.0, 4.0, -4.0, 8.0),
           8: (0.0, 2.0, -2.0, 4.0, -4.0, 6.0, -6.0, 8.0)}


def rate(step: Callable[[], None], seconds: float) -> float:
    """Calls of ``step`` per second, over at least ``seconds`` of wall time (after a warm-up)."""
    for _ in range(20):
        step()
    count, start = 0, time.perf_counter()
    while True:
        for _ in range(50):
            step()
        count += 50
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return count / elapsed


def env_rate(sc: Scenario, seconds: float, controller: bool) -> float:
    env = CoordPFParallelEnv(sc)
    rng = np.random.default_rng(0)
    policy = lyapunov_policy(sc)
    holder = {"obs": env.reset(seed=0)[0]}

    def step() -> None:
        if not env.agents:
            holder["obs"] = env.reset()[0]
        agents = env.agents
        if controller:
            act, _ = policy.predict(np.stack([holder["obs"][a] for a in agents]))
        else:
            act = rng.uniform(-1.0, 1.0, (len(agents), 2)).astype(np.float32)
        holder["obs"] = env.step({a: act[i] for i, a in enumerate(agents)})[0]

    return rate(step, seconds)


def task_rate(sc: Scenario, seconds: float, worlds: int = 1) -> float:
    task = FleetTask(sc, worlds)
    rng = np.random.default_rng(0)
    holder = {"state": task.reset(rng)[0]}
    action = rng.uniform(-1.0, 1.0, (worlds, sc.n_vehicles, 2))

    def step() -> None:
        res = task.step(holder["state"], action)
        holder["state"] = res.state
        task.core.reset_worlds(res.state, res.terminated | res.truncated, rng)

    return rate(step, seconds)


def core_rate(sc: Scenario, worlds: int, seconds: float) -> float:
    task = FleetTask(sc, worlds)
    core = task.core
    rng = np.random.default_rng(0)
    start = core.initial_state(rng)
    action = rng.uniform(-0.2, 0.2, (worlds, sc.n_vehicles, 2))
    holder = [start]
    count = [0]

    def step() -> None:
        count[0] += 1
        new, _ = core.step(holder[0], action)
        holder[0] = start if count[0] % 500 == 0 else new  # stay near the paths

    return rate(step, seconds)


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if "model name" in line)
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}, "
            f"Python {sys.version.split()[0]}, numpy {np.__version__}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="sine", help="scenario preset (line or sine)")
    parser.add_argument("--seconds", type=float, default=1.0, help="wall time per cell [s]")
    parser.add_argument("--worlds", type=int, default=1024, help="worlds of the batched core")
    parser.add_argument("--rounds", type=int, default=3,
                        help="interleaved rounds of the per-model table")
    parser.add_argument("--no-models", action="store_true",
                        help="skip the per-model table (S9)")
    args = parser.parse_args(argv)
    w = args.worlds
    print(f"env throughput, preset {args.preset!r} (horizon 1000 s, auto-reset), "
          f">= {args.seconds} s per cell\n")
    print(f"| N | env random [steps/s] | env reference [steps/s] | FleetTask W=1 [steps/s] "
          f"| FleetCore W=1 [steps/s] | FleetCore W={w} [world-steps/s] "
          f"| env random / FleetCore W=1 |")
    print("|---|---|---|---|---|---|---|")
    for n, offsets in OFFSETS.items():
        sc = get_scenario(args.preset, offsets=offsets, along_offsets=None, horizon=1000.0)
        env_random = env_rate(sc, args.seconds, controller=False)
        env_ref = env_rate(sc, args.seconds, controller=True)
        task1 = task_rate(sc, args.seconds)
        core1 = core_rate(sc, 1, args.seconds)
        core_w = core_rate(sc, w, args.seconds) * w
        print(f"| {n} | {env_random:,.0f} | {env_ref:,.0f} | {task1:,.0f} | {core1:,.0f} "
              f"| {core_w:,.0f} | {env_random / core1:.2f} |", flush=True)
    if not args.no_models:
        print(model_table(args.preset, args.seconds / 2, w, args.rounds))
    print(reward_table(args.preset, args.seconds / 2, w, args.rounds))
    print(f"\nmachine: {machine()}")
    return 0


def reward_table(preset: str, seconds: float, worlds: int, rounds: int) -> str:
    """``FleetTask.step`` of ``preset`` posed as task v1 with reward v1 and with reward v0
    (the same period and dynamics: the cost of reward v1 alone), N = 2, interleaved."""
    v1 = task_v1(get_scenario(preset, offsets=OFFSETS[2], along_offsets=None, horizon=1000.0))
    v0 = dataclasses.replace(v1, reward_v1=None)
    cells: dict[tuple[str, int], list[float]] = {}
    for _ in range(rounds):
        for label, sc in (("reward v0", v0), ("reward v1", v1)):
            for w in (1, worlds):
                cells.setdefault((label, w), []).append(task_rate(sc, seconds, w) * w)
    med = {k: float(np.median(v)) for k, v in cells.items()}
    lines = [f"\nFleetTask.step of {preset!r} at task v1's period, reward v0 against reward v1 "
             f"(median of {rounds} interleaved rounds; world-steps/s)\n",
             f"| reward | W=1 | W={worlds} |", "|---|---|---|"]
    for label in ("reward v0", "reward v1"):
        lines.append(f"| {label} | {med[(label, 1)]:,.0f} "
                     f"({med[(label, 1)] / med[('reward v0', 1)]:.2f}x) | "
                     f"{med[(label, worlds)]:,.0f} "
                     f"({med[(label, worlds)] / med[('reward v0', worlds)]:.2f}x) |")
    return "\n".join(lines)


def model_table(preset: str, seconds: float, worlds: int, rounds: int) -> str:
    """Each vehicle model (S9) on ``preset`` with N = 2, interleaved over ``rounds``
    rounds (medians; the ratios to the kinematic model are what to compare)."""
    cells: dict[str, dict[str, list[float]]] = {m: {} for m in VEHICLE_NAMES}
    for _ in range(rounds):
        for m in VEHICLE_NAMES:
            sc = get_scenario(preset, offsets=OFFSETS[2], along_offsets=None, horizon=1000.0,
                              vehicle=m)
            row = cells[m]
            for key, value in (
                    ("env random [steps/s]", env_rate(sc, seconds, controller=False)),
                    ("env reference [steps/s]", env_rate(sc, seconds, controller=True)),
                    ("FleetCore W=1 [steps/s]", core_rate(sc, 1, seconds)),
                    (f"FleetCore W={worlds} [world-steps/s]",
                     core_rate(sc, worlds, seconds) * worlds)):
                row.setdefault(key, []).append(value)
    keys = list(cells["kinematic"])
    lines = [f"\nPer vehicle model (S9), N = 2, median of {rounds} interleaved rounds of "
             f">= {seconds} s per cell; in brackets the ratio to the kinematic model "
             "(reference: S5 law, backstepping for the dynamic models)\n",
             "| model | " + " | ".join(keys) + " |",
             "|---|" + "---|" * len(keys)]
    base = {k: float(np.median(cells["kinematic"][k])) for k in keys}
    for m in VEHICLE_NAMES:
        vals = [float(np.median(cells[m][k])) for k in keys]
        lines.append(f"| {m} | " + " | ".join(f"{v:,.0f} ({v / base[k]:.2f}x)"
                                              for v, k in zip(vals, keys, strict=True)) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
