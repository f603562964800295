"""RLlib on coordpf: the env passes RLlib's env checks, PPO trains on it (new API stack),
and a ``coordpf train rllib`` folder is a policy for ``coordpf eval`` / ``coordpf bench``.

The RLlib tests need the ``[ray]`` extra (CI runs them in a venv of their own, see
``.ci/run``); without ray they are skipped. The config checks run everywhere.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from agents import rllib_train as rt

HAVE_RAY = importlib.util.find_spec("ray") is not None and \
    importlib.util.find_spec("ray.rllib") is not None
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason="ray[rllib] is not importable: install "
                               "the [ray] extra (pip install -e '.[ray]') to run the RLlib tests")

#: the smallest config that trains: one iteration of 100 env steps, minibatch 50, one epoch
TINY = {"iterations": 1, "train_batch_size": 100, "minibatch_size": 50, "num_epochs": 1,
        "hidden": [16, 16], "max_cycles": 25, "eval_episodes": 1, "seed": 3}


@pytest.fixture(scope="module")
def ray_session():
    """One local Ray for the module (starting one costs seconds)."""
    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


# --------------------------------------------------------------------------- config checks
@pytest.mark.parametrize(("key", "value", "match"), [
    ("policy_mode", "central", "policy_mode must be one of"),
    ("env_runners", -1, "env_runners must be an integer >= 0, got -1"),
    ("train_batch_size", 0, "train_batch_size must be an integer >= 1"),
    ("minibatch_size", 10**6, "minibatch_size .* must not exceed train_batch_size"),
    ("lr", 0.0, "lr must be a number in"),
    ("hidden", [64, 0], "hidden must be a non-empty list"),
    ("scenario", "nowhere", "scenario must be one of"),
    ("max_cycles", 0, "max_cycles must be an integer >= 1"),
    ("iterations", 1.5, "iterations must be an integer >= 1, got 1.5"),
])
def test_bad_config_is_a_clear_value_error(key: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rt.resolve_config(**{key: value})


def test_unknown_key_and_bad_cli_values_are_rejected(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="unknown config key"):
        rt.check_config({**rt.DEFAULTS, "batch": 1})
    assert rt.main(["--out", "x", "--env-runners", "-2"]) == 2
    assert "env_runners must be an integer >= 0, got -2" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        rt.main(["--out", "x", "--hidden", "64,a"])


def test_train_dispatches_rllib_to_its_own_main(monkeypatch: pytest.MonkeyPatch) -> None:
    from agents import train

    seen = []
    monkeypatch.setattr(rt, "main", lambda argv: seen.append(list(argv)) or 7)
    assert train.main(["rllib", "--out", "runs/x"]) == 7
    assert seen == [["--out", "runs/x"]]


# --------------------------------------------------------------------------- RLlib
@needs_ray
@pytest.mark.parametrize("scenario", ["paper", "fleet5"])
def test_env_passes_rllib_env_checks(scenario: str) -> None:
    from ray.rllib.env.multi_agent_env import MultiAgentEnv
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    env = rt.make_env({"scenario": scenario, "max_cycles": 5})
    assert isinstance(env, MultiAgentEnv)
    check_multiagent_environments(env)  # raises on any violation
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.par_env.possible_agents)
    for agent, o in obs.items():
        assert env.observation_space[agent].contains(o)
    for _ in range(5):  # the episode ends on the step limit with "__all__"
        obs, rew, term, trunc, _ = env.step({a: env.action_space[a].sample() for a in obs})
        assert all(isinstance(r, float) for r in rew.values())
    assert trunc["__all__"] and not term["__all__"]


def _module_mean(module, obs: np.ndarray) -> np.ndarray:
    """The Gaussian mean of a PPO RLModule: the first half of its distribution inputs."""
    import torch

    with torch.no_grad():
        out = module.forward_inference({"obs": torch.as_tensor(obs)})["action_dist_inputs"]
    return out.numpy()[:, : out.shape[1] // 2]


@needs_ray
def test_one_ppo_iteration_then_loaded_as_a_policy(ray_session, tmp_path: Path) -> None:
    """Shared policy, sampling in the driver: train, checkpoint, reload, evaluate."""
    from agents.policies import load_policy
    from agents.rllib_policy import RLlibPolicy

    cfg = rt.resolve_config(**TINY, env_runners=0)
    algo = rt.build_ppo_config(cfg).build_algo()
    try:
        before = {k: v.clone() for k, v in algo.get_module("shared").state_dict().items()}
        result = algo.train()
        after = algo.get_module("shared").state_dict()
        assert result["training_iteration"] == 1
        assert result["num_env_steps_sampled_lifetime"] >= cfg["train_batch_size"]
        assert any(not np.allclose(before[k], after[k]) for k in before)  # it learned
        algo.save_to_path(str(tmp_path / "checkpoint"))
        trained = algo.get_module("shared")
        obs = np.random.default_rng(0).uniform(-3, 3, (6, 10)).astype(np.float32)
        expected = np.clip(_module_mean(trained, obs), -1.0, 1.0)
    finally:
        algo.stop()
    (tmp_path / "rllib_run.json").write_text(json.dumps({
        "format": "coordpf-rllib", "policy_mode": "shared", "checkpoint": "checkpoint",
        "vehicle_modules": ["shared", "shared"]}))
    policy = load_policy(str(tmp_path), "paper")
    assert isinstance(policy, RLlibPolicy) and not policy.minimal_obs
    act, _ = policy.predict(obs)
    assert act.dtype == np.float32 and act.shape == (6, 2)
    np.testing.assert_allclose(act, expected, rtol=1e-6, atol=1e-7)
    with pytest.raises(ValueError, match=r"expects observations of shape \(n, 10\)"):
        policy.predict(obs[:, :4])
    # means beyond the action box come back clipped to it
    import torch

    with torch.no_grad():
        for p in policy.modules["shared"].parameters():
            p.mul_(20.0)
    wide = _module_mean(policy.modules["shared"], obs)
    assert np.abs(wide).max() > 1.5
    np.testing.assert_allclose(policy.predict(obs)[0], np.clip(wide, -1.0, 1.0), rtol=1e-6)


@needs_ray
@pytest.mark.slow
def test_train_rllib_writes_a_run_folder_that_eval_reads(ray_session, tmp_path: Path) -> None:
    from agents.evaluate import evaluate
    from agents.policies import load_policy

    run = rt.train_rllib(rt.resolve_config(**TINY), tmp_path / "run", quiet=True)
    marker = json.loads((run / "rllib_run.json").read_text())
    assert marker["finished"] and marker["seed"] == 3 and marker["config"]["hidden"] == [16, 16]
    assert [it["iteration"] for it in marker["iterations"]] == [1]
    assert marker["versions"]["ray"] and marker["vehicle_modules"] == ["shared", "shared"]
    saved = json.loads((run / "eval.json").read_text())
    fresh = evaluate(load_policy(str(run), "paper"), "paper", 1, rt.DEFAULTS["eval_seed"])
    assert saved["episodes"][0]["formation_rms"] == pytest.approx(
        fresh.episodes[0]["formation_rms"], rel=1e-9)


@needs_ray
@pytest.mark.slow
def test_a_relative_out_trains_evaluates_and_loads(ray_session, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """RLlib checkpoints are URIs: a relative --out is resolved, so the run's own evaluation,
    ``load_policy`` and ``coordpf eval`` of the relative path work."""
    from agents.policies import load_policy

    monkeypatch.chdir(tmp_path)
    run = rt.train_rllib(rt.resolve_config(**TINY), "runs/rel", quiet=True)
    assert run == (tmp_path / "runs" / "rel").resolve() and (run / "eval.json").is_file()
    assert load_policy("runs/rel", "paper").shared
    with pytest.raises(ValueError, match="is not empty"):
        rt.train_rllib(rt.resolve_config(**TINY), "runs/rel", quiet=True)


@needs_ray
@pytest.mark.slow
def test_cli_per_vehicle_with_one_env_runner(ray_session, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """``coordpf train rllib --policy-mode per-vehicle --env-runners 1``, then ``coordpf eval``."""
    from agents import evaluate as ev
    from agents import train
    from agents.policies import load_policy

    out = tmp_path / "pv"
    assert train.main(["rllib", "--scenario", "paper", "--out", str(out), "--policy-mode",
                       "per-vehicle", "--env-runners", "1", "--iterations", "1",
                       "--train-batch", "100", "--minibatch", "50", "--epochs", "1",
                       "--hidden", "16", "--max-cycles", "25", "--eval-episodes", "1"]) == 0
    policy = load_policy(str(out), "paper")
    assert policy.vehicle_modules == ["vehicle_0", "vehicle_1"] and not policy.shared
    # rows are vehicles of W worlds in agent order: row r goes to vehicle r % N's module
    obs = np.random.default_rng(1).uniform(-3, 3, (6, 10)).astype(np.float32)
    act, _ = policy.predict(obs)
    for i, mid in enumerate(policy.vehicle_modules):
        expected = np.clip(_module_mean(policy.modules[mid], obs[i::2]), -1.0, 1.0)
        np.testing.assert_allclose(act[i::2], expected, rtol=1e-6, atol=1e-7)
    assert not np.allclose(_module_mean(policy.modules["vehicle_0"], obs),
                           _module_mean(policy.modules["vehicle_1"], obs))
    with pytest.raises(ValueError, match="not a multiple of 2"):
        policy.predict(obs[:5])
    with pytest.raises(ValueError, match="2-vehicle fleet; scenario 'fleet5' has 5"):
        load_policy(str(out), "fleet5")
    capsys.readouterr()
    assert ev.main(["--policy", str(out), "--scenario", "paper", "--episodes", "1"]) == 0
    assert "formation_rms" in capsys.readouterr().out
