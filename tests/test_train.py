"""Training, loading and evaluating policies: config handling, a short PPO run, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.evaluate import evaluate  # noqa: E402
from agents.policies import TrainedPolicy, load_policy, vecnormalize_file  # noqa: E402
from agents.train import load_config, parse_set, scenario_from_entry, train_ppo  # noqa: E402
from baselines.lyapunov import LyapunovController  # noqa: E402
from coordpf import cli  # noqa: E402
from coordpf_env.policy import RandomPolicy, ZeroPolicy  # noqa: E402
from coordpf_env.scenario import RandomStart  # noqa: E402

EVAL_SEED = 1_000_000


def quick_config(out, timesteps: int, **extra) -> dict:
    """Line preset with 20 s episodes: short enough to learn in well under a minute."""
    cfg = {"scenario": "line", "timesteps": timesteps, "out": str(out), "n_worlds": 32,
           "progress_bar": False, "tensorboard": True, "checkpoint_freq": 50_000,
           "curriculum": [{"scenario": "line", "overrides": {"horizon": 20.0}}],
           "eval": {"freq": 100_000, "episodes": 3, "seed": EVAL_SEED, "at_start": True},
           "ppo": {"n_steps": 64, "batch_size": 1024}}
    cfg.update(extra)
    return cfg


# --------------------------------------------------------------------------- fast checks
def test_load_config_layers_and_errors(tmp_path) -> None:
    cfg = load_config("line", sets=["ppo.learning_rate=1e-4", "eval.episodes=3",
                                    "ppo.policy_kwargs.net_arch=[32,32]"], timesteps=5)
    assert cfg["scenario"] == "line" and cfg["timesteps"] == 5
    assert cfg["ppo"]["learning_rate"] == 1e-4 and cfg["eval"]["episodes"] == 3
    assert cfg["ppo"]["policy_kwargs"]["net_arch"] == [32, 32]
    extra = tmp_path / "extra.json"
    extra.write_text(json.dumps({"n_worlds": 7, "ppo": {"target_kl": 0.05}}))
    cfg = load_config("paper", extra, n_worlds=None)
    assert cfg["n_worlds"] == 7 and cfg["ppo"]["target_kl"] == 0.05
    assert parse_set("a.b=x") == {"a": {"b": "x"}}
    with pytest.raises(ValueError, match="unknown config key 'nworlds'"):
        load_config("line", sets=["nworlds=3"])
    with pytest.raises(ValueError, match="unknown config key 'eval.every'"):
        load_config("line", sets=["eval.every=3"])
    with pytest.raises(ValueError, match="--set expects key.sub=value"):
        load_config("line", sets=["learning_rate"])
    with pytest.raises(ValueError, match="scenario must be one of"):
        load_config("nowhere")
    with pytest.raises(ValueError, match="timesteps must be an integer >= 1"):
        load_config("line", timesteps=0)
    with pytest.raises(ValueError, match="progress_bar must be true or false"):
        load_config("line", sets=["progress_bar=3"])
    with pytest.raises(ValueError, match="curriculum must be a non-empty list"):
        load_config("line", curriculum=[])
    with pytest.raises(ValueError, match="not readable JSON"):
        bad = tmp_path / "bad.json"
        bad.write_text("{")
        load_config("line", bad)


def test_curriculum_entries() -> None:
    sc = scenario_from_entry({"scenario": "paper", "overrides": {
        "horizon": 30.0, "start": {"type": "RandomStart", "cross": [-5, 5], "sigma0": [0, 300]}}})
    assert sc.horizon == 30.0 and isinstance(sc.start, RandomStart) and sc.start.cross == (-5, 5)
    with pytest.raises(ValueError, match="start.type must be one of"):
        scenario_from_entry({"scenario": "paper", "overrides": {"start": {"type": "Other"}}})
    with pytest.raises(ValueError, match="bad start fields"):
        scenario_from_entry({"scenario": "paper", "overrides": {"start": {"width": 3}}})
    with pytest.raises(ValueError, match="a curriculum entry must be"):
        scenario_from_entry({"name": "paper"})
    with pytest.raises(ValueError, match="unknown Scenario field"):
        scenario_from_entry({"scenario": "paper", "overrides": {"speed": 2}})


def test_curriculum_reward_override() -> None:
    from coordpf_env.scenario import RewardWeights, get_scenario

    sc = scenario_from_entry({"scenario": "paper_current", "overrides": {
        "reward": {"heading": 0.0, "effort": 0.1}}})
    assert sc.reward == RewardWeights(cross_track=1.0, heading=0.0, along_track=0.25,
                                      coordination=1.0, speed=0.25, effort=0.1)
    assert sc.conditions == get_scenario("paper_current").conditions  # the rest is the preset
    with pytest.raises(ValueError, match=r"bad reward fields \['yaw'\]: allowed"):
        scenario_from_entry({"scenario": "paper", "overrides": {"reward": {"yaw": 1.0}}})
    with pytest.raises(ValueError, match="heading"):
        scenario_from_entry({"scenario": "paper", "overrides": {"reward": {"heading": -1.0}}})


def test_curriculum_conditions_override() -> None:
    from coordpf_env.conditions import ConstantCurrent, Sensing

    sc = scenario_from_entry({"scenario": "paper_auv", "overrides": {"conditions": {
        "current": {"type": "ConstantCurrent", "speed": 0.2, "direction": 1.5},
        "sensing": {"position_std": 0.1, "position_bias": [0.5, 0.0]}}}})
    assert sc.conditions.current == ConstantCurrent(0.2, 1.5)
    assert sc.conditions.sensing == Sensing(position_std=0.1, position_bias=(0.5, 0.0))
    assert sc.conditions.actuation is None and sc.conditions.link is None
    assert sc.vehicle == scenario_from_entry("paper_auv").vehicle
    for bad, match in [({"wind": {}}, r"unknown part\(s\) \['wind'\]"),
                       ({"current": {"speed": 0.2}}, "current.type must be one of"),
                       ({"current": {"type": "ConstantCurrent", "knots": 1}},
                        "bad conditions.current fields"),
                       ({"link": 3}, "conditions.link must be an object")]:
        with pytest.raises(ValueError, match=match):
            scenario_from_entry({"scenario": "paper", "overrides": {"conditions": bad}})


def test_load_policy_names_and_errors(tmp_path) -> None:
    lyap = load_policy("lyapunov:gamma=0.1,k2=2", "fleet5")
    assert isinstance(lyap, LyapunovController)
    assert lyap.gains.gamma == 0.1 and lyap.gains.k2 == 2.0 and lyap.limits.v_max == 2.5
    assert isinstance(load_policy("zero", "line"), ZeroPolicy)
    assert isinstance(load_policy("random:seed=4", "line"), RandomPolicy)
    for spec, match in [("lyapunov:gamma", "name=number pairs"),
                        ("lyapunov:speed=1", "unknown LyapunovGains field"),
                        ("zero:seed=1", "takes no parameters"),
                        ("random:gain=1", "takes only seed"),
                        ("", "non-empty string"),
                        (str(tmp_path / "missing"), "no such file or directory"),
                        (str(tmp_path), "no PPO model")]:
        with pytest.raises(ValueError, match=match):
            load_policy(spec, "line")
    with pytest.raises(ValueError, match="must be a finite number"):  # the gains validate
        load_policy("lyapunov:gamma=-1", "line")


def test_legacy_vecnormalize_file_naming(tmp_path) -> None:
    assert vecnormalize_file(tmp_path / "model.zip").name == "model_vecnormalize.pkl"
    assert vecnormalize_file(tmp_path / "ppo_2000_steps.zip").name == \
        "ppo_vecnormalize_2000_steps.pkl"


def test_eval_cli_reference_and_errors(tmp_path, capsys) -> None:
    out = tmp_path / "m.json"
    assert cli.main(["eval", "--policy", "lyapunov", "--scenario", "line", "--episodes", "2",
                     "--seed", "3", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| formation_rms |" in printed and "convergence_time" in printed
    data = json.loads(out.read_text())
    assert len(data["episodes"]) == 2
    ref = evaluate(load_policy("lyapunov", "line"), "line", 2, 3)
    assert data["episodes"][0]["formation_rms"] == ref.episodes[0]["formation_rms"]
    assert cli.main(["eval", "--policy", "nonsense", "--scenario", "line"]) == 2
    assert "no such file or directory" in capsys.readouterr().err
    with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
        evaluate(ZeroPolicy(), "line", 0)


def test_train_cli_errors(capsys) -> None:
    assert cli.main(["train", "ppo", "--scenario", "line", "--set", "bogus=1"]) == 2
    assert "unknown config key 'bogus'" in capsys.readouterr().err
    assert cli.main(["train", "ppo", "--scenario", "line", "--timesteps", "10"]) == 2
    assert "out (the run directory) must be set" in capsys.readouterr().err


# --------------------------------------------------------------------------- training
@pytest.mark.slow
def test_short_ppo_run_improves_saves_reloads_and_evaluates(tmp_path) -> None:
    run = train_ppo(quick_config(tmp_path / "run", 300_000))
    log = [json.loads(line) for line in (run / "eval_log.jsonl").read_text().splitlines()]
    untrained, best = log[0]["formation_rms"], min(e["formation_rms"] for e in log)
    assert log[0]["timesteps"] == 0
    assert best < 0.6 * untrained, (untrained, best)
    for name in ("model/policy.pt", "model/optimizer.pt", "model/normalizer.json",
                 "model/state.json", "best/policy.pt", "best/normalizer.json", "config.json"):
        assert (run / name).is_file(), name
    assert list((run / "checkpoints").glob("step_*/optimizer.pt"))
    assert not list(run.rglob("*.pkl")) and not list(run.rglob("*.zip"))  # no pickle
    assert list((run / "tb").rglob("events.out.tfevents.*"))
    record = json.loads((run / "config.json").read_text())
    assert record["seed"] == 0 and "stable_baselines3" in record["versions"]
    best_meta = json.loads((run / "best" / "state.json").read_text())
    assert best_meta["eval_formation_rms"] == pytest.approx(best)

    # the reloaded policy acts on raw observations; the eval CLI reproduces it
    policy = load_policy(str(run), "line")
    assert isinstance(policy, TrainedPolicy) and policy.num_timesteps == best_meta["num_timesteps"]
    assert not np.array_equal(policy.normalise(np.ones((1, 10))), np.ones((1, 10)))
    out = tmp_path / "eval.json"
    assert cli.main(["eval", "--policy", str(run), "--scenario", "line", "--episodes", "3",
                     "--seed", str(EVAL_SEED), "--json", str(out)]) == 0
    cli_metrics = json.loads(out.read_text())["episodes"]
    direct = evaluate(policy, "line", 3, EVAL_SEED).episodes
    assert [m["formation_rms"] for m in cli_metrics] == [m["formation_rms"] for m in direct]
    # on the full-length preset the trained policy still beats the untrained one clearly
    from stable_baselines3 import PPO

    from agents.train import make_vec_env

    fresh = PPO("MlpPolicy", make_vec_env(load_config("line", n_worlds=1)), seed=0,
                device="cpu", policy_kwargs={"net_arch": [64, 64]})
    before = np.mean([m["formation_rms"] for m in
                      evaluate(TrainedPolicy(fresh), "line", 3, EVAL_SEED).episodes])
    after = np.mean([m["formation_rms"] for m in cli_metrics])
    assert after < 0.6 * before, (before, after)


@pytest.mark.slow
def test_resume_continues_from_the_newest_state(tmp_path, capsys) -> None:
    """--resume: from the final model, keeps the command, falls back past a torn state."""
    from agents.run_folder import read_meta

    out = tmp_path / "run"
    cfg = quick_config(out, 12_000, checkpoint_freq=6_000, tensorboard=False)
    cfg["eval"] = {"freq": 0, "episodes": 1, "seed": EVAL_SEED, "at_start": False}
    train_ppo(cfg, command=["coordpf", "train", "ppo", "--original"])
    steps = sorted(int(p.name.split("_")[1]) for p in (out / "checkpoints").glob("step_*"))
    first = read_meta(out / "model")["num_timesteps"]
    assert steps and 6_000 <= steps[-1] < first and first >= 12_000
    record = json.loads((out / "config.json").read_text())
    del record["config"]["termination_penalty"]  # a run saved before this key existed
    (out / "config.json").write_text(json.dumps(record))
    best_file = out / "best" / "state.json"
    best_meta = json.loads(best_file.read_text())
    best_meta["eval_formation_rms"] = 1e-9  # unbeatable: the resumed run must keep this best
    best_meta.pop("eval_score", None)  # a state saved before eval.select_by: the RMS is the score
    best_file.write_text(json.dumps(best_meta))
    assert cli.main(["train", "ppo", "--out", str(out), "--resume", "--timesteps", "20000"]) == 0
    assert json.loads(best_file.read_text()) == best_meta
    printed = capsys.readouterr().out
    assert f"from model ({first:,} steps)" in printed  # the final model, not a checkpoint
    rollout = 64 * 32 * 3
    total = first + -(-(20_000 - first) // rollout) * rollout
    assert f"rounds up to {total:,}" in printed
    assert read_meta(out / "model")["num_timesteps"] == total
    saved = json.loads((out / "config.json").read_text())
    assert saved["command"] == ["coordpf", "train", "ppo", "--original"]
    assert saved["resumes"][0]["from"] == "model" and saved["resumes"][0]["from_timesteps"] == first
    assert saved["config"]["timesteps"] == 20_000 and saved["config"]["scenario"] == "line"
    assert saved["config"]["termination_penalty"] == 0  # the missing key took its default
    # a torn final state: resume warns and continues from the newest checkpoint
    (out / "model" / "policy.pt").write_bytes(b"torn")
    newest = max(int(p.name.split("_")[1]) for p in (out / "checkpoints").glob("step_*"))
    assert cli.main(["train", "ppo", "--out", str(out), "--resume", "--timesteps", "21000"]) == 0
    captured = capsys.readouterr()
    assert "warning: skipping a damaged training state" in captured.err
    assert f"from checkpoints/step_{newest} ({newest:,} steps)" in captured.out
    assert len(json.loads((out / "config.json").read_text())["resumes"]) == 2


@pytest.mark.slow
def test_fresh_run_refuses_a_used_folder_and_overwrite_starts_clean(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    cfg = quick_config(out, 2_000, checkpoint_freq=0, tensorboard=False)
    cfg["eval"] = {"freq": 1_000, "episodes": 1, "seed": EVAL_SEED, "at_start": True}
    train_ppo(cfg)
    lines = len((out / "eval_log.jsonl").read_text().splitlines())
    (out / "best" / "state.json").write_text(  # an impossible score: a new run must not keep it
        (out / "best" / "state.json").read_text().replace('"eval_formation_rms"',
                                                          '"old_formation_rms"'))
    with pytest.raises(ValueError, match="is not empty"):
        train_ppo(cfg)
    train_ppo(cfg, overwrite=True)
    assert len((out / "eval_log.jsonl").read_text().splitlines()) == lines  # not appended
    assert "eval_formation_rms" in (out / "best" / "state.json").read_text()


def test_termination_penalty() -> None:
    from agents.train import make_vec_env, penalise_terminations, termination_penalty

    assert termination_penalty(load_config("line")) == 0.0  # off by default: reward >= 0
    cfg = load_config("line", sets=["termination_penalty=auto"])
    assert termination_penalty(cfg) == pytest.approx(3.05 / (1 - cfg["ppo"]["gamma"]))
    assert termination_penalty(load_config("line", sets=["termination_penalty=5"])) == 5.0
    with pytest.raises(ValueError, match="termination_penalty must be"):
        load_config("line", sets=["termination_penalty=-1"])
    narrow = {"scenario": "line", "overrides": {"horizon": 4.0, "corridor": 3.5}}
    cfg = load_config("line", curriculum=[narrow], n_worlds=2, sets=["stagger=false"])
    plain, penalised = make_vec_env(cfg), penalise_terminations(make_vec_env(cfg), 100.0)
    act = np.zeros((plain.num_envs, 2), dtype=np.float32)
    act[:3] = (1.0, 0.4)  # world 0 leaves the corridor; world 1 runs to the horizon
    kinds = set()
    for env in (plain, penalised):
        env.seed(0)
        env.reset()
    for _ in range(40):
        _, r0, done, infos = plain.step(act)
        _, r1, _, _ = penalised.step(act)
        for k in range(plain.num_envs):
            hit = done[k] and not infos[k]["TimeLimit.truncated"]
            assert r1[k] == pytest.approx(r0[k] - (100.0 if hit else 0.0))
            if done[k]:
                kinds.add(hit)
    assert kinds == {True, False}
