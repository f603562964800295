"""Backstepping on the S5 law for the dynamic vehicle models (SPEC S9, paper II.B.3).

The S5 law (:mod:`baselines.lyapunov`) is the kinematic reference subsystem: on the
flow-frame errors (psi_e = psi_W - theta, total speed v_t; psi_W = psi for the
unicycle) it gives the acceleration a_c and the course rate r_W,c. Backstepping turns
them into force and torque:

* speed: v_t' = a_c exactly. Dynamic unicycle: F = m a_c + d_v v. AUV: v_t' =
  (u u' + v v') / v_t with v' from the (unactuated) sway equation, so
  u'_c = (v_t a_c - v v') / u and F = m_u u'_c - m_v v r + d_u(u).
* yaw: the yaw-rate reference is r_c = r_W,c - beta' (beta' = (u v' - v u'_c) / v_t^2,
  zero for the unicycle), z_r = r - r_c = psi_W' - r_W,c, so V1 of S5 gains the cross
  term (psi_e - delta) z_r / gamma. Imposing z_r' = -k_r z_r - (psi_e - delta) / gamma
  gives V2 = V1 + z_r^2 / 2 with V2' = V1'|_{r_W = r_W,c} - k_r z_r^2 <= 0 (no
  saturation). Unicycle: N = I r' + d_r r; AUV: Gamma = m_r r' - (m_u - m_v) u v +
  d_r(r), with r' = r_c' - k_r z_r - (psi_e - delta) / gamma.

r_c' is the derivative of r_c along the closed-loop vector field: r_c is a function
of the controller's state z = (s_e, y_e, psi_e, u, v, r, kappa, v_d) whose rate z' is
known (S2 error kinematics with the course rate r + beta', u' = u'_c, v' from the
sway equation, kappa' = g s_dot, v_d' = v_d_dot held, r' the unknown). It is taken as
a central difference of the S5 law along z' (error O(eps^2), eps = 1e-6 s), and since
it is affine in r' (r_c' = D0 + D1 r', D1 = dr_c/dr), r' solves
r' (1 - D1) = D0 - k_r z_r - (psi_e - delta)/gamma. On the unicycle D1 = 0. The only
neglected term is v_d'' (v_d_dot is held over the difference), which enters r_c only
through beta' on the AUV, weighted by the sway speed.

Each controller reads the observation alone (the scenario's layout, with the optional
fields r, sway, beta of S9) plus its gains, the model's parameters and k1 (the target
law's gain, for s_dot along the difference).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from baselines.lyapunov import LyapunovGains, s5_accel, s5_yaw_rate
from coordpf_env.actions import normalised_action
from coordpf_env.frenet import approach_angle, error_rates, target_speed
from coordpf_env.observation import Obs, observation_names, unpack
from coordpf_env.scenario import Scenario
from coordpf_env.validate import GAIN_MAX, Instance, Number, check, spec, validate_fields
from coordpf_env.vehicles import AUV3DOF, DynamicUnicycle

#: time step of the central difference along the closed-loop vector field [s]
DIFF_STEP = 1e-6
#: surge speed floor in u'_c = (v_t a_c - v v') / u [m/s] (the flow frame needs u > 0)
SURGE_FLOOR = 1e-3


@dataclass(frozen=True)
class BacksteppingGains:
    """The S5 gains plus the yaw-rate error gain k_r [1/s] in (0, 1e3] (SPEC S9).

    The default S5 gains take gamma = 0.1 (SPEC S5: it tames the yaw rate): with the
    paper's gamma = 1 the large early yaw demand saturates the AUV's torque, and the
    finless hull's Munk moment then holds the follower of ``paper_auv`` in a limit cycle
    (formation error ~1 m at 120 s; 0.0000001 m with gamma = 0.1).
    """

    s5: LyapunovGains = field(default_factory=lambda: LyapunovGains(gamma=0.1),
                              metadata=spec(Instance((LyapunovGains,))))
    k_r: float = field(default=2.0, metadata=spec(Number(0.0, GAIN_MAX, lo_open=True,
                                                         unit="1/s")))

    def __post_init__(self) -> None:
        validate_fields(self)


class LoopState(NamedTuple):
    """The controller's view of one vehicle: what r_c depends on (flow frame)."""

    s_e: np.ndarray
    y_e: np.ndarray
    psi_e: np.ndarray  # course error psi_W - theta [rad]
    u: np.ndarray  # surge [m/s]
    sway: np.ndarray  # sway [m/s] (0 on the unicycle)
    r: np.ndarray  # yaw rate [rad/s]
    kappa: np.ndarray
    dkappa: np.ndarray
    v_d: np.ndarray
    v_d_dot: np.ndarray


class Reference(NamedTuple):
    """The kinematic reference at a loop state and the rates it implies."""

    a_c: np.ndarray  # v_t' demanded by S5 [m/s^2]
    u_dot: np.ndarray  # surge acceleration realising it [m/s^2]
    sway_dot: np.ndarray  # sway acceleration (model) [m/s^2]
    beta_dot: np.ndarray  # sideslip rate [rad/s]
    r_c: np.ndarray  # yaw-rate reference r_W,c - beta' [rad/s]
    s_dot: np.ndarray
    v_t: np.ndarray


class BacksteppingController:
    """SPEC S9 reference controller for :class:`DynamicUnicycle` or :class:`AUV3DOF` fleets.

    Args:
        scenario: the task (its vehicle model, k1 and observation layout).
        gains: S5 gains and k_r.
    """

    def __init__(self, scenario: Scenario, gains: BacksteppingGains | None = None) -> None:
        self.scenario = check("scenario", scenario, Instance((Scenario,)))
        model = scenario.vehicle
        if not isinstance(model, DynamicUnicycle | AUV3DOF):
            raise ValueError(f"BacksteppingController needs a dynamic_unicycle or auv3dof "
                             f"scenario, got vehicle = {model!r} (use LyapunovController)")
        self.model = model
        self.gains = gains if gains is not None else BacksteppingGains()
        self.names = observation_names(scenario)
        self.k1 = scenario.k1

    # ------------------------------------------------------------------ state
    def loop_state(self, o: Obs) -> LoopState:
        """The loop state from a named observation (flow-frame fields, S9)."""
        assert o.r is not None
        if isinstance(self.model, AUV3DOF):
            assert o.beta is not None and o.sway is not None
            u, sway = o.v * np.cos(o.beta), o.sway
        else:
            u, sway = o.v, np.zeros_like(o.v)
        return LoopState(o.s_e, o.y_e, o.psi_e, u, sway, o.r, o.kappa, o.dkappa, o.v_d,
                         o.v_d_dot)

    def reference(self, z: LoopState) -> Reference:
        """a_c, u'_c, v', beta' and r_c at loop state ``z``."""
        g = self.gains.s5
        auv = isinstance(self.model, AUV3DOF)
        v_t = np.hypot(z.u, z.sway) if auv else z.u  # the unicycle's speed keeps its sign
        s_dot = target_speed(z.s_e, v_t, np.cos(z.psi_e), self.k1)
        zero = np.zeros_like(v_t)
        o = Obs(z.s_e, z.y_e, z.psi_e, zero, v_t, z.kappa, z.dkappa, s_dot, z.v_d, z.v_d_dot)
        a_c = s5_accel(o, g)
        r_w = s5_yaw_rate(o, g)
        if isinstance(self.model, AUV3DOF):
            sway_dot = self.model.sway_rate(z.u, z.sway, z.r)
            u = np.maximum(z.u, SURGE_FLOOR)
            u_dot = (v_t * a_c - z.sway * sway_dot) / u
            vt2 = np.maximum(v_t * v_t, SURGE_FLOOR**2)
            beta_dot = (z.u * sway_dot - z.sway * u_dot) / vt2
        else:
            sway_dot, u_dot, beta_dot = zero, a_c, zero
        return Reference(a_c, u_dot, sway_dot, beta_dot, r_w - beta_dot, s_dot, v_t)

    def flow(self, z: LoopState, ref: Reference, r_dot: np.ndarray | float) -> LoopState:
        """z' along the closed loop, with yaw acceleration ``r_dot``."""
        course_rate = z.r + ref.beta_dot
        s_e_dot, y_e_dot, psi_e_dot = error_rates(z.s_e, z.y_e, z.psi_e, ref.v_t, course_rate,
                                                  z.kappa, ref.s_dot)
        zero = np.zeros_like(z.s_e)
        return LoopState(s_e_dot, y_e_dot, psi_e_dot, ref.u_dot, ref.sway_dot,
                         zero + r_dot, z.dkappa * ref.s_dot, zero, z.v_d_dot, zero)

    def _r_c_along(self, z: LoopState, dz: LoopState) -> np.ndarray:
        """Directional derivative of r_c at z along dz (central difference)."""
        h = DIFF_STEP
        plus = LoopState(*(a + h * b for a, b in zip(z, dz, strict=True)))
        minus = LoopState(*(a - h * b for a, b in zip(z, dz, strict=True)))
        return (self.reference(plus).r_c - self.reference(minus).r_c) / (2.0 * h)

    # ------------------------------------------------------------------ law
    def command_state(self, z: LoopState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force [N], torque [N m], yaw acceleration r' [rad/s^2]) at loop state z."""
        g = self.gains
        ref = self.reference(z)
        d0 = self._r_c_along(z, self.flow(z, ref, 0.0))
        zero = np.zeros_like(z.s_e)
        e_r = LoopState(*(zero,) * 5, zero + 1.0, *(zero,) * 4)
        d1 = self._r_c_along(z, e_r)
        v_t = ref.v_t
        delta = approach_angle(z.y_e, v_t, g.s5.theta_a, g.s5.k_delta)
        z_r = z.r - ref.r_c
        r_dot = (d0 - g.k_r * z_r - (z.psi_e - delta) / g.s5.gamma) / (1.0 - d1)
        m = self.model
        if isinstance(m, AUV3DOF):
            d_u, _, d_r = m.damping(z.u, z.sway, z.r)
            force = m.m_u * ref.u_dot - m.m_v * z.sway * z.r + d_u
            torque = m.m_r * r_dot - (m.m_u - m.m_v) * z.u * z.sway + d_r
        else:
            force = m.mass * ref.a_c + m.d_v * z.u
            torque = m.inertia * r_dot + m.d_r * z.r
        return force, torque, r_dot

    def command(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Physical command (F [N], N [N m]) for observations (..., D) of the scenario."""
        force, torque, _ = self.command_state(self.loop_state(unpack(observation, self.names)))
        return force, torque

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Policy interface: normalised actions (..., 2) in [-1, 1] (float32)."""
        force, torque = self.command(observation)
        return normalised_action(force, torque, self.model.input_bounds()), state


class NaiveYawRateController(BacksteppingController):
    """The failure S9 fixes: the kinematic law applied as if the vehicle were a unicycle.

    S5 runs on the body heading error psi - theta and the surge speed u (what a
    unicycle controller would use), its yaw rate is tracked by a proportional map
    Gamma = m_r k_r (r_S5 - r) + d_r(r) with no feed-forward of r', no Munk or
    sideslip compensation, and F = m_u a + d_u(u).
    """

    def command_state(self, z: LoopState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g = self.gains
        m = self.model
        beta = np.arctan2(z.sway, z.u)
        psi_body = z.psi_e - beta
        s_dot = target_speed(z.s_e, z.u, np.cos(psi_body), self.k1)
        o = Obs(z.s_e, z.y_e, psi_body, np.zeros_like(z.u), z.u, z.kappa, z.dkappa, s_dot,
                z.v_d, z.v_d_dot)
        a, r_cmd = s5_accel(o, g.s5), s5_yaw_rate(o, g.s5)
        r_dot = g.k_r * (r_cmd - z.r)
        if isinstance(m, AUV3DOF):
            d_u, _, d_r = m.damping(z.u, z.sway, z.r)
            return m.m_u * a + d_u, m.m_r * r_dot + d_r, r_dot
        return m.mass * a + m.d_v * z.u, m.inertia * r_dot + m.d_r * z.r, r_dot


