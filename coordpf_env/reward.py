"""The dense per-agent reward (environment version v0).

    reward_i = - sum_k  w_k * p_k,   p_k = min(sqrt(1 + (x_k / c_k)^2) - 1, CAP) / CAP

a capped pseudo-Huber penalty per term (smooth at zero, linear far out, each
p_k in [0, 1]), plus a control-effort term p_effort = (u_a^2 + u_r^2) / 2 of the
normalised action u in [-1, 1]^2. So every step's reward lies in [-sum(w), 0].

| term          | x_k         | scale c_k  |
|---------------|-------------|------------|
| cross_track   | y_e         | 2 m        |
| heading       | psi_e       | 0.5 rad    |
| along_track   | s_e         | 2 m        |
| coordination  | Delta s     | 2 m        |
| speed         | v - v_d     | 0.5 m/s    |
| effort        | u           | (as above) |

Weights come from :class:`coordpf_env.scenario.RewardWeights`.
"""

from __future__ import annotations

import numpy as np

from coordpf_env.observation import Obs
from coordpf_env.paths import FloatArray
from coordpf_env.scenario import RewardWeights

CAP = 3.0
SCALES = {"cross_track": 2.0, "heading": 0.5, "along_track": 2.0, "coordination": 2.0,
          "speed": 0.5}
TERMS = ("cross_track", "heading", "along_track", "coordination", "speed", "effort")


def _penalty(x: FloatArray, scale: float) -> FloatArray:
    z = x / scale
    return np.minimum(np.sqrt(1.0 + z * z) - 1.0, CAP) / CAP


def reward_terms(obs: Obs, action: FloatArray, weights: RewardWeights) -> dict[str, FloatArray]:
    """Weighted (negative) reward terms, each shaped like the batch of ``obs``.

    ``obs`` holds the post-step observation quantities, ``action`` (..., 2) the
    clipped normalised action that led there.
    """
    errors = {"cross_track": obs.y_e, "heading": obs.psi_e, "along_track": obs.s_e,
              "coordination": obs.delta_s, "speed": obs.v - obs.v_d}
    out = {k: -getattr(weights, k) * _penalty(x, SCALES[k]) for k, x in errors.items()}
    out["effort"] = -weights.effort * 0.5 * np.sum(np.square(action), axis=-1)
    return out


def total_reward(terms: dict[str, FloatArray]) -> FloatArray:
    """Sum of the reward terms."""
    return sum(terms.values())  # type: ignore[return-value]
