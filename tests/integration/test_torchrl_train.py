"""``coordpf train mappo|ippo`` (agents.torchrl_train): TorchRL's PPO loss and GAE on the
batched fleet, states that every command loads like PPO's, a MAPPO that learns.

Run in the integration venv of ``.ci/run`` (TorchRL 0.15 beside the project's pins);
skipped where TorchRL is not installed. The config refusals run without TorchRL
(:mod:`tests.test_torchrl_config`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torchrl", reason="TorchRL is not installed (.ci/run installs torchrl "
                                      "0.15 in its integration venv; the [marl] extra)")

import torch  # noqa: E402

from agents import torchrl_train as tt  # noqa: E402
from agents.policies import TrainedPolicy, load_policy  # noqa: E402
from agents.train import load_config  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

#: a run that finishes in seconds: 4 worlds of line (3 vehicles), 2 rollouts of 16 steps
TINY = ["--set", "progress_bar=false", "--set", "tensorboard=false", "--set",
        "checkpoint_freq=0", "--set", "ppo.n_steps=16", "--set", "ppo.batch_size=64",
        "--set", "ppo.n_epochs=2", "--set", "eval.episodes=1", "--set", "eval.freq=192",
        "--set", "eval.at_start=true"]


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _gae_by_hand(values, next_values, rewards, done, terminated, gamma, lam):
    """The GAE recursion written out (independent of TorchRL)."""
    adv = np.zeros_like(values, dtype=np.float64)
    last = np.zeros(values.shape[1])
    for t in reversed(range(values.shape[0])):
        delta = rewards[t] + gamma * next_values[t] * (1.0 - terminated[t]) - values[t]
        last = delta + gamma * lam * (1.0 - done[t]) * last
        adv[t] = last
    return adv, adv + values


def test_advantages_are_gae_with_truncation_bootstrapped() -> None:
    rng = np.random.default_rng(4)
    t, slots = 9, 6
    values, next_values, rewards = (rng.normal(size=(t, slots)).astype(np.float32)
                                    for _ in range(3))
    done = rng.random((t, slots)) < 0.3
    terminated = done & (rng.random((t, slots)) < 0.5)  # the others: truncations
    assert (done & ~terminated).any() and terminated.any()
    adv, target = tt.advantages(values, next_values, rewards, done, terminated, 0.9, 0.8)
    ref_adv, ref_target = _gae_by_hand(values, next_values, rewards, done, terminated, 0.9, 0.8)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(target, ref_target, rtol=1e-5, atol=1e-5)


def test_critic_inputs_are_own_row_the_world_and_the_index() -> None:
    n, dim, worlds = 3, 2, 2
    obs = np.arange(worlds * n * dim, dtype=np.float32).reshape(worlds * n, dim)
    out = tt.critic_inputs(obs, n)
    assert out.shape == (worlds * n, dim * (n + 1) + n)
    for row in range(worlds * n):
        w, i = divmod(row, n)
        world = obs[w * n:(w + 1) * n].ravel()
        expected = np.concatenate([obs[row], world, np.eye(n)[i]])
        np.testing.assert_array_equal(out[row], expected)
    # a leading time axis is carried through
    stacked = tt.critic_inputs(np.stack([obs, obs + 100]), n)
    np.testing.assert_array_equal(stacked[1], tt.critic_inputs(obs + 100, n))
    # padded to a fleet of 5: the absent vehicles' observations and indices read zeros
    padded = tt.critic_inputs(obs, n, 5)
    assert padded.shape == (worlds * n, dim * 6 + 5)
    for row in range(worlds * n):
        w, i = divmod(row, n)
        world = np.concatenate([obs[w * n:(w + 1) * n].ravel(), np.zeros(2 * dim)])
        expected = np.concatenate([obs[row], world, np.eye(5)[i]])
        np.testing.assert_array_equal(padded[row], expected)
    # curriculum blocks (start, stop, N): each block's rows padded to the largest N
    big = np.arange(5 * dim, dtype=np.float32).reshape(5, dim) + 1000
    both = tt.global_states(np.concatenate([obs, big]), [(0, 6, 3), (6, 11, 5)])
    np.testing.assert_array_equal(both[:6], padded)
    np.testing.assert_array_equal(both[6:], tt.critic_inputs(big, 5))


@pytest.mark.parametrize("learner", ["mappo", "ippo"])
def test_run_folder_loads_everywhere_like_ppo(learner: str, tmp_path: Path) -> None:
    out = tmp_path / learner
    rc = tt.main(learner, ["--scenario", "line", "--task-version", "v1", "--n-worlds", "4",
                           "--timesteps", "384", "--seed", "5", "--out", str(out), *TINY])
    assert rc == 0
    record = json.loads((out / "config.json").read_text())
    assert (record["learner"], record["trainer"], record["critic"]) == \
        (learner, "torchrl", tt.LEARNERS[learner])
    assert record["versions"]["torchrl"].startswith("0.")
    log = [json.loads(line) for line in (out / "eval_log.jsonl").read_text().splitlines()]
    assert [e["timesteps"] for e in log] == [0, 192, 384]
    assert (out / tt.CRITIC_FILE).is_file() == (learner == "mappo")
    if learner == "mappo":  # a plain state dict: loads without unpickling code
        state = torch.load(out / tt.CRITIC_FILE, weights_only=True)
        assert state["0.weight"].shape == (64, 10 * 4 + 3)  # [own, 3 obs, one-hot 3]
    sc = get_scenario("line")
    for target in (out, out / "model"):
        policy = load_policy(str(target), sc)
        assert isinstance(policy, TrainedPolicy)
        assert policy.task_version == "v1"  # it acts at task v1's period in eval/bench
    best = json.loads((out / "best" / "state.json").read_text())
    assert best["learner"] == learner
    assert best["eval_formation_rms"] == pytest.approx(min(e["formation_rms"] for e in log))
    # the resume of coordpf train ppo refuses it, naming the learner
    from agents.train import main as train_main

    assert train_main(["ppo", "--resume", "--out", str(out)]) == 2


def test_same_seed_same_run(tmp_path: Path) -> None:
    """One seed, two runs: the same evaluations and weights (no global RNG state)."""
    logs, weights = [], []
    for k in range(2):
        out = tmp_path / f"r{k}"
        assert tt.main("mappo", ["--scenario", "line", "--task-version", "v1", "--n-worlds",
                                 "4", "--timesteps", "384", "--seed", "9", "--out", str(out),
                                 *TINY]) == 0
        logs.append((out / "eval_log.jsonl").read_text())
        weights.append(torch.load(out / "model" / "policy.pt", weights_only=True))
        np.random.seed(k)  # noqa: NPY002 - perturbs the global state on purpose: it must not matter
        torch.manual_seed(100 + k)  # nor torch's outside the run
    assert logs[0] == logs[1]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


@pytest.mark.slow
def test_mappo_learns_on_line(tmp_path: Path) -> None:
    """A short MAPPO run on task v1's line lowers the held-out formation error well below
    the untrained policy's (measured: see the docstring of the assertion)."""
    from agents.evaluate import evaluate

    out = tmp_path / "mappo"
    cfg = load_config("line", None, ["progress_bar=false", "tensorboard=false",
                                     "checkpoint_freq=0", "eval.freq=0",
                                     "eval.at_start=false"],
                      algorithm="ppo", timesteps=400_000, seed=1, out=str(out), n_worlds=128,
                      task_version="v1")
    tt.train_marl(cfg, "mappo", command=["test"])
    sc = get_scenario("line")
    trained = evaluate(load_policy(str(out / "model"), sc), sc, episodes=3, seed=2**32 + 7)
    zero = evaluate(load_policy("zero", sc), sc, episodes=3, seed=2**32 + 7)
    law = evaluate(load_policy("lyapunov", sc), sc, episodes=3, seed=2**32 + 7)
    rms = trained.mean["formation_rms"]
    assert rms < 0.5 * zero.mean["formation_rms"], (rms, zero.mean, law.mean)


def test_rollout_marks_truncations_and_bootstraps_from_terminal_states(tmp_path: Path) -> None:
    """Episodes of 8 steps (2 s at 0.25 s), worlds in phase: every slot is truncated at
    t = 7 and 15; the rollout keeps the terminal observations (not the restarted worlds'
    first ones) and the next-state values take them there."""
    from torchrl.objectives import ClipPPOLoss

    from agents.train import build_env

    cfg = load_config("line", None, ["stagger=false",
                                     'curriculum=[{"scenario": "line", "overrides": '
                                     '{"horizon": 2.0}}]'],
                      algorithm="ppo", out=str(tmp_path / "r"), n_worlds=3, task_version="v1")
    env = build_env(cfg)
    env.seed(0)
    _, actor, critic = tt.build_networks(cfg, "mappo", env.observation_space, 3)
    key = ClipPPOLoss(actor, critic).tensor_keys.sample_log_prob
    ro = tt.collect(env, actor, np.asarray(env.reset(), dtype=np.float32), 20, key)
    assert ro.obs.shape == (21, 9, 10) and ro.action.shape == (20, 9, 2)
    assert [t for t, _, _ in ro.truncations] == [7, 15]
    assert all(np.array_equal(rows, np.arange(9)) for _, rows, _ in ro.truncations)
    assert np.flatnonzero(ro.done.all(axis=1)).tolist() == [7, 15]
    assert not ro.done[[t for t in range(20) if t not in (7, 15)]].any()
    assert not ro.terminated.any()
    for t, _, last in ro.truncations:
        assert not np.allclose(last, ro.obs[t + 1])  # terminal, not the restart's first obs
    def value(x: np.ndarray) -> np.ndarray:  # any function of the whole observation
        return x.sum(axis=-1)

    nxt = tt.next_state_values(value(ro.obs), ro, value)
    for t in range(20):
        expected = ro.truncations[[7, 15].index(t)][2] if t in (7, 15) else ro.obs[t + 1]
        np.testing.assert_array_equal(nxt[t], value(expected))
    assert not np.allclose(nxt[7], value(ro.obs[8]))
    # the actor samples in training (TorchRL's default interaction would be the mode, whose
    # log-density is the same on every row: the scale does not depend on the state)
    assert ro.log_prob.std() > 0.1
