"""An RLlib run behind the one policy interface: the RLModules of a ``coordpf train rllib`` run.

A run folder written by :mod:`agents.rllib_train` holds the marker file
:data:`MARKER_FILE` (``rllib_run.json``: scenario, policy mode, which module drives
which vehicle, config, seeds, versions) and an RLlib Algorithm checkpoint in
``checkpoint/``. :func:`load_rllib` restores only the RLModules (from
``checkpoint/learner_group/learner/rl_module/<module_id>``; no Ray cluster is
started) and wraps them in :class:`RLlibPolicy`, whose ``predict`` is deterministic
inference: the mode of the module's action distribution (the Gaussian mean), clipped
to [-1, 1]. The env's action box is [-1, 1] already, so RLlib's action
normalisation is the identity and the policy sees the same raw observations as in
training (the run adds no observation filter).
"""

from __future__ import annotations

import json
from pathlib import Path as FsPath
from typing import Any

import numpy as np

#: marker file of a ``coordpf train rllib`` run folder
MARKER_FILE = "rllib_run.json"
#: the marker's ``format`` entry
MARKER_FORMAT = "coordpf-rllib"
#: the RLlib Algorithm checkpoint inside a run folder
CHECKPOINT_DIR = "checkpoint"
#: where an Algorithm checkpoint keeps its RLModules (one sub-folder per module id)
MODULES_SUBDIR = ("learner_group", "learner", "rl_module")
#: module id of the one policy of all vehicles (``--policy-mode shared``)
SHARED_MODULE = "shared"


def is_rllib_run(path: str | FsPath) -> bool:
    """Whether ``path`` is a run folder written by ``coordpf train rllib``."""
    return (FsPath(path) / MARKER_FILE).is_file()


def read_marker(run: str | FsPath) -> dict[str, Any]:
    """The marker of a run folder (raises ValueError when it is not one)."""
    marker = FsPath(run) / MARKER_FILE
    if not marker.is_file():
        raise ValueError(f"{str(run)!r} is not a coordpf train rllib run: no {MARKER_FILE}")
    doc = json.loads(marker.read_text())
    if doc.get("format") != MARKER_FORMAT:
        raise ValueError(f"{marker}: format must be {MARKER_FORMAT!r}, got {doc.get('format')!r}")
    return doc


class RLlibPolicy:
    """RLModules of an RLlib run with the policy interface.

    Rows of a ``(W * N, D)`` observation batch are vehicles of W worlds in agent
    order (the layout of :func:`coordpf_env.episode.run_episodes`); row ``r`` is
    vehicle ``r % N``, driven by ``modules[vehicle_modules[r % N]]``.

    Args:
        modules: module id -> RLModule (torch), in inference mode.
        vehicle_modules: module id of each vehicle, in agent order (all the same id
            for a shared policy, which then runs on any fleet size: pass one entry).
        source: where it was loaded from (for messages).
    """

    def __init__(self, modules: dict[str, Any], vehicle_modules: list[str],
                 source: str = "") -> None:
        missing = sorted(set(vehicle_modules) - set(modules))
        if missing:
            raise ValueError(f"RLlib policy {source!r}: no module for id(s) {missing}; "
                             f"modules are {sorted(modules)}")
        self.modules = modules
        self.vehicle_modules = list(vehicle_modules)
        self.source = source
        dims = {int(m.observation_space.shape[0]) for m in modules.values()}
        if len(dims) != 1:
            raise ValueError(f"RLlib policy {source!r}: modules disagree on the observation "
                             f"dimension ({sorted(dims)})")
        self.obs_dim = dims.pop()
        from coordpf_env.observation import MINIMAL_DIM

        #: whether the run was trained on the minimal observation (D = 4)
        self.minimal_obs = self.obs_dim == MINIMAL_DIM

    @property
    def shared(self) -> bool:
        """One module drives every vehicle."""
        return len(set(self.vehicle_modules)) == 1

    def _actions(self, module_id: str, obs: np.ndarray) -> np.ndarray:
        import torch

        module = self.modules[module_id]
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)})
            dist = module.get_inference_action_dist_cls().from_logits(out["action_dist_inputs"])
            action = dist.to_deterministic().sample()
        return np.asarray(action.numpy(), dtype=np.float32)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions (n, 2) float32 in [-1, 1] for raw observations (n, D); always the mode."""
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"RLlib policy {self.source!r} expects observations of shape "
                             f"(n, {self.obs_dim}), got shape {obs.shape}")
        if self.shared:
            act = self._actions(self.vehicle_modules[0], obs)
        else:
            n = len(self.vehicle_modules)
            if obs.shape[0] % n:
                raise ValueError(f"RLlib policy {self.source!r} has one module per vehicle of "
                                 f"a {n}-vehicle fleet; got {obs.shape[0]} observation rows, "
                                 f"not a multiple of {n}")
            act = np.empty((obs.shape[0], 2), dtype=np.float32)
            for i, mid in enumerate(self.vehicle_modules):
                act[i::n] = self._actions(mid, obs[i::n])
        return np.clip(act, -1.0, 1.0), state


def load_rllib(run: str | FsPath) -> RLlibPolicy:
    """An :class:`RLlibPolicy` from a ``coordpf train rllib`` run folder.

    Raises:
        ValueError: not such a folder, or a module missing from its checkpoint.
        ImportError: ray[rllib] is not installed (the ``[ray]`` extra).
    """
    from ray.rllib.core.rl_module.rl_module import RLModule

    doc = read_marker(run)
    vehicle_modules = list(doc["vehicle_modules"])
    base = FsPath(run).resolve() / doc.get("checkpoint", CHECKPOINT_DIR)  # RLlib wants URIs
    folder = base.joinpath(*MODULES_SUBDIR)
    modules = {}
    for mid in sorted(set(vehicle_modules)):
        if not (folder / mid).is_dir():
            raise ValueError(f"RLlib run {str(run)!r}: checkpoint has no module {mid!r} "
                             f"(looked in {folder / mid})")
        module: Any = RLModule.from_checkpoint(folder / mid)  # a TorchRLModule
        module.eval()
        modules[mid] = module
    if doc["policy_mode"] == "shared":
        vehicle_modules = vehicle_modules[:1]
    return RLlibPolicy(modules, vehicle_modules, str(run))
