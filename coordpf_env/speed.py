"""The leader's desired speed v_1^d(t) as a function of time, with its rate (SPEC S4).

A :class:`SpeedProfile` answers, for an array of times t [s], the desired speed
v_1^d(t) [m/s], its rate dv_1^d/dt [m/s^2] (which enters the followers' eq. 17 through
(1 - d_i kappa) dv_1^d/dt and the leader's own speed law) and the distance covered
between two times (the integral of v_1^d, what a follower adds to a delayed sigma_1
when it predicts it). ``Scenario.v1_d`` takes a number (a :class:`ConstantSpeed`) or
one of these.

- :class:`ConstantSpeed`: the paper's case.
- :class:`SineSpeed`: v_1^d = mean + amplitude sin(2 pi t / period + phase).
- :class:`RampSpeed`: piecewise linear through (t, v) knots, constant before the first
  and after the last (its rate steps at the knots).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env import validate as V
from coordpf_env.arraytypes import FloatArray

#: the speeds a profile may ask for [m/s]
_SPEED = V.Number(0.0, V.SPEED_MAX, lo_open=True, unit="m/s")


class SpeedProfile(ABC):
    """A desired speed over time, v(t) > 0 for all t >= 0."""

    @abstractmethod
    def value(self, t: ArrayLike) -> FloatArray | float:
        """v_1^d at times ``t`` [m/s] (broadcasts; a constant may return a float)."""

    @abstractmethod
    def rate(self, t: ArrayLike) -> FloatArray | float:
        """dv_1^d/dt at times ``t`` [m/s^2]."""

    @abstractmethod
    def distance(self, t0: ArrayLike, t1: ArrayLike) -> FloatArray:
        """The integral of v_1^d from ``t0`` to ``t1`` [m]."""

    @property
    @abstractmethod
    def min_speed(self) -> float:
        """The smallest speed over t >= 0 [m/s]."""

    @property
    @abstractmethod
    def max_speed(self) -> float:
        """The largest speed over t >= 0 [m/s]."""

    @property
    @abstractmethod
    def max_rate(self) -> float:
        """The largest |dv_1^d/dt| [m/s^2]."""


@dataclass(frozen=True)
class ConstantSpeed(SpeedProfile):
    """v_1^d(t) = speed [m/s], the paper's leader."""

    speed: float = field(default=1.0, metadata=V.spec(_SPEED))

    def __post_init__(self) -> None:
        V.validate_fields(self)

    def value(self, t: ArrayLike) -> float:
        return self.speed

    def rate(self, t: ArrayLike) -> float:
        return 0.0

    def distance(self, t0: ArrayLike, t1: ArrayLike) -> FloatArray:
        return self.speed * np.subtract(t1, t0)

    @property
    def min_speed(self) -> float:
        return self.speed

    @property
    def max_speed(self) -> float:
        return self.speed

    @property
    def max_rate(self) -> float:
        return 0.0


@dataclass(frozen=True)
class SineSpeed(SpeedProfile):
    """v_1^d(t) = mean + amplitude sin(2 pi t / period + phase); needs amplitude < mean."""

    mean: float = field(default=1.0, metadata=V.spec(_SPEED))
    amplitude: float = field(default=0.2, metadata=V.spec(
        V.Number(0.0, V.SPEED_MAX, unit="m/s")))
    period: float = field(default=60.0, metadata=V.spec(
        V.Number(0.0, V.HORIZON_MAX, lo_open=True, unit="s")))
    phase: float = field(default=0.0, metadata=V.spec(V.Number(-V.ANGLE_MAX, V.ANGLE_MAX,
                                                               unit="rad")))

    def __post_init__(self) -> None:
        V.validate_fields(self)
        if self.amplitude >= self.mean:
            raise V.fail("SineSpeed.amplitude", self.amplitude,
                         f"must be < mean = {self.mean} so that the speed stays positive")

    @property
    def omega(self) -> float:
        """Angular frequency 2 pi / period [rad/s]."""
        return 2.0 * math.pi / self.period

    def value(self, t: ArrayLike) -> FloatArray:
        return self.mean + self.amplitude * np.sin(self.omega * np.asarray(t) + self.phase)

    def rate(self, t: ArrayLike) -> FloatArray:
        w = self.omega
        return self.amplitude * w * np.cos(w * np.asarray(t) + self.phase)

    def distance(self, t0: ArrayLike, t1: ArrayLike) -> FloatArray:
        w, a, b = self.omega, np.asarray(t0), np.asarray(t1)
        return (self.mean * (b - a)
                - (self.amplitude / w) * (np.cos(w * b + self.phase) - np.cos(w * a + self.phase)))

    @property
    def min_speed(self) -> float:
        return self.mean - self.amplitude

    @property
    def max_speed(self) -> float:
        return self.mean + self.amplitude

    @property
    def max_rate(self) -> float:
        return self.amplitude * self.omega


@dataclass(frozen=True)
class RampSpeed(SpeedProfile):
    """Piecewise-linear v_1^d through ``knots`` ((t_0, v_0), (t_1, v_1), ...) [s, m/s].

    Times strictly increasing from t_0 >= 0; speeds > 0; constant v_0 before t_0 and
    v_last after the last knot. The rate is the slope of the current piece (it steps
    at the knots).
    """

    knots: tuple[tuple[float, float], ...] = field(
        default=((0.0, 1.0), (30.0, 1.5)),
        metadata=V.spec(V.Points(V.Number(0.0, V.HORIZON_MAX), min_len=2, max_len=10_000)))

    def __post_init__(self) -> None:
        V.validate_fields(self)  # at least two finite (t [s], v [m/s]) pairs, t >= 0
        arr = np.asarray(self.knots, dtype=np.float64)
        if np.any(np.diff(arr[:, 0]) <= 0.0):
            raise V.fail("RampSpeed.knots", self.knots, "times must increase strictly")
        for k, v in enumerate(arr[:, 1]):
            V.check(f"RampSpeed.knots[{k}][1]", float(v), _SPEED)
        object.__setattr__(self, "_t", arr[:, 0].copy())
        object.__setattr__(self, "_v", arr[:, 1].copy())
        slopes = np.diff(arr[:, 1]) / np.diff(arr[:, 0])
        object.__setattr__(self, "_slope", np.concatenate([[0.0], slopes, [0.0]]))
        # distance from t_0 to each knot (trapezoids), for distance()
        object.__setattr__(self, "_cum", np.concatenate(
            [[0.0], np.cumsum(0.5 * (arr[1:, 1] + arr[:-1, 1]) * np.diff(arr[:, 0]))]))

    def value(self, t: ArrayLike) -> FloatArray:
        return np.interp(np.asarray(t, dtype=np.float64), self._t, self._v)  # type: ignore[attr-defined]

    def rate(self, t: ArrayLike) -> FloatArray:
        piece = np.searchsorted(self._t, t, side="right")  # type: ignore[attr-defined]
        return self._slope[piece]  # type: ignore[attr-defined]

    def _from_start(self, t: ArrayLike) -> FloatArray:
        """Integral of v_1^d from t_0 to t (negative before t_0)."""
        tt = np.asarray(t, dtype=np.float64)
        knots_t, knots_v, cum = self._t, self._v, self._cum  # type: ignore[attr-defined]
        k = np.clip(np.searchsorted(knots_t, tt, side="right") - 1, 0, len(knots_t) - 1)
        v = np.interp(tt, knots_t, knots_v)
        inside = cum[k] + 0.5 * (knots_v[k] + v) * (tt - knots_t[k])
        return np.where(tt < knots_t[0], knots_v[0] * (tt - knots_t[0]), inside)

    def distance(self, t0: ArrayLike, t1: ArrayLike) -> FloatArray:
        return self._from_start(t1) - self._from_start(t0)

    @property
    def min_speed(self) -> float:
        return float(np.min(self._v))  # type: ignore[attr-defined]

    @property
    def max_speed(self) -> float:
        return float(np.max(self._v))  # type: ignore[attr-defined]

    @property
    def max_rate(self) -> float:
        return float(np.max(np.abs(self._slope)))  # type: ignore[attr-defined]


def as_profile(v1_d: float | SpeedProfile) -> SpeedProfile:
    """``Scenario.v1_d`` as a profile: a number is a :class:`ConstantSpeed`."""
    if isinstance(v1_d, SpeedProfile):
        return v1_d
    return ConstantSpeed(v1_d)
