"""Coordination over graphs (SPEC S10): the graph's law against independent computations.

- the linearised consensus on a line decays at (2/pi) k_v times the smallest eigenvalue
  of the grounded, normalised Laplacian (leader) or the second-smallest of D^-1 L
  (leaderless), built here by hand;
- a weighted datum and the per-edge packets (which packet is held, its prediction)
  against a replay of the schedule; the loss rate of a lossy edge;
- an explicit star reproduces S4's trajectories bit for bit;
- the PI law's steady state against its closed form (free and clamped) and the
  proportional law's;
- the separation metric against brute force;
- bad graphs raise ValueErrors naming the field.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from baselines.lyapunov import LyapunovGains, lyapunov_policy
from coordpf_env.conditions import Link
from coordpf_env.core import FleetCore, FleetState
from coordpf_env.env import CoordPFParallelEnv
from coordpf_env.graphs import Coordination
from coordpf_env.metrics import episode_metrics, separation
from coordpf_env.registration import NEWER_VERSION_NOTICE
from coordpf_env.scenario import SCENARIOS, VehicleLimits, get_scenario, scenario_dict
from coordpf_env.simulate import simulate

GRAPH_PRESETS = ("chain5_lossy", "ring5", "leader_current", "swap3")
TWO_OVER_PI = 2.0 / math.pi


def _line(n: int, **coordination: object) -> object:
    offsets = tuple(float(5 * ((k + 1) // 2) * (-1) ** k) for k in range(n))
    return get_scenario("line", offsets=offsets, k_v=0.4,
                        coordination=Coordination(**coordination))  # type: ignore[arg-type]


def _on_targets(core: FleetCore, eta: np.ndarray) -> FleetState:
    """One world with every vehicle on its own target, target parameters eta + b."""
    state = core.initial_state(np.random.default_rng(0))
    q = state.q.copy()
    q[4] = eta[None, :] + core.b
    tgt = core.targets(q[4])
    q[0], q[1], q[2], q[3] = tgt.x, tgt.y, tgt.theta, 1.0
    return FleetState(q, state.t, state.steps, state.aux)


def _law_decay(sc: object, eta0: np.ndarray, t_fit: tuple[float, float], dt: float = 0.05,
               leaderless: bool = False) -> float:
    """Integrate eta_i' = v_i^d / (1 - d_i kappa) with the env's speed references (true
    datum), vehicles on their targets: the coordination law alone. Returns the decay
    rate [1/s] of the error norm over ``t_fit`` (errors relative to the leader, or the
    spread about the mean when leaderless)."""
    core = FleetCore(sc, 1)  # type: ignore[arg-type]
    eta = eta0.astype(np.float64).copy()
    times, norms = [], []
    for k in range(int(t_fit[1] / dt) + 1):
        ev = core.evaluate(_on_targets(core, eta))
        err = eta - (eta.mean() if leaderless else eta[0])
        times.append(k * dt)
        norms.append(np.linalg.norm(err))
        stretch = core.targets((eta + core.b)[None, :]).stretch[0]
        eta = eta + dt * ev.frame.obs.v_d[0] / stretch
    t, e = np.array(times), np.array(norms)
    sel = (t >= t_fit[0]) & (t <= t_fit[1])
    return -float(np.polyfit(t[sel], np.log(e[sel]), 1)[0])


# --------------------------------------------------------------------------- consensus rate
def test_leader_chain_decays_at_the_grounded_laplacian_eigenvalue() -> None:
    """S10: eta' = -(2/pi) k_v D^-1 L eta on a line; the slowest mode of a chain led by
    vehicle 0 decays at (2/pi) k_v lambda_min of the grounded normalised Laplacian."""
    n = 5
    sc = _line(n, topology="chain")
    a = np.zeros((n, n))  # a line graph by hand: i hears i - 1 and i + 1, the leader nobody
    for i in range(1, n):
        a[i, i - 1] = 1.0
        if i + 1 < n:
            a[i, i + 1] = 1.0
    deg = a.sum(axis=1)
    grounded = ((np.diag(deg) - a)[1:, 1:]) / deg[1:, None]
    lam = float(np.min(np.linalg.eigvals(grounded).real))
    assert lam == pytest.approx(0.0761, abs=1e-4)
    rate = _law_decay(sc, np.array([0.0, 0.04, -0.03, 0.05, -0.02]), (60.0, 160.0))
    assert rate == pytest.approx(TWO_OVER_PI * 0.4 * lam, rel=0.01)


def test_leaderless_ring_decays_at_the_second_eigenvalue() -> None:
    """Leaderless (every vehicle runs the follower law on v_0^d): the spread decays at
    (2/pi) k_v lambda_2 of D^-1 L, the cycle's 1 - cos(2 pi / N)."""
    n = 5
    sc = _line(n, topology="ring", leader=False)
    lam2 = 1.0 - math.cos(2.0 * math.pi / n)
    rate = _law_decay(sc, np.array([0.03, -0.04, 0.02, 0.05, -0.06]), (15.0, 45.0),
                      leaderless=True)
    assert rate == pytest.approx(TWO_OVER_PI * 0.4 * lam2, rel=0.01)


def test_weighted_datum_is_the_normalised_mean() -> None:
    """c_i = sum_j a_ij eta_j / sum_j a_ij with unequal weights; Delta s and v_d at that
    slot (a line: s_i(sigma) = sigma, v_i^d = v_1^d + (2/pi) k_v atan(Delta s_i)), while
    the S7 formation error is measured from vehicle 0's slot."""
    adj = ((0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (3.0, 1.0, 0.0))
    sc = _line(3, topology=adj)
    core = FleetCore(sc, 1)  # type: ignore[arg-type]
    eta = np.array([10.0, 9.0, 7.5])
    ev = core.evaluate(_on_targets(core, eta))
    want = np.array([eta[0], eta[0], (3.0 * eta[0] + 1.0 * eta[1]) / 4.0])
    np.testing.assert_allclose(ev.frame.obs.delta_s[0], want - eta, atol=1e-12)
    np.testing.assert_allclose(ev.frame.obs.v_d[0, 1:],
                               1.0 + TWO_OVER_PI * 0.4 * np.arctan((want - eta)[1:]),
                               atol=1e-12)
    # the S7 formation error stays the distance to the leader's slot: |eta_i - eta_0| here
    np.testing.assert_allclose(ev.frame.formation_error[0, 1:], np.abs(eta[1:] - eta[0]),
                               atol=1e-12)


# --------------------------------------------------------------------------- packets
def test_held_packet_and_prediction_replay_the_schedule() -> None:
    """Every edge sends its sender's eta at the first boundary at or after each period,
    holds the newest packet whose latency has passed, and predicts eta + v_0^d (t - t_sent)."""
    period, latency, dt = 0.5, 0.3, 0.1
    sc = _line(3, topology="chain", link=Link(period=period, latency=latency))
    core = FleetCore(sc, 1)  # type: ignore[arg-type]
    graph = core.graph
    assert graph is not None
    rng = np.random.default_rng(1)
    state = core.initial_state(rng)
    etas = [state.q[4, 0] - core.b]
    for k in range(1, 41):
        act = rng.uniform(-1, 1, (1, 3, 2))
        state, _ = core.step(state, act)
        etas.append(state.q[4, 0] - core.b)
        predicted, age = graph.received(state.aux, state.t)
        t = k * dt
        sends = [j for j in range(1, k + 1) if j % 5 == 0]  # every 0.5 s = 5 steps
        # the start's datum (t_sent = 0) is held from the start
        sent = max([0] + [j for j in sends if j * dt + latency <= t + 1e-9])
        for e, (i, j) in enumerate(zip(graph.receiver, graph.sender, strict=True)):
            assert age[0, e] == pytest.approx(t - sent * dt, abs=1e-9), (k, i, j)
            want = etas[sent][j] + 1.0 * (t - sent * dt)  # v_0^d = 1 m/s
            assert predicted[0, e] == pytest.approx(want, abs=1e-9), (k, i, j)


def test_lossy_edges_lose_their_share_of_packets() -> None:
    sc = get_scenario("chain5_lossy")
    core = FleetCore(sc, 8)
    state = core.initial_state(np.random.default_rng(2))
    for _ in range(300):
        state, _ = core.step(state, np.zeros((8, 5, 2)))
    lost, sent = state.aux["graph_lost"].sum(), state.aux["graph_sent"].sum()
    assert sent == 8 * 7 * 300  # 7 edges: 1, 2, 3 hear two neighbours, 4 hears one
    assert lost / sent == pytest.approx(0.3, abs=0.015)


# --------------------------------------------------------------------------- the star
def test_explicit_star_reproduces_s4_bit_for_bit() -> None:
    """The star written as an adjacency (the graph's code path, perfect links) gives the
    default star's observations, rewards and states byte for byte (S10)."""
    base = get_scenario("fleet5")
    n = base.n_vehicles
    star = tuple(tuple(1.0 if (j == 0 and i > 0) else 0.0 for j in range(n)) for i in range(n))
    graph = dataclasses.replace(base, coordination=Coordination(topology=star))
    assert "coordination" not in scenario_dict(base)
    assert FleetCore(graph).graph is not None and FleetCore(base).graph is None
    envs = [CoordPFParallelEnv(sc) for sc in (base, graph)]
    d = envs[0].task.obs_dim  # graph mode appends one neighbour slot (3 entries)
    assert envs[1].task.obs_names[d:] == ("nbr0_ds", "nbr0_age", "nbr0_w")

    def own(state: np.ndarray) -> bytes:  # the graph's state without the slots
        obs = state[:n * (d + 3)].reshape(n, d + 3)[:, :d]
        return np.concatenate([obs.ravel(), state[n * (d + 3):]]).tobytes()

    outs = [env.reset(seed=3)[0] for env in envs]
    assert all(np.array_equal(outs[0][a], outs[1][a][:d]) for a in outs[0])
    rng = np.random.default_rng(4)
    for _ in range(80):
        act = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32)
        res = [env.step({a: act[i] for i, a in enumerate(env.agents)}) for env in envs]
        for a in res[0][0]:
            assert res[0][0][a].tobytes() == res[1][0][a][:d].tobytes()
            assert res[0][1][a] == res[1][1][a]
        assert envs[0].state().tobytes() == own(envs[1].state())


# --------------------------------------------------------------------------- PI
def _steady(sc: object) -> tuple[float, float]:
    """(final Delta s of the follower, its k_I zeta) under the reference controller."""
    core = FleetCore(sc, 1)  # type: ignore[arg-type]
    policy = lyapunov_policy(sc)  # type: ignore[arg-type]
    state = core.initial_state(np.random.default_rng(0))
    ev = core.evaluate(state)
    n = core.n
    for _ in range(core.scenario.max_steps):
        act = policy.predict(ev.obs.reshape(n, -1))[0]
        state, _, ev = core.advance(state, act.reshape(1, n, 2))
    zeta = state.aux["zeta"][0, 1] if "zeta" in state.aux else 0.0
    return float(ev.frame.obs.delta_s[0, 1]), float(core.scenario.coordination.k_i * zeta)


def _balance(c: float, k_v: float, k4: float, integral: float) -> float:
    """The steady Delta s on a line when the leader's target runs c faster than v_1^d and
    the follower's integral term is held at ``integral``: the speed loop holds v - v^d =
    v^d'/k4 with v^d' = -(2/pi) k_v c / (1 + Delta s^2), so
    (2/pi) k_v atan(Delta s) + integral = c (1 + (2/pi) k_v / (k4 (1 + Delta s^2))).
    Solved by bisection."""
    def f(x: float) -> float:
        return (TWO_OVER_PI * k_v * math.atan(x) + integral
                - c * (1.0 + TWO_OVER_PI * k_v / (k4 * (1.0 + x * x))))
    lo, hi = -10.0, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_pi_removes_the_steady_coordination_error() -> None:
    """A current only the leader feels (its target runs at v_1^d + 0.2 m/s): the
    proportional law keeps the closed-form Delta s (0.909 m), PI drives it below 0.01 m
    with k_I zeta at c (1 + (2/pi) k_v / k4); with the integrator clamped below that,
    Delta s settles where the clamp leaves it."""
    sc = get_scenario("leader_current")
    c, k_v, k4 = 0.2, sc.k_v, LyapunovGains().k4
    ds_p, _ = _steady(dataclasses.replace(sc, coordination=Coordination()))
    assert ds_p == pytest.approx(_balance(c, k_v, k4, 0.0), abs=1e-3)
    assert ds_p == pytest.approx(0.909, abs=2e-3)
    ds_pi, integral = _steady(sc)
    assert abs(ds_pi) < 0.01
    assert integral == pytest.approx(c * (1.0 + TWO_OVER_PI * k_v / k4), abs=1e-3)
    clamped = dataclasses.replace(sc, coordination=Coordination(k_i=0.02, zeta_max=0.15))
    ds_c, integral_c = _steady(clamped)
    assert integral_c == pytest.approx(0.15, abs=1e-12)
    assert ds_c == pytest.approx(_balance(c, k_v, k4, 0.15), abs=1e-3)


# --------------------------------------------------------------------------- separation
def _brute_min(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.full(x.shape[0], math.inf)
    for t in range(x.shape[0]):
        for i in range(x.shape[1]):
            for j in range(x.shape[1]):
                if i != j:
                    out[t] = min(out[t], math.hypot(x[t, i] - x[t, j], y[t, i] - y[t, j]))
    return out


def test_separation_against_brute_force() -> None:
    rng = np.random.default_rng(5)
    x, y = rng.normal(0, 3, (40, 5)), rng.normal(0, 3, (40, 5))
    np.testing.assert_allclose(separation(x, y), _brute_min(x, y), rtol=1e-15)
    assert np.isinf(separation(x[:, :1], y[:, :1])).all()


def test_swap_preset_loses_separation() -> None:
    """The classical law ignores the other vehicles: the followers crossing over pass
    within the 2 m radius; the metrics count the steps, as brute force does."""
    sc = get_scenario("swap3")
    traj = simulate(sc, lyapunov_policy(sc), seed=0)
    m = episode_metrics(traj, sc.separation)
    d = _brute_min(traj.x, traj.y)
    assert m["min_separation"] == pytest.approx(float(d.min()), rel=1e-15)
    assert m["separation_losses"] == float(np.count_nonzero(d < 2.0)) > 0
    assert episode_metrics(traj)["separation_losses"] == 0.0


# --------------------------------------------------------------------------- floors, checkers
def test_lossy_chain_converges() -> None:
    """chain5_lossy: the consensus law converges over a chain losing 30 % per edge."""
    sc = get_scenario("chain5_lossy")
    traj = simulate(sc, lyapunov_policy(sc), seed=0)
    assert not traj.terminated
    assert episode_metrics(traj)["formation_final"] < 1e-2


@pytest.mark.parametrize("name", GRAPH_PRESETS)
def test_gymnasium_check_env_on_graph_presets(name: str) -> None:
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    from coordpf_env.registration import FLEET_ID, register_envs

    register_envs()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NEWER_VERSION_NOTICE)
        check_env(gymnasium.make(FLEET_ID, scenario=name).unwrapped)


def test_lossy_graph_observes_the_age_of_information() -> None:
    from coordpf_env.observation import observation_names

    assert observation_names(SCENARIOS["chain5_lossy"])[-7] == "aoi"  # then 2 slots
    assert "aoi" not in observation_names(SCENARIOS["ring5"])


# --------------------------------------------------------------------------- validation
BAD = {  # Coordination fields, fleet size, the error's pattern
    "topology name": (dict(topology="tree"), 3, "Coordination.topology"),
    "wrong shape": (dict(topology=((0.0, 0.0), (1.0, 0.0))), 3, r"N x N adjacency for N = 3"),
    "not square": (dict(topology=((0.0, 1.0),)), 3, "Coordination.topology"),
    "negative weight": (dict(topology=((0, 0, 0), (1, 0, 0), (-1, 1, 0))), 3,
                        r"topology\[2\]\[0\].*>= 0"),
    "self loop": (dict(topology=((0, 0, 0), (1, 1, 0), (1, 0, 0))), 3, r"topology\[1\]\[1\]"),
    "leader hears": (dict(topology=((0, 1, 0), (1, 0, 0), (1, 0, 0))), 3,
                     "leader hears nobody"),
    "deaf follower": (dict(topology=((0, 0, 0), (1, 0, 0), (0, 0, 0))), 3,
                      r"follower 2 hears nobody"),
    "deaf vehicle": (dict(topology=((0, 1, 0), (1, 0, 0), (0, 0, 0)), leader=False), 3,
                     r"vehicle 2 hears nobody"),
    "edge not in the graph": (dict(topology="chain", edge_links=((0, 1, Link()),)), 3,
                              r"edge_links\[0\]"),
    "unreached": (dict(topology=((0, 0, 0, 0), (1, 0, 0, 0), (0, 0, 0, 1), (0, 0, 1, 0))), 4,
                  "reach every vehicle"),
    "edge item": (dict(edge_links=((1, 0),)), 3, r"edge_links\[0\]"),
    "nan weight": (dict(topology=((0, 0, 0), (math.nan, 0, 0), (1, 0, 0))), 3,
                   r"topology\[1\]\[0\]"),
    "negative k_i": (dict(k_i=-0.1), 3, "Coordination.k_i"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_graphs_raise_naming_the_field(case: str) -> None:
    kwargs, n, pattern = BAD[case]
    offsets = (0.0, 5.0, -5.0, 10.0)[:n]
    with pytest.raises(ValueError, match=pattern):
        get_scenario("line", offsets=offsets, coordination=Coordination(**kwargs))


def test_integral_and_leaderless_speed_bounds_are_checked() -> None:
    with pytest.raises(ValueError, match=r"k_v \+ zeta_max"):
        get_scenario("line", k_v=0.5, coordination=Coordination(k_i=0.1, zeta_max=0.6))
    # the paper's follower runs outside its circle (1 - d kappa = 1.14): k_v = 1.05 suits
    # it, but not vehicle 0 running the follower law on v_0^d = 1 m/s
    ok = get_scenario("paper", k_v=1.05, limits=VehicleLimits(v_max=3.0))
    with pytest.raises(ValueError, match="leaderless"):
        dataclasses.replace(ok, coordination=Coordination(topology="chain", leader=False))


def test_coordination_round_trips_through_its_json_description() -> None:
    import json

    from coordpf_env.graphs import coordination_from_dict

    coord = Coordination(topology=((0, 0, 0), (2, 0, 1), (1, 1, 0)), link=Link(loss=0.2),
                         edge_links=((2, 1, Link(period=0.5, latency=0.2)),), k_i=0.02,
                         zeta_max=0.3)
    sc = get_scenario("line", coordination=coord)
    doc = json.loads(json.dumps(scenario_dict(sc)))["coordination"]
    assert coordination_from_dict(doc) == coord
    with pytest.raises(ValueError, match="unknown field"):
        coordination_from_dict({"topology": "chain", "gain": 1.0})
    with pytest.raises(ValueError, match=r"coordination.edge_links\[0\]"):
        coordination_from_dict({"edge_links": [[1, 0, 3.0]]})
