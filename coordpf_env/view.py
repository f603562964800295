"""What every env view is made of: a scenario from its arguments, the task, the worlds' state.

Every view of the task (the PettingZoo ParallelEnv, the Gymnasium ``FleetEnv`` and
``SingleVehicleEnv``, their vector envs, the SB3 ``VecEnv`` of ``agents.vec_env``) is
a :class:`~coordpf_env.task.FleetTask` over its worlds plus the API of its library.
This module holds what they share:

- :func:`resolve_scenario`: a preset or Scenario, field overrides and a step limit;
- :class:`TaskView`: the base of the views of one task: its flags, scenario and task,
  the worlds' state and last frame and observation, the info columns of the task's
  :class:`~coordpf_env.infos.InfoSchema`;
- :class:`WorldBatch`: W worlds with one generator each, reset and restarted world by
  world (the vector views' state; seeding contract in :mod:`coordpf_env.vector`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from coordpf_env.arraytypes import Float32Array
from coordpf_env.core import Evaluation, FleetState, Frame
from coordpf_env.reward_v1 import as_task_v1
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.task import FleetTask, StepResult
from coordpf_env.validate import HORIZON_MAX, STEPS_MAX, Flag, Integer, check, check_seed, fail

Seeds = Sequence[int | None]
#: the task versions an env view accepts (``version=``; the ids' suffixes)
VERSIONS = ("v0", "v1")


def agent_ids(n: int) -> list[str]:
    """Agent ids ``vehicle_0`` (the leader) .. ``vehicle_{n-1}``."""
    return [f"vehicle_{i}" for i in range(n)]


def check_flag(name: str, value: Any) -> bool:
    """Raise ValueError unless ``value`` is a bool (``bool`` or ``np.bool_``)."""
    return bool(check(name, value, Flag()))


def resolve_scenario(scenario: str | Scenario, max_cycles: int | None,
                     overrides: dict[str, Any], name: str = "max_cycles") -> Scenario:
    """The scenario of an env view: a preset or Scenario, the task version, field
    overrides, optional step limit.

    ``overrides["version"]`` (the ids' ``-v0`` / ``-v1``; default ``"v0"``): ``"v1"``
    poses the scenario as task v1 (:func:`coordpf_env.reward_v1.task_v1`; a scenario that
    already has ``reward_v1`` is kept), before the other overrides. ``max_cycles``
    (PettingZoo's name; ``name`` is the caller's, e.g. ``max_episode_steps``) sets the
    horizon to ``max_cycles * dt``: an integer in [1, 1e7] with ``max_cycles * dt <= 1e6 s``.
    """
    overrides = dict(overrides)
    version = overrides.pop("version", "v0")
    if not isinstance(version, str) or version not in VERSIONS:
        raise fail("version", version, f"one of {list(VERSIONS)} (the task version of the "
                                       f"ids -v0 and -v1)")
    if version == "v1":
        scenario = as_task_v1(get_scenario(scenario))
    if max_cycles is not None:
        max_cycles = check(name, max_cycles, Integer(1, STEPS_MAX))
        if "horizon" in overrides:
            raise ValueError(f"give either {name} ({max_cycles!r}) or horizon "
                             f"({overrides['horizon']!r}), not both")
    sc = get_scenario(scenario, **overrides)
    if max_cycles is not None:
        horizon = max_cycles * sc.dt
        if horizon > HORIZON_MAX:
            raise fail(name, max_cycles, f"sets horizon = {name} * dt = {horizon:g} s, which "
                                         f"must be <= {HORIZON_MAX:g} s (dt = {sc.dt} s)")
        sc = get_scenario(sc, horizon=horizon)
    return sc


class TaskView:
    """The base of the views of one task over ``num_worlds`` worlds.

    :meth:`_setup` checks the flags every view takes, resolves the scenario and builds
    the task; the view then keeps the worlds' state and their last frame and
    observation (:meth:`_started`, :meth:`_stepped`) and reports infos from the task's
    columns (:meth:`_columns`).
    """

    metadata: dict[str, Any] = {}
    scenario: Scenario
    task: FleetTask
    info_detail: bool
    n_vehicles: int
    agent_ids: list[str]
    last_step: StepResult | None

    def _setup(self, scenario: str | Scenario, overrides: dict[str, Any], *,
               num_worlds: int = 1, minimal_obs: bool = False, info_detail: Any = False,
               max_steps: int | None = None, steps_name: str = "max_cycles") -> None:
        """Check ``info_detail``, resolve the scenario (:func:`resolve_scenario`), build the
        task (``minimal_obs``: its observation layout) and the metadata's frame rate."""
        self.info_detail = check_flag("info_detail", info_detail)
        self.scenario = resolve_scenario(scenario, max_steps, overrides, steps_name)
        self.task = FleetTask(self.scenario, num_worlds, minimal_obs)
        self.n_vehicles = self.task.n_vehicles
        self.agent_ids = agent_ids(self.n_vehicles)
        self.metadata = {**type(self).metadata,
                         "render_fps": max(1, int(round(1.0 / self.scenario.dt)))}
        self._state: FleetState | None = None
        self._frame: Frame | None = None
        self._obs: Float32Array | None = None
        self.last_step = None

    def _started(self, state: FleetState, frame: Frame, obs: Float32Array) -> None:
        """Adopt the first state of an episode (of every world)."""
        self._state, self._frame, self._obs, self.last_step = state, frame, obs, None

    def _stepped(self, res: StepResult) -> None:
        """Adopt a task step as the new state."""
        self._state, self._frame, self._obs, self.last_step = res.state, res.frame, res.obs, res

    def _columns(self, res: StepResult | None = None) -> dict[str, np.ndarray]:
        """The task's info columns (W, N) at the current state after the step ``res``
        (None: a reset, zero terms and counts)."""
        assert self._state is not None and self._frame is not None
        return self.task.infos.columns(self._state, self._frame, res)

    @property
    def sim_state(self) -> FleetState:
        """The core state of the view's worlds (after ``reset``)."""
        if self._state is None:
            raise RuntimeError("the env has no state yet: call reset() first")
        return self._state

    @property
    def frame(self) -> Frame:
        """Derived quantities of the current state (targets, slots, errors)."""
        if self._frame is None:
            raise RuntimeError("the env has no state yet: call reset() first")
        return self._frame


class WorldBatch:
    """W worlds of one task, their state and one generator per world.

    Args:
        task: the step rules (``task.num_worlds`` is W).
    """

    def __init__(self, task: FleetTask) -> None:
        self.task = task
        self.core = task.core
        self.num_worlds = task.num_worlds
        self.n_vehicles = task.n_vehicles
        self.rngs = [np.random.default_rng(s) for s in
                     np.random.SeedSequence().spawn(self.num_worlds)]
        self.state: FleetState | None = None

    def seed(self, seeds: Seeds) -> None:
        """Re-seed world k with ``seeds[k]`` where it is not None (W entries)."""
        if len(seeds) != self.num_worlds:
            raise ValueError(f"seeds must have one entry per world ({self.num_worlds}), "
                             f"got {len(seeds)}")
        for k, s in enumerate(seeds):
            s = check_seed(s, f"seeds[{k}]")
            if s is not None:
                self.rngs[k] = np.random.default_rng(s)

    def initial(self, worlds: np.ndarray) -> FleetState:
        """Fresh initial states of ``worlds`` (indices), each drawn from its own generator."""
        # loop over restarted worlds only, not vehicles
        return FleetState.concatenate([self.core.initial_state(self.rngs[k], 1) for k in worlds])

    def reset(self) -> Evaluation:
        """Start every world: the evaluation of the new state (its frame, obs (W, N, D))."""
        self.state = self.initial(np.arange(self.num_worlds))
        return self.task.evaluate(self.state)

    def restart(self, state: FleetState, worlds: np.ndarray) -> Evaluation:
        """Re-draw ``worlds`` of ``state`` in place; the evaluation of those worlds only
        (k rows: their first frame and observation (k, N, D))."""
        return self.task.restart(state, worlds, self.initial(worlds))
