"""One producer of frames and observations: the compiled evaluation, run once per state and
only on the worlds a reset or restart touches."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from coordpf_env.conditions import Conditions
from coordpf_env.core import PSI, FleetCore, V
from coordpf_env.episode import run_episodes
from coordpf_env.policy import ZeroPolicy
from coordpf_env.scenario import PAPER_LINK, PAPER_SENSING, get_scenario
from coordpf_env.task import FleetTask
from coordpf_env.vector import FleetVectorEnv
from coordpf_env.view import WorldBatch


@pytest.fixture
def evaluations(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The number of worlds of every FleetCore.evaluate call (advance's own included)."""
    calls: list[int] = []
    evaluate, advance = FleetCore.evaluate, FleetCore.advance

    def counting_evaluate(self: FleetCore, state: Any, *args: Any, **kwargs: Any) -> Any:
        calls.append(state.q.shape[1])
        return evaluate(self, state, *args, **kwargs)

    def counting_advance(self: FleetCore, state: Any, *args: Any, **kwargs: Any) -> Any:
        if self.realised is None:  # the one-call step evaluates inside the kernel
            calls.append(state.q.shape[1])
        return advance(self, state, *args, **kwargs)

    monkeypatch.setattr(FleetCore, "evaluate", counting_evaluate)
    monkeypatch.setattr(FleetCore, "advance", counting_advance)
    return calls


@pytest.mark.parametrize("name", ["racetrack", "paper_harsh", "paper_auv"])
def test_a_restart_evaluates_its_worlds_as_the_whole_batch_would(name: str) -> None:
    """The evaluation of the restarted worlds alone equals those rows of the whole batch's."""
    task = FleetTask(get_scenario(name), 5)
    batch = WorldBatch(task)
    batch.seed(list(range(5)))
    batch.reset()
    assert batch.state is not None
    state = batch.state
    worlds = np.array([1, 3])
    fresh = batch.restart(state, worlds)
    whole = task.evaluate(state)
    assert fresh.obs.shape[0] == 2
    np.testing.assert_array_equal(fresh.obs, whole.obs[worlds])
    np.testing.assert_array_equal(fresh.frame.formation_error, whole.frame.formation_error[worlds])
    for a, b in zip(fresh.frame.measured, whole.frame.measured, strict=True):
        if a is not None:
            np.testing.assert_array_equal(a, b[worlds])


def test_a_spliced_frame_takes_the_given_rows() -> None:
    sc = get_scenario("racetrack", conditions=Conditions(sensing=PAPER_SENSING, link=PAPER_LINK))
    task = FleetTask(sc, 4)
    rng = np.random.default_rng(0)
    old = task.evaluate(task.core.initial_state(rng)).frame
    new = task.evaluate(task.core.initial_state(rng, 2)).frame
    worlds = np.array([0, 2])
    out = old.splice(worlds, new)
    for got, a, b in ((out.formation_error, old.formation_error, new.formation_error),
                      (out.obs.delta_s, old.obs.delta_s, new.obs.delta_s),
                      (out.measured.aoi, old.measured.aoi, new.measured.aoi),
                      (out.target_x, old.target_x, new.target_x)):
        np.testing.assert_array_equal(got[worlds], b)
        np.testing.assert_array_equal(got[[1, 3]], a[[1, 3]])
    assert out.obs.aoi is None and out.measured is not out.obs
    assert not np.array_equal(old.formation_error[worlds], new.formation_error)  # unchanged


def test_a_vector_reset_and_restart_evaluate_once(evaluations: list[int]) -> None:
    env = FleetVectorEnv(4, "line", max_episode_steps=3)
    env.reset(seed=0)
    assert evaluations == [4]  # one evaluation of every world
    for _ in range(3):
        env.step(np.zeros((4, 6), dtype=np.float32))
    evaluations.clear()
    env.step(np.zeros((4, 6), dtype=np.float32))  # every world restarts: the step, then them
    assert evaluations == [4, 4]


def test_the_sb3_vec_env_resets_and_restarts_evaluate_once(evaluations: list[int]) -> None:
    pytest.importorskip("stable_baselines3")
    from agents.vec_env import CoordPFVecEnv

    sb3 = CoordPFVecEnv(get_scenario("line", horizon=0.3), n_worlds=3)
    sb3.seed(0)
    evaluations.clear()
    sb3.reset()
    sb3.step(np.zeros((9, 2), dtype=np.float32))
    assert evaluations == [3, 3]
    sb3.step(np.zeros((9, 2), dtype=np.float32))
    sb3.step(np.zeros((9, 2), dtype=np.float32))  # horizon: every world ends and restarts
    assert evaluations == [3, 3, 3, 3, 3]


def test_an_episode_restart_evaluates_only_the_redrawn_worlds(evaluations: list[int]) -> None:
    """run_episodes re-draws a terminated world to keep the batch finite: only the re-drawn
    worlds are evaluated again (every other evaluation is a step of all three)."""
    sc = get_scenario("line", corridor=6.0, horizon=20.0)
    task = FleetTask(sc, 3)
    state = task.core.initial_state(np.random.default_rng(5))
    state.q[PSI, 0] = np.pi / 2  # world 0 heads across its paths and leaves the corridor
    state.q[V, 0] = 1.0
    run_episodes(task, ZeroPolicy(), state)
    restarts = [k for k in evaluations[1:] if k != 3]
    assert evaluations[0] == 3 and restarts and all(k < 3 for k in restarts), evaluations
