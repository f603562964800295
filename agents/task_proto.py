"""Training-side prototype of task v1's reward and termination, computed from what the
agent observes (a VecEnv wrapper over a v0 env; the env, its reward v0 and every
evaluation metric are unchanged). The env's own task v1 (:mod:`coordpf_env.reward_v1`,
the ``*-v1`` ids, ``task_version: "v1"`` in a training config) is the same reward
computed from the true errors; this wrapper keeps the ablation ladder of
``docs/task_v1.md`` (its rungs combine options task v1 fixes) reproducible.

In the ideal world every reward input is in the observation: the errors s_e, y_e, psi_e,
Delta s (S2, S4), the speed error v - v_d, and the action that led there. The config
section ``task`` (:data:`DEFAULT`; ``null``: off, the env's reward v0 as is) replaces the
env's reward of every slot by

    reward = -dt * cost(o')                       + progress shaping + termination
    cost   = sum_k w_k [rho(z_k) + precision * log(1 + |z_k| / eps)] + w_u |u|^2 / 2

over the terms k of :data:`coordpf_env.reward.SCALES` (cross-track, heading,
along-track, coordination, speed), ``z_k`` = error / scale, ``w_k`` the scenario's
:class:`~coordpf_env.scenario.RewardWeights`, ``u`` the clipped normalised action and
``o'`` the observation after the step (a finished episode: its last observation).
``dt`` (the control period) makes the return a time integral, the same at every period.

- ``kernel`` rho: ``"capped"`` is reward v0's ``min(sqrt(1 + z^2) - 1, CAP) / CAP``
  (:func:`coordpf_env.reward.penalty`: flat beyond about four scales); ``"huber"`` the
  same without the cap (linear tails: a gradient at any distance); ``"quadratic"``
  ``z^2 / (2 CAP)`` (the same curvature at zero).
- ``precision``, ``eps``: a log term whose slope at zero error is ``precision / eps``
  (0: off); it grows without bound, so unlike a saturating bonus it never makes leaving
  the corridor cheaper than staying.
- ``progress``: potential-based shaping F = gamma Phi(o') - Phi(o) with
  Phi = -progress * sum_k w_k rho(z_k) [s] (Ng, Harada & Russell 1999: the optimal
  policies are unchanged), a reward for each step's reduction of the errors.
- ``team`` in [0, 1]: each vehicle is charged ``(1 - team) cost_i + team mean_j cost_j``
  over its fleet (0: its own cost only). A leader's own errors do not include its
  followers' Delta s, which its speed decides; a shared part makes it pay for them.
- ``termination`` (a world leaves the corridor): ``"discounted"`` charges
  ``dt * cost(o_T) / (1 - gamma)``, the discounted cost of staying in the terminal state
  forever, i.e. the scale of the return; a number charges that much; ``"none"`` nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.shaping import check_coefficient
from coordpf_env.observation import observation_names
from coordpf_env.reward import SCALES
from coordpf_env.reward_v1 import KERNELS, TERMINATIONS, RewardV1, kernel, team_share
from coordpf_env.reward_v1 import termination_charge as charge_of

#: observation entry of each error term (speed: v - v_d, computed)
TERM_ERRORS = {"cross_track": "y_e", "heading": "psi_e", "along_track": "s_e",
               "coordination": "delta_s"}
#: the section's keys and defaults (``task: {}`` is the v0 kernel with the discounted
#: termination)
DEFAULT: dict[str, Any] = {"kernel": "capped", "precision": 0.0, "eps": 0.05,
                           "progress": 0.0, "team": 0.0, "termination": "discounted"}


def check_task(doc: Any) -> dict[str, Any] | None:
    """The ``task`` config section with its defaults filled in (None: off).

    Raises:
        ValueError: naming the key, the value and what is allowed.
    """
    if doc is None:
        return None
    if not isinstance(doc, Mapping) or set(doc) - set(DEFAULT):
        raise ValueError(f"config task must be null or an object with keys {sorted(DEFAULT)}, "
                         f"got {doc!r}")
    out = {**DEFAULT, **doc}
    if out["kernel"] not in KERNELS:
        raise ValueError(f"config task.kernel must be one of {list(KERNELS)}, "
                         f"got {out['kernel']!r}")
    for key in ("precision", "eps", "progress"):
        out[key] = check_coefficient("task", key, out[key], positive=key == "eps")
    team = out["team"]
    if isinstance(team, bool) or not isinstance(team, int | float) or not 0 <= team <= 1:
        raise ValueError(f"config task.team must be a number in [0, 1], got {team!r}")
    term = out["termination"]
    number = not isinstance(term, bool) and isinstance(term, int | float)
    if not (term in TERMINATIONS or (number and math.isfinite(term) and term >= 0)):
        raise ValueError(f"config task.termination must be one of {list(TERMINATIONS)} or a "
                         f"number >= 0, got {term!r}")
    out["team"] = float(team)
    return out


def scaled_errors(observation: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """z_k = error / scale per term (:data:`coordpf_env.reward.SCALES`), per row."""
    obs = np.asarray(observation, dtype=np.float64)
    col = {n: i for i, n in enumerate(names)}
    errors = {term: obs[..., col[name]] for term, name in TERM_ERRORS.items()}
    errors["speed"] = obs[..., col["v"]] - obs[..., col["v_d"]]
    return {term: x / SCALES[term] for term, x in errors.items()}


def error_penalty(observation: np.ndarray, names: tuple[str, ...], weights: Any,
                  kernel_name: str) -> np.ndarray:
    """sum_k w_k rho(z_k) per row (the errors' part of the cost; -Phi / progress)."""
    z = scaled_errors(observation, names)
    return sum((getattr(weights, t) * kernel(x, kernel_name) for t, x in z.items()),
               np.zeros(np.shape(observation)[:-1]))


def step_cost(observation: np.ndarray, action: np.ndarray, names: tuple[str, ...],
              weights: Any, task: Mapping[str, Any]) -> np.ndarray:
    """cost(o', u) per row (the module docstring's ``cost``; the reward is -dt cost).

    Args:
        observation: raw observations (..., D) after the step, laid out as ``names``.
        action: the normalised actions (..., 2) that led there (clipped to [-1, 1] here).
        names: the observation layout (:func:`coordpf_env.observation.observation_names`).
        weights: the scenario's :class:`~coordpf_env.scenario.RewardWeights`.
        task: a checked ``task`` section (:func:`check_task`).
    """
    cost = error_penalty(observation, names, weights, task["kernel"])
    if task["precision"] > 0:
        for t, x in scaled_errors(observation, names).items():
            cost = cost + task["precision"] * getattr(weights, t) * np.log1p(
                np.abs(x) / task["eps"])
    u = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return cost + weights.effort * 0.5 * np.sum(u * u, axis=-1)


def team_cost(cost: np.ndarray, n_vehicles: int, team: float) -> np.ndarray:
    """``(1 - team) cost_i + team mean_j cost_j`` per fleet; ``cost`` (W * N,) in slot
    order (vehicle ``k % N`` of world ``k // N``)."""
    return team_share(cost.reshape(-1, n_vehicles), team).reshape(-1)


def termination_charge(terminal_cost: np.ndarray, dt: float, gamma: float,
                       termination: str | float) -> np.ndarray:
    """The penalty of a terminated slot from its last step's cost (see ``termination``)."""
    return charge_of(terminal_cost, dt, RewardV1(gamma=gamma, termination=termination))


def task_reward(venv: Any, task: Mapping[str, Any], gamma: float) -> Any:
    """A VecEnvWrapper replacing each slot's reward by task v1's (module docstring).

    Args:
        venv: a wrapped :class:`agents.vec_env.CoordPFVecEnv` (raw observations); put it
            above VecMonitor, so that the logged episode return stays the env's.
        task: a checked ``task`` section (:func:`check_task`).
        gamma: the learner's discount (progress shaping and the discounted termination).
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    base = venv.unwrapped
    blocks = [(b.offset, b.stop, observation_names(b.scenario, b.minimal_obs),
               b.scenario.reward, b.scenario.dt, b.n_vehicles) for b in base.blocks]
    if any(b.minimal_obs for b in base.blocks):
        raise ValueError("config task needs the full observation (it reads v, v_d); "
                         "minimal_obs must be false")

    class TaskReward(VecEnvWrapper):
        def __init__(self) -> None:
            super().__init__(venv)
            self._prev: np.ndarray | None = None  # observations the actions were taken on
            self._actions: np.ndarray | None = None

        def reset(self) -> Any:
            obs = self.venv.reset()
            self._prev = np.array(obs, dtype=np.float64, copy=True)
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions, dtype=np.float64)
            self.venv.step_async(actions)

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            assert self._prev is not None and self._actions is not None
            post = np.array(obs, dtype=np.float64, copy=True)
            ended = np.flatnonzero(done)
            for k in ended:  # an ended episode: its last observation
                post[k] = infos[k]["terminal_observation"]
            out = np.empty(len(rew))
            for start, stop, names, weights, dt, n in blocks:
                cost = team_cost(step_cost(post[start:stop], self._actions[start:stop], names,
                                           weights, task), n, task["team"])
                r = -dt * cost
                if task["progress"] > 0:
                    phi_next = -task["progress"] * error_penalty(post[start:stop], names,
                                                                 weights, task["kernel"])
                    phi = -task["progress"] * error_penalty(self._prev[start:stop], names,
                                                            weights, task["kernel"])
                    r = r + gamma * phi_next - phi
                for k in ended[(ended >= start) & (ended < stop)]:
                    if not infos[k].get("TimeLimit.truncated", False):
                        r[k - start] -= termination_charge(cost[k - start], dt, gamma,
                                                           task["termination"])
                out[start:stop] = r
            self._prev = np.array(obs, dtype=np.float64, copy=True)
            return obs, out.astype(rew.dtype), done, infos

    return TaskReward()
