"""Planar paths parameterised by their true arc length (SPEC "Frames and signs", S3).

Every path answers, for an *array* of arc lengths ``sigma`` [m] of any shape, the
position, the unwrapped tangent angle ``theta`` [rad], its cosine and sine, the signed
curvature ``kappa = dtheta/dsigma`` [1/m] (positive for a left turn) and its
derivative ``dkappa = dkappa/dsigma`` [1/m^2].

Three families cover the shipped shapes:

* closed forms: :class:`Line`, :class:`Circle`;
* :class:`Composite` chains of lines, circular arcs and clothoids (e.g. the G2
  racetrack, SPEC S3);
* :class:`ParametricPath` curves c(t) with no closed-form arc length
  (:class:`Sinusoid`, :class:`Lemniscate`, :class:`WaypointSpline`): reparameterised
  to true arc length once at construction (Gauss-Legendre quadrature, Newton
  inversion onto a uniform arc-length grid, cubic Hermite interpolation of t(sigma)
  with exact slopes), verified to ``ARC_LENGTH_TOL`` metres.

Arc length beyond the defined extent: closed paths wrap (one lap has length
``length``; the unwrapped heading grows by ``lap_turn`` per lap), periodic open paths
(the sinusoid) repeat, other open paths continue as straight lines along their end
tangents.

All paths are frozen dataclasses whose fields are their constructor arguments, so a
scenario that holds a path can be compared, hashed into a config digest and logged.
"""

from __future__ import annotations

import math
from abc import ABC
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env import path_kernels as K
from coordpf_env import validate as V
from coordpf_env.arraytypes import FloatArray
from coordpf_env.validate import Flag, Number, Points, spec, validate_fields

TWO_PI = 2.0 * math.pi
#: Accuracy to which tabulated arc length is verified at construction [m].
ARC_LENGTH_TOL = 1e-9
#: Most nodes of an arc-length table (the shipped presets need <= 8192; a curve that
#: needs more is refused at construction rather than tabulated for a minute).
TABLE_NODES_MAX = 2**16


class PathSample(NamedTuple):
    """Path geometry at an array of arc lengths (all fields share its shape)."""

    x: FloatArray
    y: FloatArray
    theta: FloatArray  # unwrapped tangent angle [rad]
    cos_theta: FloatArray
    sin_theta: FloatArray
    kappa: FloatArray  # signed curvature [1/m]
    dkappa: FloatArray  # d kappa / d sigma [1/m^2]


class Pose(NamedTuple):
    """The part of :class:`PathSample` the dynamics need (cheaper for some paths)."""

    x: FloatArray
    y: FloatArray
    cos_theta: FloatArray
    sin_theta: FloatArray
    kappa: FloatArray


def wrap_to_pi(angle: ArrayLike) -> FloatArray:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(angle, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, TWO_PI)


def _finite(name: str, value: float, bound: float = V.COORD_MAX) -> float:
    """A finite number in [-bound, bound] (the shared validator: no bools, no strings)."""
    return float(V.check(name, value, V.Number(-bound, bound)))


def _positive(name: str, value: float, hi: float = V.COORD_MAX) -> float:
    """A finite number in (0, hi] (the shared validator)."""
    return float(V.check(name, value, V.Number(0.0, hi, lo_open=True)))


# Field specs of the path classes (bounds documented in coordpf_env.validate).
_POINT = Points(single=True)
_ANGLE = Number(-V.ANGLE_MAX, V.ANGLE_MAX, unit="rad")
_SIZE = Number(V.SIZE_MIN, V.SIZE_MAX, unit="m")
_FLAG = Flag()


class Path(ABC):
    """A planar curve parameterised by true arc length.

    Attributes:
        length: arc length of the defined extent [m] (one lap for a closed path,
            one period for a periodic path).
        closed: whether the curve returns to its start (sigma wraps modulo length).
    """

    length: float
    closed: bool
    #: the path reduced to arrays for the compiled geometry (set at construction)
    kernel: K.PathKernel
    #: computed fields left out of a scenario's identity
    #: (:func:`coordpf_env.scenario.config_hash`): those whose last digits depend on
    #: the machine (libm, SIMD), not only on the declared fields. A closed form's
    #: ``length`` (a circle's 2 pi r, a chain's sum of segment lengths) is correctly
    #: rounded arithmetic on declared numbers, the same on every IEEE-754 machine.
    identity_omits: ClassVar[tuple[str, ...]] = ()

    def evaluate(self, sigma: ArrayLike) -> PathSample:
        """Geometry at arc lengths ``sigma`` [m] (any shape, any real values).

        Computed by the compiled geometry (:func:`coordpf_env.path_kernels.geometry`),
        the code the simulator's step runs.
        """
        g = K.evaluate(self.kernel, np.asarray(sigma, dtype=np.float64))
        return PathSample(g[0], g[1], g[2], g[3], g[4], g[5], g[6])

    def pose(self, sigma: ArrayLike) -> Pose:
        """Position, tangent and curvature only, at arc lengths ``sigma``."""
        g = K.evaluate(self.kernel, np.asarray(sigma, dtype=np.float64), full=False)
        return Pose(g[0], g[1], g[3], g[4], g[5])

    @property
    def lap_turn(self) -> float:
        """Change of unwrapped heading over one lap/period [rad] (0 for open paths)."""
        return 0.0

    @property
    def theta0(self) -> float:
        """Heading at sigma = 0 [rad]."""
        return float(self.evaluate(np.zeros(1)).theta[0])

    def sample_period(self, max_step: float = 0.05) -> FloatArray:
        """Arc lengths that sample the whole defined extent at most ``max_step`` apart."""
        n = max(int(math.ceil(self.length / max_step)), 16)
        return np.linspace(0.0, self.length, min(n, 200_000) + 1)


# --------------------------------------------------------------------------- closed forms
@dataclass(frozen=True)
class Line(Path):
    """Infinite straight line through ``start`` with heading ``heading`` [rad].

    ``length`` is the nominal extent used for plots and sampling; the line continues
    beyond it in both directions.
    """

    start: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(_POINT))
    heading: float = field(default=0.0, metadata=spec(_ANGLE))
    length: float = field(default=200.0, metadata=spec(
        Number(V.SIZE_MIN, V.COORD_MAX, unit="m")))
    closed: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        validate_fields(self)
        c, sn = math.cos(self.heading), math.sin(self.heading)
        object.__setattr__(self, "kernel", K.path_kernel(
            K.LINE, [self.start[0], self.start[1], self.heading, c, sn]))


@dataclass(frozen=True)
class Circle(Path):
    """Circle of ``radius`` about ``center``; counter-clockwise unless ``clockwise``.

    sigma = 0 sits at polar angle ``start_angle`` [rad] about the centre.
    """

    center: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(_POINT))
    radius: float = field(default=10.0, metadata=spec(_SIZE))
    clockwise: bool = field(default=False, metadata=spec(_FLAG))
    start_angle: float = field(default=0.0, metadata=spec(_ANGLE))
    closed: bool = field(default=True, init=False)
    length: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        validate_fields(self)
        object.__setattr__(self, "length", TWO_PI * self.radius)
        dirn = self.direction
        object.__setattr__(self, "kernel", K.path_kernel(
            K.CIRCLE, [self.center[0], self.center[1], self.radius, dirn, self.start_angle,
                       dirn / self.radius]))

    @property
    def direction(self) -> float:
        """+1 for counter-clockwise, -1 for clockwise."""
        return -1.0 if self.clockwise else 1.0

    @property
    def lap_turn(self) -> float:
        return self.direction * TWO_PI


# --------------------------------------------------------------------------- composite
#: Degree of the per-node Taylor polynomial of a clothoid's position.
CLOTHOID_DEGREE = 8
#: Bound on the Taylor polynomial's truncation error [m]; sets a clothoid's node spacing.
CLOTHOID_TAIL = 1e-13
#: Most nodes one clothoid may need (an extreme curvature or rate is refused).
CLOTHOID_MAX_NODES = 100_000
_CL_X16, _CL_W16 = np.polynomial.legendre.leggauss(16)
_CL_X16, _CL_W16 = 0.5 * (_CL_X16 + 1.0), 0.5 * _CL_W16  # 16-point rule (node table)


def _clothoid_offset(theta: float, kappa: float, g: float, tau: float) -> tuple[float, float]:
    """Displacement int_0^tau (cos, sin)(theta + kappa t + g t^2/2) dt (16-point rule)."""
    t = tau * _CL_X16
    phase = theta + t * (kappa + 0.5 * g * t)
    return tau * float(np.cos(phase) @ _CL_W16), tau * float(np.sin(phase) @ _CL_W16)


def _clothoid_taylor(theta: float, kappa: float, g: float) -> tuple[list[float], list[float]]:
    """Coefficients c_1..c_D of p(tau) - p(0) = sum_m c_m tau^m (x and y parts).

    p' = E = exp(i phi), phi = theta + kappa t + g t^2/2, so E' = i (kappa + g t) E and
    E's Taylor coefficients obey (n + 1) a_{n+1} = i (kappa a_n + g a_{n-1}), a_0 = e^{i theta};
    c_m = a_{m-1} / m.
    """
    a = [complex(math.cos(theta), math.sin(theta))]
    for n in range(CLOTHOID_DEGREE - 1):
        a.append(1j * (kappa * a[n] + (g * a[n - 1] if n > 0 else 0.0)) / (n + 1))
    c = [a[m - 1] / m for m in range(1, CLOTHOID_DEGREE + 1)]
    return [z.real for z in c], [z.imag for z in c]


def _taylor_tail(h: float, kappa_max: float, g_abs: float) -> float:
    """Bound on the omitted terms of :func:`_clothoid_taylor` over a step of h [m].

    |a_n| <= b_n, the coefficients of the majorant exp(K t + G t^2/2) (K = max |kappa|,
    G = |g|): (n + 1) b_{n+1} = K b_n + G b_{n-1}; the tail is sum_{n >= D} b_n h^(n+1)/(n+1).
    """
    b_prev, b, tail = 0.0, 1.0, 0.0
    for n in range(CLOTHOID_DEGREE + 40):
        if n >= CLOTHOID_DEGREE:
            tail += b * h ** (n + 1) / (n + 1)
        b_prev, b = b, (kappa_max * b + g_abs * b_prev) / (n + 1)
    return tail


def _clothoid_node_count(length: float, kappa_max: float, g_abs: float) -> int:
    """Fewest equal node intervals whose Taylor tail is below :data:`CLOTHOID_TAIL`."""
    if _taylor_tail(length, kappa_max, g_abs) <= CLOTHOID_TAIL:
        return 1
    lo, hi = 0.0, length  # bisection on the step: the tail grows with h
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _taylor_tail(mid, kappa_max, g_abs) <= CLOTHOID_TAIL else (lo, mid)
    return math.ceil(length / lo) if lo > 0.0 else CLOTHOID_MAX_NODES + 1


@dataclass(frozen=True)
class Composite(Path):
    """A chain of straight lines, circular arcs and clothoids (SPEC S3), tangent-continuous.

    Segments, in order, each starting where the previous one ends, with its heading:

    * ``("line", length)``;
    * ``("arc", radius, turn)``: ``turn`` [rad] signed, positive = left, non-zero;
    * ``("clothoid", length, kappa_end)``: curvature linear in arc length, from the
      previous segment's end curvature (0 before the first segment) to ``kappa_end``
      [1/m], i.e. kappa(u) = kappa0 + g u, theta(u) = theta0 + kappa0 u + g u^2/2 with
      g = (kappa_end - kappa0) / length.

    Lengths and radii must be > 0. A chain is curvature-continuous (G2) where each
    change of curvature goes through a clothoid (:func:`clothoid_transitions` builds
    one from a line/arc chain); SPEC S3 requires it of the shipped paths.

    Evaluation. Lines and arcs have closed forms; heading and curvature are exact
    everywhere (a clothoid is parameterised by arc length natively). A clothoid's
    position is a Fresnel-type integral with no closed form in elementary functions: it
    is tabulated at construction at equally spaced nodes (16-point Gauss-Legendre node
    to node) and evaluated from the node below by its Taylor polynomial of degree
    :data:`CLOTHOID_DEGREE` (8), whose coefficients are tabulated too. The position is
    entire in arc length and the spacing is the largest for which a majorant of the
    omitted terms stays below :data:`CLOTHOID_TAIL` (1e-13 m): about 1.3 m on the
    racetrack's clothoids. So positions are exact to ~1e-13 m plus rounding, and
    evaluation needs no trigonometry beyond the tangent's cos/sin (the simulator calls
    :meth:`pose` four times per RK4 step).

    Args:
        segments: the segment tuples above.
        start: start point; ``heading``: start heading [rad].
        closed: if True the chain must end where it started, with the same heading
            modulo 2*pi (checked to 1e-6 m and rad), and sigma wraps.
    """

    segments: tuple[tuple[object, ...], ...] = (("line", 10.0),)
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    closed: bool = False
    length: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", V.check("Composite.start", self.start, _POINT))
        object.__setattr__(self, "heading", V.check("Composite.heading", self.heading, _ANGLE))
        object.__setattr__(self, "closed", V.check("Composite.closed", self.closed, _FLAG))
        if len(self.segments) == 0:
            raise ValueError("Composite.segments must hold at least one segment, got ()")
        x, y, th = self.start[0], self.start[1], self.heading
        nodes = []  # (sigma, x, y, theta, kappa, g) where a closed form or a polynomial starts
        poly = []  # (x, y) Taylor coefficients per node (zeros on lines and arcs)
        zero = [0.0] * CLOTHOID_DEGREE
        starts = []
        s0, kap_end = 0.0, 0.0
        for i, seg in enumerate(self.segments):
            ln, kap, g, kap_end = self._parse(i, seg, kap_end)
            starts.append(s0)
            if g == 0.0:
                nodes.append((s0, x, y, th, kap, 0.0))
                poly.append((zero, zero))
                x, y, th = self._advance(x, y, th, kap, ln)
            else:
                n = _clothoid_node_count(ln, max(abs(kap), abs(kap_end)), abs(g))
                if n > CLOTHOID_MAX_NODES:
                    raise ValueError(
                        f"Composite.segments[{i}] clothoid of {ln:.6g} m from curvature "
                        f"{kap:.6g} to {kap_end:.6g} 1/m needs {n} table nodes, more than "
                        f"{CLOTHOID_MAX_NODES}: use curvatures and rates of a vehicle path")
                h = ln / n
                for j in range(n):
                    u = j * h
                    th_j, kap_j = th + u * (kap + 0.5 * g * u), kap + g * u
                    nodes.append((s0 + u, x, y, th_j, kap_j, g))
                    poly.append(_clothoid_taylor(th_j, kap_j, g))
                    dx, dy = _clothoid_offset(th_j, kap_j, g, h)
                    x, y = x + dx, y + dy
                th = th + ln * (kap + 0.5 * g * ln)
            s0 += ln
        object.__setattr__(self, "length", s0)
        table = np.array(nodes, dtype=np.float64)
        # cos/sin of each node's heading, tabulated (columns 6, 7)
        table = np.column_stack([table, np.cos(table[:, 3]), np.sin(table[:, 3])])
        object.__setattr__(self, "_starts", tuple(starts))
        object.__setattr__(self, "_end", (x, y, th))
        turn_total = th - self.heading
        if self.closed:
            gap = math.hypot(x - self.start[0], y - self.start[1])
            k = round(turn_total / TWO_PI)
            if gap > 1e-6 or abs(turn_total - k * TWO_PI) > 1e-6:
                raise ValueError(
                    f"Composite.closed=True but the chain ends {gap:.3g} m from its start "
                    f"with heading off by {turn_total - k * TWO_PI:.3g} rad"
                )
            object.__setattr__(self, "_lap_turn", k * TWO_PI)
        else:
            object.__setattr__(self, "_lap_turn", 0.0)
        bins = self._node_bins(table[:, 0], s0)
        inv_width, bin_start, bin_next = bins if bins is not None else (0.0, None, None)
        object.__setattr__(self, "kernel", K.path_kernel(
            K.COMPOSITE, [float(self.closed), s0, self._lap_turn,  # type: ignore[attr-defined]
                          float(bins is not None),
                          inv_width],
            ta=table, tb=np.array(poly, dtype=np.float64), tc=bin_next, td=table[:, 0],
            ie=bin_start))

    @staticmethod
    def _parse(i: int, seg: tuple[object, ...], kap_prev: float
               ) -> tuple[float, float, float, float]:
        """(length, start curvature, g, end curvature) of segment ``i``, validated."""
        name = f"Composite.segments[{i}]"
        kind = seg[0] if isinstance(seg, tuple | list) and len(seg) > 0 else None
        if kind == "line" and len(seg) == 2:
            return _positive(f"{name} length", seg[1]), 0.0, 0.0, 0.0  # type: ignore[arg-type]
        if kind == "arc" and len(seg) == 3:
            rad = _positive(f"{name} radius", seg[1])  # type: ignore[arg-type]
            turn = _finite(f"{name} turn", seg[2])  # type: ignore[arg-type]
            if turn == 0.0:
                raise ValueError(f"{name} turn must be non-zero, got 0")
            kap = math.copysign(1.0 / rad, turn)
            return rad * abs(turn), kap, 0.0, kap
        if kind == "clothoid" and len(seg) == 3:
            ln = _positive(f"{name} length", seg[1])  # type: ignore[arg-type]
            kap_end = _finite(f"{name} kappa_end", seg[2])  # type: ignore[arg-type]
            return ln, kap_prev, (kap_end - kap_prev) / ln, kap_end
        raise ValueError(
            f"{name} must be ('line', length), ('arc', radius, turn) or "
            f"('clothoid', length, kappa_end), got {seg!r}"
        )

    @staticmethod
    def _node_bins(node_sigma: FloatArray, length: float
                   ) -> tuple[float, np.ndarray, FloatArray] | None:
        """Uniform bins for the node lookup: (1 / width, node at each bin start, next node
        sigma), or None (binary search) if the bins would be too many.

        Bins are half the shortest node interval wide, so the node below any sigma is
        within one of the node at its bin's start, even when sigma / width rounds into
        a neighbouring bin.
        """
        width = 0.5 * float(np.min(np.diff(np.append(node_sigma, length))))
        count = int(length / width) + 2
        if count > 1_000_000:
            return None
        start = np.searchsorted(node_sigma, np.arange(count) * width, side="right") - 1
        return 1.0 / width, start.astype(np.intp), np.append(node_sigma[1:], np.inf)

    @staticmethod
    def _advance(x: float, y: float, th: float, kap: float, ln: float) -> tuple[float, ...]:
        if kap == 0.0:
            return x + ln * math.cos(th), y + ln * math.sin(th), th
        th1 = th + kap * ln
        return (
            x + (math.sin(th1) - math.sin(th)) / kap,
            y - (math.cos(th1) - math.cos(th)) / kap,
            th1,
        )

    @property
    def lap_turn(self) -> float:
        return float(self._lap_turn)  # type: ignore[attr-defined]

    @property
    def joins(self) -> tuple[float, ...]:
        """Arc length at which each segment starts [m] (0 first), then ``length``."""
        return (*self._starts, self.length)  # type: ignore[attr-defined]


def clothoid_transitions(segments: tuple[tuple[object, ...], ...], transition: float,
                         closed: bool = False) -> tuple[tuple[object, ...], ...]:
    """Make a line/arc chain curvature-continuous (G2, SPEC S3) with clothoids.

    Every join where the curvature changes becomes a clothoid of ``transition`` m
    centred on it: half of it is taken from the end of the segment before, half from
    the start of the segment after (a line shortens, an arc keeps its radius and loses
    turn). The clothoid turns by exactly what the two halves did, so the chain's total
    length and total turn are unchanged; the curve departs from the G1 chain by
    O(transition^2 delta kappa) (a straight-to-arc transition shifts the arc by
    transition^2 / (24 radius) away from the straight), and ``transition = 0`` returns
    the chain unchanged (G1).

    Args:
        segments: ``("line", length)`` and ``("arc", radius, turn)`` tuples, as for
            :class:`Composite`.
        transition: clothoid length [m], >= 0.
        closed: the chain is closed: its lap join (last segment to first) gets a
            transition too, placed at the end of the returned chain, which therefore
            starts ``transition / 2`` further along the curve (where what is left of
            the first segment begins). Position closure is preserved when the joins'
            displacements cancel, e.g. by symmetry (:func:`racetrack`); otherwise
            :class:`Composite` reports the gap.

    Returns:
        The segments for :class:`Composite`, clothoids included.

    Raises:
        ValueError: a segment that is not a line or an arc, a transition < 0, or a
            segment shorter than the transitions that take from it.
    """
    tr = _finite("clothoid_transitions transition", transition)
    if tr < 0.0:
        raise ValueError(f"clothoid_transitions transition must be >= 0 m, got {transition!r}")
    lengths, curv = [], []
    for i, seg in enumerate(segments):
        if not isinstance(seg, tuple | list) or len(seg) == 0 or seg[0] not in ("line", "arc"):
            raise ValueError(f"clothoid_transitions segments[{i}] must be ('line', length) or "
                             f"('arc', radius, turn), got {seg!r}")
        ln, kap, _, _ = Composite._parse(i, seg, 0.0)
        lengths.append(ln)
        curv.append(kap)
    if tr == 0.0:
        return tuple(segments)
    n = len(segments)
    nxt = [(i + 1) % n if closed else i + 1 for i in range(n)]
    after = [nxt[i] < n and curv[i] != curv[nxt[i]] for i in range(n)]  # clothoid after i
    out: list[tuple[object, ...]] = []
    for i, seg in enumerate(segments):
        trim = 0.5 * tr * (after[i - 1] + after[i])  # after[-1] is False on an open chain
        if trim >= lengths[i]:
            raise ValueError(
                f"clothoid_transitions segments[{i}] is {lengths[i]:.6g} m long but its "
                f"transitions take {trim:.6g} m of it (transition {tr:.6g} m, half per join); "
                f"allowed: a transition below {tr * lengths[i] / trim:.6g} m here")
        if seg[0] == "line":
            out.append(("line", lengths[i] - trim))
        else:
            turn = float(seg[2])  # type: ignore[arg-type]
            out.append(("arc", float(seg[1]), turn - math.copysign(trim * abs(curv[i]), turn)))  # type: ignore[arg-type]
        if after[i]:
            out.append(("clothoid", tr, curv[nxt[i]]))
    return tuple(out)


#: Default clothoid length of :func:`racetrack` [m] (SPEC S3: G2 joins).
RACETRACK_TRANSITION = 15.0


def racetrack(straight: float = 60.0, radius: float = 20.0, start: tuple[float, float] = (0.0, 0.0),
              heading: float = 0.0, clockwise: bool = False,
              transition: float = RACETRACK_TRANSITION) -> Composite:
    """Closed stadium: two straights of ``straight`` m and two half turns of ``radius`` m.

    G2 (SPEC S3): each of the four straight/arc joins is a clothoid of ``transition`` m
    centred on it (:func:`clothoid_transitions`), so the lap length stays
    2 straight + 2 pi radius, the pure straights are ``straight - transition`` long and
    each arc turns by pi - transition / radius, and the stadium is
    2 (radius + transition^2 / (24 radius)) wide (50.75 m for the preset's 25 m and 15 m).
    The second half is the first rotated by pi, so the chain closes by symmetry.
    sigma = 0 sits at ``start`` with heading
    ``heading`` where the first pure straight begins. ``transition = 0`` gives the
    tangent-continuous (G1) stadium whose curvature jumps at the joins (a stress case
    only), sigma = 0 where its first straight begins.

    Raises:
        ValueError: non-positive ``straight`` or ``radius``, or ``transition`` outside
            [0, min(straight, pi radius)).
    """
    straight = _positive("racetrack.straight", straight)
    radius = _positive("racetrack.radius", radius)
    tr = _finite("racetrack.transition", transition)
    top = min(straight, math.pi * radius)
    if not 0.0 <= tr < top:
        raise ValueError(f"racetrack.transition must be in [0, min(straight, pi radius)) = "
                         f"[0, {top:.6g}) m, got {transition!r}")
    clockwise = V.check("racetrack.clockwise", clockwise, _FLAG)
    turn = -math.pi if clockwise else math.pi
    g1 = (("line", straight), ("arc", radius, turn), ("line", straight), ("arc", radius, turn))
    return Composite(segments=clothoid_transitions(g1, tr, closed=True), start=start,
                     heading=heading, closed=True)


# --------------------------------------------------------------------------- parametric
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


class ParametricPath(Path):
    """A curve c(t), t in [t0, t1], reparameterised to arc length at construction.

    Subclasses set ``_curve_spec`` (the curve's kind and parameters for the compiled
    :func:`~coordpf_env.path_kernels.curve`, which evaluates c and its first three
    t-derivatives) and call :meth:`_build_table` from ``__post_init__``. The path is
    closed, periodic (repeats with a translation, e.g. a sinusoid) or open
    (straight continuation beyond its ends).
    """

    #: the arc length is a quadrature of sin/cos/sqrt of the curve (machine-dependent digits)
    identity_omits: ClassVar[tuple[str, ...]] = ("length",)

    _t0: float
    _t1: float
    _periodic_shift: tuple[float, float] | None  # translation per period, None if not periodic
    #: the curve's parameters (fp with its kind at index 8, tb, td) for the compiled curve
    _curve_spec: tuple[np.ndarray, np.ndarray | None, np.ndarray | None]

    @staticmethod
    def _spec(kind: int, params: list[float], tb: np.ndarray | None = None,
              td: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """A ``_curve_spec`` from the curve kind and its parameters."""
        fp = np.zeros(K.CURVE_PARAMS + 9)
        fp[8] = kind
        fp[K.CURVE_PARAMS:K.CURVE_PARAMS + len(params)] = params
        return fp, tb, td

    def _kernel(self, h: float = 1.0, n: int = 1, hermite: np.ndarray | None = None,
                theta: np.ndarray | None = None, total: float = 0.0) -> K.PathKernel:
        """The compiled kernel of the curve (and, once tabulated, of the arc-length path)."""
        fp, tb, td = self._curve_spec
        fp = fp.copy()
        shift = self._periodic_shift
        fp[:8] = [float(self.closed or shift is not None), total, h, n,
                  self.lap_turn if theta is not None else 0.0, float(shift is not None),
                  *(shift or (0.0, 0.0))]
        return K.path_kernel(K.PARAMETRIC, fp, ta=hermite, tb=tb, tc=theta, td=td)

    def _curve(self, t: FloatArray) -> tuple[FloatArray, ...]:
        """(x, y, x', y', x'', y'', x''', y''') at parameter values t (compiled)."""
        return K.evaluate_curve(self._kernel(), t)

    def _speed(self, t: FloatArray) -> FloatArray:
        c = self._curve(t)
        return np.hypot(c[2], c[3])

    def _arc(self, ta: FloatArray, tb: FloatArray) -> FloatArray:
        """Arc length from ta to tb by 8-point Gauss-Legendre (elementwise)."""
        half = 0.5 * (tb - ta)
        mid = 0.5 * (tb + ta)
        pts = mid[..., None] + half[..., None] * _GL_X
        return half * (self._speed(pts) @ _GL_W)

    def _build_table(self, name: str, value: object = None) -> None:
        """Tabulate t(sigma); errors name ``name`` and show ``value`` (default: the path)."""
        shown = self if value is None else value
        t0, t1 = self._t0, self._t1
        fine = np.linspace(t0, t1, 4097)
        speed = self._speed(fine)
        if not np.all(np.isfinite(speed)) or speed.min() <= 1e-9 * max(speed.max(), 1.0):
            raise V.fail(name, shown, f"is degenerate: its tangent vanishes (speed min "
                                      f"{speed.min():.3g}); the curve must be regular")
        sig_fine = np.concatenate([[0.0], np.cumsum(self._arc(fine[:-1], fine[1:]))])
        total = float(sig_fine[-1])
        n = 1024
        while True:
            h = total / n
            sig_nodes = np.arange(n + 1, dtype=np.float64) * h
            t_nodes = self._invert(sig_nodes, fine, sig_fine)
            self._set_nodes(total, h, t_nodes)
            mids = (np.arange(n, dtype=np.float64) + 0.5) * h
            t_mid = self._t_of_sigma(mids)
            k = np.clip(np.searchsorted(fine, t_mid) - 1, 0, len(fine) - 2)
            err = np.abs(sig_fine[k] + self._arc(fine[k], t_mid) - mids)
            if err.max() <= ARC_LENGTH_TOL or n >= TABLE_NODES_MAX:
                break
            n *= 2
        if err.max() > ARC_LENGTH_TOL:
            raise V.fail(name, shown, f"bends too sharply for its size: its arc-length table "
                                      f"does not reach {ARC_LENGTH_TOL} m with {n} nodes "
                                      "(smooth the curve, e.g. spread the waypoints evenly)")
        object.__setattr__(self, "length", total)
        object.__setattr__(self, "_table_error", float(err.max()))
        c = self._curve(t_nodes)
        theta = np.unwrap(np.arctan2(c[3], c[2]))
        object.__setattr__(self, "_theta_nodes", theta)
        object.__setattr__(self, "_lap_turn_value", float(theta[-1] - theta[0]))
        if self.closed or self._periodic_shift is not None:
            turn = float(theta[-1] - theta[0])
            if abs(turn - TWO_PI * round(turn / TWO_PI)) > 1e-6:
                raise ValueError(f"{name}: a closed/periodic curve must turn by a multiple "
                                 f"of 2*pi per period, turns {turn:.6g} rad")
            object.__setattr__(self, "_lap_turn_value", TWO_PI * round(turn / TWO_PI))
        object.__setattr__(self, "kernel", self._kernel(h, n, self._hermite, theta, total))  # type: ignore[attr-defined]

    def _invert(self, targets: FloatArray, fine: FloatArray, sig_fine: FloatArray) -> FloatArray:
        t = np.interp(targets, sig_fine, fine)
        for _ in range(6):
            k = np.clip(np.searchsorted(fine, t) - 1, 0, len(fine) - 2)
            resid = sig_fine[k] + self._arc(fine[k], t) - targets
            t = np.clip(t - resid / self._speed(t), self._t0, self._t1)
        return t

    def _set_nodes(self, total: float, h: float, t_nodes: FloatArray) -> None:
        object.__setattr__(self, "_h", h)
        object.__setattr__(self, "_n", len(t_nodes) - 1)
        object.__setattr__(self, "_t_nodes", t_nodes)
        # cubic Hermite of t(sigma) per interval, as power-basis coefficients in tau in [0, 1]
        m = h / self._speed(t_nodes)  # exact slopes dt/dtau
        t0, t1, m0, m1 = t_nodes[:-1], t_nodes[1:], m[:-1], m[1:]
        coef = np.stack([t0, m0, 3 * (t1 - t0) - 2 * m0 - m1, 2 * (t0 - t1) + m0 + m1], axis=-1)
        object.__setattr__(self, "_hermite", coef)  # (n, 4)

    def _t_of_sigma(self, u: FloatArray) -> FloatArray:
        """Cubic Hermite interpolation of t(sigma) on the uniform grid, u in [0, length]
        (the compiled :func:`~coordpf_env.path_kernels.hermite`)."""
        kernel = self._kernel(self._h, self._n, self._hermite)  # type: ignore[attr-defined]
        return K.evaluate_hermite(kernel, u)

    @property
    def lap_turn(self) -> float:
        return float(self._lap_turn_value) if self.closed else 0.0  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Sinusoid(ParametricPath):
    """y' = amplitude * sin(2*pi*x'/wavelength) in a frame at ``origin`` rotated by
    ``heading``; infinite and periodic (``length`` is one wavelength's arc length).

    amplitude, wavelength in [0.1, 1e4] m with amplitude <= wavelength / 2."""

    amplitude: float = field(default=10.0, metadata=spec(_SIZE))
    wavelength: float = field(default=80.0, metadata=spec(_SIZE))
    origin: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(_POINT))
    heading: float = field(default=0.0, metadata=spec(_ANGLE))
    closed: bool = field(default=False, init=False)
    length: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.amplitude > 0.5 * self.wavelength:
            raise V.fail("Sinusoid.amplitude", self.amplitude,
                         f"must be <= wavelength / 2 = {0.5 * self.wavelength:g} m (wavelength = "
                         f"{self.wavelength!r} m; steepest slope pi: steeper curves cannot be "
                         "tabulated to arc length)")
        object.__setattr__(self, "_t0", 0.0)
        object.__setattr__(self, "_t1", self.wavelength)
        c, s = math.cos(self.heading), math.sin(self.heading)
        object.__setattr__(self, "_periodic_shift", (self.wavelength * c, self.wavelength * s))
        # local frame (t, A sin wt), rotated by the heading (c, s), shifted to the origin
        w, a = TWO_PI / self.wavelength, self.amplitude
        object.__setattr__(self, "_curve_spec", self._spec(
            K.SINUSOID, [w, self.origin[0], self.origin[1], c, s, a, a * w, -a * w * w,
                         -a * w**3]))
        self._build_table("Sinusoid")


@dataclass(frozen=True)
class Lemniscate(ParametricPath):
    """Lemniscate of Gerono (figure eight): x = cx + a cos t, y = cy + b sin t cos t.

    Closed; sigma = 0 at the rightmost point heading north (+y); total turn per lap 0.
    a, b in [0.1, 1e4] m with a / 2 <= b <= 2 a.
    """

    a: float = field(default=60.0, metadata=spec(_SIZE))
    b: float = field(default=60.0, metadata=spec(_SIZE))
    center: tuple[float, float] = field(default=(0.0, 0.0), metadata=spec(_POINT))
    closed: bool = field(default=True, init=False)
    length: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        validate_fields(self)
        if not 0.5 <= self.a / self.b <= 2.0:
            raise V.fail("Lemniscate.b", self.b, f"must lie in [a / 2, 2 a] = [{0.5 * self.a:g}, "
                                                 f"{2.0 * self.a:g}] m (a = {self.a!r} m): "
                                                 "flatter figure eights cannot be tabulated")
        object.__setattr__(self, "_t0", 0.0)
        object.__setattr__(self, "_t1", TWO_PI)
        object.__setattr__(self, "_periodic_shift", None)
        object.__setattr__(self, "_curve_spec", self._spec(
            K.LEMNISCATE, [self.a, self.b, self.center[0], self.center[1]]))
        self._build_table("Lemniscate")


@dataclass(frozen=True)
class WaypointSpline(ParametricPath):
    """Cubic spline through user waypoints, chord-length parameterised.

    ``closed=True`` gives a periodic C2 spline through the points (the last joins
    the first); otherwise a natural spline (zero curvature at both ends, continued
    by straight lines). Curvature is C0 and its derivative piecewise constant
    between waypoints (cubic pieces).

    Raises:
        ValueError: fewer than 2 (open) / 3 (closed) or more than 1000 points,
            non-finite or ragged points, points spanning more than 1e4 m, repeated
            consecutive points, a curve whose tangent vanishes, or one that bends too
            sharply to tabulate (:data:`TABLE_NODES_MAX`).
    """

    points: tuple[tuple[float, float], ...] = field(
        default=((0.0, 0.0), (10.0, 0.0)),
        metadata=spec(Points(min_len=2, max_len=V.WAYPOINTS_MAX)))
    closed: bool = field(default=False, metadata=spec(_FLAG))
    length: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        validate_fields(self)
        pts = np.array(self.points, dtype=np.float64)
        extent = float(np.max(np.ptp(pts, axis=0)))
        if extent > V.SIZE_MAX:
            raise V.fail("WaypointSpline.points", self.points,
                         f"must span at most {V.SIZE_MAX:g} m in x and in y (spans {extent:g} m)")
        if self.closed and len(pts) > 3 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]  # tolerate an explicitly repeated first point
        if self.closed and len(pts) < 3:
            raise V.fail("WaypointSpline.points", self.points,
                         "must hold at least 3 distinct (x, y) pairs for closed=True")
        loop = np.vstack([pts, pts[:1]]) if self.closed else pts
        chords = np.hypot(*np.diff(loop, axis=0).T)
        if np.any(chords <= 1e-9 * max(1.0, float(np.max(chords)))):
            i = int(np.argmin(chords))
            raise V.fail("WaypointSpline.points", self.points,
                         f"is degenerate: points {i} and {(i + 1) % len(pts)} coincide")
        object.__setattr__(self, "points", tuple(map(tuple, pts.tolist())))
        knots = np.concatenate([[0.0], np.cumsum(chords)])
        coef = np.stack([self._spline_coefficients(knots, loop[:, k]) for k in range(2)])
        object.__setattr__(self, "_t0", 0.0)
        object.__setattr__(self, "_t1", float(knots[-1]))
        object.__setattr__(self, "_periodic_shift", None)
        object.__setattr__(self, "_curve_spec", self._spec(K.SPLINE, [], tb=coef, td=knots))
        self._build_table("WaypointSpline.points", self.points)

    def _spline_coefficients(self, knots: FloatArray, vals: FloatArray) -> FloatArray:
        """Per-segment (a, b, c, d) of a + b u + c u^2 + d u^3, natural or periodic."""
        h = np.diff(knots)
        m = len(h)
        A = np.zeros((m + 1, m + 1))
        rhs = np.zeros(m + 1)
        for i in range(1, m):
            A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            rhs[i] = 3 * ((vals[i + 1] - vals[i]) / h[i] - (vals[i] - vals[i - 1]) / h[i - 1])
        if self.closed:  # second derivative periodic: M0 = Mm, and continuity at the join
            A[0, 0], A[0, m] = 1.0, -1.0
            A[m, m - 1], A[m, m], A[m, 0], A[m, 1] = h[m - 1], 2 * (h[m - 1] + h[0]), 0.0, h[0]
            rhs[m] = 3 * ((vals[1] - vals[0]) / h[0] - (vals[m] - vals[m - 1]) / h[m - 1])
        else:
            A[0, 0] = A[m, m] = 1.0
        c = np.linalg.solve(A, rhs)  # c_i = half the second derivative at knot i
        a = vals[:-1]
        b = (vals[1:] - vals[:-1]) / h - h * (2 * c[:-1] + c[1:]) / 3
        d = (c[1:] - c[:-1]) / (3 * h)
        return np.stack([a, b, c[:-1], d], axis=1)
