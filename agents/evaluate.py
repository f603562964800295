"""``coordpf eval``: any policy through the ParallelEnv rollout loop, with the S7 metrics.

    coordpf eval --policy runs/NAME|ppo|lyapunov|lyapunov:gamma=0.1|ilos|zero|random \\
                 --scenario paper [--episodes K] [--seed S] [--json FILE] [--trust] [--debug]

Episode e is ``rollout(env, policy, seed=S + e)`` on a
:class:`~coordpf_env.env.CoordPFParallelEnv` of the scenario (the loop every
benchmark uses); the table shows each S7 metric's mean, standard deviation, min
and max over the episodes. A PPO run is evaluated on the observation it was
trained with (full or minimal).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from coordpf_env.commandline import CommandParser, check_output_file, require, run_command
from coordpf_env.policy import Policy
from coordpf_env.scenario import SCENARIOS, Scenario, get_scenario

#: metrics shown first (lower is better, except success and return)
HEADLINE = ("formation_rms", "formation_rms_last_half", "formation_final", "y_e_rms",
            "psi_e_rms", "delta_s_rms", "delta_s_final", "convergence_time", "effort",
            "saturation_fraction", "return", "success", "terminated")


@dataclass
class Evaluation:
    """Metrics of several episodes of one policy on one scenario."""

    scenario: str
    episodes: list[dict[str, float]]

    @property
    def mean(self) -> dict[str, float]:
        """Mean of each metric over the episodes (inf stays inf)."""
        return {k: float(np.mean([e[k] for e in self.episodes])) for k in self.episodes[0]}

    def summary(self) -> dict[str, dict[str, float]]:
        """mean, std, min, max of each metric."""
        out = {}
        for k in self.episodes[0]:
            v = np.array([e[k] for e in self.episodes])
            finite = np.isfinite(v).all()
            out[k] = {"mean": float(np.mean(v)), "std": float(np.std(v)) if finite else math.nan,
                      "min": float(np.min(v)), "max": float(np.max(v))}
        return out


def evaluate(policy: Policy, scenario: str | Scenario, episodes: int = 1, seed: int = 0,
             minimal_obs: bool | None = None) -> Evaluation:
    """Run ``episodes`` seeded rollouts (seeds ``seed .. seed + episodes - 1``).

    Each episode's entry is its S7 metrics plus ``terminated`` (1.0 if it ended by
    leaving the corridor or a non-finite state, else 0.0).

    Args:
        policy: any :class:`~coordpf_env.policy.Policy`.
        scenario: preset name or Scenario.
        episodes: K >= 1.
        seed: seed of the first episode.
        minimal_obs: observation layout; default: the policy's own
            (``policy.minimal_obs`` for a PPO policy), else the full observation.
    """
    from coordpf_env.env import CoordPFParallelEnv
    from coordpf_env.rollout import rollout

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    from agents.policies import acting_scenario

    sc = acting_scenario(policy, get_scenario(scenario))  # a v1 policy at v1's period
    minimal = bool(getattr(policy, "minimal_obs", False)) if minimal_obs is None else minimal_obs
    env = CoordPFParallelEnv(sc, minimal_obs=minimal)
    attach = getattr(policy, "attach", None)
    if callable(attach):  # a policy that reads the simulator state too (baselines.mpc)
        attach(env.task.core, lambda: env.sim_state)
    results = []
    for e in range(episodes):
        out = rollout(env, policy, seed=seed + e)
        results.append({**out.metrics, "terminated": float(out.trajectory.terminated)})
    env.close()
    return Evaluation(sc.name, results)


def format_table(evaluation: Evaluation, title: str = "") -> str:
    """Markdown table of the S7 metrics (headline metrics first, then per vehicle)."""
    summary = evaluation.summary()
    keys = [k for k in HEADLINE if k in summary] + sorted(k for k in summary if k not in HEADLINE)
    lines = [title] if title else []
    lines += ["| metric | mean | std | min | max |", "|---|---:|---:|---:|---:|"]
    for k in keys:
        s = summary[k]
        lines.append(f"| {k} | {s['mean']:.4g} | {s['std']:.3g} | {s['min']:.4g} | "
                     f"{s['max']:.4g} |")
    return "\n".join(lines)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="coordpf eval", description="Evaluate a policy with the S7 metrics.",
                      epilog="A run folder of coordpf train is loaded without unpickling "
                             "anything; a legacy SB3 folder (*.zip, *.pkl) needs --trust, "
                             "because loading it runs code stored in its files.")
    p.add_argument("--policy", required=True,
                   help="lyapunov[:gain=value,...], ilos[:gain=value,...], lyapunov@TUNED.json, "
                        "mpc[:current=blind,...], zero, random[:seed=N], ppo (the shipped "
                        "policy), or a run folder / one of its states")
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS),
                   help="preset (default paper)")
    p.add_argument("--episodes", type=int, default=1, help="episodes (seeds S .. S+K-1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--json", type=FsPath, default=None, help="also write the metrics here")
    p.add_argument("--trust", action="store_true",
                   help="allow loading a legacy SB3 folder (unpickles: runs code in its files)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``coordpf eval``."""
    from agents.policies import TrainedPolicy, fit_layout, load_for, needed_modules
    from coordpf_env.scenario import get_scenario

    args = build_parser().parse_args(list(argv) if argv is not None else None)

    def body() -> int:
        if args.json is not None:
            check_output_file(args.json, "--json")
        require(needed_modules(args.policy), f"evaluating {args.policy!r}")
        scenario = get_scenario(args.scenario)  # an ideal-world model runs on S8 layouts
        policy = load_for(args.policy, scenario, trust=args.trust)
        if isinstance(policy, TrainedPolicy):
            print(f"coordpf eval: {policy.describe()}")
        policy = fit_layout(policy, scenario)
        result = evaluate(policy, args.scenario, args.episodes, args.seed)
        print(format_table(result, f"policy {args.policy} on {result.scenario}: "
                                   f"{args.episodes} episode(s), seeds {args.seed}.."
                                   f"{args.seed + args.episodes - 1}"))
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(_jsonable(
                {"policy": args.policy, "source": getattr(policy, "source", args.policy),
                 "num_timesteps": getattr(policy, "num_timesteps", None),
                 "scenario": result.scenario, "seed": args.seed, "episodes": result.episodes,
                 "summary": result.summary()}), indent=2))
        return 0

    return run_command("coordpf eval", body, args.debug)
