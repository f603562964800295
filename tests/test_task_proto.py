"""Task v1's training-side reward and termination (agents.task_proto), against the env's
compiled reward and against formulas written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.task_proto import check_task, kernel, step_cost  # noqa: E402
from agents.train import build_env, load_config  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import RewardWeights, get_scenario  # noqa: E402

W = RewardWeights()
#: (weight, observation entry or None for v - v_d, scale) per error term, written out
TERMS = ((W.cross_track, "y_e", 2.0), (W.heading, "psi_e", 0.5), (W.along_track, "s_e", 2.0),
         (W.coordination, "delta_s", 2.0), (W.speed, None, 0.5))
RAW = {"norm_obs": False, "norm_reward": False, "clip_obs": 10.0, "clip_reward": 10.0}


def _rho(z: np.ndarray, name: str) -> np.ndarray:
    h = np.sqrt(1.0 + z * z) - 1.0
    return {"capped": np.minimum(h, 3.0) / 3.0, "huber": h / 3.0,
            "quadratic": z * z / 6.0}[name]


def _errors(obs: np.ndarray, names: tuple[str, ...]) -> list[tuple[float, np.ndarray]]:
    i = names.index
    out = []
    for w, name, scale in TERMS:
        x = obs[:, i("v")] - obs[:, i("v_d")] if name is None else obs[:, i(name)]
        out.append((w, np.asarray(x, dtype=np.float64) / scale))
    return out


def _cost(obs: np.ndarray, act: np.ndarray, names: tuple[str, ...], kern: str = "capped",
          precision: float = 0.0, eps: float = 0.05) -> np.ndarray:
    total = np.zeros(len(obs))
    for w, z in _errors(obs, names):
        total += w * (_rho(z, kern) + precision * np.log(1.0 + np.abs(z) / eps))
    u = np.clip(act.astype(np.float64), -1, 1)
    return total + W.effort * 0.5 * (u[:, 0] ** 2 + u[:, 1] ** 2)


def _phi(obs: np.ndarray, names: tuple[str, ...], kern: str) -> np.ndarray:
    return sum(w * _rho(z, kern) for w, z in _errors(obs, names))  # type: ignore[return-value]


def _envs(task: dict | None, overrides: dict, gamma: float = 0.99, seed: int = 7) -> object:
    cfg = load_config("line", sets=[f"ppo.gamma={gamma}"])
    cfg.update({"n_worlds": 4, "stagger": False, "vecnormalize": RAW, "task": task,
                "curriculum": [{"scenario": "line", "overrides": overrides}]})
    env = build_env(cfg)
    env.seed(seed)
    env.reset()
    return env


def _post(obs: np.ndarray, done: np.ndarray, infos: list[dict]) -> np.ndarray:
    post = np.array(obs, dtype=np.float64)
    for k in np.flatnonzero(done):
        post[k] = infos[k]["terminal_observation"]
    return post


# --------------------------------------------------------------------------- kernels, cost
def test_kernels_against_the_formulas() -> None:
    z = np.linspace(-30, 30, 601)
    for name in ("capped", "huber", "quadratic"):
        np.testing.assert_allclose(kernel(z, name), _rho(z, name), rtol=1e-12, atol=1e-15)
    assert kernel(np.array([20.0]), "capped")[0] == 1.0  # flat tail
    assert kernel(np.array([20.0]), "huber")[0] > kernel(np.array([10.0]), "huber")[0]


def test_cost_against_the_formula_and_the_log_slope_at_zero() -> None:
    sc = get_scenario("paper")
    names = observation_names(sc)
    rng = np.random.default_rng(3)
    obs = rng.uniform(-5, 5, (200, len(names)))
    act = rng.uniform(-1.5, 1.5, (200, 2))
    for kern in ("capped", "huber", "quadratic"):
        task = check_task({"kernel": kern, "precision": 0.3, "eps": 0.02})
        np.testing.assert_allclose(step_cost(obs, act, names, sc.reward, task),
                                   _cost(obs, act, names, kern, 0.3, 0.02), rtol=1e-12)
    # one-sided slope at zero cross-track error: w * precision / (eps * scale)
    zero = np.zeros((2, len(names)))
    zero[1, names.index("y_e")] = 1e-7
    task = check_task({"precision": 0.3, "eps": 0.02})
    c = step_cost(zero, np.zeros((2, 2)), names, sc.reward, task)
    assert (c[1] - c[0]) / 1e-7 == pytest.approx(W.cross_track * 0.3 / (0.02 * 2.0), rel=1e-5)


# --------------------------------------------------------------------------- the wrapper
def test_capped_reward_is_the_env_reward_times_dt() -> None:
    """Without termination, task {} is reward v0 (the compiled kernel) times the period."""
    over = {"horizon": 0.4, "dt": 0.1}
    plain, task = _envs(None, over), _envs({"termination": "none"}, over)
    rng = np.random.default_rng(8)
    ended = 0
    for _ in range(11):
        act = rng.uniform(-1, 1, (plain.num_envs, 2)).astype(np.float32)
        (_, r0, d0, i0), (_, r1, _, _) = plain.step(act), task.step(act)
        assert not any(i.get("TimeLimit.truncated") is False for i in i0)  # no termination
        ended += int(d0.sum())
        np.testing.assert_allclose(r1, 0.1 * r0, rtol=1e-5, atol=1e-7)
    assert ended > 0


def test_termination_charges_the_discounted_terminal_cost() -> None:
    """A world leaving the corridor is charged dt * cost(o_T) / (1 - gamma) on top."""
    over = {"corridor": 3.2, "dt": 0.25, "substeps": 5,
            "start": {"type": "RandomStart", "cross": [-3.0, 3.0], "heading": [-1.5, 1.5]}}
    sc = get_scenario("line")
    names = observation_names(sc)
    env = _envs({"kernel": "huber", "termination": "discounted"}, over, gamma=0.98)
    fixed = _envs({"kernel": "huber", "termination": 5.0}, over, gamma=0.98)
    rng = np.random.default_rng(9)
    terminated = 0
    for _ in range(30):
        act = rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
        (obs, rew, done, infos), (_, rew5, _, _) = env.step(act), fixed.step(act)
        post = _post(obs, done, infos)
        cost = _cost(post, act, names, "huber")
        want = -0.25 * cost
        want5 = want.copy()
        for k in np.flatnonzero(done):
            if not infos[k]["TimeLimit.truncated"]:
                terminated += 1
                want[k] -= 0.25 * cost[k] / (1 - 0.98)
                want5[k] -= 5.0
        np.testing.assert_allclose(rew, want, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(rew5, want5, rtol=1e-5, atol=1e-6)
    assert terminated > 0


def test_team_share_mixes_the_fleet_mean_cost() -> None:
    """team t: vehicle i of a world is charged (1 - t) cost_i + t mean_j cost_j."""
    over = {"horizon": 0.4, "dt": 0.1}
    names = observation_names(get_scenario("line"))
    env = _envs({"kernel": "huber", "termination": "none", "team": 0.4}, over)
    rng = np.random.default_rng(11)
    for _ in range(6):
        act = rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
        obs, rew, done, infos = env.step(act)
        own = _cost(_post(obs, done, infos), act, names, "huber")
        fleet = np.repeat(own.reshape(4, 3).mean(axis=1), 3)  # 4 worlds of 3 vehicles
        np.testing.assert_allclose(rew, -0.1 * (0.6 * own + 0.4 * fleet), rtol=1e-5,
                                   atol=1e-7)


def test_progress_shaping_is_the_potential_difference() -> None:
    """reward(progress p) - reward(0) = gamma Phi(o') - Phi(o), Phi = -p sum w rho(z),
    o the observation the action was taken on (a restarted world's first one)."""
    over = {"horizon": 0.5, "dt": 0.1}
    names = observation_names(get_scenario("line"))
    base = _envs({"kernel": "huber", "termination": "none"}, over, gamma=0.9)
    shaped = _envs({"kernel": "huber", "termination": "none", "progress": 2.5}, over,
                   gamma=0.9)
    prev = _envs(None, over, gamma=0.9)  # the same worlds: observations before each step
    obs_before = np.asarray(prev.reset(), dtype=np.float64)
    base.reset()
    shaped.reset()
    rng = np.random.default_rng(10)
    ended = 0
    for _ in range(12):
        act = rng.uniform(-1, 1, (base.num_envs, 2)).astype(np.float32)
        (_, r0, _, _), (_, r1, _, _) = base.step(act), shaped.step(act)
        obs, _, done, infos = prev.step(act)
        post = _post(obs, done, infos)
        want = 0.9 * -2.5 * _phi(post, names, "huber") + 2.5 * _phi(obs_before, names, "huber")
        np.testing.assert_allclose(r1 - r0, want, rtol=1e-5, atol=1e-6)
        obs_before = np.asarray(obs, dtype=np.float64)
        ended += int(done.sum())
    assert ended > 0


# --------------------------------------------------------------------------- config
@pytest.mark.parametrize(("doc", "match"), [
    ({"kernel": "l1"}, r"task.kernel must be one of \['capped', 'huber', 'quadratic'\], "
                       r"got 'l1'"),
    ({"precision": -1}, r"task.precision must be a number >= 0, got -1"),
    ({"eps": 0}, r"task.eps must be a number > 0, got 0"),
    ({"progress": math.inf}, r"task.progress must be a number >= 0, got inf"),
    ({"termination": "auto"}, r"task.termination must be one of \['discounted', 'none'\] "
                              r"or a number >= 0, got 'auto'"),
    ({"termination": -1.0}, r"task.termination must be one of"),
    ({"team": 1.5}, r"task.team must be a number in \[0, 1\], got 1.5"),
    ({"gain": 1}, r"config task must be null or an object with keys"),
    ("huber", r"config task must be null or an object with keys"),
])
def test_task_errors(doc: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        check_task(doc)


def test_task_in_the_config() -> None:
    cfg = load_config("paper", sets=["task.kernel=huber", "task.precision=0.2"])
    assert check_task(cfg["task"]) == {"kernel": "huber", "precision": 0.2, "eps": 0.05,
                                       "progress": 0.0, "team": 0.0, "termination": "discounted"}
    assert load_config("paper")["task"] is None
    with pytest.raises(ValueError, match=r"config task.eps must be a number > 0"):
        load_config("paper", sets=["task.eps=0"])
    with pytest.raises(ValueError, match="config task needs the full observation"):
        load_config("paper", sets=["task.kernel=huber", "minimal_obs=true"])
