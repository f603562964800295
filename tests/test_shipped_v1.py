"""The shipped v1 policies (agents/pretrained/residual_ppo_v1*): they load by name, act
(shapes, finite, in the box) and keep their headline on two held-out cases."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies import SHIPPED, load_policy  # noqa: E402
from benchmarks.cases import make_case  # noqa: E402
from benchmarks.suite import run_batch  # noqa: E402
from coordpf_env.env import CoordPFParallelEnv  # noqa: E402
from coordpf_env.metrics import episode_metrics  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

#: shipped v1 name -> the scenario of its headline
HEADLINE = {"residual_ppo_v1": "paper", "residual_ppo_v1_conditions": "paper_current",
            "residual_ppo_v1_link": "paper_harsh"}


def test_every_v1_name_is_registered() -> None:
    assert set(HEADLINE) <= set(SHIPPED)
    for name in HEADLINE:
        assert (SHIPPED[name] / "best" / "state.json").is_file(), name
        assert (SHIPPED[name] / "README.md").is_file(), name


@pytest.mark.parametrize("name", sorted(HEADLINE))
def test_shipped_policy_loads_and_acts(name) -> None:
    sc = get_scenario(HEADLINE[name])
    policy = load_policy(name, sc)
    env = CoordPFParallelEnv(sc)
    obs, _ = env.reset(seed=5)
    batch = np.stack([obs[a] for a in env.agents])
    action, _ = policy.predict(batch, deterministic=True)
    assert action.shape == (sc.n_vehicles, 2)
    assert np.isfinite(action).all() and np.all(np.abs(action) <= 1.0)
    with pytest.raises(ValueError, match="takes no parameters"):
        load_policy(f"{name}:x=1", sc)


def _metrics(spec: str, scenario: str) -> list[dict[str, float]]:
    sc = get_scenario(scenario)
    cases = [make_case(scenario, sc, i) for i in range(2)]
    return [episode_metrics(t) for t in run_batch(sc, cases, load_policy(spec, sc))]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(HEADLINE))
def test_shipped_headline_on_two_cases(name) -> None:
    """Success wherever the reference succeeds, last-half formation RMS within 2x the
    reference's (+ 1 mm), on the headline scenario's first two suite-rule cases."""
    scenario = HEADLINE[name]
    ref, got = _metrics("lyapunov", scenario), _metrics(name, scenario)
    for r, g in zip(ref, got, strict=True):
        assert g["success"] >= r["success"]
        assert g["formation_rms_last_half"] <= 2 * r["formation_rms_last_half"] + 1e-3


@pytest.mark.slow
@pytest.mark.parametrize(("name", "scenario"), [("residual_ppo_v1_conditions", "paper_current"),
                                                ("residual_ppo_v1_link", "paper_harsh")])
def test_condition_policy_beats_the_paper_law(name, scenario) -> None:
    """Their headline: lower formation RMS than the paper's law on each of the first two
    suite-rule cases (measured on average: 2.14 against 2.20 m on `paper_current`, 2.82
    against 2.87 m on `paper_harsh`)."""
    ref, got = _metrics("lyapunov", scenario), _metrics(name, scenario)
    for r, g in zip(ref, got, strict=True):
        assert g["formation_rms"] < r["formation_rms"]
