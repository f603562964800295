"""The shipped v1 policies (agents/pretrained/residual_ppo_v1*): they load by name, act
(shapes, finite, in the box) and keep their headline on two held-out cases (the AUV
policy: paper_auv in a cross current, recurrent through its integrals)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies import SHIPPED, load_for, load_policy  # noqa: E402
from agents.train import scenario_from_entry  # noqa: E402
from benchmarks.cases import make_case  # noqa: E402
from benchmarks.suite import run_batch  # noqa: E402
from coordpf_env.env import CoordPFParallelEnv  # noqa: E402
from coordpf_env.metrics import episode_metrics  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import Scenario, get_scenario  # noqa: E402
from tests.sources import package_dir  # noqa: E402

#: shipped v1 name -> the scenario of its headline (a preset, or a name of ENTRIES)
HEADLINE = {"residual_ppo_v1": "paper", "residual_ppo_v1_conditions": "paper_current",
            "residual_ppo_v1_link": "paper_harsh", "residual_ppo_v1_auv": "paper_auv_current"}
#: scenarios given as recipe entries: name -> file (as ``benchmarks.learners --entry``)
ENTRIES = {"paper_auv_current": package_dir("agents") / "configs"
           / "recipes" / "paper_auv_current.json"}


def _scenario(name: str) -> Scenario:
    if name in ENTRIES:
        return scenario_from_entry(json.loads(ENTRIES[name].read_text()))
    return get_scenario(name)


def test_every_v1_name_is_registered() -> None:
    assert set(HEADLINE) <= set(SHIPPED)
    for name in HEADLINE:
        assert (SHIPPED[name] / "best" / "state.json").is_file(), name
        assert (SHIPPED[name] / "README.md").is_file(), name


@pytest.mark.parametrize("name", sorted(HEADLINE))
def test_shipped_policy_loads_and_acts(name) -> None:
    sc = _scenario(HEADLINE[name])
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
    sc = _scenario(scenario)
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


def test_auv_policy_carries_its_integrals() -> None:
    """residual_ppo_v1_auv is recurrent (residual.integral): its state is the integrals of
    (s_e, y_e, delta_s), one control period of the rate-saturated update per call, and
    an episode start zeroes them."""
    sc = _scenario("paper_auv_current")
    assert sc.vehicle is not None and sc.conditions is not None
    policy = load_policy("residual_ppo_v1_auv", sc)
    env = CoordPFParallelEnv(sc)
    obs, _ = env.reset(seed=3)
    batch = np.stack([obs[a] for a in env.agents])
    _, state = policy.predict(batch, deterministic=True)
    col = [observation_names(sc).index(n) for n in ("s_e", "y_e", "delta_s")]
    err = batch[:, col].astype(np.float64)
    rate = err * 0.25 / (err * err + 0.25)  # rho(e) = e b^2 / (e^2 + b^2), b = 0.5 m
    np.testing.assert_allclose(state, np.clip(sc.dt * rate, -5.0, 5.0), rtol=1e-6)
    again, state2 = policy.predict(batch, state=state, deterministic=True)
    np.testing.assert_allclose(state2, np.clip(state + sc.dt * rate, -5.0, 5.0), rtol=1e-6)
    fresh, _ = policy.predict(batch, state=state2, episode_start=np.ones(2, dtype=bool))
    np.testing.assert_allclose(fresh, policy.predict(batch)[0])


@pytest.mark.slow
def test_auv_policy_beats_backstepping_in_the_current() -> None:
    """Its headline on paper_auv in the 0.2 m/s cross current, first two suite-rule cases
    of the ``paper_auv_current`` entry: lower formation RMS *and* lower last-half formation
    RMS than backstepping on the S5 law (measured: 2.5513 / 2.5567 m and 3.3448 / 3.3461 m;
    last half 0.4430 / 0.4472 m and 0.4369 / 0.4408 m)."""
    ref = _metrics("lyapunov", "paper_auv_current")
    got = _metrics("residual_ppo_v1_auv", "paper_auv_current")
    for r, g in zip(ref, got, strict=True):
        assert g["formation_rms"] < r["formation_rms"]
        assert g["formation_rms_last_half"] < r["formation_rms_last_half"] - 0.002


def test_a_layout_of_equal_width_and_other_columns_is_refused() -> None:
    """The link policy reads base + aoi (11 columns); paper_dynamic observes base + r
    (11 columns too): refused by the columns' names, not accepted by the width."""
    with pytest.raises(ValueError, match="column 10 is 'aoi' for the model, 'r' in the scenario"):
        load_policy("residual_ppo_v1_link", "paper_dynamic")
    load_policy("residual_ppo_v1_link", "paper_lossy")  # its own layout
    load_for("residual_ppo_v1", get_scenario("paper_lossy"))  # base: the leading columns
