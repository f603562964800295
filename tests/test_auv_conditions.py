"""The AUV under the operating conditions (SPEC S8 with S9).

A current acts on the relative velocity: the ground velocity is R(psi) [u, v] + w and
the hydrodynamics see only [u, v] (checked against the derivative without current and
against the Galilean shift of a whole trajectory). The backstepping reference runs on
``paper_auv`` in a cross current and under the sensing noise of ``PAPER_SENSING``
without termination, its sway and sideslip bounded; seeded runs are bit-identical.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from baselines.lyapunov import lyapunov_policy
from coordpf_env.conditions import Conditions, ConstantCurrent, VortexCurrent
from coordpf_env.core import PSI, SWAY, V, X, Y
from coordpf_env.scenario import PAPER_SENSING, Scenario, get_scenario
from coordpf_env.task import FleetTask

CROSS_CURRENT = ConstantCurrent(speed=0.2, direction=math.pi / 2)


def _auv(conditions: Conditions | None, horizon: float | None = None) -> Scenario:
    sc = dataclasses.replace(get_scenario("paper_auv"), conditions=conditions)
    return dataclasses.replace(sc, horizon=horizon) if horizon is not None else sc


def test_current_adds_to_the_ground_velocity_of_the_relative_motion() -> None:
    """The derivative with a vortex current minus the one without is w (written out
    here) in x', y' and exactly zero in every other row (u', v', r' see the relative
    velocity only; the rabbit sees the water-relative course and speed)."""
    sc = _auv(Conditions(current=VortexCurrent(peak_speed=0.4, center=(3.0, -2.0),
                                               core_radius=15.0)))
    core, ideal = FleetTask(sc, 4).core, FleetTask(_auv(None), 4).core
    state = core.initial_state(np.random.default_rng(0))
    q = state.q.copy()
    rng = np.random.default_rng(1)
    q[V] = rng.uniform(0.5, 1.5, q[V].shape)
    q[SWAY] = rng.uniform(-0.1, 0.1, q[SWAY].shape)
    q[PSI] = rng.uniform(-math.pi, math.pi, q[PSI].shape)
    f, n = np.full((4, 2), 4.0), np.full((4, 2), -0.5)
    assert core.realised is not None
    with_w = core.derivative(q, f, n, aux=state.aux)
    without = ideal.derivative(q, f, n)
    r0 = 15.0 / 1.12091  # Lamb-Oseen: u(r) = G / (2 pi r) (1 - exp(-r^2/r0^2))
    gamma = 0.4 * 2 * math.pi * 15.0 / (1 - math.exp(-(15.0 / r0) ** 2))
    dx, dy = q[X] - 3.0, q[Y] + 2.0
    rad = np.hypot(dx, dy)
    speed = gamma / (2 * math.pi * rad) * (1 - np.exp(-(rad / r0) ** 2))
    np.testing.assert_allclose(with_w[X] - without[X], -speed * dy / rad, rtol=1e-4,
                               atol=1e-12)
    np.testing.assert_allclose(with_w[Y] - without[Y], speed * dx / rad, rtol=1e-4, atol=1e-12)
    np.testing.assert_array_equal(with_w[2:], without[2:])
    # and the ground velocity without current is R(psi) [u, v] (eq. 3), retyped here
    np.testing.assert_allclose(without[X], q[V] * np.cos(q[PSI]) - q[SWAY] * np.sin(q[PSI]),
                               atol=1e-15)
    np.testing.assert_allclose(without[Y], q[V] * np.sin(q[PSI]) + q[SWAY] * np.cos(q[PSI]),
                               atol=1e-15)


def test_a_uniform_current_shifts_the_whole_track_by_w_t() -> None:
    """Held thrust and torque for 30 s: with a uniform current every body velocity and
    heading are those of still water, and the track is the still-water one plus w t."""
    sc_w = _auv(Conditions(current=CROSS_CURRENT), horizon=30.0)
    sc_0 = _auv(None, horizon=30.0)
    act = np.array([[[0.6, 0.2], [0.4, -0.3]]])
    tracks = []
    for sc in (sc_w, sc_0):
        task = FleetTask(sc, 1)
        state, _, _ = task.reset(np.random.default_rng(0))
        for _ in range(sc.max_steps):
            state = task.step(state, act).state
        tracks.append(state.q[:, 0])
    (qw, q0), t = tracks, 30.0
    np.testing.assert_allclose(qw[X], q0[X] + 0.2 * math.cos(math.pi / 2) * t, atol=1e-9)
    np.testing.assert_allclose(qw[Y], q0[Y] + 0.2 * t, atol=1e-9)
    for row in (PSI, V, SWAY):
        np.testing.assert_allclose(qw[row], q0[row], atol=1e-12)
    assert abs(qw[Y] - q0[Y]).min() > 5.0  # the current did move it


def _run(sc: Scenario, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q (T+1, rows, N), formation error (T+1, N), observations (T+1, N, D)) of the
    reference controller on one world; fails on a termination."""
    task = FleetTask(sc, 1)
    policy = lyapunov_policy(sc)
    state, frame, obs = task.reset(np.random.default_rng(seed))
    qs, fe, ob = [state.q[:, 0].copy()], [frame.formation_error[0].copy()], [obs[0]]
    for _ in range(sc.max_steps):
        act, _ = policy.predict(obs[0])
        res = task.step(state, act[None].astype(np.float64))
        assert not res.terminated.any()
        state, obs = res.state, res.obs
        qs.append(state.q[:, 0].copy())
        fe.append(res.frame.formation_error[0].copy())
        ob.append(obs[0])
    return np.array(qs), np.array(fe), np.array(ob)


def _bounded_sway(q: np.ndarray) -> None:
    beta = np.arctan2(q[:, SWAY], q[:, V])
    assert np.abs(q[:, SWAY]).max() < 0.15  # m/s
    assert np.abs(beta[len(beta) // 10:]).max() < 0.15  # rad, after the first 10 %


def test_backstepping_under_noise_is_seeded_and_bounded() -> None:
    """20 s of paper_auv under PAPER_SENSING and a cross current: no termination, sway
    and sideslip bounded, bit-identical for one seed, different for another."""
    sc = _auv(Conditions(sensing=PAPER_SENSING, current=CROSS_CURRENT), horizon=20.0)
    q1, fe1, o1 = _run(sc, seed=2)
    q2, fe2, o2 = _run(sc, seed=2)
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(fe1, fe2)
    np.testing.assert_array_equal(o1, o2)
    q3, _, _ = _run(sc, seed=3)
    assert not np.array_equal(q1[-1], q3[-1])
    _bounded_sway(q1)


@pytest.mark.slow
@pytest.mark.parametrize("parts, worst_rms", [
    ({"current": CROSS_CURRENT}, 1.0), ({"sensing": PAPER_SENSING}, 0.5)])
def test_backstepping_on_paper_auv_under_conditions(parts: dict, worst_rms: float) -> None:
    """The whole 120 s episode: no termination, sway and sideslip bounded, and a formation
    error that stays bounded over the second half (RMS < ``worst_rms`` m) though the
    law is unaware of the current and sees noisy measurements; the current leaves an
    offset that the ideal world does not have."""
    q, fe, _ = _run(_auv(Conditions(**parts)))
    _bounded_sway(q)
    rms = np.sqrt((fe[len(fe) // 2:] ** 2).mean(axis=0))
    assert rms.max() < worst_rms
    if "current" in parts:
        assert rms.min() > 0.1  # the steady offset of an unaware law (S8a)
