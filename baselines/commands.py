"""What every classical baseline shares: the S5 speed law, the action box, the scenario.

Both controllers of :mod:`baselines` (the paper's Lyapunov law and ILOS) steer with
their own yaw-rate law but track speed with the same law, so that the coordination
(S4, carried by each vehicle's ``v_d`` and ``v_d_dot`` observations) is identical:

    a = v_d_dot - k4 (v - v_d)                                           (S5, paper eq. 10)

and each is a :class:`KinematicController`: a law on observation vectors with its
gains, whose physical commands become actions by the env's own rule
(:func:`coordpf_env.actions.normalised_action`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env.actions import normalised_action
from coordpf_env.arraytypes import FloatArray
from coordpf_env.observation import OBS_NAMES, Obs
from coordpf_env.scenario import Scenario, VehicleLimits, get_scenario


def speed_law(o: Obs, k4: float) -> FloatArray:
    """S5 / paper eq. (10): forward acceleration a = v_d_dot - k4 (v - v_d) [m/s^2]."""
    return o.v_d_dot - k4 * (o.v - o.v_d)


class KinematicController:
    """Base of the controllers of the kinematic unicycle (S1) on observation vectors.

    Args:
        gains: the law's gains (None: its defaults, :attr:`default_gains`).
        limits: vehicle limits, used only to normalise commands into the env's
            [-1, 1] action box (:meth:`actions`; the env scales them back).
        names: the observation layout (``observation_names(scenario)``; the base
            layout by default); the law reads the base fields by name.
    """

    #: the gains' class (its defaults are the law's)
    default_gains: ClassVar[type]

    def __init__(self, gains: Any = None, limits: VehicleLimits | None = None,
                 names: tuple[str, ...] = OBS_NAMES) -> None:
        self.gains = gains if gains is not None else self.default_gains()
        self.limits = limits if limits is not None else VehicleLimits()
        self.names = names

    def actions(self, a: ArrayLike, r: ArrayLike) -> np.ndarray:
        """Physical (a [m/s^2], r [rad/s]) -> the env's action box: (..., 2) float32."""
        return normalised_action(a, r, (self.limits.a_max, self.limits.r_max))


def scenario_of(env_or_scenario: Any, who: str) -> Scenario:
    """The Scenario of an env view (its ``scenario``), a Scenario or a preset name."""
    sc = getattr(env_or_scenario, "scenario", env_or_scenario)
    if not isinstance(sc, str | Scenario):
        raise ValueError(f"{who} needs an env, a Scenario or a preset name, "
                         f"got {env_or_scenario!r}")
    return get_scenario(sc)
