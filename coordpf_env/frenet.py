"""Frenet-frame error coordinates and the pieces of the Lyapunov law built on them.

The one home of SPEC S2 (errors, error kinematics, the target law) and of the S5
helpers that the environment, the reference controller and the tests share: the
approach angle, its rate, the sin-difference quotient and the Lyapunov function V1.
Every function broadcasts over arrays of any shape.

Glossary: ``s_e``/``y_e`` along-/cross-track error of the vehicle in its target's
Frenet frame [m], ``psi_e`` heading error [rad], ``kappa`` curvature of the path the
target runs on [1/m], ``s_dot`` the target's speed along that path [m/s].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env.arraytypes import FloatArray
from coordpf_env.jit import equation
from coordpf_env.paths import wrap_to_pi

__all__ = [
    "frenet_errors",
    "target_speed",
    "error_rates",
    "approach_angle",
    "approach_angle_rate",
    "sinc_diff",
    "lyapunov_v1",
    "wrap_to_pi",
]


@equation
def frenet_errors(qx: ArrayLike, qy: ArrayLike, cos_psi: ArrayLike, sin_psi: ArrayLike,
                  px: ArrayLike, py: ArrayLike, cos_theta: ArrayLike, sin_theta: ArrayLike,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """S2: (s_e, y_e, cos psi_e, sin psi_e) of vehicle Q=(qx, qy) w.r.t. target P.

    Headings enter through their cosines and sines (already at hand in the core), so
    psi_e = atan2(sin psi_e, cos psi_e) is wrapped to (-pi, pi] by construction.
    """
    ex = np.subtract(qx, px)
    ey = np.subtract(qy, py)
    s_e = ex * cos_theta + ey * sin_theta
    y_e = -ex * sin_theta + ey * cos_theta
    cos_pe = np.multiply(cos_psi, cos_theta) + np.multiply(sin_psi, sin_theta)
    sin_pe = np.multiply(sin_psi, cos_theta) - np.multiply(cos_psi, sin_theta)
    return s_e, y_e, cos_pe, sin_pe


@equation
def target_speed(s_e: ArrayLike, v: ArrayLike, cos_psi_e: ArrayLike, k1: ArrayLike) -> FloatArray:
    """S2 / paper eq. (9a): the virtual target's speed s_dot = k1 s_e + v cos psi_e."""
    return np.multiply(k1, s_e) + np.multiply(v, cos_psi_e)


def error_rates(s_e: ArrayLike, y_e: ArrayLike, psi_e: ArrayLike, v: ArrayLike, r: ArrayLike,
                kappa: ArrayLike, s_dot: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S2 error kinematics (paper eq. 6): (d s_e/dt, d y_e/dt, d psi_e/dt)."""
    ks = np.multiply(kappa, s_dot)
    s_e_dot = -np.multiply(s_dot, 1.0 - np.multiply(kappa, y_e)) + np.multiply(v, np.cos(psi_e))
    y_e_dot = -ks * s_e + np.multiply(v, np.sin(psi_e))
    psi_e_dot = np.subtract(r, ks)
    return s_e_dot, y_e_dot, psi_e_dot


def approach_angle(y_e: ArrayLike, v: ArrayLike, theta_a: float, k_delta: float) -> FloatArray:
    """S5 / paper eq. (7): delta = -sign(v) theta_a tanh(k_delta y_e)."""
    return -np.sign(v) * theta_a * np.tanh(np.multiply(k_delta, y_e))


def approach_angle_rate(y_e: ArrayLike, y_e_dot: ArrayLike, v: ArrayLike, theta_a: float,
                        k_delta: float) -> FloatArray:
    """S5: d delta/dt = -sign(v) theta_a k_delta (1 - tanh^2(k_delta y_e)) d y_e/dt."""
    th = np.tanh(np.multiply(k_delta, y_e))
    return -np.sign(v) * theta_a * k_delta * (1.0 - th * th) * np.asarray(y_e_dot)


def sinc_diff(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """S5: (sin a - sin b)/(a - b), evaluated stably as cos((a+b)/2) sin(h)/h, h=(a-b)/2."""
    h = 0.5 * np.subtract(a, b)
    # np.sinc(x) = sin(pi x)/(pi x), exact 1 at x = 0
    return np.cos(0.5 * np.add(a, b)) * np.sinc(h / np.pi)


def lyapunov_v1(s_e: ArrayLike, y_e: ArrayLike, psi_e: ArrayLike, delta: ArrayLike,
                gamma: float = 1.0) -> FloatArray:
    """S5: V1 = 1/2 (s_e^2 + y_e^2 + (psi_e - delta)^2 / gamma)."""
    return 0.5 * (np.square(s_e) + np.square(y_e) + np.square(np.subtract(psi_e, delta)) / gamma)
