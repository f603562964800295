"""What agents observe in graph mode (SPEC S10): the neighbour slots against hand computations.

- on a chain with perfect links, each slot's coordination error equals
  s_i(eta_j + b_i) - s_i(sigma_i) computed here from the true sigma's and the S3a arc
  length s_i(sigma) = sigma - d_i (theta(sigma) - theta(0)), in ascending neighbour
  order, with the normalised weights; the leader's slots are empty;
- over a lossy chain, every slot's age follows a packet history tracked here step by
  step from the delivered/lost record, and its error uses the held packet's eta
  predicted over that age;
- the PettingZoo state carries every vehicle's slots; the layout, bounds and tables.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from baselines.ilos import ilos_policy
from coordpf_env.conditions import Link
from coordpf_env.core import FleetCore
from coordpf_env.env import CoordPFParallelEnv, observation_table
from coordpf_env.graphs import Coordination
from coordpf_env.metrics import episode_metrics
from coordpf_env.observation import (
    OBS_NAMES,
    neighbour_names,
    neighbours,
    observation_field,
    observation_names,
    unpack,
)
from coordpf_env.registration import NEWER_VERSION_NOTICE
from coordpf_env.scenario import get_scenario
from coordpf_env.simulate import simulate

GRAPH_PRESETS = ("chain5_lossy", "ring5", "leader_current")


def _arc(core: FleetCore, i: int, sigma: np.ndarray) -> np.ndarray:
    """S3a by hand: vehicle i's own-path arc length at baseline parameter sigma."""
    theta = core.path.evaluate(np.asarray(sigma, dtype=np.float64)).theta
    return sigma - core.d[i] * (theta - core.path.theta0)


def _chain(n: int, link: Link | None = None) -> object:
    offsets = (0.0, 4.0, -4.0, 8.0, -8.0)[:n]
    return get_scenario("sine", offsets=offsets, along_offsets=None, k_v=0.5,
                        coordination=Coordination(topology="chain", link=link))


def _slots(obs: np.ndarray, names: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    nb = neighbours(obs, names)
    return nb.ds, nb.age, nb.w


def test_layout_has_one_slot_per_in_neighbour_of_the_busiest_vehicle() -> None:
    names = observation_names(get_scenario("chain5_lossy"))
    assert names[:len(OBS_NAMES)] == OBS_NAMES
    assert names[len(OBS_NAMES):] == ("aoi", *neighbour_names(2))
    assert neighbour_names(2) == ("nbr0_ds", "nbr0_age", "nbr0_w", "nbr1_ds", "nbr1_age",
                                  "nbr1_w")
    assert observation_names(get_scenario("ring5"))[-6:] == neighbour_names(2)
    assert observation_names(get_scenario("leader_current"))[-3:] == neighbour_names(1)
    leaderless = Coordination(topology="star", leader=False)
    assert observation_names(get_scenario("fleet5", coordination=leaderless))[-3:] == (
        "nbr3_ds", "nbr3_age", "nbr3_w")  # vehicle 0 hears the other four
    for star in ("paper", "fleet5", "swap3", "paper_lossy"):  # S4's star: no slots
        assert not any(n.startswith("nbr") for n in observation_names(get_scenario(star)))
    minimal = observation_names(get_scenario("chain5_lossy"), minimal=True)
    assert minimal == (*OBS_NAMES[:4], "aoi", *neighbour_names(2))


def test_perfect_chain_slots_are_the_hand_computed_differences() -> None:
    n = 4
    sc = _chain(n)
    env = CoordPFParallelEnv(sc)
    names = env.task.obs_names
    core = env.task.core
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(6)
    for step in range(30):
        sigma = env._state.q[4, 0].copy()
        eta = sigma - core.b
        for i, agent in enumerate(env.agents):
            ds, age, w = (x.astype(np.float64) for x in _slots(obs[agent], names))
            heard = [j for j in (i - 1, i + 1) if 0 < i and 0 <= j < n]  # ascending j
            want = np.zeros(2)
            for k, j in enumerate(heard):
                want[k] = _arc(core, i, eta[j] + core.b[i]) - _arc(core, i, sigma[i])
            np.testing.assert_allclose(ds, want, rtol=1e-6, atol=1e-5,
                                       err_msg=f"step {step}, vehicle {i}")
            np.testing.assert_array_equal(age, 0.0)
            np.testing.assert_allclose(w, [1.0 / len(heard)] * len(heard)
                                       + [0.0] * (2 - len(heard)) if heard else [0.0, 0.0])
        act = rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
        obs, *_ = env.step({a: act[i] for i, a in enumerate(env.agents)})
    # the errors are far from zero: the check is not vacuous
    assert np.abs(np.concatenate([obs[a] for a in env.agents])).max() > 0.1


def test_lossy_chain_ages_follow_the_packet_history() -> None:
    n, dt = 3, 0.1
    sc = _chain(n, Link(loss=0.4))
    core = FleetCore(sc, 1)
    graph = core.graph
    assert graph is not None and graph.slots_observed == 2
    names = core.obs_names
    rng = np.random.default_rng(11)
    state = core.initial_state(rng)
    edges = list(zip(graph.receiver.tolist(), graph.sender.tolist(), strict=True))
    assert edges == [(1, 0), (1, 2), (2, 1)]
    held_t = {e: 0.0 for e in edges}  # the start's packets: eta at t = 0
    held_eta = {e: (state.q[4, 0, e[1]] - core.b[e[1]]) for e in edges}
    lost_before = np.zeros(len(edges), dtype=np.int64)
    v0 = sc.v1_d
    ages_seen = set()
    for step in range(1, 40):
        act = rng.uniform(-1.0, 1.0, (1, n, 2))
        state, _, ev = core.advance(state, act)
        t = step * dt
        lost_now = state.aux["graph_lost"][0] - lost_before
        lost_before = state.aux["graph_lost"][0].copy()
        sigma = state.q[4, 0]
        for e, edge in enumerate(edges):  # one packet a step, delivered now unless lost
            if not lost_now[e]:
                held_t[edge], held_eta[edge] = t, sigma[edge[1]] - core.b[edge[1]]
        ds, age, _ = (x[0].astype(np.float64) for x in _slots(ev.obs, names))
        for i, j in edges:
            k = [jj for ii, jj in edges if ii == i].index(j)
            want_age = t - held_t[(i, j)]
            assert age[i, k] == pytest.approx(want_age, abs=1e-5), (step, i, j)
            ages_seen.add(round(want_age / dt))
            predicted = held_eta[(i, j)] + v0 * want_age  # S10: eta_j + v_0^d (t - t_sent)
            want_ds = _arc(core, i, predicted + core.b[i]) - _arc(core, i, sigma[i])
            assert ds[i, k] == pytest.approx(want_ds, rel=1e-6, abs=1e-5), (step, i, j)
        assert age[0].tolist() == [0.0, 0.0] and age[2, 1] == 0.0  # empty slots
    assert max(ages_seen) >= 2  # some packets were lost twice in a row


def test_state_carries_every_vehicles_slots() -> None:
    env = CoordPFParallelEnv("chain5_lossy")
    obs, _ = env.reset(seed=2)
    d = env.task.obs_dim
    for _ in range(12):
        obs, *_ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    state = env.state()
    for i, a in enumerate(env.agents):
        assert state[i * d:(i + 1) * d].tobytes() == obs[a].tobytes()
    ages = np.array([neighbours(obs[a], env.task.obs_names).age for a in env.agents])
    assert ages.max() > 0.0  # 30 % loss: some packet is old


def test_slot_bounds_and_tables() -> None:
    core = FleetCore(get_scenario("chain5_lossy"))
    bounds = dict(zip(core.obs_names, zip(core.obs_low, core.obs_high, strict=True),
                      strict=True))
    assert bounds["nbr1_ds"] == bounds["delta_s"]
    assert bounds["nbr0_age"] == bounds["aoi"] == (0.0, pytest.approx(300.1))
    assert bounds["nbr1_w"] == (0.0, 1.0)
    table = observation_table("chain5_lossy")
    assert "| `nbr1_age` | s |" in table and "slot k = 1" in table
    assert observation_field("nbr12_w").unit == "1"
    with pytest.raises(ValueError, match="unknown observation field 'nbr_x'"):
        observation_field("nbr_x")


def test_star_slot_is_the_followers_delta_s() -> None:
    """With one neighbour (a star over the graph's code path) the slot is Delta s itself."""
    base = get_scenario("fleet5")
    n = base.n_vehicles
    star = tuple(tuple(1.0 if (j == 0 and i > 0) else 0.0 for j in range(n)) for i in range(n))
    env = CoordPFParallelEnv(dataclasses.replace(base, coordination=Coordination(topology=star)))
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        obs, *_ = env.step({a: np.full(2, 0.3, dtype=np.float32) for a in env.agents})
    names = env.task.obs_names
    for i, a in enumerate(env.agents):
        o, nb = unpack(obs[a], names), neighbours(obs[a], names)
        assert nb.ds[0] == pytest.approx(float(o.delta_s), abs=1e-5)
        assert nb.w[0] == (1.0 if i > 0 else 0.0)


@pytest.mark.parametrize("name", GRAPH_PRESETS)
def test_gymnasium_single_vehicle_check_env_on_graph_presets(name: str) -> None:
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    from baselines.envs import SINGLE_VEHICLE_ID, register_envs

    register_envs()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NEWER_VERSION_NOTICE)
        for minimal in (False, True):
            env = gymnasium.make(SINGLE_VEHICLE_ID, scenario=name, vehicle=1, minimal_obs=minimal)
            check_env(env.unwrapped)


def test_ilos_reads_the_graph_layout_by_name() -> None:
    sc = get_scenario("ring5", horizon=60.0)
    traj = simulate(sc, ilos_policy(sc), seed=0)
    assert not traj.terminated
    assert episode_metrics(traj)["formation_final"] < 1.0


def test_weighted_slots_sum_to_delta_s_on_a_line() -> None:
    """On a straight path s_i(sigma) = sigma, so Delta s_i = sum_k w_k ds_k (S10)."""
    sc = get_scenario("line", offsets=(0.0, 5.0, -5.0, 10.0), along_offsets=None, k_v=0.4,
                      coordination=Coordination(topology="ring", link=Link(loss=0.5,
                                                                             latency=0.2)))
    env = CoordPFParallelEnv(sc)
    names = env.task.obs_names
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(25):
        act = rng.uniform(-1.0, 1.0, (4, 2)).astype(np.float32)
        obs, *_ = env.step({a: act[i] for i, a in enumerate(env.agents)})
        for a in env.agents:
            nb, o = neighbours(obs[a], names), unpack(obs[a], names)
            assert float(np.sum(nb.w * nb.ds)) == pytest.approx(float(o.delta_s), abs=1e-4)
