"""The PettingZoo ParallelEnv of coordpf: one world of :class:`~coordpf_env.task.FleetTask`.

The env holds a state and a generator; every step rule (action clipping and scaling,
dynamics, observation, reward, episode end) is :class:`~coordpf_env.task.FleetTask`'s.
The class docstring of :class:`CoordPFParallelEnv` is assembled from the observation
layout (:data:`~coordpf_env.observation.OBS_FIELDS`), the reward module and the info
schema, so the tables cannot drift from the code; it is built on first read (it
evaluates the ``paper`` preset's observation bounds), not at import.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv

from coordpf_env import reward as _reward_module
from coordpf_env.actions import ACTION_DIM, check_action, from_command
from coordpf_env.core import PSI, V, X, Y
from coordpf_env.infos import add_detail, info_table
from coordpf_env.observation import MINIMAL_DIM, observation_field
from coordpf_env.paths import wrap_to_pi
from coordpf_env.render import RENDER_MODES, TaskRenderer, check_render_mode
from coordpf_env.scenario import SCENARIOS, Scenario, get_scenario
from coordpf_env.task import FleetTask, StepResult
from coordpf_env.validate import check_options, check_seed
from coordpf_env.vehicles import MODELS
from coordpf_env.view import TaskView, agent_ids, check_flag, resolve_scenario

ENV_NAME = "coordpf_v0"
__all__ = ["CoordPFParallelEnv", "ENV_NAME", "agent_ids", "check_flag", "env",
           "observation_table", "parallel_env", "resolve_scenario"]


def observation_table(scenario: str | Scenario = "paper", minimal_obs: bool = False) -> str:
    """Markdown table of the per-agent observation: index, name, unit, range, meaning.

    The ranges are the observation space bounds of ``scenario`` (they depend on its
    corridor, limits and path); values are clipped to them.
    """
    task = FleetTask(get_scenario(scenario), 1, minimal_obs)
    rows = ["| index | name | unit | range | meaning |", "|---|---|---|---|---|"]
    for i, f in enumerate(observation_field(name) for name in task.obs_names):
        rows.append(f"| {i} | `{f.name}` | {f.unit} | [{task.obs_low[i]:.4g}, "
                    f"{task.obs_high[i]:.4g}] | {f.meaning} |")
    return "\n".join(rows)


class _ClassDoc:
    """The ParallelEnv's docstring, built on first read (``help``, ``inspect.getdoc``,
    Sphinx) by :func:`_class_doc`."""

    def __get__(self, obj: Any, owner: Any = None) -> str:
        return _class_doc()


class CoordPFParallelEnv(TaskView, ParallelEnv):
    __doc__ = _ClassDoc()

    metadata: dict[str, Any] = {"name": ENV_NAME, "render_modes": list(RENDER_MODES),
                                "render_fps": 20, "is_parallelizable": True}

    def __init__(self, scenario: str | Scenario = "paper", render_mode: str | None = None,
                 minimal_obs: bool = False, max_cycles: int | None = None,
                 info_detail: bool = False, **overrides: Any) -> None:
        self.render_mode = check_render_mode(render_mode)
        self.minimal_obs = check_flag("minimal_obs", minimal_obs)
        self._setup(scenario, overrides, minimal_obs=self.minimal_obs, info_detail=info_detail,
                    max_steps=max_cycles)
        self._renderer = TaskRenderer(self.scenario, render_mode, self.metadata["render_fps"])
        n = self.n_vehicles
        self.possible_agents: list[str] = list(self.agent_ids)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.observation_spaces = {a: spaces.Box(self.task.obs_low, self.task.obs_high,
                                                 dtype=np.float32) for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
                              for a in self.possible_agents}
        # poses: x, y in the box every position of an episode lies in (FleetCore.position_
        # bounds), psi wrapped to (-pi, pi], v in FleetCore.surge_range; all float32-exact
        self._pose_low, self._pose_high = self._pose_bounds()
        self.state_space = spaces.Box(
            low=np.concatenate([np.tile(self.task.obs_low, n), self._pose_low.astype(np.float32)]),
            high=np.concatenate([np.tile(self.task.obs_high, n),
                                 self._pose_high.astype(np.float32)]),
            dtype=np.float32)
        self._rng = np.random.default_rng()
        self._clipped_total = np.zeros(n, dtype=np.int64)

    # ------------------------------------------------------------------ spaces
    def _pose_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Float32-exact bounds (4 N,) of the pose part of :meth:`state`: x, y, psi, v."""
        n = self.task.n_vehicles
        xy_low, xy_high = self.task.core.position_bounds()
        pi = float(np.float32(np.pi))  # float32(pi) > pi: holds every wrapped heading
        v_low, v_high = self.task.core.surge_range  # S1: [0, v_max]; S9: the model's
        low = np.repeat([xy_low[0], xy_low[1], -pi, v_low], n)
        high = np.repeat([xy_high[0], xy_high[1], pi, v_high], n)
        low32, high32 = low.astype(np.float32), high.astype(np.float32)  # round outwards
        low32 = np.where(low32 > low, np.nextafter(low32, np.float32(-np.inf)), low32)
        high32 = np.where(high32 < high, np.nextafter(high32, np.float32(np.inf)), high32)
        return low32.astype(np.float64), high32.astype(np.float64)

    def _agent_index(self, agent: str) -> int:
        if agent not in self._index:
            raise ValueError(f"unknown agent id {agent!r}; agents are {self.possible_agents}")
        return self._index[agent]

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation Box (the same object on every call)."""
        return self.observation_spaces[self.possible_agents[self._agent_index(agent)]]

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action Box(-1, 1, (2,), float32) (the same object on every call)."""
        return self.action_spaces[self.possible_agents[self._agent_index(agent)]]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode. ``seed`` (None or an int >= 0) re-seeds the env's one generator;
        ``options`` (None or a dict) is unused."""
        check_options(options)
        seed = check_seed(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        state, frame, obs = self.task.reset(self._rng)
        self._started(state, frame, obs)
        self._clipped_total[:] = 0
        self.agents = self.possible_agents[:]
        infos = self._infos(None)
        if self.render_mode == "human":
            self.render()
        return {a: obs[0, i] for i, a in enumerate(self.agents)}, infos

    def _action_array(self, actions: Any) -> np.ndarray:
        """Validated (1, N, 2) float64 array of the agents' normalised actions."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict mapping each agent id of {self.agents} to "
                             f"an array of shape ({ACTION_DIM},), got {type(actions).__name__}")
        for agent in actions:
            if agent not in self._index:
                raise ValueError(f"actions has unknown agent id {agent!r}; agents are "
                                 f"{self.possible_agents}")
        fast = self._fast_actions(actions)
        if fast is not None:
            return fast
        out = np.zeros((1, len(self.possible_agents), ACTION_DIM))
        for agent in self.agents:
            if agent not in actions:
                raise ValueError(f"actions has no entry for agent {agent!r}: every live agent "
                                 f"{self.agents} needs an action each step")
            out[0, self._index[agent]] = check_action(actions[agent], f"action for {agent}",
                                                      (ACTION_DIM,))
        return out

    def _fast_actions(self, actions: Mapping[str, Any]) -> np.ndarray | None:
        """The (1, N, 2) action array when every agent is live and has a finite float
        numpy array of shape (2,) (what policies return); None sends the call to the
        checks of :meth:`_action_array`, which name what is wrong."""
        agents = self.agents
        if len(actions) != len(agents) or len(agents) != len(self.possible_agents):
            return None
        rows = []
        for agent in agents:
            a = actions.get(agent)
            if type(a) is not np.ndarray or a.shape != (ACTION_DIM,) or a.dtype.kind != "f":
                return None
            rows.append(a)
        out = np.array(rows, dtype=np.float64)[None]
        return out if np.isfinite(out).all() else None

    def step(self, actions: dict[str, np.ndarray]) -> tuple[
            dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, dict[str, Any]]]:
        """Apply one normalised action per live agent for one control period (dt)."""
        if self._state is None:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        res = self.task.step(self._state, self._action_array(actions))
        self.follow(res)
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        agents = self.agents
        obs = {a: res.obs[0, i] for i, a in enumerate(agents)}
        rewards = {a: float(res.reward[0, i]) for i, a in enumerate(agents)}
        terminations = dict.fromkeys(agents, term)
        truncations = dict.fromkeys(agents, trunc)
        infos = self._infos(res)
        if term or trunc:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _infos(self, res: StepResult | None) -> dict[str, dict[str, Any]]:
        """Per-agent infos, the same keys at reset (``res`` None: zero terms and counts) and
        every step: the task's columns of the one world, and the episode's clipped count."""
        cols = self._columns(res)
        cols = {"delta_s": cols.pop("delta_s"), "formation_error": cols.pop("formation_error"),
                "clipped_actions": cols.pop("clipped_actions"),
                "clipped_actions_total": self._clipped_total[None], **cols}
        # one list per key (tolist() gives Python numbers), then a dict per agent
        rows = zip(*(v[0].tolist() for v in cols.values()), strict=True)
        return {a: add_detail(dict(zip(cols, row, strict=True)), self.info_detail)
                for a, row in zip(self.possible_agents, rows, strict=True)}

    def follow(self, res: StepResult) -> None:
        """Adopt a task step of this env's world as the env's new state (redraws "human").

        :meth:`step` uses it; so does :func:`~coordpf_env.rollout.rollout`, which runs the
        episode loop on the env's task.
        """
        self._stepped(res)
        self._clipped_total += res.clipped[0]
        if self.render_mode == "human":
            self.render()

    def state(self) -> np.ndarray:
        """Global state (float32): every agent's observation in agent order, then x, y, psi, v.

        Shape (N * D + 4 N,); x, y [m], psi [rad] wrapped to (-pi, pi], v [m/s], each
        (N,) in agent order. Lies in the finite :attr:`state_space`: x and y are bounded
        by the box every position of an episode can reach
        (:meth:`~coordpf_env.core.FleetCore.position_bounds`: the start positions widened
        by a horizon's drive at the top speed, intersected with the own paths' reachable extent
        widened by the corridor); values are clipped to the bounds (a no-op short of a
        non-finite state, which ends the episode and reads 0).
        """
        if self._obs is None or self._state is None:
            raise RuntimeError("state() called before reset()")
        q = self._state.q[:, 0]
        poses = np.concatenate([q[X], q[Y], wrap_to_pi(q[PSI]), q[V]])
        np.nan_to_num(poses, copy=False, nan=0.0)
        np.clip(poses, self._pose_low, self._pose_high, out=poses)
        return np.concatenate([self._obs[0].ravel(), poses.astype(np.float32)])

    def render(self) -> np.ndarray | None:
        """An RGB frame for ``"rgb_array"``; shows the window for ``"human"`` (returns None)."""
        return self._renderer.render(self._state, self._frame)

    def close(self) -> None:
        self._renderer.close()

    def action_from_command(self, accel: Any, yaw_rate: Any) -> np.ndarray:
        """Normalised action(s) (..., 2) float32 for physical commands: a [m/s^2] and
        r [rad/s] (S1), or a dynamic model's force [N] and torque [N m] (S9).

        The inverse of the env's action scaling
        (:func:`~coordpf_env.actions.normalised_action`); commands beyond the bounds are
        clipped to the box here, so they are not counted as clipped by :meth:`step`.
        Use it to drive the env with a controller that outputs physical commands:
        ``env.step({a: env.action_from_command(acc[i], r[i]) for i, a in enumerate(env.agents)})``.
        """
        return from_command(accel, yaw_rate, self.scenario)


def parallel_env(scenario: str | Scenario = "paper", **kwargs: Any) -> CoordPFParallelEnv:
    """``CoordPFParallelEnv(scenario, **kwargs)``: the short way in."""
    return CoordPFParallelEnv(scenario, **kwargs)


def env(scenario: str | Scenario = "paper", **kwargs: Any) -> AECEnv:
    """The same env through PettingZoo's Parallel-to-AEC conversion (PettingZoo's ``env``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, **kwargs))


# --------------------------------------------------------------------------- docstring
def _indent(text: str, n: int = 4) -> str:
    return "\n".join((" " * n + line) if line.strip() else "" for line in text.splitlines())


@functools.lru_cache(maxsize=1)
def _class_doc() -> str:
    reward_doc = (_reward_module.__doc__ or "").strip()
    models = ", ".join(f"``{name}``" for name in MODELS)
    return f"""Coordinated path following of N nonholonomic vehicles, as a PettingZoo ParallelEnv.

## Description
A leader (``vehicle_0``) follows a baseline path; followers ``vehicle_1`` ..
``vehicle_{{N-1}}`` follow parallel paths offset along its left normal (SPEC S3) and
coordinate with the leader through the leader's along-path position (S4; under S8d
a delayed, lossy broadcast of it). Each vehicle tracks its own virtual target (S2);
the vehicle model is the scenario's (``Scenario.vehicle``: {models}): the kinematic
unicycle with speed as a state (S1, the default) or a dynamic model driven by force
and torque (S9). Every agent acts at once, every ``dt``; one world of the batched
:class:`~coordpf_env.task.FleetTask`.

## Action Space
``Box(-1, 1, (2,), float32)`` per agent: the normalised command (u_0, u_1), scaled
to the physical one (:func:`~coordpf_env.actions.input_scale`): for the kinematic
model a = u_0 a_max [m/s^2], r = u_1 r_max [rad/s] (the scenario's limits), for a
dynamic model F = u_0 force_max [N], N = u_1 torque_max [N m] (the model's bounds);
under S8c an actuator lag and rate limit act between the command and the vehicle.
Components outside the box are clipped; their count is in
``infos[agent]["clipped_actions"]`` (this step) and ``["clipped_actions_total"]``.
NaN/inf, bools, a wrong shape, a missing or an unknown agent id raise ``ValueError``
(:func:`~coordpf_env.actions.check_action`, the rule of every view).
Physical commands go through :meth:`action_from_command`.

## Observation Space
``Box(low, high, (D,), float32)`` per agent: the ten quantities below, then the
scenario's optional fields (``aoi`` under S8d; ``r``, and ``sway`` and ``beta`` for
the AUV, under S9; in graph mode, S10, K neighbour slots ``nbr<k>_ds``, ``nbr<k>_age``,
``nbr<k>_w`` last, K the graph's largest in-degree), so D = 10 to 14, plus 3 K
(``observation_names(scenario)``); with
``minimal_obs=True`` the first {MINIMAL_DIM} (the paper's error space), then the
optional fields. Values are clipped to the bounds, which depend on the scenario; for
the ``paper`` preset (``observation_table(name)`` prints any preset's):

{_indent(observation_table("paper"), 0)}

``state()`` is the global state for centralised critics: every agent's observation
in agent order (in graph mode: every vehicle's received errors and ages), then x,
y [m], psi [rad] (wrapped to (-pi, pi]) and v [m/s] of every vehicle (float32, in
the finite ``state_space``; the x, y bounds are the box every position of an
episode can reach: the start widened by a horizon's drive at the top speed,
intersected with the own paths' reachable extent widened by the corridor).

## Rewards
Dense, per agent, every step, in [-sum(weights), 0]; the weighted terms are in
``infos[agent]["reward_<term>"]`` (they sum to the reward). From
:mod:`coordpf_env.reward`:

{_indent(reward_doc, 4)}

## Infos
Per agent, flat numbers with **the same keys at reset and at every step**, so that
libraries which build tensor specs from reset's infos (TorchRL, BenchMARL) take them
as they are (:mod:`coordpf_env.infos`):

{_indent(info_table(), 0)}

``info_detail=True`` adds ``infos[agent]["reward_terms"]``, a dict term -> value
(the same numbers, nested; zeros at reset).

## Starting State
From ``scenario.start``: :class:`~coordpf_env.scenario.FixedStart` (explicit poses;
the ``paper`` preset) or :class:`~coordpf_env.scenario.RandomStart` (ranges around
the formation slots), each target at its vehicle's projection on its own path. The
random draws come from the env's one ``np.random.Generator``, re-seeded by
``reset(seed=...)`` and kept otherwise.

## Episode End
- Termination, all agents together: any vehicle's |s_e| or |y_e| exceeds
  ``scenario.corridor``, or the state is not finite.
- Truncation, all agents together: ``scenario.max_steps = horizon / dt`` steps
  (``max_cycles`` sets it in steps).
After either, ``agents`` is empty until the next ``reset``.

## Arguments
- ``scenario``: a preset name ({", ".join(sorted(SCENARIOS))}) or a
  :class:`~coordpf_env.scenario.Scenario`. Default ``"paper"``.
- ``render_mode``: ``None``, ``"human"`` (window) or ``"rgb_array"`` (uint8 H x W x 3).
- ``minimal_obs``: observe only (s_e, y_e, psi_e, delta_s). Default False (the
  reference controller needs the full observation).
- ``max_cycles``: episode length in steps (sets ``horizon = max_cycles * dt``), an
  integer in [1, 1e7].
- ``info_detail``: add the nested ``reward_terms`` dict to the infos. Default False.
- ``**overrides``: :class:`~coordpf_env.scenario.Scenario` fields, e.g.
  ``horizon=30.0``, ``corridor=10.0``; a new fleet size on a random-start preset:
  ``parallel_env("sine", offsets=(0.0, 4.0, -4.0), along_offsets=None)``.

Every argument and field is checked at construction (:mod:`coordpf_env.validate`):
a bad one raises ``ValueError("Scenario.dt = 0.0: must be a finite number in ...")``.
``reset(seed=...)`` takes None or an int >= 0, as every view.

## Version History
- v0 (``coordpf_v0``): initial version.
"""


