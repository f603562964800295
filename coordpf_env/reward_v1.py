"""Task v1's reward: a time integral of the errors with a useful gradient everywhere.

Reward v0 (:mod:`coordpf_env.reward`) charges each control step a capped penalty per
error, flat beyond about four scales, and a termination forfeit of thousands; with the
paper's 0.05 s period and starts 8-15 m off the path, plain PPO learns nothing on it
(``docs/task_v1.md`` measures why). Task v1 (:class:`RewardV1`, the ids ``*-v1`` of
:mod:`coordpf_env.registration`, :func:`task_v1`) charges, per vehicle and control step
of length dt,

    reward = -dt * cost(x')  +  gamma Phi(x') - Phi(x)  [- termination]
    cost   = sum_k w_k [rho(z_k) + precision * log(1 + |z_k| / eps)] + w_u |u|^2 / 2
    Phi    = -progress * sum_k w_k rho(z_k)

over the penalised terms k of :data:`coordpf_env.reward.PENALTIES` (cross-track,
heading, along-track, coordination, speed): ``z_k`` = the term's true error after the
step, clipped to its observation bounds (so the cost is finite from any state), over
its scale c_k; ``w_k`` the scenario's :class:`~coordpf_env.scenario.RewardWeights`;
``u`` the clipped normalised action; ``x`` / ``x'`` the state before / after the step.

- ``dt`` makes the return a time integral: the same task at any control period.
- ``rho`` (``kernel``): ``"capped"`` is v0's ``min(sqrt(1 + z^2) - 1, CAP) / CAP``;
  ``"huber"`` the same without the cap; ``"quadratic"`` ``z^2 / (2 CAP)``.
- The log term's slope at zero error is ``precision / eps``: the precision that a
  capped kernel's flat bottom does not reward; it grows without bound, so leaving the
  corridor never becomes cheaper than staying.
- ``progress``: potential-based shaping (Ng, Harada & Russell 1999: the optimal
  policies are unchanged) that pays each step's reduction of the errors, where the
  capped kernel's tails are flat.
- ``team`` in [0, 1]: vehicle i is charged ``(1 - team) cost_i + team mean_j cost_j``
  (a leader's own errors do not include the Delta s its speed causes).
- ``termination`` (a world leaves the corridor): ``"discounted"`` charges
  ``dt cost(x_T) / (1 - gamma)``, the discounted cost of staying in the terminal state
  for ever (the scale of the return); a number charges that much; ``"none"`` nothing.

The reward's terms (:data:`TERMS_V1`) sum to it: ``-dt`` times each penalised term's
cost (and the effort's), the shaping ``progress`` and the ``termination``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from coordpf_env import validate as V
from coordpf_env.arraytypes import FloatArray
from coordpf_env.reward import CAP, PENALTIES, TERMS
from coordpf_env.validate import AnyOf, Choice, Number, spec, validate_fields

if TYPE_CHECKING:
    from coordpf_env.scenario import RewardWeights, Scenario

KERNELS = ("capped", "huber", "quadratic")
TERMINATIONS = ("discounted", "none")
#: the reward's terms in order: the penalties, the effort, the shaping, the termination
TERMS_V1: tuple[str, ...] = (*TERMS[:-1], "progress", "termination")
#: task v1's control period [s] (the agent acts every 0.25 s; RK4 underneath)
CONTROL_PERIOD = 0.25
#: task v1's weight of the speed error (v0: 0.25); without it both vehicles race
SPEED_WEIGHT = 1.0


@dataclass(frozen=True)
class RewardV1:
    """The parameters of task v1's reward (see the module docstring).

    Args:
        kernel: rho, one of :data:`KERNELS`.
        precision: weight of the log term (0: off), in [0, 1e6].
        eps: its scale (a fraction of each term's scale c_k), in (0, 1e6].
        progress: the potential's scale [s] (0: no shaping), in [0, 1e6].
        gamma: the discount of the shaping and of the discounted termination, in [0, 1);
            the learner's discount should be the same.
        team: the fleet's share of each vehicle's cost, in [0, 1].
        termination: ``"discounted"``, ``"none"`` or a charge >= 0.
    """

    kernel: str = field(default="capped", metadata=spec(Choice(KERNELS)))
    precision: float = field(default=0.2, metadata=spec(Number(0.0, V.WEIGHT_MAX)))
    eps: float = field(default=0.05, metadata=spec(Number(0.0, V.WEIGHT_MAX, lo_open=True)))
    progress: float = field(default=5.0, metadata=spec(Number(0.0, V.WEIGHT_MAX, unit="s")))
    gamma: float = field(default=0.99, metadata=spec(Number(0.0, 1.0, hi_open=True)))
    team: float = field(default=0.0, metadata=spec(Number(0.0, 1.0)))
    termination: str | float = field(default="discounted", metadata=spec(AnyOf((
        Choice(TERMINATIONS), Number(0.0, V.WEIGHT_MAX)))))

    def __post_init__(self) -> None:
        validate_fields(self)

    @classmethod
    def from_dict(cls, doc: Any, where: str = "reward_v1") -> RewardV1:
        """A :class:`RewardV1` from a JSON object (unknown keys are an error)."""
        names = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(doc, Mapping) or set(doc) - names:
            raise ValueError(f"{where} must be an object with keys among {sorted(names)}, "
                             f"got {doc!r}")
        return cls(**doc)


def task_v1(scenario: Scenario, reward: RewardV1 | None = None) -> Scenario:
    """``scenario`` as task v1 poses it: the agent acts every :data:`CONTROL_PERIOD`
    (a scenario with a longer ``dt`` keeps it) with RK4 sub-steps no longer than the
    scenario's own integration step, the speed error weighted :data:`SPEED_WEIGHT`, and
    the reward of :class:`RewardV1` (``reward``; default :class:`RewardV1`)."""
    h = scenario.dt / scenario.substeps  # the integration step, kept or shortened
    dt = max(scenario.dt, CONTROL_PERIOD)
    substeps = max(1, math.ceil(dt / h - 1e-9))
    weights = dataclasses.replace(scenario.reward, speed=SPEED_WEIGHT)
    return dataclasses.replace(scenario, dt=dt, substeps=substeps, reward=weights,
                               reward_v1=reward if reward is not None else RewardV1())


def kernel(z: FloatArray, name: str) -> FloatArray:
    """rho(z) of the kernel ``name`` (:data:`KERNELS`), elementwise."""
    if name == "capped":
        return np.minimum(np.sqrt(1.0 + z * z) - 1.0, CAP) / CAP
    if name == "huber":
        return (np.sqrt(1.0 + z * z) - 1.0) / CAP
    if name == "quadratic":
        return z * z / (2.0 * CAP)
    raise ValueError(f"kernel must be one of {list(KERNELS)}, got {name!r}")


def scaled_errors(errors: Mapping[str, FloatArray]) -> dict[str, FloatArray]:
    """z_k = x_k / c_k per penalised term, from term -> error x_k
    (:func:`coordpf_env.reward.term_errors`)."""
    return {p.term: np.asarray(errors[p.term], dtype=np.float64) / p.scale for p in PENALTIES}


def potential(z: Mapping[str, FloatArray], weights: RewardWeights, spec_: RewardV1
              ) -> FloatArray:
    """Phi = -progress * sum_k w_k rho(z_k) (0 without shaping)."""
    total = sum((getattr(weights, t) * kernel(x, spec_.kernel) for t, x in z.items()),
                np.zeros(np.shape(next(iter(z.values())))))
    return -spec_.progress * total


def term_costs(z: Mapping[str, FloatArray], action: FloatArray, weights: RewardWeights,
               spec_: RewardV1) -> dict[str, FloatArray]:
    """term -> its part of cost(x', u): w_k [rho(z_k) + precision log(1 + |z_k| / eps)] per
    penalised term, and ``effort`` w_u |u|^2 / 2 of the action (clipped to [-1, 1])."""
    out = {}
    for t, x in z.items():
        c = kernel(x, spec_.kernel)
        if spec_.precision > 0:
            c = c + spec_.precision * np.log1p(np.abs(x) / spec_.eps)
        out[t] = getattr(weights, t) * c
    u = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    out["effort"] = weights.effort * 0.5 * np.sum(u * u, axis=-1)
    return out


def team_share(cost: FloatArray, team: float) -> FloatArray:
    """``(1 - team) cost_i + team mean_j cost_j`` over the last axis (the fleet)."""
    if team == 0:
        return cost
    return (1.0 - team) * cost + team * np.mean(cost, axis=-1, keepdims=True)


def termination_charge(terminal_cost: FloatArray, dt: float, spec_: RewardV1) -> FloatArray:
    """The charge of a terminated vehicle, from its last step's cost (``termination``)."""
    c = np.asarray(terminal_cost, dtype=np.float64)
    if spec_.termination == "discounted":
        return dt * c / (1.0 - spec_.gamma)
    if spec_.termination == "none":
        return np.zeros_like(c)
    return np.full_like(c, float(spec_.termination))


def step_terms(z_next: Mapping[str, FloatArray], phi_prev: FloatArray, action: FloatArray,
               terminated: np.ndarray, weights: RewardWeights, spec_: RewardV1, dt: float
               ) -> tuple[dict[str, FloatArray], FloatArray]:
    """The reward's terms (:data:`TERMS_V1` -> (W, N)) of a step, and Phi(x').

    Args:
        z_next: the scaled errors after the step (:func:`scaled_errors`), (W, N) each.
        phi_prev: Phi(x) before the step, (W, N).
        action: the clipped normalised actions (W, N, 2).
        terminated: (W,) worlds that left the corridor at this step.
        weights, spec_: the scenario's weights and task v1 parameters.
        dt: the control period [s].
    """
    costs = {t: team_share(c, spec_.team)
             for t, c in term_costs(z_next, action, weights, spec_).items()}
    terms = {t: -dt * c for t, c in costs.items()}
    phi_next = potential(z_next, weights, spec_)
    terms["progress"] = spec_.gamma * phi_next - phi_prev
    total = sum(costs.values(), np.zeros_like(phi_next))
    charge = termination_charge(total, dt, spec_)
    terms["termination"] = np.where(np.asarray(terminated)[:, None], -charge, 0.0)
    return terms, phi_next
