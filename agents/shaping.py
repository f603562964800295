"""Training-side reward shaping: a precision term with a gradient at zero error, and a
quadratic term with the evaluation's L2 weighting of large errors.

The env's reward v0 (:mod:`coordpf_env.reward`) charges each error a capped
pseudo-Huber penalty ``sqrt(1 + z^2) - 1`` (``z`` = error / scale), which is flat at
zero: its slope at ``z`` is about ``z``, so once the errors are a few percent of their
scales a policy gains almost nothing by removing them, and a learned policy levels off
there. The precision term adds, per step and agent,

    shaping = - precision * sum_k w_k |z_k| / (|z_k| + eps)

over the same terms and weights ``w_k`` (cross-track, heading, along-track,
coordination, speed), whose slope at zero is ``w_k / eps``: a policy earns up to
``precision * sum(w)`` per step more for being within ``eps`` scales of zero on every
error. It is computed from the post-step observation (the terminal observation for a
slot whose episode just ended), in training only: the env, its reward version and
every evaluation metric are unchanged, and the config records it (``shaping``).

The quadratic term (``quadratic: q``, default 0: off) adds, per step and agent,

    quadratic = - q * sum_k w_k z_k^2      over the position terms (cross-track,
                                            along-track, coordination)

uncapped. The S7 formation RMS the policies are judged by is an L2 measure of position
errors, dominated by the initial transient's metres, where the v0 penalty is linear
(about ``|z|``) and then capped: a policy trained on it weighs a metre at 8 m as much
as a metre at 1 m. The quadratic term restores the metric's weighting there and is
negligible at small errors (``z^2``), where the precision term acts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from coordpf_env.observation import observation_names
from coordpf_env.reward import SCALES, observed_errors

#: the position terms the quadratic term charges (S7's formation error is a distance)
QUADRATIC_TERMS = ("cross_track", "along_track", "coordination")
#: the defaults: off
DEFAULT = {"precision": 0.0, "eps": 0.05, "quadratic": 0.0}


def check_shaping(doc: Any) -> dict[str, float]:
    """The ``shaping`` config section, checked (ValueError naming the key)."""
    if not isinstance(doc, Mapping) or set(doc) - set(DEFAULT):
        raise ValueError(f"config shaping must be an object with keys {sorted(DEFAULT)}, "
                         f"got {doc!r}")
    out = {**DEFAULT, **doc}
    return {key: check_coefficient("shaping", key, out[key], positive=key == "eps")
            for key in out}


def check_coefficient(section: str, key: str, value: Any, positive: bool = False) -> float:
    """``value`` as a float if it is a finite number >= 0 (> 0 when ``positive``), else
    a ValueError naming ``config <section>.<key>``."""
    ok = not isinstance(value, bool) and isinstance(value, int | float) \
        and math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        raise ValueError(f"config {section}.{key} must be a number {'> 0' if positive else '>= 0'}"
                         f", got {value!r}")
    return float(value)


def precision_term(observation: np.ndarray, names: tuple[str, ...], weights: Any,
                   precision: float, eps: float) -> np.ndarray:
    """``-precision * sum_k w_k |z_k| / (|z_k| + eps)`` per row of raw observations, over
    the reward's penalised terms."""
    errors = observed_errors(observation, names)
    total = np.zeros(np.shape(observation)[:-1])
    for term, x in errors.items():
        z = np.abs(x) / SCALES[term]
        total += getattr(weights, term) * z / (z + eps)
    return -precision * total


def quadratic_term(observation: np.ndarray, names: tuple[str, ...], weights: Any,
                   quadratic: float) -> np.ndarray:
    """``-quadratic * sum_k w_k z_k^2`` over :data:`QUADRATIC_TERMS`, per row of raw
    observations."""
    errors = observed_errors(observation, names)
    total = np.zeros(np.shape(observation)[:-1])
    for term in QUADRATIC_TERMS:
        z = errors[term] / SCALES[term]
        total += getattr(weights, term) * z * z
    return -quadratic * total


def precision_shaping(venv: Any, precision: float, eps: float, quadratic: float = 0.0) -> Any:
    """A VecEnvWrapper adding :func:`precision_term` (and :func:`quadratic_term`, when
    ``quadratic > 0``) to each slot's reward (put above VecMonitor, so the logged episode
    return stays the env's).

    Args:
        venv: a wrapped :class:`agents.vec_env.CoordPFVecEnv` (raw observations).
        precision, eps: the precision term's coefficient and width (see the module
            docstring).
        quadratic: the quadratic term's coefficient (0: off).
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    base = venv.unwrapped
    blocks = [(b.offset, b.stop, observation_names(b.scenario, b.minimal_obs),
               b.scenario.reward) for b in base.blocks]

    class PrecisionShaping(VecEnvWrapper):
        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            post = np.array(obs, dtype=np.float64, copy=True)
            for k in np.flatnonzero(done):  # an ended episode: its last observation
                post[k] = infos[k]["terminal_observation"]
            extra = np.empty(len(rew))
            for start, stop, names, weights in blocks:
                extra[start:stop] = precision_term(post[start:stop], names, weights,
                                                   precision, eps)
                if quadratic > 0:
                    extra[start:stop] += quadratic_term(post[start:stop], names, weights,
                                                        quadratic)
            return obs, (rew + extra).astype(rew.dtype), done, infos

    return PrecisionShaping(venv)
