"""Contract tests of the native SB3 VecEnv (SB3 2.9 ships no check_vecenv)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

from agents.vec_env import CoordPFVecEnv  # noqa: E402
from coordpf_env.observation import MINIMAL_DIM, OBS_DIM  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

#: short episodes: 10 control steps
SHORT = get_scenario("line", horizon=1.0)
#: a narrow corridor that a turning vehicle leaves within a few seconds
NARROW = get_scenario("line", horizon=6.0, corridor=3.5)


def random_actions(env: CoordPFVecEnv, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (env.num_envs, 2)).astype(np.float32)


def run(env: CoordPFVecEnv, seed: int, steps: int, action_seed: int = 0) -> list:
    env.seed(seed)
    out = [env.reset().copy()]
    rng = np.random.default_rng(action_seed)
    for _ in range(steps):
        obs, rew, done, infos = env.step(random_actions(env, rng))
        term = [i.get("terminal_observation") for i in infos]
        out.append((obs, rew, done, term))
    return out


def same(a: list, b: list) -> bool:
    if not np.array_equal(a[0], b[0]):
        return False
    for (o1, r1, d1, t1), (o2, r2, d2, t2) in zip(a[1:], b[1:], strict=True):
        if not (np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)):
            return False
        if any((x is None) != (y is None) or (x is not None and not np.array_equal(x, y))
               for x, y in zip(t1, t2, strict=True)):
            return False
    return True


# --------------------------------------------------------------------------- spaces, shapes
@pytest.mark.parametrize("minimal", [False, True])
def test_shapes_dtypes_and_spaces(minimal: bool) -> None:
    env = CoordPFVecEnv("line", 4, minimal_obs=minimal)
    n = 4 * 3
    d = MINIMAL_DIM if minimal else OBS_DIM
    assert env.num_envs == n and env.num_worlds == 4
    assert env.observation_space.shape == (d,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    env.seed(0)
    obs = env.reset()
    assert obs.shape == (n, d) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, rew, done, infos = env.step(random_actions(env, rng))
        assert obs.shape == (n, d) and obs.dtype == np.float32
        assert rew.shape == (n,) and rew.dtype == np.float32
        assert done.shape == (n,) and done.dtype == np.bool_
        assert isinstance(infos, list) and len(infos) == n
        assert all(isinstance(i, dict) for i in infos)
        assert all(env.observation_space.contains(o) for o in obs)


def test_slot_layout_is_world_major() -> None:
    env = CoordPFVecEnv("line", 3)
    assert env.get_attr("world") == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert env.get_attr("vehicle") == [0, 1, 2] * 3
    assert env.get_attr("agent", [4]) == ["vehicle_1"]
    env.seed(5)
    obs = env.reset()
    state = env.blocks[0].worlds.state
    # slot k is vehicle k % N of world k // N: its speed entry is that vehicle's speed
    v = obs[:, 4].reshape(3, 3)
    np.testing.assert_array_equal(v, state.q[3].astype(np.float32))


def test_out_of_box_actions_are_clipped_like_the_task() -> None:
    a, b = CoordPFVecEnv("line", 2), CoordPFVecEnv("line", 2)
    for env in (a, b):
        env.seed(3)
        env.reset()
    big = np.full((6, 2), 5.0, dtype=np.float32)
    np.testing.assert_array_equal(a.step(big)[0], b.step(np.ones((6, 2), np.float32))[0])


# --------------------------------------------------------------------------- auto-reset
def test_truncation_autoreset_same_step() -> None:
    env = CoordPFVecEnv(SHORT, 2)
    env.seed(1)
    env.reset()
    rng = np.random.default_rng(0)
    for step in range(1, SHORT.max_steps + 1):
        before = env.blocks[0].worlds.state.copy()
        obs, rew, done, infos = env.step(random_actions(env, rng))
        if step < SHORT.max_steps:
            assert not done.any() and all(i == {} for i in infos)
    assert done.all()
    for k, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term = info["terminal_observation"]
        assert term.shape == (OBS_DIM,) and term.dtype == np.float32
        assert not np.array_equal(term, obs[k])  # obs is the new episode's first observation
    state = env.blocks[0].worlds.state
    assert np.all(state.steps == 0) and np.all(state.t == 0.0)
    assert np.all(before.steps == SHORT.max_steps - 1)
    # the returned observation is the fresh world's
    fresh = env.blocks[0].task.evaluate(state).obs.reshape(-1, OBS_DIM)
    np.testing.assert_array_equal(obs, fresh)
    # next step continues normally
    obs, rew, done, infos = env.step(random_actions(env, rng))
    assert not done.any()


def test_termination_sets_no_truncation_flag_and_ends_only_that_world() -> None:
    env = CoordPFVecEnv(NARROW, 2)
    n = NARROW.n_vehicles
    env.seed(2)
    env.reset()
    act = np.zeros((env.num_envs, 2), dtype=np.float32)
    act[:n] = (1.0, 0.4)  # world 0 turns out of the corridor; world 1 holds still
    for _ in range(NARROW.max_steps):
        obs, rew, done, infos = env.step(act)
        if done.any():
            break
    assert done[:n].all() and not done[n:].any()
    for k in range(n):
        assert infos[k]["TimeLimit.truncated"] is False
    last = np.stack([infos[k]["terminal_observation"] for k in range(n)])
    assert np.max(np.abs(last[:, :2])) > NARROW.corridor  # some vehicle left the corridor
    assert all(i == {} for i in infos[n:])
    assert env.blocks[0].worlds.state.steps[0] == 0 and env.blocks[0].worlds.state.steps[1] > 0


def test_infos_not_shared_after_mutation() -> None:
    env = CoordPFVecEnv("line", 2)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    infos = env.step(random_actions(env, rng))[3]
    infos[0]["mine"] = 1  # a user writes into an empty info
    infos2 = env.step(random_actions(env, rng))[3]
    assert infos2[0] == {} and infos2[0] is not infos[0]


# --------------------------------------------------------------------------- seeding
def test_seeding_determinism_across_instances() -> None:
    a = run(CoordPFVecEnv(NARROW, 3), seed=42, steps=150)
    b = run(CoordPFVecEnv(NARROW, 3), seed=42, steps=150)
    assert any(d.any() for _, _, d, _ in a[1:])  # auto-resets happened in the run
    assert same(a, b)
    c = run(CoordPFVecEnv(NARROW, 3), seed=43, steps=150)
    assert not np.array_equal(a[0], c[0])


def test_seed_convention_and_one_use() -> None:
    env = CoordPFVecEnv("line", 2)
    assert env.seed(10) == [10 + k for k in range(6)]
    first = env.reset()
    assert env._seeds == [None] * 6  # seeds are used once
    second = env.reset()  # unseeded: each world's generator continues
    assert not np.array_equal(first, second)
    env.seed(10)
    np.testing.assert_array_equal(env.reset(), first)
    assert len(env.seed()) == 6  # None: fresh entropy, not numpy's global state
    with pytest.raises(ValueError, match="seed = -1: must be None or an integer >= 0"):
        env.seed(-1)


def test_world_seed_is_its_first_slot_seed() -> None:
    from coordpf_env.task import FleetTask

    env = CoordPFVecEnv("line", 3)
    env.seed(100)
    obs = env.reset()
    for w in range(3):
        _, _, ref = FleetTask(env.scenarios[0], 1).reset(np.random.default_rng(100 + 3 * w))
        np.testing.assert_array_equal(obs[3 * w:3 * w + 3], ref[0])


def test_unseeded_instances_differ() -> None:
    a, b = CoordPFVecEnv("line", 2), CoordPFVecEnv("line", 2)
    assert not np.array_equal(a.reset(), b.reset())


# --------------------------------------------------------------------------- attributes
def test_get_set_attr_env_method_and_is_wrapped() -> None:
    env = CoordPFVecEnv("line", 2)
    assert env.get_attr("render_mode") == [None] * 6
    assert [s.name for s in env.get_attr("scenario", [0, 5])] == ["line", "line"]
    assert env.get_attr("n_vehicles", 2) == [3]
    assert env.has_attr("obs_dim") and not env.has_attr("no_such_attribute")
    with pytest.raises(AttributeError, match="no_such_attribute"):
        env.get_attr("no_such_attribute")
    env.set_attr("difficulty", 0.5, indices=[1, 2])
    assert env.get_attr("difficulty", [1, 2]) == [0.5, 0.5]
    with pytest.raises(AttributeError):
        env.get_attr("difficulty", [0])
    env.set_attr("difficulty", 1.0)
    assert env.get_attr("difficulty") == [1.0] * 6
    with pytest.raises(ValueError, match="cannot be set per slot"):
        env.set_attr("scenario", None)
    with pytest.raises(ValueError, match="slot index"):
        env.get_attr("world", [6])
    env.seed(0)
    obs = env.reset()
    got = env.env_method("evaluate", env.blocks[0].worlds.state, indices=[0])[0].obs
    np.testing.assert_array_equal(got.reshape(-1, OBS_DIM), obs)
    with pytest.raises(ValueError, match="not callable"):
        env.env_method("obs_dim")
    assert env.env_is_wrapped(Monitor) == [False] * 6
    assert env.env_is_wrapped(Monitor, indices=[3]) == [False]


def test_render_rgb_array_per_slot() -> None:
    pytest.importorskip("matplotlib")
    env = CoordPFVecEnv("paper", 2, render_mode="rgb_array")
    env.seed(0)
    env.reset()
    frame = env.env_method("render", indices=2)[0]
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    images = env.get_images()
    assert len(images) == 4 and images[0] is images[1]
    tiled = env.render()
    assert tiled is not None and tiled.dtype == np.uint8
    assert tiled.shape[0] >= frame.shape[0] and tiled.shape[1] >= frame.shape[1]


def test_render_without_mode() -> None:
    env = CoordPFVecEnv("paper", 1)
    env.reset()
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        env.get_images()


# --------------------------------------------------------------------------- wrappers
def test_vecnormalize_round_trip(tmp_path) -> None:
    env = VecNormalize(CoordPFVecEnv(SHORT, 3), gamma=0.99)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    saw_terminal = False
    for _ in range(SHORT.max_steps + 2):
        obs, rew, done, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 2)))
        assert np.all(np.abs(obs) <= env.clip_obs)
        if done.any():
            k = int(np.flatnonzero(done)[0])
            # VecNormalize normalises the terminal observation too
            assert np.all(np.abs(infos[k]["terminal_observation"]) <= env.clip_obs)
            saw_terminal = True
    assert saw_terminal
    path = tmp_path / "vecnormalize.pkl"
    env.save(str(path))
    loaded = VecNormalize.load(str(path), CoordPFVecEnv(SHORT, 3))
    np.testing.assert_array_equal(loaded.obs_rms.mean, env.obs_rms.mean)
    np.testing.assert_array_equal(loaded.obs_rms.var, env.obs_rms.var)
    np.testing.assert_array_equal(loaded.ret_rms.var, env.ret_rms.var)
    raw = env.get_original_obs()
    np.testing.assert_array_equal(loaded.normalize_obs(raw), env.normalize_obs(raw))
    loaded.training = False
    loaded.seed(0)
    assert loaded.reset().shape == (9, OBS_DIM)


def test_vecmonitor_episode_info() -> None:
    env = VecMonitor(CoordPFVecEnv(SHORT, 2))
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    total = np.zeros(env.num_envs)
    for _ in range(SHORT.max_steps):
        obs, rew, done, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 2)))
        total += rew
    assert done.all()
    for k, info in enumerate(infos):
        assert info["episode"]["l"] == SHORT.max_steps
        assert info["episode"]["r"] == pytest.approx(total[k], rel=1e-5)
        assert "terminal_observation" in info


def test_ppo_learns_a_few_steps() -> None:
    from stable_baselines3 import PPO

    env = VecNormalize(VecMonitor(CoordPFVecEnv(SHORT, 2)))
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 16 * env.num_envs)
    assert model.num_timesteps == 2 * 16 * env.num_envs
    assert len(model.ep_info_buffer) > 0  # VecMonitor episodes reached SB3


# --------------------------------------------------------------------------- curriculum
def test_curriculum_stacks_tasks() -> None:
    env = CoordPFVecEnv(scenarios=["paper", "line"], worlds_per_scenario=[2, 3])
    assert env.num_envs == 2 * 2 + 3 * 3 and env.num_worlds == 5
    assert [s.name for s in env.get_attr("scenario", [0, 3, 4, 12])] == \
        ["paper", "paper", "line", "line"]
    assert env.get_attr("world", [4, 7, 12]) == [0, 1, 2]
    lows = [b.task.obs_low for b in env.blocks]
    np.testing.assert_array_equal(env.observation_space.low, np.minimum(*lows))
    env.seed(0)
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, rew, done, infos = env.step(random_actions(env, rng))
    assert obs.shape == (13, OBS_DIM) and all(env.observation_space.contains(o) for o in obs)
    same_count = CoordPFVecEnv(scenarios=["line", "sine"], n_worlds=2)
    assert same_count.num_envs == 2 * 3 + 2 * 2


# --------------------------------------------------------------------------- errors
def test_bad_actions_raise_naming_the_slot() -> None:
    env = CoordPFVecEnv("line", 2)
    env.reset()
    act = np.zeros((6, 2), dtype=np.float32)
    act[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"slot 4 \(vehicle 1 of world 1"):
        env.step(act)
    act[4, 1] = np.inf
    with pytest.raises(ValueError, match="finite"):
        env.step(act)
    with pytest.raises(ValueError, match=r"shape \(num_envs, 2\)"):
        env.step(np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"shape \(num_envs, 2\)"):
        env.step(np.zeros(12))
    with pytest.raises(ValueError, match="numeric"):
        env.step(np.full((6, 2), "a"))


def test_step_order_errors() -> None:
    env = CoordPFVecEnv("line", 1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 2)))
    env.reset()
    with pytest.raises(RuntimeError, match="step_async"):
        env.step_wait()


@pytest.mark.parametrize("kwargs, match", [
    ({"n_worlds": 0}, r"n_worlds = 0: must be an integer in \[1, "),
    ({"n_worlds": 1.5}, r"n_worlds = 1\.5: must be an integer"),
    ({"scenarios": ["line"], "worlds_per_scenario": [True]}, r"worlds_per_scenario\[0\] = True"),
    ({"render_mode": "human"}, "render_mode"),
    ({"worlds_per_scenario": 2}, "worlds_per_scenario = 2: needs scenarios"),
    ({"scenarios": []}, "non-empty list"),
    ({"scenarios": "line"}, "non-empty list"),
    ({"scenarios": ["line", "sine"], "worlds_per_scenario": [1]}, "one entry per scenario"),
    ({"scenario": "no_such_preset"}, "scenario must be one of"),
    ({"minimal_obs": 1}, "minimal_obs = 1: must be True or False"),
])
def test_bad_constructor_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CoordPFVecEnv(**kwargs)


def test_stagger_desynchronises_first_episodes_reproducibly() -> None:
    def first_ends(seed: int) -> tuple[np.ndarray, np.ndarray]:
        env = CoordPFVecEnv(SHORT, 6, stagger=True)
        env.seed(seed)
        obs = env.reset()
        offsets = env.blocks[0].worlds.state.steps.copy()
        assert np.all((offsets >= 0) & (offsets < SHORT.max_steps))
        np.testing.assert_allclose(env.blocks[0].worlds.state.t, offsets * SHORT.dt)
        plain = CoordPFVecEnv(SHORT, 6)
        plain.seed(seed)
        np.testing.assert_array_equal(obs, plain.reset())  # same initial conditions
        end = np.full(6, -1)
        zero = np.zeros((env.num_envs, 2), dtype=np.float32)
        for step in range(1, SHORT.max_steps + 1):
            done = env.step(zero)[2].reshape(6, -1)[:, 0]
            end[(end < 0) & done] = step
        return offsets, end

    offsets, end = first_ends(4)
    np.testing.assert_array_equal(end, SHORT.max_steps - offsets)  # truncated that much earlier
    assert len(set(end.tolist())) > 1
    again, _ = first_ends(4)
    np.testing.assert_array_equal(offsets, again)
    with pytest.raises(ValueError, match="stagger = 1: must be True or False"):
        CoordPFVecEnv(SHORT, 1, stagger=1)
