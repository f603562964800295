"""The dense per-agent reward (environment version v0).

    reward_i = alive + sum_k (-w_k p_k),   alive = sum_k w_k,
    p_k = h_k / (1 + h_k),   h_k = sqrt(1 + (x_k / c_k)^2) - 1

so every step's reward lies in [0, sum(w)]: sum(w) when every error is zero and the
action is zero, falling towards 0 as errors grow. Each p_k is a normalised
pseudo-Huber penalty: quadratic near zero, close to linear around the scale c_k,
saturating towards 1 far out but never flat (its slope decays like 1/|x|^2, so a
vehicle 20 m off its path still feels the gradient). The effort term uses
p_effort = (u_a^2 + u_r^2) / 2 of the normalised action u in [-1, 1]^2.

The reward is positive on purpose: an episode that terminates (a vehicle leaves the
corridor) forfeits the rest of its reward, so no learner gains by ending early.

| term          | x_k         | scale c_k  |
|---------------|-------------|------------|
| cross_track   | y_e         | 2 m        |
| heading       | psi_e       | 0.5 rad    |
| along_track   | s_e         | 2 m        |
| coordination  | Delta s     | 2 m        |
| speed         | v - v_d     | 0.5 m/s    |
| effort        | u           | (as above) |

Weights come from :class:`coordpf_env.scenario.RewardWeights`; the terms, the
``alive`` constant included, sum to the reward.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from coordpf_env.observation import Obs
from coordpf_env.paths import FloatArray
from coordpf_env.scenario import RewardWeights

SCALES = {"cross_track": 2.0, "heading": 0.5, "along_track": 2.0, "coordination": 2.0,
          "speed": 0.5}
TERMS = ("alive", "cross_track", "heading", "along_track", "coordination", "speed", "effort")


@functools.lru_cache(maxsize=64)
def max_reward(weights: RewardWeights) -> float:
    """The per-step maximum sum(w) (the ``alive`` term); the minimum is 0."""
    return float(sum(dataclasses.astuple(weights)))


def _penalty(x: FloatArray, scale: float) -> FloatArray:
    z = x / scale
    h = np.sqrt(1.0 + z * z) - 1.0
    return h / (1.0 + h)


def reward_terms(obs: Obs, action: FloatArray, weights: RewardWeights) -> dict[str, FloatArray]:
    """The reward's terms, each shaped like the batch of ``obs``.

    ``obs`` holds the post-step observation quantities, ``action`` (..., 2) the
    clipped normalised action that led there.
    """
    errors = {"cross_track": obs.y_e, "heading": obs.psi_e, "along_track": obs.s_e,
              "coordination": obs.delta_s, "speed": obs.v - obs.v_d}
    out = {"alive": np.full(np.shape(obs.y_e), max_reward(weights))}
    out.update({k: -getattr(weights, k) * _penalty(x, SCALES[k]) for k, x in errors.items()})
    out["effort"] = -weights.effort * 0.5 * np.sum(np.square(action), axis=-1)
    return out


def total_reward(terms: dict[str, FloatArray]) -> FloatArray:
    """Sum of the reward terms."""
    return sum(terms.values())  # type: ignore[return-value]
