"""The shipped plain-PPO policy of task v1 (agents/pretrained/ppo_v1): it loads by name,
acts at task v1's control period wherever it is evaluated, reproduces the evaluation its
training recorded, and beats the paper's law on held-out cases."""

from __future__ import annotations

import dataclasses
import json

import pytest

pytest.importorskip("stable_baselines3")

from agents.evaluate import evaluate  # noqa: E402
from agents.policies import SHIPPED, acting_scenario, load_policy  # noqa: E402
from benchmarks.cases import make_case  # noqa: E402
from benchmarks.suite import run_batch  # noqa: E402
from coordpf_env.metrics import episode_metrics  # noqa: E402
from coordpf_env.reward_v1 import CONTROL_PERIOD, task_v1  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402


def test_it_acts_at_the_v1_period() -> None:
    policy = load_policy("ppo_v1", "paper")
    assert policy.task_version == "v1"
    assert "task v1" in policy.describe()
    sc = acting_scenario(policy, get_scenario("paper"))
    assert (sc.dt, sc.substeps) == (CONTROL_PERIOD, 5) and sc.reward_v1 is not None
    law = load_policy("lyapunov", "paper")
    assert acting_scenario(law, get_scenario("paper")) == get_scenario("paper")
    residual = load_policy("residual_ppo_v1", "paper")
    assert acting_scenario(residual, get_scenario("circle")) == get_scenario("circle")


def test_it_reproduces_its_recorded_evaluation() -> None:
    """The training-time evaluation of best/ (paper, deterministic, FixedStart): the same
    formation RMS when ``coordpf eval`` runs it (one episode, any seed), to 1e-6 (the
    closed loop passes through libm and the compiled kernels, whose last bits can differ
    between machines)."""
    log = [json.loads(line) for line in (SHIPPED["ppo_v1"] / "eval_log.jsonl").open()]
    best = min(log, key=lambda e: e["formation_rms"])
    got = evaluate(load_policy("ppo_v1", "paper"), "paper", episodes=1, seed=0).mean
    assert got["formation_rms"] == pytest.approx(best["formation_rms"], rel=1e-6)
    assert got["success"] == 1.0


@pytest.mark.slow
def test_it_beats_the_law_on_held_out_cases() -> None:
    """Cases 1-3 of ``paper`` (suite seeds, jittered starts the training never saw): S7
    success, formation RMS below the law's at the same period, last half <= 0.05 m."""
    sc = get_scenario("paper")
    v1 = task_v1(sc)
    cases = [dataclasses.replace(c, scenario=task_v1(c.scenario))
             for c in (make_case("paper", sc, i) for i in (1, 2, 3))]
    learned = run_batch(v1, cases, load_policy("ppo_v1", sc))
    law = run_batch(v1, cases, load_policy("lyapunov", sc))
    for got, ref in zip(learned, law, strict=True):
        g, r = episode_metrics(got), episode_metrics(ref)
        assert g["success"] == 1.0
        assert g["formation_rms_last_half"] <= 0.05
        assert g["formation_rms"] < r["formation_rms"]
