"""The shipped PPO policy (agents/pretrained/ppo_v0): it loads and beats the random floor."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks import suite as bs

pytest.importorskip("stable_baselines3")


def test_shipped_policy_files_are_small_and_complete() -> None:
    files = {str(p.relative_to(bs.PRETRAINED)): p.stat().st_size
             for p in bs.PRETRAINED.rglob("*") if p.is_file()}
    assert {"best/policy.pt", "best/normalizer.json", "best/state.json", "config.json",
            "train_config.json"} <= set(files)
    assert not [f for f in files if f.endswith((".pkl", ".zip"))]  # nothing to unpickle
    assert sum(files.values()) < 500_000  # a few hundred KB at most
    cfg = json.loads((bs.PRETRAINED / "config.json").read_text())
    assert cfg["config"]["curriculum"]  # trained on a curriculum of presets


def test_ppo_spec_resolves_to_the_shipped_policy() -> None:
    from agents.policies import TrainedPolicy

    sc = bs.SCENARIOS["circle"]
    policy = bs.make_policy("ppo", sc, ())
    assert isinstance(policy, TrainedPolicy)
    assert Path(policy.source).parent == bs.PRETRAINED
    assert bs.parse_args(["--suite", "mini"]).entries[-1].label == "ppo"  # in the defaults


def test_shipped_policy_beats_random_on_the_mini_suite(tmp_path: Path) -> None:
    argv = ["--suite", "mini", "--policy", "ppo", "--policy", "random", "--reference", "random",
            "--out", str(tmp_path), "--workers", "1", "--no-progress", "--no-figures",
            "--n-boot", "200"]
    assert bs.main(argv) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["run"]["loaded"] == [f"ppo: loaded {bs.PRETRAINED / 'best'} (4,520,256 training "
                                    "steps, with observation normalisation)"]
    cells = doc["aggregates"]["suite"]
    for metric in ("formation_rms", "formation_rms_last_half", "formation_final",
                   "delta_s_rms", "y_e_rms"):
        assert cells["ppo"][metric]["mean"] < cells["random"][metric]["mean"], metric
    assert cells["ppo"]["terminated"]["mean"] <= cells["random"]["terminated"]["mean"]
    poi = doc["probability_of_improvement"]["ppo"]["suite"]["formation_rms"]
    assert poi["p"] == 1.0  # better than random on every mini case
