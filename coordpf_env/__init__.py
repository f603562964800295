"""coordpf: coordinated path following of nonholonomic vehicles as a multi-agent RL env.

See ``SPEC.md`` (shipped beside the project) for the conventions; S1..S7 in the
docstrings refer to it.
"""

from coordpf_env.core import FleetCore, FleetState
from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.scenario import SCENARIOS, Scenario, get_scenario
from coordpf_env.simulate import simulate

__version__ = "0.1.0"
__all__ = ["FleetCore", "FleetState", "SCENARIOS", "Scenario", "Trajectory",
           "episode_metrics", "get_scenario", "simulate", "__version__"]
