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
cost (and the effort's), the shaping ``progress`` and the ``termination``. It is
computed in one compiled pass per step (:class:`RewardKernel`) from the compiled step's
true quantities; :func:`rho` is the one statement of the kernels (numpy and compiled).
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
from coordpf_env.jit import compiled, equation, njit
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


def as_task_v1(scenario: Scenario) -> Scenario:
    """``scenario`` posed as task v1 (:func:`task_v1`), unless it is already (it carries a
    ``reward_v1``: kept as it is)."""
    return scenario if scenario.reward_v1 is not None else task_v1(scenario)


@equation
def rho(z: FloatArray, kernel_id: int) -> FloatArray:
    """rho(z) of kernel number ``kernel_id`` (its index in :data:`KERNELS`)."""
    h = np.sqrt(1.0 + z * z) - 1.0
    if kernel_id == 0:
        return np.minimum(h, CAP) / CAP
    if kernel_id == 1:
        return h / CAP
    return z * z / (2.0 * CAP)


def kernel(z: FloatArray, name: str) -> FloatArray:
    """rho(z) of the kernel ``name`` (:data:`KERNELS`), elementwise."""
    if name not in KERNELS:
        raise ValueError(f"kernel must be one of {list(KERNELS)}, got {name!r}")
    return rho(np.asarray(z, dtype=np.float64), KERNELS.index(name))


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


#: the quantities the reward reads, in the order the compiled kernel takes them: the
#: penalised terms' errors (PENALTIES order) and the speed term's reference
QUANTITIES: tuple[str, ...] = (*(p.error for p in PENALTIES),
                               *(p.reference for p in PENALTIES if p.reference))
# the compiled kernel reads its arguments in this order (reward.PENALTIES' terms)
assert QUANTITIES == ("y_e", "psi_e", "s_e", "delta_s", "v", "v_d"), QUANTITIES
_rho = compiled(rho)


class RewardKernel:
    """Reward v1 of one scenario, compiled: :meth:`terms` of a step and :meth:`potential`
    of a state, from the true quantities of a frame (:data:`QUANTITIES`), each clipped
    to its bounds ``low``/``high`` (non-finite values as ``np.nan_to_num``)."""

    def __init__(self, spec_: RewardV1, weights: RewardWeights, dt: float,
                 low: FloatArray, high: FloatArray) -> None:
        self.spec, self.dt = spec_, float(dt)
        self.low = np.ascontiguousarray(low, dtype=np.float64)
        self.high = np.ascontiguousarray(high, dtype=np.float64)
        self.scales = np.array([p.scale for p in PENALTIES])
        self.weights = np.array([*(getattr(weights, p.term) for p in PENALTIES),
                                 weights.effort])
        term = spec_.termination
        self.mode = 0 if term == "discounted" else 1 if term == "none" else 2
        self.charge = 0.0 if isinstance(term, str) else float(term)
        self.kernel_id = KERNELS.index(spec_.kernel)

    def terms(self, q: tuple[FloatArray, ...], action: FloatArray, terminated: np.ndarray,
              phi_prev: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(the reward's terms (len(TERMS_V1), W, N), Phi after the step (W, N)).

        Args:
            q: the true quantities after the step, (W, N) each, in :data:`QUANTITIES` order.
            action: the clipped normalised actions (W, N, 2).
            terminated: (W,) worlds that left the corridor at this step.
            phi_prev: Phi before the step (W, N).
        """
        w, n = np.shape(q[0])
        out = np.empty((len(TERMS_V1), w, n))
        phi = np.empty((w, n))
        s = self.spec
        y_e, psi_e, s_e, delta_s, v, v_d = (np.ascontiguousarray(x, dtype=np.float64)
                                            for x in q)
        _reward_v1(y_e, psi_e, s_e, delta_s, v, v_d, self.low, self.high, self.scales,
                   self.weights, self.kernel_id, s.precision, s.eps, s.progress, s.gamma,
                   s.team, self.mode, self.charge, self.dt,
                   np.ascontiguousarray(action, dtype=np.float64),
                   np.ascontiguousarray(terminated, dtype=np.bool_),
                   np.ascontiguousarray(phi_prev, dtype=np.float64), out, phi)
        return out, phi

    def potential(self, q: tuple[FloatArray, ...]) -> FloatArray:
        """Phi of a state from its true quantities, (W, N)."""
        w, n = np.shape(q[0])
        return self.terms(q, np.zeros((w, n, 2)), np.zeros(w, dtype=np.bool_),
                          np.zeros((w, n)))[1]


@njit
def _clip(x: float, lo: float, hi: float) -> float:
    if x != x:
        return 0.0
    return min(max(x, lo), hi)


@njit
def _penalty(out: np.ndarray, k: int, w: int, i: int, x: float, scales: np.ndarray,
             weights: np.ndarray, kernel_id: int, precision: float, eps: float) -> float:
    """Term k's cost w_k [rho(z) + precision log(1 + |z| / eps)] into ``out[k, w, i]``;
    returns its share of the potential's sum, w_k rho(z)."""
    z = x / scales[k]
    r = _rho(z, kernel_id)
    c = r + precision * np.log1p(abs(z) / eps) if precision > 0 else r
    out[k, w, i] = weights[k] * c
    return weights[k] * r


@njit
def _reward_v1(y_e: np.ndarray, psi_e: np.ndarray, s_e: np.ndarray, delta_s: np.ndarray,
               v: np.ndarray, v_d: np.ndarray, low: np.ndarray, high: np.ndarray,
               scales: np.ndarray, weights: np.ndarray, kernel_id: int, precision: float,
               eps: float, progress: float, gamma: float, team: float, mode: int,
               charge: float, dt: float, action: np.ndarray, terminated: np.ndarray,
               phi_prev: np.ndarray, out: np.ndarray, phi: np.ndarray) -> None:
    """The module docstring's reward per vehicle into ``out`` (TERMS_V1, W, N) and Phi
    after the step into ``phi`` (W, N); the quantities in :data:`QUANTITIES` order."""
    w_count, n = y_e.shape
    costs = len(PENALTIES) + 1  # the penalties and the effort
    for w in range(w_count):
        for i in range(n):
            shaped = (
                _penalty(out, 0, w, i, _clip(y_e[w, i], low[0], high[0]), scales, weights,
                         kernel_id, precision, eps)
                + _penalty(out, 1, w, i, _clip(psi_e[w, i], low[1], high[1]), scales,
                           weights, kernel_id, precision, eps)
                + _penalty(out, 2, w, i, _clip(s_e[w, i], low[2], high[2]), scales, weights,
                           kernel_id, precision, eps)
                + _penalty(out, 3, w, i, _clip(delta_s[w, i], low[3], high[3]), scales,
                           weights, kernel_id, precision, eps)
                + _penalty(out, 4, w, i, _clip(v[w, i], low[4], high[4])
                           - _clip(v_d[w, i], low[5], high[5]), scales, weights, kernel_id,
                           precision, eps))
            u0 = min(max(action[w, i, 0], -1.0), 1.0)
            u1 = min(max(action[w, i, 1], -1.0), 1.0)
            out[costs - 1, w, i] = weights[costs - 1] * 0.5 * (u0 * u0 + u1 * u1)
            phi[w, i] = -progress * shaped
        if team != 0.0:
            for k in range(costs):
                mean = 0.0
                for i in range(n):
                    mean += out[k, w, i]
                mean /= n
                for i in range(n):
                    out[k, w, i] = (1.0 - team) * out[k, w, i] + team * mean
        for i in range(n):
            total = 0.0
            for k in range(costs):
                total += out[k, w, i]
                out[k, w, i] = -dt * out[k, w, i]
            out[costs, w, i] = gamma * phi[w, i] - phi_prev[w, i]
            if not terminated[w]:
                out[costs + 1, w, i] = 0.0
            elif mode == 0:
                out[costs + 1, w, i] = -dt * total / (1.0 - gamma)
            elif mode == 1:
                out[costs + 1, w, i] = 0.0
            else:
                out[costs + 1, w, i] = -charge
