"""Parallel (offset) paths, SPEC S3: the one home of the parallel-curve geometry.

A follower's path is the baseline shifted by ``d`` along the baseline's *left*
normal, p_i(sigma) = p(sigma) + d n(sigma). Everything is expressed in the baseline
arc length sigma, which is what the fleet core integrates for every target:

* S3a  s_i(sigma) = sigma - d (theta(sigma) - theta(0))   (own arc length, exact)
* kappa_i = kappa / (1 - d kappa),  dkappa_i/ds_i = g / (1 - d kappa)^3
* theta_i(s_i(sigma)) = theta(sigma)

:class:`OffsetPath` also answers at its own true arc length s_i (Newton inversion of
S3a), so it is a :class:`~coordpf_env.paths.Path` like any other.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env.arraytypes import FloatArray
from coordpf_env.jit import equation
from coordpf_env.paths import Path, PathSample

#: Smallest admissible 1 - d*kappa anywhere along the path (SPEC S3 margin).
REGULARITY_MARGIN = 0.02


class OffsetSample(NamedTuple):
    """Offset-path geometry at baseline arc lengths sigma (fields share a shape)."""

    x: FloatArray
    y: FloatArray
    theta: FloatArray  # = baseline theta(sigma)
    cos_theta: FloatArray
    sin_theta: FloatArray
    kappa: FloatArray  # own curvature kappa_i
    dkappa: FloatArray  # d kappa_i / d s_i
    stretch: FloatArray  # 1 - d kappa(sigma) = d s_i / d sigma
    arc_length: FloatArray  # s_i(sigma), S3a


@equation
def offset_point(x: FloatArray, y: FloatArray, cos_theta: FloatArray, sin_theta: FloatArray,
                 d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """S3: p_i = p + d n with the left normal n = (-sin theta, cos theta).

    Scalars or arrays (``d`` a number or an array): the compiled step uses it too.
    """
    return x - d * sin_theta, y + d * cos_theta


@equation
def own_curvature(kappa: FloatArray, dkappa: FloatArray, stretch: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
    """S3: (kappa_i, dkappa_i/ds_i) = (kappa / stretch, g / stretch^3), stretch = 1 - d kappa."""
    inv = 1.0 / stretch
    return kappa * inv, dkappa * inv**3


@equation
def own_arc_length(sigma: FloatArray, d: FloatArray, theta: FloatArray, theta0: float
                   ) -> FloatArray:
    """S3a: s_i = sigma - d (theta(sigma) - theta(0))."""
    return sigma - d * (theta - theta0)


def offset_sample(base: PathSample, sigma: FloatArray, d: ArrayLike, theta0: float) -> OffsetSample:
    """S3 applied to a baseline sample taken at ``sigma``; ``d`` broadcasts against it.

    ``theta0`` is the baseline heading at sigma = 0 (the S3a integration constant).
    """
    d = np.asarray(d, dtype=np.float64)
    stretch = 1.0 - d * base.kappa
    px, py = offset_point(base.x, base.y, base.cos_theta, base.sin_theta, d)
    kappa, dkappa = own_curvature(base.kappa, base.dkappa, stretch)
    return OffsetSample(px, py, base.theta, base.cos_theta, base.sin_theta, kappa, dkappa,
                        stretch, own_arc_length(sigma, d, base.theta, theta0))


def min_stretch(base: Path, d: float) -> tuple[float, float]:
    """Smallest 1 - d*kappa(sigma) over the baseline's extent, and where it occurs."""
    sig = base.sample_period()
    stretch = 1.0 - d * base.evaluate(sig).kappa
    i = int(np.argmin(stretch))
    return float(stretch[i]), float(sig[i])


def check_offset(base: Path, d: float, vehicle: int) -> None:
    """Refuse an offset that reaches the inner radius of curvature (SPEC S3)."""
    stretch, at = min_stretch(base, d)
    if stretch < REGULARITY_MARGIN:
        kappa = float(base.evaluate(np.array([at])).kappa[0])
        radius = math.inf if kappa == 0 else 1.0 / abs(kappa)
        raise ValueError(
            f"offsets[{vehicle}] = {d} m is too large: at sigma = {at:.3f} m the baseline's "
            f"radius of curvature on that side is {radius:.3f} m, and the offset path is "
            f"regular only while 1 - d*kappa >= {REGULARITY_MARGIN} "
            f"(here {stretch:.4f}); use |offset| < {(1 - REGULARITY_MARGIN) * radius:.3f} m"
        )


class OffsetPath(Path):
    """The baseline ``base`` shifted by ``d`` [m] along its left normal (SPEC S3).

    :meth:`evaluate` takes the offset path's own arc length s_i; :meth:`at_sigma`
    takes the baseline arc length. ``length`` is one lap of the offset path
    (L - d * lap_turn) for a closed baseline.
    """

    def __init__(self, base: Path, d: float, vehicle: int = 0) -> None:
        if not math.isfinite(d):
            raise ValueError(f"offsets[{vehicle}] must be finite, got {d!r}")
        check_offset(base, d, vehicle)
        self.base = base
        self.d = float(d)
        self.closed = base.closed
        self._theta0 = base.theta0
        self.length = base.length - self.d * base.lap_turn if base.closed else base.length

    @property
    def lap_turn(self) -> float:
        return self.base.lap_turn

    def at_sigma(self, sigma: ArrayLike) -> OffsetSample:
        """Offset geometry at baseline arc length(s) ``sigma``."""
        s = np.asarray(sigma, dtype=np.float64)
        return offset_sample(self.base.evaluate(s), s, self.d, self._theta0)

    def arc_length(self, sigma: ArrayLike) -> FloatArray:
        """S3a: own arc length s_i at baseline arc length sigma (exact)."""
        return self.at_sigma(sigma).arc_length

    def sigma_of(self, s: ArrayLike, tol: float = 1e-11) -> FloatArray:
        """Invert S3a: the baseline arc length at which the own arc length is ``s``."""
        target = np.asarray(s, dtype=np.float64)
        sig = target.copy()
        for _ in range(50):
            smp = self.at_sigma(sig)
            resid = smp.arc_length - target
            if np.all(np.abs(resid) <= tol * max(1.0, float(np.max(np.abs(target), initial=1)))):
                return sig
            sig = sig - resid / smp.stretch
        raise RuntimeError("OffsetPath.sigma_of did not converge")  # pragma: no cover

    def evaluate(self, sigma: ArrayLike) -> PathSample:
        """Geometry at the offset path's own arc length(s)."""
        smp = self.at_sigma(self.sigma_of(sigma))
        return PathSample(smp.x, smp.y, smp.theta, smp.cos_theta, smp.sin_theta,
                          smp.kappa, smp.dkappa)

    def project(self, qx: float, qy: float, window: tuple[float, float] | None = None) -> float:
        """Baseline arc length of the orthogonal projection of (qx, qy) on this path.

        A dense search over one lap (or ``window``) followed by Newton refinement of
        (Q - P(sigma)) . t(sigma) = 0.
        """
        lo, hi = window if window is not None else (0.0, self.base.length)
        grid = np.linspace(lo, hi, 4001)
        smp = self.at_sigma(grid)
        sig = float(grid[int(np.argmin((smp.x - qx) ** 2 + (smp.y - qy) ** 2))])
        for _ in range(30):
            base = self.base.evaluate(np.array([sig]))
            p = offset_sample(base, np.array([sig]), self.d, self._theta0)
            ex, ey = qx - p.x[0], qy - p.y[0]
            f = ex * p.cos_theta[0] + ey * p.sin_theta[0]
            # d/dsigma of (Q - P).t = -(1 - d kappa) + kappa (Q - P).n
            fp = -p.stretch[0] + base.kappa[0] * (-ex * p.sin_theta[0] + ey * p.cos_theta[0])
            if fp >= 0:  # not a local minimum of distance: fall back to the grid point
                break
            step = f / fp
            sig -= step
            if abs(step) < 1e-12:
                break
        return sig
