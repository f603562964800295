"""SAC in ``coordpf train``: run folders, exact state round trips, resume, load_policy,
and hyper-parameter errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

from agents import run_folder as rf  # noqa: E402
from agents.algorithms import get_algorithm  # noqa: E402
from agents.policies import TrainedPolicy, load_policy  # noqa: E402
from agents.train import (  # noqa: E402
    build_env,
    build_model,
    check_algorithm_kwargs,
    load_config,
    restore_state,
    train_sac,
)
from agents.vec_env import CoordPFVecEnv  # noqa: E402
from coordpf import cli  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

EVAL_SEED = 1_000_000
SHORT = [{"scenario": "line", "overrides": {"horizon": 6.0}}]


def sac_config(out, timesteps: int, **extra) -> dict:
    cfg = {"scenario": "line", "timesteps": timesteps, "out": str(out), "n_worlds": 4,
           "progress_bar": False, "tensorboard": False, "checkpoint_freq": 240,
           "curriculum": SHORT,
           "eval": {"freq": 240, "episodes": 1, "seed": EVAL_SEED, "at_start": True,
                    "scenarios": SHORT},
           "sac": {"learning_starts": 48, "batch_size": 32, "buffer_size": 5000,
                   "gradient_steps": 1}}
    cfg.update(extra)
    return cfg


def _same_tree(a, b) -> None:
    """Nested state dicts equal exactly (tensors bit for bit)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same_tree(a[k], b[k])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same_tree(x, y)
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b)
    else:
        assert a == b


def _trained(n: int = 400) -> tuple[dict, SAC, object]:
    cfg = load_config("line", algorithm="sac", n_worlds=2, curriculum=SHORT,
                      sets=["sac.learning_starts=24", "sac.batch_size=16", "tensorboard=false"])
    env = build_env(cfg)
    model = build_model(cfg, env)
    model.learn(n)
    return cfg, model, env


# --------------------------------------------------------------------------- state round trips
def test_sac_training_state_round_trip_is_exact(tmp_path) -> None:
    """What resume restores: weights (actor, critic, target), the three optimisers, the
    learned entropy coefficient, the normaliser, the step and update counts."""
    cfg, model, env = _trained()
    rf.save_model_state(tmp_path / "s", model, env, optimizer=True)
    state = rf.read_state(tmp_path / "s", optimizer=True)
    assert state.algorithm == "sac" and set(state.optimizer) == {"actor", "critic", "ent_coef"}
    fresh_env = build_env(cfg)
    fresh = build_model(cfg, fresh_env)
    restore_state(fresh, fresh_env, state, get_algorithm("sac"))
    _same_tree(model.policy.state_dict(), fresh.policy.state_dict())
    assert not torch.equal(fresh.critic.state_dict()["qf0.0.weight"],
                           fresh.critic_target.state_dict()["qf0.0.weight"])  # target apart
    for name in ("actor", "critic"):
        _same_tree(getattr(model, name).optimizer.state_dict(),
                   getattr(fresh, name).optimizer.state_dict())
    _same_tree(model.ent_coef_optimizer.state_dict(), fresh.ent_coef_optimizer.state_dict())
    assert torch.equal(model.log_ent_coef, fresh.log_ent_coef)
    assert model.log_ent_coef.item() != 0.0  # it was learned (starts at log 1 = 0)
    np.testing.assert_array_equal(env.obs_rms.mean, fresh_env.obs_rms.mean)
    assert fresh.num_timesteps == model.num_timesteps and fresh._n_updates == model._n_updates
    # a PPO state cannot resume a SAC model
    with pytest.raises(rf.RunFolderError, match="a sac state cannot resume a ppo model"):
        ppo_cfg = load_config("line", n_worlds=2, curriculum=SHORT,
                              sets=["ppo.n_steps=16", "ppo.batch_size=96"])
        ppo_env = build_env(ppo_cfg)
        restore_state(build_model(ppo_cfg, ppo_env), ppo_env, state, get_algorithm("ppo"))


def test_sac_load_policy_acts_like_the_model_in_memory(tmp_path) -> None:
    _, model, env = _trained()
    rf.save_model_state(tmp_path / "s", model, env, optimizer=False)
    sc = get_scenario("circle")
    policy = load_policy(str(tmp_path / "s"), sc)
    assert isinstance(policy, TrainedPolicy) and policy.residual is None
    obs = CoordPFVecEnv(sc, 3).reset()
    want, _ = model.predict(env.normalize_obs(obs), deterministic=True)
    got, _ = policy.predict(obs)
    np.testing.assert_array_equal(got, np.clip(want, -1, 1))
    assert np.abs(got).max() > 0  # not a trivially zero policy


# --------------------------------------------------------------------------- end to end
def test_sac_run_folder_resume_and_eval_cli(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    run = train_sac(sac_config(out, 480), command=["coordpf", "train", "sac", "--orig"])
    for name in ("model/policy.pt", "model/optimizer.pt", "model/normalizer.json",
                 "model/state.json", "best/policy.pt", "best/state.json", "config.json",
                 "eval_log.jsonl"):
        assert (run / name).is_file(), name
    assert not list(run.rglob("*.pkl")) and not list(run.rglob("*.zip"))  # no pickle
    steps = sorted(int(p.name.split("_")[1]) for p in (run / "checkpoints").glob("step_*"))
    assert steps and all((run / "checkpoints" / f"step_{s}" / "optimizer.pt").is_file()
                         for s in steps)
    meta = json.loads((run / "model" / "state.json").read_text())
    assert meta["algorithm"] == "sac" and meta["residual"] is None
    assert meta["n_updates"] > 0 and isinstance(meta["log_ent_coef"], float)
    record = json.loads((run / "config.json").read_text())
    assert record["algorithm"] == "sac" and record["config"]["sac"]["batch_size"] == 32
    # resume: the saved config, a fresh replay buffer, the recorded history
    assert cli.main(["train", "sac", "--out", str(out), "--resume", "--timesteps", "720"]) == 0
    printed = capsys.readouterr().out
    assert f"from model ({meta['num_timesteps']:,} steps)" in printed
    assert "the replay buffer is not stored; collecting 48 agent-steps" in printed
    resumed = json.loads((run / "model" / "state.json").read_text())
    assert resumed["num_timesteps"] == 720 and resumed["n_updates"] > meta["n_updates"]
    saved = json.loads((run / "config.json").read_text())
    assert saved["command"][-1] == "--orig" and saved["resumes"][0]["from"] == "model"
    # PPO cannot resume it
    assert cli.main(["train", "ppo", "--out", str(out), "--resume"]) == 2
    assert "is a sac run; resume it with coordpf train sac --resume" in capsys.readouterr().err
    # coordpf eval loads it
    assert cli.main(["eval", "--policy", str(run), "--scenario", "line", "--episodes", "1"]) == 0
    assert "loaded" in capsys.readouterr().out


def test_ppo_checkpoints_now_keep_their_update_count(tmp_path) -> None:
    from agents.train import train_ppo

    cfg = sac_config(tmp_path / "run", 400, checkpoint_freq=200,
                     ppo={"n_steps": 16, "batch_size": 96, "n_epochs": 1})
    cfg["eval"]["freq"] = 0
    run = train_ppo(cfg)
    step = rf.checkpoints(run)[-1][1]
    meta = json.loads((step / "state.json").read_text())
    assert meta["algorithm"] == "ppo" and meta["n_updates"] >= 1


# --------------------------------------------------------------------------- config errors
@pytest.mark.parametrize("item, match", [
    ("sac.tau=0", r"sac.tau must be a number in \(0, 1\], got 0"),
    ("sac.gamma=1.5", r"sac.gamma must be a number in \(0, 1\], got 1.5"),
    ("sac.buffer_size=0", "sac.buffer_size must be an integer >= 1, got 0"),
    ("sac.learning_starts=-1", "sac.learning_starts must be an integer >= 0, got -1"),
    ("sac.batch_size=2.5", "sac.batch_size must be an integer >= 1, got 2.5"),
    ("sac.gradient_steps=0", r"sac.gradient_steps must be an integer >= 1, or -1"),
    ("sac.train_freq=[1,\"episode\"]", "sac.train_freq must be an integer >= 1, got"),
    ("sac.ent_coef=\"auto_x\"", "sac.ent_coef must be 'auto', 'auto_<initial value > 0>'"),
    ("sac.ent_coef=-0.1", "sac.ent_coef must be 'auto'.* got -0.1"),
    ("sac.learning_rate=0", "sac.learning_rate must be a number > 0, got 0"),
    ("sac.target_entropy=\"low\"", "sac.target_entropy must be 'auto' or a number"),
    ("sac.buffer=10", "unknown config key 'sac.buffer' \\(did you mean 'buffer_size'\\?\\)"),
    ("sac.action_noise=0.1", "unknown config key 'sac.action_noise'"),
    ("sac.policy_kwargs.net_arc=[8]", "unknown config key 'sac.policy_kwargs.net_arc'"),
    ("ppo.gamma=0", r"ppo.gamma must be a number in \(0, 1\], got 0"),
])
def test_sac_hyper_parameter_errors(item, match) -> None:
    algorithm = item.split(".")[0]
    cfg = load_config("line", algorithm=algorithm, sets=[item])
    with pytest.raises(ValueError, match=match):
        check_algorithm_kwargs(cfg)


def test_sac_defaults_and_cli_errors(capsys) -> None:
    cfg = load_config("paper", algorithm="sac")
    assert cfg["algorithm"] == "sac" and cfg["n_worlds"] == 8  # configs/algo/sac.json
    check_algorithm_kwargs(cfg)
    assert load_config("paper")["n_worlds"] == 512  # PPO keeps the preset's
    with pytest.raises(ValueError, match="config algorithm must be one of"):
        load_config("line", algorithm="td3")
    assert cli.main(["train", "sac", "--scenario", "line", "--out", "x", "--set",
                     "sac.tau=2"]) == 2
    err = capsys.readouterr().err
    assert "sac.tau must be a number in (0, 1], got 2" in err and len(err.splitlines()) == 1
