"""Task v1 in the env (coordpf_env.reward_v1, the ``*-v1`` ids): the reward against its
formulas written out here, the potential's telescoping, the potential across restarts,
the ids, the checkers, v0 untouched, and the errors."""

from __future__ import annotations

import dataclasses
import math

import gymnasium
import numpy as np
import pytest

import baselines  # noqa: F401  (registers SingleVehicle-v0/-v1)
from baselines import lyapunov_policy
from coordpf_env import parallel_env, rollout
from coordpf_env.reward_v1 import CONTROL_PERIOD, TERMS_V1, RewardV1, as_task_v1, task_v1
from coordpf_env.scenario import config_hash, get_scenario
from coordpf_env.task import POTENTIAL, FleetTask

#: (term, weight attribute, error, scale), written out (reward v0's scales)
TERMS = (("cross_track", "y_e", 2.0), ("heading", "psi_e", 0.5), ("along_track", "s_e", 2.0),
         ("coordination", "delta_s", 2.0), ("speed", None, 0.5))


def _true(task: FleetTask, frame, name: str) -> np.ndarray:
    i = task.core.obs_names.index(name)
    return np.clip(getattr(frame.obs, name), task.core.obs_low[i], task.core.obs_high[i])


def _z(task: FleetTask, frame) -> list[tuple[float, np.ndarray]]:
    w = task.scenario.reward
    out = []
    for term, name, scale in TERMS:
        x = (_true(task, frame, "v") - _true(task, frame, "v_d") if name is None
             else _true(task, frame, name))
        out.append((getattr(w, term), x / scale))
    return out


def _rho(z: np.ndarray) -> np.ndarray:
    return np.minimum(np.sqrt(1.0 + z * z) - 1.0, 3.0) / 3.0


def _phi(task: FleetTask, frame, progress: float) -> np.ndarray:
    return -progress * sum(w * _rho(z) for w, z in _z(task, frame))


def _cost(task: FleetTask, frame, action: np.ndarray, precision: float, eps: float) -> np.ndarray:
    cost = sum(w * (_rho(z) + precision * np.log(1.0 + np.abs(z) / eps))
               for w, z in _z(task, frame))
    u = np.clip(action, -1.0, 1.0)
    return cost + task.scenario.reward.effort * 0.5 * (u[..., 0] ** 2 + u[..., 1] ** 2)


def test_v1_poses_the_period_and_keeps_the_integration_step() -> None:
    paper, line = task_v1(get_scenario("paper")), task_v1(get_scenario("line"))
    assert (paper.dt, paper.substeps) == (CONTROL_PERIOD, 5)  # 0.05 s steps kept
    assert (line.dt, line.substeps) == (CONTROL_PERIOD, 3)  # 0.1 s -> 0.0833 s
    assert paper.reward.speed == 1.0 and paper.reward.cross_track == 1.0
    assert paper.reward_v1 == RewardV1()
    slow = task_v1(get_scenario("line", dt=0.5))
    assert (slow.dt, slow.substeps) == (0.5, 1)  # a longer period and its step are kept


def test_reward_against_the_written_out_formula() -> None:
    sc = task_v1(get_scenario("fleet5"))
    task = FleetTask(sc, 4)
    rng = np.random.default_rng(7)
    state, frame, _ = task.reset(rng)
    for _ in range(6):
        action = rng.uniform(-1.4, 1.4, size=(4, sc.n_vehicles, 2))
        res = task.step(state, action)
        want = (-sc.dt * _cost(task, res.frame, action, 0.2, 0.05)
                + 0.99 * _phi(task, res.frame, 5.0) - _phi(task, frame, 5.0))
        assert not res.terminated.any()
        np.testing.assert_allclose(res.reward, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sum(res.terms.values()), res.reward, rtol=1e-12, atol=1e-12)
        assert tuple(res.terms) == TERMS_V1
        state, frame = res.state, res.frame


def test_termination_charge_and_team_share() -> None:
    spec = RewardV1(team=0.5, progress=0.0)
    sc = task_v1(get_scenario("line", corridor=4.0), spec)
    task = FleetTask(sc, 1)
    state, frame, _ = task.reset(np.random.default_rng(0))
    action = np.tile([1.0, 1.0], (1, sc.n_vehicles, 1))  # full turn: leaves the corridor
    for _ in range(400):
        res = task.step(state, action)
        if res.terminated.any():
            break
        state = res.state
    assert res.terminated[0]
    own = _cost(task, res.frame, action, 0.2, 0.05)
    shared = 0.5 * own + 0.5 * own.mean(axis=1, keepdims=True)
    charge = sc.dt * shared / (1.0 - 0.99)
    np.testing.assert_allclose(res.terms["termination"], -charge, rtol=1e-12)
    np.testing.assert_allclose(res.reward, -sc.dt * shared - charge, rtol=1e-12)


def test_shaping_telescopes_over_an_episode() -> None:
    """sum_t gamma^t (gamma Phi_{t+1} - Phi_t) = gamma^T Phi_T - Phi_0 (potential-based)."""
    sc = task_v1(get_scenario("paper", horizon=10.0))
    task = FleetTask(sc, 1)
    state, frame, obs = task.reset(np.random.default_rng(3))
    phi0 = _phi(task, frame, 5.0)
    policy = lyapunov_policy(sc)
    total, t = np.zeros((1, sc.n_vehicles)), 0
    for t in range(sc.max_steps):
        res = task.step(state, np.asarray(policy.predict(obs[0])[0])[None])
        total += 0.99 ** t * res.terms["progress"]
        state, frame, obs = res.state, res.frame, res.obs
    np.testing.assert_allclose(total, 0.99 ** (t + 1) * _phi(task, frame, 5.0) - phi0,
                               rtol=1e-9, atol=1e-9)


def test_restarted_worlds_shape_from_their_new_start() -> None:
    """A vector env's restarted sub-env: its next progress term starts from the new
    episode's potential, not from the last one's."""
    env = gymnasium.make_vec("coordpf/Fleet-v1", num_envs=2, scenario="line",
                             max_episode_steps=3, vectorization_mode="vector_entry_point")
    env.reset(seed=[1, 2])
    task = env.unwrapped.task
    rng = np.random.default_rng(0)
    for step in range(8):
        before = env.unwrapped.frame
        action = rng.uniform(-1, 1, size=env.action_space.shape)
        _, _, term, trunc, info = env.step(action)
        after = env.unwrapped.frame
        if step in (3, 7):  # the sub-envs restart at this step: reported terms are zero
            continue
        want = 0.99 * _phi(task, after, 5.0) - _phi(task, before, 5.0)
        np.testing.assert_allclose(info["reward_progress"], want.mean(axis=1), atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "fleet5", "paper_lossy", "paper_auv", "chain5_lossy"])
def test_v1_ids_pass_the_checkers(name: str) -> None:
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test

    from coordpf_env.registration import PETTINGZOO_REGISTRY

    if PETTINGZOO_REGISTRY:
        import pettingzoo

        env = pettingzoo.make("parallel", "coordpf/CoordPF-v1", scenario=name, max_cycles=40)
    else:
        env = parallel_env(name, version="v1", max_cycles=40)
    assert env.scenario.dt == max(get_scenario(name).dt, CONTROL_PERIOD)
    assert env.scenario.reward_v1 is not None
    parallel_api_test(env, num_cycles=40)
    fleet = gymnasium.make("coordpf/Fleet-v1", scenario=name, max_episode_steps=40)
    check_env(fleet.unwrapped, skip_render_check=True)
    assert "reward_progress" in fleet.reset(seed=0)[1]
    single = gymnasium.make("coordpf/SingleVehicle-v1", scenario=name, max_episode_steps=40)
    check_env(single.unwrapped, skip_render_check=True)


def test_law_converges_at_the_v1_period() -> None:
    env = parallel_env("paper", version="v1")
    m = rollout(env, lyapunov_policy(env), seed=0).metrics
    assert env.scenario.dt == 0.25
    assert m["formation_final"] < 1e-5 and m["success"] == 1.0


def test_v0_is_untouched() -> None:
    env = parallel_env("paper")
    assert env.scenario.reward_v1 is None and env.scenario.dt == 0.05
    assert config_hash(get_scenario("paper")) == "b0d86bf22fdd"
    assert "reward_progress" not in env.reset(seed=0)[1]["vehicle_0"]
    assert config_hash(task_v1(get_scenario("paper"))) != "b0d86bf22fdd"


def test_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"version = 'v2'.*\['v0', 'v1'\]"):
        parallel_env("paper", version="v2")
    with pytest.raises(ValueError, match=r"RewardV1.kernel"):
        RewardV1(kernel="cubic")
    with pytest.raises(ValueError, match=r"RewardV1.gamma"):
        RewardV1(gamma=1.0)
    with pytest.raises(ValueError, match=r"RewardV1.termination"):
        RewardV1(termination=-1.0)
    with pytest.raises(ValueError, match=r"reward_v1 must be an object with keys"):
        RewardV1.from_dict({"kernal": "capped"})
    assert RewardV1.from_dict({"termination": 10.0}).termination == 10.0
    assert dataclasses.replace(RewardV1(), eps=0.1).eps == 0.1
    assert math.isclose(RewardV1().gamma, 0.99)


def test_far_states_cost_their_clipped_errors() -> None:
    """A vehicle far outside every bound: the cost is that of its errors clipped to the
    observation bounds (finite, the formula's), and the world terminates."""
    sc = task_v1(get_scenario("line"))
    task = FleetTask(sc, 1)
    state, frame, _ = task.reset(np.random.default_rng(0))
    state.q[0, 0, 1] += 1e5  # vehicle 1's x, 100 km away
    state.q[1, 0, 1] -= 1e5
    del state.aux[POTENTIAL]  # edited by hand: the step takes Phi from the state itself
    frame = task.core.frame(state)
    action = np.zeros((1, sc.n_vehicles, 2))
    res = task.step(state, action)
    assert res.terminated[0]
    cost = _cost(task, res.frame, action, 0.2, 0.05)
    want = (-sc.dt * cost - sc.dt * cost / 0.01
            + 0.99 * _phi(task, res.frame, 5.0) - _phi(task, frame, 5.0))
    assert np.isfinite(res.reward).all()
    np.testing.assert_allclose(res.reward, want, rtol=1e-12)


def test_as_task_v1_poses_once() -> None:
    """A v0 scenario is posed as task v1; one already posed (its own reward_v1, e.g. a
    custom precision) is kept as it is, not re-posed with the defaults."""
    paper = get_scenario("paper")
    assert as_task_v1(paper) == task_v1(paper)
    custom = task_v1(paper, RewardV1(precision=0.5))
    assert as_task_v1(custom) is custom
    assert as_task_v1(custom).reward_v1 == RewardV1(precision=0.5)
