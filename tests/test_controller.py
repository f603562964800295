"""The reference controller (SPEC S5) on every preset: convergence with and without
saturation, V1 non-increasing, the paper's steady state (S6), gamma, gain validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from baselines.lyapunov import LyapunovController, LyapunovGains
from coordpf_env.frenet import approach_angle, lyapunov_v1
from coordpf_env.metrics import (
    CONVERGED_DELTA_S,
    CONVERGED_PSI_E,
    CONVERGED_Y_E,
    Trajectory,
    episode_metrics,
)
from coordpf_env.observation import OBS_DIM, Obs, observation_names, pack
from coordpf_env.scenario import SCENARIOS, RandomStart, Scenario
from coordpf_env.simulate import simulate
from coordpf_env.vehicles import Kinematic

FORMATION_TOL = 0.1  # S7 formation error at the end of the episode [m]
_RUNS: dict[tuple[str, bool, float], Trajectory] = {}


def unsaturated(sc: Scenario) -> Scenario:
    """The scenario with actuator limits lifted out of reach (a_max = r_max = 1e3)."""
    return dataclasses.replace(sc, limits=dataclasses.replace(sc.limits, a_max=1e3, r_max=1e3))


def run(name: str, saturate: bool, gamma: float = 1.0) -> Trajectory:
    """Reference-controller run of a preset (seed 0), cached across tests."""
    key = (name, saturate, gamma)
    if key not in _RUNS:
        sc = SCENARIOS[name] if saturate else unsaturated(SCENARIOS[name])
        ctrl = LyapunovController(LyapunovGains(gamma=gamma), limits=sc.limits,
                                  names=observation_names(sc))
        _RUNS[key] = simulate(sc, ctrl, seed=0)
    return _RUNS[key]


#: presets of the ideal world on the kinematic model (S8 presets test their conditions in
#: test_conditions.py; the S9 dynamic-model presets in test_backstepping.py)
IDEAL = sorted(k for k, v in SCENARIOS.items()
               if v.conditions is None and isinstance(v.vehicle, Kinematic))


def assert_converged(traj: Trajectory, label: str) -> None:
    assert not traj.terminated, label
    assert traj.truncated, label
    final = {
        "|y_e|": (np.abs(traj.y_e[-1]), CONVERGED_Y_E),
        "|psi_e|": (np.abs(traj.psi_e[-1]), CONVERGED_PSI_E),
        "|delta_s|": (np.abs(traj.delta_s[-1]), CONVERGED_DELTA_S),
        "formation error": (traj.formation_error[-1], FORMATION_TOL),
    }
    for what, (value, bound) in final.items():
        assert np.all(value < bound), f"{label}: final {what} = {value} (bound {bound})"
    assert episode_metrics(traj)["success"] == 1.0, label


@pytest.mark.parametrize("name", IDEAL)
def test_converges_without_saturation(name: str) -> None:
    traj = run(name, saturate=False)
    assert_converged(traj, f"{name} (unsaturated)")
    assert not np.any(traj.saturated), "limits of 1e3 must never bind"


@pytest.mark.parametrize("name", IDEAL)
def test_converges_with_default_limits(name: str) -> None:
    assert_converged(run(name, saturate=True), f"{name} (default limits)")


def test_runs_start_away_from_the_formation() -> None:
    """Guard against vacuous convergence tests: every preset starts with real errors."""
    for name in IDEAL:
        traj = run(name, saturate=True)
        start = max(np.max(np.abs(traj.y_e[0])), np.max(traj.formation_error[0]))
        assert start > 0.5, name


# ----------------------------------------------------------------- V1 (S5)
V1_DT = 0.01
V1_CASES = {
    "paper": SCENARIOS["paper"],
    "racetrack": SCENARIOS["racetrack"],
    "sine": SCENARIOS["sine"],
    # a harsh start: large cross-track and heading errors, faster vehicles
    "circle_harsh": dataclasses.replace(
        SCENARIOS["circle"], start=RandomStart(heading=(-3.1, 3.1), cross=(-12.0, 12.0),
                                               speed=(0.1, 1.0))),
}


@pytest.mark.parametrize("case", sorted(V1_CASES))
def test_v1_non_increasing(case: str, record_property) -> None:
    """V1 = 1/2 (s_e^2 + y_e^2 + (psi_e - delta)^2 / gamma) never increases beyond
    integration error along an unsaturated closed-loop run (dt = 0.01).

    In continuous time dV1/dt = -k1 s_e^2 + y_e v sin(delta) - (k2/gamma)(psi_e - delta)^2
    <= 0 exactly. Holding r over a step (and RK4) adds O(dt^2 |psi_e - delta| |dr/dt|)
    per step; largest where the racetrack's curvature jumps (observed ~2e-7 V1(0)),
    round-off (~1e-13) elsewhere. Tolerance: 1e-6 V1(0) per step. Steps where psi_e
    wraps (V1 jumps by construction, S5) are excluded and counted.
    """
    sc = dataclasses.replace(unsaturated(V1_CASES[case]), dt=V1_DT, horizon=30.0)
    gains = LyapunovGains()
    traj = simulate(sc, LyapunovController(gains, sc.limits), seed=0)
    delta = approach_angle(traj.y_e, traj.v, gains.theta_a, gains.k_delta)
    v1 = lyapunov_v1(traj.s_e, traj.y_e, traj.psi_e, delta, gains.gamma)  # (T+1, N)
    wraps = np.abs(np.diff(traj.psi_e, axis=0)) > math.pi
    n_wraps = int(np.count_nonzero(wraps))
    record_property("psi_e_wraps", n_wraps)
    print(f"{case}: psi_e wraps = {n_wraps}, V1(0) = {v1[0]}, V1(end) = {v1[-1]}")
    increase = np.where(wraps, -np.inf, np.diff(v1, axis=0))
    tol = 1e-6 * np.maximum(v1[0], 1.0)
    worst = np.max(increase, axis=0)
    assert np.all(worst <= tol), f"V1 increased by {worst} (tolerance {tol})"
    assert np.all(v1[-1] < 1e-2 * v1[0])  # and it does decay: the test has teeth
    assert np.all(traj.v > 0)  # sign(v) constant, so delta's law is the one analysed


# ----------------------------------------------------------------- paper (S6)
def _after_convergence(traj: Trajectory) -> np.ndarray:
    """Command indices (T,) at least 20 s after the S7 convergence time."""
    t_conv = episode_metrics(traj)["convergence_time"]
    assert math.isfinite(t_conv)
    late = traj.t[:-1] >= t_conv + 20.0
    assert np.count_nonzero(late) > 100
    return late


@pytest.mark.parametrize("saturate", [True, False])
def test_paper_steady_state_speed_and_yaw(saturate: bool) -> None:
    """Follower speed -> (1 - d kappa) v_1^d, and both yaw rates coincide (paper IV)."""
    sc = SCENARIOS["paper"]
    traj = run("paper", saturate)
    late = _after_convergence(traj)
    kappa = float(sc.path.evaluate(np.zeros(1)).kappa[0])
    d = sc.offsets[1]
    v = traj.v[1:][late]  # speeds at the ends of those steps
    np.testing.assert_allclose(v[:, 1], (1.0 - d * kappa) * sc.v1_d, atol=1e-3)
    np.testing.assert_allclose(v[:, 0], sc.v1_d, atol=1e-3)
    r = traj.yaw_rate[late]  # applied commands
    np.testing.assert_allclose(r[:, 1], r[:, 0], atol=1e-3)
    np.testing.assert_allclose(r[:, 0], kappa * sc.v1_d, atol=1e-3)  # both turn at v1 kappa
    assert abs(d * kappa) > 0.1  # the follower's speed really differs from the leader's
    # the paper's numbers (S6): follower outside at 57 m: 1.14 m/s; both turn at 0.02 rad/s
    np.testing.assert_allclose(v[:, 1], 1.14, atol=1e-3)
    np.testing.assert_allclose(r, 0.02, atol=1e-3)


def test_gamma_small_converges_and_tames_heading() -> None:
    """gamma = 0.1 converges too, with a smaller heading overshoot than gamma = 1 (S5)."""
    small = run("paper", saturate=True, gamma=0.1)
    assert_converged(small, "paper gamma=0.1")
    big = run("paper", saturate=True)
    assert np.max(np.abs(small.psi_e)) < np.max(np.abs(big.psi_e))


@pytest.mark.parametrize("name", ["sine", "racetrack"])
def test_gamma_small_converges_elsewhere(name: str) -> None:
    assert_converged(run(name, saturate=True, gamma=0.1), f"{name} gamma=0.1")


# ----------------------------------------------------------------- the policy object
def test_zero_error_gives_feed_forward_only() -> None:
    """On the path, on pace: r = kappa s_dot (S5) and a = v_d_dot (eq. 10)."""
    obs = Obs(s_e=0.0, y_e=0.0, psi_e=0.0, delta_s=0.0, v=0.9, kappa=0.02, dkappa=0.0,
              s_dot=0.9, v_d=0.9, v_d_dot=0.05)
    a, r = LyapunovController().command(pack(Obs(*map(np.asarray, obs))))
    assert float(r) == pytest.approx(0.02 * 0.9)
    assert float(a) == pytest.approx(0.05)


def test_predict_batches_and_normalises() -> None:
    ctrl = LyapunovController(limits=SCENARIOS["paper"].limits)
    obs = np.random.default_rng(0).normal(size=(7, OBS_DIM)).astype(np.float32) * 5
    act, state = ctrl.predict(obs)
    assert act.shape == (7, 2) and act.dtype == np.float32 and state is None
    assert np.all(np.abs(act) <= 1.0)
    a, r = ctrl.command(obs)
    unclipped = (np.abs(a) < 1.0) & (np.abs(r) < 1.0)
    np.testing.assert_allclose(act[unclipped, 0], a[unclipped], rtol=1e-6)
    np.testing.assert_allclose(act[unclipped, 1], r[unclipped], rtol=1e-6)


def test_command_rejects_wrong_observation_width() -> None:
    with pytest.raises(ValueError, match="last dimension"):
        LyapunovController().command(np.zeros((3, 4)))


# ----------------------------------------------------------------- gains
@pytest.mark.parametrize("field", ["k2", "k4", "k_delta", "theta_a", "gamma"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_gains_must_be_positive_finite(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"LyapunovGains.{field}"):
        LyapunovGains(**{field: value})


@pytest.mark.parametrize("theta_a", [math.pi / 2, 2.0, 10.0])
def test_theta_a_below_half_pi(theta_a: float) -> None:
    with pytest.raises(ValueError, match=r"theta_a = .*: must be a finite number in \(0, pi/2\)"):
        LyapunovGains(theta_a=theta_a)


def test_default_gains_are_valid() -> None:
    g = LyapunovGains()
    assert 0 < g.theta_a < math.pi / 2
    assert min(g.k2, g.k4, g.k_delta, g.gamma) > 0
