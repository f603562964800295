"""Kinematics: the integrated Cartesian unicycle (S1) and its virtual target (S2) give
errors whose finite-differenced rates match the S2 error kinematics; the S5 helpers
(sin-difference quotient, approach angle and its rate) behave as specified."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coordpf_env.core import PSI, SIGMA, FleetCore, V, X, Y
from coordpf_env.frenet import (
    approach_angle,
    approach_angle_rate,
    error_rates,
    frenet_errors,
    sinc_diff,
    target_speed,
)
from coordpf_env.scenario import get_scenario

DT = 0.005  # small control period so central differences are accurate to O(DT^2)
STEPS = 500
WORLDS = 3
CURVED = ["paper", "circle", "sine", "figure_eight", "waypoints", "fleet5"]


def _run(name: str, seed: int = 0):
    """Integrate W worlds under constant random commands; frames at every step."""
    sc = get_scenario(name, dt=DT, substeps=1)
    core = FleetCore(sc, WORLDS)
    rng = np.random.default_rng(seed)
    state = core.initial_state(rng)
    n = core.n
    accel = rng.uniform(0.0, 0.2, size=(WORLDS, n))  # keeps 0 < v < v_max throughout
    yaw = rng.uniform(-0.3, 0.3, size=(WORLDS, n))
    states, frames = [state], [core.frame(state)]
    action = np.stack([accel / core.a_max, yaw / core.r_max], axis=-1)  # limits of 1: exact
    for _ in range(STEPS):
        state, _ = core.step(state, action)
        states.append(state)
        frames.append(core.frame(state))
    return core, accel, yaw, states, frames


@pytest.fixture(scope="module", params=CURVED)
def run(request: pytest.FixtureRequest):
    return _run(request.param)


def _stack(frames, field: str) -> np.ndarray:
    # (T+1, W, N)
    return np.stack([getattr(f.obs if field in f.obs._fields else f, field) for f in frames])


def test_error_rates_match_finite_differences(run) -> None:
    """S2: d/dt (s_e, y_e, psi_e) of the simulated errors = error_rates(...)."""
    core, _, yaw, states, frames = run
    v = np.stack([s.q[V] for s in states])
    assert np.all((v > 0) & (v < core.v_max))
    s_e, y_e = _stack(frames, "s_e"), _stack(frames, "y_e")
    psi_e = np.unwrap(_stack(frames, "psi_e"), axis=0)
    kappa, s_dot = _stack(frames, "kappa"), _stack(frames, "s_dot")
    # the follower's own curvature differs from the baseline's (S3): the test has teeth
    assert np.max(np.abs(kappa[:, :, 1:] - kappa[:, :, :1])) > 1e-3 or core.n == 1
    rates = error_rates(s_e, y_e, psi_e, v, yaw[None], kappa, s_dot)
    for k, (err, rate) in enumerate(zip((s_e, y_e, psi_e), rates, strict=True)):
        fd = (err[2:] - err[:-2]) / (2 * DT)
        # O(DT^2) ~ 1e-6 relative; up to 1e-5 where the spline's g jumps at a knot
        scale = max(float(np.max(np.abs(rate))), 0.1)
        np.testing.assert_allclose(fd, rate[1:-1], atol=1e-4 * scale, err_msg=f"rate {k}")


def test_target_moves_at_target_speed(run) -> None:
    """The target's own arc length s_i (S3a of the integrated sigma) advances at s_dot."""
    core, _, _, states, frames = run
    s_own = np.stack([np.stack([p.arc_length(s.q[SIGMA][:, i])
                                for i, p in enumerate(core.offset_paths)], axis=-1)
                      for s in states])
    fd = (s_own[2:] - s_own[:-2]) / (2 * DT)
    s_dot = _stack(frames, "s_dot")
    np.testing.assert_allclose(fd, s_dot[1:-1], atol=1e-5)
    # and s_dot is the S2 target law of the frame's own errors
    np.testing.assert_allclose(
        s_dot, target_speed(_stack(frames, "s_e"), np.stack([s.q[V] for s in states]),
                            np.cos(_stack(frames, "psi_e")), core.scenario.k1), atol=1e-12)


def test_unicycle_matches_closed_form() -> None:
    """S1 under a constant command: psi = psi0 + r t, v = v0 + a t, p = p0 + int v e^{i psi}."""
    sc = get_scenario("paper", dt=0.05, substeps=2)
    core = FleetCore(sc, 2)
    state = core.initial_state(np.random.default_rng(0))
    a = np.array([[0.3, -0.02], [0.1, 0.05]])
    r = np.array([[0.4, -0.7], [0.0, 0.9]])
    n_steps = 40
    for _ in range(n_steps):
        state, _ = core.step(state, np.stack([a / core.a_max, r / core.r_max], axis=-1))
    t = n_steps * sc.dt
    q0 = core.initial_state(np.random.default_rng(0)).q
    xg, wg = np.polynomial.legendre.leggauss(40)
    tau = 0.5 * t * (xg + 1.0)
    v = q0[V][..., None] + a[..., None] * tau
    psi = q0[PSI][..., None] + r[..., None] * tau
    np.testing.assert_allclose(state.q[PSI], q0[PSI] + r * t, atol=1e-12)
    np.testing.assert_allclose(state.q[V], q0[V] + a * t, atol=1e-12)
    np.testing.assert_allclose(state.q[X], q0[X] + 0.5 * t * (v * np.cos(psi)) @ wg, atol=1e-8)
    np.testing.assert_allclose(state.q[Y], q0[Y] + 0.5 * t * (v * np.sin(psi)) @ wg, atol=1e-8)
    np.testing.assert_allclose(state.t, t)
    assert np.all(state.steps == n_steps)


def test_derivative_is_the_stated_vector_field() -> None:
    """FleetCore.derivative: S1 rows and sigma' = s_dot / (1 - d kappa) (S2, S3)."""
    sc = get_scenario("sine")
    core = FleetCore(sc, 4)
    state = core.initial_state(np.random.default_rng(1))
    rng = np.random.default_rng(2)
    a, r = rng.uniform(-1, 1, (4, core.n)), rng.uniform(-1, 1, (4, core.n))
    dq = core.derivative(state.q, a, r)
    frame = core.frame(state)
    x, y, psi, v, sigma = state.q
    np.testing.assert_allclose(dq[X], v * np.cos(psi))
    np.testing.assert_allclose(dq[Y], v * np.sin(psi))
    np.testing.assert_allclose(dq[PSI], r)
    np.testing.assert_allclose(dq[V], a)
    stretch = core.targets(sigma).stretch
    np.testing.assert_allclose(dq[SIGMA] * stretch, frame.obs.s_dot, atol=1e-12)


def test_speed_bounds_block_acceleration() -> None:
    """0 <= v <= v_max (S1): pushing against a bound leaves v at the bound."""
    sc = get_scenario("line")
    core = FleetCore(sc, 1)
    state = core.initial_state(np.random.default_rng(0))
    n = core.n
    for _ in range(50):  # full braking (the action is clipped to -1)
        state, _ = core.step(state, np.stack([np.full((1, n), -5.0), np.zeros((1, n))], -1))
    np.testing.assert_array_equal(state.q[V], 0.0)
    for _ in range(200):
        state, _ = core.step(state, np.stack([np.full((1, n), 5.0), np.zeros((1, n))], -1))
    np.testing.assert_allclose(state.q[V], core.v_max)


def test_frenet_errors_of_known_offsets() -> None:
    """Q = P + a t + b n gives s_e = a, y_e = b; psi_e = wrap(psi - theta)."""
    rng = np.random.default_rng(4)
    theta, psi = rng.uniform(-7, 7, 50), rng.uniform(-7, 7, 50)
    a, b = rng.uniform(-5, 5, 50), rng.uniform(-5, 5, 50)
    px, py = rng.uniform(-10, 10, 50), rng.uniform(-10, 10, 50)
    qx = px + a * np.cos(theta) - b * np.sin(theta)
    qy = py + a * np.sin(theta) + b * np.cos(theta)
    s_e, y_e, c, s = frenet_errors(qx, qy, np.cos(psi), np.sin(psi), px, py, np.cos(theta),
                                   np.sin(theta))
    np.testing.assert_allclose(s_e, a, atol=1e-12)
    np.testing.assert_allclose(y_e, b, atol=1e-12)
    np.testing.assert_allclose(np.arctan2(s, c), np.angle(np.exp(1j * (psi - theta))),
                               atol=1e-12)


# ----------------------------------------------------------------- S5 helpers
def test_sinc_diff_equal_arguments_is_cosine() -> None:
    a = np.linspace(-4.0, 4.0, 81)
    np.testing.assert_allclose(sinc_diff(a, a), np.cos(a), atol=1e-15)


@pytest.mark.parametrize("gap", [1e-15, 1e-12, 1e-9, 1e-6])
def test_sinc_diff_near_limit_is_stable(gap: float) -> None:
    """No cancellation as b -> a: the quotient tends to cos at the midpoint."""
    a = np.linspace(-3.0, 3.0, 61)
    got = sinc_diff(a, a + gap)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, np.cos(a + gap / 2), atol=1e-12)


def test_sinc_diff_matches_quotient_away_from_limit() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-4, 4, 500), rng.uniform(-4, 4, 500)
    keep = np.abs(a - b) > 1e-2
    a, b = a[keep], b[keep]
    np.testing.assert_allclose(sinc_diff(a, b), (np.sin(a) - np.sin(b)) / (a - b), rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(sinc_diff(a, b), sinc_diff(b, a), atol=1e-15)
    # the quotient is a mean of cos over [a, b]: bounded by 1
    assert np.all(np.abs(sinc_diff(a, b)) <= 1.0 + 1e-15)


def test_sinc_diff_scalar_zero() -> None:
    assert float(sinc_diff(0.0, 0.0)) == 1.0


def test_approach_angle_sign_property() -> None:
    """y_e v sin(delta) <= 0 (the V1 term of S5), |delta| < theta_a, delta(0) = 0."""
    rng = np.random.default_rng(1)
    y_e = np.concatenate([rng.uniform(-50, 50, 2000), [0.0, 1e-300, -1e-300]])
    v = np.concatenate([rng.uniform(-2, 2, 2000), [1.0, 1.0, 1.0]])
    theta_a, k_delta = 0.8, 0.5
    delta = approach_angle(y_e, v, theta_a, k_delta)
    assert np.all(y_e * v * np.sin(delta) <= 0.0)
    assert np.all(np.abs(delta) <= theta_a)
    assert approach_angle(0.0, 1.0, theta_a, k_delta) == 0.0
    # strictly negative where it matters: the term drives the cross-track error down
    strong = (np.abs(y_e) > 0.1) & (np.abs(v) > 0.1)
    assert np.all(y_e[strong] * v[strong] * np.sin(delta[strong]) < 0.0)
    np.testing.assert_allclose(approach_angle(-y_e, v, theta_a, k_delta), -delta)
    np.testing.assert_allclose(approach_angle(50.0, 1.0, theta_a, k_delta), -theta_a)


@pytest.mark.parametrize("v", [0.8, -0.5])
def test_approach_angle_rate_matches_finite_difference(v: float) -> None:
    t = np.linspace(0.0, 10.0, 2001)
    h = 1e-5
    theta_a, k_delta = 0.9, 0.7

    def y(tt: np.ndarray) -> np.ndarray:
        return 3.0 * np.sin(1.3 * tt) + 0.5

    fd = (approach_angle(y(t + h), v, theta_a, k_delta)
          - approach_angle(y(t - h), v, theta_a, k_delta)) / (2 * h)
    rate = approach_angle_rate(y(t), 3.9 * np.cos(1.3 * t), v, theta_a, k_delta)
    np.testing.assert_allclose(fd, rate, atol=1e-8)
    assert np.max(np.abs(rate)) > 0.5  # non-trivial


def test_error_rates_on_a_straight_path() -> None:
    """kappa = 0: the target decouples, the errors move with the vehicle alone."""
    s_e, y_e, psi_e = error_rates(1.0, -2.0, math.pi / 6, 1.5, 0.3, 0.0, 0.7)
    assert s_e == pytest.approx(-0.7 + 1.5 * math.cos(math.pi / 6))
    assert y_e == pytest.approx(1.5 * math.sin(math.pi / 6))
    assert psi_e == pytest.approx(0.3)
