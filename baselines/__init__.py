"""Reference policies for coordpf: the paper's Lyapunov virtual-target controller and ILOS.

This layer sits above the environment (``coordpf_env`` never imports it): it injects the
reference controller where an env view needs one (:mod:`baselines.envs`, whose
``coordpf/SingleVehicle-v0`` id importing this package registers) and runs the paper's demo
(:mod:`baselines.demo`). :mod:`baselines.ilos` is the second classical baseline:
integral line-of-sight steering (current-compensating) with the same speed law and
coordination (:mod:`baselines.commands`).
"""

from baselines.envs import register_envs
from baselines.ilos import ILOSController, ILOSGains, ilos_policy
from baselines.lyapunov import LyapunovController, LyapunovGains, lyapunov_policy

__all__ = ["ILOSController", "ILOSGains", "LyapunovController", "LyapunovGains",
           "ilos_policy", "lyapunov_policy", "register_envs"]

register_envs()  # gymnasium: coordpf/SingleVehicle-v0, whose entry points are this layer's
