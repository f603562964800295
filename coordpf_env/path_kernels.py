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

A kernel is two flat arrays, ``path`` (float64: the :data:`HEADER` parameters ``fp``,
then the tables) and ``path_index`` (int64: the kind, the tables' offsets and shapes,
then the integer table; ``index`` in this module's functions): the compiled geometry
is called with two arrays and scalars only, which keeps each call cheap (numba passes
every array as a struct). Kinds and their tables (``fp`` the parameters):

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
    """A path reduced to two flat arrays for the compiled geometry (module docstring)."""

    path: np.ndarray  # float64: HEADER parameters, then the tables ta, tb, tc, td
    path_index: np.ndarray  # int64: kind, offsets and shapes (see _I_*), then the table ie

    @property
    def td(self) -> np.ndarray:
        """The 1-D table ``td`` (a composite's node arc lengths, a spline's knots)."""
        at = self.path_index
        return self.path[at[_I_TD]:at[_I_TD] + at[_I_NTD]]


#: length of the parameter header of ``path``
HEADER = 24
# positions in ``index``: kind; ta (offset, rows, columns); tb (offset, dims 1 and 2); tc
# (offset); td (offset, length); ie (count), whose values start at _I_IE
_I_TA, _I_TA_ROWS, _I_TA_COLS, _I_TB, _I_TB1, _I_TB2, _I_TC, _I_TD, _I_NTD, _I_NIE = range(1, 11)
_I_IE = 11


def path_kernel(kind: int, fp: list[float] | np.ndarray, ta: np.ndarray | None = None,
                tb: np.ndarray | None = None, tc: np.ndarray | None = None,
                td: np.ndarray | None = None, ie: np.ndarray | None = None) -> PathKernel:
    """The flat :class:`PathKernel` of a kind, its parameters and its tables."""
    head = np.zeros(HEADER)
    head[:len(fp)] = fp
    ta = np.zeros((1, 1)) if ta is None else np.asarray(ta, dtype=np.float64)
    tb = np.zeros((1, 1, 1)) if tb is None else np.asarray(tb, dtype=np.float64)
    tc = np.zeros(1) if tc is None else np.asarray(tc, dtype=np.float64)
    td = np.zeros(1) if td is None else np.asarray(td, dtype=np.float64)
    ie = np.zeros(1, dtype=np.int64) if ie is None else np.asarray(ie, dtype=np.int64)
    parts = [head, ta.ravel(), tb.ravel(), tc.ravel(), td.ravel()]
    offsets = np.cumsum([0] + [len(a) for a in parts])
    index = np.concatenate([[kind, offsets[1], ta.shape[0], ta.shape[1], offsets[2], tb.shape[1],
                          tb.shape[2], offsets[3], offsets[4], len(td), len(ie)], ie])
    return PathKernel(np.ascontiguousarray(np.concatenate(parts)),
                      np.ascontiguousarray(index, dtype=np.int64))


@njit
def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] (the scalar of ``paths.wrap_to_pi``)."""
    return math.pi - np.mod(math.pi - a, TWO_PI)


@njit
def _search_right(path: np.ndarray, off: int, n: int, u: float) -> int:
    """np.searchsorted(path[off:off + n], u, side="right") (binary search)."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if path[off + mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit
def curve(path: np.ndarray, index: np.ndarray, t: float
          ) -> tuple[float, float, float, float, float, float, float, float]:
    """A parametric curve and its first three t-derivatives at t:
    (x, y, x', y', x'', y'', x''', y''')."""
    kind = int(path[8])
    p = CURVE_PARAMS
    if kind == SINUSOID:  # local (t, A sin wt), rotated by the heading, shifted
        w, ox, oy, c, s = path[p], path[p + 1], path[p + 2], path[p + 3], path[p + 4]
        a, aw, aww, awww = path[p + 5], path[p + 6], path[p + 7], path[p + 8]
        sw, cw = math.sin(w * t), math.cos(w * t)
        ly, ldy = a * sw, aw * cw
        lddy, ldddy = aww * sw, awww * cw
        return (ox + c * t - s * ly, oy + s * t + c * ly, c - s * ldy, s + c * ldy,
                -s * lddy, c * lddy, -s * ldddy, c * ldddy)
    if kind == LEMNISCATE:  # Gerono: (cx + a cos t, cy + b sin t cos t)
        a, b, cx, cy = path[p], path[p + 1], path[p + 2], path[p + 3]
        ct, st = math.cos(t), math.sin(t)
        c2, s2 = math.cos(2 * t), math.sin(2 * t)
        return (cx + a * ct, cy + 0.5 * b * s2, -a * st, b * c2, -a * ct, -2 * b * s2,
                a * st, -4 * b * c2)
    # SPLINE: cubic pieces a + b u + c u^2 + d u^3 between the knots td
    off, n = index[_I_TD], index[_I_NTD]
    seg = min(max(_search_right(path, off, n, t) - 1, 0), n - 2)
    u = t - path[off + seg]
    segs = index[_I_TB1]
    bx = index[_I_TB] + seg * 4
    by = index[_I_TB] + (segs + seg) * 4
    a, b, c, d = path[bx], path[bx + 1], path[bx + 2], path[bx + 3]
    ea, eb, ec, ed = path[by], path[by + 1], path[by + 2], path[by + 3]
    return (a + u * (b + u * (c + u * d)), ea + u * (eb + u * (ec + u * ed)),
            b + u * (2 * c + 3 * d * u), eb + u * (2 * ec + 3 * ed * u),
            2 * c + 6 * d * u, 2 * ec + 6 * ed * u, 6 * d, 6 * ed)


@njit
def node_below(path: np.ndarray, index: np.ndarray, u: float) -> int:
    """Index of a composite's last node at or below u in [0, length] (not NaN)."""
    rows, cols, ta = index[_I_TA_ROWS], index[_I_TA_COLS], index[_I_TA]
    if path[3] != 0.0:  # uniform bins: the node below u is within one of the bin's
        b = min(max(int(u * path[4]), 0), index[_I_NIE] - 1)
        j = index[_I_IE + b]
        if u >= path[index[_I_TC] + j]:  # the next node's sigma
            j += 1
        if u < path[ta + j * cols]:
            j -= 1
        return j
    return min(max(_search_right(path, index[_I_TD], index[_I_NTD], u) - 1, 0), rows - 1)


@njit
def _node_indices(path: np.ndarray, index: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        out[i] = node_below(path, index, u[i])


def node_indices(kernel: PathKernel, u: np.ndarray) -> np.ndarray:
    """:func:`node_below` of a composite path at each of ``u`` (1-D, in [0, length])."""
    uu = np.ascontiguousarray(u, dtype=np.float64)
    out = np.empty(uu.size, dtype=np.int64)
    _node_indices(kernel.path, kernel.path_index, uu, out)
    return out


@njit
def _composite(path: np.ndarray, index: np.ndarray, s: float
               ) -> tuple[float, float, float, float, float, float, float]:
    length = path[1]
    if path[0] != 0.0:  # closed: wrap
        laps = math.floor(s / length)
        u = s - laps * length
        extra = 0.0
    else:  # straight continuation beyond either end
        laps = 0.0
        u = min(max(s, 0.0), length)
        extra = s - u
    j = node_below(path, index, u)
    r = index[_I_TA] + j * index[_I_TA_COLS]  # node row: sigma, x, y, theta, kappa, g, cos, sin
    x0, y0, th0, kap, g, c0, s0n = (path[r + 1], path[r + 2], path[r + 3], path[r + 4],
                                    path[r + 5], path[r + 6], path[r + 7])
    du = u - path[r]
    th = th0 + du * (kap + (0.5 * g) * du)
    ct, st = math.cos(th), math.sin(th)
    if kap == 0.0:
        x, y = x0 + du * c0, y0 + du * s0n
    else:
        x, y = x0 + (st - s0n) / kap, y0 - (ct - c0) / kap
    if g != 0.0:  # clothoid: Taylor polynomial from the node below (paths.Composite)
        deg = index[_I_TB2]
        bx = index[_I_TB] + j * 2 * deg
        by = bx + deg
        px, py = path[bx + deg - 1], path[by + deg - 1]
        for k in range(deg - 2, -1, -1):
            px = px * du + path[bx + k]
            py = py * du + path[by + k]
        x, y = x0 + px * du, y0 + py * du
        kap = kap + g * du
    dkappa = g
    if extra != 0.0:
        kap, dkappa = 0.0, 0.0
    x, y = x + extra * ct, y + extra * st
    return x, y, th + laps * path[2], ct, st, kap, dkappa


@njit
def hermite(path: np.ndarray, index: np.ndarray, u: float) -> float:
    """t(sigma) of a parametric path: its cubic Hermite table (ta) on the uniform grid
    of spacing h = path[2] (n = path[3] intervals), at u in [0, length]."""
    h, n = path[2], int(path[3])
    pos = u * (1.0 / h)
    j = min(max(int(pos), 0), n - 1)
    tau = pos - j
    r = index[_I_TA] + 4 * j
    return path[r] + tau * (path[r + 1] + tau * (path[r + 2] + tau * path[r + 3]))


@njit
def _parametric(path: np.ndarray, index: np.ndarray, s: float, full: bool
                ) -> tuple[float, float, float, float, float, float, float]:
    length, h, n = path[1], path[2], int(path[3])
    periodic = path[0] != 0.0
    if periodic:
        laps = math.floor(s / length)
        u = s - laps * length
        extra = 0.0
    else:
        laps = 0.0
        u = min(max(s, 0.0), length)
        extra = s - u
    t = hermite(path, index, u)
    x, y, dx, dy, ddx, ddy, dddx, dddy = curve(path, index, t)
    speed2 = dx * dx + dy * dy
    inv = 1.0 / math.sqrt(speed2)
    ct, st = dx * inv, dy * inv
    cross = dx * ddy - dy * ddx
    kappa = cross * (inv * inv * inv)
    theta = dkappa = 0.0
    if full:
        dot = dx * ddx + dy * ddy
        dkappa = ((dx * dddy - dy * dddx) * speed2 - 3.0 * cross * dot) * (inv ** 6)
        th_node = path[index[_I_TC] + min(max(int(u / h), 0), n)]
        theta = th_node + wrap_angle(math.atan2(st, ct) - th_node)
    if periodic:
        theta = theta + laps * path[4]
        if path[5] != 0.0:
            x, y = x + laps * path[6], y + laps * path[7]
    else:
        x, y = x + extra * ct, y + extra * st
        if extra != 0.0:
            kappa, dkappa = 0.0, 0.0
    return x, y, theta, ct, st, kappa, dkappa


@njit
def geometry(path: np.ndarray, index: np.ndarray, s: float, full: bool
             ) -> tuple[float, float, float, float, float, float, float]:
    """(x, y, theta, cos theta, sin theta, kappa, dkappa) at arc length ``s`` [m].

    ``full`` False may skip theta and dkappa (returned as 0) where they cost extra (a
    parametric curve's unwrapped heading); the other five are always exact.
    """
    if s != s:  # NaN in, NaN out (a blown-up state); never an index from NaN
        nan = math.nan
        return nan, nan, nan, nan, nan, nan, nan
    kind = index[0]
    if kind == LINE:
        return path[0] + path[3] * s, path[1] + path[4] * s, path[2], path[3], path[4], 0.0, 0.0
    if kind == CIRCLE:
        dirn = path[3]
        phi = path[4] + path[5] * s
        cp, sp = math.cos(phi), math.sin(phi)
        return (path[0] + path[2] * cp, path[1] + path[2] * sp, phi + dirn * (0.5 * math.pi),
                -dirn * sp, dirn * cp, path[5], 0.0)
    if kind == COMPOSITE:
        return _composite(path, index, s)
    return _parametric(path, index, s, full)


@njit
def sample(path: np.ndarray, index: np.ndarray, sigma: np.ndarray, full: bool,
           out: np.ndarray) -> None:
    """:func:`geometry` at each of ``sigma`` (flat), into ``out`` (7, len(sigma))."""
    for i in range(sigma.shape[0]):
        g = geometry(path, index, sigma[i], full)
        for k in range(7):
            out[k, i] = g[k]


@njit
def sample_curve(path: np.ndarray, index: np.ndarray, t: np.ndarray, out: np.ndarray) -> None:
    """:func:`curve` at each of ``t`` (flat), into ``out`` (8, len(t))."""
    for i in range(t.shape[0]):
        c = curve(path, index, t[i])
        for k in range(8):
            out[k, i] = c[k]


@njit
def _sample_hermite(path: np.ndarray, index: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        out[i] = hermite(path, index, u[i])


def _flat(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(x, dtype=np.float64)
    return arr, np.ascontiguousarray(arr.reshape(-1))


def evaluate(kernel: PathKernel, sigma: np.ndarray, full: bool = True) -> np.ndarray:
    """The 7 geometry rows at arc lengths ``sigma`` (any shape): array (7, *shape)."""
    s, flat = _flat(sigma)
    out = np.empty((7, flat.size))
    sample(kernel.path, kernel.path_index, flat, full, out)
    return out.reshape((7, *s.shape))


def evaluate_hermite(kernel: PathKernel, u: np.ndarray) -> np.ndarray:
    """:func:`hermite` of a parametric kernel at arc lengths ``u`` (any shape)."""
    uu, flat = _flat(u)
    out = np.empty(flat.size)
    _sample_hermite(kernel.path, kernel.path_index, flat, out)
    return out.reshape(uu.shape)


def evaluate_curve(kernel: PathKernel, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`curve` of a parametric kernel at parameters ``t`` (any shape): 8 arrays."""
    tt, flat = _flat(t)
    out = np.empty((8, flat.size))
    sample_curve(kernel.path, kernel.path_index, flat, out)
    return tuple(out[k].reshape(tt.shape) for k in range(8))
