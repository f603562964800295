"""The RL task on the batched core: action rule, observation, reward, episode end.

:class:`FleetTask` is the one implementation of the environment's step rules; the
PettingZoo ParallelEnv (one world), the Gymnasium adapters and the vector envs
(many worlds) are thin views of it (:mod:`coordpf_env.view`), and
:func:`coordpf_env.simulate.simulate` runs it too. Actions are normalised, shape
(W, N, 2) in [-1, 1] (:mod:`coordpf_env.actions`); components outside the box are
clipped and counted; the views refuse non-finite values before they get here.

The reward is v0's (:mod:`coordpf_env.reward`, computed in the compiled step) or, when
the scenario sets ``reward_v1``, task v1's (:mod:`coordpf_env.reward_v1`): computed
here from the compiled step's true errors; its shaping needs the potential of the state
a step starts from, which the state carries (``aux[POTENTIAL]``, set at every start and
restart; a state without it, e.g. one made by ``core.initial_state``, gets it from one
evaluation at its first step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordpf_env import reward_v1 as R1
from coordpf_env.arraytypes import BoolArray, Float32Array, FloatArray, IntArray
from coordpf_env.core import Evaluation, FleetCore, FleetState, Frame
from coordpf_env.infos import InfoSchema
from coordpf_env.reward import TERMS
from coordpf_env.scenario import Scenario

#: ``FleetState.aux`` key of task v1's potential Phi(x) at the state (W, N)
POTENTIAL = "reward_v1_potential"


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
        #: task v1's reward parameters (None: reward v0)
        self.reward_v1 = scenario.reward_v1
        #: the reward's terms, in order (the info keys ``reward_<term>``)
        self.terms = TERMS if self.reward_v1 is None else R1.TERMS_V1
        columns = [self.core.obs_names.index(name) for name in R1.QUANTITIES]
        self._reward_v1 = None if self.reward_v1 is None else R1.RewardKernel(
            self.reward_v1, scenario.reward, scenario.dt, self.core.obs_low[columns],
            self.core.obs_high[columns])
        #: the per-vehicle info columns every view reports (:mod:`coordpf_env.infos`)
        self.infos = InfoSchema(self.core, self.terms)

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
        if self.reward_v1 is not None:
            state.aux[POTENTIAL] = self._potential(ev.frame)
        return state, ev.frame, ev.obs

    def evaluate(self, state: FleetState) -> Evaluation:
        """The evaluation of ``state`` in this task's observation layout (no reward)."""
        return self.core.evaluate(state, minimal=self.minimal_obs)

    def restart(self, state: FleetState, worlds: np.ndarray, fresh: FleetState) -> Evaluation:
        """Overwrite ``worlds`` (indices or a mask) of ``state`` with the worlds of
        ``fresh``, in place; returns the evaluation of ``fresh`` only (its rows, in order:
        the restarted worlds' first frame and observation)."""
        state.assign(worlds, fresh)
        ev = self.evaluate(fresh)
        if self.reward_v1 is not None:
            phi = (state.aux[POTENTIAL].copy() if POTENTIAL in state.aux
                   else self._potential(self.core.frame(state)))
            phi[worlds] = self._potential(ev.frame)
            state.aux[POTENTIAL] = phi
        return ev

    def step(self, state: FleetState, action: np.ndarray) -> StepResult:
        """One control period for every world under normalised ``action`` (W, N, 2).

        The caller validates the action (:func:`~coordpf_env.actions.check_action`)
        where it has names for the message; here it is clipped. The frame,
        termination, reward and observation come from the one compiled evaluation of
        the new state; a terminated world's outputs are kept finite even from a
        blown-up state.
        """
        new, cmd, ev = self.core.advance(state, action, self.minimal_obs)
        if self.reward_v1 is None:
            terms = dict(zip(TERMS, ev.terms, strict=True))
            reward = ev.reward
        else:
            phi = state.aux.get(POTENTIAL)
            if phi is None:
                phi = self._potential(self.core.frame(state))
            assert self._reward_v1 is not None
            rows, phi_next = self._reward_v1.terms(self._quantities(ev.frame), cmd.action,
                                                   ev.terminated, phi)
            terms = dict(zip(R1.TERMS_V1, rows, strict=True))
            reward = rows.sum(axis=0)
            new = FleetState(new.q, new.t, new.steps, {**new.aux, POTENTIAL: phi_next})
        return StepResult(new, ev.frame, ev.obs, reward, terms, ev.terminated,
                          self.core.truncated(new) & ~ev.terminated, cmd.clipped, cmd.action,
                          cmd.accel, cmd.yaw_rate)

    def _quantities(self, frame: Frame) -> tuple[FloatArray, ...]:
        """The true quantities reward v1 reads (:data:`coordpf_env.reward_v1.QUANTITIES`)."""
        return tuple(getattr(frame.obs, name) for name in R1.QUANTITIES)

    def _potential(self, frame: Frame) -> FloatArray:
        """Task v1's Phi at a frame, (W, N)."""
        assert self._reward_v1 is not None
        return self._reward_v1.potential(self._quantities(frame))
