"""The run-folder format of ``coordpf train``: data files only, no pickle.

A run folder holds ``config.json`` (the resolved config, the original command, the
resume history) and *states*: directories written atomically (a temporary directory
renamed into place, so a state is either complete or absent), each with

    state.json        format, algorithm ("ppo" or "sac"; absent: "ppo"), residual (null
                      or the residual spec, :mod:`agents.residual`), num_timesteps,
                      observation/action spaces, observation_names (the layout's
                      columns), policy_kwargs, sha256 of the files below; training
                      states add n_updates (and SAC's log_ent_coef); last,
                      ``state_sha256``: the sha256 of state.json's own other entries
                      (:func:`state_digest`), so an edited state.json is refused too
    policy.pt         the policy state dict (``torch.load(weights_only=True)``): PPO's
                      ActorCriticPolicy, SAC's SACPolicy (actor, critic, critic target)
    optimizer.pt      the optimizer state dict (training states only; SAC: one per
                      actor, critic and entropy coefficient). SAC's replay buffer is not
                      stored (:mod:`agents.algorithms`)
    normalizer.json   VecNormalize statistics: obs_rms / ret_rms mean, var, count, clip
                      values, epsilon, gamma (absent when the run did not normalise)

The states of a run: ``model/`` (final), ``best/`` (best by evaluation formation error)
and ``checkpoints/step_<n>/``. Loading rebuilds the algorithm's SB3 policy from the
spaces and ``policy_kwargs`` and loads the weights; nothing is unpickled. Legacy SB3
folders (``*.zip`` + ``*_vecnormalize.pkl``) need unpickling and are loaded only with
``trust=True`` (:mod:`agents.policies`, :mod:`agents.convert_legacy`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np

FORMAT = "coordpf-run/1"
STATE_FILE = "state.json"
WEIGHTS_FILE = "policy.pt"
OPTIMIZER_FILE = "optimizer.pt"
NORMALIZER_FILE = "normalizer.json"
CONFIG_FILE = "config.json"
MODEL_DIR = "model"
BEST_DIR = "best"
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_RE = re.compile(r"step_(\d+)")


class RunFolderError(ValueError):
    """A run folder or state that is missing, damaged or of the wrong shape."""


# --------------------------------------------------------------------------- normaliser
def _array(doc: Mapping[str, Any], key: str, dim: int, where: str) -> np.ndarray:
    value = doc.get(key)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.empty(0)
    if arr.shape != (dim,) or not np.isfinite(arr).all():
        raise RunFolderError(f"{where}: {key} must be a list of {dim} finite numbers, "
                             f"got {str(value)[:60]!r}")
    return arr


def _number(doc: Mapping[str, Any], key: str, where: str, lo: float = 0.0) -> float:
    value = doc.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(value) or value < lo:
        raise RunFolderError(f"{where}: {key} must be a finite number >= {lo:g}, got {value!r}")
    return float(value)


def _epsilon(doc: Mapping[str, Any], var: np.ndarray, where: str) -> float:
    """VecNormalize divides by sqrt(var + epsilon): it must be > 0 where a variance is 0."""
    eps = _number(doc, "epsilon", where)
    if eps <= 0.0 and (var <= 0.0).any():
        i = int(np.flatnonzero(var <= 0.0)[0])
        raise RunFolderError(f"{where}: obs_rms.var[{i}] = 0 with epsilon = {eps!r}: the "
                             "normalised observation would be 0/0; epsilon must be > 0")
    return eps


@dataclass
class NormalizerStats:
    """VecNormalize's statistics as data (what its pickle holds, minus the env).

    ``normalize_obs`` is VecNormalize's own (its ``_normalize_obs`` on these
    statistics), so a converted policy normalises bit for bit like the legacy one.
    """

    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float
    clip_obs: float
    clip_reward: float
    epsilon: float
    gamma: float
    norm_obs: bool
    norm_reward: bool

    @property
    def obs_rms(self) -> Any:
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        rms = RunningMeanStd(shape=self.obs_mean.shape)
        rms.mean, rms.var, rms.count = self.obs_mean, self.obs_var, self.obs_count
        return rms

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """Observations as the network saw them (float32); statistics never change."""
        from stable_baselines3.common.vec_env import VecNormalize

        if not self.norm_obs:
            return np.asarray(obs)
        normed = VecNormalize._normalize_obs(self, np.asarray(obs), self.obs_rms)  # type: ignore[arg-type]
        return np.asarray(normed).astype(np.float32)

    @classmethod
    def from_vecnormalize(cls, vn: Any) -> NormalizerStats:
        """The statistics of a VecNormalize (live, or unpickled from a legacy file)."""
        return cls(np.array(vn.obs_rms.mean, dtype=np.float64),
                   np.array(vn.obs_rms.var, dtype=np.float64), float(vn.obs_rms.count),
                   float(np.asarray(vn.ret_rms.mean)), float(np.asarray(vn.ret_rms.var)),
                   float(vn.ret_rms.count), float(vn.clip_obs), float(vn.clip_reward),
                   float(vn.epsilon), float(vn.gamma), bool(vn.norm_obs), bool(vn.norm_reward))

    def apply_to(self, vn: Any) -> None:
        """Load these statistics into a live VecNormalize (resuming training)."""
        if vn.obs_rms.mean.shape != self.obs_mean.shape:
            raise RunFolderError(f"normaliser statistics for {self.obs_mean.shape[0]} "
                                 f"observation entries, the env has {vn.obs_rms.mean.shape[0]}")
        vn.obs_rms.mean, vn.obs_rms.var = self.obs_mean.copy(), self.obs_var.copy()
        vn.obs_rms.count = self.obs_count
        vn.ret_rms.mean, vn.ret_rms.var = np.float64(self.ret_mean), np.float64(self.ret_var)
        vn.ret_rms.count = self.ret_count
        vn.clip_obs, vn.clip_reward, vn.epsilon, vn.gamma = (
            self.clip_obs, self.clip_reward, self.epsilon, self.gamma)
        vn.norm_obs, vn.norm_reward = self.norm_obs, self.norm_reward

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (floats round-trip exactly through ``repr``)."""
        return {"obs_rms": {"mean": self.obs_mean.tolist(), "var": self.obs_var.tolist(),
                            "count": self.obs_count},
                "ret_rms": {"mean": self.ret_mean, "var": self.ret_var,
                            "count": self.ret_count},
                "clip_obs": self.clip_obs, "clip_reward": self.clip_reward,
                "epsilon": self.epsilon, "gamma": self.gamma, "norm_obs": self.norm_obs,
                "norm_reward": self.norm_reward}

    @classmethod
    def from_json(cls, doc: Any, obs_dim: int, where: str) -> NormalizerStats:
        """Validated statistics for ``obs_dim`` observation entries."""
        if not isinstance(doc, dict):
            raise RunFolderError(f"{where} must hold a JSON object")
        for key in ("obs_rms", "ret_rms"):
            if not isinstance(doc.get(key), dict):
                raise RunFolderError(f"{where}: missing object {key!r}")
        o, r = doc["obs_rms"], doc["ret_rms"]
        var = _array(o, "var", obs_dim, f"{where} obs_rms")
        if (var < 0).any():
            raise RunFolderError(f"{where}: obs_rms.var must be >= 0")
        flags = {}
        for key in ("norm_obs", "norm_reward"):
            if not isinstance(doc.get(key), bool):
                raise RunFolderError(f"{where}: {key} must be true or false, got "
                                     f"{doc.get(key)!r}")
            flags[key] = doc[key]
        return cls(_array(o, "mean", obs_dim, f"{where} obs_rms"), var,
                   _number(o, "count", f"{where} obs_rms"),
                   _number(r, "mean", f"{where} ret_rms", -math.inf),
                   _number(r, "var", f"{where} ret_rms"), _number(r, "count", f"{where} ret_rms"),
                   _number(doc, "clip_obs", where), _number(doc, "clip_reward", where),
                   _epsilon(doc, var, where), _number(doc, "gamma", where),
                   flags["norm_obs"], flags["norm_reward"])


# --------------------------------------------------------------------------- writing
def _sha256(path: FsPath) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


#: the entry of state.json that holds the digest of its other entries
SELF_DIGEST = "state_sha256"


def state_digest(meta: Mapping[str, Any]) -> str:
    """sha256 of a state.json's entries other than :data:`SELF_DIGEST`, as canonical JSON
    (sorted keys, no spaces; JSON numbers round-trip exactly, so the digest of a read
    document equals the one written)."""
    body = {k: v for k, v in meta.items() if k != SELF_DIGEST}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def write_json_atomic(path: FsPath, doc: Any) -> None:
    """Write JSON to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(doc, indent=2, default=str, allow_nan=False) + "\n")
    os.replace(tmp, path)


def save_state(target: FsPath, policy: Any, normalizer: NormalizerStats | None,
               num_timesteps: int, policy_kwargs: Mapping[str, Any], *,
               optimizer: Any = None, extra: Mapping[str, Any] | None = None,
               algorithm: str = "ppo", residual: Mapping[str, Any] | None = None,
               observation_names: Sequence[str] | None = None,
               memory: Mapping[str, Any] | None = None) -> FsPath:
    """Write a state directory atomically (see the module docstring); returns ``target``.

    Args:
        target: the state directory (``run/model``, ``run/best``, ``run/checkpoints/step_N``);
            an existing one is replaced.
        policy: the SB3 policy (``model.policy``: PPO's ActorCriticPolicy, SAC's SACPolicy).
        normalizer: its normalisation statistics, or None.
        num_timesteps: training steps behind the weights.
        policy_kwargs: the keyword arguments the policy was built with (JSON values).
        optimizer: the optimizer (or a dict of optimizer state dicts) whose state is
            kept (training states), or None.
        extra: more JSON fields for ``state.json`` (e.g. the evaluation score).
        algorithm: ``"ppo"`` or ``"sac"`` (which policy class loading rebuilds).
        residual: the residual spec (:class:`agents.residual.ResidualSpec` as JSON), or None.
        observation_names: the columns of the observation layout the policy reads
            (:func:`coordpf_env.observation.observation_names`), or None (unknown).
        memory: the run's ``memory`` config (``{"integral": true}``: the network reads the
            integral feature after the observation, :class:`agents.vec_env.IntegralVecEnv`);
            stored only when on.
    """
    import torch

    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    torch.save(policy.state_dict(), tmp / WEIGHTS_FILE)
    files = [WEIGHTS_FILE]
    if optimizer is not None:
        state = optimizer if isinstance(optimizer, Mapping) else optimizer.state_dict()
        torch.save(dict(state), tmp / OPTIMIZER_FILE)
        files.append(OPTIMIZER_FILE)
    if normalizer is not None:
        (tmp / NORMALIZER_FILE).write_text(json.dumps(normalizer.to_json(), allow_nan=False))
        files.append(NORMALIZER_FILE)
    obs, act = policy.observation_space, policy.action_space
    doc = {"format": FORMAT, "algorithm": algorithm,
           "residual": None if residual is None else dict(residual),
           "num_timesteps": int(num_timesteps),
           "observation_space": {"low": obs.low.tolist(), "high": obs.high.tolist()},
           "action_space": {"low": act.low.tolist(), "high": act.high.tolist()},
           "policy_kwargs": dict(policy_kwargs), "normalizer": normalizer is not None,
           "files": {f: _sha256(tmp / f) for f in files}, **(extra or {})}
    if observation_names is not None:
        doc["observation_names"] = list(observation_names)
    if memory is not None and memory.get("integral"):
        doc["memory"] = dict(memory)
    doc[SELF_DIGEST] = state_digest(doc)
    (tmp / STATE_FILE).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    old = target.with_name(f".{target.name}.old-{os.getpid()}")
    if target.exists():
        os.replace(target, old)
    os.replace(tmp, target)
    if old.exists():
        shutil.rmtree(old)
    return target


# --------------------------------------------------------------------------- reading
@dataclass
class LoadedState:
    """A state directory, read and checked."""

    path: FsPath
    meta: dict[str, Any]
    weights: dict[str, Any]
    normalizer: NormalizerStats | None
    optimizer: dict[str, Any] | None

    @property
    def num_timesteps(self) -> int:
        return int(self.meta["num_timesteps"])

    @property
    def algorithm(self) -> str:
        """``"ppo"`` or ``"sac"`` (states written before SAC existed are PPO's)."""
        return str(self.meta.get("algorithm", "ppo"))

    @property
    def residual(self) -> Any:
        """The state's :class:`agents.residual.ResidualSpec`, or None (not residual)."""
        from agents.residual import ResidualSpec

        return ResidualSpec.from_json(self.meta.get("residual"))

    def build_policy(self) -> Any:
        """The SB3 policy rebuilt from the spaces and policy_kwargs, weights loaded."""
        return build_policy(self.meta, self.weights, str(self.path))


def is_state(path: FsPath) -> bool:
    """Whether ``path`` looks like a state directory (has ``state.json``)."""
    return (path / STATE_FILE).is_file()


def read_json(path: FsPath, what: str) -> Any:
    """A JSON file of a run folder; RunFolderError naming ``what`` and the file when it is
    missing, unreadable, not JSON, nested too deeply or holds an integer beyond Python's
    digit limit."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{what} {str(path)!r} is missing") from None
    except (OSError, ValueError, RecursionError) as err:  # JSONDecodeError is a ValueError
        text = str(err).splitlines()[0][:100] if str(err) else type(err).__name__
        raise RunFolderError(f"{what} {str(path)!r} is not readable JSON ({text})") from None


def run_config(path: str | FsPath) -> dict[str, Any]:
    """The ``config.json`` record of the run folder holding ``path`` (the folder, its parent
    or grandparent; empty if absent, RunFolderError if unreadable)."""
    p = FsPath(path)
    for folder in (p, p.parent, p.parent.parent):
        if (folder / CONFIG_FILE).is_file():
            doc = read_json(folder / CONFIG_FILE, "run config")
            return doc if isinstance(doc, dict) else {}
    return {}


def _space(meta: Mapping[str, Any], key: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    doc = meta.get(key)
    if not isinstance(doc, dict):
        raise RunFolderError(f"{where}: missing {key!r}")
    try:
        low = np.asarray(doc["low"], dtype=np.float32)
        high = np.asarray(doc["high"], dtype=np.float32)
    except (KeyError, TypeError, ValueError):
        raise RunFolderError(f"{where}: {key} needs lists 'low' and 'high'") from None
    if low.ndim != 1 or low.shape != high.shape or low.size == 0 or not (low <= high).all():
        raise RunFolderError(f"{where}: {key} low/high must be equal-length lists with "
                             f"low <= high")
    return low, high


def read_meta(path: FsPath) -> dict[str, Any]:
    """``state.json`` of a state directory, checked (no weights loaded)."""
    where = str(path / STATE_FILE)
    meta = read_json(path / STATE_FILE, "state file")
    if not isinstance(meta, dict):
        raise RunFolderError(f"{where} must hold a JSON object")
    if meta.get("format") != FORMAT:
        raise RunFolderError(f"{where}: format must be {FORMAT!r}, got {meta.get('format')!r}")
    n = meta.get("num_timesteps")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise RunFolderError(f"{where}: num_timesteps must be an integer >= 0, got {n!r}")
    _space(meta, "observation_space", where)
    _space(meta, "action_space", where)
    if not isinstance(meta.get("policy_kwargs"), dict):
        raise RunFolderError(f"{where}: policy_kwargs must be an object")
    from agents.algorithms import get_algorithm
    from agents.residual import ResidualSpec

    try:
        get_algorithm(meta.get("algorithm", "ppo"))
        ResidualSpec.from_json(meta.get("residual"))
    except ValueError as err:
        raise RunFolderError(f"{where}: {err}") from None
    if not isinstance(meta.get("files"), dict) or WEIGHTS_FILE not in meta["files"]:
        raise RunFolderError(f"{where}: 'files' must list {WEIGHTS_FILE} with its sha256")
    if not isinstance(meta.get("normalizer"), bool) or \
            meta["normalizer"] != (NORMALIZER_FILE in meta["files"]):
        raise RunFolderError(f"{where}: 'normalizer' must be true exactly when 'files' lists "
                             f"{NORMALIZER_FILE}")
    names = meta.get("observation_names")
    if names is not None and (not isinstance(names, list)
                              or not all(isinstance(n, str) for n in names)):
        raise RunFolderError(f"{where}: observation_names must be a list of names")
    return meta


def check_self_digest(path: FsPath, meta: Mapping[str, Any]) -> None:
    """Refuse a state.json whose entries differ from its :data:`SELF_DIGEST` (an edit:
    a residual spec, an observation layout, a step count). A state without the entry
    predates it and passes."""
    if SELF_DIGEST in meta and meta[SELF_DIGEST] != state_digest(meta):
        raise RunFolderError(f"{str(path / STATE_FILE)!r} has been edited: its entries differ "
                             f"from its {SELF_DIGEST}; a state is written whole by coordpf "
                             "train (retrain or restore the file)")


def _torch_load(path: FsPath) -> dict[str, Any]:
    import torch

    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a damaged file
        raise RunFolderError(f"{str(path)!r} is not a readable weights file "
                             f"({type(err).__name__})") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{str(path)!r} must hold a state dict")
    return data


def read_state(path: FsPath, optimizer: bool = False) -> LoadedState:
    """Read and check a state directory (``optimizer``: also its optimizer state).

    Raises:
        RunFolderError: a missing or damaged file (sha256 mismatch, unreadable JSON or
            weights, wrong shapes), naming the file.
    """
    meta = read_meta(path)
    for name, digest in meta["files"].items():
        f = path / name
        if name not in (WEIGHTS_FILE, OPTIMIZER_FILE, NORMALIZER_FILE):
            raise RunFolderError(f"{str(path / STATE_FILE)}: unknown file {name!r} listed")
        if not f.is_file():
            raise RunFolderError(f"{str(f)!r} is missing (listed in {STATE_FILE})")
        if _sha256(f) != digest:
            raise RunFolderError(f"{str(f)!r} is damaged: its sha256 differs from the one "
                                 f"in {STATE_FILE}")
    obs_dim = len(meta["observation_space"]["low"])
    normalizer = None
    if meta["normalizer"]:
        normalizer = NormalizerStats.from_json(
            read_json(path / NORMALIZER_FILE, "normaliser file"), obs_dim,
            str(path / NORMALIZER_FILE))
    opt = None
    if optimizer:
        if OPTIMIZER_FILE not in meta["files"]:
            raise RunFolderError(f"{str(path)!r} holds no optimizer state (not a training "
                                 "state)")
        opt = _torch_load(path / OPTIMIZER_FILE)
    weights = _torch_load(path / WEIGHTS_FILE)
    check_self_digest(path, meta)
    return LoadedState(path, meta, weights, normalizer, opt)


def build_policy(meta: Mapping[str, Any], weights: Mapping[str, Any], where: str) -> Any:
    """The state's SB3 policy (by ``algorithm``) from its spaces and policy_kwargs,
    weights loaded."""
    from gymnasium import spaces

    from agents.algorithms import get_algorithm

    policy_class = get_algorithm(meta.get("algorithm", "ppo")).policy_class()

    obs_low, obs_high = _space(meta, "observation_space", where)
    act_low, act_high = _space(meta, "action_space", where)
    kwargs = dict(meta["policy_kwargs"])
    try:
        policy = policy_class(spaces.Box(obs_low, obs_high, dtype=np.float32),
                                   spaces.Box(act_low, act_high, dtype=np.float32),
                                   lambda _: 0.0, **kwargs)
    except (TypeError, ValueError, KeyError) as err:
        raise RunFolderError(f"{where}: cannot build the policy from policy_kwargs "
                             f"{kwargs}: {err}") from None
    try:
        policy.load_state_dict(dict(weights))
    except (RuntimeError, KeyError, TypeError) as err:
        first = str(err).strip().splitlines()[0]
        raise RunFolderError(f"{where}: the weights do not fit the architecture "
                             f"({first})") from None
    policy.set_training_mode(False)
    return policy


# --------------------------------------------------------------------------- run folders
def checkpoints(run: FsPath) -> list[tuple[int, FsPath]]:
    """``(steps, path)`` of the checkpoint directories of a run, oldest first."""
    found = []
    folder = run / CHECKPOINT_DIR
    if folder.is_dir():
        for p in folder.iterdir():
            m = CHECKPOINT_RE.fullmatch(p.name)
            if m and p.is_dir():
                found.append((int(m.group(1)), p))
    return sorted(found)


def warn_stderr(message: str) -> None:
    """Print a one-line warning on stderr."""
    print(f"coordpf: warning: {message}", file=sys.stderr)


def newest_training_state(run: FsPath,
                          warn: Callable[[str], None] = warn_stderr) -> LoadedState:
    """The newest complete training state of a run (final model or checkpoint).

    A damaged newest state is skipped with a warning through ``warn`` (falling back
    to the previous good one).

    Raises:
        RunFolderError: when no state can be read.
    """
    candidates: list[tuple[float, FsPath]] = [(steps, p) for steps, p in checkpoints(run)]
    if is_state(run / MODEL_DIR):
        try:
            candidates.append((read_meta(run / MODEL_DIR)["num_timesteps"], run / MODEL_DIR))
        except RunFolderError:
            candidates.append((math.inf, run / MODEL_DIR))  # tried first, reported
    problems = []
    for _, path in sorted(candidates, key=lambda c: (c[0], c[1].name == MODEL_DIR),
                          reverse=True):
        try:
            state = read_state(path, optimizer=True)
        except RunFolderError as err:
            problems.append(str(err))
            warn(f"skipping a damaged training state: {err}")
            continue
        return state
    if not candidates:
        raise RunFolderError(f"no training state in {str(run)!r} (neither {MODEL_DIR}/ "
                             f"nor {CHECKPOINT_DIR}/step_<n>/)")
    raise RunFolderError(f"no readable training state in {str(run)!r}: {problems[0]}")


def is_legacy(path: FsPath) -> bool:
    """Whether ``path`` is an SB3-pickle run folder or model ``.zip`` (needs trust)."""
    if path.is_file():
        return path.suffix == ".zip"
    return path.is_dir() and not is_state(path) and not is_state(path / BEST_DIR) \
        and not is_state(path / MODEL_DIR) and any(path.glob("*.zip"))


def policy_kwargs_of(model: Any) -> dict[str, Any]:
    """The keyword arguments SB3's PPO or SAC built ``model.policy`` with (JSON values only)."""
    kwargs = dict(model.policy_kwargs)
    if getattr(model, "use_sde", False):
        kwargs["use_sde"] = True
    try:
        json.dumps(kwargs, allow_nan=False)
    except (TypeError, ValueError):
        raise RunFolderError(f"policy_kwargs {kwargs} are not plain JSON values; the run "
                             "folder format stores the architecture as JSON") from None
    return kwargs


def save_model_state(target: FsPath, model: Any, normalizer: Any, *, optimizer: bool,
                     extra: Mapping[str, Any] | None = None,
                     residual: Mapping[str, Any] | None = None,
                     observation_names: Sequence[str] | None = None,
                     memory: Mapping[str, Any] | None = None) -> FsPath:
    """:func:`save_state` of a live SB3 PPO or SAC model and its VecNormalize (or None).

    ``optimizer``: a training state (the algorithm's optimiser state and training
    fields, :mod:`agents.algorithms`); ``residual``: the run's residual spec as JSON;
    ``observation_names``: the layout the model reads.
    """
    from agents.algorithms import algorithm_of

    algo = algorithm_of(model)
    stats = None if normalizer is None else NormalizerStats.from_vecnormalize(normalizer)
    fields = {**(algo.training_meta(model) if optimizer else {}), **(extra or {})}
    return save_state(target, model.policy, stats, int(model.num_timesteps),
                      policy_kwargs_of(model),
                      optimizer=algo.optimizer_state(model) if optimizer else None,
                      extra=fields, algorithm=algo.name, residual=residual,
                      observation_names=observation_names, memory=memory)
