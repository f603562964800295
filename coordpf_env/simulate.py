"""Core-level episode runner: a policy on one world of the batched core, recorded.

This is the reference simulation of a scenario (the demo and the core tests use it);
the env-level ``rollout`` of :mod:`coordpf_env.rollout` must reproduce it.
"""

from __future__ import annotations

import numpy as np

from coordpf_env.core import PSI, FleetCore, FleetState, Frame, V, X, Y
from coordpf_env.metrics import Trajectory
from coordpf_env.policy import Policy
from coordpf_env.scenario import Scenario
from coordpf_env.task import FleetTask, check_action

#: a command within this fraction of its bound counts as saturated (S7)
SATURATION_TOL = 1e-6


class Recorder:
    """Accumulates the per-step samples of one world into a :class:`Trajectory`."""

    def __init__(self) -> None:
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in (
            "t", "x", "y", "psi", "v", "s_e", "y_e", "psi_e", "delta_s", "v_d",
            "formation_error", "target_x", "target_y", "accel", "yaw_rate", "saturated",
            "reward")}

    def sample(self, core: FleetCore, state: FleetState, frame: Frame,
               world: int | slice = 0) -> None:
        r = self.rows
        q = state.q[:, world]
        r["t"].append(state.t[world])
        for name, row in (("x", X), ("y", Y), ("psi", PSI), ("v", V)):
            r[name].append(q[row].copy())
        for name in ("s_e", "y_e", "psi_e", "delta_s", "v_d", "target_x", "target_y"):
            r[name].append(getattr(frame, name)[world].copy())
        r["formation_error"].append(core.formation_error(state, frame)[world])

    def command(self, action: np.ndarray, accel: np.ndarray, yaw_rate: np.ndarray,
                reward: np.ndarray, world: int | slice = 0) -> None:
        self.rows["accel"].append(accel[world].copy())
        self.rows["yaw_rate"].append(yaw_rate[world].copy())
        self.rows["saturated"].append((np.abs(action[world]) >= 1.0 - SATURATION_TOL).any(axis=-1))
        self.rows["reward"].append(reward[world].copy())

    def trajectory(self, terminated: bool, truncated: bool) -> Trajectory:
        arrays = {k: np.asarray(v) for k, v in self.rows.items()}
        n = arrays["x"].shape[1]
        for k in ("accel", "yaw_rate", "reward", "saturated"):
            if arrays[k].size == 0:
                arrays[k] = np.zeros((0, n), dtype=bool if k == "saturated" else float)
        return Trajectory(**arrays, terminated=terminated, truncated=truncated)


def simulate(scenario: Scenario, policy: Policy, seed: int | None = None,
             minimal_obs: bool = False) -> Trajectory:
    """Run ``policy`` on one world of ``scenario`` until termination or the horizon.

    The policy sees the env's observation (float32, clipped) and returns normalised
    actions, which the task clips to [-1, 1] and scales by the vehicle limits.
    """
    task = FleetTask(scenario, 1, minimal_obs)
    state, frame, obs = task.reset(np.random.default_rng(seed))
    rec = Recorder()
    rec.sample(task.core, state, frame)
    done = False
    while not done:
        action, _ = policy.predict(obs[0], deterministic=True)
        check_action(action, "the policy")
        res = task.step(state, np.asarray(action)[None])
        state, frame, obs = res.state, res.frame, res.obs
        rec.command(res.action, res.accel, res.yaw_rate, res.reward)
        rec.sample(task.core, state, frame)
        done = bool(res.terminated[0] or res.truncated[0])
    return rec.trajectory(bool(res.terminated[0]), bool(res.truncated[0]))
