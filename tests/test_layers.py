"""The layers import only downward: coordpf_env never imports baselines, agents or benchmarks."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from tests.sources import package_dir

#: package -> the packages above it, which it must not import
ABOVE = {"coordpf_env": ("baselines", "agents", "benchmarks", "coordpf"),
         "baselines": ("agents", "benchmarks", "coordpf"),
         "agents": ("benchmarks", "coordpf")}


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


@pytest.mark.parametrize("package", sorted(ABOVE))
def test_no_upward_import_statement(package: str) -> None:
    """Every import statement (lazy ones inside functions included) points down or sideways."""
    bad = []
    root = package_dir(package)
    for f in sorted(root.rglob("*.py")):
        for mod in _imported_modules(f):
            if mod.split(".")[0] in ABOVE[package]:
                bad.append(f"{package}/{f.relative_to(root)} imports {mod}")
    assert not bad, bad


def test_env_layer_runs_with_the_upper_layers_blocked() -> None:
    """Import coordpf_env and run every view with baselines/agents/benchmarks unimportable."""
    code = """
import sys
for name in ("baselines", "agents", "benchmarks", "coordpf"):
    sys.modules[name] = None  # any import of them now raises ImportError
import numpy as np
import coordpf_env
from coordpf_env import parallel_env, rollout, simulate, get_scenario
from coordpf_env.gym_env import FleetEnv, SingleVehicleEnv
from coordpf_env.vector import FleetVectorEnv
from coordpf_env.policy import ZeroPolicy
env = parallel_env("line", max_cycles=5)
rollout(env, ZeroPolicy(), seed=0)
simulate(get_scenario("paper", horizon=1.0), ZeroPolicy(), seed=0)
FleetEnv("sine").reset(seed=0)
s = SingleVehicleEnv("line", others=ZeroPolicy()); s.reset(seed=0); s.step(np.zeros(2))
FleetVectorEnv(2, "line").reset(seed=0)
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=package_dir("coordpf_env").parent,
                         capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")
