"""The shipped policies learned from scratch on task v1 (agents/pretrained/ppo_v1: SB3 PPO;
mappo_v1: MAPPO through TorchRL; mappo_v1_current: MAPPO with the integral feature under a
current): each loads by name, acts at task v1's control period wherever it is evaluated,
reproduces the evaluation its training recorded, and beats the classical laws on held-out
cases."""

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

#: shipped policy -> the scenario it was trained on
SHIPPED_V1 = {"ppo_v1": "paper", "mappo_v1": "paper", "mappo_v1_current": "paper_current"}


@pytest.mark.parametrize("name", SHIPPED_V1)
def test_it_acts_at_the_v1_period(name: str) -> None:
    policy = load_policy(name, SHIPPED_V1[name])
    assert policy.task_version == "v1"
    assert "task v1" in policy.describe()
    sc = acting_scenario(policy, get_scenario(SHIPPED_V1[name]))
    assert (sc.dt, sc.substeps) == (CONTROL_PERIOD, 5) and sc.reward_v1 is not None
    law = load_policy("lyapunov", "paper")
    assert acting_scenario(law, get_scenario("paper")) == get_scenario("paper")
    residual = load_policy("residual_ppo_v1", "paper")
    assert acting_scenario(residual, get_scenario("circle")) == get_scenario("circle")


@pytest.mark.parametrize("name", SHIPPED_V1)
def test_it_reproduces_its_recorded_evaluation(name: str) -> None:
    """The training-time evaluation of best/ (paper, deterministic, FixedStart): the same
    formation RMS when ``coordpf eval`` runs it (one episode, any seed), to 1e-6 (the
    closed loop passes through libm and the compiled kernels, whose last bits can differ
    between machines)."""
    log = [json.loads(line) for line in (SHIPPED[name] / "eval_log.jsonl").open()]
    best = min(log, key=lambda e: e["formation_rms"])
    seed = json.loads((SHIPPED[name] / "config.json").read_text())["config"]["eval"]["seed"]
    sc = SHIPPED_V1[name]
    got = evaluate(load_policy(name, sc), sc, episodes=1, seed=seed).mean
    assert got["formation_rms"] == pytest.approx(best["formation_rms"], rel=1e-6)
    assert got["success"] == best["success"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo_v1", "mappo_v1"])
def test_it_beats_the_law_on_held_out_cases(name: str) -> None:
    """Cases 1-3 of ``paper`` (suite seeds, jittered starts the training never saw): S7
    success, formation RMS below the law's at the same period, last half <= 0.05 m."""
    sc = get_scenario("paper")
    v1 = task_v1(sc)
    cases = [dataclasses.replace(c, scenario=task_v1(c.scenario))
             for c in (make_case("paper", sc, i) for i in (1, 2, 3))]
    learned = run_batch(v1, cases, load_policy(name, sc))
    law = run_batch(v1, cases, load_policy("lyapunov", sc))
    for got, ref in zip(learned, law, strict=True):
        g, r = episode_metrics(got), episode_metrics(ref)
        assert g["success"] == 1.0
        assert g["formation_rms_last_half"] <= 0.05
        assert g["formation_rms"] < r["formation_rms"]


@pytest.mark.slow
def test_the_current_policy_beats_the_tuned_law_and_holds_less_offset() -> None:
    """Cases 1-3 of ``paper_current`` (held out): formation RMS below the tuned law's (the
    strongest classical opponent there, at the env's 0.05 s) on each case, and a last half
    below the paper's law's, whose steady cross-track offset the integrals remove in part
    (measured: 1.60/1.72/2.40 m against 1.80/1.99/2.96 m; 0.07-0.08 m against 0.16 m)."""
    sc = get_scenario("paper_current")
    v1 = task_v1(sc)
    held = [make_case("paper_current", sc, i) for i in (1, 2, 3)]
    learned = run_batch(v1, [dataclasses.replace(c, scenario=task_v1(c.scenario))
                             for c in held], load_policy("mappo_v1_current", sc))
    tuned = run_batch(sc, held, load_policy("lyapunov@tuned", sc))
    law = run_batch(sc, held, load_policy("lyapunov", sc))
    for got, t, r in zip(learned, tuned, law, strict=True):
        g, t, r = episode_metrics(got), episode_metrics(t), episode_metrics(r)
        assert g["formation_rms"] < t["formation_rms"]
        assert g["formation_rms_last_half"] < 0.7 * r["formation_rms_last_half"]
