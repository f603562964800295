"""The integral feature for learners without a reference (config ``memory.integral``):
the running integrals of (s_e, y_e, delta_s) appended to the learner's observation in
training (agents.vec_env.IntegralVecEnv), the same integrals carried as the loaded
policy's recurrent state, at the period of the scenario it acts in."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.evaluate import evaluate  # noqa: E402
from agents.policies import TrainedPolicy, load_policy  # noqa: E402
from agents.train import load_config, train  # noqa: E402
from agents.vec_env import CoordPFVecEnv, IntegralVecEnv  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

# written out here, not imported: s_e, y_e, delta_s at columns 0, 1, 3
S_E, Y_E, DELTA_S = 0, 1, 3
CLIP = 5.0  # 10 s times the 0.5 m band of the integrals' rate


def test_integrals_through_auto_resets_against_sums_by_hand() -> None:
    sc = get_scenario("line", horizon=1.5)  # 15 steps: several auto-resets in 40
    d = len(observation_names(sc))
    env = IntegralVecEnv(CoordPFVecEnv(sc, 3))
    assert env.observation_space.shape == (d + 3,)
    np.testing.assert_array_equal(env.observation_space.high[d:], [CLIP] * 3)
    env.seed(4)
    obs = env.reset()
    mine = np.zeros((env.num_envs, 3))
    np.testing.assert_array_equal(obs[:, d:], mine)
    rng = np.random.default_rng(1)
    resets = 0
    for _ in range(40):
        raw = obs[:, :d].astype(np.float64)
        obs, _, done, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32))
        e = raw[:, [S_E, Y_E, DELTA_S]]
        mine = np.clip(mine + sc.dt * e * 0.25 / (e ** 2 + 0.25), -CLIP, CLIP)
        for k in np.flatnonzero(done):  # the ended episode's integrals, then afresh
            term = infos[k]["terminal_observation"]
            np.testing.assert_allclose(term[d:], mine[k], rtol=1e-5, atol=1e-6)
        mine[done] = 0.0
        np.testing.assert_allclose(obs[:, d:], mine, rtol=1e-5, atol=1e-6)
        resets += int(done.any())
    assert resets >= 2 and np.abs(mine).max() > 0.05


@pytest.mark.parametrize(("memory", "extra", "match"), [
    ({"integral": "yes"}, {}, "memory must be null or"),
    ({"integral": True, "window": 3}, {}, r"unknown config key 'memory.window'; allowed here: "
                                          r"\['integral'\]"),
    ({"integral": True}, {"residual": {"policy": "lyapunov"}}, "residual.integral instead"),
])
def test_bad_memory_config_is_refused(memory: dict, extra: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_config("line", None, [f"memory={json.dumps(memory)}"], algorithm="ppo",
                    **extra)


def test_trained_policy_carries_the_integrals_and_reproduces_its_evaluation(
        tmp_path: Path) -> None:
    """PPO with memory.integral on task v1: the state records it, the loaded policy is
    recurrent at task v1's 0.25 s, and its closed loop in ``evaluate`` gives the
    training-time evaluation's number (the training wrapper and the policy state agree)."""
    out = tmp_path / "run"
    cfg = load_config("line", None, ["progress_bar=false", "tensorboard=false",
                                     "checkpoint_freq=0", "eval.freq=0", "eval.episodes=1",
                                     "memory.integral=true", "ppo.n_steps=16",
                                     "ppo.batch_size=48"],
                      algorithm="ppo", timesteps=96, seed=2, out=str(out), n_worlds=2,
                      task_version="v1")
    train(cfg, command=["test"])
    state = json.loads((out / "best" / "state.json").read_text())
    assert state["memory"] == {"integral": True}
    sc = get_scenario("line")
    policy = load_policy(str(out), sc)
    assert isinstance(policy, TrainedPolicy) and policy.n_integral == 3
    names, dt = policy.memory
    assert dt == 0.25 and names == observation_names(sc)
    assert "integral feature" in policy.describe()
    obs = np.zeros((3, len(names)), dtype=np.float32)
    obs[:, Y_E] = [0.1, -0.5, 0.0]
    _, integral = policy.predict(obs, None, np.ones(3, dtype=bool))
    np.testing.assert_allclose(integral[:, 1], [0.25 * 0.1 * 0.25 / 0.26, -0.25 * 0.25, 0.0])
    recorded = state["eval_formation_rms"]
    got = evaluate(policy, "line", episodes=1, seed=cfg["eval"]["seed"]).mean["formation_rms"]
    assert got == pytest.approx(recorded, rel=1e-6)
    # without its state the network could not even read the observation
    with pytest.raises(ValueError, match="integral feature of each observation row"):
        policy.predict(obs, np.zeros((2, 3)), None)
