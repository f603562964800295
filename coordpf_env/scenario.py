"""Scenario configuration: frozen, validated dataclasses and the named presets.

A :class:`Scenario` fixes everything about one coordinated-path-following task: the
baseline path, the formation offsets (SPEC S3), the vehicle limits (S1), the target
law and coordination constants (S2 k1, S4 v_1^d and k_v), the initial conditions,
the integration step, the horizon, the termination corridor and the reward weights.
Vary one with :func:`dataclasses.replace` (validation runs again); log one with
:func:`scenario_dict`. Invalid values raise ``ValueError`` naming the field, the value
and what is allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from coordpf_env import validate as V
from coordpf_env.conditions import (
    Actuation,
    Conditions,
    ConstantCurrent,
    GaussMarkovCurrent,
    Link,
    Sensing,
    ShearCurrent,
)
from coordpf_env.graphs import Coordination
from coordpf_env.offset import OffsetPath, check_offset, min_stretch
from coordpf_env.paths import (
    Circle,
    Composite,
    Lemniscate,
    Line,
    Path,
    Sinusoid,
    WaypointSpline,
    clothoid_transitions,
    racetrack,
)
from coordpf_env.reward_v1 import RewardV1
from coordpf_env.speed import SineSpeed, SpeedProfile, as_profile
from coordpf_env.validate import (
    AnyOf,
    Instance,
    Integer,
    Interval,
    Number,
    Optional,
    Points,
    Text,
    Vector,
    spec,
    validate_fields,
)
from coordpf_env.vehicles import (
    AUV3DOF,
    VEHICLE_NAMES,
    VEHICLE_SPEC,
    DynamicUnicycle,
    Kinematic,
    VehicleModel,
    as_vehicle,
)

Range = tuple[float, float]

_POSITIVE_GAIN = Number(0.0, V.GAIN_MAX, lo_open=True)
_SPREAD = Interval(Number(-V.OFFSET_MAX, V.OFFSET_MAX, unit="m"))
#: RK4 on the S2 target law s_e' = -k1 s_e + ...: stable for k1 h < 2.78; we keep 2.5.
K1_STEP_MAX = 2.5


@dataclass(frozen=True)
class VehicleLimits:
    """S1 actuator and speed limits: |a| <= a_max [m/s^2], |r| <= r_max [rad/s], 0 <= v <= v_max.

    Each is > 0 and at most the maxima of :mod:`coordpf_env.validate`
    (1e3 m/s^2, 1e3 rad/s, 1e3 m/s).
    """

    a_max: float = field(default=1.0, metadata=spec(
        Number(0.0, V.ACCEL_MAX, lo_open=True, unit="m/s^2")))
    r_max: float = field(default=1.0, metadata=spec(
        Number(0.0, V.YAW_RATE_MAX, lo_open=True, unit="rad/s")))
    v_max: float = field(default=2.0, metadata=spec(
        Number(0.0, V.SPEED_MAX, lo_open=True, unit="m/s")))

    def __post_init__(self) -> None:
        validate_fields(self)


@dataclass(frozen=True)
class FixedStart:
    """Explicit initial poses; each target starts at its vehicle's orthogonal projection.

    Args:
        positions: (x, y) per vehicle [m], |x|, |y| <= 1e6; headings [rad], |.| <= 1e3;
            speeds [m/s] (in [0, v_max], checked by the Scenario).
    """

    positions: tuple[tuple[float, float], ...] = field(metadata=spec(
        Points(min_len=1, max_len=V.VEHICLES_MAX)))
    headings: tuple[float, ...] = field(metadata=spec(
        Vector(Number(-V.ANGLE_MAX, V.ANGLE_MAX, unit="rad"), 1, V.VEHICLES_MAX)))
    speeds: tuple[float, ...] = field(metadata=spec(
        Vector(Number(0.0, V.SPEED_MAX, unit="m/s"), 1, V.VEHICLES_MAX)))

    def __post_init__(self) -> None:
        validate_fields(self)
        n = len(self.positions)
        for name in ("headings", "speeds"):
            value = getattr(self, name)
            if len(value) != n:
                raise V.fail(f"FixedStart.{name}", value,
                             f"must have one entry per vehicle: {n}, as FixedStart.positions = "
                             f"{V.show(self.positions)}")


@dataclass(frozen=True)
class RandomStart:
    """Seeded initial conditions, drawn per vehicle relative to its own path.

    The leader's target starts at a baseline arc length drawn from ``sigma0`` [m];
    follower i's target at its formation slot sigma_1 + b_i plus a draw from
    ``along`` [m] (wide ranges put vehicles out of order). Each vehicle then starts at
    cross-track offset ``cross`` [m] from its target (so the target is its orthogonal
    projection), heading error ``heading`` [rad] and speed ``speed`` [m/s].

    Each is a (low, high) pair: ``sigma0`` within +-1e6 m (float64 precision of the
    arc length), ``along`` and ``cross`` within +-1e4 m, ``heading`` within
    [-pi, pi], ``speed`` within [0, 1000] m/s (and <= v_max, checked by the Scenario).
    """

    sigma0: Range = field(default=(0.0, 0.0), metadata=spec(
        Interval(Number(-V.COORD_MAX, V.COORD_MAX, unit="m"))))
    along: Range = field(default=(-2.0, 2.0), metadata=spec(_SPREAD))
    cross: Range = field(default=(-3.0, 3.0), metadata=spec(_SPREAD))
    heading: Range = field(default=(-0.5, 0.5), metadata=spec(
        Interval(Number(-math.pi, math.pi, unit="rad"))))
    speed: Range = field(default=(0.1, 0.5), metadata=spec(
        Interval(Number(0.0, V.SPEED_MAX, unit="m/s"))))

    def __post_init__(self) -> None:
        validate_fields(self)


_WEIGHT = spec(Number(0.0, V.WEIGHT_MAX))


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the dense per-agent reward (see :mod:`coordpf_env.reward`).

    Each in [0, 1e6], so that even the termination forfeit (sum of the weights times
    up to 1e7 steps) stays finite.
    """

    cross_track: float = field(default=1.0, metadata=_WEIGHT)
    heading: float = field(default=0.5, metadata=_WEIGHT)
    along_track: float = field(default=0.25, metadata=_WEIGHT)
    coordination: float = field(default=1.0, metadata=_WEIGHT)
    speed: float = field(default=0.25, metadata=_WEIGHT)
    effort: float = field(default=0.05, metadata=_WEIGHT)

    def __post_init__(self) -> None:
        validate_fields(self)


_OFFSETS = Vector(Number(-V.OFFSET_MAX, V.OFFSET_MAX, unit="m"), 1, V.VEHICLES_MAX)


@dataclass(frozen=True)
class Scenario:
    """One coordinated path-following task (see the module docstring).

    Every field is checked at construction against the spec next to it (bounds from
    :mod:`coordpf_env.validate`), then the cross-field rules in ``__post_init__``.

    Args:
        name: label used in logs and file names (a non-empty str).
        path: the baseline path p(sigma), followed by the leader (vehicle 0).
        offsets: lateral offset d_i per vehicle along the baseline's left normal [m],
            |d_i| <= 1e4; ``offsets[0]`` must be 0 (the leader). Its length is the
            fleet size N (1..256).
        along_offsets: along-track slot offsets b_i [m] (beyond-paper extension);
            ``None`` means all zero; ``along_offsets[0]`` must be 0.
        limits: S1 vehicle limits.
        k1: gain of the target law s_dot = k1 s_e + v cos psi_e (S2) [1/s], in
            (0, 1e3], with k1 dt / substeps <= 2.5 (RK4 stability of the target law).
        v1_d: leader's desired speed v_1^d [m/s], in (0, 1000] (below v_max): a number,
            or a :class:`~coordpf_env.speed.SpeedProfile` v_1^d(t) (its rate enters S4).
        k_v: coordination gain of eq. (16) [m/s] in (0, 1e3]; must stay below
            min(1 - d_i kappa) v_1^d (S4).
        start: :class:`FixedStart` or :class:`RandomStart`.
        dt: control period [s] in [1e-4, 10]; the command is held over it.
        substeps: RK4 sub-steps per control period, 1..1000.
        horizon: episode length [s] (truncation), in [dt, 1e6] and at most 1e7 steps.
        corridor: an episode terminates when any vehicle's |s_e| or |y_e| exceeds it
            [m], in (0, 1e4].
        reward: reward weights.
        vehicle: the fleet's vehicle model (SPEC S9): a :class:`Kinematic`,
            :class:`DynamicUnicycle` or :class:`AUV3DOF` instance, or one of the names
            ``"kinematic"`` (default), ``"dynamic_unicycle"``, ``"auv3dof"`` (default
            parameters). A dynamic model's top speed must exceed the largest reference
            speed; ``limits.v_max`` then bounds the start speeds and the references, and
            the boxes follow the model's ``motion_bounds`` (force and damping set its speed).
        conditions: operating conditions (S8: current, sensing, actuation, the sigma_1
            link), a :class:`~coordpf_env.conditions.Conditions`; None (the default) is
            the paper's ideal world.
        coordination: who hears whom and the speed law (S10), a
            :class:`~coordpf_env.graphs.Coordination`; the default is S4's star (every
            follower hears the leader over ``conditions.link``). With its integral term
            (``k_i`` > 0), k_v + zeta_max must stay below min(1 - d kappa) v_1^d and the
            largest reference speed gains zeta_max.
        separation: radius R_sep [m] of a loss of separation (S10, S7: a step where
            two vehicles are closer), in [0, 1e4]; 0 counts none.
        reward_v1: task v1's reward (:class:`~coordpf_env.reward_v1.RewardV1`); None
            (the default) is reward v0 (:mod:`coordpf_env.reward`).
    """

    name: str = field(metadata=spec(Text()))
    path: Path = field(metadata=spec(Instance((Path,))))
    offsets: tuple[float, ...] = field(default=(0.0,), metadata=spec(_OFFSETS))
    along_offsets: tuple[float, ...] | None = field(default=None,
                                                    metadata=spec(Optional(_OFFSETS)))
    limits: VehicleLimits = field(default_factory=VehicleLimits,
                                  metadata=spec(Instance((VehicleLimits,))))
    k1: float = field(default=1.0, metadata=spec(_POSITIVE_GAIN))
    v1_d: float | SpeedProfile = field(default=1.0, metadata=spec(AnyOf((
        Number(0.0, V.SPEED_MAX, lo_open=True, unit="m/s"), Instance((SpeedProfile,))))))
    k_v: float = field(default=0.5, metadata=spec(_POSITIVE_GAIN))
    start: FixedStart | RandomStart = field(default_factory=RandomStart, metadata=spec(
        Instance((FixedStart, RandomStart))))
    dt: float = field(default=0.1, metadata=spec(Number(V.DT_MIN, V.DT_MAX, unit="s")))
    substeps: int = field(default=1, metadata=spec(Integer(1, V.SUBSTEPS_MAX)))
    horizon: float = field(default=100.0, metadata=spec(
        Number(0.0, V.HORIZON_MAX, lo_open=True, unit="s")))
    corridor: float = field(default=30.0, metadata=spec(
        Number(0.0, V.CORRIDOR_MAX, lo_open=True, unit="m")))
    reward: RewardWeights = field(default_factory=RewardWeights,
                                  metadata=spec(Instance((RewardWeights,))))
    vehicle: VehicleModel = field(default_factory=Kinematic, metadata=spec(VEHICLE_SPEC))
    conditions: Conditions | None = field(default=None, metadata=spec(Optional(
        Instance((Conditions,)))))
    coordination: Coordination = field(default_factory=Coordination, metadata=spec(
        Instance((Coordination,))))
    separation: float = field(default=0.0, metadata=spec(Number(0.0, V.OFFSET_MAX, unit="m")))
    reward_v1: RewardV1 | None = field(default=None, metadata=spec(Optional(
        Instance((RewardV1,)))))

    def __post_init__(self) -> None:
        validate_fields(self)
        object.__setattr__(self, "vehicle", as_vehicle(self.vehicle))
        n = self.n_vehicles
        if self.offsets[0] != 0.0:
            raise V.fail("Scenario.offsets[0]", self.offsets[0],
                         "must be 0 (the leader follows the baseline)")
        b = self.along_offsets if self.along_offsets is not None else (0.0,) * n
        if len(b) != n or b[0] != 0.0:
            raise V.fail("Scenario.along_offsets", self.along_offsets,
                         f"must be None or have N = {n} entries with along_offsets[0] = 0")
        object.__setattr__(self, "along_offsets", tuple(b))
        v1_min, v1_max = self.leader_speed.min_speed, self.leader_speed.max_speed
        coord = self.coordination
        coord.check(n)
        # S10: the integral term widens the reference speed by zeta_max either way
        k_ref = self.k_v + (coord.zeta_max if coord.integral else 0.0)
        what = "k_v + zeta_max" if coord.integral else "k_v"
        if n > 1 and not coord.leader and k_ref >= v1_min:  # vehicle 0 runs the follower law
            raise V.fail("Scenario.k_v", self.k_v,
                         f"too large for vehicle 0 of a leaderless graph: S10 needs {what} "
                         f"< min(v1_d) = {v1_min:.4f} so that its reference speed stays "
                         "positive")
        if self.horizon < self.dt:
            raise V.fail("Scenario.horizon", self.horizon, f"must be >= dt = {self.dt} s")
        if self.horizon / self.dt > V.STEPS_MAX:
            raise V.fail("Scenario.horizon", self.horizon,
                         f"must be at most {V.STEPS_MAX:.0e} steps of dt = {self.dt} s "
                         f"(<= {V.STEPS_MAX * self.dt:g} s)")
        if self.k1 * self.dt / self.substeps > K1_STEP_MAX:
            raise V.fail("Scenario.k1", self.k1,
                         f"k1 * dt / substeps must be <= {K1_STEP_MAX} (RK4 stability of the "
                         f"S2 target law; dt = {self.dt}, substeps = {self.substeps})")
        stretch_min, stretch_max = 1.0, 1.0
        for i, d in enumerate(self.offsets[1:], start=1):
            check_offset(self.path, d, i)  # S3 regularity
            lo, at = min_stretch(self.path, d)
            hi, _ = min_stretch(self.path, -d)
            stretch_min, stretch_max = min(stretch_min, lo), max(stretch_max, 2.0 - hi)
            if self.n_vehicles > 1 and k_ref >= lo * v1_min:
                raise V.fail("Scenario.k_v", self.k_v,
                             f"too large for vehicle {i}: S4 needs {what} < min(1 - d kappa) "
                             f"min(v1_d) = {lo * v1_min:.4f} (at sigma = {at:.3f} m) so that the "
                             "follower's reference speed stays positive")
        v_ref_max = stretch_max * v1_max + (k_ref if self.n_vehicles > 1 else 0.0)
        if v_ref_max >= self.limits.v_max:
            raise V.fail("VehicleLimits.v_max", self.limits.v_max,
                         f"must exceed the largest reference speed {v_ref_max:.4f} m/s "
                         f"(max (1 - d kappa) max(v1_d) + k_v with v1_d = {self.v1_d!r}, "
                         f"k_v = {self.k_v!r} m/s)")
        self.vehicle.check_integrable(self.limits.v_max, self.dt, self.substeps)
        if self.conditions is not None and self.conditions.link is not None:
            self.conditions.link.check_step(self.dt)
        for *_, link in coord.edges(n, None):
            link.check_step(self.dt)
        top = self.vehicle.top_speed()
        if v_ref_max >= top:
            raise V.fail(f"{type(self.vehicle).__name__}.force_max",
                         getattr(self.vehicle, "force_max", None),
                         f"the vehicle's top speed {top:.4f} m/s must exceed the largest "
                         f"reference speed {v_ref_max:.4f} m/s (S9)")
        v_max = self.limits.v_max
        if isinstance(self.start, FixedStart):
            if len(self.start.positions) != self.n_vehicles:
                raise V.fail("FixedStart.positions", self.start.positions,
                             f"must hold N = {self.n_vehicles} poses (one per Scenario.offsets "
                             f"entry), got {len(self.start.positions)}")
            if any(not 0.0 <= v <= v_max for v in self.start.speeds):
                raise V.fail("FixedStart.speeds", self.start.speeds,
                             f"must lie in [0, v_max = {v_max}] m/s")
            for i, (d, (x, y)) in enumerate(zip(self.offsets, self.start.positions,
                                                strict=True)):
                own = OffsetPath(self.path, d, i)
                foot = own.at_sigma([own.project(x, y)])
                cross = math.hypot(x - float(foot.x[0]), y - float(foot.y[0]))
                if cross >= self.corridor:  # the target starts at the projection: s_e = 0
                    raise V.fail(f"FixedStart.positions[{i}]", (x, y),
                                 f"starts {cross:.4g} m from vehicle {i}'s path (|y_e| at its "
                                 f"projection), outside Scenario.corridor = {self.corridor} m: "
                                 "an episode must start inside the corridor")
        else:
            if self.start.speed[1] > v_max:
                raise V.fail("RandomStart.speed", self.start.speed,
                             f"must lie in [0, v_max = {v_max}] m/s")
            if max(abs(c) for c in self.start.cross) >= self.corridor:
                raise V.fail("RandomStart.cross", self.start.cross,
                             f"must stay inside the corridor (|cross| < {self.corridor} m)")

    @property
    def leader_speed(self) -> SpeedProfile:
        """v_1^d(t) as a :class:`~coordpf_env.speed.SpeedProfile` (a number is constant)."""
        return as_profile(self.v1_d)

    @property
    def n_vehicles(self) -> int:
        """Fleet size N."""
        return len(self.offsets)

    @property
    def max_steps(self) -> int:
        """Control steps per episode (truncation)."""
        return int(round(self.horizon / self.dt))


def scenario_dict(scenario: Scenario) -> dict[str, Any]:
    """A JSON-ready description of a scenario (path class name included).

    Optional parts at their "off" defaults (``conditions`` None, the kinematic
    ``vehicle``, S4's star ``coordination``, ``separation`` 0, ``reward_v1`` None) are
    left out: a scenario
    is described by what it sets, so adding an optional part to the library leaves the
    description of every scenario without it, and its :func:`config_hash`, as they are.
    """
    out = dataclasses.asdict(scenario)
    if isinstance(scenario.vehicle, Kinematic):
        del out["vehicle"]  # the default model (S1)
    else:
        out["vehicle"] = {"type": type(scenario.vehicle).__name__, **out["vehicle"]}
    out["path"] = {"type": type(scenario.path).__name__, **dataclasses.asdict(scenario.path)}  # type: ignore[call-overload]
    out["start"] = {"type": type(scenario.start).__name__, **out["start"]}
    if scenario.coordination == Coordination():
        del out["coordination"]  # S4's star
    if scenario.separation == 0.0:
        del out["separation"]
    if scenario.reward_v1 is None:
        del out["reward_v1"]  # reward v0
    if scenario.conditions is None:
        del out["conditions"]
    else:
        for name, part in vars(scenario.conditions).items():
            if part is not None:
                out["conditions"][name] = {"type": type(part).__name__, **out["conditions"][name]}
    return out


def scenario_identity(scenario: Scenario) -> dict[str, Any]:
    """What identifies a scenario: :func:`scenario_dict` without the computed path
    fields whose digits depend on the machine (the path class's ``identity_omits``, e.g.
    a parametric path's quadrature arc length). Every remaining number is declared or
    correctly rounded arithmetic on declared numbers, so the identity is the same on
    every IEEE-754 machine, numpy and numba version."""
    out = scenario_dict(scenario)
    for name in type(scenario.path).identity_omits:
        del out["path"][name]
    return out


def config_hash(scenario: Scenario) -> str:
    """Short digest of a scenario's identity (:func:`scenario_identity`), the same on
    every machine; benchmark cases and result files are keyed by it."""
    text = json.dumps(scenario_identity(scenario), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


# --------------------------------------------------------------------------- presets
def _paper() -> Scenario:
    """SPEC S6. The paper gives neither path nor gains: we pick a counter-clockwise
    circle of radius 50 m about the origin. The follower is 7 m to the paper's right of
    the leader's path (d = -7 here, left-positive): on the outer circle of radius 57 m,
    so its steady speed is (1 + 7/50) v_1^d = 1.14 m/s and both yaw rates are
    0.02 rad/s. The leader starts 7.6 m inside its circle, the follower 10.9 m inside
    its own; both head east at 0.1 m/s, targets at their projections."""
    return Scenario(
        name="paper",
        path=Circle(center=(0.0, 0.0), radius=50.0),
        offsets=(0.0, -7.0),
        limits=VehicleLimits(a_max=1.0, r_max=1.0, v_max=2.0),
        k1=1.0, v1_d=1.0, k_v=0.5,
        start=FixedStart(positions=((30.0, -30.0), (35.0, -30.0)), headings=(0.0, 0.0),
                         speeds=(0.1, 0.1)),
        dt=0.05, horizon=120.0, corridor=40.0,
    )


def _line() -> Scenario:
    return Scenario(name="line", path=Line(start=(0.0, 0.0), heading=0.0, length=150.0),
                    offsets=(0.0, 5.0, -5.0), start=RandomStart(), horizon=80.0)


def _circle() -> Scenario:
    return Scenario(name="circle", path=Circle(center=(0.0, 0.0), radius=30.0, clockwise=True),
                    offsets=(0.0, 4.0, -4.0), k_v=0.4, start=RandomStart(sigma0=(0.0, 188.0)),
                    horizon=80.0)


def _sine() -> Scenario:
    return Scenario(name="sine", path=Sinusoid(amplitude=8.0, wavelength=80.0),
                    offsets=(0.0, 5.0), k_v=0.4, start=RandomStart(), horizon=80.0)


def _figure_eight() -> Scenario:
    return Scenario(name="figure_eight", path=Lemniscate(a=60.0, b=60.0),
                    offsets=(0.0, 4.0), k_v=0.4, start=RandomStart(sigma0=(0.0, 100.0)),
                    horizon=100.0)


def _racetrack() -> Scenario:
    # G2 stadium (SPEC S3): 15 m clothoids centred on the joins keep the formation error
    # below 1e-3 m once converged (tests/test_clothoid.py); lap 2 * 60 + 2 pi 25 = 277.08 m
    return Scenario(name="racetrack", path=racetrack(straight=60.0, radius=25.0),
                    offsets=(0.0, 5.0, -5.0), k_v=0.4, start=RandomStart(sigma0=(0.0, 277.0)),
                    horizon=100.0)


def _fleet5() -> Scenario:
    return Scenario(name="fleet5", path=Sinusoid(amplitude=6.0, wavelength=100.0),
                    offsets=(0.0, 4.0, -4.0, 8.0, -8.0), k_v=0.4,
                    limits=VehicleLimits(v_max=2.5), start=RandomStart(), horizon=100.0)


def _varying_speed() -> Scenario:
    """A leader whose desired speed varies in time (S4: v_1^d(t) and its rate enter the
    followers' references): 1.2 +- 0.3 m/s with a 50 s period on a sinusoid, so that
    d g (v_1^d)^2 differs from d g v_1^d."""
    return Scenario(name="varying_speed", path=Sinusoid(amplitude=8.0, wavelength=80.0),
                    offsets=(0.0, 5.0, -4.0), k_v=0.4,
                    v1_d=SineSpeed(mean=1.2, amplitude=0.3, period=50.0),
                    limits=VehicleLimits(v_max=2.5), start=RandomStart(), horizon=100.0)


def _waypoints() -> Scenario:
    pts = ((0.0, 0.0), (40.0, -10.0), (80.0, 5.0), (90.0, 45.0), (50.0, 70.0), (5.0, 50.0))
    return Scenario(name="waypoints", path=WaypointSpline(points=pts, closed=True),
                    offsets=(0.0, 3.0), k_v=0.3, start=RandomStart(sigma0=(0.0, 200.0)),
                    horizon=100.0)


def _paper_dynamic() -> Scenario:
    """SPEC S6 on the dynamic unicycle (S9, default parameters): force and torque inputs."""
    return dataclasses.replace(_paper(), name="paper_dynamic", vehicle=DynamicUnicycle())


def _paper_auv() -> Scenario:
    """SPEC S6 on REMUS 100-like AUVs (S9, :class:`AUV3DOF` defaults): the paper's future
    work. Its speeds (1 and 1.14 m/s, references up to 1.64 m/s) sit below REMUS's
    1.5 m/s cruise and 2.48 m/s top speed."""
    return dataclasses.replace(_paper(), name="paper_auv", vehicle=AUV3DOF())


def pipeline_path(leg: float = 120.0, radius: float = 25.0, legs: int = 4,
                  transition: float = 15.0) -> Composite:
    """Lawn-mower survey track: ``legs`` parallel legs of ``leg`` m along +x, joined by
    alternating left/right half turns of ``radius`` m (track spacing 2 radius), each
    straight/arc join a clothoid of ``transition`` m (G2, SPEC S3)."""
    g1: list[tuple[object, ...]] = []
    for k in range(legs):
        g1.append(("line", leg))
        if k < legs - 1:
            g1.append(("arc", radius, math.pi if k % 2 == 0 else -math.pi))
    return Composite(segments=clothoid_transitions(tuple(g1), transition, closed=False),
                     start=(0.0, 0.0), heading=0.0, closed=False)


def _auv_pipeline() -> Scenario:
    """Three AUVs survey a pipeline on parallel tracks 6 m apart (the pipeline under the
    leader), over a G2 lawn-mower pattern of four 120 m legs and 25 m half turns: the
    paper's motivating application (section I) on its future-work vehicle. The wings swap
    between inside (radius 19 m) and outside (31 m) at every turn; v_1^d = 1.2 m/s."""
    return Scenario(
        name="auv_pipeline", path=pipeline_path(), offsets=(0.0, 6.0, -6.0),
        limits=VehicleLimits(v_max=2.4), k1=1.0, v1_d=1.2, k_v=0.3,
        start=FixedStart(positions=((-5.0, -4.0), (-8.0, 2.0), (-3.0, -11.0)),
                         headings=(0.3, -0.2, 0.0), speeds=(0.5, 0.5, 0.5)),
        dt=0.1, horizon=450.0, corridor=30.0, vehicle=AUV3DOF())




# --------------------------------------------------------------------------- S8 presets
#: S8a: a 0.2 m/s current flowing north (+y), across the vehicles' initial heading (east)
PAPER_CURRENT = ConstantCurrent(speed=0.2, direction=math.pi / 2)
#: S8b: navigation-grade errors of a small vehicle (position 0.3 m, heading 1.1 deg,
#: speed 0.03 m/s, 1 sigma, per control step)
PAPER_SENSING = Sensing(position_std=0.3, heading_std=0.02, speed_std=0.03)
#: S8c: a 0.5 s actuator lag, full range in 0.5 s at most
PAPER_ACTUATION = Actuation(time_constant=0.5, rate_max=2.0)
#: S8d: sigma_1 every 0.5 s, 0.3 s latency, 30 % of packets lost in bursts of 3 on average
PAPER_LINK = Link(period=0.5, latency=0.3, loss=0.3, burst=3.0)


def _paper_with(name: str, conditions: Conditions) -> Callable[[], Scenario]:
    def make() -> Scenario:
        return dataclasses.replace(_paper(), name=name, conditions=conditions)
    make.__doc__ = f"The paper's scenario (S6) under {conditions!r} (S8)."
    return make


_paper_current = _paper_with("paper_current", Conditions(current=PAPER_CURRENT))
_paper_noisy = _paper_with("paper_noisy", Conditions(sensing=PAPER_SENSING))
_paper_lag = _paper_with("paper_lag", Conditions(actuation=PAPER_ACTUATION))
_paper_lossy = _paper_with("paper_lossy", Conditions(link=PAPER_LINK))
#: everything at once, the current slowly varying (0.2 +- 0.05 m/s, direction +- 0.3 rad,
#: correlation time 120 s)
_paper_harsh = _paper_with("paper_harsh", Conditions(
    current=GaussMarkovCurrent(speed=0.2, direction=math.pi / 2, speed_std=0.05,
                               direction_std=0.3, time_constant=120.0),
    sensing=PAPER_SENSING, actuation=PAPER_ACTUATION, link=PAPER_LINK))



# --------------------------------------------------------------------------- S10 presets
def _chain5_lossy() -> Scenario:
    """fleet5's formation coordinated along a chain (i hears i - 1 and i + 1, the leader
    at one end), every edge losing 30 % of its packets (Bernoulli, one packet a step).
    The grounded normalised Laplacian's smallest eigenvalue is 0.0761, so the slowest
    mode decays at (2/pi) k_v 0.0761 = 0.024 1/s: the horizon is 300 s (S10)."""
    return Scenario(name="chain5_lossy", path=Sinusoid(amplitude=6.0, wavelength=100.0),
                    offsets=(0.0, 4.0, -4.0, 8.0, -8.0), k_v=0.5,
                    limits=VehicleLimits(v_max=2.5), start=RandomStart(), horizon=300.0,
                    coordination=Coordination(topology="chain", link=Link(loss=0.3)))


def _ring5() -> Scenario:
    """fleet5's formation on a ring (i hears i - 1 and i + 1, N - 1 and 0 adjacent; the
    leader hears nobody), perfect links (S10)."""
    return Scenario(name="ring5", path=Sinusoid(amplitude=6.0, wavelength=100.0),
                    offsets=(0.0, 4.0, -4.0, 8.0, -8.0), k_v=0.5,
                    limits=VehicleLimits(v_max=2.5), start=RandomStart(), horizon=150.0,
                    coordination=Coordination(topology="ring"))


#: a 0.2 m/s shear current along +x that only the leader of :func:`_leader_current` feels:
#: 0.2 - 0.04 y, so 0 on the follower's path y = 5 (S8a)
LEADER_CURRENT = ShearCurrent(speed=0.2, direction=0.0, gradient=-0.04, max_flow=0.2)


def _leader_current() -> Scenario:
    """A leader in a following current, a follower 5 m to its left in still water: the
    leader's target runs at v_1^d + 0.2 m/s. The proportional law keeps
    (2/pi) k_v atan(Delta s) = 0.2, Delta s = tan(0.2 pi) = 0.727 m; the PI law of S10
    (k_I = 0.02 1/s^2, close to critical damping of Delta s'' + (2/pi) k_v Delta s' +
    k_I Delta s = 0) drives it to 0 with k_I zeta -> 0.2 m/s."""
    return Scenario(name="leader_current", path=Line(start=(0.0, 0.0), heading=0.0,
                                                     length=400.0),
                    offsets=(0.0, 5.0), k_v=0.5, start=RandomStart(), horizon=200.0,
                    conditions=Conditions(current=LEADER_CURRENT),
                    coordination=Coordination(k_i=0.02, zeta_max=0.4))


def _swap3() -> Scenario:
    """Two followers that start on each other's side of the leader and must exchange
    positions across its path: the laws of S4 ignore each other, and the vehicles
    pass within the 2 m separation radius (S10)."""
    return Scenario(name="swap3", path=Line(start=(0.0, 0.0), heading=0.0, length=150.0),
                    offsets=(0.0, 5.0, -5.0),
                    start=FixedStart(positions=((0.0, 0.0), (2.0, -5.0), (2.0, 5.0)),
                                     headings=(0.0, 0.0, 0.0), speeds=(0.5, 0.5, 0.5)),
                    horizon=60.0, separation=2.0)


class _Presets(Mapping[str, Scenario]):
    """The presets by name, each built on first use and kept (building one tabulates its
    path, so importing the package builds none)."""

    def __init__(self, makers: dict[str, Callable[[], Scenario]]) -> None:
        self._makers = makers
        self._built: dict[str, Scenario] = {}

    def __getitem__(self, name: str) -> Scenario:
        sc = self._built.get(name)
        if sc is None:
            sc = self._makers[name]()
            assert sc.name == name, (sc.name, name)
            self._built[name] = sc
        return sc

    def __contains__(self, name: object) -> bool:
        return name in self._makers

    def __iter__(self) -> Iterator[str]:
        return iter(self._makers)

    def __len__(self) -> int:
        return len(self._makers)


#: Named scenario presets (read-only mapping name -> Scenario; each built on first use).
SCENARIOS: Mapping[str, Scenario] = _Presets({
    "paper": _paper, "line": _line, "circle": _circle, "sine": _sine,
    "figure_eight": _figure_eight, "racetrack": _racetrack, "fleet5": _fleet5,
    "waypoints": _waypoints, "varying_speed": _varying_speed, "paper_current": _paper_current,
    "paper_noisy": _paper_noisy, "paper_lag": _paper_lag, "paper_lossy": _paper_lossy,
    "paper_harsh": _paper_harsh, "paper_dynamic": _paper_dynamic, "paper_auv": _paper_auv,
    "auv_pipeline": _auv_pipeline, "chain5_lossy": _chain5_lossy, "ring5": _ring5,
    "leader_current": _leader_current, "swap3": _swap3})


def get_scenario(scenario: str | Scenario, **overrides: Any) -> Scenario:
    """A preset by name (or a Scenario as is), with field overrides applied."""
    if isinstance(scenario, str):
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {scenario!r}")
        scenario = SCENARIOS[scenario]
    elif not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a preset name or a Scenario, got {scenario!r}")
    names = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown Scenario field(s) {unknown}; allowed: {sorted(names)}")
    if "offsets" in overrides and "along_offsets" not in overrides and (
            scenario.along_offsets is None or not any(scenario.along_offsets)):
        overrides["along_offsets"] = None  # all-zero slots follow the new fleet size
    return dataclasses.replace(scenario, **overrides) if overrides else scenario


__all__ = [
    "AUV3DOF", "Composite", "DynamicUnicycle", "FixedStart", "Kinematic", "VEHICLE_NAMES",
    "RandomStart", "RewardWeights", "SCENARIOS", "Scenario",
    "VehicleLimits", "config_hash", "get_scenario", "scenario_dict", "scenario_identity",
]
