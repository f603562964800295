"""The Gymnasium views (FleetEnv, SingleVehicleEnv) and their registration."""

from __future__ import annotations

import contextlib
import math
import subprocess
import sys
import warnings
from collections.abc import Iterator

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from baselines.envs import SINGLE_VEHICLE_ID, SINGLE_VEHICLE_ID_V1, single_vehicle_env
from baselines.envs import register_envs as register_single_vehicle
from baselines.lyapunov import LyapunovController
from coordpf_env.env import parallel_env
from coordpf_env.gym_env import FleetEnv, SingleVehicleEnv
from coordpf_env.observation import MINIMAL_DIM, OBS_DIM
from coordpf_env.policy import ZeroPolicy
from coordpf_env.registration import (
    FLEET_ID,
    FLEET_ID_V1,
    NEWER_VERSION_NOTICE,
    PETTINGZOO_REGISTRY,
    register_envs,
)
from coordpf_env.reward import TERMS
from coordpf_env.scenario import FixedStart, get_scenario
from coordpf_env.simulate import simulate

IDS = [FLEET_ID, SINGLE_VEHICLE_ID, FLEET_ID_V1, SINGLE_VEHICLE_ID_V1]


@contextlib.contextmanager
def no_warnings() -> Iterator[None]:
    """Every warning an error, except Gymnasium's newer-version notice."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NEWER_VERSION_NOTICE)
        yield


@pytest.fixture(autouse=True)
def _registered() -> None:
    register_envs()
    register_single_vehicle()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("scenario", ["paper", "fleet5"])
def test_gymnasium_check_env_no_warnings(env_id: str, scenario: str) -> None:
    with no_warnings():
        env = gymnasium.make(env_id, scenario=scenario)
        gym_check_env(env.unwrapped)  # with a spec: also checks every render mode


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("scenario", ["paper", "waypoints"])
def test_sb3_check_env_no_warnings(env_id: str, scenario: str) -> None:
    pytest.importorskip("stable_baselines3", reason="SB3's env checker: the [rl] extra")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with no_warnings():
        sb3_check_env(gymnasium.make(env_id, scenario=scenario), warn=True)
        sb3_check_env(gymnasium.make(env_id, scenario=scenario).unwrapped, warn=True)


def test_make_and_specs() -> None:
    with no_warnings():
        register_envs()  # idempotent
        register_single_vehicle()
        fleet = gymnasium.make(FLEET_ID, scenario="line")
        single = gymnasium.make(SINGLE_VEHICLE_ID, scenario="line", vehicle=2)
    assert isinstance(fleet.unwrapped, FleetEnv)
    assert isinstance(single.unwrapped, SingleVehicleEnv) and single.unwrapped.vehicle == 2
    assert fleet.observation_space.shape == (3 * OBS_DIM,)
    assert fleet.action_space.shape == (6,)
    assert gymnasium.spec(FLEET_ID).vector_entry_point == "coordpf_env.vector:FleetVectorEnv"
    assert (gymnasium.spec(SINGLE_VEHICLE_ID).vector_entry_point
            == "baselines.envs:single_vehicle_vector_env")


def test_import_coordpf_env_registers() -> None:
    """A fresh interpreter: ``import coordpf_env`` alone makes the env layer's ids available,
    and Gymnasium's ``module:id`` form imports the layer that registers the single-vehicle
    view (its reference controller is that layer's)."""
    if not PETTINGZOO_REGISTRY:
        pytest.skip("this PettingZoo has no registry (< 1.27): only the Gymnasium ids exist")
    code = ("import sys, coordpf_env, gymnasium, pettingzoo; "
            f"gymnasium.make({FLEET_ID!r}); "
            "pettingzoo.make('parallel', 'coordpf/CoordPF-v0'); "
            f"assert {SINGLE_VEHICLE_ID!r} not in gymnasium.registry; "
            "assert 'baselines' not in sys.modules; "
            f"gymnasium.make('baselines:' + {SINGLE_VEHICLE_ID!r}, scenario='line')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]


def test_registration_names_only_the_env_layer() -> None:
    """Every entry point the env layer registers is in the env layer."""
    from coordpf_env import registration

    points = [*registration.PETTINGZOO_ENVS.values(),
              *(p for pair in registration.GYMNASIUM_ENVS.values() for p in pair)]
    assert points and all(p.startswith("coordpf_env.") for p in points), points


# --------------------------------------------------------------------------- FleetEnv
def test_fleet_env_is_the_parallel_env_joined() -> None:
    fleet, par = FleetEnv("fleet5", horizon=10.0), parallel_env("fleet5", horizon=10.0)
    obs, info = fleet.reset(seed=9)
    pobs, _ = par.reset(seed=9)
    assert np.array_equal(obs, np.concatenate([pobs[a] for a in par.possible_agents]))
    rng = np.random.default_rng(0)
    done = False
    while not done:
        action = rng.uniform(-1.1, 1.1, fleet.action_space.shape).astype(np.float32)
        obs, reward, term, trunc, info = fleet.step(action)
        pobs, prew, pterm, ptrunc, pinfo = par.step(
            {a: action[2 * i: 2 * i + 2] for i, a in enumerate(par.possible_agents)})
        assert np.array_equal(obs, np.concatenate([pobs[a] for a in par.possible_agents]))
        assert obs in fleet.observation_space
        assert reward == pytest.approx(np.mean(list(prew.values())), abs=1e-12)
        assert sum(info[f"reward_{t}"] for t in TERMS) == pytest.approx(reward, abs=1e-12)
        for t in TERMS:  # each term the mean of the agents' terms
            assert info[f"reward_{t}"] == pytest.approx(
                np.mean([pinfo[a][f"reward_{t}"] for a in par.possible_agents]), abs=1e-12)
        assert np.array_equal(info["agent_rewards"], list(prew.values()))
        assert info["clipped_actions"] == sum(i["clipped_actions"] for i in pinfo.values())
        assert term == all(pterm.values()) and trunc == all(ptrunc.values())
        done = term or trunc
    assert trunc and not term


def test_fleet_env_seeding_uses_np_random() -> None:
    env = FleetEnv("circle")
    a, _ = env.reset(seed=4)
    b, _ = env.reset()
    c, _ = env.reset(seed=4)
    d, _ = env.reset()
    assert np.array_equal(a, c) and np.array_equal(b, d) and not np.array_equal(a, b)


def test_fleet_env_terminated_distinct_from_truncated() -> None:
    start = FixedStart(positions=((0.0, 0.0), (0.0, 5.0), (0.0, -5.0)),
                       headings=(math.pi / 2,) * 3, speeds=(1.0,) * 3)
    env = FleetEnv("line", start=start, corridor=4.0)
    env.reset()
    term = trunc = False
    while not (term or trunc):
        _, _, term, trunc, _ = env.step(np.tile(np.array([1.0, 0.0], np.float32), 3))
    assert term and not trunc
    env = FleetEnv("line", horizon=0.3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(6, np.float32))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


@pytest.mark.parametrize(("action", "match"), [
    (np.zeros(5), r"fleet action .* must be a real numeric array of shape \(6,\)"),
    (np.zeros((3, 2)), r"fleet action .* must be a real numeric array of shape \(6,\)"),
    (np.zeros(6, dtype=bool), r"fleet action .* bool arrays are refused"),
    (np.array([0, 0, np.nan, 0, 0, 0.0]), "vehicle_1 must be finite"),
    (np.array([0, 0, 0, 0, 0, np.inf]), "vehicle_2 must be finite"),
])
def test_fleet_env_bad_action(action: np.ndarray, match: str) -> None:
    env = FleetEnv("line")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_fleet_env_rgb_array() -> None:
    env = FleetEnv("sine", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape[2] == 3


# --------------------------------------------------------------------------- SingleVehicleEnv
def test_single_vehicle_with_the_controller_reproduces_simulate() -> None:
    """Learned vehicle driven by the reference controller too: the episode is simulate's."""
    sc = get_scenario("sine", horizon=30.0)
    env = single_vehicle_env(sc, vehicle=1)
    ctrl = LyapunovController(limits=sc.limits)
    obs, _ = env.reset(seed=5)
    rewards, done = [], False
    while not done:
        obs, reward, term, trunc, info = env.step(ctrl.predict(obs)[0])
        rewards.append(reward)
        done = term or trunc
    traj = simulate(sc, ctrl, seed=5)
    assert np.array_equal(np.asarray(rewards), traj.reward[:, 1])
    assert env.sim_state.q[0, 0, 1] == traj.x[-1, 1] and env.sim_state.q[1, 0, 1] == traj.y[-1, 1]
    assert abs(info["delta_s"]) < 0.1


def test_single_vehicle_others_hold_formation_minimal_obs() -> None:
    env = single_vehicle_env("line", vehicle=0, minimal_obs=True, horizon=40.0)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (MINIMAL_DIM,) and env.observation_space.shape == (MINIMAL_DIM,)
    done = False
    while not done:  # leader does nothing useful; followers still run their law
        obs, reward, term, trunc, info = env.step(np.zeros(2, np.float32))
        assert obs in env.observation_space and "reward_terms" not in info
        assert sum(info[f"reward_{t}"] for t in TERMS) == pytest.approx(reward, abs=1e-12)
        done = term or trunc
    assert trunc and not term
    assert np.all(np.abs(env.frame.obs.y_e[0, 1:]) < 0.1)  # followers on their paths


GYM_VIEWS = {
    "fleet": lambda **kw: FleetEnv("line", corridor=3.5, horizon=20.0, **kw),
    "single": lambda **kw: single_vehicle_env("line", vehicle=1, corridor=3.5, horizon=20.0,
                                             **kw),
}


def _layout(info: dict) -> dict:
    """key -> (type, dtype, shape) of every value; nested dicts recursively."""
    return {k: _layout(v) if isinstance(v, dict) else
            (type(v), np.asarray(v).dtype, np.shape(v)) for k, v in info.items()}


@pytest.mark.parametrize("detail", [False, True])
@pytest.mark.parametrize("view", sorted(GYM_VIEWS))
def test_gym_view_infos_same_layout_at_reset_and_every_step(view: str, detail: bool) -> None:
    """Flat numbers with one layout from reset to the last step; nesting only on request."""
    env = GYM_VIEWS[view](info_detail=detail)
    rng = np.random.default_rng(3)
    ends = set()
    for seed in range(3):
        _, info = env.reset(seed=seed)
        layout = _layout(info)
        assert ("reward_terms" in info) is detail
        flat = {k: v for k, v in info.items() if k != "reward_terms"}
        assert all(isinstance(v, int | float | np.ndarray) for v in flat.values())
        assert all(info[f"reward_{t}"] == 0.0 for t in TERMS) and info["clipped_actions"] == 0
        done = False
        while not done:
            _, reward, term, trunc, info = env.step(
                rng.uniform(-1.3, 1.3, env.action_space.shape).astype(np.float32))
            assert _layout(info) == layout
            assert sum(info[f"reward_{t}"] for t in TERMS) == pytest.approx(reward, abs=1e-9)
            if detail:
                assert info["reward_terms"] == {t: info[f"reward_{t}"] for t in TERMS}
            done = term or trunc
        ends.add("term" if term else "trunc")
    assert "term" in ends  # the narrow corridor: a terminal step's infos have the layout too


def test_single_vehicle_custom_others() -> None:
    env = single_vehicle_env("paper", vehicle=1, others=ZeroPolicy())
    env.reset()
    env.step(np.array([1.0, 0.0], np.float32))
    assert env.last_step is not None
    assert np.array_equal(env.last_step.action[0, 0], [0.0, 0.0])
    assert np.array_equal(env.last_step.action[0, 1], [1.0, 0.0])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"vehicle": 2}, r"vehicle = 2: must be an integer in \[0, 1\]"),
    ({"vehicle": -1}, r"vehicle = -1: must be an integer in \[0, 1\]"),
    ({"vehicle": 1.0}, r"vehicle = 1\.0: must be an integer"),
    ({"vehicle": True}, r"vehicle = True: must be an integer"),
    ({"others": "lyapunov"}, "others must be a policy"),
    ({"render_mode": "video"}, "render_mode = 'video': must be one of"),
    ({"minimal_obs": 1}, "minimal_obs = 1: must be True or False"),
    ({"k1": 0.0}, r"Scenario\.k1 = 0\.0: must be a finite number in \(0, "),
])
def test_single_vehicle_bad_argument(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        single_vehicle_env("paper", **kwargs)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"scenario": "tandem"}, "scenario must be one of"),
    ({"render_mode": "ansi"}, "render_mode = 'ansi': must be one of"),
    ({"gain": 1.0}, "unknown Scenario field"),
])
def test_fleet_env_bad_argument(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FleetEnv(**kwargs)


@pytest.mark.parametrize(("action", "match"), [
    (np.zeros(3), r"vehicle_1 must be a real numeric array of shape \(2,\)"),
    (np.zeros((2, 2)), r"vehicle_1 must be a real numeric array of shape \(2,\)"),
    (np.ones(2, dtype=np.bool_), r"vehicle_1 must be .*bool arrays are refused"),
    (np.array([np.nan, 0.0]), "vehicle_1 must be finite"),
])
def test_single_vehicle_bad_action(action: np.ndarray, match: str) -> None:
    env = single_vehicle_env("paper", vehicle=1)
    env.reset()
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_step_before_reset() -> None:
    with pytest.raises(RuntimeError, match="before reset"):
        FleetEnv("line").step(np.zeros(6, np.float32))
    with pytest.raises(RuntimeError, match="before reset"):
        single_vehicle_env("line").step(np.zeros(2, np.float32))
