"""A policy on a ParallelEnv for one episode: the W = 1 use of the one episode loop.

``rollout(env, policy, seed)`` resets the env (so its generator draws the initial
conditions, exactly as ``env.reset(seed=seed)`` does), then runs
:func:`coordpf_env.episode.run_episodes` on the env's own task from that state; the
env follows every step (its state, frame and ``last_step``; a ``"human"`` window is
redrawn), and its episode is over when the rollout returns.
:func:`~coordpf_env.metrics.episode_metrics` gives the S7 numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from coordpf_env.episode import run_episodes
from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.policy import Policy

if TYPE_CHECKING:
    from coordpf_env.env import CoordPFParallelEnv


@dataclass
class RolloutResult:
    """One episode: its record and its S7 metrics."""

    trajectory: Trajectory
    metrics: dict[str, float]


def rollout(env: CoordPFParallelEnv, policy: Policy, seed: int | None = None) -> RolloutResult:
    """Run ``policy`` on ``env`` for one episode from ``env.reset(seed=seed)``.

    Args:
        env: the ParallelEnv (its ``render_mode`` is honoured).
        policy: anything with the :class:`~coordpf_env.policy.Policy` ``predict``; it
            gets the (N, D) observations of the agents, in agent order.
        seed: passed to ``reset``; None keeps the env's generator going.
    """
    env.reset(seed=seed)
    traj = run_episodes(env.task, policy, env.sim_state, on_step=env.follow)[0]
    env.agents = []
    return RolloutResult(traj, episode_metrics(traj, env.scenario.separation))
