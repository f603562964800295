"""The one episode loop: a policy on W worlds of a task, recorded, to each world's end.

:func:`run_episodes` is the only loop that runs episodes in coordpf. The benchmark runs
all cases of a scenario as the worlds of one call; :func:`coordpf_env.simulate.simulate`
and :func:`coordpf_env.rollout.rollout` are its W = 1 uses. Each step the policy gets
the (W * N, D) observations (world-major, vehicles in agent order), its normalised
actions go through :meth:`~coordpf_env.task.FleetTask.step` (the env's step rules),
and :class:`Recorder` keeps every world's samples; a world that terminates early is
re-drawn from a spare generator (and ignored) so the batch keeps its shape and stays
finite, while its record ends at the termination.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from coordpf_env.actions import check_action
from coordpf_env.core import PSI, FleetState, Frame, V, X, Y
from coordpf_env.infos import InfoSchema
from coordpf_env.metrics import Trajectory
from coordpf_env.policy import Policy
from coordpf_env.task import FleetTask, StepResult

#: a command within this fraction of its bound counts as saturated (S7)
SATURATION_TOL = 1e-6


class Recorder:
    """Accumulates the per-step samples of W worlds (or one) into trajectories."""

    SAMPLES = ("t", "x", "y", "psi", "v", "s_e", "y_e", "psi_e", "delta_s", "v_d",
               "formation_error", "target_x", "target_y")
    COMMANDS = ("accel", "yaw_rate", "saturated", "reward")

    def __init__(self) -> None:
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in (*self.SAMPLES, *self.COMMANDS)}
        self.conditions: dict[str, list[np.ndarray]] = {}

    def sample(self, infos: InfoSchema, state: FleetState, frame: Frame,
               world: int | slice = 0) -> None:
        """Record the state at a step boundary (``infos``: the task's, for the realised
        conditions)."""
        r = self.rows
        q = state.q[:, world]
        r["t"].append(state.t[world])
        for name, row in (("x", X), ("y", Y), ("psi", PSI), ("v", V)):
            r[name].append(q[row].copy())
        for name in ("s_e", "y_e", "psi_e", "delta_s", "v_d"):
            r[name].append(getattr(frame.obs, name)[world].copy())
        r["target_x"].append(frame.target_x[world].copy())
        r["target_y"].append(frame.target_y[world].copy())
        r["formation_error"].append(frame.formation_error[world].copy())
        for key, value in infos.conditions(state).items():  # S8: realised conditions
            self.conditions.setdefault(key, []).append(value[world].copy())

    def command(self, res: StepResult, world: int | slice = 0) -> None:
        """Record the commands applied over a step and the rewards they earned."""
        self.rows["accel"].append(res.accel[world].copy())
        self.rows["yaw_rate"].append(res.yaw_rate[world].copy())
        self.rows["saturated"].append(
            np.asarray((np.abs(res.action[world]) >= 1.0 - SATURATION_TOL).any(axis=-1)))
        self.rows["reward"].append(res.reward[world].copy())

    def trajectories(self, end: np.ndarray, terminated: np.ndarray) -> list[Trajectory]:
        """One Trajectory per world, cut at its episode's end (``end[w]`` control steps)."""
        rows = {k: np.asarray(v) for k, v in self.rows.items()}
        cond = {k: np.asarray(v) for k, v in self.conditions.items()}
        steps = rows["x"].shape[0] - 1
        n = rows["x"].shape[-1]
        out = []
        for w, kw in enumerate(end.tolist()):
            arrays = {}
            for key, a in rows.items():
                if key in self.SAMPLES:
                    arrays[key] = a[: kw + 1, w]
                elif steps == 0:
                    arrays[key] = np.zeros((0, n), dtype=bool if key == "saturated" else float)
                else:
                    arrays[key] = a[:kw, w]
            out.append(Trajectory(**arrays, terminated=bool(terminated[w]),
                                  truncated=not bool(terminated[w]),
                                  conditions={k: a[: kw + 1, w] for k, a in cond.items()}))
        return out


def run_episodes(task: FleetTask, policy: Policy, state: FleetState,
                 on_step: Callable[[StepResult], None] | None = None,
                 who: str = "the policy") -> list[Trajectory]:
    """Run ``policy`` on every world of ``task`` from ``state`` until each world's episode ends.

    Args:
        task: the step rules (``task.num_worlds`` worlds).
        policy: anything with the :class:`~coordpf_env.policy.Policy` ``predict``; it
            gets (W * N, D) observations and returns (W * N, 2) normalised actions.
            Its returned state is passed back at the next step (SB3's recurrent
            convention), with ``episode_start`` (W * N,) True for every row at the first
            step and for the rows of a re-drawn world; stateless policies return None.
        state: the initial state of the W worlds (e.g. ``task.core.initial_state(rng)``).
        on_step: called with every :class:`~coordpf_env.task.StepResult` (a single-world
            env view uses it to follow the episode).
        who: names the policy in the message of an invalid action.

    Returns:
        One :class:`~coordpf_env.metrics.Trajectory` per world.
    """
    w, n = task.num_worlds, task.n_vehicles
    state, frame, obs = task.start(state)
    rec = Recorder()
    rec.sample(task.infos, state, frame, world=slice(None))
    end = np.full(w, -1)  # control steps at each world's episode end
    terminated = np.zeros(w, dtype=bool)
    spare = np.random.default_rng(0)  # draws of the ignored re-started worlds
    k = 0
    policy_state: Any = None  # a recurrent policy's state (SB3-style); None for the others
    episode_start = np.ones(w * n, dtype=bool)
    while (end < 0).any():
        action, policy_state = policy.predict(obs.reshape(w * n, -1), state=policy_state,
                                              episode_start=episode_start, deterministic=True)
        episode_start = np.zeros(w * n, dtype=bool)
        check_action(action, who)
        res = task.step(state, np.asarray(action).reshape(w, n, 2))
        k += 1
        rec.command(res, world=slice(None))
        rec.sample(task.infos, res.state, res.frame, world=slice(None))
        if on_step is not None:
            on_step(res)
        done = (res.terminated | res.truncated) & (end < 0)
        end[done] = k
        terminated[done] = res.terminated[done]
        state, obs = res.state, res.obs
        if res.terminated.any() and (end < 0).any():
            # keep finished worlds finite (a fresh copy: the records hold views); only the
            # re-drawn worlds are evaluated
            state = state.copy()
            ended = np.flatnonzero(res.terminated)
            fresh = task.restart(state, ended, task.core.initial_state(spare, ended.size))
            obs = obs.copy()
            obs[ended] = fresh.obs
            episode_start = np.repeat(res.terminated, n)  # their rows start afresh
    return rec.trajectories(end, terminated)
