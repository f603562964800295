"""The dense per-agent reward (environment version v0).

    reward_i = - sum_k  w_k p_k  [+ termination],
    p_k = min(sqrt(1 + (x_k / c_k)^2) - 1, CAP) / CAP

a capped pseudo-Huber penalty per term (smooth at zero, linear out to about
CAP + 1 scales, then flat; each p_k in [0, 1]), plus a control-effort term
p_effort = (u_a^2 + u_r^2) / 2 of the normalised action u in [-1, 1]^2. So every
ordinary step's reward lies in [-sum(w), 0].

Termination (a vehicle leaves the corridor, or the state is not finite) adds
``termination = -sum(w) * (steps left to the horizon)``: the worst that staying
could have cost, so ending an episode early never pays.

| term          | x_k         | scale c_k  |
|---------------|-------------|------------|
| cross_track   | y_e         | 2 m        |
| heading       | psi_e       | 0.5 rad    |
| along_track   | s_e         | 2 m        |
| coordination  | Delta s     | 2 m        |
| speed         | v - v_d     | 0.5 m/s    |
| effort        | u           | (as above) |

Weights come from :class:`coordpf_env.scenario.RewardWeights`; the terms sum to the
reward (in :data:`TERMS` order). The compiled step (``coordpf_env.step_kernel``)
computes them per vehicle with :func:`penalty`, from the true quantities after the
step and the clipped normalised action that led there.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from coordpf_env.jit import equation
from coordpf_env.paths import FloatArray
from coordpf_env.scenario import RewardWeights

CAP = 3.0
SCALES = {"cross_track": 2.0, "heading": 0.5, "along_track": 2.0, "coordination": 2.0,
          "speed": 0.5}
TERMS = ("cross_track", "heading", "along_track", "coordination", "speed", "effort",
         "termination")


@functools.lru_cache(maxsize=64)
def max_penalty(weights: RewardWeights) -> float:
    """sum(w): the largest per-step penalty (an ordinary step's reward is >= -sum(w))."""
    return float(sum(dataclasses.astuple(weights)))


@equation
def penalty(x: FloatArray, scale: float) -> FloatArray:
    """p = min(sqrt(1 + (x / scale)^2) - 1, CAP) / CAP, in [0, 1] (numbers or arrays)."""
    z = x / scale
    return np.minimum(np.sqrt(1.0 + z * z) - 1.0, CAP) / CAP
