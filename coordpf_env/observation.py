"""The per-agent observation layout: one named list, packed and unpacked here only.

The full observation carries every quantity the reference controller (SPEC S5) needs,
so that it acts on observations alone; the first four entries are the paper's
error space and form the ``minimal`` observation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from coordpf_env.paths import FloatArray


class ObsField(NamedTuple):
    name: str
    unit: str
    meaning: str


#: Observation entries, in order.
OBS_FIELDS: tuple[ObsField, ...] = (
    ObsField("s_e", "m", "along-track error in the target's Frenet frame (S2)"),
    ObsField("y_e", "m", "cross-track error, left-positive (S2)"),
    ObsField("psi_e", "rad", "heading error, wrapped to (-pi, pi] (S2)"),
    ObsField("delta_s", "m", "coordination error s_i^d - s_i (S4); 0 for the leader"),
    ObsField("v", "m/s", "forward speed"),
    ObsField("kappa", "1/m", "curvature of the own path at the target"),
    ObsField("dkappa", "1/m^2", "its derivative along the own path"),
    ObsField("s_dot", "m/s", "target speed k1 s_e + v cos psi_e (S2)"),
    ObsField("v_d", "m/s", "speed reference v_i^d (S4; v_1^d for the leader)"),
    ObsField("v_d_dot", "m/s^2", "its rate dv_i^d/dt (S4 eq. 17)"),
)
OBS_NAMES: tuple[str, ...] = tuple(f.name for f in OBS_FIELDS)
OBS_DIM = len(OBS_FIELDS)
MINIMAL_DIM = 4  # (s_e, y_e, psi_e, delta_s)


class Obs(NamedTuple):
    """Named view of observation arrays (each field has the batch shape)."""

    s_e: FloatArray
    y_e: FloatArray
    psi_e: FloatArray
    delta_s: FloatArray
    v: FloatArray
    kappa: FloatArray
    dkappa: FloatArray
    s_dot: FloatArray
    v_d: FloatArray
    v_d_dot: FloatArray


assert Obs._fields == OBS_NAMES


def pack(obs: Obs, dtype: type = np.float64) -> np.ndarray:
    """Stack named fields into an array of shape (*batch, OBS_DIM)."""
    return np.stack(obs, axis=-1).astype(dtype, copy=False)


def unpack(array: np.ndarray) -> Obs:
    """Named view of an array of shape (..., OBS_DIM) (full observation only)."""
    arr = np.asarray(array)
    if arr.shape[-1] != OBS_DIM:
        raise ValueError(
            f"observation must have last dimension {OBS_DIM} (the full layout "
            f"{OBS_NAMES}), got shape {arr.shape}")
    return Obs(*np.moveaxis(arr.astype(np.float64, copy=False), -1, 0))
