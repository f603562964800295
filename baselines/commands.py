"""What every classical baseline shares: the S5 speed law, the action box, the scenario.

Both controllers of :mod:`baselines` (the paper's Lyapunov law and ILOS) steer with
their own yaw-rate law but track speed with the same law, so that the coordination
(S4, carried by each vehicle's ``v_d`` and ``v_d_dot`` observations) is identical:

    a = v_d_dot - k4 (v - v_d)                                           (S5, paper eq. 10)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env.observation import Obs
from coordpf_env.paths import FloatArray
from coordpf_env.scenario import Scenario, VehicleLimits, get_scenario


def speed_law(o: Obs, k4: float) -> FloatArray:
    """S5 / paper eq. (10): forward acceleration a = v_d_dot - k4 (v - v_d) [m/s^2]."""
    return o.v_d_dot - k4 * (o.v - o.v_d)


def normalised_action(a: ArrayLike, r: ArrayLike, limits: VehicleLimits) -> np.ndarray:
    """Physical (a [m/s^2], r [rad/s]) -> the env's action box: (..., 2) float32 in [-1, 1]."""
    act = np.stack([np.divide(a, limits.a_max), np.divide(r, limits.r_max)], axis=-1)
    return np.clip(act, -1.0, 1.0).astype(np.float32)


def scenario_of(env_or_scenario: Any, who: str) -> Scenario:
    """The Scenario of an env view (its ``scenario``), a Scenario or a preset name."""
    sc = getattr(env_or_scenario, "scenario", env_or_scenario)
    if not isinstance(sc, str | Scenario):
        raise ValueError(f"{who} needs an env, a Scenario or a preset name, "
                         f"got {env_or_scenario!r}")
    return get_scenario(sc)
