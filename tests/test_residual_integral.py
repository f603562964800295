"""The residual integral feature (``residual.integral``): the running integrals of
(s_e, y_e, delta_s) appended to the network's input, the gate reading them, and the same
integrals carried as the loaded policy's recurrent state."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies import TrainedPolicy, load_policy  # noqa: E402
from agents.residual import ResidualSpec, gate_weight  # noqa: E402
from agents.run_folder import RunFolderError  # noqa: E402
from agents.train import load_config, train  # noqa: E402
from agents.vec_env import CoordPFVecEnv, ResidualVecEnv  # noqa: E402
from baselines.lyapunov import LyapunovController  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

# written out here, not imported: s_e, y_e, psi_e, delta_s, v, ..., v_d at columns 0-4, 8
S_E, Y_E, PSI_E, DELTA_S, V, V_D = 0, 1, 2, 3, 4, 8
CLIP = 5.0  # 10 s times the 0.5 m band of the integrals' rate


def reference_action(obs: np.ndarray, scenario) -> np.ndarray:
    ctrl = LyapunovController(limits=scenario.limits, names=observation_names(scenario))
    a, r = ctrl.command(obs)
    return np.clip(np.stack([a / scenario.limits.a_max, r / scenario.limits.r_max], -1), -1, 1)


def gate_by_hand(obs: np.ndarray, integral: np.ndarray, width: float) -> np.ndarray:
    z2 = ((obs[:, S_E] / 2) ** 2 + (obs[:, Y_E] / 2) ** 2 + (obs[:, PSI_E] / 0.5) ** 2
          + (obs[:, DELTA_S] / 2) ** 2 + ((obs[:, V] - obs[:, V_D]) / 0.5) ** 2
          + ((integral / CLIP) ** 2).sum(axis=1))
    return z2 / (z2 + width ** 2)


class Recorder(CoordPFVecEnv):
    """The native env, keeping the applied actions it was stepped with."""

    applied: list[np.ndarray]

    def step_async(self, actions: np.ndarray) -> None:
        self.applied.append(np.array(actions, copy=True))
        super().step_async(actions)


def recording_env(scenario, n_worlds: int) -> Recorder:
    env = Recorder(scenario, n_worlds)
    env.applied = []
    return env


def test_integral_feature_through_auto_resets_against_sums_by_hand() -> None:
    sc = get_scenario("line", horizon=1.5)  # 15 steps: several auto-resets in 40
    d = len(observation_names(sc))
    spec = ResidualSpec("lyapunov", 0.4, gate=0.3, integral=True)
    inner = recording_env(sc, 3)
    env = ResidualVecEnv(inner, spec)
    assert env.observation_space.shape == (d + 3,)
    np.testing.assert_array_equal(env.observation_space.high[d:], [CLIP] * 3)
    env.seed(2)
    obs = env.reset()
    mine = np.zeros((env.num_envs, 3))  # my running sums
    np.testing.assert_array_equal(obs[:, d:], mine)
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(40):
        raw = obs[:, :d].astype(np.float64)
        learned = rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
        g = gate_by_hand(raw, mine, 0.3)
        want = np.clip(reference_action(raw, sc) + 0.4 * g[:, None] * learned, -1, 1)
        obs, _, done, infos = env.step(learned)
        np.testing.assert_allclose(inner.applied[-1], want, atol=1e-5)
        e = raw[:, [S_E, Y_E, DELTA_S]]
        mine = np.clip(mine + sc.dt * e * 0.25 / (e ** 2 + 0.25), -CLIP, CLIP)
        for k in np.flatnonzero(done):  # the ended episode's integrals, then afresh
            term = infos[k]["terminal_observation"]
            assert term.shape == (d + 3,)
            np.testing.assert_allclose(term[d:], mine[k], rtol=1e-5, atol=1e-6)
        mine[done] = 0.0
        np.testing.assert_allclose(obs[:, d:], mine, rtol=1e-5, atol=1e-6)
        resets += int(done.any())
    assert resets >= 2 and np.abs(mine).max() > 0.05


def test_integral_is_clipped_and_holds_the_gate_open_at_zero_error() -> None:
    sc = get_scenario("line")
    names = observation_names(sc)
    from agents.residual import Residual

    res = Residual(ResidualSpec("lyapunov", 0.3, gate=0.3, integral=True), sc)
    obs = np.zeros((2, len(names)))
    obs[:, Y_E] = [0.1, -0.5]  # dt * rates 0.1 * 0.25 / 0.26, -0.5 * 0.25 / 0.5
    np.testing.assert_allclose(res.integrate(np.zeros((2, 3)), obs),
                               [[0, 0.01 / 1.04, 0], [0, -0.025, 0]])
    obs[:, Y_E] = [0.5, -0.5]
    np.testing.assert_allclose(res.integrate(np.array([[0, 4.99, 0], [0, -4.99, 0]]), obs),
                               [[0, CLIP, 0], [0, -CLIP, 0]])
    # zero errors, an integral at its clip: the gate stays 1 / (1 + 0.09) open
    zero = np.zeros((1, len(names)))
    held = gate_weight(zero, names, 0.3, np.array([[0.0, CLIP, 0.0]]))
    np.testing.assert_allclose(held, [1 / 1.09])
    np.testing.assert_allclose(gate_weight(zero, names, 0.3), [0.0])


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_integral_config_validation(value) -> None:
    with pytest.raises(ValueError, match=rf"residual.integral must be true or false.*got "
                                         rf"{value!r}"):
        ResidualSpec.from_json({"policy": "lyapunov", "integral": value})


def test_integral_config_keys() -> None:
    cfg = load_config("line", sets=["residual.integral=true"], residual={"policy": "lyapunov"})
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.3, "integral": True}
    cfg = load_config("line", residual={"policy": "lyapunov"})
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.3}  # off: as before
    assert "integral feature" in ResidualSpec("lyapunov", integral=True).describe()


def tiny(out) -> dict:
    horizon = {"horizon": 1.5}
    return {"algorithm": "ppo", "scenario": "line", "timesteps": 200, "out": str(out),
            "n_worlds": 4, "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
            "residual": {"policy": "lyapunov", "scale": 0.5, "gate": 0.5, "integral": True},
            "curriculum": [{"scenario": "line", "overrides": horizon}],
            "eval": {"freq": 0, "episodes": 1, "seed": 1_000_000, "at_start": False,
                     "scenarios": [{"scenario": "line", "overrides": horizon}]},
            "ppo": {"n_steps": 16, "batch_size": 64, "n_epochs": 1}}


def test_saved_integral_run_acts_as_in_training(tmp_path) -> None:
    """The loaded policy, threading its integrals through state / episode_start, gives the
    actions the training wrapper composes for the same network, through auto-resets."""
    run = train(tiny(tmp_path / "run"))
    meta = json.loads((run / "model" / "state.json").read_text())
    assert meta["residual"]["integral"] is True
    sc = get_scenario("line", horizon=1.5)
    d = len(observation_names(sc))
    policy = load_policy(str(run / "model"), sc)
    assert isinstance(policy, TrainedPolicy) and policy.obs_dim == d and policy.net_dim == d + 3
    inner = recording_env(sc, 2)
    env = ResidualVecEnv(inner, ResidualSpec.from_json(meta["residual"]))  # type: ignore[arg-type]
    env.seed(7)
    obs = env.reset()
    state, start = None, np.ones(env.num_envs, dtype=bool)
    moved = 0.0
    for _ in range(35):
        net, _ = policy.model.predict(policy.normalise(obs), deterministic=True)
        obs_next, _, done, _ = env.step(np.clip(net, -1, 1))  # what training applies
        act, state = policy.predict(obs[:, :d], state, start)
        np.testing.assert_allclose(act, inner.applied[-1], atol=1e-5)
        moved = max(moved, float(np.abs(act - reference_action(obs[:, :d], sc)).max()))
        obs, start = obs_next, np.asarray(done, dtype=bool)
    assert moved > 1e-3  # the correction is not zero: the comparison sees the network
    with pytest.raises(ValueError, match=r"state.*must be None or a finite array of shape"):
        policy.predict(obs[:, :d], np.zeros((1, 3)))
    meta["residual"]["integral"] = "on"
    (run / "model" / "state.json").write_text(json.dumps(meta))
    with pytest.raises(RunFolderError, match="residual.integral must be true or false"):
        load_policy(str(run / "model"), sc)
