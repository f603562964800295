"""The S7 geometric formation error against independent geometry.

* On circles (both senses), closed form: the leader's distance to its path is
  | |Q - c| - R |, and follower i's slot p(sigma_1 + b_i) + d_i n(sigma_1 + b_i) sits on
  the circle of radius R - d_i (counter-clockwise; R + d_i clockwise) at polar angle
  phi_0 +- (sigma_1 + b_i) / R.
* On an open sinusoid: the leader's distance to a dense polyline of the path (brute
  force over point-to-segment distances) and the slot from the S3 formula with the
  left normal n = (-sin theta, cos theta) of ``path.evaluate``.
* The recorded episode (``simulate``) reports the same closed-form numbers, and the
  fleet-level S7 metrics aggregate per-vehicle errors as documented.

In the scattered states the leader's rabbit is moved off its projection, so a
"distance to the rabbit" fails there.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.lyapunov import LyapunovController
from coordpf_env import FleetCore, FleetState, Trajectory, episode_metrics, get_scenario, simulate
from coordpf_env.core import SIGMA, X, Y
from coordpf_env.paths import Circle, Path
from coordpf_env.scenario import RandomStart, Scenario

WORLDS = 16
#: far-off starts: followers up to 8 m off their slots along the path, 4 m across
SCATTERED = RandomStart(sigma0=(0.0, 150.0), along=(-8.0, 8.0), cross=(-4.0, 4.0),
                        heading=(-1.0, 1.0), speed=(0.2, 1.0))


def reported_error(core: FleetCore, state: FleetState) -> np.ndarray:
    """The core's S7 formation error (W, N) (the one place Frame is read)."""
    return core.frame(state).formation_error


def scattered_state(sc: Scenario, seed: int, rabbit_shift: float = 3.0
                    ) -> tuple[FleetCore, FleetState]:
    """W worlds from ``sc``'s start; the leader's rabbit then moved up to +-rabbit_shift m
    along the path (its vehicle stays), so that it is no longer its projection."""
    core = FleetCore(sc, WORLDS)
    rng = np.random.default_rng(seed)
    state = core.initial_state(rng)
    shift = rng.uniform(-rabbit_shift, rabbit_shift, size=WORLDS)
    shift[np.abs(shift) < 0.5] = 1.0
    state.q[SIGMA][:, 0] += shift
    return core, state


def circle_slots(circle: Circle, sc: Scenario, sigma1: np.ndarray) -> tuple[np.ndarray, ...]:
    """Closed-form slot positions (W, N) on a circle for leader targets ``sigma1`` (W,)."""
    d = np.asarray(sc.offsets)
    b = np.asarray(sc.along_offsets)
    sense = -1.0 if circle.clockwise else 1.0
    phi = circle.start_angle + sense * (sigma1[:, None] + b) / circle.radius
    radius = circle.radius - sense * d  # the left normal points inwards on a CCW circle
    return (circle.center[0] + radius * np.cos(phi), circle.center[1] + radius * np.sin(phi))


@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_formation_error_closed_form(clockwise: bool) -> None:
    circle = Circle(center=(4.0, -7.0), radius=30.0, clockwise=clockwise, start_angle=0.4)
    sc = get_scenario("circle", path=circle, offsets=(0.0, 4.0, -5.0),
                      along_offsets=(0.0, 6.0, -9.0), start=SCATTERED)
    core, state = scattered_state(sc, seed=1)
    x, y = state.q[X], state.q[Y]
    sx, sy = circle_slots(circle, sc, state.q[SIGMA][:, 0])
    expect = np.hypot(x - sx, y - sy)
    expect[:, 0] = np.abs(np.hypot(x[:, 0] - circle.center[0], y[:, 0] - circle.center[1])
                          - circle.radius)
    np.testing.assert_allclose(reported_error(core, state), expect, atol=1e-9)
    assert np.min(expect[:, 1:]) > 0.5  # really out of formation
    rabbit = sc.path.evaluate(state.q[SIGMA][:, 0])
    to_rabbit = np.hypot(x[:, 0] - rabbit.x, y[:, 0] - rabbit.y)
    assert np.all(to_rabbit - expect[:, 0] > 0.01)  # the leader's rabbit is not the answer


def polyline_distance(path: Path, qx: np.ndarray, qy: np.ndarray, lo: float, hi: float,
                      step: float = 0.01) -> np.ndarray:
    """Brute force: distance from each point to the polyline p(sigma), sigma in [lo, hi]."""
    smp = path.evaluate(np.arange(lo, hi + step, step))
    ax, ay = smp.x[:-1], smp.y[:-1]
    ux, uy = np.diff(smp.x), np.diff(smp.y)
    out = np.empty(len(qx))
    for k, (px, py) in enumerate(zip(qx, qy, strict=True)):
        t = np.clip(((px - ax) * ux + (py - ay) * uy) / (ux * ux + uy * uy), 0.0, 1.0)
        out[k] = np.min(np.hypot(px - ax - t * ux, py - ay - t * uy))
    return out


def test_sine_formation_error_brute_force() -> None:
    """Open sinusoid (min radius of curvature 20 m; |cross| <= 4 m keeps the nearest
    point local): leader by brute force, followers by the S3 slot formula."""
    sc = get_scenario("sine", offsets=(0.0, 5.0, -4.0), along_offsets=(0.0, 7.0, -5.0),
                      start=SCATTERED)
    core, state = scattered_state(sc, seed=2)
    x, y, sigma1 = state.q[X], state.q[Y], state.q[SIGMA][:, 0]
    d, b = np.asarray(sc.offsets), np.asarray(sc.along_offsets)
    slot = sc.path.evaluate(sigma1[:, None] + b)
    sx = slot.x - d * np.sin(slot.theta)
    sy = slot.y + d * np.cos(slot.theta)
    got = reported_error(core, state)
    np.testing.assert_allclose(got[:, 1:], np.hypot(x - sx, y - sy)[:, 1:], atol=1e-9)
    lead = polyline_distance(sc.path, x[:, 0], y[:, 0], float(sigma1.min()) - 20.0,
                             float(sigma1.max()) + 20.0)
    np.testing.assert_allclose(got[:, 0], lead, atol=1e-5)  # chord sag of 1 cm segments
    assert np.max(lead) > 1.0


def test_recorded_formation_error_on_the_paper_circle() -> None:
    """``simulate`` on the paper's circle (R = 50 m, counter-clockwise about 0) with an
    along-track slot b = 4 m: the recorded S7 error equals the closed form, with sigma_1
    read off the leader's recorded target position."""
    sc = get_scenario("paper", along_offsets=(0.0, 4.0), dt=0.05, horizon=8.0)
    circle = sc.path
    assert isinstance(circle, Circle) and not circle.clockwise
    traj = simulate(sc, LyapunovController(limits=sc.limits), seed=0)
    phi1 = np.arctan2(traj.target_y[:, 0], traj.target_x[:, 0])  # leader's target, polar
    sigma1 = np.unwrap(phi1 - circle.start_angle) * circle.radius
    sx, sy = circle_slots(circle, sc, sigma1)
    expect = np.hypot(traj.x - sx, traj.y - sy)
    expect[:, 0] = np.abs(np.hypot(traj.x[:, 0], traj.y[:, 0]) - circle.radius)
    np.testing.assert_allclose(traj.formation_error, expect, atol=1e-8)
    assert np.max(expect[:, 1]) > 1.0


def _trajectory(steps: int, formation_error: np.ndarray, delta_s: np.ndarray,
                y_e: np.ndarray | None = None, psi_e: np.ndarray | None = None) -> Trajectory:
    """A hand-made record: the given (T+1, N) samples, zeros elsewhere."""
    n = formation_error.shape[1]
    zeros = np.zeros((steps + 1, n))
    return Trajectory(
        t=np.arange(steps + 1, dtype=np.float64) * 0.1, x=zeros, y=zeros, psi=zeros, v=zeros,
        s_e=zeros, y_e=zeros if y_e is None else y_e, psi_e=zeros if psi_e is None else psi_e,
        delta_s=delta_s, v_d=zeros, formation_error=formation_error, target_x=zeros,
        target_y=zeros, accel=np.zeros((steps, n)), yaw_rate=np.zeros((steps, n)),
        saturated=np.zeros((steps, n), dtype=bool), reward=np.zeros((steps, n)))


def test_s7_error_rms_each_from_its_own_record() -> None:
    """S7 RMS of |y_e| and |psi_e| over the episode and its last half, with different
    values in each record and each half (first half x3), so no entry can borrow another's."""
    steps = 20  # 21 samples: the last half is samples 10..20
    early = np.arange(steps + 1) < (steps + 1) // 2
    y_e = np.where(early, 3.0, 1.0)[:, None] * np.array([[0.5, -0.5]])
    psi_e = np.where(early, 3.0, 1.0)[:, None] * np.array([[-0.2, 0.1]])
    m = episode_metrics(_trajectory(steps, np.zeros_like(y_e), np.zeros_like(y_e),
                                    y_e=y_e, psi_e=psi_e))
    for key, arr in (("y_e", y_e), ("psi_e", psi_e)):
        assert m[f"{key}_rms"] == pytest.approx(math.sqrt(np.mean(arr**2)))
        assert m[f"{key}_rms_last_half"] == pytest.approx(math.sqrt(np.mean(arr[10:] ** 2)))
    assert m["psi_e_rms_last_half"] == pytest.approx(math.sqrt((0.04 + 0.01) / 2))


def test_fleet_formation_metrics_aggregate_per_vehicle() -> None:
    """S7: unequal per-vehicle errors (0, 1, 4 m at the end): fleet final = the max,
    fleet RMS over vehicles and time, per-vehicle entries as given."""
    steps = 10
    e = np.tile(np.array([0.0, 1.0, 4.0]), (steps + 1, 1))
    e[: steps // 2] *= 2.0
    m = episode_metrics(_trajectory(steps, e, np.zeros_like(e)))
    assert m["formation_final"] == pytest.approx(4.0)
    assert m["formation_final/1"] == pytest.approx(1.0)
    assert m["formation_rms/2"] == pytest.approx(math.sqrt(np.mean(e[:, 2] ** 2)))
    assert m["formation_rms"] == pytest.approx(math.sqrt(np.mean(e**2)))
