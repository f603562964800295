"""The RL task on the batched core: action handling, observation, reward, episode end.

:class:`FleetTask` is the one implementation of the environment's step rules; the
PettingZoo ParallelEnv (one world), the Gymnasium adapters and the vector envs
(many worlds) are thin views of it, and :func:`coordpf_env.simulate.simulate` runs it
too. Actions are normalised, shape (W, N, 2) in [-1, 1]; components outside the box
are clipped and counted; non-finite values raise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from coordpf_env.core import FleetCore, FleetState, Frame
from coordpf_env.paths import FloatArray
from coordpf_env.reward import TERMS
from coordpf_env.scenario import Scenario
from coordpf_env.validate import show

ACTION_DIM = 2  # (normalised acceleration, normalised yaw rate)


def _holds_bool(value: Any) -> bool:
    """Whether a (nested) list/tuple holds a bool (np.asarray would turn it into 0/1)."""
    if isinstance(value, bool | np.bool_):
        return True
    return isinstance(value, list | tuple) and any(_holds_bool(v) for v in value)


def check_action(action: Any, who: str, shape: tuple[int, ...] | None = None,
                 finite: bool = True) -> np.ndarray:
    """The one action rule of every view; returns the action as an array.

    An action is a real numeric array (Python/numpy ints or floats; bools are refused:
    a True/False is no normalised command) of the view's ``shape`` (default: any shape
    whose last axis is 2), finite unless ``finite=False`` (the vector envs check
    finiteness per live sub-env themselves, naming it). ``who`` is the subject of the
    message, e.g. ``"action for vehicle_1"``.

    Raises:
        ValueError: naming ``who``, what was given and what is allowed.
    """
    what = (f"a real numeric array of shape {shape}" if shape is not None
            else f"a real numeric array of shape (..., {ACTION_DIM})")
    what += " (normalised acceleration, yaw rate)"
    if _holds_bool(action):
        raise ValueError(f"{who} must be {what}; bool values are refused, "
                         f"got {show(action)}")
    try:
        arr = np.asarray(action)
    except (ValueError, TypeError):  # ragged nesting
        raise ValueError(f"{who} must be {what}, got {show(action)}") from None
    if arr.dtype.kind == "b":
        raise ValueError(f"{who} must be {what}; bool arrays are refused, got {show(arr)}")
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{who} must be {what}, got {show(action)} (dtype {arr.dtype})")
    if (arr.shape != shape) if shape is not None else (arr.shape[-1:] != (ACTION_DIM,)):
        raise ValueError(f"{who} must be {what}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} must be finite, got {show(arr)}")
    return arr


@dataclass
class StepResult:
    """What one task step returns, for all W worlds."""

    state: FleetState
    frame: Frame
    obs: np.ndarray  # (W, N, D) float32
    reward: FloatArray  # (W, N) float64
    terms: dict[str, FloatArray]  # weighted reward terms, (W, N) each
    terminated: np.ndarray  # (W,) bool
    truncated: np.ndarray  # (W,) bool, false where terminated
    clipped: np.ndarray  # (W, N) int: action components that were outside [-1, 1]
    action: FloatArray  # (W, N, 2) clipped normalised action applied
    accel: FloatArray  # (W, N) applied physical commands
    yaw_rate: FloatArray


class FleetTask:
    """Step rules of the coordpf task over ``num_worlds`` worlds of one scenario.

    Args:
        scenario: the task.
        num_worlds: W.
        minimal_obs: observe only (s_e, y_e, psi_e, delta_s).
    """

    def __init__(self, scenario: Scenario, num_worlds: int = 1, minimal_obs: bool = False) -> None:
        self.core = FleetCore(scenario, num_worlds)
        self.scenario = scenario
        self.minimal_obs = bool(minimal_obs)
        #: the observation layout (base fields, then the scenario's optional ones)
        self.obs_names = self.core.minimal_names if self.minimal_obs else self.core.obs_names
        self.obs_dim = len(self.obs_names)
        index = self.core.minimal_index if self.minimal_obs else slice(None)
        self.obs_low = self.core.obs_low[index].astype(np.float32)
        self.obs_high = self.core.obs_high[index].astype(np.float32)

    @property
    def num_worlds(self) -> int:
        return self.core.num_worlds

    @property
    def n_vehicles(self) -> int:
        return self.core.n

    def observe(self, frame: Frame) -> np.ndarray:
        return self.core.observe(frame, self.minimal_obs)

    def reset(self, rng: np.random.Generator) -> tuple[FleetState, Frame, np.ndarray]:
        """Fresh initial state of all worlds: (state, frame, obs)."""
        return self.start(self.core.initial_state(rng))

    def start(self, state: FleetState) -> tuple[FleetState, Frame, np.ndarray]:
        """(state, frame, obs) of a fresh ``state``: an episode's first observation."""
        ev = self.core.evaluate(state, minimal=self.minimal_obs)
        return state, ev.frame, ev.obs

    def step(self, state: FleetState, action: np.ndarray) -> StepResult:
        """One control period for every world under normalised ``action`` (W, N, 2).

        The caller validates the action (:func:`check_action`) where it has names for
        the message; here it is only clipped.
        """
        if self.core.realised is None:  # the ideal world: the whole step in one compiled call
            new, ev, act, accel, yaw_rate, clipped = self.core.advance(state, action,
                                                                       self.minimal_obs)
            terms = dict(zip(TERMS, ev.terms, strict=True))
            return StepResult(new, ev.frame, ev.obs, ev.reward, terms, ev.terminated,
                              self.core.truncated(new) & ~ev.terminated, clipped, act, accel,
                              yaw_rate)
        act = np.asarray(action, dtype=np.float64)
        clipped = np.count_nonzero(np.abs(act) > 1.0, axis=-1)
        act = np.clip(act, -1.0, 1.0)
        accel, yaw_rate = self.core.scale_action(act)
        new = self.core.step(state, accel, yaw_rate)
        if "applied" in new.aux:  # S8c: the actuator's output is what acted
            accel, yaw_rate = self.core.scale_action(new.aux["applied"])
        # the frame, termination, reward and observation in one compiled pass; a
        # terminated world's outputs are kept finite even from a blown-up state
        ev = self.core.evaluate(new, act, self.minimal_obs)
        truncated = self.core.truncated(new) & ~ev.terminated
        terms = dict(zip(TERMS, ev.terms, strict=True))
        return StepResult(new, ev.frame, ev.obs, ev.reward, terms, ev.terminated, truncated,
                          clipped, act, accel, yaw_rate)
