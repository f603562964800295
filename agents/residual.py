"""Residual policies: a reference controller's command plus a learned, bounded correction.

    applied = clip(reference(obs) + scale * learned(obs), -1, 1)          (:func:`compose`)

Both terms are normalised actions in the env's [-1, 1] box; ``learned`` is what the
network outputs (PPO's action, clipped to the box; SAC's tanh-squashed action), so the
correction is at most ``scale`` per component. The reference reads the same raw
observation as the network (before any normalisation) and is built for the scenario
it acts in (:data:`REFERENCES`: its limits and observation layout), so in a
curriculum each block has its own.

Training applies the composition in :class:`agents.vec_env.ResidualVecEnv`, a VecEnv wrapper
directly on :class:`~agents.vec_env.CoordPFVecEnv` (below VecMonitor and
VecNormalize, so it sees raw observations and the algorithm sees only its own
action space): PPO and SAC get it the same way, the replay buffer and rollouts hold
the learned action, and the env itself stays the plain task (its bit-identity with
the ParallelEnv is untouched). Evaluation and loading apply the same
:func:`compose` in :class:`agents.policies.TrainedPolicy`; the spec is stored in
every saved state (``state.json``'s ``residual``) and a residual state is only
loaded together with its reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from coordpf_env.policy import Policy
from coordpf_env.scenario import Scenario


def _lyapunov(scenario: Scenario) -> Policy:
    from baselines.lyapunov import lyapunov_policy

    return lyapunov_policy(scenario)


#: reference controllers a residual policy may build on: name -> policy for a scenario
REFERENCES: dict[str, Callable[[Scenario], Policy]] = {"lyapunov": _lyapunov}
#: the correction's scale when the config gives none
DEFAULT_SCALE = 0.3
#: largest allowed scale (2 lets the correction reach any action from any reference)
SCALE_MAX = 2.0


def compose(reference: np.ndarray, learned: np.ndarray, scale: float) -> np.ndarray:
    """``clip(reference + scale * learned, -1, 1)`` as float32 (the one home of the sum)."""
    total = np.asarray(reference, dtype=np.float32) + np.float32(scale) * np.asarray(
        learned, dtype=np.float32)
    return np.clip(total, -1.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class ResidualSpec:
    """Which reference and how large a correction: ``{"policy": "lyapunov", "scale": 0.3}``.

    Raises:
        ValueError: an unknown reference or a scale outside (0, 2].
    """

    policy: str
    scale: float = DEFAULT_SCALE

    def __post_init__(self) -> None:
        if not isinstance(self.policy, str) or self.policy not in REFERENCES:
            raise ValueError(f"residual.policy must be one of {sorted(REFERENCES)}, got "
                             f"{self.policy!r}")
        s = self.scale
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) \
                or not 0.0 < s <= SCALE_MAX:
            raise ValueError(f"residual.scale must be a number in (0, {SCALE_MAX:g}], got {s!r}")
        object.__setattr__(self, "scale", float(s))

    @classmethod
    def from_json(cls, doc: Any) -> ResidualSpec | None:
        """A spec from a config / state.json value (None, or ``policy`` null: not residual)."""
        if doc is None:
            return None
        if not isinstance(doc, Mapping) or "policy" not in doc or set(doc) - {"policy", "scale"}:
            raise ValueError(f"residual must be null or an object with 'policy' (one of "
                             f"{sorted(REFERENCES)}, or null: off) and optional 'scale' in "
                             f"(0, {SCALE_MAX:g}], got {doc!r}")
        if doc["policy"] is None:
            return None
        return cls(doc["policy"], doc.get("scale", DEFAULT_SCALE))

    def to_json(self) -> dict[str, Any]:
        return {"policy": self.policy, "scale": self.scale}

    def reference(self, scenario: Scenario) -> Policy:
        """The reference controller for ``scenario`` (its limits and observation layout)."""
        return REFERENCES[self.policy](scenario)

    def describe(self) -> str:
        return f"residual on {self.policy}, scale {self.scale:g}"


class Residual:
    """A spec bound to the reference built for one scenario (what composes actions).

    Args:
        spec: the residual spec.
        scenario: the scenario the policy acts in.
    """

    def __init__(self, spec: ResidualSpec, scenario: Scenario) -> None:
        self.spec = spec
        self.scenario = scenario
        self.reference = spec.reference(scenario)

    def apply(self, observation: np.ndarray, learned: np.ndarray) -> np.ndarray:
        """The applied action for raw observations and the network's actions."""
        ref, _ = self.reference.predict(observation, deterministic=True)
        return compose(ref, learned, self.spec.scale)
