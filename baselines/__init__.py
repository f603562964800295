"""Reference policies for coordpf: the paper's Lyapunov virtual-target controller."""

from baselines.lyapunov import LyapunovController, LyapunovGains

__all__ = ["LyapunovController", "LyapunovGains"]
