"""Leader-follower coordination, SPEC S4 (paper eqs. 13, 16, 17), closed form.

Vehicle 0 is the leader (d = b = 0). A follower knows only the leader's target
position sigma_1 (baseline arc length) and its own path. Arrays broadcast over a
leading (worlds, vehicles) shape; ``follower`` masks the coordination terms off for
the leader, whose reference is v_1^d itself.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env.arraytypes import FloatArray
from coordpf_env.jit import equation, where

TWO_OVER_PI = 2.0 / np.pi


def coordination_error(s_desired: ArrayLike, s_own: ArrayLike,
                       lap_length: ArrayLike | None) -> FloatArray:
    """S4: Delta s_i = s_i^d - s_i, wrapped to (-L_i/2, L_i/2] on a closed path."""
    ds = np.subtract(s_desired, s_own)
    if lap_length is None:
        return ds
    return wrap_lap(ds, np.asarray(lap_length, dtype=np.float64))


@equation
def wrap_lap(ds: FloatArray, lap: FloatArray) -> FloatArray:
    """An along-path distance wrapped to (-lap/2, lap/2] (scalars or arrays)."""
    return ds - lap * np.ceil(ds / lap - 0.5)


@equation
def desired_speed(stretch_at_leader: ArrayLike, v1_d: ArrayLike, k_v: float, delta_s: ArrayLike,
                  follower: ArrayLike) -> FloatArray:
    """S4 / eq. (16): v_i^d = (1 - d_i kappa(sigma_1+b_i)) v_1^d + (2/pi) k_v atan(Delta s_i).

    ``stretch_at_leader`` is 1 - d_i kappa evaluated at sigma_1 + b_i (1 for the leader).
    """
    return (np.multiply(stretch_at_leader, v1_d)
            + where(follower, TWO_OVER_PI * k_v * np.arctan(delta_s), 0.0))


@equation
def desired_speed_rate(d: ArrayLike, dkappa_at_leader: ArrayLike, stretch_at_leader: ArrayLike,
                       v1_d: ArrayLike, v1_d_dot: ArrayLike, k_v: float, delta_s: ArrayLike,
                       s_dot: ArrayLike, follower: ArrayLike) -> FloatArray:
    """S4 / eq. (17) with the S3 sign and the corrected speed factor.

    dv_i^d/dt = -d_i g(sigma_1+b_i) (v_1^d)^2 + (1 - d_i kappa) dv_1^d/dt
                + (2/pi) k_v ((1 - d_i kappa) v_1^d - s_dot_i) / (1 + Delta s_i^2),
    using sigma_1_dot ~ v_1^d, as the paper does. The leader's rate is dv_1^d/dt.
    """
    ff = (-np.multiply(d, dkappa_at_leader) * np.square(v1_d)
          + np.multiply(stretch_at_leader, v1_d_dot))
    fb = TWO_OVER_PI * k_v * (np.multiply(stretch_at_leader, v1_d) - s_dot) / (
        1.0 + np.square(delta_s))
    return ff + where(follower, fb, 0.0)
