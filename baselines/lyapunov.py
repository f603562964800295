"""The paper's Lyapunov virtual-target controller (SPEC S5, paper eqs. 7, 9b, 10, 14-17).

It reads each agent's observation vector only (layout in
:mod:`coordpf_env.observation`) plus its fixed gains; the S2/S5 pieces come from
:mod:`coordpf_env.frenet` and the speed law from :mod:`baselines.commands`, so this
file reads like the paper:

    delta   = -sign(v) theta_a tanh(k_delta y_e)                         (7)
    r       = kappa s_dot + delta_dot - k2 (psi_e - delta)
              - gamma y_e v sinc_diff(psi_e, delta)                      (9b)
    a       = v_d_dot - k4 (v - v_d)                                     (10)

The leader and the followers run the same law; a follower's v_d and v_d_dot carry
the coordination of S4 (they are in its observation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.commands import KinematicController, scenario_of, speed_law
from coordpf_env.frenet import approach_angle, approach_angle_rate, error_rates, sinc_diff
from coordpf_env.observation import OBS_NAMES, Obs, observation_names, unpack
from coordpf_env.scenario import VehicleLimits
from coordpf_env.validate import GAIN_MAX, Number, spec, validate_fields
from coordpf_env.vehicles import Kinematic

_GAIN = Number(0.0, GAIN_MAX, lo_open=True)


@dataclass(frozen=True)
class LyapunovGains:
    """Gains of S5: k2, k4, k_delta, gamma in (0, 1e3]; theta_a in (0, pi/2) [rad].

    ``gamma = 1`` is the paper's law.
    """

    k2: float = field(default=1.0, metadata=spec(_GAIN))
    k4: float = field(default=1.0, metadata=spec(_GAIN))
    k_delta: float = field(default=0.5, metadata=spec(_GAIN))
    theta_a: float = field(default=0.8, metadata=spec(
        Number(0.0, math.pi / 2, lo_open=True, hi_open=True, unit="rad")))
    gamma: float = field(default=1.0, metadata=spec(_GAIN))

    def __post_init__(self) -> None:
        validate_fields(self)


def s5_yaw_rate(o: Obs, g: LyapunovGains) -> np.ndarray:
    """S5 yaw rate (9b) from the named observation ``o`` [rad/s]."""
    delta = approach_angle(o.y_e, o.v, g.theta_a, g.k_delta)
    _, y_e_dot, _ = error_rates(o.s_e, o.y_e, o.psi_e, o.v, 0.0, o.kappa, o.s_dot)
    delta_dot = approach_angle_rate(o.y_e, y_e_dot, o.v, g.theta_a, g.k_delta)
    return (o.kappa * o.s_dot + delta_dot - g.k2 * (o.psi_e - delta)
            - g.gamma * o.y_e * o.v * sinc_diff(o.psi_e, delta))


def s5_accel(o: Obs, g: LyapunovGains) -> np.ndarray:
    """S5 acceleration (10) from the named observation ``o`` [m/s^2]."""
    return speed_law(o, g.k4)


class LyapunovController(KinematicController):
    """Reference policy: the S5 law on observation vectors.

    Args:
        gains: controller gains (:class:`LyapunovGains`; None: the defaults).
        limits: vehicle limits, used only to normalise commands into the env's
            [-1, 1] action box in :meth:`predict` (the env scales them back).
        names: the observation layout (``observation_names(scenario)``; the base
            layout by default); the law reads the base fields by name.
    """

    default_gains = LyapunovGains
    gains: LyapunovGains

    def __init__(self, gains: LyapunovGains | None = None,
                 limits: VehicleLimits | None = None,
                 names: tuple[str, ...] = OBS_NAMES) -> None:
        super().__init__(gains, limits, names)

    def command(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Physical command (a [m/s^2], r [rad/s]) for observations laid out as ``names``."""
        o = unpack(observation, self.names)
        return s5_accel(o, self.gains), s5_yaw_rate(o, self.gains)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Policy interface: normalised actions (..., 2) in [-1, 1] (float32)."""
        a, r = self.command(observation)
        return self.actions(a, r), state


def lyapunov_policy(env_or_scenario: Any) -> Any:
    """The reference controller (default gains) for an env view, a Scenario or a preset name.

    The S5 law for a kinematic fleet; for a dynamic vehicle model (SPEC S9) the
    backstepping controller of :mod:`baselines.backstepping` built on it.
    """
    scenario = scenario_of(env_or_scenario, "lyapunov_policy")
    if not isinstance(scenario.vehicle, Kinematic):
        from baselines.backstepping import BacksteppingController  # it builds on this module
        return BacksteppingController(scenario)
    return LyapunovController(limits=scenario.limits, names=observation_names(scenario))
