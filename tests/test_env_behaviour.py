"""What the ParallelEnv does: determinism, the reference controller through it, the soak,
clipping, episode end, global state and rendering."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from baselines.lyapunov import LyapunovController, lyapunov_policy
from coordpf_env.core import V, X, Y
from coordpf_env.env import CoordPFParallelEnv, parallel_env
from coordpf_env.metrics import CONVERGED_DELTA_S, CONVERGED_PSI_E, CONVERGED_Y_E
from coordpf_env.render import make_snapshot, render_frame
from coordpf_env.rollout import rollout
from coordpf_env.scenario import SCENARIOS, FixedStart
from coordpf_env.task import FleetTask

PRESETS = sorted(SCENARIOS)


def _random_actions(env: CoordPFParallelEnv, rng: np.random.Generator,
                    scale: float = 1.0) -> dict[str, np.ndarray]:
    return {a: rng.uniform(-scale, scale, 2).astype(np.float32) for a in env.agents}


# --------------------------------------------------------------------------- determinism
def _episode(name: str, seed: int, action_seed: int) -> list:
    env = parallel_env(name, horizon=25.0)
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    record = [(obs, infos, env.state())]
    while env.agents:
        out = env.step(_random_actions(env, rng, 1.2))
        record.append((*out, env.state()))
    return record


def _same(a: object, b: object) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("name", ["line", "fleet5", "waypoints"])
def test_two_seeded_full_episodes_identical(name: str) -> None:
    """Bit for bit over the whole episode (parallel_seed_test checks only one step)."""
    one, two = _episode(name, 11, 3), _episode(name, 11, 3)
    assert len(one) == 251  # reset + 250 steps to truncation
    assert _same(one, two)
    other = _episode(name, 12, 3)  # a different seed draws a different start
    assert not np.array_equal(one[0][2], other[0][2])


def test_reset_without_seed_keeps_the_generator() -> None:
    a, b = parallel_env("circle"), parallel_env("circle")
    first_a, _ = a.reset(seed=5)
    second_a, _ = a.reset()
    b.reset(seed=5)
    second_b, _ = b.reset()
    assert _same(second_a, second_b)
    assert not np.array_equal(first_a["vehicle_0"], second_a["vehicle_0"])


# --------------------------------------------------------------------------- reference controller
@pytest.mark.parametrize("name", [p for p in PRESETS if SCENARIOS[p].conditions is None
                                  or SCENARIOS[p].conditions.current is None])
def test_reference_controller_through_env(name: str) -> None:
    """Converges on every preset without a current (S7 thresholds; sensing noise, lag and
    the lossy link included), through the env's own rollout. (A current leaves the law
    with a steady offset, S8a: tests/test_conditions.py.)"""
    env = parallel_env(name)
    result = rollout(env, lyapunov_policy(env), seed=0)
    m, traj = result.metrics, result.trajectory
    assert traj.truncated and not traj.terminated
    assert m["success"] == 1.0 and math.isfinite(m["convergence_time"])
    assert np.all(np.abs(traj.y_e[-1]) < CONVERGED_Y_E)
    assert np.all(np.abs(traj.psi_e[-1]) < CONVERGED_PSI_E)
    assert np.all(np.abs(traj.delta_s[-1]) < CONVERGED_DELTA_S)
    assert m["formation_final"] < 0.1


def test_env_step_is_the_episode_loop() -> None:
    """Stepping the ParallelEnv by hand (dict in, dict out) gives the trajectory that the
    one episode loop records for it: the env is a thin view of the task."""
    env = parallel_env("fleet5", max_cycles=60)
    policy = lyapunov_policy(env)
    ref = rollout(env, policy, seed=4).trajectory
    obs, _ = env.reset(seed=4)
    xs = [env.sim_state.q[X, 0].copy()]
    rewards = []
    while env.agents:
        act, _ = policy.predict(np.stack([obs[a] for a in env.agents]))
        obs, rew, *_ = env.step({a: act[i] for i, a in enumerate(env.agents)})
        xs.append(env.sim_state.q[X, 0].copy())
        rewards.append([rew[a] for a in env.possible_agents])
    assert np.array_equal(np.array(xs), ref.x)
    assert np.array_equal(np.array(rewards), ref.reward)


def test_rollout_records_the_env_episode() -> None:
    env = parallel_env("sine", max_cycles=40)
    result = rollout(env, lyapunov_policy("sine"), seed=2)
    traj = result.trajectory
    assert traj.x.shape == (41, 2) and traj.accel.shape == (40, 2)
    assert traj.truncated
    assert result.metrics["return"] == pytest.approx(float(np.sum(traj.reward)))


# --------------------------------------------------------------------------- soak
@pytest.mark.slow
def test_vectorised_soak_100k_steps() -> None:
    """102,400 random-action world-steps over every preset (FleetTask with 16 worlds,
    auto-reset): observations finite and inside the env's box, rewards bounded."""
    steps = 0
    for name in PRESETS:
        sc = SCENARIOS[name]
        task = FleetTask(sc, 16)
        env_space = parallel_env(name).observation_space("vehicle_0")
        assert np.array_equal(task.obs_low, env_space.low)
        assert np.array_equal(task.obs_high, env_space.high)
        rng = np.random.default_rng(1)
        state, _, obs = task.reset(rng)
        bias = rng.uniform(-1.0, 1.0, (16, sc.n_vehicles, 2))  # persistent, drifts far
        worst = -sum(dataclasses.astuple(sc.reward))
        xy_low, xy_high = task.core.position_bounds()
        for _ in range(800):
            res = task.step(state, bias + rng.normal(0.0, 0.6, bias.shape))
            obs = res.obs
            for k in (X, Y):  # the raw positions, not the state() clipped to the bounds
                assert np.all(res.state.q[k] >= xy_low[k]) and np.all(res.state.q[k] <= xy_high[k])
            v_lo, v_hi = task.core.surge_range  # the raw speed (S9: the model's bounds)
            assert np.all(res.state.q[V] >= v_lo) and np.all(res.state.q[V] <= v_hi)
            assert obs.dtype == np.float32
            assert np.all(np.isfinite(obs))
            assert np.all(obs >= task.obs_low) and np.all(obs <= task.obs_high)
            ordinary = ~res.terminated  # a termination adds -sum(w) * steps left
            assert np.all(res.reward[ordinary] <= 0.0)
            assert np.all(res.reward[ordinary] >= worst - 1e-9)
            left = (sc.max_steps - res.state.steps)[:, None]
            expected = np.where(res.terminated[:, None], worst * left, 0.0)
            np.testing.assert_allclose(res.terms["termination"], np.broadcast_to(
                expected, res.reward.shape), rtol=1e-12)
            done = res.terminated | res.truncated
            state = res.state
            task.core.reset_worlds(state, done, rng)
            bias[done] = rng.uniform(-1.0, 1.0, bias[done].shape)
            steps += 16
    assert steps >= 100_000


def test_env_level_soak() -> None:
    """Random actions (some outside the box) through the env: obs and state in their spaces."""
    rng = np.random.default_rng(7)
    for name in PRESETS:
        env = parallel_env(name, max_cycles=100)
        env.reset(seed=int(rng.integers(1 << 30)))
        for _ in range(250):
            if not env.agents:
                env.reset()
            obs, rew, *_ = env.step(_random_actions(env, rng, 1.5))
            for a, o in obs.items():
                assert o in env.observation_space(a), (name, a, o)
                assert math.isfinite(rew[a])
            assert env.state() in env.state_space


# --------------------------------------------------------------------------- step details
def test_clipping_counted_and_applied() -> None:
    env, twin = parallel_env("line"), parallel_env("line")
    env.reset(seed=0)
    twin.reset(seed=0)
    acts = {"vehicle_0": np.array([1.5, -2.0]), "vehicle_1": np.array([0.5, 1.0]),
            "vehicle_2": np.array([-1.0001, 0.0])}
    clipped = {a: np.clip(v, -1.0, 1.0) for a, v in acts.items()}
    obs, _, _, _, infos = env.step(acts)
    obs_twin, _, _, _, infos_twin = twin.step(clipped)
    assert [infos[a]["clipped_actions"] for a in env.possible_agents] == [2, 0, 1]
    assert [infos_twin[a]["clipped_actions"] for a in env.possible_agents] == [0, 0, 0]
    assert _same(obs, obs_twin)  # the clipped action is what was applied
    _, _, _, _, infos = env.step(acts)
    assert [infos[a]["clipped_actions_total"] for a in env.possible_agents] == [4, 0, 2]
    _, infos = env.reset()
    assert all(i["clipped_actions_total"] == 0 for i in infos.values())


def test_reward_terms_and_infos() -> None:
    env = parallel_env("fleet5")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    weights = dataclasses.astuple(env.scenario.reward)
    for _ in range(20):
        _, rewards, _, _, infos = env.step(_random_actions(env, rng))
        for i, a in enumerate(env.possible_agents):
            terms = {t: infos[a][f"reward_{t}"] for t in REWARD_TERMS}
            assert "reward_terms" not in infos[a]  # nested detail is opt-in (info_detail)
            assert sum(terms.values()) == pytest.approx(rewards[a], abs=1e-12)
            assert -sum(weights) <= rewards[a] <= 0.0
            assert terms["termination"] == 0.0
            assert infos[a]["delta_s"] == env.frame.obs.delta_s[0, i]
            err = env.frame.formation_error[0, i]
            assert infos[a]["formation_error"] == err
    assert infos["vehicle_0"]["delta_s"] == 0.0


REWARD_TERMS = ("cross_track", "heading", "along_track", "coordination", "speed", "effort",
                "termination")
FLAT_KEYS = {"delta_s", "formation_error", "clipped_actions", "clipped_actions_total",
             *(f"reward_{t}" for t in REWARD_TERMS)}


def _flat_numbers(infos: dict) -> dict[str, dict[str, type]]:
    """Per agent: key -> Python type, asserting every value is a plain int or float."""
    out = {}
    for agent, info in infos.items():
        for key, value in info.items():
            assert type(value) in (int, float), (agent, key, value)
        out[agent] = {key: type(value) for key, value in info.items()}
    return out


def test_infos_same_flat_keys_at_reset_and_every_step() -> None:
    """Reset and every step (a termination included) report the same keys and value types."""
    env = parallel_env("line", corridor=3.5, max_cycles=400)
    _, infos = env.reset(seed=2)
    at_reset = _flat_numbers(infos)
    assert set(at_reset) == set(env.possible_agents)
    assert all(set(keys) == FLAT_KEYS for keys in at_reset.values())
    assert all(infos[a][k] == 0 for a in env.possible_agents for k in FLAT_KEYS
               if k.startswith(("reward_", "clipped_")))
    rng = np.random.default_rng(4)
    term = False
    while env.agents:
        _, rewards, terms, _, infos = env.step(_random_actions(env, rng))
        assert _flat_numbers(infos) == at_reset
        term = all(terms.values())
    assert term  # the narrow corridor ended it: the terminal step has the same keys
    assert all(infos[a]["reward_termination"] < 0 for a in env.possible_agents)
    assert sum(infos["vehicle_1"][f"reward_{t}"] for t in REWARD_TERMS) == pytest.approx(
        rewards["vehicle_1"], abs=1e-9)


def test_info_detail_adds_the_nested_reward_terms() -> None:
    env, plain = parallel_env("sine", info_detail=True), parallel_env("sine")
    _, infos = env.reset(seed=1)
    plain.reset(seed=1)
    assert infos["vehicle_0"]["reward_terms"] == dict.fromkeys(REWARD_TERMS, 0.0)
    acts = {a: np.array([0.3, -0.2]) for a in env.agents}
    _, _, _, _, infos = env.step(acts)
    _, _, _, _, flat = plain.step(acts)
    for a in env.possible_agents:
        nested = infos[a].pop("reward_terms")
        assert nested == {t: flat[a][f"reward_{t}"] for t in REWARD_TERMS}
        assert infos[a] == flat[a]
    with pytest.raises(ValueError, match="info_detail = .yes.: must be True or False"):
        parallel_env("sine", info_detail="yes")


def test_termination_all_agents_together() -> None:
    start = FixedStart(positions=((0.0, 0.0), (0.0, 5.0), (0.0, -5.0)),
                       headings=(math.pi / 2,) * 3, speeds=(1.0,) * 3)
    env = parallel_env("line", start=start, corridor=4.0)
    env.reset(seed=0)
    push = {a: np.array([1.0, 0.0], dtype=np.float32) for a in env.agents}
    steps = 0
    while env.agents and steps < 100:
        _, _, term, trunc, _ = env.step(push)
        steps += 1
    assert steps < 100  # left the 4 m corridor long before the horizon
    assert all(term.values()) and len(term) == 3
    assert not any(trunc.values())
    assert env.agents == []


def test_truncation_at_horizon() -> None:
    env = parallel_env("paper", max_cycles=5)
    env.reset()
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    for k in range(5):
        _, _, term, trunc, _ = env.step(zero)
        assert not any(term.values())
        assert all(trunc.values()) == (k == 4)
    assert env.agents == []


def test_global_state() -> None:
    env = parallel_env("racetrack")
    env.reset(seed=4)
    obs, *_ = env.step({a: np.array([0.3, -0.2], dtype=np.float32) for a in env.agents})
    s = env.state()
    n, d = env.task.n_vehicles, env.task.obs_dim
    assert s.dtype == np.float32 and s.shape == env.state_space.shape
    assert s in env.state_space
    assert np.array_equal(s[: n * d], np.concatenate([obs[a] for a in env.possible_agents]))
    q = env.sim_state.q[:, 0].copy()
    q[2] = np.angle(np.exp(1j * q[2]))  # psi wrapped to (-pi, pi]
    assert np.array_equal(s[n * d:], q[:4].ravel().astype(np.float32))
    env.sim_state.q[2, 0] += np.array([4 * math.pi, -6 * math.pi, 3 * math.pi])  # more turns
    psi = env.state()[n * d + 2 * n: n * d + 3 * n]
    np.testing.assert_allclose(psi, np.angle(np.exp(1j * env.sim_state.q[2, 0])), atol=1e-5)
    assert np.all(np.abs(psi) <= np.float32(np.pi))


def test_state_bounds_finite_tight_and_hold_under_extreme_drives() -> None:
    """x, y bounds: closed path -> path extent + corridor; open path -> start + drive."""
    paper = parallel_env("paper")  # ccw circle r = 50 m about 0, corridor 40 m
    outer = 50.0 - min(paper.scenario.offsets)  # own path radius 50 - d (left normal inward)
    assert paper.scenario.corridor == 40.0 and paper.scenario.path.radius == 50.0
    n, d = paper.task.n_vehicles, paper.task.obs_dim
    low, high = paper.state_space.low[n * d:], paper.state_space.high[n * d:]
    assert np.all(np.isfinite(low)) and np.all(np.isfinite(high))
    np.testing.assert_allclose(high[: 2 * n], outer + 40 * math.sqrt(2), atol=0.2)
    np.testing.assert_allclose(low[: 2 * n], -outer - 40 * math.sqrt(2), atol=0.2)
    np.testing.assert_array_equal(high[2 * n:], [np.float32(np.pi)] * n + [2.0] * n)
    # line along +x: start |x| <= 2 (along) + 3 (cross), then 80 s at <= 2 m/s (+ a RK4 stage)
    line = parallel_env("line")
    n, d = line.task.n_vehicles, line.task.obs_dim
    x_hi, y_hi = line.state_space.high[n * d], line.state_space.high[n * d + n]
    assert 165.0 <= x_hi <= 175.0
    assert y_hi == pytest.approx(5 + 30 * math.sqrt(2), abs=0.4)  # offsets +-5, corridor 30
    # full throttle along the path for the whole horizon stays inside, and comes near x_hi
    start = FixedStart(positions=((0.0, 0.0), (0.0, 5.0), (0.0, -5.0)), headings=(0.0,) * 3,
                       speeds=(2.0,) * 3)
    fast = parallel_env("line", start=start)
    fast.reset(seed=0)
    while fast.agents:
        fast.step({a: np.array([1.0, 0.0], np.float32) for a in fast.agents})
        assert fast.state() in fast.state_space
    x = fast.sim_state.q[0, 0]
    x_hi = fast.state_space.high[n * d]
    assert np.all(x <= x_hi) and np.all(x >= x_hi - 10.0)
    # driving straight out of the paper circle: the terminal position is inside the box
    out = parallel_env("paper", start=FixedStart(positions=((50.0, 0.0), (43.0, 0.0)),
                                                 headings=(0.0, 0.0), speeds=(2.0, 2.0)))
    out.reset(seed=0)
    while out.agents:
        _, _, term, _, _ = out.step({a: np.array([1.0, 0.0], np.float32) for a in out.agents})
    assert all(term.values())
    q = out.sim_state.q[:, 0]
    n = out.task.n_vehicles
    assert np.all(np.abs(q[0]) <= out.state_space.high[-4 * n]) and np.all(np.abs(q[0]) > 80)


def test_action_from_command_matches_controller() -> None:
    env = parallel_env("paper")
    obs, _ = env.reset()
    ctrl = LyapunovController(limits=env.scenario.limits)
    batch = np.stack([obs[a] for a in env.agents])
    a, r = ctrl.command(batch)
    assert np.array_equal(env.action_from_command(a, r), ctrl.predict(batch)[0])
    lim = env.scenario.limits
    assert np.allclose(env.action_from_command(0.5 * lim.a_max, -0.25 * lim.r_max), [0.5, -0.25])
    assert env.action_from_command(3.0 * lim.a_max, 0.0)[0] == 1.0


# --------------------------------------------------------------------------- rendering
def test_rgb_array_frames_change_when_vehicles_move() -> None:
    env = parallel_env("paper", render_mode="rgb_array")
    obs, _ = env.reset()
    first = env.render()
    assert isinstance(first, np.ndarray) and first.dtype == np.uint8
    assert first.ndim == 3 and first.shape[2] == 3
    policy = lyapunov_policy(env)
    for _ in range(100):
        act, _ = policy.predict(np.stack([obs[a] for a in env.agents]))
        obs, *_ = env.step({a: act[i] for i, a in enumerate(env.agents)})
    later = env.render()
    assert later.shape == first.shape and np.any(later != first)
    # the same snapshot gives the same pixels; moving the vehicles alone changes them
    snap = make_snapshot(env.scenario, env._renderer.paths, env.sim_state, env.frame)
    assert np.array_equal(render_frame(snap), render_frame(snap))
    moved = dataclasses.replace(snap, x=snap.x + 5.0)
    assert np.any(render_frame(moved) != render_frame(snap))


def test_human_mode_headless() -> None:
    env = parallel_env("circle", render_mode="human", max_cycles=3)
    env.reset(seed=0)
    assert env.render() is None
    while env.agents:
        env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    env.close()
    env.close()


def test_render_needs_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    env = parallel_env("line", render_mode="rgb_array")
    env.reset(seed=0)
    for mod in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, mod, None)
    with pytest.raises(ImportError, match=r"pip install 'coordpf\[render\]'"):
        env.render()


def test_render_before_reset() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        parallel_env("line", render_mode="rgb_array").render()
