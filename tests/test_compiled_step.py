"""The compiled step's numerical contract and its own rules.

- Every preset's trajectory (1,000 steps, two worlds, the commands the reference
  controller gave the numpy core, replayed) agrees with the numpy core it replaced,
  recorded in ``tests/data/golden_numpy.npz`` by ``tools/golden_trajectories.py`` at
  commit 8f818de: state and reward to 1e-12 relative, the float32 observation to one
  float32 rounding.
- The ideal world's one-call step (``FleetCore.advance``) equals the general path
  (``FleetCore.step`` then ``FleetCore.evaluate``) bit for bit; the action rule (clip,
  count, scale) and the S8c actuator in the compiled step equal their formulas.
- Seeded episodes are bit-identical run to run (across worker counts: the vector
  equivalence tests, ``tests/test_vector_equivalence.py``).
- A blown-up state gives NaN geometry, terminates, and keeps outputs finite.
- The shared-equation machinery: ``jit.where`` compiled equals ``np.where``; the
  kernel cache is keyed by the sources.
"""

from __future__ import annotations

import importlib.util
import math
import pathlib

import numba
import numpy as np
import pytest

from coordpf_env import jit
from coordpf_env.env import CoordPFParallelEnv
from coordpf_env.scenario import SCENARIOS, get_scenario
from coordpf_env.task import FleetTask
from tests.sources import repo_file

GOLDEN = pathlib.Path(__file__).resolve().parent / "data" / "golden_numpy.npz"


def _tool():
    spec = importlib.util.spec_from_file_location("golden_trajectories",
                                                  repo_file("tools", "golden_trajectories.py"))
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as f:
        return {k: f[k] for k in f.files}


with np.load(GOLDEN) as _f:
    #: the presets the numpy core recorded (the S10 graph presets came after it)
    RECORDED = sorted({k.split("/")[0] for k in _f.files})


def test_every_star_preset_is_recorded() -> None:
    """Only the S10 graph presets (a graph or the integral law) are missing from the file."""
    missing = set(SCENARIOS) - set(RECORDED)
    assert missing == {"chain5_lossy", "ring5", "leader_current", "swap3"}


@pytest.mark.parametrize("name", RECORDED)
def test_trajectories_agree_with_the_numpy_core(name: str, golden: dict[str, np.ndarray]
                                                ) -> None:
    got = _tool().trajectories(name, golden[f"{name}/actions"])
    q, reward = golden[f"{name}/q"], golden[f"{name}/reward"]
    assert got["q"].shape == q.shape and np.isfinite(q).all()
    np.testing.assert_array_less(np.abs(got["q"] - q), 1e-12 * np.maximum(np.abs(q), 1.0) + 1e-300)
    np.testing.assert_array_less(np.abs(got["reward"] - reward),
                                 1e-12 * np.maximum(np.abs(reward), 1.0) + 1e-300)
    # the float32 observation: one float32 rounding of a quantity within 1e-12 relative
    obs = golden[f"{name}/obs"].astype(np.float64)
    ulp = np.spacing(np.abs(obs).astype(np.float32)).astype(np.float64)
    allowed = np.maximum(ulp * 1.01, 1e-12 * np.maximum(np.abs(obs), 1.0))
    np.testing.assert_array_less(np.abs(got["obs"].astype(np.float64) - obs), allowed)


def test_the_golden_check_can_fail(golden: dict[str, np.ndarray]) -> None:
    """A change of one part in 1e9 of one step's command is seen by the comparison."""
    tool = _tool()
    sc = get_scenario("paper")
    task = FleetTask(sc, 2)
    state, _, _ = task.reset(np.random.default_rng(0))
    act = np.full((2, 2, 2), 0.1)
    bumped = task.step(state, act * (1 + 1e-9)).state.q
    plain = task.step(state, act).state.q
    assert tool.relative_error(bumped, plain) > 1e-12


@pytest.mark.parametrize("name", ["line", "racetrack", "figure_eight", "waypoints", "fleet5",
                                  "varying_speed", "paper_dynamic", "auv_pipeline"])
def test_advance_equals_step_then_evaluate(name: str) -> None:
    sc = get_scenario(name)
    core = FleetTask(sc, 3).core
    rng = np.random.default_rng(4)
    state = core.initial_state(rng)
    for _ in range(5):
        action = rng.uniform(-1.3, 1.3, (3, sc.n_vehicles, 2))
        new, cmd, ev = core.advance(state, action)
        np.testing.assert_array_equal(cmd.action, np.clip(action, -1, 1))
        np.testing.assert_array_equal(cmd.clipped, np.count_nonzero(np.abs(action) > 1, axis=-1))
        scale = np.array(core.input_max)
        np.testing.assert_array_equal(np.stack([cmd.accel, cmd.yaw_rate], axis=-1),
                                      np.clip(action, -1, 1) * scale)
        ref, ref_cmd = core.step(state, action)
        ref_ev = core.evaluate(ref, ref_cmd.action)
        np.testing.assert_array_equal(new.q, ref.q)
        np.testing.assert_array_equal(new.t, ref.t)
        np.testing.assert_array_equal(ev.obs, ref_ev.obs)
        np.testing.assert_array_equal(ev.reward, ref_ev.reward)
        np.testing.assert_array_equal(ev.terms, ref_ev.terms)
        for got, want in zip(ev.frame[1:6], ref_ev.frame[1:6], strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(ev.frame.formation_error, ref_ev.frame.formation_error)
        state = new


@pytest.mark.parametrize("name", ["racetrack", "paper_harsh", "paper_auv"])
def test_seeded_episodes_are_bit_identical_run_to_run(name: str) -> None:
    def run() -> list[np.ndarray]:
        env = CoordPFParallelEnv(name)
        obs, _ = env.reset(seed=11)
        rng = np.random.default_rng(2)
        out = [np.stack(list(obs.values()))]
        for _ in range(40):
            act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
            obs, rew, *_ = env.step(act)
            out += [np.stack(list(obs.values())), np.array(list(rew.values()))]
        return out

    for a, b in zip(run(), run(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_blown_up_state_terminates_with_finite_outputs() -> None:
    sc = get_scenario("racetrack")
    task = FleetTask(sc, 2)
    state, _, _ = task.reset(np.random.default_rng(0))
    state.q[0, 1, 2] = np.nan  # world 1, vehicle 2: x is NaN
    res = task.step(state, np.zeros((2, 3, 2)))
    assert list(res.terminated) == [False, True]
    assert np.isfinite(res.obs).all() and np.isfinite(res.reward).all()
    assert np.isnan(sc.path.pose(np.array([np.nan])).x[0])
    worst = -sum(vars(sc.reward).values()) * (1 + sc.max_steps - 1)
    assert res.reward[1, 2] == pytest.approx(worst)  # the non-finite reward is the worst one


def test_where_compiled_equals_numpy() -> None:
    @numba.njit(**jit.OPTIONS)
    def pick(c: bool, a: float, b: float) -> float:
        return jit.where(c, a, b)

    assert pick(True, 1.5, -2.0) == 1.5 and pick(False, 1.5, -2.0) == -2.0
    cond = np.array([True, False, True])
    np.testing.assert_array_equal(jit.where(cond, np.arange(3.0), -1.0), [0.0, -1.0, 2.0])


def test_the_kernel_cache_is_keyed_by_the_sources(tmp_path: pathlib.Path) -> None:
    for name in ("a.py", "b.py"):
        (tmp_path / name).write_text("x = 1\n")
    first = jit.source_digest(tmp_path)
    (tmp_path / "b.py").write_text("x = 2\n")
    assert jit.source_digest(tmp_path) != first
    (tmp_path / "b.py").write_text("x = 1\n")
    assert jit.source_digest(tmp_path) == first
    if jit.CACHE_DIR is not None:
        assert jit.source_digest(jit.PACKAGE) in jit.CACHE_DIR


def test_the_fast_action_path_keeps_the_checks() -> None:
    env = CoordPFParallelEnv("line")
    env.reset(seed=0)
    good = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    env.step(good)
    with pytest.raises(ValueError, match="action for vehicle_1 must be finite"):
        env.step({**good, "vehicle_1": np.array([math.nan, 0.0])})
    with pytest.raises(ValueError, match="unknown agent id 'vehicle_9'"):
        env.step({**{a: good[a] for a in env.agents[:2]}, "vehicle_9": np.zeros(2)})


def test_the_compiled_wrap_is_onto_minus_pi_pi() -> None:
    """path_kernels.wrap_angle (parametric headings) maps onto (-pi, pi], as wrap_to_pi."""
    from coordpf_env.path_kernels import wrap_angle
    from coordpf_env.paths import wrap_to_pi

    for a in (-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.1, -2.0, 7.5, -1e3):
        assert wrap_angle(a) == pytest.approx(float(wrap_to_pi(a)), abs=1e-12)
        assert -math.pi < wrap_angle(a) <= math.pi


@pytest.mark.parametrize("name", ["racetrack", "paper_harsh"])  # one-call path, general path
def test_reward_terms_follow_the_documented_formula(name: str) -> None:
    """The compiled reward against coordpf_env.reward's table, written out here: capped
    pseudo-Huber penalties of the true errors (scales 2 m, 0.5 rad, 2 m, 2 m, 0.5 m/s,
    cap 3) and the effort of the clipped action."""
    sc = get_scenario(name)
    task = FleetTask(sc, 2)
    state, _, _ = task.reset(np.random.default_rng(0))
    action = np.random.default_rng(1).uniform(-1.5, 1.5, (2, sc.n_vehicles, 2))
    res = task.step(state, action)
    o, w = res.frame.obs, sc.reward

    def pen(x: np.ndarray, c: float) -> np.ndarray:
        return np.minimum(np.sqrt(1.0 + (x / c) ** 2) - 1.0, 3.0) / 3.0

    u = np.clip(action, -1.0, 1.0)
    expected = {"cross_track": -w.cross_track * pen(o.y_e, 2.0),
                "heading": -w.heading * pen(o.psi_e, 0.5),
                "along_track": -w.along_track * pen(o.s_e, 2.0),
                "coordination": -w.coordination * pen(o.delta_s, 2.0),
                "speed": -w.speed * pen(o.v - o.v_d, 0.5),
                "effort": -w.effort * 0.5 * (u[..., 0] ** 2 + u[..., 1] ** 2),
                "termination": np.zeros_like(o.y_e)}
    assert not res.terminated.any()
    for key, want in expected.items():
        np.testing.assert_allclose(res.terms[key], want, rtol=1e-12, atol=1e-15, err_msg=key)
    np.testing.assert_allclose(res.reward, sum(expected.values()), rtol=1e-12, atol=1e-15)
