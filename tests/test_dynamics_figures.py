"""The S9 figures script: every figure of a short run is a real PNG; the metrics add up."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from baselines import dynamics_figures as dyn
from coordpf import cli
from coordpf_env.scenario import get_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name", ["paper_auv", "paper_dynamic"])
def test_figures_of_a_short_run(tmp_path, name: str) -> None:
    sc = dataclasses.replace(get_scenario(name), horizon=3.0)
    traj, rec = dyn.run(sc)
    assert len(rec.seen) == len(traj.t) - 1  # one observation per step
    # the recorded observation is the state (float32): surge u = v_t cos(beta) on the AUV
    if name == "paper_auv":
        u = rec.field("v") * np.cos(rec.field("beta"))
        np.testing.assert_allclose(u, traj.v[:-1], rtol=1e-6, atol=1e-6)
        naive, _ = dyn.run(sc, naive=True)
        dyn.fig_naive(sc, traj, naive, tmp_path)
    dyn.fig_errors(sc, traj, tmp_path)
    dyn.fig_speeds(sc, traj, rec, tmp_path)
    dyn.fig_commands(sc, traj, tmp_path)
    kinds = ["errors", "speeds", "commands"] + (["naive"] if name == "paper_auv" else [])
    for kind in kinds:
        data = (tmp_path / f"s9_{name}_{kind}.png").read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, kind


def test_demo_points_dynamic_presets_to_the_script(tmp_path, capsys) -> None:
    assert cli.main(["demo", "--scenario", "paper_auv", "--out", str(tmp_path / "d")]) == 2
    assert "baselines.dynamics_figures" in capsys.readouterr().err
