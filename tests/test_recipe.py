"""The training recipe's pieces: the residual gate, the precision and quadratic shaping
terms and the ``best/`` selection metric (training recipe v1)."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.residual import Residual, ResidualSpec, compose, gate_weight  # noqa: E402
from agents.shaping import check_shaping, precision_term, quadratic_term  # noqa: E402
from agents.train import load_config, selection_score  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import RewardWeights, get_scenario  # noqa: E402
from tests.sources import package_dir  # noqa: E402

NAMES = observation_names(get_scenario("paper"))


def _obs(rng: np.random.Generator, n: int, size: float) -> np.ndarray:
    obs = rng.uniform(-1, 1, (n, len(NAMES))) * size
    obs[:, NAMES.index("v")] = 1.0 + obs[:, NAMES.index("v")]
    obs[:, NAMES.index("v_d")] = 1.0 + obs[:, NAMES.index("v_d")]
    return obs


def _errors(obs: np.ndarray) -> dict[str, np.ndarray]:
    """The five errors written out from the layout (independent of the helpers' tables)."""
    i = NAMES.index
    return {"s_e": obs[:, i("s_e")] / 2.0, "y_e": obs[:, i("y_e")] / 2.0,
            "psi_e": obs[:, i("psi_e")] / 0.5, "delta_s": obs[:, i("delta_s")] / 2.0,
            "speed": (obs[:, i("v")] - obs[:, i("v_d")]) / 0.5}


# --------------------------------------------------------------------------- gate
def test_gate_against_an_independent_formula() -> None:
    rng = np.random.default_rng(1)
    obs = _obs(rng, 400, 3.0)
    z2 = sum(np.square(e) for e in _errors(obs).values())
    for width in (0.1, 1.0, 5.0):
        np.testing.assert_allclose(gate_weight(obs, NAMES, width), z2 / (z2 + width ** 2),
                                   rtol=1e-12)


def test_gated_composition_is_the_reference_to_second_order_at_zero_error() -> None:
    """At zero error the composed action equals the reference's, and a small error eps
    changes the correction by O(eps^2) (the Jacobian is the reference's)."""
    sc = get_scenario("paper")
    res = Residual(ResidualSpec("lyapunov", 0.5, gate=1.0), sc)
    rng = np.random.default_rng(2)
    obs = _obs(rng, 50, 1.0)
    for k in ("s_e", "y_e", "psi_e", "delta_s"):
        obs[:, NAMES.index(k)] = 0.0
    obs[:, NAMES.index("v_d")] = obs[:, NAMES.index("v")]
    learned = rng.uniform(-1, 1, (50, 2))
    ref, _ = res.reference.predict(obs, deterministic=True)
    np.testing.assert_allclose(res.apply(obs, learned), ref, atol=1e-7)
    gaps = []
    for eps in (1e-2, 1e-3):
        moved = obs.copy()
        moved[:, NAMES.index("y_e")] = eps
        ref_m, _ = res.reference.predict(moved, deterministic=True)
        gaps.append(np.max(np.abs(res.apply(moved, learned) - ref_m)))
    assert gaps[0] > 0 and gaps[1] < gaps[0] / 50  # quadratic: a 10x smaller error, 100x less


def test_gate_far_from_zero_gives_the_whole_correction() -> None:
    sc = get_scenario("paper")
    rng = np.random.default_rng(3)
    obs = _obs(rng, 50, 1.0)
    obs[:, NAMES.index("y_e")] = 200.0  # z = 100 >> width
    learned = rng.uniform(-1, 1, (50, 2))
    gated = Residual(ResidualSpec("lyapunov", 0.3, gate=0.5), sc)
    plain = Residual(ResidualSpec("lyapunov", 0.3), sc)
    np.testing.assert_allclose(gated.apply(obs, learned), plain.apply(obs, learned), atol=1e-4)


def test_taper_against_an_independent_formula() -> None:
    """taper W: the gate times W^2 / (z_e^2 + W^2), z_e the errors' norm *without* the
    integrals (which only the gate's first factor reads)."""
    rng = np.random.default_rng(11)
    obs = _obs(rng, 400, 3.0)
    integral = rng.uniform(-5, 5, (400, 3))
    ze2 = sum(np.square(e) for e in _errors(obs).values())
    z2 = ze2 + np.sum(np.square(integral / 5.0), axis=1)
    for width, taper in ((0.3, 1.0), (1.0, 0.5), (5.0, 20.0)):
        want = z2 / (z2 + width ** 2) * taper ** 2 / (ze2 + taper ** 2)
        np.testing.assert_allclose(gate_weight(obs, NAMES, width, integral, taper), want,
                                   rtol=1e-12)
    np.testing.assert_allclose(gate_weight(obs, NAMES, None, integral, 2.0),
                               4.0 / (ze2 + 4.0), rtol=1e-12)
    np.testing.assert_allclose(gate_weight(obs, NAMES, 0.3, integral, None),
                               z2 / (z2 + 0.09), rtol=1e-12)


def test_taper_fades_the_correction_far_from_the_path() -> None:
    """Far from the path a tapered residual acts as its reference (to scale * W^2 / z_e^2);
    without the taper the gate gives it the whole correction there."""
    sc = get_scenario("paper")
    rng = np.random.default_rng(12)
    obs = _obs(rng, 50, 1.0)
    obs[:, NAMES.index("y_e")] = 200.0  # z_e = 100
    learned = rng.uniform(-1, 1, (50, 2))
    tapered = Residual(ResidualSpec("lyapunov", 0.3, gate=0.3, taper=1.0), sc)
    ref, _ = tapered.reference.predict(obs, deterministic=True)
    gap = np.abs(tapered.apply(obs, learned) - ref)
    assert gap.max() <= 0.3 * 1.0 / 1e4 + 1e-6
    open_gate = Residual(ResidualSpec("lyapunov", 0.3, gate=0.3), sc)
    assert np.abs(open_gate.apply(obs, learned) - ref).max() > 0.1


@pytest.mark.parametrize("taper", [0, -1.0, 101.0, float("nan"), True, "1"])
def test_taper_errors(taper) -> None:
    with pytest.raises(ValueError, match=r"residual.taper must be null \(no taper\) or a "
                                         r"number in \(0, 100\]"):
        ResidualSpec.from_json({"policy": "lyapunov", "taper": taper})


def test_taper_config_round_trip() -> None:
    cfg = load_config("paper", sets=['residual.policy="lyapunov"', "residual.gate=0.3",
                                     "residual.taper=1"])
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.3, "gate": 0.3, "taper": 1.0}
    spec = ResidualSpec.from_json(cfg["residual"])
    assert spec is not None and spec.taper == 1.0 and spec.to_json() == cfg["residual"]
    assert "tapered (width 1)" in spec.describe()


def test_compose_with_a_gate_against_an_independent_sum() -> None:
    rng = np.random.default_rng(4)
    ref, learned = rng.uniform(-1, 1, (300, 2)), rng.uniform(-1, 1, (300, 2))
    g = rng.uniform(0, 1, 300)
    want = np.clip(ref + 0.7 * g[:, None] * learned, -1, 1)
    np.testing.assert_allclose(compose(ref, learned, 0.7, g), want, atol=1e-6)


@pytest.mark.parametrize("gate", [0, -1.0, 101.0, float("inf"), True, "1"])
def test_gate_errors(gate) -> None:
    with pytest.raises(ValueError, match=r"residual.gate must be null \(no gate\) or a number"):
        ResidualSpec.from_json({"policy": "lyapunov", "gate": gate})


def test_gate_config_round_trip() -> None:
    cfg = load_config("paper", sets=['residual.policy="lyapunov"', "residual.gate=0.5"])
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.3, "gate": 0.5}
    cfg = load_config("paper", sets=['residual.policy="lyapunov"'])
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.3}  # ungated reads as before
    assert "gated (width 0.5)" in ResidualSpec("lyapunov", 0.3, 0.5).describe()


# --------------------------------------------------------------------------- shaping
def test_precision_term_against_an_independent_formula() -> None:
    rng = np.random.default_rng(5)
    obs = _obs(rng, 300, 2.0)
    w = RewardWeights(cross_track=1.0, heading=0.3, along_track=0.2, coordination=0.7,
                      speed=0.4)
    weights = {"s_e": 0.2, "y_e": 1.0, "psi_e": 0.3, "delta_s": 0.7, "speed": 0.4}
    want = -0.5 * sum(weights[k] * np.abs(z) / (np.abs(z) + 0.05)
                      for k, z in _errors(obs).items())
    np.testing.assert_allclose(precision_term(obs, NAMES, w, 0.5, 0.05), want, rtol=1e-12)


def test_precision_term_has_a_slope_at_zero() -> None:
    obs = np.zeros((1, len(NAMES)))
    obs[0, NAMES.index("v")] = obs[0, NAMES.index("v_d")] = 1.0
    w = RewardWeights()
    assert precision_term(obs, NAMES, w, 1.0, 0.05)[0] == 0.0
    obs[0, NAMES.index("y_e")] = 0.002  # z = 1e-3: about w / eps * z
    np.testing.assert_allclose(precision_term(obs, NAMES, w, 1.0, 0.05)[0],
                               -1.0 * 1e-3 / (1e-3 + 0.05), rtol=1e-12)


def test_quadratic_term_against_an_independent_formula() -> None:
    rng = np.random.default_rng(6)
    obs = _obs(rng, 300, 9.0)
    w = RewardWeights(cross_track=1.0, heading=0.3, along_track=0.2, coordination=0.7,
                      speed=0.4)
    z = _errors(obs)  # position terms only: heading and speed are not charged
    want = -0.05 * (1.0 * z["y_e"] ** 2 + 0.2 * z["s_e"] ** 2 + 0.7 * z["delta_s"] ** 2)
    np.testing.assert_allclose(quadratic_term(obs, NAMES, w, 0.05), want, rtol=1e-12)
    assert quadratic_term(obs, NAMES, w, 0.0).max() == 0.0


@pytest.mark.parametrize("doc, match", [
    ({"quadratic": -0.1}, r"shaping.quadratic must be a number >= 0, got -0.1"),
    ({"quadratic": True}, r"shaping.quadratic must be a number >= 0, got True"),
    ({"precision": -1}, r"shaping.precision must be a number >= 0, got -1"),
    ({"eps": 0}, r"shaping.eps must be a number > 0, got 0"),
    ({"eps": float("nan")}, r"shaping.eps must be a number > 0, got nan"),
    ({"gain": 1}, "shaping must be an object with keys"),
])
def test_shaping_errors(doc, match) -> None:
    with pytest.raises(ValueError, match=match):
        check_shaping(doc)


def test_shaping_error_from_the_config() -> None:
    with pytest.raises(ValueError, match=r"config shaping.eps must be a number > 0, got -2"):
        load_config("paper", sets=["shaping.eps=-2"])


def test_shaping_needs_the_full_observation() -> None:
    with pytest.raises(ValueError, match="shaping.precision > 0 needs the full observation"):
        load_config("paper", sets=["shaping.precision=0.5", "minimal_obs=true"])
    with pytest.raises(ValueError, match="shaping.quadratic > 0 needs the full observation"):
        load_config("paper", sets=["shaping.quadratic=0.1", "minimal_obs=true"])


def test_shaped_env_adds_the_term_to_the_env_reward() -> None:
    """build_env with shaping: reward = env reward + the term of the post-step observation
    (the terminal one where an episode ended; normalisation off so rewards compare)."""
    from agents.train import build_env

    short = [{"scenario": "line", "overrides": {"horizon": 0.4}}]
    base = {"scenario": "line", "n_worlds": 3, "stagger": False, "curriculum": short,
            "vecnormalize": {"norm_obs": False, "norm_reward": False, "clip_obs": 10.0,
                             "clip_reward": 10.0}}
    plain_cfg = load_config("line")
    plain_cfg.update(base)
    shaped_cfg = load_config("line", sets=["shaping.precision=0.7", "shaping.eps=0.1",
                                           "shaping.quadratic=0.2"])
    shaped_cfg.update(base)
    envs = [build_env(c) for c in (plain_cfg, shaped_cfg)]
    for e in envs:
        e.seed(7)
        e.reset()
    rng = np.random.default_rng(8)
    sc = get_scenario("line")
    ended = 0
    for _ in range(9):
        act = rng.uniform(-1, 1, (envs[0].num_envs, 2)).astype(np.float32)
        (o0, r0, d0, i0), (_, r1, _, _) = (e.step(act) for e in envs)
        post = o0.copy()
        for k in np.flatnonzero(d0):
            post[k] = i0[k]["terminal_observation"]
        ended += int(d0.sum())
        names = observation_names(sc)
        want = r0 + precision_term(post, names, sc.reward, 0.7, 0.1) \
            + quadratic_term(post, names, sc.reward, 0.2)
        np.testing.assert_allclose(r1, want, rtol=1e-5, atol=1e-6)
    assert ended > 0


# --------------------------------------------------------------------------- selection
def test_selection_score() -> None:
    mean = {"formation_rms": 2.0, "formation_rms_last_half": 0.01, "success": 0.5,
            "terminated": 0.0}
    assert selection_score(mean, "formation_rms") == 2.0
    assert selection_score(mean, "formation_rms_last_half") == 0.01
    assert selection_score(mean, "success") == pytest.approx(0.5 + 2e-6)
    better = {**mean, "success": 1.0, "formation_rms": 3.0}
    assert selection_score(better, "success") < selection_score(mean, "success")
    assert selection_score({**mean, "terminated": 0.5}, "formation_rms") == float("inf")


def test_select_by_error() -> None:
    with pytest.raises(ValueError, match=r"eval.select_by must be one of \['formation_rms', "
                                         r"'formation_rms_last_half', 'success'\], got 'reward'"):
        load_config("paper", sets=["eval.select_by=reward"])


# --------------------------------------------------------------------------- recipes
RECIPES = package_dir("agents") / "configs" / "recipes"


def test_campaign_recipes_exist_and_load() -> None:
    """Every recipe campaign.sh names exists and resolves to a valid config (with the
    campaign's own --scenario), so the README's commands cannot point at a stale file."""
    text = (RECIPES / "campaign.sh").read_text()
    runs = re.findall(r"--scenario (\w+) .*?--config \$R/([\w.]+\.json)", text, re.S)
    assert {name for _, name in runs} >= {"v1.json", "v1_residual_auv.json"}
    for scenario, name in runs:
        cfg = load_config(scenario, config_file=RECIPES / name, algorithm="ppo")
        assert cfg["residual"] is None or cfg["residual"]["policy"] == "lyapunov"
    auv = load_config("paper_auv", config_file=RECIPES / "v1_residual_auv.json")
    assert auv["residual"] == {"policy": "lyapunov", "scale": 0.3, "gate": 0.3,
                               "integral": True, "taper": 1.0}
    assert auv["eval"]["select_by"] == "formation_rms"
