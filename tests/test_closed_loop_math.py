"""The closed loop away from zero error, against independent computations (SPEC S4, S5).

* S5: along unsaturated transients the heading error relative to the approach angle,
  z = psi_e - delta, obeys its designed dynamics dz/dt = -k2 z - gamma y_e v
  sinc_diff(psi_e, delta), and V1 falls at its designed rate, both checked by finite
  differences of the recorded trajectory (dt = 0.01); delta and sinc_diff are retyped
  here from the SPEC so that the helpers under test do not check themselves.
* S4: v_i^d, dv_i^d/dt and Delta s during transients (followers far from their slots,
  along-track slot offsets b_i != 0, v_1^d = 1.5 m/s) equal the S4 formulas computed
  from the raw baseline geometry (``path.evaluate``), and dv_i^d/dt equals a finite
  difference of v_i^d along a converged run at v_1^d = 1.5 m/s.

Non-default gains throughout, so that a law that ignores a gain is caught.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from baselines.lyapunov import LyapunovController, LyapunovGains
from coordpf_env import FleetCore, FleetState, Trajectory, get_scenario, simulate
from coordpf_env.core import PSI, SIGMA, V, X, Y
from coordpf_env.scenario import RandomStart, Scenario, VehicleLimits

GAINS = LyapunovGains(k2=1.5, k4=0.8, k_delta=0.4, theta_a=0.7, gamma=0.5)
FD_DT = 0.01  # control period of the finite-difference runs [s]


def unsaturated(name: str, v_max: float | None = None, **overrides: Any) -> Scenario:
    """A preset with actuator limits out of reach (the designed dynamics hold exactly)."""
    v_max = get_scenario(name).limits.v_max if v_max is None else v_max
    return get_scenario(name, limits=VehicleLimits(a_max=1e3, r_max=1e3, v_max=v_max),
                        **overrides)


def frame_values(core: FleetCore, state: FleetState) -> dict[str, np.ndarray]:
    """The S4 quantities the core reports for ``state`` (the one place Frame is read)."""
    obs = core.frame(state).obs
    return {"delta_s": obs.delta_s, "v_d": obs.v_d, "v_d_dot": obs.v_d_dot}


def closed_loop(core: FleetCore, state: FleetState, steps: int, gains: LyapunovGains
                ) -> tuple[list[FleetState], list[np.ndarray]]:
    """Run the reference controller on every world of ``core``: states (steps + 1) and
    the accelerations it commanded (steps)."""
    ctrl = LyapunovController(gains, core.scenario.limits)
    states, accels = [state], []
    for _ in range(steps):
        a, r = ctrl.command(core.evaluate(state).obs)
        accels.append(a)
        state, _ = core.step(state, np.stack([a / core.a_max, r / core.r_max], axis=-1))
        states.append(state)
    return states, accels


# ----------------------------------------------------------------- S5, independently
def approach_angle_ref(y_e: np.ndarray, v: np.ndarray, g: LyapunovGains) -> np.ndarray:
    """S5: delta = -sign(v) theta_a tanh(k_delta y_e)."""
    return -np.sign(v) * g.theta_a * np.tanh(g.k_delta * y_e)


def sinc_diff_ref(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(sin a - sin b)/(a - b), the plain quotient; cos a where a and b (nearly) meet."""
    gap = a - b
    near = np.abs(gap) < 1e-6
    return np.where(near, np.cos(a), (np.sin(a) - np.sin(b)) / np.where(near, 1.0, gap))


@pytest.fixture(scope="module", params=["paper", "sine"])
def transient(request: pytest.FixtureRequest) -> tuple[Scenario, Trajectory]:
    """6 s of an unsaturated closed-loop run from the preset's start (seed 3)."""
    sc = unsaturated(request.param, dt=FD_DT, horizon=6.0)
    return sc, simulate(sc, LyapunovController(GAINS, sc.limits), seed=3)


def _heading_terms(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """z = psi_e - delta and delta, samples (T+1, N); psi_e must not wrap on the run."""
    wraps = np.abs(np.diff(traj.psi_e, axis=0)) > math.pi
    assert not wraps.any(), "psi_e wrapped: the law jumps there (S5); pick another start"
    assert np.all(traj.v > 0), "sign(v) must stay fixed for the analysed law"
    delta = approach_angle_ref(traj.y_e, traj.v, GAINS)
    return traj.psi_e - delta, delta


def _within_step_variation(fd: np.ndarray, rate: np.ndarray, atol: float) -> np.ndarray:
    """|fd_k - rate_k| minus what the rate itself moves over the step (plus ``atol``).

    The command is held over a step, so the step's mean rate equals the designed rate at
    the step's start only to O(dt): the finite difference must lie within the rate's own
    change over the step, |rate_{k+1} - rate_k| = O(dt), not an O(1) distance away.
    Returns the excess (<= 0 where the check passes).
    """
    return np.abs(fd - rate[:-1]) - np.abs(np.diff(rate, axis=0)) - atol


def test_heading_error_obeys_designed_dynamics(transient) -> None:
    """S5: dz/dt = -k2 z - gamma y_e v sinc_diff(psi_e, delta) along the transient."""
    sc, traj = transient
    assert not np.any(traj.saturated)
    z, delta = _heading_terms(traj)
    rate = -GAINS.k2 * z - GAINS.gamma * traj.y_e * traj.v * sinc_diff_ref(traj.psi_e, delta)
    fd = np.diff(z, axis=0) / sc.dt
    # measured: excess <= 1.5e-4 rad/s on both presets; a missing delta_dot is ~0.1 rad/s
    excess = _within_step_variation(fd, rate, atol=1e-3)
    assert np.max(excess) <= 0.0, f"dz/dt off its design by {np.max(excess) + 1e-3:.3g} rad/s"
    # teeth: the run is a real transient in which delta moves and z matters
    assert np.max(np.abs(np.diff(delta, axis=0))) / sc.dt > 0.05
    assert np.max(np.abs(z)) > 0.3


def test_v1_decreases_at_designed_rate(transient) -> None:
    """S5: dV1/dt = -k1 s_e^2 + y_e v sin(delta) - (k2/gamma) z^2 along the transient."""
    sc, traj = transient
    z, delta = _heading_terms(traj)
    v1 = 0.5 * (traj.s_e**2 + traj.y_e**2 + z**2 / GAINS.gamma)
    rate = (-sc.k1 * traj.s_e**2 + traj.y_e * traj.v * np.sin(delta)
            - (GAINS.k2 / GAINS.gamma) * z**2)
    fd = np.diff(v1, axis=0) / sc.dt
    # measured: excess <= 8e-4 /s; the cross term of a missing delta_dot is ~0.1 /s
    excess = _within_step_variation(fd, rate, atol=5e-3)
    assert np.max(excess) <= 0.0, f"dV1/dt off its design by {np.max(excess) + 5e-3:.3g} /s"
    assert np.all(v1[-1] < 0.5 * v1[0])


def test_leader_speed_error_decays_at_k4(transient) -> None:
    """S5 speed law on the leader (v^d = v_1^d, constant): a = -k4 (v - v_1^d), and the
    integrated speed follows it exactly (v' = a, held over the step)."""
    sc, traj = transient
    err = traj.v[:, 0] - sc.v1_d
    np.testing.assert_allclose(traj.accel[:, 0], -GAINS.k4 * err[:-1], atol=1e-6)
    np.testing.assert_allclose(np.diff(traj.v[:, 0]), traj.accel[:, 0] * sc.dt, atol=1e-12)
    assert np.max(np.abs(err)) > 0.5


# ----------------------------------------------------------------- S4, independently
def s4_reference(sc: Scenario, q: np.ndarray) -> dict[str, np.ndarray]:
    """S4 from the raw baseline geometry at state rows ``q`` (5, W, N).

    Own arc length by S3a, s_i(sigma) = sigma - d_i (theta(sigma) - theta(0)); the slot
    at sigma_1 + b_i; on a closed path Delta s wrapped to (-L_i/2, L_i/2] with
    L_i = L - d_i (theta(L) - theta(0)); s_dot_i = k1 s_e + v cos psi_e with the errors
    taken to the own target p(sigma_i) + d_i n(sigma_i).
    """
    path = sc.path
    d = np.asarray(sc.offsets)
    b = np.asarray(sc.along_offsets)
    leader = np.arange(len(d)) == 0
    theta0 = float(path.evaluate(np.zeros(1)).theta[0])
    sigma = q[SIGMA]
    slot_sigma = sigma[:, :1] + b
    slot, own = path.evaluate(slot_sigma), path.evaluate(sigma)

    def arc(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return s - d * (theta - theta0)

    ds = arc(slot_sigma, slot.theta) - arc(sigma, own.theta)
    if path.closed:
        lap_turn = float(path.evaluate(np.array([path.length])).theta[0]) - theta0
        lap = path.length - d * lap_turn
        ds = lap / 2 - np.mod(lap / 2 - ds, lap)
    ds = np.where(leader, 0.0, ds)
    tx, ty = own.x - d * np.sin(own.theta), own.y + d * np.cos(own.theta)
    ex, ey = q[X] - tx, q[Y] - ty
    s_e = ex * np.cos(own.theta) + ey * np.sin(own.theta)
    s_dot = sc.k1 * s_e + q[V] * np.cos(q[PSI] - own.theta)
    stretch = 1.0 - d * slot.kappa
    v1, k_v = sc.v1_d, sc.k_v
    v_d = np.where(leader, v1, stretch * v1 + (2 / math.pi) * k_v * np.arctan(ds))
    v_d_dot = np.where(leader, 0.0, -d * slot.dkappa * v1**2
                       + (2 / math.pi) * k_v * (stretch * v1 - s_dot) / (1.0 + ds**2))
    return {"delta_s": ds, "v_d": v_d, "v_d_dot": v_d_dot,
            "stretch_slot": stretch, "stretch_own": 1.0 - d * own.kappa, "g_slot": slot.dkappa}


TRANSIENT_CASES = {
    # open path, three vehicles on both sides, along-track slots, far out of place
    "sine": dict(offsets=(0.0, 5.0, -4.0), along_offsets=(0.0, 6.0, -3.0),
                 start=RandomStart(along=(-12.0, 12.0), cross=(-3.0, 3.0), heading=(-0.8, 0.8),
                                   speed=(0.2, 1.2))),
    # closed path: followers up to ~0.4 lap off their slots, so Delta s wraps
    "waypoints": dict(offsets=(0.0, 3.0), along_offsets=(0.0, 5.0),
                      start=RandomStart(sigma0=(0.0, 300.0), along=(-120.0, 120.0),
                                        cross=(-2.0, 2.0), heading=(-0.5, 0.5),
                                        speed=(0.2, 1.2))),
}


@pytest.fixture(scope="module", params=sorted(TRANSIENT_CASES))
def s4_transient(request: pytest.FixtureRequest):
    """8 worlds, 4 s of closed loop at v_1^d = 1.5 m/s from far-off starts."""
    sc = unsaturated(request.param, v1_d=1.5, v_max=3.0, dt=0.05, horizon=4.0,
                     **TRANSIENT_CASES[request.param])
    core = FleetCore(sc, 8)
    states, accels = closed_loop(core, core.initial_state(np.random.default_rng(5)),
                                 sc.max_steps, GAINS)
    return sc, core, states, accels


def test_s4_during_transients_matches_raw_geometry(s4_transient) -> None:
    """Delta s, v_i^d and dv_i^d/dt of the core equal S4 from the raw path geometry."""
    sc, core, states, _ = s4_transient
    refs = [s4_reference(sc, s.q) for s in states[::4]]
    for k, (state, ref) in enumerate(zip(states[::4], refs, strict=True)):
        got = frame_values(core, state)
        for name in ("delta_s", "v_d", "v_d_dot"):
            np.testing.assert_allclose(got[name], ref[name], rtol=1e-9, atol=1e-9,
                                       err_msg=f"{name} at sample {4 * k}")
    # teeth: far from the slots, where the evaluation point and the speed factor matter
    ds = np.abs(np.stack([r["delta_s"] for r in refs]))
    assert np.max(ds) > 5.0
    gap = np.stack([np.abs(r["stretch_slot"] - r["stretch_own"]) for r in refs])
    assert np.max(gap) * sc.v1_d > 0.01  # kappa at the slot vs at the own rabbit
    g = np.stack([np.abs(r["g_slot"]) for r in refs])
    assert np.max(g * np.abs(core.d)) * sc.v1_d * (sc.v1_d - 1.0) > 1e-3  # (v1)^2 vs v1
    if sc.path.closed:
        assert np.max(ds[..., 1:]) > 0.3 * core.lap[1] / 2  # reaches far round the lap


def test_follower_speed_law_during_transients(s4_transient) -> None:
    """S5 speed law: a = v_i^d_dot - k4 (v - v_i^d) with the S4 reference (float32 obs)."""
    sc, _, states, accels = s4_transient
    for state, a in zip(states[:-1], accels, strict=True):
        ref = s4_reference(sc, state.q)
        expect = ref["v_d_dot"] - GAINS.k4 * (state.q[V] - ref["v_d"])
        np.testing.assert_allclose(a, expect, atol=1e-5)
    assert max(float(np.max(np.abs(s4_reference(sc, s.q)["v_d_dot"][:, 1:]))) for s in states
               ) > 0.02


def test_speed_rate_matches_finite_difference_at_1p5() -> None:
    """S4 eq. 17 at v_1^d = 1.5 m/s: along a converged run (sigma_1' = v_1^d), the
    reported dv_i^d/dt equals the central difference of v_i^d, so the feed-forward is
    -d g (v_1^d)^2 (not the paper's d g v_1^d, which agrees only at 1 m/s)."""
    dt = 0.02
    sc = get_scenario("sine", v1_d=1.5, limits=VehicleLimits(v_max=3.0), dt=dt, horizon=6.0,
                      offsets=(0.0, 5.0, -4.0),
                      start=RandomStart(sigma0=(7.0, 7.0), along=(0.0, 0.0), cross=(0.0, 0.0),
                                        heading=(0.0, 0.0), speed=(1.5, 1.5)))
    core = FleetCore(sc, 1)
    state = core.initial_state(np.random.default_rng(0))
    state.q[V] = s4_reference(sc, state.q)["v_d"]  # each vehicle at its slot's pace
    states, _ = closed_loop(core, state, sc.max_steps, GAINS)
    vals = [frame_values(core, s) for s in states]
    v_d = np.stack([v["v_d"][0] for v in vals])
    v_d_dot = np.stack([v["v_d_dot"][0] for v in vals])
    sigma1 = np.array([s.q[SIGMA][0, 0] for s in states])
    assert np.max(np.abs((sigma1[2:] - sigma1[:-2]) / (2 * dt) - sc.v1_d)) < 1e-4  # converged
    fd = (v_d[2:] - v_d[:-2]) / (2 * dt)
    np.testing.assert_allclose(fd[:, 1:], v_d_dot[1:-1, 1:], atol=2e-4)
    ff = np.abs(np.stack([s4_reference(sc, s.q)["g_slot"][0] for s in states]) * core.d)
    assert np.max(ff) * sc.v1_d * (sc.v1_d - 1.0) > 1e-2  # the two laws differ by 50x atol
