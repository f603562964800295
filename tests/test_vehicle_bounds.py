"""SPEC S9 speed bounds: every box derived from a speed uses the model's motion bounds.

The bounds of :meth:`~coordpf_env.vehicles.VehicleModel.motion_bounds` are checked
against independent integrations of the test's own equations under adversarial input
histories, and the env's boxes (observation, state, positions) against the raw,
unclipped quantities of random-action episodes on the dynamic presets.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from coordpf_env.core import V, X, Y
from coordpf_env.env import parallel_env
from coordpf_env.observation import OBS_NAMES
from coordpf_env.scenario import get_scenario
from coordpf_env.task import FleetTask
from coordpf_env.vehicles import AUV3DOF, DynamicUnicycle
from tests.test_vehicles import _remus_rhs

DYNAMIC_PRESETS = ["paper_dynamic", "paper_auv", "auv_pipeline"]


def _bang_bang(rng: np.random.Generator, horizon: float, switches: int):
    """Piecewise-constant full-magnitude inputs (F, Gamma) with random signs and times."""
    times = np.sort(rng.uniform(0.0, horizon, switches))
    signs = rng.choice([-1.0, 1.0], (switches + 1, 2))
    scale = rng.uniform(0.5, 1.0, (switches + 1, 2))
    return times, signs * scale


@pytest.mark.parametrize("seed", range(6))
def test_auv_bounds_hold_under_adversarial_inputs(seed: int) -> None:
    """|u|, |v|, |r| of REMUS (the test's own equations, solve_ivp) under random
    bang-bang thrust and torque never pass the model's motion bounds."""
    model = AUV3DOF()
    b = model.motion_bounds(2.0)
    rng = np.random.default_rng(seed)
    times, inputs = _bang_bang(rng, 300.0, 40)
    edges = np.concatenate([[0.0], times, [300.0]])
    s = np.array([2.0 if seed % 2 else 0.0, 0.0, 0.0])
    peak = np.zeros(3)
    for k in range(len(edges) - 1):
        f, g = inputs[k] * (model.force_max, model.torque_max)
        sol = solve_ivp(_remus_rhs, (edges[k], edges[k + 1]), s, args=(f, g), rtol=1e-9,
                        atol=1e-12, max_step=0.5)
        peak = np.maximum(peak, np.abs(sol.y).max(axis=1))
        s = sol.y[:, -1]
    assert peak[0] <= b.speed and peak[1] <= b.sway and peak[2] <= b.yaw_rate
    assert peak[2] > 0.5 * b.yaw_rate  # the inputs do push the yaw rate near its bound


def test_auv_bounds_are_tight_where_they_can_be() -> None:
    """The surge bound is within 2 % of the straight-line top speed (full thrust reaches
    it) and the sway and yaw bounds are far below the bare energy bound."""
    model = AUV3DOF()
    b = model.motion_bounds(0.5)
    assert model.top_speed() < b.speed < 1.02 * model.top_speed()
    energy = model.m_u * b.speed**2  # 2 T with the whole energy in surge
    assert b.sway < 0.2 * math.sqrt(energy / model.m_v)
    assert b.yaw_rate < 0.2 * math.sqrt(energy / model.m_r)
    # a start faster than the top speed is its own bound
    assert model.motion_bounds(3.0).speed == pytest.approx(3.0)


def test_dynamic_unicycle_bounds_closed_form() -> None:
    m = DynamicUnicycle(mass=4.0, inertia=2.0, d_v=1.0, d_r=0.5, force_max=6.0,
                        torque_max=1.5)
    b = m.motion_bounds(2.0)
    assert (b.speed, b.sway, b.yaw_rate) == pytest.approx((6.0, 0.0, 3.0))
    assert (b.speed_rate, b.yaw_accel) == pytest.approx(((6.0 + 6.0) / 4.0, (1.5 + 1.5) / 2.0))
    assert m.motion_bounds(8.0).speed == pytest.approx(8.0)


def _biased_actions(rng: np.random.Generator, shape: tuple[int, ...], k: int,
                    bias: np.ndarray) -> np.ndarray:
    if k % 60 == 0:  # hold a near-full input for 60 steps, then redraw it
        bias[:] = rng.choice([-1.0, 1.0], shape) * rng.uniform(0.7, 1.0, shape)
    return np.clip(bias + rng.normal(0.0, 0.2, shape), -1.0, 1.0)


@pytest.mark.parametrize("name", DYNAMIC_PRESETS)
def test_random_actions_stay_inside_the_boxes(name: str) -> None:
    """Random actions (held near full input) on a dynamic preset: the raw state and the
    true, unclipped observation quantities lie inside the boxes, and the surge speed
    passes limits.v_max (boxes derived from v_max would miss it)."""
    sc = get_scenario(name, corridor=1000.0) if name != "auv_pipeline" else get_scenario(name)
    task = FleetTask(sc, 16)
    core = task.core
    rng = np.random.default_rng(3)
    state, _, _ = task.reset(rng)
    xy_low, xy_high = core.position_bounds()
    names = core.obs_names
    idx = {n: names.index(n) for n in ("v", "s_dot", "v_d_dot", *core.extras)}
    bias = np.zeros((16, sc.n_vehicles, 2))
    peak_u = 0.0
    for k in range(600):
        res = task.step(state, _biased_actions(rng, bias.shape, k, bias))
        q, o = res.state.q, res.frame.obs
        assert np.isfinite(q).all()
        lo, hi = core.surge_range
        assert np.all(q[V] >= lo) and np.all(q[V] <= hi)
        for i in (X, Y):
            assert np.all(q[i] >= xy_low[i]) and np.all(q[i] <= xy_high[i])
        for field_name, j in idx.items():
            val = getattr(o, field_name)
            assert np.all(val >= core.obs_low[j]) and np.all(val <= core.obs_high[j]), field_name
        peak_u = max(peak_u, float(np.abs(q[V]).max()))
        state = res.state
        done = res.terminated | res.truncated
        core.reset_worlds(state, done, rng)
    assert peak_u > sc.limits.v_max * (0.7 if name != "paper_dynamic" else 1.0)


@pytest.mark.parametrize("name", DYNAMIC_PRESETS)
def test_env_state_inside_state_space_without_clipping(name: str) -> None:
    """Through the ParallelEnv: state() lies in state_space and its pose part equals the
    raw state (nothing was clipped to get it there)."""
    env = parallel_env(name, max_cycles=300)
    rng = np.random.default_rng(5)
    env.reset(seed=1)
    n = env.task.n_vehicles
    bias = np.zeros((n, 2))
    for k in range(300):
        if not env.agents:
            env.reset()
        act = _biased_actions(rng, bias.shape, k, bias).astype(np.float32)
        obs, *_ = env.step({a: act[i] for i, a in enumerate(env.agents)})
        for a, ob in obs.items():
            assert ob in env.observation_space(a)
        s = env.state()
        assert s in env.state_space
        assert env._state is not None
        raw = env._state.q[[V], 0].ravel().astype(np.float32)
        np.testing.assert_array_equal(s[-n:], raw)


def test_s9_observation_bounds() -> None:
    """The S9 fields' bounds are the model's (r: yaw-rate bound, sway: sway bound plus one
    sub-step of their rates; beta: pi); the speed entry of the AUV's box is v_t >= 0 and
    the unicycle's is signed."""
    auv = FleetTask(get_scenario("paper_auv"), 1).core
    b = AUV3DOF().motion_bounds(2.0)
    h = 0.05
    hi = dict(zip(auv.obs_names, auv.obs_high, strict=True))
    lo = dict(zip(auv.obs_names, auv.obs_low, strict=True))
    assert hi["r"] == pytest.approx(b.yaw_rate + h * b.yaw_accel, rel=1e-6)
    assert hi["sway"] == pytest.approx(b.sway + h * b.sway_rate, rel=1e-6)
    assert hi["beta"] == pytest.approx(math.pi, rel=1e-6)
    assert lo["v"] == 0.0
    assert hi["v"] == pytest.approx(math.hypot(b.speed + h * b.speed_rate, hi["sway"]), rel=1e-6)
    uni = FleetTask(get_scenario("paper_dynamic"), 1).core
    lo_u = dict(zip(uni.obs_names, uni.obs_low, strict=True))
    assert lo_u["v"] == pytest.approx(-(10.0 + h * 4.0), rel=1e-6)
    assert "sway" not in uni.obs_names and OBS_NAMES[4] == "v"
