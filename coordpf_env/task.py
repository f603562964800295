"""The RL task on the batched core: action rule, observation, reward, episode end.

:class:`FleetTask` is the one implementation of the environment's step rules; the
PettingZoo ParallelEnv (one world), the Gymnasium adapters and the vector envs
(many worlds) are thin views of it (:mod:`coordpf_env.view`), and
:func:`coordpf_env.simulate.simulate` runs it too. Actions are normalised, shape
(W, N, 2) in [-1, 1] (:mod:`coordpf_env.actions`); components outside the box are
clipped and counted; the views refuse non-finite values before they get here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordpf_env.arraytypes import BoolArray, Float32Array, FloatArray, IntArray
from coordpf_env.core import Evaluation, FleetCore, FleetState, Frame
from coordpf_env.infos import InfoSchema
from coordpf_env.reward import TERMS
from coordpf_env.scenario import Scenario


@dataclass
class StepResult:
    """What one task step returns, for all W worlds."""

    state: FleetState
    frame: Frame
    obs: Float32Array  # (W, N, D)
    reward: FloatArray  # (W, N) float64
    terms: dict[str, FloatArray]  # weighted reward terms, (W, N) each
    terminated: BoolArray  # (W,)
    truncated: BoolArray  # (W,), false where terminated
    clipped: IntArray  # (W, N): action components that were outside [-1, 1]
    action: FloatArray  # (W, N, 2) clipped normalised action applied
    accel: FloatArray  # (W, N) applied physical commands
    yaw_rate: FloatArray


class FleetTask:
    """Step rules of the coordpf task over ``num_worlds`` worlds of one scenario.

    Args:
        scenario: the task.
        num_worlds: W.
        minimal_obs: observe only (s_e, y_e, psi_e, delta_s) (and the scenario's extras).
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
        #: the per-vehicle info columns every view reports (:mod:`coordpf_env.infos`)
        self.infos = InfoSchema(self.core)

    @property
    def num_worlds(self) -> int:
        return self.core.num_worlds

    @property
    def n_vehicles(self) -> int:
        return self.core.n

    def reset(self, rng: np.random.Generator) -> tuple[FleetState, Frame, Float32Array]:
        """Fresh initial state of all worlds: (state, frame, obs)."""
        return self.start(self.core.initial_state(rng))

    def start(self, state: FleetState) -> tuple[FleetState, Frame, Float32Array]:
        """(state, frame, obs) of a fresh ``state``: an episode's first observation."""
        ev = self.evaluate(state)
        return state, ev.frame, ev.obs

    def evaluate(self, state: FleetState) -> Evaluation:
        """The evaluation of ``state`` in this task's observation layout (no reward)."""
        return self.core.evaluate(state, minimal=self.minimal_obs)

    def restart(self, state: FleetState, worlds: np.ndarray, fresh: FleetState) -> Evaluation:
        """Overwrite ``worlds`` (indices or a mask) of ``state`` with the worlds of
        ``fresh``, in place; returns the evaluation of ``fresh`` only (its rows, in order:
        the restarted worlds' first frame and observation)."""
        state.assign(worlds, fresh)
        return self.evaluate(fresh)

    def step(self, state: FleetState, action: np.ndarray) -> StepResult:
        """One control period for every world under normalised ``action`` (W, N, 2).

        The caller validates the action (:func:`~coordpf_env.actions.check_action`)
        where it has names for the message; here it is clipped. The frame,
        termination, reward and observation come from the one compiled evaluation of
        the new state; a terminated world's outputs are kept finite even from a
        blown-up state.
        """
        new, cmd, ev = self.core.advance(state, action, self.minimal_obs)
        terms = dict(zip(TERMS, ev.terms, strict=True))
        return StepResult(new, ev.frame, ev.obs, ev.reward, terms, ev.terminated,
                          self.core.truncated(new) & ~ev.terminated, cmd.clipped, cmd.action,
                          cmd.accel, cmd.yaw_rate)
