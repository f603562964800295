"""benchmarks/peers.py runs its coordpf cells and formats the ratios (the peers' cells need
the [peers] extra and are not run here)."""

from __future__ import annotations

import pytest

from benchmarks import peers


def test_coordpf_cells_run() -> None:
    pytest.importorskip("stable_baselines3", reason="coordpf's VecEnv cell is its SB3 VecEnv")
    assert peers.coordpf_parallel(0.02) > 0
    assert peers.coordpf_vec(8, 0.02) > 0


def test_report_prints_the_ratios() -> None:
    med = {"coordpf ParallelEnv line N=3": 20_000.0, "MPE2 simple_spread N=3": 4_000.0,
           "coordpf VecEnv 8": 1e6, "VMAS navigation 8": 4e6,
           "VMAS navigation+collisions 8": 2e5, "coordpf VecEnv 16": 9e5}
    text = peers.report(med, [8, 16], 1, 0.1)
    assert "| MPE2 `simple_spread_v4`, N = 3 | 4,000 | 5.00x |" in text
    assert "| 8 | 1,000,000 | 4,000,000 | 0.25x | 200,000 | 5.00x | 1.00 |" in text
    assert "| 16 | 900,000 | - | - | - | - | 0.90 |" in text


def test_profile_table(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("stable_baselines3", reason="the profile runs coordpf's SB3 VecEnv")
    assert peers.main(["--profile", "8"]) == 0
    out = capsys.readouterr().out
    assert "step_kernel.integrate" in out and "ns per agent-step" in out


def test_bad_agent_counts_are_refused() -> None:
    with pytest.raises(SystemExit):
        peers.main(["--agents", "6"])
