"""Env views that need a controller for the vehicles nobody learns: the reference is injected.

The Gymnasium id ``coordpf/SingleVehicle-v0`` (and its vector entry point) points here:
one vehicle is learned, the others are driven by the paper's controller
(:func:`~baselines.lyapunov.lyapunov_policy` of the scenario) unless ``others`` is
given. The env layer (:mod:`coordpf_env.gym_env`, :mod:`coordpf_env.vector`) holds no
controller of its own, so this layer registers the id: importing ``baselines`` calls
:func:`register_envs` (``gymnasium.make("baselines:coordpf/SingleVehicle-v0")`` imports
it first).
"""

from __future__ import annotations

from typing import Any

from baselines.lyapunov import LyapunovController, lyapunov_policy
from coordpf_env.env import resolve_scenario
from coordpf_env.gym_env import SingleVehicleEnv
from coordpf_env.policy import Policy
from coordpf_env.registration import register_gymnasium
from coordpf_env.scenario import Scenario
from coordpf_env.vector import SingleVehicleVectorEnv

SINGLE_VEHICLE_ID = "coordpf/SingleVehicle-v0"
#: its task v1 twin (``version="v1"``, :mod:`coordpf_env.reward_v1`)
SINGLE_VEHICLE_ID_V1 = "coordpf/SingleVehicle-v1"
#: Gymnasium id -> (entry point, vector entry point) of this layer's views
GYMNASIUM_ENVS = {env_id: ("baselines.envs:single_vehicle_env",
                           "baselines.envs:single_vehicle_vector_env")
                  for env_id in (SINGLE_VEHICLE_ID, SINGLE_VEHICLE_ID_V1)}


def _reference(scenario: str | Scenario, overrides: dict[str, Any],
               max_steps: int | None = None) -> LyapunovController:
    return lyapunov_policy(resolve_scenario(scenario, max_steps, dict(overrides)))


def single_vehicle_env(scenario: str | Scenario = "paper", others: Policy | None = None,
                       **kwargs: Any) -> SingleVehicleEnv:
    """:class:`~coordpf_env.gym_env.SingleVehicleEnv` with the reference controller as
    ``others`` by default (keyword arguments as that class's)."""
    overrides = {k: v for k, v in kwargs.items()
                 if k not in ("vehicle", "render_mode", "minimal_obs", "info_detail")}
    if others is None:
        others = _reference(scenario, overrides)
    return SingleVehicleEnv(scenario, others=others, **kwargs)


def single_vehicle_vector_env(num_envs: int = 1, scenario: str | Scenario = "paper",
                              others: Policy | None = None,
                              **kwargs: Any) -> SingleVehicleVectorEnv:
    """:class:`~coordpf_env.vector.SingleVehicleVectorEnv` with the reference controller as
    ``others`` by default (keyword arguments as that class's)."""
    overrides = {k: v for k, v in kwargs.items()
                 if k not in ("vehicle", "render_mode", "minimal_obs", "info_detail",
                               "max_episode_steps")}
    if others is None:
        others = _reference(scenario, overrides, kwargs.get("max_episode_steps"))
    return SingleVehicleVectorEnv(num_envs, scenario, others=others, **kwargs)


def register_envs() -> None:
    """Register ``coordpf/SingleVehicle-v0`` with Gymnasium (safe to call repeatedly)."""
    register_gymnasium(GYMNASIUM_ENVS)
