"""Typed field specs: the one home of configuration validation.

Every public constructor of the project (the frozen configuration dataclasses of
:mod:`coordpf_env.scenario` and :mod:`coordpf_env.paths`, the controller gains, the
env views' own arguments, the policy specs) checks its inputs through these specs,
at construction, so that a bad value never surfaces as a crash, an overflow or a
NaN at step N.

A spec checks one value and returns it *coerced* to its canonical type:

=====================  ================================================  ==============
spec                   accepts                                           stored as
=====================  ================================================  ==============
:class:`Number`        Python/numpy ints and floats (never bool or str)  ``float``
:class:`Integer`       Python/numpy ints (never bool, float or str)      ``int``
:class:`Flag`          ``bool``, ``np.bool_``                            ``bool``
:class:`Text`          ``str``                                           ``str``
:class:`Choice`        one of a fixed set of values                      the value
:class:`Vector`        tuple, list or 1-d numpy array of numbers         tuple of float
:class:`Points`        sequence/array of (x, y) pairs                    tuple of pairs
:class:`Interval`      a (low, high) pair, low <= high                   pair of float
:class:`Instance`      instances of given classes                        the value
:class:`Optional`      None, or what the inner spec accepts              None / inner
:class:`AnyOf`         what any alternative accepts (first match wins)   that one's
=====================  ================================================  ==============

Errors are ``ValueError`` with one shape, ``Owner.field = value: what is allowed``,
e.g. ``Scenario.dt = 0.0: must be a finite number in [0.0001, 10]``.

A frozen dataclass attaches a spec to a field with
``field(default=..., metadata=spec(Number(...)))`` and calls :func:`validate_fields`
first thing in ``__post_init__`` (cross-field rules follow it there).

The bounds below are upper limits past which float64 precision or the step count
breaks; each is documented where it is defined.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

# --------------------------------------------------------------------------- bounds
#: Largest |coordinate| of a position, waypoint, path origin or start arc length [m].
#: Beyond it float64 resolves positions only to ~1e-10 m relative, and the errors of
#: SPEC S2 (differences of positions) lose the precision the 1e-9 m arc-length
#: tables (paths.ARC_LENGTH_TOL) are built to.
COORD_MAX = 1e6
#: Path sizes (radius, amplitude, wavelength, lemniscate a, b; a spline's extent)
#: lie in [SIZE_MIN, SIZE_MAX] [m]: the arc-length tables (to 1e-9 m, absolute) of
#: larger curves need more nodes than float64 can resolve, and smaller ones bend
#: beyond ~200 1/m.
SIZE_MIN, SIZE_MAX = 0.1, 1e4
#: Largest lateral / along-track formation offset and random start spread [m].
OFFSET_MAX = 1e4
#: Largest termination corridor [m] (also bounds the s_e, y_e observation box).
CORRIDOR_MAX = 1e4
#: Largest |angle| given as a heading or a start angle [rad]: angles are reduced by
#: cos/sin, and beyond ~1e3 rad the reduction costs digits for no use.
ANGLE_MAX = 1e3
#: Control period dt range [s].
DT_MIN, DT_MAX = 1e-4, 10.0
#: Longest horizon [s] and most control steps per episode (horizon / dt).
HORIZON_MAX = 1e6
STEPS_MAX = 10_000_000
#: RK4 sub-steps per control period: at most this many (a step's cost is linear in it).
SUBSTEPS_MAX = 1000
#: Maxima of the vehicle limits (S1): |a| <= 1e3 m/s^2 (~100 g) and |r| <= 1e3 rad/s
#: (far beyond any vehicle: room for "unsaturated" idealisations of the controller),
#: v <= 1e3 m/s (~Mach 3).
ACCEL_MAX, YAW_RATE_MAX, SPEED_MAX = 1e3, 1e3, 1e3
#: Largest gain (target law k1 [1/s], coordination k_v [m/s], controller gains).
GAIN_MAX = 1e3
#: Largest reward weight: sum(w) * STEPS_MAX (the termination forfeit) stays finite.
WEIGHT_MAX = 1e6
#: Most vehicles in a fleet, and most worlds of a vector env.
VEHICLES_MAX = 256
WORLDS_MAX = 100_000
#: Most waypoints of a spline (its coefficients come from a dense linear solve).
WAYPOINTS_MAX = 1000

SPEC_KEY = "spec"

_repr = reprlib.Repr()
_repr.maxstring = 60
_repr.maxother = 60
_repr.maxlist = _repr.maxtuple = 4
_repr.maxlevel = 3


def show(value: Any) -> str:
    """A short repr of ``value`` for an error message (numpy arrays as lists)."""
    if isinstance(value, np.ndarray):
        body = np.array2string(value, separator=", ", threshold=8, edgeitems=3)
        return f"array({body}, dtype={value.dtype})"
    if isinstance(value, np.generic) and not isinstance(value, np.bool_):
        return _repr.repr(value.item())
    return _repr.repr(value)


def fail(where: str, value: Any, allowed: str) -> ValueError:
    """The project's configuration error: ``where = value: allowed``."""
    return ValueError(f"{where} = {show(value)}: {allowed}")


def _fmt(x: float) -> str:
    for name, v in (("pi", math.pi), ("pi/2", math.pi / 2)):
        if x == v:
            return name
        if x == -v:
            return "-" + name
    return f"{x:g}"


def _type_name(value: Any) -> str:
    return type(value).__name__


def is_number(value: Any) -> bool:
    """Python or numpy real number (or 0-d numeric array), not a bool."""
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, int | float | np.integer | np.floating):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiu"


def is_integer(value: Any) -> bool:
    """Python or numpy integer, not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def is_flat_pair(value: Any) -> bool:
    """A sequence of exactly two entries, neither of them a sequence."""
    return is_sequence(value) and len(value) == 2 and not any(is_sequence(v) for v in value)


def is_sequence(value: Any) -> bool:
    """tuple, list or numpy array of at least one dimension (never str or a mapping)."""
    if isinstance(value, np.ndarray):
        return value.ndim >= 1
    return isinstance(value, tuple | list)


# --------------------------------------------------------------------------- specs
class Spec:
    """Checks one value; :meth:`check` returns it coerced or raises ``ValueError``."""

    def check(self, where: str, value: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def noun(self) -> str:
        """What the spec allows, as a noun phrase ("a finite number in [0, 1]")."""
        raise NotImplementedError  # pragma: no cover - abstract

    def describe(self) -> str:
        """What the spec allows, as the tail of an error message ("must be ...")."""
        return "must be " + self.noun()


@dataclass(frozen=True)
class Number(Spec):
    """A finite real number in [lo, hi] (ends open where ``lo_open``/``hi_open``)."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def noun(self) -> str:
        unit = f" [{self.unit}]" if self.unit else ""
        if math.isinf(self.lo) and math.isinf(self.hi):
            return f"a finite number{unit}"
        if math.isinf(self.hi):
            return f"a finite number {'>' if self.lo_open else '>='} {_fmt(self.lo)}{unit}"
        if math.isinf(self.lo):
            return f"a finite number {'<' if self.hi_open else '<='} {_fmt(self.hi)}{unit}"
        left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
        return f"a finite number in {left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}{unit}"

    def inside(self, v: float) -> bool:
        """Whether the (finite float) ``v`` lies in the range."""
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def check(self, where: str, value: Any) -> float:
        if not is_number(value):
            raise fail(where, value, f"{self.describe()} (got a {_type_name(value)})")
        try:
            v = float(value)
        except OverflowError:  # a Python int beyond float range
            raise fail(where, value, self.describe()) from None
        if not math.isfinite(v) or not self.inside(v):
            raise fail(where, value, self.describe())
        return v


@dataclass(frozen=True)
class Integer(Spec):
    """An integer in [lo, hi] (Python or numpy int; never a bool or a float)."""

    lo: int | None = None
    hi: int | None = None

    def noun(self) -> str:
        if self.lo is not None and self.hi is not None:
            return f"an integer in [{self.lo}, {self.hi}]"
        if self.lo is not None:
            return f"an integer >= {self.lo}"
        if self.hi is not None:
            return f"an integer <= {self.hi}"
        return "an integer"

    def check(self, where: str, value: Any) -> int:
        if not is_integer(value):
            raise fail(where, value, f"{self.describe()} (got a {_type_name(value)})")
        v = int(value)
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise fail(where, value, self.describe())
        return v


@dataclass(frozen=True)
class Flag(Spec):
    """``True`` or ``False`` (``bool`` or ``np.bool_``; no strings, no 0/1)."""

    def noun(self) -> str:
        return "True or False"

    def check(self, where: str, value: Any) -> bool:
        if not isinstance(value, bool | np.bool_):
            raise fail(where, value, f"{self.describe()} (got a {_type_name(value)})")
        return bool(value)


@dataclass(frozen=True)
class Text(Spec):
    """A ``str`` (non-empty unless ``allow_empty``)."""

    allow_empty: bool = False

    def noun(self) -> str:
        return "a string" if self.allow_empty else "a non-empty string"

    def check(self, where: str, value: Any) -> str:
        if not isinstance(value, str) or (not value and not self.allow_empty):
            raise fail(where, value, self.describe())
        return value


@dataclass(frozen=True)
class Choice(Spec):
    """One of ``options`` (compared by equality, only against values of their types)."""

    options: tuple[Any, ...]

    def noun(self) -> str:
        return f"one of {list(self.options)}"

    def check(self, where: str, value: Any) -> Any:
        for option in self.options:
            if type(value) is type(option) and value == option:
                return option
        raise fail(where, value, self.describe())


@dataclass(frozen=True)
class Vector(Spec):
    """A sequence of numbers (tuple, list or 1-d array), stored as a tuple of floats.

    Args:
        item: the spec of each entry.
        min_len, max_len: allowed length.
    """

    item: Number = Number()
    min_len: int = 0
    max_len: int | None = None

    def noun(self) -> str:
        size = (f"{self.min_len} to {self.max_len}" if self.max_len is not None
                else f"at least {self.min_len}")
        return f"a tuple, list or 1-d array of {size} numbers, each {self.item.noun()}"

    def check(self, where: str, value: Any) -> tuple[float, ...]:
        if not is_sequence(value) or (isinstance(value, np.ndarray) and value.ndim != 1):
            raise fail(where, value, f"{self.describe()} (got a {_type_name(value)})")
        n = len(value)
        if n < self.min_len or (self.max_len is not None and n > self.max_len):
            raise fail(where, value, f"{self.describe()} (got {n})")
        return tuple(self.item.check(f"{where}[{i}]", v) for i, v in enumerate(value))


@dataclass(frozen=True)
class Interval(Spec):
    """A (low, high) pair with low <= high, both inside ``bounds``; a tuple of floats."""

    bounds: Number = Number()

    def noun(self) -> str:
        return f"a (low, high) pair with low <= high, each {self.bounds.noun()}"

    def check(self, where: str, value: Any) -> tuple[float, float]:
        if not is_flat_pair(value):
            raise fail(where, value, self.describe())
        lo, hi = (self.bounds.check(f"{where}[{i}]", v) for i, v in enumerate(value))
        if lo > hi:
            raise fail(where, value, self.describe())
        return lo, hi


@dataclass(frozen=True)
class Points(Spec):
    """A sequence of (x, y) pairs (or an (n, 2) array), each coordinate ``item``.

    Stored as a tuple of float pairs. ``length`` fixes the number of points (a single
    point, e.g. a path origin, is ``Points(single=True)``: one pair, stored as a pair).
    """

    item: Number = Number(-COORD_MAX, COORD_MAX, unit="m")
    min_len: int = 1
    max_len: int | None = None
    single: bool = False

    def noun(self) -> str:
        coord = self.item.noun()
        if self.single:
            return f"an (x, y) pair of numbers, each {coord}"
        size = (f"{self.min_len} to {self.max_len}" if self.max_len is not None
                else f"at least {self.min_len}")
        return f"a sequence of {size} (x, y) pairs, each coordinate {coord}"

    def _pair(self, where: str, value: Any) -> tuple[float, float]:
        if not is_flat_pair(value):
            raise fail(where, value, f"must be an (x, y) pair of numbers, each "
                                     f"{self.item.noun()}")
        return self.item.check(f"{where}[0]", value[0]), self.item.check(f"{where}[1]", value[1])

    def check(self, where: str, value: Any) -> Any:
        if self.single:
            if not is_sequence(value):
                raise fail(where, value, self.describe())
            return self._pair(where, value)
        if not is_sequence(value) or (isinstance(value, np.ndarray) and value.ndim != 2):
            raise fail(where, value, f"{self.describe()} (got a {_type_name(value)})")
        n = len(value)
        if n < self.min_len or (self.max_len is not None and n > self.max_len):
            raise fail(where, value, f"{self.describe()} (got {n})")
        return tuple(self._pair(f"{where}[{i}]", p) for i, p in enumerate(value))


@dataclass(frozen=True)
class Instance(Spec):
    """An instance of one of ``types`` (returned as is)."""

    types: tuple[type, ...]

    def noun(self) -> str:
        return " or ".join(f"a {t.__name__}" for t in self.types)

    def check(self, where: str, value: Any) -> Any:
        if not isinstance(value, self.types):
            raise fail(where, value, self.describe())
        return value


@dataclass(frozen=True)
class Optional(Spec):
    """``None``, or a value the inner spec accepts."""

    inner: Spec

    def noun(self) -> str:
        return f"None or {self.inner.noun()}"

    def check(self, where: str, value: Any) -> Any:
        return None if value is None else self.inner.check(where, value)


@dataclass(frozen=True)
class AnyOf(Spec):
    """A value one of ``alternatives`` accepts (the first that does; its coercion).

    A field that will take either a number or an object (e.g. a speed given as a
    constant or as a profile) is ``AnyOf((Number(...), Instance((Profile,))))``.
    """

    alternatives: tuple[Spec, ...]

    def noun(self) -> str:
        return ", or ".join(a.noun() for a in self.alternatives)

    def check(self, where: str, value: Any) -> Any:
        for alt in self.alternatives:
            try:
                return alt.check(where, value)
            except ValueError:
                continue
        raise fail(where, value, self.describe())


# --------------------------------------------------------------------------- helpers
def spec(s: Spec) -> Mapping[str, Spec]:
    """Field metadata attaching a spec: ``field(default=1.0, metadata=spec(Number(0, 1)))``."""
    return {SPEC_KEY: s}


def validate_fields(obj: Any) -> None:
    """Check every dataclass field of ``obj`` that has a spec; store the coerced value.

    Errors name ``TypeName.field``. Works on frozen dataclasses (``object.__setattr__``).
    """
    owner = type(obj).__name__
    for f in dataclasses.fields(obj):
        s = f.metadata.get(SPEC_KEY)
        if s is not None:
            object.__setattr__(obj, f.name, s.check(f"{owner}.{f.name}", getattr(obj, f.name)))


def check(where: str, value: Any, s: Spec) -> Any:
    """``s.check(where, value)``: validate one argument (functions and env constructors)."""
    return s.check(where, value)


SEED_RULE = "must be None or an integer >= 0 (a Python or numpy int, not a bool)"


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """The one seed rule of every view: None or an int >= 0; returns it as a Python int."""
    if seed is None:
        return None
    if not is_integer(seed) or seed < 0:
        raise fail(name, seed, SEED_RULE)
    return int(seed)


def check_options(options: Any, name: str = "options") -> Mapping[str, Any] | None:
    """The reset-options rule of every view: None or a mapping (gymnasium's convention;
    the envs read no option)."""
    if options is not None and not isinstance(options, Mapping):
        raise fail(name, options, "must be None or a dict (gymnasium's reset options)")
    return options


def check_finite(where: str, value: Any) -> np.ndarray:
    """``value`` as a float array, every entry finite (ValueError naming ``where``)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise fail(where, value, "must be a number or an array of numbers") from None
    if not np.isfinite(arr).all():
        raise fail(where, value, "must be finite (no NaN or infinity)")
    return arr


def check_sequence_of(where: str, value: Any, what: str) -> Sequence[Any]:
    """A non-empty list/tuple (not a str), for arguments such as lists of scenarios."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) == 0:
        raise fail(where, value, f"must be a non-empty list of {what}")
    return value
