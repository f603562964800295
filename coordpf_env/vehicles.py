"""Vehicle models of a fleet (SPEC S9): the one home of each model's equations of motion.

A :class:`~coordpf_env.scenario.Scenario` picks one model for all its vehicles:

* :class:`Kinematic` (S1, the default): commands are acceleration a and yaw rate r.
* :class:`DynamicUnicycle` (paper eq. 2 with linear damping): states v and r, inputs
  force F and torque N, ``v' = (F - d_v v)/m``, ``r' = (N - d_r r)/I``.
* :class:`AUV3DOF`: an underactuated 3-DOF underwater vehicle (paper eqs. 3-5) in the
  standard manoeuvring form with diagonal added mass (e.g. Fossen 2021), with surge u,
  sway v, yaw rate r and no sway input:

      m_u u' - m_v v r + d_u(u) = F
      m_v v' + m_u u r + d_v(v) = 0
      m_r r' - (m_u - m_v) u v + d_r(r) = Gamma

  m_u = m - X_udot, m_v = m - Y_vdot, m_r = I_z - N_rdot; d_k(x) = d_k1 x + d_k2 |x| x.
  (m_u - m_v) u v is the Munk moment (destabilising for a slender body, m_v > m_u).
  The paper's eq. 4 is garbled ("m_ur = m_Y - r", sway damping in the yaw row): the
  form above is SPEC S9's.

The state rows after the kinematic five (x, y, psi, v, sigma; see
:mod:`coordpf_env.core`) are each model's :attr:`~VehicleModel.extra_rows`; ``v``
is the surge (forward) speed. The normalised action (-1..1)^2 is scaled by
:meth:`~VehicleModel.input_bounds`. Currents (S8a) act on the relative velocity:
the ground velocity is R(psi) [u, v] + w, and these equations hold for [u, v] relative
to the water.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from coordpf_env import validate as V
from coordpf_env.arraytypes import FloatArray
from coordpf_env.jit import equation
from coordpf_env.validate import Number, spec, validate_fields

__all__ = [
    "AUV3DOF",
    "RK4_STEP_MAX",
    "DynamicUnicycle",
    "Kinematic",
    "MotionBounds",
    "Stiffness",
    "VEHICLE_NAMES",
    "VehicleModel",
    "as_vehicle",
]

#: Largest mass [kg], inertia [kg m^2], damping coefficient and input bound accepted.
PHYSICAL_MAX = 1e6
#: each model's code in the compiled step (:func:`model_rates` dispatches on it)
KINEMATIC_MODEL, UNICYCLE_MODEL, AUV_MODEL = 0, 1, 2
#: Largest motion bound (speed [m/s], yaw rate [rad/s]) a dynamic model may have
MOTION_MAX = 1e6


def _positive(unit: str) -> Any:
    return spec(Number(0.0, PHYSICAL_MAX, lo_open=True, unit=unit))


def _nonneg(unit: str) -> Any:
    return spec(Number(0.0, PHYSICAL_MAX, unit=unit))


def _added_mass(unit: str) -> Any:  # hydrodynamic derivatives X_udot, Y_vdot, N_rdot <= 0
    return spec(Number(-PHYSICAL_MAX, 0.0, unit=unit))


class MotionBounds(NamedTuple):
    """Bounds on a dynamic model's velocities that hold for every input history within
    the input bounds, from a start at rest in sway and yaw with |u| <= the start speed
    (S9). Each ``*_rate`` bounds that velocity's time derivative inside the box."""

    speed: float  # |u| [m/s]
    sway: float  # |v| [m/s] (0 for the unicycle)
    yaw_rate: float  # |r| [rad/s]
    speed_rate: float  # |u'| [m/s^2]
    sway_rate: float  # |v'| [m/s^2]
    yaw_accel: float  # |r'| [rad/s^2]


#: RK4 is stable on x' = -lambda x for lambda h < 2.785, and on every eigenvalue of the
#: closed left half-disc |lambda| h <= 2.5 (|R(z)| <= 0.87 there): the rule of the
#: model's velocity dynamics, as Scenario.K1_STEP_MAX is the target law's
RK4_STEP_MAX = 2.5


class Stiffness(NamedTuple):
    """The fastest rate of a model's velocity dynamics and what sets it (S9).

    ``rate`` [1/s] bounds the spectral radius of the Jacobian of the velocity rates
    everywhere inside the motion bounds: it is the Perron root of the entrywise bound of
    |Jacobian| over the box (rho(J) <= rho(|J|) <= rho(M), Perron-Frobenius). ``term``
    is the largest entry of M (its formula), ``term_rate`` its value, ``fields`` the
    model fields in it (the input bounds too: they set the box); ``speed_fields`` and
    ``yaw_fields`` set the surge and the yaw-rate bounds."""

    rate: float
    term: str
    term_rate: float
    fields: tuple[str, ...]
    speed_fields: tuple[str, ...]
    yaw_fields: tuple[str, ...]


def _fields(model: Any, names: tuple[str, ...]) -> str:
    return ", ".join(f"{type(model).__name__}.{n} = {getattr(model, n)!r}" for n in names)


def _culprit(model: Any, names: tuple[str, ...]) -> str | None:
    """Of ``names``, the field furthest (in log ratio) from the model's default (None
    when every one is at its default)."""
    defaults: dict[str, float] = {f.name: float(f.default)  # type: ignore[arg-type]
                                  for f in dataclasses.fields(model)}

    def departure(name: str) -> float:
        value, default = abs(getattr(model, name)), abs(defaults[name])
        if value == default:
            return 0.0
        if value == 0.0 or default == 0.0:
            return math.inf
        return abs(math.log(value / default))

    name = max(names, key=departure)
    return name if departure(name) > 0.0 else None


def _perron(m: list[list[float]]) -> float:
    """Spectral radius of a nonnegative matrix (its Perron root)."""
    return float(np.max(np.abs(np.linalg.eigvals(np.array(m, dtype=np.float64)))))


class VehicleModel:
    """Base of the models: the rows they add and the scale of their inputs."""

    #: name accepted by ``Scenario(vehicle=...)``
    name: ClassVar[str] = ""
    #: state rows after sigma, in order (names of :mod:`coordpf_env.core` rows)
    extra_rows: ClassVar[tuple[str, ...]] = ()
    #: optional observation fields the model's controller needs (S9)
    obs_fields: ClassVar[tuple[str, ...]] = ()
    #: the model's code in the compiled step (:func:`model_rates`)
    code: ClassVar[int] = KINEMATIC_MODEL
    #: the parameters the compiled step reads (attributes, in :func:`model_rates`' order)
    kernel_fields: ClassVar[tuple[str, ...]] = ()

    def input_bounds(self) -> tuple[float, float]:  # pragma: no cover - abstract
        """Physical magnitude of the two normalised action components."""
        raise NotImplementedError

    def kernel_params(self) -> list[float]:
        """The values of :attr:`kernel_fields`: the model's parameters in the compiled step."""
        return [float(getattr(self, name)) for name in self.kernel_fields]

    def top_speed(self) -> float:
        """Steady forward speed at full forward input (inf for the kinematic model) [m/s]."""
        return math.inf

    def motion_bounds(self, start_speed: float) -> MotionBounds:  # pragma: no cover
        """Velocity bounds under any admissible input from |u(0)| <= ``start_speed`` [m/s]
        (a dynamic model's; the kinematic one is bounded by ``Scenario.limits``)."""
        raise NotImplementedError

    def stiffness(self, start_speed: float) -> Stiffness | None:
        """The fastest rate of the model's velocity dynamics inside its motion bounds
        (None: the kinematic model has none); see :class:`Stiffness`."""
        return None

    def check_integrable(self, start_speed: float, dt: float, substeps: int) -> None:
        """Raise ValueError unless RK4 at the sub-step h = dt / substeps can carry the model
        (S9): ``rate h <= RK4_STEP_MAX`` for the fastest rate of :meth:`stiffness`, and
        motion bounds of at most :data:`MOTION_MAX` (so the state, its products and the
        float32 observation boxes stay finite; unsaturated idealisations fit below it)."""
        stiff = self.stiffness(start_speed)
        if stiff is None:
            return
        cls = type(self).__name__
        b = self.motion_bounds(start_speed)
        for bound, what, fields in ((b.speed, "surge speed [m/s]", stiff.speed_fields),
                                    (b.sway, "sway speed [m/s]", stiff.speed_fields),
                                    (b.yaw_rate, "yaw rate [rad/s]", stiff.yaw_fields)):
            if not bound <= MOTION_MAX:  # NaN too
                name = _culprit(self, fields) or fields[0]
                raise V.fail(f"{cls}.{name}", getattr(self, name),
                             f"gives a {what} bound of {bound:.4g} (motion_bounds), beyond "
                             f"the largest {MOTION_MAX:g} a scenario carries; set by "
                             f"{_fields(self, fields)}")
        h = dt / substeps
        if not stiff.rate * h <= RK4_STEP_MAX:
            need = math.ceil(stiff.rate * dt / RK4_STEP_MAX)
            hint = (f"raise Scenario.substeps to {need} or more" if need <= V.SUBSTEPS_MAX
                    else "choose a slower vehicle")
            culprit = _culprit(self, stiff.fields)  # None: the model's defaults: the step
            where, value = ((f"{cls}.{culprit}", getattr(self, culprit)) if culprit
                            else ("Scenario.dt", dt))
            raise V.fail(where, value,
                         f"makes {cls}'s velocity dynamics too fast for RK4 at the sub-step "
                         f"h = dt / substeps = {h:g} s: their fastest rate inside the motion "
                         f"bounds is {stiff.rate:.4g} 1/s (largest term {stiff.term} = "
                         f"{stiff.term_rate:.4g} 1/s, with {_fields(self, stiff.fields)}) and "
                         f"rate * h must be <= {RK4_STEP_MAX} (it is {stiff.rate * h:.4g}); "
                         f"{hint}")


@dataclass(frozen=True)
class Kinematic(VehicleModel):
    """SPEC S1: commands are acceleration and yaw rate, bounded by ``Scenario.limits``."""

    name: ClassVar[str] = "kinematic"

    def input_bounds(self) -> tuple[float, float]:
        raise NotImplementedError("the kinematic model scales by Scenario.limits (a_max, r_max)")


class ForceTorqueModel(VehicleModel):
    """Base of the S9 models driven by a surge force F and a yaw torque N (Gamma), each
    bounded: |F| <= ``force_max`` [N], |N| <= ``torque_max`` [N m]."""

    force_max: float
    torque_max: float

    def __post_init__(self) -> None:
        validate_fields(self)

    def input_bounds(self) -> tuple[float, float]:
        return self.force_max, self.torque_max


@dataclass(frozen=True)
class DynamicUnicycle(ForceTorqueModel):
    """Paper eq. 2 with linear damping (SPEC S9): a wheeled robot driven by force and torque.

    ``v' = (F - d_v v) / m``, ``r' = (N - d_r r) / I``, |F| <= force_max, |N| <= torque_max.
    The paper gives no numbers; the defaults are a small wheeled robot of our choosing
    (10 kg, 0.5 kg m^2), with top speed force_max / d_v = 10 m/s and peak acceleration
    2 m/s^2, peak yaw acceleration 10 rad/s^2.

    Args:
        mass: m [kg]; inertia: I about the vertical axis [kg m^2]; d_v: linear speed
            damping [kg/s]; d_r: linear yaw damping [kg m^2/s] (> 0 each, <= 1e6);
            force_max [N], torque_max [N m]: input bounds (> 0, <= 1e6).
    """

    name: ClassVar[str] = "dynamic_unicycle"
    extra_rows: ClassVar[tuple[str, ...]] = ("r",)
    obs_fields: ClassVar[tuple[str, ...]] = ("r",)
    code: ClassVar[int] = UNICYCLE_MODEL
    kernel_fields: ClassVar[tuple[str, ...]] = ("mass", "inertia", "d_v", "d_r")

    mass: float = field(default=10.0, metadata=_positive("kg"))
    inertia: float = field(default=0.5, metadata=_positive("kg m^2"))
    d_v: float = field(default=2.0, metadata=_positive("kg/s"))
    d_r: float = field(default=0.5, metadata=_positive("kg m^2/s"))
    force_max: float = field(default=20.0, metadata=_positive("N"))
    torque_max: float = field(default=5.0, metadata=_positive("N m"))

    def top_speed(self) -> float:
        return self.force_max / self.d_v

    def motion_bounds(self, start_speed: float) -> MotionBounds:
        """Each of v' = (F - d_v v)/m, r' = (N - d_r r)/I decays towards its input's
        steady value, so |v| <= max(|v(0)|, F_max/d_v) and |r| <= N_max/d_r (r(0) = 0)."""
        speed = max(start_speed, self.top_speed())
        yaw = self.torque_max / self.d_r
        return MotionBounds(speed, 0.0, yaw, (self.force_max + self.d_v * speed) / self.mass,
                            0.0, (self.torque_max + self.d_r * yaw) / self.inertia)

    def stiffness(self, start_speed: float) -> Stiffness:
        """The Jacobian of (v', r') is diag(-d_v / m, -d_r / I) everywhere: the rates are
        the inverse time constants of speed and yaw."""
        terms = [(self.d_v / self.mass, "d_v / mass", ("mass", "d_v")),
                 (self.d_r / self.inertia, "d_r / inertia", ("inertia", "d_r"))]
        rate, term, fields = max(terms, key=lambda t: t[0])
        return Stiffness(rate, term, rate, fields, ("d_v", "force_max"), ("d_r", "torque_max"))

    def rates(self, v: FloatArray, r: FloatArray, force: FloatArray, torque: FloatArray
              ) -> tuple[FloatArray, FloatArray]:
        """S9 / paper eq. 2: (v', r') under force F [N] and torque N [N m]."""
        return unicycle_rates(v, r, force, torque, *self.kernel_params())


@dataclass(frozen=True)
class AUV3DOF(ForceTorqueModel):
    """Underactuated 3-DOF AUV in the standard manoeuvring form (SPEC S9; module docstring).

    Defaults: REMUS 100 from Prestero (2001), "Verification of a six-degree of freedom
    simulation model for the REMUS autonomous underwater vehicle", MIT/WHOI MSc thesis,
    tables of rigid-body and hydrodynamic coefficients (also tabulated in Fossen 2021,
    *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.):

    ========  =============================  ==============================================
    field     value                          source
    ========  =============================  ==============================================
    mass      30.48 kg                       Prestero: W = 299 N
    inertia   3.45 kg m^2                    Prestero: I_zz
    x_udot    -0.93 kg                       Prestero: X_udot
    y_vdot    -35.5 kg                       Prestero: Y_vdot
    n_rdot    -4.88 kg m^2/rad               Prestero: N_rdot
    d_u1      0 kg/s                         Prestero has no linear surge drag
    d_u2      1.62 kg/m                      Prestero: -X_u|u|
    d_v1      42.9 kg/s                      -Y_uv u0 = 28.6 kg/m * 1.5 m/s (lift, at u0)
    d_v2      1310 kg/m                      Prestero: -Y_v|v|
    d_r1      3.0 kg m^2/s                   -N_ur u0 = 2.0 kg m/rad * 1.5 m/s (at u0)
    d_r2      94.0 kg m^2/rad^2              Prestero: -N_r|r|
    ========  =============================  ==============================================

    Simplifications (stated, not hidden): the horizontal plane only; off-diagonal added
    mass (Y_rdot = N_vdot = 1.93) and the cross-flow terms Y_r|r|, N_v|v|, Y_ur, and
    the lift part of N_uv are dropped; the speed-dependent lift terms Y_uv u v and
    N_ur u r enter as linear damping at the cruise speed u0 = 1.5 m/s; the Munk moment
    keeps its full added-mass coefficient (m_u - m_v) = X_udot - Y_vdot (Prestero
    lumps it into N_uv with the fin lift, so this vehicle is less directionally stable
    than REMUS). REMUS steers with fins; as in the paper's fig. 1(b) we give it two
    stern thrusters instead, used in common mode (surge force) and differential mode
    (yaw torque), with independent bounds: force_max = 10 N (top speed
    sqrt(10 / 1.62) = 2.48 m/s, REMUS 100's 2.5 m/s) and torque_max = 3 N m (about
    the rudder's moment at cruise, |N_uu_delta_r| u0^2 delta = 6.15 * 1.5^2 * 0.22 rad).
    Prestero's propeller thrust X_prop = 3.86 N balances the axial drag at
    u = sqrt(3.86 / 1.62) = 1.54 m/s, its cruise (tests/test_vehicles.py).

    Args:
        mass [kg], inertia [kg m^2]: > 0. x_udot [kg], y_vdot [kg], n_rdot [kg m^2]:
            added-mass derivatives, <= 0. d_u1, d_v1 [kg/s], d_r1 [kg m^2/s] linear and
            d_u2, d_v2 [kg/m], d_r2 [kg m^2] quadratic damping, >= 0, with d_k1 + d_k2 > 0
            in every axis. force_max [N], torque_max [N m]: input bounds, > 0.
    """

    name: ClassVar[str] = "auv3dof"
    extra_rows: ClassVar[tuple[str, ...]] = ("r", "sway")
    obs_fields: ClassVar[tuple[str, ...]] = ("r", "sway", "beta")
    code: ClassVar[int] = AUV_MODEL
    kernel_fields: ClassVar[tuple[str, ...]] = ("m_u", "m_v", "m_r", "d_u1", "d_u2", "d_v1",
                                                "d_v2", "d_r1", "d_r2")

    mass: float = field(default=30.48, metadata=_positive("kg"))
    inertia: float = field(default=3.45, metadata=_positive("kg m^2"))
    x_udot: float = field(default=-0.93, metadata=_added_mass("kg"))
    y_vdot: float = field(default=-35.5, metadata=_added_mass("kg"))
    n_rdot: float = field(default=-4.88, metadata=_added_mass("kg m^2"))
    d_u1: float = field(default=0.0, metadata=_nonneg("kg/s"))
    d_u2: float = field(default=1.62, metadata=_nonneg("kg/m"))
    d_v1: float = field(default=42.9, metadata=_nonneg("kg/s"))
    d_v2: float = field(default=1310.0, metadata=_nonneg("kg/m"))
    d_r1: float = field(default=3.0, metadata=_nonneg("kg m^2/s"))
    d_r2: float = field(default=94.0, metadata=_nonneg("kg m^2"))
    force_max: float = field(default=10.0, metadata=_positive("N"))
    torque_max: float = field(default=3.0, metadata=_positive("N m"))

    def __post_init__(self) -> None:
        super().__post_init__()
        for axis in ("u", "v", "r"):
            lin, quad = getattr(self, f"d_{axis}1"), getattr(self, f"d_{axis}2")
            if lin + quad <= 0.0:
                raise V.fail(f"AUV3DOF.d_{axis}1", lin,
                             f"d_{axis}1 + d_{axis}2 must be > 0 (an undamped axis has no "
                             f"steady state); d_{axis}2 = {quad}")

    @property
    def m_u(self) -> float:
        """Surge mass m - X_udot [kg]."""
        return self.mass - self.x_udot

    @property
    def m_v(self) -> float:
        """Sway mass m - Y_vdot [kg]."""
        return self.mass - self.y_vdot

    @property
    def m_r(self) -> float:
        """Yaw inertia I_z - N_rdot [kg m^2]."""
        return self.inertia - self.n_rdot

    def top_speed(self) -> float:
        """Straight-line steady surge speed at F = force_max: d_u(u) = F solved for u."""
        return _steady(self.d_u1, self.d_u2, self.force_max)

    def motion_bounds(self, start_speed: float) -> MotionBounds:
        """Bounds from the kinetic energy T = (m_u u^2 + m_v v^2 + m_r r^2)/2, tightened by
        comparison on each axis (docs/maths.md, "S9 Vehicle models").

        The Coriolis/Munk terms do no work (they cancel in T'), so T' = u F + r Gamma -
        (u d_u(u) + v d_v(v) + r d_r(r)). T can grow only inside the set D where the
        inputs' power beats the damping; in D each axis is boxed (|u| <= U_D with
        u d_u(u) - |u| F_max <= G_r, the largest surplus r (Gamma_max - d_r(r)) of the yaw
        axis, and so on), so T <= T_max = max(T(0), T(U_D, V_D, R_D)) for all time and
        |u| <= sqrt(2 T_max / m_u) etc. Then each axis alone: a bound on the others bounds
        its forcing (sway: m_u |u r|; yaw: Gamma_max + |m_u - m_v| |u v|; surge: F_max +
        m_v |v r|), and its velocity cannot pass the damping's balance with that forcing;
        iterated to a fixed point. Every bound holds for the continuous dynamics.
        """
        f, g = self.force_max, self.torque_max
        d_u, d_v, d_r = (self.d_u1, self.d_u2), (self.d_v1, self.d_v2), (self.d_r1, self.d_r2)
        surplus_u, surplus_r = _max_surplus(*d_u, f), _max_surplus(*d_r, g)
        box_u = _power_balance(*d_u, f, surplus_r)
        box_v = _power_balance(*d_v, 0.0, surplus_u + surplus_r)
        box_r = _power_balance(*d_r, g, surplus_u)
        energy = max(self.m_u * start_speed**2,
                     self.m_u * box_u**2 + self.m_v * box_v**2 + self.m_r * box_r**2)
        u, v, r = (math.sqrt(energy / m) for m in (self.m_u, self.m_v, self.m_r))
        munk = abs(self.m_u - self.m_v)
        for _ in range(100):
            new = (min(u, max(start_speed, _steady(*d_u, f + self.m_v * v * r))),
                   min(v, _steady(*d_v, self.m_u * u * r)),
                   min(r, _steady(*d_r, g + munk * u * v)))
            if new == (u, v, r):
                break
            u, v, r = new
        return MotionBounds(
            u, v, r,
            (f + self.m_v * v * r + d_u[0] * u + d_u[1] * u * u) / self.m_u,
            (self.m_u * u * r + d_v[0] * v + d_v[1] * v * v) / self.m_v,
            (g + munk * u * v + d_r[0] * r + d_r[1] * r * r) / self.m_r)

    def stiffness(self, start_speed: float) -> Stiffness:
        """Entrywise bounds of |d(u', v', r') / d(u, v, r)| over the motion-bounds box
        (|u| <= U, |v| <= V, |r| <= R): damping slopes d_k1 + 2 d_k2 |x| on the diagonal,
        the Coriolis and Munk couplings (m_v r, m_v v; m_u r, m_u u; |m_u - m_v| v,
        |m_u - m_v| u) off it, each over its axis' mass."""
        b = self.motion_bounds(start_speed)
        big_u, big_v, big_r = b.speed, b.sway, b.yaw_rate
        mu, mv, mr, munk = self.m_u, self.m_v, self.m_r, abs(self.m_u - self.m_v)
        su, sv, sr = ("mass", "x_udot"), ("mass", "y_vdot"), ("inertia", "n_rdot")
        bu, br = ("force_max",), ("torque_max",)  # they set the box: U, R (and V)
        terms: list[list[tuple[float, str, tuple[str, ...]]]] = [
            [((self.d_u1 + 2 * self.d_u2 * big_u) / mu, "(d_u1 + 2 d_u2 |u|) / m_u",
              (*su, "d_u1", "d_u2", *bu)),
             (mv * big_r / mu, "m_v |r| / m_u", (*su, "y_vdot", *br)),
             (mv * big_v / mu, "m_v |v| / m_u", (*su, "y_vdot", *bu, *br))],
            [(mu * big_r / mv, "m_u |r| / m_v", (*sv, "x_udot", *br)),
             ((self.d_v1 + 2 * self.d_v2 * big_v) / mv, "(d_v1 + 2 d_v2 |v|) / m_v",
              (*sv, "d_v1", "d_v2", *bu, *br)),
             (mu * big_u / mv, "m_u |u| / m_v", (*sv, "x_udot", *bu))],
            [(munk * big_v / mr, "|m_u - m_v| |v| / m_r", (*sr, "x_udot", "y_vdot", *bu, *br)),
             (munk * big_u / mr, "|m_u - m_v| |u| / m_r", (*sr, "x_udot", "y_vdot", *bu)),
             ((self.d_r1 + 2 * self.d_r2 * big_r) / mr, "(d_r1 + 2 d_r2 |r|) / m_r",
              (*sr, "d_r1", "d_r2", *br))]]
        rate = _perron([[t[0] for t in row] for row in terms])
        top = max((t for row in terms for t in row), key=lambda t: t[0])
        return Stiffness(rate, top[1], top[0], top[2], ("d_u2", "d_u1", "force_max"),
                         ("d_r2", "d_r1", "torque_max"))

    def damping(self, u: FloatArray, v: FloatArray, r: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(d_u(u), d_v(v), d_r(r)): linear plus quadratic damping [N, N, N m]."""
        return (damping(u, self.d_u1, self.d_u2), damping(v, self.d_v1, self.d_v2),
                damping(r, self.d_r1, self.d_r2))

    def sway_rate(self, u: FloatArray, v: FloatArray, r: FloatArray) -> FloatArray:
        """v' from the unactuated sway equation: -(m_u u r + d_v(v)) / m_v [m/s^2]."""
        return sway_rate(u, v, r, self.m_u, self.m_v, self.d_v1, self.d_v2)

    def rates(self, u: FloatArray, v: FloatArray, r: FloatArray, force: FloatArray,
              torque: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """S9: (u', v', r') under surge force F [N] and yaw torque Gamma [N m]."""
        return auv_rates(u, v, r, force, torque, *self.kernel_params())


# The model equations as functions of numbers or arrays: the one home of S9's rates,
# called by the models' methods and compiled into the fused step (coordpf_env.step_kernel).
@equation
def unicycle_rates(v: FloatArray, r: FloatArray, force: FloatArray, torque: FloatArray,
                   mass: float, inertia: float, d_v: float, d_r: float
                   ) -> tuple[FloatArray, FloatArray]:
    """S9 / paper eq. 2: (v', r') = ((F - d_v v) / m, (N - d_r r) / I)."""
    return (force - d_v * v) / mass, (torque - d_r * r) / inertia


@equation
def damping(x: FloatArray, lin: float, quad: float) -> FloatArray:
    """Linear plus quadratic damping lin x + quad |x| x."""
    return lin * x + quad * np.abs(x) * x


@equation
def sway_rate(u: FloatArray, v: FloatArray, r: FloatArray, m_u: float, m_v: float,
              d_v1: float, d_v2: float) -> FloatArray:
    """S9: the unactuated sway equation v' = -(m_u u r + d_v(v)) / m_v."""
    return -(m_u * u * r + d_v1 * v + d_v2 * np.abs(v) * v) / m_v


@equation
def auv_rates(u: FloatArray, v: FloatArray, r: FloatArray, force: FloatArray,
              torque: FloatArray, m_u: float, m_v: float, m_r: float, d_u1: float,
              d_u2: float, d_v1: float, d_v2: float, d_r1: float, d_r2: float
              ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """S9: (u', v', r') of the 3-DOF manoeuvring model (:class:`AUV3DOF`)."""
    u_dot = (force + m_v * v * r - damping(u, d_u1, d_u2)) / m_u
    r_dot = (torque + (m_u - m_v) * u * v - damping(r, d_r1, d_r2)) / m_r
    return u_dot, sway_rate(u, v, r, m_u, m_v, d_v1, d_v2), r_dot


@equation
def model_rates(code: int, u: FloatArray, v: FloatArray, r: FloatArray, force: FloatArray,
                torque: FloatArray, params: np.ndarray, at: int
                ) -> tuple[FloatArray, FloatArray | float, FloatArray]:
    """S9: (u', v', r') of the dynamic model ``code`` (:attr:`VehicleModel.code`) whose
    :meth:`~VehicleModel.kernel_params` are ``params[at:]``; v' = 0 for a model without
    a sway row. The compiled step's one dispatch on the model."""
    p = params
    if code == AUV_MODEL:
        return auv_rates(u, v, r, force, torque, p[at], p[at + 1], p[at + 2], p[at + 3],
                         p[at + 4], p[at + 5], p[at + 6], p[at + 7], p[at + 8])
    u_dot, r_dot = unicycle_rates(u, r, force, torque, p[at], p[at + 1], p[at + 2], p[at + 3])
    return u_dot, 0.0, r_dot


def _steady(lin: float, quad: float, force: float) -> float:
    """Positive root of quad x^2 + lin x = force."""
    if quad == 0.0:
        return force / lin
    return (-lin + math.sqrt(lin * lin + 4.0 * quad * force)) / (2.0 * quad)


def _max_surplus(lin: float, quad: float, force: float) -> float:
    """max over x >= 0 of x (force - lin x - quad x^2): the most power an input of
    magnitude ``force`` can put into one axis beyond its damping."""
    if quad == 0.0:
        return force * force / (4.0 * lin)
    x = (-lin + math.sqrt(lin * lin + 3.0 * quad * force)) / (3.0 * quad)
    return x * (force - lin * x - quad * x * x)


def _power_balance(lin: float, quad: float, force: float, surplus: float) -> float:
    """Largest x >= 0 with x (lin x + quad x^2 - force) <= surplus (bisection)."""
    def excess(x: float) -> float:
        return x * (lin * x + quad * x * x - force) - surplus

    hi = max(1.0, _steady(lin, quad, force))
    while excess(hi) <= 0.0:
        hi *= 2.0
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if excess(mid) <= 0.0:
            lo = mid
        else:
            hi = mid
    return hi


#: the models by name (``Scenario(vehicle=...)`` accepts each name: default parameters)
MODELS: dict[str, type[VehicleModel]] = {
    m.name: m for m in (Kinematic, DynamicUnicycle, AUV3DOF)}
#: Names accepted by ``Scenario(vehicle=...)`` (each model with its default parameters).
VEHICLE_NAMES: tuple[str, ...] = tuple(MODELS)
#: Spec of ``Scenario.vehicle``: a model instance or one of the names.
VEHICLE_SPEC = V.AnyOf((V.Instance(tuple(MODELS.values())), V.Choice(VEHICLE_NAMES)))


def as_vehicle(value: VehicleModel | str) -> VehicleModel:
    """A model instance from an instance or a name (default parameters)."""
    if isinstance(value, VehicleModel):
        return value
    return MODELS[value]()
