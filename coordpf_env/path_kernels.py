"""Compiled path geometry: the one implementation of every path's evaluation (S3 frames).

Each :class:`~coordpf_env.paths.Path` is reduced at construction to a
:class:`PathKernel` (a kind code and its arrays); :func:`geometry` evaluates one arc
length of any kind, in compiled code, and is what the simulator's fused step calls
(four times per RK4 step, twice more per frame). The array methods
``Path.evaluate``/``Path.pose`` call :func:`sample`, the same function in a loop, so the
geometry is written once. Conventions (``coordpf_env.paths``): true arc length sigma
[m]; returns (x, y, theta (unwrapped), cos theta, sin theta, kappa, dkappa); closed
paths wrap, periodic ones repeat with a shift, open ones continue straight along their
end tangents; a NaN arc length gives NaN everywhere.

Kinds and their arrays (``fp`` the float parameters; unused arrays are 1-element):

- ``LINE``: fp = (x0, y0, heading, cos, sin).
- ``CIRCLE``: fp = (cx, cy, radius, direction +-1, start angle, direction / radius).
- ``COMPOSITE``: lines, arcs and clothoids from a node table ``ta`` (rows: sigma, x, y,
  theta, kappa, g, cos theta, sin theta), the clothoids' Taylor coefficients ``tb``
  (node, x/y, degree), node arc lengths ``td``, and the uniform lookup bins (``ie``:
  node at each bin start; ``tc``: the next node's sigma); fp = (closed, length,
  lap turn, has bins, 1 / bin width).
- ``PARAMETRIC``: a curve c(t) reparameterised to arc length: the cubic Hermite
  table of t(sigma) ``ta`` (interval, power-basis coefficient), node headings ``tc``;
  fp = (periodic, length, node spacing h, intervals n, lap turn, has shift, shift x,
  shift y, curve kind, 0, curve parameters from index :data:`CURVE_PARAMS`) with the
  curve kinds ``SINUSOID``, ``LEMNISCATE``, ``SPLINE`` (spline: knots ``td``,
  coefficients ``tb`` (x/y, segment, power)).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from coordpf_env.jit import njit

LINE, CIRCLE, COMPOSITE, PARAMETRIC = 0, 1, 2, 3
SINUSOID, LEMNISCATE, SPLINE = 0, 1, 2
#: index of the first curve parameter in a parametric path's ``fp``
CURVE_PARAMS = 10
TWO_PI = 2.0 * math.pi


class PathKernel(NamedTuple):
    """A path reduced to arrays for the compiled geometry (module docstring)."""

    kind: int
    fp: np.ndarray  # float64 (P,)
    ta: np.ndarray  # float64 2-D
    tb: np.ndarray  # float64 3-D
    tc: np.ndarray  # float64 1-D
    td: np.ndarray  # float64 1-D
    ie: np.ndarray  # int64 1-D


def path_kernel(kind: int, fp: list[float] | np.ndarray, ta: np.ndarray | None = None,
                tb: np.ndarray | None = None, tc: np.ndarray | None = None,
                td: np.ndarray | None = None, ie: np.ndarray | None = None) -> PathKernel:
    """A :class:`PathKernel` with contiguous arrays of the kernel's dtypes (1-element
    placeholders for the unused ones, so every kind compiles to one signature)."""
    def f(a: np.ndarray | None, ndim: int) -> np.ndarray:
        if a is None:
            return np.zeros((1,) * ndim)
        return np.ascontiguousarray(a, dtype=np.float64)
    idx = (np.zeros(1, dtype=np.int64) if ie is None
           else np.ascontiguousarray(ie, dtype=np.int64))
    return PathKernel(kind, np.ascontiguousarray(fp, dtype=np.float64), f(ta, 2), f(tb, 3),
                      f(tc, 1), f(td, 1), idx)


@njit
def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] (the scalar of ``paths.wrap_to_pi``)."""
    return math.pi - np.mod(math.pi - a, TWO_PI)


@njit
def curve(fp: np.ndarray, tb: np.ndarray, td: np.ndarray, t: float
          ) -> tuple[float, float, float, float, float, float, float, float]:
    """A parametric curve and its first three t-derivatives at t:
    (x, y, x', y', x'', y'', x''', y''')."""
    kind = int(fp[8])
    p = CURVE_PARAMS
    if kind == SINUSOID:  # local (t, A sin wt), rotated by the heading, shifted
        w, ox, oy, c, s = fp[p], fp[p + 1], fp[p + 2], fp[p + 3], fp[p + 4]
        a, aw, aww, awww = fp[p + 5], fp[p + 6], fp[p + 7], fp[p + 8]
        sw, cw = math.sin(w * t), math.cos(w * t)
        ly, ldy = a * sw, aw * cw
        lddy, ldddy = aww * sw, awww * cw
        return (ox + c * t - s * ly, oy + s * t + c * ly, c - s * ldy, s + c * ldy,
                -s * lddy, c * lddy, -s * ldddy, c * ldddy)
    if kind == LEMNISCATE:  # Gerono: (cx + a cos t, cy + b sin t cos t)
        a, b, cx, cy = fp[p], fp[p + 1], fp[p + 2], fp[p + 3]
        ct, st = math.cos(t), math.sin(t)
        c2, s2 = math.cos(2 * t), math.sin(2 * t)
        return (cx + a * ct, cy + 0.5 * b * s2, -a * st, b * c2, -a * ct, -2 * b * s2,
                a * st, -4 * b * c2)
    # SPLINE: cubic pieces a + b u + c u^2 + d u^3 between knots td
    seg = np.searchsorted(td, t, side="right") - 1
    seg = min(max(seg, 0), td.shape[0] - 2)
    u = t - td[seg]
    out = np.empty(8)
    for k in range(2):
        a, b, c, d = tb[k, seg, 0], tb[k, seg, 1], tb[k, seg, 2], tb[k, seg, 3]
        out[k] = a + u * (b + u * (c + u * d))
        out[2 + k] = b + u * (2 * c + 3 * d * u)
        out[4 + k] = 2 * c + 6 * d * u
        out[6 + k] = 6 * d
    return out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7]


@njit
def node_below(fp: np.ndarray, ta: np.ndarray, tc: np.ndarray, td: np.ndarray,
               ie: np.ndarray, u: float) -> int:
    """Index of a composite's last node at or below u in [0, length] (not NaN)."""
    if fp[3] != 0.0:  # uniform bins: the node below u is within one of the bin's
        b = min(max(int(u * fp[4]), 0), ie.shape[0] - 1)
        j = ie[b]
        if u >= tc[j]:
            j += 1
        if u < ta[j, 0]:
            j -= 1
        return j
    return min(max(np.searchsorted(td, u, side="right") - 1, 0), ta.shape[0] - 1)


@njit
def _node_indices(fp: np.ndarray, ta: np.ndarray, tc: np.ndarray, td: np.ndarray,
                  ie: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        out[i] = node_below(fp, ta, tc, td, ie, u[i])


def node_indices(kernel: PathKernel, u: np.ndarray) -> np.ndarray:
    """:func:`node_below` of a composite path at each of ``u`` (1-D, in [0, length])."""
    uu = np.ascontiguousarray(u, dtype=np.float64)
    out = np.empty(uu.size, dtype=np.int64)
    _node_indices(kernel.fp, kernel.ta, kernel.tc, kernel.td, kernel.ie, uu, out)
    return out


@njit
def _composite(fp: np.ndarray, ta: np.ndarray, tb: np.ndarray, tc: np.ndarray,
               td: np.ndarray, ie: np.ndarray, s: float
               ) -> tuple[float, float, float, float, float, float, float]:
    length = fp[1]
    if fp[0] != 0.0:  # closed: wrap
        laps = math.floor(s / length)
        u = s - laps * length
        extra = 0.0
    else:  # straight continuation beyond either end
        laps = 0.0
        u = min(max(s, 0.0), length)
        extra = s - u
    j = node_below(fp, ta, tc, td, ie, u)
    x0, y0, th0, kap, g, c0, s0n = ta[j, 1], ta[j, 2], ta[j, 3], ta[j, 4], ta[j, 5], \
        ta[j, 6], ta[j, 7]
    du = u - ta[j, 0]
    th = th0 + du * (kap + (0.5 * g) * du)
    ct, st = math.cos(th), math.sin(th)
    if kap == 0.0:
        x, y = x0 + du * c0, y0 + du * s0n
    else:
        x, y = x0 + (st - s0n) / kap, y0 - (ct - c0) / kap
    if g != 0.0:  # clothoid: Taylor polynomial from the node below (paths.Composite)
        deg = tb.shape[2]
        px, py = tb[j, 0, deg - 1], tb[j, 1, deg - 1]
        for k in range(deg - 2, -1, -1):
            px = px * du + tb[j, 0, k]
            py = py * du + tb[j, 1, k]
        x, y = x0 + px * du, y0 + py * du
        kap = kap + g * du
    dkappa = g
    if extra != 0.0:
        kap, dkappa = 0.0, 0.0
    x, y = x + extra * ct, y + extra * st
    return x, y, th + laps * fp[2], ct, st, kap, dkappa


@njit
def hermite(ta: np.ndarray, h: float, n: int, u: float) -> float:
    """t(sigma) of a parametric path: its cubic Hermite table ``ta`` on the uniform grid
    of spacing h (n intervals), at u in [0, length]."""
    pos = u * (1.0 / h)
    j = min(max(int(pos), 0), n - 1)
    tau = pos - j
    return ta[j, 0] + tau * (ta[j, 1] + tau * (ta[j, 2] + tau * ta[j, 3]))


@njit
def _parametric(fp: np.ndarray, ta: np.ndarray, tb: np.ndarray, tc: np.ndarray,
                td: np.ndarray, s: float, full: bool
                ) -> tuple[float, float, float, float, float, float, float]:
    length, h, n = fp[1], fp[2], int(fp[3])
    periodic = fp[0] != 0.0
    if periodic:
        laps = math.floor(s / length)
        u = s - laps * length
        extra = 0.0
    else:
        laps = 0.0
        u = min(max(s, 0.0), length)
        extra = s - u
    t = hermite(ta, h, n, u)
    x, y, dx, dy, ddx, ddy, dddx, dddy = curve(fp, tb, td, t)
    speed2 = dx * dx + dy * dy
    inv = 1.0 / math.sqrt(speed2)
    ct, st = dx * inv, dy * inv
    cross = dx * ddy - dy * ddx
    kappa = cross * (inv * inv * inv)
    theta = dkappa = 0.0
    if full:
        dot = dx * ddx + dy * ddy
        dkappa = ((dx * dddy - dy * dddx) * speed2 - 3.0 * cross * dot) * (inv ** 6)
        th_node = tc[min(max(int(u / h), 0), n)]
        theta = th_node + wrap_angle(math.atan2(st, ct) - th_node)
    if periodic:
        theta = theta + laps * fp[4]
        if fp[5] != 0.0:
            x, y = x + laps * fp[6], y + laps * fp[7]
    else:
        x, y = x + extra * ct, y + extra * st
        if extra != 0.0:
            kappa, dkappa = 0.0, 0.0
    return x, y, theta, ct, st, kappa, dkappa


@njit
def geometry(kind: int, fp: np.ndarray, ta: np.ndarray, tb: np.ndarray, tc: np.ndarray,
             td: np.ndarray, ie: np.ndarray, s: float, full: bool
             ) -> tuple[float, float, float, float, float, float, float]:
    """(x, y, theta, cos theta, sin theta, kappa, dkappa) at arc length ``s`` [m].

    ``full`` False may skip theta and dkappa (returned as 0) where they cost extra (a
    parametric curve's unwrapped heading); the other five are always exact.
    """
    if s != s:  # NaN in, NaN out (a blown-up state); never an index from NaN
        nan = math.nan
        return nan, nan, nan, nan, nan, nan, nan
    if kind == LINE:
        return fp[0] + fp[3] * s, fp[1] + fp[4] * s, fp[2], fp[3], fp[4], 0.0, 0.0
    if kind == CIRCLE:
        dirn = fp[3]
        phi = fp[4] + fp[5] * s
        cp, sp = math.cos(phi), math.sin(phi)
        return (fp[0] + fp[2] * cp, fp[1] + fp[2] * sp, phi + dirn * (0.5 * math.pi),
                -dirn * sp, dirn * cp, fp[5], 0.0)
    if kind == COMPOSITE:
        return _composite(fp, ta, tb, tc, td, ie, s)
    return _parametric(fp, ta, tb, tc, td, s, full)


@njit
def sample(kind: int, fp: np.ndarray, ta: np.ndarray, tb: np.ndarray, tc: np.ndarray,
           td: np.ndarray, ie: np.ndarray, sigma: np.ndarray, full: bool,
           out: np.ndarray) -> None:
    """:func:`geometry` at each of ``sigma`` (flat), into ``out`` (7, len(sigma))."""
    for i in range(sigma.shape[0]):
        g = geometry(kind, fp, ta, tb, tc, td, ie, sigma[i], full)
        for k in range(7):
            out[k, i] = g[k]


@njit
def sample_curve(fp: np.ndarray, tb: np.ndarray, td: np.ndarray, t: np.ndarray,
                 out: np.ndarray) -> None:
    """:func:`curve` at each of ``t`` (flat), into ``out`` (8, len(t))."""
    for i in range(t.shape[0]):
        c = curve(fp, tb, td, t[i])
        for k in range(8):
            out[k, i] = c[k]


def evaluate(kernel: PathKernel, sigma: np.ndarray, full: bool = True) -> np.ndarray:
    """The 7 geometry rows at arc lengths ``sigma`` (any shape): array (7, *shape)."""
    s = np.asarray(sigma, dtype=np.float64)
    out = np.empty((7, s.size))
    sample(kernel.kind, kernel.fp, kernel.ta, kernel.tb, kernel.tc, kernel.td, kernel.ie,
           np.ascontiguousarray(s.reshape(-1)), full, out)
    return out.reshape((7, *s.shape))


@njit
def _sample_hermite(ta: np.ndarray, h: float, n: int, u: np.ndarray, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        out[i] = hermite(ta, h, n, u[i])


def evaluate_hermite(ta: np.ndarray, h: float, n: int, u: np.ndarray) -> np.ndarray:
    """:func:`hermite` at arc lengths ``u`` (any shape)."""
    uu = np.asarray(u, dtype=np.float64)
    out = np.empty(uu.size)
    _sample_hermite(ta, float(h), int(n), np.ascontiguousarray(uu.reshape(-1)), out)
    return out.reshape(uu.shape)


def evaluate_curve(fp: np.ndarray, tb: np.ndarray, td: np.ndarray, t: np.ndarray
                   ) -> tuple[np.ndarray, ...]:
    """:func:`curve` at parameters ``t`` (any shape): 8 arrays of that shape."""
    tt = np.asarray(t, dtype=np.float64)
    out = np.empty((8, tt.size))
    sample_curve(fp, tb, td, np.ascontiguousarray(tt.reshape(-1)), out)
    return tuple(out[k].reshape(tt.shape) for k in range(8))
