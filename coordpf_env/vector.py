"""Vectorised views of the batched task: many worlds stepped together, one rng per world.

:class:`~coordpf_env.view.WorldBatch` is the shared machinery of every vector env of
the project (this module's Gymnasium vector envs and the SB3 ``VecEnv`` of
``agents.vec_env``): W worlds of one :class:`~coordpf_env.task.FleetTask` stepped by
one batched call, restarted world by world (each restart evaluates only the worlds it
re-draws).

Seeding (the contract the equivalence tests check): world k owns its own
``np.random.Generator``. Seeding world k with the integer ``s_k`` makes it
``np.random.default_rng(s_k)`` and every initial condition of world k (first episode
and every auto-reset after it) is drawn from that generator with
``core.initial_state(rng_k, 1)`` -- exactly what a single-world env
(``CoordPFParallelEnv``, ``FleetEnv``) draws after ``reset(seed=s_k)`` followed by
unseeded resets. So W worlds of a vector env step the same trajectories as W
independent single-world envs seeded ``s_0 .. s_{W-1}`` under the same actions.
Unseeded worlds start from fresh OS entropy (``np.random.SeedSequence().spawn``),
never from numpy's global state.

The Gymnasium vector envs (``FleetVectorEnv``, ``SingleVehicleVectorEnv``) follow
Gymnasium's rule for integer seeds: ``reset(seed=s)`` seeds sub-env i with ``s + i``.
They use next-step autoreset (``AutoresetMode.NEXT_STEP``, Gymnasium's default and the
mode every Gymnasium vector wrapper supports): the step that ends a world returns its
final observation; the next step ignores that world's action and returns its first
observation of a new episode with zero reward.

Infos keep Gymnasium's vector layout (``infos[key]`` batched over sub-envs,
``infos["_" + key]`` the mask of sub-envs that report it) with the single-world
views' flat keys (:mod:`coordpf_env.infos`): every key at reset and at every step,
every mask all true; a sub-env restarting on a step reports its reset values
(zero reward terms and counts), as a ``SyncVectorEnv`` of the single-world env does.

No torch or stable-baselines3 import here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from coordpf_env.actions import ACTION_DIM, check_action, check_finite_rows
from coordpf_env.gym_env import learned_vehicle_and_others
from coordpf_env.infos import fleet_infos, vector_layout, vehicle_infos
from coordpf_env.policy import Policy
from coordpf_env.scenario import Scenario
from coordpf_env.task import StepResult
from coordpf_env.validate import WORLDS_MAX, Choice, Integer, check, check_options, check_seed, fail
from coordpf_env.view import Seeds, TaskView, WorldBatch, check_flag

__all__ = ["FleetVectorEnv", "Seeds", "SingleVehicleVectorEnv", "WorldBatch"]


# --------------------------------------------------------------------------- Gymnasium
def _vector_seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    """Gymnasium's rule: None -> unseeded, int s -> s + i, or one seed per sub-env."""
    if seed is None:
        return [None] * n
    if not isinstance(seed, list | tuple | np.ndarray):  # one seed: the rule of every view
        base = check_seed(seed, "seed")
        assert base is not None
        return [base + i for i in range(n)]
    if len(seed) != n:
        raise fail("seed", seed, f"must be None, an integer >= 0 or a list of num_envs = {n} "
                                 "seeds")
    return [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]


class _TaskVectorEnv(TaskView, VectorEnv):
    """Shared plumbing of the Gymnasium vector envs: W worlds, next-step autoreset."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20,
                                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def _setup_vector(self, num_envs: int, scenario: str | Scenario, render_mode: str | None,
                      max_episode_steps: int | None, overrides: dict[str, Any],
                      task_minimal: bool, info_detail: bool) -> None:
        self.num_envs = check("num_envs", num_envs, Integer(1, WORLDS_MAX))
        self.render_mode = check("render_mode", render_mode, Choice((None, "rgb_array")))
        self._setup(scenario, overrides, num_worlds=self.num_envs, minimal_obs=task_minimal,
                    info_detail=info_detail, max_steps=max_episode_steps,
                    steps_name="max_episode_steps")
        self.worlds = WorldBatch(self.task)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._renderer: Any = None

    def _finish_spaces(self) -> None:
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    # -- hooks of the two views
    def _joint_action(self, actions: Any, live: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _view(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _reward(self, res: StepResult) -> np.ndarray:
        raise NotImplementedError

    def _flat_infos(self, columns: dict[str, np.ndarray], rewards: np.ndarray
                    ) -> dict[str, Any]:
        """The view's batched flat infos from the task's columns (:mod:`coordpf_env.infos`)."""
        raise NotImplementedError

    def _infos(self, columns: dict[str, np.ndarray], rewards: np.ndarray) -> dict[str, Any]:
        return vector_layout(self._flat_infos(columns, rewards), self.num_envs,
                             self.info_detail)

    # -- API
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Restart every sub-env; ``seed``: None, an int (sub-env i gets seed + i) or a list."""
        check_options(options)
        seeds = _vector_seeds(seed, self.num_envs)
        if isinstance(seed, int | np.integer):
            super().reset(seed=int(seed))
        self.worlds.seed(seeds)
        ev = self.worlds.reset()
        assert self.worlds.state is not None
        self._started(self.worlds.state, ev.frame, ev.obs)
        self._autoreset[:] = False
        infos = self._infos(self._columns(), np.zeros((self.num_envs, self.n_vehicles)))
        return self._view(ev.obs), infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        """One step of every sub-env (next-step autoreset of those that ended before)."""
        state = self.worlds.state
        if state is None:
            raise RuntimeError("step() called before reset()")
        restart = self._autoreset
        live = ~restart
        act = self._joint_action(actions, live)
        res = self.task.step(state, act)
        obs, rewards = res.obs, np.where(live[:, None], res.reward, 0.0)
        reward = self._reward(res)
        terminated, truncated = res.terminated, res.truncated
        frame = res.frame
        ended = np.flatnonzero(restart)
        if ended.size:  # the restarting sub-envs: their new episode's first frame and obs
            fresh = self.worlds.restart(res.state, ended)
            obs[ended] = fresh.obs
            frame = frame.splice(ended, fresh.frame)
            reward = np.where(restart, 0.0, reward)
            terminated = terminated & live
            truncated = truncated & live
        self.worlds.state = res.state
        self._stepped(res)
        self._frame, self._obs = frame, obs
        self._autoreset = terminated | truncated
        # a restarting sub-env reports its reset values (zero terms and counts)
        columns = self.task.infos.columns(res.state, frame, res, live)
        return self._view(obs), reward, terminated, truncated, self._infos(columns, rewards)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per sub-env for ``render_mode='rgb_array'`` (None otherwise)."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass "
                            "render_mode='rgb_array' to the constructor")
            return None
        state = self.worlds.state
        if state is None:
            raise RuntimeError("render() needs a state: call reset() first")
        if self._renderer is None:
            from coordpf_env.render import TaskRenderer  # lazy: drawing library

            self._renderer = TaskRenderer(self.scenario, "rgb_array", self.metadata["render_fps"])
        return tuple(self._renderer.frame(state, self.frame, w) for w in range(self.num_envs))

    def _check_finite(self, per: np.ndarray, live: np.ndarray) -> None:
        """ValueError naming the sub-env and vehicle of a non-finite live action."""
        check_finite_rows(per, lambda k: f"action for sub-env {k[0]} ({self.agent_ids[k[1]]})",
                          live[:, None])


class FleetVectorEnv(_TaskVectorEnv):
    """W copies of :class:`~coordpf_env.gym_env.FleetEnv` as one batched Gymnasium vector env.

    Same spaces, reward (mean over vehicles), episode ends and infos as a
    ``gymnasium.vector.SyncVectorEnv`` of ``FleetEnv`` with next-step autoreset, and
    the same trajectories under the same seeds and actions (see the module docstring).

    Args:
        num_envs: W.
        scenario: preset name or :class:`~coordpf_env.scenario.Scenario`.
        render_mode: None or ``"rgb_array"`` (``render()`` returns one frame per sub-env).
        minimal_obs: per-vehicle observation (s_e, y_e, psi_e, delta_s) only.
        max_episode_steps: horizon in steps (sets ``Scenario.horizon``), as ``make_vec`` passes.
        info_detail: add the nested ``reward_terms`` dict to the infos.
        **overrides: Scenario fields.
    """

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = "paper",
                 render_mode: str | None = None, minimal_obs: bool = False,
                 max_episode_steps: int | None = None, info_detail: bool = False,
                 **overrides: Any) -> None:
        self.minimal_obs = check_flag("minimal_obs", minimal_obs)
        self._setup_vector(num_envs, scenario, render_mode, max_episode_steps, overrides,
                           self.minimal_obs, info_detail)
        n = self.n_vehicles
        self.single_observation_space = spaces.Box(np.tile(self.task.obs_low, n),
                                                   np.tile(self.task.obs_high, n),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (n * ACTION_DIM,), dtype=np.float32)
        self._finish_spaces()

    def _joint_action(self, actions: Any, live: np.ndarray) -> np.ndarray:
        n = self.n_vehicles
        actions = check_action(actions, "actions (shape (num_envs, N * 2))",
                               (self.num_envs, n * ACTION_DIM), finite=False)
        per = actions.reshape(self.num_envs, n, ACTION_DIM)
        self._check_finite(per, live)
        return np.where(live[:, None, None], per, 0.0)  # restarting sub-envs ignore theirs

    def _view(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, -1)

    def _reward(self, res: StepResult) -> np.ndarray:
        return np.mean(res.reward, axis=1)

    def _flat_infos(self, columns: dict[str, np.ndarray], rewards: np.ndarray
                    ) -> dict[str, Any]:
        return fleet_infos(columns, rewards)


class SingleVehicleVectorEnv(_TaskVectorEnv):
    """W copies of :class:`~coordpf_env.gym_env.SingleVehicleEnv` as one batched vector env.

    Vehicle ``vehicle`` of every world is learned; the others are driven by the
    injected ``others`` policy on their own full observations (one batched
    ``predict`` over all worlds). Same spaces, reward, episode ends and infos as a
    ``SyncVectorEnv`` of ``SingleVehicleEnv`` with next-step autoreset.

    Args:
        num_envs: W.
        scenario: preset name or :class:`~coordpf_env.scenario.Scenario`.
        vehicle: index of the learned vehicle (0 is the leader).
        render_mode: None or ``"rgb_array"``.
        minimal_obs: the learned vehicle observes (s_e, y_e, psi_e, delta_s) only.
        others: policy of the other vehicles (``predict`` on (n, D) full observations);
            required (``baselines.envs.single_vehicle_vector_env`` injects the reference
            controller). A recurrent one gets its state back each step and
            ``episode_start`` True for the rows of every sub-env on its first step after
            a reset or an autoreset.
        max_episode_steps: horizon in steps (sets ``Scenario.horizon``).
        info_detail: add the nested ``reward_terms`` dict to the infos.
        **overrides: Scenario fields.
    """

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = "paper", vehicle: int = 0,
                 render_mode: str | None = None, minimal_obs: bool = False,
                 others: Policy | None = None, max_episode_steps: int | None = None,
                 info_detail: bool = False, **overrides: Any) -> None:
        self.minimal_obs = check_flag("minimal_obs", minimal_obs)
        self._setup_vector(num_envs, scenario, render_mode, max_episode_steps, overrides, False,
                           info_detail)
        self.vehicle, self.others = learned_vehicle_and_others(self.scenario, vehicle, others)
        self.agent_id = self.agent_ids[self.vehicle]
        # the learned vehicle's layout (the task observes the full one, for the others)
        self._index = self.task.core.minimal_index if self.minimal_obs else slice(None)
        self.single_observation_space = spaces.Box(self.task.obs_low[self._index],
                                                   self.task.obs_high[self._index],
                                                   dtype=np.float32)
        self.obs_dim = int(self.single_observation_space.shape[0])
        self.single_action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        self._finish_spaces()
        self._others_state: Any = None  # a recurrent ``others`` policy's state
        self._others_start = np.ones(self.num_envs * self.n_vehicles, dtype=bool)

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        out = super().reset(seed=seed, options=options)
        self._others_state = None
        self._others_start[:] = True  # every row starts an episode at the next predict
        return out

    def _joint_action(self, actions: Any, live: np.ndarray) -> np.ndarray:
        actions = check_action(actions, "actions (shape (num_envs, 2))",
                               (self.num_envs, ACTION_DIM), finite=False)
        self._check_finite(actions[:, None], live)
        assert self._obs is not None
        n, d = self.n_vehicles, self._obs.shape[-1]
        joint, self._others_state = self.others.predict(
            self._obs.reshape(-1, d), state=self._others_state,
            episode_start=self._others_start.copy(), deterministic=True)
        # a restarting sub-env ignores this step's actions and is re-drawn now: its rows
        # start their episode at the next predict
        self._others_start = np.repeat(~live, n)
        joint = np.array(joint, dtype=np.float64).reshape(self.num_envs, n, ACTION_DIM)
        joint[:, self.vehicle] = actions
        return np.where(live[:, None, None], joint, 0.0)

    def _view(self, obs: np.ndarray) -> np.ndarray:
        return obs[:, self.vehicle][..., self._index].copy()

    def _reward(self, res: StepResult) -> np.ndarray:
        return res.reward[:, self.vehicle].copy()

    def _flat_infos(self, columns: dict[str, np.ndarray], rewards: np.ndarray
                    ) -> dict[str, Any]:
        return vehicle_infos(columns, self.vehicle)
