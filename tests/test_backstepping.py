"""SPEC S9 reference controllers: Lyapunov decrease, convergence, bounded sway, the naive law."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from baselines.backstepping import BacksteppingController, NaiveYawRateController
from baselines.lyapunov import lyapunov_policy
from coordpf_env.core import PSI, SIGMA, SWAY, R, V, X, Y
from coordpf_env.scenario import get_scenario
from coordpf_env.task import FleetTask
from coordpf_env.vehicles import DynamicUnicycle


def _run(scenario, policy, steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(q history (T+1, rows, N), formation error (T+1, N)) of one world from seed 0."""
    task = FleetTask(scenario, 1)
    state, frame, obs = task.reset(np.random.default_rng(0))
    qs, fe = [state.q[:, 0].copy()], [frame.formation_error[0].copy()]
    for _ in range(steps if steps is not None else scenario.max_steps):
        act, _ = policy.predict(obs[0])
        res = task.step(state, act[None].astype(np.float64))
        state, obs = res.state, res.obs
        qs.append(state.q[:, 0].copy())
        fe.append(res.frame.formation_error[0].copy())
        assert not res.terminated.any()
    return np.array(qs), np.array(fe)


def _v2_independent(sc, q: np.ndarray, gamma: float, k2: float, k_delta: float,
                    theta_a: float) -> np.ndarray:
    """V2 = V1 + z_r^2/2 from the true state, with S2 and S5 retyped here (not imported)."""
    d = np.asarray(sc.offsets)
    p = sc.path.pose(q[:, SIGMA])
    s3 = sc.path.evaluate(q[:, SIGMA])
    px, py = p.x - d * p.sin_theta, p.y + d * p.cos_theta
    ex, ey = q[:, X] - px, q[:, Y] - py
    s_e = ex * p.cos_theta + ey * p.sin_theta
    y_e = -ex * p.sin_theta + ey * p.cos_theta
    theta = np.arctan2(p.sin_theta, p.cos_theta)
    psi_e = np.angle(np.exp(1j * (q[:, PSI] - theta)))
    v = q[:, V]
    kappa = s3.kappa / (1.0 - d * s3.kappa)
    s_dot = sc.k1 * s_e + v * np.cos(psi_e)
    delta = -np.sign(v) * theta_a * np.tanh(k_delta * y_e)
    y_e_dot = -kappa * s_dot * s_e + v * np.sin(psi_e)
    delta_dot = -np.sign(v) * theta_a * k_delta * (1.0 - np.tanh(k_delta * y_e) ** 2) * y_e_dot
    sinc = np.where(np.abs(psi_e - delta) < 1e-9, np.cos(psi_e),
                    (np.sin(psi_e) - np.sin(delta)) / np.where(psi_e == delta, 1.0,
                                                               psi_e - delta))
    r_c = kappa * s_dot + delta_dot - k2 * (psi_e - delta) - gamma * y_e * v * sinc
    z_r = q[:, R] - r_c
    v2 = 0.5 * (s_e**2 + y_e**2 + (psi_e - delta) ** 2 / gamma + z_r**2)
    # S9: V2' = -k1 s_e^2 + y_e v sin(delta) - (k2/gamma)(psi_e - delta)^2 - k_r z_r^2
    v2_dot = (-sc.k1 * s_e**2 + y_e * v * np.sin(delta) - k2 / gamma * (psi_e - delta) ** 2
              - K_R * z_r**2)
    return v2, v2_dot


K_R = 2.0  # the default BacksteppingGains.k_r


def test_v2_non_increasing_on_the_dynamic_unicycle() -> None:
    """S9: without saturation, V2 = V1 + z_r^2/2 never increases (up to RK4 error)."""
    model = DynamicUnicycle(force_max=1e5, torque_max=1e5)
    sc = dataclasses.replace(get_scenario("paper_dynamic"), vehicle=model, dt=0.01,
                             horizon=40.0)
    ctrl = BacksteppingController(sc)
    g = ctrl.gains.s5
    q, _ = _run(sc, ctrl)
    assert ctrl.gains.k_r == K_R
    v2, v2_dot = _v2_independent(sc, q, g.gamma, g.k2, g.k_delta, g.theta_a)
    rise = np.diff(v2, axis=0)
    assert v2[0].min() > 1.0  # a real transient
    assert rise.max() < 1e-6 * v2[0].max()
    assert v2[-1].max() < 1e-6 * v2[0].max()
    # and its rate is the closed form (trapezoid over each step): the cross term cancels
    rate = rise / sc.dt
    expected = 0.5 * (v2_dot[1:] + v2_dot[:-1])
    assert np.abs(rate - expected).max() < 1e-3 * np.abs(expected).max()


@pytest.mark.parametrize("name, tol", [("paper_dynamic", 1e-4), ("paper_auv", 1e-4),
                                       pytest.param("auv_pipeline", 1e-3,
                                                    marks=pytest.mark.slow)])
def test_reference_converges_on_every_dynamics_preset(name: str, tol: float) -> None:
    """lyapunov_policy picks backstepping for a dynamic fleet; the formation error of
    every vehicle ends below ``tol`` [m]; the AUVs' sway and sideslip stay bounded."""
    sc = get_scenario(name)
    policy = lyapunov_policy(sc)
    assert isinstance(policy, BacksteppingController)
    q, fe = _run(sc, policy)
    assert fe[0].max() > 5.0
    assert fe[-1].max() < tol
    if q.shape[1] > SWAY:
        beta = np.arctan2(q[:, SWAY], q[:, V])
        assert np.abs(q[:, SWAY]).max() < 0.15  # m/s
        assert np.abs(beta[len(beta) // 10:]).max() < 0.1  # rad, after the first 10 %
        assert np.isfinite(q).all()


@pytest.mark.slow
def test_naive_kinematic_law_is_worse_on_the_auv() -> None:
    """The failure S9 fixes: the kinematic law on the body heading and surge speed, its
    yaw rate tracked by a proportional torque map, keeps metres of formation error on
    the pipeline survey where backstepping converges."""
    sc = get_scenario("auv_pipeline")
    _, fe_bs = _run(sc, BacksteppingController(sc))
    _, fe_naive = _run(sc, NaiveYawRateController(sc))
    half = len(fe_bs) // 2
    assert fe_naive[half:].mean() > 1.0
    assert fe_naive[half:].mean() > 100.0 * fe_bs[half:].mean()


def test_backstepping_refuses_the_kinematic_model() -> None:
    with pytest.raises(ValueError, match="needs a dynamic_unicycle or auv3dof scenario"):
        BacksteppingController(get_scenario("paper"))


def test_core_auv_matches_independent_integration() -> None:
    """The core's AUV (held thrust and torque) against solve_ivp on the test's own
    equations, kinematics included: ground velocity R(psi) [u, v]."""
    from scipy.integrate import solve_ivp

    from tests.test_vehicles import _remus_rhs
    sc = dataclasses.replace(get_scenario("paper_auv"), horizon=20.0)
    task = FleetTask(sc, 1)
    state, _, _ = task.reset(np.random.default_rng(0))
    q0 = state.q[:, 0, 0].copy()
    act = np.array([[[0.5, 0.1], [0.5, 0.1]]])
    for _ in range(sc.max_steps):
        state = task.step(state, act).state

    def rhs(t: float, s: np.ndarray) -> list[float]:
        x, y, psi, u, v, r = s
        du, dv, dr = _remus_rhs(t, np.array([u, v, r]), 5.0, 0.3)
        return [u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi),
                r, du, dv, dr]
    s0 = [q0[X], q0[Y], q0[PSI], q0[V], q0[SWAY], q0[R]]
    ref = solve_ivp(rhs, (0.0, 20.0), s0, rtol=1e-11, atol=1e-12).y[:, -1]
    got = state.q[[X, Y, PSI, V, SWAY, R], 0, 0]
    np.testing.assert_allclose(got, ref, atol=1e-6)
