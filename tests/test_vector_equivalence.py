"""The SB3 vec env steps the same trajectories as W independent single-world envs.

Seeding contract (``coordpf_env.vector``): world w of a block whose first slot is
``o`` is seeded with the seed of its first slot, ``s + o + w * N`` after
``seed(s)``, and draws every later initial condition from that same generator.
So a ``CoordPFParallelEnv`` reset with that seed (and reset without a seed after
each episode) must produce bit-identical observations, rewards and episode ends
under the same actions.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.vec_env import CoordPFVecEnv  # noqa: E402
from coordpf_env.env import CoordPFParallelEnv  # noqa: E402
from coordpf_env.scenario import SCENARIOS, get_scenario  # noqa: E402
from coordpf_env.task import FleetTask  # noqa: E402

#: short episodes with a narrow corridor: both terminations and truncations happen
NARROW = get_scenario("line", horizon=4.0, corridor=3.5)
#: the same under every operating condition (S8): its draws must follow the seeds too
HARSH = dataclasses.replace(NARROW, conditions=SCENARIOS["paper_harsh"].conditions)
SEED = 21


def _actions(rng: np.random.Generator, num_envs: int, turn: slice) -> np.ndarray:
    act = rng.uniform(-1.2, 1.2, (num_envs, 2)).astype(np.float32)
    act[turn] = (1.0, 0.4)  # these slots leave the corridor: terminations
    return act


class _ParallelRef:
    """One world driven through the ParallelEnv API, reset after each episode."""

    def __init__(self, scenario, seed: int) -> None:
        self.env = CoordPFParallelEnv(scenario)
        obs, _ = self.env.reset(seed=seed)
        self.agents = list(self.env.possible_agents)
        self.obs = np.stack([obs[a] for a in self.agents])

    def step(self, act: np.ndarray):
        obs, rew, term, trunc, _ = self.env.step({a: act[i] for i, a in enumerate(self.agents)})
        last = np.stack([obs[a] for a in self.agents])
        reward = np.array([rew[a] for a in self.agents], dtype=np.float32)
        t, tr = term[self.agents[0]], trunc[self.agents[0]]
        if t or tr:
            fresh, _ = self.env.reset()
            self.obs = np.stack([fresh[a] for a in self.agents])
        else:
            self.obs = last
        return self.obs, reward, t, tr, last


class _TaskRef:
    """One world driven through FleetTask directly (core.reset_worlds on episode end)."""

    def __init__(self, scenario, seed: int) -> None:
        self.task = FleetTask(scenario, 1)
        self.rng = np.random.default_rng(seed)
        self.state, _, obs = self.task.reset(self.rng)
        self.obs = obs[0]

    def step(self, act: np.ndarray):
        res = self.task.step(self.state, act[None])
        self.state = res.state
        last = res.obs[0]
        t, tr = bool(res.terminated[0]), bool(res.truncated[0])
        if t or tr:
            self.task.core.reset_worlds(self.state, np.array([True]), self.rng)
            self.obs = self.task.evaluate(self.state).obs[0]
        else:
            self.obs = last
        return self.obs, res.reward[0].astype(np.float32), t, tr, last


def _compare(venv: CoordPFVecEnv, refs: list, slots: list[slice], steps: int,
             turn: slice) -> tuple[int, int]:
    obs = venv.reset()
    for ref, sl in zip(refs, slots, strict=True):
        np.testing.assert_array_equal(obs[sl], ref.obs)
    rng = np.random.default_rng(3)
    n_term = n_trunc = 0
    for _ in range(steps):
        act = _actions(rng, venv.num_envs, turn)
        obs, rew, done, infos = venv.step(act)
        for ref, sl in zip(refs, slots, strict=True):
            r_obs, r_rew, term, trunc, last = ref.step(act[sl])
            np.testing.assert_array_equal(obs[sl], r_obs)
            np.testing.assert_array_equal(rew[sl], r_rew)
            assert np.all(done[sl] == (term or trunc))
            if term or trunc:
                n_term += term
                n_trunc += trunc
                for j, info in enumerate(infos[sl]):
                    np.testing.assert_array_equal(info["terminal_observation"], last[j])
                    assert info["TimeLimit.truncated"] is bool(trunc)
            else:
                assert all(i == {} for i in infos[sl])
    return n_term, n_trunc


@pytest.mark.parametrize("scenario", [NARROW, HARSH], ids=["ideal", "harsh"])
@pytest.mark.parametrize("ref_cls", [_ParallelRef, _TaskRef])
def test_vecenv_matches_independent_worlds(ref_cls, scenario) -> None:
    w, n = 4, scenario.n_vehicles
    venv = CoordPFVecEnv(scenario, w)
    venv.seed(SEED)
    refs = [ref_cls(scenario, SEED + k * n) for k in range(w)]
    slots = [slice(k * n, (k + 1) * n) for k in range(w)]
    n_term, n_trunc = _compare(venv, refs, slots, 3 * scenario.max_steps, turn=slice(0, n))
    assert n_term > 0 and n_trunc > 0  # both kinds of episode end were exercised


def test_curriculum_blocks_match_independent_worlds() -> None:
    first = get_scenario("sine", horizon=3.0, corridor=3.5)
    venv = CoordPFVecEnv(scenarios=[first, NARROW], worlds_per_scenario=[2, 3])
    venv.seed(SEED)
    refs, slots = [], []
    offset = 0
    for sc, worlds in ((first, 2), (NARROW, 3)):
        n = sc.n_vehicles
        for k in range(worlds):
            refs.append(_ParallelRef(sc, SEED + offset + k * n))
            slots.append(slice(offset + k * n, offset + (k + 1) * n))
        offset += worlds * n
    n_term, n_trunc = _compare(venv, refs, slots, 2 * NARROW.max_steps, turn=slice(0, 2))
    assert n_term > 0 and n_trunc > 0


def test_fixed_start_worlds_are_identical_copies() -> None:
    venv = CoordPFVecEnv("paper", 3)
    venv.seed(0)
    obs = venv.reset()
    ref = _ParallelRef(venv.scenarios[0], 123)  # a fixed start draws nothing from the rng
    for k in range(3):
        np.testing.assert_array_equal(obs[2 * k:2 * k + 2], ref.obs)
