"""Inputs the validators once accepted and the simulator could not carry: each is now a
clear ValueError naming the field or argument and showing the value, or a correct result.

The vehicle rule (S9) is checked against its claim: RK4 on the model's velocity dynamics
is stable when the fastest rate times the sub-step is at most 2.5, and that rate bounds
every eigenvalue of the dynamics' Jacobian (computed here by finite differences of the
model's own rate function, an independent route) inside the motion bounds.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from baselines.envs import single_vehicle_env
from coordpf_env.conditions import LINK_IN_FLIGHT_MAX, Conditions, Link, VortexCurrent
from coordpf_env.core import SWAY, R, V
from coordpf_env.env import parallel_env
from coordpf_env.gym_env import FleetEnv
from coordpf_env.scenario import SCENARIOS, FixedStart, get_scenario
from coordpf_env.task import FleetTask
from coordpf_env.vector import FleetVectorEnv
from coordpf_env.vehicles import AUV3DOF, RK4_STEP_MAX, DynamicUnicycle, auv_rates

UNI, AUV = "paper_dynamic", "paper_auv"


# --------------------------------------------------------------------------- vehicles (S9)
#: (label, preset, vehicle, scenario overrides, the field named, the value shown)
REFUSED = [
    ("unicycle mass 1e-6", UNI, DynamicUnicycle(mass=1e-6), {}, "DynamicUnicycle.mass", "1e-06"),
    ("unicycle inertia 1e-6", UNI, DynamicUnicycle(inertia=1e-6), {}, "DynamicUnicycle.inertia",
     "1e-06"),
    ("unicycle mass 1e-300", UNI, DynamicUnicycle(mass=1e-300), {}, "DynamicUnicycle.mass",
     "1e-300"),
    ("unicycle mass 1e-3", UNI, DynamicUnicycle(mass=1e-3), {}, "DynamicUnicycle.mass", "0.001"),
    ("unicycle d_v 1e-300", UNI, DynamicUnicycle(d_v=1e-300), {}, "DynamicUnicycle.d_v",
     "1e-300"),
    ("unicycle d_r 1e-300", UNI, DynamicUnicycle(d_r=1e-300), {}, "DynamicUnicycle.d_r",
     "1e-300"),
    ("unicycle d_v at its upper bound", UNI, DynamicUnicycle(d_v=1e6, force_max=1e6), {},
     "DynamicUnicycle.d_v", "1000000.0"),
    ("AUV x_udot at its lower bound", AUV, AUV3DOF(x_udot=-1e6), {}, "AUV3DOF.x_udot",
     "-1000000.0"),
    ("AUV d_v1 at its upper bound", AUV, AUV3DOF(d_v1=1e6), {}, "AUV3DOF.d_v1", "1000000.0"),
    ("AUV d_r1 at its upper bound", AUV, AUV3DOF(d_r1=1e6), {}, "AUV3DOF.d_r1", "1000000.0"),
    ("AUV d_r2 at its upper bound", AUV, AUV3DOF(d_r2=1e6), {}, "AUV3DOF.d_r2", "1000000.0"),
    ("AUV force_max at its upper bound", AUV, AUV3DOF(force_max=1e6), {}, "AUV3DOF.force_max",
     "1000000.0"),
    ("AUV torque_max at its upper bound", AUV, AUV3DOF(torque_max=1e6), {},
     "AUV3DOF.torque_max", "1000000.0"),
    ("AUV dt 10", AUV, AUV3DOF(), {"dt": 10.0, "k1": 0.2, "horizon": 200.0},
     "Scenario.dt = 10.0", "raise Scenario.substeps to 46"),
    ("AUV dt 0.5", AUV, AUV3DOF(), {"dt": 0.5}, "Scenario.dt = 0.5",
     "raise Scenario.substeps to 3"),
]


@pytest.mark.parametrize("label, preset, vehicle, over, field, shown", REFUSED,
                         ids=[r[0] for r in REFUSED])
def test_vehicle_rk4_cannot_carry_is_refused(label: str, preset: str, vehicle: object,
                                             over: dict, field: str, shown: str) -> None:
    with pytest.raises(ValueError) as err:
        get_scenario(preset, vehicle=vehicle, **over)
    msg = str(err.value)
    assert field in msg and shown in msg, msg


def test_every_preset_and_sane_vehicles_build() -> None:
    """The rule refuses none of the presets, nor REMUS at a 0.2 s step, nor an AUV of 1 g
    dry mass (its added mass carries it), nor a heavy slow robot at 1 s."""
    assert all(sc.name == name for name, sc in SCENARIOS.items())
    get_scenario(AUV, dt=0.2)
    get_scenario(AUV, vehicle=AUV3DOF(mass=1e-3))
    get_scenario(UNI, vehicle=DynamicUnicycle(mass=200.0, inertia=20.0), dt=1.0, k1=1.0)
    # the refused AUV step is carried with the sub-steps the message asks for
    get_scenario(AUV, dt=10.0, k1=0.2, horizon=200.0, substeps=46)


def _unicycle_at(rate_h: float) -> DynamicUnicycle:
    """A unicycle whose speed rate d_v / m times the 0.05 s step is ``rate_h``."""
    return DynamicUnicycle(mass=2.0 * 0.05 / rate_h, inertia=10.0, d_v=2.0, d_r=0.5)


def test_the_rule_sits_at_rk4s_stability_limit() -> None:
    """Accepted just below rate h = 2.5, refused just above; and RK4 (written out here) on
    v' = (F - d_v v) / m stays bounded at 2.5 and diverges at 2.9 (real-axis limit 2.785)."""
    get_scenario(UNI, vehicle=_unicycle_at(0.999 * RK4_STEP_MAX))
    with pytest.raises(ValueError, match="rate \\* h must be <= 2.5"):
        get_scenario(UNI, vehicle=_unicycle_at(1.001 * RK4_STEP_MAX))

    def rk4_peak(z: float, steps: int = 200) -> float:  # v' = -lam (v - 1), z = lam h
        v, peak = 0.0, 0.0
        for _ in range(steps):
            k1 = -z * (v - 1.0)
            k2 = -z * (v + k1 / 2 - 1.0)
            k3 = -z * (v + k2 / 2 - 1.0)
            k4 = -z * (v + k3 - 1.0)
            v += (k1 + 2 * k2 + 2 * k3 + k4) / 6
            peak = max(peak, abs(v))
        return peak

    assert rk4_peak(RK4_STEP_MAX) <= 1.0 + 1e-12  # monotone: never past the steady speed
    assert rk4_peak(2.9) > 1e3


def _jacobian(model: AUV3DOF, u: float, v: float, r: float) -> np.ndarray:
    """d(u', v', r') / d(u, v, r) by central differences of the model's rate function."""
    f, g = model.force_max, model.torque_max
    x = np.array([u, v, r])
    jac = np.zeros((3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-6 * max(1.0, abs(x[k]))
        hi = np.array(auv_rates(*(x + e), f, g, *model.kernel_params()))
        lo = np.array(auv_rates(*(x - e), f, g, *model.kernel_params()))
        jac[:, k] = (hi - lo) / (2 * e[k])
    return jac


@pytest.mark.parametrize("model", [AUV3DOF(), AUV3DOF(mass=1e-3), AUV3DOF(x_udot=-60.0),
                                   AUV3DOF(d_v2=0.0, d_v1=5.0)], ids=["remus", "light",
                                                                     "heavy surge", "linear"])
def test_auv_stiffness_bounds_every_eigenvalue_in_the_box(model: AUV3DOF) -> None:
    stiff = model.stiffness(2.0)
    b = model.motion_bounds(2.0)
    rng = np.random.default_rng(0)
    corners = [(su * b.speed, sv * b.sway, sr * b.yaw_rate)
               for su in (-1, 1) for sv in (-1, 1) for sr in (-1, 1)]
    inside = [tuple(rng.uniform(-1, 1, 3) * (b.speed, b.sway, b.yaw_rate)) for _ in range(200)]
    worst = max(np.abs(np.linalg.eigvals(_jacobian(model, *p))).max() for p in corners + inside)
    assert worst <= stiff.rate * (1 + 1e-6)
    assert worst >= 0.5 * stiff.rate  # a bound, not a wild over-estimate


def test_unicycle_stiffness_is_its_inverse_time_constants() -> None:
    m = DynamicUnicycle(mass=4.0, inertia=0.2, d_v=1.0, d_r=0.5)
    assert m.stiffness(1.0).rate == pytest.approx(max(1.0 / 4.0, 0.5 / 0.2))
    assert m.stiffness(1.0).term == "d_r / inertia"


# --------------------------------------------------------------------------- conditions (S8)
def test_vortex_core_radius_below_the_path_sizes_is_refused() -> None:
    with pytest.raises(ValueError, match=r"VortexCurrent.core_radius = 1e-300: .*\[0.1, 10000\]"):
        VortexCurrent(core_radius=1e-300)
    VortexCurrent(peak_speed=0.3, core_radius=0.1)


def test_link_latency_beyond_the_queue_is_refused_quickly() -> None:
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"Link.latency = 1000000.0: keeps 20000002 packets"):
        get_scenario("paper", conditions=Conditions(link=Link(latency=1e6)))
    assert time.perf_counter() - t0 < 5.0  # no hang, nothing allocated


def test_link_at_the_queue_limit_runs() -> None:
    sc = SCENARIOS["paper"]
    latency = (LINK_IN_FLIGHT_MAX - 3) * sc.dt  # the largest the message allows
    link = Link(latency=latency)
    assert link.in_flight(sc.dt) == LINK_IN_FLIGHT_MAX
    env = parallel_env(dataclasses.replace(sc, conditions=Conditions(link=link), horizon=1.0))
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert all(np.isfinite(o).all() for o in obs.values())
    with pytest.raises(ValueError, match="Link.latency"):
        get_scenario("paper", conditions=Conditions(link=Link(latency=latency + sc.dt)))


# --------------------------------------------------------------------------- scenarios
def test_fixed_start_outside_the_corridor_is_refused() -> None:
    with pytest.raises(ValueError, match=r"FixedStart.positions\[0\] = \(30.0, -30.0\): starts "
                                         r"7.574 m from vehicle 0's path"):
        get_scenario("paper", corridor=1, horizon=1, k1=0.01)
    # the follower, 10.9 m inside its 57 m circle
    with pytest.raises(ValueError, match=r"FixedStart.positions\[1\].*10.9"):
        get_scenario("paper", corridor=9.0)
    sc = get_scenario("paper", corridor=11.0)
    assert isinstance(sc.start, FixedStart)
    parallel_env(sc).reset(seed=0)


# --------------------------------------------------------------------------- actions, resets
VIEWS = {
    "ParallelEnv": lambda: parallel_env("line"),
    "FleetEnv": lambda: FleetEnv("line"),
    "SingleVehicleEnv": lambda: single_vehicle_env("line", vehicle=1),
    "FleetVectorEnv": lambda: FleetVectorEnv(2, "line"),
}


@pytest.mark.parametrize("view", sorted(VIEWS))
def test_reset_options_must_be_a_mapping(view: str) -> None:
    env = VIEWS[view]()
    with pytest.raises(ValueError, match=r"options = 'str': must be None or a dict"):
        env.reset(seed=0, options="str")
    env.reset(seed=0, options={})
    env.reset(seed=0, options=None)


@pytest.mark.parametrize("view", ["ParallelEnv", "FleetEnv"])
@pytest.mark.parametrize("accel, yaw, named", [(math.nan, 0.0, "accel"),
                                               (0.0, math.inf, "yaw_rate"),
                                               ([0.0, math.nan], [0.0, 0.0], "accel")])
def test_action_from_command_refuses_non_finite(view: str, accel: object, yaw: object,
                                                named: str) -> None:
    env = VIEWS[view]()
    with pytest.raises(ValueError, match=f"action_from_command {named} = .*must be finite"):
        env.action_from_command(accel, yaw)
    np.testing.assert_allclose(env.action_from_command(0.5, -5.0), [0.5, -1.0])


@pytest.mark.parametrize("preset, over", [
    (AUV, {"vehicle": AUV3DOF(mass=1e-3)}),
    (AUV, {"dt": 0.2}),
    (UNI, {"vehicle": _unicycle_at(0.99 * RK4_STEP_MAX)}),
    (UNI, {"vehicle": DynamicUnicycle(mass=200.0, inertia=20.0), "dt": 1.0}),
], ids=["AUV of 1 g dry mass", "REMUS at 0.2 s", "unicycle at the rule's edge",
        "heavy robot at 1 s"])
def test_accepted_vehicles_stay_inside_their_bounds(preset: str, over: dict) -> None:
    """What the rule accepts, RK4 carries: under bang-bang inputs held for random spans,
    the raw surge, sway and yaw rate stay inside the boxes the env declares."""
    sc = get_scenario(preset, corridor=1000.0, **over)
    task = FleetTask(sc, 8)
    core = task.core
    rng = np.random.default_rng(4)
    state, _, _ = task.reset(rng)
    action = rng.choice([-1.0, 1.0], (8, sc.n_vehicles, 2))
    for _ in range(400):
        flip = rng.random((8, sc.n_vehicles, 1)) < 0.05
        action = np.where(flip, -action, action)
        res = task.step(state, action)
        q = res.state.q
        assert np.isfinite(q).all()
        lo, hi = core.surge_range
        assert np.all((q[V] >= lo) & (q[V] <= hi))
        assert np.all(np.abs(q[R]) <= core.model_bounds["r"])
        if "sway" in core.model_bounds:
            assert np.all(np.abs(q[SWAY]) <= core.model_bounds["sway"])
        state = res.state
        core.reset_worlds(state, res.terminated | res.truncated, rng)
