"""coordpf: coordinated path following of nonholonomic vehicles as a multi-agent RL env.

The maths as implemented, with its conventions and where it differs from the paper, is
written up in ``docs/maths.md`` of the source repository; the ids S1..S10 (and S3a) in
docstrings and comments refer to its sections. Importing the package registers the
PettingZoo id ``coordpf/CoordPF-v0`` and the Gymnasium id ``coordpf/Fleet-v0`` (and
nothing else: presets are built on first use, kernels compiled or loaded on first
call); ``coordpf/SingleVehicle-v0``, whose other vehicles the reference controller
drives, is registered by ``baselines`` (``gymnasium.make("baselines:coordpf/SingleVehicle-v0")``).
"""

from coordpf_env.core import FleetCore, FleetState
from coordpf_env.env import CoordPFParallelEnv, parallel_env
from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.registration import register_envs
from coordpf_env.rollout import RolloutResult, rollout
from coordpf_env.scenario import SCENARIOS, Scenario, get_scenario
from coordpf_env.simulate import simulate

__version__ = "0.2.0"
__all__ = ["CoordPFParallelEnv", "FleetCore", "FleetState", "RolloutResult", "SCENARIOS",
           "Scenario", "Trajectory", "episode_metrics", "get_scenario",
           "parallel_env", "register_envs", "rollout", "simulate", "__version__"]

register_envs()  # gymnasium / pettingzoo ids: importing coordpf_env makes them available
