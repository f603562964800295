"""The one action path: normalised actions in, the S8c actuator inside the compiled step,
physical commands only at the edges (coordpf_env.actions, step_kernel.commands)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.backstepping import BacksteppingController
from baselines.lyapunov import LyapunovController
from coordpf_env.actions import check_finite_rows, input_scale, normalised_action
from coordpf_env.conditions import Actuation, Conditions
from coordpf_env.env import parallel_env
from coordpf_env.observation import observation_names
from coordpf_env.scenario import VehicleLimits, get_scenario
from coordpf_env.task import FleetTask


def _actuated(time_constant: float, rate_max: float | None, a_max: float = 1.0):
    return get_scenario("paper", limits=VehicleLimits(a_max=a_max, r_max=0.5, v_max=2.0),
                        conditions=Conditions(actuation=Actuation(time_constant, rate_max)))


@pytest.mark.parametrize(("tau", "rate"), [(0.5, 2.0), (0.5, None), (0.0, 1.5)])
def test_the_compiled_actuator_is_the_documented_law(tau: float, rate: float | None) -> None:
    """Applied u_k = u_{k-1} + (1 - exp(-dt/tau)) (c_k - u_{k-1}) (u_k = c_k without a lag),
    then its change limited to rate_max dt; the physical command is u_k times the limits;
    computed here in plain Python, step by step."""
    sc = _actuated(tau, rate, a_max=2.0)
    task = FleetTask(sc, 2)
    state, _, _ = task.reset(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    prev = np.zeros((2, 2, 2))
    for _ in range(30):
        action = rng.uniform(-1.4, 1.4, (2, 2, 2))
        res = task.step(state, action)
        c = np.clip(action, -1.0, 1.0)
        want = np.empty_like(prev)
        for idx in np.ndindex(prev.shape):
            u = (prev[idx] + (1.0 - math.exp(-sc.dt / tau)) * (c[idx] - prev[idx])
                 if tau > 0 else c[idx])
            if rate is not None:
                u = prev[idx] + min(max(u - prev[idx], -rate * sc.dt), rate * sc.dt)
            want[idx] = u
        np.testing.assert_allclose(res.state.aux["applied"], want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(res.accel, want[..., 0] * 2.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(res.yaw_rate, want[..., 1] * 0.5, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(res.action, c)  # the reward charges the command
        prev = want
        state = res.state


def test_the_actuator_state_is_a_value() -> None:
    """A step returns a new applied command and never changes the old state's."""
    task = FleetTask(_actuated(0.5, 2.0), 1)
    state, _, _ = task.reset(np.random.default_rng(0))
    before = state.aux["applied"].copy()
    res = task.step(state, np.ones((1, 2, 2)))
    np.testing.assert_array_equal(state.aux["applied"], before)
    assert not np.array_equal(res.state.aux["applied"], before)


@pytest.mark.parametrize("name", ["paper", "paper_dynamic", "paper_auv"])
def test_commands_are_the_clipped_action_times_the_input_scale(name: str) -> None:
    sc = get_scenario(name)
    task = FleetTask(sc, 3)
    state, _, _ = task.reset(np.random.default_rng(0))
    action = np.random.default_rng(2).uniform(-1.5, 1.5, (3, 2, 2))
    res = task.step(state, action)
    m0, m1 = input_scale(sc)
    assert (m0, m1) == ((sc.limits.a_max, sc.limits.r_max) if name == "paper"
                        else sc.vehicle.input_bounds())
    np.testing.assert_array_equal(res.accel, np.clip(action[..., 0], -1, 1) * m0)
    np.testing.assert_array_equal(res.yaw_rate, np.clip(action[..., 1], -1, 1) * m1)


@pytest.mark.parametrize("name", ["paper", "paper_auv"])
def test_physical_commands_become_actions_by_one_rule(name: str) -> None:
    """The env's action_from_command and the baselines' predict share the normalisation:
    command / scale, clipped, float32."""
    sc = get_scenario(name)
    env = parallel_env(name)
    obs, _ = env.reset(seed=0)
    batch = np.stack(list(obs.values()))
    if name == "paper":
        ctrl: LyapunovController | BacksteppingController = LyapunovController(
            limits=sc.limits, names=observation_names(sc))
    else:
        ctrl = BacksteppingController(sc)
    c0, c1 = ctrl.command(batch)
    got = env.action_from_command(c0, c1)
    scale = np.array(input_scale(sc))
    want = np.clip(np.stack([c0, c1], axis=-1) / scale, -1.0, 1.0).astype(np.float32)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(ctrl.predict(batch)[0], want)
    assert normalised_action(3.0 * scale[0], 0.0, tuple(scale))[0] == 1.0


def test_the_first_non_finite_live_row_is_named() -> None:
    acts = np.zeros((3, 2, 2))
    acts[0, 1, 0] = np.nan  # not live: ignored
    acts[2, 0, 1] = np.inf
    live = np.array([False, True, True])[:, None]
    with pytest.raises(ValueError, match=r"row \(2, 0\) must be finite"):
        check_finite_rows(acts, lambda k: f"row {k}", live)
    check_finite_rows(acts[:2], lambda k: f"row {k}", live[:2])  # the NaN row is not live
