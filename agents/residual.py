"""Residual policies: a reference controller's command plus a learned, bounded correction.

    applied = clip(reference(obs) + g(obs) * scale * learned(obs), -1, 1)   (:func:`compose`)

with the gate ``g = 1`` (``gate: null``, the default) or, with ``gate: w > 0``,
``g = z^2 / (z^2 + w^2)`` (:func:`gate_weight`), where ``z`` is the norm of the
observed errors (s_e, y_e, psi_e, delta_s, v - v_d), each divided by its reward scale
(:data:`coordpf_env.reward.SCALES`). The gate is quadratic at zero error, so the
composed action has the reference's value *and* Jacobian there: a smooth bounded
correction cannot move the equilibrium or change the linearisation of the closed loop,
and the reference's local exponential stability (S5) carries over. Without it the
correction at zero error is whatever the network outputs there, a steady offset.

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

from coordpf_env.observation import observation_names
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
#: largest allowed gate width (in reward scales of the error norm)
GATE_MAX = 100.0


#: observation errors the gate reads: entry -> the reward term whose scale divides it
GATE_ERRORS = {"s_e": "along_track", "y_e": "cross_track", "psi_e": "heading",
               "delta_s": "coordination"}


def compose(reference: np.ndarray, learned: np.ndarray, scale: float,
            gate: np.ndarray | None = None) -> np.ndarray:
    """``clip(reference + gate * scale * learned, -1, 1)`` as float32 (the one home of the
    sum); ``gate`` (n,) weights each row's correction (None: 1)."""
    corr = np.float32(scale) * np.asarray(learned, dtype=np.float32)
    if gate is not None:
        corr = corr * np.asarray(gate, dtype=np.float32)[..., None]
    total = np.asarray(reference, dtype=np.float32) + corr
    return np.clip(total, -1.0, 1.0).astype(np.float32)


def gate_weight(observation: np.ndarray, names: tuple[str, ...], width: float) -> np.ndarray:
    """``z^2 / (z^2 + width^2)`` per row of raw observations laid out as ``names``, ``z``
    the norm of (s_e, y_e, psi_e, delta_s, v - v_d), each over its reward scale."""
    from coordpf_env.reward import SCALES

    obs = np.asarray(observation, dtype=np.float64)
    col = {n: i for i, n in enumerate(names)}
    z2 = sum(np.square(obs[..., col[n]] / SCALES[term]) for n, term in GATE_ERRORS.items())
    z2 = z2 + np.square((obs[..., col["v"]] - obs[..., col["v_d"]]) / SCALES["speed"])
    return z2 / (z2 + width * width)


@dataclass(frozen=True)
class ResidualSpec:
    """Which reference, how large a correction and its gate:
    ``{"policy": "lyapunov", "scale": 0.3, "gate": null}``.

    Raises:
        ValueError: an unknown reference, a scale outside (0, 2] or a gate that is
            neither null nor a number in (0, GATE_MAX].
    """

    policy: str
    scale: float = DEFAULT_SCALE
    gate: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.policy, str) or self.policy not in REFERENCES:
            raise ValueError(f"residual.policy must be one of {sorted(REFERENCES)}, got "
                             f"{self.policy!r}")
        s = self.scale
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) \
                or not 0.0 < s <= SCALE_MAX:
            raise ValueError(f"residual.scale must be a number in (0, {SCALE_MAX:g}], got {s!r}")
        object.__setattr__(self, "scale", float(s))
        g = self.gate
        if g is not None:
            if isinstance(g, bool) or not isinstance(g, int | float) or not math.isfinite(g) \
                    or not 0.0 < g <= GATE_MAX:
                raise ValueError(f"residual.gate must be null (no gate) or a number in "
                                 f"(0, {GATE_MAX:g}] (the gate's width in reward scales), "
                                 f"got {g!r}")
            object.__setattr__(self, "gate", float(g))

    @classmethod
    def from_json(cls, doc: Any) -> ResidualSpec | None:
        """A spec from a config / state.json value (None, or ``policy`` null: not residual)."""
        if doc is None:
            return None
        if not isinstance(doc, Mapping) or "policy" not in doc \
                or set(doc) - {"policy", "scale", "gate"}:
            raise ValueError(f"residual must be null or an object with 'policy' (one of "
                             f"{sorted(REFERENCES)}, or null: off), optional 'scale' in "
                             f"(0, {SCALE_MAX:g}] and optional 'gate' (null or a width in "
                             f"(0, {GATE_MAX:g}]), got {doc!r}")
        if doc["policy"] is None:
            return None
        return cls(doc["policy"], doc.get("scale", DEFAULT_SCALE), doc.get("gate"))

    def to_json(self) -> dict[str, Any]:
        """The spec as JSON (``gate`` only when set, so ungated specs read as before)."""
        out: dict[str, Any] = {"policy": self.policy, "scale": self.scale}
        if self.gate is not None:
            out["gate"] = self.gate
        return out

    def reference(self, scenario: Scenario) -> Policy:
        """The reference controller for ``scenario`` (its limits and observation layout)."""
        return REFERENCES[self.policy](scenario)

    def describe(self) -> str:
        gate = "" if self.gate is None else f", gated (width {self.gate:g})"
        return f"residual on {self.policy}, scale {self.scale:g}{gate}"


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
        self.names = observation_names(scenario)

    def apply(self, observation: np.ndarray, learned: np.ndarray) -> np.ndarray:
        """The applied action for raw observations and the network's actions."""
        ref, _ = self.reference.predict(observation, deterministic=True)
        gate = None if self.spec.gate is None else gate_weight(observation, self.names,
                                                               self.spec.gate)
        return compose(ref, learned, self.spec.scale, gate)
