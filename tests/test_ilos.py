"""ILOS (baselines.ilos): the formulas by hand, convergence with the reference coordination,
the cross current it compensates and the paper's law does not (S8a), the integrator as
threaded policy state (run_episodes, SingleVehicleEnv, the vector env), and validation of
gains and specs."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from agents.policies import load_policy
from baselines.ilos import ILOSController, ILOSGains, ilos_policy, integrator_rate, los_angle
from baselines.lyapunov import LyapunovController, lyapunov_policy
from coordpf_env.conditions import Conditions, ConstantCurrent
from coordpf_env.core import PSI, FleetState
from coordpf_env.episode import run_episodes
from coordpf_env.gym_env import SingleVehicleEnv
from coordpf_env.metrics import Trajectory
from coordpf_env.observation import Obs, pack
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.simulate import simulate
from coordpf_env.task import FleetTask
from coordpf_env.vector import SingleVehicleVectorEnv

# one observation away from the path: s_e, y_e, psi_e, delta_s, v, kappa, dkappa, s_dot,
# v_d, v_d_dot
POINT = dict(s_e=0.3, y_e=1.5, psi_e=0.2, delta_s=0.7, v=1.2, kappa=0.02, dkappa=0.001,
             s_dot=1.1, v_d=1.0, v_d_dot=0.05)


def observation(**fields: float) -> np.ndarray:
    """One full observation (OBS_DIM,) from named fields (the rest from POINT)."""
    return pack(Obs(**{k: np.float64(v) for k, v in {**POINT, **fields}.items()}))


def hand_ilos(o: dict[str, float], y_int: float, delta: float, sigma: float, k_psi: float,
              k4: float) -> tuple[float, float, float]:
    """(a, r, y_int_dot) of ILOS written out with math (independent of baselines.ilos)."""
    e = o["y_e"] + sigma * y_int
    den = e * e + delta * delta
    chi = -math.atan(e / delta)
    y_int_dot = delta * o["y_e"] / den
    y_e_dot = -o["kappa"] * o["s_dot"] * o["s_e"] + o["v"] * math.sin(o["psi_e"])  # S2
    chi_dot = -delta * (y_e_dot + sigma * y_int_dot) / den
    heading_err = math.remainder(o["psi_e"] - chi, 2 * math.pi)
    r = o["kappa"] * o["s_dot"] + chi_dot - k_psi * heading_err
    a = o["v_d_dot"] - k4 * (o["v"] - o["v_d"])
    return a, r, y_int_dot


# ----------------------------------------------------------------- formulas by hand
@pytest.mark.parametrize("fields, y_int", [
    ({}, 0.0),
    ({}, 0.4),
    ({"y_e": -2.5, "psi_e": -0.4, "kappa": -0.03}, -1.2),
    ({"y_e": 5.0, "psi_e": 3.0}, 0.0),  # psi_e - chi_r = 4.19 > pi: the short way round
])
def test_command_matches_hand_computation(fields: dict[str, float], y_int: float) -> None:
    gains = ILOSGains(delta=2.0, sigma=0.5, k_psi=1.3, k4=0.8)
    ctrl = ILOSController(0.1, gains)
    a, r, rate = ctrl.command(observation(**fields), y_int)
    ha, hr, hrate = hand_ilos({**POINT, **fields}, y_int, 2.0, 0.5, 1.3, 0.8)
    assert float(a) == pytest.approx(ha, abs=1e-12)
    assert float(r) == pytest.approx(hr, abs=1e-12)
    assert float(rate) == pytest.approx(hrate, abs=1e-12)
    # predict: the same command in the action box, the integrator one Euler step on
    act, new = ctrl.predict(observation(**fields)[None], state=np.array([y_int]))
    limits = ctrl.limits
    np.testing.assert_allclose(act[0], np.clip([ha / limits.a_max, hr / limits.r_max], -1, 1),
                               atol=1e-6)
    np.testing.assert_allclose(new, [y_int + 0.1 * hrate], atol=1e-12)


def test_los_signs_left_positive() -> None:
    """y_e > 0 is left of the path (S2): the LOS angle and the yaw rate turn right."""
    assert los_angle(1.0, 0.0, 2.0, 0.5) == pytest.approx(-math.atan(0.5))
    assert los_angle(-1.0, 0.0, 2.0, 0.5) == pytest.approx(math.atan(0.5))
    ctrl = ILOSController(0.1)
    on_path = dict(s_e=0.0, psi_e=0.0, kappa=0.0, dkappa=0.0)
    _, r_left, _ = ctrl.command(observation(y_e=1.0, **on_path), 0.0)
    _, r_right, _ = ctrl.command(observation(y_e=-1.0, **on_path), 0.0)
    assert r_left < 0 < r_right  # clockwise back from the left, counter-clockwise from the right
    # the integrator grows while the vehicle is pushed left, and then aims right of the
    # path even at y_e = 0 (the crab against a leftward current)
    assert integrator_rate(1.0, 0.0, 2.0, 0.5) > 0
    assert los_angle(0.0, 1.0, 2.0, 0.5) == pytest.approx(-math.atan(0.25))
    _, r_crab, _ = ctrl.command(observation(y_e=0.0, **on_path), 1.0)
    assert r_crab < 0


# ----------------------------------------------------------------- convergence
@pytest.mark.parametrize("name, horizon", [("line", 40.0), ("circle", 40.0), ("paper", 60.0)])
def test_converges_in_still_water_with_coordination(name: str, horizon: float) -> None:
    sc = get_scenario(name, horizon=horizon)
    traj = simulate(sc, ilos_policy(sc), seed=0)
    assert not traj.terminated
    quarter = len(traj.t) * 3 // 4
    assert np.max(traj.formation_error[-1]) < 0.01, traj.formation_error[-1]
    assert np.max(np.abs(traj.y_e[quarter:])) < 0.05
    assert np.max(np.abs(traj.delta_s[-1])) < 0.05  # the S4 coordination converged too
    # it starts away from the formation: convergence is not the initial condition
    assert np.max(traj.formation_error[0]) > 1.0


# ----------------------------------------------------------------- S8a cross current
def late_cross_track(traj: Trajectory) -> np.ndarray:
    """Mean |y_e| per vehicle over the last quarter of the episode [m]."""
    return np.mean(np.abs(traj.y_e[len(traj.t) * 3 // 4:]), axis=0)


def cross_current_line(speed: float, direction: float) -> Scenario:
    return get_scenario("line", horizon=50.0,
                        conditions=Conditions(current=ConstantCurrent(speed, direction)))


@pytest.mark.parametrize("speed, direction", [(0.2, math.pi / 2), (0.3, -math.pi / 2)])
def test_ilos_removes_the_cross_current_offset_the_paper_law_keeps(speed: float,
                                                                   direction: float) -> None:
    """A line heading east under a steady current across it (S8a): the paper's law settles
    at a cross-track offset, ILOS holds the crab angle asin(w / v) on the path."""
    sc = cross_current_line(speed, direction)
    lyap = simulate(sc, lyapunov_policy(sc), seed=0)
    ilos = simulate(sc, ilos_policy(sc), seed=0)
    assert not lyap.terminated and not ilos.terminated
    kept, removed = late_cross_track(lyap), late_cross_track(ilos)
    assert np.all(kept > 0.5 * speed), kept  # measured 0.20 m at 0.2 m/s, 0.31 m at 0.3 m/s
    assert np.all(removed < 0.01), removed  # measured < 5e-4 m
    # the heading differs from the course by the crab angle, into the current
    crab = -math.copysign(1.0, direction) * np.arcsin(speed / ilos.v[-1])
    np.testing.assert_allclose(ilos.psi_e[-1], crab, atol=1e-3)


@pytest.mark.slow
def test_ilos_on_paper_current() -> None:
    """The paper's circle under its 0.2 m/s northward current: the current turns relative
    to the path, so ILOS tracks a slowly changing crab angle; still far inside the offset
    the paper's law keeps."""
    sc = get_scenario("paper_current")
    kept = late_cross_track(simulate(sc, lyapunov_policy(sc), seed=0))
    removed = late_cross_track(simulate(sc, ilos_policy(sc), seed=0))
    assert np.all(kept > 0.1), kept  # measured 0.196 m, 0.161 m
    assert np.all(removed < 0.2 * kept), (removed, kept)  # measured 0.011 m, 0.010 m


# ----------------------------------------------------------------- policy state
def test_episode_start_zeroes_the_integrator() -> None:
    ctrl = ILOSController(0.1)
    obs = np.stack([observation(), observation()])
    held = np.array([0.8, 0.8])
    act_a, new_a = ctrl.predict(obs, state=held, episode_start=np.array([True, False]))
    act_b, new_b = ctrl.predict(obs, state=held, episode_start=np.array([False, True]))
    assert not np.allclose(act_a, act_b)  # the pattern changes the actions
    np.testing.assert_array_equal(act_a[0], act_b[1])  # a started row is a zero state
    fresh, _ = ctrl.predict(obs[:1], state=None)
    np.testing.assert_array_equal(act_a[0], fresh[0])
    assert new_a[0] != new_a[1] and new_a[0] == new_b[1]


def test_bad_state_is_refused() -> None:
    ctrl = ILOSController(0.1)
    obs = np.stack([observation(), observation()])
    with pytest.raises(ValueError, match="ILOSController.predict state.*shape \\(2,\\)"):
        ctrl.predict(obs, state=np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        ctrl.predict(obs, state=np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="episode_start.*bool array of shape \\(2,\\)"):
        ctrl.predict(obs, state=None, episode_start=np.array([1, 0]))


class Spy:
    """Records what a policy is given (state, episode_start) and delegates to ILOS;
    the rows in ``wild`` get full throttle and no yaw instead (they leave the corridor)."""

    def __init__(self, inner: ILOSController, wild: slice | None = None) -> None:
        self.inner, self.wild = inner, wild
        self.starts: list[np.ndarray] = []
        self.given: list[Any] = []
        self.returned: list[Any] = []

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        assert episode_start is not None
        self.starts.append(np.array(episode_start))
        self.given.append(state)
        act, new = self.inner.predict(observation, state, episode_start)
        if self.wild is not None:
            act[self.wild] = (1.0, 0.0)
        self.returned.append(new)
        return act, new


def test_run_episodes_threads_and_resets_the_state_per_world() -> None:
    sc = get_scenario("line", horizon=40.0)
    n = sc.n_vehicles
    task = FleetTask(sc, 2)
    state = task.core.initial_state(np.random.default_rng(3), 2)
    state.q[PSI, 0] += math.pi / 2  # world 0 heads off its path, at full throttle
    alone = FleetState(state.q[:, 1:].copy(), state.t[1:].copy(), state.steps[1:].copy())
    spy = Spy(ilos_policy(sc), wild=slice(0, n))
    terminated: list[np.ndarray] = []
    trajs = run_episodes(task, spy, state, on_step=lambda res: terminated.append(
        res.terminated.copy()))
    assert trajs[0].terminated and not trajs[1].terminated
    assert spy.given[0] is None and spy.starts[0].all()
    for k in range(1, len(spy.starts)):
        assert spy.given[k] is spy.returned[k - 1]  # passed back unchanged
        np.testing.assert_array_equal(spy.starts[k], np.repeat(terminated[k - 1], n))
    assert sum(t[0] for t in terminated) >= 1  # world 0 was re-drawn at least once
    # world 1 is untouched by world 0's restarts: it equals its own single-world run
    solo = run_episodes(FleetTask(sc, 1), ilos_policy(sc), alone)[0]
    np.testing.assert_array_equal(trajs[1].x, solo.x)
    np.testing.assert_array_equal(trajs[1].yaw_rate, solo.yaw_rate)


def test_single_vehicle_env_threads_the_others_state() -> None:
    sc = get_scenario("line")
    spy = Spy(ilos_policy(sc))
    env = SingleVehicleEnv(sc, vehicle=1, others=spy)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, dtype=np.float32))
    assert [s.tolist() for s in spy.starts] == [[True] * 3, [False] * 3, [False] * 3,
                                                [True] * 3]
    assert spy.given[0] is None and spy.given[1] is spy.returned[0]
    assert spy.given[3] is None  # a reset forgets the state


def test_vector_env_resets_the_others_state_of_a_restarting_world() -> None:
    spy = Spy(ilos_policy(get_scenario("line")))
    env = SingleVehicleVectorEnv(2, "line", vehicle=0, others=spy, max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(6):  # 3 steps, the autoreset step, 2 steps of the next episode
        env.step(np.zeros((2, 2), dtype=np.float32))
    starts = [bool(s.all()) if s.all() or not s.any() else None for s in spy.starts]
    assert starts == [True, False, False, False, True, False]
    for k in range(1, 6):
        assert spy.given[k] is spy.returned[k - 1]
    env.reset(seed=0)
    env.step(np.zeros((2, 2), dtype=np.float32))
    assert spy.given[-1] is None and spy.starts[-1].all()


def test_stateless_policies_still_run() -> None:
    sc = get_scenario("line", horizon=2.0)
    traj = simulate(sc, LyapunovController(limits=sc.limits), seed=0)
    assert len(traj.t) == sc.max_steps + 1


# ----------------------------------------------------------------- validation
@pytest.mark.parametrize("field, value", [("delta", 0.0), ("sigma", -0.1), ("k_psi", math.nan),
                                          ("k4", 2e3), ("delta", True), ("sigma", "1")])
def test_bad_gains_name_the_field(field: str, value: Any) -> None:
    with pytest.raises(ValueError, match=f"ILOSGains.{field} = "):
        ILOSGains(**{field: value})


def test_bad_construction() -> None:
    with pytest.raises(ValueError, match="ILOSController.dt = 0.0"):
        ILOSController(0.0)
    with pytest.raises(ValueError, match="ilos_policy needs an env, a Scenario or a preset"):
        ilos_policy(42)
    with pytest.raises(ValueError, match="scenario must be one of"):
        ilos_policy("no_such_preset")


def test_policy_spec() -> None:
    sc = get_scenario("paper")
    pol = load_policy("ilos:delta=5,sigma=0.3", sc)
    assert isinstance(pol, ILOSController)
    assert (pol.gains.delta, pol.gains.sigma, pol.dt, pol.limits) == (5.0, 0.3, sc.dt, sc.limits)
    assert load_policy("ilos", "line").gains == ILOSGains()
    with pytest.raises(ValueError, match="'ilos:delta=0'.*ILOSGains.delta = 0.0"):
        load_policy("ilos:delta=0", sc)
    with pytest.raises(ValueError, match="unknown ILOSGains field.*\\['gamma'\\]"):
        load_policy("ilos:gamma=1", sc)
