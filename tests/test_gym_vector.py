"""Gymnasium vector envs: API, next-step autoreset, equivalence with SyncVectorEnv."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from baselines.envs import SINGLE_VEHICLE_ID, single_vehicle_env, single_vehicle_vector_env
from baselines.envs import register_envs as register_single_vehicle
from coordpf_env.gym_env import FleetEnv
from coordpf_env.registration import FLEET_ID, NEWER_VERSION_NOTICE, register_envs
from coordpf_env.scenario import SCENARIOS, get_scenario
from coordpf_env.vector import FleetVectorEnv, SingleVehicleVectorEnv

NARROW = get_scenario("line", horizon=4.0, corridor=3.5)
#: the same under every operating condition (S8): draws and infos must match too
HARSH = dataclasses.replace(NARROW, conditions=SCENARIOS["paper_harsh"].conditions)
W = 3


def assert_same(a, b, path: str = "") -> None:
    """Equal structure, dtypes, shapes and values (bit for bit)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, set(a) ^ set(b))
        for k in a:
            assert_same(a[k], b[k], f"{path}/{k}")
        return
    x, y = np.asarray(a), np.asarray(b)
    assert x.dtype == y.dtype and x.shape == y.shape, (path, x.dtype, y.dtype, x.shape, y.shape)
    np.testing.assert_array_equal(x, y, err_msg=path)


CASES = {
    "fleet": (lambda sc, **kw: FleetEnv(sc, **kw), lambda sc, **kw: FleetVectorEnv(W, sc, **kw),
              2 * NARROW.n_vehicles),
    "single": (lambda sc, **kw: single_vehicle_env(sc, vehicle=1, **kw),
               lambda sc, **kw: single_vehicle_vector_env(W, sc, vehicle=1, **kw), 2),
}


@pytest.mark.parametrize(("detail", "sc"), [(False, NARROW), (True, NARROW), (False, HARSH)],
                         ids=["ideal", "ideal-detail", "harsh"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_sync_vector_env_of_single_envs(case: str, detail: bool, sc) -> None:
    """Spaces, observations, rewards, flags and infos (keys, masks, dtypes) bit for bit."""
    make_single, make_vec, adim = CASES[case]
    ref = gym.vector.SyncVectorEnv([lambda: make_single(sc, info_detail=detail)
                                    for _ in range(W)],
                                   autoreset_mode=AutoresetMode.NEXT_STEP)
    vec = make_vec(sc, info_detail=detail)
    assert vec.single_observation_space == ref.single_observation_space
    assert vec.single_action_space == ref.single_action_space
    assert vec.observation_space == ref.observation_space
    assert vec.action_space == ref.action_space
    for x, y in zip(ref.reset(seed=5), vec.reset(seed=5), strict=True):
        assert_same(x, y)
    rng = np.random.default_rng(1)
    ends = {"term": 0, "trunc": 0}
    for _ in range(4 * sc.max_steps):
        act = rng.uniform(-1.2, 1.2, (W, adim)).astype(np.float32)
        act[0, :2] = (1.0, 0.4)  # sub-env 0 leaves the corridor
        expected, got = ref.step(act), vec.step(act)
        for x, y in zip(expected, got, strict=True):
            assert_same(x, y)
        ends["term"] += int(expected[2].sum())
        ends["trunc"] += int(expected[3].sum())
        assert vec.observation_space.contains(got[0])
    assert ends["term"] > 0 and ends["trunc"] > 0


def test_next_step_autoreset() -> None:
    sc = get_scenario("line", horizon=0.5)  # 5 steps
    vec = FleetVectorEnv(2, sc)
    assert vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    vec.reset(seed=0)
    act = np.zeros((2, 6), dtype=np.float32)
    for _ in range(sc.max_steps):
        obs, rew, term, trunc, info = vec.step(act)
    assert trunc.all() and not term.any()
    last = obs.copy()
    act[:] = np.nan  # ignored: both sub-envs restart on this step
    obs, rew, term, trunc, info = vec.step(act)
    np.testing.assert_array_equal(rew, [0.0, 0.0])
    assert not term.any() and not trunc.any()
    assert not np.array_equal(obs, last)
    # a restarting sub-env reports its reset infos: the same keys, zero terms and counts
    assert info["_reward_cross_track"].all() and info["_clipped_actions"].all()
    np.testing.assert_array_equal(info["reward_cross_track"], [0.0, 0.0])
    np.testing.assert_array_equal(info["agent_rewards"], np.zeros((2, 3)))
    assert np.all(vec.worlds.state.steps == 0)
    keys = set(info)
    obs, rew, term, trunc, info = vec.step(np.zeros((2, 6), dtype=np.float32))
    assert np.all(vec.worlds.state.steps == 1) and np.all(rew < 0) and set(info) == keys
    assert np.all(info["reward_cross_track"] < 0) and info["_reward_cross_track"].all()


def test_dtypes_and_spaces() -> None:
    vec = single_vehicle_vector_env(4, "sine", minimal_obs=True)
    obs, info = vec.reset(seed=1)
    assert obs.shape == (4, 4) and obs.dtype == np.float32
    assert vec.observation_space.contains(obs)
    obs, rew, term, trunc, info = vec.step(vec.action_space.sample())
    assert rew.dtype == np.float64 and term.dtype == np.bool_ and trunc.dtype == np.bool_
    assert vec.observation_space.contains(obs)
    assert {"reward_cross_track", "_reward_cross_track"} <= set(info)
    assert "reward_terms" not in info
    assert info["reward_effort"].shape == (4,) and info["reward_effort"].dtype == np.float64


def test_seeding() -> None:
    a, b = FleetVectorEnv(3, "line"), FleetVectorEnv(3, "line")
    np.testing.assert_array_equal(a.reset(seed=9)[0], b.reset(seed=[9, 10, 11])[0])
    single = FleetEnv("line")
    np.testing.assert_array_equal(a.reset(seed=9)[0][2], single.reset(seed=11)[0])
    assert not np.array_equal(a.reset()[0], a.reset()[0])  # unseeded resets move on
    with pytest.raises(ValueError, match="list of num_envs = 3 seeds"):
        a.reset(seed=[1, 2])
    with pytest.raises(ValueError, match=r"seed\[1\] = -2: must be None or an integer >= 0"):
        a.reset(seed=[1, -2, 3])


def test_make_vec_uses_the_vector_entry_point() -> None:
    register_envs()
    register_single_vehicle()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NEWER_VERSION_NOTICE)
        fleet = gym.make_vec(FLEET_ID, num_envs=2, scenario="sine")
        single = gym.make_vec(SINGLE_VEHICLE_ID, num_envs=3, scenario="line", vehicle=2)
    assert isinstance(fleet.unwrapped, FleetVectorEnv) and fleet.num_envs == 2
    assert isinstance(single.unwrapped, SingleVehicleVectorEnv) and single.unwrapped.vehicle == 2
    obs, _ = fleet.reset(seed=0)
    assert obs.shape == (2, 2 * 10)
    fleet.close()
    single.close()


def test_gymnasium_vector_wrappers_accept_it() -> None:
    vec = gym.wrappers.vector.NormalizeObservation(
        gym.wrappers.vector.RecordEpisodeStatistics(FleetVectorEnv(2, get_scenario(
            "line", horizon=0.5))))
    vec.reset(seed=0)
    for _ in range(6):
        _, _, term, trunc, info = vec.step(np.zeros((2, 6), dtype=np.float32))
        if (term | trunc).any():
            assert info["_episode"].all() and np.all(info["episode"]["l"] == 5)


def test_render_rgb_array() -> None:
    pytest.importorskip("matplotlib")
    vec = FleetVectorEnv(2, "paper", render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and all(f.dtype == np.uint8 and f.shape[2] == 3 for f in frames)
    quiet = FleetVectorEnv(1, "paper")
    quiet.reset()
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None


def test_bad_arguments_and_actions() -> None:
    with pytest.raises(ValueError, match=r"num_envs = 0: must be an integer in \[1, "):
        FleetVectorEnv(0)
    with pytest.raises(ValueError, match="render_mode"):
        FleetVectorEnv(1, render_mode="human")
    with pytest.raises(ValueError, match=r"vehicle = 2: must be an integer in \[0, 1\]"):
        single_vehicle_vector_env(1, "paper", vehicle=2)
    with pytest.raises(ValueError, match="minimal_obs = 'yes': must be True or False"):
        FleetVectorEnv(1, minimal_obs="yes")
    with pytest.raises(ValueError, match="max_episode_steps = 0: must be an integer"):
        FleetVectorEnv(1, max_episode_steps=0)
    with pytest.raises(ValueError, match="unknown Scenario field"):
        FleetVectorEnv(1, speed=3.0)
    with pytest.raises(ValueError, match="others must be a policy"):
        single_vehicle_vector_env(1, others=object())
    vec = FleetVectorEnv(2, "paper")
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(np.zeros((2, 4)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(num_envs, N \* 2\)"):
        vec.step(np.zeros((2, 2)))
    bad = np.zeros((2, 4))
    bad[1, 3] = np.inf
    with pytest.raises(ValueError, match=r"sub-env 1 \(vehicle_1\) must be finite"):
        vec.step(bad)
    single = single_vehicle_vector_env(2, "paper")
    single.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(num_envs, 2\)"):
        single.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"sub-env 0 \(vehicle_0\) must be finite"):
        single.step(np.array([[np.nan, 0.0], [0.0, 0.0]]))


def test_max_episode_steps_sets_the_horizon() -> None:
    vec = FleetVectorEnv(1, "line", max_episode_steps=7)
    assert vec.scenario.max_steps == 7


def test_no_torch_or_sb3_import() -> None:
    code = ("import sys, coordpf_env.vector; "
            "bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
