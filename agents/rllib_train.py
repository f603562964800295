"""``coordpf train rllib``: multi-agent PPO on RLlib's new API stack over the ParallelEnv.

    coordpf train rllib --scenario paper --out runs/rllib_paper [--iterations 20]
        [--policy-mode shared|per-vehicle] [--env-runners N] [--seed S]
        [--train-batch 4000] [--minibatch 500] [--epochs 10] [--lr 3e-4] [--hidden 64,64]
        [--max-cycles T] [--minimal-obs] [--eval-episodes 3] [--ray-address ADDR]

The env is RLlib's ``ParallelPettingZooEnv`` over :func:`coordpf_env.env.parallel_env`
(registered as :data:`ENV_NAME` with :func:`make_env`). ``--policy-mode shared``
(default) trains one RLModule for every vehicle (parameter sharing, module id
``shared``); ``per-vehicle`` one module per vehicle (module id = agent id). Sampling
runs on ``--env-runners`` Ray actors (0: in the driver). Every ``--checkpoint-every``
iterations, and at the end, the Algorithm checkpoint is written to ``OUT/checkpoint``;
``OUT/rllib_run.json`` is the marker that :func:`agents.policies.load_policy` (so
``coordpf eval`` and ``coordpf bench``) recognises, with the resolved config, the
seed, the versions and one line per iteration. At the end the policy is loaded back
from the checkpoint (:func:`agents.rllib_policy.load_rllib`: deterministic, the mean
action clipped) and evaluated with the S7 metrics (:func:`agents.evaluate.evaluate`,
seeds ``eval_seed ..``), written to ``OUT/eval.json``.

Needs the ``[ray]`` extra (``pip install "coordpf[ray]"``).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from agents.rllib_policy import (
    CHECKPOINT_DIR,
    MARKER_FILE,
    MARKER_FORMAT,
    SHARED_MODULE,
    load_rllib,
)
from coordpf_env.commandline import (
    CommandParser,
    UsageError,
    check_output_dir,
    check_ray_address,
    require,
    run_command,
)
from coordpf_env.scenario import SCENARIOS, get_scenario, scenario_dict

#: seeds lie below this (numpy's legacy seeding, which RLlib uses, takes 32 bits)
SEED_LIMIT = 2**32
#: RLlib's name of the env (see :func:`make_env`)
ENV_NAME = "coordpf_parallel"
POLICY_MODES = ("shared", "per-vehicle")

#: The small documented config (every key can be set on the command line):
DEFAULTS: dict[str, Any] = {
    "scenario": "paper",        # preset name (SCENARIOS)
    "max_cycles": None,         # episode length in steps (None: the preset's horizon)
    "minimal_obs": False,       # observe only (s_e, y_e, psi_e, delta_s)
    "policy_mode": "shared",    # "shared": one module for all vehicles; "per-vehicle"
    "iterations": 20,           # PPO iterations (one sample + update each)
    "env_runners": 0,           # Ray sampling actors (0: sample in the driver)
    "train_batch_size": 4000,   # env steps sampled per iteration
    "minibatch_size": 500,      # module steps per SGD minibatch
    "num_epochs": 10,           # SGD passes over each batch
    "lr": 3e-4,                 # Adam learning rate
    "gamma": 0.99,              # discount
    "lambda": 0.95,             # GAE lambda
    "hidden": [64, 64],         # MLP hidden sizes of the policy and value nets (tanh)
    "seed": 0,                  # RLlib's seed: torch, the env runners' env seeds
    "checkpoint_every": 5,      # iterations between checkpoints (and at the end)
    "eval_episodes": 3,         # S7 evaluation episodes after training
    "eval_seed": 1_000_000,     # seed of the first evaluation episode
}


def make_env(env_config: Mapping[str, Any]) -> Any:
    """RLlib env creator: ``ParallelPettingZooEnv(parallel_env(scenario, ...))``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from coordpf_env.env import parallel_env

    return ParallelPettingZooEnv(parallel_env(env_config.get("scenario", "paper"),
                                              minimal_obs=bool(env_config.get("minimal_obs")),
                                              max_cycles=env_config.get("max_cycles")))


def shared_mapping(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """Policy mapping of parameter sharing: every vehicle -> :data:`SHARED_MODULE`."""
    return SHARED_MODULE


def own_mapping(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """Policy mapping of one policy per vehicle: module id = agent id."""
    return agent_id


def _int(cfg: Mapping[str, Any], key: str, lo: int) -> None:
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
        raise ValueError(f"{key} must be an integer >= {lo}, got {v!r}")


def check_config(cfg: Mapping[str, Any]) -> None:
    """Raise ValueError naming the first bad entry of a training config."""
    unknown = sorted(set(cfg) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown}; allowed: {sorted(DEFAULTS)}")
    if cfg["scenario"] not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {cfg['scenario']!r}")
    if cfg["policy_mode"] not in POLICY_MODES:
        raise ValueError(f"policy_mode must be one of {list(POLICY_MODES)}, "
                         f"got {cfg['policy_mode']!r}")
    for key, lo in (("iterations", 1), ("env_runners", 0), ("train_batch_size", 1),
                    ("minibatch_size", 1), ("num_epochs", 1), ("seed", 0),
                    ("checkpoint_every", 1), ("eval_episodes", 0), ("eval_seed", 0)):
        _int(cfg, key, lo)
    if cfg["seed"] >= SEED_LIMIT:
        raise ValueError(f"seed (--seed) must be below 2**32 = {SEED_LIMIT} (RLlib seeds numpy "
                         f"and torch with it), got {cfg['seed']!r}")
    if cfg["max_cycles"] is not None:
        _int(cfg, "max_cycles", 1)
    if cfg["minibatch_size"] > cfg["train_batch_size"]:
        raise ValueError(f"minibatch_size ({cfg['minibatch_size']}) must not exceed "
                         f"train_batch_size ({cfg['train_batch_size']})")
    for key in ("lr", "gamma", "lambda"):
        x = cfg[key]
        if isinstance(x, bool) or not isinstance(x, int | float) or not 0.0 < x <= 1.0:
            raise ValueError(f"{key} must be a number in (0, 1], got {x!r}")
    hidden = cfg["hidden"]
    if not isinstance(hidden, list | tuple) or not hidden or not all(
            isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden):
        raise ValueError(f"hidden must be a non-empty list of integers >= 1, got {hidden!r}")
    if not isinstance(cfg["minimal_obs"], bool):
        raise ValueError(f"minimal_obs must be True or False, got {cfg['minimal_obs']!r}")


def resolve_config(**overrides: Any) -> dict[str, Any]:
    """:data:`DEFAULTS` with the non-None ``overrides``, checked."""
    cfg = {**DEFAULTS, **{k: v for k, v in overrides.items() if v is not None}}
    if "max_cycles" in overrides:
        cfg["max_cycles"] = overrides["max_cycles"]
    check_config(cfg)
    return cfg


def agent_ids_of(cfg: Mapping[str, Any]) -> list[str]:
    """The env's agent ids for the config's scenario."""
    from coordpf_env.env import agent_ids

    return agent_ids(get_scenario(cfg["scenario"]).n_vehicles)


def build_ppo_config(cfg: Mapping[str, Any]) -> Any:
    """The RLlib ``PPOConfig`` (new API stack: RLModules, EnvRunners, ConnectorV2)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    agents = agent_ids_of(cfg)
    mapping: Any
    if cfg["policy_mode"] == "shared":
        module_ids, mapping = [SHARED_MODULE], shared_mapping
    else:
        module_ids, mapping = agents, own_mapping
    model = {"fcnet_hiddens": list(cfg["hidden"]), "fcnet_activation": "tanh"}
    return (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .framework("torch")
        .environment(ENV_NAME, env_config={"scenario": cfg["scenario"],
                                           "max_cycles": cfg["max_cycles"],
                                           "minimal_obs": cfg["minimal_obs"]})
        .env_runners(num_env_runners=cfg["env_runners"], num_envs_per_env_runner=1)
        .multi_agent(policies=set(module_ids), policy_mapping_fn=mapping)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={
            mid: RLModuleSpec(model_config=model) for mid in module_ids}))
        .training(train_batch_size_per_learner=cfg["train_batch_size"],
                  minibatch_size=cfg["minibatch_size"], num_epochs=cfg["num_epochs"],
                  lr=cfg["lr"], gamma=cfg["gamma"], lambda_=cfg["lambda"])
        .debugging(seed=cfg["seed"])
    )


def versions() -> dict[str, str]:
    """Versions of the libraries an RLlib run depends on."""
    import gymnasium
    import ray
    import torch

    import coordpf_env

    return {"coordpf": coordpf_env.__version__, "ray": ray.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


def _iteration_line(result: Mapping[str, Any]) -> dict[str, Any]:
    runners = result.get("env_runners", {})
    ret = runners.get("episode_return_mean", float("nan"))
    return {"iteration": int(result["training_iteration"]),
            "env_steps": int(result.get("num_env_steps_sampled_lifetime", 0)),
            "episode_return_mean": None if ret is None or not np.isfinite(ret) else float(ret),
            "time_s": round(float(result.get("time_this_iter_s", 0.0)), 3)}


def _write_marker(out: FsPath, doc: dict[str, Any]) -> None:
    (out / MARKER_FILE).write_text(json.dumps(doc, indent=1) + "\n")


def train_rllib(cfg: Mapping[str, Any], out: str | FsPath, ray_address: str | None = None,
                quiet: bool = False) -> FsPath:
    """Train PPO as configured; return the run folder (see the module docstring)."""
    import ray

    from agents.evaluate import _jsonable, evaluate

    check_config(cfg)
    t0 = time.perf_counter()
    run = check_out(out)
    run.mkdir(parents=True, exist_ok=True)
    agents = agent_ids_of(cfg)
    vehicle_modules = [SHARED_MODULE] * len(agents) if cfg["policy_mode"] == "shared" else agents
    sc = get_scenario(cfg["scenario"])
    doc: dict[str, Any] = {
        "format": MARKER_FORMAT, "version": 1, "algorithm": "PPO (RLlib, new API stack)",
        "config": dict(cfg), "scenario": scenario_dict(sc), "policy_mode": cfg["policy_mode"],
        "agents": agents, "vehicle_modules": vehicle_modules, "checkpoint": CHECKPOINT_DIR,
        "seed": cfg["seed"], "versions": versions(), "argv": sys.argv,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "iterations": [], "finished": False,
    }
    _write_marker(run, doc)
    started_ray = not ray.is_initialized()
    if started_ray:
        ray.init(address=ray_address or "local", include_dashboard=False,
                 log_to_driver=not quiet)
    algo = build_ppo_config(cfg).build_algo()
    try:
        for it in range(1, cfg["iterations"] + 1):
            line = _iteration_line(algo.train())
            doc["iterations"].append(line)
            if not quiet:
                print(f"coordpf train rllib: iteration {line['iteration']}: "
                      f"{line['env_steps']} env steps, episode return "
                      f"{line['episode_return_mean']}", flush=True)
            if it % cfg["checkpoint_every"] == 0 or it == cfg["iterations"]:
                algo.save_to_path(str((run / CHECKPOINT_DIR).resolve()))
                _write_marker(run, doc)
    finally:
        algo.stop()
        if started_ray:
            ray.shutdown()
    doc["finished"] = True
    doc["wall_s"] = round(time.perf_counter() - t0, 1)
    _write_marker(run, doc)
    if cfg["eval_episodes"]:
        result = evaluate(load_rllib(run), sc, cfg["eval_episodes"], cfg["eval_seed"])
        (run / "eval.json").write_text(json.dumps(_jsonable(
            {"scenario": sc.name, "seed": cfg["eval_seed"], "episodes": result.episodes,
             "summary": result.summary()}), indent=1) + "\n")
    return run


def check_out(out: str | FsPath) -> FsPath:
    """The run folder ``out`` as an absolute path (RLlib checkpoints are URIs); it must be
    new or empty (UsageError naming ``--out``)."""
    run = check_output_dir(out)
    if run.is_dir() and any(run.iterdir()):
        raise UsageError(f"--out {str(run)!r} is not empty; choose a new folder (an RLlib run "
                         "is not resumed)")
    return run.resolve()


def _hidden(text: str) -> list[int]:
    try:
        sizes = [int(h) for h in text.split(",") if h.strip()]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"--hidden must be comma-separated integers >= 1, "
                                         f"e.g. 64,64; got {text!r}")
    return sizes


def build_parser() -> argparse.ArgumentParser:
    d = DEFAULTS
    p = CommandParser(prog="coordpf train rllib",
                      description="Multi-agent PPO (RLlib) on a coordpf scenario.")
    p.add_argument("--scenario", default=d["scenario"], help=f"one of {sorted(SCENARIOS)}")
    p.add_argument("--out", required=True, help="run folder, e.g. runs/rllib_paper")
    p.add_argument("--policy-mode", choices=POLICY_MODES, default=d["policy_mode"],
                   help="one policy for all vehicles (default) or one per vehicle")
    p.add_argument("--env-runners", type=int, default=d["env_runners"],
                   help="Ray sampling actors (0: sample in the driver)")
    p.add_argument("--iterations", type=int, default=d["iterations"], help="PPO iterations")
    p.add_argument("--train-batch", type=int, default=d["train_batch_size"],
                   help="env steps per iteration")
    p.add_argument("--minibatch", type=int, default=d["minibatch_size"], help="SGD minibatch")
    p.add_argument("--epochs", type=int, default=d["num_epochs"], help="SGD epochs per batch")
    p.add_argument("--lr", type=float, default=d["lr"], help="learning rate")
    p.add_argument("--hidden", type=_hidden, default=d["hidden"], help="MLP sizes, e.g. 64,64")
    p.add_argument("--seed", type=int, default=d["seed"])
    p.add_argument("--max-cycles", type=int, default=None, help="episode length in steps")
    p.add_argument("--minimal-obs", action="store_true", help="observe (s_e, y_e, psi_e, ds)")
    p.add_argument("--checkpoint-every", type=int, default=d["checkpoint_every"])
    p.add_argument("--eval-episodes", type=int, default=d["eval_episodes"],
                   help="S7 evaluation episodes after training (0: none)")
    p.add_argument("--eval-seed", type=int, default=d["eval_seed"])
    p.add_argument("--ray-address", default=None,
                   help="a running Ray cluster, e.g. HOST:6379 or auto (default: start a "
                        "new local Ray)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``coordpf train rllib``."""
    args = build_parser().parse_args(list(argv) if argv is not None else None)

    def body() -> int:
        cfg = resolve_config(scenario=args.scenario, policy_mode=args.policy_mode,
                             env_runners=args.env_runners, iterations=args.iterations,
                             train_batch_size=args.train_batch, minibatch_size=args.minibatch,
                             num_epochs=args.epochs, lr=args.lr, hidden=args.hidden,
                             seed=args.seed, max_cycles=args.max_cycles,
                             minimal_obs=args.minimal_obs,
                             checkpoint_every=args.checkpoint_every,
                             eval_episodes=args.eval_episodes, eval_seed=args.eval_seed)
        check_out(args.out)
        if args.ray_address is not None:
            check_ray_address(args.ray_address, "--ray-address")
        require(("ray", "torch"), "coordpf train rllib")
        run = train_rllib(cfg, args.out, args.ray_address)
        print(f"coordpf train rllib: run saved in {run} (coordpf eval --policy {run})")
        return 0

    return run_command("coordpf train rllib", body, args.debug)
