"""A native stable-baselines3 ``VecEnv`` over the batched task, with parameter sharing.

:class:`CoordPFVecEnv` exposes W worlds x N vehicles of a
:class:`~coordpf_env.task.FleetTask` as W*N SB3 "envs" (slots) that share one policy:
slot k is vehicle ``k % N`` of world ``k // N``. Observations, rewards and episode
ends are the task's (the ParallelEnv's rules, from the same code); one batched
``FleetTask.step`` advances every world, with no Python loop over slots.

Episodes end per world (a world terminates or truncates for all its vehicles
together). As SB3 expects, a finished world is restarted within the same step: its
slots return the first observation of the new episode, ``done=True``, and the infos
``{"terminal_observation": last obs of the slot, "TimeLimit.truncated": bool}``
(true only for a horizon end, not a termination). All other slots get empty infos.

A curriculum stacks several tasks into one slot space:
``CoordPFVecEnv(scenarios=["line", "circle", "sine"], worlds_per_scenario=64)`` gives
slots of the line worlds first, then the circle's, then the sine's (block by block;
each block may have its own fleet size N). The observation space is the union of
the blocks' boxes (each block clips to its own bounds).

Seeding (SB3's convention): ``seed(s)`` stores per-slot seeds ``s + k`` in
``self._seeds``; the next ``reset()`` seeds each world from the seed of its first
slot, i.e. world w of a block starting at slot ``o`` gets
``np.random.default_rng(s + o + w * N)`` (see :mod:`coordpf_env.vector`: one generator
per world, used for its first episode and all its auto-resets). World w therefore
steps the same trajectory as a ``CoordPFParallelEnv`` reset with that seed. Seeds
are used once (``_reset_seeds``); an unseeded reset keeps each world's generator.

``get_attr``/``set_attr``/``env_method`` take per-slot indices as SB3 documents. A
slot's attributes are its own (``world``, ``vehicle``, ``agent``, ``block``), then
values stored by ``set_attr`` for that slot, then its block's (``task``,
``scenario``, ``render_mode``, ``n_vehicles``, ``num_worlds``...), then the
task's. ``env_method("render", indices=k)`` draws slot k's world; the structural
attributes above cannot be set (the slots share one simulation).

:class:`ResidualVecEnv` wraps it for residual training (:mod:`agents.residual`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from agents.residual import (
    INTEGRATED,
    Residual,
    ResidualSpec,
    integral_binding,
    integral_bounds,
    integrate,
)
from coordpf_env.actions import ACTION_DIM, check_action, check_finite_rows
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.task import FleetTask
from coordpf_env.validate import (
    WORLDS_MAX,
    Choice,
    Flag,
    Integer,
    check,
    check_seed,
    check_sequence_of,
    fail,
)
from coordpf_env.view import WorldBatch

RENDER_MODES = (None, "rgb_array")
#: attributes of a slot that come from the simulation and cannot be set per slot
STRUCTURAL = frozenset({"world", "vehicle", "agent", "block", "task", "scenario", "num_worlds",
                        "n_vehicles", "render_mode", "minimal_obs"})


class _Block:
    """One task of the slot space: its worlds, its slot offset and its scenario."""

    def __init__(self, scenario: Scenario, num_worlds: int, minimal_obs: bool,
                 offset: int, render_mode: str | None) -> None:
        self.task = FleetTask(scenario, num_worlds, minimal_obs)
        self.worlds = WorldBatch(self.task)
        self.scenario = scenario
        self.num_worlds = num_worlds
        self.n_vehicles = scenario.n_vehicles
        self.minimal_obs = minimal_obs
        self.render_mode = render_mode
        self.offset = offset  # first slot
        self.num_slots = num_worlds * scenario.n_vehicles
        self.stop = offset + self.num_slots
        self.renderer: Any = None  # a coordpf_env.render.TaskRenderer, made on first render


class SlotView:
    """What ``get_attr``/``env_method`` see for one slot (built on demand)."""

    def __init__(self, venv: CoordPFVecEnv, slot: int) -> None:
        self._venv = venv
        self._block_index, self._block = venv._block_of(slot)
        self.slot = slot
        self.block = self._block_index
        local = slot - self._block.offset
        self.world, self.vehicle = divmod(local, self._block.n_vehicles)
        self.agent = f"vehicle_{self.vehicle}"

    def __getattr__(self, name: str) -> Any:
        stored = self._venv._slot_attrs.get(name)
        if stored is not None and self.slot in stored:
            return stored[self.slot]
        for owner in (self._block, self._block.task):
            if hasattr(owner, name):
                return getattr(owner, name)
        raise AttributeError(f"slot {self.slot} ({self.agent} of world {self.world}, scenario "
                             f"{self._block.scenario.name!r}) has no attribute {name!r}")

    def render(self) -> np.ndarray:
        """RGB frame (H, W, 3) uint8 of this slot's world."""
        return self._venv._render_world(self._block_index, self.world)


class CoordPFVecEnv(VecEnv):
    """SB3 vector env: W worlds x N vehicles of a scenario as W*N parameter-shared slots.

    Args:
        scenario: preset name or :class:`Scenario` (ignored when ``scenarios`` is given).
        n_worlds: W, worlds of ``scenario``.
        minimal_obs: observe only (s_e, y_e, psi_e, delta_s).
        scenarios: a curriculum: several presets/scenarios stacked into one slot space.
        worlds_per_scenario: worlds per curriculum entry (an int for all, or one each).
        render_mode: None or "rgb_array" (SB3 shows rgb_array frames for "human").
        stagger: desynchronise the worlds for training: at every :meth:`reset` each
            world's first episode starts at a random step offset in [0, max_steps)
            (it is truncated that much earlier), drawn from a generator of its own
            seeded from the reset's seeds, so that worlds do not all restart on the
            same step (with a fixed start or equal horizons they otherwise stay in
            phase and each rollout sees one phase of the episode). The initial
            conditions and all later episodes are unchanged. Default off.
    """

    def __init__(self, scenario: str | Scenario = "paper", n_worlds: int = 1,
                 minimal_obs: bool = False, *, scenarios: Sequence[str | Scenario] | None = None,
                 worlds_per_scenario: int | Sequence[int] | None = None,
                 render_mode: str | None = None, stagger: bool = False) -> None:
        render_mode = check("render_mode", render_mode, Choice(RENDER_MODES))
        count = Integer(1, WORLDS_MAX)
        if scenarios is None:
            if worlds_per_scenario is not None:
                raise fail("worlds_per_scenario", worlds_per_scenario,
                           "needs scenarios=[...]; use n_worlds for one scenario")
            entries, counts = [get_scenario(scenario)], [check("n_worlds", n_worlds, count)]
        else:
            if isinstance(scenarios, Scenario):
                raise fail("scenarios", scenarios, "must be a non-empty list of presets/Scenarios")
            check_sequence_of("scenarios", scenarios, "presets/Scenarios")
            entries = [get_scenario(s) for s in scenarios]
            name = "n_worlds" if worlds_per_scenario is None else "worlds_per_scenario"
            per = n_worlds if worlds_per_scenario is None else worlds_per_scenario
            if isinstance(per, list | tuple | np.ndarray):
                if len(per) != len(entries):
                    raise fail(name, per, f"must be an int or have one entry per scenario "
                                          f"({len(entries)})")
                counts = [check(f"{name}[{i}]", c, count) for i, c in enumerate(per)]
            else:
                counts = [check(name, per, count)] * len(entries)
        self.minimal_obs = check("minimal_obs", minimal_obs, Flag())
        self.stagger = check("stagger", stagger, Flag())
        self._stagger_rng = np.random.default_rng()
        self.blocks: list[_Block] = []
        offset = 0
        for sc, w in zip(entries, counts, strict=True):
            blk = _Block(sc, int(w), self.minimal_obs, offset, render_mode)
            self.blocks.append(blk)
            offset = blk.stop
        low = np.min([b.task.obs_low for b in self.blocks], axis=0)
        high = np.max([b.task.obs_high for b in self.blocks], axis=0)
        obs_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        self.obs_dim = int(low.shape[0])
        self._slot_attrs: dict[str, dict[int, Any]] = {}
        self._actions: np.ndarray | None = None
        super().__init__(offset, obs_space, act_space)
        self._empty_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]

    # ------------------------------------------------------------------ layout
    @property
    def scenarios(self) -> list[Scenario]:
        """The scenario of each block, in slot order."""
        return [b.scenario for b in self.blocks]

    @property
    def num_worlds(self) -> int:
        """Worlds over all blocks."""
        return sum(b.num_worlds for b in self.blocks)

    def _block_of(self, slot: int) -> tuple[int, _Block]:
        if isinstance(slot, bool) or not isinstance(slot, int | np.integer) \
                or not 0 <= slot < self.num_envs:
            raise ValueError(f"slot index must be an integer in [0, {self.num_envs}), got {slot!r}")
        for i, b in enumerate(self.blocks):
            if slot < b.stop:
                return i, b
        raise AssertionError("unreachable")  # pragma: no cover

    def _who(self, slot: int) -> str:
        view = SlotView(self, slot)
        return (f"slot {slot} (vehicle {view.vehicle} of world {view.world}, scenario "
                f"{self.blocks[view.block].scenario.name!r})")

    # ------------------------------------------------------------------ seeding / reset
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3 seeding: slot k gets ``seed + k``, used by the next :meth:`reset`.

        ``None`` draws a base seed from fresh OS entropy (not numpy's global state).
        """
        seed = check_seed(seed)
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._seeds = [int(seed) + k for k in range(self.num_envs)]
        return self._seeds

    def reset(self) -> VecEnvObs:
        """Restart every world (seeded from ``self._seeds`` where set); obs (W*N, D)."""
        parts = []
        if self._seeds[0] is not None:  # its own stream, apart from the worlds' generators
            self._stagger_rng = np.random.default_rng([self._seeds[0], 1])
        for b in self.blocks:
            b.worlds.seed(self._seeds[b.offset:b.stop:b.n_vehicles])
            parts.append(b.worlds.reset().obs.reshape(-1, self.obs_dim))
            if self.stagger:
                state = b.worlds.state
                assert state is not None
                state.steps[:] = self._stagger_rng.integers(0, b.scenario.max_steps,
                                                            b.num_worlds)
                state.t[:] = state.steps * b.scenario.dt
        self._reset_seeds()
        self._reset_options()
        self._actions = None
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    # ------------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (W*N, 2) for :meth:`step_wait`, validating them."""
        act = check_action(actions, f"actions (shape (num_envs, {ACTION_DIM}), one row per slot)",
                           (self.num_envs, ACTION_DIM), finite=False)
        # raises, naming slot, world and vehicle
        check_finite_rows(act, lambda k: f"action for {self._who(k[0])}")
        self._actions = act

    def step_wait(self) -> VecEnvStepReturn:
        """Step every world; restart the finished ones in the same step."""
        if self._actions is None:
            raise RuntimeError("step_wait() needs step_async(actions) first (and reset() before)")
        act, self._actions = self._actions, None
        infos = self._empty_infos
        if any(infos):  # someone wrote into a shared empty info: stop sharing those dicts
            infos = self._empty_infos = [{} for _ in range(self.num_envs)]
        infos = infos.copy()
        obs_parts, rew_parts, done_parts = [], [], []
        for b in self.blocks:
            obs, rew, done = self._step_block(b, act[b.offset:b.stop], infos)
            obs_parts.append(obs)
            rew_parts.append(rew)
            done_parts.append(done)
        if len(self.blocks) == 1:
            return obs_parts[0], rew_parts[0], done_parts[0], infos
        return (np.concatenate(obs_parts), np.concatenate(rew_parts), np.concatenate(done_parts),
                infos)

    def _step_block(self, b: _Block, act: np.ndarray,
                    infos: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        state = b.worlds.state
        if state is None:
            raise RuntimeError("call reset() before stepping the vec env")
        n = b.n_vehicles
        res = b.task.step(state, act.reshape(b.num_worlds, n, ACTION_DIM))
        obs = res.obs  # (W, N, D) float32, a fresh array we own
        done_w = res.terminated | res.truncated
        if done_w.any():
            ended = np.flatnonzero(done_w)
            last = obs[ended]  # copy: the slots' terminal observations
            obs[ended] = b.worlds.restart(res.state, ended).obs
            for j, w in enumerate(ended.tolist()):  # finished worlds only
                truncated = bool(res.truncated[w])
                first = b.offset + w * n
                for i in range(n):
                    infos[first + i] = {"terminal_observation": last[j, i],
                                        "TimeLimit.truncated": truncated}
        b.worlds.state = res.state
        return (obs.reshape(-1, self.obs_dim), res.reward.astype(np.float32).reshape(-1),
                np.repeat(done_w, n))

    def close(self) -> None:
        """Nothing to release (no subprocesses, no windows)."""

    # ------------------------------------------------------------------ attributes
    def _views(self, indices: VecEnvIndices) -> list[SlotView]:
        return [SlotView(self, int(i)) for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute ``attr_name`` of each slot in ``indices`` (see the module docstring)."""
        return [getattr(v, attr_name) for v in self._views(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Store ``value`` as slot attribute ``attr_name`` for each slot in ``indices``."""
        if attr_name in STRUCTURAL or attr_name.startswith("_"):
            raise ValueError(f"attribute {attr_name!r} is shared by the slots' simulation and "
                             f"cannot be set per slot; structural attributes: {sorted(STRUCTURAL)}")
        store = self._slot_attrs.setdefault(attr_name, {})
        for v in self._views(indices):
            store[v.slot] = value

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call slot method ``method_name`` (e.g. ``render``) for each slot in ``indices``."""
        out = []
        for v in self._views(indices):
            method = getattr(v, method_name)
            if not callable(method):
                raise ValueError(f"attribute {method_name!r} of slot {v.slot} is not callable")
            out.append(method(*method_args, **method_kwargs))
        return out

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No slot is a wrapped Gymnasium env: False for each slot in ``indices``."""
        return [False for _ in self._views(indices)]

    # ------------------------------------------------------------------ rendering
    def _render_world(self, block: int, world: int) -> np.ndarray:
        b = self.blocks[block]
        if b.worlds.state is None:
            raise RuntimeError("call reset() before rendering")
        if b.renderer is None:
            from coordpf_env.render import TaskRenderer  # lazy: drawing library

            b.renderer = TaskRenderer(b.scenario, "rgb_array", fps=1.0 / b.scenario.dt)
        state = b.worlds.state
        return b.renderer.frame(state, b.task.core.frame(state), world)

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One RGB frame per slot (slots of one world share the same frame object)."""
        if self.render_mode != "rgb_array":
            raise ValueError(f"get_images() needs render_mode='rgb_array', "
                             f"got {self.render_mode!r}")
        out: list[np.ndarray | None] = []
        for bi, b in enumerate(self.blocks):
            for w in range(b.num_worlds):
                frame = self._render_world(bi, w)
                out.extend([frame] * b.n_vehicles)
        return out


def with_integral(obs: np.ndarray, integral: np.ndarray) -> np.ndarray:
    """The network's input: the observation rows with their integrals appended."""
    return np.concatenate([obs, integral.astype(obs.dtype)], axis=-1)


def end_episodes(infos: list[dict[str, Any]], done: np.ndarray, integral: np.ndarray) -> None:
    """After a step: each finished slot's terminal observation gains the ended episode's
    last integrals, then its integrals restart at zero (in place)."""
    for k in np.flatnonzero(done):
        info = infos[k]
        if "terminal_observation" in info:
            info["terminal_observation"] = with_integral(
                np.asarray(info["terminal_observation"]), integral[k])
    integral[np.asarray(done, dtype=bool)] = 0.0


def integral_space(space: spaces.Box) -> spaces.Box:
    """An observation box widened by the integral feature's bounds."""
    bound = integral_bounds().astype(np.float32)
    return spaces.Box(np.concatenate([space.low, -bound]), np.concatenate([space.high, bound]),
                      dtype=np.float32)


class IntegralVecEnv(VecEnvWrapper):
    """The integral feature for a learner without a reference (config ``memory.integral``):
    each slot's observation gains the integrals of its along-track, cross-track and
    coordination errors (:func:`agents.residual.integrate`: the residual feature's update,
    band and clip), advanced over each control period the action is held, zeroed at each
    episode start. The trained policy carries them as its recurrent state
    (:class:`agents.policies.TrainedPolicy`), so it acts with the same memory in
    evaluation.

    Args:
        venv: the native vec env (each curriculum block integrates at its own period).
    """

    def __init__(self, venv: Any) -> None:
        if not isinstance(venv, CoordPFVecEnv):
            raise ValueError(f"IntegralVecEnv wraps a CoordPFVecEnv directly (it reads raw "
                             f"observations), got {type(venv).__name__}")
        space = venv.observation_space
        assert isinstance(space, spaces.Box)
        super().__init__(venv, observation_space=integral_space(space))
        self.blocks = [(b.offset, b.stop, *integral_binding(b.scenario, venv.minimal_obs))
                       for b in venv.blocks]
        self.integral = np.zeros((self.num_envs, len(INTEGRATED)))
        self._obs: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        self._obs = np.asarray(self.venv.reset())
        self.integral = np.zeros_like(self.integral)
        return with_integral(self._obs, self.integral)

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("call reset() before stepping the integral vec env")
        for start, stop, names, dt in self.blocks:  # over the period the action is held
            self.integral[start:stop] = integrate(self.integral[start:stop],
                                                  self._obs[start:stop], names, dt)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rew, done, infos = self.venv.step_wait()
        self._obs = np.asarray(obs)
        end_episodes(infos, done, self.integral)
        return with_integral(self._obs, self.integral), rew, done, infos


class ResidualVecEnv(VecEnvWrapper):
    """Residual training (:mod:`agents.residual`) on a :class:`CoordPFVecEnv`: it takes the
    learned actions and steps the env with ``compose(reference(obs), learned, scale)``.

    Args:
        venv: the native vec env (not wrapped: the reference needs raw observations and
            the slots' blocks).
        spec: the residual spec; each curriculum block gets its own reference.
    """

    def __init__(self, venv: Any, spec: ResidualSpec) -> None:
        if not isinstance(venv, CoordPFVecEnv):
            raise ValueError(f"ResidualVecEnv wraps a CoordPFVecEnv directly (it needs raw "
                             f"observations), got {type(venv).__name__}")
        if venv.minimal_obs:
            raise ValueError("residual training needs the full observation (the reference "
                             "reads v, kappa, v_d, ...); set minimal_obs to false")
        space = venv.observation_space
        if spec.integral:  # the integrals appended after the raw observation
            assert isinstance(space, spaces.Box)
            space = integral_space(space)
        super().__init__(venv, observation_space=space)
        self.residual_spec = spec  # not 'spec': VecMonitor reads venv.spec (gym's EnvSpec)
        self.residuals = [(b.offset, b.stop, Residual(spec, b.scenario)) for b in venv.blocks]
        self._obs: np.ndarray | None = None  # raw observations (what the reference reads)
        #: each slot's integrals (integral feature; (num_envs, 0) when off)
        self.integral = np.zeros((self.num_envs, spec.n_integral))

    def _with_integral(self, obs: np.ndarray, integral: np.ndarray) -> np.ndarray:
        return with_integral(obs, integral) if self.residual_spec.integral else obs

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self._obs = np.asarray(obs)
        self.integral = np.zeros_like(self.integral)
        return self._with_integral(self._obs, self.integral)

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("call reset() before stepping the residual vec env")
        learned = np.asarray(actions, dtype=np.float32)
        if learned.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"actions must have shape ({self.num_envs}, {ACTION_DIM}) (one "
                             f"row per slot), got {learned.shape}")
        applied = np.empty_like(learned)
        for start, stop, residual in self.residuals:
            applied[start:stop] = residual.apply(self._obs[start:stop], learned[start:stop],
                                                 self.integral[start:stop])
        if self.residual_spec.integral:  # over the period the action is held
            for start, stop, residual in self.residuals:
                self.integral[start:stop] = residual.integrate(self.integral[start:stop],
                                                               self._obs[start:stop])
        self.venv.step_async(applied)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rew, done, infos = self.venv.step_wait()
        self._obs = np.asarray(obs)  # a finished world's slots: the new episode's first obs
        if self.residual_spec.integral:
            end_episodes(infos, done, self.integral)
        return self._with_integral(self._obs, self.integral), rew, done, infos
