"""The episode loop every benchmark uses: a policy through the ParallelEnv API.

Observation dict -> stack in agent order (N, D) -> ``policy.predict`` -> action dict,
until the episode ends; the env's internal state is recorded with
:class:`~coordpf_env.simulate.Recorder`, and :func:`~coordpf_env.metrics.episode_metrics`
gives the S7 numbers. On the same scenario and seed it reproduces
:func:`~coordpf_env.simulate.simulate` exactly (both run FleetTask).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.policy import Policy
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.simulate import Recorder

if TYPE_CHECKING:
    from baselines.lyapunov import LyapunovController
    from coordpf_env.env import CoordPFParallelEnv


@dataclass
class RolloutResult:
    """One episode: its record and its S7 metrics."""

    trajectory: Trajectory
    metrics: dict[str, float]


def rollout(env: CoordPFParallelEnv, policy: Policy, seed: int | None = None,
            deterministic: bool = True) -> RolloutResult:
    """Run ``policy`` on ``env`` for one episode from ``env.reset(seed=seed)``.

    Args:
        env: the ParallelEnv (its ``render_mode`` is honoured by its own step).
        policy: anything with the :class:`~coordpf_env.policy.Policy` ``predict``; it
            gets the (N, D) observations of the live agents, in agent order.
        seed: passed to ``reset``; None keeps the env's generator going.
        deterministic: passed to ``predict``.
    """
    obs, _ = env.reset(seed=seed)
    core = env.task.core
    rec = Recorder()
    rec.sample(core, env.sim_state, env.frame)
    terminated = truncated = False
    while env.agents:
        agents = env.agents
        batch = np.stack([obs[a] for a in agents])
        action, _ = policy.predict(batch, deterministic=deterministic)
        action = np.asarray(action)
        obs, _, terms, truncs, _ = env.step({a: action[i] for i, a in enumerate(agents)})
        res = env.last_step
        assert res is not None
        rec.command(res.action, res.accel, res.yaw_rate, res.reward)
        rec.sample(core, env.sim_state, env.frame)
        terminated, truncated = any(terms.values()), any(truncs.values())
    traj = rec.trajectory(terminated, truncated)
    return RolloutResult(traj, episode_metrics(traj))


def lyapunov_policy(env_or_scenario: CoordPFParallelEnv | Scenario | str) -> LyapunovController:
    """The reference controller (default gains) for an env, a Scenario or a preset name."""
    from baselines.lyapunov import LyapunovController

    sc = getattr(env_or_scenario, "scenario", env_or_scenario)
    return LyapunovController(limits=get_scenario(sc).limits)
