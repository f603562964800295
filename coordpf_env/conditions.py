"""Operating conditions beyond the paper (SPEC S8), each off by default.

``Scenario.conditions`` is a :class:`Conditions` (or None: the paper's ideal world):

- S8a :attr:`Conditions.current`: a water velocity w(x, y, t) in {I} added to each
  vehicle's ground velocity (x' = v cos psi + w_x, y' = v sin psi + w_y):
  :class:`ConstantCurrent`, :class:`GaussMarkovCurrent` (first-order Gauss-Markov
  speed and direction, as marine-craft models do), :class:`ShearCurrent` and
  :class:`VortexCurrent` (spatial fields).
- S8b :attr:`Conditions.sensing`: Gaussian noise and constant bias on the measured
  position, heading and speed (:class:`Sensing`). The observation and the on-board
  rabbit (S2) use the measurements; metrics and reward use the truth.
- S8c :attr:`Conditions.actuation`: first-order lag and a rate limit on the
  normalised commands (:class:`Actuation`), besides the bounds of S1.
- S8d :attr:`Conditions.link`: the leader broadcasts sigma_1 every ``period``; each
  follower's link delays packets by ``latency`` and drops them (Bernoulli or bursty
  Gilbert-Elliott, :class:`Link`). A follower holds the last packet (sigma_1, t_sent)
  and predicts sigma_1 + integral of v_1^d from t_sent to t; its observation adds the
  age of information t - t_sent (field ``aoi``).

Time discretisation (documented in docs/maths.md, "Operating conditions"): the
measurement noise of step k is drawn at the step's start and held over the control
period (the rabbit integrates the held measurement), the Gauss-Markov current is held
over a period and advanced exactly (its discrete-time transition) between periods, the
actuator's lag and rate limit act once per period (a zero-order-hold actuator), and
packets are sent and delivered at control-step boundaries (a packet sent at t_k is
delivered at the first boundary t >= t_k + latency).

Randomness: every random quantity is a counter-based function of a 64-bit key that
each world draws from its env's generator at reset (:func:`normals`, :func:`uniforms`),
so a world's realisation depends only on its own seed, never on how many worlds are
stepped beside it or in which order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from coordpf_env import validate as V
from coordpf_env.arraytypes import FloatArray
from coordpf_env.jit import equation, where
from coordpf_env.validate import Instance, Number, Optional, Vector, spec, validate_fields

_NONNEG_SPEED = Number(0.0, V.SPEED_MAX, unit="m/s")
_ANGLE = Number(-V.ANGLE_MAX, V.ANGLE_MAX, unit="rad")
_TIME = Number(0.0, V.HORIZON_MAX, unit="s")
_POSITIVE_TIME = Number(0.0, V.HORIZON_MAX, lo_open=True, unit="s")
_POINT = Vector(Number(-V.COORD_MAX, V.COORD_MAX, unit="m"), 2, 2)


# --------------------------------------------------------------------------- random streams
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_STEP = np.uint64(0xD1B54A32D192ED03)
_INDEX = np.uint64(0x8CB92BA72F3D8DD7)


def _mix(z: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser (Steele, Lea & Flood 2014): a bijective 64-bit hash."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _bits(key: np.ndarray, stream: int, counter: np.ndarray, size: int) -> np.ndarray:
    """(W, size) independent 64-bit words for worlds with ``key`` (W,) at ``counter`` (W,)."""
    base = key.astype(np.uint64) ^ _mix(np.full(1, stream, dtype=np.uint64) * _GOLDEN)
    z = (base[:, None] + counter.astype(np.uint64)[:, None] * _STEP
         + np.arange(1, size + 1, dtype=np.uint64)[None, :] * _INDEX)
    return _mix(_mix(z))


def uniforms(key: np.ndarray, stream: int, counter: np.ndarray, size: int) -> FloatArray:
    """(W, size) uniform draws in (0, 1): the top 53 bits of the counter hash."""
    b = _bits(key, stream, counter, size)
    return ((b >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def normals(key: np.ndarray, stream: int, counter: np.ndarray, size: int) -> FloatArray:
    """(W, size) standard normal draws (Box-Muller on two counter-hash uniforms)."""
    u = uniforms(key, stream, counter, 2 * size)
    return np.sqrt(-2.0 * np.log(u[:, :size])) * np.cos(2.0 * math.pi * u[:, size:])



# --------------------------------------------------------------------------- S8a currents
# The fields as functions of numbers or arrays: the one home of each field's equation,
# called by the classes' ``velocity`` and compiled into the fused step.
UNIFORM, SHEAR, VORTEX = 1, 2, 3  # field kinds of the compiled step (0: no current)


@equation
def uniform_velocity(speed: FloatArray, direction: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A uniform flow of ``speed`` towards ``direction``: (w_x, w_y)."""
    return speed * np.cos(direction), speed * np.sin(direction)


@equation
def shear_velocity(x: FloatArray, y: FloatArray, speed: float, c: float, s: float,
                   gradient: float, ox: float, oy: float, cap: float
                   ) -> tuple[FloatArray, FloatArray]:
    """:class:`ShearCurrent` at (x, y): flow direction (c, s) = (cos, sin) of its angle."""
    n = -(x - ox) * s + (y - oy) * c
    u = np.minimum(np.maximum(speed + gradient * n, -cap), cap)
    return u * c, u * s


@equation
def vortex_velocity(x: FloatArray, y: FloatArray, scale: float, a: float, rc: float,
                    cx: float, cy: float, sign: float) -> tuple[FloatArray, FloatArray]:
    """:class:`VortexCurrent` at (x, y); ``scale`` = peak (1 + 1/(2a)) rc, ``sign`` +1 for
    counter-clockwise."""
    dx, dy = x - cx, y - cy
    r2 = dx * dx + dy * dy
    near = r2 > 1e-12 * rc * rc
    safe = where(near, r2, 1.0)
    # u(r) / r, finite at r = 0 (the limit is scale * a / rc^2)
    per_r = where(near, scale * -np.expm1(-a * safe / (rc * rc)) / safe,
                     scale * a / (rc * rc))
    return -sign * per_r * dy, sign * per_r * dx


@equation
def field_velocity(kind: int, x: FloatArray, y: FloatArray, speed: FloatArray,
                   direction: FloatArray, params: np.ndarray, at: int
                   ) -> tuple[FloatArray, FloatArray]:
    """w at (x, y) of the field ``kind`` whose :meth:`Current.kernel_params` are
    ``params[at:]``, (speed, direction) the world's uniform drift: the compiled step's
    one dispatch on the field."""
    p = params
    if kind == SHEAR:
        return shear_velocity(x, y, p[at], p[at + 1], p[at + 2], p[at + 3], p[at + 4],
                              p[at + 5], p[at + 6])
    if kind == VORTEX:
        return vortex_velocity(x, y, p[at], p[at + 1], p[at + 2], p[at + 3], p[at + 4],
                               p[at + 5])
    return uniform_velocity(speed, direction)


class Current:
    """A water velocity field w(x, y, t) in {I} [m/s] (S8a); uniform unless a field says
    otherwise (its :meth:`kernel_params` and :meth:`velocity`)."""

    #: how many parameters :meth:`kernel_params` gives (the compiled step's slots)
    KERNEL_SIZE: ClassVar[int] = 0

    def max_speed(self) -> float:
        """An upper bound of |w| [m/s] (for the observation and position bounds)."""
        raise NotImplementedError  # pragma: no cover - abstract

    def kernel_params(self) -> tuple[int, list[float]]:
        """(field kind, parameters) of the compiled step's field evaluation."""
        return UNIFORM, []

    def velocity(self, x: FloatArray, y: FloatArray, speed: FloatArray,
                 direction: FloatArray) -> tuple[FloatArray, FloatArray]:
        """w at positions (W, N) given this world's (W, 1) drift ``speed``/``direction``."""
        return uniform_velocity(speed, direction)


@dataclass(frozen=True)
class ConstantCurrent(Current):
    """A uniform, steady current: ``speed`` [m/s] flowing towards ``direction`` [rad] in {I}."""

    speed: float = field(default=0.0, metadata=spec(_NONNEG_SPEED))
    direction: float = field(default=0.0, metadata=spec(_ANGLE))

    def __post_init__(self) -> None:
        validate_fields(self)

    def max_speed(self) -> float:
        return self.speed


@dataclass(frozen=True)
class GaussMarkovCurrent(Current):
    """A uniform current whose speed and direction are first-order Gauss-Markov processes.

    Each of c = speed, direction obeys dc = -(c - mean) / T dt + sqrt(2 / T) std dW
    (stationary standard deviation ``std``, correlation time ``time_constant`` T),
    sampled exactly at the control period and held over it; the first value is drawn
    from the stationary law. The speed is used as |c| (a negative draw flows the other
    way), so it stays physical. Cf. Fossen (2021), Handbook of Marine Craft
    Hydrodynamics and Motion Control, 2nd ed., section 10.3 (slowly varying currents).
    """

    speed: float = field(default=0.0, metadata=spec(_NONNEG_SPEED))
    direction: float = field(default=0.0, metadata=spec(_ANGLE))
    speed_std: float = field(default=0.0, metadata=spec(_NONNEG_SPEED))
    direction_std: float = field(default=0.0, metadata=spec(Number(0.0, math.pi, unit="rad")))
    time_constant: float = field(default=60.0, metadata=spec(_POSITIVE_TIME))

    def __post_init__(self) -> None:
        validate_fields(self)

    def max_speed(self) -> float:
        return self.speed + 5.0 * self.speed_std  # 5 sigma: exceeded with probability < 1e-6


@dataclass(frozen=True)
class ShearCurrent(Current):
    """A steady shear flow: speed + gradient * n towards ``direction``, n the signed
    distance [m] from the line through ``origin`` along the flow (left of it positive),
    the speed limited to [-cap, cap] with cap = ``max_flow`` [m/s]."""

    speed: float = field(default=0.0, metadata=spec(_NONNEG_SPEED))
    direction: float = field(default=0.0, metadata=spec(_ANGLE))
    gradient: float = field(default=0.0, metadata=spec(Number(-V.GAIN_MAX, V.GAIN_MAX,
                                                               unit="1/s")))
    origin: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(_POINT))
    max_flow: float = field(default=1.0, metadata=spec(_NONNEG_SPEED))

    KERNEL_SIZE: ClassVar[int] = 7

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.speed > self.max_flow:
            raise V.fail("ShearCurrent.speed", self.speed,
                         f"must be <= max_flow = {self.max_flow} m/s")

    def max_speed(self) -> float:
        return self.max_flow

    def kernel_params(self) -> tuple[int, list[float]]:
        return SHEAR, [self.speed, math.cos(self.direction), math.sin(self.direction),
                       self.gradient, self.origin[0], self.origin[1], self.max_flow]

    def velocity(self, x: FloatArray, y: FloatArray, speed: FloatArray,
                 direction: FloatArray) -> tuple[FloatArray, FloatArray]:
        return shear_velocity(x, y, *self.kernel_params()[1])


@dataclass(frozen=True)
class VortexCurrent(Current):
    """A steady Lamb-Oseen vortex about ``center``: tangential speed
    u(r) = peak * (1 + 1/(2a)) (rc / r) (1 - exp(-a r^2 / rc^2)), a = 1.25643, which
    peaks at ``peak_speed`` [m/s] at r = ``core_radius`` rc [m] (in [0.1, 1e4] m, the
    range of path sizes); counter-clockwise unless ``clockwise``."""

    peak_speed: float = field(default=0.0, metadata=spec(_NONNEG_SPEED))
    center: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(_POINT))
    core_radius: float = field(default=10.0, metadata=spec(
        Number(V.SIZE_MIN, V.OFFSET_MAX, unit="m")))
    clockwise: bool = field(default=False, metadata=spec(V.Flag()))

    #: alpha of the Lamb-Oseen profile: r = rc maximises (1 - exp(-alpha r^2/rc^2)) / r
    ALPHA = 1.25643
    KERNEL_SIZE: ClassVar[int] = 6

    def __post_init__(self) -> None:
        validate_fields(self)

    def max_speed(self) -> float:
        return self.peak_speed

    def kernel_params(self) -> tuple[int, list[float]]:
        a, rc = self.ALPHA, self.core_radius
        scale = self.peak_speed * (1.0 + 1.0 / (2.0 * a)) * rc
        return VORTEX, [scale, a, rc, self.center[0], self.center[1],
                        -1.0 if self.clockwise else 1.0]

    def velocity(self, x: FloatArray, y: FloatArray, speed: FloatArray,
                 direction: FloatArray) -> tuple[FloatArray, FloatArray]:
        return vortex_velocity(x, y, *self.kernel_params()[1])


# --------------------------------------------------------------------------- S8b, S8c, S8d
@dataclass(frozen=True)
class Sensing:
    """S8b: measured = true + bias + N(0, std^2), drawn per vehicle and control step.

    Position noise is isotropic (each of x, y has ``position_std``).
    """

    position_std: float = field(default=0.0, metadata=spec(Number(0.0, V.OFFSET_MAX, unit="m")))
    heading_std: float = field(default=0.0, metadata=spec(Number(0.0, math.pi, unit="rad")))
    speed_std: float = field(default=0.0, metadata=spec(_NONNEG_SPEED))
    position_bias: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(
        Vector(Number(-V.OFFSET_MAX, V.OFFSET_MAX, unit="m"), 2, 2)))
    heading_bias: float = field(default=0.0, metadata=spec(
        Number(-math.pi, math.pi, unit="rad")))
    speed_bias: float = field(default=0.0, metadata=spec(
        Number(-V.SPEED_MAX, V.SPEED_MAX, unit="m/s")))

    def __post_init__(self) -> None:
        validate_fields(self)

    @property
    def active(self) -> bool:
        return any(v != 0.0 for v in (self.position_std, self.heading_std, self.speed_std,
                                      *self.position_bias, self.heading_bias, self.speed_bias))


@dataclass(frozen=True)
class Actuation:
    """S8c: the applied normalised command u follows the commanded one c through a
    first-order lag of time constant ``time_constant`` [s] (0: none), discretised at
    the control period, u_k = u_{k-1} + (1 - exp(-dt/tau)) (c_k - u_{k-1}), then its
    change per period is limited to ``rate_max`` * dt (``rate_max`` [1/s] in units of
    the normalised range per second, None: no limit)."""

    time_constant: float = field(default=0.0, metadata=spec(_TIME))
    rate_max: float | None = field(default=None, metadata=spec(Optional(
        Number(0.0, 1e6, lo_open=True, unit="1/s"))))

    def __post_init__(self) -> None:
        validate_fields(self)

    @property
    def active(self) -> bool:
        return self.time_constant > 0.0 or self.rate_max is not None


#: Most packets a link's queue may hold in flight (latency / max(period, dt) + 2)
LINK_IN_FLIGHT_MAX = 10_000


@dataclass(frozen=True)
class Link:
    """S8d: the channel that carries the leader's sigma_1 to each follower.

    Args:
        period: broadcast period T_c [s] (0: every control step); packets are sent at
            the control-step boundaries at or after k T_c.
        latency: per-link delay tau_c [s]: a packet sent at t is delivered at the first
            control-step boundary >= t + tau_c.
        loss: long-run packet loss rate p in [0, 1).
        burst: mean number of consecutive losses in a burst (Gilbert-Elliott: a bad
            state that loses every packet, left with probability 1/burst per packet,
            entered with probability p / (burst (1 - p)) so the long-run loss is p).
            None: independent (Bernoulli) losses.
    """

    period: float = field(default=0.0, metadata=spec(_TIME))
    latency: float = field(default=0.0, metadata=spec(_TIME))
    loss: float = field(default=0.0, metadata=spec(Number(0.0, 1.0, hi_open=True)))
    burst: float | None = field(default=None, metadata=spec(Optional(Number(1.0, 1e6))))

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.burst is not None and self.loss > 0.0:
            enter = self.loss / (self.burst * (1.0 - self.loss))
            if enter > 1.0:
                raise V.fail("Link.burst", self.burst,
                             f"must be >= loss / (1 - loss) = {self.loss / (1 - self.loss):.4g} "
                             f"packets for loss = {self.loss} (the bad state cannot be entered "
                             "more often than every packet)")

    def in_flight(self, dt: float) -> int:
        """Packet slots a link's queue needs at control period ``dt``: packets in flight at
        most, ceil(latency / gap) + 1 with gap = max(period, dt), and one spare."""
        gap = max(self.period, dt)
        return int(math.ceil(self.latency / gap + 1e-9)) + 2

    def check_step(self, dt: float) -> None:
        """Raise ValueError unless the queue at control period ``dt`` holds at most
        :data:`LINK_IN_FLIGHT_MAX` packets (its arrays are per world and vehicle)."""
        n = self.in_flight(dt)
        if n > LINK_IN_FLIGHT_MAX:
            gap = max(self.period, dt)
            raise V.fail("Link.latency", self.latency,
                         f"keeps {n} packets in flight per link (one every max(period, dt) "
                         f"= {gap:g} s), more than {LINK_IN_FLIGHT_MAX}: latency must be <= "
                         f"{(LINK_IN_FLIGHT_MAX - 3) * gap:g} s, or the period longer")

    @property
    def transitions(self) -> tuple[float, float]:
        """Gilbert-Elliott (P(good -> bad), P(bad -> good)) per packet."""
        assert self.burst is not None
        return self.loss / (self.burst * (1.0 - self.loss)), 1.0 / self.burst


_CURRENTS = (ConstantCurrent, GaussMarkovCurrent, ShearCurrent, VortexCurrent)
#: current models by class name (the ``type`` of a current in a JSON description)
CURRENTS: dict[str, type[Current]] = {c.__name__: c for c in _CURRENTS}
#: the other parts of :class:`Conditions` and their classes
PARTS: dict[str, type] = {"sensing": Sensing, "actuation": Actuation, "link": Link}


@dataclass(frozen=True)
class Conditions:
    """The operating conditions of a scenario (S8); each None is the ideal case."""

    current: Current | None = field(default=None, metadata=spec(Optional(Instance(_CURRENTS))))
    sensing: Sensing | None = field(default=None, metadata=spec(Optional(Instance((Sensing,)))))
    actuation: Actuation | None = field(default=None, metadata=spec(Optional(
        Instance((Actuation,)))))
    link: Link | None = field(default=None, metadata=spec(Optional(Instance((Link,)))))

    def __post_init__(self) -> None:
        validate_fields(self)

    @property
    def random(self) -> bool:
        """Whether any condition draws random numbers (the worlds then need a key)."""
        return ((isinstance(self.current, GaussMarkovCurrent)
                 and (self.current.speed_std > 0 or self.current.direction_std > 0))
                or (self.sensing is not None and self.sensing.active)
                or (self.link is not None and self.link.loss > 0.0))


def conditions_from_dict(doc: Mapping[str, Any]) -> Conditions:
    """Conditions from their JSON description, the inverse of what
    :func:`coordpf_env.scenario.scenario_dict` writes: ``{"current": {"type":
    "ConstantCurrent", "speed": 0.2, "direction": 1.5708}, "sensing": {...}, "actuation":
    {...}, "link": {...}}``, each part optional (or null); ``current.type`` one of
    :data:`CURRENTS`; another part may carry ``type`` too (its class name); lists stand
    for tuples. Bad input raises ``ValueError`` naming the part and the field."""
    if not isinstance(doc, Mapping):
        raise ValueError(f"conditions must be an object, got {doc!r}")
    unknown = sorted(set(doc) - {"current", *PARTS})
    if unknown:
        raise ValueError(f"conditions: unknown part(s) {unknown}; allowed: "
                         f"{['current', *PARTS]}")
    out: dict[str, Any] = {}
    for name, part in doc.items():
        if part is None:
            continue
        if not isinstance(part, Mapping):
            raise ValueError(f"conditions.{name} must be an object, got {part!r}")
        fields = dict(part)
        kind = fields.pop("type", None)
        if name == "current":
            if kind not in CURRENTS:
                raise ValueError(f"conditions.current.type must be one of {sorted(CURRENTS)}, "
                                 f"got {kind!r}")
            cls: type = CURRENTS[kind]
        else:
            cls = PARTS[name]
            if kind is not None and kind != cls.__name__:
                raise ValueError(f"conditions.{name}.type must be {cls.__name__!r}, got {kind!r}")
        tupled = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
        try:
            out[name] = cls(**tupled)
        except TypeError as err:
            raise ValueError(f"bad conditions.{name} fields {sorted(fields)} for "
                             f"{cls.__name__}: {err}") from err
    return Conditions(**out)
