"""Operating conditions (SPEC S8): each model against an independent computation.

Bit-identity of the "off" settings with the ideal world, the current's kinematics and
fields, the Gauss-Markov statistics, measurements (bias and noise) that the
observation and the on-board rabbit see while metrics see the truth, the actuator's
lag and rate limit in closed form, the sigma_1 link's schedule, prediction and loss
statistics, and seeding (a world's draws do not depend on the batch).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from baselines.lyapunov import LyapunovGains, lyapunov_policy
from coordpf_env.conditions import (
    Actuation,
    Conditions,
    ConstantCurrent,
    GaussMarkovCurrent,
    Link,
    Sensing,
    ShearCurrent,
    VortexCurrent,
)
from coordpf_env.core import SIGMA, FleetState
from coordpf_env.env import parallel_env
from coordpf_env.episode import run_episodes
from coordpf_env.realised import RealisedConditions
from coordpf_env.scenario import SCENARIOS, Scenario, config_hash, get_scenario
from coordpf_env.simulate import simulate
from coordpf_env.speed import ConstantSpeed
from coordpf_env.task import FleetTask

FIELDS = ("x", "y", "psi", "v", "s_e", "y_e", "psi_e", "delta_s", "v_d", "formation_error",
          "accel", "yaw_rate", "reward")


def under(name: str, **parts: object) -> Scenario:
    sc = get_scenario(name)
    return dataclasses.replace(sc, conditions=Conditions(**parts))  # type: ignore[arg-type]


def unsaturated(sc: Scenario) -> Scenario:
    return dataclasses.replace(sc, limits=dataclasses.replace(sc.limits, a_max=50.0,
                                                              r_max=50.0))


class Constant:
    """A policy that always commands the same normalised action."""

    def __init__(self, action: tuple[float, float]) -> None:
        self.action = np.asarray(action, dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.broadcast_to(self.action, (*np.shape(observation)[:-1], 2)).copy(), state


# --------------------------------------------------------------------------- off = ideal
@pytest.mark.parametrize("name", ["paper", "varying_speed"])
@pytest.mark.parametrize("cond", [
    Conditions(),
    Conditions(link=Link(period=0.0, latency=0.0, loss=0.0)),
    Conditions(current=ConstantCurrent(0.0, 1.0), sensing=Sensing(), actuation=Actuation()),
], ids=["empty", "link0", "zeros"])
def test_conditions_off_are_bit_identical(name: str, cond: Conditions) -> None:
    """S8: T_c = 0, tau_c = 0, p = 0 (and zero current/noise/lag) is the ideal world exactly."""
    ideal = simulate(get_scenario(name), lyapunov_policy(name), seed=3)
    sc = dataclasses.replace(get_scenario(name), conditions=cond)
    other = simulate(sc, lyapunov_policy(sc), seed=3)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(ideal, f), getattr(other, f), err_msg=f)


def test_ideal_config_hashes_are_unchanged() -> None:
    assert config_hash(get_scenario("paper")) == "b0d86bf22fdd"
    assert config_hash(SCENARIOS["paper_current"]) != config_hash(SCENARIOS["paper"])


# --------------------------------------------------------------------------- S8a currents
def test_current_adds_to_the_ground_velocity_only() -> None:
    sc = under("circle", current=VortexCurrent(peak_speed=0.4, center=(3.0, -2.0),
                                               core_radius=15.0))
    core, ideal = FleetTask(sc, 4).core, FleetTask(get_scenario("circle"), 4).core
    state = core.initial_state(np.random.default_rng(0))
    a, r = np.full((4, 3), 0.3), np.full((4, 3), -0.2)
    assert core.realised is not None
    with_w = core.derivative(state.q, a, r, aux=state.aux)
    without = ideal.derivative(state.q, a, r)
    # Lamb-Oseen, written out: u(r) = G / (2 pi r) (1 - exp(-r^2 / r0^2)), peak at 1.12091 r0
    r0 = 15.0 / 1.12091
    gamma = 0.4 * 2 * math.pi * 15.0 / (1 - math.exp(-(15.0 / r0) ** 2))
    dx, dy = state.q[0] - 3.0, state.q[1] + 2.0
    rad = np.hypot(dx, dy)
    u = gamma / (2 * math.pi * rad) * (1 - np.exp(-(rad / r0) ** 2))
    np.testing.assert_allclose(with_w[0] - without[0], -u * dy / rad, rtol=1e-4, atol=1e-12)
    np.testing.assert_allclose(with_w[1] - without[1], u * dx / rad, rtol=1e-4, atol=1e-12)
    np.testing.assert_array_equal(with_w[2:], without[2:])  # heading, speed, rabbit: unchanged


def test_vortex_peaks_at_its_core_radius() -> None:
    vortex = VortexCurrent(peak_speed=0.3, center=(1.0, 2.0), core_radius=8.0, clockwise=True)
    rr = np.linspace(0.0, 40.0, 40_001)
    x, y = 1.0 + rr[None, :], np.full((1, rr.size), 2.0)
    wx, wy = vortex.velocity(x, y, np.zeros((1, 1)), np.zeros((1, 1)))
    speed = np.hypot(wx, wy)[0]
    assert abs(speed.max() - 0.3) < 1e-6 and abs(rr[speed.argmax()] - 8.0) < 2e-3
    assert np.all(np.abs(wx[0]) < 1e-15) and np.all(wy[0, 1:] < 0)  # tangential, clockwise
    assert np.all(np.isfinite(speed)) and speed[0] == 0.0


def test_shear_current_formula() -> None:
    shear = ShearCurrent(speed=0.1, direction=math.pi / 2, gradient=0.01, origin=(5.0, 0.0),
                         max_flow=0.3)
    x = np.array([[5.0, 0.0, 25.0, -100.0]])  # left of a northward flow is -x
    wx, wy = shear.velocity(x, np.zeros_like(x), np.zeros((1, 1)), np.zeros((1, 1)))
    expected = np.clip(0.1 + 0.01 * (5.0 - x[0]), -0.3, 0.3)
    np.testing.assert_allclose(wy[0], expected, atol=1e-15)
    np.testing.assert_allclose(wx[0], 0.0, atol=1e-15)


def cross_current_offset(w_n: float, v: float, g: LyapunovGains) -> float:
    """S8a's steady cross-track offset of the S5 law on a straight path, solved by
    bisection from the balance written out here (docs/maths.md, S8a): with
    sin psi_e = -w_n / v, delta = -theta_a tanh(k_delta y_e) and the law's still-water
    y_e' = v sin psi_e = -w_n in its delta-dot,
    theta_a k_delta sech^2(k_delta y_e) w_n = k2 (psi_e - delta) + gamma y_e v sd(psi_e, delta)."""
    psi = -math.asin(w_n / v)

    def residual(y: float) -> float:
        delta = -g.theta_a * math.tanh(g.k_delta * y)
        sd = (math.sin(psi) - math.sin(delta)) / (psi - delta)
        return (g.theta_a * g.k_delta * w_n / math.cosh(g.k_delta * y) ** 2
                - g.k2 * (psi - delta) - g.gamma * y * v * sd)

    lo, hi = 0.0, 5.0  # residual(0) = theta_a k_delta w_n - k2 psi > 0 > residual(5)
    assert residual(lo) > 0.0 > residual(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if residual(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_the_paper_law_keeps_a_steady_offset_in_a_cross_current() -> None:
    """S8a: unaware of w, the law settles with its heading crabbed by sin psi_e = -w_n / v
    (the equilibrium of y_e' = v sin psi_e + w_n = 0) and at the cross-track offset of the
    yaw law's balance, delta-dot term included: 0.2021 m at 0.2 m/s."""
    w = 0.2
    sc = unsaturated(under("line", current=ConstantCurrent(speed=w, direction=math.pi / 2)))
    traj = simulate(sc, lyapunov_policy(sc), seed=0)
    assert not traj.terminated
    end = slice(-50, None)
    np.testing.assert_allclose(np.sin(traj.psi_e[end]), -w / traj.v[end], atol=2e-3)
    offset = cross_current_offset(w, 1.0, LyapunovGains())
    assert offset == pytest.approx(0.2021049, abs=1e-7)
    np.testing.assert_allclose(traj.y_e[-1], offset, atol=1e-6)  # every vehicle, to 1 um
    ideal_sc = unsaturated(get_scenario("line"))
    ideal = simulate(ideal_sc, lyapunov_policy(ideal_sc), seed=0)
    assert np.all(np.abs(ideal.y_e[-1]) < 1e-3)


def test_gauss_markov_statistics() -> None:
    c = GaussMarkovCurrent(speed=0.3, direction=1.0, speed_std=0.05, direction_std=0.2,
                           time_constant=20.0)
    dt, w = 0.5, 4000
    rc = RealisedConditions(Conditions(current=c), 2, dt, ConstantSpeed(1.0))
    aux = rc.initial(np.random.default_rng(1), w, np.zeros(w))
    samples = [aux["current"]]
    for k in range(1, 41):
        aux = rc.advance(aux, np.full(w, k * dt), np.full(w, k), np.zeros(w))
        samples.append(aux["current"])
    s = np.array(samples)  # (T, W, 2)
    np.testing.assert_allclose(s.mean(axis=(0, 1)), [0.3, 1.0], atol=0.01)
    np.testing.assert_allclose(s.std(axis=1).mean(axis=0), [0.05, 0.2], rtol=0.05)
    lag = 10  # autocorrelation over 5 s: exp(-5 / 20)
    dev = s - np.array([0.3, 1.0])
    rho = (dev[:-lag] * dev[lag:]).mean(axis=(0, 1)) / (dev**2).mean(axis=(0, 1))
    np.testing.assert_allclose(rho, math.exp(-lag * dt / 20.0), atol=0.04)


# --------------------------------------------------------------------------- S8b sensing
def _frames(sc: Scenario, policy, seed: int = 0):
    task = FleetTask(sc, 1)
    results = []
    traj = run_episodes(task, policy, task.core.initial_state(np.random.default_rng(seed)),
                        on_step=results.append)[0]
    return task, traj, results


def test_a_position_bias_moves_the_true_vehicle_off_the_path() -> None:
    """The rabbit and the controller see the measured pose: the measured errors go to 0
    and the true pose sits at minus the bias (metrics use the truth)."""
    bias = (1.0, -0.5)  # the line runs along +x: along-track +1, cross-track -0.5
    sc = unsaturated(under("line", sensing=Sensing(position_bias=bias)))
    _, traj, results = _frames(sc, lyapunov_policy(sc))
    assert not traj.terminated
    last = results[-1].frame
    np.testing.assert_allclose(last.measured.s_e, 0.0, atol=1e-3)
    np.testing.assert_allclose(last.measured.y_e, 0.0, atol=1e-3)
    np.testing.assert_allclose(traj.s_e[-1], -bias[0], atol=1e-3)
    np.testing.assert_allclose(traj.y_e[-1], -bias[1], atol=1e-3)


def test_sensing_noise_enters_the_observation_not_the_truth() -> None:
    sc = under("circle", sensing=Sensing(position_std=0.5, heading_std=0.05, speed_std=0.1))
    task, traj, results = _frames(sc, lyapunov_policy(sc))
    ex, ey = traj.conditions["sensing_error_x"], traj.conditions["sensing_error_y"]
    assert ex.shape == traj.x.shape
    for e, std in ((ex, 0.5), (ey, 0.5), (traj.conditions["sensing_error_psi"], 0.05),
                   (traj.conditions["sensing_error_v"], 0.1)):
        assert abs(e.std() / std - 1) < 0.05 and abs(e.mean()) < 0.05 * std
        corr = np.corrcoef(e[:-1].ravel(), e[1:].ravel())[0, 1]
        assert abs(corr) < 0.05  # white in time
    # measured minus true errors = the position error in the target's frame (independent)
    for k in (10, 200, 500):
        res = results[k - 1]
        theta = res.frame.target_theta[0]
        ex_k, ey_k = ex[k], ey[k]
        np.testing.assert_allclose(res.frame.measured.y_e[0] - res.frame.obs.y_e[0],
                                   -ex_k * np.sin(theta) + ey_k * np.cos(theta), atol=1e-9)
        np.testing.assert_allclose(res.frame.measured.v[0] - res.frame.obs.v[0],
                                   traj.conditions["sensing_error_v"][k], atol=1e-12)


# --------------------------------------------------------------------------- S8c actuation
@pytest.mark.parametrize("tau,rate", [(0.5, None), (0.0, 1.5), (0.3, 2.0)])
def test_actuator_lag_and_rate_limit_in_closed_form(tau: float, rate: float | None) -> None:
    sc = under("line", actuation=Actuation(time_constant=tau, rate_max=rate))
    _, traj, _ = _frames(sc, Constant((1.0, -0.6)))
    dt, k = sc.dt, np.arange(1, 31)
    # the policy's float32 actions, as the task receives them
    for col, target, bound in ((0, 1.0, sc.limits.a_max),
                               (1, float(np.float32(-0.6)), sc.limits.r_max)):
        u, expected = 0.0, []
        for _ in k:  # the discrete lag, then the rate limit, written out
            nxt = u + (1 - math.exp(-dt / tau)) * (target - u) if tau > 0 else target
            if rate is not None:
                nxt = u + max(-rate * dt, min(rate * dt, nxt - u))
            u = nxt
            expected.append(u)
        applied = (traj.accel if col == 0 else traj.yaw_rate)[:30, 0] / bound
        np.testing.assert_allclose(applied, expected, rtol=1e-12, atol=1e-15)
        key = "applied_accel" if col == 0 else "applied_yaw_rate"
        np.testing.assert_allclose(traj.conditions[key][1:31, 0], expected, atol=1e-15)


# --------------------------------------------------------------------------- S8d link
def test_link_schedule_prediction_and_age_of_information() -> None:
    """sigma_1 every 0.5 s, 0.3 s latency, dt = 0.1 s: the held packet is the last one sent
    at t_s = 0.5 k with t_s + 0.3 <= t (t_s = 0 at the start); Delta s on the straight line
    is sigma_1(t_s) + v_1^d (t - t_s) + b_i - sigma_i (every stretch is 1)."""
    sc = under("line", link=Link(period=0.5, latency=0.3))
    task, traj, results = _frames(sc, lyapunov_policy(sc))
    sigma = np.array([r.state.q[SIGMA][0] for r in results])  # (T, N) after each step
    sigma1 = np.concatenate([[task.core.initial_state(np.random.default_rng(0)).q[SIGMA][0, 0]],
                             sigma[:, 0]])
    for j, res in enumerate(results[:80], start=1):
        t = j * sc.dt
        sends = [0.0] + [0.5 * m for m in range(1, 200) if 0.5 * m + 0.3 <= t + 1e-9]
        t_s = sends[-1]
        aoi = res.frame.measured.aoi[0]
        np.testing.assert_allclose(aoi[1:], t - t_s, atol=1e-9)
        assert aoi[0] == 0.0
        sent_at = round(t_s / sc.dt)
        expected = sigma1[sent_at] + 1.0 * (t - t_s) + 0.0 - sigma[j - 1, 1:]
        np.testing.assert_allclose(res.frame.measured.delta_s[0, 1:], expected, atol=1e-9)
        np.testing.assert_allclose(res.frame.obs.delta_s[0, 1:], sigma[j - 1, 0] - sigma[j - 1, 1:],
                                   atol=1e-9)
    assert traj.conditions["aoi"].shape == traj.x.shape


def _link_run(link: Link, worlds: int = 400, steps: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """(lost (steps, W, N) bool, sent (steps, W) bool) for a period-0 link."""
    rc = RealisedConditions(Conditions(link=link), 3, 0.1, ConstantSpeed(1.0))
    aux = rc.initial(np.random.default_rng(7), worlds, np.zeros(worlds))
    lost, prev = [], aux["lost"]
    for k in range(1, steps + 1):
        aux = rc.advance(aux, np.full(worlds, k * 0.1), np.full(worlds, k), np.zeros(worlds))
        lost.append(aux["lost"] - prev)
        prev = aux["lost"]
    return np.array(lost, dtype=bool), aux["sent"]


def test_bernoulli_losses() -> None:
    lost, sent = _link_run(Link(loss=0.3))
    assert np.all(sent == 300)
    assert not lost[..., 0].any()  # the leader keeps its own datum
    assert abs(lost[..., 1:].mean() - 0.3) < 0.01
    f = lost[..., 1:]
    joint = (f[:-1] & f[1:]).mean()
    assert abs(joint - 0.09) < 0.01  # independent in time
    assert abs((f[..., 0] & f[..., 1]).mean() - 0.09) < 0.01  # independent across links


def test_gilbert_elliott_bursts() -> None:
    lost, _ = _link_run(Link(loss=0.3, burst=4.0))
    f = lost[..., 1:]
    assert abs(f.mean() - 0.3) < 0.02
    runs = []  # lengths of maximal runs of losses (independent counting)
    for series in f.reshape(f.shape[0], -1).T:
        n = 0
        for x in series:
            if x:
                n += 1
            elif n:
                runs.append(n)
                n = 0
    assert abs(np.mean(runs) - 4.0) < 0.25


def test_lossy_link_degrades_the_observed_datum() -> None:
    sc = SCENARIOS["paper_lossy"]
    traj = simulate(sc, lyapunov_policy(sc), seed=0)
    aoi = traj.conditions["aoi"][:, 1]
    assert aoi.max() > 0.8  # a burst: at least one packet lost after the 0.3 s latency
    assert traj.conditions["packets_lost"][-1, 1] > 0
    assert traj.conditions["packets_lost"][-1, 0] == 0


# --------------------------------------------------------------------------- seeding, views
def test_a_world_does_not_depend_on_its_batch() -> None:
    sc = SCENARIOS["paper_harsh"]
    single = FleetTask(sc, 1)
    one = run_episodes(single, lyapunov_policy(sc),
                       single.core.initial_state(np.random.default_rng(11)))[0]
    batch = FleetTask(sc, 3)
    state = FleetState.concatenate([batch.core.initial_state(np.random.default_rng(s), 1)
                                    for s in (5, 11, 6)])
    many = run_episodes(batch, lyapunov_policy(sc), state)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(one, f), getattr(many[1], f), err_msg=f)
    for k in one.conditions:
        np.testing.assert_array_equal(one.conditions[k], many[1].conditions[k], err_msg=k)
    assert not np.array_equal(many[0].x, many[1].x)


def test_seeded_episodes_are_bit_identical_and_infos_carry_the_conditions() -> None:
    def episode(seed: int) -> list:
        env = parallel_env("paper_harsh")
        obs, infos = env.reset(seed=seed)
        keys = {a: set(i) for a, i in infos.items()}
        out = [obs]
        policy = lyapunov_policy(env)
        for _ in range(60):
            act, _ = policy.predict(np.stack([obs[a] for a in env.agents]))
            obs, _, _, _, infos = env.step({a: act[i] for i, a in enumerate(env.agents)})
            assert {a: set(i) for a, i in infos.items()} == keys
            out.append(obs)
        for key in ("current_x", "sensing_error_psi", "applied_accel", "aoi",
                    "packet_received", "packets_lost"):
            assert key in infos["vehicle_1"]
        assert isinstance(infos["vehicle_1"]["packets_lost"], int)
        return out

    a, b, c = episode(4), episode(4), episode(5)
    assert all(np.array_equal(x[k], y[k]) for x, y in zip(a, b, strict=True) for k in x)
    assert not np.array_equal(a[-1]["vehicle_1"], c[-1]["vehicle_1"])


def test_observation_layout_adds_the_age_of_information() -> None:
    env = parallel_env("paper_lossy")
    assert env.observation_space("vehicle_0").shape == (11,)
    env_min = parallel_env("paper_lossy", minimal_obs=True)
    assert env_min.observation_space("vehicle_0").shape == (5,)
    assert parallel_env("paper_noisy").observation_space("vehicle_0").shape == (10,)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("make,match", [
    (lambda: Link(loss=1.0), r"Link.loss = 1.0: must be a finite number in \[0, 1\)"),
    (lambda: Link(loss=0.6, burst=1.2), r"Link.burst = 1.2: must be >= loss / \(1 - loss\)"),
    (lambda: Link(period=-0.5), r"Link.period = -0.5"),
    (lambda: Sensing(heading_std=-0.1), r"Sensing.heading_std = -0.1"),
    (lambda: Sensing(position_bias=(1.0,)), r"Sensing.position_bias"),
    (lambda: Actuation(rate_max=0.0), r"Actuation.rate_max = 0.0"),
    (lambda: ConstantCurrent(speed=float("nan")), r"ConstantCurrent.speed = nan"),
    (lambda: GaussMarkovCurrent(time_constant=0.0), r"GaussMarkovCurrent.time_constant = 0.0"),
    (lambda: ShearCurrent(speed=0.5, max_flow=0.2), r"ShearCurrent.speed = 0.5: must be <="),
    (lambda: VortexCurrent(clockwise=1), r"VortexCurrent.clockwise = 1: must be True or False"),
    (lambda: Conditions(current="strong"), r"Conditions.current = 'strong'"),
    (lambda: dataclasses.replace(get_scenario("paper"), conditions=Link()),
     r"Scenario.conditions = Link"),
])
def test_bad_conditions_raise_clear_errors(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("name", ["paper_current", "paper_harsh", "paper_lossy"])
def test_conditions_round_trip_through_their_json_description(name: str) -> None:
    """conditions_from_dict reads back what scenario_dict writes (and json can carry)."""
    import json

    from coordpf_env.conditions import conditions_from_dict
    from coordpf_env.scenario import scenario_dict

    sc = SCENARIOS[name]
    doc = json.loads(json.dumps(scenario_dict(sc)["conditions"]))
    assert conditions_from_dict(doc) == sc.conditions


@pytest.mark.parametrize("doc,match", [
    ({"current": {"type": "Tide", "speed": 0.1}}, r"conditions.current.type must be one of"),
    ({"wind": {}}, r"unknown part\(s\) \['wind'\]"),
    ({"link": {"type": "Sensing"}}, r"conditions.link.type must be 'Link'"),
    ({"sensing": {"noise": 1.0}}, r"bad conditions.sensing fields \['noise'\]"),
    ({"link": {"loss": 2.0}}, r"Link.loss = 2.0"),
])
def test_bad_condition_descriptions_raise_clear_errors(doc, match: str) -> None:
    from coordpf_env.conditions import conditions_from_dict

    with pytest.raises(ValueError, match=match):
        conditions_from_dict(doc)
