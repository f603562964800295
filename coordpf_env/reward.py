"""The dense per-agent reward (environment version v0).

    reward_i = - sum_k  w_k p_k  [+ termination],
    p_k = min(sqrt(1 + (x_k / c_k)^2) - 1, CAP) / CAP

a capped pseudo-Huber penalty per term (smooth at zero, linear out to about
CAP + 1 scales, then flat; each p_k in [0, 1]), plus a control-effort term
p_effort = (u_a^2 + u_r^2) / 2 of the normalised action u in [-1, 1]^2. So every
ordinary step's reward lies in [-sum(w), 0].

Termination (a vehicle leaves the corridor, or the state is not finite) adds
``termination = -sum(w) * (steps left to the horizon)``: the worst that staying
could have cost, so ending an episode early never pays.

PENALTY_TABLE

Weights come from :class:`coordpf_env.scenario.RewardWeights`; the terms sum to the
reward (in :data:`TERMS` order). :data:`PENALTIES` is the one statement of which
observation quantity each penalty charges and at what scale: the compiled step
(``coordpf_env.step_kernel``) computes every term from it, per vehicle, from the true
quantities after the step and the clipped normalised action that led there, and the
training-side shaping and residual gates read the same errors from observations
(:func:`term_errors`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from coordpf_env.arraytypes import FloatArray
from coordpf_env.jit import equation

if TYPE_CHECKING:
    from coordpf_env.scenario import RewardWeights


class Penalty(NamedTuple):
    """A penalised term: the observation quantity it charges (minus ``reference``, when
    given) and the scale c_k of its pseudo-Huber penalty."""

    term: str
    error: str
    reference: str | None
    scale: float


CAP = 3.0
#: the penalised terms, in reward order: each term's error (an observation field) and scale
PENALTIES: tuple[Penalty, ...] = (
    Penalty("cross_track", "y_e", None, 2.0),
    Penalty("heading", "psi_e", None, 0.5),
    Penalty("along_track", "s_e", None, 2.0),
    Penalty("coordination", "delta_s", None, 2.0),
    Penalty("speed", "v", "v_d", 0.5),
)
#: the unit of each penalised error (the observation field's)
_UNITS = {"y_e": "m", "psi_e": "rad", "s_e": "m", "delta_s": "m", "v": "m/s"}
#: scale c_k of each penalised term
SCALES: dict[str, float] = {p.term: p.scale for p in PENALTIES}
#: every term of the reward, in order: the penalties, the control effort, the termination
TERMS: tuple[str, ...] = (*(p.term for p in PENALTIES), "effort", "termination")


def term_errors(column: Callable[[str], FloatArray]) -> dict[str, FloatArray]:
    """term -> the error x_k its penalty charges (:data:`PENALTIES` order), from
    ``column(name)``: the values of the observation field ``name``."""
    return {p.term: column(p.error) - column(p.reference) if p.reference else column(p.error)
            for p in PENALTIES}


def observed_errors(observation: np.ndarray, names: tuple[str, ...]) -> dict[str, FloatArray]:
    """:func:`term_errors` of observations (..., D) laid out as ``names`` (float64)."""
    obs = np.asarray(observation, dtype=np.float64)
    col = {n: i for i, n in enumerate(names)}
    return term_errors(lambda name: obs[..., col[name]])


@functools.lru_cache(maxsize=64)
def max_penalty(weights: RewardWeights) -> float:
    """sum(w): the largest per-step penalty (an ordinary step's reward is >= -sum(w))."""
    return float(sum(dataclasses.astuple(weights)))


@equation
def penalty(x: FloatArray, scale: float) -> FloatArray:
    """p = min(sqrt(1 + (x / scale)^2) - 1, CAP) / CAP, in [0, 1] (numbers or arrays)."""
    z = x / scale
    return np.minimum(np.sqrt(1.0 + z * z) - 1.0, CAP) / CAP


def penalty_table() -> str:
    """Markdown table of the terms: each penalty's error x_k and scale c_k, then effort."""
    rows = ["| term | x_k | scale c_k |", "|---|---|---|"]
    for p in PENALTIES:
        x = f"{p.error} - {p.reference}" if p.reference else p.error
        rows.append(f"| {p.term} | {x} | {p.scale:g} {_UNITS[p.error]} |")
    rows.append("| effort | u | (as above) |")
    return "\n".join(rows)


__doc__ = (__doc__ or "").replace("PENALTY_TABLE", penalty_table())
