"""Integral line-of-sight (ILOS) steering, the reference speed law: current-compensating.

What is implemented (the kinematic form of Børhaug, Pavlov & Pettersen, "Integral LOS
control for path following of underactuated marine surface vessels in the presence
of constant ocean currents", IEEE CDC 2008; Caharija et al., IEEE TCST 24(5), 2016;
Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed. 2021,
§12.4), on the errors of SPEC S2 (left-positive y_e, so a vehicle left of its path,
y_e > 0, is steered to the right):

    e         = y_e + sigma y_int                                   (ILOS error)
    chi_r     = -atan(e / Delta)                                    (LOS angle, rad)
    y_int_dot = Delta y_e / (e^2 + Delta^2)                         (ILOS integrator)
    psi_d     = theta + chi_r                                       (desired heading)
    r         = kappa s_dot + chi_r_dot - k_psi wrap(psi_e - chi_r) (heading loop)
    a         = v_d_dot - k4 (v - v_d)                              (S5 eq. 10)

with chi_r_dot = -Delta (y_e_dot + sigma y_int_dot) / (e^2 + Delta^2) and y_e_dot the
S2 error rate (:func:`coordpf_env.frenet.error_rates`, i.e. the still-water kinematics:
the current is unknown to the controller). Delta [m] is the lookahead distance,
sigma [m/s] the integral gain (sigma y_int is the lateral shift of the aim point
[m]), k_psi [1/s] the heading gain. Linearised about the path in still water the
guidance loop is y'' + (U/Delta) y' + (U sigma/Delta^2) y = 0 (U the speed), so
sigma = U/2 damps it at 1/sqrt(2); the defaults (Delta 2 m, sigma 0.5 m/s, for the
presets' 1 m/s) give a natural frequency of 0.35 rad/s, a guidance bandwidth U/Delta
half the heading loop's k_psi = 1/s.

Under a constant current the vehicle must crab: its heading differs from its course
by the angle that cancels the cross-current. The integral builds the aim-point
shift that holds that crab angle with y_e = 0 (the integrator only rests where
y_e = 0); the paper's law (:mod:`baselines.lyapunov`), unaware of the current, keeps
a steady cross-track offset instead (SPEC S8a).

Where this differs from the cited papers:

- The errors are taken in the Frenet frame of the project's virtual target (S2),
  which moves along the path by the target law s_dot = k1 s_e + v cos psi_e, rather
  than at the vehicle's orthogonal projection on a straight line; the path's turn
  rate kappa s_dot is fed forward (a curved path's psi_d moves with the target).
- The papers close a surge-speed and a yaw-rate loop on a 3-DOF vessel model; here
  the vehicle is the S1 unicycle (acceleration and yaw rate commands), the heading
  loop is first order, and the speed law is the paper's eq. (10) with the S4
  coordination in v_d, exactly as in the Lyapunov baseline, so only the steering
  differs between the two.
- The integrator is integrated by the policy at the control period dt (forward
  Euler); it is the policy's recurrent state (:meth:`ILOSController.predict`).
- The papers' sufficient conditions on Delta and sigma (in terms of the current's
  magnitude and the vehicle's speed) are not checked here; commands are clipped to
  the action box.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from baselines.commands import KinematicController, scenario_of, speed_law
from coordpf_env.arraytypes import FloatArray
from coordpf_env.frenet import error_rates, wrap_to_pi
from coordpf_env.observation import OBS_NAMES, observation_names, unpack
from coordpf_env.scenario import VehicleLimits
from coordpf_env.validate import (
    DT_MAX,
    DT_MIN,
    GAIN_MAX,
    Number,
    check,
    fail,
    spec,
    validate_fields,
)

_GAIN = Number(0.0, GAIN_MAX, lo_open=True)


@dataclass(frozen=True)
class ILOSGains:
    """Gains of ILOS: each in (0, 1e3].

    Attributes:
        delta: lookahead distance Delta [m].
        sigma: integral gain sigma [m/s].
        k_psi: heading-loop gain [1/s].
        k4: speed-loop gain of S5 eq. (10) [1/s] (as :class:`~baselines.lyapunov.LyapunovGains`).
    """

    delta: float = field(default=2.0, metadata=spec(Number(0.0, GAIN_MAX, lo_open=True,
                                                              unit="m")))
    sigma: float = field(default=0.5, metadata=spec(Number(0.0, GAIN_MAX, lo_open=True,
                                                              unit="m/s")))
    k_psi: float = field(default=1.0, metadata=spec(Number(0.0, GAIN_MAX, lo_open=True,
                                                              unit="1/s")))
    k4: float = field(default=1.0, metadata=spec(_GAIN))

    def __post_init__(self) -> None:
        validate_fields(self)


def los_angle(y_e: ArrayLike, y_int: ArrayLike, delta: float, sigma: float) -> FloatArray:
    """ILOS: chi_r = -atan((y_e + sigma y_int) / Delta), the desired heading minus theta [rad]."""
    return -np.arctan((np.asarray(y_e) + sigma * np.asarray(y_int)) / delta)


def integrator_rate(y_e: ArrayLike, y_int: ArrayLike, delta: float, sigma: float) -> FloatArray:
    """ILOS: y_int_dot = Delta y_e / ((y_e + sigma y_int)^2 + Delta^2)."""
    e = np.asarray(y_e) + sigma * np.asarray(y_int)
    return delta * np.asarray(y_e) / (e * e + delta * delta)


def los_angle_rate(y_e: ArrayLike, y_int: ArrayLike, y_e_dot: ArrayLike, delta: float,
                   sigma: float) -> FloatArray:
    """d chi_r/dt = -Delta (y_e_dot + sigma y_int_dot) / (e^2 + Delta^2), e = y_e + sigma y_int."""
    e = np.asarray(y_e) + sigma * np.asarray(y_int)
    e_dot = np.asarray(y_e_dot) + sigma * integrator_rate(y_e, y_int, delta, sigma)
    return -delta * e_dot / (e * e + delta * delta)


class ILOSController(KinematicController):
    """ILOS steering with the S5 speed law, on observation vectors, with the integrator as state.

    Args:
        dt: the control period [s] (the scenario's ``dt``): the integrator advances by
            one period per :meth:`predict` call.
        gains: controller gains (:class:`ILOSGains`; None: the defaults).
        limits: vehicle limits, used only to normalise commands into the env's
            [-1, 1] action box in :meth:`predict` (the env scales them back).
        names: the observation layout (``observation_names(scenario)``; the base
            layout by default); the law reads the base fields by name.
    """

    default_gains = ILOSGains
    gains: ILOSGains

    def __init__(self, dt: float, gains: ILOSGains | None = None,
                 limits: VehicleLimits | None = None,
                 names: tuple[str, ...] = OBS_NAMES) -> None:
        self.dt = check("ILOSController.dt", dt, Number(DT_MIN, DT_MAX, unit="s"))
        super().__init__(gains, limits, names)

    def command(self, observation: np.ndarray, y_int: ArrayLike
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Physical command and integrator rate for observations laid out as ``names``.

        Returns:
            (a [m/s^2], r [rad/s], y_int_dot), each of the batch shape.
        """
        o = unpack(observation, self.names)
        g = self.gains
        chi_r = los_angle(o.y_e, y_int, g.delta, g.sigma)
        _, y_e_dot, _ = error_rates(o.s_e, o.y_e, o.psi_e, o.v, 0.0, o.kappa, o.s_dot)
        chi_r_dot = los_angle_rate(o.y_e, y_int, y_e_dot, g.delta, g.sigma)
        r = o.kappa * o.s_dot + chi_r_dot - g.k_psi * wrap_to_pi(o.psi_e - chi_r)
        return speed_law(o, g.k4), r, integrator_rate(o.y_e, y_int, g.delta, g.sigma)

    def initial_state(self, batch_shape: tuple[int, ...]) -> np.ndarray:
        """Zero integrators, one per observation row."""
        return np.zeros(batch_shape)

    def _state(self, batch: tuple[int, ...], state: Any, episode_start: Any) -> np.ndarray:
        if state is None:
            y_int = self.initial_state(batch)
        else:
            y_int = np.asarray(state, dtype=np.float64)
            if y_int.shape != batch or not np.isfinite(y_int).all():
                raise fail("ILOSController.predict state", state,
                           f"must be None or a finite array of shape {batch} (one integrator "
                           "per observation row)")
        if episode_start is not None:
            start = np.asarray(episode_start)
            if start.shape != batch or start.dtype != np.bool_:
                raise fail("ILOSController.predict episode_start", episode_start,
                           f"must be None or a bool array of shape {batch}")
            y_int = np.where(start, 0.0, y_int)
        return y_int

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Policy interface (SB3's, recurrent): normalised actions (..., 2) and the new state.

        Args:
            observation: (..., D) full observations laid out as ``names``.
            state: the integrators y_int of the rows (batch shape), as returned by the
                previous call; None is all zeros.
            episode_start: bool per row; True zeroes that row's integrator first.
            deterministic: unused (the law is deterministic).

        Returns:
            (actions (..., 2) float32 in [-1, 1], integrators one period later).
        """
        obs = np.asarray(observation)
        y_int = self._state(obs.shape[:-1], state, episode_start)
        a, r, y_int_dot = self.command(obs, y_int)
        return self.actions(a, r), y_int + self.dt * y_int_dot


def ilos_policy(env_or_scenario: Any, gains: ILOSGains | None = None) -> ILOSController:
    """ILOS for an env view, a Scenario or a preset name: its control period, limits and
    observation layout."""
    sc = scenario_of(env_or_scenario, "ilos_policy")
    if sc.vehicle.name != "kinematic":
        raise ValueError(f"ilos_policy drives the kinematic unicycle (S1: acceleration and yaw "
                         f"rate commands); scenario {sc.name!r} uses vehicle "
                         f"{sc.vehicle.name!r} (SPEC S9), whose reference is "
                         "lyapunov_policy (backstepping)")
    return ILOSController(sc.dt, gains, limits=sc.limits, names=observation_names(sc))
