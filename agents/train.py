"""``coordpf train ppo|sac``: PPO or SAC with parameter sharing on the native vec env.

    coordpf train ppo --scenario paper --timesteps 1000000 --seed 0 --out runs/paper \\
        [--config FILE] [--set ppo.learning_rate=1e-4 ...] [--curriculum line,circle,sine] \\
        [--n-worlds W] [--residual lyapunov] [--resume | --overwrite] [--torch-threads T]
    coordpf train sac ... (the same options; ``sac.*`` keys)

One policy drives every vehicle (each vehicle is a slot of
:class:`agents.vec_env.CoordPFVecEnv`), behind ``VecMonitor`` and ``VecNormalize``.
What differs between the algorithms lives in :mod:`agents.algorithms`; everything
below is shared. ``--residual lyapunov`` (config ``residual: {"policy": "lyapunov",
"scale": 0.3}``) trains a correction on the reference controller: the env applies
``clip(reference(obs) + scale * learned(obs), -1, 1)`` (:mod:`agents.residual`,
:class:`agents.vec_env.ResidualVecEnv`) and every saved state records the spec.
During training a callback evaluates the current policy every ``eval.freq``
timesteps on a separate, seeded ParallelEnv through the same rollout loop as
``coordpf eval``, logs the S7 metrics to TensorBoard (``eval/formation_rms`` ...)
and keeps the best model by formation error (not by reward). The run folder
(format: :mod:`agents.run_folder`, data files only, no pickle):

    config.json              resolved config, versions, seed, scenarios, the original
                             command and the resume history
    model/                   final state (weights, optimizer, normaliser statistics)
    best/                    best state by eval formation_rms
    checkpoints/step_<n>/    training states every checkpoint_freq steps
    eval_log.jsonl           one line of mean metrics per evaluation
    tb/                      TensorBoard logs: tensorboard --logdir runs/

Every state is written atomically (a temporary directory renamed into place).
Configuration: ``agents/configs/default.json``, overlaid by
``agents/configs/<scenario>.json`` for the presets of :data:`PRESET_CONFIGS`, by
``agents/configs/algo/<algorithm>.json`` (the budget: PPO 2,000,000 agent-steps, SAC
100,000 with 8 worlds per scenario), by ``--config FILE``, by ``--set key.sub=value``
(JSON values) and by the explicit flags, in that order. A ``--set`` key may not also be
given by its flag, and neither ``--config`` nor ``--set`` may hold the other
algorithm's section; ``ppo.*`` / ``sac.*`` keys are
checked against the SB3 class's parameters and value rules, and ``*.policy_kwargs.*``
against its policy's, before anything is written.
``--out`` must be empty or new, unless ``--overwrite`` (replace a run folder) or
``--resume``: continue from the newest complete state (final model or checkpoint;
a damaged one is skipped with a warning) with the saved config (``--timesteps``
may raise the total). PPO trains in whole rollouts of ``n_steps`` x slots
agent-steps (SAC in ``train_freq`` x slots), so the total is rounded up to a whole
number of them (printed). A resumed SAC run restarts its replay buffer (see
:mod:`agents.algorithms`).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import platform
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from agents.algorithms import ALGORITHMS as SB3_ALGORITHMS
from agents.algorithms import Algorithm, get_algorithm, unknown_keys
from agents.residual import ResidualSpec, integral_binding
from agents.run_folder import (
    BEST_DIR,
    CHECKPOINT_DIR,
    CONFIG_FILE,
    FORMAT,
    MODEL_DIR,
    LoadedState,
    RunFolderError,
    checkpoints,
    is_legacy,
    is_state,
    newest_training_state,
    read_meta,
    save_model_state,
    write_json_atomic,
)
from agents.shaping import check_shaping
from agents.task_proto import check_task
from coordpf_env.actions import ACTION_DIM
from coordpf_env.commandline import (
    CommandParser,
    UsageError,
    check_output_dir,
    require,
    run_command,
)
from coordpf_env.conditions import conditions_from_dict
from coordpf_env.graphs import coordination_from_dict
from coordpf_env.observation import observation_extras, observation_names
from coordpf_env.reward_v1 import RewardV1, task_v1
from coordpf_env.scenario import (
    SCENARIOS,
    FixedStart,
    RandomStart,
    RewardWeights,
    Scenario,
    get_scenario,
    scenario_dict,
)
from coordpf_env.validate import WORLDS_MAX
from coordpf_env.view import VERSIONS

CONFIG_DIR = FsPath(__file__).with_name("configs")
#: presets with a config overlay of their own (``configs/<preset>.json``); the others
#: train on the defaults. Every file named here and in :data:`ALGO_CONFIG_DIR` ships
#: with the package: a missing one is an error naming it, never a silent default.
PRESET_CONFIGS = ("circle", "figure_eight", "fleet5", "line", "paper", "racetrack", "sine",
                  "waypoints")
EVAL_LOG = "eval_log.jsonl"
#: config keys under which new keys may be added (keyword arguments passed through)
OPEN_SECTIONS = ("ppo", "ppo.policy_kwargs", "sac", "sac.policy_kwargs", "task")
ALGO_CONFIG_DIR = CONFIG_DIR / "algo"
#: task v1's overlays (``task_version`` "v1"): ``default.json``, then ``<preset>.json``
V1_CONFIG_DIR = CONFIG_DIR / "v1"
#: the task versions a config may name (the env ids' ``-v0`` / ``-v1``; the views' own)
TASK_VERSIONS = VERSIONS


# --------------------------------------------------------------------------- config
def _merge(base: dict[str, Any], over: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """Deep merge ``over`` into a copy of ``base``; unknown keys only in open sections."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        path = f"{where}.{k}" if where else k
        if k not in out and where not in OPEN_SECTIONS:
            raise ValueError(f"unknown config key {path!r}; allowed here: {sorted(out)}")
        if isinstance(out.get(k), dict) and isinstance(v, Mapping):
            out[k] = _merge(out[k], v, path)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _read_json(path: FsPath) -> dict[str, Any]:
    if path.is_relative_to(CONFIG_DIR) and not path.is_file():
        raise ValueError(f"config file {str(path)!r} is missing: the installed coordpf lacks "
                         "part of its package data (reinstall it)")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as err:
        raise ValueError(f"config file {str(path)!r} is not readable JSON: "
                         f"{str(err).splitlines()[0][:120]}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(path)!r} must hold a JSON object")
    return data


def _non_finite(value: Any) -> bool:
    """Whether a JSON value holds a NaN or an infinity (JSON itself has neither)."""
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, list):
        return any(_non_finite(v) for v in value)
    if isinstance(value, dict):
        return any(_non_finite(v) for v in value.values())
    return False


def parse_set(item: str) -> dict[str, Any]:
    """``"a.b=1"`` -> ``{"a": {"b": 1}}`` (the value parsed as JSON, else a string).

    Raises:
        ValueError: no ``key=``, a malformed key, or a value that is a NaN or an infinity,
            nested too deeply or an integer beyond Python's digit limit (naming the key).
    """
    key, sep, text = item.partition("=")
    if not sep or not key or not re.fullmatch(r"[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*", key):
        raise ValueError(f"--set expects key.sub=value, got {item!r}")
    try:
        value: Any = json.loads(text)
    except json.JSONDecodeError:
        value = text
    except (ValueError, RecursionError) as err:  # nesting depth, integer digit limit
        raise ValueError(f"--set {key}: the value is not a usable JSON value "
                         f"({type(err).__name__}: {str(err).splitlines()[0][:80]})") from None
    if _non_finite(value):
        raise ValueError(f"--set {key}={text}: must be a finite number (config files are "
                         "JSON, which has no NaN or infinity)")
    out: dict[str, Any] = {}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _check_user_layer(where: str, over: Mapping[str, Any], algorithm: str | None,
                      flags: Mapping[str, Any]) -> None:
    """Refuse what a ``--config`` file or a ``--set`` would otherwise see ignored: another
    algorithm's section, a different algorithm than the command's, and (``--set`` only) a
    key that an explicit flag of the same command also sets."""
    if algorithm is None:
        return
    for other in SB3_ALGORITHMS:
        if other != algorithm and other in over:
            raise ValueError(f"{where}: section {other!r} configures coordpf train {other}; "
                             f"this is coordpf train {algorithm} (its section is "
                             f"{algorithm!r})")
    if "algorithm" in over and over["algorithm"] != algorithm:
        raise ValueError(f"{where}: algorithm {over['algorithm']!r} differs from the "
                         f"command's, coordpf train {algorithm}")
    if where.startswith("--set"):
        for key in sorted(set(over) & {k for k, v in flags.items() if v is not None}):
            given = flags[key]
            if key == "algorithm" or (isinstance(given, Mapping) and isinstance(over[key], Mapping)
                                      and not set(given) & set(over[key])):
                continue  # another entry of the same section (--residual, residual.scale)
            flag = f"--{key.replace('_', '-')}"
            shown = given.get("policy") if isinstance(given, Mapping) else given
            raise ValueError(f"{where}: {key} is also given by {flag} {_shown(shown)}; "
                             "give it once")


def _shown(value: Any) -> str:
    return ",".join(map(str, value)) if isinstance(value, list) else str(value)


def load_config(scenario: str | None = None, config_file: str | FsPath | None = None,
                sets: Sequence[str] = (), **flags: Any) -> dict[str, Any]:
    """The resolved training config (see the module docstring for the layering).

    Args:
        scenario: preset whose ``configs/<scenario>.json`` overlays the defaults.
        config_file: a JSON file overlaid next.
        sets: ``key.sub=value`` strings overlaid next.
        **flags: top-level keys (``algorithm``, ``timesteps``, ``seed``, ``out``,
            ``n_worlds``, ``curriculum``, ``residual``, ``torch_threads``); None values
            are ignored.
    """
    cfg = _read_json(CONFIG_DIR / "default.json")
    user = [] if config_file is None else [(f"--config {config_file}",
                                             _read_json(FsPath(config_file)))]
    user += [(f"--set {item}", parse_set(item)) for item in sets]
    version = flags.get("task_version")
    for _, over in user if version is None else ():
        version = over.get("task_version", version)
    name = scenario if scenario is not None else cfg["scenario"]
    trained = name  # the preset whose v1 overlay applies (a --config may name it)
    for _, over in user if scenario is None else ():
        trained = over.get("scenario", trained)
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {name!r}")
    if name in PRESET_CONFIGS:
        cfg = _merge(cfg, _read_json(CONFIG_DIR / f"{name}.json"))
    cfg["scenario"] = name
    algorithm = flags.get("algorithm")
    if algorithm is not None:
        get_algorithm(algorithm)
        cfg = _merge(cfg, _read_json(ALGO_CONFIG_DIR / f"{algorithm}.json"))
    if version == "v1":  # task v1's recipe: its defaults, then the preset's own
        for overlay in (V1_CONFIG_DIR / "default.json", V1_CONFIG_DIR / f"{trained}.json"):
            if overlay.is_file():
                cfg = _merge(cfg, _read_json(overlay))
    for where, over in user:
        _check_user_layer(where, over, algorithm, flags)
        cfg = _merge(cfg, over)
    cfg = _merge(cfg, {k: v for k, v in flags.items() if v is not None})
    check_config(cfg)
    spec = ResidualSpec.from_json(cfg["residual"])  # the scale written out explicitly
    cfg["residual"] = None if spec is None else spec.to_json()
    return cfg


def _check_int(cfg: Mapping[str, Any], key: str, lo: int, where: str = "") -> None:
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ValueError(f"config {where}{key} must be an integer >= {lo}, got {v!r}")


#: torch devices a config may name: ``cpu``, ``cuda``, ``cuda:<index>``, ``mps``, ``auto``
DEVICE_PATTERN = r"cpu|cuda(:\d+)?|mps|auto"
#: training seeds lie below this: SB3 seeds numpy and torch with it (2**32 - 1 at most),
#: and evaluation seeds (benchmarks.cases.EVAL_SEED_MIN = 2**32) lie above
SEED_LIMIT = 2**32


def check_config(cfg: Mapping[str, Any]) -> None:
    """Raise ValueError naming the first invalid entry."""
    for key, lo in (("timesteps", 1), ("seed", 0), ("n_worlds", 1), ("torch_threads", 1),
                    ("checkpoint_freq", 0)):
        _check_int(cfg, key, lo)
    if cfg["seed"] >= SEED_LIMIT:
        raise ValueError(f"config seed (--seed) must be below 2**32 = {SEED_LIMIT} (SB3 seeds "
                         f"numpy and torch with it), got {cfg['seed']!r}")
    if cfg["n_worlds"] > WORLDS_MAX:
        raise ValueError(f"config n_worlds (--n-worlds) must be an integer in [1, {WORLDS_MAX}] "
                         f"(worlds per curriculum entry), got {cfg['n_worlds']!r}")
    for key, lo in (("freq", 0), ("episodes", 1), ("seed", 0)):
        _check_int(cfg["eval"], key, lo, "eval.")
    get_algorithm(cfg["algorithm"])
    device = cfg["device"]
    if not isinstance(device, str) or not re.fullmatch(DEVICE_PATTERN, device):
        raise ValueError(f"config device must be one of cpu, cuda, cuda:<index>, mps, auto; "
                         f"got {device!r}")
    spec = ResidualSpec.from_json(cfg["residual"])
    if spec is None and isinstance(cfg["residual"], Mapping):
        default = _read_json(CONFIG_DIR / "default.json")["residual"]
        changed = sorted(k for k, v in cfg["residual"].items()
                         if k != "policy" and v != default.get(k, v))
        if changed:
            raise ValueError(f"config residual.{changed[0]} = "
                             f"{cfg['residual'][changed[0]]!r} has no effect without a "
                             "residual: set residual.policy (--residual lyapunov) too")
    if spec is not None and cfg["minimal_obs"]:
        raise ValueError("config residual needs the full observation (the reference reads "
                         "v, kappa, v_d, ...); minimal_obs must be false")
    check_memory_config(cfg.get("memory"), spec is not None)
    shaping = check_shaping(cfg["shaping"])
    for key in ("precision", "quadratic"):
        if shaping[key] > 0 and cfg["minimal_obs"]:
            raise ValueError(f"config shaping.{key} > 0 needs the full observation (it reads "
                             "s_e, delta_s, v - v_d); minimal_obs must be false")
    if cfg.get("task_version", "v0") not in TASK_VERSIONS:
        raise ValueError(f"config task_version (--task-version) must be one of "
                         f"{list(TASK_VERSIONS)}, got {cfg['task_version']!r}")
    for key in ("progress_bar", "tensorboard", "minimal_obs", "stagger"):
        if not isinstance(cfg[key], bool):
            raise ValueError(f"config {key} must be true or false, got {cfg[key]!r}")
    if cfg["out"] is not None and (not isinstance(cfg["out"], str) or not cfg["out"]):
        raise ValueError(f"config out (--out) must be a directory path, got {cfg['out']!r}")
    entries = training_entries(cfg)
    scenarios = [scenario_from_entry(entry) for entry in entries]
    if cfg["eval"]["select_by"] not in SELECT_BY:
        raise ValueError(f"config eval.select_by must be one of {sorted(SELECT_BY)}, got "
                         f"{cfg['eval']['select_by']!r}")
    evals = versioned(cfg["eval"]["scenarios"] or [], cfg.get("task_version", "v0"))
    check_one_layout([*entries, *evals], [*scenarios, *map(scenario_from_entry, evals)],
                     cfg["minimal_obs"])
    termination_penalty(cfg)
    check_discounts(cfg, [*scenarios, *map(scenario_from_entry, evals)])
    if check_task(cfg["task"]) is not None and cfg["minimal_obs"]:
        raise ValueError("config task needs the full observation (it reads v, v_d); "
                         "minimal_obs must be false")
    check_memory(cfg, scenarios)


def check_memory_config(memory: Any, residual: bool) -> None:
    """``memory``: null or ``{"integral": bool}`` (the integral feature for a learner without
    a reference; a residual run has its own, ``residual.integral``)."""
    if memory is None:
        return
    if not isinstance(memory, Mapping) or set(memory) - {"integral"} \
            or not isinstance(memory.get("integral", False), bool):
        raise ValueError(f"config memory must be null or {{\"integral\": true|false}}, got "
                         f"{memory!r}")
    if memory.get("integral") and residual:
        raise ValueError("config memory.integral is for learners without a reference; a "
                         "residual run takes residual.integral instead")


def memory_integral(cfg: Mapping[str, Any]) -> bool:
    """Whether a config trains with the integral feature (``memory.integral``)."""
    return bool((cfg.get("memory") or {}).get("integral", False))


def check_discounts(cfg: Mapping[str, Any], scenarios: Sequence[Scenario]) -> None:
    """Task v1's shaping keeps the optimal policies only under the learner's own discount:
    every ``reward_v1.gamma`` must equal the algorithm's ``gamma``."""
    gamma = cfg[cfg["algorithm"]].get("gamma", 0.99)
    for sc in scenarios:
        if sc.reward_v1 is not None and sc.reward_v1.gamma != gamma:
            raise ValueError(f"config {cfg['algorithm']}.gamma = {gamma!r} differs from "
                             f"scenario {sc.name!r}'s reward_v1.gamma = {sc.reward_v1.gamma!r}: "
                             "task v1's progress shaping and discounted termination assume "
                             "the learner's discount; set both to one value")


def check_one_layout(entries: Sequence[Any], scenarios: Sequence[Scenario],
                     minimal: bool) -> None:
    """Every training and evaluation scenario of a run shares one observation layout
    (the column names, not only their count): one policy reads them all."""
    first = observation_names(scenarios[0], minimal)
    for entry, sc in zip(entries[1:], scenarios[1:], strict=True):
        if observation_names(sc, minimal) != first:
            raise ValueError(
                f"config curriculum / eval.scenarios mix observation layouts: "
                f"{_entry_name(entries[0])!r} observes {_layout(scenarios[0], minimal)} but "
                f"{_entry_name(entry)!r} observes {_layout(sc, minimal)}; one run trains one "
                "layout (one vehicle model, the same condition extras)")


def layout_of(cfg: Mapping[str, Any]) -> tuple[str, ...]:
    """The observation layout (column names) a config's policy reads
    (:func:`check_one_layout`: every training scenario has it)."""
    return observation_names(scenario_from_entry(training_entries(cfg)[0]), cfg["minimal_obs"])


def _layout(scenario: Scenario, minimal: bool) -> str:
    extras = observation_extras(scenario)
    base = "the minimal fields" if minimal else "the base fields"
    return f"{base} + [{', '.join(extras)}]" if extras else f"{base} only"


def check_memory(cfg: Mapping[str, Any], scenarios: Sequence[Scenario]) -> None:
    """Refuse a buffer (PPO's rollout, SAC's replay) larger than this machine's memory,
    before anything is allocated (ValueError naming the key that sizes it)."""
    algo = get_algorithm(cfg["algorithm"])
    kwargs = cfg[algo.name]
    if not isinstance(kwargs, Mapping):
        return  # check_kwargs names the bad section
    key = algo.buffer_key
    size = kwargs.get(key)
    if size is not None and (isinstance(size, bool) or not isinstance(size, int)):
        return  # not an integer: check_kwargs names it
    slots = cfg["n_worlds"] * sum(sc.n_vehicles for sc in scenarios)
    obs_dim = len(observation_names(scenarios[0], cfg["minimal_obs"]))
    need = 4 * algo.buffer_floats(kwargs, slots, obs_dim, ACTION_DIM)  # float32
    have = physical_memory()
    if have is not None and need > have:
        raise ValueError(f"config {algo.name}.{key} = {kwargs.get(key)!r}: the {algo.buffer_text} "
                         f"of {slots:,} slots would take {need / 2**30:,.3g} GiB, more than this "
                         f"machine's memory ({have / 2**30:.3g} GiB); lower {algo.name}.{key} "
                         "or n_worlds")


def physical_memory() -> int | None:
    """This machine's physical memory [bytes] (None where the OS does not say)."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def training_entries(cfg: Mapping[str, Any]) -> list[Any]:
    """The curriculum entries of a config (just the scenario when there is none), each
    posed in the config's ``task_version`` unless it names its own."""
    cur = cfg.get("curriculum")
    if cur is None:
        cur = [cfg["scenario"]]
    if isinstance(cur, str):
        cur = [c for c in cur.split(",") if c]
    if not isinstance(cur, list) or not cur:
        raise ValueError(f"config curriculum must be a non-empty list of presets or "
                         f"{{'scenario': name, 'overrides': {{...}}}} entries, got {cur!r}")
    return versioned(cur, cfg.get("task_version", "v0"))


def versioned(entries: Sequence[Any], version: str) -> list[Any]:
    """``entries`` posed in task ``version``: under "v1" a name becomes
    ``{"scenario": name, "version": "v1"}`` and an object without a ``version`` gets one;
    under "v0" they are returned as they are."""
    if version == "v0":
        return list(entries)
    return [{"scenario": e, "version": version} if isinstance(e, str)
            else {**e, "version": e.get("version", version)} if isinstance(e, Mapping) else e
            for e in entries]


#: current models a curriculum entry may name (S8a)
def scenario_from_entry(entry: Any) -> Scenario:
    """A scenario from a preset name or ``{"scenario": name, "version": "v0" | "v1",
    "overrides": {...}}``.

    ``version`` "v1" poses the preset as task v1 (:func:`coordpf_env.reward_v1.task_v1`)
    before the overrides. Overrides are Scenario fields; ``reward_v1`` may be a dict of
    :class:`~coordpf_env.reward_v1.RewardV1` fields; ``start`` may be a dict with
    ``"type"`` equal to ``"RandomStart"`` or ``"FixedStart"`` plus that class's fields
    (lists for pairs);
    ``conditions`` a dict for :func:`~coordpf_env.conditions.conditions_from_dict`;
    ``coordination`` a dict for :func:`~coordpf_env.graphs.coordination_from_dict` (S10);
    ``reward`` a dict of
    :class:`~coordpf_env.scenario.RewardWeights` fields (the others keep their defaults),
    e.g. ``{"heading": 0}`` to train without the heading term under a current, where the
    right heading is a crab angle, not zero (S8a).
    """
    if isinstance(entry, str):
        return get_scenario(entry)
    if not isinstance(entry, Mapping) or "scenario" not in entry \
            or set(entry) - {"scenario", "version", "overrides"}:
        raise ValueError(f"a curriculum entry must be a preset name or an object with "
                         f"'scenario' and optional 'version', 'overrides', got {entry!r}")
    version = entry.get("version", "v0")
    if version not in TASK_VERSIONS:
        raise ValueError(f"a curriculum entry's version must be one of {list(TASK_VERSIONS)}, "
                         f"got {version!r} in {entry!r}")
    base = get_scenario(entry["scenario"])
    if version == "v1":
        base = task_v1(base)
    overrides = dict(entry.get("overrides") or {})
    if isinstance(overrides.get("reward_v1"), Mapping):
        overrides["reward_v1"] = RewardV1.from_dict(overrides["reward_v1"])
    start = overrides.get("start")
    if isinstance(start, Mapping):
        fields = dict(start)
        kind = fields.pop("type", "RandomStart")
        classes = {"RandomStart": RandomStart, "FixedStart": FixedStart}
        if kind not in classes:
            raise ValueError(f"start.type must be one of {sorted(classes)}, got {kind!r}")
        tupled = {k: tuple(tuple(x) if isinstance(x, list) else x for x in v)
                  if isinstance(v, list) else v for k, v in fields.items()}
        try:
            overrides["start"] = classes[kind](**tupled)
        except TypeError as err:
            raise ValueError(f"bad start fields for {kind}: {err}") from err
    if isinstance(overrides.get("conditions"), Mapping):
        overrides["conditions"] = conditions_from_dict(overrides["conditions"])
    if isinstance(overrides.get("coordination"), Mapping):
        overrides["coordination"] = coordination_from_dict(overrides["coordination"])
    reward = overrides.get("reward")
    if isinstance(reward, Mapping):
        try:
            overrides["reward"] = RewardWeights(**reward)
        except TypeError as err:
            raise ValueError(f"bad reward fields {sorted(reward)}: allowed "
                             f"{[f.name for f in dataclasses.fields(RewardWeights)]}") from err
    return get_scenario(base, **overrides)



def _entry_name(entry: Any) -> str:
    """A curriculum entry (a scenario name or a dict) as one line, for messages."""
    return entry if isinstance(entry, str) else json.dumps(entry, sort_keys=True)

# --------------------------------------------------------------------------- pieces
def make_vec_env(cfg: Mapping[str, Any]) -> Any:
    """The training vec env of a config (curriculum blocks of ``n_worlds`` worlds each)."""
    from agents.vec_env import CoordPFVecEnv

    scenarios = [scenario_from_entry(e) for e in training_entries(cfg)]
    if len(scenarios) == 1:
        return CoordPFVecEnv(scenarios[0], cfg["n_worlds"], cfg["minimal_obs"],
                             stagger=cfg["stagger"])
    return CoordPFVecEnv(scenarios=scenarios, worlds_per_scenario=cfg["n_worlds"],
                         minimal_obs=cfg["minimal_obs"], stagger=cfg["stagger"])


def termination_penalty(cfg: Mapping[str, Any]) -> float:
    """An optional training-side penalty for a termination (leaving the corridor).

    The env already charges a termination the worst case of staying, sum(w) per step
    left (see :mod:`coordpf_env.reward`), so the default is 0 (off). ``"auto"``
    additionally charges sum(w) / (1 - gamma); a number is used as is. Evaluation
    metrics are unaffected.
    """
    value = cfg["termination_penalty"]
    if value == "auto":
        gamma = float(cfg[cfg["algorithm"]].get("gamma", 0.99))
        worst = max(sum(dataclasses.astuple(scenario_from_entry(e).reward))
                    for e in training_entries(cfg))
        return worst / (1.0 - gamma)
    if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
        raise ValueError(f"config termination_penalty must be \"auto\" or a number >= 0, "
                         f"got {value!r}")
    return float(value)


def penalise_terminations(venv: Any, penalty: float) -> Any:
    """A VecEnvWrapper subtracting ``penalty`` from the reward of slots whose world terminated.

    A time-limit end (``TimeLimit.truncated``) is not penalised.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TerminationPenalty(VecEnvWrapper):
        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            for k in np.flatnonzero(done):  # finished slots only
                if not infos[k].get("TimeLimit.truncated", False):
                    rew[k] -= penalty
            return obs, rew, done, infos

    return TerminationPenalty(venv)


def eval_scenarios(cfg: Mapping[str, Any]) -> list[Scenario]:
    """Scenarios of the periodic evaluation (default: the training ones)."""
    entries = versioned(cfg["eval"]["scenarios"] or [], cfg.get("task_version", "v0")) \
        or training_entries(cfg)
    return [scenario_from_entry(e) for e in entries]


def versions() -> dict[str, str]:
    """Versions of the libraries a run depends on."""
    import gymnasium
    import stable_baselines3
    import torch

    import coordpf_env

    return {"coordpf": coordpf_env.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


def check_algorithm_kwargs(cfg: Mapping[str, Any]) -> None:
    """The config section of ``cfg["algorithm"]`` against its SB3 class, policy and value
    rules (:meth:`agents.algorithms.Algorithm.check_kwargs`; ValueError naming the key)."""
    algo = get_algorithm(cfg["algorithm"])
    algo.check_kwargs(cfg[algo.name])


_unknown_keys = unknown_keys


def evaluate_for_selection(cfg: Mapping[str, Any], model: Any, norm: Any,
                           residuals: Sequence[Any] | None = None
                           ) -> tuple[dict[str, float], float]:
    """The periodic evaluation of training: the S7 metrics of ``model`` (an SB3 model or
    policy, observations normalised by ``norm``) on ``eval.episodes`` seeded episodes of
    each evaluation scenario, averaged (fleet-level metrics), and the selection score."""
    from agents.evaluate import evaluate
    from agents.policies import TrainedPolicy

    scenarios = eval_scenarios(cfg)
    residuals = residuals if residuals is not None else [None] * len(scenarios)
    memory = memory_integral(cfg)
    runs = [evaluate(TrainedPolicy(model, norm, "training", residual=res,
                                   memory=integral_binding(sc, cfg["minimal_obs"])
                                   if memory else None),
                     sc, cfg["eval"]["episodes"], cfg["eval"]["seed"], cfg["minimal_obs"])
            for sc, res in zip(scenarios, residuals, strict=True)]
    episodes = [m for r in runs for m in r.episodes]
    keys = [k for k in episodes[0] if "/" not in k]  # fleet-level metrics
    mean = {k: float(np.mean([e[k] for e in episodes])) for k in keys}
    return mean, selection_score(mean, cfg["eval"]["select_by"])


def record_evaluation(run: FsPath, timesteps: int, best: float, mean: Mapping[str, float]) -> None:
    """Append one evaluation's mean metrics to the run's :data:`EVAL_LOG`."""
    with open(run / EVAL_LOG, "a") as fh:
        kept = best if np.isfinite(best) else None
        fh.write(json.dumps({"timesteps": timesteps, "best": kept,
                             **{k: (v if np.isfinite(v) else None)
                                for k, v in mean.items()}}) + "\n")


def _make_eval_callback(cfg: Mapping[str, Any], run: FsPath, best: float,
                        at_start: bool) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.residual import Residual

    spec = ResidualSpec.from_json(cfg["residual"])
    select_by = cfg["eval"]["select_by"]

    class FormationEvalCallback(BaseCallback):
        """Every ``eval.freq`` timesteps: S7 metrics on seeded episodes, best model kept."""

        def __init__(self) -> None:
            super().__init__()
            self.freq = cfg["eval"]["freq"]
            self.scenarios = eval_scenarios(cfg)
            self.residuals = [None if spec is None else Residual(spec, sc)
                              for sc in self.scenarios]
            self.best = best
            self.next_at = 0

        def _on_training_start(self) -> None:
            self.num_timesteps = self.model.num_timesteps
            self.next_at = self.num_timesteps + self.freq
            if at_start:
                self.evaluate_now()

        def evaluate_now(self) -> float:
            norm = self.model.get_vec_normalize_env()
            mean, score = evaluate_for_selection(cfg, self.model, norm, self.residuals)
            for k, v in mean.items():
                if np.isfinite(v):
                    self.logger.record(f"eval/{k}", v)
            if score < self.best:
                self.best = score
                save_model_state(run / BEST_DIR, self.model, norm, optimizer=False,
                                 residual=cfg["residual"], observation_names=layout_of(cfg),
                                 memory=cfg.get("memory"),
                                 extra={"eval_formation_rms": mean["formation_rms"],
                                        "eval_score": score, "selected_by": select_by})
            if np.isfinite(self.best):
                self.logger.record("eval/best_score", self.best)
            self.logger.dump(self.num_timesteps)
            record_evaluation(run, self.num_timesteps, self.best, mean)
            return score

        def _on_step(self) -> bool:
            if self.freq > 0 and self.num_timesteps >= self.next_at:
                self.evaluate_now()
                while self.next_at <= self.num_timesteps:
                    self.next_at += self.freq
            return True

        def _on_training_end(self) -> None:
            self.evaluate_now()

    return FormationEvalCallback()


def _make_checkpoint_callback(run: FsPath, freq: int, residual: Mapping[str, Any] | None,
                              names: Sequence[str],
                              memory: Mapping[str, Any] | None = None) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoints(BaseCallback):
        """A training state every ``freq`` steps, at a rollout start (after an update:
        PPO's rollout, SAC's ``train_freq`` collection), so the weights, optimizer and
        normaliser match ``num_timesteps`` exactly."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0

        def _on_training_start(self) -> None:
            self.next_at = (self.model.num_timesteps // freq + 1) * freq

        def _on_rollout_start(self) -> None:
            n = self.model.num_timesteps
            if n >= self.next_at:
                save_model_state(run / CHECKPOINT_DIR / f"step_{n}", self.model,
                                 self.model.get_vec_normalize_env(), optimizer=True,
                                 residual=residual, observation_names=names,
                                 memory=memory)
                while self.next_at <= n:
                    self.next_at += freq

        def _on_step(self) -> bool:
            return True

    return Checkpoints()


#: ``eval.select_by``: what ``best/`` minimises, over the evaluation's mean metrics
SELECT_BY = {
    "formation_rms": "mean formation RMS",
    "formation_rms_last_half": "mean last-half formation RMS (the steady state)",
    "success": "1 - mean S7 success, plus mean formation RMS / 1e6 to break ties",
}


def selection_score(mean: Mapping[str, float], select_by: str) -> float:
    """The score ``best/`` minimises (:data:`SELECT_BY`); inf when an episode terminated
    (an episode cut short has a short, flattering RMS: never best)."""
    if mean["terminated"] != 0.0:
        return float("inf")
    if select_by == "success":
        return 1.0 - mean["success"] + mean["formation_rms"] / 1e6
    return float(mean[select_by])


def _best_so_far(run: FsPath) -> float:
    """The selection score of the run's best state (inf when there is none)."""
    try:
        meta = read_meta(run / BEST_DIR)
    except RunFolderError:
        return float("inf")
    score = meta.get("eval_score", meta.get("eval_formation_rms"))  # older states: the RMS
    return float(score) if isinstance(score, int | float) else float("inf")


def _trim_eval_log(run: FsPath, steps: int) -> None:
    """Drop evaluations made after ``steps`` (a resume from an older checkpoint redoes them)."""
    log = run / EVAL_LOG
    if not log.is_file():
        return
    keep = []
    for line in log.read_text().splitlines():
        try:
            if json.loads(line).get("timesteps", 0) <= steps:
                keep.append(line)
        except (json.JSONDecodeError, AttributeError):
            continue  # a torn last line of an interrupted run
    tmp = log.with_name(f".{log.name}.tmp")
    tmp.write_text("".join(k + "\n" for k in keep))
    tmp.replace(log)


def check_out(run: FsPath, overwrite: bool) -> None:
    """Refuse a non-empty ``--out`` unless ``overwrite``, which replaces run folders only."""
    check_output_dir(run)
    if run.is_dir() and any(run.iterdir()):
        if not overwrite:
            raise UsageError(f"--out {str(run)!r} is not empty; pass --resume to continue that "
                             "run, --overwrite to replace it, or choose a new folder")
        if not (run / CONFIG_FILE).is_file():
            raise UsageError(f"--overwrite: {str(run)!r} is not a coordpf run folder (no "
                             f"{CONFIG_FILE}); refusing to delete it")


def rollout_total(start: int, target: int, rollout: int) -> int:
    """The step count training stops at: whole iterations (PPO rollouts, SAC
    ``train_freq`` collections) of ``rollout`` agent-steps until ``>= target``."""
    remaining = max(0, target - start)
    return start + -(-remaining // rollout) * rollout


def _read_record(run: FsPath) -> dict[str, Any]:
    saved = run / CONFIG_FILE
    if not saved.is_file():
        raise UsageError(f"--resume needs a run folder with {CONFIG_FILE}, got {str(run)!r}")
    try:
        record = json.loads(saved.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise RunFolderError(f"{str(saved)!r} is not readable JSON ({err})") from None
    if not isinstance(record, dict) or not isinstance(record.get("config"), dict):
        raise RunFolderError(f"{str(saved)!r} has no 'config' object")
    return record


# --------------------------------------------------------------------------- training
def build_env(cfg: Mapping[str, Any]) -> Any:
    """The training env stack: native vec env, residual wrapper or integral feature
    (``memory.integral``) when configured,
    VecMonitor (episode stats of the env's own reward), precision and quadratic shaping
    (:mod:`agents.shaping`, when ``shaping.precision`` or ``shaping.quadratic`` > 0),
    task v1's reward (:mod:`agents.task_proto`, when ``task`` is set), termination penalty,
    VecNormalize."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.vec_env import IntegralVecEnv, ResidualVecEnv

    venv = make_vec_env(cfg)
    spec = ResidualSpec.from_json(cfg["residual"])
    if spec is not None:
        venv = ResidualVecEnv(venv, spec)
    elif memory_integral(cfg):
        venv = IntegralVecEnv(venv)
    venv = VecMonitor(venv)
    shaping = check_shaping(cfg["shaping"])
    if shaping["precision"] > 0 or shaping["quadratic"] > 0:
        from agents.shaping import precision_shaping

        venv = precision_shaping(venv, shaping["precision"], shaping["eps"],
                                 shaping["quadratic"])
    gamma = cfg[cfg["algorithm"]].get("gamma", 0.99)
    task = check_task(cfg["task"])
    if task is not None:  # task v1's reward and termination (agents.task_proto)
        from agents.task_proto import task_reward

        venv = task_reward(venv, task, gamma)
    penalty = termination_penalty(cfg)
    if penalty > 0:
        venv = penalise_terminations(venv, penalty)
    return VecNormalize(venv, gamma=gamma, **cfg["vecnormalize"])


def build_model(cfg: Mapping[str, Any], env: Any, tensorboard_log: str | None = None) -> Any:
    """A fresh SB3 model of ``cfg["algorithm"]`` on ``env`` (ValueError if SB3 refuses it)."""
    algo = get_algorithm(cfg["algorithm"])
    kwargs = copy.deepcopy(cfg[algo.name])
    try:
        return algo.model_class()("MlpPolicy", env, seed=cfg["seed"], device=cfg["device"],
                                  tensorboard_log=tensorboard_log, verbose=0, **kwargs)
    except (TypeError, ValueError, AssertionError) as err:
        raise ValueError(f"config {algo.name} {kwargs}: {algo.name.upper()} refuses it: "
                         f"{err}") from None


def restore_state(model: Any, env: Any, state: LoadedState, algo: Algorithm) -> None:
    """Load a training state (weights, optimisers, training fields, normaliser, step
    count) into a freshly built ``model`` and its VecNormalize ``env``."""
    if state.algorithm != algo.name:
        raise RunFolderError(f"{state.path}: a {state.algorithm} state cannot resume a "
                             f"{algo.name} model")
    policy = state.build_policy()
    try:
        model.policy.load_state_dict(policy.state_dict())
        algo.restore(model, state.optimizer or {}, state.meta)
    except (RuntimeError, ValueError, KeyError) as err:
        raise RunFolderError(f"{state.path}: the saved state does not fit the config's "
                             f"policy ({str(err).splitlines()[0]})") from None
    if state.normalizer is not None:
        state.normalizer.apply_to(env)
    model.num_timesteps = state.num_timesteps


def train(config: Mapping[str, Any], resume: bool = False,
          timesteps: int | None = None, overwrite: bool = False,
          command: Sequence[str] | None = None,
          log: Callable[[str], None] = print) -> FsPath:
    """Train (or resume) ``config["algorithm"]`` (PPO by default) as configured; returns
    the run folder.

    Args:
        config: a resolved config (:func:`load_config`) or a partial one, which is
            overlaid on the defaults of its ``scenario`` and ``algorithm``; ``out`` must
            be set.
        resume: continue ``out`` from its newest complete state with its saved config.
        timesteps: on resume, the new total (default: the saved run's).
        overwrite: replace an existing run folder ``out``.
        command: the command line recorded in ``config.json`` (default ``sys.argv``).
        log: where progress lines go.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    partial = dict(config)
    cfg = load_config(partial.pop("scenario", None), None, (),
                      algorithm=partial.get("algorithm"))
    cfg = _merge(cfg, partial)
    check_config(cfg)
    if cfg["out"] is None:
        raise ValueError("config out (the run directory) must be set, e.g. runs/paper")
    run = FsPath(cfg["out"])
    command = list(sys.argv if command is None else command)
    now = time.strftime("%Y-%m-%dT%H:%M:%S")
    state = None
    if resume:
        if overwrite:
            raise UsageError("--resume and --overwrite exclude each other")
        record = _read_record(run)
        if record.get("trainer") == "torchrl":
            raise UsageError(f"{str(run)!r} is a {record.get('learner')} run of coordpf train "
                             f"{record.get('learner')} (TorchRL), which cannot be resumed")
        saved_cfg = record["config"]
        saved_algo = saved_cfg.get("algorithm", "ppo")
        if saved_algo != cfg["algorithm"]:
            raise UsageError(f"{str(run)!r} is a {saved_algo} run; resume it with "
                             f"coordpf train {saved_algo} --resume")
        # keys added to the defaults since the run was saved take their default values
        cfg = _merge(load_config(saved_cfg.get("scenario"), None, (), algorithm=saved_algo),
                     saved_cfg)
        cfg["out"] = str(run)  # the folder may have moved since
        if timesteps is not None:
            cfg["timesteps"] = timesteps
        check_config(cfg)
        if is_legacy(run) and not checkpoints(run) and not is_state(run / MODEL_DIR):
            raise UsageError(f"{str(run)!r} is a legacy SB3 run folder (pickles); it cannot be "
                             "resumed, only evaluated with --trust or converted "
                             "(python -m agents.convert_legacy)")
        state = newest_training_state(run)
    else:
        check_out(run, overwrite)
    algo = get_algorithm(cfg["algorithm"])
    algo.check_kwargs(cfg[algo.name])
    torch.set_num_threads(cfg["torch_threads"])

    env = build_env(cfg)
    model = build_model(cfg, env, str(run / "tb") if cfg["tensorboard"] else None)
    start = 0
    if state is not None:
        restore_state(model, env, state, algo)
        start = state.num_timesteps
        env.seed(cfg["seed"] + start)
        log(f"coordpf train: resuming {run} from {state.path.relative_to(run)} "
            f"({start:,} steps)")
        note = algo.on_resume(model, start)
        if note:
            log(note)
    iteration = algo.iteration_steps(model)
    total = rollout_total(start, cfg["timesteps"], iteration)
    if total != max(start, cfg["timesteps"]):
        log(f"coordpf train: --timesteps {cfg['timesteps']:,} rounds up to {total:,} "
            f"({algo.iteration_text(model)})")

    # the model is built and the config checked: only now is the run folder written
    if state is not None:
        record["config"] = cfg
        record.setdefault("command", record.get("argv"))
        record.setdefault("resumes", []).append(
            {"command": command, "started": now, "from": str(state.path.relative_to(run)),
             "from_timesteps": start, "timesteps": cfg["timesteps"], "versions": versions()})
        _trim_eval_log(run, start)
    else:
        check_out(run, overwrite)
        if overwrite and run.is_dir():
            import shutil

            shutil.rmtree(run)
        run.mkdir(parents=True, exist_ok=True)
        record = {"format": FORMAT, "algorithm": algo.name, "residual": cfg["residual"],
                  "config": cfg, "versions": versions(), "seed": cfg["seed"],
                  "command": command, "started": now, "resumes": [],
                  "scenarios": [scenario_dict(scenario_from_entry(e))
                                for e in training_entries(cfg)]}
    write_json_atomic(run / CONFIG_FILE, record)

    callbacks = [_make_eval_callback(cfg, run, _best_so_far(run) if resume else float("inf"),
                                     cfg["eval"]["at_start"] and not resume)]
    if cfg["checkpoint_freq"] > 0:
        callbacks.append(_make_checkpoint_callback(run, cfg["checkpoint_freq"],
                                                   cfg["residual"], layout_of(cfg),
                                                   cfg.get("memory")))
    remaining = cfg["timesteps"] - start
    if remaining > 0:
        model.learn(remaining, callback=CallbackList(callbacks), progress_bar=cfg["progress_bar"],
                    reset_num_timesteps=state is None, tb_log_name=algo.name.upper())
    save_model_state(run / MODEL_DIR, model, env, optimizer=True, residual=cfg["residual"],
                     memory=cfg.get("memory"),
                     observation_names=layout_of(cfg))
    env.close()
    return run


def train_ppo(config: Mapping[str, Any], **kwargs: Any) -> FsPath:
    """:func:`train` with PPO (keyword arguments as :func:`train`'s)."""
    return train({**config, "algorithm": "ppo"}, **kwargs)


def train_sac(config: Mapping[str, Any], **kwargs: Any) -> FsPath:
    """:func:`train` with SAC (keyword arguments as :func:`train`'s)."""
    return train({**config, "algorithm": "sac"}, **kwargs)


def build_parser(algorithm: str = "ppo") -> argparse.ArgumentParser:
    """The parser of ``coordpf train ALGORITHM`` (the algorithm is ``main``'s first argument)."""
    upper = algorithm.upper()
    p = CommandParser(prog=f"coordpf train {algorithm}",
                      description=f"Train {upper} (parameter sharing) on a coordpf scenario.",
                      epilog="Run folders hold data files only (no pickle); legacy SB3 folders "
                             "cannot be resumed (convert: python -m agents.convert_legacy).")
    p.add_argument("--scenario", default=None, help=f"preset, one of {sorted(SCENARIOS)}")
    p.add_argument("--timesteps", type=int, default=None,
                   help="total agent-steps (rounded up to whole iterations, printed)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--out", default=None, help="run folder (new or empty), e.g. runs/paper")
    p.add_argument("--config", default=None, help="JSON file overlaid on the preset's config")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help=f"override a config entry, e.g. {algorithm}.learning_rate=1e-4 "
                        "(repeatable)")
    p.add_argument("--curriculum", default=None,
                   help="comma-separated presets trained together, e.g. line,circle,sine")
    p.add_argument("--n-worlds", type=int, default=None, help="worlds per scenario")
    p.add_argument("--residual", default=None, metavar="REFERENCE",
                   help="learn a correction on a reference controller (lyapunov); the "
                        "applied action is clip(reference + scale * learned, -1, 1), scale "
                        "from residual.scale (default 0.3)")
    p.add_argument("--torch-threads", type=int, default=None, help="torch threads (default 1)")
    p.add_argument("--task-version", default=None, choices=TASK_VERSIONS,
                   help="the task: v0 (the env ids -v0) or v1 (-v1: 0.25 s control period, "
                        "reward v1, and the v1 recipe's training defaults)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true",
                       help="continue --out from its newest complete state (final model or "
                            "checkpoint)")
    group.add_argument("--overwrite", action="store_true",
                       help="replace the run folder --out (deletes it first)")
    return p


def main_sb3(algorithm: str, argv: Sequence[str]) -> int:
    """``coordpf train ppo|sac ...``."""
    args = build_parser(algorithm).parse_args(list(argv))
    curriculum = None if args.curriculum is None else [c for c in args.curriculum.split(",") if c]
    residual = None if args.residual is None else {"policy": args.residual}

    def body() -> int:
        cfg = load_config(args.scenario, args.config, args.set, algorithm=algorithm,
                          timesteps=args.timesteps, seed=args.seed, out=args.out,
                          curriculum=curriculum, n_worlds=args.n_worlds, residual=residual,
                          torch_threads=args.torch_threads, task_version=args.task_version)
        needed = ["torch", "stable_baselines3"]
        needed += ["tensorboard"] if cfg["tensorboard"] else []
        needed += ["tqdm", "rich"] if cfg["progress_bar"] else []
        require(needed, "training")
        if args.timesteps is None and not args.resume:
            print(f"coordpf train: {algorithm.upper()} for {cfg['timesteps']:,} agent-steps, the "
                  "config's budget (--timesteps sets it)")
        run = train(cfg, resume=args.resume, timesteps=args.timesteps,
                    overwrite=args.overwrite, command=["coordpf", "train", algorithm, *argv])
        watch = f" (watch: tensorboard --logdir {run / 'tb'})" if (run / "tb").is_dir() else ""
        print(f"coordpf train: run saved in {run}{watch}")
        return 0

    return run_command("coordpf train", body, args.debug)


def main_ppo(argv: Sequence[str]) -> int:
    """``coordpf train ppo ...``."""
    return main_sb3("ppo", argv)


def main_sac(argv: Sequence[str]) -> int:
    """``coordpf train sac ...``."""
    return main_sb3("sac", argv)


def main_rllib(argv: Sequence[str]) -> int:
    """``coordpf train rllib ...``: RLlib multi-agent PPO (:mod:`agents.rllib_train`, [ray])."""
    from agents.rllib_train import main as rllib_main

    return int(rllib_main(list(argv)) or 0)


def main_torchrl(learner: str) -> Callable[[Sequence[str]], int]:
    """``coordpf train mappo|ippo ...``: TorchRL multi-agent PPO (:mod:`agents.torchrl_train`)."""
    def entry(argv: Sequence[str]) -> int:
        from agents.torchrl_train import main as torchrl_main

        return int(torchrl_main(learner, list(argv)) or 0)

    return entry


#: ``coordpf train ALGO ...``: algorithm name -> its entry point (argv after the name)
ALGORITHMS: dict[str, Callable[[Sequence[str]], int]] = {
    "ppo": main_ppo, "sac": main_sac, "rllib": main_rllib,
    "mappo": main_torchrl("mappo"), "ippo": main_torchrl("ippo")}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``coordpf train``: the algorithm is the first argument."""
    args = list(sys.argv[1:] if argv is None else argv)
    usage = f"usage: coordpf train {{{','.join(ALGORITHMS)}}} [options] (--help after the name)"
    if not args or args[0] == "--debug":
        print(f"coordpf train: missing algorithm; {usage}", file=sys.stderr)
        return 2
    if args[0] in ("-h", "--help"):
        print(usage)
        return 0
    if args[0] not in ALGORITHMS:
        print(f"coordpf train: unknown algorithm {args[0]!r}; choose from {sorted(ALGORITHMS)}",
              file=sys.stderr)
        return 2
    return ALGORITHMS[args[0]](args[1:])
