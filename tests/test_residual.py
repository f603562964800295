"""Residual mode: the composed action, the training wrapper, saved specs, and the start
as the reference (an untrained residual policy with a zero last layer *is* the reference)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402

from agents import run_folder as rf  # noqa: E402
from agents.evaluate import evaluate  # noqa: E402
from agents.policies import TrainedPolicy, load_policy  # noqa: E402
from agents.residual import Residual, ResidualSpec, compose  # noqa: E402
from agents.run_folder import RunFolderError  # noqa: E402
from agents.train import build_env, build_model, load_config, train  # noqa: E402
from agents.vec_env import CoordPFVecEnv, ResidualVecEnv  # noqa: E402
from baselines.lyapunov import LyapunovController  # noqa: E402
from coordpf import cli  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import VehicleLimits, get_scenario  # noqa: E402

EVAL_SEED = 1_000_000


def reference_action(obs: np.ndarray, scenario) -> np.ndarray:
    """The S5 law in the env's [-1, 1] box, written out here from the physical command."""
    ctrl = LyapunovController(limits=scenario.limits, names=observation_names(scenario))
    a, r = ctrl.command(obs)
    return np.clip(np.stack([a / scenario.limits.a_max, r / scenario.limits.r_max], -1), -1, 1)


def tiny(out, algorithm: str, timesteps: int, **extra) -> dict:
    cfg = {"algorithm": algorithm, "scenario": "line", "timesteps": timesteps, "out": str(out),
           "n_worlds": 4, "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
           "residual": {"policy": "lyapunov", "scale": 0.25},
           "curriculum": [{"scenario": "line", "overrides": {"horizon": 6.0}}],
           "eval": {"freq": 0, "episodes": 1, "seed": EVAL_SEED, "at_start": True,
                    "scenarios": [{"scenario": "line", "overrides": {"horizon": 6.0}}]},
           "ppo": {"n_steps": 16, "batch_size": 96, "n_epochs": 1},
           "sac": {"learning_starts": 48, "batch_size": 32, "buffer_size": 2000}}
    cfg.update(extra)
    return cfg


# --------------------------------------------------------------------------- composition
def test_compose_against_an_independent_sum() -> None:
    rng = np.random.default_rng(0)
    ref = rng.uniform(-1, 1, (500, 2))
    learned = rng.uniform(-1, 1, (500, 2))
    for scale in (0.05, 0.3, 1.0, 2.0):
        got = compose(ref, learned, scale)
        want = np.minimum(np.maximum(ref + scale * learned, -1.0), 1.0)
        assert got.dtype == np.float32
        np.testing.assert_allclose(got, want, atol=1e-6)
    assert (compose(ref, learned, 2.0) == 1.0).any() and (compose(ref, learned, 2.0) == -1).any()
    np.testing.assert_array_equal(compose(ref, np.zeros_like(ref), 0.3), ref.astype(np.float32))


@pytest.mark.parametrize("doc, match", [
    ({"policy": "pid"}, r"residual.policy must be one of \['lyapunov'\], got 'pid'"),
    ({"policy": "lyapunov", "scale": 0}, r"residual.scale must be a number in \(0, 2\], got 0"),
    ({"policy": "lyapunov", "scale": 2.5}, r"in \(0, 2\], got 2.5"),
    ({"policy": "lyapunov", "scale": -0.1}, r"in \(0, 2\], got -0.1"),
    ({"policy": "lyapunov", "scale": float("nan")}, r"in \(0, 2\], got nan"),
    ({"policy": "lyapunov", "scale": True}, r"in \(0, 2\], got True"),
    ({"policy": "lyapunov", "scale": "0.3"}, r"in \(0, 2\], got '0.3'"),
    ({"policy": "lyapunov", "gain": 1}, "must be null or an object with 'policy'"),
    ({"scale": 0.3}, "must be null or an object with 'policy'"),
    ("lyapunov", "must be null or an object with 'policy'"),
])
def test_residual_spec_errors(doc, match) -> None:
    with pytest.raises(ValueError, match=match):
        ResidualSpec.from_json(doc)


def test_residual_config_keys_and_errors() -> None:
    cfg = load_config("line", residual={"policy": "lyapunov"})
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.3}  # default scale written out
    cfg = load_config("line", sets=["residual={\"policy\": \"lyapunov\", \"scale\": 0.5}"])
    assert cfg["residual"]["scale"] == 0.5
    assert load_config("line")["residual"] is None
    cfg = load_config("line", sets=["residual.scale=0.7"], residual={"policy": "lyapunov"})
    assert cfg["residual"] == {"policy": "lyapunov", "scale": 0.7}  # --set, then --residual
    with pytest.raises(ValueError, match="residual.scale must be a number in"):
        load_config("line", sets=["residual.scale=0"], residual={"policy": "lyapunov"})
    with pytest.raises(ValueError, match="unknown config key 'residual.scal'"):
        load_config("line", sets=["residual.scal=1"])
    with pytest.raises(ValueError, match="residual needs the full observation"):
        load_config("line", sets=["minimal_obs=true"], residual={"policy": "lyapunov"})
    with pytest.raises(ValueError, match="ResidualVecEnv wraps a CoordPFVecEnv"):
        ResidualVecEnv(object(), ResidualSpec("lyapunov"))


def test_cli_residual_unknown_reference(capsys) -> None:
    assert cli.main(["train", "ppo", "--scenario", "line", "--out", "x", "--residual",
                     "ilos"]) == 2
    err = capsys.readouterr().err
    assert "residual.policy must be one of ['lyapunov'], got 'ilos'" in err
    assert len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- training wrapper
def test_wrapper_steps_the_env_with_the_composed_action_per_block() -> None:
    """A curriculum of two blocks with different limits: each block's slots get their own
    reference; a twin env stepped with the independently composed action matches bit for bit,
    through auto-resets."""
    short = {"horizon": 1.0}
    tight = dataclasses.replace(get_scenario("sine", **short), name="tight",
                                limits=VehicleLimits(a_max=0.25, r_max=0.3, v_max=1.8))
    blocks = [get_scenario("line", **short), tight]
    spec = ResidualSpec("lyapunov", 0.4)
    wrapped = ResidualVecEnv(CoordPFVecEnv(scenarios=blocks, worlds_per_scenario=2), spec)
    twin = CoordPFVecEnv(scenarios=blocks, worlds_per_scenario=2)
    wrapped.seed(5)
    twin.seed(5)
    obs, obs_twin = wrapped.reset(), twin.reset()
    rng = np.random.default_rng(1)
    split = 2 * blocks[0].n_vehicles
    resets = 0
    for _ in range(25):
        learned = rng.uniform(-1, 1, (wrapped.num_envs, 2)).astype(np.float32)
        ref = np.concatenate([reference_action(obs_twin[:split], blocks[0]),
                              reference_action(obs_twin[split:], blocks[1])])
        applied = np.clip(ref + 0.4 * learned, -1, 1).astype(np.float32)
        obs, rew, done, _ = wrapped.step(learned)
        obs_twin, rew_twin, done_twin, _ = twin.step(applied)
        np.testing.assert_allclose(obs, obs_twin, atol=1e-6)
        np.testing.assert_allclose(rew, rew_twin, atol=1e-6)
        np.testing.assert_array_equal(done, done_twin)
        resets += int(done.any())
    assert resets >= 2  # the next actions after a reset used the new episode's observation
    with pytest.raises(ValueError, match=r"actions must have shape \(10, 2\)"):
        wrapped.step(np.zeros((3, 2), dtype=np.float32))


# --------------------------------------------------------------------------- start as the reference
@pytest.mark.parametrize("algorithm", ["ppo", "sac"])
def test_untrained_residual_with_a_zero_last_layer_is_the_reference(algorithm) -> None:
    """S7 metrics of the reference, reproduced exactly on the paper preset."""
    sc = get_scenario("paper", horizon=20.0)
    venv = CoordPFVecEnv(sc, 1)
    if algorithm == "ppo":
        model = PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
        last = model.policy.action_net
    else:
        model = SAC("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
        last = model.actor.mu
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
    spec = ResidualSpec("lyapunov", 0.3)
    policy = TrainedPolicy(model.policy, None, "untrained", residual=Residual(spec, sc))
    got = evaluate(policy, sc, 1, EVAL_SEED).episodes[0]
    want = evaluate(load_policy("lyapunov", sc), sc, 1, EVAL_SEED).episodes[0]
    assert got == want
    # a random-initialised network at a tiny scale: the same to tight tolerance
    fresh = PPO("MlpPolicy", venv, seed=1, device="cpu", policy_kwargs={"net_arch": [16]})
    tinyres = Residual(ResidualSpec("lyapunov", 1e-6), sc)
    close = evaluate(TrainedPolicy(fresh.policy, None, "x", residual=tinyres), sc, 1,
                     EVAL_SEED).episodes[0]
    for key in ("formation_rms", "formation_rms_last_half", "y_e_rms", "delta_s_rms"):
        assert close[key] == pytest.approx(want[key], rel=1e-4, abs=1e-6), key
    bare, _ = TrainedPolicy(fresh.policy).predict(venv.reset())
    assert np.abs(bare).max() > 1e-3  # the network itself is not zero: the scale made it so


# --------------------------------------------------------------------------- end to end
@pytest.mark.parametrize("algorithm", ["ppo", "sac"])
def test_residual_training_saves_the_spec_and_loads_composed(tmp_path, algorithm) -> None:
    run = train(tiny(tmp_path / "run", algorithm, 300))
    record = json.loads((run / "config.json").read_text())
    assert record["residual"] == {"policy": "lyapunov", "scale": 0.25}
    for state in ("model", "best"):
        meta = json.loads((run / state / "state.json").read_text())
        assert meta["residual"] == {"policy": "lyapunov", "scale": 0.25}
        assert meta["algorithm"] == algorithm
    # the loaded policy: compose(reference(obs), 0.25 * network(normalised obs))
    sc = get_scenario("circle")  # another scenario than trained: its own reference
    policy = load_policy(str(run / "model"), sc)
    assert isinstance(policy, TrainedPolicy) and policy.residual is not None
    assert "residual on lyapunov, scale 0.25" in policy.describe()
    obs = CoordPFVecEnv(sc, 4).reset()
    net, _ = policy.model.predict(policy.normalise(obs), deterministic=True)
    want = np.clip(reference_action(obs, sc) + 0.25 * np.clip(net, -1, 1), -1, 1)
    got, _ = policy.predict(obs)
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.abs(got - reference_action(obs, sc)).max() <= 0.25 + 1e-6
    # without a scenario there is no reference: refused, not silently the bare network
    from agents.policies import load_ppo

    with pytest.raises(RunFolderError, match="is a residual policy"):
        load_ppo(run / "model")
    # a tampered spec is refused on load
    meta_file = run / "model" / "state.json"
    meta = json.loads(meta_file.read_text())
    meta["residual"]["scale"] = 5
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(RunFolderError, match=r"residual.scale must be a number in \(0, 2\]"):
        load_policy(str(run / "model"), sc)
    # a valid edit is refused too: by state.json's own digest, and (digest redone, or a
    # state older than the digest) against the run's config.json
    for edit in (lambda m: m["residual"].update(scale=0.5), lambda m: m.update(residual=None)):
        meta = json.loads(meta_file.read_text())
        meta["residual"] = {"policy": "lyapunov", "scale": 0.25}
        edit(meta)
        meta_file.write_text(json.dumps(meta))
        with pytest.raises(RunFolderError, match="has been edited: its entries differ"):
            load_policy(str(run / "model"), sc)
        meta[rf.SELF_DIGEST] = rf.state_digest(meta)
        meta_file.write_text(json.dumps(meta))
        with pytest.raises(RunFolderError, match="differs from the run's config.json"):
            load_policy(str(run / "model"), sc)


def test_residual_eval_at_start_is_the_reference(tmp_path) -> None:
    """PPO's last layer starts near zero (orthogonal init, gain 0.01): the first
    evaluation of a residual run is the reference's to within a few per cent."""
    run = train(tiny(tmp_path / "run", "ppo", 96))
    first = json.loads((run / "eval_log.jsonl").read_text().splitlines()[0])
    assert first["timesteps"] == 0
    sc = get_scenario("line", horizon=6.0)
    ref = evaluate(load_policy("lyapunov", sc), sc, 1, EVAL_SEED).episodes[0]
    assert first["formation_rms"] == pytest.approx(ref["formation_rms"], rel=0.05)


def test_build_env_stacks_the_wrapper_below_the_normaliser(tmp_path) -> None:
    cfg = load_config("line", n_worlds=2, residual={"policy": "lyapunov"})
    env = build_env(cfg)
    inner = env
    kinds = []
    while hasattr(inner, "venv"):
        kinds.append(type(inner).__name__)
        inner = inner.venv
    assert kinds == ["VecNormalize", "VecMonitor", "ResidualVecEnv"]
    assert isinstance(build_model(cfg, env), PPO)
