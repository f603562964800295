"""The leader's desired speed v_1^d(t) (S4): profiles, their rates and integrals, and the
rate carried through the coordination into the observation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.lyapunov import lyapunov_policy
from coordpf_env import get_scenario, simulate
from coordpf_env.core import SIGMA, FleetCore
from coordpf_env.metrics import episode_metrics
from coordpf_env.observation import unpack
from coordpf_env.speed import ConstantSpeed, RampSpeed, SineSpeed, as_profile
from coordpf_env.task import FleetTask

PROFILES = {
    "constant": ConstantSpeed(1.3),
    "sine": SineSpeed(mean=1.2, amplitude=0.3, period=50.0, phase=0.4),
    "ramp": RampSpeed(((5.0, 0.8), (20.0, 1.4), (40.0, 1.1))),
}


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_rate_and_distance_match_numerical_calculus(name: str) -> None:
    """rate = dv/dt (finite differences away from the ramp's knots); distance = the
    trapezoid integral of value."""
    prof = PROFILES[name]
    t = np.linspace(0.0, 60.0, 600_001)
    v = np.broadcast_to(prof.value(t), t.shape)
    num_rate = np.gradient(v, t, edge_order=2)
    away = np.ones_like(t, dtype=bool)
    if isinstance(prof, RampSpeed):
        for tk, _ in prof.knots:
            away &= np.abs(t - tk) > 1e-3
    np.testing.assert_allclose(np.broadcast_to(prof.rate(t), t.shape)[away], num_rate[away],
                               atol=1e-7)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    np.testing.assert_allclose(prof.distance(0.0, t), cum, atol=1e-8)
    assert prof.min_speed == pytest.approx(v.min(), abs=1e-6)
    assert prof.max_speed == pytest.approx(v.max(), abs=1e-6)


def test_sine_closed_form() -> None:
    p = SineSpeed(mean=1.0, amplitude=0.25, period=20.0)
    assert p.value(5.0) == pytest.approx(1.25)  # quarter period
    assert p.rate(0.0) == pytest.approx(0.25 * 2 * math.pi / 20.0)
    assert p.distance(0.0, 20.0) == pytest.approx(20.0)  # one full period: the mean


@pytest.mark.parametrize(("build", "match"), [
    (lambda: ConstantSpeed(0.0),
     r"ConstantSpeed\.speed = 0\.0: must be a finite number in \(0, 1000\]"),
    (lambda: ConstantSpeed(True), r"ConstantSpeed\.speed = True: .*bool"),
    (lambda: SineSpeed(1.0, 1.0), r"SineSpeed.amplitude = 1.0: must be < mean"),
    (lambda: SineSpeed(1.0, 0.1, period=-1.0),
     r"SineSpeed\.period = -1\.0: must be a finite number in \(0"),
    (lambda: RampSpeed(((0.0, 1.0),)), r"RampSpeed\.knots = .*2 to 10000"),
    (lambda: RampSpeed(((0.0, 1.0), (0.0, 2.0))), r"increase strictly"),
    (lambda: RampSpeed(((0.0, 1.0), (5.0, -2.0))), r"RampSpeed\.knots\[1\]\[1\] = -2\.0"),
    (lambda: get_scenario("sine", v1_d=SineSpeed(0.5, 0.2)),
     r"k_v = 0.4: too large .* min\(v1_d\) = 0\.2260"),
    (lambda: get_scenario("sine", v1_d=RampSpeed(((0.0, 1.0), (9.0, 2.0)))),
     r"v_max = 2.0: must exceed the largest reference speed"),
])
def test_bad_profiles_are_refused(build, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()


def test_a_number_is_a_constant_profile() -> None:
    assert as_profile(1.5) == ConstantSpeed(1.5)
    assert get_scenario("line").leader_speed == ConstantSpeed(1.0)


def test_observation_carries_the_profile_and_its_rate() -> None:
    """The leader's v_d, v_d_dot are v_1^d(t) and its rate; a follower's v_d_dot carries
    (1 - d kappa) dv_1^d/dt (S4 eq. 17), checked against the formula from raw geometry."""
    sc = get_scenario("varying_speed")
    prof = sc.leader_speed
    task = FleetTask(sc, 4)
    state, frame, _ = task.reset(np.random.default_rng(3))
    state.t[:] = [0.0, 7.0, 19.5, 33.0]
    frame = task.core.frame(state)
    o = unpack(task.evaluate(state).obs)
    t = state.t
    np.testing.assert_allclose(o.v_d[:, 0], prof.value(t), rtol=1e-6)
    np.testing.assert_allclose(o.v_d_dot[:, 0], prof.rate(t), rtol=1e-5, atol=1e-7)
    # follower i: -d g (v1)^2 + (1 - d kappa) v1_dot + (2/pi) k_v ((1 - d kappa) v1 - s_dot)
    #              / (1 + ds^2), geometry at the slot sigma_1 + b_i (b = 0 here)
    slot = sc.path.evaluate(state.q[SIGMA][:, 0])
    v1, v1_dot = prof.value(t), prof.rate(t)
    for i in (1, 2):
        d = sc.offsets[i]
        stretch = 1.0 - d * slot.kappa
        ds = frame.obs.delta_s[:, i]
        expect = (-d * slot.dkappa * v1**2 + stretch * v1_dot
                  + (2 / np.pi) * sc.k_v * (stretch * v1 - frame.obs.s_dot[:, i]) / (1 + ds**2))
        np.testing.assert_allclose(frame.obs.v_d_dot[:, i], expect, rtol=1e-12, atol=1e-12)


def test_reference_tracks_a_varying_leader_speed() -> None:
    """With v_1^d(t) varying, the reference controller converges and the leader's speed
    follows the profile (its rate is fed forward)."""
    sc = get_scenario("varying_speed")
    traj = simulate(sc, lyapunov_policy(sc), seed=1)
    m = episode_metrics(traj)
    assert m["success"] == 1.0, m
    late = traj.t > 60.0
    np.testing.assert_allclose(traj.v[late, 0], sc.leader_speed.value(traj.t[late]), atol=2e-3)
    assert np.ptp(traj.v[late, 0]) > 0.4  # it really varies
    assert m["formation_rms_last_half"] < 5e-3


def test_constant_profile_object_is_bit_identical_to_the_number() -> None:
    a = FleetCore(get_scenario("sine"), 3)
    b = FleetCore(get_scenario("sine", v1_d=ConstantSpeed(1.0)), 3)
    s = a.initial_state(np.random.default_rng(0))
    fa, fb = a.frame(s), b.frame(s)
    for x, y in zip(fa.obs, fb.obs, strict=True):
        np.testing.assert_array_equal(x, y)
