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

A taper (``taper: W > 0``; null, the default: none) also closes the correction at
*large* errors: ``g`` is multiplied by ``W^2 / (z_e^2 + W^2)``, ``z_e`` the same error
norm without the integrals (:func:`gate_weight`). Far from the path the correction then
fades out and the reference steers the initial transient alone (its z_e is 4-6 on
``paper_auv``, so W = 1 leaves 3-6 % of the authority there); near it (the crab angle
of a cross current, z_e ~ 0.35) W = 1 leaves about 90 %. The integrals stay out of
the taper, so the correction can hold them at their clip.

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

Integral feature (``integral: true``; off by default). A memoryless correction
``learned(obs)`` cannot hold a crab angle at zero error: under a cross current the
closed loop rests where the correction that cancels the drift equals what the network
outputs for the *resting* errors, so some error must remain (the reference's steady
offset shrinks but does not vanish). With ``integral: true`` the network also sees,
per vehicle, the running integrals

    I_k = clip(I_{k-1} + dt * rho(e_{k-1}), -L, L),   I_0 = 0,   e = (s_e, y_e, delta_s)
    rho(e) = e * b^2 / (e^2 + b^2)                    (b = INTEGRAL_BAND = 0.5 m)

(:func:`integrate`; forward Euler at the control period, like the ILOS integrator of
:mod:`baselines.ilos`, whose rate has the same ``e / (e^2 + Delta^2)`` form; reset at
each episode start). A *pure* integrator, not a leaky one: its only rest point is
e = 0 with I free to hold whatever value the needed correction takes, so the closed
loop can reach zero error (a leak T would rest at e = I / T != 0, an offset again).
Its rate is ``e`` for small errors and at most b / 2 for large ones: without that, the
initial transient's area (metres for seconds) winds the integral up to its clip and a
steady offset of 0.1-0.2 m would take minutes to unwind it, so the integral would
describe the start, not the steady state (measured: a plain clipped integral, the
first version, made the last half worse). The clip ``L = INTEGRAL_TIME * b`` = 5 m s is
the remaining anti-windup bound and the integral's scale in the gate.
psi_e is not integrated: under a current it must rest at the crab angle, not zero.
The gate then reads the integrals too (``z^2`` gains ``sum (I / L)^2``): otherwise it
would close as the errors vanish and take the correction away exactly where it must
hold the crab angle. At zero errors *and* zero integrals the gate is still quadratic,
so in still water the reference's equilibrium and linearisation are untouched.
The integrals are appended after the observation (the network's input is D + 3
wide); :class:`agents.vec_env.ResidualVecEnv` computes them in training, and
:class:`agents.policies.TrainedPolicy` carries them as its recurrent state (SB3's
``state`` / ``episode_start``) through :func:`integrate`, the one home of the update.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from coordpf_env.observation import observation_names
from coordpf_env.policy import Policy
from coordpf_env.reward import SCALES, observed_errors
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


#: the reward terms whose errors (:func:`coordpf_env.reward.term_errors`) the gate reads,
#: each over its reward scale, in the order they are summed (the speed error last)
GATE_TERMS = ("along_track", "cross_track", "heading", "coordination")
#: the reward terms whose errors' running integrals the integral feature holds (s_e, y_e,
#: delta_s)
INTEGRATED = ("along_track", "cross_track", "coordination")
#: error [m] above which the integrals' rate saturates (at INTEGRAL_BAND / 2 m/s)
INTEGRAL_BAND = 0.5
#: time [s]: the integrals' clip is INTEGRAL_TIME * INTEGRAL_BAND, also their gate scale
INTEGRAL_TIME = 10.0


def integral_bounds() -> np.ndarray:
    """The clip L of each integral (:data:`INTEGRATED` order) [m s]."""
    return np.full(len(INTEGRATED), INTEGRAL_TIME * INTEGRAL_BAND)


def integral_binding(scenario: Scenario, minimal: bool = False) -> tuple[tuple[str, ...], float]:
    """What :func:`integrate` needs of the scenario a policy acts in: its observation
    layout (full or ``minimal``) and its control period [s]."""
    return tuple(observation_names(scenario, minimal)), scenario.dt


def integrate(integral: np.ndarray, observation: np.ndarray, names: tuple[str, ...],
              dt: float) -> np.ndarray:
    """One control period of the integral feature: ``clip(I + dt * rho(e(obs)), -L, L)``,
    ``rho(e) = e b^2 / (e^2 + b^2)`` (rows of raw observations laid out as ``names``;
    ``I`` (n, 3) in :data:`INTEGRATED` order)."""
    errors = observed_errors(observation, names)
    err = np.stack([errors[term] for term in INTEGRATED], axis=-1)
    b2 = INTEGRAL_BAND * INTEGRAL_BAND
    rate = err * b2 / (err * err + b2)
    bound = integral_bounds()
    return np.clip(np.asarray(integral, dtype=np.float64) + dt * rate, -bound, bound)


def compose(reference: np.ndarray, learned: np.ndarray, scale: float,
            gate: np.ndarray | None = None) -> np.ndarray:
    """``clip(reference + gate * scale * learned, -1, 1)`` as float32 (the one home of the
    sum); ``gate`` (n,) weights each row's correction (None: 1)."""
    corr = np.float32(scale) * np.asarray(learned, dtype=np.float32)
    if gate is not None:
        corr = corr * np.asarray(gate, dtype=np.float32)[..., None]
    total = np.asarray(reference, dtype=np.float32) + corr
    return np.clip(total, -1.0, 1.0).astype(np.float32)


def gate_weight(observation: np.ndarray, names: tuple[str, ...], width: float | None,
                integral: np.ndarray | None = None, taper: float | None = None) -> np.ndarray:
    """``z^2 / (z^2 + width^2) * taper^2 / (z_e^2 + taper^2)`` per row of raw observations
    laid out as ``names``: ``z_e`` the norm of (s_e, y_e, psi_e, delta_s, v - v_d), each
    over its reward scale, ``z`` that of the same errors and of the integrals
    ``integral`` (n, 3) over their clip, when given. ``width`` None drops the first
    factor, ``taper`` None the second."""
    errors = observed_errors(observation, names)
    ze2 = sum(np.square(errors[term] / SCALES[term]) for term in GATE_TERMS)
    ze2 = ze2 + np.square(errors["speed"] / SCALES["speed"])
    weight = np.ones(np.shape(ze2))
    if width is not None:
        z2 = ze2
        if integral is not None:
            z2 = z2 + np.sum(np.square(np.asarray(integral) / integral_bounds()), axis=-1)
        weight = weight * z2 / (z2 + width * width)
    if taper is not None:
        weight = weight * taper * taper / (ze2 + taper * taper)
    return weight


@dataclass(frozen=True)
class ResidualSpec:
    """Which reference, how large a correction, its gate, taper and the integral feature:
    ``{"policy": "lyapunov", "scale": 0.3, "gate": null, "integral": false,
    "taper": null}``.

    Raises:
        ValueError: an unknown reference, a scale outside (0, 2], a gate or taper that is
            neither null nor a number in (0, GATE_MAX] or an integral that is not a bool.
    """

    policy: str
    scale: float = DEFAULT_SCALE
    gate: float | None = None
    integral: bool = False
    taper: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.policy, str) or self.policy not in REFERENCES:
            raise ValueError(f"residual.policy must be one of {sorted(REFERENCES)}, got "
                             f"{self.policy!r}")
        s = self.scale
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) \
                or not 0.0 < s <= SCALE_MAX:
            raise ValueError(f"residual.scale must be a number in (0, {SCALE_MAX:g}], got {s!r}")
        object.__setattr__(self, "scale", float(s))
        for key, what in (("gate", "no gate"), ("taper", "no taper")):
            g = getattr(self, key)
            if g is None:
                continue
            if isinstance(g, bool) or not isinstance(g, int | float) or not math.isfinite(g) \
                    or not 0.0 < g <= GATE_MAX:
                raise ValueError(f"residual.{key} must be null ({what}) or a number in "
                                 f"(0, {GATE_MAX:g}] (the {key}'s width in reward scales), "
                                 f"got {g!r}")
            object.__setattr__(self, key, float(g))
        if not isinstance(self.integral, bool):
            raise ValueError(f"residual.integral must be true or false (the running "
                             f"integrals of s_e, y_e, delta_s as extra inputs), got "
                             f"{self.integral!r}")

    @property
    def n_integral(self) -> int:
        """How many columns the integral feature appends to the observation (0 when off)."""
        return len(INTEGRATED) if self.integral else 0

    @classmethod
    def from_json(cls, doc: Any) -> ResidualSpec | None:
        """A spec from a config / state.json value (None, or ``policy`` null: not residual)."""
        if doc is None:
            return None
        if not isinstance(doc, Mapping) or "policy" not in doc \
                or set(doc) - {"policy", "scale", "gate", "integral", "taper"}:
            raise ValueError(f"residual must be null or an object with 'policy' (one of "
                             f"{sorted(REFERENCES)}, or null: off), optional 'scale' in "
                             f"(0, {SCALE_MAX:g}], optional 'gate' and 'taper' (null or a "
                             f"width in (0, {GATE_MAX:g}]) and optional 'integral' "
                             f"(true/false), got {doc!r}")
        if doc["policy"] is None:
            return None
        return cls(doc["policy"], doc.get("scale", DEFAULT_SCALE), doc.get("gate"),
                   doc.get("integral", False), doc.get("taper"))

    def to_json(self) -> dict[str, Any]:
        """The spec as JSON (``gate``, ``integral`` and ``taper`` only when set, so older
        specs read as before)."""
        out: dict[str, Any] = {"policy": self.policy, "scale": self.scale}
        if self.gate is not None:
            out["gate"] = self.gate
        if self.integral:
            out["integral"] = True
        if self.taper is not None:
            out["taper"] = self.taper
        return out

    def reference(self, scenario: Scenario) -> Policy:
        """The reference controller for ``scenario`` (its limits and observation layout)."""
        return REFERENCES[self.policy](scenario)

    def describe(self) -> str:
        gate = "" if self.gate is None else f", gated (width {self.gate:g})"
        integral = ", integral feature" if self.integral else ""
        taper = "" if self.taper is None else f", tapered (width {self.taper:g})"
        return f"residual on {self.policy}, scale {self.scale:g}{gate}{taper}{integral}"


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

    def apply(self, observation: np.ndarray, learned: np.ndarray,
              integral: np.ndarray | None = None) -> np.ndarray:
        """The applied action for raw observations and the network's actions (and, with
        the integral feature, the rows' integrals, which the gate reads)."""
        ref, _ = self.reference.predict(observation, deterministic=True)
        spec = self.spec
        gate = None if spec.gate is None and spec.taper is None else gate_weight(
            observation, self.names, spec.gate, integral if spec.integral else None,
            spec.taper)
        return compose(ref, learned, spec.scale, gate)

    def integrate(self, integral: np.ndarray, observation: np.ndarray) -> np.ndarray:
        """The rows' integrals one control period later (:func:`integrate`)."""
        return integrate(integral, observation, self.names, self.scenario.dt)
