"""The ParallelEnv against PettingZoo's own checkers, its API contract and its errors."""

from __future__ import annotations

import math
import types
import warnings

import numpy as np
import pytest

with warnings.catch_warnings():  # importing pettingzoo.test loads deprecated classic envs
    warnings.simplefilter("ignore")
    from pettingzoo.test import (
        max_cycles_test,
        parallel_api_test,
        parallel_seed_test,
        render_test,
        state_test,
    )

import pettingzoo

from coordpf_env import env as env_module
from coordpf_env.env import CoordPFParallelEnv, observation_table, parallel_env
from coordpf_env.infos import INFO_KEYS, info_table
from coordpf_env.observation import MINIMAL_DIM, OBS_DIM, OBS_NAMES
from coordpf_env.registration import PETTINGZOO_ID, PETTINGZOO_REGISTRY, register_envs
from coordpf_env.scenario import SCENARIOS
from tests.sources import repo_file

PRESETS = sorted(SCENARIOS)


# --------------------------------------------------------------------------- PettingZoo checkers
@pytest.mark.parametrize("name", PRESETS)
def test_parallel_api_test(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings
        # 60 cycles over a 50-step horizon: every reset runs to truncation (agents -> [])
        parallel_api_test(parallel_env(name, max_cycles=50), num_cycles=60)


def test_parallel_api_test_with_terminations() -> None:
    """A narrow corridor makes random actions terminate episodes (all agents together)."""
    env = parallel_env("line", corridor=3.5, max_cycles=400)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=400)


@pytest.mark.parametrize("name", PRESETS)
def test_parallel_seed_test(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_seed_test(lambda: parallel_env(name, max_cycles=50))


@pytest.mark.parametrize("name", PRESETS)
def test_state_test(name: str) -> None:
    """PettingZoo's state checker, warnings as errors (it warns on infinite state bounds)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        state_test(env_module.env(name, max_cycles=50), parallel_env(name, max_cycles=50),
                   num_cycles=60)


def test_max_cycles_test_through_aec() -> None:
    """PettingZoo's max_cycles_test uses the module's ``parallel_env`` and AEC ``env``."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        max_cycles_test(env_module)
        mod = types.SimpleNamespace(parallel_env=lambda **kw: parallel_env("fleet5", **kw),
                                    env=lambda **kw: env_module.env("fleet5", **kw))
        max_cycles_test(mod)


@pytest.mark.parametrize("name", ["paper", "racetrack"])
def test_render_test_through_aec(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render_test(lambda render_mode=None: env_module.env(name, render_mode=render_mode))


# --------------------------------------------------------------------------- registry
@pytest.mark.skipif(not PETTINGZOO_REGISTRY,
                    reason=f"PettingZoo {pettingzoo.__version__} has no registry (1.27+)")
def test_pettingzoo_registry_make() -> None:
    register_envs()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()  # idempotent: no "Overriding environment" warning
        par = pettingzoo.make("parallel", PETTINGZOO_ID, scenario="line", max_cycles=7)
        aec = pettingzoo.make("aec", PETTINGZOO_ID, scenario="sine")
    assert isinstance(par, CoordPFParallelEnv)
    assert par.scenario.max_steps == 7
    assert isinstance(aec, pettingzoo.AECEnv)
    assert isinstance(aec.unwrapped, CoordPFParallelEnv)
    assert aec.unwrapped.scenario.name == "sine"


def test_registration_without_a_pettingzoo_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """PettingZoo < 1.27 (no registry): registering skips PettingZoo, registers Gymnasium."""
    import gymnasium

    from coordpf_env import registration

    for name in ("register", "parallel_registry", "aec_registry"):
        monkeypatch.delattr(pettingzoo, name, raising=False)
    assert registration._pettingzoo_has_registry() is False
    monkeypatch.setattr(registration, "PETTINGZOO_REGISTRY", False)
    for env_id in registration.GYMNASIUM_ENVS:
        monkeypatch.delitem(gymnasium.registry, env_id, raising=False)
    registration.register_envs()  # no AttributeError
    assert set(registration.GYMNASIUM_ENVS) <= set(gymnasium.registry)
    env = parallel_env("line", max_cycles=3)  # the env itself is unaffected
    env.reset(seed=0)
    assert env.agents == env.possible_agents


def test_registry_flag_matches_the_installed_pettingzoo() -> None:
    major, minor = (int(p) for p in pettingzoo.__version__.split(".")[:2])
    assert PETTINGZOO_REGISTRY is ((major, minor) >= (1, 27))


# --------------------------------------------------------------------------- attributes
def test_agents_spaces_metadata() -> None:
    env = parallel_env("fleet5")
    assert env.possible_agents == [f"vehicle_{i}" for i in range(5)]
    assert env.agents == []
    env.reset(seed=0)
    assert env.agents == env.possible_agents
    assert env.metadata["name"] == "coordpf_v0"
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    assert env.metadata["is_parallelizable"] is True
    assert env.metadata["render_fps"] == round(1.0 / env.scenario.dt)
    for a in env.possible_agents:
        obs_space, act_space = env.observation_space(a), env.action_space(a)
        assert obs_space is env.observation_space(a)
        assert act_space is env.action_space(a)
        assert obs_space.dtype == np.float32 and obs_space.shape == (OBS_DIM,)
        assert np.all(np.isfinite(obs_space.low)) and np.all(np.isfinite(obs_space.high))
        assert act_space.dtype == np.float32 and act_space.shape == (2,)
        assert np.all(act_space.low == -1.0) and np.all(act_space.high == 1.0)
    assert env.observation_space("vehicle_0") is not env.observation_space("vehicle_1")
    n = env.task.n_vehicles
    assert env.state_space.shape == (n * OBS_DIM + 4 * n,)
    assert env.state_space.dtype == np.float32


def test_minimal_observation() -> None:
    env = parallel_env("sine", minimal_obs=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space("vehicle_1").shape == (MINIMAL_DIM,)
    assert obs["vehicle_1"].shape == (MINIMAL_DIM,)
    full, _ = parallel_env("sine").reset(seed=1)
    assert np.array_equal(obs["vehicle_1"], full["vehicle_1"][:MINIMAL_DIM])


def test_docstring_sections_and_observation_table() -> None:
    doc = CoordPFParallelEnv.__doc__ or ""
    for section in ("Description", "Action Space", "Observation Space", "Rewards", "Infos",
                    "Starting State", "Episode End", "Arguments", "Version History"):
        assert f"## {section}" in doc
    for key in INFO_KEYS:  # the infos table, assembled from coordpf_env.infos
        assert f"| `{key}` |" in doc
    # the site's environment page renders both tables from this code at build time
    page = repo_file("docs", "environment.md").read_text()
    assert "```{coordpf-table} infos\n" in page
    assert "```{coordpf-table} observation\n:scenario: paper\n" in page
    assert info_table().splitlines()[0] == "| key | type | unit | meaning |"
    for i, name in enumerate(OBS_NAMES):
        assert f"| {i} | `{name}` |" in doc
    table = observation_table("circle", minimal_obs=True)
    assert len(table.splitlines()) == 2 + MINIMAL_DIM


def test_observation_space_unknown_agent() -> None:
    env = parallel_env("paper")
    with pytest.raises(ValueError, match="unknown agent id 'vehicle_7'"):
        env.observation_space("vehicle_7")
    with pytest.raises(ValueError, match="unknown agent id 'robot'"):
        env.action_space("robot")


# --------------------------------------------------------------------------- constructor errors
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"scenario": "nope"}, "scenario must be one of"),
    ({"scenario": 42}, "preset name or a Scenario"),
    ({"scenario": "paper", "wheelbase": 2.0}, r"unknown Scenario field\(s\) \['wheelbase'\]"),
    ({"scenario": "paper", "dt": -0.1}, r"Scenario\.dt = -0\.1: must be a finite number in"),
    ({"scenario": "line", "offsets": (0.0, math.nan)}, "Scenario.offsets"),
    ({"scenario": "paper", "render_mode": "ansi"},
     r"render_mode = 'ansi': must be one of \[None, 'human', 'rgb_array'\]"),
    ({"scenario": "paper", "minimal_obs": "yes"}, "minimal_obs = 'yes': must be True or False"),
    ({"scenario": "paper", "max_cycles": 0}, r"max_cycles = 0: must be an integer in \[1, "),
    ({"scenario": "paper", "max_cycles": 2.5}, "max_cycles = 2.5: must be an integer"),
    ({"scenario": "paper", "max_cycles": True}, "max_cycles = True: must be an integer"),
    ({"scenario": "paper", "max_cycles": 10**7, "dt": 0.5},
     r"max_cycles = 10000000: sets horizon = max_cycles \* dt = 5e\+06 s"),
    ({"scenario": "paper", "max_cycles": 10, "horizon": 5.0}, "not both"),
])
def test_bad_constructor_argument(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CoordPFParallelEnv(**kwargs)


def test_max_cycles_sets_horizon() -> None:
    env = parallel_env("paper", max_cycles=13)
    assert env.scenario.max_steps == 13
    assert env.scenario.horizon == pytest.approx(13 * SCENARIOS["paper"].dt)


# --------------------------------------------------------------------------- action errors
def _ready(name: str = "line") -> CoordPFParallelEnv:
    env = parallel_env(name)
    env.reset(seed=0)
    return env


def _actions(env: CoordPFParallelEnv, **special: object) -> dict[str, object]:
    acts: dict[str, object] = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    acts.update(special)
    return acts


@pytest.mark.parametrize(("special", "match"), [
    ({"vehicle_1": np.array([np.nan, 0.0])}, r"vehicle_1 must be finite"),
    ({"vehicle_2": np.array([0.0, np.inf])}, r"vehicle_2 must be finite"),
    ({"vehicle_0": np.zeros(3)}, r"vehicle_0 must be a real numeric array of shape \(2,\)"),
    ({"vehicle_0": np.zeros((1, 2))}, r"vehicle_0 must be a real numeric array of shape \(2,\)"),
    ({"vehicle_1": np.float32(0.5)}, r"vehicle_1 must be a real numeric array"),
    ({"vehicle_2": "fast"}, r"vehicle_2 must be a real numeric array"),
    ({"vehicle_2": None}, r"vehicle_2 must be a real numeric array"),
    ({"vehicle_2": np.array([True, False])}, r"vehicle_2 must be .*bool arrays are refused"),
    ({"vehicle_2": [1.0, True]}, r"vehicle_2 must be .*bool values are refused"),
    ({"vehicle_1": [[0.0], [1.0, 2.0]]}, r"vehicle_1 must be a real numeric array"),
    ({"vehicle_9": np.zeros(2)}, r"unknown agent id 'vehicle_9'"),
])
def test_bad_action(special: dict, match: str) -> None:
    env = _ready()
    with pytest.raises(ValueError, match=match):
        env.step(_actions(env, **special))


def test_missing_agent_action() -> None:
    env = _ready()
    acts = _actions(env)
    del acts["vehicle_1"]
    with pytest.raises(ValueError, match="no entry for agent 'vehicle_1'"):
        env.step(acts)


def test_actions_not_a_dict() -> None:
    env = _ready()
    with pytest.raises(ValueError, match="actions must be a dict"):
        env.step([np.zeros(2)] * 3)


def test_rejected_action_leaves_state_untouched() -> None:
    env = _ready()
    before = env.sim_state.q.copy()
    with pytest.raises(ValueError):
        env.step(_actions(env, vehicle_2=np.array([np.nan, 0.0])))
    assert np.array_equal(env.sim_state.q, before)
    env.step(_actions(env))  # still usable


def test_calls_before_reset_and_after_end() -> None:
    env = parallel_env("line", max_cycles=2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({})
    with pytest.raises(RuntimeError, match="before reset"):
        env.state()
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.sim_state
    env.reset(seed=0)
    env.step(_actions(env))
    env.step(_actions(env))
    assert env.agents == []
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step({"vehicle_0": np.zeros(2)})
