"""coordpf beside its peers, MPE2 ``simple_spread`` and VMAS ``navigation``, in one run.

Needs the ``[peers]`` extra (``pip install -e .[peers]``: mpe2, vmas; VMAS runs on
torch). Every cell runs for ``--seconds`` of wall time per repetition; the
repetitions of all cells are interleaved (round 1 of every cell, then round 2, ...)
so that a machine whose speed drifts affects each cell alike, and the table shows
medians and the ratios of the medians. All on one thread (``torch.set_num_threads(1)``,
``OMP_NUM_THREADS=1``), random actions drawn beforehand from one seeded generator.

Cells:

- single world: coordpf's PettingZoo ``ParallelEnv`` (``line``, N = 3) and MPE2's
  ``simple_spread_v4`` ParallelEnv (N = 3, continuous actions, the same episode
  length as ours), dict in / dict out, auto-reset at episode ends: env-steps/s.
- batched: coordpf's SB3 ``VecEnv`` (``line`` with N = 4 vehicles per world, W
  worlds, so W * 4 slots = agents) and VMAS ``navigation`` (4 agents per env,
  collisions off, and on: with lidar), at 4,096, 16,384 and 65,536 agents:
  agent-steps/s. VMAS is stepped through its own ``Environment.step`` (torch
  tensors in and out, its ``max_steps`` unset, no resets); coordpf's VecEnv resets
  finished worlds inside the step, as SB3 requires.

``--profile N`` prints instead where coordpf's batched step spends its time at N
agents: the VecEnv step, ``FleetCore.advance``, and its two compiled passes alone
(``step_kernel.integrate``, ``step_kernel.evaluate`` with and without the reward), in
ns per agent-step.

Usage::

    python -m benchmarks.peers [--seconds 1.0] [--rounds 5] [--agents 4096 16384 65536]
                               [--no-vmas] [--no-mpe] [--json FILE] [--profile N]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from functools import partial

import numpy as np
from pettingzoo import ParallelEnv

from benchmarks.env_throughput import rate
from coordpf_env.env import CoordPFParallelEnv
from coordpf_env.scenario import Scenario, get_scenario

#: the single-world cell's fleet: the ``line`` preset's three vehicles
SINGLE_N = 3
#: vehicles per world of the batched cells (VMAS navigation's default 4 agents)
BATCH_N = 4
BATCH_OFFSETS = (0.0, 4.0, -4.0, 8.0)
#: pre-drawn random actions per cell, cycled
ACTION_BANK = 64


def single_scenario() -> Scenario:
    return get_scenario("line")


def parallel_rate(env: ParallelEnv, low: float, high: float, seconds: float) -> float:
    """env-steps/s of a PettingZoo ParallelEnv (N = 3) under pre-drawn uniform actions in
    [low, high], dict in / dict out, reset at episode ends."""
    env.reset(seed=0)
    agents = list(env.possible_agents)
    dim = env.action_space(agents[0]).shape[0]
    bank = np.random.default_rng(0).uniform(low, high, (ACTION_BANK, SINGLE_N, dim))
    bank = bank.astype(np.float32)
    k = [0]

    def step() -> None:
        if not env.agents:
            env.reset()
        a = bank[k[0] % ACTION_BANK]
        k[0] += 1
        env.step({agents[i]: a[i] for i in range(SINGLE_N)})

    return rate(step, seconds)


def coordpf_parallel(seconds: float) -> float:
    """coordpf ParallelEnv, ``line`` (N = 3), random actions: env-steps/s."""
    return parallel_rate(CoordPFParallelEnv(single_scenario()), -1.0, 1.0, seconds)


def mpe_parallel(seconds: float) -> float:
    """MPE2 ``simple_spread_v4`` ParallelEnv (N = 3, continuous), random actions."""
    from mpe2 import simple_spread_v4

    env = simple_spread_v4.parallel_env(N=SINGLE_N, continuous_actions=True,
                                        max_cycles=single_scenario().max_steps)
    return parallel_rate(env, 0.0, 1.0, seconds)


def coordpf_vec(agents: int, seconds: float) -> float:
    """coordpf SB3 VecEnv, ``line`` with 4 vehicles per world: agent-steps/s."""
    from agents.vec_env import CoordPFVecEnv

    sc = get_scenario("line", offsets=BATCH_OFFSETS, along_offsets=None)
    venv = CoordPFVecEnv(sc, n_worlds=agents // BATCH_N)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    bank = rng.uniform(-1.0, 1.0, (8, venv.num_envs, 2)).astype(np.float32)
    k = [0]

    def step() -> None:
        venv.step_async(bank[k[0] % 8])
        k[0] += 1
        venv.step_wait()

    return rate(step, seconds) * venv.num_envs


def vmas_navigation(agents: int, seconds: float, collisions: bool) -> float:
    """VMAS ``navigation`` (4 agents per env), torch on the CPU: agent-steps/s."""
    import torch
    import vmas

    envs = agents // BATCH_N
    env = vmas.make_env("navigation", num_envs=envs, device="cpu", continuous_actions=True,
                        seed=0, n_agents=BATCH_N, collisions=collisions)
    gen = torch.Generator().manual_seed(0)
    bank = [[torch.rand((envs, 2), generator=gen) * 2.0 - 1.0 for _ in range(BATCH_N)]
            for _ in range(8)]
    k = [0]

    def step() -> None:
        env.step(bank[k[0] % 8])
        k[0] += 1

    return rate(step, seconds) * agents


def profile(agents: int, repeats: int = 30, rounds: int = 3) -> str:
    """Where the batched step's time goes: ns per agent-step of its parts (medians)."""
    from agents.vec_env import CoordPFVecEnv
    from coordpf_env import step_kernel as SK
    from coordpf_env.reward import TERMS

    sc = get_scenario("line", offsets=BATCH_OFFSETS, along_offsets=None)
    w, n = agents // BATCH_N, BATCH_N
    venv = CoordPFVecEnv(sc, n_worlds=w)
    venv.seed(0)
    venv.reset()
    act = np.random.default_rng(0).uniform(-1.0, 1.0, (venv.num_envs, 2)).astype(np.float32)
    core = venv.blocks[0].task.core
    state = venv.blocks[0].worlds.state
    assert state is not None
    q, path, path_index, (fleet, vehicles) = state.q, *core.path.kernel, core.kernel
    a3 = act.reshape(w, n, 2).astype(np.float64)
    v1, v1_dot = core.leader(state.t)
    layout = core.observation_layout(False)
    cmd = np.zeros((w, n))
    out = [np.empty((SK.QUANTITIES, w, n)), np.empty((SK.EXTRA_ROWS, w, n)),
           np.empty((len(TERMS), w, n)), np.empty((w, n)), np.empty(w, dtype=np.bool_),
           np.empty((w, n, layout.rows.shape[0]), dtype=np.float32)]
    q_out = np.empty_like(q)

    def evaluate(rewarded: bool) -> None:
        SK.evaluate(path, path_index, fleet, vehicles, q, state.steps, v1, v1_dot, False,
                    SK.NO_MEASUREMENT, False, SK.NO_LINK, SK.NO_LINK, False, SK.NO_LINK,
                    False, SK.NO_INTEGRAL, a3, rewarded, *layout,
                    out[0], out[0], *out[1:])

    parts: dict[str, Callable[[], object]] = {
        "SB3 VecEnv step (all of it)": lambda: venv.step(act),
        "FleetCore.advance (one compiled call + numpy around it)":
            lambda: core.advance(state, a3),
        "step_kernel.integrate (RK4 of every vehicle)":
            lambda: SK.integrate(path, path_index, fleet, vehicles, q, cmd, cmd, False,
                                 SK.NO_MEASUREMENT, SK.NO_DRIFT, q_out),
        "step_kernel.evaluate (frame, S7 error, reward, observation)": lambda: evaluate(True),
        "step_kernel.evaluate without the reward": lambda: evaluate(False),
    }
    times: dict[str, list[float]] = {k: [] for k in parts}
    for _ in range(rounds):
        for key, fn in parts.items():
            fn()
            start = time.perf_counter()
            for _ in range(repeats):
                fn()
            times[key].append((time.perf_counter() - start) / repeats / agents * 1e9)
    lines = [f"\nwhere the time goes at {agents:,} agents (`line`, {w} worlds x {n}), median of "
             f"{rounds} rounds:\n", "| part | ns per agent-step |", "|---|---:|"]
    lines += [f"| {k} | {np.median(v):.0f} |" for k, v in times.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="wall time per cell [s]")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved repetitions")
    parser.add_argument("--agents", type=int, nargs="+", default=[4096, 16384, 65536],
                        help="agent counts of the batched cells (multiples of 4)")
    parser.add_argument("--no-vmas", action="store_true", help="skip the VMAS cells")
    parser.add_argument("--no-mpe", action="store_true", help="skip the MPE2 cell")
    parser.add_argument("--json", help="also write the raw rates to this JSON file")
    parser.add_argument("--profile", type=int, metavar="N",
                        help="only profile coordpf's batched step at N agents")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - the VMAS cells need it
        pass
    for a in [*args.agents, *([args.profile] if args.profile else [])]:
        if a % BATCH_N or a <= 0:
            parser.error(f"agent counts must be positive multiples of {BATCH_N}, got {a}")
    if args.profile:
        print(profile(args.profile))
        return 0
    sec = args.seconds
    cells: dict[str, Callable[[], float]] = {
        "coordpf ParallelEnv line N=3": partial(coordpf_parallel, sec)}
    if not args.no_mpe:
        cells["MPE2 simple_spread N=3"] = partial(mpe_parallel, sec)
    for a in args.agents:
        cells[f"coordpf VecEnv {a}"] = partial(coordpf_vec, a, sec)
        if not args.no_vmas:
            cells[f"VMAS navigation {a}"] = partial(vmas_navigation, a, sec, False)
            cells[f"VMAS navigation+collisions {a}"] = partial(vmas_navigation, a, sec, True)
    rates: dict[str, list[float]] = {k: [] for k in cells}
    started = time.perf_counter()
    for r in range(args.rounds):
        for key, cell in cells.items():
            rates[key].append(cell())
        print(f"round {r + 1}/{args.rounds} done ({time.perf_counter() - started:.0f} s)",
              flush=True)
    med = {k: float(np.median(v)) for k, v in rates.items()}
    print(report(med, args.agents, args.rounds, args.seconds))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rates": rates, "median": med, "machine": machine()}, fh, indent=1)
    return 0


def report(med: dict[str, float], agents: list[int], rounds: int, seconds: float) -> str:
    """Markdown tables of the medians and their ratios."""
    lines = [f"\nMedians of {rounds} interleaved rounds of >= {seconds} s per cell, one thread.\n",
             "| single world | env-steps/s | coordpf / peer |", "|---|---|---|"]
    ours = med["coordpf ParallelEnv line N=3"]
    lines.append(f"| coordpf ParallelEnv `line`, N = 3 | {ours:,.0f} | |")
    if "MPE2 simple_spread N=3" in med:
        peer = med["MPE2 simple_spread N=3"]
        lines.append(f"| MPE2 `simple_spread_v4`, N = 3 | {peer:,.0f} | {ours / peer:.2f}x |")
    lines += ["", "| agents | coordpf VecEnv [agent-steps/s] | VMAS navigation | coordpf / VMAS "
              "| VMAS navigation + collisions | coordpf / VMAS+coll. "
              "| coordpf per-agent rate / at the smallest count |",
              "|---|---|---|---|---|---|---|"]
    base = med[f"coordpf VecEnv {agents[0]}"]
    for a in agents:
        ours = med[f"coordpf VecEnv {a}"]
        row = [f"{a:,}", f"{ours:,.0f}"]
        for key in (f"VMAS navigation {a}", f"VMAS navigation+collisions {a}"):
            if key in med:
                row += [f"{med[key]:,.0f}", f"{ours / med[key]:.2f}x"]
            else:
                row += ["-", "-"]
        row.append(f"{ours / base:.2f}")
        lines.append("| " + " | ".join(row) + " |")
    lines.append(f"\nmachine: {machine()}")
    return "\n".join(lines)


def machine() -> str:
    from benchmarks.env_throughput import machine as describe

    extra: list[str] = []
    for mod in ("mpe2", "vmas", "torch"):
        try:
            extra.append(f"{mod} {__import__(mod).__version__}")
        except (ImportError, AttributeError):
            pass
    return describe() + (", " + ", ".join(extra) if extra else "")


if __name__ == "__main__":
    raise SystemExit(main())
