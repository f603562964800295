"""Throughput of the SB3 vec env and of PPO training on it, beside SB3 PPO on Pendulum-v1.

    python -m benchmarks.train_throughput [--quick] [--scenario paper] [--json FILE]

1. Env agent-steps/s of :class:`agents.vec_env.CoordPFVecEnv` with random actions for
   W*N slots from 8 to 16,384, beside the bare batched ``FleetTask.step`` of the same
   worlds (the vec env's own overhead is the difference), measured in one run.
2. End-to-end PPO training steps/s at the scenario's default config (VecMonitor +
   VecNormalize + PPO) and SB3 PPO with the same settings and the same number of
   envs on ``Pendulum-v1`` (``make_vec_env``, i.e. a DummyVecEnv), and the fraction
   of training wall time spent inside the env's ``step_wait`` (measured by a timing
   wrapper directly around the vec env, and around env + SB3 wrappers).

Prints markdown tables and the machine; ratios are what to compare across machines.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

SLOTS = (8, 64, 512, 4096, 16384)


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    import torch

    cpu = platform.processor() or ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(), "platform": platform.platform()}


def _time_loop(step, min_time: float, min_iters: int = 3) -> float:
    """Seconds per call of ``step(i)``, repeated for at least ``min_time`` seconds."""
    step(0)  # warm-up
    n, t0 = 0, time.perf_counter()
    while True:
        step(n)
        n += 1
        elapsed = time.perf_counter() - t0
        if n >= min_iters and elapsed >= min_time:
            return elapsed / n


def env_throughput(scenario: str, slots: Sequence[int], min_time: float) -> list[dict[str, Any]]:
    """Agent-steps/s of the vec env and of the bare task for each slot count."""
    from agents.vec_env import CoordPFVecEnv
    from coordpf_env.scenario import get_scenario
    from coordpf_env.task import FleetTask

    sc = get_scenario(scenario)
    rows = []
    for s in slots:
        w = max(1, s // sc.n_vehicles)
        env = CoordPFVecEnv(sc, w)
        env.seed(0)
        env.reset()
        rng = np.random.default_rng(0)
        actions = [rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32) for _ in range(8)]
        task = FleetTask(sc, w)
        holder = [task.reset(np.random.default_rng(0))[0]]
        per_world = [a.reshape(w, sc.n_vehicles, 2) for a in actions]

        def task_step(i: int, task: FleetTask = task, holder: list = holder,
                      per_world: list = per_world) -> None:
            holder[0] = task.step(holder[0], per_world[i % 8]).state

        def env_step(i: int, env: CoordPFVecEnv = env, actions: list = actions) -> None:
            env.step(actions[i % 8])

        # interleaved, best of two each: the machine may be shared
        t_env = _time_loop(env_step, min_time)
        t_task = _time_loop(task_step, min_time)
        t_env = min(t_env, _time_loop(env_step, min_time))
        t_task = min(t_task, _time_loop(task_step, min_time))
        rows.append({"slots": env.num_envs, "worlds": w, "env_ms": t_env * 1e3,
                     "task_ms": t_task * 1e3, "env_agent_steps_s": env.num_envs / t_env,
                     "task_agent_steps_s": env.num_envs / t_task,
                     "overhead": t_env / t_task - 1.0})
    return rows


def _timed(venv: Any) -> Any:
    """A VecEnvWrapper that accumulates the seconds spent in ``venv.step_wait``."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class StepTimer(VecEnvWrapper):
        def __init__(self, inner: Any) -> None:
            super().__init__(inner)
            self.seconds = 0.0

        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            t0 = time.perf_counter()
            out = self.venv.step_wait()
            self.seconds += time.perf_counter() - t0
            return out

    return StepTimer(venv)


def _train(venv: Any, ppo_kwargs: dict[str, Any], vn_kwargs: dict[str, Any],
           timesteps: int, seed: int) -> dict[str, float]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    inner = _timed(venv)
    outer = _timed(VecNormalize(VecMonitor(inner), gamma=ppo_kwargs.get("gamma", 0.99),
                                **vn_kwargs))
    model = PPO("MlpPolicy", outer, seed=seed, device="cpu", verbose=0, **ppo_kwargs)
    t0 = time.perf_counter()
    model.learn(timesteps)
    wall = time.perf_counter() - t0
    return {"timesteps": int(model.num_timesteps), "wall_s": wall,
            "steps_per_s": model.num_timesteps / wall, "env_fraction": inner.seconds / wall,
            "env_and_wrappers_fraction": outer.seconds / wall}


def training_throughput(scenario: str, rollouts: int, seed: int = 0) -> dict[str, Any]:
    """PPO steps/s on the scenario's default config and on Pendulum-v1 with the same settings."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.train import load_config
    from agents.train import make_vec_env as coordpf_vec_env

    cfg = load_config(scenario)
    ppo = dict(cfg["ppo"])
    venv = coordpf_vec_env(cfg)
    n = venv.num_envs
    steps = rollouts * ppo["n_steps"] * n
    ours = _train(venv, ppo, cfg["vecnormalize"], steps, seed)
    pendulum_env = DummyVecEnv([lambda: gym.make("Pendulum-v1") for _ in range(n)])
    pendulum = _train(pendulum_env, ppo, cfg["vecnormalize"], steps, seed)
    return {"num_envs": n, "ppo": ppo, "coordpf": ours, "pendulum": pendulum}


def format_tables(env_rows: list[dict[str, Any]], train: dict[str, Any],
                  info: dict[str, Any], scenario: str) -> str:
    lines = [f"Machine: {info['cpu']}, {info['cores']} cores, Python {info['python']}, "
             f"numpy {info['numpy']}, torch {info['torch']} ({info['torch_threads']} thread(s))",
             "", f"VecEnv on `{scenario}`, random actions (agent-steps/s; overhead = vec env "
             "time / bare FleetTask.step time - 1):", "",
             "| slots (W*N) | worlds | vec env ms/step | vec env agent-steps/s | "
             "FleetTask agent-steps/s | vec env overhead |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in env_rows:
        lines.append(f"| {r['slots']} | {r['worlds']} | {r['env_ms']:.3f} | "
                     f"{r['env_agent_steps_s']:,.0f} | {r['task_agent_steps_s']:,.0f} | "
                     f"{100 * r['overhead']:+.1f}% |")
    p = train["ppo"]
    lines += ["", f"PPO training, default config of `{scenario}` ({train['num_envs']} envs, "
              f"n_steps {p['n_steps']}, batch {p['batch_size']}, epochs {p['n_epochs']}, "
              f"net {p.get('policy_kwargs', {}).get('net_arch')}), same settings on "
              "Pendulum-v1:", "",
              "| env | timesteps | wall s | steps/s | env step_wait share | env + VecMonitor + "
              "VecNormalize share |", "|---|---:|---:|---:|---:|---:|"]
    for name, key in ((f"coordpf {scenario} (CoordPFVecEnv)", "coordpf"),
                      ("Pendulum-v1 (DummyVecEnv)", "pendulum")):
        r = train[key]
        lines.append(f"| {name} | {r['timesteps']} | {r['wall_s']:.2f} | "
                     f"{r['steps_per_s']:,.0f} | {100 * r['env_fraction']:.1f}% | "
                     f"{100 * r['env_and_wrappers_fraction']:.1f}% |")
    ratio = train["coordpf"]["steps_per_s"] / train["pendulum"]["steps_per_s"]
    lines += ["", f"coordpf / Pendulum training speed ratio: {ratio:.2f}"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.train_throughput")
    p.add_argument("--quick", action="store_true", help="short timings (about a minute)")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--rollouts", type=int, default=None, help="PPO rollouts timed per env")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--json", type=FsPath, default=None)
    args = p.parse_args(list(argv) if argv is not None else None)
    import torch

    torch.set_num_threads(args.torch_threads)
    min_time = 0.3 if args.quick else 1.5
    rollouts = args.rollouts or (2 if args.quick else 6)
    info = machine()
    env_rows = env_throughput(args.scenario, SLOTS, min_time)
    train = training_throughput(args.scenario, rollouts)
    print(format_tables(env_rows, train, info, args.scenario))
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": info, "env": env_rows, "train": train},
                                        indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
