"""Gymnasium adapters over one world of :class:`~coordpf_env.task.FleetTask`.

- :class:`FleetEnv` (``coordpf/Fleet-v0``): one centralised agent drives the whole
  fleet: joint observation (N * D,) (agent-major: vehicle 0's D entries first) and
  joint action (N * 2,); the reward is the **mean** of the N per-agent rewards, so it
  stays in [-sum(weights), 0] whatever N.
- :class:`SingleVehicleEnv` (``coordpf/SingleVehicle-v0``): vehicle ``vehicle`` is
  learned; the others are driven by an injected policy (``others``; the id, which
  :mod:`baselines.envs` registers, injects the reference controller) acting on their
  own observations; the reward is the learned vehicle's.

Both: step rules, observation bounds and reward are FleetTask's (see
:class:`~coordpf_env.env.CoordPFParallelEnv` for the tables); ``reset(seed=...)``
seeds ``self.np_random`` through ``super().reset``, the one generator of the
initial conditions (None or an int >= 0, as in every view); ``terminated`` (corridor
left / non-finite state) and ``truncated`` (horizon) are distinct, and ``step()``
after either raises ``RuntimeError`` until ``reset()`` (as the ParallelEnv).
``info`` has the same flat keys at reset and at every step
(:mod:`coordpf_env.infos`): ``reward_<term>`` holds each weighted reward term (they
sum to the reward; 0.0 at reset); ``info_detail=True`` adds the nested
``reward_terms`` dict.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from coordpf_env.actions import (
    ACTION_DIM,
    check_action,
    check_finite_rows,
    from_command,
)
from coordpf_env.infos import add_detail, fleet_infos, vehicle_infos
from coordpf_env.policy import Policy
from coordpf_env.render import RENDER_MODES, TaskRenderer, check_render_mode
from coordpf_env.scenario import Scenario
from coordpf_env.task import StepResult
from coordpf_env.validate import Integer, check, check_options, check_seed
from coordpf_env.view import TaskView, check_flag


def learned_vehicle_and_others(scenario: Scenario, vehicle: Any,
                               others: Policy | None) -> tuple[int, Policy]:
    """Validate the learned vehicle's index and the policy that drives the others.

    The env layer holds no controller of its own: the policy of the other vehicles is
    injected. ``gymnasium.make("baselines:coordpf/SingleVehicle-v0")`` and
    :func:`baselines.envs.single_vehicle_env` inject the reference controller.
    """
    vehicle = check("vehicle", vehicle, Integer(0, scenario.n_vehicles - 1))
    if others is None:
        raise ValueError("others must be the policy that drives the other vehicles (predict on "
                         "their (N, D) observations), got None; gymnasium.make("
                         "'baselines:coordpf/SingleVehicle-v0') or "
                         "baselines.envs.single_vehicle_env(...) inject the reference controller")
    if not isinstance(others, Policy):
        raise ValueError(f"others must be a policy with predict(obs), got {others!r}")
    return int(vehicle), others


def _scalars(info: dict[str, Any]) -> dict[str, Any]:
    """Numpy scalars as Python numbers (the per-world info of a single-world view)."""
    return {k: v.item() if isinstance(v, np.generic) else v for k, v in info.items()}


class _TaskView(TaskView, gym.Env[np.ndarray, np.ndarray]):
    """Shared plumbing of the single-world Gymnasium views: rendering, reset, step rules."""

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def _setup_view(self, scenario: str | Scenario, render_mode: str | None,
                    minimal_obs: bool, overrides: dict[str, Any],
                    task_minimal: bool | None = None, info_detail: bool = False) -> None:
        self.render_mode = check_render_mode(render_mode)
        self.minimal_obs = check_flag("minimal_obs", minimal_obs)
        self._setup(scenario, overrides, info_detail=info_detail,
                    minimal_obs=self.minimal_obs if task_minimal is None else task_minimal)
        self._renderer = TaskRenderer(self.scenario, render_mode, self.metadata["render_fps"])
        self._ended = False  # the episode terminated or was truncated: step() needs reset()

    def _reset_task(self, seed: int | None) -> np.ndarray:
        super().reset(seed=check_seed(seed))
        self._started(*self.task.reset(self.np_random))
        self._ended = False
        if self.render_mode == "human":
            self.render()
        assert self._obs is not None
        return self._obs

    def _check_live(self) -> None:
        """RuntimeError before the first reset and after the episode ended (as the ParallelEnv)."""
        if self._state is None:
            raise RuntimeError("step() called before reset()")
        if self._ended:
            raise RuntimeError("step() called after the episode ended (terminated or "
                               "truncated); call reset()")

    def _step_task(self, action: np.ndarray) -> StepResult:
        self._check_live()
        res = self.task.step(self.sim_state, action)
        self._stepped(res)
        self._ended = bool(res.terminated[0] or res.truncated[0])
        if self.render_mode == "human":
            self.render()
        return res

    def render(self) -> np.ndarray | None:
        """An RGB frame for ``"rgb_array"``; shows the window for ``"human"``."""
        return self._renderer.render(self._state, self._frame)

    def close(self) -> None:
        self._renderer.close()

    def action_from_command(self, accel: Any, yaw_rate: Any) -> np.ndarray:
        """Normalised action(s) (..., 2) float32 for physical commands (S1: a [m/s^2],
        r [rad/s]; S9: force [N], torque [N m]), clipped to the box."""
        return from_command(accel, yaw_rate, self.scenario)


class FleetEnv(_TaskView):
    """Centralised fleet env: joint observation and joint action of all N vehicles.

    Args:
        scenario: preset name or :class:`~coordpf_env.scenario.Scenario`.
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``.
        minimal_obs: per-vehicle observation (s_e, y_e, psi_e, delta_s) only.
        info_detail: add the nested ``reward_terms`` dict to ``info``.
        **overrides: Scenario fields.

    Observation ``Box((N * D,), float32)``: the per-agent observations of the
    ParallelEnv, vehicle 0 first. Action ``Box(-1, 1, (N * 2,), float32)``: vehicle
    i's normalised (acceleration, yaw rate) at entries 2i, 2i + 1. Reward: mean of
    the per-agent rewards. ``info``, the same keys at reset and every step
    (:func:`~coordpf_env.infos.fleet_infos`): ``delta_s`` (N,) [m],
    ``formation_error`` (N,) [m], ``agent_rewards`` (N,), ``clipped_actions`` (int,
    components clipped this step), ``reward_<term>`` (float, each the mean over
    vehicles; zeros at reset) and the scenario's condition keys (N,).
    """

    def __init__(self, scenario: str | Scenario = "paper", render_mode: str | None = None,
                 minimal_obs: bool = False, info_detail: bool = False,
                 **overrides: Any) -> None:
        self._setup_view(scenario, render_mode, minimal_obs, overrides, info_detail=info_detail)
        n = self.n_vehicles
        self.observation_space = spaces.Box(np.tile(self.task.obs_low, n),
                                            np.tile(self.task.obs_high, n), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n * ACTION_DIM,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        check_options(options)
        obs = self._reset_task(seed)
        return obs[0].ravel(), self._info(None)

    def _info(self, res: StepResult | None) -> dict[str, Any]:
        """The fleet's info; ``res`` None (a reset) gives zero rewards and counts."""
        rewards = np.zeros((1, self.n_vehicles)) if res is None else res.reward.copy()
        info = {k: v[0] for k, v in fleet_infos(self._columns(res), rewards).items()}
        return add_detail(_scalars(info), self.info_detail)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._check_live()
        n = self.n_vehicles
        arr = check_action(action, "the fleet action (2 entries per vehicle)",
                           (n * ACTION_DIM,), finite=False)
        per = arr.reshape(n, ACTION_DIM)
        check_finite_rows(per, lambda i: f"action for {self.agent_ids[i[0]]}")
        res = self._step_task(per[None])
        return (res.obs[0].ravel(), float(np.mean(res.reward[0])), bool(res.terminated[0]),
                bool(res.truncated[0]), self._info(res))


class SingleVehicleEnv(_TaskView):
    """One vehicle learned, the rest driven by an injected policy (``others``).

    Args:
        scenario: preset name or :class:`~coordpf_env.scenario.Scenario`.
        vehicle: index of the learned vehicle (0 is the leader).
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``.
        minimal_obs: the learned vehicle observes (s_e, y_e, psi_e, delta_s) only
            (the controlled vehicles still read their full observations).
        others: policy of the other vehicles (``predict`` on their (N, D) full
            observations); required (``baselines.envs.single_vehicle_env`` injects the
            reference controller). A recurrent one gets its state back each step and
            ``episode_start`` True (all N rows) on the first step after a reset.
        info_detail: add the nested ``reward_terms`` dict to ``info``.
        **overrides: Scenario fields.

    Observation ``Box((D,), float32)`` and action ``Box(-1, 1, (2,), float32)`` of the
    learned vehicle, as in the ParallelEnv; reward and ``info``
    (:func:`~coordpf_env.infos.vehicle_infos`: ``delta_s``, ``formation_error``,
    ``clipped_actions``, ``reward_<term>``, the scenario's condition keys; the same
    keys at reset, with zero counts and terms) are that vehicle's.
    """

    def __init__(self, scenario: str | Scenario = "paper", vehicle: int = 0,
                 render_mode: str | None = None, minimal_obs: bool = False,
                 others: Policy | None = None, info_detail: bool = False,
                 **overrides: Any) -> None:
        self._setup_view(scenario, render_mode, minimal_obs, overrides, task_minimal=False,
                         info_detail=info_detail)
        self.vehicle, self.others = learned_vehicle_and_others(self.scenario, vehicle, others)
        self.agent_id = self.agent_ids[self.vehicle]
        # the learned vehicle's layout (the task observes the full one, for the others)
        self._index = self.task.core.minimal_index if self.minimal_obs else slice(None)
        self.observation_space = spaces.Box(self.task.obs_low[self._index],
                                            self.task.obs_high[self._index], dtype=np.float32)
        self.obs_dim = int(self.observation_space.shape[0])
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        self._others_state: Any = None  # a recurrent ``others`` policy's state
        self._others_start = np.ones(self.n_vehicles, dtype=bool)

    def _own(self, obs: np.ndarray) -> np.ndarray:
        return obs[0, self.vehicle][self._index].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        check_options(options)
        obs = self._reset_task(seed)
        self._others_state = None
        self._others_start[:] = True  # the others' next predict starts their episode
        return self._own(obs), self._info(None)

    def _info(self, res: StepResult | None) -> dict[str, Any]:
        """The learned vehicle's info; ``res`` None (a reset) gives zero terms and counts."""
        info = {k: v[0] for k, v in vehicle_infos(self._columns(res), self.vehicle).items()}
        return add_detail(_scalars(info), self.info_detail)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._check_live()
        arr = check_action(action, f"action for {self.agent_id}", (ACTION_DIM,))
        assert self._obs is not None
        joint, self._others_state = self.others.predict(
            self._obs[0], state=self._others_state, episode_start=self._others_start.copy(),
            deterministic=True)
        self._others_start[:] = False
        joint = np.array(joint, dtype=np.float64).reshape(self.n_vehicles, ACTION_DIM)
        joint[self.vehicle] = arr
        res = self._step_task(joint[None])
        return (self._own(res.obs), float(res.reward[0, self.vehicle]), bool(res.terminated[0]),
                bool(res.truncated[0]), self._info(res))
